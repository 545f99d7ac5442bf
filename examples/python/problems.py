"""The two synthetic problems the worked solvers solve, with their known answers.

Both are defined by closed formulas (no random numbers), and examples/ceres/problems.h
builds the very same problems in C++ — change one, change the other. The measurements
are exact, so the ground truth is the minimum (cost 0) and every solver must find it
from the perturbed start.

* Bundle adjustment: 5 cameras (world → camera poses T_k = (R_k, t_k)) observe 30
  points, e = p − π(R·X + t) with the reprojection_error_se3_left kernel. Cameras 0 and
  1 are held fixed (they fix the gauge: the frame and the scale). The start moves
  cameras 2–4 by T ← Exp(δ)·T — the kernel's own retraction — and every point.
* Pose graph: 8 poses on a circle, 8 odometry edges and 4 loop closures,
  e = Log(z⁻¹·x_i⁻¹·x_j) with the relative_pose_error_se3_right kernel; pose 0 fixed;
  the start moves the others by x ← x·Exp(δ), that kernel's retraction.

Tangent vectors are ξ = [ω; v] (rotation first), the kernels' convention.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# Run from a checkout: use its generated kernels (an installed slamjac_kernels otherwise).
_CHECKOUT_KERNELS = Path(__file__).resolve().parents[2] / "generated" / "python"
if _CHECKOUT_KERNELS.is_dir():
    sys.path.insert(0, str(_CHECKOUT_KERNELS))

from slamjac_kernels import relative_pose, reprojection  # noqa: E402


# --- SO(3), SE(3): what the retractions need ---------------------------------------------

def hat(w):
    """[w]×, batched: (..., 3) → (..., 3, 3)."""
    w = np.asarray(w, dtype=float)
    z = np.zeros(w.shape[:-1])
    return np.stack([np.stack([z, -w[..., 2], w[..., 1]], -1),
                     np.stack([w[..., 2], z, -w[..., 0]], -1),
                     np.stack([-w[..., 1], w[..., 0], z], -1)], -2)


def so3_exp_and_left_jacobian(w):
    """R = Exp(w) (Rodrigues) and J_l(w) = Σ [w]×ᵏ/(k+1)!, batched. Below θ = 1e-4 the
    coefficients use their Taylor series (error < θ⁴/120, below double rounding)."""
    w = np.asarray(w, dtype=float)
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    small = theta < 1e-4
    th = np.where(small, 1.0, theta)
    t2 = theta * theta
    a = np.where(small, 1 - t2 / 6, np.sin(th) / th)                 # sin θ/θ
    b = np.where(small, 0.5 - t2 / 24, (1 - np.cos(th)) / th**2)     # (1 − cos θ)/θ²
    c = np.where(small, 1 / 6 - t2 / 120, (th - np.sin(th)) / th**3)  # (θ − sin θ)/θ³
    W = hat(w)
    W2 = W @ W
    eye = np.eye(3)
    return eye + a * W + b * W2, eye + b * W + c * W2


def se3_exp(xi):
    """Exp(ξ) for ξ = [ω; v]: (R, t) = (Exp(ω), J_l(ω)·v), batched."""
    xi = np.asarray(xi, dtype=float)
    R, J = so3_exp_and_left_jacobian(xi[..., :3])
    return R, np.einsum("...ij,...j->...i", J, xi[..., 3:])


def retract_se3_left(R, t, xi):
    """T ← Exp(ξ)·T: (R, t) ← (R_δ·R, R_δ·t + t_δ)."""
    Rd, td = se3_exp(xi)
    return Rd @ R, np.einsum("...ij,...j->...i", Rd, t) + td


def retract_se3_right(R, t, xi):
    """T ← T·Exp(ξ): (R, t) ← (R·R_δ, R·t_δ + t)."""
    Rd, td = se3_exp(xi)
    return R @ Rd, np.einsum("...ij,...j->...i", R, td) + t


def rotation_angle(R):
    """The angle of each rotation R (..., 3, 3), robust near 0 and π."""
    sin = np.linalg.norm(np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                                   R[..., 1, 0] - R[..., 0, 1]], -1), axis=-1) / 2
    cos = (np.trace(R, axis1=-2, axis2=-1) - 1) / 2
    return np.arctan2(sin, cos)


# --- assembling one dense Jacobian from per-residual blocks ------------------------------

def dense_jacobian(n_residuals, residual_dim, n_columns, blocks):
    """J (n_residuals·residual_dim, n_columns) from [(column_offsets (n_residuals,),
    J_block (n_residuals, residual_dim, d))]; an offset of −1 is a fixed block (no
    columns)."""
    J = np.zeros((n_residuals * residual_dim, n_columns))
    rows = np.arange(n_residuals * residual_dim).reshape(n_residuals, residual_dim)
    for offsets, block in blocks:
        free = offsets >= 0
        d = block.shape[-1]
        cols = offsets[free, None] + np.arange(d)
        J[rows[free][:, :, None], cols[:, None, :]] = block[free]
    return J


def scatter_normal_equations(n_columns, H_blocks, g_blocks):
    """H (n_columns, n_columns) and b (n_columns,) summed from per-residual blocks (a
    fused linearization kernel's outputs): H_blocks [(offsets_a (N,), offsets_b (N,),
    H_ab (N, d_a, d_b))] for its pairs a ≤ b — H_ab goes to rows a, columns b and, for
    a ≠ b, its transpose to rows b, columns a —, g_blocks [(offsets (N,), g (N, d))]. An
    offset of −1 is a fixed block (no rows or columns): its pairs are skipped."""
    H = np.zeros((n_columns, n_columns))
    b = np.zeros(n_columns)
    for oa, ob, block in H_blocks:
        free = (oa >= 0) & (ob >= 0)
        rows = oa[free, None] + np.arange(block.shape[1])
        cols = ob[free, None] + np.arange(block.shape[2])
        np.add.at(H, (rows[:, :, None], cols[:, None, :]), block[free])
        off = free & (oa != ob)     # an off-diagonal block of H: its mirror too
        if np.any(off):
            rows = oa[off, None] + np.arange(block.shape[1])
            cols = ob[off, None] + np.arange(block.shape[2])
            np.add.at(H, (cols[:, :, None], rows[:, None, :]), np.swapaxes(block[off], 1, 2))
    for offsets, g in g_blocks:
        free = offsets >= 0
        np.add.at(b, offsets[free, None] + np.arange(g.shape[1]), g[free])
    return H, b


def block_offsets(n, fixed, size):
    """Column offset of each of n blocks of `size` columns; −1 for the fixed ones."""
    offsets = np.full(n, -1)
    free = [k for k in range(n) if k not in fixed]
    offsets[free] = np.arange(len(free)) * size
    return offsets


# --- bundle adjustment -------------------------------------------------------------------

@dataclass
class BundleAdjustmentState:
    R: np.ndarray   # (cameras, 3, 3), world → camera
    t: np.ndarray   # (cameras, 3)
    X: np.ndarray   # (points, 3), world


class BundleAdjustment:
    """See the module docstring. Unknowns: [δξ of each free camera (6), δX of each point
    (3)], in that order; the update is T ← Exp(δξ)·T, X ← X + δX."""

    n_cameras, n_points = 5, 30
    fixed_cameras = (0, 1)
    retraction = staticmethod(retract_se3_left)   # the one J_pose is taken for
    intrinsics = np.array([520.0, 500.0, 320.0, 240.0])   # fx, fy, cx, cy

    def __init__(self):
        k = np.arange(self.n_cameras, dtype=float)
        j = np.arange(self.n_points, dtype=float)
        omega = np.stack([0.1 * np.sin(1.1 * k + 0.2), 0.1 * np.cos(0.9 * k + 0.5),
                          0.05 * np.sin(1.7 * k)], -1)
        R, _ = so3_exp_and_left_jacobian(omega)
        t = np.stack([0.8 * (k - 2), 0.2 * np.sin(k), 0.3 * np.cos(k)], -1)
        X = np.stack([1.6 * np.sin(0.7 * j + 0.3), 1.2 * np.cos(1.3 * j + 0.1),
                      5.0 + np.sin(0.4 * j + 1.1)], -1)
        self.truth = BundleAdjustmentState(R, t, X)
        # every camera sees every point
        self.camera_of = np.repeat(np.arange(self.n_cameras), self.n_points)
        self.point_of = np.tile(np.arange(self.n_points), self.n_cameras)
        Xc = np.einsum("nij,nj->ni", R[self.camera_of], X[self.point_of]) + t[self.camera_of]
        k4 = self.intrinsics
        self.observed = np.stack([k4[0] * Xc[:, 0] / Xc[:, 2] + k4[2],
                                  k4[1] * Xc[:, 1] / Xc[:, 2] + k4[3]], -1)
        # the perturbed start
        delta = np.stack([0.03 * np.sin(k), 0.03 * np.cos(k), 0.02 * np.sin(2 * k),
                          0.1 * np.cos(3 * k), 0.1 * np.sin(3 * k), 0.05 * np.cos(k)], -1)
        delta[list(self.fixed_cameras)] = 0.0
        R0, t0 = retract_se3_left(R, t, delta)
        X0 = X + 0.2 * np.stack([np.sin(2.3 * j), np.cos(1.9 * j), np.sin(0.6 * j + 0.4)], -1)
        self.start = BundleAdjustmentState(R0, t0, X0)
        self.camera_offset = block_offsets(self.n_cameras, self.fixed_cameras, 6)
        self.n_free_cameras = self.n_cameras - len(self.fixed_cameras)
        self.point_offset = 6 * self.n_free_cameras + 3 * np.arange(self.n_points)
        self.n_unknowns = 6 * self.n_free_cameras + 3 * self.n_points

    def residuals(self, s, jacobians=True):
        """e stacked (2·observations,) and, if asked, the dense Jacobian."""
        c, j = self.camera_of, self.point_of
        e, J_pose, J_point = reprojection.reprojection_error_se3_left(
            s.R[c], s.t[c], s.X[j], self.observed, self.intrinsics,
            with_J_pose=jacobians, with_J_point=jacobians)
        if not jacobians:
            return e.ravel(), None
        J = dense_jacobian(len(c), 2, self.n_unknowns, [(self.camera_offset[c], J_pose),
                                                        (self.point_offset[j], J_point)])
        return e.ravel(), J

    def normal_equations(self, s):
        """(H, b, cost): JᵀJ, Jᵀe and ½|e|² from the fused linearization kernel's blocks,
        scattered (J is never formed)."""
        c, j = self.camera_of, self.point_of
        _, cost, H_pp, H_pl, H_ll, g_p, g_l = reprojection.reprojection_error_se3_left_linearization(
            s.R[c], s.t[c], s.X[j], self.observed, self.intrinsics)
        oc, op = self.camera_offset[c], self.point_offset[j]
        H, b = scatter_normal_equations(self.n_unknowns, [(oc, oc, H_pp), (oc, op, H_pl), (op, op, H_ll)],
                                        [(oc, g_p), (op, g_l)])
        return H, b, float(cost.sum())

    def retract(self, s, delta):
        xi = np.zeros((self.n_cameras, 6))
        free = self.camera_offset >= 0
        xi[free] = delta[:6 * self.n_free_cameras].reshape(-1, 6)
        R, t = self.retraction(s.R, s.t, xi)
        return BundleAdjustmentState(R, t, s.X + delta[6 * self.n_free_cameras:].reshape(-1, 3))

    def errors(self, s):
        """Largest error against the ground truth: camera rotation (rad), camera
        centre (m), point (m)."""
        g = self.truth
        rotation = rotation_angle(np.swapaxes(g.R, -1, -2) @ s.R).max()
        centre = lambda R, t: -np.einsum("nji,nj->ni", R, t)   # noqa: E731  (−Rᵀt)
        position = np.linalg.norm(centre(s.R, s.t) - centre(g.R, g.t), axis=1).max()
        point = np.linalg.norm(s.X - g.X, axis=1).max()
        return {"rotation": rotation, "camera_centre": position, "point": point}


# --- pose graph --------------------------------------------------------------------------

@dataclass
class PoseGraphState:
    R: np.ndarray   # (poses, 3, 3)
    t: np.ndarray   # (poses, 3)


class PoseGraph:
    """See the module docstring. Unknowns: δξ of each free pose (6), update x ← x·Exp(δξ)."""

    n_poses = 8
    fixed_poses = (0,)
    retraction = staticmethod(retract_se3_right)  # the one J_i, J_j are taken for
    edges = np.array([(k, (k + 1) % 8) for k in range(8)] + [(0, 3), (2, 5), (4, 7), (1, 6)])

    def __init__(self):
        k = np.arange(self.n_poses, dtype=float)
        a = 2 * np.pi * k / self.n_poses
        R, _ = so3_exp_and_left_jacobian(np.stack([0.1 * np.sin(k), 0.1 * np.cos(k), a], -1))
        t = np.stack([3 * np.cos(a), 3 * np.sin(a), 0.3 * np.sin(2 * k)], -1)
        self.truth = PoseGraphState(R, t)
        i, j = self.edges[:, 0], self.edges[:, 1]
        # z_ij = x_i⁻¹·x_j, exact
        self.R_ij = np.swapaxes(R[i], -1, -2) @ R[j]
        self.t_ij = np.einsum("nji,nj->ni", R[i], t[j] - t[i])
        delta = np.stack([0.1 * np.sin(2 * k + 1), 0.1 * np.cos(3 * k), 0.1 * np.sin(k + 2),
                          0.3 * np.cos(2 * k), 0.3 * np.sin(k + 1), 0.2 * np.cos(k + 3)], -1)
        delta[list(self.fixed_poses)] = 0.0
        self.start = PoseGraphState(*retract_se3_right(R, t, delta))
        self.offset = block_offsets(self.n_poses, self.fixed_poses, 6)
        self.n_unknowns = 6 * (self.n_poses - len(self.fixed_poses))

    def residuals(self, s, jacobians=True):
        i, j = self.edges[:, 0], self.edges[:, 1]
        e, J_i, J_j = relative_pose.relative_pose_error_se3_right(
            s.R[i], s.t[i], s.R[j], s.t[j], self.R_ij, self.t_ij,
            with_J_i=jacobians, with_J_j=jacobians)
        if not jacobians:
            return e.ravel(), None
        return e.ravel(), dense_jacobian(len(i), 6, self.n_unknowns,
                                         [(self.offset[i], J_i), (self.offset[j], J_j)])

    def normal_equations(self, s):
        """(H, b, cost): JᵀJ, Jᵀe and ½|e|² from the fused linearization kernel's blocks,
        scattered (J is never formed)."""
        i, j = self.edges[:, 0], self.edges[:, 1]
        _, cost, H_ii, H_ij, H_jj, g_i, g_j = relative_pose.relative_pose_error_se3_right_linearization(
            s.R[i], s.t[i], s.R[j], s.t[j], self.R_ij, self.t_ij)
        oi, oj = self.offset[i], self.offset[j]
        H, b = scatter_normal_equations(self.n_unknowns, [(oi, oi, H_ii), (oi, oj, H_ij), (oj, oj, H_jj)],
                                        [(oi, g_i), (oj, g_j)])
        return H, b, float(cost.sum())

    def retract(self, s, delta):
        xi = np.zeros((self.n_poses, 6))
        xi[self.offset >= 0] = delta.reshape(-1, 6)
        return PoseGraphState(*self.retraction(s.R, s.t, xi))

    def errors(self, s):
        """Largest error against the ground truth: rotation (rad), position (m)."""
        g = self.truth
        return {"rotation": rotation_angle(np.swapaxes(g.R, -1, -2) @ s.R).max(),
                "position": np.linalg.norm(s.t - g.t, axis=1).max()}


def initial_costs():
    """½Σ|e|² at the start of each problem (examples/ceres prints the same numbers)."""
    costs = {}
    for name, problem in (("bundle adjustment", BundleAdjustment()), ("pose graph", PoseGraph())):
        e, _ = problem.residuals(problem.start, jacobians=False)
        costs[name] = 0.5 * float(e @ e)
    return costs


if __name__ == "__main__":
    for name, value in initial_costs().items():
        print(f"{name}, initial cost {value:.17g}")
