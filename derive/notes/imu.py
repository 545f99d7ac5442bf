"""The notes' hand formulas of §7 (IMU preintegration, the IMU measurement error and its
Jacobians), transcribed as printed.

Symbols are the notes': the states x_k = [p_k, v_k, q_k, b_ak, b_gk] and x_{k+1}
(q_k = q^w_{b_k}, body → world, Hamilton [w, x, y, z]); R^{b_k}_w = R(q_k)ᵀ and
q^{b_k}_w = q_k⁻¹ (the notes' notation, eq 151); the observation α, β, γ (eq 152); the
preintegrated α̂, β̂, γ̂ (eq 153) with the bias Jacobians J^α_ba, J^α_bg, J^β_ba, J^β_bg,
J^γ_bg; Δt_k = Δt, g = g^w. [q]_L and [q]_R are the matrices of q ⊗ p = [q]_L·p =
[p]_R·q (the notes use them without defining them); [·]_{3×3} their lower-right 3×3
block (the vector part); quaternion inverses are conjugates (unit quaternions).

References are derived, never typed in:
* the error and J[0]..J[3]: derive/errors/imu.py's residual function ``imu_error`` (the
  kernel ImuError), differentiated here for the kernel's own retractions (p ← p + δp,
  q ← q ⊗ Exp(δθ), v and biases additive). The kernels correct α̂, β̂, γ̂ to first order
  in δb = b_k − b_lin; the notes write α̂, β̂, γ̂ for the preintegration at the current
  bias, so every comparison is made at the linearisation point b_lin = b_k (δb = 0), where
  the two agree and the Jacobians still carry the correction's derivative (J[1]'s
  −J^α_ba, …);
* the mid-point step (eqs 153, 154): the kernel's ``midpoint_step``;
* the error-state transition F and noise matrix V (eqs 179, 180): derive/errors/imu.py's
  ``transition_in_rotation_form`` (the kernel's F and V, from its quaternion step, are too
  large for the audit's exact check, 10⁵ operations; this form comes from the same
  definitions with the rotations as matrices, and py_tests/test_imu.py checks the
  two against each other at numeric points);
* the continuous-time error-state matrix F_c (eq 180's F_t): derive/errors/imu.py's
  ``continuous_transition``, from the dynamics α̇ = β, β̇ = R(a − b_a), Ṙ = R[ω − b_g]×,
  ḃ = 0 on the same error state.

Sampling keeps every check exact: rotations R_t are Cayley (rational, exactly
orthogonal), quaternions are unit vectors, and every series coefficient has the one
argument |φ|² of a sampled rotation increment φ = ω̄·δt (|φ| ≥ 0.2 rad, where
lambdify_closed_form is accurate).
"""

from __future__ import annotations

import functools

import numpy as np
import sympy as sp

from .. import lie
from ..errors import imu as kernels
from ..retractions import QUAT_RIGHT, QUAT_RIGHT_SMALL_ANGLE
from . import (Factor, HandFormula, Interpretation, LazyBindings, Misprint, NotesContext, Prose, Reading,
               Step)

FAMILY = "imu"
SECTION = "7"

# A generic residual, Jacobian, increment and covariance P_B for §7.1's eqs 158 and 165 (the
# algebra holds for any), and the printed H, b of eq 165's second line.
e_g = lie.vector_symbols("e_g", 2)
J_g = lie.matrix_symbols("J_g", 2, 3)
d_gen = lie.vector_symbols("dgen", 3)
P_s = lie.vector_symbols("P_B", 3)                  # P_B = [[P0, P1], [P1, P2]]
H_s = lie.matrix_symbols("H", 3, 3)
b_s = lie.vector_symbols("b", 3)


# Eq 162's expansion, with a generic J = [J[0] J[1] J[2] J[3]] (2×10, one column per variable
# of the ten: the algebra does not depend on the sizes) and increment ΔX_k (sampled last).
J_162 = lie.matrix_symbols("J_162", 2, 10)
d_162 = lie.vector_symbols("dX_162", 10)
_BLOCKS_162 = ((0, 2), (2, 5), (5, 7), (7, 10))    # [p, q], [v, b_a, b_g] at k, then at k+1


def _eq162_blocks() -> sp.Matrix:
    """e + J[0](Δp_k, Δq_k) + J[1](Δv_k, Δb_ak, Δb_gk) + … (eq 162's last line)."""
    out = sp.Matrix(e_g)
    for a, b in _BLOCKS_162:
        out += J_162[:, a:b] * d_162[a:b, 0]
    return out


def _P_B() -> sp.Matrix:
    """The covariance P_B (2×2, symmetric; sampled positive definite)."""
    return sp.Matrix([[P_s[0], P_s[1]], [P_s[1], P_s[2]]])


def _weighted_gradient() -> sp.Matrix:
    """½ ∂/∂Δ (e + JΔ)ᵀP_B⁻¹(e + JΔ) as a column, P_B⁻¹ by its adjugate over det."""
    res = e_g + J_g * d_gen
    return (res.T * _P_B().adjugate() * res / (2 * _P_B().det())).jacobian(d_gen).T


# --- the notes' symbols ------------------------------------------------------------------
def _vec(name: str, n: int = 3) -> sp.Matrix:
    parts = "wxyz" if n == 4 else "xyz"
    return sp.Matrix([sp.Symbol(f"{name}_{parts[i]}", real=True) for i in range(n)])


def _mat(name: str) -> sp.Matrix:
    return sp.Matrix(3, 3, lambda i, j: sp.Symbol(f"{name}[{i}{j}]", real=True))


p_k, v_k, b_ak, b_gk = _vec("p_k"), _vec("v_k"), _vec("b_ak"), _vec("b_gk")
p_k1, v_k1, b_ak1, b_gk1 = _vec("p_k+1"), _vec("v_k+1"), _vec("b_ak+1"), _vec("b_gk+1")
q_k, q_k1 = _vec("q_k", 4), _vec("q_k+1", 4)
g = _vec("g")
Dt = sp.Symbol("Δt", positive=True)
alpha_h, beta_h, gamma_h = _vec("α̂"), _vec("β̂"), _vec("γ̂", 4)      # preintegrated
alpha_o, beta_o, gamma_o = _vec("α"), _vec("β"), _vec("γ", 4)        # observed (eq 152)
J_a_ba, J_a_bg, J_b_ba, J_b_bg, J_g_bg = (_mat(n) for n in ("Jα_ba", "Jα_bg", "Jβ_ba", "Jβ_bg", "Jγ_bg"))
R_bw = _mat("R^bk_w")                    # R^{b_k}_w
q_wb = _vec("q^bk_w", 4)                 # q^{b_k}_w = q_k⁻¹
bh_a, bh_g = _vec("b̂_a"), _vec("b̂_g")   # eq 150's predicted biases
b_g_plain = _vec("b_g")                  # eq 150's b_g (no time index)

# The preintegration step (eqs 153, 154, 179, 180).
a_t, a_t1, w_t, w_t1 = _vec("â_t"), _vec("â_t+1"), _vec("ω̂_t"), _vec("ω̂_t+1")
b_at, b_gt = _vec("b_at"), _vec("b_gt")
alpha_t, beta_t, gamma_t = _vec("α̂_t"), _vec("β̂_t"), _vec("γ̂_t", 4)
dt = sp.Symbol("δt", positive=True)
n_a, n_g = _vec("n_a"), _vec("n_g")
phi = _vec("φ")                          # rotation increment ω̄·δt of one step (sampled)
D_w = _vec("Δω")                         # ½(ω̂_t+1 − ω̂_t) (sampled)
R_t = _mat("R_t")                        # R{γ̂_t} (sampled as a Cayley rotation)
c_t = _vec("c_t")                        # its Cayley vector
E_phi = _mat("E")                        # Exp(φ), bound
Jr_phi = _mat("Jr")                      # J_r(φ), bound
R_k_179, R_k1_179 = _mat("R_k"), _mat("R_k+1")   # eq 179's R_k, R_{k+1}
F_t = sp.Matrix(15, 15, lambda i, j: sp.Symbol(f"F_t[{i},{j}]", real=True))   # eq 180's F_t
w_rate, a_rate = _vec("dω/dt"), _vec("da/dt")    # reading rates (eq 180's first-order reading)

_ZERO3 = sp.zeros(3, 3)
_I3 = sp.eye(3)
_IDENTITY_Q = sp.Matrix([1, 0, 0, 0])
_ROWS = ("δα", "δθ", "δβ", "δb_a", "δb_g")


# --- quaternion notation ------------------------------------------------------------------
def _conj(q) -> sp.Matrix:
    return lie.quat_conjugate(q)


def _mul(*qs) -> sp.Matrix:
    out = sp.Matrix(qs[0])
    for q in qs[1:]:
        out = lie.quat_multiply(out, q)
    return out


_P = _vec("_p", 4)


def q_left(q) -> sp.Matrix:
    """[q]_L with q ⊗ p = [q]_L·p (4×4), by differentiating the product."""
    return lie.quat_multiply(sp.Matrix(q), _P).jacobian(list(_P))


def q_right(q) -> sp.Matrix:
    """[q]_R with p ⊗ q = [q]_R·p (4×4), by differentiating the product."""
    return lie.quat_multiply(_P, sp.Matrix(q)).jacobian(list(_P))


def _br(M) -> sp.Matrix:
    """The lower-right 3×3 block (the notes' subscript 3×3)."""
    return sp.Matrix(M)[1:4, 1:4]


