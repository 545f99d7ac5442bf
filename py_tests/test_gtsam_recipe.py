"""The GTSAM recipe of docs/gtsam.md: slamjac's NumPy kernels as gtsam.CustomFactor.

Three kinds of check, from strongest to the end-to-end one:

* Where GTSAM has its own factor (BetweenFactorPose3, GenericProjectionFactorCal3_S2)
  or derivative (Pose3.LogmapDerivative), the CustomFactor's whitened linearisation
  [A | b] must equal GTSAM's at random states, far from any optimum (relative pose
  errors up to ~2.5 rad): the mapping of each J_pose is then exactly GTSAM's.
* Every other mapping in examples/python/gtsam_factors.py (g2o edge, lines, Plücker
  transform, photometric, IMU, quaternion, rotation-vector reprojection) must equal
  GTSAM's own central differences (gtsam.utils.numerical_derivative) of the residual
  through each variable's retract, which is the derivative a GTSAM optimiser needs.
* The worked example (examples/python/gtsam_pose_graph_and_ba.py): a pose graph and a
  bundle adjustment solved with the CustomFactors and with GTSAM's factors, from the
  same noisy start with the same optimiser and parameters, must take the same number
  of iterations and end at the same optimum.

gtsam comes from PyPI (the [test] extra, which installs it on Python ≥ 3.11: there is
no gtsam 4.3 wheel for 3.10). The generated kernels and the generator never import it.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest

if sys.version_info < (3, 11):
    pytest.skip("gtsam 4.3 has no wheel for Python 3.10 (the [test] extra skips it there)",
                allow_module_level=True)

import gtsam  # noqa: E402  (a test dependency: pip install -e '.[test]')
from gtsam.utils.numerical_derivative import numericalDerivative11  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples" / "python"))

import gtsam_factors as gf  # noqa: E402
import gtsam_pose_graph_and_ba as example  # noqa: E402
from slamjac_kernels import line, photometric, quaternion, relative_pose, reprojection  # noqa: E402

X, L = gtsam.symbol_shorthand.X, gtsam.symbol_shorthand.L
STATES = 20   # random states per Jacobian check

# Two analytic linearisations of the same error agree to rounding: measured ≤ 1.5e-15 of
# the largest entry (or of 1); 1e-10 leaves room for other BLAS and builds and is far
# below any convention slip, a wrong sign, transposition or adjoint being O(1).
ANALYTIC_RTOL = 1e-10
# GTSAM's central differences (step 1e-5) carry truncation O(step²·|h'''|) and rounding
# O(ε·|h|/step), pixels of ~500: measured ≤ 6e-9 of the largest entry (or of 1).
NUMERIC_RTOL = 1e-7


def assert_close(actual, expected, rtol, what):
    actual, expected = np.asarray(actual), np.asarray(expected)
    assert actual.shape == expected.shape, (what, actual.shape, expected.shape)
    scale = max(1.0, float(np.abs(expected).max()))
    worst = float(np.abs(actual - expected).max())
    assert worst <= rtol * scale, f"{what}: differs by {worst:.3g} (scale {scale:.3g})"


def linearization(factor, values):
    """GTSAM's whitened [A | b] of a factor at `values` (A's columns in key order)."""
    A, b = factor.linearize(values).jacobian()
    return np.hstack([A, b.reshape(-1, 1)])


def _read(values, key, kind):
    return {"pose": values.atPose3, "rot3": values.atRot3, "rot2": values.atRot2,
            "vector": values.atVector, "bias": values.atConstantBias}[kind](key)


def numerical_jacobians(factor, values, kinds):
    """GTSAM's central differences of the factor's unwhitened error through each key's
    retract: the derivative an optimiser stepping x ← x.retract(δ) needs."""
    out = []
    for key, kind in zip(factor.keys(), kinds):
        def h(x, key=key):
            moved = gtsam.Values(values)
            moved.update(key, x)
            return factor.unwhitenedError(moved)
        out.append(numericalDerivative11(h, _read(values, key, kind)))
    return out


def unit(m):
    return gtsam.noiseModel.Unit.Create(m)


def random_pose(rng, rotation=1.0, translation=2.0):
    return gtsam.Pose3.Expmap(np.concatenate([rng.normal(0, rotation, 3),
                                              rng.normal(0, translation, 3)]))


def relative_pose_state(rng):
    """P_i, P_j, z with a relative error e = Log(z⁻¹P_i⁻¹P_j) of angle up to ~2.5 rad."""
    P_i = random_pose(rng)
    z = random_pose(rng)
    omega = rng.normal(0, 1, 3)
    omega *= rng.uniform(0, 2.5) / np.linalg.norm(omega)
    e = np.concatenate([omega, rng.normal(0, 1, 3)])
    return P_i, P_i.compose(z).compose(gtsam.Pose3.Expmap(e)), z


def camera_state(rng):
    """A camera pose (camera → world) looking at a point in front of it, 2–8 m away."""
    point = rng.normal(0, 1, 3)
    eye = point + rng.normal(0, 1, 3) * rng.uniform(2, 8) / np.sqrt(3)
    up = rng.normal(0, 1, 3)
    K = gtsam.Cal3_S2(500.0, 480.0, 0.0, 320.0, 240.0)
    target = point + rng.normal(0, 0.3, 3)
    return gtsam.PinholeCameraCal3_S2.Lookat(eye, target, up, K).pose(), point, K


# --- GTSAM's conventions, as docs/gtsam.md states them ----------------------------------

def test_gtsam_conventions_the_mapping_relies_on():
    rng = np.random.default_rng(0)
    P = random_pose(rng)
    delta = rng.normal(0, 1e-3, 6)
    # right retraction: P.retract(δ) = P·Exp(δ) to first order (exactly in this build)
    gap = np.linalg.norm(P.compose(gtsam.Pose3.Expmap(delta)).localCoordinates(P.retract(delta)))
    assert gap <= np.dot(delta, delta)
    left = np.linalg.norm(gtsam.Pose3.Expmap(delta).compose(P).localCoordinates(P.retract(delta)))
    assert left > 100 * np.dot(delta, delta)   # the left update is a different one
    # tangent order [ω; v]: the first three coordinates rotate, the last three translate
    w = np.array([0.3, -0.2, 0.1])
    assert_close(gtsam.Pose3.Expmap(np.r_[w, 0, 0, 0]).translation(), np.zeros(3), 0, "Exp([ω;0])")
    assert_close(gtsam.Pose3.Expmap(np.r_[w, 0, 0, 0]).rotation().matrix(),
                 gtsam.Rot3.Expmap(w).matrix(), 1e-15, "Exp([ω;0])")
    assert_close(gtsam.Pose3.Expmap(np.r_[0, 0, 0, w]).translation(), w, 1e-15, "Exp([0;v])")
    # Ad_P = [[R, 0], [[t]×R, R]] in that order
    R, t = P.rotation().matrix(), P.translation()
    Ad = np.block([[R, np.zeros((3, 3))], [gf.hat(t) @ R, R]])
    assert_close(P.AdjointMap(), Ad, 1e-14, "AdjointMap")
    # body → world: transformFrom maps a body point into the world
    assert_close(P.transformFrom(w), R @ w + t, 1e-14, "Pose3 is body → world")
    # Rot3, Rot2 retract on the right; ConstantBias is [acc; gyro], additive
    Q = gtsam.Rot3.Expmap(rng.normal(0, 1, 3))
    assert_close(Q.retract(w).matrix(), Q.matrix() @ gtsam.Rot3.Expmap(w).matrix(), 1e-14, "Rot3")
    assert abs(gtsam.Rot2(0.4).retract(np.array([0.1])).theta() - 0.5) < 1e-15
    bias = gtsam.imuBias.ConstantBias(np.array([1.0, 2, 3]), np.array([4.0, 5, 6]))
    assert_close(bias.retract(np.arange(6.0)).vector(), np.arange(6.0) + [1, 2, 3, 4, 5, 6], 0,
                 "bias")


# --- the mapping against GTSAM's own factors (the strongest check) -------------------

@pytest.mark.parametrize("factory", ["between_factor_se3_right", "between_factor_se3_left"])
def test_between_factor_linearization_equals_gtsam(factory):
    rng = np.random.default_rng(1)
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.01, 0.02, 0.03, 0.1, 0.2, 0.3]))
    for _ in range(STATES):
        P_i, P_j, z = relative_pose_state(rng)
        values = gtsam.Values()
        values.insert(X(0), P_i)
        values.insert(X(1), P_j)
        mine = getattr(gf, factory)(X(0), X(1), z, noise)
        theirs = gtsam.BetweenFactorPose3(X(0), X(1), z, noise)
        assert_close(linearization(mine, values), linearization(theirs, values),
                     ANALYTIC_RTOL, factory)


@pytest.mark.parametrize("kernel", ["relative_pose_error_se3_left_approximate1",
                                    "relative_pose_error_se3_left_approximate0"])
def test_approximate_kernels_map_like_se3_left(kernel):
    """They replace J_r⁻¹(e) by I + ½ad(e) or I: exact at e = 0, where the Se3Left
    mapping J·Ad_P must give BetweenFactorPose3's Jacobians."""
    rng = np.random.default_rng(2)
    for _ in range(STATES):
        P_i, P_j = random_pose(rng), random_pose(rng)
        z = P_i.between(P_j)
        _, J_i, J_j = getattr(relative_pose, kernel)(*gf.pose_arrays(P_i), *gf.pose_arrays(P_j),
                                                     *gf.pose_arrays(z))
        values = gtsam.Values()
        values.insert(X(0), P_i)
        values.insert(X(1), P_j)
        A, _ = gtsam.BetweenFactorPose3(X(0), X(1), z, unit(6)).linearize(values).jacobian()
        assert_close(gf.jacobian_left_of_pose(J_i, P_i), A[:, :6], ANALYTIC_RTOL, "J_i")
        assert_close(gf.jacobian_left_of_pose(J_j, P_j), A[:, 6:], ANALYTIC_RTOL, "J_j")


