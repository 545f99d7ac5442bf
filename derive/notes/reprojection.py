"""The notes' hand formulas of §3 (reprojection error), transcribed as printed.

Symbols are the notes': a single focal length f (the audit substitutes fx = fy = f),
c_x, c_y, the camera-frame point X' = [X', Y', Z'], R, t, the world point X, the
rotation vector w, X_t = X + t (eq 50), J_l. Every reference ("what it should be")
is derived: Jacobians by derive/kernel.py from a residual and a retraction, the rest
by differentiating lie.py / camera.py expressions. Nothing expected is typed in.

§2's multi-line equations (19, 21, 24, 26), the least-squares setting every family uses,
are transcribed here too, with the reprojection residual as their e (or a generic e, J).

Conventions the readings name (see DESIGN.md):
* stated — the notes' own: e = p − p̂ (eqs 33, 44, 61) and the update of eq 43,
  R ← Exp(δw)·R, t ← t + δt, X ← X + δX;
* sign — the notes' "+ sign" (text after eq 45): the Jacobian of p̂, i.e. −∂e;
* SE(3) left — T ← Exp(δξ)·T, which moves t as well (δξ = [δω; δv]);
* eq 50 — X' = R·(X + t), the point model eq 50 writes (it contradicts eq 33).
"""

from __future__ import annotations

import functools

import numpy as np
import sympy as sp

from .. import camera, lie
from ..errors import reprojection as kernels
from ..kernel import DerivedKernel, Input, JacobianSpec, KernelSpec, derive, let
from ..retractions import SE3_LEFT, SO3_LEFT, SO3xR3_LEFT, euclidean
from . import (Factor, HandFormula, Interpretation, Misprint, NotesContext, Prose, Reading, Step,
               numeric_so3_exp, random_rotation_vectors)

FAMILY = "reprojection"
SECTION = "3"

# --- the notes' symbols ------------------------------------------------------------
f, c_x, c_y = sp.symbols("f c_x c_y", real=True)
Xp, Yp, Zp = sp.symbols("X' Y' Z'", real=True)
y_lower = sp.Symbol("y'", real=True)          # printed in eq 60, defined nowhere
X_c = sp.Matrix([Xp, Yp, Zp])                  # X' (non-homogeneous part)
R = lie.matrix_symbols("R", 3, 3)              # same symbols as the kernels' input R
t = lie.vector_symbols("t", 3)
X = lie.vector_symbols("X", 3)
w = lie.vector_symbols("w", 3)                 # rotation vector, R = exp([w]×) (eq 51)
X_t = lie.vector_symbols("Xt", 3)              # X_t = X + t (eq 50)
dw = lie.vector_symbols("dw", 3)               # Δw
J_l = lie.matrix_symbols("Jl", 3, 3)           # the notes' J_l (and its inverse), by name
J_l_inv = lie.matrix_symbols("Jlinv", 3, 3)
X_h = lie.vector_symbols("Xh", 4)              # a homogeneous world point [X; W]
_P_TILDE = lie.vector_symbols("_ptilde_", 3)   # p̃ = [ũ, ṽ, 1], differentiated entrywise
_W = sp.Symbol("W", real=True)                 # the homogeneous coordinate of X' (= 1)
p_obs = lie.vector_symbols("p", 2)             # the observed pixel p (the kernels' input p)
dw_s = lie.vector_symbols("dws", 3)            # an increment ΔT* = [Δw*; Δt*], ΔX* (sampled)
dt_s = lie.vector_symbols("dts", 3)
dX_s = lie.vector_symbols("dXs", 3)
# A generic residual and Jacobian for eq 40's normal equations (the algebra holds for any),
# and the printed H, b of its second line.
e_g = lie.vector_symbols("e_g", 2)
J_g = lie.matrix_symbols("J_g", 2, 3)
H_s = lie.matrix_symbols("H", 3, 3)
b_s = lie.vector_symbols("b", 3)
c_s = sp.Symbol("c", real=True)                # eq 26's c (its b and H: b_s, H_s)
omega_s = lie.vector_symbols("Omega", 3)       # Ω = [[Ω0, Ω1], [Ω1, Ω2]] (§2, sampled)

# Display symbols for derived quantities no reading rebinds.
RX = sp.Matrix(sp.symbols("(RX)_x (RX)_y (RX)_z", real=True))
RX_t = sp.Matrix(sp.symbols("(RX_t)_x (RX_t)_y (RX_t)_z", real=True))

_INTRINSICS = lie.vector_symbols("intrinsics", 4)
_SINGLE_FOCAL = {_INTRINSICS[0]: f, _INTRINSICS[1]: f, _INTRINSICS[2]: c_x, _INTRINSICS[3]: c_y}
_ZERO_DW = {d: 0 for d in dw}


# --- derivations (cached: the audit asks for each several times) -----------------------
_SO3xR3 = "ReprojectionErrorSo3xR3Left"     # eq 43's update: the notes' stated one
_SE3 = "ReprojectionErrorSe3Left"           # T ← Exp(δξ)·T


@functools.cache
def _reprojection_kernel(name: str) -> DerivedKernel:
    return derive(next(k for k in kernels.KERNELS if k.name == name))


def _let_symbols(name: str, n: int) -> sp.Matrix:
    """The symbols kernel.let gives a named vector intermediate."""
    return sp.Matrix([sp.Symbol(f"_{name}{i}", real=True) for i in range(n)])


# Intermediates of the kernels, shown in the notes' symbols.
_DISPLAY = {
    **dict(zip(_let_symbols("X_cam", 3), X_c)),
    **dict(zip(_let_symbols("X_rot", 3), RX)),
    **dict(zip(_let_symbols("RXt", 3), RX_t)),
}


def _in_notes_symbols(kernel: DerivedKernel, M: sp.Matrix) -> sp.Matrix:
    """A kernel output with intermediates as X', (RX), …, and fx = fy = f."""
    M = M.xreplace(_DISPLAY)
    M = kernel.expand_intermediates(M).xreplace(_DISPLAY)   # any others: their definition
    return M.xreplace(_SINGLE_FOCAL)


def _kernel_output(name: str, output: str, sign: int = 1) -> sp.Matrix:
    kernel = _reprojection_kernel(name)
    return sign * _in_notes_symbols(kernel, dict(kernel.outputs())[output])


def _helper_kernel(name, inputs, residual, jacobians) -> KernelSpec:
    """A small KernelSpec for a sub-expression of the residual (X', R·X_t, …)."""
    return KernelSpec(
        name=name, family=FAMILY, summary="audit reference", conventions="", section=SECTION,
        equations=(), inputs=inputs, residual=residual, residual_name="y", jacobians=jacobians)


_IN_R = Input("R", "rotation", (3, 3), "")
_IN_T = Input("t", "vector", (3,), "")
_IN_X = Input("X", "vector", (3,), "")
_IN_XT = Input("Xt", "vector", (3,), "")
_IN_W = Input("w", "vector", (3,), "")
_IN_XH = Input("Xh", "vector", (4,), "")
_IN_P = Input("p", "vector", (2,), "")


def _camera_point_h(R, t, X):
    """[X'; 1] with X' exactly as the reprojection kernels define it (eq 33).

    Calls the kernels' own residual so that X_rot = R·X and X_cam = X_rot + t are the
    same named intermediates; only [X_cam; 1] is kept.
    """
    kernels.reprojection_residual(R, t, X, sp.zeros(2, 1), _INTRINSICS)
    return _let_symbols("X_cam", 3).col_join(sp.Matrix([1]))


