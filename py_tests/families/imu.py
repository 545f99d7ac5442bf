"""IMU family (notes §7): valid inputs, independent references (numeric.py only), scales.

ImuError / ImuErrorWeighted: poses, velocities and biases at random; the preintegrated
γ̂ random and q_j = q_i ⊗ γ̂_c ⊗ Exp(ε) with a small error ε, so the error quaternion has
w > 0 as in use (a quarter of the samples negate q_j: the same rotation, e_θ of the other
sign — still a smooth function for the FD check). Bias changes b_i − b_lin are small in
half of the samples and up to ~1 in the others, so Exp(J^γ_bg·δb_g) takes both branches
(angle below and above the series switch θ = 1). ImuPreintegrationStep: readings of a
moving IMU (|a| ≲ 20 m/s², |ω| ≲ 3 rad/s), δt from 1 ms to 0.1 s, γ random.
"""

import numpy as np

from .. import bad_inputs as B
from .. import numeric as N

GRAVITY = 9.81


def _rotations(rng, n):
    return np.stack([N.quat_exp(w) for w in N.rotation_vectors(rng, n, np.pi)])


def _error_inputs(rng, n):
    u = lambda lo, hi, k=3: rng.uniform(lo, hi, size=(n, k))        # noqa: E731
    v = {"p_i": u(-5, 5), "v_i": u(-3, 3), "ba_i": u(-0.2, 0.2), "bg_i": u(-0.05, 0.05),
         "p_j": u(-5, 5), "v_j": u(-3, 3), "ba_j": u(-0.2, 0.2), "bg_j": u(-0.05, 0.05),
         "alpha": u(-3, 3), "beta": u(-3, 3),
         "ba_lin": u(-0.2, 0.2), "bg_lin": u(-0.05, 0.05),
         "delta_t": rng.uniform(0.01, 0.5, size=n)}
    large = np.arange(n) % 2 == 1                     # large bias changes: Exp's closed form
    v["bg_lin"][large] = rng.uniform(-1.0, 1.0, size=(int(large.sum()), 3))
    for name in ("J_alpha_ba", "J_alpha_bg", "J_beta_ba", "J_beta_bg", "J_gamma_bg"):
        v[name] = rng.uniform(-1, 1, size=(n, 3, 3))
    v["gravity"] = N.random_unit_vectors(rng, n) * GRAVITY
    v["q_i"] = _rotations(rng, n)
    v["gamma"] = _rotations(rng, n)
    q_j = np.empty((n, 4))
    for s in range(n):
        gamma_c = N.quat_multiply(v["gamma"][s], N.quat_exp(v["J_gamma_bg"][s] @ (v["bg_i"][s] - v["bg_lin"][s])))
        eps = rng.normal(size=3) * 0.05
        q_j[s] = N.quat_multiply(N.quat_multiply(v["q_i"][s], gamma_c), N.quat_exp(eps))
    flip = rng.random(n) < 0.25
    q_j[flip] *= -1.0
    v["q_j"] = q_j
    W = rng.uniform(-0.5, 0.5, size=(n, 15, 15))
    v["sqrt_info"] = np.triu(W) + 3.0 * np.eye(15)
    return v


def _step_inputs(rng, n):
    u = lambda lo, hi, k=3: rng.uniform(lo, hi, size=(n, k))        # noqa: E731
    return {"alpha": u(-3, 3), "beta": u(-3, 3), "gamma": _rotations(rng, n),
            "acc_0": u(-20, 20), "gyr_0": u(-3, 3), "acc_1": u(-20, 20), "gyr_1": u(-3, 3),
            "ba": u(-0.3, 0.3), "bg": u(-0.1, 0.1),
            "dt": np.exp(rng.uniform(np.log(1e-3), np.log(0.1), size=n))}


def sample(meta, n, rng):
    values = _step_inputs(rng, n) if meta["name"] == "ImuPreintegrationStep" else _error_inputs(rng, n)
    return {i["name"]: values[i["name"]] for i in meta["inputs"]}