def _xyz(q) -> sp.Matrix:
    return sp.Matrix(q)[1:4, 0]


# --- the kernel's error and its Jacobians --------------------------------------------------
def _error_inputs(**overrides) -> dict:
    """imu_error's inputs in the notes' symbols, at the linearisation point b_lin = b_k."""
    inputs = dict(
        p_i=p_k, q_i=q_k, v_i=v_k, ba_i=b_ak, bg_i=b_gk,
        p_j=p_k1, q_j=q_k1, v_j=v_k1, ba_j=b_ak1, bg_j=b_gk1,
        alpha=alpha_h, beta=beta_h, gamma=gamma_h, ba_lin=b_ak, bg_lin=b_gk,
        J_alpha_ba=J_a_ba, J_alpha_bg=J_a_bg, J_beta_ba=J_b_ba, J_beta_bg=J_b_bg,
        J_gamma_bg=J_g_bg, delta_t=Dt, gravity=g)
    inputs.update(overrides)
    return inputs


def _doit(M: sp.Matrix) -> sp.Matrix:
    return M.applyfunc(lambda e: sp.expand(sp.sympify(e).doit()))


@functools.cache
def kernel_error() -> sp.Matrix:
    """e (15×1) of the kernel ImuError at δb = 0."""
    return _doit(kernels.imu_error(**_error_inputs()))


@functools.cache
def _corrected_gamma() -> sp.Matrix:
    """The kernel's bias-corrected γ̂_c at δb = 0."""
    i = _error_inputs()
    _, _, gamma_c = kernels.bias_corrected_preintegration(
        i["alpha"], i["beta"], i["gamma"], i["ba_i"], i["bg_i"], i["ba_lin"], i["bg_lin"],
        i["J_alpha_ba"], i["J_alpha_bg"], i["J_beta_ba"], i["J_beta_bg"], i["J_gamma_bg"])
    return _doit(gamma_c)


@functools.cache
def quaternion_error() -> sp.Matrix:
    """The error with its rotation row as the quaternion γ̂_c⁻¹ ⊗ q_k⁻¹ ⊗ q_{k+1} (16×1),
    the form of eqs 150, 156, 169: the kernel's rows α, β, b and the kernel's γ̂_c."""
    e = kernel_error()
    rot = _mul(_conj(_corrected_gamma()), _conj(q_k), q_k1)
    return sp.Matrix.vstack(e[0:3, 0], e[6:9, 0], rot, e[9:15, 0])


@functools.cache
def kernel_observation() -> sp.Matrix:
    """z of eq 152 from the kernel: its e with nothing preintegrated (α̂ = β̂ = 0, γ̂ = 1,
    J = 0) in rows α, β, b; the rotation row as the quaternion q_k⁻¹ ⊗ q_{k+1} (16×1)."""
    zero = dict(alpha=sp.zeros(3, 1), beta=sp.zeros(3, 1), gamma=_IDENTITY_Q,
                **{n: _ZERO3 for n in ("J_alpha_ba", "J_alpha_bg", "J_beta_ba", "J_beta_bg",
                                        "J_gamma_bg")})
    e = _doit(kernels.imu_error(**_error_inputs(**zero)))
    return sp.Matrix.vstack(e[0:3, 0], e[6:9, 0], _mul(_conj(q_k), q_k1), e[9:15, 0])


_KERNEL_NAMES = {"p_i": p_k, "q_i": q_k, "v_i": v_k, "ba_i": b_ak, "bg_i": b_gk,
                 "p_j": p_k1, "q_j": q_k1, "v_j": v_k1, "ba_j": b_ak1, "bg_j": b_gk1}


def _jacobian_of(error_fn, wrt, retraction) -> sp.Matrix:
    """d error(x ⊞ δ)/dδ at δ = 0 for the inputs wrt (kernel names) and a retraction; the
    bias the preintegration was linearised at stays b_k (unperturbed)."""
    d = sp.Matrix(retraction.dim, 1, lambda i, _: sp.Symbol(f"_delta{i}", real=True))
    moved = retraction.apply([_KERNEL_NAMES[w] for w in wrt], d)
    inputs = _error_inputs(**dict(zip(wrt, moved)))
    inputs.update(ba_lin=b_ak, bg_lin=b_gk)
    e = error_fn(inputs)
    return _doit(e.jacobian(list(d)).xreplace({x: 0 for x in d}))


def _kernel_error_fn(inputs):
    return kernels.imu_error(**inputs)


def _quaternion_error_fn(inputs):
    e = kernels.imu_error(**inputs)
    _, _, gamma_c = kernels.bias_corrected_preintegration(
        inputs["alpha"], inputs["beta"], inputs["gamma"], inputs["ba_i"], inputs["bg_i"],
        inputs["ba_lin"], inputs["bg_lin"], inputs["J_alpha_ba"], inputs["J_alpha_bg"],
        inputs["J_beta_ba"], inputs["J_beta_bg"], inputs["J_gamma_bg"])
    rot = _mul(_conj(gamma_c), _conj(inputs["q_i"]), inputs["q_j"])
    return sp.Matrix.vstack(e[0:3, 0], e[6:9, 0], rot, e[9:15, 0])


@functools.cache
def kernel_jacobian(k: int) -> sp.Matrix:
    """J[k] of the kernel ImuError (k = 0..3), for the kernel's own retraction."""
    spec = kernels.ERROR_KERNEL.jacobians[k]
    return _jacobian_of(_kernel_error_fn, spec.wrt, spec.retraction)


_RAW_GROUPS = (("p_i", "q_i"), ("v_i", "ba_i", "bg_i"), ("p_j", "q_j"), ("v_j", "ba_j", "bg_j"))


def _raw_jacobian(error_fn) -> sp.Matrix:
    """∂e/∂ of the raw parameters [p_k, q_k | v_k, b_ak, b_gk | p_k+1, q_k+1 | …] (q ← q + δq),
    every input perturbed additively at once (one evaluation); b_lin stays b_k."""
    names = [name for group in _RAW_GROUPS for name in group]
    sizes = [4 if name.startswith("q") else 3 for name in names]
    d = sp.Matrix(sum(sizes), 1, lambda i, _: sp.Symbol(f"_delta{i}", real=True))
    moved, k = {}, 0
    for name, n in zip(names, sizes):
        moved[name] = _KERNEL_NAMES[name] + d[k:k + n, 0]
        k += n
    inputs = _error_inputs(**moved)
    inputs.update(ba_lin=b_ak, bg_lin=b_gk)
    return _doit(error_fn(inputs).jacobian(list(d)).xreplace({x: 0 for x in d}))


def _rotation_columns(error_fn, retraction) -> sp.Matrix:
    """[∂e/∂δθ_k | ∂e/∂δθ_k+1] for q ← q ⊞ δθ."""
    return sp.Matrix.hstack(_jacobian_of(error_fn, ("q_i",), retraction),
                            _jacobian_of(error_fn, ("q_j",), retraction))


# --- the printed error -------------------------------------------------------------------
def _observed_alpha():
    return R_bw * (p_k1 - p_k - v_k * Dt + g * Dt**2 / 2)


def _observed_beta():
    return R_bw * (v_k1 - v_k + g * Dt)


def _eq156() -> sp.Matrix:
    return sp.Matrix.vstack(_observed_alpha() - alpha_h, _observed_beta() - beta_h,
                            _mul(_conj(gamma_h), _conj(q_k), q_k1), b_ak1 - b_ak, b_gk1 - b_gk)


def _eq174() -> sp.Matrix:
    return sp.Matrix.vstack(_observed_alpha() - alpha_h,
                            2 * _xyz(_mul(_conj(gamma_h), _conj(q_k), q_k1)),
                            _observed_beta() - beta_h, b_ak1 - b_ak, b_gk1 - b_gk)


def _printed_error_fn(inputs):
    """Eq 169's printed e (eq 156's form) as a function of the kernel's inputs, for ∂/∂; α̂,
    β̂, γ̂ are the preintegration at the current bias, which J[1]'s −J^α_ba, … differentiate:
    the kernel's first-order α̂_c(b_k), β̂_c(b_k), γ̂_c(b_k)."""
    i = inputs
    alpha_c, beta_c, gamma_c = kernels.bias_corrected_preintegration(
        i["alpha"], i["beta"], i["gamma"], i["ba_i"], i["bg_i"], i["ba_lin"], i["bg_lin"],
        i["J_alpha_ba"], i["J_alpha_bg"], i["J_beta_ba"], i["J_beta_bg"], i["J_gamma_bg"])
    R = lie.quat_to_rotation(i["q_i"]).T
    dt_ = i["delta_t"]
    return sp.Matrix.vstack(
        R * (i["p_j"] - i["p_i"] - i["v_i"] * dt_ + g * dt_**2 / 2) - alpha_c,
        R * (i["v_j"] - i["v_i"] + g * dt_) - beta_c,
        _mul(_conj(gamma_c), _conj(i["q_i"]), i["q_j"]),
        i["ba_j"] - i["ba_i"], i["bg_j"] - i["bg_i"])


def _printed_error_small_angle_rotation_columns() -> sp.Matrix:
    """Eq 170 applied to eq 169's e: ∂e/∂θ with q ↦ q ⊗ [1, ½θ] (eq 168's local increment)."""
    return _rotation_columns(_printed_error_fn, QUAT_RIGHT_SMALL_ANGLE)