@pytest.mark.parametrize("kernel", ["se3_left", "so3xr3_left"])
def test_projection_factor_linearization_equals_gtsam(kernel):
    rng = np.random.default_rng(3)
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.7, 1.3]))
    for _ in range(STATES):
        P, point, K = camera_state(rng)
        measured = gtsam.PinholeCameraCal3_S2(P, K).project(point) + rng.normal(0, 5, 2)
        values = gtsam.Values()
        values.insert(X(0), P)
        values.insert(L(0), point)
        mine = gf.projection_factor(X(0), L(0), measured, K, noise, kernel)
        theirs = gtsam.GenericProjectionFactorCal3_S2(measured, noise, X(0), L(0), K)
        assert_close(linearization(mine, values), linearization(theirs, values),
                     ANALYTIC_RTOL, kernel)


def test_se3_log_jacobians_equal_gtsam_logmap_derivative():
    rng = np.random.default_rng(4)
    for _ in range(STATES):
        P = random_pose(rng, rotation=1.2)
        xi, J_right, J_left = relative_pose.se3_log(*gf.pose_arrays(P))
        assert_close(xi, gtsam.Pose3.Logmap(P), ANALYTIC_RTOL, "Log")
        expected = gtsam.Pose3.LogmapDerivative(gtsam.Pose3.Logmap(P))
        assert_close(gf.jacobian_right_of_pose(J_right), expected, ANALYTIC_RTOL, "J_right")
        assert_close(gf.jacobian_left_of_pose(J_left, P), expected, ANALYTIC_RTOL, "J_left")


