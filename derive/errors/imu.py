"""IMU preintegration and the 15-dimensional IMU measurement error (notes §7, eqs 150–180).

Conventions (every kernel of this module, and the other IMU modules that import it):

* Quaternions are Hamilton, [w, x, y, z] in the derivations (Eigen::Quaternion in C++,
  read through w(), x(), y(), z()); R(q) is the rotation X ↦ q ⊗ X ⊗ q*. q_i = q^w_{b_i}
  maps body i to world. Inverses are conjugates: unit quaternions are assumed.
* Error state, 15-dim, in the order of eq 174 and VINS-Mono (offsets 0, 3, 6, 9, 12):
      δx = [δα, δθ, δβ, δb_a, δb_g]   (ERROR_STATE)
  with α_true = α + δα, γ_true = γ ⊗ Exp(δθ) (a LOCAL rotation error), β_true = β + δβ,
  b_true = b + δb.
* Noise, 18-dim, in the order of eq 179 (NOISE): n = [n_a0, n_g0, n_a1, n_g1, n_ba, n_bg]:
  the readings at t and t+1 are true value + noise (â = a + n_a, ω̂ = ω + n_g, so the step
  uses â − n_a as eq 153 does), and the biases are random walks,
  b_{t+1} = b_t + n_b·δt.
* Gravity is an INPUT g^w (3-vector), in the sign of eq 174: the accelerometer measures
  the specific force f = R_wbᵀ·(a^w + g^w), so g^w = [0, 0, +9.81] for a z-up world
  (VINS-Mono's G). Nothing is hard-wired.

Kernels:

* ``ImuPreintegrationStep`` (eq 154, mid-point): (α, β, γ) at t, readings (a_t, ω_t),
  (a_{t+1}, ω_{t+1}), biases b_a, b_g and δt → (α, β, γ) at t+1 with
      ω̄ = ½(ω_t + ω_{t+1}) − b_g,   γ' = γ ⊗ Exp(ω̄·δt),
      ā = ½(R(γ)(a_t − b_a) + R(γ')(a_{t+1} − b_a)),
      α' = α + β·δt + ½·ā·δt²,   β' = β + ā·δt.
  Exp(ω̄δt) is the exact unit quaternion; eq 154 prints its first-order form
  [1, ω̄δt/2] (VINS-Mono normalises that): they differ by O(|ω̄δt|³) per step. The same
  bias is used at both ends of the step (eq 154's b_at). Extra outputs: F (15×15) =
  ∂δx_{t+1}/∂δx_t and V (15×18) = ∂δx_{t+1}/∂n, both at δx = 0, n = 0, DERIVED here by
  perturbing the step on the error state (``error_state_transition``) — not typed in.
  δθ_{t+1} is read as 2·vec(γ'⁻¹ ⊗ γ'(δ)), whose derivative at 0 equals that of Log.
  The Jacobian and covariance update J ← F·J, P ← F·P·Fᵀ + V·Q·Vᵀ is the generated
  helper ``slamjac/imu/imu_propagation.h`` / ``slamjac_kernels.imu_propagation``.

* ``ImuError`` (eq 174): the 15-vector e = [e_α; e_θ; e_β; e_ba; e_bg],
      e_α = R_iᵀ(p_j − p_i − v_i·Δt + ½g^w·Δt²) − α̂_c,
      e_θ = 2·vec(γ̂_c⁻¹ ⊗ q_i⁻¹ ⊗ q_j),
      e_β = R_iᵀ(v_j − v_i + g^w·Δt) − β̂_c,
      e_ba = b_aj − b_ai,   e_bg = b_gj − b_gi,
  with the first-order bias correction of the preintegrated values (δb = b_i − b_lin,
  b_lin the biases the preintegration was computed with):
      α̂_c = α̂ + J^α_ba·δb_a + J^α_bg·δb_g,  β̂_c = β̂ + J^β_ba·δb_a + J^β_bg·δb_g,
      γ̂_c = γ̂ ⊗ Exp(J^γ_bg·δb_g)  (exact Exp; VINS-Mono uses [1, J^γ_bg·δb_g/2]).
  The J^·_· are blocks of the propagated 15×15 Jacobian J in the error-state order:
  J^α_ba = J[0:3, 9:12], J^α_bg = J[0:3, 12:15], J^γ_bg = J[3:6, 12:15],
  J^β_ba = J[6:9, 9:12], J^β_bg = J[6:9, 12:15].
  Jacobians (the notes' J[0]..J[3], eq 169 with eq 170's 3-dim rotation tangent):
      J_pose_i        = ∂e/∂[δp_i, δθ_i]           15×6
      J_speed_bias_i  = ∂e/∂[δv_i, δb_ai, δb_gi]   15×9
      J_pose_j        = ∂e/∂[δp_j, δθ_j]           15×6
      J_speed_bias_j  = ∂e/∂[δv_j, δb_aj, δb_gj]   15×9
  for the local update of eq 168: p ← p + δp, q ← q ⊗ Exp(δθ), v, b additive. The
  kernels use the exact Exp(δθ) (retraction r3_quat_right); the small-angle
  δq = [1, δθ/2] of eq 172 gives the same derivative at δ = 0 (tested).
  e_θ changes sign with the sign of the error quaternion (as VINS-Mono's): keep the
  quaternions continuous so that γ̂_c⁻¹ ⊗ q_i⁻¹ ⊗ q_j has w > 0.

* ``ImuErrorWeighted``: the same with a square-root information matrix W (15×15, any
  matrix, e.g. the upper Cholesky factor Lᵀ of P⁻¹ = L·Lᵀ as VINS-Mono applies it):
  r = W·e and Jacobians W·J (derived through W·e, not a post-multiplication).
"""