# --- blocks of J[0]..J[3] as printed ---------------------------------------------------------
_C_HAT = _mul(_conj(gamma_h), _conj(q_k), q_k1)       # (γ̂)⁻¹ ⊗ (q_k)⁻¹ ⊗ q_k+1, as printed

_J_BLOCKS = {
    0: ("175", ("p_k", "θ_k"), (
        (-R_bw, lambda: lie.hat(_observed_alpha())),
        (_ZERO3, lambda: _br(q_right(gamma_o) * q_left(_mul(_conj(q_k1), q_wb)))),
        (_ZERO3, lambda: lie.hat(R_bw * (p_k1 - p_k + g * Dt))),
        (_ZERO3, _ZERO3),
        (_ZERO3, _ZERO3))),
    1: ("176", ("v_k", "b_ak", "b_gk"), (
        (-R_bw * Dt, -J_a_ba, -J_a_bg),
        (_ZERO3, _ZERO3, lambda: -_br(q_right(_C_HAT)) * J_g_bg),
        (-R_bw, -J_b_ba, -J_b_bg),
        (_ZERO3, -_I3, _ZERO3),
        (_ZERO3, _ZERO3, -_I3))),
    2: ("177", ("p_k+1", "θ_k+1"), (
        (R_bw, _ZERO3),
        (_ZERO3, lambda: q_left(_C_HAT)),              # printed [·]_L, no 3×3 subscript
        (_ZERO3, _ZERO3),
        (_ZERO3, _ZERO3),
        (_ZERO3, _ZERO3))),
    3: ("178", ("v_k+1", "b_ak+1", "b_gk+1"), (
        (_ZERO3, _ZERO3, _ZERO3),
        (_ZERO3, _ZERO3, _ZERO3),
        (R_bw, _ZERO3, _ZERO3),
        (_ZERO3, _I3, _ZERO3),
        (_ZERO3, _ZERO3, _I3))),
}

_BLOCK_REMARKS = {
    (0, 1, 1): ("Printed [γ]_R [(q^w_{b_k+1})⁻¹ ⊗ q^{b_k}_w]_{L,3×3}: a 4×4 matrix times a 3×3 one "
                "cannot be formed; the subscript 3×3 is read as applying to the product (the lower-right "
                "block of [γ]_R·[…]_L, as VINS-Mono's bottomRightCorner does). Against the derived "
                "−[q_k+1⁻¹ ⊗ q_k]_L[γ̂]_R (lower-right 3×3) the printed block has no minus sign, the "
                "observation γ for the preintegrated γ̂, and q^{b_k}_w = q_k⁻¹ where q^w_{b_k} = q_k "
                "belongs."),
    (0, 2, 1): ("Printed [R^{b_k}_w(p_k+1 − p_k + g^wΔt_k)]×: the row is e_β = R^{b_k}_w(v_k+1 − v_k + "
                "g^wΔt_k) − β̂, whose rotation derivative is [R^{b_k}_w(v_k+1 − v_k + g^wΔt_k)]×."),
    (1, 1, 2): ("Exact at the linearisation point δb_g = 0, where the first-order correction "
                "γ̂_c = γ̂ ⊗ Exp(J^γ_bg·δb_g) is differentiated; away from it the derivative also "
                "depends on how γ̂_c is formed.",),
    (2, 1, 1): ("Printed [·]_L without the subscript 3×3 that eqs 175 and 176 carry: 4×4 in a 3×3 "
                "slot of the 15×6 J[2]. Its lower-right 3×3 block is the derived one.",),
}


def _block_value(entry):
    return entry() if callable(entry) else entry


def _jacobian_block_formulas() -> tuple[HandFormula, ...]:
    out = []
    for k, (equation, columns, rows) in _J_BLOCKS.items():
        offsets = [0]
        for c in columns:
            offsets.append(offsets[-1] + 3)
        for r, row in enumerate(rows):
            for c, entry in enumerate(row):
                r0, c0 = 3 * r, offsets[c]
                remarks = _BLOCK_REMARKS.get((k, r, c), ())
                remarks = (remarks,) if isinstance(remarks, str) else remarks
                alternatives = ()
                if (k, r, c) == (2, 1, 1):
                    alternatives = (Reading(
                        "∂(γ̂⁻¹ ⊗ q_k⁻¹ ⊗ q_k+1)/∂δq for q_k+1 ← q_k+1 ⊗ δq in the raw 4 coordinates of "
                        "δq at δq = 1 (4×4)",
                        lambda: _doit(_quaternion_increment_jacobian()),
                        convention="the quaternion-valued error row of eq 169 and a raw 4-coordinate "
                                   "increment, not eq 174's 3-dim row and δθ"),)
                out.append(HandFormula(
                    family=FAMILY, equation=f"{equation}[{r},{c}]", section="7.2.1",
                    quantity=f"J[{k}] {_ROWS[r]}/δ{columns[c]}",
                    notes_name=rf"\partial e_{{{_ROWS[r]}}}/\partial {columns[c]}",
                    notes=lambda entry=entry: sp.Matrix(_block_value(entry)),
                    claim=Reading(
                        f"block ({_ROWS[r]}, {columns[c]}) of J[{k}] = ∂e/∂δ{columns[c]} of the kernel "
                        "ImuError, p ← p + δp, q ← q ⊗ Exp(δθ) (eq 168), at δb = 0",
                        lambda k=k, r0=r0, c0=c0: kernel_jacobian(k)[r0:r0 + 3, c0:c0 + 3]),
                    alternatives=alternatives,
                    index_note=(f"Block row {r} ({_ROWS[r]}, rows {r0}–{r0 + 2} of J[{k}]), block column "
                                f"{c} ({columns[c]}, columns {c0}–{c0 + 2}); entries indexed within the block."),
                    remarks=remarks))
    return tuple(out)


def _quaternion_increment_jacobian() -> sp.Matrix:
    """d(γ̂⁻¹ ⊗ q_k⁻¹ ⊗ (q_k+1 ⊗ δq))/dδq, the raw 4×4 Jacobian at δq = 1 (derived by
    differentiating the kernel-side quaternion error in δq's coordinates)."""
    dq = sp.Matrix(4, 1, lambda i, _: sp.Symbol(f"_dq{i}", real=True))
    inputs = _error_inputs(q_j=_mul(q_k1, dq))
    rot = _quaternion_error_fn(inputs)[6:10, 0]
    return rot.jacobian(list(dq)).xreplace(dict(zip(dq, (1, 0, 0, 0))))


# --- the preintegration step (eqs 153, 154) --------------------------------------------------
def _step_readings(step=None):
    """The kernel's step inputs in the notes' symbols (ω̂ bound through φ and Δω)."""
    return dict(alpha=alpha_t, beta=beta_t, gamma=gamma_t, acc_0=a_t, gyr_0=w_t, acc_1=a_t1,
                gyr_1=w_t1, ba=b_at, bg=b_gt, dt=dt if step is None else step)


@functools.cache
def kernel_step() -> sp.Matrix:
    """(α̂, β̂, γ̂)_{t+1} of the kernel's mid-point step (10×1), ω̂ bound through φ."""
    out = kernels.midpoint_step(**_bound_step_inputs())
    return sp.Matrix.vstack(*out)


def _bound_step_inputs():
    i = _step_readings()
    i["gyr_0"] = phi / dt + b_gt - D_w
    i["gyr_1"] = phi / dt + b_gt + D_w
    return i


def _first_order_increment(M: sp.Matrix) -> sp.Matrix:
    """M with each Exp(x) = [cos(|x|/2), sin(|x|/2)/|x|·x] replaced by its first-order Taylor
    polynomial [1, x/2] (eq 172; lie.truncated_in_scale gives the same, tested)."""
    return M.replace(lambda e: isinstance(e, lie.HalfAngleCos), lambda e: sp.Integer(1)).replace(
        lambda e: isinstance(e, lie.HalfAngleSinOverTheta), lambda e: sp.Rational(1, 2))


def _eq154(middle_gamma: bool = False, beta_form: bool = False) -> sp.Matrix:
    dq = sp.Matrix([1]).col_join((w_t + w_t1 - 2 * b_gt) * dt / 4)
    gamma_next = _mul(gamma_t, dq)
    mid = (lie.quat_to_rotation(gamma_t) * (a_t - b_at)
           + lie.quat_to_rotation(gamma_next) * (a_t1 - b_at))
    beta_next = beta_t + mid * dt / 2
    alpha_next = (alpha_t + (beta_t + beta_next) * dt / 2 if beta_form
                  else alpha_t + beta_t * dt + mid * dt**2 / 4)
    if middle_gamma:
        # "γ̂_t+1 = γ̂_t ⊗ γ̂_t+1": the right-hand γ̂_t+1 read as the equation's own γ̂_t+1
        gamma_next = _mul(gamma_t, gamma_next)
    return sp.Matrix.vstack(alpha_next, beta_next, gamma_next)


@functools.cache
def kernel_rates() -> sp.Matrix:
    """d/dδt of the kernel's step at δt = 0 with a constant, noisy reading (â, ω̂) held over
    the step: the rates of (α̂, β̂, γ̂) at t (10×1)."""
    h = sp.Symbol("_h", positive=True)
    i = dict(alpha=alpha_t, beta=beta_t, gamma=gamma_t, acc_0=a_t - n_a, gyr_0=w_t - n_g,
             acc_1=a_t - n_a, gyr_1=w_t - n_g, ba=b_at, bg=b_gt, dt=h)
    out = sp.Matrix.vstack(*kernels.midpoint_step(**i))
    return _doit(out.diff(h).xreplace({h: 0}))