def _eq50_point_h(R, t, X):
    """[X'; 1] with eq 50's model X' = R·(X + t) (a reading, not our model)."""
    return (R * (X + t)).col_join(sp.Matrix([1]))


@functools.cache
def _camera_point_kernel() -> DerivedKernel:
    return derive(_helper_kernel(
        "CameraPointH", (_IN_R, _IN_T, _IN_X), _camera_point_h,
        (JacobianSpec("d_pose_so3xr3", ("R", "t"), SO3xR3_LEFT, "eq 43"),
         JacobianSpec("d_pose_se3", ("R", "t"), SE3_LEFT, "T ← Exp(δξ)·T"),
         JacobianSpec("d_t", ("t",), euclidean(3), "t ← t + δt"),
         JacobianSpec("d_X", ("X",), euclidean(3), "X ← X + δX"))))


@functools.cache
def _eq50_point_kernel() -> DerivedKernel:
    return derive(_helper_kernel(
        "Eq50PointH", (_IN_R, _IN_T, _IN_X), _eq50_point_h,
        (JacobianSpec("d_pose_so3xr3", ("R", "t"), SO3xR3_LEFT, "eq 43"),)))


@functools.cache
def _rotated_point_kernel() -> DerivedKernel:
    """R·X_t with R ← Exp(δw)·R (the perturbation of eq 52 [2] / eq 57)."""
    return derive(_helper_kernel(
        "RotatedPoint", (_IN_R, _IN_XT), lambda R, Xt: let("RXt", R * Xt),
        (JacobianSpec("d_R", ("R",), SO3_LEFT, "R ← Exp(δw)·R"),)))


@functools.cache
def _rotvec_point_kernel() -> DerivedKernel:
    """Exp(w)·X_t with w ← w + δw (the Lie-algebra update of eq 52 [1] / eq 54)."""
    return derive(_helper_kernel(
        "RotvecPoint", (_IN_W, _IN_XT), lambda w, Xt: lie.so3_exp(w) * Xt,
        (JacobianSpec("d_w", ("w",), euclidean(3), "w ← w + δw"),)))


@functools.cache
def _homogeneous_point_kernel() -> DerivedKernel:
    """e = p − π(R·X + t·W) for a homogeneous world point X_h = [X; W] (a reading)."""
    def residual(R, t, Xh):
        X_cam = let("X_cam", R * Xh[0:3, 0] + t * Xh[3])
        return -camera.project(X_cam, _INTRINSICS)     # p drops out of ∂/∂X_h
    return derive(_helper_kernel(
        "HomogeneousPoint", (_IN_R, _IN_T, _IN_XH), residual,
        (JacobianSpec("d_Xh", ("Xh",), euclidean(4), "X_h ← X_h + δX_h"),)))


@functools.cache
def _printed_residuals_kernel() -> DerivedKernel:
    """The three printed forms of e in eqs 44 and 61, stacked (rows 0–1, 2–3, 4–5):
    p − p̂ with p̂ = π(T, X) (eq 32), p − π_k(π_h(T·X)), and −π_k(π_h(T·X)) (p dropped)."""
    def residual(R, t, X, p):
        X_cam = R * X + t
        via_pi_h = camera.pi_k(camera.pi_h(X_cam), _INTRINSICS)
        return (p - camera.project(X_cam, _INTRINSICS)).col_join(p - via_pi_h).col_join(-via_pi_h)
    return derive(_helper_kernel(
        "PrintedResiduals", (_IN_R, _IN_T, _IN_X, _IN_P), residual,
        (JacobianSpec("d_pose", ("R", "t"), SO3xR3_LEFT, "eq 43"),
         JacobianSpec("d_X", ("X",), euclidean(3), "X ← X + δX"))))


def _printed_residual_jacobian(name: str, form: int) -> sp.Matrix:
    """Rows of form `form` (0, 1, 2: see _printed_residuals_kernel) of its Jacobian `name`."""
    return _jacobian(_printed_residuals_kernel(), name)[2 * form:2 * form + 2, :]


def _jacobian(kernel: DerivedKernel, name: str, sign: int = 1) -> sp.Matrix:
    return sign * _in_notes_symbols(kernel, kernel.jacobians[name])


# --- references for the non-Jacobian quantities ----------------------------------------
def _camera_point() -> sp.Matrix:
    """X' = R·X + t as the kernels' residual defines it (eq 33), in R, X, t."""
    kernel = _reprojection_kernel(_SO3xR3)
    return kernel.expand_intermediates(_let_symbols("X_cam", 3))


def _first_order_residual() -> sp.Matrix:
    """e(𝒳 ⊕ Δ𝒳) to first order, for eq 43's update applied to the increment
    [Δw; Δt], ΔX: e + d/dε e(Exp(εΔw)·R, t + εΔt, X + εΔX) at ε = 0, differentiated
    along that curve directly (d/dε Exp(εΔw) = [Δw]× at 0), not through the kernels."""
    eps = sp.Symbol("_eps", real=True)
    R_eps = (sp.eye(3) + eps * lie.hat(dw_s)) * R
    e_eps = p_obs - camera.project(R_eps * (X + eps * dX_s) + t + eps * dt_s, _INTRINSICS)
    e0 = e_eps.xreplace({eps: 0})
    return (e0 + e_eps.diff(eps).xreplace({eps: 0})).xreplace(_SINGLE_FOCAL)


def _printed_linearisation(blocks: bool) -> sp.Matrix:
    """e(𝒳) + J·Δ𝒳 (blocks=False: J = ∂e/∂𝒳 as one matrix) or e + J_c·Δ𝒯 + J_p·ΔX, with
    the notes' J_c = ∂e/∂𝒯, J_p = ∂e/∂X (eqs 44, 61) for eq 43's update."""
    e = _kernel_output(_SO3xR3, "e")
    J_c, J_p = _kernel_output(_SO3xR3, "J_pose"), _kernel_output(_SO3xR3, "J_point")
    if blocks:
        return e + J_c * dw_s.col_join(dt_s) + J_p * dX_s
    return e + sp.Matrix.hstack(J_c, J_p) * dw_s.col_join(dt_s).col_join(dX_s)


def _updated_state(R_new: sp.Matrix, t_new: sp.Matrix, X_new: sp.Matrix) -> sp.Matrix:
    """[R (row by row); t; X]: the state after an update, as one 15-vector."""
    return R_new.reshape(9, 1).col_join(t_new).col_join(X_new)


def _retracted_state() -> sp.Matrix:
    """The state after the kernels' retractions: SO3xR3_LEFT on (R, t) by [Δw*; Δt*],
    euclidean on X by ΔX* (derive/retractions.py)."""
    R_new, t_new = SO3xR3_LEFT.apply([R, t], dw_s.col_join(dt_s))
    (X_new,) = euclidean(3).apply([X], dX_s)
    return _updated_state(R_new, t_new, X_new)


def _eq43_state() -> sp.Matrix:
    """Eq 43 as printed: exp([Δw*]×)R, t + Δt*, X + ΔX* (exp from lie.py)."""
    return _updated_state(lie.so3_exp(dw_s) * R, t + dt_s, X + dX_s)


def _rotation_updates() -> sp.Matrix:
    """Eq 52's two updates of R = exp([w]×), stacked: [1] w ← w + Δw (euclidean(3) on w,
    then Exp), [2] SO3_LEFT on R = Exp(w); each R row by row."""
    (w_new,) = euclidean(3).apply([w], dw_s)
    (R_new,) = SO3_LEFT.apply([lie.so3_exp(w)], dw_s)
    return lie.so3_exp(w_new).reshape(9, 1).col_join(R_new.reshape(9, 1))


