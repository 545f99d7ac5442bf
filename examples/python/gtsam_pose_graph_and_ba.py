"""A pose graph and a small bundle adjustment solved by GTSAM twice: once with GTSAM's own
factors, once with slamjac kernels wrapped as gtsam.CustomFactor (gtsam_factors.py).

Both problems are synthetic with a known ground truth, noisy measurements and a noisy
start, built from a fixed seed:

* pose graph: 10 poses on a helix, 10 odometry edges around the loop and 3 chords,
  measurement noise 0.02 rad / 0.05 m, a prior on pose 0; the start moves every other
  pose by P ← P·Exp(δ), |δω| ~ 0.1 rad, |δv| ~ 0.3 m per axis.
* bundle adjustment: 6 cameras on a ring looking at 25 points, 1 px pixel noise,
  Cal3_S2(500, 480, 0, 320, 240); priors on camera 0 and point 0 fix the gauge (frame
  and scale); the start moves cameras by ~0.05 rad / 0.2 m and points by ~0.2 m.

Run: python3 examples/python/gtsam_pose_graph_and_ba.py
It prints, per problem and optimiser, the iterations and final error of each factor
flavour and how far the custom optimum lies from GTSAM's.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

import gtsam_factors

X = gtsam.symbol_shorthand.X   # poses
L = gtsam.symbol_shorthand.L   # points


def random_pose(rng, rotation, translation):
    """Exp(δ) with δ ~ N(0, diag(rotation², translation²)) per axis."""
    return gtsam.Pose3.Expmap(np.concatenate([rng.normal(0, rotation, 3),
                                              rng.normal(0, translation, 3)]))


# --- pose graph --------------------------------------------------------------------------

@dataclass
class PoseGraph:
    truth: gtsam.Values
    initial: gtsam.Values
    edges: list           # (i, j, measured Pose3 of P_i⁻¹·P_j)
    noise: object         # per-edge noise model
    prior_noise: object


def pose_graph(seed=1, n=10, rotation_sigma=0.02, translation_sigma=0.05):
    rng = np.random.default_rng(seed)
    truth, initial = gtsam.Values(), gtsam.Values()
    for k in range(n):
        a = 2 * np.pi * k / n
        R = gtsam.Rot3.Ypr(a + np.pi / 2, 0.1 * np.sin(a), 0.1 * np.cos(2 * a))
        P = gtsam.Pose3(R, np.array([5 * np.cos(a), 5 * np.sin(a), 0.3 * k]))
        truth.insert(X(k), P)
        initial.insert(X(k), P if k == 0 else P.compose(random_pose(rng, 0.1, 0.3)))
    pairs = [(k, (k + 1) % n) for k in range(n)] + [(0, n // 2), (2, 7), (3, 8)]
    edges = []
    for i, j in pairs:
        z = truth.atPose3(X(i)).between(truth.atPose3(X(j)))
        edges.append((i, j, z.compose(random_pose(rng, rotation_sigma, translation_sigma))))
    sigmas = np.array([rotation_sigma] * 3 + [translation_sigma] * 3)
    return PoseGraph(truth, initial, edges, gtsam.noiseModel.Diagonal.Sigmas(sigmas),
                     gtsam.noiseModel.Diagonal.Sigmas(np.full(6, 1e-4)))


def pose_graph_factors(problem, between):
    """The graph with the prior and `between(key_i, key_j, z, noise)` for each edge;
    between = gtsam.BetweenFactorPose3 or a gtsam_factors.between_factor_*."""
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.PriorFactorPose3(X(0), problem.truth.atPose3(X(0)), problem.prior_noise))
    for i, j, z in problem.edges:
        graph.add(between(X(i), X(j), z, problem.noise))
    return graph


# --- bundle adjustment -------------------------------------------------------------------

@dataclass
class BundleAdjustment:
    truth: gtsam.Values
    initial: gtsam.Values
    observations: list    # (camera k, point j, measured pixel (2,))
    K: gtsam.Cal3_S2
    noise: object
    n_cameras: int
    n_points: int


def bundle_adjustment(seed=2, n_cameras=6, n_points=25, pixel_sigma=1.0):
    rng = np.random.default_rng(seed)
    K = gtsam.Cal3_S2(500.0, 480.0, 0.0, 320.0, 240.0)
    truth, initial = gtsam.Values(), gtsam.Values()
    points = rng.uniform(-1.5, 1.5, (n_points, 3))
    for j, point in enumerate(points):
        truth.insert(L(j), point)
        initial.insert(L(j), point if j == 0 else point + rng.normal(0, 0.2, 3))
    observations = []
    for k in range(n_cameras):
        a = 2 * np.pi * k / n_cameras
        eye = np.array([8 * np.cos(a), 8 * np.sin(a), 1.0 + 0.5 * np.sin(3 * a)])
        camera = gtsam.PinholeCameraCal3_S2.Lookat(eye, np.zeros(3), np.array([0, 0, 1.0]), K)
        P = camera.pose()
        truth.insert(X(k), P)
        initial.insert(X(k), P if k == 0 else P.compose(random_pose(rng, 0.05, 0.2)))
        for j, point in enumerate(points):
            observations.append((k, j, camera.project(point) + rng.normal(0, pixel_sigma, 2)))
    return BundleAdjustment(truth, initial, observations, K,
                            gtsam.noiseModel.Isotropic.Sigma(2, pixel_sigma), n_cameras, n_points)


def bundle_adjustment_factors(problem, projection):
    """The graph with the gauge priors and `projection(measured, noise, pose_key,
    point_key, K)` per observation (GenericProjectionFactorCal3_S2's argument order)."""
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.PriorFactorPose3(X(0), problem.truth.atPose3(X(0)),
                                     gtsam.noiseModel.Isotropic.Sigma(6, 1e-4)))
    graph.add(gtsam.PriorFactorPoint3(L(0), problem.truth.atPoint3(L(0)),
                                      gtsam.noiseModel.Isotropic.Sigma(3, 1e-4)))
    for k, j, p in problem.observations:
        graph.add(projection(p, problem.noise, X(k), L(j), problem.K))
    return graph