def _eq153_rates() -> sp.Matrix:
    body_rate = w_t - b_gt - n_g
    omega_R = q_right(sp.Matrix([0]).col_join(body_rate))      # Ω_R(·) read as [·]_R
    return sp.Matrix.vstack(beta_t, lie.quat_to_rotation(gamma_t) * (a_t - b_at - n_a),
                            omega_R * gamma_t / 2)


# --- error-state transition (eqs 179, 180): derived in derive/errors/imu.py ---------------
@functools.cache
def discrete_transition() -> tuple[sp.Matrix, sp.Matrix]:
    """(F, V) of one mid-point step (15×15, 15×18) in the notes' symbols: the kernel
    module's transition_in_rotation_form with R_t = R{γ̂_t}, E = Exp(φ), J_r = J_r(φ) as
    symbol matrices (bound in the context)."""
    return kernels.transition_in_rotation_form(R_t, E_phi, Jr_phi, a_t, a_t1, b_at, dt)


@functools.cache
def continuous_transition() -> sp.Matrix:
    """F_c (15×15) in the notes' symbols: the kernel module's continuous_transition."""
    return kernels.continuous_transition(R_t, a_t, w_t, b_at, b_gt)


def _first_order_in_dt(M: sp.Matrix) -> sp.Matrix:
    """M(δt) with φ = ω̄·δt, ω̄ = ω̂_t + ½δt·dω/dt − b_g, â_t+1 = â_t + δt·da/dt (readings that
    change by O(δt)), to first order in δt: M(0) + δt·M'(0)."""
    w_bar = w_t + dt * w_rate / 2 - b_gt
    sub = {**dict(zip(E_phi, lie.so3_exp(w_bar * dt))),
           **dict(zip(Jr_phi, lie.so3_right_jacobian(w_bar * dt))),
           **dict(zip(a_t1, a_t + dt * a_rate))}
    s = sp.Symbol("_s", positive=True)
    Ms = M.xreplace(sub).xreplace({dt: s})
    M0 = _doit(Ms.xreplace({s: 0}))
    M1 = _doit(Ms.diff(s).xreplace({s: 0}))
    return (M0 + dt * M1).applyfunc(sp.expand)


def _eq179_printed_F() -> sp.Matrix:
    """Eq 179's F as printed: blank cells 0; the named blocks F_ij as 3×3 of symbols."""
    named = {(0, 1): "F_01", (0, 3): "F_03", (0, 4): "F_04", (1, 1): "F_11", (2, 1): "F_21",
             (2, 3): "F_23", (2, 4): "F_24"}
    explicit = {(0, 0): _I3, (0, 2): dt * _I3, (1, 4): -dt * _I3, (2, 2): _I3,
                (3, 2): _I3, (4, 3): _I3}          # rows 3, 4: the I as printed (columns 2, 3)
    F = sp.zeros(15, 15)
    for (r, c), name in named.items():
        F[3 * r:3 * r + 3, 3 * c:3 * c + 3] = _mat(name)
    for (r, c), M in explicit.items():
        F[3 * r:3 * r + 3, 3 * c:3 * c + 3] = M
    return F


_F_NAMED = ((0, 1), (0, 3), (0, 4), (1, 1), (2, 1), (2, 3), (2, 4))
_F_NAMED_SYMBOLS = tuple(s for r, c in _F_NAMED for s in _mat(f"F_{r}{c}"))   # named, never given
_G_SYMBOLS = tuple(s for n in ("G_00", "G_01", "G_02", "G_03", "G_21", "G_23") for s in _mat(n))


def _mask_named(M: sp.Matrix) -> sp.Matrix:
    M = sp.Matrix(M)
    for r, c in _F_NAMED:
        M[3 * r:3 * r + 3, 3 * c:3 * c + 3] = _ZERO3
    return M


def _eq179_printed_V() -> sp.Matrix:
    """Eq 179's noise matrix as printed: two block rows, four block columns."""
    G = {n: _mat(n) for n in ("G_00", "G_01", "G_02", "G_03", "G_21", "G_23")}
    top = sp.Matrix.hstack(G["G_00"], G["G_01"], G["G_02"], G["G_03"])
    bottom = sp.Matrix.hstack(-R_k_179 * dt / 2, G["G_21"], -R_k1_179 * dt / 2, G["G_23"])
    return top.col_join(bottom)


# --- eqs 163, 167, 168: the variable groups of J[0]..J[3] and the state update ------------------
_GROUP_TEXT = ("[p_k, q_k]", "[v_k, b_ak, b_gk]", "[p_k+1, q_k+1]", "[v_k+1, b_ak+1, b_gk+1]")
_PRINTED_GROUPS = ((p_k, q_k), (v_k, b_ak, b_gk), (p_k1, q_k1), (v_k1, b_ak1, b_gk1))   # eq 163 as printed


def _kernel_group(k: int) -> sp.Matrix:
    """The inputs the kernel ImuError's J[k] differentiates by (its JacobianSpec.wrt), stacked."""
    return sp.Matrix.vstack(*(_KERNEL_NAMES[w] for w in kernels.ERROR_KERNEL.jacobians[k].wrt))


# The increments Δx* of eqs 167–168 (sampled; drawn last in `sample`): Δp, Δv, Δb_a, Δb_g and
# the rotation vector δθ of each time, and the printed quaternion increment Δq* = Exp(δθ)
# (eq 171) bound to it.
_STATE = ("p_k", "q_k", "v_k", "b_ak", "b_gk", "p_k+1", "q_k+1", "v_k+1", "b_ak+1", "b_gk+1")
_STATE_VALUES = (p_k, q_k, v_k, b_ak, b_gk, p_k1, q_k1, v_k1, b_ak1, b_gk1)
_INCREMENT = {name: _vec(f"Δ{name}*", 4 if name.startswith("q") else 3) for name in _STATE}
_DTHETA = {"q_k": _vec("δθ_k"), "q_k+1": _vec("δθ_k+1")}
_UPDATE_BINDINGS = {s: e for name, th in _DTHETA.items()
                    for s, e in zip(_INCREMENT[name], lie.quat_exp(th))}


def _printed_update(k: int) -> sp.Matrix:
    """Line k + 1 of eqs 167–168 as eq 168 defines ⊕: x ⊗ Δx* for a quaternion, else x + Δx*."""
    name, x = _STATE[k], _STATE_VALUES[k]
    return _mul(x, _INCREMENT[name]) if name.startswith("q") else x + _INCREMENT[name]


def _printed_updates() -> sp.Matrix:
    return sp.Matrix.vstack(*(_printed_update(k) for k in range(len(_STATE))))


def _kernel_updates() -> sp.Matrix:
    """The states after ImuError's own retractions of J[0]..J[3] (derive/retractions.py), with
    the increment δ = [Δp; δθ] or [Δv; Δb_a; Δb_g] of each group, stacked in the printed order."""
    out = []
    for spec in kernels.ERROR_KERNEL.jacobians:
        delta = sp.Matrix.vstack(*(_DTHETA[_KNAME[w]] if _KNAME[w].startswith("q") else _INCREMENT[_KNAME[w]]
                                   for w in spec.wrt))
        out.extend(spec.retraction.apply([_KERNEL_NAMES[w] for w in spec.wrt], delta))
    return sp.Matrix.vstack(*out)


_KNAME = {"p_i": "p_k", "q_i": "q_k", "v_i": "v_k", "ba_i": "b_ak", "bg_i": "b_gk",
          "p_j": "p_k+1", "q_j": "q_k+1", "v_j": "v_k+1", "ba_j": "b_ak+1", "bg_j": "b_gk+1"}
_ROWS_OF = {}
_row = 0
for _name in _STATE:
    _ROWS_OF[_name] = (_row, _row + (4 if _name.startswith("q") else 3))
    _row = _ROWS_OF[_name][1]
del _row, _name


def _update_steps(op: str, local: str) -> tuple:
    steps = []
    for k, name in enumerate(_STATE[:-1]):
        sign = op if op == "⊕" else "⊗" if name.startswith("q") else "+"
        note = f" {local}" if (local and name.startswith("q")) else ""
        steps.append(Step(f"line {k + 1}, {name} ← {name} {sign} Δ{name}*{note}",
                          (lambda k=k: _printed_update(k)), rows=_ROWS_OF[name]))
    return tuple(steps)


_UPDATE_CLAIM = Reading(
    "the states after the kernel ImuError's retractions of J[0]..J[3] (p ← p + δp, q ← q ⊗ Exp(δθ), "
    "v and biases additive), Δq* = Exp(δθ) the quaternion of the rotation increment (eq 171)",
    _kernel_updates)
_UPDATE_INDEX = ("Rows in the printed order: p_k 0–2, q_k 3–6, v_k 7–9, b_ak 10–12, b_gk 13–15, then "
                 "the same for k+1 (16–31); random increments, |δθ| ∈ [0.2, 1.5] rad.")


# --- readings shared by several formulas ----------------------------------------------------
_AT_LIN = "at the linearisation point δb = 0"
_QUAT_ERROR = Reading(
    "the error with the rotation row as the quaternion γ̂⁻¹ ⊗ q_k⁻¹ ⊗ q_k+1 (16×1): the kernel "
    f"ImuError's rows α, β, b and its γ̂_c, {_AT_LIN}", quaternion_error)


