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
