"""Gauss-Newton point-to-plane ICP with the generated lidar kernels (NumPy only).

    python gn_icp.py generated/python

A synthetic scan: 8 map planes nᵢᵀx = dᵢ, 25 points on each, seen from a known pose
(R_true, t_true). Starting from the identity, each step solves (JᵀJ)·δξ = −Jᵀr with the
kernel's J_pose and applies δξ the way that kernel's Jacobian is defined (left:
T ← Exp(δξ)·T, right: T ← T·Exp(δξ)). Prints the pose error per step; exit 0 when both
kernels converge to the known pose (rotation and translation errors below 1e-10).
"""

import sys

import numpy as np

sys.path.insert(0, sys.argv[1] if len(sys.argv) > 1 else "generated/python")
from slamjac_kernels import lidar  # noqa: E402


def hat(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def so3_exp(w):
    th = np.linalg.norm(w)
    K = hat(w)
    if th < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + np.sin(th) / th * K + (1 - np.cos(th)) / th**2 * K @ K


def so3_left_jacobian(w):
    th = np.linalg.norm(w)
    K = hat(w)
    if th < 1e-8:
        return np.eye(3) + 0.5 * K
    return np.eye(3) + (1 - np.cos(th)) / th**2 * K + (th - np.sin(th)) / th**3 * K @ K


def se3_exp(xi):
    return so3_exp(xi[:3]), so3_left_jacobian(xi[:3]) @ xi[3:]


def scan(rng):
    """(points in the scan frame, plane normals, offsets, R_true, t_true)."""
    R_true, t_true = so3_exp(np.array([0.2, -0.3, 0.25])), np.array([0.5, -0.4, 0.3])
    normals = rng.normal(size=(8, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    offsets = rng.uniform(2.0, 6.0, size=8)
    n, d, p = [], [], []
    for normal, offset in zip(normals, offsets):
        # points q on the plane nᵀq = d in the map frame, seen from the true pose
        basis = np.linalg.svd(normal[None, :])[2][1:]
        q = normal * offset + rng.uniform(-3, 3, size=(25, 2)) @ basis
        p.append((q - t_true) @ R_true)                 # R_trueᵀ·(q − t_true), row-wise
        n.append(np.repeat(normal[None], 25, axis=0))
        d.append(np.full(25, offset))
    return np.concatenate(p), np.concatenate(n), np.concatenate(d), R_true, t_true


def solve(kernel, side, p, n, d, R_true, t_true, steps=15):
    R, t = np.eye(3), np.zeros(3)
    for k in range(steps):
        r, J = kernel(R, t, p, n, d)                    # r (N, 1), J (N, 1, 6)
        J = J[:, 0, :]
        delta = np.linalg.solve(J.T @ J, -J.T @ r[:, 0])
        E, v = se3_exp(delta)
        R, t = (E @ R, E @ t + v) if side == "left" else (R @ E, t + R @ v)
        rot_err = np.linalg.norm(R - R_true)
        trans_err = np.linalg.norm(t - t_true)
        print(f"{side:5s} step {k + 1:2d}: |r| = {np.linalg.norm(r):.3e}  "
              f"|R - R_true| = {rot_err:.3e}  |t - t_true| = {trans_err:.3e}")
        if rot_err < 1e-10 and trans_err < 1e-10:
            return True
    return False


def main():
    data = scan(np.random.default_rng(7))
    ok = [solve(lidar.point_to_plane_se3_left, "left", *data),
          solve(lidar.point_to_plane_se3_right, "right", *data)]
    print("converged to the known pose" if all(ok) else "DID NOT CONVERGE")
    return 0 if all(ok) else 1


if __name__ == "__main__":
    sys.exit(main())