def _observation_bindings() -> dict:
    z = kernel_observation()
    return {**dict(zip(alpha_o, z[0:3, 0])), **dict(zip(beta_o, z[3:6, 0])),
            **dict(zip(gamma_o, z[6:10, 0]))}


_ALL_FORMULAS = (
    HandFormula(
        family=FAMILY, equation="150", section="7", quantity="e_B",
        notes_name=r"\mathbf{z}\ominus\hat{\mathbf{z}}",
        notes=lambda: sp.Matrix.vstack(alpha_o - alpha_h, beta_o - beta_h, _mul(gamma_o, gamma_h),
                                       b_ak - bh_a, b_g_plain - bh_g),
        claim=_QUAT_ERROR, on_mismatch="inconsistent",
        contradicts="eq 156 (and eq 174), where the same z ⊖ ẑ has γ̂⁻¹ ⊗ γ in the rotation row and "
                    "b_{a_k+1} − b_{a_k}, b_{g_k+1} − b_{g_k} in the bias rows",
        interpretations=(
            Interpretation(b_g_plain[0], b_gk[0], "the nomenclature's x_k = [p, v, q, b_a, b_g]"),
            Interpretation(b_g_plain[1], b_gk[1], "the same"),
            Interpretation(b_g_plain[2], b_gk[2], "the same")),
        index_note=("Rows 0–2 α, 3–5 β, 6–9 the rotation quaternion [w, x, y, z], 10–12 b_a, 13–15 b_g "
                    "(the notes' order, before eq 174 swaps β and γ)."),
        remarks=("α, β, γ are the observation of eq 152, α̂, β̂, γ̂ the preintegration, b̂_a = b̂_g = 0 "
                 "the prediction of eq 155. The rotation row γ ⊗ γ̂ is not a difference (it is not the "
                 "identity when γ = γ̂); the bias rows print the state b_{a_k} where z's b_{a_k+1} − "
                 "b_{a_k} belongs.",)),
    HandFormula(
        family=FAMILY, equation="151", section="7", quantity="kinematics",
        notes_name=r"\text{LHS} - \text{RHS}",
        notes=lambda: sp.Matrix.vstack(
            R_bw * p_k1 - (R_bw * (p_k + v_k * Dt - g * Dt**2 / 2) + alpha_o),
            R_bw * v_k1 - (R_bw * (v_k - g * Dt) + beta_o),
            _mul(q_wb, q_k1) - gamma_o),
        claim=Reading("0, with α, β, γ the observation z of eq 152 as the kernel computes it (its e with "
                      "nothing preintegrated; γ = q_k⁻¹ ⊗ q_k+1)", lambda: sp.zeros(10, 1),
                      bindings={}),
        on_mismatch="inconsistent", contradicts="eq 152's observation z",
        index_note="Each line as left side − right side: rows 0–2 position, 3–5 velocity, 6–9 rotation.",
        line=3, printed_text="q_w^{b_k} ⊗ q_{b_k+1}^w = γ (rows 6–9), compared stacked under lines 1 and 2",
        steps=(Step("line 1, R_w^{b_k}p_{b_k+1} = R_w^{b_k}(p_{b_k} + v_{b_k}Δt − ½gΔt_k²) + α",
                    lambda: R_bw * p_k1 - (R_bw * (p_k + v_k * Dt - g * Dt**2 / 2) + alpha_o), rows=(0, 3)),
               Step("line 2, R_w^{b_k}v_{b_k+1} = R_w^{b_k}(v_{b_k} − gΔt_k) + β",
                    lambda: R_bw * v_k1 - (R_bw * (v_k - g * Dt) + beta_o), rows=(3, 6))),
        remarks=("Line 1 writes Δt for Δt_k.",)),
    HandFormula(
        family=FAMILY, equation="152", section="7", quantity="z",
        notes_name=r"\mathbf{z}_{b_{k+1}}^{b_k}",
        notes=lambda: sp.Matrix.vstack(_observed_alpha(), _observed_beta(), _mul(_conj(q_k), q_k1),
                                       b_ak1 - b_ak, b_gk1 - b_gk),
        claim=Reading("the observation: the kernel ImuError's e with nothing preintegrated (α̂ = β̂ = 0, "
                      "γ̂ = 1, J = 0), the rotation row as the quaternion q_k⁻¹ ⊗ q_k+1", kernel_observation),
        index_note="Rows 0–2 α, 3–5 β, 6–9 γ [w, x, y, z], 10–15 the bias differences."),
    HandFormula(
        family=FAMILY, equation="153", section="7", quantity="preintegration_rates",
        notes_name=r"\dot{\hat\alpha}, \dot{\hat\beta}, \dot{\hat\gamma}",
        notes=_eq153_rates,
        claim=Reading("the rates of (α̂, β̂, γ̂) at t: d/dδt at δt = 0 of the kernel's mid-point step "
                      "with the noisy reading (â_t − n_a, ω̂_t − n_g) held over the step", kernel_rates),
        index_note=("What is checkable: the integrands, as rates. Rows 0–2 dα̂/dt (the inner integral "
                    "of the double integral, β̂), 3–5 dβ̂/dt = R_t^{b_k}(â_t − b_at − n_a), 6–9 dγ̂/dt = "
                    "½Ω_R(ω̂_t − b_gt − n_g)γ̂_t. R_t^{b_k} is R{γ̂_t}."),
        line=3, printed_text="γ̂ = ∫ ½Ω_R(ω̂_t − b_gt − n_g)γ_t dt by its integrand (rows 6–9), stacked under lines 1 and 2",
        steps=(Step("line 1, α̂ = ∬ R_t(â_t − b_at − n_a) dt², by its outer integrand β̂",
                    lambda: _eq153_rates()[0:3, :], rows=(0, 3)),
               Step("line 2, β̂ = ∫ R_t(â_t − b_at − n_a) dt, by its integrand",
                    lambda: _eq153_rates()[3:6, :], rows=(3, 6))),
        remarks=("Ω_R(ω) is not defined in the notes; it is read as [ω]_R of the pure quaternion "
                 "[0, ω], so that ½Ω_R(ω)γ = ½γ ⊗ [0, ω] (the body-rate kinematics of a Hamilton "
                 "quaternion).",
                 "The limits and the double integral ∬ dt² (which needs an inner upper limit) are not "
                 "compared, only the integrands.")),
    HandFormula(
        family=FAMILY, equation="154", section="7", quantity="midpoint_step",
        notes_name=r"(\hat\alpha, \hat\beta, \hat\gamma)_{t+1}",
        notes=_eq154,
        claim=Reading("the kernel ImuPreintegrationStep's mid-point step (γ̂_t+1 = γ̂_t ⊗ Exp(ω̄δt), "
                      "ω̄ = ½(ω̂_t + ω̂_t+1) − b_g)", kernel_step),
        alternatives=(Reading(
            "the kernel's step with the first-order increment [1, ½ω̄δt] of eq 172 in place of Exp(ω̄δt), "
            "not normalised", lambda: _first_order_increment(kernel_step()),
            convention="the small-angle quaternion increment [1, ½ω̄δt] (VINS-Mono normalises it "
                       "afterwards)"),),
        line=2, printed_text=("lines 2–4 stacked: α̂_t+1 (line 2's form), β̂_t+1 (line 3), γ̂_t+1 "
                              "(line 4's last form, γ̂_t ⊗ [1; ¼(ω̂_t + ω̂_t+1 − 2b_gt)δt])"),
        steps=(Step("line 1, α̂_t + ½(β̂_t + β̂_t+1)δt", lambda: _eq154(beta_form=True)),
               Step("line 3, β̂_t + ½[R{γ̂_t}(â_t − b_at) + R{γ̂_t+1}(â_t+1 − b_at)]δt",
                    lambda: _eq154()[3:6, :], rows=(3, 6)),
               Step("line 4, middle: γ̂_t ⊗ γ̂_t+1", lambda: _eq154(middle_gamma=True))),
        index_note="Rows 0–2 α̂_t+1, 3–5 β̂_t+1, 6–9 γ̂_t+1 [w, x, y, z]. R{γ̂} is R(γ̂) of q ⊗ X ⊗ q*.",
        remarks=("The middle of line 4 writes γ̂_t+1 on both sides; the increment γ̂_t⁻¹ ⊗ γ̂_t+1 is "
                 "meant.",)),
    HandFormula(
        family=FAMILY, equation="155", section="7", quantity="z_hat",
        notes_name=r"\hat{\mathbf{z}}_{b_{k+1}}^{b_k}",
        notes=lambda: sp.Matrix.vstack(alpha_h, beta_h, gamma_h, sp.zeros(6, 1)),
        claim=Reading("the prediction that z ⊖ ẑ equals the kernel's e: z − e in the rows α, β, b (z of "
                      f"eq 152 as the kernel computes it) and the kernel's γ̂_c, {_AT_LIN}",
                      lambda: sp.Matrix.vstack(
                          kernel_observation()[0:6, 0] - sp.Matrix.vstack(kernel_error()[0:3, 0],
                                                                          kernel_error()[6:9, 0]),
                          _corrected_gamma(),
                          kernel_observation()[10:16, 0] - kernel_error()[9:15, 0])),
        index_note="Rows 0–2 α̂, 3–5 β̂, 6–9 γ̂, 10–15 the predicted bias differences."),
    HandFormula(
        family=FAMILY, equation="156", section="7", quantity="e_B",
        notes_name=r"\mathbf{e}_{\mathcal{B}}",
        notes=_eq156, claim=_QUAT_ERROR,
        index_note="Rows 0–2 α, 3–5 β, 6–9 the rotation quaternion, 10–15 the biases."),
    HandFormula(
        family=FAMILY, equation="158", section="7.1", quantity="E_term",
        notes_name=r"\mathbf{e}_{\mathcal{B},k}^T\boldsymbol{\Omega}_{\mathcal{B}}\mathbf{e}_{\mathcal{B},k}",
        notes=lambda: e_g.T * _P_B().inv() * e_g,      # (z ⊖ ẑ) = e_B (eq 156), Ω_B = P_B⁻¹
        printed_text="arg min Σ_k (z ⊖ ẑ)ᵀΩ_B(z ⊖ ẑ), z ⊖ ẑ = e_B (eq 156), Ω_B = P_B⁻¹",
        claim=Reading("one term ‖e_B‖²_{P_B} = e_Bᵀ P_B⁻¹ e_B of E_B (eq 157), the Mahalanobis norm "
                      "of the covariance P_B", lambda: e_g.T * _P_B().adjugate() * e_g / _P_B().det()),
        steps=(Step("line 1, 𝒳* = arg min E_B(𝒳)", None, renames="𝒳*, the minimiser of E_B (eq 157)"),
               Step("line 2, arg min Σ_k ‖e_B,k‖²_{P_B}", lambda: e_g.T * _P_B().inv() * e_g),
               Step("line 3, arg min Σ_k e_B,kᵀΩ_B e_B,k with Ω_B = P_B⁻¹ (§2: Ω = Σ⁻¹)",
                    lambda: e_g.T * _P_B().inv() * e_g)),
        index_note="One term, a generic e_B ∈ R² and a random covariance P_B (symmetric positive "
                   "definite 2×2; the algebra does not depend on the size)."),
    HandFormula(
        family=FAMILY, equation="162", section="7.1", quantity="e_linearised",
        notes_name=r"\mathbf{e}_B(\mathcal{X}_k + \Delta\mathcal{X}_k)",
        notes=_eq162_blocks,
        printed_text="e_B(𝒳_k) + ∂e_B/∂[p_k, q_k](Δp_k, Δq_k) + … + ∂e_B/∂[v_k+1, b_ak+1, b_gk+1](Δv_k+1, …)",
        claim=Reading("e + J·Δ𝒳_k, the first-order expansion with J = [J[0] J[1] J[2] J[3]] = ∂e_B/∂𝒳_k, "
                      "for any e and J", lambda: e_g + J_162 * d_162),
        line=3,
        steps=(Step("line 1, e_B(𝒳_k + Δ𝒳_k) ≈ e_B(𝒳) + JΔ𝒳_k (the display before the numbered one)",
                    lambda: e_g + J_162 * d_162),
               Step("line 2, e_B(𝒳_k) + [∂e_B/∂[p_k, q_k] ∂e_B/∂[v_k, b_ak, b_gk] ∂e_B/∂[p_k+1, q_k+1] "
                    "∂e_B/∂[v_k+1, b_ak+1, b_gk+1]]·[Δp_k; Δq_k; …; Δb_gk+1]",
                    lambda: e_g + sp.Matrix.hstack(*(J_162[:, a:b] for a, b in _BLOCKS_162)) * d_162)),
        index_note=("A generic e ∈ R², J (2×10, one column per variable: [p_k, q_k] columns 0–1, [v_k, b_ak, "
                    "b_gk] 2–4, then k+1) and Δ𝒳_k at random values; each line is the 2-vector it prints "
                    "(the display's rows that begin with \\quad continue the line before them)."),
        remarks=("Line 1 writes e_B(𝒳), the text's e_B(𝒳_k) (the nomenclature's e_B,k) in lines 2–3; "
                 "it is read as e_B(𝒳_k).",)),
    HandFormula(
        family=FAMILY, equation="163", section="7.1", quantity="J_groups",
        notes_name=r"[\mathbf{v}_{b_{k+1}}^w, \mathbf{b}_{ak+1}, \mathbf{b}_{gk+1}]",
        notes=lambda: sp.Matrix.vstack(*_PRINTED_GROUPS[3]),
        printed_text="[v_k+1, b_ak+1, b_gk+1] … for J[3]",
        claim=Reading("the inputs the kernel ImuError's J[3] (J_speed_bias_j) differentiates by",
                      lambda: _kernel_group(3)),
        line=4,
        steps=tuple(Step(f"line {k + 1}, {_GROUP_TEXT[k]} … for J[{k}]",
                         (lambda k=k: sp.Matrix.vstack(*_PRINTED_GROUPS[k])),
                         renames=f"the variables of J[{k}], those of the kernel ImuError's J[{k}] "
                                 f"({kernels.ERROR_KERNEL.jacobians[k].name})",
                         names=(lambda k=k: _kernel_group(k))) for k in range(3)),
        index_note="Each line is the stacked vector of the variables it groups (q as its four "
                   "coefficients); lines 1–3 are definitions, judged by identity.",
        remarks=("Eq 163 only groups the variables; the kernel's J[0]..J[3] (VINS-Mono's grouping) "
                 "are what it names.",)),
    HandFormula(
        family=FAMILY, equation="165", section="7.1", quantity="normal_equations",
        notes_name=r"\mathbf{H}\Delta\mathcal{X}^* = -\mathbf{b}",
        notes=lambda: H_s * d_gen + b_s,
        printed_text="HΔ𝒳* = −b, compared as HΔ𝒳* + b",
        # eq 26's H = JᵀΩJ, Ω = P_B⁻¹ (eq 164's weight); b as the column JᵀΩe (see the misprint)
        bindings={**dict(zip(H_s, J_g.T * _P_B().inv() * J_g)), **dict(zip(b_s, J_g.T * _P_B().inv() * e_g))},
        misprints=(Misprint(2, "inconsistent",
                            "b is used as the column JᵀΩe (HΔ𝒳* is a column), against eq 26's definition "
                            "b = eᵀΩJ, a 1×n row (b·Δx is a scalar there)"),),
        claim=Reading("½∂/∂Δ𝒳 ‖e + JΔ𝒳‖²_{P_B} (eq 164's weighted objective, one term) as a column",
                      lambda: _weighted_gradient()),
        steps=(Step("line 1, JᵀJΔ𝒳* = −Jᵀe, compared as JᵀJΔ𝒳* + Jᵀe",
                    lambda: J_g.T * J_g * d_gen + J_g.T * e_g,
                    fix_label="eq 164's weight Ω_B = P_B⁻¹ kept, JᵀΩ_BJΔ𝒳* = −JᵀΩ_Be",
                    fix=lambda: J_g.T * _P_B().inv() * J_g * d_gen + J_g.T * _P_B().inv() * e_g),),
        fix="JᵀΩ_BJΔ𝒳* = −JᵀΩ_Be (eq 164 weights by P_B⁻¹), with b = JᵀΩ_Be the transpose of eq 26's row",
        index_note="A generic J (2×3), e, Δ𝒳* and covariance P_B at random values (the algebra does "
                   "not depend on the sizes): the normal equations are compared as functions of Δ𝒳*."),
    HandFormula(
        family=FAMILY, equation="167", section="7.1", quantity="state_update",
        notes_name=r"\mathcal{X}_k \oplus \Delta\mathcal{X}_k^*",
        notes=_printed_updates,
        bindings=_UPDATE_BINDINGS,
        line=10, printed_text="b_gk+1 ← b_gk+1 ⊕ Δb_gk+1* (rows 29–31), compared stacked under lines 1–9",
        claim=_UPDATE_CLAIM,
        steps=_update_steps("⊕", ""),
        index_note=_UPDATE_INDEX,
        remarks=("⊕ is read as eq 168, the next equation, defines it (\"the right-multiplication ⊕ "
                 "is defined as follows\"): ⊗ for the quaternions, + for the vectors.",)),
    HandFormula(
        family=FAMILY, equation="168", section="7.1", quantity="state_update",
        notes_name=r"\mathcal{X}_k \oplus \Delta\mathcal{X}_k^*",
        notes=_printed_updates,
        bindings=_UPDATE_BINDINGS,
        line=10, printed_text="b_gk+1 ← b_gk+1 + Δb_gk+1* (rows 29–31), compared stacked under lines 1–9",
        claim=_UPDATE_CLAIM,
        steps=_update_steps("⊗", "… locally updated (right mult)"),
        index_note=_UPDATE_INDEX),
    HandFormula(
        family=FAMILY, equation="169", section="7.2", quantity="J_shape",
        notes_name=r"\mathbf{e}_{\mathcal{B}}",
        notes=_eq156, claim=_QUAT_ERROR,
        line=3, printed_text="∂/∂[…] of the printed e_B (the e compared)",
        steps=(Step("line 1, J = [J[0] J[1] J[2] J[3]]", None, renames="the four blocks J[0]–J[3] of J"),
               Step("line 2, [∂e_B/∂[p_k, q_k] ∂e_B/∂[v_k, b_ak, b_gk] …]", None,
                    renames="each block J[k] as ∂e_B/∂ of its variables"),
               Step("line 4, [R^{15×7} R^{15×9} R^{15×7} R^{15×9}] = R^{15×32}", None, factor_shapes=True)),
        factors=(Factor("J = ∂e/∂[p_k, q_k], [v_k, b_ak, b_gk], [p_k+1, q_k+1], [v_k+1, b_ak+1, b_gk+1] "
                        "of the printed e, raw parameters (q ← q + δq)", (15, 32),
                        lambda: _raw_jacobian(_printed_error_fn)),),
        index_note=("The e printed inside eq 169 (eq 156's, rows as there) is compared; its Jacobian "
                    "in the raw parameters (columns p_k 0–2, q_k 3–6, v_k 7–9, b_ak 10–12, b_gk 13–15, "
                    "then k+1) is the factor whose stated shape is checked."),
        remarks=("The rotation row of the printed e is a quaternion (4 rows), so J is 16×32; 15×32 "
                 "belongs to eq 174's e with 2[·]_xyz.",)),
    HandFormula(
        family=FAMILY, equation="170", section="7.2.1", quantity="J_theta",
        notes_name=r"\partial\mathbf{e}_{\mathcal{B}}/\partial[1\ \tfrac12\theta]",
        notes=_printed_error_small_angle_rotation_columns,
        claim=Reading("[∂e/∂δθ_k | ∂e/∂δθ_k+1] of the quaternion-valued error (eq 169's e) for the exact "
                      f"local update q ← q ⊗ Exp(δθ) (retraction quat_right), {_AT_LIN}",
                      lambda: _rotation_columns(_quaternion_error_fn, QUAT_RIGHT)),
        index_note=("Eq 170 applied to eq 169's e: q ↦ q ⊗ [1, ½θ] (the increment of eq 168 in eq 172's "
                    "form), differentiated at θ = 0; columns 0–2 θ_k, 3–5 θ_k+1, rows as eq 156."),
        line=2, printed_text="∂e_B/∂q_{b_k+1} → ∂e_B/∂[1 ½θ_{b_k+1}] (columns 3–5), compared beside line 1",
        steps=(Step("line 1, ∂e_B/∂q_{b_k} → ∂e_B/∂[1 ½θ_{b_k}]",
                    lambda: _printed_error_small_angle_rotation_columns()[:, 0:3], cols=(0, 3)),),
        remarks=("Read literally, q itself is replaced by [1, ½θ]; the text and eq 168 make it the local "
                 "increment, as compared here.",)),
    HandFormula(
        family=FAMILY, equation="171", section="7.2.1", quantity="quat_exp",
        notes_name=r"R(\mathrm{Exp}(\theta))",
        # [cos(θ/2); u·sin(θ/2)] with θu = w: u·sin(θ/2) = w·(sin(θ/2)/θ).
        notes=lambda: lie.quat_to_rotation(sp.Matrix(
            [lie.HalfAngleCos(phi.dot(phi))] + list(phi * lie.HalfAngleSinOverTheta(phi.dot(phi))))),
        claim=Reading("the rotation matrix Exp(θ) = exp([θ]×) (Rodrigues, lie.so3_exp)", lambda: lie.so3_exp(phi)),
        index_note=("Compared through the rotation each quaternion represents, R(q) of q ⊗ X ⊗ q* (3×3; "
                    "q and −q give the same R); θ is sampled as φ."),),
    HandFormula(
        family=FAMILY, equation="172", section="7.2.1", quantity="quat_small_angle",
        notes_name=r"\mathbf{q}\approx[1; \tfrac12\theta]",
        notes=lambda: sp.Matrix([1]).col_join(phi / 2),
        claim=Reading("the first-order Taylor polynomial of Exp(θ) = [cos(θ/2), u sin(θ/2)] in θ "
                      "(lie.truncated_in_scale)", lambda: lie.truncated_in_scale(lie.quat_exp, phi, 1)),
        alternatives=(Reading("Exp(θ) exactly", lambda: lie.quat_exp(phi), convention="exact"),),
        index_note="θ is sampled as φ (angles ≥ 0.2 rad)."),
    HandFormula(
        family=FAMILY, equation="173", section="7.2.1", quantity="theta_from_quat",
        notes_name=r"\theta,\ 2[\cdot]_{xyz}",
        notes=lambda: phi.col_join(2 * _xyz(_mul(_conj(gamma_h), _conj(q_k), q_k1))),
        claim=Reading(f"rows 0–2: 2[Exp(θ)]_xyz to first order in θ; rows 3–5: the kernel's e_θ, {_AT_LIN}",
                      lambda: lie.truncated_in_scale(lambda x: 2 * _xyz(lie.quat_exp(x)), phi, 1).col_join(
                          kernel_error()[3:6, 0])),
        alternatives=(Reading("rows 0–2: 2[Exp(θ)]_xyz exactly", lambda: (2 * _xyz(lie.quat_exp(phi))).col_join(
            kernel_error()[3:6, 0]), convention="exact"),),
        index_note=("Line 1, 2[γ]_xyz = θ for γ = Exp(θ) (θ sampled as φ), in rows 0–2; line 2's "
                    "replacement in rows 3–5."),
        line=2, printed_text="q ↦ 2[(γ̂)⁻¹ ⊗ q_{b_k}⁻¹ ⊗ q_{b_k+1}]_xyz (rows 3–5), compared stacked under line 1",
        steps=(Step("line 1, γ → 2[γ]_xyz = 2[x, y, z] = θ", lambda: phi, rows=(0, 3)),),
        remarks=("Exactly, 2[Exp(θ)]_xyz = 2 sin(θ/2)·u, θ(1 − θ²/24 + …): the notes' \"small error\" "
                 "assumption.",)),
    HandFormula(
        family=FAMILY, equation="174", section="7.2.1", quantity="e_B",
        notes_name=r"\mathbf{e}_{\mathcal{B}}(\mathcal{X}_k)",
        notes=_eq174,
        claim=Reading(f"the kernel ImuError's e, {_AT_LIN}", kernel_error),
        index_note="Rows 0–2 δα, 3–5 δθ, 6–8 δβ, 9–11 δb_a, 12–14 δb_g (β and γ swapped, as the text says).",
        remarks=("The same e is printed, unnumbered, at the start of §7.",)),
) + _jacobian_block_formulas() + (
    HandFormula(
        family=FAMILY, equation="179.F", section="7.2.1", quantity="F_named",
        notes_name=r"\mathbf{F}_{01}, \ldots, \mathbf{F}_{24}",
        notes=lambda: sp.Matrix.vstack(*[_eq179_printed_F()[3 * r:3 * r + 3, 3 * c:3 * c + 3]
                                         for r, c in _F_NAMED]),
        claim=Reading("the blocks (0,1), (0,3), (0,4), (1,1), (2,1), (2,3), (2,4) of the derived "
                      "error-state transition F (one mid-point step)",
                      lambda: sp.Matrix.vstack(*[discrete_transition()[0][3 * r:3 * r + 3, 3 * c:3 * c + 3]
                                                 for r, c in _F_NAMED])),
        index_note="The seven named 3×3 blocks stacked, in the order F_01, F_03, F_04, F_11, F_21, F_23, F_24.",
        undefined=_F_NAMED_SYMBOLS,
        remarks=("Missing: the seven blocks F_01, F_03, F_04, F_11, F_21, F_23, F_24 are named but never "
                 "given (the text refers to another post).",)),
    HandFormula(
        family=FAMILY, equation="179.F_printed", section="7.2.1", quantity="F_printed",
        notes_name=r"\mathbf{F}",
        notes=lambda: _mask_named(_eq179_printed_F()),
        claim=Reading("the derived error-state transition F of one mid-point step (exact)",
                      lambda: _mask_named(discrete_transition()[0])),
        alternatives=(Reading("F to first order in δt (φ = ω̄δt, readings changing by O(δt))",
                              lambda: _first_order_in_dt(_mask_named(discrete_transition()[0])),
                              convention="first order in δt, as VINS-Mono's F"),),
        index_note=("The explicitly printed blocks (I, δtI, −δtI, blanks = 0) against the derived F; the "
                    "named blocks F_ij are set to 0 on both sides (their own finding, eq 179.F). Rows and "
                    "columns in the order δα, δθ, δβ, δb_a, δb_g."),
        remarks=("Rows δb_a and δb_g print their I one block column to the left (under δβ and δb_a) "
                 "where ∂δb_a,k+1/∂δb_a,k = ∂δb_g,k+1/∂δb_g,k = I belong.",
                 "The −δtI of (δθ, δb_g) is −J_r(ω̄δt)δt exactly, −δtI to first order in δt.")),
    HandFormula(
        family=FAMILY, equation="179.V", section="7.2.1", quantity="V",
        notes_name=r"\mathbf{G}",
        notes=_eq179_printed_V, stated_shape=(15, 18), undefined=_G_SYMBOLS,
        claim=Reading("the derived noise matrix V = ∂δx_k+1/∂n (15×18, n = [n_ak, n_gk, n_ak+1, n_gk+1, "
                      "n_ba, n_bg])", lambda: discrete_transition()[1],
                      bindings={**dict(zip(R_k_179, R_t)), **dict(zip(R_k1_179, R_t * E_phi))}),
        remarks=("Missing: the printed matrix has two block rows and four block columns (6×12) for a "
                 "15-dim state and the 18-dim noise vector it multiplies; the rows δθ, δb_a, δb_g and the "
                 "columns of n_ba, n_bg are absent, and G_00, G_01, G_02, G_03, G_21, G_23 are never given.",
                 "The two explicit blocks −R_kδt/2, −R_k+1δt/2, read in the δβ row (by G_21's index), are "
                 "checked on their own (eq 179.V_printed).")),
    HandFormula(
        family=FAMILY, equation="179.V_printed", section="7.2.1", quantity="V_printed",
        notes_name=r"-\mathbf{R}_k\delta t/2,\ -\mathbf{R}_{k+1}\delta t/2",
        notes=lambda: sp.Matrix.hstack(-R_k_179 * dt / 2, -R_k1_179 * dt / 2),
        claim=Reading("the blocks (δβ, n_ak) and (δβ, n_ak+1) of the derived noise matrix V",
                      lambda: sp.Matrix.hstack(discrete_transition()[1][6:9, 0:3],
                                               discrete_transition()[1][6:9, 6:9])),
        bindings={**dict(zip(R_k_179, R_t)), **dict(zip(R_k1_179, R_t * E_phi))},
        index_note=("The second printed row read as δβ's (its G_21, G_23 are indexed row 2); columns 0–2 "
                    "n_ak, 3–5 n_ak+1. R_k = R{γ̂_t}, R_k+1 = R{γ̂_t+1} (step indices)."),
        remarks=("The sign is that of readings = true + noise (â − n_a enters the step), the convention "
                 "of eq 153.",)),
    HandFormula(
        family=FAMILY, equation="180", section="7.2.1", quantity="J_update",
        notes_name=r"\mathbf{I} + \mathbf{F}_t\delta t",
        notes=lambda: _mask_named(sp.eye(15) + F_t * dt),
        claim=Reading("the derived transition F of one mid-point step (J ← F·J), with F_t the F of eq 179, "
                      "the only F the notes define", lambda: _mask_named(discrete_transition()[0]),
                      bindings=LazyBindings(lambda: dict(zip(F_t, discrete_transition()[0])))),
        on_mismatch="inconsistent",
        contradicts="eq 179, whose F already is the step's transition (δx_k+1 = F·δx_k, so J ← F·J, "
                    "as the cited code does)",
        alternatives=(Reading(
            "F to first order in δt (φ = ω̄δt, readings changing by O(δt)), with F_t the continuous-time "
            "error-state matrix F_c (δẋ = F_c·δx, derived from α̇ = β, β̇ = R(â − b_a), Ṙ = R[ω̂ − b_g]×)",
            lambda: _first_order_in_dt(_mask_named(discrete_transition()[0])),
            convention="F_t the continuous-time error-state matrix (which the notes do not define), "
                       "I + F_tδt the first-order transition",
            bindings=LazyBindings(lambda: dict(zip(F_t, continuous_transition())))),),
        index_note=("The matrix multiplying J_t, 15×15, in the error-state order, on the blocks eq 179 "
                    "prints explicitly: the named blocks (0,1), (0,3), (0,4), (1,1), (2,1), (2,3), (2,4) are "
                    "set to 0 on both sides (the exact check of their first-order agreement is too slow "
                    "here; py_tests/test_imu.py checks I + F_cδt against F numerically, error O(δt²))."),),
)