# --- every other mapping against GTSAM's numerical derivatives -----------------------

def g2o_case(rng):
    P_i, P_j, z = relative_pose_state(rng)
    values = gtsam.Values()
    values.insert(X(0), P_i)
    values.insert(X(1), P_j)
    return gf.between_factor_g2o(X(0), X(1), z, unit(6)), values, ["pose", "pose"]


def line_case(kernel):
    def make(rng):
        P, target, K = camera_state(rng)
        d = rng.normal(0, 1, 3)
        d /= np.linalg.norm(d)
        point = target + rng.normal(0, 0.5, 3)
        U, w = line.plucker_to_orthonormal(np.concatenate([np.cross(point, d), d]))
        camera = gtsam.PinholeCameraCal3_S2(P, K)
        x_s = camera.project(point - 0.5 * d) + rng.normal(0, 3, 2)
        x_e = camera.project(point + 0.5 * d) + rng.normal(0, 3, 2)
        values = gtsam.Values()
        values.insert(L(0), gtsam.Rot3(U))
        values.insert(L(1), gtsam.Rot2.fromCosSin(w[0], w[1]))
        values.insert(X(0), P)
        factor = gf.line_factor(L(0), L(1), X(0), x_s, x_e, K, unit(2), kernel)
        return factor, values, ["rot3", "rot2", "pose"]
    return make