# --- independent references (numeric.py's quaternions, written out here) ---------------
def midpoint_step(alpha, beta, gamma, acc_0, gyr_0, acc_1, gyr_1, ba, bg, dt):
    """One mid-point step (derive/errors/imu.py's definition), for one sample."""
    w = 0.5 * (gyr_0 + gyr_1) - bg
    gamma_next = N.quat_multiply(gamma, N.quat_exp(w * dt))
    a_mid = 0.5 * (N.quat_to_rotation(gamma) @ (acc_0 - ba) + N.quat_to_rotation(gamma_next) @ (acc_1 - ba))
    return alpha + beta * dt + 0.5 * a_mid * dt * dt, beta + a_mid * dt, gamma_next


def imu_error(x):
    """e of eq 174 with the bias correction, for one sample {name: value}."""
    dba = x["ba_i"] - x["ba_lin"]
    dbg = x["bg_i"] - x["bg_lin"]
    alpha_c = x["alpha"] + x["J_alpha_ba"] @ dba + x["J_alpha_bg"] @ dbg
    beta_c = x["beta"] + x["J_beta_ba"] @ dba + x["J_beta_bg"] @ dbg
    gamma_c = N.quat_multiply(x["gamma"], N.quat_exp(x["J_gamma_bg"] @ dbg))
    dt, g = x["delta_t"], x["gravity"]
    RiT = N.quat_to_rotation(x["q_i"]).T
    e_q = N.quat_multiply(N.quat_conjugate(gamma_c),
                          N.quat_multiply(N.quat_conjugate(x["q_i"]), x["q_j"]))
    return np.concatenate([
        RiT @ (x["p_j"] - x["p_i"] - x["v_i"] * dt + 0.5 * g * dt * dt) - alpha_c,
        2.0 * e_q[1:],
        RiT @ (x["v_j"] - x["v_i"] + g * dt) - beta_c,
        x["ba_j"] - x["ba_i"], x["bg_j"] - x["bg_i"]])


def _one(inputs, s):
    return {k: v[s] for k, v in inputs.items()}


def reference(meta, inputs):
    n = len(next(iter(inputs.values())))
    out = []
    for s in range(n):
        x = _one(inputs, s)
        if meta["name"] == "ImuPreintegrationStep":
            out.append(midpoint_step(**x)[0])
        elif meta["name"] == "ImuErrorWeighted":
            out.append(x["sqrt_info"] @ imu_error(x))
        else:
            out.append(imu_error(x))
    return np.stack(out)


def scale(meta, inputs):
    """S per sample: the size of the terms the residual is a sum or difference of."""
    norm = lambda k: np.abs(inputs[k]).sum(axis=-1)                 # noqa: E731
    if meta["name"] == "ImuPreintegrationStep":
        dt = inputs["dt"]
        return (norm("alpha") + norm("beta") * dt
                + (norm("acc_0") + norm("acc_1") + 2 * norm("ba")) * dt * dt + 1.0)
    dt = inputs["delta_t"]
    dbg = np.abs(inputs["bg_i"] - inputs["bg_lin"]).sum(axis=-1)
    dba = np.abs(inputs["ba_i"] - inputs["ba_lin"]).sum(axis=-1)
    blocks = sum(np.abs(inputs[k]).sum(axis=(-1, -2)) for k in
                 ("J_alpha_ba", "J_alpha_bg", "J_beta_ba", "J_beta_bg"))
    S = (norm("p_i") + norm("p_j") + (norm("v_i") + norm("v_j")) * (1 + dt)
         + norm("gravity") * (dt + dt * dt) + norm("alpha") + norm("beta")
         + blocks * (dba + dbg) + 4.0)
    if meta["name"] == "ImuErrorWeighted":
        S = S * np.abs(inputs["sqrt_info"]).sum(axis=-1).max(axis=-1)
    return S


