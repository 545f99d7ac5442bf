"""IMU family (notes §7) beyond the generic FD test (test_kernels_fd.py covers the four
Jacobian blocks of ImuError / ImuErrorWeighted, batched, unbatched and float32):

* the step's derived F and V against finite differences of the step on the error state;
* the block pattern of F and V that the propagation helper relies on, on the derivation;
* the helper against the dense products;
* exact Exp(δθ) and the small-angle δq = [1, δθ/2] give the same Jacobians;
* a spiral with analytic IMU readings: preintegration converges to the true relative
  motion at the mid-point rule's order, and the residual at the true states is ≈ 0;
* the first-order bias correction against re-integration: error second order;
* what the audit of the notes' §7 rests on, numerically and without the audit engine
  (eq 175's rotation and β blocks, eq 177, eq 150, eq 154; the audit's compact F, V equal
  the generated kernel's; F is the first-order step of the continuous-time matrix).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from derive import lie
from derive.notes import imu as notes
from derive.notes import lambdify_closed_form

from . import numeric as N
from .families import imu as fam

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "generated" / "python"))
from slamjac_kernels import imu, imu_propagation  # noqa: E402

STEP_META = {"name": "ImuPreintegrationStep"}


def _step(x, alpha=None, beta=None, gamma=None, **readings):
    args = dict(x)
    args.update({k: v for k, v in (("alpha", alpha), ("beta", beta), ("gamma", gamma)) if v is not None})
    args.update(readings)
    a, b, g, F, V = imu.imu_preintegration_step(
        args["alpha"], args["beta"], args["gamma"], args["acc_0"], args["gyr_0"],
        args["acc_1"], args["gyr_1"], args["ba"], args["bg"], args["dt"])
    return a, b, g, F, V


def _error_state_after(x, dx, nz):
    """The error state at t+1, read from the generated step run on the perturbed state
    x ⊞ δx with noisy readings (â − n), relative to the unperturbed step (module doc of
    derive/errors/imu.py): [α'(δ) − α', 2·vec(γ'⁻¹ ⊗ γ'(δ)), β'(δ) − β', δb + n_b·δt]."""
    a0, b0, g0, _, _ = _step(x)
    a1, b1, g1, _, _ = _step(
        x, alpha=x["alpha"] + dx[0:3], beta=x["beta"] + dx[6:9],
        gamma=N.quat_multiply(x["gamma"], N.quat_exp(dx[3:6])),
        acc_0=x["acc_0"] - nz[0:3], gyr_0=x["gyr_0"] - nz[3:6],
        acc_1=x["acc_1"] - nz[6:9], gyr_1=x["gyr_1"] - nz[9:12],
        ba=x["ba"] + dx[9:12], bg=x["bg"] + dx[12:15])
    rot = N.quat_multiply(N.quat_conjugate(g0), g1)
    return np.concatenate([a1 - a0, 2 * rot[1:], b1 - b0,
                           dx[9:12] + nz[12:15] * x["dt"], dx[12:15] + nz[15:18] * x["dt"]])


def _fd(f, dim, h=1e-5):
    """Central difference with one Richardson step (as test_kernels_fd.py), columns."""
    def central(step):
        cols = []
        for k in range(dim):
            d = np.zeros(dim)
            d[k] = step
            cols.append((f(d) - f(-d)) / (2 * step))
        return np.stack(cols, axis=1)
    return (4 * central(h / 2) - central(h)) / 3


@pytest.fixture(scope="module")
def step_samples():
    rng = np.random.default_rng(61)
    inputs = fam.sample({"name": "ImuPreintegrationStep", "inputs": [{"name": k} for k in
                         ("alpha", "beta", "gamma", "acc_0", "gyr_0", "acc_1", "gyr_1", "ba", "bg", "dt")]},
                        24, rng)
    return [{k: v[s] for k, v in inputs.items()} for s in range(24)]


# Tolerance for F and V: the FD's rounding ≈ ε·S/h with S = the step's term scale
# (family scale()), ×3 for Richardson; measured worst error/S below 1e-10. Accept
# 1e-9·S + 1e-9·max|F|: a sign error, or a 1e-6 relative error of an entry of size
# ≳ 1e-3 (every nonzero entry here), is far above it (test_checker_catches_broken_F).
def _tol(x, M):
    S = fam.scale({"name": "ImuPreintegrationStep"}, {k: np.asarray(v)[None] for k, v in x.items()})[0]
    return 1e-9 * S + 1e-9 * np.abs(M).max()


def _check_F_V(x, F, V):
    F_fd = _fd(lambda d: _error_state_after(x, d, np.zeros(18)), 15)
    V_fd = _fd(lambda n: _error_state_after(x, np.zeros(15), n), 18)
    return np.abs(F - F_fd).max() / _tol(x, F), np.abs(V - V_fd).max() / _tol(x, V)


def test_derived_F_and_V_match_finite_differences_of_the_step(step_samples):
    worst = 0.0
    for x in step_samples:
        _, _, _, F, V = _step(x)
        rf, rv = _check_F_V(x, F, V)
        worst = max(worst, rf, rv)
    assert worst < 0.5, worst


def test_F_and_V_of_large_steps_match_finite_differences(step_samples):
    # |ω̄|·δt ≥ 1 rad: the closed forms (not the Taylor branches) of Exp's and J_r's
    # coefficients; the samples above stay below 0.6 rad.
    rng = np.random.default_rng(62)
    worst, smallest_angle = 0.0, np.inf
    for x in step_samples[:8]:
        x = dict(x, dt=rng.uniform(0.6, 1.5))
        w_mid = (x["gyr_0"] + x["gyr_1"]) / 2 - x["bg"]
        x["gyr_1"] = x["gyr_1"] + 2.0 * w_mid / np.linalg.norm(w_mid)     # |ω̄| ≥ 1 rad/s
        smallest_angle = min(smallest_angle, np.linalg.norm((x["gyr_0"] + x["gyr_1"]) / 2 - x["bg"]) * x["dt"])
        _, _, _, F, V = _step(x)
        worst = max(worst, *_check_F_V(x, F, V))
    assert smallest_angle > 1.0, smallest_angle
    assert worst < 0.5, worst


def test_checker_catches_broken_F(step_samples):
    # The same check must reject an F or V with one entry off by 1e-6 relative.
    x = step_samples[3]
    _, _, _, F, V = _step(x)
    for M, which in ((F, 0), (V, 1)):
        i, j = np.unravel_index(np.argmax(np.abs(M) * (np.abs(M) != 1.0)), M.shape)
        broken = M.copy()
        broken[i, j] *= 1 + 1e-6
        ratios = _check_F_V(x, broken, V) if which == 0 else _check_F_V(x, F, broken)
        assert ratios[which] > 1.0, (which, i, j, ratios)


def test_batched_step_equals_unbatched(step_samples):
    stacked = {k: np.stack([x[k] for x in step_samples]) for k in step_samples[0]}
    batched = _step(stacked)
    for s, x in enumerate(step_samples):
        for b, o in zip(batched, _step(x)):
            np.testing.assert_allclose(b[s], o, rtol=1e-12, atol=1e-14)


# --- the block pattern the helper relies on -----------------------------------------------
IDENTITY_BLOCKS_F = {(0, 0), (2, 2), (3, 3), (4, 4)}
GENERAL_BLOCKS_F = {(0, 1), (0, 2), (0, 3), (0, 4), (1, 1), (1, 4), (2, 1), (2, 3), (2, 4)}
NONZERO_BLOCKS_V = {(r, c) for r in (0, 2) for c in range(4)} | {(1, 1), (1, 3), (3, 4), (4, 5)}


def test_block_pattern_of_the_derived_F_and_V():
    from derive.errors import imu as spec_module
    _, values = spec_module._transition_program()
    F, V = values["F"], values["V"]
    for r in range(5):
        for c in range(5):
            B = F[3 * r:3 * r + 3, 3 * c:3 * c + 3]
            if (r, c) in IDENTITY_BLOCKS_F:
                assert B == sp.eye(3), (r, c)
            elif (r, c) not in GENERAL_BLOCKS_F:
                assert B == sp.zeros(3, 3), (r, c)
        for c in range(6):
            if (r, c) not in NONZERO_BLOCKS_V:
                assert V[3 * r:3 * r + 3, 3 * c:3 * c + 3] == sp.zeros(3, 3), ("V", r, c)


def test_propagation_helper_equals_dense_products(step_samples):
    rng = np.random.default_rng(7)
    stacked = {k: np.stack([x[k] for x in step_samples]) for k in step_samples[0]}
    _, _, _, F, V = _step(stacked)
    n = F.shape[0]
    J = rng.normal(size=(n, 15, 15))
    A = rng.normal(size=(n, 15, 15))
    P = A @ np.swapaxes(A, -1, -2)
    q = rng.uniform(1e-6, 1e-2, size=(n, 18))
    J1, P1 = imu_propagation.imu_propagate(F, V, q, J, P)
    J_dense = F @ J
    P_dense = F @ P @ np.swapaxes(F, -1, -2) + (V * q[:, None, :]) @ np.swapaxes(V, -1, -2)
    scale = np.abs(P_dense).max()
    np.testing.assert_allclose(J1, J_dense, rtol=0, atol=1e-13 * np.abs(J_dense).max())
    np.testing.assert_allclose(P1, P_dense, rtol=0, atol=1e-13 * scale)
    for s in range(3):                                  # unbatched
        j, p = imu_propagation.imu_propagate(F[s], V[s], q[s], J[s], P[s])
        np.testing.assert_allclose(j, J1[s], rtol=1e-14, atol=1e-14 * np.abs(J1[s]).max())
        np.testing.assert_allclose(p, P1[s], rtol=1e-14, atol=1e-14 * np.abs(P1[s]).max())
    assert imu_propagation.imu_propagate(F, V, q, J, None)[1] is None


# --- exact Exp(δθ) vs the small-angle δq = [1, δθ/2] ---------------------------------------
def test_small_angle_and_exact_dq_have_the_same_tangent_map():
    from derive.chain_rule import tangent_map
    from derive.retractions import R3_QUAT_RIGHT, R3_QUAT_RIGHT_SMALL_ANGLE
    p = sp.Matrix(sp.symbols("p0:3", real=True))
    q = sp.Matrix(sp.symbols("q0:4", real=True))
    exact = tangent_map(R3_QUAT_RIGHT, [p, q])
    small = tangent_map(R3_QUAT_RIGHT_SMALL_ANGLE, [p, q])
    assert all(sp.expand(a - b) == sp.zeros(*a.shape) for a, b in zip(exact, small))


def test_small_angle_perturbation_gives_the_kernels_jacobians():
    # The generated J_pose_i/J_pose_j (derived with Exp) also pass the FD check when the
    # FD perturbs q ← q ⊗ [1, δθ/2]: the derivative at δ = 0 is the same.
    from .test_kernels_fd import KERNELS, check_jacobians_fd, kernel_function
    rng = np.random.default_rng(5)
    for name in ("ImuError", "ImuErrorWeighted"):
        meta = next(m for m in KERNELS if m["name"] == name)
        inputs = fam.sample(meta, 40, rng)
        small = {"J_pose_i": "r3_quat_right_small_angle", "J_pose_j": "r3_quat_right_small_angle"}
        failures, worst = check_jacobians_fd(kernel_function(meta), meta, inputs, small)
        assert not failures and worst < 0.5, (name, worst, failures[:3])


# --- synthetic trajectory ---------------------------------------------------------------------
# A helix p(t) = [r cos ωt, r sin ωt, c·t + 0.2 sin 2t] with orientation R(t) = Rz(ψ)·Ry(θ),
# ψ = 0.7t + 0.3 sin t, θ = 0.4 sin 1.3t: the body rate and the specific force are
# analytic, ω_b = Ry(θ)ᵀ·[0, 0, ψ̇] + [0, θ̇, 0] and f = Rᵀ(p̈ + g^w), g^w = [0, 0, 9.81]
# (the kernels' sign convention); the readings add constant biases.
G_W = np.array([0.0, 0.0, 9.81])
BA = np.array([0.05, -0.03, 0.08])
BG = np.array([0.01, 0.02, -0.015])


def _Rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _Ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def _truth(t):
    r, w, c = 2.0, 1.1, 0.3
    p = np.array([r * np.cos(w * t), r * np.sin(w * t), c * t + 0.2 * np.sin(2 * t)])
    v = np.array([-r * w * np.sin(w * t), r * w * np.cos(w * t), c + 0.4 * np.cos(2 * t)])
    acc = np.array([-r * w * w * np.cos(w * t), -r * w * w * np.sin(w * t), -0.8 * np.sin(2 * t)])
    psi, psi_d = 0.7 * t + 0.3 * np.sin(t), 0.7 + 0.3 * np.cos(t)
    th, th_d = 0.4 * np.sin(1.3 * t), 0.52 * np.cos(1.3 * t)
    R = _Rz(psi) @ _Ry(th)
    omega = _Ry(th).T @ np.array([0, 0, psi_d]) + np.array([0, th_d, 0])
    return p, v, R, R.T @ (acc + G_W) + BA, omega + BG


def _quat(R):
    return N.quat_exp(N.so3_log(R))


def _preintegrate(t0, t1, rate, ba=BA, bg=BG):
    n = int(round((t1 - t0) * rate))
    ts = np.linspace(t0, t1, n + 1)
    readings = [_truth(t) for t in ts]
    acc = np.stack([r[3] for r in readings])
    gyr = np.stack([r[4] for r in readings])
    return imu_propagation.imu_preintegrate(acc, gyr, (t1 - t0) / n, ba, bg)


def _true_relative(t0, t1):
    p0, v0, R0, _, _ = _truth(t0)
    p1, v1, R1, _, _ = _truth(t1)
    T = t1 - t0
    return (R0.T @ (p1 - p0 - v0 * T + 0.5 * G_W * T * T), R0.T @ (v1 - v0 + G_W * T), R0.T @ R1)


def _errors(t0, t1, rate):
    a, b, g, _, _ = _preintegrate(t0, t1, rate)
    a_t, b_t, R_t = _true_relative(t0, t1)
    return np.array([np.abs(a - a_t).max(), np.abs(b - b_t).max(),
                     np.abs(N.so3_log(R_t.T @ N.quat_to_rotation(g))).max()])


def test_preintegration_converges_at_second_order():
    # Errors of α, β, γ over 1 s at 100, 200, 400 Hz: the mid-point rule is second order,
    # so halving δt divides them by ≈ 4 (measured ratios 3.9–4.1; accept 3.5–4.5), and at
    # 200 Hz they are already below 1e-4 (m, m/s, rad).
    e100, e200, e400 = (_errors(0.3, 1.3, r) for r in (100, 200, 400))
    assert np.all(e200 < 1e-4), e200
    for coarse, fine in ((e100, e200), (e200, e400)):
        ratio = coarse / fine
        assert np.all((ratio > 3.5) & (ratio < 4.5)), ratio


def test_residual_at_the_true_states_is_near_zero():
    t0, t1 = 0.3, 1.3
    a, b, g, J, _ = _preintegrate(t0, t1, 200)
    p0, v0, R0, _, _ = _truth(t0)
    p1, v1, R1, _, _ = _truth(t1)
    q0, q1 = _quat(R0), _quat(R1)
    blocks = dict(J_alpha_ba=J[0:3, 9:12], J_alpha_bg=J[0:3, 12:15], J_beta_ba=J[6:9, 9:12],
                  J_beta_bg=J[6:9, 12:15], J_gamma_bg=J[3:6, 12:15])
    e, *_ = imu.imu_error(p0, q0, v0, BA, BG, p1, q1, v1, BA, BG, a, b, g, BA, BG,
                          delta_t=t1 - t0, gravity=G_W, **blocks)
    # the preintegration's own error at 200 Hz (test above: < 1e-4), nothing more
    errors = _errors(t0, t1, 200)
    assert np.abs(e[0:3]).max() <= 1.01 * errors[0] + 1e-12
    assert np.abs(e[6:9]).max() <= 1.01 * errors[1] + 1e-12
    assert np.abs(e[3:6]).max() <= 1.01 * errors[2] + 1e-9
    assert np.all(e[9:15] == 0.0)


# --- bias correction -----------------------------------------------------------------------
def _corrected_minus_reintegrated(d_ba, d_bg):
    """[α_re − α̂_c, 2·vec(γ̂_c⁻¹ ⊗ γ_re), β_re − β̂_c] from the kernel: with p_i = v_i = 0,
    q_i = 1 and g = 0 the IMU error's first nine rows are exactly these differences."""
    t0, t1 = 0.3, 1.3
    a, b, g, J, _ = _preintegrate(t0, t1, 200)
    a2, b2, g2, _, _ = _preintegrate(t0, t1, 200, BA + d_ba, BG + d_bg)
    blocks = dict(J_alpha_ba=J[0:3, 9:12], J_alpha_bg=J[0:3, 12:15], J_beta_ba=J[6:9, 9:12],
                  J_beta_bg=J[6:9, 12:15], J_gamma_bg=J[3:6, 12:15])
    z, one = np.zeros(3), np.array([1.0, 0, 0, 0])
    e, *_ = imu.imu_error(z, one, z, BA + d_ba, BG + d_bg, a2, g2, b2, z, z,
                          a, b, g, BA, BG, delta_t=t1 - t0, gravity=z, **blocks)
    return e[0:9], np.concatenate([a2 - a, b2 - b])