from __future__ import annotations

import functools

import sympy as sp

from .. import (R3_QUAT_RIGHT, Input, JacobianSpec, KernelSpec, adopt, derive, euclidean,
                euclidean_stack, let, lie)

_V3 = lambda name, doc: Input(name, "vector", (3,), doc)               # noqa: E731

FAMILY = "imu"
SECTION = "7"

# Error-state and noise layouts (name, offset); every block is 3-dim.
ERROR_STATE = (("alpha", 0), ("theta", 3), ("beta", 6), ("b_a", 9), ("b_g", 12))
NOISE = (("n_a0", 0), ("n_g0", 3), ("n_a1", 6), ("n_g1", 9), ("n_ba", 12), ("n_bg", 15))
ERROR_STATE_DIM = 15
NOISE_DIM = 18


# ======================================================================================
# Preintegration step (eq 154) and its error-state transition (eq 179)
# ======================================================================================

def midpoint_step(alpha, beta, gamma, acc_0, gyr_0, acc_1, gyr_1, ba, bg, dt):
    """One mid-point step (module doc): returns (α', β', γ') as SymPy matrices (3, 3, 4)."""
    dt = sp.sympify(dt[0] if isinstance(dt, sp.MatrixBase) else dt)
    w_mid = (gyr_0 + gyr_1) / 2 - bg
    gamma_next = lie.quat_multiply(gamma, lie.quat_exp(w_mid * dt))
    a_mid = (lie.quat_to_rotation(gamma) * (acc_0 - ba)
             + lie.quat_to_rotation(gamma_next) * (acc_1 - ba)) / 2
    alpha_next = alpha + beta * dt + a_mid * (dt * dt / 2)
    beta_next = beta + a_mid * dt
    return alpha_next, beta_next, gamma_next


STEP_INPUTS = (
    _V3("alpha", "preintegrated position α at t (body frame b_k)"),
    _V3("beta", "preintegrated velocity β at t"),
    Input("gamma", "quaternion", (4,), "preintegrated rotation γ at t, unit quaternion "
          "[w, x, y, z] (C++: Eigen::Quaternion)"),
    _V3("acc_0", "accelerometer reading a_t (specific force, body frame)"),
    _V3("gyr_0", "gyroscope reading ω_t (rad/s)"),
    _V3("acc_1", "accelerometer reading a_{t+1}"),
    _V3("gyr_1", "gyroscope reading ω_{t+1}"),
    _V3("ba", "accelerometer bias b_a (held over the step)"),
    _V3("bg", "gyroscope bias b_g (held over the step)"),
    Input("dt", "scalar", (), "time step δt between the two readings (s)", domain="positive"),
)


# The step depends on the error state and the noise only through a reduced perturbation
# ρ = [δα, δθ, δβ, δu_0, δu_1, δω̄] (18): u_k = a_k − b_a the unbiased accelerations and
# ω̄ the mid-point rate. The program is differentiated w.r.t. ρ and the chain rule through
# ρ(δx, n) (derived from _reduced_perturbation) gives F and V: the derivatives w.r.t.
# δb_g, n_g0 and n_g1 are then one set of expressions instead of three.
REDUCED = (("alpha", 0), ("theta", 3), ("beta", 6), ("u_0", 9), ("u_1", 12), ("w_mid", 15))


