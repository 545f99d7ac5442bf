"""Relative pose family (notes §5): valid inputs, an independent residual, its scale.

Inputs are built from the error they should produce: poses x_i, x_j at random, a
target error e whose rotation angle is stratified (0, 1e-9, 1e-5, tiny, around the
series switches θ ≈ 0.45 and θ = 1, medium, up to π − 1e-3), and z_ij = x_i⁻¹·x_j·Exp(e)⁻¹
(for g2o's form, z_ij = x_j·Exp(e)·x_i⁻¹), so E = Exp(e) up to rounding. The generic
finite-difference test steps by 1e-5, so angles stop at π − 1e-3 (a step must not cross
π, where Log jumps); the near-π points π − 1e-6 are tested with their own step in
py_tests/test_se3.py and cpp_tests/test_relative_pose.cpp.

Approximate kernels (J_r⁻¹ ≈ …) equal the exact Jacobians only at e = 0, so for them
e = 0: there the generic FD check applies exactly; how their error grows with |e| is
py_tests/test_se3.py's job.
"""

import math

import numpy as np

from .. import bad_inputs as B
from .. import numeric as N

ANGLES = [0.0, 1e-9, 1e-5, 1e-3, 0.3, 0.447, 0.448, 0.9, 1.0 - 1e-9, 1.0, 1.0 + 1e-9, 2.0, 3.0,
          np.pi - 1e-3]


