"""Relative pose error (notes §5, eqs 97–126): e_ij = Log(z_ij⁻¹·x_i⁻¹·x_j), the pose-graph edge.

Poses are SE(3) elements x = [R t; 0 1] given as (R, t), tangent vectors put rotation
first, ξ = [ω; v]. The Jacobians are derived by the Lie-group chain rule of
derive/chain_rule.py (named by kernel.let_log): the tangent of Log(E) under E ← E·Exp(η) is J_r(e)⁻¹·η, and
the η of a product of poses follows from two adjoint identities, so the 6×6 Jacobians
come out as J_r(e)⁻¹ times adjoints — never by differentiating Log's closed form,
which is ill-conditioned near a rotation of π.

* ``RelativePoseErrorSe3Left`` — x ← Exp(δξ)·x, the perturbation eqs 116–125 derive
  under: J_i = −J_r⁻¹(e)·Ad_{x_j⁻¹}, J_j = J_r⁻¹(e)·Ad_{x_j⁻¹} (eq 125).
* ``RelativePoseErrorSe3Right`` — x ← x·Exp(δξ), the update eqs 105–106 state:
  J_i = −J_r⁻¹(e)·Ad_{x_j⁻¹x_i}, J_j = J_r⁻¹(e).
* ``RelativePoseErrorG2o`` — g2o's EdgeSE3Expmap (§5.2), e = Log(x_j⁻¹·z_ij·x_i), with
  g2o's left update x ← Exp(δξ)·x: x are g2o's VertexSE3Expmap poses (world → camera),
  z_ij the edge's _measurement (the inverse of the pose a .g2o file stores for the edge).
* ``…Approximate1`` / ``…Approximate0`` — the deployed approximations of eq 126:
  J_r⁻¹ ≈ I + ½·ad_e (first order, in the block order of ξ = [ω; v]) and J_r⁻¹ ≈ I.
  Their Jacobians are (I + Δ)·J with ‖Δ‖₂ ≤ √3/16·|e|² ≈ |e|²/9.2 and ≤ |e|/√3 ≈
  0.577·|e| to leading order (py_tests/test_documented_relations.py measures both).
* ``Se3Log`` — the map itself, with its Jacobians J_r(ξ)⁻¹ and J_l(ξ)⁻¹.
* ``Se3Exp`` — T = Exp(ξ), what a solver needs to apply an update; ``Se3ExpJacobians``
  — J_r(ξ) and J_l(ξ), the derivatives of Exp in the group's tangent
  (Exp(ξ + δ) ≈ Exp(ξ)·Exp(J_r(ξ)·δ) ≈ Exp(J_l(ξ)·δ)·Exp(ξ)).
"""

from __future__ import annotations

from .. import (SE3_LEFT, SE3_RIGHT, Input, JacobianSpec, KernelSpec, group_element,
                let_element, let_log, lie)

FAMILY = "relative_pose"
SECTION = "5"

_R_I = Input("R_i", "rotation", (3, 3), "rotation of node x_i (a proper rotation matrix)")
_T_I = Input("t_i", "vector", (3,), "translation of node x_i")
_R_J = Input("R_j", "rotation", (3, 3), "rotation of node x_j")
_T_J = Input("t_j", "vector", (3,), "translation of node x_j")
_R_Z = Input("R_ij", "rotation", (3, 3), "rotation of the measurement z_ij")
_T_Z = Input("t_ij", "vector", (3,), "translation of the measurement z_ij")
_INPUTS = (_R_I, _T_I, _R_J, _T_J, _R_Z, _T_Z)

_PI = (
    "Finite and accurate for every relative rotation angle θ of E in [0, π], π included, "
    "in double and float: at θ = 0 and near it the coefficients switch to Taylor series; "
    "for θ > π/2 the rotation axis is read from the symmetric part of E's rotation (its "
    "column with the largest diagonal entry), accurate to rounding up to and at θ = π. "
    "At θ = π, where ω and −ω are the same rotation, ω = π·n with the component n_k of "
    "largest magnitude positive (the first k of largest R_kk), and the Jacobians are the "
    "limit from below on that side (J_r⁻¹ is finite for |ω| < 2π; here |ω| ≤ π). Within "
    "rounding of π the sign follows the rotation's rounded antisymmetric part. Rotations "
    "must be proper (RᵀR = I, det R = 1)."
)

_CONVENTIONS_COMMON = (
    "Tangent vectors rotation first, ξ = [ω; v]; x = [R t; 0 1]. "
)


