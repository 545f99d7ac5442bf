"""The VIO projection kernels against VINS-Mono's own formulas (an external oracle).

VINS-Mono's ProjectionFactor and ProjectionTdFactor (vins_estimator/src/factor/
projection_factor.cpp, projection_td_factor.cpp) compute the residual and its Jacobians
by hand. Their formulas are re-typed below in NumPy from reading those sources (no code
of theirs is used), with VINS-Mono's names, and compared with the generated kernels at
random states to 1e-12 relative (double).

The mapping (derive/errors/vio.py's module doc gives the conventions):

* VINS-Mono's parameter blocks are 7-vectors [p_x, p_y, p_z, q_x, q_y, q_z, q_w] (Eigen's
  coefficient order) for each body pose and the extrinsic (tic, qic), a 1-vector for the
  inverse depth and one for t_d. Our quaternions are [w, x, y, z]: q_ours = [q[6], q[3:6]].
* Its local parameterisation updates p ← p + δp, q ← (q ⊗ [1, δθ/2]).normalized() with the
  7×6 plus-Jacobian [I₆; 0], so a 2×7 block's first six columns are ∂r/∂[δp, δθ] and the
  seventh is zero. q ⊗ [1, δθ/2] and our q ⊗ Exp(δθ) have the same derivative at 0, and
  the order [δp, δθ] is ours (retraction r3_quat_right): J_vins[:, :6] = W·J_ours.
* Its residual is W·r with W = sqrt_info = (FOCAL_LENGTH/1.5)·I₂ (FOCAL_LENGTH = 460), r
  the normalised-plane difference (UNIT_SPHERE_ERROR off, VINS-Mono's default), predicted
  − observed: r_vins = W·r_ours, and every Jacobian is W times ours.
* ProjectionTdFactor's rolling-shutter term: pts − (td − td_i + TR/ROW·row_i)·v with
  row_i = row − ROW/2; our td_i is VINS-Mono's td_i − TR/ROW·row_i.

Run: pytest py_tests/test_vio_vins_oracle.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from . import numeric as N
from .families import vio as fam

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "generated" / "python"))
from slamjac_kernels import cameras, vio  # noqa: E402

FOCAL_LENGTH = 460.0
SQRT_INFO = FOCAL_LENGTH / 1.5 * np.eye(2)
RTOL = 1e-12
N_STATES = 12


def skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def block(p, q):
    """VINS-Mono's 7-dim parameter block from our p and q = [w, x, y, z]."""
    return np.concatenate([p, q[1:], q[:1]])


def unblock(b):
    """(P, Q as a rotation matrix) of a VINS-Mono block: Eigen::Quaterniond(b[6], b[3], b[4], b[5])."""
    q = np.array([b[6], b[3], b[4], b[5]])
    return b[:3], N.quat_to_rotation(q)


def vins_projection(para_pose_i, para_pose_j, para_ex, inv_dep_i, pts_i, pts_j,
                    td=None, td_i=0.0, td_j=0.0, velocity_i=None, velocity_j=None,
                    row_i=0.0, row_j=0.0, TR=0.0, ROW=480.0):
    """VINS-Mono's Evaluate: (residual 2, [J_pose_i 2×7, J_pose_j 2×7, J_ex 2×7, J_feature 2,
    J_td 2 or None]); ProjectionTdFactor when td is given. row_* are raw image rows."""
    Pi, Ri = unblock(para_pose_i)
    Pj, Rj = unblock(para_pose_j)
    tic, ric = unblock(para_ex)
    pts_i = np.append(pts_i, 1.0)
    pts_j = np.append(pts_j, 1.0)
    if td is not None:
        vel_i, vel_j = np.append(velocity_i, 0.0), np.append(velocity_j, 0.0)
        row_i, row_j = row_i - ROW / 2, row_j - ROW / 2
        pts_i = pts_i - (td - td_i + TR / ROW * row_i) * vel_i
        pts_j = pts_j - (td - td_j + TR / ROW * row_j) * vel_j
    pts_camera_i = pts_i / inv_dep_i
    pts_imu_i = ric @ pts_camera_i + tic
    pts_w = Ri @ pts_imu_i + Pi
    pts_imu_j = Rj.T @ (pts_w - Pj)
    pts_camera_j = ric.T @ (pts_imu_j - tic)
    dep_j = pts_camera_j[2]
    residual = SQRT_INFO @ ((pts_camera_j / dep_j)[:2] - pts_j[:2])

    reduce = SQRT_INFO @ np.array([[1.0 / dep_j, 0.0, -pts_camera_j[0] / dep_j**2],
                                   [0.0, 1.0 / dep_j, -pts_camera_j[1] / dep_j**2]])
    jaco_i = np.hstack([ric.T @ Rj.T, ric.T @ Rj.T @ Ri @ -skew(pts_imu_i)])
    jaco_j = np.hstack([ric.T @ -Rj.T, ric.T @ skew(pts_imu_j)])
    tmp_r = ric.T @ Rj.T @ Ri @ ric
    jaco_ex = np.hstack([ric.T @ (Rj.T @ Ri - np.eye(3)),
                         -tmp_r @ skew(pts_camera_i) + skew(tmp_r @ pts_camera_i)
                         + skew(ric.T @ (Rj.T @ (Ri @ tic + Pi - Pj) - tic))])
    seven = lambda J6: np.hstack([reduce @ J6, np.zeros((2, 1))])    # noqa: E731
    J_feature = reduce @ tmp_r @ pts_i * (-1.0 / inv_dep_i**2)
    J_td = None
    if td is not None:
        J_td = reduce @ tmp_r @ vel_i / inv_dep_i * -1.0 + SQRT_INFO @ vel_j[:2]
    return residual, [seven(jaco_i), seven(jaco_j), seven(jaco_ex), J_feature, J_td]


