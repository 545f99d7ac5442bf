"""The bundle adjustment of problems.py solved by scipy.optimize.least_squares with the
generated Jacobians.

least_squares works on a plain vector x and updates it by x ← x + Δx, so this example
uses the kernel whose Jacobian is taken for exactly that update:
reprojection_error_rotvec, which parametrises each camera by its rotation vector w
(R = Exp(w)) and translation t, J_pose = ∂e/∂[w; t] (notes eq 54). x = [w, t of each
free camera; every point X]. The start is problems.py's start, its rotations written
as rotation vectors.

Run: python3 examples/python/scipy_bundle_adjustment.py
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from problems import BundleAdjustment, BundleAdjustmentState, dense_jacobian, reprojection


class RotationVectorBundleAdjustment:
    """problems.BundleAdjustment over x = [w, t of the free cameras; points]."""

    def __init__(self, problem: BundleAdjustment):
        self.problem = problem
        self.free = [k for k in range(problem.n_cameras) if k not in problem.fixed_cameras]
        truth = problem.truth
        self.w_all = Rotation.from_matrix(truth.R).as_rotvec()   # fixed cameras keep theirs
        self.t_all = truth.t.copy()

    def vector(self, state: BundleAdjustmentState):
        w = Rotation.from_matrix(state.R[self.free]).as_rotvec()
        return np.concatenate([np.hstack([w, state.t[self.free]]).ravel(), state.X.ravel()])

    def state(self, x):
        p = self.problem
        n = 6 * len(self.free)
        w, t = self.w_all.copy(), self.t_all.copy()
        cameras = x[:n].reshape(-1, 6)
        w[self.free], t[self.free] = cameras[:, :3], cameras[:, 3:]
        return w, t, x[n:].reshape(p.n_points, 3)

    def _evaluate(self, x, jacobians):
        p = self.problem
        w, t, X = self.state(x)
        c, j = p.camera_of, p.point_of
        return reprojection.reprojection_error_rotvec(
            w[c], t[c], X[j], p.observed, p.intrinsics, with_J_pose=jacobians, with_J_point=jacobians)

    def residuals(self, x):
        return self._evaluate(x, False)[0].ravel()

    def jacobian(self, x):
        p = self.problem
        _, J_pose, J_point = self._evaluate(x, True)
        c, j = p.camera_of, p.point_of
        return dense_jacobian(len(c), 2, p.n_unknowns, [(p.camera_offset[c], J_pose),
                                                        (p.point_offset[j], J_point)])

    def as_state(self, x):
        w, t, X = self.state(x)
        return BundleAdjustmentState(Rotation.from_rotvec(w).as_matrix(), t, X)


def solve(problem=None, **options):
    problem = problem or BundleAdjustment()
    chart = RotationVectorBundleAdjustment(problem)
    x0 = chart.vector(problem.start)
    settings = dict(method="trf", x_scale="jac", ftol=1e-15, xtol=1e-15, gtol=1e-15)
    settings.update(options)
    result = least_squares(chart.residuals, x0, jac=chart.jacobian, **settings)
    return problem, chart, x0, result


def main():
    problem, chart, x0, result = solve()
    errors = ", ".join(f"{k} {v:.2e}" for k, v in problem.errors(chart.as_state(result.x)).items())
    initial = 0.5 * float(chart.residuals(x0) @ chart.residuals(x0))
    print(f"bundle adjustment, scipy least_squares (trf): "
          f"{result.nfev} residual and {result.njev} Jacobian evaluations, cost {initial:.6e} → "
          f"{result.cost:.3e} ({result.message}); error against ground truth: {errors}")


if __name__ == "__main__":
    main()
