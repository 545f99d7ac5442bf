"""The numbers of docs/conventions.md's worked examples, computed by the generated
kernels. Each expected value is worked out by hand in the document (and repeated in a
comment here); a kernel or a document that changes convention fails here."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "generated" / "python"))
from slamjac_kernels import line, photometric, reprojection  # noqa: E402

pytestmark = pytest.mark.numpy_only   # also run under the oldest NumPy: scripts/test_numpy_floor.sh

K = np.array([500.0, 400.0, 320.0, 240.0])   # fx, fy, cx, cy


def test_residual_sign_and_point_jacobian():
    # X' = (0.4, 0.2, 4), p̂ = (370, 260), e = p − p̂; J_point = −∂π/∂X'·R, R = I.
    e, _, J_point = reprojection.reprojection_error_se3_left(
        np.eye(3), np.array([0.1, -0.2, 1.0]), np.array([0.3, 0.4, 3.0]), np.array([372.0, 259.0]), K)
    np.testing.assert_allclose(e, [2.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(J_point, [[-125.0, 0.0, 12.5], [0.0, -100.0, 5.0]], atol=1e-12)


def test_rotation_vector_block_is_so3xr3_block_times_left_jacobian():
    theta = np.pi / 2   # w = (0, 0, π/2): J_l = [[2/π, −2/π, 0], [2/π, 2/π, 0], [0, 0, 1]]
    w = np.array([0.0, 0.0, theta])
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    J_l = np.array([[2 / np.pi, -2 / np.pi, 0], [2 / np.pi, 2 / np.pi, 0], [0, 0, 1]])
    t, X, p = np.array([0.1, 0.2, 0.3]), np.array([0.5, -0.3, 4.0]), np.array([300.0, 200.0])
    _, J_additive, _ = reprojection.reprojection_error_rotvec(w, t, X, p, K)
    _, J_left, _ = reprojection.reprojection_error_so3xr3_left(R, t, X, p, K)
    np.testing.assert_allclose(J_additive[:, :3], J_left[:, :3] @ J_l, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(J_additive[:, 3:], J_left[:, 3:], rtol=1e-12, atol=1e-10)


def test_point_at_infinity_parallax():
    # ρ = 0, R = I: p2 = p1; J_rho = (fx·t_x, fy·t_y) at p1 = (cx, cy).
    p2, _, J_rho, _ = photometric.host_to_target_warp(
        np.eye(3), np.array([0.1, 0.0, 0.0]), np.array([320.0, 240.0]), 0.0, K)
    np.testing.assert_allclose(p2, [320.0, 240.0], atol=1e-12)
    np.testing.assert_allclose(J_rho[:, 0], [50.0, 0.0], atol=1e-12)


def test_line_orthonormal_representation_and_residual():
    # L = [m; d], d = (1, 0, 0), m = (0, 0, 5) × d = (0, 5, 0); image row v = cy.
    L = np.array([0.0, 5.0, 0.0, 1.0, 0.0, 0.0])
    U, w = line.plucker_to_orthonormal(L)
    np.testing.assert_allclose(U, [[0, 1, 0], [1, 0, 0], [0, 0, -1]], atol=1e-12)
    np.testing.assert_allclose(w, np.array([5.0, 1.0]) / np.sqrt(26.0), atol=1e-12)
    e, _, _ = line.line_reprojection_error_se3_left(U, w, np.eye(3), np.zeros(3), K,
                                                    np.array([100.0, 243.0]), np.array([500.0, 238.0]))
    np.testing.assert_allclose(e, [3.0, -2.0], atol=1e-9)
    e_flipped, _, _ = line.line_reprojection_error_se3_left(
        *line.plucker_to_orthonormal(-L), np.eye(3), np.zeros(3), K,
        np.array([100.0, 243.0]), np.array([500.0, 238.0]))
    np.testing.assert_allclose(e_flipped, [-3.0, 2.0], atol=1e-9)


def test_python_batching_and_dtype():
    X = np.column_stack([np.zeros(1000), np.zeros(1000), np.linspace(2, 8, 1000)])
    e, J_pose, J_point = reprojection.reprojection_error_se3_left(np.eye(3), np.zeros(3), X,
                                                                  np.zeros((1000, 2)), K)
    assert e.shape == (1000, 2) and J_pose.shape == (1000, 2, 6) and J_point.shape == (1000, 2, 3)
    _, none, _ = reprojection.reprojection_error_se3_left(np.eye(3), np.zeros(3), X, np.zeros((1000, 2)),
                                                          K, with_J_pose=False)
    assert none is None
    f32 = [a.astype(np.float32) for a in (np.eye(3), np.zeros(3), X, np.zeros((1000, 2)), K)]
    assert all(o.dtype == np.float32 for o in reprojection.reprojection_error_se3_left(*f32))
    f32[1] = f32[1].astype(np.float64)
    assert all(o.dtype == np.float64 for o in reprojection.reprojection_error_se3_left(*f32))