def _gradient_of_eq39() -> sp.Matrix:
    """½ ∂/∂Δ ‖e + JΔ‖² (eq 39's objective, one term) as a column, for a generic 2×3 J,
    2-vector e and increment Δ (the algebra does not depend on the sizes): the normal
    equations are "this = 0"."""
    delta = dw_s
    r = e_g + J_g * delta
    return (r.T * r / 2).jacobian(delta).T


def _omega() -> sp.Matrix:
    """The information matrix Ω = Σ⁻¹ (2×2, symmetric; sampled positive definite)."""
    return sp.Matrix([[omega_s[0], omega_s[1]], [omega_s[1], omega_s[2]]])


def _log_likelihood_without_constant(e: sp.Matrix) -> sp.Matrix:
    """ln p(e) − ln(1/√((2π)ⁿ|Σ|)) for eq 18's normal density with μ = 0, Σ = Ω⁻¹, built
    from the density and expanded by SymPy's logarithm rules (1×1)."""
    Omega = _omega()
    norm = 1 / sp.sqrt((2 * sp.pi)**2 * (Omega.inv()).det())
    density = norm * sp.exp(-(e.T * Omega * e)[0, 0] / 2)
    return sp.Matrix([[sp.expand_log(sp.log(density), force=True) - sp.expand_log(sp.log(norm), force=True)]])


def _first_order_in_t_and_X() -> sp.Matrix:
    """e(x + Δx) to first order for x = [t; X] (both vectors, added to), Δx = [Δt*; ΔX*]:
    _first_order_residual without a rotation increment."""
    return _first_order_residual().xreplace({d: 0 for d in dw_s})


def _quadratic_form() -> sp.Matrix:
    """(e + JΔx)ᵀΩ(e + JΔx) (eq 25's right-hand side), for a generic J (2×3), e, Ω and Δx."""
    r = e_g + J_g * dw_s
    return (r.T * _omega() * r).applyfunc(sp.expand)


def _dphat_dptilde() -> sp.Matrix:
    """∂p̂/∂p̃ for p̂ = K̃·p̃, the linear (homogeneous) form of camera.pi_k."""
    p_tilde = lie.vector_symbols("ptilde", 3)
    K_tilde = camera.intrinsics_matrix(_INTRINSICS)[0:2, :]
    on_plane = (K_tilde * p_tilde).xreplace({p_tilde[2]: 1})
    if (on_plane - camera.pi_k(p_tilde[0:2, 0], _INTRINSICS)).expand() != sp.zeros(2, 1):
        raise AssertionError("K̃·[ũ; ṽ; 1] no longer agrees with camera.pi_k")
    return (K_tilde * p_tilde).jacobian(p_tilde).xreplace(_SINGLE_FOCAL)


def _dptilde_dXc() -> sp.Matrix:
    """∂[π_h(X'); 1]/∂[X', Y', Z', W] (W: the homogeneous coordinate, = 1)."""
    W = sp.Symbol("W", real=True)
    p_tilde = camera.pi_h(X_c).col_join(sp.Matrix([1]))
    return p_tilde.jacobian(list(X_c) + [W])


@functools.cache
def _exp_partials() -> tuple[sp.Matrix, ...]:
    """∂Exp(v)/∂v_j, j = 0..2, for a generic rotation vector v (differentiated once)."""
    v = lie.vector_symbols("_v", 3)
    E = lie.so3_exp(v)
    return tuple(E.diff(v_j) for v_j in v)


def _exp_curve_derivatives(a: sp.Matrix, B: sp.Matrix) -> list[sp.Matrix]:
    """∂/∂Δw_k of Exp(a(Δw))·B at Δw = 0, k = 0..2 (B independent of Δw).

    The chain rule through ∂Exp/∂v at v = a(0) gives the same value as differentiating
    the product directly, at a fraction of the cost.
    """
    v = lie.vector_symbols("_v", 3)
    at_a0 = dict(zip(v, a.xreplace(_ZERO_DW)))
    partials = [P.xreplace(at_a0) for P in _exp_partials()]
    da = a.jacobian(dw).xreplace(_ZERO_DW)
    return [sum((partials[j] * da[j, k] for j in range(3)), sp.zeros(3, 3)) * B for k in range(3)]


def _first_order(a: sp.Matrix, B: sp.Matrix) -> sp.Matrix:
    """D with M(Δw) = Exp(D·Δw)·M(0) + O(|Δw|²) for the rotation curve M = Exp(a(Δw))·B.

    Column k is vee(∂M/∂Δw_k · M(0)ᵀ) at Δw = 0: the left-trivialised derivative.
    """
    M0 = lie.so3_exp(a.xreplace(_ZERO_DW)) * B
    return sp.Matrix.hstack(*[lie.vee(dM * M0.T) for dM in _exp_curve_derivatives(a, B)])


def _limit_jacobian(numerator: sp.Matrix) -> sp.Matrix:
    """lim_{Δw→0} N(Δw)/Δw as the notes write it: the Jacobian of N at Δw = 0."""
    return numerator.jacobian(dw).xreplace(_ZERO_DW)


def _limit_jacobian_exp(a: sp.Matrix, B: sp.Matrix) -> sp.Matrix:
    """lim_{Δw→0} (Exp(a(Δw))·B − B₀)/Δw for a vector B and any B₀ free of Δw."""
    return sp.Matrix.hstack(*_exp_curve_derivatives(a, B))


# --- the printed matrices reused across equations ----------------------------------------
def _eq46() -> sp.Matrix:
    return sp.Matrix([[f, 0, c_x], [0, f, c_y]])


def _eq47() -> sp.Matrix:
    return sp.Matrix([[1 / Zp, 0, -Xp / Zp**2, 0],
                      [0, 1 / Zp, -Yp / Zp**2, 0],
                      [0, 0, 0, 0]])


def _eq59() -> sp.Matrix:
    return sp.Matrix([[0, Zp, -Yp, 1, 0, 0],
                      [-Zp, 0, Xp, 0, 1, 0],
                      [Yp, -Xp, 0, 0, 0, 1],
                      [0, 0, 0, 0, 0, 0]])


def _eq63() -> sp.Matrix:
    return R.col_join(sp.zeros(1, 3))          # [R; 0]


def _eq64_left() -> sp.Matrix:
    """The 2×4 left factor of eq 64's second line."""
    return sp.Matrix([[f / Zp, 0, -f * Xp / Zp**2, 0],
                      [0, f / Zp, -f * Yp / Zp**2, 0]])


def _eq60() -> sp.Matrix:
    return sp.Matrix([
        [-f * Xp * Yp / Zp**2, f * (1 + Xp**2) / Zp**2, -f * Yp / Zp, f / Zp, 0, -f * Xp / Zp**2],
        [-f * (1 + y_lower**2) / Zp**2, f * Xp * Yp / Zp**2, f * Xp / Zp, 0, f / Zp, -f * Yp / Zp**2],
    ])


def _eq65() -> sp.Matrix:
    return sp.Matrix([[f / Zp, 0, -f * Xp / Zp**2], [0, f / Zp, -f * Yp / Zp**2]]) * R


# --- readings shared by several formulas -----------------------------------------------
_SIGN = "the sign the text after eq 45 announces"