FORMULAS = _ALL_FORMULAS


# --- what the symbols mean, and valid sample points --------------------------------------------
def _cayley(c) -> sp.Matrix:
    C = lie.hat(c)
    return sp.eye(3) + 2 * (C + C * C) / (1 + c.dot(c))


def _unit_quaternion(v) -> sp.Matrix:
    """[√(1 − vᵀv), v]: unit identically, so the exact check needs no |q| = 1 relation
    (square roots are exact in the audit's radical test; w > 0, rotation angles < π)."""
    return sp.Matrix([sp.sqrt(1 - v.dot(v))] + list(v))


# γ̂_t of the step stays four free symbols (sampled unit): the step's formulas are
# identities of the quaternion algebra that hold for any γ̂_t.
_QUATERNION_VECTORS = {name: _vec(f"v_{name}") for name in ("q_k", "q_k+1", "γ̂")}
_QUATERNIONS = {"q_k": q_k, "q_k+1": q_k1, "γ̂": gamma_h}


def _bindings() -> dict:
    out = {}
    for name, q in _QUATERNIONS.items():
        out.update(zip(q, _unit_quaternion(_QUATERNION_VECTORS[name])))
    out.update({**dict(zip(R_bw, lie.quat_to_rotation(q_k).T)), **dict(zip(q_wb, _conj(q_k)))})
    out.update(_observation_bindings())
    out.update(zip(bh_a, sp.zeros(3, 1)))
    out.update(zip(bh_g, sp.zeros(3, 1)))
    out.update(zip(w_t, phi / dt + b_gt - D_w))
    out.update(zip(w_t1, phi / dt + b_gt + D_w))
    out.update(zip(R_t, _cayley(c_t)))
    out.update(zip(E_phi, lie.so3_exp(phi)))
    out.update(zip(Jr_phi, lie.so3_right_jacobian(phi)))
    return out