def test_first_order_bias_correction_error_is_second_order():
    # δb = s·(0.2 m/s², 0.02 rad/s) directions; halving s divides the error of the
    # corrected values by ≈ 4 (second order), while the change itself halves.
    d_ba, d_bg = np.array([0.2, -0.1, 0.15]), np.array([0.02, 0.015, -0.02])
    errs, changes = [], []
    for s in (1.0, 0.5, 0.25):
        e, change = _corrected_minus_reintegrated(s * d_ba, s * d_bg)
        errs.append(np.abs(e).max())
        changes.append(np.abs(change).max())
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert all(3.6 < r < 4.4 for r in ratios), (errs, ratios)
    assert errs[0] < 0.05 * changes[0], (errs, changes)       # first order captured


# --- the notes' §7 claims numerically, independent of the audit engine (derive/notes/imu.py) -
def _qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _qconj(q):
    return np.array([q[0], -q[1], -q[2], -q[3]])


def _qexp(v):
    th = np.linalg.norm(v)
    return np.concatenate([[np.cos(th / 2)], np.sin(th / 2) / th * v]) if th > 0 else np.array([1.0, 0, 0, 0])


def _rot(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _hat(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _qL(q):
    return np.stack([_qmul(q, e) for e in np.eye(4)], axis=1)


def _qR(q):
    return np.stack([_qmul(e, q) for e in np.eye(4)], axis=1)


@pytest.fixture(scope="module")
def state():
    rng = np.random.default_rng(7)
    unit = lambda: (lambda v: v / np.linalg.norm(v))(rng.normal(size=4))  # noqa: E731
    return dict(qk=unit(), qk1=unit(), gh=unit(), pk=rng.normal(size=3), pk1=rng.normal(size=3),
                vk=rng.normal(size=3), vk1=rng.normal(size=3), g=rng.normal(size=3), Dt=0.7)


def _e_theta(s, qk):
    return 2 * _qmul(_qmul(_qconj(s["gh"]), _qconj(qk)), s["qk1"])[1:]


def _e_beta(s, qk):
    return _rot(qk).T @ (s["vk1"] - s["vk"] + s["g"] * s["Dt"])


def _fd_q(f, s, h=1e-6):
    """Central differences of f(q_k ⊗ Exp(δ)) in δ (the kernels' local update)."""
    cols = []
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        cols.append((f(s, _qmul(s["qk"], _qexp(d))) - f(s, _qmul(s["qk"], _qexp(-d)))) / (2 * h))
    return np.stack(cols, axis=1)


def test_eq175_rotation_block_numerically(state):
    """FD of e_θ in δθ_k equals −br([q_k+1⁻¹ ⊗ q_k]_L[γ̂]_R), not the printed product."""
    s = state
    J = _fd_q(_e_theta, s)
    derived = -(_qL(_qmul(_qconj(s["qk1"]), s["qk"])) @ _qR(s["gh"]))[1:, 1:]
    assert np.allclose(J, derived, atol=1e-8)
    gamma = _qmul(_qconj(s["qk"]), s["qk1"])
    printed = (_qR(gamma) @ _qL(_qmul(_qconj(s["qk1"]), _qconj(s["qk"]))))[1:, 1:]
    assert np.max(np.abs(printed - J)) > 0.1


def test_eq175_beta_row_numerically(state):
    s = state
    J = _fd_q(_e_beta, s)
    Rt = _rot(s["qk"]).T
    assert np.allclose(J, _hat(Rt @ (s["vk1"] - s["vk"] + s["g"] * s["Dt"])), atol=1e-8)
    assert np.max(np.abs(J - _hat(Rt @ (s["pk1"] - s["pk"] + s["g"] * s["Dt"])))) > 0.1


def test_eq177_block_is_the_lower_right_of_the_printed_4x4(state):
    s = state

    def e_theta_j(s_, qk1):
        return 2 * _qmul(_qmul(_qconj(s_["gh"]), _qconj(s_["qk"])), qk1)[1:]

    cols = []
    for k in range(3):
        d = np.zeros(3)
        d[k] = 1e-6
        cols.append((e_theta_j(s, _qmul(s["qk1"], _qexp(d))) - e_theta_j(s, _qmul(s["qk1"], _qexp(-d)))) / 2e-6)
    C = _qmul(_qmul(_qconj(s["gh"]), _qconj(s["qk"])), s["qk1"])
    assert np.allclose(np.stack(cols, axis=1), _qL(C)[1:, 1:], atol=1e-8)


def test_eq150_rotation_row_is_not_a_difference(state):
    g = state["gh"]
    assert not np.allclose(_qmul(g, g), [1, 0, 0, 0])                  # γ ⊗ γ̂ at γ = γ̂
    assert np.allclose(_qmul(_qconj(g), g), [1, 0, 0, 0])              # γ̂⁻¹ ⊗ γ at γ = γ̂


def test_eq154_increment_differs_from_exp_at_second_order():
    v = np.array([0.3, -0.2, 0.5])
    errs = [np.linalg.norm(np.concatenate([[1.0], v * s / 2]) - _qexp(v * s)) for s in (0.2, 0.1)]
    assert 3.5 < errs[0] / errs[1] < 4.5                                # O(|x|²)


def _numeric_step_inputs(rng):
    gamma = rng.normal(size=4)
    gamma /= np.linalg.norm(gamma)
    return dict(alpha=rng.normal(size=3), beta=rng.normal(size=3), gamma=gamma,
                acc_0=rng.normal(size=3), gyr_0=rng.normal(size=3), acc_1=rng.normal(size=3),
                gyr_1=rng.normal(size=3), ba=0.1 * rng.normal(size=3), bg=0.1 * rng.normal(size=3))


def _generated_step():
    """The generated NumPy kernel ImuPreintegrationStep (generated/python)."""
    import sys
    from pathlib import Path
    path = str(Path(__file__).resolve().parents[1] / "generated" / "python")
    if path not in sys.path:
        sys.path.insert(0, path)
    from slamjac_kernels import imu
    return imu.imu_preintegration_step


def _numbers(M) -> np.ndarray:
    """A matrix of numbers and series coefficients (SeriesFunction of a number) as floats."""
    return np.array(lambdify_closed_form([], list(M))(), dtype=float).reshape(M.shape)


def _notes_values(vals, dt):
    """The audit's symbols for one numeric step: R_t = R(γ), φ = ω̄δt, E = Exp(φ), J_r(φ)."""
    phi = ((vals["gyr_0"] + vals["gyr_1"]) / 2 - vals["bg"]) * dt
    sub = {}
    sub.update(zip(notes.R_t, _rot(vals["gamma"]).ravel()))
    sub.update(zip(notes.E_phi, _numbers(lie.so3_exp(sp.Matrix(phi))).ravel()))
    sub.update(zip(notes.Jr_phi, _numbers(lie.so3_right_jacobian(sp.Matrix(phi))).ravel()))
    for symbols, key in ((notes.a_t, "acc_0"), (notes.a_t1, "acc_1"), (notes.b_at, "ba"),
                         (notes.w_t, "gyr_0"), (notes.b_gt, "bg")):
        sub.update(zip(symbols, vals[key]))
    sub[notes.dt] = dt
    return sub


def _evaluate(M, sub):
    return _numbers(M.xreplace({k: sp.Float(v) for k, v in sub.items()}))


def test_audit_transition_equals_the_generated_kernels():
    """The audit's compact F, V (rotation-matrix form) equal the generated kernel's at points."""
    step = _generated_step()
    F, V = notes.discrete_transition()
    rng = np.random.default_rng(3)
    for _ in range(3):
        vals = _numeric_step_inputs(rng)
        dt = rng.uniform(0.05, 0.5)
        *_, F_kernel, V_kernel = step(**vals, dt=np.array(dt))
        sub = _notes_values(vals, dt)
        assert np.allclose(_evaluate(F, sub), F_kernel, atol=1e-10)
        assert np.allclose(_evaluate(V, sub), V_kernel, atol=1e-10)
        # the bias rows: I on the diagonal, where eq 179 prints it one block column left
        assert np.allclose(F_kernel[9:15, 9:15], np.eye(6)) and np.allclose(F_kernel[9:15, 6:9], 0)
        assert np.allclose(F_kernel[12:15, 9:12], 0)


def test_continuous_matrix_is_the_first_order_of_the_step():
    """‖F(δt) − (I + F_c δt)‖ = O(δt²) with readings constant over the step (F from the
    generated kernel, F_c derived in derive/notes/imu.py)."""
    step = _generated_step()
    rng = np.random.default_rng(5)
    vals = _numeric_step_inputs(rng)
    vals["acc_1"], vals["gyr_1"] = vals["acc_0"], vals["gyr_0"]
    Fc = notes.continuous_transition()
    errs = []
    for dt in (0.02, 0.01):
        *_, F, _ = step(**vals, dt=np.array(dt))
        errs.append(np.max(np.abs(F - (np.eye(15) + _evaluate(Fc, _notes_values(vals, dt)) * dt))))
    assert 3.5 < errs[0] / errs[1] < 4.5
