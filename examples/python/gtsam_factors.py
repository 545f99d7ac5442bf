"""slamjac's generated NumPy kernels as gtsam.CustomFactor: the convention mapping in code.

docs/gtsam.md explains every line; py_tests/test_gtsam_recipe.py checks each mapping
against GTSAM's own factors and GTSAM's numerical derivatives.

GTSAM's conventions, which every function below converts to:

* A gtsam.Pose3 P is body (camera) → world: X_world = P.rotation()·X_body + P.translation().
* Every variable is updated by its retraction, x ← x.retract(δ); for Pose3 that is the
  right update P ← P·Exp(δ), δ = [δω; δv] (rotation first, as slamjac's tangent order).
  Rot3 and Rot2 update R ← R·Exp(δ), vectors and points x ← x + δ.
* A CustomFactor's error function returns the unwhitened error r and fills H[k] =
  ∂r/∂δ_k, δ_k the tangent of the factor's k-th key.

The slamjac kernels' poses are (R, t) arrays with x = [R t; 0 1]; which transform they
mean (body → world, world → camera, host → target) and which side their Jacobians
perturb on are in each kernel's docstring, docs/conventions.md and generated/kernels.json.
The functions `jacobian_*` below turn a kernel's J into GTSAM's H for each case.

Needs gtsam (PyPI) and the generated slamjac_kernels; the kernels themselves do not
need gtsam.
"""

from __future__ import annotations

import sys
from pathlib import Path

import gtsam
import numpy as np

# Run from a checkout: use its generated kernels (an installed slamjac_kernels otherwise).
_CHECKOUT_KERNELS = Path(__file__).resolve().parents[2] / "generated" / "python"
if _CHECKOUT_KERNELS.is_dir():
    sys.path.insert(0, str(_CHECKOUT_KERNELS))

from slamjac_kernels import imu, line, photometric, relative_pose, reprojection  # noqa: E402


# --- poses -------------------------------------------------------------------------------

def pose_arrays(P):
    """(R, t) of a gtsam.Pose3 itself: the body → world transform."""
    return P.rotation().matrix(), P.translation()


def world_to_camera(P):
    """(R_cw, t_cw) = P⁻¹ for a GTSAM camera pose P (camera → world): the world → camera
    transform the reprojection, line and g2o kernels take, X_c = R_cw·X + t_cw."""
    R = P.rotation().matrix()
    return R.T, -R.T @ P.translation()


def quaternion_wxyz(R):
    """The unit quaternion [w, x, y, z] (Hamilton, w ≥ 0) of a gtsam.Rot3, as the IMU and
    quaternion kernels take it."""
    q = R.toQuaternion()
    q = np.array([q.w(), q.x(), q.y(), q.z()])
    return q if q[0] >= 0 else -q