_J_POSE_READINGS = (
    Reading("∂e/∂[δw; δt] for eq 43's update R ← Exp(δw)·R, t ← t + δt",
            lambda: _kernel_output(_SO3xR3, "J_pose")),
    Reading(f"∂p̂/∂[δw; δt] = −∂e/∂[δw; δt] for eq 43's update, {_SIGN}",
            lambda: _kernel_output(_SO3xR3, "J_pose", -1), convention="sign"),
    Reading("∂e/∂δξ for the SE(3) left perturbation T ← Exp(δξ)·T, which also rotates t",
            lambda: _kernel_output(_SE3, "J_pose"), convention="perturbation"),
    Reading(f"∂p̂/∂δξ = −∂e/∂δξ for the SE(3) left perturbation T ← Exp(δξ)·T, {_SIGN}",
            lambda: _kernel_output(_SE3, "J_pose", -1), convention="sign and perturbation"),
)

_J_POINT_STATED = Reading("∂e/∂X for X ← X + δX (eq 61)", lambda: _kernel_output(_SO3xR3, "J_point"))
_J_POINT_SIGN = Reading(f"∂p̂/∂X = −∂e/∂X, {_SIGN}", lambda: _kernel_output(_SO3xR3, "J_point", -1),
                        convention="sign")
_J_POINT_HOMOGENEOUS = Reading(
    "∂p̂/∂X_h for a homogeneous point X_h = [X; W] (the 4-vector X of §1) at W = 1, X' = R·X + t·W",
    lambda: _jacobian(_homogeneous_point_kernel(), "d_Xh", -1),
    convention="homogeneous point and sign",
    bindings={X_h[0]: X[0], X_h[1]: X[1], X_h[2]: X[2], X_h[3]: 1})

# In eqs 54 and 57 X' means eq 50's R·X_t; eq 33 defines X' = R·X + t instead.
_X_PRIME_EQ50 = dict(zip(X_c, R * X_t))