# --- boundary and bad inputs (py_tests/test_hardening_bad_input.py) ----------------------
# boundary_cases(meta, base): what the preconditions of the family's kernels name, for
# one valid sample `base` (py_tests/bad_inputs.py: the Case type, the checks, the generic cases).
def boundary_cases(meta, base):
    # Documented: every input gives a finite result; nothing is normalised.
    name, cases = meta["name"], []
    identity_q = np.array([1.0, 0.0, 0.0, 0.0])
    if name == "ImuPreintegrationStep":
        def nothing_moves(meta, inputs, outputs, f32=False):
            # δt = 0: the state is unchanged, F = I and V = 0 (every noise enters with δt)
            B.all_finite(meta, inputs, outputs)
            a, b, g, F, V = outputs
            for got, want in ((a, inputs["alpha"]), (b, inputs["beta"]), (g, inputs["gamma"]),
                              (F, np.eye(15)), (V, np.zeros((15, 18)))):
                B.close(got, want, 1e-15, f32)

        def no_turn(meta, inputs, outputs, f32=False):
            B.all_finite(meta, inputs, outputs)       # ω̄ = 0: Exp's series branch at exactly 0
            B.close(outputs[2], inputs["gamma"], 1e-15, f32)
        cases += [B.Case(name, "dt = 0", dict(base, dt=np.array(0.0)), nothing_moves),
                  B.Case(name, "gyro readings equal to the bias (no rotation)",
                       dict(base, gyr_0=base["bg"].copy(), gyr_1=base["bg"].copy()), no_turn, fd=True),
                  B.Case(name, "gamma scaled by 2 (not unit)", dict(base, gamma=2.0 * base["gamma"]),
                       B.all_finite)]
    else:
        def at_rest(meta, inputs, outputs, f32=False):
            # Both states at the origin, at rest, biases at their linearisation point, the
            # preintegration the identity, no gravity: e = 0 exactly (r = W·0 likewise).
            B.all_finite(meta, inputs, outputs)
            B.close(outputs[0], np.zeros(15), 1e-15, f32)
        rest = dict(base, p_i=np.zeros(3), p_j=np.zeros(3), v_i=np.zeros(3), v_j=np.zeros(3),
                    q_i=identity_q, q_j=identity_q, gamma=identity_q, alpha=np.zeros(3), beta=np.zeros(3),
                    ba_i=base["ba_lin"].copy(), ba_j=base["ba_lin"].copy(),
                    bg_i=base["bg_lin"].copy(), bg_j=base["bg_lin"].copy(), gravity=np.zeros(3))
        cases += [B.Case(name, "both states at rest, identity preintegration", rest, at_rest, fd=True),
                  B.Case(name, "delta_t = 0", dict(base, delta_t=np.array(0.0)), B.all_finite),
                  B.Case(name, "q_j = -q_j (same rotation, other sign)", dict(base, q_j=-base["q_j"]), B.all_finite),
                  B.Case(name, "q_i scaled by 2 (not unit)", dict(base, q_i=2.0 * base["q_i"]), B.all_finite)]
    return cases