def _poses(R_i, t_i, R_j, t_j, R_ij, t_ij):
    return (group_element(lie.SE3, R_i, t_i), group_element(lie.SE3, R_j, t_j),
            group_element(lie.SE3, R_ij, t_ij))


def relative_pose_residual(R_i, t_i, R_j, t_j, R_ij, t_ij, order=None):
    """e_ij = Log(z_ij⁻¹·ẑ_ij), ẑ_ij = x_i⁻¹·x_j (eqs 97, 114)."""
    x_i, x_j, z = _poses(R_i, t_i, R_j, t_j, R_ij, t_ij)
    z_hat = let_element("z_hat", x_i.inverse() * x_j)
    E = let_element("E", z.inverse() * z_hat)
    return let_log("e", E, order)


def g2o_residual(R_i, t_i, R_j, t_j, R_ij, t_ij):
    """e_ij = Log(x_j⁻¹·z_ij·x_i) (§5.2, g2o's EdgeSE3Expmap: x_i, x_j its vertices 0, 1)."""
    x_i, x_j, z = _poses(R_i, t_i, R_j, t_j, R_ij, t_ij)
    zx = let_element("z_x_i", z * x_i)
    E = let_element("E", x_j.inverse() * zx)
    return let_log("e", E)


def _jacobians(retraction, what):
    return (JacobianSpec("J_i", ("R_i", "t_i"), retraction, f"∂e/∂δξ_i, {what}"),
            JacobianSpec("J_j", ("R_j", "t_j"), retraction, f"∂e/∂δξ_j, {what}"))


# Where `slamjac verify` samples: the error's rotation angle θ below 3.1 rad, tr E_R > 1 + 2·cos 3.1
# (a finite-difference step must not cross θ = π, where Log jumps to −ω).
_DOMAIN = ("E_R[0, 0] + E_R[1, 1] + E_R[2, 2] > 1 + 2*cos(3.1)",)


def _relative(name, retraction, summary, conventions, equations, order=None, residual=None,
              linearization=()):
    return KernelSpec(
        name=name, family=FAMILY, summary=summary,
        conventions=_CONVENTIONS_COMMON + conventions, section="5.1", equations=equations,
        inputs=_INPUTS,
        residual=residual or (relative_pose_residual if order is None else
                              (lambda order=order, **kw: relative_pose_residual(**kw, order=order))),
        residual_name="e", jacobians=_jacobians(retraction, retraction.update), preconditions=_PI,
        domain=_DOMAIN, linearization=linearization)


SE3_LEFT_KERNEL = _relative(
    "RelativePoseErrorSe3Left", SE3_LEFT,
    "Relative pose error e = Log(z_ij⁻¹·x_i⁻¹·x_j) with 6×6 Jacobians for x ← Exp(δξ)·x",
    "J_i, J_j = ∂e/∂δξ for the left perturbation x ← Exp(δξ)·x of eqs 116–125 (eq 125: "
    "J_i = −J_r⁻¹(e)·Ad_{x_j⁻¹}, J_j = J_r⁻¹(e)·Ad_{x_j⁻¹}), exact J_r⁻¹.",
    ("97", "114", "116", "120", "124", "125"),
    linearization=("none", "scalar", "sqrt_info"))   # an error term: fused PGO blocks

SE3_RIGHT_KERNEL = _relative(
    "RelativePoseErrorSe3Right", SE3_RIGHT,
    "Relative pose error e = Log(z_ij⁻¹·x_i⁻¹·x_j) with 6×6 Jacobians for x ← x·Exp(δξ)",
    "J_i, J_j = ∂e/∂δξ for the right perturbation x ← x·Exp(δξ) that eqs 105–106 state: "
    "J_i = −J_r⁻¹(e)·Ad_{x_j⁻¹·x_i}, J_j = J_r⁻¹(e), exact J_r⁻¹.",
    ("97", "105", "106", "114"),
    linearization=("none", "scalar", "sqrt_info"))   # an error term: fused PGO blocks

