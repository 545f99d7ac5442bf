"""The notes' hand formulas of §4 (photometric error, SE(3) pose Jacobian) and of
§8.2–8.3 (Jacobians of the camera intrinsics and of the inverse depth), transcribed
as printed.

Symbols are the notes'. §4 writes a single focal length f (the audit substitutes
fx = fy = f there, the back-projection included); §8.2 states fx ≠ fy and keeps
them apart. The host pixel is p1 = [u_1, v_1] with inverse depth ρ = 1/Z (Z: the
depth in the host camera, §8.3), the host point X̃ = [X, Y, Z] = Z·K⁻¹·[u_1, v_1, 1],
the relative pose (R, t) with the 1-based entries r_ij of R and t = [t_x, t_y, t_z],
the target-frame point X' = [X', Y', Z'] = R·X̃ + t, ũ_2 = X'/Z', ṽ_2 = Y'/Z',
ρ' = 1/Z' and the target image gradient [∇I_u, ∇I_v] at p2.

Every reference is derived by derive/kernel.py from derive/errors/photometric.py's
kernels (HostToTargetWarp for p2 and its Jacobians, PhotometricError for those of
e = I1 − I2) or from small helper kernels built on the same residual (X', p̃2), on
lie.py (the SE(3) exponential) and on camera.py (π_h, π_k). Nothing expected is typed
in.

Conventions the readings name (see DESIGN.md):
* stated — e = I1(p1) − I2(p2) (eq 68), so ∂e = −∇I2·∂p2; the pose is updated by the
  SE(3) left perturbation T ← Exp(δξ)·T (eqs 77, 89 [2], 93), δξ = [δω; δv];
  c ← c + δc, ρ ← ρ + δρ;
* sign — the chains of eqs 80, 96, 188 and 197 start with +∂I/∂p2: the Jacobian of
  +I2(p2), i.e. −∂e.
"""

from __future__ import annotations

import functools

import numpy as np
import sympy as sp

from .. import camera, lie
from ..errors import photometric as kernels
from ..chain_rule import tangent_map
from ..kernel import DerivedKernel, Input, JacobianSpec, KernelSpec, derive, sampled_function
from ..retractions import SE3_LEFT, euclidean
from ..series import series_functions_in
from . import (Factor, HandFormula, Interpretation, LazyBindings, Misprint, NotesContext, Prose, Reading,
               Step, numeric_so3_exp, random_rotation_vectors)

FAMILY = "photometric"
SECTION = "4"

# --- the notes' symbols ------------------------------------------------------------
f, f_x, f_y, c_x, c_y = sp.symbols("f f_x f_y c_x c_y", real=True)
u_1, v_1 = sp.symbols("u_1 v_1", real=True)
rho = sp.Symbol("ρ", real=True)                  # inverse host depth (§8.3)
rho_p = sp.Symbol("ρ'", real=True)               # 1/Z' (eq 198)
X_h, Y_h, Z = sp.symbols("X Y Z", real=True)     # host point X̃ = [X, Y, Z]; Z = 1/ρ
Xp, Yp, Zp = sp.symbols("X' Y' Z'", real=True)   # target-frame point
u_2t, v_2t = sp.symbols("ũ_2 ṽ_2", real=True)    # X'/Z', Y'/Z'
g_u, g_v = sp.symbols("∇I_u ∇I_v", real=True)    # target image gradient at p2
r = sp.Matrix(3, 3, lambda i, j: sp.Symbol(f"r_{i + 1}{j + 1}", real=True))
t = sp.Matrix(sp.symbols("t_x t_y t_z", real=True))
w = lie.vector_symbols("w", 3)                   # a twist ξ = [w; v] (eq 94)
v = lie.vector_symbols("v", 3)
dxi = lie.vector_symbols("dxi", 6)               # Δξ = [Δw; Δv] (eq 92)
# Eqs 199, 200 print K⁻¹X̃ where only the homogeneous host pixel fits (see below).
X_tilde_printed = sp.Matrix(sp.symbols("X̃_0 X̃_1 X̃_2", real=True))
# The notes' names for the partials of ũ_2, ṽ_2 (eqs 191, 192, 196), in c order.
_C_NAMES = ("f_x", "f_y", "c_x", "c_y")
du = sp.Matrix([[sp.Symbol(f"∂ũ_2/∂{n}", real=True) for n in _C_NAMES]])
dv = sp.Matrix([[sp.Symbol(f"∂ṽ_2/∂{n}", real=True) for n in _C_NAMES]])

I1_s, I2_s = sp.symbols("I1 I2", real=True)      # I1(p1), I2(p2): the kernels' inputs I1, I2
dxi_s = lie.vector_symbols("dxis", 6)            # an increment Δξ* = [Δw*; Δv*] (sampled)
# A generic residual (scalar, as e is here) and 1×3 Jacobian for eq 75's normal equations,
# and the printed H, b of its second line.
e_g = sp.Symbol("e_g", real=True)
J_g = lie.matrix_symbols("J_g", 1, 3)
H_s = lie.matrix_symbols("H", 3, 3)
b_s = lie.vector_symbols("b", 3)
X_c = sp.Matrix([Xp, Yp, Zp])
X_host = sp.Matrix([X_h, Y_h, Z])
p1_h = sp.Matrix([u_1, v_1, 1])                  # p1 where the notes multiply it by K⁻¹
grad = sp.Matrix([[g_u, g_v]])
_ZERO_DXI = {d: 0 for d in dxi}

# Where §4 writes f: fx = fy = f everywhere (projection and back-projection).
_SINGLE_FOCAL = {f_y: f_x}
_TO_SINGLE_F = {f_x: f, f_y: f}


# --- the kernels and helper derivations ------------------------------------------------
def _kernel_named(name: str) -> KernelSpec:
    return next(k for k in kernels.KERNELS if k.name == name)


_IN_R = Input("R", "rotation", (3, 3), "")
_IN_T = Input("t", "vector", (3,), "")
_IN_P1 = Input("p1", "vector", (2,), "")
_IN_RHO = Input("rho", "scalar", (), "")
_IN_K = Input("intrinsics", "intrinsics", (4,), "")
_IN_I1 = Input("I1", "scalar", (), "")
_IN_G1 = Input("grad_I1", "vector", (2,), "")
_IN_I2 = Input("I2", "scalar", (), "")
_IN_G2 = Input("grad_I2", "vector", (2,), "")
_IN_P = Input("p", "vector", (2,), "")
_WARP_INPUTS = (_IN_R, _IN_T, _IN_P1, _IN_RHO, _IN_K)

_J_SE3 = JacobianSpec("d_pose", ("R", "t"), SE3_LEFT, "T ← Exp(δξ)·T")
_J_RHO = JacobianSpec("d_rho", ("rho",), euclidean(1), "ρ ← ρ + δρ")
_J_K = JacobianSpec("d_K", ("intrinsics",), euclidean(4), "c ← c + δc")


def _helper_kernel(name, inputs, residual, jacobians) -> KernelSpec:
    return KernelSpec(
        name=name, family=FAMILY, summary="audit reference", conventions="", section=SECTION,
        equations=(), inputs=inputs, residual=residual, residual_name="y", jacobians=jacobians)


def _let_symbols(name: str, n: int) -> sp.Matrix:
    """The symbols kernel.let gives a named vector intermediate."""
    return sp.Matrix([sp.Symbol(f"_{name}{i}", real=True) for i in range(n)])


def _target_point(R, t, p1, rho, intrinsics) -> sp.Matrix:
    """ρ·X' as the warp kernel defines it (its intermediate X_s), by calling the kernel."""
    kernels.warp(R, t, p1, rho, intrinsics)
    return _let_symbols("X_s", 3)


@functools.cache
def _derived(name: str) -> DerivedKernel:
    """A kernel of derive/errors/photometric.py, or one of the helpers below."""
    helpers = {
        # [X'; 1] = [R·Z·K⁻¹·[p1; 1] + t; 1], with the warp's own intermediates.
        "TargetPointH": lambda: _helper_kernel(
            "TargetPointH", _WARP_INPUTS,
            lambda R, t, p1, rho, intrinsics: (_target_point(R, t, p1, rho, intrinsics) / rho[0]
                                               ).col_join(sp.Matrix([1])),
            (_J_SE3, _J_RHO, _J_K)),
        # p̃2 = [ũ_2, ṽ_2, 1] = [π_h(X'); 1].
        "NormalisedTarget": lambda: _helper_kernel(
            "NormalisedTarget", _WARP_INPUTS,
            lambda R, t, p1, rho, intrinsics: camera.pi_h(
                _target_point(R, t, p1, rho, intrinsics)).col_join(sp.Matrix([1])),
            (_J_K,)),
        # I2 known by its value and gradient at p: ∂I2/∂p.
        "ImageAtPixel": lambda: _helper_kernel(
            "ImageAtPixel", (_IN_P, _IN_I2, _IN_G2),
            lambda p, I2, grad_I2: sp.Matrix([sampled_function("I2_at", I2[0], list(grad_I2))(p[0], p[1])]),
            (JacobianSpec("d_p", ("p",), euclidean(2), "p ← p + δp"),)),
        # Eq 79, last line as printed: −I2(π_k(π_h(X'))), X' = T·X.
        "Eq79Line4": lambda: _helper_kernel(
            "Eq79Line4", _WARP_INPUTS + (_IN_I2, _IN_G2), _eq79_line4, (_J_SE3,)),
        # Eq 79, second line: I1(π_k(π_h(X))) − I2(π_k(π_h(T·X))).
        "Eq79Line2": lambda: _helper_kernel(
            "Eq79Line2", _WARP_INPUTS + (_IN_I1, _IN_G1, _IN_I2, _IN_G2), _eq79_line2, (_J_SE3,)),
    }
    spec = helpers[name]() if name in helpers else _kernel_named(name)
    return derive(spec)


def _host_point(p1, rho, intrinsics) -> sp.Matrix:
    return camera.unproject(p1, intrinsics) / rho[0]