# --- the audit of the notes' §7 (py_tests/test_audit_families.py; py_tests/audit_pins.py) ---
AUDIT_PINS = (
    ("imu.eq150", "inconsistent", "γ ⊗ γ̂ is not a difference (≠ 1 at γ = γ̂) and b_ak − b̂_a is not z's b_ak+1 − b_ak; eq 156 has γ̂⁻¹ ⊗ γ"),
    ("imu.eq151", "correct", "solving each line for α, β, γ gives eq 152's observation"),
    ("imu.eq152", "correct", "α = R_kᵀ(p_k+1 − p_k − v_kΔt + ½gΔt²), β = R_kᵀ(v_k+1 − v_k + gΔt), γ = q_k⁻¹ ⊗ q_k+1 are the kernel's observation"),
    ("imu.eq153", "correct", "the integrands are β̂, R_t(â − b − n) and ½γ ⊗ [0, ω̂ − b_g − n_g], the step's rates at δt = 0"),
    ("imu.eq154", "typo", "line 4's middle γ̂_t ⊗ γ̂_t+1 has γ̂_t+1 on both sides; the rest is the first-order form of Exp(ω̄δt)"),
    ("imu.eq155", "correct", "ẑ's bias rows are 0: z − e = (b_k+1 − b_k) − (b_k+1 − b_k)"),
    ("imu.eq156", "correct", "z ⊖ ẑ with eq 152's z and eq 155's ẑ, rotation as γ̂⁻¹ ⊗ q_k⁻¹ ⊗ q_k+1"),
    ("imu.eq158", "correct", "each arg min's objective is one term ‖e‖²_P = eᵀP⁻¹e = eᵀΩe, Ω = P⁻¹"),
    ("imu.eq162", "correct", "e + JΔ, J = [J[0] … J[3]] by blocks: each line is the same first-order expansion"),
    ("imu.eq163", "correct", "J[0]..J[3] group [p_k, q_k], [v_k, b_ak, b_gk] and the same at k+1, as the kernel ImuError's Jacobians do"),
    ("imu.eq165", "typo", "line 1 drops eq 164's weight (JᵀΩJΔ = −JᵀΩe); line 2's b is not eq 26's row"),
    ("imu.eq167", "correct", "with ⊕ as eq 168 defines it, each line is the kernel's retraction of that variable"),
    ("imu.eq168", "correct", "p, v, b additive and q ← q ⊗ Δq, Δq = Exp(δθ): the kernel's retractions (q local)"),
    ("imu.eq169", "dimension", "the printed e has a 4-row quaternion: its Jacobian is 16×32, not 15×32"),
    ("imu.eq170", "correct", "q ⊗ [1, ½δθ] and q ⊗ Exp(δθ) have the same derivative at δθ = 0"),
    ("imu.eq171", "correct", "[cos(θ/2), u sin(θ/2)] is the quaternion of exp([θ]×)"),
    ("imu.eq172", "correct", "[1, θ/2] is Exp(θ)'s first-order Taylor polynomial"),
    ("imu.eq173", "correct", "2 sin(θ/2)u = θ to first order; 2[·]_xyz is the kernel's e_θ"),
    ("imu.eq174", "correct", "the kernel's e, row for row (β and γ swapped as the text says)"),
    ("imu.eq175[0,0]", "correct", "∂(R_kᵀp_k+1 − R_kᵀp_k)/∂p_k = −R_kᵀ"),
    ("imu.eq175[0,1]", "correct", "R_kᵀ ← Exp(−δθ)R_kᵀ: δ(R_kᵀu) = [R_kᵀu]×δθ"),
    ("imu.eq175[1,0]", "correct", "e_θ does not depend on p_k"),
    ("imu.eq175[1,1]", "typo", "−[q_k+1⁻¹ ⊗ q_k]_L[γ̂]_R belongs: printed has no minus, γ for γ̂, q_k⁻¹ for q_k"),
    ("imu.eq175[2,0]", "correct", "e_β does not depend on p_k"),
    ("imu.eq175[2,1]", "typo", "[R_kᵀ(v_k+1 − v_k + gΔt)]× belongs; p_k+1 − p_k printed for v_k+1 − v_k"),
    ("imu.eq175[3,0]", "correct", "bias rows do not depend on the pose"),
    ("imu.eq175[3,1]", "correct", "the same"),
    ("imu.eq175[4,0]", "correct", "the same"),
    ("imu.eq175[4,1]", "correct", "the same"),
    ("imu.eq176[0,0]", "correct", "∂(−R_kᵀv_kΔt)/∂v_k = −R_kᵀΔt"),
    ("imu.eq176[0,1]", "correct", "α̂_c = α̂ + J^α_ba δb_a: −J^α_ba"),
    ("imu.eq176[0,2]", "correct", "−J^α_bg likewise"),
    ("imu.eq176[1,0]", "correct", "e_θ does not depend on v_k"),
    ("imu.eq176[1,1]", "correct", "γ̂ does not depend on b_a"),
    ("imu.eq176[1,2]", "correct", "2vec(Exp(−Jδb) ⊗ C) → −[C]_R,3×3·J at δb = 0"),
    ("imu.eq176[2,0]", "correct", "∂(−R_kᵀv_k)/∂v_k = −R_kᵀ"),
    ("imu.eq176[2,1]", "correct", "−J^β_ba"),
    ("imu.eq176[2,2]", "correct", "−J^β_bg"),
    ("imu.eq176[3,0]", "correct", "e_ba = b_ak+1 − b_ak"),
    ("imu.eq176[3,1]", "correct", "∂e_ba/∂b_ak = −I"),
    ("imu.eq176[3,2]", "correct", "e_ba does not depend on b_g"),
    ("imu.eq176[4,0]", "correct", "e_bg does not depend on v_k"),
    ("imu.eq176[4,1]", "correct", "nor on b_a"),
    ("imu.eq176[4,2]", "correct", "∂e_bg/∂b_gk = −I"),
    ("imu.eq177[0,0]", "correct", "∂(R_kᵀp_k+1)/∂p_k+1 = R_kᵀ"),
    ("imu.eq177[0,1]", "correct", "e_α does not depend on q_k+1"),
    ("imu.eq177[1,0]", "correct", "e_θ does not depend on p_k+1"),
    ("imu.eq177[1,1]", "dimension", "[C]_L is 4×4 in a 3×3 slot; its lower-right 3×3 block is right"),
    ("imu.eq177[2,0]", "correct", "e_β does not depend on p_k+1"),
    ("imu.eq177[2,1]", "correct", "nor on q_k+1"),
    ("imu.eq177[3,0]", "correct", "bias rows"),
    ("imu.eq177[3,1]", "correct", "bias rows"),
    ("imu.eq177[4,0]", "correct", "bias rows"),
    ("imu.eq177[4,1]", "correct", "bias rows"),
    ("imu.eq178[0,0]", "correct", "e_α does not depend on v_k+1"),
    ("imu.eq178[0,1]", "correct", "nor on b_ak+1"),
    ("imu.eq178[0,2]", "correct", "nor on b_gk+1"),
    ("imu.eq178[1,0]", "correct", "e_θ: only q's and b_gk (through γ̂_c)"),
    ("imu.eq178[1,1]", "correct", "the same"),
    ("imu.eq178[1,2]", "correct", "the correction uses b_gk, not b_gk+1"),
    ("imu.eq178[2,0]", "correct", "∂(R_kᵀv_k+1)/∂v_k+1 = R_kᵀ"),
    ("imu.eq178[2,1]", "correct", "e_β's α̂/β̂ correction uses b_k"),
    ("imu.eq178[2,2]", "correct", "the same"),
    ("imu.eq178[3,0]", "correct", "bias rows"),
    ("imu.eq178[3,1]", "correct", "∂e_ba/∂b_ak+1 = I"),
    ("imu.eq178[3,2]", "correct", "bias rows"),
    ("imu.eq178[4,0]", "correct", "bias rows"),
    ("imu.eq178[4,1]", "correct", "bias rows"),
    ("imu.eq178[4,2]", "correct", "∂e_bg/∂b_gk+1 = I"),
    ("imu.eq179.F", "unverifiable", "F_01, F_03, F_04, F_11, F_21, F_23, F_24 are named, never given"),
    ("imu.eq179.F_printed", "typo", "rows δb_a, δb_g print their I under δβ, δb_a instead of on the diagonal"),
    ("imu.eq179.V", "unverifiable", "two block rows of five, four block columns of six, G_ij never given"),
    ("imu.eq179.V_printed", "correct", "∂β_t+1/∂n_a = −½R δt at both ends (readings = true + noise)"),
    ("imu.eq180", "convention", "I + F_tδt is the first-order transition only for a continuous-time F_t; eq 179's F is already the transition"),
)