@pytest.fixture(scope="module")
def states():
    """Valid states (the family sampler: points in front of both cameras) of the Td kernel
    (a superset of the others' inputs), plus rolling-shutter rows and TR."""
    import json
    kernels = json.loads((Path(__file__).resolve().parents[1] / "generated" / "kernels.json")
                         .read_text(encoding="utf-8"))
    meta = next(k for k in kernels if k["name"] == "VioProjectionErrorTd")
    rng = np.random.default_rng(2318)
    x = fam.sample(meta, N_STATES, rng)
    x["row_i"] = rng.uniform(0, 480, N_STATES)
    x["row_j"] = rng.uniform(0, 480, N_STATES)
    x["TR"] = rng.uniform(0.0, 0.03, N_STATES)
    return [{k: v[s] for k, v in x.items()} for s in range(N_STATES)]


def _close(ours, theirs, what):
    ours, theirs = np.asarray(ours, float), np.asarray(theirs, float)
    tol = RTOL * max(1.0, float(np.abs(theirs).max()))
    err = float(np.abs(ours - theirs).max())
    assert err <= tol, f"{what}: off by {err:.3g} (tolerance {tol:.3g})\n{ours}\n{theirs}"
    return err / max(1.0, float(np.abs(theirs).max()))


def _blocks(x):
    return (block(x["p_i"], x["q_i"]), block(x["p_j"], x["q_j"]), block(x["p_bc"], x["q_bc"]))


def _pose_args(x):
    return (x["p_i"], x["q_i"], x["p_j"], x["q_j"], x["p_bc"], x["q_bc"], x["rho"])


def _compare(ours, theirs):
    r, J_i, J_j, J_ex, J_rho = ours[:5]
    res, (V_i, V_j, V_ex, V_f, V_td) = theirs
    worst = _close(SQRT_INFO @ r, res, "residual")
    for name, J, V in (("J_pose_i", J_i, V_i), ("J_pose_j", J_j, V_j), ("J_extrinsic", J_ex, V_ex)):
        assert np.all(V[:, 6] == 0.0)                       # the plus-Jacobian's zero row
        worst = max(worst, _close(SQRT_INFO @ J, V[:, :6], name))
    worst = max(worst, _close(SQRT_INFO @ J_rho[:, 0], V_f, "J_rho"))
    if V_td is not None:
        worst = max(worst, _close(SQRT_INFO @ ours[5][:, 0], V_td, "J_td"))
    return worst


def test_projection_factor_matches_vins_mono(states):
    worst = 0.0
    for x in states:
        ours = vio.vio_projection_error(*_pose_args(x), x["z_i"], x["z_j"])
        theirs = vins_projection(*_blocks(x), x["rho"], x["z_i"], x["z_j"])
        worst = max(worst, _compare(ours, theirs))
    print(f"VioProjectionError vs ProjectionFactor: worst relative difference {worst:.2e}")


def test_projection_td_factor_matches_vins_mono(states):
    worst = 0.0
    for x in states:
        # the rolling-shutter rows folded into our td_i, td_j (module doc)
        ROW = 480.0
        td_i = x["td_i"] - x["TR"] / ROW * (x["row_i"] - ROW / 2)
        td_j = x["td_j"] - x["TR"] / ROW * (x["row_j"] - ROW / 2)
        ours = vio.vio_projection_error_td(*_pose_args(x), x["td"], x["z_i"], x["z_j"],
                                           x["vel_i"], x["vel_j"], td_i, td_j)
        theirs = vins_projection(*_blocks(x), x["rho"], x["z_i"], x["z_j"], td=x["td"],
                                 td_i=x["td_i"], td_j=x["td_j"], velocity_i=x["vel_i"],
                                 velocity_j=x["vel_j"], row_i=x["row_i"], row_j=x["row_j"],
                                 TR=x["TR"], ROW=ROW)
        worst = max(worst, _compare(ours, theirs))
    print(f"VioProjectionErrorTd vs ProjectionTdFactor: worst relative difference {worst:.2e}")