def smooth_image(height=480, width=640):
    v, u = np.mgrid[0:height, 0:width].astype(float)
    return 100 + 40 * np.sin(u / 17.0) * np.cos(v / 23.0) + 0.1 * u


def photometric_case(rng):
    K = gtsam.Cal3_S2(500.0, 480.0, 0.0, 320.0, 240.0)
    while True:
        P_h = random_pose(rng, 0.5, 1.0)
        P_t = P_h.compose(random_pose(rng, 0.05, 0.2))
        p1, rho = rng.uniform([100, 80], [540, 400]), rng.uniform(0.1, 0.5)
        R, t = gf.pose_arrays(P_t.between(P_h))
        p2 = photometric.host_to_target_warp(R, t, p1, rho, gf.intrinsics_vector(K))[0]
        fraction = p2 - np.floor(p2)
        # in the image, and not within the numerical step of a pixel boundary
        if np.all((p2 > 1) & (p2 < [638, 478])) and np.all((fraction > 0.01) & (fraction < 0.99)):
            break
    values = gtsam.Values()
    values.insert(X(0), P_h)
    values.insert(X(1), P_t)
    values.insert(L(0), np.array([rho]))
    factor = gf.photometric_factor(X(0), X(1), L(0), p1, 120.0, smooth_image(), K, unit(1))
    return factor, values, ["pose", "pose", "vector"]


def imu_case(rng, weighted=False):
    P_i = random_pose(rng, 0.5, 2.0)
    P_j = P_i.compose(random_pose(rng, 0.3, 1.0))
    relative = P_i.rotation().between(P_j.rotation())
    small = lambda s=0.1: rng.normal(0, s, 3)   # noqa: E731
    preintegration = dict(
        alpha=rng.normal(0, 1, 3), beta=rng.normal(0, 1, 3),
        gamma=gf.quaternion_wxyz(relative.compose(gtsam.Rot3.Expmap(small()))),
        ba_lin=small(), bg_lin=small(),
        J_alpha_ba=rng.normal(0, 0.1, (3, 3)), J_alpha_bg=rng.normal(0, 0.1, (3, 3)),
        J_beta_ba=rng.normal(0, 0.1, (3, 3)), J_beta_bg=rng.normal(0, 0.1, (3, 3)),
        J_gamma_bg=rng.normal(0, 0.1, (3, 3)), delta_t=0.5, gravity=np.array([0, 0, 9.81]))
    values = gtsam.Values()
    keys = [X(0), X(1), X(2), X(3), X(4), X(5)]
    for key, value in zip(keys, [P_i, rng.normal(0, 1, 3),
                                 gtsam.imuBias.ConstantBias(small(), small()),
                                 P_j, rng.normal(0, 1, 3),
                                 gtsam.imuBias.ConstantBias(small(), small())]):
        values.insert(key, value)
    sqrt_info = np.eye(15) + rng.normal(0, 0.3, (15, 15)) if weighted else None
    factor = gf.imu_factor(*keys, preintegration, unit(15), sqrt_info)
    return factor, values, ["pose", "vector", "bias"] * 2


FACTOR_CASES = {
    "RelativePoseErrorG2o": g2o_case,
    "LineReprojectionErrorSe3Left": line_case("se3_left"),
    "LineReprojectionErrorSe3Right": line_case("se3_right"),
    "PhotometricErrorBilinear": photometric_case,
    "ImuError": imu_case,
    "ImuErrorWeighted": lambda rng: imu_case(rng, weighted=True),
}


@pytest.mark.parametrize("name", FACTOR_CASES)
def test_custom_factor_jacobians_equal_gtsam_numerical_derivative(name):
    rng = np.random.default_rng(5)
    for _ in range(STATES):
        factor, values, kinds = FACTOR_CASES[name](rng)
        A, _ = factor.linearize(values).jacobian()
        expected = numerical_jacobians(factor, values, kinds)
        assert_close(A, np.hstack(expected), NUMERIC_RTOL, name)