G2O_KERNEL = KernelSpec(
    name="RelativePoseErrorG2o", family=FAMILY,
    summary="Relative pose error in g2o's form e = Log(x_j⁻¹·z_ij·x_i) with 6×6 Jacobians for x ← Exp(δξ)·x",
    conventions=_CONVENTIONS_COMMON + (
        "Residual as g2o's EdgeSE3Expmap defines it (§5.2): e = Log(x_j⁻¹·z_ij·x_i), x_i and "
        "x_j the estimates of the edge's vertices 0 and 1, g2o's VertexSE3Expmap poses: world → "
        "camera (X_c = R·X_w + t); z_ij the edge's _measurement, which g2o's reader sets to "
        "the inverse of the pose a .g2o file stores for the edge (the file's vertex poses are "
        "camera → world, likewise inverted). At e = 0, z_ij = x_j·x_i⁻¹. J_i, J_j = ∂e/∂δξ for "
        "g2o's update x ← Exp(δξ)·x (ξ = [ω; v], as g2o's SE3Quat); exact, equal to §5.2's "
        "J_l⁻¹(e)·Ad_{x_j⁻¹z_ij} and −J_r⁻¹(e)·Ad_{x_i⁻¹z_ij⁻¹} (its unnumbered formulas, "
        "labelled 5.2a in the audit; computed here as J_r⁻¹(e)·Ad_{x_i⁻¹} and the latter)."),
    section="5.2", equations=("5.2a",), inputs=_INPUTS, residual=g2o_residual, residual_name="e",
    jacobians=_jacobians(SE3_LEFT, SE3_LEFT.update), preconditions=_PI, domain=_DOMAIN,
    # an error term: fused blocks (docs/linearization.md)
    linearization=("none", "scalar", "sqrt_info"))

_APPROX = {
    1: ("Approximate1", "J_r(e)⁻¹ ≈ I + ½·ad_e = I + ½·[[ω]×, 0], [[v]×, [ω]×]] (eq 126 in the block "
        "order of ξ = [ω; v]; the notes print [v; ω]'s), first order in e. Both Jacobians are "
        "(I + Δ)·J of the exact J, for any poses, with ‖Δ‖₂ = ‖ad_e²‖₂/12 + O(|e|³) (2-norms; |e| "
        "mixes rad and the poses' length unit): at most √3/16·|e|² ≈ |e|²/9.2 (ω ∥ v, |ω| = "
        "√3/2·|e|), |e|²/12 for a pure rotation error, 0 for a pure translation (I + ½·ad_e is "
        "then J_r(e)⁻¹ exactly)"),
    0: ("Approximate0", "J_r(e)⁻¹ ≈ I (the text after eq 126). Both Jacobians are (I + Δ)·J of the "
        "exact J, for any poses, with ‖Δ‖₂ = ½·‖ad_e‖₂ + O(|e|²) (2-norms; |e| mixes rad and the "
        "poses' length unit): between |e|/2 (a pure rotation or pure translation error) and "
        "|e|/√3 ≈ 0.577·|e| (ω ∥ v, |ω| = √(2/3)·|e|)"),
}


def _approximate(base_name, retraction, order, equations):
    suffix, what = _APPROX[order]
    return _relative(
        f"{base_name}{suffix}", retraction,
        f"APPROXIMATE Jacobians: relative pose error e = Log(z_ij⁻¹·x_i⁻¹·x_j), "
        f"{retraction.update.split(',')[0]}, {'J_r⁻¹ ≈ I + ½·ad_e' if order else 'J_r⁻¹ ≈ I'}",
        f"APPROXIMATE: the exact residual, but in the Jacobians {what}. They equal the exact "
        f"ones at e = 0. Perturbation: {retraction.update}.",
        equations, order=order, linearization=("none", "scalar", "sqrt_info"))


APPROXIMATE_KERNELS = tuple(
    _approximate(base, retraction, order, ("125", "126"))
    for order in (1, 0)
    for base, retraction in (("RelativePoseErrorSe3Left", SE3_LEFT),))


def _se3_log_residual(R, t):
    return let_log("xi", group_element(lie.SE3, R, t))