# --- the formulas --------------------------------------------------------------------
FORMULAS = (
    HandFormula(
        family=FAMILY, equation="19", section="2.2", quantity="log_likelihood",
        notes_name=r"\ln p(\mathbf{e})",
        notes=lambda: -(_kernel_output(_SO3xR3, "e").T * _omega() * _kernel_output(_SO3xR3, "e")) / 2,
        printed_text="−½ eᵀΩe",
        claim=Reading("ln p(e) of eq 18's normal density (μ = 0, Σ = Ω⁻¹) without its constant "
                      "ln(1/√((2π)ⁿ|Σ|)), e the reprojection residual",
                      lambda: _log_likelihood_without_constant(_kernel_output(_SO3xR3, "e"))),
        steps=(Step("line 1, −½(z − ẑ)ᵀΩ(z − ẑ) with z = p, ẑ = p̂ = π(T, X) (eq 17, §3)",
                    lambda: -((p_obs - camera.project(R * X + t, _INTRINSICS).xreplace(_SINGLE_FOCAL)).T
                              * _omega()
                              * (p_obs - camera.project(R * X + t, _INTRINSICS).xreplace(_SINGLE_FOCAL))) / 2),),
        index_note=("∝ is compared as 'equal up to an additive constant' (the normalisation of the "
                    "density): each line against ln p(e) minus that constant; Ω a random symmetric "
                    "positive definite 2×2, e the reprojection residual.")),
    HandFormula(
        family=FAMILY, equation="21", section="2.2", quantity="E_term",
        notes_name=r"\mathbf{e}_i^T \Omega_i \mathbf{e}_i",
        notes=lambda: _kernel_output(_SO3xR3, "e").T * _omega() * _kernel_output(_SO3xR3, "e"),
        printed_text="x* = arg min E(x), compared by one term eᵢᵀΩᵢeᵢ of E (line 1)",
        claim=Reading("one term −2·(ln p(eᵢ) without its constant) of the negative log-likelihood "
                      "that the MLE (eq 20) minimises",
                      lambda: -2 * _log_likelihood_without_constant(_kernel_output(_SO3xR3, "e"))),
        steps=(Step("line 1, E(x) = Σᵢ eᵢᵀΩᵢeᵢ", None, renames="E, the error function (the sum of the terms)"),),
        index_note="One term, e the reprojection residual, Ω a random symmetric positive definite 2×2."),
    HandFormula(
        family=FAMILY, equation="24", section="2.3", quantity="e_linearised",
        notes_name=r"\mathbf{e}(\mathbf{x} + \Delta\mathbf{x})",
        notes=lambda: (_kernel_output(_SO3xR3, "e")
                       + _kernel_output(_SO3xR3, "J_pose")[:, 3:6] * dt_s
                       + _kernel_output(_SO3xR3, "J_point") * dX_s),
        printed_text="e(x) + JΔx",
        claim=Reading("e(x + Δx) to first order in Δx, for x = [t; X] of the reprojection residual",
                      _first_order_in_t_and_X),
        steps=(Step("line 1, e(x) + J(x + Δx − x)",
                    lambda: _kernel_output(_SO3xR3, "e") + sp.Matrix.hstack(
                        _kernel_output(_SO3xR3, "J_pose")[:, 3:6], _kernel_output(_SO3xR3, "J_point"))
                    * ((t.col_join(X) + dt_s.col_join(dX_s)) - t.col_join(X))),),
        index_note=("x = [t; X] (vectors, so x + Δx is the update), J = ∂e/∂x from the kernels, "
                    "Δx at random values; each line is the 2-vector it prints.")),
    HandFormula(
        family=FAMILY, equation="26", section="2.3", quantity="quadratic_form",
        notes_name=r"(\mathbf{e} + \mathbf{J}\Delta\mathbf{x})^T\Omega(\mathbf{e} + \mathbf{J}\Delta\mathbf{x})",
        notes=lambda: (sp.Matrix([[c_s]]) + 2 * b_s.T * dw_s + dw_s.T * H_s * dw_s),
        printed_text="c + 2bΔx + ΔxᵀHΔx",
        # the underbraces of line 1: c = eᵀΩe, b = eᵀΩJ (a row), H = JᵀΩJ
        bindings={c_s: (e_g.T * _omega() * e_g)[0, 0],
                  **dict(zip(b_s, e_g.T * _omega() * J_g)), **dict(zip(H_s, J_g.T * _omega() * J_g))},
        claim=Reading("(e + JΔx)ᵀΩ(e + JΔx) expanded (eq 25), for any J, e and symmetric Ω",
                      _quadratic_form),
        steps=(Step("line 1, eᵀΩe + 2eᵀΩJΔx + ΔxᵀJᵀΩJΔx",
                    lambda: (e_g.T * _omega() * e_g + 2 * e_g.T * _omega() * J_g * dw_s
                             + dw_s.T * J_g.T * _omega() * J_g * dw_s)),),
        index_note="A generic J (2×3), e, Δx and a random symmetric positive definite Ω (2×2)."),
    HandFormula(
        family=FAMILY, equation="33", section="3", quantity="e",
        notes_name=r"\mathbf{e}_{ij}",
        notes=lambda: p_obs - camera.pi_k(camera.pi_h(R * X + t), _INTRINSICS).xreplace(_SINGLE_FOCAL),
        claim=Reading("e = p − π(R·X + t), the kernels' residual", lambda: _kernel_output(_SO3xR3, "e")),
        printed_text="p_ij − π_k(π_h(T_i X_j)) with T_i X_j = [R·X + t; 1] (nomenclature)",
        steps=(Step("line 1, p_ij − p̂_ij with p̂_ij = π(T_i, X_j) (eq 32)",
                    lambda: p_obs - camera.project(R * X + t, _INTRINSICS).xreplace(_SINGLE_FOCAL)),
               Step("line 2, p_ij − π(T_i, X_j), the projection model of eq 32",
                    lambda: p_obs - camera.project(R * X + t, _INTRINSICS).xreplace(_SINGLE_FOCAL)))),
    HandFormula(
        family=FAMILY, equation="35", section="3", quantity="E_term",
        notes_name=r"\mathbf{e}_{ij}^\top\mathbf{e}_{ij}",
        # Each line minimises a sum over (i, j) of one term's objective; compared by one term.
        notes=lambda: ((p_obs - camera.project(R * X + t, _INTRINSICS).xreplace(_SINGLE_FOCAL)).T
                       * (p_obs - camera.project(R * X + t, _INTRINSICS).xreplace(_SINGLE_FOCAL))),
        printed_text="arg min Σ_iΣ_j (p_ij − p̂_ij)ᵀ(p_ij − p̂_ij), p̂ = π(T, X) (eq 32)",
        claim=Reading("one term ‖e_ij‖² of E (eq 34), e the kernels' residual",
                      lambda: _kernel_output(_SO3xR3, "e").T * _kernel_output(_SO3xR3, "e")),
        steps=(Step("line 1, 𝒳* = arg min E(𝒳)", None, renames="𝒳*, the minimiser of E (eq 34)"),
               Step("line 2, arg min Σ_iΣ_j ‖e_ij‖²",
                    lambda: sp.Matrix([[sum(v**2 for v in _kernel_output(_SO3xR3, "e"))]])),
               Step("line 3, arg min Σ_iΣ_j e_ijᵀe_ij",
                    lambda: _kernel_output(_SO3xR3, "e").T * _kernel_output(_SO3xR3, "e"))),
        index_note="Every line is compared by the objective of one term (i, j), a 1×1 matrix."),
    HandFormula(
        family=FAMILY, equation="38", section="3", quantity="e_linearised",
        notes_name=r"\mathbf{e}(\mathcal{X} + \Delta\mathcal{X})",
        notes=lambda: _printed_linearisation(True),
        printed_text="e(𝒳) + ∂e/∂𝒯 Δ𝒯 + ∂e/∂X ΔX",
        claim=Reading("e(𝒳 ⊕ Δ𝒳) to first order in Δ𝒳 = [Δw; Δt; ΔX], eq 43's update",
                      _first_order_residual),
        steps=(Step("line 1, e(𝒳) + JΔ𝒳 with J = ∂e/∂𝒳 = ∂e/∂[𝒯, X] (nomenclature)",
                    lambda: _printed_linearisation(False)),
               Step("line 2, e(𝒳) + J_cΔ𝒯 + J_pΔX", lambda: _printed_linearisation(True))),
        index_note="Δ𝒳 = [Δw; Δt; ΔX] at random values; each line is the 2-vector it prints."),
    HandFormula(
        family=FAMILY, equation="40", section="3", quantity="normal_equations",
        notes_name=r"\mathbf{H}\Delta\mathcal{X}^* = -\mathbf{b}",
        notes=lambda: H_s * dw_s + b_s,
        printed_text="HΔ𝒳* = −b, compared as HΔ𝒳* + b",
        # eq 26's H = JᵀΩJ with Ω = I (eq 35); b as line 1 uses it (see the misprint)
        bindings={**dict(zip(H_s, J_g.T * J_g)), **dict(zip(b_s, J_g.T * e_g))},
        misprints=(Misprint(2, "inconsistent",
                            "b is used as the column Jᵀe of line 1 (HΔ𝒳* is a column), against eq 26's "
                            "definition b = eᵀΩJ, a 1×n row (b·Δx is a scalar there)"),),
        claim=Reading("½∂/∂Δ𝒳 ‖e + JΔ𝒳‖² (eq 39's objective, one term) as a column",
                      _gradient_of_eq39),
        steps=(Step("line 1, JᵀJΔ𝒳* = −Jᵀe, compared as JᵀJΔ𝒳* + Jᵀe",
                    lambda: J_g.T * J_g * dw_s + J_g.T * e_g),),
        fix="b = JᵀΩe (the transpose of eq 26's eᵀΩJ), so that HΔ𝒳* = −b is a column equation",
        index_note="A generic J (2×3), e and Δ𝒳* at random values (the algebra does not depend "
                   "on the sizes): the normal equations are compared as functions of Δ𝒳*."),
    HandFormula(
        family=FAMILY, equation="42", section="3", quantity="state_update",
        notes_name=r"\mathcal{X} \oplus \Delta\mathcal{X}^*",
        # ⊕ as eq 43 defines it; both lines stacked as [R (row by row); t; X].
        notes=_eq43_state,
        printed_text="X ← X ⊕ ΔX* (rows 12–14), compared stacked under line 1",
        claim=Reading("the kernels' retractions: SO3xR3_LEFT on 𝒯 = (R, t), euclidean on X",
                      _retracted_state),
        steps=(Step("line 1, 𝒯 ← 𝒯 ⊕ Δ𝒯* with ⊕ of eq 43", lambda: _eq43_state()[0:12, :], rows=(0, 12)),),
        index_note="Rows 0–8: R row by row, 9–11: t, 12–14: X, after the update by random "
                   "[Δw*; Δt*], ΔX*."),
    HandFormula(
        family=FAMILY, equation="43", section="3", quantity="state_update",
        notes_name=r"\mathcal{X} \oplus \Delta\mathcal{X}^*",
        notes=_eq43_state,
        printed_text="X ⊕ ΔX* = X + ΔX* (rows 12–14), compared stacked under lines 1–3",
        claim=Reading("the kernels' retractions: SO3xR3_LEFT on (R, t), euclidean on X",
                      _retracted_state),
        steps=(Step("line 1, R ⊕ ΔR* = ΔR*R with ΔR* = exp([Δw*]×) (line 2)",
                    lambda: (lie.so3_exp(dw_s) * R).reshape(9, 1), rows=(0, 9)),
               Step("line 2, exp([Δw*]×)R", lambda: (lie.so3_exp(dw_s) * R).reshape(9, 1), rows=(0, 9)),
               Step("line 3, t ⊕ Δt* = t + Δt*", lambda: t + dt_s, rows=(9, 12))),
        index_note="Rows 0–8: R row by row, 9–11: t, 12–14: X, after the update by random "
                   "[Δw*; Δt*], ΔX*."),
    HandFormula(
        family=FAMILY, equation="44", section="3.1.1", quantity="J_pose",
        notes_name=r"\mathbf{J}_c",
        notes=lambda: _printed_residual_jacobian("d_pose", 2),
        printed_text="∂/∂𝒯 (−π_k(π_h(T_i X_j)))",
        claim=_J_POSE_READINGS[0], alternatives=_J_POSE_READINGS[1:],
        steps=(Step("line 1, ∂e/∂𝒯 = ∂/∂𝒯 (p − p̂) with p̂ = π(T, X) (eq 32)",
                    lambda: _printed_residual_jacobian("d_pose", 0)),
               Step("line 2, ∂/∂𝒯 (p − π_k(π_h(T_i X_j)))",
                    lambda: _printed_residual_jacobian("d_pose", 1)))),
    HandFormula(
        family=FAMILY, equation="45", section="3.1.1", quantity="J_pose",
        notes_name=r"\mathbf{J}_c",
        # The chain of its first line, each factor what its symbol means (eqs 46, 47, 58).
        notes=lambda: _dphat_dptilde() * _dptilde_dXc() * _jacobian(_camera_point_kernel(), "d_pose_so3xr3"),
        stated_shape=(2, 6), line=1,
        printed_text="∂p̂/∂p̃ · ∂p̃/∂X' · ∂X'/∂[w, t]",
        claim=_J_POSE_READINGS[0], alternatives=_J_POSE_READINGS[1:],
        factors=(
            Factor("∂p̂/∂p̃", (2, 3), _dphat_dptilde),
            Factor("∂p̃/∂X'", (3, 4), _dptilde_dXc),
            Factor("∂X'/∂[w, t]", (4, 6), lambda: _jacobian(_camera_point_kernel(), "d_pose_so3xr3")),
        ),
        steps=(Step("line 2, R^{2×3}·R^{3×4}·R^{4×6} = R^{2×6}", None, factor_shapes=True),)),
    HandFormula(
        family=FAMILY, equation="46", section="3.1.1", quantity="dphat_dptilde",
        notes_name=r"\partial\hat{\mathbf{p}}/\partial\tilde{\mathbf{p}}",
        notes=_eq46, stated_shape=(2, 3),
        claim=Reading("∂p̂/∂p̃ for p̂ = K̃·p̃, p̃ = [ũ, ṽ, 1]", _dphat_dptilde),
        line=3,
        steps=(Step("line 1, ∂/∂p̃ K̃p̃ with K̃ as line 3 prints it",
                    lambda: (_eq46() * _P_TILDE).jacobian(_P_TILDE)),
               Step("line 2, K̃ (as line 3 prints it)", _eq46)),
        remarks=("Its third column multiplies the constant 1 of p̃, whose row in eq 47 is zero, "
                 "so it never reaches J_c or J_p.",)),
    HandFormula(
        family=FAMILY, equation="47", section="3.1.1", quantity="dptilde_dXc",
        notes_name=r"\partial\tilde{\mathbf{p}}/\partial\mathbf{X}'",
        notes=_eq47, stated_shape=(3, 4),
        claim=Reading("∂[X'/Z', Y'/Z', 1]/∂[X', Y', Z', 1] (π_h of camera.py)", _dptilde_dXc),
        steps=(Step("line 1, ∂[ũ, ṽ, 1]/∂[X', Y', Z', 1] with ũ = X'/Z', ṽ = Y'/Z' (π_h)",
                    lambda: sp.Matrix([Xp / Zp, Yp / Zp, 1]).jacobian([Xp, Yp, Zp, _W])),)),
    HandFormula(
        family=FAMILY, equation="48", section="3.1.1", quantity="dXc_dt",
        notes_name=r"\partial\mathbf{X}'/\partial\mathbf{t}",
        notes=lambda: sp.eye(3).col_join(sp.zeros(1, 3)), stated_shape=(4, 3),
        claim=Reading("∂[R·X + t; 1]/∂t for t ← t + δt", lambda: _jacobian(_camera_point_kernel(), "d_t")),
        steps=(Step("line 1, ∂/∂[t_x, t_y, t_z] [R·X + t; 1]",
                    lambda: (R * X + t).col_join(sp.Matrix([1])).jacobian(t)),
               Step("line 2, ∂/∂[t_x, t_y, t_z] [t; 1]", lambda: t.col_join(sp.Matrix([1])).jacobian(t)),
               Step("line 3, ∂/∂[t_x, t_y, t_z] (t_x, t_y, t_z, 1)",
                    lambda: sp.Matrix([t[0], t[1], t[2], 1]).jacobian(t)))),
    HandFormula(
        family=FAMILY, equation="50", section="3.1.2", quantity="X_cam",
        notes_name=r"\mathbf{X}'",
        notes=lambda: R * (X + t),             # X_t = X + t, X' = R·X_t
        line=2, printed_text="X' = R·X_t with X_t = X + t (line 1)",
        steps=(Step("line 1, X_t = X + t", None, renames="X_t, the point X + t"),
               Step("line 3, exp([w]×)X_t with exp([w]×) = R (eq 51)", lambda: R * (X + t))),
        fix="X' = R·X + t, as eq 33 and the nomenclature define it (R·(X + t) adds R·t, not t)",
        claim=Reading("X' = R·X + t as eq 33 and the nomenclature define it", _camera_point),
        on_mismatch="inconsistent",
        contradicts="eq 33 and the nomenclature, which define X' = T·X = [R·X + t; 1]"),
    HandFormula(
        family=FAMILY, equation="52", section="3.1.2", quantity="rotation_updates",
        notes_name=r"\exp([\mathbf{w}]_\times) \leftarrow \cdots",
        notes=lambda: lie.so3_exp(w + dw_s).reshape(9, 1).col_join(
            (lie.so3_exp(dw_s) * lie.so3_exp(w)).reshape(9, 1)),
        printed_text=("[2] exp([w]×) ← exp([Δw]×)exp([w]×) (rows 9–17), compared stacked under "
                      "line 1"),
        claim=Reading("[1] w ← w + Δw then Exp, [2] SO3_LEFT on R = Exp(w) (derive/retractions.py)",
                      _rotation_updates),
        steps=(Step("line 1, [1] exp([w]×) ← exp([w + Δw]×)",
                    lambda: lie.so3_exp(w + dw_s).reshape(9, 1), rows=(0, 9)),),
        index_note="Rows 0–8: the rotation of update [1], row by row; rows 9–17: that of [2]; "
                   "Δw at random values."),
    HandFormula(
        family=FAMILY, equation="53", section="3.1.2", quantity="exp_first_order",
        notes_name=r"\exp([\Delta\mathbf{w}]_\times)\exp([\mathbf{w}]_\times)"
                   r"\approx\exp([\mathbf{w}+\mathbf{J}_l^{-1}\Delta\mathbf{w}]_\times)",
        # Right-hand sides as printed; both lines stacked as one 6×3 matrix.
        notes=lambda: _first_order(w + J_l_inv * dw, sp.eye(3)).col_join(
            _first_order(J_l * dw, lie.so3_exp(w))),
        line=2, printed_text=("exp([w + Δw]×) = exp([J_lΔw]×)exp([w]×) (rows 3–5), compared stacked under "
                              "line 1"),
        steps=(Step("line 1, exp([Δw]×)exp([w]×) = exp([w + J_l⁻¹Δw]×)",
                    lambda: _first_order(w + J_l_inv * dw, sp.eye(3)), rows=(0, 3)),),
        claim=Reading(
            "the first-order terms of the left-hand sides Exp(Δw)·Exp(w) and Exp(w + Δw)",
            lambda: _first_order(dw, lie.so3_exp(w)).col_join(
                _first_order(w + dw, sp.eye(3)))),
        index_note=("Each line is compared to first order in Δw: a side M(Δw) is written "
                    "Exp(D·Δw)·M(0) and the 3×3 matrices D are compared; rows 0–2 are line 1, "
                    "rows 3–5 line 2, column k is Δw_k."),
        remarks=("J_l is the standard left Jacobian the notes cite (Visual SLAM Introduction ch. 4).",)),
    HandFormula(
        family=FAMILY, equation="54", section="3.1.2", quantity="dRXt_dw",
        notes_name=r"\partial\mathbf{R}\mathbf{X}_t/\partial\mathbf{w}",
        notes=lambda: -lie.hat(X_c) * J_l,
        bindings={**{r: e for r, e in zip(R, lie.so3_exp(w))}},     # R = exp([w]×), eq 51
        claim=Reading("∂(Exp(w)·X_t)/∂w for w ← w + δw, X' = R·X_t (eq 50)",
                      lambda: _jacobian(_rotvec_point_kernel(), "d_w"), bindings=_X_PRIME_EQ50),
        alternatives=(Reading("∂(Exp(w)·X_t)/∂w with X' = R·X + t as eq 33 defines it",
                              lambda: _jacobian(_rotvec_point_kernel(), "d_w"),
                              convention="eq 33's X'"),),
        steps=(
            # exp([J_l Δw]×)·(…): the first factor is a rotation curve, the rest is free of Δw.
            Step("line 2 as printed, (exp([w]×)X_t − exp([w]×)X_t) in one parenthesis",
                 lambda: _limit_jacobian_exp(J_l * dw, lie.so3_exp(w) * X_t - lie.so3_exp(w) * X_t),
                 fix_label="the parenthesis closed after the first exp([w]×)X_t",
                 fix=lambda: _limit_jacobian_exp(J_l * dw, lie.so3_exp(w) * X_t)),
            Step("line 1, (exp([w + Δw]×)X_t − exp([w]×)X_t)/Δw",
                 lambda: (lie.so3_exp(w + dw) * X_t).jacobian(dw).xreplace(_ZERO_DW)),
            Step("line 3 as printed, (I + [J_lΔw]×)(exp([w]×)X_t − exp([w]×)X_t) in one parenthesis",
                 lambda: _limit_jacobian((sp.eye(3) + lie.hat(J_l * dw)) * (R * X_t - R * X_t)),
                 fix_label="the parenthesis closed after the first exp([w]×)X_t",
                 fix=lambda: _limit_jacobian((sp.eye(3) + lie.hat(J_l * dw)) * R * X_t - R * X_t)),
            Step("line 4, [J_lΔw]×R X_t/Δw", lambda: _limit_jacobian(lie.hat(J_l * dw) * R * X_t)),
            Step("line 5, −[R X_t]×J_lΔw/Δw", lambda: _limit_jacobian(-lie.hat(R * X_t) * J_l * dw)),
            Step("line 6, −[R X_t]× J_l", lambda: -lie.hat(R * X_t) * J_l),
        )),
    HandFormula(
        family=FAMILY, equation="57", section="3.1.2", quantity="dRXt_ddw",
        notes_name=r"\partial\mathbf{R}\mathbf{X}_t/\partial\Delta\mathbf{w}",
        notes=lambda: -lie.hat(X_c),
        claim=Reading("∂(R·X_t)/∂Δw for R ← Exp(Δw)·R, X' = R·X_t (eq 50)",
                      lambda: _jacobian(_rotated_point_kernel(), "d_R"), bindings=_X_PRIME_EQ50),
        alternatives=(Reading("∂(R·X_t)/∂Δw with X' = R·X + t as eq 33 defines it",
                              lambda: _jacobian(_rotated_point_kernel(), "d_R"),
                              convention="eq 33's X'"),),
        steps=(
            # The notes write exp([w]×) for R here (eq 51).
            Step("line 2, (I + [Δw]×)exp([w]×)X_t − exp([w]×)X_t",
                 lambda: _limit_jacobian((sp.eye(3) + lie.hat(dw)) * R * X_t - R * X_t)),
            Step("line 5, −[R X_t]×", lambda: -lie.hat(R * X_t)),
            Step("line 1, (exp([Δw]×)exp([w]×)X_t − exp([w]×)X_t)/Δw",
                 lambda: _limit_jacobian_exp(dw, R * X_t)),
            Step("line 3, [Δw]×R X_t/Δw", lambda: _limit_jacobian(lie.hat(dw) * R * X_t)),
            Step("line 4, −[R X_t]×Δw/Δw", lambda: _limit_jacobian(-lie.hat(R * X_t) * dw)),
        )),
    HandFormula(
        family=FAMILY, equation="59", section="3.1.2", quantity="dXc_dpose",
        notes_name=r"\partial\mathbf{X}'/\partial[\Delta\mathbf{w},\mathbf{t}]",
        notes=_eq59, stated_shape=(4, 6),
        claim=Reading("∂[R·X + t; 1]/∂[δw; δt] for eq 43's update (eq 58)",
                      lambda: _jacobian(_camera_point_kernel(), "d_pose_so3xr3")),
        alternatives=(
            Reading("∂[R·X + t; 1]/∂δξ for the SE(3) left perturbation T ← Exp(δξ)·T, "
                    "which also rotates t",
                    lambda: _jacobian(_camera_point_kernel(), "d_pose_se3"), convention="perturbation"),
            Reading("∂[R·(X + t); 1]/∂[δw; δt], eq 50's point model, eq 43's update",
                    lambda: _jacobian(_eq50_point_kernel(), "d_pose_so3xr3"),
                    convention="eq 50's point model"),
        )),
    HandFormula(
        family=FAMILY, equation="60", section="3.1.2", quantity="J_pose",
        notes_name=r"\mathbf{J}_c",
        notes=_eq60, stated_shape=(2, 6),
        claim=_J_POSE_READINGS[0], alternatives=_J_POSE_READINGS[1:],
        interpretations=(Interpretation(
            y_lower, Yp, "entry [1,0] prints a lowercase y', which the notes never define"),),
        remarks=("In normalised coordinates x = X'/Z', y = Y'/Z' the two entries are f(1 + x²) and "
                 "−f(1 + y²); the print looks like that form with the 1 put over Z'² as well.",),
        steps=(
            Step("line 1 as printed, ∂p̃/∂p̃ (= I₃) · ∂p̃/∂X' · ∂X'/∂[Δw, t]",
                 lambda: sp.eye(3) * _eq47() * _eq59(),
                 fix_label="∂p̂/∂p̃ (eq 46) as the first factor",
                 fix=lambda: _eq46() * _eq47() * _eq59()),
            Step("line 2, the product of eqs 46, 47 and 59", lambda: _eq46() * _eq47() * _eq59()),
        )),
    HandFormula(
        family=FAMILY, equation="61", section="3.2", quantity="J_point",
        notes_name=r"\mathbf{J}_p",
        notes=lambda: _printed_residual_jacobian("d_X", 2),
        printed_text="∂/∂X (−π_k(π_h(T_i X_j)))",
        claim=_J_POINT_STATED, alternatives=(_J_POINT_SIGN,),
        steps=(Step("line 1, ∂e/∂X = ∂/∂X (p − p̂) with p̂ = π(T, X) (eq 32)",
                    lambda: _printed_residual_jacobian("d_X", 0)),
               Step("line 2, ∂/∂X (p − π_k(π_h(T_i X_j)))",
                    lambda: _printed_residual_jacobian("d_X", 1)))),
    HandFormula(
        family=FAMILY, equation="62", section="3.2", quantity="J_point",
        notes_name=r"\mathbf{J}_p",
        # Eq 62 prints only the chain and its shapes; its factors are eqs 46, 47 and 63.
        notes=lambda: _eq46() * _eq47() * _eq63(), stated_shape=(2, 4),
        claim=_J_POINT_STATED, alternatives=(_J_POINT_SIGN, _J_POINT_HOMOGENEOUS),
        factors=(
            Factor("∂p̂/∂p̃", (2, 3), _dphat_dptilde),
            Factor("∂p̃/∂X'", (3, 4), _dptilde_dXc),
            Factor("∂X'/∂X", (4, 4), lambda: _jacobian(_camera_point_kernel(), "d_X")),
        ),
        line=1, steps=(Step("line 2, R^{2×3}·R^{3×4}·R^{4×4} = R^{2×4}", None, factor_shapes=True),),
        remarks=("The chain's first factor is printed ∂p̂/∂p (so is the sentence after it), "
                 "meaning ∂p̂/∂p̃.",)),
    HandFormula(
        family=FAMILY, equation="63", section="3.2", quantity="dXc_dX",
        notes_name=r"\partial\mathbf{X}'/\partial\mathbf{X}",
        notes=_eq63,
        claim=Reading("∂[R·X + t; 1]/∂X for X ← X + δX", lambda: _jacobian(_camera_point_kernel(), "d_X")),
        steps=(Step("line 1, ∂/∂X [R·X + t; 1]", lambda: (R * X + t).col_join(sp.Matrix([1])).jacobian(X)),)),
    HandFormula(
        family=FAMILY, equation="64", section="3.2", quantity="J_point",
        notes_name=r"\mathbf{J}_p",
        notes=lambda: _eq64_left() * _eq63(), stated_shape=(2, 4),
        claim=_J_POINT_STATED, alternatives=(_J_POINT_SIGN, _J_POINT_HOMOGENEOUS),
        steps=(Step("line 1, the product of eqs 46, 47 and 63", lambda: _eq46() * _eq47() * _eq63()),),
        remarks=("The text after it says J_p's last column is always 0; that zero column belongs "
                 "to the 2×4 left factor K̃·∂p̃/∂X', not to J_p.",)),
    HandFormula(
        family=FAMILY, equation="65", section="3.2", quantity="J_point",
        notes_name=r"\mathbf{J}_p",
        notes=_eq65, stated_shape=(2, 3),
        claim=_J_POINT_STATED, alternatives=(_J_POINT_SIGN,)),
)