def _errors(rng, n):
    k = len(ANGLES)
    angles = np.concatenate([ANGLES * (n // k + 1)])[:n].astype(float)
    rest = rng.uniform(0.0, np.pi - 1e-3, size=n)
    angles = np.where(np.arange(n) % 2 == 0, angles, rest)
    w = N.random_unit_vectors(rng, n) * angles[:, None]
    v = rng.uniform(-2.0, 2.0, size=(n, 3))
    return np.concatenate([w, v], axis=1)


def _pose(rng, n):
    w = N.rotation_vectors(rng, n, 3.1)
    return np.stack([N.so3_exp(x) for x in w]), rng.uniform(-3.0, 3.0, size=(n, 3))


def sample(meta, n, rng):
    e = _errors(rng, n)
    if "Approximate" in meta["name"]:
        e[:] = 0.0
    Ri, ti = _pose(rng, n)
    Rj, tj = _pose(rng, n)
    Rz, tz = np.empty_like(Ri), np.empty_like(ti)
    R, t = np.empty_like(Ri), np.empty_like(ti)
    for s in range(n):
        Ee = N.se3_exp(e[s])
        R[s], t[s] = Ee
        xi, xj = (Ri[s], ti[s]), (Rj[s], tj[s])
        if meta["name"] == "RelativePoseErrorG2o":      # E = x_j⁻¹·z·x_i
            Rz[s], tz[s] = N.se3_compose(N.se3_compose(xj, Ee), N.se3_inverse(xi))
        else:                                          # E = z⁻¹·x_i⁻¹·x_j
            Rz[s], tz[s] = N.se3_compose(N.se3_compose(N.se3_inverse(xi), xj), N.se3_inverse(Ee))
    values = {"R_i": Ri, "t_i": ti, "R_j": Rj, "t_j": tj, "R_ij": Rz, "t_ij": tz, "R": R, "t": t,
              "xi": e}
    return {i["name"]: values[i["name"]] for i in meta["inputs"]}


def gradient_inputs(meta, inputs, info, rng):
    """For the approximate kernels (J_r⁻¹(e) ≈ I + ½ad_e, or ≈ I, in J = J_r⁻¹(e)·A, A =
    ±Ad_{x_j⁻¹}): the same x_i, x_j with z re-made for a non-zero error e at which the
    kernel's g = Jᵀ·info·e is still the exact gradient of the cost ½eᵀ·info·e
    (py_tests/test_linearization.py; the sampler puts these kernels at e = 0, where g = 0).
    The exact g is Aᵀ·J_r⁻¹(e)ᵀ·info·e, and J_r⁻¹(e) is a power series in ad_e, with
    ad_eᵀ·u = [−ω×u_ω − v×u_v; −ω×u_v] for e = [ω; v]. So:
    * info ∝ I (weights none and scalar): e = [a·u; b·u] (a screw: ω ∥ v) has ad_eᵀ·e = 0,
      so J_r⁻¹(e)ᵀ·e = e, and both approximations give Aᵀ·info·e exactly, at any angle a;
    * any info: e = [0; v] with v an eigenvector of info's translation block, so that
      u = info·e has u_v ∥ v and ad_eᵀ·u = 0 (and ad_e² = 0).
    None for the exact kernels (their sampler's samples serve)."""
    if "Approximate" not in meta["name"]:
        return None
    n = len(inputs["R_i"])
    e = np.zeros((n, 6))
    for s in range(n):
        block = info[s, 3:, 3:]
        if np.allclose(info[s], info[s, 0, 0] * np.eye(6), rtol=1e-14, atol=0.0):
            u = N.random_unit_vectors(rng, 1)[0]
            e[s] = np.concatenate([rng.uniform(0.1, 2.0) * u, rng.uniform(-2.0, 2.0) * u])
        else:
            v = np.linalg.eigh(block)[1][:, rng.integers(3)]
            e[s, 3:] = rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 2.0) * v
    x = dict(inputs, R_ij=np.empty_like(inputs["R_ij"]), t_ij=np.empty_like(inputs["t_ij"]))
    for s in range(n):                                 # z = x_i⁻¹·x_j·Exp(e)⁻¹
        xi, xj = (inputs["R_i"][s], inputs["t_i"][s]), (inputs["R_j"][s], inputs["t_j"][s])
        x["R_ij"][s], x["t_ij"][s] = N.se3_compose(N.se3_compose(N.se3_inverse(xi), xj),
                                                   N.se3_inverse(N.se3_exp(e[s])))
    return x


def _element(meta, inputs, s):
    if meta["name"] == "Se3Log":
        return inputs["R"][s], inputs["t"][s]
    xi, xj = (inputs["R_i"][s], inputs["t_i"][s]), (inputs["R_j"][s], inputs["t_j"][s])
    z = (inputs["R_ij"][s], inputs["t_ij"][s])
    if meta["name"] == "RelativePoseErrorG2o":
        return N.se3_compose(N.se3_compose(N.se3_inverse(xj), z), xi)
    return N.se3_compose(N.se3_inverse(z), N.se3_compose(N.se3_inverse(xi), xj))


def reference(meta, inputs):
    """e = Log(E) from numeric.py only (quaternion route + a linear solve for v); for
    Se3Exp R = expm(ξ^)'s rotation block, for Se3ExpJacobians J_r by its power series."""
    n = len(next(iter(inputs.values())))
    if meta["name"] == "Se3Exp":
        return np.stack([N.se3_exp(x)[0] for x in inputs["xi"]])
    if meta["name"] == "Se3ExpJacobians":
        return np.stack([N.se3_jacobian_by_series(x, "right") for x in inputs["xi"]])
    return np.stack([N.se3_log_via_quaternion(*_element(meta, inputs, s)) for s in range(n)])


def scale(meta, inputs):
    """S per sample: the size of the terms e is computed from — the translations that
    go into E's (π, for the angle, and 1 for the rotation entries)."""
    t = sum(np.linalg.norm(inputs[k], axis=1) for k in ("t_i", "t_j", "t_ij", "t") if k in inputs)
    if "xi" in inputs:                      # Exp: R's entries are O(1), J_r's O(1 + |v|)
        t = t + np.linalg.norm(inputs["xi"][:, 3:], axis=1)
    return np.pi + t


# --- boundary and bad inputs (py_tests/test_hardening_bad_input.py) ----------------------
# boundary_cases(meta, base): what the preconditions of the family's kernels name, for
# one valid sample `base` (py_tests/bad_inputs.py: the Case type, the checks, the generic cases).
def _log_at_pi(meta, inputs, outputs, f32=False):
    """At a relative rotation of exactly π about x (diag(1, −1, −1); the other rotations the
    identity): finite, and the documented Log ω = (π, 0, 0) (its largest component
    positive), v = J_l(ω)⁻¹·t_E for the translation t_E of the pose E whose Log the kernel
    takes (numeric.py's SE(3) products and J_l)."""
    B.all_finite(meta, inputs, outputs)
    x = {k: (np.asarray(v, np.float32).astype(float) if f32 else np.asarray(v, dtype=float))
         for k, v in inputs.items()}
    if meta["name"] == "Se3Log":
        E = (x["R"], x["t"])
    else:
        xi, xj, z = (x["R_i"], x["t_i"]), (x["R_j"], x["t_j"]), (x["R_ij"], x["t_ij"])
        if meta["name"] == "RelativePoseErrorG2o":       # Log(x_j⁻¹·z·x_i)
            E = N.se3_compose(N.se3_inverse(xj), N.se3_compose(z, xi))
        else:                                           # Log(z⁻¹·x_i⁻¹·x_j)
            E = N.se3_compose(N.se3_inverse(z), N.se3_compose(N.se3_inverse(xi), xj))
    assert np.trace(E[0]) == -1.0 and E[0][0, 0] == 1.0        # exactly π about x
    w = np.array([math.pi, 0.0, 0.0])
    B.close(outputs[0], np.concatenate([w, np.linalg.solve(N.so3_left_jacobian(w), E[1])]), 1e-13, f32)


def _se3_exp(meta, base):
    # Exp has no singularity: finite and accurate at |ω| = 0, 1e-9, exactly π, 2π and 10
    # (references: numeric.py's matrix exponential and the power series of J_r, J_l).
    cases = []
    for label, angle in (("xi = 0", 0.0), ("angle 1e-9", 1e-9), ("angle exactly pi", math.pi),
                         ("angle 2 pi", 2 * math.pi), ("angle 10", 10.0)):
        xi = np.concatenate([angle * B.GENERIC_AXIS, [0.3, -1.2, 0.8]])
        # the series reference sums terms up to |ad_ξ|^k/k! ≈ 3e3 at |ω| = 10: ~1e-12 there
        rel = 1e-13 if angle < 4 else 1e-11

        def check(meta, inputs, outputs, f32=False, rel=rel):
            B.all_finite(meta, inputs, outputs)
            x = np.asarray(inputs["xi"], np.float32).astype(float) if f32 else inputs["xi"]
            if meta["name"] == "Se3Exp":
                refs = N.se3_exp(x)
            else:
                refs = (N.se3_jacobian_by_series(x, "right"), N.se3_jacobian_by_series(x, "left"))
            for got, ref in zip(outputs, refs):
                B.close(got, ref, rel, f32)
        cases.append(B.Case(meta["name"], label, dict(base, xi=xi), check))
    return cases


def boundary_cases(meta, base):
    if meta["name"].startswith("Se3Exp"):
        return _se3_exp(meta, base)
    cases = []
    rots = [i["name"] for i in meta["inputs"] if i["kind"] == "rotation"]
    target = "R" if meta["name"] == "Se3Log" else "R_ij"
    # FD: not across the branch cut at π (a step of 1e-5 from π − 1e-6 crosses it), and
    # not for the kernels whose Jacobians are documented approximations
    exact = "Approximate" not in meta["name"]
    for label, R, check, fd in (
            ("relative angle exactly pi", B.PI_ROTATIONS["pi_x"], _log_at_pi, False),
            ("relative angle pi - 1e-6", N.so3_exp((math.pi - 1e-6) * B.GENERIC_AXIS), "accurate", False),
            ("relative angle pi - 1e-2", N.so3_exp((math.pi - 1e-2) * B.GENERIC_AXIS), "accurate", exact),
            ("relative angle 0", np.eye(3), "accurate", exact)):
        x = dict(base, **{r: np.eye(3) for r in rots})
        x[target] = R.copy()
        if check == "accurate":
            def check(meta, inputs, outputs, f32=False):
                B.all_finite(meta, inputs, outputs)
                if f32:      # the reference at the inputs the float kernel really saw
                    inputs = {k: np.asarray(v, np.float32).astype(float) for k, v in inputs.items()}
                ref = reference(meta, {k: np.asarray(v)[None] for k, v in inputs.items()})[0]
                # documented: accurate to rounding up to π − 1e-6, in double and float
                B.close(outputs[0], ref, 1e-10, f32)
        cases.append(B.Case(meta["name"], label, x, check, fd=fd))
    return cases


# --- the audit of the notes' §5 (py_tests/test_audit_families.py; py_tests/audit_pins.py) ---
AUDIT_FROM_COMMITTED = ("four numeric-only formulas (eqs 114, 122, 123, 5.2a) take minutes to audit: "
                        "the pins read generated/audit.json, which `slamjac check` keeps fresh")

AUDIT_PINS = (
    ("relative_pose.eq97", "correct", "z⁻¹·x_i⁻¹·x_j is the group element whose Log is e (4×4, before eq 114's Log)"),
    ("relative_pose.eq99", "correct", "each arg min's objective is one term ‖e‖² = eᵀe"),
    ("relative_pose.eq102", "correct", "J_ij[Δx_i; Δx_j] = J_iΔx_i + J_jΔx_j with J_ij = [J_i, J_j]"),
    ("relative_pose.eq104", "inconsistent", "JᵀJ, Jᵀe are the Hessian, gradient; line 2's b = Jᵀe is not eq 26's row eᵀΩJ"),
    ("relative_pose.eq105", "inconsistent", "x ⊕ Δx = x·exp(Δξ) (right) contradicts eq 111's exp(Δξ)·x and eq 116's left perturbation"),
    ("relative_pose.eq106", "inconsistent", "the same right update, while eqs 116–125 are derived under the left one"),
    ("relative_pose.eq107", "correct", "[J_i, J_j] is ∂e/∂[x_i, x_j] in eq 102's order (lines 1–2 name it)"),
    ("relative_pose.eq108", "correct", "∂(z⁻¹x_i⁻¹x_j)/∂[R_i, t_i, R_j, t_j] is that of the kernels' E; x's varying entries are R, t"),
    ("relative_pose.eq111", "correct", "x ← exp(Δξ)·x is the left perturbation eqs 116–125 use"),
    ("relative_pose.eq114", "correct", "Log(z_ij⁻¹·ẑ_ij) with ẑ_ij = x_i⁻¹·x_j is exactly the kernels' e (numeric evidence only)"),
    ("relative_pose.eq115", "typo", "line 3 prints exp(−ξ_i)exp(−ξ_j)exp(ξ_j) = x_i⁻¹ where exp(−ξ_ij)exp(−ξ_i)exp(ξ_j) belongs"),
    ("relative_pose.eq116", "typo", "ẑ_ij⁻¹ (the prediction) printed for z_ij⁻¹: the argument becomes ẑ⁻¹ẑ = I"),
    ("relative_pose.eq117", "correct", "Ad_T = [[R, 0], [[t]×R, R]] conjugates ξ^ (first order)"),
    ("relative_pose.eq118", "correct", "the same with T⁻¹"),
    ("relative_pose.eq119", "correct", "exp(ξ)·T = T·exp(Ad_{T⁻¹}ξ) to first order"),
    ("relative_pose.eq120", "typo", "lines 1 and 3 print ẑ_ij⁻¹ for z_ij⁻¹; the tangents exp(∓Ad_{x_j⁻¹}Δξ) are right"),
    ("relative_pose.eq121", "correct", "exp(a)exp(∓Ad_{x_j⁻¹}Δξ) = z⁻¹x_i⁻¹exp(∓Δξ)x_j exactly, a = e_ij (eq 118)"),
    ("relative_pose.eq122", "correct", "exp(ξ)exp(Δξ) ≈ exp(ξ + J_r⁻¹Δξ) and exp(ξ + Δξ) ≈ exp(ξ)exp(J_rΔξ): the right BCH forms"),
    ("relative_pose.eq123", "correct", "the same first-order BCH statement as eq 122's first line, with a and b"),
    ("relative_pose.eq124", "correct", "e − J_r⁻¹Ad_{x_j⁻¹}Δξ_i + J_r⁻¹Ad_{x_j⁻¹}Δξ_j is the left-perturbation expansion"),
    ("relative_pose.eq125", "correct", "∓J_r⁻¹(e)·Ad_{x_j⁻¹} under x ← exp(Δξ)·x (right update: −J_r⁻¹Ad_{x_j⁻¹x_i}, J_r⁻¹)"),
    ("relative_pose.eq126", "convention", "I + ½[[w^, v^], [0, w^]] is I + ½ad for ξ = [v; w]; for [w; v] it is [[w^, 0], [v^, w^]]"),
    ("relative_pose.eq5.2a", "correct", "J_l⁻¹(e)Ad_{x_j⁻¹z} and −J_r⁻¹(e)Ad_{x_i⁻¹z⁻¹} are g2o's exact left-update Jacobians"),
    ("relative_pose.eq5.2b", "correct", "g2o's Ad_{x_j⁻¹z}, −Ad_{x_i⁻¹z⁻¹} are the exact Jacobians at e = 0 only"),
)

# the update findings give the formulas under each perturbation
AUDIT_EXPLAINS = {
    **{f"relative_pose.eq{eq}": ("Ad_{x_j⁻¹·x_i}", "J_r⁻¹(e)·Ad_{x_j⁻¹}") for eq in ("105", "106", "125")},
    "relative_pose.eq116": ("ẑ⁻¹ẑ = I",),          # the identity, as printed
}

# numeric evidence alone must still catch one wrong entry (and name it)
AUDIT_MUTATIONS = (("5.2a", (4, 7)), ("123", (2, 2)))

NUMERIC_ONLY = ("114", "121", "122", "123", "5.2a")


def audit_eq126_lists_the_off_diagonal_blocks(findings):
    # The stated [w; v] reading differs exactly in the upper-right (printed ½[v]×, should be
    # 0) and lower-left (printed 0, should be ½[v]×) blocks: 6 + 6 entries.
    idx = [tuple(e["index"]) for e in findings["relative_pose.eq126"]["entries"]]
    assert len(idx) == 12
    assert all((r < 3 <= c) or (c < 3 <= r) for r, c in idx)


def audit_numeric_only_formulas_say_so(findings, notes):
    # Their exact symbolic check takes minutes (HandFormula.numeric_only gives why): the
    # finding must say that its verdict rests on numbers, at the larger sample count.
    from derive import audit
    assert sorted(f.equation for f in notes.FORMULAS if f.numeric_only) == sorted(NUMERIC_ONLY)
    for eq in NUMERIC_ONLY:
        f = findings[f"relative_pose.eq{eq}"]
        assert f["evidence"]["symbolic_zero"] is None
        assert f["evidence"]["samples"] == audit.NUMERIC_ONLY_SAMPLES
        assert "Numeric evidence only" in f["explanation"]


def audit_eq111_lines_1_to_4_only_rename(findings):
    # eq 111 prints five lines; the first four rename variables, the fifth is the update
    lines = findings["relative_pose.eq111"]["lines"]
    assert [(l["index"], l["verdict"], l["final"]) for l in lines] == (
        [(i, "correct", False) for i in range(1, 5)] + [(5, "correct", True)])
    assert all(l["explanation"].startswith("It only names") for l in lines[:4])