def test_pixel_variant_is_the_normalised_one_through_the_intrinsics(states):
    # r_px = diag(fx, fy)·r_norm for u = K·z (the chain rule through π_k), and so are the
    # pose, extrinsic and ρ Jacobians: VINS-Mono's, scaled by the focal lengths instead of W.
    for x in states:
        K = np.array([480.0, 470.0, 322.0, 241.0])
        u_i = K[:2] * x["z_i"] + K[2:]
        u_j = K[:2] * x["z_j"] + K[2:]
        ours = vio.vio_projection_error_pixel(*_pose_args(x), u_i, u_j, K)
        res, (V_i, V_j, V_ex, V_f, _) = vins_projection(*_blocks(x), x["rho"], x["z_i"], x["z_j"])
        F = np.diag(K[:2]) @ np.linalg.inv(SQRT_INFO)
        _close(ours[0], F @ res, "pixel residual")
        for J, V in zip(ours[1:4], (V_i, V_j, V_ex)):
            _close(J, F @ V[:, :6], "pixel pose Jacobian")
        _close(ours[4][:, 0], F @ V_f, "pixel J_rho")


def test_fisheye_variant_is_the_normalised_one_through_the_equidistant_model(states):
    # With u_i, u_j the fisheye pixels of z_i, z_j (ProjectEquidistant, OpenCV-checked in
    # test_camera_models.py), UnprojectEquidistant(u_i) = z_i, so the fisheye residual is
    # g(n) − u_j with n = r_norm + z_j VINS-Mono's predicted normalised point and g the
    # model's map from the normalised plane to pixels; the pose, extrinsic and ρ Jacobians
    # are ∂g/∂n (ProjectEquidistant's J_point at [n; 1], its x, y columns) times VINS-Mono's.
    K = np.array([285.0, 281.0, 372.0, 243.0])
    d = np.array([-0.013, 0.021, -0.009, 0.0018])
    for x in states:
        u_i = cameras.project_equidistant(np.append(x["z_i"], 1.0), K, d)[0]
        u_j = cameras.project_equidistant(np.append(x["z_j"], 1.0), K, d)[0]
        ours = vio.vio_projection_error_pixel_equidistant(*_pose_args(x), u_i, u_j, K, d)
        res, (V_i, V_j, V_ex, V_f, _) = vins_projection(*_blocks(x), x["rho"], x["z_i"], x["z_j"])
        n = np.linalg.solve(SQRT_INFO, res) + x["z_j"]
        g, J_point = cameras.project_equidistant(np.append(n, 1.0), K, d)[:2]
        D = J_point[:, :2] @ np.linalg.inv(SQRT_INFO)
        _close(ours[0], g - u_j, "fisheye pixel residual")
        for J, V in zip(ours[1:4], (V_i, V_j, V_ex)):
            _close(J, D @ V[:, :6], "fisheye pose Jacobian")
        _close(ours[4][:, 0], D @ V_f, "fisheye J_rho")


def test_oracle_catches_a_wrong_extrinsic_block(states):
    # Mutation: the oracle must reject a kernel whose extrinsic rotation block misses
    # VINS-Mono's third term (the [ricᵀ(Rjᵀ(Ri·tic + Pi − Pj) − tic)]× one).
    x = states[0]
    ours = list(vio.vio_projection_error(*_pose_args(x), x["z_i"], x["z_j"]))
    Pi, Ri = x["p_i"], N.quat_to_rotation(x["q_i"])
    Pj, Rj = x["p_j"], N.quat_to_rotation(x["q_j"])
    tic, ric = x["p_bc"], N.quat_to_rotation(x["q_bc"])
    pts_camera_j = fam.camera_j_point(x, np.append(x["z_i"], 1.0))
    d = pts_camera_j[2]
    reduce = np.array([[1 / d, 0, -pts_camera_j[0] / d**2], [0, 1 / d, -pts_camera_j[1] / d**2]])
    missing = reduce @ skew(ric.T @ (Rj.T @ (Ri @ tic + Pi - Pj) - tic))
    ours[3] = ours[3].copy()
    ours[3][:, 3:] -= missing
    with pytest.raises(AssertionError, match="J_extrinsic"):
        _compare(ours, vins_projection(*_blocks(x), x["rho"], x["z_i"], x["z_j"]))