AUDIT_ENTRIES = {
    # eq 179: the four misplaced identity blocks, diagonal entries only (12 entries)
    "imu.eq179.F_printed": sorted([[9 + i, 6 + i] for i in range(3)] + [[9 + i, 9 + i] for i in range(3)]
                                  + [[12 + i, 9 + i] for i in range(3)] + [[12 + i, 12 + i] for i in range(3)]),
    # eq 175 (δβ, θ_k): [u]× has 6 non-zero entries, all wrong; the diagonal zeros agree
    "imu.eq175[2,1]": [[i, j] for i in range(3) for j in range(3) if i != j],
}

AUDIT_EXPLAINS = {
    "imu.eq179.F": ("never given",),                       # unverifiable: what is missing
    "imu.eq179.V": ("two block rows", "n_ba, n_bg", "G_21"),
    "imu.eq154": ("[1, ½ω̄δt]", "line 4 (middle: γ̂_t ⊗ γ̂_t+1) is typo",   # both increments
                  "line 1 (α̂_t + ½(β̂_t + β̂_t+1)δt) is convention"),
    "imu.eq169": ("stated R^{15×32} but is 16×32",),         # the shape
    "imu.eq177[1,1]": ("printed expression is 4×4, the derived 3×3", "values are right"),
}

AUDIT_MUTATIONS = (("175[0,0]", (1, 2)), ("176[0,1]", (0, 1)), ("178[2,0]", (2, 2)), ("174", (4, 0)),
                   ("163", (1, 0)), ("168", (0, 0)))