# --- what the symbols mean, and valid sample points ------------------------------------
def _bindings() -> dict:
    kernel = _reprojection_kernel(_SO3xR3)
    X_rot = kernel.expand_intermediates(_let_symbols("X_rot", 3))
    return {
        **dict(zip(X_c, _camera_point())),     # eq 33; eqs 54/57 rebind X' to eq 50's
        **dict(zip(RX, X_rot)),
        **dict(zip(RX_t, R * X_t)),
        **dict(zip(X_t, X + t)),               # eq 50, first line
        **dict(zip(J_l, lie.so3_left_jacobian(w))),
        **dict(zip(J_l_inv, lie.so3_left_jacobian_inverse(w))),
    }


def sample(rng: np.random.Generator, n: int) -> dict[sp.Symbol, np.ndarray]:
    """n valid points: proper rotations, Z' ∈ [0.5, 5] in front of the camera, f > 0.

    The camera-frame point is drawn first and X = Rᵀ(X' − t), so Z' > 0 by construction.
    Rotation angles are in [0.2, 3] rad (see notes.lambdify_closed_form).
    """
    exp = numeric_so3_exp()
    rot = random_rotation_vectors(rng, n, 0.2, 3.0)
    Rn = np.stack([np.asarray(exp(*v), dtype=float) for v in rot])
    depth = rng.uniform(0.5, 5.0, size=n)
    Xc = np.stack([depth * rng.uniform(-1, 1, size=n), depth * rng.uniform(-1, 1, size=n), depth], axis=1)
    tn = rng.normal(scale=2.0, size=(n, 3))
    Xn = np.einsum("nji,nj->ni", Rn, Xc - tn)
    wn = random_rotation_vectors(rng, n, 0.2, 3.0)
    values = {f: rng.uniform(200, 1000, size=n), c_x: rng.uniform(200, 400, size=n),
              c_y: rng.uniform(150, 300, size=n)}
    for i in range(3):
        values[t[i]], values[X[i]], values[w[i]] = tn[:, i], Xn[:, i], wn[:, i]
        for j in range(3):
            values[R[i, j]] = Rn[:, i, j]
    # Drawn last, so that adding them changed no earlier draw: observed pixels, increments.
    for symbol in list(p_obs):
        values[symbol] = rng.uniform(0, 640, size=n)
    for symbol in list(dw_s) + list(dt_s) + list(dX_s):
        values[symbol] = rng.uniform(-0.5, 0.5, size=n)
    for symbol in list(e_g) + list(J_g):
        values[symbol] = rng.normal(size=n)
    # Ω = LLᵀ + I/2 with a random lower-triangular L: symmetric positive definite.
    l00, l10, l11 = rng.normal(size=(3, n))
    values[omega_s[0]], values[omega_s[1]], values[omega_s[2]] = l00**2 + 0.5, l00 * l10, l10**2 + l11**2 + 0.5
    return values