def _reduced_perturbation(dx, nz):
    """ρ(δx, n): how the error state and the noise enter the step (module doc)."""
    blk = lambda v, k: v[k:k + 3, 0]                                   # noqa: E731
    return sp.Matrix.vstack(
        blk(dx, 0), blk(dx, 3), blk(dx, 6),
        -blk(dx, 9) - blk(nz, 0),                                # u_0 = (a_0 − n_a0) − (b_a + δb_a)
        -blk(dx, 9) - blk(nz, 6),                                # u_1 = (a_1 − n_a1) − (b_a + δb_a)
        -blk(dx, 12) - (blk(nz, 3) + blk(nz, 9)) / 2)            # ω̄ = ½(ω_0 − n_g0 + ω_1 − n_g1) − b_g − δb_g


def _bias_error_next(dx, nz, dt):
    """The bias rows of the error state at t+1: δb + n_b·δt (random walk)."""
    return sp.Matrix.vstack(dx[9:12, 0] + nz[12:15, 0] * dt, dx[12:15, 0] + nz[15:18, 0] * dt)


def _perturbed_step(alpha, beta, gamma, acc_0, gyr_0, acc_1, gyr_1, ba, bg, dt, rho):
    """The (α, θ, β) rows of the error state at t+1 for the step run with the reduced
    perturbation ρ, as a straight-line program of named quantities (its derivative then
    stays a product of small pieces): [α'(ρ), 2·vec(γ'⁻¹ ⊗ γ'(ρ)), β'(ρ)]. α' and β' are
    not offset by their nominal values (only the derivative is used).

    Two identities keep the derivative in rotation matrices, as one would write it by hand:
    - the rate perturbation enters through the right Jacobian of lie's module doc,
      q_inc(ρ) = Exp((ω̄ + δω)·δt) = Exp(ω̄δt) ⊗ Exp(ψ), ψ = J_r(ω̄δt)·δω·δt, to first
      order in δω (all the derivative at ρ = 0 sees);
    - γ'(ρ) = γ ⊗ Exp(δθ) ⊗ q_inc ⊗ Exp(ψ) and the nominal γ' = γ ⊗ q_inc give
      γ'⁻¹ ⊗ γ'(ρ) = Exp(R(q_inc)ᵀ·δθ) ⊗ Exp(ψ) for unit quaternions (conjugation).
    Rotations act through R(q ⊗ p) = R(q)·R(p). ψ is first order, so Exp(ψ) is written
    I + [ψ]× (quaternion [1, ψ/2]): the same derivative at 0, and a symbolic derivative
    that stays much smaller than through Exp's own coefficients (fewer operations, and
    derived in a fraction of the time). py_tests/test_imu.py checks F and V against finite
    differences of the step itself."""
    dt = dt[0]
    blk = lambda v, k: v[k:k + 3, 0]                                   # noqa: E731
    R_0 = let("R_0", lie.quat_to_rotation(gamma)) * lie.so3_exp(blk(rho, 3))
    phi = let("w_mid", (gyr_0 + gyr_1) / 2 - bg) * dt
    q_inc = let("q_inc", lie.quat_exp(phi))
    let("gamma_next", lie.quat_multiply(gamma, q_inc))               # the nominal output
    R_inc = let("R_inc", lie.quat_to_rotation(q_inc))
    psi = let("J_r", lie.so3_right_jacobian_from_half_angle(phi) * dt) * blk(rho, 15)
    a_0 = let("a_0", R_0 * (let("u_0", acc_0 - ba) + blk(rho, 9)))
    b_1 = let("b_1", R_inc * (sp.eye(3) + lie.hat(psi)) * (let("u_1", acc_1 - ba) + blk(rho, 12)))
    a_1 = let("a_1", R_0 * b_1)
    a_mid = let("a_mid", (a_0 + a_1) / 2)
    beta_p = beta + blk(rho, 6)
    alpha_next = alpha + blk(rho, 0) + beta_p * dt + a_mid * (dt * dt / 2)
    beta_next = beta_p + a_mid * dt
    rot = lie.quat_multiply(lie.quat_exp(R_inc.T * blk(rho, 3)), lie.quat_small_angle(psi))
    return sp.Matrix.vstack(alpha_next, 2 * sp.Matrix(rot[1:4, 0]), beta_next)


def _step_inputs():
    return STEP_INPUTS + (Input("rho", "vector", (len(REDUCED) * 3,), "reduced perturbation ρ"),)