SE3_LOG_KERNEL = KernelSpec(
    name="Se3Log", family=FAMILY,
    summary="SE(3) Log: ξ = [ω; v] = Log([R t; 0 1]) with its Jacobians J_r(ξ)⁻¹ and J_l(ξ)⁻¹",
    conventions=_CONVENTIONS_COMMON + (
        "ω = Log(R), v = J_l(ω)⁻¹·t. J_right = ∂ξ/∂δξ for T ← T·Exp(δξ) (= J_r(ξ)⁻¹), "
        "J_left = ∂ξ/∂δξ for T ← Exp(δξ)·T (= J_l(ξ)⁻¹, computed as J_r(ξ)⁻¹·Ad_{T⁻¹})."),
    section="5.1.1", equations=("113", "114"),
    inputs=(Input("R", "rotation", (3, 3), "rotation of T (a proper rotation matrix)"),
            Input("t", "vector", (3,), "translation of T")),
    residual=_se3_log_residual, residual_name="xi", main_role="value",
    output_docs=(("xi", "ξ = [ω; v] = Log(T)"),),
    jacobians=(JacobianSpec("J_right", ("R", "t"), SE3_RIGHT, "∂ξ/∂δξ, T ← T·Exp(δξ)"),
               JacobianSpec("J_left", ("R", "t"), SE3_LEFT, "∂ξ/∂δξ, T ← Exp(δξ)·T")),
    preconditions=_PI.replace("of E", "of T").replace("E's rotation", "R"),
    domain=("R[0, 0] + R[1, 1] + R[2, 2] > 1 + 2*cos(3.1)",))

_XI = Input("xi", "vector", (6,), "the tangent vector ξ = [ω; v] (rotation first)")
_EXP_PRECONDITIONS = (
    "Any finite ξ. Finite and accurate for every |ω|: near ω = 0 (including exactly 0) the "
    "coefficients sin θ/θ, (1 − cos θ)/θ², (θ − sin θ)/θ³ switch to Taylor series. NaN or Inf "
    "in ξ propagates to the outputs.")


def _se3_exp_residual(xi):
    R, t = lie.se3_exp(xi)
    return {"R": R, "t": t}


def _se3_exp_jacobians_residual(xi):
    return {"J_r": lie.se3_right_jacobian(xi), "J_l": lie.se3_left_jacobian(xi)}


SE3_EXP_KERNEL = KernelSpec(
    name="Se3Exp", family=FAMILY,
    summary="SE(3) Exp: T = [R t; 0 1] = Exp(ξ) for ξ = [ω; v], the update a solver applies",
    conventions=_CONVENTIONS_COMMON + (
        "R = Exp(ω) (Rodrigues), t = J_l(ω)·v. Apply a solver step as T ← Exp(δξ)·T (left) or "
        "T ← T·Exp(δξ) (right), matching the Jacobians' convention."),
    section="5.1.1", equations=("111",),
    inputs=(_XI,), residual=_se3_exp_residual, residual_name="R", main_role="value",
    output_docs=(("R", "R = Exp(ω)"), ("t", "t = J_l(ω)·v")),
    jacobians=(), preconditions=_EXP_PRECONDITIONS)

SE3_EXP_JACOBIANS_KERNEL = KernelSpec(
    name="Se3ExpJacobians", family=FAMILY,
    summary="SE(3) right and left Jacobians J_r(ξ), J_l(ξ) of Exp, exact (6×6)",
    conventions=_CONVENTIONS_COMMON + (
        "Exp(ξ + δ) ≈ Exp(ξ)·Exp(J_r(ξ)·δ) ≈ Exp(J_l(ξ)·δ)·Exp(ξ) to first order in δ; "
        "J_l = [[J_l(ω), 0], [Q(ω, v), J_l(ω)]], J_r(ξ) = J_l(−ξ). Exact closed forms (no "
        "truncated series), the inverses are Se3Log's Jacobians."),
    section="5.1.1", equations=("122",),
    inputs=(_XI,), residual=_se3_exp_jacobians_residual, residual_name="J_r", main_role="value",
    output_docs=(("J_r", "J_r(ξ), right Jacobian of Exp"), ("J_l", "J_l(ξ), left Jacobian of Exp")),
    jacobians=(), preconditions=_EXP_PRECONDITIONS)

KERNELS = ((SE3_LEFT_KERNEL, SE3_RIGHT_KERNEL, G2O_KERNEL) + APPROXIMATE_KERNELS
           + (SE3_LOG_KERNEL, SE3_EXP_KERNEL, SE3_EXP_JACOBIANS_KERNEL))


def verify_sample(spec, inputs, rng):
    """`slamjac verify`'s hook: the approximate kernels' Jacobians equal the exact ones only
    at e = 0, so their samples take the measurement z_ij = x_i⁻¹·x_j (e = 0 to rounding);
    the other kernels keep the generic samples."""
    if spec.name not in {k.name for k in APPROXIMATE_KERNELS}:
        return inputs
    import numpy as np
    R_iT = np.swapaxes(inputs["R_i"], -1, -2)
    return dict(inputs, R_ij=R_iT @ inputs["R_j"],
                t_ij=np.einsum("nij,nj->ni", R_iT, inputs["t_j"] - inputs["t_i"]))