def numeric(h, x):
    return numericalDerivative11(h, x)


def test_host_to_target_warp_mapping_equals_numerical_derivative():
    """J_pose for host and target (jacobians_host_target); ρ and [fx, fy, cx, cy] are
    added to, so their J are GTSAM's as they are (a 1-vector and a 4-vector variable)."""
    rng = np.random.default_rng(6)
    for _ in range(STATES):
        P_h = random_pose(rng, 0.5, 1.0)
        P_t = P_h.compose(random_pose(rng, 0.1, 0.3))
        p1, rho = rng.uniform([100, 80], [540, 400]), np.array([rng.uniform(0.1, 0.5)])
        k4 = np.array([500.0, 480.0, 320.0, 240.0]) + rng.normal(0, 5, 4)

        def warp(P_h, P_t, rho, k4):
            return photometric.host_to_target_warp(*gf.pose_arrays(P_t.between(P_h)), p1,
                                                   rho[0], k4)
        _, J_pose, J_rho, J_k = warp(P_h, P_t, rho, k4)
        H_h, H_t = gf.jacobians_host_target(J_pose, P_h, P_t)
        assert_close(H_h, numeric(lambda P: warp(P, P_t, rho, k4)[0], P_h), NUMERIC_RTOL, "host")
        assert_close(H_t, numeric(lambda P: warp(P_h, P, rho, k4)[0], P_t), NUMERIC_RTOL, "target")
        assert_close(J_rho, numeric(lambda r: warp(P_h, P_t, r, k4)[0], rho), NUMERIC_RTOL, "rho")
        assert_close(J_k, numeric(lambda k: warp(P_h, P_t, rho, k)[0], k4), NUMERIC_RTOL, "K")


def test_photometric_error_pose_jacobian_is_the_warps():
    """PhotometricError's J_pose is −∇I2·(the warp's J_pose), so it maps by the same
    host → target rule; the residual itself does not move with the pose (the caller
    re-samples I2), so a numerical derivative of it cannot check this kernel."""
    rng = np.random.default_rng(7)
    P_h = random_pose(rng)
    P_t = P_h.compose(random_pose(rng, 0.1, 0.3))
    args = (*gf.pose_arrays(P_t.between(P_h)), np.array([300.0, 200.0]), 0.3,
            np.array([500.0, 480.0, 320.0, 240.0]))
    grad = np.array([3.0, -2.0])
    _, J_photo, _, _ = photometric.photometric_error(*args, 120.0, 110.0, grad)
    _, J_warp, _, _ = photometric.host_to_target_warp(*args)
    for mine, warps in zip(gf.jacobians_host_target(J_photo, P_h, P_t),
                           gf.jacobians_host_target(J_warp, P_h, P_t)):
        assert_close(mine, -(grad @ warps)[None, :], ANALYTIC_RTOL, "photometric")


def test_rotvec_reprojection_mapping_equals_numerical_derivative():
    rng = np.random.default_rng(8)
    for _ in range(STATES):
        P, point, K = camera_state(rng)
        p = gtsam.PinholeCameraCal3_S2(P, K).project(point) + rng.normal(0, 5, 2)

        def kernel(P):
            R_cw, t_cw = gf.world_to_camera(P)
            w = gtsam.Rot3.Logmap(gtsam.Rot3(R_cw))
            return reprojection.reprojection_error_rotvec(w, t_cw, point, p,
                                                          gf.intrinsics_vector(K)), w, t_cw
        (e, J_pose, _), w, t_cw = kernel(P)
        assert_close(gf.jacobian_rotvec_of_inverse(J_pose, w, t_cw),
                     numeric(lambda Q: kernel(Q)[0][0], P), NUMERIC_RTOL, "rotvec")