@functools.cache
def _transition_program():
    """The step and (F, V) in the step's input symbols and named intermediates, from a
    derivation of _perturbed_step at ρ = 0 and the chain rule through ρ(δx, n) (cached:
    the same for every call)."""
    spec = KernelSpec(
        name="ImuErrorStatePropagation", family=FAMILY, summary="", conventions="", section="7",
        equations=(), inputs=_step_inputs(), residual=_perturbed_step, residual_name="dx_next",
        jacobians=(JacobianSpec("J_rho", ("rho",), euclidean(len(REDUCED) * 3), ""),))
    derived = derive(spec, named_tangents=True)
    syms = derived.symbols
    named = lambda name: sp.Matrix(4, 1, lambda i, _: sp.Symbol(f"_{name}{i}", real=True))  # noqa: E731
    at = {s: 0 for s in syms["rho"]}

    def at_zero(e):
        return sp.sympify(e).xreplace(at).doit()

    definitions = [(s, at_zero(v)) for s, v in derived.intermediates]
    G = derived.jacobians["J_rho"].applyfunc(at_zero)                  # 9 × 18
    residual = derived.residual.applyfunc(at_zero)
    # Chain rule: ∂(α, θ, β rows)/∂[δx; n] = G·∂ρ/∂[δx; n]; the bias rows directly.
    dx = sp.Matrix(ERROR_STATE_DIM, 1, lambda i, _: sp.Symbol(f"_dx{i}", real=True))
    nz = sp.Matrix(NOISE_DIM, 1, lambda i, _: sp.Symbol(f"_nz{i}", real=True))
    wrt = list(dx) + list(nz)
    M = _reduced_perturbation(dx, nz).jacobian(wrt)
    bias = _bias_error_next(dx, nz, syms["dt"][0]).jacobian(wrt)
    J = (G * M).col_join(bias)
    values = {"alpha_next": residual[0:3, 0], "beta_next": residual[6:9, 0],
              "gamma_next": named("gamma_next"),
              "F": J[:, :ERROR_STATE_DIM], "V": J[:, ERROR_STATE_DIM:]}
    return definitions, values


def _step_values(alpha, beta, gamma, acc_0, gyr_0, acc_1, gyr_1, ba, bg, dt):
    definitions, values = _transition_program()
    given = dict(alpha=alpha, beta=beta, gamma=gamma, acc_0=acc_0, gyr_0=gyr_0, acc_1=acc_1,
                 gyr_1=gyr_1, ba=ba, bg=bg, dt=dt)
    table = {}
    for inp in STEP_INPUTS:
        value = sp.Matrix(given[inp.name]) if not isinstance(given[inp.name], sp.MatrixBase) \
            else given[inp.name]
        table.update(zip(inp.symbols(), list(value)))
    identity = all(k == v for k, v in table.items())
    if identity and adopt(definitions):
        return dict(values)
    # Not inside a kernel derivation (or other arguments): substitute the program.
    out = {}
    for name, M in values.items():
        M = M.xreplace(table) if not identity else M
        for sym, value in reversed(definitions):
            M = M.xreplace({sym: sp.sympify(value).xreplace(table)})
        out[name] = M
    return out


def error_state_transition(alpha, beta, gamma, acc_0, gyr_0, acc_1, gyr_1, ba, bg, dt):
    """(F, V): the derivative of the step's error state at t+1 with respect to the error
    state at t (15×15) and to the noise (15×18), at zero error and zero noise.

    Derived, not typed: the step is run on the perturbed state (α + δα, γ ⊗ Exp(δθ),
    β + δβ, b + δb) and the noisy readings (â − n), the error state at t+1 is read as
    [α'(δ) − α', 2·vec(γ'⁻¹ ⊗ γ'(δ)), β'(δ) − β', δb_a + n_ba·δt, δb_g + n_bg·δt]
    (_perturbed_step), and kernel.derive differentiates it at δ = 0, n = 0.
    Inside a kernel derivation the result is in named intermediates; elsewhere in the
    arguments (substituted: large for symbolic arguments, use numbers).
    """
    v = _step_values(alpha, beta, gamma, acc_0, gyr_0, acc_1, gyr_1, ba, bg, dt)
    return v["F"], v["V"]


def preintegration_step(alpha, beta, gamma, acc_0, gyr_0, acc_1, gyr_1, ba, bg, dt):
    """Kernel residual function: {alpha_next, beta_next, gamma_next, F, V} (the same step
    as midpoint_step, computed by the program its F and V are derived from)."""
    return _step_values(alpha, beta, gamma, acc_0, gyr_0, acc_1, gyr_1, ba, bg, dt)