def _eq79_line4(R, t, p1, rho, intrinsics, I2, grad_I2):
    """X' = T·X as the warp's intermediate ρ·X' divided by ρ (so the Jacobian comes out in X')."""
    I2_at = sampled_function("I2_at", I2[0], list(grad_I2))
    p2 = camera.project(_target_point(R, t, p1, rho, intrinsics) / rho[0], intrinsics)
    return sp.Matrix([-I2_at(p2[0], p2[1])])


def _eq79_line2(R, t, p1, rho, intrinsics, I1, grad_I1, I2, grad_I2):
    I1_at = sampled_function("I1_at", I1[0], list(grad_I1))
    I2_at = sampled_function("I2_at", I2[0], list(grad_I2))
    q1 = camera.project(_host_point(p1, rho, intrinsics), intrinsics)
    q2 = camera.project(_target_point(R, t, p1, rho, intrinsics) / rho[0], intrinsics)
    return sp.Matrix([I1_at(q1[0], q1[1]) - I2_at(q2[0], q2[1])])


_R_K = lie.matrix_symbols("R", 3, 3)
_T_K = lie.vector_symbols("t", 3)
_K_K = lie.vector_symbols("intrinsics", 4)
_TO_NOTES = {
    **{_R_K[i, j]: r[i, j] for i in range(3) for j in range(3)},
    **dict(zip(_T_K, t)),
    **dict(zip(_K_K, (f_x, f_y, c_x, c_y))),
    sp.Symbol("p10", real=True): u_1, sp.Symbol("p11", real=True): v_1,
    sp.Symbol("rho", real=True): rho,
    sp.Symbol("grad_I20", real=True): g_u, sp.Symbol("grad_I21", real=True): g_v,
}
# The warp's intermediate X_s is ρ·X' (π is scale invariant, see errors/photometric.py):
# shown as ρ·X' (§4, §8.3) or, as §8.2 writes its results, ρ·Z'·[ũ_2, ṽ_2, 1].
_X_S = _let_symbols("X_s", 3)
_DISPLAYS = {
    "point": {s: rho * x for s, x in zip(_X_S, X_c)},
    "normalised": {s: rho * Zp * x for s, x in zip(_X_S, (u_2t, v_2t, 1))},
    "expanded": {},
}
_DISPLAYS["host_depth"] = _DISPLAYS["normalised"]      # … and 1/ρ as Z, as §8.2 writes Z/Z'



def _in_notes_symbols(kernel: DerivedKernel, M: sp.Matrix, display: str = "point") -> sp.Matrix:
    """A kernel output in the notes' symbols: X_s displayed (or expanded), r_ij, f_x, …"""
    shown = _DISPLAYS[display]
    M = kernel.expand_intermediates(M.xreplace(shown)).xreplace(shown)
    return M.xreplace(_TO_NOTES)


def _output(name: str, output: str, sign: int = 1, single_f: bool = False, rows=None,
            display: str = "point") -> sp.Matrix:
    kernel = _derived(name)
    M = dict(kernel.outputs())[output]
    if rows is not None:
        M = M[rows, :]
    M = sign * _in_notes_symbols(kernel, M, display)
    if display == "host_depth":
        M = M.xreplace({rho: 1 / Z})
    return M.xreplace(_TO_SINGLE_F) if single_f else M


# --- references for the factors -------------------------------------------------------
def _dp2_dptilde(single_f: bool) -> sp.Matrix:
    """∂p2/∂p̃2 for p2 = K̃·p̃2, the linear (homogeneous) form of camera.pi_k."""
    p_tilde = lie.vector_symbols("ptilde", 3)
    K_tilde = camera.intrinsics_matrix(_K_K)[0:2, :]
    on_plane = (K_tilde * p_tilde).xreplace({p_tilde[2]: 1})
    if (on_plane - camera.pi_k(p_tilde[0:2, 0], _K_K)).expand() != sp.zeros(2, 1):
        raise AssertionError("K̃·[ũ; ṽ; 1] no longer agrees with camera.pi_k")
    M = (K_tilde * p_tilde).jacobian(p_tilde).xreplace(_TO_NOTES)
    return M.xreplace(_TO_SINGLE_F) if single_f else M


def _dptilde_dXc() -> sp.Matrix:
    """∂[π_h(X'); 1]/∂[X', Y', Z', W] (W: the homogeneous coordinate, = 1)."""
    W = sp.Symbol("W", real=True)
    return camera.pi_h(X_c).col_join(sp.Matrix([1])).jacobian(list(X_c) + [W])


def _image_gradient() -> sp.Matrix:
    return _output("ImageAtPixel", "d_p")


def _dXc_dxi() -> sp.Matrix:
    return _output("TargetPointH", "d_pose")


