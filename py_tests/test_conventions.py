"""The documented relation between the two left perturbations (docs/conventions.md)."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "generated" / "python"))
from slamjac_kernels import reprojection  # noqa: E402

pytestmark = pytest.mark.numpy_only   # also run under the oldest NumPy: scripts/test_numpy_floor.sh


def _hat(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _random_rotation(rng):
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def test_se3_left_equals_so3xr3_left_times_the_tangent_change():
    # δt = δω × t + δv to first order, so J_se3 = J_so3xr3 · [[I, 0], [−[t]×, I]].
    rng = np.random.default_rng(7)
    for _ in range(50):
        R = _random_rotation(rng)
        t = rng.normal(size=3)
        X_cam = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(2, 8)])
        X = R.T @ (X_cam - t)
        K = np.array([rng.uniform(300, 800), rng.uniform(300, 800), 320.0, 240.0])
        p = rng.uniform(0, 640, size=2)
        _, J_a, _ = reprojection.reprojection_error_so3xr3_left(R, t, X, p, K)
        _, J_b, _ = reprojection.reprojection_error_se3_left(R, t, X, p, K)
        M = np.block([[np.eye(3), np.zeros((3, 3))], [-_hat(t), np.eye(3)]])
        np.testing.assert_allclose(J_a @ M, J_b, rtol=1e-10, atol=1e-9)


def test_worked_example_of_the_docs():
    R, t, X = np.eye(3), np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 4.0])
    K, p = np.array([500.0, 500.0, 0.0, 0.0]), np.zeros(2)
    _, J_a, _ = reprojection.reprojection_error_so3xr3_left(R, t, X, p, K)
    _, J_b, _ = reprojection.reprojection_error_se3_left(R, t, X, p, K)
    assert J_a[0, 1] == -400.0 and J_b[0, 1] == -500.0