STEP_KERNEL = KernelSpec(
    name="ImuPreintegrationStep",
    snake_name="imu_preintegration_step",
    family=FAMILY,
    summary="One mid-point IMU preintegration step (α, β, γ)_t → (α, β, γ)_{t+1} with the "
            "error-state transition F and noise matrix V",
    conventions=(
        "Mid-point rule of eq 154: ω̄ = ½(ω_t + ω_{t+1}) − b_g, γ' = γ ⊗ Exp(ω̄δt) (exact unit "
        "quaternion; eq 154 prints its first-order form [1, ω̄δt/2]), ā = ½(R(γ)(a_t − b_a) + "
        "R(γ')(a_{t+1} − b_a)), α' = α + βδt + ½āδt², β' = β + āδt. Quaternions Hamilton "
        "[w, x, y, z]. Error state δx = [δα, δθ, δβ, δb_a, δb_g] with γ_true = γ ⊗ Exp(δθ); "
        "noise n = [n_a0, n_g0, n_a1, n_g1, n_ba, n_bg] (eq 179), readings = true + noise, "
        "b_{t+1} = b_t + n_b·δt. F = ∂δx_{t+1}/∂δx_t (15×15), V = ∂δx_{t+1}/∂n (15×18) at zero, "
        "derived by perturbing the step. Propagate with slamjac/imu/imu_propagation.h: "
        "J ← F·J, P ← F·P·Fᵀ + V·Q·Vᵀ. VINS-Mono's V (IntegrationBase::midPointIntegration) has "
        "the opposite sign in the four reading-noise columns n_a0, n_g0, n_a1, n_g1: V = "
        "V_VINS·diag(−I₁₂, I₆), exactly in the accelerometer-noise and bias-walk columns, to "
        "leading order in δt in the gyroscope-noise ones (VINS-Mono keeps leading terms "
        "there, as in its F). A diagonal Q makes V·Q·Vᵀ, hence P, blind to the sign."),
    section="7.2",
    equations=("153", "154", "179", "180"),
    inputs=STEP_INPUTS,
    residual=preintegration_step,
    residual_name="alpha_next",
    main_role="value",
    output_docs=(("alpha_next", "α at t+1"),
                 ("beta_next", "β at t+1"),
                 ("gamma_next", "γ at t+1, unit quaternion γ ⊗ Exp(ω̄δt) ([w, x, y, z] in Python, "
                                "Eigen::Quaternion in C++)"),
                 ("F", "error-state transition ∂δx_{t+1}/∂δx_t, δx = [δα, δθ, δβ, δb_a, δb_g]"),
                 ("V", "noise matrix ∂δx_{t+1}/∂n, n = [n_a0, n_g0, n_a1, n_g1, n_ba, n_bg]")),
    output_kinds=(("gamma_next", "quaternion"),),
    jacobians=(),
    preconditions=("gamma has unit norm: R(γ) is the unit-quaternion form and F's δθ rows use "
                   "γ⁻¹ = γ*; nothing is normalised (γ' = γ ⊗ Exp(ω̄δt) keeps the norm up to "
                   "rounding, ~1e-16 per step). Every input gives a finite result."),
)


# ======================================================================================
# The same transition in rotation-matrix form (the audit's reference, eqs 179 and 180)
# ======================================================================================
# error_state_transition's F and V come from the kernel's quaternion program: too large
# for the audit's exact check (10⁵ operations). The same definitions (module doc) with the
# rotations given as matrices (R_t = R(γ_t), E = Exp(φ), J_r = J_r(φ), φ = ω̄·δt) give a
# compact form; py_tests/test_imu.py checks it against the kernel's F and V.
_X3 = sp.Matrix([sp.Symbol(f"_x_{c}", real=True) for c in "xyz"])


def _expanded(M: sp.Matrix) -> sp.Matrix:
    return M.applyfunc(lambda e: sp.expand(sp.sympify(e).doit()))


def _blocks(x, k):
    return x[k:k + 3, 0]


@functools.cache
def _exp_first_order() -> sp.Matrix:
    """Exp(x) to first order, I + [x]× (lie.truncated_in_scale of lie.so3_exp): all that a first
    derivative at x = 0 sees, and much smaller to differentiate than the closed form."""
    return lie.truncated_in_scale(lie.so3_exp, _X3, 1)


def _exp1(x) -> sp.Matrix:
    return _exp_first_order().xreplace(dict(zip(_X3, x)))


