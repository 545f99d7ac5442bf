// The bundle adjustment and pose graph of examples/python/problems.py, built by the same
// closed formulas (change one, change the other): exact measurements, so the ground truth
// is the minimum (cost 0), and a perturbed start. See that file for the description.
#pragma once

#include <array>
#include <cmath>
#include <vector>

#include "se3_manifold.h"

namespace slamjac_examples {

inline Pose Compose(const Pose& a, const Pose& b) { return {a.R * b.R, a.R * b.t + a.t}; }
inline Pose Inverse(const Pose& a) { return {a.R.transpose(), -(a.R.transpose() * a.t)}; }

// Exp(ξ) for ξ = [ω; v].
inline Pose Se3Exp(const Eigen::Matrix<double, 6, 1>& xi) {
  const So3Exp exp(xi.head<3>());
  return {exp.R, exp.J_left * xi.tail<3>()};
}

inline double RotationAngle(const Matrix3& R) {   // robust near 0 and π
  const Vector3 s(R(2, 1) - R(1, 2), R(0, 2) - R(2, 0), R(1, 0) - R(0, 1));
  return std::atan2(s.norm() / 2, (R.trace() - 1) / 2);
}

struct Observation {
  int camera, point;
  Eigen::Vector2d pixel;
};

struct BundleAdjustment {
  static constexpr int kCameras = 5, kPoints = 30;
  static constexpr std::array<int, 2> kFixedCameras{0, 1};
  const Eigen::Vector4d intrinsics{520.0, 500.0, 320.0, 240.0};   // fx, fy, cx, cy
  std::vector<Pose> true_cameras, start_cameras;                  // world → camera
  std::vector<Vector3> true_points, start_points;
  std::vector<Observation> observations;

  static bool Fixed(int k) { return k == kFixedCameras[0] || k == kFixedCameras[1]; }

  BundleAdjustment() {
    for (int k = 0; k < kCameras; ++k) {
      const Vector3 omega(0.1 * std::sin(1.1 * k + 0.2), 0.1 * std::cos(0.9 * k + 0.5), 0.05 * std::sin(1.7 * k));
      true_cameras.push_back({So3Exp(omega).R, Vector3(0.8 * (k - 2), 0.2 * std::sin(k), 0.3 * std::cos(k))});
      Eigen::Matrix<double, 6, 1> delta;
      delta << 0.03 * std::sin(k), 0.03 * std::cos(k), 0.02 * std::sin(2 * k),
               0.1 * std::cos(3 * k), 0.1 * std::sin(3 * k), 0.05 * std::cos(k);
      start_cameras.push_back(Fixed(k) ? true_cameras[k] : Compose(Se3Exp(delta), true_cameras[k]));
    }
    for (int j = 0; j < kPoints; ++j) {
      true_points.emplace_back(1.6 * std::sin(0.7 * j + 0.3), 1.2 * std::cos(1.3 * j + 0.1),
                               5.0 + std::sin(0.4 * j + 1.1));
      start_points.push_back(true_points[j] + 0.2 * Vector3(std::sin(2.3 * j), std::cos(1.9 * j),
                                                            std::sin(0.6 * j + 0.4)));
    }
    for (int k = 0; k < kCameras; ++k) {   // every camera sees every point
      for (int j = 0; j < kPoints; ++j) {
        const Vector3 Xc = true_cameras[k].R * true_points[j] + true_cameras[k].t;
        observations.push_back({k, j, Eigen::Vector2d(intrinsics(0) * Xc.x() / Xc.z() + intrinsics(2),
                                                      intrinsics(1) * Xc.y() / Xc.z() + intrinsics(3))});
      }
    }
  }
};

struct PoseGraph {
  static constexpr int kPoses = 8;
  std::vector<Pose> true_poses, start_poses;
  std::vector<std::array<int, 2>> edges;
  std::vector<Pose> measurements;   // z_ij = x_i⁻¹·x_j

  PoseGraph() {
    for (int k = 0; k < kPoses; ++k) {
      const double a = 2 * M_PI * k / kPoses;
      true_poses.push_back({So3Exp(Vector3(0.1 * std::sin(k), 0.1 * std::cos(k), a)).R,
                            Vector3(3 * std::cos(a), 3 * std::sin(a), 0.3 * std::sin(2 * k))});
      Eigen::Matrix<double, 6, 1> delta;
      delta << 0.1 * std::sin(2 * k + 1), 0.1 * std::cos(3 * k), 0.1 * std::sin(k + 2),
               0.3 * std::cos(2 * k), 0.3 * std::sin(k + 1), 0.2 * std::cos(k + 3);
      start_poses.push_back(k == 0 ? true_poses[k] : Compose(true_poses[k], Se3Exp(delta)));
    }
    for (int k = 0; k < kPoses; ++k) edges.push_back({k, (k + 1) % kPoses});
    for (auto e : {std::array<int, 2>{0, 3}, {2, 5}, {4, 7}, {1, 6}}) edges.push_back(e);
    for (const auto& e : edges) measurements.push_back(Compose(Inverse(true_poses[e[0]]), true_poses[e[1]]));
  }
};

}  // namespace slamjac_examples