def hat(w):
    """[w]×, the 3×3 matrix of w × ·."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


# --- the mapping: a kernel's J → GTSAM's H = ∂(kernel output)/∂δ for P ← P·Exp(δ) ---
# Each rule follows from how the kernel's pose x moves when P ← P·Exp(δ):
#   x = P,   right kernel: x ← x·Exp(δ)                          H = J
#   x = P,   left kernel:  x ← P·Exp(δ) = Exp(Ad_P·δ)·x           H = J·Ad_P
#   x = P⁻¹, left kernel:  x ← Exp(−δ)·x                          H = −J
#   x = P⁻¹, right kernel: x ← Exp(−δ)·x = x·Exp(−Ad_P·δ)         H = −J·Ad_P
# with Ad_P = [[R, 0], [[t]×·R, R]] (6×6, [ω; v] order) = P.AdjointMap().

def jacobian_right_of_pose(J):
    """Kernel pose x = P, kernel update x ← x·Exp(δξ) (e.g. RelativePoseErrorSe3Right,
    Se3Log's J_right): GTSAM's update, so H = J."""
    return np.asarray(J)


def jacobian_left_of_pose(J, P):
    """Kernel pose x = P, kernel update x ← Exp(δξ)·x (RelativePoseErrorSe3Left and its
    approximations): P·Exp(δ) = Exp(Ad_P·δ)·P, so H = J·Ad_P."""
    return np.asarray(J) @ P.AdjointMap()


def jacobian_left_of_inverse(J):
    """Kernel pose x = P⁻¹ (world → camera), kernel update x ← Exp(δξ)·x
    (ReprojectionErrorSe3Left, RelativePoseErrorG2o, the …Se3Left line kernels):
    (P·Exp(δ))⁻¹ = Exp(−δ)·P⁻¹, so H = −J."""
    return -np.asarray(J)


def jacobian_right_of_inverse(J, P):
    """Kernel pose x = P⁻¹, kernel update x ← x·Exp(δξ) (the …Se3Right line kernels):
    Exp(−δ)·x = x·Exp(−Ad_{x⁻¹}·δ) and x⁻¹ = P, so H = −J·Ad_P."""
    return -np.asarray(J) @ P.AdjointMap()


def jacobian_so3xr3_left_of_inverse(J, t_cw):
    """Kernel pose (R, t) = P⁻¹ updated as R ← Exp(δw)·R, t ← t + δt
    (ReprojectionErrorSo3xR3Left): P ← P·Exp(δ) moves them by δw = −δω,
    δt = [t]×·δω − δv (first order), so H = J·[[−I, 0], [[t_cw]×, −I]]."""
    M = np.zeros((6, 6))
    M[:3, :3] = -np.eye(3)
    M[3:, :3] = hat(t_cw)
    M[3:, 3:] = -np.eye(3)
    return np.asarray(J) @ M


def jacobian_rotvec_of_inverse(J, w, t_cw):
    """Kernel pose (w, t) with R = Exp(w), (R, t) = P⁻¹, both added to
    (ReprojectionErrorRotvec): Exp(w + dw) = Exp(J_l(w)·dw)·Exp(w), so a left change δw of
    R is dw = J_l(w)⁻¹·δw; then as jacobian_so3xr3_left_of_inverse."""
    J_l = relative_pose.se3_exp_jacobians(np.concatenate([w, np.zeros(3)]))[1][:3, :3]
    J = np.array(J, dtype=float)
    J[:, :3] = J[:, :3] @ np.linalg.inv(J_l)
    return jacobian_so3xr3_left_of_inverse(J, t_cw)


def jacobians_host_target(J, P_host, P_target):
    """Kernel pose T = P_target⁻¹·P_host (host → target), update T ← Exp(δξ)·T
    (HostToTargetWarp, PhotometricError, PhotometricErrorBilinear): P_host·Exp(δ) gives
    T·Exp(δ) = Exp(Ad_T·δ)·T, P_target·Exp(δ) gives Exp(−δ)·T. Returns (H_host,
    H_target) = (J·Ad_T, −J)."""
    T = P_target.between(P_host)
    return np.asarray(J) @ T.AdjointMap(), -np.asarray(J)


def jacobian_imu_pose(J, P):
    """Kernel pose (p, q) = (P.translation(), P.rotation()) updated as p ← p + δp,
    q ← q ⊗ Exp(δθ), δ = [δp; δθ] (ImuError's J_pose_i, J_pose_j): P ← P·Exp(δ) gives
    δθ = δω, δp = R·δv, so H = [J[:, 3:6], J[:, 0:3]·R] (GTSAM's [ω; v] order)."""
    J = np.asarray(J)
    return np.hstack([J[..., 3:6], J[..., 0:3] @ P.rotation().matrix()])


# --- factors -----------------------------------------------------------------------------

def _pose(values, key):
    return values.atPose3(key)


def between_factor_se3_right(key_i, key_j, measured, noise):
    """The CustomFactor of gtsam.BetweenFactorPose3(key_i, key_j, measured, noise):
    r = Log(z⁻¹·P_i⁻¹·P_j) by RelativePoseErrorSe3Right. Its x are GTSAM's P and its
    update is GTSAM's, so r and H are the kernel's e, J_i, J_j unchanged."""
    R_z, t_z = pose_arrays(measured)

    def error(this, values, H):
        P_i, P_j = _pose(values, this.keys()[0]), _pose(values, this.keys()[1])
        want = H is not None
        e, J_i, J_j = relative_pose.relative_pose_error_se3_right(
            *pose_arrays(P_i), *pose_arrays(P_j), R_z, t_z, with_J_i=want, with_J_j=want)
        if want:
            H[0] = jacobian_right_of_pose(J_i)
            H[1] = jacobian_right_of_pose(J_j)
        return e

    return gtsam.CustomFactor(noise, [key_i, key_j], error)


def between_factor_se3_left(key_i, key_j, measured, noise):
    """The same factor by RelativePoseErrorSe3Left: the same r; its J are for
    x ← Exp(δξ)·x, so H = J·Ad_P of each pose."""
    R_z, t_z = pose_arrays(measured)

    def error(this, values, H):
        P_i, P_j = _pose(values, this.keys()[0]), _pose(values, this.keys()[1])
        want = H is not None
        e, J_i, J_j = relative_pose.relative_pose_error_se3_left(
            *pose_arrays(P_i), *pose_arrays(P_j), R_z, t_z, with_J_i=want, with_J_j=want)
        if want:
            H[0] = jacobian_left_of_pose(J_i, P_i)
            H[1] = jacobian_left_of_pose(J_j, P_j)
        return e

    return gtsam.CustomFactor(noise, [key_i, key_j], error)


def between_factor_g2o(key_i, key_j, measured, noise):
    """g2o's edge residual r = Log(x_j⁻¹·z·x_i) by RelativePoseErrorG2o, with x = P⁻¹
    (g2o's vertices are world → camera) and z = measured⁻¹ (g2o's measurement maps
    camera i to camera j; `measured` is GTSAM's P_i⁻¹·P_j). r = Ad_{P_j}·(the Between
    error): the same zero, a different weighting. H = −J."""
    R_z, t_z = pose_arrays(measured.inverse())

    def error(this, values, H):
        P_i, P_j = _pose(values, this.keys()[0]), _pose(values, this.keys()[1])
        want = H is not None
        e, J_i, J_j = relative_pose.relative_pose_error_g2o(
            *world_to_camera(P_i), *world_to_camera(P_j), R_z, t_z,
            with_J_i=want, with_J_j=want)
        if want:
            H[0] = jacobian_left_of_inverse(J_i)
            H[1] = jacobian_left_of_inverse(J_j)
        return e

    return gtsam.CustomFactor(noise, [key_i, key_j], error)


def intrinsics_vector(K):
    """slamjac's [fx, fy, cx, cy] of a gtsam.Cal3_S2 (its skew must be 0)."""
    if K.skew() != 0.0:
        raise ValueError("slamjac's pinhole model has no skew: Cal3_S2.skew() must be 0")
    return np.array([K.fx(), K.fy(), K.px(), K.py()])


def projection_factor(pose_key, point_key, measured, K, noise, kernel="se3_left"):
    """The CustomFactor of gtsam.GenericProjectionFactorCal3_S2(measured, noise, pose_key,
    point_key, K), by ReprojectionErrorSe3Left (kernel="se3_left") or
    ReprojectionErrorSo3xR3Left ("so3xr3_left").

    GTSAM's error is predicted − measured, the kernel's e = measured − predicted: r = −e,
    and every H takes the extra minus. The kernel's pose is P⁻¹ (world → camera)."""
    k4 = intrinsics_vector(K)
    p = np.asarray(measured, dtype=float)

    def error(this, values, H):
        P = _pose(values, this.keys()[0])
        X = values.atPoint3(this.keys()[1])
        R_cw, t_cw = world_to_camera(P)
        want = H is not None
        if kernel == "se3_left":
            e, J_pose, J_point = reprojection.reprojection_error_se3_left(
                R_cw, t_cw, X, p, k4, with_J_pose=want, with_J_point=want)
            D_pose = jacobian_left_of_inverse(J_pose) if want else None
        elif kernel == "so3xr3_left":
            e, J_pose, J_point = reprojection.reprojection_error_so3xr3_left(
                R_cw, t_cw, X, p, k4, with_J_pose=want, with_J_point=want)
            D_pose = jacobian_so3xr3_left_of_inverse(J_pose, t_cw) if want else None
        else:
            raise ValueError(f"projection_factor: unknown kernel {kernel!r}")
        if want:
            H[0] = -D_pose     # ∂(−e)/∂δ
            H[1] = -J_point    # the point is added to: X ← X + δ
        return -e

    return gtsam.CustomFactor(noise, [pose_key, point_key], error)


def line_factor(line_U_key, line_W_key, pose_key, x_s, x_e, K, noise, kernel="se3_left"):
    """A line observation (end points x_s, x_e in pixels) by LineReprojectionErrorSe3Left
    or …Se3Right ("se3_right"). The line's orthonormal representation (U, W) is a
    gtsam.Rot3 and a gtsam.Rot2: their retractions U·Exp(δθ), W·R(δφ) are the kernel's
    `line_orthonormal` update, so H_U = J_line[:, :3], H_W = J_line[:, 3:]. The pose is
    P⁻¹ (world → camera). The error is the kernel's e (signed distances; no GTSAM twin)."""
    k4 = intrinsics_vector(K)
    x_s, x_e = np.asarray(x_s, dtype=float), np.asarray(x_e, dtype=float)
    function = {"se3_left": line.line_reprojection_error_se3_left,
                "se3_right": line.line_reprojection_error_se3_right}[kernel]

    def error(this, values, H):
        keys = this.keys()
        U, W, P = values.atRot3(keys[0]), values.atRot2(keys[1]), _pose(values, keys[2])
        want = H is not None
        e, J_line, J_pose = function(U.matrix(), np.array([W.c(), W.s()]),
                                     *world_to_camera(P), k4, x_s, x_e,
                                     with_J_line=want, with_J_pose=want)
        if want:
            H[0] = J_line[:, :3]
            H[1] = J_line[:, 3:]
            H[2] = (jacobian_left_of_inverse(J_pose) if kernel == "se3_left"
                    else jacobian_right_of_inverse(J_pose, P))
        return e

    return gtsam.CustomFactor(noise, [line_U_key, line_W_key, pose_key], error)


def photometric_factor(host_key, target_key, rho_key, p1, I1, image, K, noise):
    """A direct-method residual r = I1 − I2(p2) by PhotometricErrorBilinear: host pixel p1
    (intensity I1) with inverse depth ρ (a 1-vector variable, added to) seen in the target
    camera's `image` (indexed image[v, u]), both camera poses GTSAM Pose3 (camera → world).
    The kernel's pose is host → target, T = P_target⁻¹·P_host, left update: see
    jacobians_host_target. The 2×2 patch is picked at the current p2."""
    k4 = intrinsics_vector(K)
    p1 = np.asarray(p1, dtype=float)
    image = np.asarray(image, dtype=float)

    def error(this, values, H):
        keys = this.keys()
        P_h, P_t = _pose(values, keys[0]), _pose(values, keys[1])
        rho = values.atVector(keys[2])[0]
        R, t = pose_arrays(P_t.between(P_h))
        p2 = photometric.host_to_target_warp(R, t, p1, rho, k4, with_J_pose=False,
                                             with_J_rho=False, with_J_intrinsics=False)[0]
        u0, v0 = np.floor(p2).astype(int)
        if not (0 <= u0 < image.shape[1] - 1 and 0 <= v0 < image.shape[0] - 1):
            raise ValueError(f"photometric_factor: p2 = {p2} is outside the target image")
        patch = np.array([image[v0, u0], image[v0, u0 + 1],
                          image[v0 + 1, u0], image[v0 + 1, u0 + 1]])
        want = H is not None
        e, J_pose, J_rho, _ = photometric.photometric_error_bilinear(
            R, t, p1, rho, k4, I1, np.array([u0, v0], dtype=float), patch,
            with_J_pose=want, with_J_rho=want, with_J_intrinsics=False)
        if want:
            H[0], H[1] = jacobians_host_target(J_pose, P_h, P_t)
            H[2] = J_rho
        return e

    return gtsam.CustomFactor(noise, [host_key, target_key, rho_key], error)


def imu_factor(pose_i, velocity_i, bias_i, pose_j, velocity_j, bias_j, preintegration, noise,
               sqrt_info=None):
    """The 15-dim IMU error of ImuError between two GTSAM states: Pose3 (body → world),
    velocity (a 3-vector, world frame) and gtsam.imuBias.ConstantBias ([acc; gyro], the
    kernel's [b_a; b_g] order) at i and j. `preintegration` holds ImuError's remaining
    arguments by name (alpha, beta, gamma, ba_lin, bg_lin, J_alpha_ba, J_alpha_bg,
    J_beta_ba, J_beta_bg, J_gamma_bg, delta_t, gravity). The error is the kernel's e
    (order [e_α; e_θ; e_β; e_ba; e_bg], not GTSAM's ImuFactor's); H_pose =
    jacobian_imu_pose, H_velocity = J_speed_bias[:, 0:3], H_bias = J_speed_bias[:, 3:9].
    With `sqrt_info` (15×15) the factor is ImuErrorWeighted's r = sqrt_info·e instead (give
    it a unit noise model: r is whitened already); the mapping is the same."""
    keys = [pose_i, velocity_i, bias_i, pose_j, velocity_j, bias_j]

    def error(this, values, H):
        k = this.keys()
        P_i, P_j = _pose(values, k[0]), _pose(values, k[3])
        b_i, b_j = values.atConstantBias(k[2]), values.atConstantBias(k[5])
        want = H is not None
        function, weight = ((imu.imu_error, ()) if sqrt_info is None
                            else (imu.imu_error_weighted, (sqrt_info,)))
        e, J_pose_i, J_sb_i, J_pose_j, J_sb_j = function(
            *weight, P_i.translation(), quaternion_wxyz(P_i.rotation()), values.atVector(k[1]),
            b_i.accelerometer(), b_i.gyroscope(),
            P_j.translation(), quaternion_wxyz(P_j.rotation()), values.atVector(k[4]),
            b_j.accelerometer(), b_j.gyroscope(), **preintegration,
            with_J_pose_i=want, with_J_speed_bias_i=want,
            with_J_pose_j=want, with_J_speed_bias_j=want)
        if want:
            H[0] = jacobian_imu_pose(J_pose_i, P_i)
            H[1], H[2] = J_sb_i[:, 0:3], J_sb_i[:, 3:9]
            H[3] = jacobian_imu_pose(J_pose_j, P_j)
            H[4], H[5] = J_sb_j[:, 0:3], J_sb_j[:, 3:9]
        return e

    return gtsam.CustomFactor(noise, keys, error)