def transition_in_rotation_form(R_t, E, Jr, acc_0, acc_1, ba, dt) -> tuple[sp.Matrix, sp.Matrix]:
    """(F, V) of one mid-point step (15×15, 15×18) from the error-state definition (module
    doc), given R_t = R(γ_t), E = Exp(φ) and Jr = J_r(φ) (3×3, any expressions: symbols for
    the audit), the readings acc_0, acc_1, the bias ba and δt: R_true = R_t·Exp(δθ),
    R_t+1(δ) = R_true·Exp(φ + ε) ≈ R_true·E·Exp(J_r·ε) with ε = −(δb_g + ½(n_g0 + n_g1))·δt,
    δθ_t+1 = vee(R_t+1ᵀ·R_t+1(δ)) = vee(Eᵀ·Exp(δθ)·E·Exp(J_r·ε)) (R_tᵀR_t = I), readings
    â − n, b_t+1 = b_t + δb + n_b·δt. Entries expanded."""
    d = sp.Matrix(15, 1, lambda i, _: sp.Symbol(f"_dx{i}", real=True))
    n = sp.Matrix(18, 1, lambda i, _: sp.Symbol(f"_n{i}", real=True))
    d_a, d_th, d_b, d_ba, d_bg = (_blocks(d, k) for k in (0, 3, 6, 9, 12))
    na0, ng0, na1, ng1, nba, nbg = (_blocks(n, k) for k in (0, 3, 6, 9, 12, 15))
    eps = -(d_bg + (ng0 + ng1) / 2) * dt
    exp_dth = _exp1(d_th)
    R_true = R_t * exp_dth
    R_next = R_true * E * _exp1(Jr * eps)
    acc = (R_true * (acc_0 - na0 - ba - d_ba) + R_next * (acc_1 - na1 - ba - d_ba)) / 2
    nominal_acc = (R_t * (acc_0 - ba) + R_t * E * (acc_1 - ba)) / 2
    d_acc = acc - nominal_acc
    err = sp.Matrix.vstack(
        d_a + d_b * dt + d_acc * dt**2 / 2,
        lie.vee(E.T * exp_dth * E * _exp1(Jr * eps)),
        d_b + d_acc * dt,
        d_ba + nba * dt,
        d_bg + nbg * dt)
    zero = {s: 0 for s in list(d) + list(n)}
    F = _expanded(err.jacobian(list(d)).xreplace(zero))
    V = _expanded(err.jacobian(list(n)).xreplace(zero))
    return F, V


def continuous_transition(R_t, acc, gyr, ba, bg) -> sp.Matrix:
    """F_c (15×15): δẋ = F_c·δx for α̇ = β, β̇ = R(â − b_a), Ṙ = R[ω̂ − b_g]×, ḃ = 0 on the
    error state of the module doc, at R = R_t, readings acc, gyr and biases ba, bg; as
    ∂²/∂h∂δ at 0 of x_true(h) ⊟ x(h) after an Euler step h (exact to first order in h,
    which is all F_c is). Entries expanded."""
    h = sp.Symbol("_h", real=True)
    d = sp.Matrix(15, 1, lambda i, _: sp.Symbol(f"_dx{i}", real=True))
    d_a, d_th, d_b, d_ba, d_bg = (_blocks(d, k) for k in (0, 3, 6, 9, 12))
    rate = gyr - bg
    eye = sp.eye(3)
    # R(h)ᵀ·R_true(h) with R_tᵀR_t = I: (I − h[ω]×)·Exp(δθ)·(I + h[ω − δb_g]×).
    M = (eye - h * lie.hat(rate)) * _exp1(d_th) * (eye + h * lie.hat(rate - d_bg))
    err = sp.Matrix.vstack(
        d_a + h * d_b,
        lie.vee((M - M.T) / 2),
        d_b + h * (R_t * _exp1(d_th) * (acc - ba - d_ba) - R_t * (acc - ba)),
        d_ba, d_bg)
    zero = {s: 0 for s in list(d) + [h]}
    return _expanded(err.jacobian(list(d)).diff(h).xreplace(zero))


# ======================================================================================
# IMU measurement error (eq 174)
# ======================================================================================

def _bias_corrected(alpha, beta, gamma, ba_i, bg_i, ba_lin, bg_lin,
                    J_alpha_ba, J_alpha_bg, J_beta_ba, J_beta_bg, J_gamma_bg):
    dba = ba_i - ba_lin
    dbg = bg_i - bg_lin
    alpha_c = alpha + J_alpha_ba * dba + J_alpha_bg * dbg
    beta_c = beta + J_beta_ba * dba + J_beta_bg * dbg
    gamma_c = lie.quat_multiply(gamma, lie.quat_exp(J_gamma_bg * dbg))
    return alpha_c, beta_c, gamma_c


def bias_corrected_preintegration(alpha, beta, gamma, ba_i, bg_i, ba_lin, bg_lin,
                                  J_alpha_ba, J_alpha_bg, J_beta_ba, J_beta_bg, J_gamma_bg):
    """(α̂_c, β̂_c, γ̂_c): the first-order bias correction of the module doc."""
    return _bias_corrected(alpha, beta, gamma, ba_i, bg_i, ba_lin, bg_lin,
                           J_alpha_ba, J_alpha_bg, J_beta_ba, J_beta_bg, J_gamma_bg)