def AUDIT_MUTATE(value):
    """The change of one printed entry: 1 − value (never the value itself)."""
    return -value + 1


def audit_eq175_rotation_block_lists_every_entry(findings):
    assert len(findings["imu.eq175[1,1]"]["entries"]) == 9


def audit_eq150_flags_the_rotation_and_bias_rows_only(findings):
    rows = sorted({e["index"][0] for e in findings["imu.eq150"]["entries"]})
    assert rows == [6, 7, 8, 9, 10, 11, 12, 13, 14, 15]


def audit_correcting_the_three_misprints_of_eq175_rotation_block(notes, points, formula):
    """−br([γ̂]_R[q_k+1⁻¹ ⊗ q_k]_L) is right; each single fix alone leaves a typo."""
    import dataclasses
    from derive import audit
    f = formula("175[1,1]")
    gamma_hat, q_k, q_k1 = notes.gamma_h, notes.q_k, notes.q_k1

    def block(sign, gamma, inner):
        return lambda: sign * notes._br(notes.q_right(gamma) * notes.q_left(notes._mul(notes._conj(q_k1), inner)))

    fixed = dataclasses.replace(f, notes=block(-1, gamma_hat, q_k))
    assert audit.audit_formula(fixed, notes.CONTEXT, points)[0]["verdict"] == "correct"
    for partial in (block(-1, notes.gamma_o, notes.q_wb), block(1, gamma_hat, notes.q_wb),
                    block(1, notes.gamma_o, q_k)):
        assert audit.audit_formula(dataclasses.replace(f, notes=partial), notes.CONTEXT, points)[0]["verdict"] == "typo"


def audit_correcting_eq179_bias_rows_makes_it_a_first_order_convention(notes, points, formula):
    import dataclasses
    import sympy as sp
    from derive import audit
    f = formula("179.F_printed")

    def fixed():
        M = sp.Matrix(f.notes())
        M[9:15, 6:15] = sp.zeros(6, 9)
        M[9:15, 9:15] = sp.eye(6)
        return M
    finding, _ = audit.audit_formula(dataclasses.replace(f, notes=fixed), notes.CONTEXT, points)
    assert finding["verdict"] == "convention" and "first order in δt" in finding["explanation"]


def audit_the_literal_eq175_product_cannot_be_formed(notes):
    import pytest
    import sympy as sp
    gamma = notes.gamma_o
    with pytest.raises(sp.ShapeError):
        notes.q_right(gamma) * notes._br(notes.q_left(notes._mul(notes._conj(notes.q_k1), notes.q_wb)))


def audit_small_angle_truncation_is_the_first_order_taylor(notes):
    import sympy as sp
    from derive import lie
    x = lie.vector_symbols("x", 3)
    assert lie.truncated_in_scale(lie.quat_exp, x, 1) == sp.Matrix([1]).col_join(x / 2)
    assert notes._first_order_increment(lie.quat_exp(x)) == sp.Matrix([1]).col_join(x / 2)


def audit_sample_points_are_valid(notes, points):
    import sympy as sp
    bound = notes.CONTEXT.bindings()
    for q in (notes.q_k, notes.q_k1, notes.gamma_h):
        fn = sp.lambdify(sorted(sp.Matrix(q).xreplace(bound).free_symbols, key=sp.default_sort_key),
                         list(sp.Matrix(q).xreplace(bound)))
        args = sorted(sp.Matrix(q).xreplace(bound).free_symbols, key=sp.default_sort_key)
        vals = np.array(fn(*[points[a] for a in args]))
        assert np.allclose(np.sum(vals**2, axis=0), 1.0)
    assert np.allclose(sum(points[s] ** 2 for s in notes.gamma_t), 1.0)
    phi = np.linalg.norm(np.stack([points[s] for s in notes.phi]), axis=0)
    assert np.all(phi >= 0.2) and np.all(points[notes.dt] > 0) and np.all(points[notes.Dt] > 0)
