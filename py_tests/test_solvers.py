"""The worked Python solvers of examples/python/ (notes §2.3) on problems with a known
answer: Gauss-Newton (eq 29), Levenberg-Marquardt (eq 31) and scipy's least_squares,
each from a perturbed start, must reach the ground truth. The Ceres solvers of
examples/ceres/ are ctest tests (slamjac_example_ceres_*).

The measurements are exact, so the minimum is the ground truth at cost 0: the
thresholds below are rounding-level (errors of 1e-15 measured, 1e-9 required) and far
from the start (errors 1e-2 to 1e-1). Gauss-Newton with the right Jacobians converges
quadratically (5 iterations measured); the last test shows the same solver with a
retraction that does not match the kernel's Jacobians does not converge in the same
number of iterations — so these tests see a wrong convention.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "python"
sys.path.insert(0, str(EXAMPLES))

import gauss_newton  # noqa: E402
import problems  # noqa: E402

TOLERANCE = 1e-9        # on every error against ground truth (m, rad)
COST_TOLERANCE = 1e-18  # ½Σ|e|² in px² (BA) or rad², m² (pose graph)

PROBLEMS = {"bundle_adjustment": problems.BundleAdjustment, "pose_graph": problems.PoseGraph}
SOLVERS = {"gauss_newton": gauss_newton.gauss_newton,
           "levenberg_marquardt": gauss_newton.levenberg_marquardt}


@pytest.mark.numpy_only
@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("name", PROBLEMS)
def test_solver_reaches_ground_truth_from_perturbed_start(name, solver):
    problem = PROBLEMS[name]()
    start = problem.errors(problem.start)
    assert min(start.values()) > 1e-2, f"the start is not perturbed: {start}"
    result = SOLVERS[solver](problem)
    errors = problem.errors(result.state)
    assert max(errors.values()) < TOLERANCE, errors
    assert result.final_cost < COST_TOLERANCE
    assert result.iterations <= 15
    assert all(b <= a for a, b in zip(result.costs, result.costs[1:])), result.costs


@pytest.mark.numpy_only
@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("name", PROBLEMS)
def test_solver_on_fused_blocks_takes_the_same_steps(name, solver):
    """H and b scattered from the fused linearization kernels' blocks equal JᵀJ and Jᵀe
    from the stacked J (to rounding: 1e-12 of the largest entry, as every entry is a sum
    of products of J's), and the solver on them reaches the ground truth in the same
    steps, through the same costs."""
    problem = PROBLEMS[name]()
    for state in (problem.start, problem.retract(problem.start, np.full(problem.n_unknowns, 1e-3))):
        e, J = problem.residuals(state)
        H, b, cost = problem.normal_equations(state)
        scale = np.abs(J).T @ np.abs(J)
        assert np.all(np.abs(H - J.T @ J) <= 1e-12 * scale + 1e-300)
        assert np.all(np.abs(b - J.T @ e) <= 1e-12 * (np.abs(J).T @ np.abs(e)) + 1e-300)
        assert cost == pytest.approx(0.5 * float(e @ e), rel=1e-13)
    reference = SOLVERS[solver](problem)
    fused = SOLVERS[solver](problem, fused=True)
    assert max(problem.errors(fused.state).values()) < TOLERANCE
    # the same steps until the cost reaches rounding level; after that, LM's accept/reject
    # compares costs of ~1e-30 that the two paths round differently (NumPy 1.24 accepts
    # one step more on the fused path)
    steps = [next(k for k, c in enumerate(r.costs) if c < COST_TOLERANCE) for r in (reference, fused)]
    assert steps[0] == steps[1], (reference.costs, fused.costs)
    assert np.allclose(fused.costs[:steps[0] + 1], reference.costs[:steps[0] + 1], rtol=1e-9,
                       atol=COST_TOLERANCE)
    if solver == "gauss_newton":
        assert fused.iterations == reference.iterations


def test_scipy_least_squares_with_generated_jacobians():
    import scipy_bundle_adjustment   # needs scipy: scripts/install.sh --test (the [test] extra)
    problem, chart, x0, result = scipy_bundle_adjustment.solve()
    assert result.success, result.message
    errors = problem.errors(chart.as_state(result.x))
    assert max(errors.values()) < TOLERANCE, errors
    assert result.cost < COST_TOLERANCE
    assert result.njev <= 20


@pytest.mark.numpy_only
def test_mismatched_retraction_does_not_converge():
    """The pose graph's J_i, J_j are for x ← x·Exp(δξ); updating by x ← Exp(δξ)·x instead
    makes Gauss-Newton diverge (cost 1.9 → 5e2 in 5 iterations, measured); the bundle
    adjustment's J_pose is for T ← Exp(δξ)·T, and T ← T·Exp(δξ) leaves it at cost 1.5e-4
    after 5 iterations (1e-25 with the right update)."""
    for problem, wrong in ((problems.PoseGraph(), problems.retract_se3_left),
                           (problems.BundleAdjustment(), problems.retract_se3_right)):
        right = gauss_newton.gauss_newton(problem)
        problem.retraction = wrong
        mismatched = gauss_newton.gauss_newton(problem, max_iterations=right.iterations)
        assert right.final_cost < COST_TOLERANCE
        assert mismatched.final_cost > 1e-8, type(problem).__name__


@pytest.mark.numpy_only
def test_examples_print_iterations_cost_and_error(capsys):
    gauss_newton.main()
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 8          # GN and LM, each on J and on the fused blocks; per problem
    for line in out:
        assert "iterations" in line and "cost" in line and "error against ground truth" in line