def imu_error(p_i, q_i, v_i, ba_i, bg_i, p_j, q_j, v_j, ba_j, bg_j,
              alpha, beta, gamma, ba_lin, bg_lin,
              J_alpha_ba, J_alpha_bg, J_beta_ba, J_beta_bg, J_gamma_bg, delta_t, gravity):
    """e (15×1) of eq 174 with the bias correction (module doc)."""
    dt = delta_t[0] if isinstance(delta_t, sp.MatrixBase) else delta_t
    dba = let("dba", ba_i - ba_lin)
    dbg = let("dbg", bg_i - bg_lin)
    alpha_c = let("alpha_c", alpha + J_alpha_ba * dba + J_alpha_bg * dbg)
    beta_c = let("beta_c", beta + J_beta_ba * dba + J_beta_bg * dbg)
    dq_bg = let("dq_bg", lie.quat_exp(let("phi_bg", J_gamma_bg * dbg)))
    gamma_c = let("gamma_c", lie.quat_multiply(gamma, dq_bg))
    R_i = let("R_i", lie.quat_to_rotation(q_i))
    q_ij = let("q_ij", lie.quat_multiply(lie.quat_conjugate(q_i), q_j))
    e_q = lie.quat_multiply(lie.quat_conjugate(gamma_c), q_ij)
    e_alpha = R_i.T * (p_j - p_i - v_i * dt + gravity * (dt * dt / 2)) - alpha_c
    e_beta = R_i.T * (v_j - v_i + gravity * dt) - beta_c
    return sp.Matrix.vstack(e_alpha, 2 * sp.Matrix(e_q[1:4, 0]), e_beta, ba_j - ba_i, bg_j - bg_i)


def imu_error_weighted(sqrt_info, **inputs):
    """r = W·e (15×1)."""
    e = let("e", imu_error(**inputs))
    return sqrt_info * e


_M3 = lambda name, doc: Input(name, "matrix", (3, 3), doc)             # noqa: E731
_Q = lambda name, doc: Input(name, "quaternion", (4,), doc)            # noqa: E731

ERROR_INPUTS = (
    _V3("p_i", "position p^w_{b_i} of body i in the world"),
    _Q("q_i", "orientation q^w_{b_i} (body i → world), unit [w, x, y, z] (C++: Eigen::Quaternion)"),
    _V3("v_i", "velocity v^w_{b_i} (world frame)"),
    _V3("ba_i", "accelerometer bias at i"),
    _V3("bg_i", "gyroscope bias at i"),
    _V3("p_j", "position p^w_{b_j}"),
    _Q("q_j", "orientation q^w_{b_j}, unit [w, x, y, z] (C++: Eigen::Quaternion)"),
    _V3("v_j", "velocity v^w_{b_j}"),
    _V3("ba_j", "accelerometer bias at j"),
    _V3("bg_j", "gyroscope bias at j"),
    _V3("alpha", "preintegrated α̂ over [i, j], computed with biases ba_lin, bg_lin"),
    _V3("beta", "preintegrated β̂"),
    _Q("gamma", "preintegrated γ̂, unit [w, x, y, z] (C++: Eigen::Quaternion)"),
    _V3("ba_lin", "accelerometer bias the preintegration was computed with"),
    _V3("bg_lin", "gyroscope bias the preintegration was computed with"),
    _M3("J_alpha_ba", "∂α/∂b_a, block J[0:3, 9:12] of the propagated Jacobian"),
    _M3("J_alpha_bg", "∂α/∂b_g, block J[0:3, 12:15]"),
    _M3("J_beta_ba", "∂β/∂b_a, block J[6:9, 9:12]"),
    _M3("J_beta_bg", "∂β/∂b_g, block J[6:9, 12:15]"),
    _M3("J_gamma_bg", "∂δθ/∂b_g, block J[3:6, 12:15]"),
    Input("delta_t", "scalar", (), "preintegration interval Δt_k = t_j − t_i (s)", domain="positive"),
    _V3("gravity", "g^w with f = R_wbᵀ(a^w + g^w): [0, 0, 9.81] for a z-up world (eq 174's sign)"),
)

_J_DOC = "∂e/∂[δp_{0}, δθ_{0}] for p ← p + δp, q ← q ⊗ Exp(δθ) (J[{1}])"


def _error_jacobians(suffix=""):
    return (
        JacobianSpec("J_pose_i", ("p_i", "q_i"), R3_QUAT_RIGHT, _J_DOC.format("i", 0) + suffix),
        JacobianSpec("J_speed_bias_i", ("v_i", "ba_i", "bg_i"), euclidean_stack(3, 3, 3),
                     "∂e/∂[δv_i, δb_ai, δb_gi] (J[1])" + suffix),
        JacobianSpec("J_pose_j", ("p_j", "q_j"), R3_QUAT_RIGHT, _J_DOC.format("j", 2) + suffix),
        JacobianSpec("J_speed_bias_j", ("v_j", "ba_j", "bg_j"), euclidean_stack(3, 3, 3),
                     "∂e/∂[δv_j, δb_aj, δb_gj] (J[3])" + suffix),
    )