def _unit(rng, n, dim):
    v = rng.normal(size=(n, dim))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def sample(rng: np.random.Generator, n: int) -> dict[sp.Symbol, np.ndarray]:
    """Unit quaternions [√(1 − vᵀv), v] (rotation angles [0.2, 3] rad), positions/velocities in [−3, 3], biases in [−0.5, 0.5],
    bias Jacobians ~ N(0, 1), Δt ∈ [0.2, 1], g ~ N(0, 5²); for the step: the rotation increment φ
    with |φ| ∈ [0.2, 1.5] rad, δt ∈ [0.05, 0.5], readings ~ N(0, 3²), R_t a Cayley rotation of
    angle [0.2, 2.5]."""
    values: dict[sp.Symbol, np.ndarray] = {}

    def put(symbols, array):
        values.update({s: array[:, k] for k, s in enumerate(symbols)})

    for c in _QUATERNION_VECTORS.values():        # rotation angles in [0.2, 3] rad
        put(c, _unit(rng, n, 3) * np.sin(rng.uniform(0.2, 3.0, size=(n, 1)) / 2))
    put(gamma_t, _unit(rng, n, 4))
    for vec in (p_k, p_k1, v_k, v_k1, alpha_t, beta_t):
        put(vec, rng.uniform(-3, 3, size=(n, 3)))
    for vec in (b_ak, b_gk, b_ak1, b_gk1, b_at, b_gt, n_a, n_g):
        put(vec, rng.uniform(-0.5, 0.5, size=(n, 3)))
    for vec in (alpha_h, beta_h, a_t, a_t1, D_w, w_rate, a_rate, w_t):
        put(vec, rng.normal(scale=3.0, size=(n, 3)))
    for M in (J_a_ba, J_a_bg, J_b_ba, J_b_bg, J_g_bg):
        put(list(M), rng.normal(size=(n, 9)))
    put(g, rng.normal(scale=5.0, size=(n, 3)))
    values[Dt] = rng.uniform(0.2, 1.0, size=n)
    values[dt] = rng.uniform(0.05, 0.5, size=n)
    put(phi, _unit(rng, n, 3) * rng.uniform(0.2, 1.5, size=(n, 1)))
    put(c_t, _unit(rng, n, 3) * np.tan(rng.uniform(0.2, 2.5, size=(n, 1)) / 2))
    # Drawn last, so that adding them changed no earlier draw (eqs 158, 165).
    for symbol in list(e_g) + list(J_g) + list(d_gen):
        values[symbol] = rng.normal(size=n)
    l00, l10, l11 = rng.normal(size=(3, n))       # P_B = LLᵀ + I/2: positive definite
    values[P_s[0]], values[P_s[1]], values[P_s[2]] = l00**2 + 0.5, l00 * l10, l10**2 + l11**2 + 0.5
    for symbol in list(J_162) + list(d_162):          # eq 162's, drawn after those
        values[symbol] = rng.normal(size=n)
    # Drawn after those (eqs 167–168's increments): |δθ| ∈ [0.2, 1.5] rad, the others ~ N(0, 1).
    for name in _STATE:
        if not name.startswith("q"):
            put(_INCREMENT[name], rng.normal(size=(n, 3)))
    for th in _DTHETA.values():
        put(th, _unit(rng, n, 3) * rng.uniform(0.2, 1.5, size=(n, 1)))
    return values


CONTEXT = NotesContext(bindings=functools.cache(_bindings), sample=sample)

# --- misstatements outside the numbered equations ------------------------------------
PROSE = (
    Prose("theta-angular-velocity", "7.2.1",
          "이 때, θ ∈ R³ 는 각속도 벡터를 의미한다 (here θ ∈ R³ means the angular velocity vector)",
          "θ is the rotation vector of the local update q ← q ⊗ Exp(θ) (eqs 168, 171, 172), an "
          "angle times an axis; the angular velocity is ω̂ − b_g, which eq 153 integrates",
          "θ ∈ R³ is a rotation vector (axis-angle) of the local update"),
    Prose("argmin-over-the-minimiser", "7.1",
          "𝒳* = arg min_{𝒳*} E_B(𝒳) (eqs 158, 160 and 164: every arg min is taken over 𝒳*)",
          "arg min ranges over the variable of the objective, 𝒳; 𝒳* is its result. Written under "
          "arg min, the minimiser is both the bound variable and the value, and E_B(𝒳) does not depend on "
          "𝒳* at all",
          "𝒳* = arg min_𝒳 E_B(𝒳) (and arg min over 𝒳 in eqs 160, 164)"),
)
