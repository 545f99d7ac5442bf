"""Gauss-Newton and Levenberg-Marquardt as the notes' §2.3 describes them, on the
batched generated kernels, solving the bundle adjustment and the pose graph of
problems.py.

Each iteration linearises every residual at once (one batched kernel call gives all
residuals e and Jacobians J), forms the normal equations with Ω = I,
    H = JᵀJ,  b = Jᵀe,
and solves
    (GN, eq 29)  H·Δx = −b
    (LM, eq 31)  (H + λI)·Δx = −b.
Eq 30's x ← x + Δx becomes x ← x ⊞ Δx: the update must be exactly the retraction the
kernel's Jacobians are taken for (T ← Exp(Δξ)·T for reprojection_error_se3_left,
x ← x·Exp(Δξ) for relative_pose_error_se3_right), which each problem's `retract` does.
LM accepts a step only if it lowers the cost, then divides λ by 10; otherwise it rejects
it and multiplies λ by 10. With fused=True, either solver takes H and b from the fused
linearization kernels' blocks (docs/linearization.md), summed into place, and never forms J:
the same steps, to rounding.

Run: python3 examples/python/gauss_newton.py
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from problems import BundleAdjustment, PoseGraph


def cost(e):
    """½·Σ|e|², the cost Ceres reports (the notes' E of eq 21 is twice this)."""
    return 0.5 * float(e @ e)


@dataclass
class Result:
    state: object
    iterations: int
    initial_cost: float
    final_cost: float
    costs: list = field(default_factory=list)


def normal_equations(problem, x, fused):
    """(H, b, cost) at state x. fused=False: one batched call of the kernels for e and J,
    then H = JᵀJ, b = Jᵀe. fused=True: the fused linearization kernels' blocks summed into
    place (problem.normal_equations), J never formed: the same H, b and cost to rounding."""
    if fused:
        return problem.normal_equations(x)
    e, J = problem.residuals(x)
    return J.T @ J, J.T @ e, cost(e)


def gauss_newton(problem, max_iterations=50, step_tolerance=1e-12, fused=False):
    """GN (eq 29) from problem.start until the step is below step_tolerance; `fused`
    chooses where H and b come from (normal_equations)."""
    x = problem.start
    H, b, c = normal_equations(problem, x, fused)
    costs = [c]
    for iteration in range(1, max_iterations + 1):
        dx = np.linalg.solve(H, -b)
        x = problem.retract(x, dx)
        H, b, c = normal_equations(problem, x, fused)
        costs.append(c)
        if np.abs(dx).max() < step_tolerance:
            break
    return Result(x, iteration, costs[0], costs[-1], costs)


def levenberg_marquardt(problem, max_iterations=100, step_tolerance=1e-12, initial_lambda=1e-3,
                        fused=False):
    """LM (eq 31) from problem.start; λ starts at initial_lambda·max diag(H); `fused`
    chooses where H and b come from (normal_equations)."""
    x = problem.start
    H, b, c = normal_equations(problem, x, fused)
    costs = [c]
    lam = initial_lambda * H.diagonal().max()
    for iteration in range(1, max_iterations + 1):
        dx = np.linalg.solve(H + lam * np.eye(len(b)), -b)
        candidate = problem.retract(x, dx)
        H_new, b_new, c_new = normal_equations(problem, candidate, fused)
        if c_new < costs[-1]:                # accept: closer to Gauss-Newton
            x, H, b = candidate, H_new, b_new
            lam /= 10
            costs.append(c_new)
        else:                                # reject: closer to gradient descent
            lam *= 10
        if np.abs(dx).max() < step_tolerance:
            break
    return Result(x, iteration, costs[0], costs[-1], costs)


def report(name, problem, result):
    errors = ", ".join(f"{k} {v:.2e}" for k, v in problem.errors(result.state).items())
    start = ", ".join(f"{k} {v:.2e}" for k, v in problem.errors(problem.start).items())
    print(f"{name}: {result.iterations} iterations, cost {result.initial_cost:.6e} → "
          f"{result.final_cost:.3e}; error against ground truth: {errors} (start: {start})")


def main():
    for name, problem in (("bundle adjustment", BundleAdjustment()), ("pose graph", PoseGraph())):
        for solver, title in ((gauss_newton, "Gauss-Newton"), (levenberg_marquardt, "Levenberg-Marquardt")):
            report(f"{name}, {title}", problem, solver(problem))
            report(f"{name}, {title} (fused blocks)", problem, solver(problem, fused=True))


if __name__ == "__main__":
    main()