CONTEXT = NotesContext(
    bindings=functools.cache(_bindings),
    sample=sample,
    latex_names={
        **{s: s.name for s in (Xp, Yp, Zp, y_lower)},
        c_x: "c_x", c_y: "c_y",
        **{s: rf"(\mathbf{{R}}\mathbf{{X}})_{a}" for s, a in zip(RX, "xyz")},
        **{s: rf"(\mathbf{{R}}\mathbf{{X}}_t)_{a}" for s, a in zip(RX_t, "xyz")},
        **{s: rf"X_{{t,{i}}}" for i, s in enumerate(X_t)},
    },
)

# --- misstatements outside the numbered equations ------------------------------------
PROSE = (
    Prose("k-tilde-shape", "3",
          "K̃ = [[f, 0, c_x], [0, f, c_y], [0, 0, 1]]: omitting the last row of the intrinsic "
          "parameters for projection from P² → R²",
          "the matrix printed keeps the last row it says it omits: it is K itself (3×3), while "
          "K̃ must be 2×3 to map p̃ ∈ P² to a pixel in R² (eq 46 and §4's nomenclature print it "
          "2×3)",
          "K̃ = [[f, 0, c_x], [0, f, c_y]] (2×3)"),
    Prose("w-angular-velocity", "3",
          "w = [w_x w_y w_z]ᵀ: angular velocity (also §3.1.2: \"w ∈ R³ denotes the angular "
          "velocity vector\", and exp([w]×) converts it to R)",
          "w is the rotation vector (axis times angle) whose exponential is R = exp([w]×) (eq 51); "
          "an angular velocity is a rate (rad/s) and has no exponential that is a rotation",
          "w: rotation vector (axis-angle), R = exp([w]×)"),
    Prose("jp-zero-column", "3.2",
          "Typically, the last column of J_p is always 0, so it is often omitted and represented "
          "in non-homogeneous form",
          "J_p = ∂e/∂X is 2×3 (eq 64, derived); the zero column belongs to the 2×4 left factor "
          "K̃·∂p̃/∂X', whose fourth column multiplies the homogeneous 1 of X'",
          "the last column of K̃·∂p̃/∂X' (2×4) is 0; J_p itself is 2×3"),
    Prose("argmin-over-the-minimiser", "3",
          "𝒳* = arg min_{𝒳*} E(𝒳) (eqs 35, 36 and 39: every arg min is taken over 𝒳*)",
          "arg min ranges over the variable of the objective, 𝒳; 𝒳* is its result. Written under "
          "arg min, the minimiser is both the bound variable and the value, and E(𝒳) does not depend on "
          "𝒳* at all",
          "𝒳* = arg min_𝒳 E(𝒳) (and arg min over 𝒳 in eqs 36, 39)"),
)