@pytest.mark.parametrize("side", ["left", "right"])
def test_plucker_transform_mapping_equals_numerical_derivative(side):
    rng = np.random.default_rng(9)
    function = {"left": line.plucker_transform_se3_left,
                "right": line.plucker_transform_se3_right}[side]
    for _ in range(STATES):
        P = random_pose(rng)
        d = rng.normal(0, 1, 3)
        Lw = np.concatenate([np.cross(rng.normal(0, 2, 3), d), d])
        L_c, J_L, J_pose = function(Lw, *gf.world_to_camera(P))
        H = (gf.jacobian_left_of_inverse(J_pose) if side == "left"
             else gf.jacobian_right_of_inverse(J_pose, P))
        assert_close(H, numeric(lambda Q: function(Lw, *gf.world_to_camera(Q))[0], P),
                     NUMERIC_RTOL, side)
        assert_close(J_L, numeric(lambda M: function(M, *gf.world_to_camera(P))[0], Lw),
                     NUMERIC_RTOL, "J_L")


def test_quaternion_rotate_point_right_jacobian_is_rot3s():
    """q ⊗ Exp(δθ) is Rot3's R·Exp(δθ): J_theta_right is GTSAM's H as it is; R·Exp(δθ) =
    Exp(R·δθ)·R, so J_theta_left·R is the same H."""
    def rotate(R, Xw):
        return quaternion.quaternion_rotate_point(gf.quaternion_wxyz(R), Xw)

    rng = np.random.default_rng(10)
    for _ in range(STATES):
        R, Xw = gtsam.Rot3.Expmap(rng.normal(0, 1, 3)), rng.normal(0, 2, 3)
        out = rotate(R, Xw)
        assert_close(out[0], R.rotate(Xw), ANALYTIC_RTOL, "X'")
        expected = numeric(lambda Q: rotate(Q, Xw)[0], R)
        assert_close(out[4], expected, NUMERIC_RTOL, "J_theta_right")
        assert_close(out[3] @ R.matrix(), expected, NUMERIC_RTOL, "J_theta_left·R")
        assert_close(out[5], numeric(lambda Y: rotate(R, Y)[0], Xw), NUMERIC_RTOL, "J_X")


def test_g2o_residual_is_the_adjoint_of_the_between_error():
    """With x = P⁻¹ and z = measured⁻¹ the g2o edge vanishes exactly where GTSAM's
    Between error does, and equals Ad_{P_j}·(the Between error) everywhere."""
    rng = np.random.default_rng(11)
    for _ in range(STATES):
        P_i, P_j, z = relative_pose_state(rng)
        values = gtsam.Values()
        values.insert(X(0), P_i)
        values.insert(X(1), P_j)
        g2o = gf.between_factor_g2o(X(0), X(1), z, unit(6)).unwhitenedError(values)
        between = gtsam.BetweenFactorPose3(X(0), X(1), z, unit(6)).unwhitenedError(values)
        assert_close(g2o, P_j.AdjointMap() @ between, ANALYTIC_RTOL, "g2o residual")


# --- the worked example: same optimum, same iterations ---------------------------------

# Both runs evaluate the same errors and Jacobians up to rounding (≤ 1.5e-15, above), so
# they follow the same path: measured optimum differences ≤ 4.1e-15 (rad, m), final error
# differences ≤ 6.1e-15 relative. The optimiser stops on a relative decrease < 1e-10 (the
# decreases of the last two iterations: 1.4e-9 and 2.6e-13 for the pose graph, 1.0e-8
# and 5.6e-12 for the BA, far from the threshold either side); the last step moves the
# state by 4.5e-8 (pose graph) and 1.8e-6 (BA). 1e-10 separates "the same path" from
# "another path to nearly the same point".
OPTIMUM_TOLERANCE = 1e-10


def assert_same_solution(mine, reference, keys):
    assert mine.iterations == reference.iterations, (mine.iterations, reference.iterations)
    assert abs(mine.error - reference.error) <= 1e-12 * reference.error
    difference = example.largest_difference(mine.values, reference.values, keys)
    assert difference <= OPTIMUM_TOLERANCE, difference


@pytest.fixture(scope="module")
def pose_graph():
    return example.pose_graph()


@pytest.fixture(scope="module")
def bundle_adjustment():
    return example.bundle_adjustment()