def _se3_exp_terms(order: int = 3) -> sp.Matrix:
    """The Taylor terms of order 0…order of lie.py's SE(3) exponential at ξ = [w; v],
    stacked (4·(order+1)) × 4: Exp(s·ξ) = Σ_k s^k·T_k, the retraction SE3_LEFT applied
    to the identity, each SO(3) coefficient replaced by its exact Taylor polynomial."""
    s = sp.Symbol("_s", real=True)
    E, tr = SE3_LEFT.apply([sp.eye(3), sp.zeros(3, 1)], (s * w).col_join(s * v))
    T = E.row_join(tr).col_join(sp.Matrix([[0, 0, 0, 1]]))
    polys = {app: sum(c * app.args[0] ** k for k, c in enumerate(type(app).taylor()[: order // 2 + 1]))
             for app in series_functions_in(list(T))}
    T = T.xreplace(polys).applyfunc(sp.expand)
    return sp.Matrix.vstack(*[T.applyfunc(lambda e: e.coeff(s, k)) for k in range(order + 1)])


# --- the printed matrices reused across equations ----------------------------------------
def _pi_h(X: sp.Matrix) -> sp.Matrix:
    """π_h of the notes: [X, Y, Z] ↦ [X/Z, Y/Z, 1]."""
    return sp.Matrix([X[0] / X[2], X[1] / X[2], 1])


def _K_tilde(fx, fy) -> sp.Matrix:
    return sp.Matrix([[fx, 0, c_x], [0, fy, c_y]])


def _K_inv() -> sp.Matrix:
    """K⁻¹ as §8.2's nomenclature prints it."""
    return sp.Matrix([[1 / f_x, 0, -c_x / f_x], [0, 1 / f_y, -c_y / f_y], [0, 0, 1]])


def _eq83() -> sp.Matrix:
    return sp.Matrix([[1 / Zp, 0, -Xp / Zp**2, 0],
                      [0, 1 / Zp, -Yp / Zp**2, 0],
                      [0, 0, 0, 0]])


def _hat4(xi: sp.Matrix) -> sp.Matrix:
    """[ξ]× as the nomenclature of §4 prints it: [[w]× v; 0ᵀ 0]."""
    return lie.hat(xi[0:3, 0]).row_join(xi[3:6, 0]).col_join(sp.zeros(1, 4))


def _eq92() -> sp.Matrix:
    return (-lie.hat(X_c)).row_join(sp.eye(3)).col_join(sp.zeros(1, 6))


def _eq96_matrix() -> sp.Matrix:
    """The 2×6 matrix the gradient multiplies in eq 96's last line."""
    return sp.Matrix([
        [-f * Xp * Yp / Zp**2, f * (1 + Xp**2) / Zp**2, -f * Yp / Zp, f / Zp, 0, -f * Xp / Zp**2],
        [-f * (1 + Yp**2) / Zp**2, f * Xp * Yp / Zp**2, f * Xp / Zp, 0, f / Zp, -f * Yp / Zp**2],
    ])


def _eq94_line1() -> sp.Matrix:
    W = lie.hat(w)
    terms = [sp.eye(4), W.row_join(v), (W * W).row_join(W * v) / sp.factorial(2),
             (W * W * W).row_join(W * W * v) / sp.factorial(3)]
    return sp.Matrix.vstack(*[T.col_join(sp.zeros(1, 4)) if T.shape == (3, 4) else T for T in terms])


def _eq94_line2() -> sp.Matrix:
    H = _hat4(w.col_join(v))
    return sp.Matrix.vstack(*[H**k / sp.factorial(k) for k in range(4)])


def _limit_jacobian(numerator: sp.Matrix) -> sp.Matrix:
    """lim_{Δξ→0} N(Δξ)/Δξ as the notes write it: the Jacobian of N at Δξ = 0."""
    return numerator.jacobian(dxi).xreplace(_ZERO_DXI).applyfunc(lambda e: sp.sympify(e).doit())


def _eq92_line1() -> sp.Matrix:
    """lim (exp([Δξ]×)·X' − X')/Δξ, exp the SE(3) exponential: the derivative at Δξ = 0 of
    Exp(Δξ)·[X'; 1], through chain_rule.tangent_map of SE3_LEFT at T = I (rows: the entries of
    Exp(Δξ)'s rotation, row-major, then its translation)."""
    d_rotation, d_translation = tangent_map(SE3_LEFT, [sp.eye(3), sp.zeros(3, 1)])
    J = sp.Matrix(d_translation)
    for i in range(3):
        for j in range(3):
            J[i, :] += X_c[j] * d_rotation[3 * i + j, :]
    return J.col_join(sp.zeros(1, 6))


def _p_tilde_rows() -> sp.Matrix:
    """[r_11 f_x⁻¹(u_1 − c_x) + r_12 f_y⁻¹(v_1 − c_y) + r_13; …] (eq 193, last lines)."""
    a, b = (u_1 - c_x) / f_x, (v_1 - c_y) / f_y
    return sp.Matrix([r[i, 0] * a + r[i, 1] * b + r[i, 2] for i in range(3)])


def _eq194() -> sp.Matrix:
    a, b = (u_1 - c_x) / f_x, (v_1 - c_y) / f_y
    den = r[2, 0] * a + r[2, 1] * b + r[2, 2] + t[2] / Zp
    return sp.Matrix([(r[0, 0] * a + r[0, 1] * b + r[0, 2] + t[0] / Zp) / den,
                      (r[1, 0] * a + r[1, 1] * b + r[1, 2] + t[1] / Zp) / den,
                      1])


def _eq195() -> sp.Matrix:
    k = Z / Zp
    rows = []
    for p, i in ((u_2t, 0), (v_2t, 1)):
        rows.append([k * (r[2, 0] * p - r[i, 0]) * f_x**-2 * (u_1 - c_x),
                     k * (r[2, 1] * p - r[i, 1]) * f_y**-2 * (v_1 - c_y),
                     k * (r[2, 0] * p - r[i, 0]) * f_x**-1,
                     k * (r[2, 1] * p - r[i, 1]) * f_y**-1])
    return sp.Matrix(rows)


def _eq191() -> sp.Matrix:
    return sp.Matrix([
        [u_2t + f_x * du[0], f_x * du[1], f_x * du[2] + 1, f_x * du[3]],
        [f_y * dv[0], v_2t + f_y * dv[1], f_y * dv[2] + 1, f_y * dv[3]],
    ])


_P_TILDE2 = lie.vector_symbols("_ptilde2_", 3)   # p̃2 = [ũ_2, ṽ_2, 1], differentiated entrywise
_W = sp.Symbol("W", real=True)                  # the homogeneous coordinate of X' (= 1)


def _dptilde_dXc_printed() -> sp.Matrix:
    """∂[ũ_2, ṽ_2, 1]/∂[X', Y', Z', 1] with ũ_2 = X'/Z', ṽ_2 = Y'/Z' written out."""
    return sp.Matrix([Xp / Zp, Yp / Zp, 1]).jacobian([Xp, Yp, Zp, _W])


def _eq191_line2() -> sp.Matrix:
    """∂/∂c of [f_x·ũ_2 + c_x; f_y·ṽ_2 + c_y] with ũ_2(c), ṽ_2(c) moving by the partials of
    eq 192 (du, dv): each c_k ← c_k + δ_k, ũ_2 ← ũ_2 + Σ du_k·δ_k, differentiated at δ = 0."""
    d = sp.symbols("_dc0:4", real=True)
    c = (f_x, f_y, c_x, c_y)
    moved = {**{ck: ck + dk for ck, dk in zip(c, d)},
             u_2t: u_2t + sum(du[k] * d[k] for k in range(4)),
             v_2t: v_2t + sum(dv[k] * d[k] for k in range(4))}
    line = sp.Matrix([f_x * u_2t + c_x, f_y * v_2t + c_y]).xreplace(moved)
    return line.jacobian(d).xreplace({dk: 0 for dk in d}).applyfunc(sp.expand)


def _eq196_line2() -> sp.Matrix:
    return sp.Matrix([
        [u_2t + f_x * du[0], f_x * du[1], f_x * du[2] + 1, f_x * du[3]],
        [f_y * dv[0], v_2t + f_y * dv[1], f_y * dv[2], f_y * dv[3] + 1],
    ])


def _eq196() -> sp.Matrix:
    k = Z / Zp
    return sp.Matrix([
        [u_2t + k * f_x**-1 * (r[2, 0] * u_2t - r[0, 0]) * (u_1 - c_x),
         k * f_x * f_y**-2 * (r[2, 1] * u_2t - r[0, 1]) * (v_1 - c_y),
         k * (r[2, 0] * u_2t - r[0, 0]) + 1,
         k * f_x * f_y**-1 * (r[2, 1] * u_2t - r[0, 1]) + 1],
        [k * f_x**-2 * f_y * (r[2, 0] * v_2t - r[1, 0]) * (u_1 - c_x),
         v_2t + k * f_y**-1 * (r[2, 1] * v_2t - r[1, 1]) * (v_1 - c_y),
         k * f_x**-1 * f_y * (r[2, 0] * v_2t - r[1, 0]),
         k * (r[2, 1] * u_2t - r[0, 1]) + 1],
    ])


def _eq198() -> sp.Matrix:
    return sp.Matrix([[rho_p, 0, -rho_p**2 * Xp, 0],
                      [0, rho_p, -rho_p**2 * Yp, 0],
                      [0, 0, 0, 0]])


def _eq200() -> sp.Matrix:
    return -rho**-1 * sp.Matrix([Xp - t[0], Yp - t[1], Zp - t[2], 0])


# --- references and printed forms of §4's setting (eqs 67–89) ---------------------------
_F_SINGLE = (f, f, c_x, c_y)


def _printed_pixels() -> sp.Matrix:
    """[p1; p2] as eq 67 prints them: π_k(π_h(X)) with X the host point X̃ (C1 the origin),
    π_k(π_h(T·X)) with T·X = R·X̃ + t (camera.py's π_h, π_k; a single f)."""
    return (camera.pi_k(camera.pi_h(X_host), _F_SINGLE)
            .col_join(camera.pi_k(camera.pi_h(r * X_host + t), _F_SINGLE)))


def _e_and_pose_jacobian(name: str, residual: str) -> sp.Matrix:
    """[e, ∂e/∂δξ] (1×7) of a kernel whose residual is a form of e, for T ← Exp(δξ)·T."""
    return _output(name, residual, single_f=True).row_join(_output(name, "J_pose" if name ==
                                                                   "PhotometricError" else "d_pose",
                                                                   single_f=True))


def _first_order_photometric() -> sp.Matrix:
    """e(Exp(εΔξ*)·T) to first order: the left perturbation moves X' to X' + ε([Δw*]×X' + Δv*)
    (the SE(3) hat acting on [X'; 1]), and e = I1 − I2(p2) changes by −∇I2·dp2 (1×1)."""
    eps = sp.Symbol("_eps", real=True)
    moved = X_c + eps * (lie.hat(dxi_s[0:3, 0]) * X_c + dxi_s[3:6, 0])
    dp2 = camera.project(moved, _F_SINGLE).diff(eps).xreplace({eps: 0})
    return sp.Matrix([[I1_s - I2_s]]) - grad * dp2


def _printed_linearisation() -> sp.Matrix:
    """e_i(T) + JΔT with J = ∂e/∂T (eq 78), the kernels' J_pose, and ΔT the twist Δξ* (eq 84)."""
    return _output("PhotometricError", "e") + _output("PhotometricError", "J_pose", single_f=True) * dxi_s


def _pose_rows(R_new: sp.Matrix, t_new: sp.Matrix) -> sp.Matrix:
    """[R (row by row); t] of a pose, as one 12-vector."""
    return R_new.reshape(9, 1).col_join(t_new)


def _top_rows(T: sp.Matrix) -> sp.Matrix:
    """The pose of a 4×4 homogeneous matrix as _pose_rows does."""
    return _pose_rows(T[0:3, 0:3], T[0:3, 3])


def _left_updated_pose() -> sp.Matrix:
    """T ⊕ Δξ* by the kernels' retraction SE3_LEFT, T = (R, t)."""
    return _pose_rows(*SE3_LEFT.apply([r, t], dxi_s))


def _printed_left_update() -> sp.Matrix:
    """exp([Δξ*]×)·T as 4×4 matrices, exp([Δξ*]×) = ΔT* (eq 87) by lie.se3_exp."""
    return _top_rows(lie.se3_matrix(*lie.se3_exp(dxi_s)) * lie.se3_matrix(r, t))


def _twist_updates() -> sp.Matrix:
    """Eq 89's two updates of exp([ξ]×), ξ = [w; v], stacked (each as _pose_rows): [1] ξ ← ξ + Δξ
    (euclidean(6)) then Exp, [2] SE3_LEFT on Exp(ξ)."""
    (xi_new,) = euclidean(6).apply([w.col_join(v)], dxi_s)
    return (_pose_rows(*lie.se3_exp(xi_new))
            .col_join(_pose_rows(*SE3_LEFT.apply(list(lie.se3_exp(w.col_join(v))), dxi_s))))


def _entrywise_pose_derivative(printed: bool) -> sp.Matrix:
    """∂e/∂(r_11, …, r_33, t_x, t_y, t_z), R's entries free (1×12), e = I1 − I2(p2) with
    ∂I2/∂p2 = ∇I: from eq 68's printed p2 (printed=True), or from the warp kernel's p2
    written out in r, t (derive/errors/photometric.py)."""
    p2 = (_printed_pixels()[2:4, :] if printed
          else _output("HostToTargetWarp", "p2", display="expanded", single_f=True))
    return -grad * p2.jacobian(list(r) + list(t))


def _gradient_of_eq74() -> sp.Matrix:
    """½ ∂/∂Δ ‖e + JΔ‖² (eq 74's objective, one term) as a column, generic 1×3 J, scalar e."""
    delta = dxi_s[0:3, 0]
    res = sp.Matrix([[e_g]]) + J_g * delta
    return (res.T * res / 2).jacobian(delta).T


# --- readings shared by several formulas -----------------------------------------------
_SIGN = "the chain's leading +∂I/∂p2"


def _e_reading(var: str, update: str, output: str, single_f: bool, display: str = "point") -> Reading:
    return Reading(f"∂e/∂{var} for {update}, e = I1(p1) − I2(p2) (eq 68)", lambda: _output(
        "PhotometricError", output, single_f=single_f, display=display))


def _sign_reading(var: str, update: str, output: str, single_f: bool, display: str = "point") -> Reading:
    return Reading(f"∇I2·∂p2/∂{var} = −∂e/∂{var} for {update}, {_SIGN}", lambda: _output(
        "PhotometricError", output, -1, single_f=single_f, display=display), convention="sign")


_POSE = ("δξ", "T ← Exp(δξ)·T (eqs 77, 93)")
_INTRINSICS = ("c", "c ← c + δc, c = [f_x, f_y, c_x, c_y]")
_INV_DEPTH = ("ρ", "ρ ← ρ + δρ")
_X_TILDE_READ = ("inside K⁻¹X̃ only the homogeneous host pixel fits: Z·K⁻¹·[u_1, v_1, 1] is the "
                 "back-projection eq 190 writes Z·K⁻¹·p1, while the nomenclature's X̃ = [X, Y, Z] "
                 "is a point, not a pixel")
# the homogeneous host pixel p̃1 = [u_1, v_1, 1] is meant where X̃ is printed inside K⁻¹X̃
_X_TILDE_AGAINST = ("the nomenclature's X̃ = [X, Y, Z], a point, not a pixel (as eq 199's line 1 "
                    "uses it)")
_X_TILDE_INTERPRETATIONS = tuple(
    Interpretation(s, e, _X_TILDE_READ if k == 0 else f"likewise (component {k})",
                   against=_X_TILDE_AGAINST, verdict="typo")
    for k, (s, e) in enumerate(zip(X_tilde_printed, p1_h)))


# --- eq 90: the left BCH approximation, compared to first order in Δξ -----------------------------
Jl_s = lie.matrix_symbols("Jl", 6, 6)             # the notes' 𝒥_l (of ξ)
Jl_inv_s = lie.matrix_symbols("Jlinv", 6, 6)      # 𝒥_l⁻¹
_JL_BINDINGS = LazyBindings(lambda: {**dict(zip(Jl_s, lie.se3_left_jacobian(w.col_join(v)))),
                                     **dict(zip(Jl_inv_s, lie.se3_left_jacobian_inverse(w.col_join(v))))})


def _left_tangent(value, d_value) -> sp.Matrix:
    """η with x(δ) ≈ Exp(η)·x: vee(dx·x⁻¹) = [vee(dR·Rᵀ); dt − dR·Rᵀ·t], by entries (no Lie identity)."""
    (R, t), (dR, dt) = value, d_value
    R, t, dR, dt = sp.Matrix(R), sp.Matrix(t), sp.Matrix(dR), sp.Matrix(dt)
    return lie.vee(dR * R.T).col_join(dt - dR * R.T * t)


def _doit(M) -> sp.Matrix:
    return sp.Matrix(M).applyfunc(lambda e: sp.sympify(e).doit())


@functools.cache
def _exp_partials():
    """Exp(ξ), ξ = [w; v], and its partials in each ξ_j (Exp's closed form differentiated once each)."""
    E0 = lie.se3_exp(w.col_join(v))
    return E0, [tuple(_doit(m.diff(x)) for m in E0) for x in w.col_join(v)]


def _exp_left_tangent(C: sp.Matrix) -> sp.Matrix:
    """η of Δ ↦ Exp(ξ + C·Δ) relative to Exp(ξ) on the left, column by column (chain rule)."""
    E0, partials = _exp_partials()
    cols = []
    for k in range(C.shape[1]):
        dE = tuple(sum((partials[j][part] * C[j, k] for j in range(6)), sp.zeros(*E0[part].shape))
                   for part in range(2))
        cols.append(_left_tangent(E0, dE))
    return sp.Matrix.hstack(*cols)


def _exp_times_exp_left_tangent() -> sp.Matrix:
    """η of Δ ↦ Exp(Δ)·Exp(ξ) relative to Exp(ξ) on the left, by entries (the identity, I)."""
    D = lie.vector_symbols("_D", 6)
    E0 = lie.se3_exp(w.col_join(v))
    zero = {d: 0 for d in D}
    cols = []
    for d in D:
        moved = lie.se3_compose(lie.se3_exp(D), E0)
        cols.append(_left_tangent(E0, tuple(_doit(m.diff(d).xreplace(zero)) for m in moved)))
    return sp.Matrix.hstack(*cols)


# --- eq 189: the pixels p1, p2 by their components -----------------------------------------
# Eq 189 defines p1 = [u_1 v_1]ᵀ, a 2-vector (here `p1_pixel`); eqs 190 and 193 multiply p1 by
# the 3×3 K⁻¹, which only the homogeneous [u_1, v_1, 1] (here `p1_h`) fits: two meanings of
# one name, kept apart in this transcription and reported as a misprint of those lines.
p1_pixel = sp.Matrix([u_1, v_1])
u_2, v_2 = sp.symbols("u_2 v_2", real=True)       # eq 189's components of p2
_U2_V2 = {u_2: f_x * u_2t + c_x, v_2: f_y * v_2t + c_y}   # as eq 191's second line writes them


def _warp_input(name: str) -> sp.Matrix:
    """The warp kernel's input `name` (its symbols, by its declared shape) in the notes' symbols."""
    spec = _kernel_named("HostToTargetWarp")
    shape = next(i.shape for i in spec.inputs if i.name == name)
    return sp.Matrix([sp.Symbol(f"{name}{k}", real=True) for k in range(shape[0])]).xreplace(_TO_NOTES)


_P1_AGAINST_189 = ("p_1 is the homogeneous [u_1, v_1, 1] here, so that K⁻¹p_1 (K⁻¹ 3×3, the "
                   "nomenclature's) can be formed, against eq 189's definition p_1 = [u_1 v_1]ᵀ ∈ R², "
                   "with which it cannot (eq 193's fifth line multiplies by [u_1, v_1, 1] itself)")


# --- the formulas --------------------------------------------------------------------
FORMULAS = (
    # ---- §4, the setting ----
    HandFormula(
        family=FAMILY, equation="67", section="4", quantity="pixels",
        notes_name=r"[\mathbf{p}_1; \mathbf{p}_2]",
        notes=_printed_pixels,
        printed_text="p2 = π(T, X) = π_k(π_h(TX)) (rows 2–3), compared stacked under line 1",
        claim=Reading("p1 = [u_1, v_1], the host pixel X̃ back-projects from, and p2 of the warp "
                      "kernel (HostToTargetWarp)",
                      lambda: sp.Matrix([u_1, v_1]).col_join(_output("HostToTargetWarp", "p2", single_f=True))),
        bindings=_SINGLE_FOCAL,
        steps=(Step("line 1, p1 = π(I, X) = π_k(π_h(X)), X the host point X̃ (C1 the origin)",
                    lambda: _printed_pixels()[0:2, :], rows=(0, 2)),),
        index_note="Rows 0–1: p1, rows 2–3: p2."),
    HandFormula(
        family=FAMILY, equation="68", section="4", quantity="e_and_J_pose",
        notes_name=r"\mathbf{e}(\mathbf{T})",
        notes=lambda: _e_and_pose_jacobian("Eq79Line2", "y"),
        printed_text="I1(π_k(π_h(X))) − I2(π_k(π_h(TX))), with its derivative",
        claim=Reading("e = I1 − I2 and ∂e/∂δξ of the kernel PhotometricError, T ← Exp(δξ)·T (eq 77)",
                      lambda: _e_and_pose_jacobian("PhotometricError", "e")),
        bindings=_SINGLE_FOCAL,
        steps=(Step("line 1, I1(p1) − I2(p2), p1 and p2 as eq 67 prints them",
                    lambda: _e_and_pose_jacobian("Eq79Line2", "y")),),
        index_note=("The images are known by their values I1, I2 and the gradient ∇I at p2, so each "
                    "line is compared by [e, ∂e/∂δξ] (1×7): its value and how it moves with the pose.")),
    HandFormula(
        family=FAMILY, equation="70", section="4", quantity="E_term",
        notes_name=r"\mathbf{e}_i^\top\mathbf{e}_i",
        notes=lambda: _output("Eq79Line2", "y", single_f=True).T * _output("Eq79Line2", "y", single_f=True),
        printed_text="arg min Σ_i (I1(p1ⁱ) − I2(p2ⁱ))ᵀ(I1(p1ⁱ) − I2(p2ⁱ))",
        claim=Reading("one term ‖e_i‖² of E (eq 69), e the kernel's residual",
                      lambda: _output("PhotometricError", "e").T * _output("PhotometricError", "e")),
        bindings=_SINGLE_FOCAL,
        steps=(Step("line 1, T* = arg min E(T)", None, renames="T*, the minimiser of E (eq 69)"),
               Step("line 2, arg min Σ_i ‖e_i‖²",
                    lambda: sp.Matrix([[_output("PhotometricError", "e")[0, 0]**2]])),
               Step("line 3, arg min Σ_i e_iᵀe_i",
                    lambda: _output("PhotometricError", "e").T * _output("PhotometricError", "e"))),
        index_note="Every line is compared by the objective of one term i, a 1×1 matrix."),
    HandFormula(
        family=FAMILY, equation="73", section="4", quantity="e_linearised",
        notes_name=r"\mathbf{e}(\mathbf{T} + \Delta\mathbf{T})",
        notes=_printed_linearisation,
        printed_text="e_i(T) + ∂e/∂T ΔT, ΔT the twist Δξ* (eq 84)",
        claim=Reading("e(T ⊕ ΔT) to first order, ⊕ the left update of eq 77, ΔT = Exp(Δξ*)",
                      _first_order_photometric),
        bindings=_SINGLE_FOCAL,
        steps=(Step("line 1, e_i(T) + JΔT with J = ∂e/∂T (eq 78)", _printed_linearisation),),
        index_note="Δξ* at random values; each line is the 1×1 value it prints."),
    HandFormula(
        family=FAMILY, equation="75", section="4", quantity="normal_equations",
        notes_name=r"\mathbf{H}\Delta\mathbf{T}^* = -\mathbf{b}",
        notes=lambda: H_s * dxi_s[0:3, 0] + b_s,
        printed_text="HΔT* = −b, compared as HΔT* + b",
        # eq 26's H = JᵀΩJ with Ω = I (eq 70); b as line 1 uses it (see the misprint)
        bindings={**dict(zip(H_s, J_g.T * J_g)), **dict(zip(b_s, J_g.T * e_g))},
        misprints=(Misprint(2, "inconsistent",
                            "b is used as the column Jᵀe of line 1 (HΔT* is a column), against eq 26's "
                            "definition b = eᵀΩJ, a 1×n row (b·Δx is a scalar there)"),),
        claim=Reading("½∂/∂ΔT ‖e + JΔT‖² (eq 74's objective, one term) as a column", _gradient_of_eq74),
        steps=(Step("line 1, JᵀJΔT* = −Jᵀe, compared as JᵀJΔT* + Jᵀe",
                    lambda: J_g.T * J_g * dxi_s[0:3, 0] + J_g.T * e_g),),
        fix="b = JᵀΩe (the transpose of eq 26's eᵀΩJ), so that HΔT* = −b is a column equation",
        index_note="A generic J (1×3), scalar e and ΔT* at random values (the algebra does not "
                   "depend on the sizes): the normal equations are compared as functions of ΔT*."),
    HandFormula(
        family=FAMILY, equation="77", section="4", quantity="pose_update",
        notes_name=r"\mathbf{T} \oplus \Delta\mathbf{T}^*",
        notes=_printed_left_update,
        printed_text="exp([Δξ*]×)T",
        claim=Reading("the kernels' retraction SE3_LEFT, T ← Exp(Δξ*)·T", _left_updated_pose),
        steps=(Step("line 1, ΔT*T with ΔT* = exp([Δξ*]×) (eq 87)", _printed_left_update),),
        index_note="Rows 0–8: R row by row, 9–11: t, after the update by a random Δξ*."),
    HandFormula(
        family=FAMILY, equation="78", section="4.1", quantity="dI_dRt_entrywise",
        notes_name=r"\partial\mathbf{e}/\partial[\mathbf{R}, \mathbf{t}]",
        notes=lambda: _entrywise_pose_derivative(True),
        printed_text="∂e/∂[R, t], R's nine entries and t (the parameters eq 84 replaces by ξ)",
        claim=Reading("∂e/∂(r_11 … r_33, t) entrywise, from the warp kernel's p2 written out",
                      lambda: _entrywise_pose_derivative(False)),
        bindings=_SINGLE_FOCAL,
        steps=(Step("line 1, J = ∂e/∂T", None, renames="J, the Jacobian of e with respect to the pose T"),),
        index_note="Columns 0–8: r_11 … r_33 (row by row), 9–11: t_x, t_y, t_z.",
        remarks=("∂/∂[R, t] is the derivative in R's entries as free parameters, which the text "
                 "after it calls constrained before eqs 84–85 replace [R, t] by the twist ξ.",)),
    # ---- §4.1 ----
    HandFormula(
        family=FAMILY, equation="79", section="4.1", quantity="J_pose",
        notes_name=r"\mathbf{J} = \partial\mathbf{e}/\partial\mathbf{T}",
        notes=lambda: _output("Eq79Line4", "d_pose", single_f=True),
        claim=_e_reading(*_POSE, "J_pose", True),
        bindings=_SINGLE_FOCAL,
        line=4,
        steps=(Step("line 1, ∂/∂T of I1(p1) − I2(p2), p1 = π_k(π_h(X)), p2 = π_k(π_h(TX)) (eq 68)",
                    lambda: _output("Eq79Line2", "d_pose", single_f=True)),
               Step("line 2, ∂/∂T of I1(π_k(π_h(X))) − I2(π_k(π_h(TX)))",
                    lambda: _output("Eq79Line2", "d_pose", single_f=True)),
               Step("line 3, ∂/∂T of −I2(π_k(π_h(TX)))",
                    lambda: _output("Eq79Line4", "d_pose", single_f=True))),
        index_note="Each printed line is an expression; it is compared by its Jacobian.",
        remarks=("Each line is differentiated as ∂/∂δξ for T ← Exp(δξ)·T, the perturbation the "
                 "notes adopt in eqs 77 and 93; the last line, −I2(π_k(π_h(X'))) with X' = T·X, is "
                 "the final one; line 1 is line 2 before p1, p2 are written out, line 3 the final "
                 "line before X' = TX is named.",)),
    HandFormula(
        family=FAMILY, equation="80", section="4.1", quantity="J_pose",
        notes_name=r"\partial\mathbf{e}/\partial\xi",
        # Eq 80 prints only the chain and its shapes; its factors are eqs 81, 82, 83 and 92.
        notes=lambda: grad * _K_tilde(f, f) * _eq83() * _eq92(), stated_shape=(1, 6),
        claim=_e_reading(*_POSE, "J_pose", True),
        alternatives=(_sign_reading(*_POSE, "J_pose", True),),
        bindings=_SINGLE_FOCAL,
        factors=(
            Factor("∂I/∂p2", (1, 2), _image_gradient),
            Factor("∂p2/∂p̃2", (2, 3), lambda: _dp2_dptilde(True)),
            Factor("∂p̃2/∂X'", (3, 4), _dptilde_dXc),
            Factor("∂X'/∂ξ", (4, 6), _dXc_dxi),
        ),
        line=1, steps=(Step("line 2, R^{1×2}·R^{2×3}·R^{3×4}·R^{4×6} = R^{1×6}", None, factor_shapes=True),),
        remarks=("The chain is evaluated with the printed factors of eqs 81, 82, 83 and 92; eq 79 "
                 "ends with −I2(…), whose minus the chain drops.",)),
    HandFormula(
        family=FAMILY, equation="81", section="4.1", quantity="dI_dp2",
        notes_name=r"\partial\mathbf{I}/\partial\mathbf{p}_2",
        notes=lambda: grad,
        claim=Reading("∂I2(p)/∂p at p2, I2 given by its value and gradient (kernel.sampled_function)",
                      _image_gradient),
        steps=(Step("line 1, [∂I/∂u ∂I/∂v]", None,
                    renames="∂I/∂p2 by its components [∂I/∂u, ∂I/∂v], which line 2 writes ∇I_u, ∇I_v"),)),
    HandFormula(
        family=FAMILY, equation="82", section="4.1", quantity="dp2_dptilde",
        notes_name=r"\partial\mathbf{p}_2/\partial\tilde{\mathbf{p}}_2",
        notes=lambda: _K_tilde(f, f), stated_shape=(2, 3),
        claim=Reading("∂p2/∂p̃2 for p2 = K̃·p̃2, p̃2 = [ũ_2, ṽ_2, 1]", lambda: _dp2_dptilde(True)),
        bindings=_SINGLE_FOCAL,
        line=3,
        steps=(Step("line 1, ∂/∂p̃2 K̃p̃2 with K̃ as line 3 prints it",
                    lambda: (_K_tilde(f, f) * _P_TILDE2).jacobian(_P_TILDE2)),
               Step("line 2, K̃ (as line 3 prints it)", lambda: _K_tilde(f, f)))),
    HandFormula(
        family=FAMILY, equation="83", section="4.1", quantity="dptilde_dXc",
        notes_name=r"\partial\tilde{\mathbf{p}}_2/\partial\mathbf{X}'",
        notes=_eq83, stated_shape=(3, 4),
        claim=Reading("∂[X'/Z', Y'/Z', 1]/∂[X', Y', Z', 1] (π_h of camera.py)", _dptilde_dXc),
        steps=(Step("line 1, ∂[ũ_2, ṽ_2, 1]/∂[X', Y', Z', 1] with ũ_2 = X'/Z', ṽ_2 = Y'/Z'",
                    _dptilde_dXc_printed),)),
    HandFormula(
        family=FAMILY, equation="85", section="4.1", quantity="J_pose",
        notes_name=r"\partial\mathbf{e}/\partial\xi",
        notes=lambda: _output("Eq79Line2", "d_pose", single_f=True),
        printed_text="→ ∂e/∂ξ, for T ← Exp(δξ)·T (eq 77) of eq 68's e",
        claim=_e_reading(*_POSE, "J_pose", True),
        bindings=_SINGLE_FOCAL,
        steps=(Step("line 1, J = ∂e/∂[R, t] → ∂e/∂[w, v]", None,
                    renames="the Jacobian in the twist's parts [w, v] in place of [R, t] (eq 84)"),)),
    HandFormula(
        family=FAMILY, equation="86", section="4.1", quantity="pose_update",
        notes_name=r"\exp([\Delta\xi]_\times)\mathbf{T}",
        notes=_printed_left_update,
        line=5, printed_text="T ← ΔT*T → T ← exp([Δξ]×)T, the update",
        claim=Reading("the kernels' retraction SE3_LEFT, T ← Exp(Δξ)·T", _left_updated_pose),
        steps=(Step("line 1, e(T) → e(ξ)", None, renames="the error as a function of the twist ξ"),
               Step("line 2, E(T) → E(ξ)", None, renames="the total error E as a function of ξ"),
               Step("line 3, e(T) + J'ΔT → e(ξ) + JΔξ", None,
                    renames="the linearised error and its Jacobian J in the increment Δξ"),
               Step("line 4, HΔT* = −b → HΔξ* = −b", None,
                    renames="the normal equations' unknown Δξ* in place of ΔT*")),
        index_note="Rows 0–8: R row by row, 9–11: t, after the update by a random Δξ.",
        remarks=("Only the last line (the update) claims something to compare; lines 1–4 rename the "
                 "variables.",)),
    HandFormula(
        family=FAMILY, equation="89", section="4.1", quantity="twist_updates",
        notes_name=r"\exp([\xi]_\times) \leftarrow \cdots",
        notes=lambda: _pose_rows(*lie.se3_exp(w.col_join(v) + dxi_s)).col_join(
            _top_rows(lie.se3_matrix(*lie.se3_exp(dxi_s)) * lie.se3_matrix(*lie.se3_exp(w.col_join(v))))),
        printed_text="[2] exp([ξ]×) ← exp([Δξ]×)exp([ξ]×) (rows 12–23), compared stacked under line 1",
        claim=Reading("[1] ξ ← ξ + Δξ then Exp, [2] SE3_LEFT on Exp(ξ) (derive/retractions.py)",
                      _twist_updates),
        steps=(Step("line 1, [1] exp([ξ]×) ← exp([ξ + Δξ]×)",
                    lambda: _pose_rows(*lie.se3_exp(w.col_join(v) + dxi_s)), rows=(0, 12)),),
        index_note="Rows 0–11: the pose of update [1] ([R row by row; t]), rows 12–23: that of [2]; "
                   "ξ = [w; v] and Δξ at random values."),
    HandFormula(
        family=FAMILY, equation="90", section="4.1", quantity="bch_left",
        numeric_only=("the left tangent of Exp(ξ + J_l⁻¹(ξ)·Δξ) involves the derivative of Exp's closed "
                      "form composed with J_l⁻¹'s, as eq 122's does; the reduction takes minutes"),
        notes_name=r"\mathcal{J}_l^{-1},\ \mathcal{J}_l",
        # Line 1: exp(Δξ)exp(ξ) = exp(ξ + J_l⁻¹Δξ) to first order in Δξ: the left tangent of the
        # right side must be that of the left side (I). Line 2: exp(ξ + Δξ) = exp(J_lΔξ)exp(ξ): J_l
        # itself against the left tangent of exp(ξ + Δξ).
        notes=lambda: _exp_left_tangent(Jl_inv_s).col_join(Jl_s),
        bindings=_JL_BINDINGS,
        line=2, printed_text="exp([ξ + Δξ]×) = exp([J_lΔξ]×)exp([ξ]×) (rows 6–11), compared stacked under line 1",
        steps=(Step("line 1, exp([Δξ]×)exp([ξ]×) = exp([ξ + J_l⁻¹Δξ]×)", lambda: _exp_left_tangent(Jl_inv_s),
                    rows=(0, 6)),),
        claim=Reading("line 1: the left tangent of exp(Δξ)·exp(ξ), I; line 2: that of exp(ξ + Δξ), both "
                      "by differentiating entries",
                      lambda: _exp_times_exp_left_tangent().col_join(_exp_left_tangent(sp.eye(6)))),
        index_note=("Both lines to first order in Δξ (the BCH approximation they state), through left "
                    "tangents η (X(Δξ) ≈ Exp(η·Δξ)·exp(ξ)): rows 0–5 line 1's right side against its left "
                    "side (the identity), rows 6–11 line 2's J_l against exp(ξ + Δξ)'s; ξ = [w; v] sampled, "
                    "J_l, J_l⁻¹ of derive/lie.py."),
        remarks=("The left counterpart of eq 122 (right BCH), which §5 uses.",)),
    HandFormula(
        family=FAMILY, equation="92", section="4.1.1", quantity="dXc_dxi",
        notes_name=r"\partial\mathbf{X}'/\partial\Delta\xi",
        notes=_eq92, stated_shape=(4, 6),
        claim=Reading("∂[R·X + t; 1]/∂δξ for T ← Exp(δξ)·T (eq 89 [2], eq 93)", _dXc_dxi),
        steps=(
            Step("line 1, (exp([Δξ]×)X' − X')/Δξ with the SE(3) exponential", _eq92_line1),
            Step("line 2, ((I + [Δξ]×)X' − X')/Δξ",
                 lambda: _limit_jacobian((sp.eye(4) + _hat4(dxi)) * X_c.col_join(sp.Matrix([1]))
                                         - X_c.col_join(sp.Matrix([1])))),
            Step("line 3, [Δξ]×X'/Δξ",
                 lambda: _limit_jacobian(_hat4(dxi) * X_c.col_join(sp.Matrix([1])))),
            Step("line 4, [[Δw]× Δv; 0ᵀ 0][X̃'; 1]/Δξ",
                 lambda: _limit_jacobian(_hat4(dxi) * X_c.col_join(sp.Matrix([1])))),
        ),
        line=5, printed_text=("line 5's result, [[−[X̃']×, I]; [0ᵀ, 0ᵀ]] ∈ R^{4×6}, the value of its limit "
                              "lim [[Δw]×X̃' + Δv; 0ᵀ]/[Δw, Δv]ᵀ"),
        remarks=("Line 5 prints the limit and its result on one line; the result is the one compared, "
                 "and the limit, the Jacobian of [[Δw]×X̃' + Δv; 0] at Δξ = 0, has the same value.",)),
    HandFormula(
        family=FAMILY, equation="94", section="4.1.1", quantity="se3_exp_series",
        line=1,
        notes_name=r"\exp([\xi]_\times)",
        notes=_eq94_line1,
        claim=Reading("the terms of order 0–3 in ξ of lie.py's SE(3) exponential "
                      "[Exp(w), J_l(w)·v; 0ᵀ 1]", _se3_exp_terms),
        steps=(Step("line 2, I + [ξ]× + [ξ]×²/2! + [ξ]×³/3!", _eq94_line2),),
        index_note=("The printed terms are stacked: rows 0–3 are I, rows 4–7 the first-order term, "
                    "8–11 the 1/2! term, 12–15 the 1/3! term, each a 4×4 [[block, block]; [0ᵀ, 0]]."),
        remarks=("The series is checked term by term to the order printed (the '…' is not).",)),
    HandFormula(
        family=FAMILY, equation="96", section="4.1.1", quantity="J_pose",
        notes_name=r"\mathbf{J} = \partial\mathbf{e}/\partial\Delta\xi",
        notes=lambda: grad * _eq96_matrix(), stated_shape=(1, 6),
        claim=_e_reading(*_POSE, "J_pose", True),
        alternatives=(_sign_reading(*_POSE, "J_pose", True),),
        bindings=_SINGLE_FOCAL,
        steps=(Step("line 1, the chain ∂I/∂p2·∂p2/∂p̃2·∂p̃2/∂X'·∂X'/∂Δξ with eqs 81, 82, 83 and 92",
                    lambda: grad * _K_tilde(f, f) * _eq83() * _eq92()),
               Step("line 2, the product of eqs 81, 82, 83 and 92",
                    lambda: grad * _K_tilde(f, f) * _eq83() * _eq92()),),
        index_note=("The 1×6 is [∇I_u ∇I_v]·M for the printed 2×6 M: entry [0,k] = "
                    "∇I_u·M[0,k] + ∇I_v·M[1,k], so a wrong M[1,0] shows in [0,0] and a wrong "
                    "M[0,1] in [0,1]."),
        remarks=("The 2×6 matrix repeats eq 60 of §3 (there written with a lowercase y').",)),
    # ---- §8.2 ----
    HandFormula(
        family=FAMILY, equation="188", section="8.2", quantity="J_intrinsics",
        line=2,
        steps=(Step("line 1, J_c = ∂e/∂c", None, renames="J_c, the Jacobian ∂e/∂c of eq 68's error"),
               Step("line 3, R^{1×2}·R^{2×3}·R^{3×4}·R^{4×4} = R^{1×4}", None, factor_shapes=True)),
        notes_name=r"\mathbf{J}_c = \partial\mathbf{e}/\partial\mathbf{c}",
        notes=lambda: grad * _K_tilde(f_x, f_y) * _eq83() * _output("TargetPointH", "d_K"),
        stated_shape=(1, 4),
        claim=_e_reading(*_INTRINSICS, "J_intrinsics", False, "host_depth"),
        alternatives=(_sign_reading(*_INTRINSICS, "J_intrinsics", False, "host_depth"),),
        factors=(
            Factor("∂I/∂p2", (1, 2), _image_gradient),
            Factor("∂p2/∂p̃2", (2, 3), lambda: _dp2_dptilde(False)),
            Factor("∂p̃2/∂X'", (3, 4), _dptilde_dXc),
            Factor("∂X'/∂c", (4, 4), lambda: _output("TargetPointH", "d_K")),
        ),
        on_mismatch="inconsistent",
        contradicts=("the text after eq 190 and eq 191, which say p2 = K̃·p̃2 depends on c directly "
                     "as well, so the chain must be taken as one ∂p2/∂c"),
        remarks=("Eq 188 prints only the chain and its shapes; its factors are eqs 81, 82 (with f_x, "
                 "f_y as §8.2's K̃) and 83, and ∂X'/∂c, which the notes never print: it is taken from "
                 "the derivation, ∂[R·Z·K⁻¹·[p1; 1] + t; 1]/∂c.",)),
    HandFormula(
        family=FAMILY, equation="189", section="8.2", quantity="pixels",
        notes_name=r"\mathbf{p}_1, \mathbf{p}_2",
        notes=lambda: p1_pixel.col_join(sp.Matrix([u_2, v_2])),
        bindings=_U2_V2,
        line=2, printed_text="p_2 = [u_2 v_2]ᵀ (rows 2–3), compared stacked under line 1",
        claim=Reading("[p1; p2]: the warp kernel's input p1 and its output p2 = π(R·π⁻¹(p1, ρ) + t)",
                      lambda: _warp_input("p1").col_join(_output("HostToTargetWarp", "p2"))),
        steps=(Step("line 1, p_1 = [u_1 v_1]ᵀ", lambda: p1_pixel, names=lambda: _warp_input("p1"),
                    renames="p_1, the host pixel, the warp kernel's input p1 (a 2-vector)"),),
        index_note=("Rows 0–1: p_1, rows 2–3: p_2, whose components u_2, v_2 are read as eq 191's second "
                    "line writes them, u_2 = f_x·ũ_2 + c_x, v_2 = f_y·ṽ_2 + c_y."),
        remarks=("Eq 189's p_1 is a 2-vector; eqs 190 and 193 use the same name for the homogeneous "
                 "[u_1, v_1, 1] (K⁻¹p_1). The transcription keeps them apart (p1_pixel here, p1_h "
                 "there), and those lines are inconsistent with this definition.",)),
    HandFormula(
        family=FAMILY, equation="190", section="8.2", quantity="p2",
        notes_name=r"\mathbf{p}_2",
        notes=lambda: (Z / Zp) * _K_tilde(f_x, f_y) * r * _K_inv() * p1_h + (1 / Zp) * _K_tilde(f_x, f_y) * t,
        claim=Reading("p2 = π(R·π⁻¹(p1, ρ) + t) of the warp kernel",
                      lambda: _output("HostToTargetWarp", "p2")),
        steps=(
            Step("line 1, π(X')", lambda: camera.project(X_c, (f_x, f_y, c_x, c_y))),
            Step("line 2, π(R·X + t)", lambda: camera.project(r * X_host + t, (f_x, f_y, c_x, c_y))),
            Step("line 3, π(R·π⁻¹(p1) + t), the back-projection π⁻¹(p1) = Z·K⁻¹·p1 (line 4)",
                 lambda: camera.project(r * (Z * _K_inv() * p1_h) + t, (f_x, f_y, c_x, c_y))),
            Step("line 5, π_k(π_h(R(Z·K⁻¹·p1) + t)), π = π_k∘π_h with π_k(·) = K̃(·)",
                 lambda: _K_tilde(f_x, f_y) * _pi_h(r * (Z * _K_inv() * p1_h) + t)),
            Step("line 4, π(R(Z·K⁻¹·p1) + t)",
                 lambda: camera.project(r * (Z * _K_inv() * p1_h) + t, (f_x, f_y, c_x, c_y))),
            Step("line 6, π_k((Z/Z')·R·K⁻¹·p1 + t/Z') with π_k(·) = K̃(·)",
                 lambda: _K_tilde(f_x, f_y) * ((Z / Zp) * r * _K_inv() * p1_h + t / Zp)),
        ),
        misprints=tuple(Misprint(n, "inconsistent", _P1_AGAINST_189) for n in (3, 4, 5, 6, 7)),
        fix="K⁻¹[p_1; 1], the homogeneous pixel, in lines 3–7 (or eq 189 defining p_1 = [u_1 v_1 1]ᵀ)",
        remarks=("K⁻¹p1 multiplies the homogeneous p1 = [u_1, v_1, 1] (p1_h; eq 189 defines p1 = "
                 "[u_1, v_1], p1_pixel); K⁻¹ is the nomenclature's.",)),
    HandFormula(
        family=FAMILY, equation="191", section="8.2", quantity="J_intrinsics",
        notes_name=r"\partial\mathbf{p}_2/\partial\mathbf{c}",
        notes=_eq191, stated_shape=(2, 4),
        claim=Reading("∂p2/∂c, c ← c + δc, of the warp kernel (intrinsics in back-projection and "
                      "projection)", lambda: _output("HostToTargetWarp", "J_intrinsics", display="host_depth")),
        line=4,
        steps=(Step("line 1, ∂/∂c [u_2; v_2]", None, renames="p2 by its components [u_2, v_2] (eq 189)"),
               Step("line 2, ∂/∂[f_x, f_y, c_x, c_y] [f_x·ũ_2 + c_x; f_y·ṽ_2 + c_y], ũ_2 and ṽ_2 "
                    "functions of c with the partials of eq 192", _eq191_line2),
               Step("line 3, [∂u_2/∂f_x … ∂v_2/∂c_y]", None,
                    renames="the entries ∂u_2/∂f_x, …, ∂v_2/∂c_y of ∂p2/∂c")),
        remarks=("The partials ∂ũ_2/∂f_x, … are the derived ones of ũ_2 = X'/Z', ṽ_2 = Y'/Z' "
                 "(eq 192 names them, eq 195 computes them).",
                 "Eq 196's second line reprints this matrix with the +1 of row 2 under ∂/∂c_y.")),
    HandFormula(
        family=FAMILY, equation="193", section="8.2", quantity="p_tilde2",
        notes_name=r"\tilde{\mathbf{p}}_2",
        notes=lambda: (Z / Zp) * _p_tilde_rows() + (1 / Zp) * t,
        claim=Reading("p̃2 = [ũ_2, ṽ_2, 1] = [π_h(X'); 1] for the warp's X'",
                      lambda: _output("NormalisedTarget", "y")),
        steps=(
            Step("line 1, [ũ_2, ṽ_2, 1]", lambda: sp.Matrix([u_2t, v_2t, 1])),
            Step("line 2, X̃'/Z'", lambda: X_c / Zp),
            Step("line 3, (R·X̃ + t)/Z'", lambda: (r * X_host + t) / Zp),
            Step("line 4, (Z/Z')·R·K⁻¹·p1 + t/Z'", lambda: (Z / Zp) * r * _K_inv() * p1_h + t / Zp),
            Step("line 5, (Z/Z')·R·[[f_x⁻¹, −f_x⁻¹c_x], [f_y⁻¹, −f_y⁻¹c_y], [1, 1]]·[u_1, v_1, 1] + t/Z'",
                 lambda: (Z / Zp) * r * sp.Matrix([[1 / f_x, -c_x / f_x], [1 / f_y, -c_y / f_y], [1, 1]])
                 * p1_h + t / Zp,
                 garbled="K⁻¹ prints as a 3×2 matrix (the zeros of the nomenclature's K⁻¹ are missing "
                         "and a stray 1 is added), which cannot multiply [u_1, v_1, 1]; line 6's "
                         "[f_x⁻¹(u_1 − c_x); f_y⁻¹(v_1 − c_y); 1] is the product with the nomenclature's K⁻¹",
                 fix_label="the nomenclature's K⁻¹ = [[f_x⁻¹, 0, −f_x⁻¹c_x], [0, f_y⁻¹, −f_y⁻¹c_y], [0, 0, 1]]",
                 fix=lambda: (Z / Zp) * r * _K_inv() * p1_h + t / Zp),
            Step("line 6, (Z/Z')·R·[f_x⁻¹(u_1 − c_x); f_y⁻¹(v_1 − c_y); 1] + t/Z'",
                 lambda: (Z / Zp) * r * sp.Matrix([(u_1 - c_x) / f_x, (v_1 - c_y) / f_y, 1]) + t / Zp),
        ),
        misprints=(Misprint(4, "inconsistent", _P1_AGAINST_189),),
        remarks=("The last line is the one compared.",)),
    HandFormula(
        family=FAMILY, equation="194", section="8.2", quantity="p_tilde2",
        notes_name=r"[\tilde{u}_2, \tilde{v}_2, 1]^\top",
        notes=_eq194,
        claim=Reading("p̃2 = [ũ_2, ṽ_2, 1] = [π_h(X'); 1] for the warp's X', written out",
                      lambda: _output("NormalisedTarget", "y", display="expanded"))),
    HandFormula(
        family=FAMILY, equation="195", section="8.2", quantity="dptilde_dc",
        notes_name=r"\partial[\tilde{u}_2, \tilde{v}_2]/\partial\mathbf{c}",
        notes=_eq195,
        claim=Reading("∂[ũ_2, ṽ_2]/∂c, c ← c + δc, for ũ_2 = X'/Z', ṽ_2 = Y'/Z'",
                      lambda: _output("NormalisedTarget", "d_K", rows=slice(0, 2), display="host_depth")),
        line=8, printed_text=("the eight lines as eq 192's 2×4: line 8, ∂ṽ_2/∂c_y, is entry [1,3], "
                              "lines 1–7 the entries before it"),
        steps=tuple(Step(f"line {k + 1}, ∂{'ũṽ'[k // 4]}_2/∂{_C_NAMES[k % 4]}",
                         lambda k=k: _eq195()[k // 4:k // 4 + 1, k % 4:k % 4 + 1],
                         rows=(k // 4, k // 4 + 1), cols=(k % 4, k % 4 + 1)) for k in range(7)),
        remarks=("Eq 195 prints a list of eight formulas; they are indexed as the 2×4 matrix eq 192 "
                 "lays out, [∂ũ_2/∂f_x, ∂ũ_2/∂f_y, ∂ũ_2/∂c_x, ∂ũ_2/∂c_y; the same for ṽ_2].",)),
    HandFormula(
        family=FAMILY, equation="196", section="8.2", quantity="J_intrinsics",
        notes_name=r"\partial\mathbf{p}_2/\partial\mathbf{c}",
        notes=_eq196, stated_shape=(2, 4),
        claim=Reading("∂p2/∂c, c ← c + δc, of the warp kernel (intrinsics in back-projection and "
                      "projection)", lambda: _output("HostToTargetWarp", "J_intrinsics", display="host_depth")),
        steps=(Step("line 1, [∂u_2/∂f_x … ∂v_2/∂c_y]", None,
                    renames="the entries ∂u_2/∂f_x, …, ∂v_2/∂c_y of ∂p2/∂c"),
               Step("line 2, in the partials of ũ_2, ṽ_2 (eq 192)", _eq196_line2),),
        remarks=("The last line is the one compared; the partials in line 2 are the derived ones.",)),
    # ---- §8.3 ----
    HandFormula(
        family=FAMILY, equation="197", section="8.3.2", quantity="J_rho",
        line=2,
        steps=(Step("line 1, J_ρ = ∂e/∂ρ", None, renames="J_ρ, the Jacobian ∂e/∂ρ of eq 68's error"),
               Step("line 3, R^{1×2}·R^{2×3}·R^{3×4}·R^{4×1} = R^{1×1}", None, factor_shapes=True)),
        notes_name=r"\mathbf{J}_\rho = \partial\mathbf{e}/\partial\rho",
        # Eq 197 prints only the chain and its shapes; its factors are eqs 81, 201's K̃, 198, 200.
        notes=lambda: grad * _K_tilde(f_x, f_y) * _eq198() * _eq200(), stated_shape=(1, 1),
        claim=_e_reading(*_INV_DEPTH, "J_rho", False, "normalised"),
        alternatives=(_sign_reading(*_INV_DEPTH, "J_rho", False, "normalised"),),
        factors=(
            Factor("∂I/∂p2", (1, 2), _image_gradient),
            Factor("∂p2/∂p̃2", (2, 3), lambda: _dp2_dptilde(False)),
            Factor("∂p̃2/∂X'", (3, 4), _dptilde_dXc),
            Factor("∂X'/∂ρ", (4, 1), lambda: _output("TargetPointH", "d_rho")),
        ),
        remarks=("The chain is evaluated with the printed factors of eqs 81, 198 and 200 and the "
                 "K̃ of eq 201.",)),
    HandFormula(
        family=FAMILY, equation="198", section="8.3.2", quantity="dptilde_dXc",
        line=2,
        notes_name=r"\partial\tilde{\mathbf{p}}_2/\partial\mathbf{X}'",
        notes=_eq198, stated_shape=(3, 4),
        claim=Reading("∂[X'/Z', Y'/Z', 1]/∂[X', Y', Z', 1] (π_h of camera.py), ρ' = 1/Z'",
                      _dptilde_dXc),
        steps=(Step("line 1, ∂[ũ_2, ṽ_2, 1]/∂X' with ũ_2 = X'/Z', ṽ_2 = Y'/Z', X' = [X', Y', Z', 1]",
                    _dptilde_dXc_printed),)),
    HandFormula(
        family=FAMILY, equation="199", section="8.3.2", quantity="X_cam",
        notes_name=r"\mathbf{X}'",
        notes=lambda: (r * (_K_inv() * X_tilde_printed / rho) + t).col_join(sp.Matrix([1])),
        claim=Reading("[X'; 1] = [R·Z·K⁻¹·[p1; 1] + t; 1], the warp's target point",
                      lambda: _output("TargetPointH", "y")),
        interpretations=_X_TILDE_INTERPRETATIONS,
        steps=(
            Step("line 1, [R·X̃ + t; 1] with the host point X̃ = [X, Y, Z]",
                 lambda: (r * X_host + t).col_join(sp.Matrix([1]))),
            Step("line 2, [R(Z·K⁻¹·X̃) + t; 1]",
                 lambda: (r * (Z * _K_inv() * X_tilde_printed) + t).col_join(sp.Matrix([1]))),
        ),
        remarks=("The last line is the one compared; in line 1 X̃ is the host point, as the "
                 "nomenclature defines it.",)),
    HandFormula(
        family=FAMILY, equation="200", section="8.3.2", quantity="dXc_drho",
        notes_name=r"\partial\mathbf{X}'/\partial\rho",
        notes=_eq200, stated_shape=(4, 1),
        claim=Reading("∂[X'; 1]/∂ρ, ρ ← ρ + δρ, for the warp's target point",
                      lambda: _output("TargetPointH", "d_rho")),
        interpretations=_X_TILDE_INTERPRETATIONS,
        steps=(
            Step("line 1, [−R(K⁻¹X̃/ρ²); 0]",
                 lambda: (-r * (_K_inv() * X_tilde_printed / rho**2)).col_join(sp.Matrix([0]))),
            Step("line 2, [−(X̃' − t)/ρ; 0]", lambda: (-(X_c - t) / rho).col_join(sp.Matrix([0]))),
        )),
    HandFormula(
        family=FAMILY, equation="201", section="8.3.2", quantity="J_rho",
        notes_name=r"\partial\mathbf{p}_2/\partial\rho",
        notes=lambda: -rho**-1 * rho_p * sp.Matrix([f_x * (u_2t * t[2] - t[0]), f_y * (v_2t * t[2] - t[1])]),
        stated_shape=(2, 1),
        claim=Reading("∂p2/∂ρ, ρ ← ρ + δρ, of the warp kernel",
                      lambda: _output("HostToTargetWarp", "J_rho", display="normalised")),
        steps=(Step("line 1, the chain ∂p2/∂p̃2·∂p̃2/∂X'·∂X'/∂ρ with eqs 82 (§8.2's K̃), 198, 200",
                    lambda: _K_tilde(f_x, f_y) * _eq198() * _eq200()),
               Step("line 2, the product of K̃ and eqs 198 and 200",
                    lambda: _K_tilde(f_x, f_y) * _eq198() * _eq200()),)),
)


# --- what the symbols mean, and valid sample points ------------------------------------
def _translation() -> sp.Matrix:
    """t in terms of the target point: the warp's ρ·X' = R·K⁻¹·[p1; 1] + ρ·t solved for t.

    X' is sampled (in front of the target camera by construction) and t follows.
    """
    kernel = _derived("TargetPointH")
    X_s = kernel.expand_intermediates(_X_S).xreplace(_TO_NOTES)       # R·K⁻¹·[p1; 1] + ρ·t
    t_of_X = X_c - X_s.xreplace(dict(zip(t, (0, 0, 0)))) / rho
    if (X_s.xreplace(dict(zip(t, t_of_X))) - rho * X_c).expand() != sp.zeros(3, 1):
        raise AssertionError("the warp's target point is no longer R·K⁻¹·[p1; 1] + ρ·t")
    return t_of_X


def _bindings() -> dict:
    partials = _output("NormalisedTarget", "d_K", rows=slice(0, 2), display="normalised")
    return {
        f: f_x,                                        # §4's single f (fx = fy = f there)
        Z: 1 / rho,                                    # §8.3: ρ = 1/Z
        # X̃ = Z·K⁻¹·[u_1, v_1, 1] (its third entry is Z itself)
        **dict(zip((X_h, Y_h), Z * camera.unproject((u_1, v_1), (f_x, f_y, c_x, c_y))[0:2, 0])),
        **dict(zip(t, _translation())),                # t = X' − R·X̃ (X' sampled)
        u_2t: Xp / Zp, v_2t: Yp / Zp, rho_p: 1 / Zp,   # eq 201's footnotes, eq 198
        **dict(zip(du, partials[0, :])),
        **dict(zip(dv, partials[1, :])),
    }


def sample(rng: np.random.Generator, n: int) -> dict[sp.Symbol, np.ndarray]:
    """n valid points: proper rotations (angles in [0.2, 3] rad), positive inverse depth
    (host depth Z ∈ [0.5, 10]), a target point in front of the target camera
    (Z' ∈ [0.5, 5]), fx ≠ fy, pixels across a 640×480 image.

    The host and target points are drawn (X' = [X', Y', Z'] is a sampled variable) and
    t = X' − R·X̃ is bound, so Z' > 0 by construction.
    """
    exp = numeric_so3_exp()
    Rn = np.stack([np.asarray(exp(*rv), dtype=float) for rv in random_rotation_vectors(rng, n, 0.2, 3.0)])
    fx, fy = rng.uniform(300, 900, size=n), rng.uniform(300, 900, size=n)
    cx, cy = rng.uniform(250, 400, size=n), rng.uniform(180, 300, size=n)
    u1, v1 = rng.uniform(0, 640, size=n), rng.uniform(0, 480, size=n)
    depth = rng.uniform(0.5, 10.0, size=n)
    z_target = rng.uniform(0.5, 5.0, size=n)
    Xc = np.stack([z_target * rng.uniform(-1, 1, size=n), z_target * rng.uniform(-1, 1, size=n),
                   z_target], axis=1)
    values = {f_x: fx, f_y: fy, c_x: cx, c_y: cy, u_1: u1, v_1: v1, rho: 1.0 / depth,
              g_u: rng.normal(scale=30.0, size=n), g_v: rng.normal(scale=30.0, size=n)}
    wn, vn = random_rotation_vectors(rng, n, 0.2, 3.0), rng.normal(scale=2.0, size=(n, 3))
    for i in range(3):
        values[X_c[i]], values[w[i]], values[v[i]] = Xc[:, i], wn[:, i], vn[:, i]
        for j in range(3):
            values[r[i, j]] = Rn[:, i, j]
    # Drawn last, so that adding them changed no earlier draw: image values, increments.
    values[I1_s], values[I2_s] = rng.uniform(0, 255, size=n), rng.uniform(0, 255, size=n)
    for symbol in list(dxi_s):
        values[symbol] = rng.uniform(-0.5, 0.5, size=n)
    values[e_g] = rng.normal(size=n)
    for symbol in list(J_g):
        values[symbol] = rng.normal(size=n)
    return values


CONTEXT = NotesContext(
    bindings=functools.cache(_bindings),
    sample=sample,
    latex_names={
        **{s: s.name for s in (Xp, Yp, Zp, X_h, Y_h, Z, f_x, f_y, c_x, c_y, u_1, v_1)},
        rho: r"\rho", rho_p: r"\rho'", u_2t: r"\tilde{u}_2", v_2t: r"\tilde{v}_2",
        g_u: r"\nabla I_u", g_v: r"\nabla I_v",
        **{r[i, j]: f"r_{{{i + 1}{j + 1}}}" for i in range(3) for j in range(3)},
        **{s: f"t_{a}" for s, a in zip(t, "xyz")},
        **{s: rf"\tilde{{X}}_{k}" for k, s in enumerate(X_tilde_printed)},
        **{s: rf"\partial\tilde{{u}}_2/\partial {n}" for s, n in zip(du, _C_NAMES)},
        **{s: rf"\partial\tilde{{v}}_2/\partial {n}" for s, n in zip(dv, _C_NAMES)},
    },
)

# --- misstatements outside the numbered equations ------------------------------------
PROSE = (
    Prose("x-prime-components", "4",
          "X' = [X, Y, Z, 1]ᵀ = [X̃', 1]ᵀ = T·X",
          "the components of the transformed point are X', Y', Z' (the next entry of the same "
          "nomenclature: X' = [X', Y', Z', 1]ᵀ, and eqs 83 and 92 use them); X, Y, Z are those "
          "of the point before the transformation",
          "X' = [X', Y', Z', 1]ᵀ = [X̃', 1]ᵀ = T·X"),
    Prose("argmin-over-the-minimiser", "4",
          "T* = arg min_{T*} E(T) (eqs 70, 71 and 74: every arg min is taken over T*)",
          "arg min ranges over the variable of the objective, T; T* is its result. Written under "
          "arg min, the minimiser is both the bound variable and the value, and E(T) does not depend on "
          "T* at all",
          "T* = arg min_T E(T) (and arg min over T in eqs 71, 74)"),
)