_ERROR_CONVENTIONS = (
    "e = [e_α; e_θ; e_β; e_ba; e_bg] of eq 174 (15, error-state order [δα, δθ, δβ, δb_a, δb_g]), "
    "e_α = R_iᵀ(p_j − p_i − v_iΔt + ½g^wΔt²) − α̂_c, e_θ = 2·vec(γ̂_c⁻¹ ⊗ q_i⁻¹ ⊗ q_j), "
    "e_β = R_iᵀ(v_j − v_i + g^wΔt) − β̂_c, e_b = b_j − b_i; first-order bias correction "
    "α̂_c = α̂ + J^α_ba·δb_a + J^α_bg·δb_g, β̂_c likewise, γ̂_c = γ̂ ⊗ Exp(J^γ_bg·δb_g), "
    "δb = b_i − b_lin. Jacobians J[0]..J[3] for the local update of eq 168: p ← p + δp, "
    "q ← q ⊗ Exp(δθ) (exact Exp; the small-angle [1, δθ/2] of eq 172 has the same "
    "derivative at 0), v, b additive. Gravity g^w is an input. Quaternions Hamilton [w, x, y, z].")

_ERROR_PRECONDITIONS = (
    "q_i, q_j, gamma have unit norm (conjugates are used as inverses; nothing is normalised). "
    "e_θ = 2·vec(·) takes the sign of the error quaternion: keep w > 0 for it (consistent "
    "quaternion signs). Every input gives a finite result.")

ERROR_KERNEL = KernelSpec(
    name="ImuError",
    snake_name="imu_error",
    family=FAMILY,
    summary="IMU measurement error (15-dim, eq 174) with first-order bias correction and "
            "Jacobians J[0]..J[3] for the local update q ← q ⊗ Exp(δθ)",
    conventions=_ERROR_CONVENTIONS,
    section="7.2",
    equations=("150", "152", "155", "156", "168", "169", "170", "172", "173", "174", "175",
               "176", "177", "178"),
    inputs=ERROR_INPUTS,
    residual=imu_error,
    residual_name="e",
    output_docs=(("e", "the 15-dim IMU error [e_α; e_θ; e_β; e_ba; e_bg]"),),
    jacobians=_error_jacobians(),
    preconditions=_ERROR_PRECONDITIONS,
    tangents="named",          # fewer ops, and derived faster, than "plain"; fixed, not searched
    # an error term: fused blocks in every weight form (docs/linearization.md)
    linearization=("none", "scalar", "sqrt_info"),
)

ERROR_WEIGHTED_KERNEL = KernelSpec(
    name="ImuErrorWeighted",
    snake_name="imu_error_weighted",
    family=FAMILY,
    summary="IMU measurement error weighted by a square-root information matrix, r = W·e, "
            "with Jacobians W·J[0]..W·J[3]",
    conventions="r = W·e with W (15×15) a square-root information (e.g. Lᵀ of P⁻¹ = L·Lᵀ, as "
                "VINS-Mono applies it), e as ImuError: " + _ERROR_CONVENTIONS,
    section="7.3",
    equations=("157", "158", "174"),
    inputs=(Input("sqrt_info", "matrix", (15, 15), "square-root information W (15×15), "
                  "rows and columns in the error-state order"),) + ERROR_INPUTS,
    residual=imu_error_weighted,
    residual_name="r",
    output_docs=(("r", "the weighted IMU error W·e"),),
    jacobians=_error_jacobians(", times W"),
    preconditions=_ERROR_PRECONDITIONS,
    tangents="named",          # as ImuError (the strategy search would take minutes)
    # an error term with its weight inside (r = W·e, W any 15×15), not linearized: for
    # any W, ImuErrorLinearizationSqrtInfo with the upper-triangular R of W = Q·R gives the
    # same cost, H and g (RᵀR = WᵀW) in 8600 ops, where this kernel's dense W·J makes each
    # of its forms 19398 ops (its input sqrt_info also clashes with that form's), and
    # each form adds seconds to every C++ build of the IMU test (docs/linearization.md)
)

KERNELS = (STEP_KERNEL, ERROR_KERNEL, ERROR_WEIGHTED_KERNEL)

# The propagation helper J ← F·J, P ← F·P·Fᵀ + V·Q·Vᵀ (emitted with the kernels).
EXTRA_TEMPLATES = (("cpp/imu/imu_propagation.h.j2", "slamjac/imu/imu_propagation.h"),
                   ("python/imu_propagation.py.j2", "imu_propagation.py"))