@pytest.mark.parametrize("optimizer", ["levenberg_marquardt", "gauss_newton"])
@pytest.mark.parametrize("factory", ["between_factor_se3_right", "between_factor_se3_left"])
def test_pose_graph_matches_gtsam_between_factor(pose_graph, factory, optimizer):
    keys = list(pose_graph.truth.keys())
    reference = example.solve(example.pose_graph_factors(pose_graph, gtsam.BetweenFactorPose3),
                              pose_graph.initial, optimizer)
    mine = example.solve(example.pose_graph_factors(pose_graph, getattr(gf, factory)),
                         pose_graph.initial, optimizer)
    assert_same_solution(mine, reference, keys)
    # a real solve: from a start 0.7 from the truth to the optimum, which the noise puts
    # 0.15 from it
    start = example.largest_difference(pose_graph.initial, pose_graph.truth, keys)
    end = example.largest_difference(mine.values, pose_graph.truth, keys)
    assert 3 <= mine.iterations <= 10 and end < start / 3, (mine.iterations, start, end)


@pytest.mark.parametrize("optimizer", ["levenberg_marquardt", "gauss_newton"])
@pytest.mark.parametrize("kernel", ["se3_left", "so3xr3_left"])
def test_bundle_adjustment_matches_gtsam_projection_factor(bundle_adjustment, kernel, optimizer):
    problem = bundle_adjustment
    keys = list(problem.truth.keys())
    reference = example.solve(
        example.bundle_adjustment_factors(problem, gtsam.GenericProjectionFactorCal3_S2),
        problem.initial, optimizer)
    mine = example.solve(
        example.bundle_adjustment_factors(problem, example.slamjac_projection(kernel)),
        problem.initial, optimizer)
    assert_same_solution(mine, reference, keys)
    start = example.largest_difference(problem.initial, problem.truth, keys)
    end = example.largest_difference(mine.values, problem.truth, keys)
    assert 3 <= mine.iterations <= 10 and end < start / 3, (mine.iterations, start, end)


def test_a_wrong_mapping_changes_the_iterations(pose_graph):
    """The iteration check sees a convention slip: RelativePoseErrorSe3Left's J used
    without the ·Ad_P of its mapping (the residual is still right)."""
    def unmapped(key_i, key_j, measured, noise):
        R_z, t_z = gf.pose_arrays(measured)

        def error(this, values, H):
            P_i, P_j = values.atPose3(this.keys()[0]), values.atPose3(this.keys()[1])
            e, J_i, J_j = relative_pose.relative_pose_error_se3_left(
                *gf.pose_arrays(P_i), *gf.pose_arrays(P_j), R_z, t_z)
            if H is not None:
                H[0], H[1] = J_i, J_j
            return e
        return gtsam.CustomFactor(noise, [key_i, key_j], error)

    reference = example.solve(example.pose_graph_factors(pose_graph, gtsam.BetweenFactorPose3),
                              pose_graph.initial)
    wrong = example.solve(example.pose_graph_factors(pose_graph, unmapped), pose_graph.initial)
    assert wrong.iterations != reference.iterations or \
        example.largest_difference(wrong.values, reference.values,
                                   list(pose_graph.truth.keys())) > 1e-3


# --- the docs -----------------------------------------------------------------------------

def test_docs_snippets_run():
    """Every ```python block of docs/gtsam.md runs as shown (their asserts included)."""
    text = (ROOT / "docs" / "gtsam.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks, "docs/gtsam.md has no python snippet"
    for block in blocks:
        exec(compile(block, "docs/gtsam.md", "exec"), {"__name__": "docs_gtsam"})


def test_generated_code_and_generator_do_not_use_gtsam():
    """gtsam is a test dependency only: nothing generated, and nothing that generates,
    imports or includes it (a mention in prose is not a dependency)."""
    uses = re.compile(r"^\s*(import\s+gtsam|from\s+gtsam[\s.]|#\s*include\s*[<\"]gtsam)",
                      re.M | re.I)
    for folder in ("generated", "derive", "templates"):
        for path in (ROOT / folder).rglob("*"):
            if path.is_file() and path.suffix in {".py", ".h", ".j2"}:
                assert not uses.search(path.read_text(encoding="utf-8")), path
    assert not any("gtsam" in requirement for requirement in _runtime_requirements())


def _runtime_requirements():
    import tomllib
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    return project["dependencies"]
