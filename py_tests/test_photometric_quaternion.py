"""Properties of the photometric and quaternion kernels that the generic FD test
(test_kernels_fd.py) does not state: the documented relations between their Jacobians,
the point at infinity, the sharing contract of PhotometricError, non-unit quaternions.

References are numeric.py and the family modules (py_tests/families/), never derive/.
Tolerances: these are identities, so the only error is the kernels' and the references'
rounding, a few ε of the size of the terms (|X|, |q|²|X|, pixel scale) — 64ε of that
scale throughout (measured worst ≤ 4ε), far below any wrong entry (O(1) relative).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from . import numeric as N
from .families import photometric as PF
from .families import quaternion as QF

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "generated" / "python"))
from slamjac_kernels import photometric as P  # noqa: E402
from slamjac_kernels import quaternion as Q  # noqa: E402

pytestmark = pytest.mark.numpy_only   # also run under the oldest NumPy: scripts/test_numpy_floor.sh

EPS = N.EPS
TOL = 64 * EPS


def _meta(name, family):
    import json
    kernels = json.loads((Path(__file__).resolve().parents[1] / "generated" / "kernels.json").read_text())
    return [k for k in kernels if k["name"] == name and k["family"] == family][0]


# --- quaternion -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def quat_samples():
    rng = np.random.default_rng(20261213)
    return QF.sample(_meta("QuaternionRotatePoint", "quaternion"), 200, rng)


def _all(q, X):
    return Q.quaternion_rotate_point(q, X)


def test_identity_relation_J_v_is_twice_J_theta_is_minus_two_hat_X():
    # Documented (eqs 186/187): at q = identity, J_v = 2·J_theta_left = 2·J_theta_right = −2[X]×.
    rng = np.random.default_rng(1)
    X = np.concatenate([rng.normal(size=(20, 3)) * 10.0 ** rng.uniform(-3, 3, (20, 1)),
                        np.eye(3), np.zeros((1, 3))])
    q = np.array([1.0, 0.0, 0.0, 0.0])
    Xr, J_q, J_v, J_l, J_r, J_X = _all(q, X)
    for x, xr, jv, jl, jr, jx in zip(X, Xr, J_v, J_l, J_r, J_X):
        tol = TOL * np.abs(x).max()
        hat = N.hat(x)
        np.testing.assert_allclose(xr, x, rtol=0, atol=tol)
        np.testing.assert_allclose(jv, -2 * hat, rtol=0, atol=tol)
        np.testing.assert_allclose(jl, -hat, rtol=0, atol=tol)
        np.testing.assert_allclose(jr, -hat, rtol=0, atol=tol)
        np.testing.assert_allclose(jv, 2 * jl, rtol=0, atol=tol)
        np.testing.assert_allclose(jv, 2 * jr, rtol=0, atol=tol)
        np.testing.assert_allclose(jx, np.eye(3), rtol=0, atol=TOL)


def test_rotation_jacobians_match_closed_forms(quat_samples):
    # J_theta_left = −[X']×, J_theta_right = −R(q)·[X]×, J_X = R(q), at every sample
    # (random, near-identity, identity, w < 0), against numeric.py's Hamilton product.
    q, X = quat_samples["q"], quat_samples["X"]
    Xr, J_q, J_v, J_l, J_r, J_X = _all(q, X)
    for s in range(len(q)):
        R = N.quat_to_rotation(q[s])
        Xp = N.quat_rotate(q[s], X[s])
        tol = TOL * np.abs(X[s]).sum()
        np.testing.assert_allclose(Xr[s], Xp, rtol=0, atol=tol)
        np.testing.assert_allclose(J_l[s], -N.hat(Xp), rtol=0, atol=tol)
        np.testing.assert_allclose(J_r[s], -R @ N.hat(X[s]), rtol=0, atol=tol)
        np.testing.assert_allclose(J_X[s], R, rtol=0, atol=TOL)
        # and the two rotation Jacobians are related by the adjoint: J_r = J_l·R
        np.testing.assert_allclose(J_r[s], J_l[s] @ R, rtol=0, atol=tol)
        # J_v is J_q without its w column
        np.testing.assert_array_equal(J_v[s], J_q[s][:, 1:])


def test_nonunit_quaternion_scales_by_norm_squared(quat_samples):
    # Doc: a non-unit q scales X' by |q|² (nothing is normalised): X'(c·q) = c²·R(q)·X.
    q, X = quat_samples["q"][:50], quat_samples["X"][:50]
    for c in (0.5, 1.0 + 1e-6, 3.0, 1e-3):
        Xr, J_q, J_v, J_l, J_r, J_X = _all(c * q, X)
        Xr1, J_q1, _, J_l1, J_r1, J_X1 = _all(q, X)
        for s in range(len(q)):
            tol = TOL * c * c * np.abs(X[s]).sum()
            np.testing.assert_allclose(Xr[s], c * c * QF.rotation_matrix(q[s]) @ X[s], rtol=0, atol=tol)
            np.testing.assert_allclose(J_X[s], c * c * J_X1[s], rtol=0, atol=TOL * c * c)
            np.testing.assert_allclose(J_q[s], c * J_q1[s], rtol=0, atol=TOL * c * np.abs(X[s]).sum())
    # |q|² is not 1: X' is longer than X by exactly |q|²
    qq = np.array([2.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(_all(qq, [1.0, 2.0, 3.0])[0], [4.0, 8.0, 12.0], rtol=1e-15)


def test_q_and_minus_q(quat_samples):
    # the same rotation: X', J_theta_*, J_X unchanged; J_q, J_v (raw coefficients) flip sign
    q, X = quat_samples["q"], quat_samples["X"]
    a, b = _all(q, X), _all(-q, X)
    for i in (0, 3, 4, 5):
        np.testing.assert_array_equal(a[i], b[i])
    for i in (1, 2):
        np.testing.assert_array_equal(a[i], -b[i])


def test_zero_point_and_finiteness():
    q = N.quat_exp([0.3, -1.2, 2.0])
    Xr, J_q, J_v, J_l, J_r, J_X = _all(q, np.zeros(3))
    assert np.all(Xr == 0) and np.all(J_q == 0) and np.all(J_v == 0)
    assert np.all(J_l == 0) and np.all(J_r == 0)
    np.testing.assert_allclose(J_X, N.quat_to_rotation(q), atol=TOL)


def test_left_and_right_are_different_perturbations(quat_samples):
    # J_theta_left checked against q ⊗ Exp(δθ) (and vice versa) must fail away from the
    # identity, and pass where left = right (q = ±identity, rotations along X's axis).
    from .test_kernels_fd import check_jacobians_fd, kernel_function
    meta = _meta("QuaternionRotatePoint", "quaternion")
    fn = kernel_function(meta)
    sub = {k: v[20:60] for k, v in quat_samples.items()}
    for name, other in (("J_theta_left", "quat_right"), ("J_theta_right", "quat_left")):
        failures, _ = check_jacobians_fd(fn, meta, sub, {name: other})
        assert failures and {f.jacobian for f in failures} == {name}
    ident = {"q": np.tile([1.0, 0, 0, 0], (3, 1)), "X": np.array([[1.0, 2, 3], [-4, 0.5, 2], [0, 0, 7]])}
    failures, _ = check_jacobians_fd(fn, meta, ident, {"J_theta_left": "quat_right",
                                                       "J_theta_right": "quat_left"})
    assert not failures


def test_numeric_quaternion_retractions_are_independent_and_consistent():
    # numeric.py's quaternion Exp agrees with its Rodrigues Exp (two formulas), and its
    # retractions act on R(q) as R ← Exp(δ)·R and R ← R·Exp(δ).
    rng = np.random.default_rng(3)
    for w in N.rotation_vectors(rng, 40, np.pi):
        np.testing.assert_allclose(N.quat_to_rotation(N.quat_exp(w)), N.so3_exp(w), atol=8 * EPS)
        q = N.quat_exp(rng.normal(size=3))
        d = rng.normal(size=3) * 0.3
        (ql,) = N.retract("quat_left", [q], d)
        (qr,) = N.retract("quat_right", [q], d)
        (qv,) = N.retract("quat_vector_additive", [q], d)
        R = N.quat_to_rotation(q)
        np.testing.assert_allclose(N.quat_to_rotation(ql), N.so3_exp(d) @ R, atol=16 * EPS)
        np.testing.assert_allclose(N.quat_to_rotation(qr), R @ N.so3_exp(d), atol=16 * EPS)
        np.testing.assert_array_equal(qv, np.concatenate([q[:1], q[1:] + d]))
        assert abs(np.linalg.norm(ql) - 1) < 4 * EPS and abs(np.linalg.norm(qr) - 1) < 4 * EPS


# --- photometric ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def warp_samples():
    rng = np.random.default_rng(20261214)
    names = ["R", "t", "p1", "rho", "intrinsics", "I1", "I2", "grad_I2", "corner", "patch"]
    return PF.sample({"inputs": [{"name": n} for n in names]}, 200, rng)


def _warp(x):
    return P.host_to_target_warp(x["R"], x["t"], x["p1"], x["rho"], x["intrinsics"])


def test_point_at_infinity_is_finite_and_is_the_rotated_ray(warp_samples):
    # ρ = 0: p2 = π(R·K⁻¹[p1; 1]), independent of t; J_pose's translation columns and all
    # outputs finite; ρ → 0⁺ is continuous.
    x = dict(warp_samples)
    x["rho"] = np.zeros_like(x["rho"])
    keep = PF._in_front(np.einsum("nij,nj->ni", x["R"], PF._ray(x["p1"], x["intrinsics"])), fov=1.5)
    x = {k: v[keep] for k, v in x.items()}
    assert len(x["rho"]) > 50
    p2, J_pose, J_rho, J_k = _warp(x)
    for o in (p2, J_pose, J_rho, J_k):
        assert np.all(np.isfinite(o))
    k = x["intrinsics"]
    ray = np.stack([(x["p1"][:, 0] - k[:, 2]) / k[:, 0], (x["p1"][:, 1] - k[:, 3]) / k[:, 1],
                    np.ones(len(k))], axis=1)
    expected = N.project(np.einsum("nij,nj->ni", x["R"], ray), k)
    S = PF.warp_scale(x)
    assert np.all(np.abs(p2 - expected) <= 8 * EPS * S[:, None])
    assert np.all(J_pose[:, :, 3:] == 0)
    # t does not matter at infinity
    p2b = P.host_to_target_warp(x["R"], x["t"] * 7.0 + 1.0, x["p1"], x["rho"], k, with_J_pose=False,
                                with_J_rho=False, with_J_intrinsics=False)[0]
    np.testing.assert_array_equal(p2, p2b)
    near = P.host_to_target_warp(x["R"], x["t"], x["p1"], x["rho"] + 1e-12, k)[0]
    assert np.all(np.abs(near - p2) <= 1e-12 * np.abs(J_rho[..., 0]) * 2 + 8 * EPS * S[:, None])


def test_degenerate_pure_rotation_identity_at_infinity():
    # R = I, ρ = 0: p2 = p1 exactly (up to rounding) and the intrinsics are unobservable,
    # J_intrinsics = 0 (the case the FD sampler leaves out; see families/photometric.py).
    rng = np.random.default_rng(5)
    n = 30
    k = np.stack([rng.uniform(300, 1200, n), rng.uniform(300, 1200, n),
                  rng.uniform(200, 700, n), rng.uniform(150, 500, n)], axis=1)
    p1 = rng.uniform(0, 640, (n, 2))
    p2, J_pose, J_rho, J_k = P.host_to_target_warp(np.eye(3), rng.normal(size=(n, 3)), p1, 0.0, k)
    np.testing.assert_allclose(p2, p1, rtol=0, atol=8 * EPS * 1000)
    np.testing.assert_allclose(J_k, 0, atol=8 * EPS * 10)


def test_warp_agrees_with_the_reprojection_kernel(warp_samples):
    # Two generated kernels, one geometry: for ρ > 0 the warp is the projection of
    # X_host = K⁻¹[p1; 1]/ρ, i.e. p2 = p − e of ReprojectionErrorSe3Left; its J_pose is
    # −J_pose there (same SE(3) left perturbation) and J_rho = J_point·K⁻¹[p1; 1]/ρ².
    from slamjac_kernels import reprojection
    x = {k: v[warp_samples["rho"] > 0] for k, v in warp_samples.items()}
    ray = PF._ray(x["p1"], x["intrinsics"])
    X = ray / x["rho"][:, None]
    p = np.zeros((len(X), 2))
    e, J_pose_r, J_point = reprojection.reprojection_error_se3_left(x["R"], x["t"], X, p, x["intrinsics"])
    p2, J_pose, J_rho, _ = _warp(x)
    S = PF.warp_scale(x)
    sizes = PF._warp_jacobian_sizes(x)
    assert np.all(np.abs(p2 + e) <= 16 * EPS * S[:, None])
    assert np.all(np.abs(J_pose + J_pose_r) <= TOL * sizes["J_pose"][:, None, None])
    J_rho_r = np.einsum("nij,nj->ni", J_point, ray) / x["rho"][:, None] ** 2
    assert np.all(np.abs(J_rho[..., 0] - J_rho_r) <= TOL * sizes["J_rho"][:, None])


def test_photometric_jacobians_are_minus_gradient_times_warp_jacobians(warp_samples):
    # The contract of the shared computation: e = I1 − I2 bit for bit, and every Jacobian
    # equals −∇I2·(the warp's Jacobian) up to rounding of the terms (64ε of |∇I2|₁ times
    # the warp Jacobian's term size).
    x = warp_samples
    p2, Jw_pose, Jw_rho, Jw_k = _warp(x)
    e, J_pose, J_rho, J_k = P.photometric_error(x["R"], x["t"], x["p1"], x["rho"], x["intrinsics"],
                                                x["I1"], x["I2"], x["grad_I2"])
    np.testing.assert_array_equal(e[:, 0], x["I1"] - x["I2"])
    g = x["grad_I2"]
    sizes = PF._warp_jacobian_sizes(x)
    gs = np.abs(g).sum(axis=1)
    for J, Jw, name in ((J_pose, Jw_pose, "J_pose"), (J_rho, Jw_rho, "J_rho"), (J_k, Jw_k, "J_intrinsics")):
        expected = -np.einsum("ni,nij->nj", g, Jw)
        err = np.abs(J[:, 0, :] - expected)
        assert np.all(err <= TOL * (gs * sizes[name])[:, None]), (name, float(err.max()))
    # no gradient, no Jacobian
    z = P.photometric_error(x["R"], x["t"], x["p1"], x["rho"], x["intrinsics"], x["I1"], x["I2"], 0 * g)
    for J in z[1:]:
        assert np.all(J == 0)


def test_bilinear_equals_photometric_error_with_the_interpolated_value_and_gradient(warp_samples):
    # Inside its cell, PhotometricErrorBilinear is PhotometricError with I2 and ∇I2 of the
    # bilinear interpolant, computed here by hand: ∂I/∂u = (1 − b)(I10 − I00) + b(I11 − I01),
    # ∂I/∂v = (1 − a)(I01 − I00) + a(I11 − I10), a, b = p2 − corner.
    x = warp_samples
    p2 = PF.warp(x)
    c, patch = x["corner"], x["patch"]
    a, b = (p2 - c).T
    assert np.all((a >= 0) & (a < 1) & (b >= 0) & (b < 1))
    I2 = PF._bilinear(c, patch, p2)
    i00, i10, i01, i11 = patch.T
    grad = np.stack([(1 - b) * (i10 - i00) + b * (i11 - i01), (1 - a) * (i01 - i00) + a * (i11 - i10)], axis=1)
    args = (x["R"], x["t"], x["p1"], x["rho"], x["intrinsics"], x["I1"])
    bil = P.photometric_error_bilinear(*args, c, patch)
    lin = P.photometric_error(*args, I2, grad)
    S = PF.scale(_meta("PhotometricErrorBilinear", "photometric"),
                 {k: v for k, v in x.items() if k not in ("I2", "grad_I2")})
    assert np.all(np.abs(bil[0] - lin[0]) <= 8 * EPS * S[:, None])
    meta = _meta("PhotometricErrorBilinear", "photometric")
    for Jb, Jl, name in zip(bil[1:], lin[1:], ("J_pose", "J_rho", "J_intrinsics")):
        bx = {k: v for k, v in x.items() if k not in ("I2", "grad_I2")}
        scale = np.abs(Jl).max(axis=(1, 2)) + PF.jacobian_scale(meta, bx, name)
        assert np.all(np.abs(Jb - Jl) <= TOL * scale[:, None, None]), name