def slamjac_projection(kernel="se3_left"):
    """gtsam_factors.projection_factor in GenericProjectionFactorCal3_S2's argument order."""
    def make(measured, noise, pose_key, point_key, K):
        return gtsam_factors.projection_factor(pose_key, point_key, measured, K, noise, kernel)
    return make


# --- solving -----------------------------------------------------------------------------

@dataclass
class Solution:
    values: gtsam.Values
    iterations: int
    error: float          # ½Σ|whitened r|² at the result


def solve(graph, initial, optimizer="levenberg_marquardt"):
    """Optimise with fixed parameters: the stopping rule is a relative error decrease
    below 1e-10 (or an absolute one below 1e-12), at most 50 iterations."""
    if optimizer == "levenberg_marquardt":
        params = gtsam.LevenbergMarquardtParams()
        make = gtsam.LevenbergMarquardtOptimizer
    elif optimizer == "gauss_newton":
        params = gtsam.GaussNewtonParams()
        make = gtsam.GaussNewtonOptimizer
    else:
        raise ValueError(f"solve: unknown optimizer {optimizer!r}")
    params.setRelativeErrorTol(1e-10)
    params.setAbsoluteErrorTol(1e-12)
    params.setMaxIterations(50)
    run = make(graph, initial, params)
    values = run.optimize()
    return Solution(values, run.iterations(), graph.error(values))


def largest_difference(a, b, keys):
    """max over keys of |a ⊖ b|: the tangent norm for poses, the distance for points."""
    worst = 0.0
    for key in keys:
        if gtsam.Symbol(key).chr() == ord("x"):
            d = a.atPose3(key).localCoordinates(b.atPose3(key))
        else:
            d = a.atPoint3(key) - b.atPoint3(key)
        worst = max(worst, float(np.linalg.norm(d)))
    return worst


def main():
    pg = pose_graph()
    ba = bundle_adjustment()
    cases = [
        ("pose graph", pg, pose_graph_factors, gtsam.BetweenFactorPose3,
         [("RelativePoseErrorSe3Right", gtsam_factors.between_factor_se3_right),
          ("RelativePoseErrorSe3Left", gtsam_factors.between_factor_se3_left)]),
        ("bundle adjustment", ba, bundle_adjustment_factors, gtsam.GenericProjectionFactorCal3_S2,
         [("ReprojectionErrorSe3Left", slamjac_projection("se3_left")),
          ("ReprojectionErrorSo3xR3Left", slamjac_projection("so3xr3_left"))]),
    ]
    for title, problem, factors, builtin, customs in cases:
        keys = list(problem.truth.keys())
        for optimizer in ("levenberg_marquardt", "gauss_newton"):
            reference = solve(factors(problem, builtin), problem.initial, optimizer)
            print(f"{title}, {optimizer}: GTSAM's {builtin.__name__}: "
                  f"{reference.iterations} iterations, error {reference.error:.12g}")
            for name, custom in customs:
                mine = solve(factors(problem, custom), problem.initial, optimizer)
                print(f"  CustomFactor({name}): {mine.iterations} iterations, error "
                      f"{mine.error:.12g}, optimum differs by "
                      f"{largest_difference(mine.values, reference.values, keys):.2e}")


if __name__ == "__main__":
    main()
