// Bundle adjustment with Ceres and the generated reprojection kernel.
//
// Cost: ReprojectionErrorSe3Left as an analytic ceres::SizedCostFunction<2, 7, 3> (pose
// stored as [q; t], point X). Its J_pose is for T ← Exp(δξ)·T, so each camera gets the
// Se3Manifold<Side::kLeft> that applies exactly that update. The same problem is solved
// a second time with ceres::NumericDiffCostFunction (central differences of the
// kernel's residual w.r.t. the stored numbers) and the same manifold.
//
// Checks (exit status 1 if any fails): the start is perturbed; at the start, the
// Jacobian Ceres assembles from the analytic cost matches the numeric one (relative 1e-6:
// central differences with Ceres's relative step 1e-6 err by O(h²) ≈ 1e-8 here, measured
// 1.6e-8, while one wrong entry or a wrong retraction is off by O(1));
// both runs converge to the ground truth (errors < 1e-9, cost < 1e-18: the data are exact).
#include <slamjac/reprojection/reprojection_error_se3_left.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <string>
#include <vector>

#include "problems.h"
#include "solve_report.h"

namespace {

using namespace slamjac_examples;
using LeftSe3 = Se3Manifold<Side::kLeft>;

class ReprojectionCost final : public ceres::SizedCostFunction<2, 7, 3> {
 public:
  ReprojectionCost(const Eigen::Vector2d& pixel, const Eigen::Vector4d& intrinsics)
      : pixel_(pixel), intrinsics_(intrinsics) {}

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const Pose pose = PoseFromAmbient(parameters[0]);
    const Vector3 X(parameters[1][0], parameters[1][1], parameters[1][2]);
    const bool want_pose = jacobians != nullptr && jacobians[0] != nullptr;
    const bool want_point = jacobians != nullptr && jacobians[1] != nullptr;
    Eigen::Matrix<double, 2, 6> J_pose;
    Eigen::Matrix<double, 2, 3> J_point;
    Eigen::Map<Eigen::Vector2d> out(residuals); out = slamjac::ReprojectionErrorSe3Left<double>(
        pose.R, pose.t, X, pixel_, intrinsics_, want_pose ? &J_pose : nullptr,
        want_point ? &J_point : nullptr);
    if (want_pose) LeftSe3::AmbientJacobian<2>(J_pose, parameters[0], jacobians[0]);
    if (want_point) { Eigen::Map<Eigen::Matrix<double, 2, 3, Eigen::RowMajor>> out(jacobians[1]); out = J_point; }
    return true;
  }

 private:
  Eigen::Vector2d pixel_;
  Eigen::Vector4d intrinsics_;
};

struct ReprojectionResidual {   // the residual alone, for NumericDiffCostFunction
  Eigen::Vector2d pixel;
  Eigen::Vector4d intrinsics;
  bool operator()(const double* pose_x, const double* point, double* residual) const {
    const Pose pose = PoseFromAmbient(pose_x);
    Eigen::Map<Eigen::Vector2d> out(residual); out = slamjac::ReprojectionErrorSe3Left<double>(
        pose.R, pose.t, Vector3(point[0], point[1], point[2]), pixel, intrinsics);
    return true;
  }
};

struct Errors {
  double rotation = 0, camera_centre = 0, point = 0;
  double Max() const { return std::max({rotation, camera_centre, point}); }
  std::string Text() const {
    char line[160];
    std::snprintf(line, sizeof line, "rotation %.2e, camera_centre %.2e, point %.2e", rotation,
                  camera_centre, point);
    return line;
  }
};

Errors ErrorsAgainstTruth(const BundleAdjustment& ba, const std::vector<Pose>& cameras,
                          const std::vector<Vector3>& points) {
  Errors e;
  for (int k = 0; k < BundleAdjustment::kCameras; ++k) {
    const Pose& g = ba.true_cameras[k];
    e.rotation = std::max(e.rotation, RotationAngle(g.R.transpose() * cameras[k].R));
    const Vector3 centre = -(cameras[k].R.transpose() * cameras[k].t), true_centre = -(g.R.transpose() * g.t);
    e.camera_centre = std::max(e.camera_centre, (centre - true_centre).norm());
  }
  for (int j = 0; j < BundleAdjustment::kPoints; ++j)
    e.point = std::max(e.point, (points[j] - ba.true_points[j]).norm());
  return e;
}

struct Run {
  ceres::Solver::Summary summary;
  Eigen::MatrixXd start_jacobian;
  Errors errors;
};

Run Solve(const BundleAdjustment& ba, bool numeric) {
  std::vector<std::array<double, 7>> cameras(BundleAdjustment::kCameras);
  for (int k = 0; k < BundleAdjustment::kCameras; ++k) AmbientFromPose(ba.start_cameras[k], cameras[k].data());
  std::vector<Vector3> points = ba.start_points;

  LeftSe3 manifold;
  ceres::Problem::Options problem_options;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  for (const Observation& o : ba.observations) {
    ceres::CostFunction* cost =
        numeric ? static_cast<ceres::CostFunction*>(
                      new ceres::NumericDiffCostFunction<ReprojectionResidual, ceres::CENTRAL, 2, 7, 3>(
                          new ReprojectionResidual{o.pixel, ba.intrinsics}))
                : new ReprojectionCost(o.pixel, ba.intrinsics);
    problem.AddResidualBlock(cost, nullptr, cameras[o.camera].data(), points[o.point].data());
  }
  for (int k = 0; k < BundleAdjustment::kCameras; ++k) {
    problem.SetManifold(cameras[k].data(), &manifold);
    if (BundleAdjustment::Fixed(k)) problem.SetParameterBlockConstant(cameras[k].data());
  }
  Run run;
  run.start_jacobian = TangentJacobian(problem);
  ceres::Solve(SolverOptions(ceres::DENSE_SCHUR), &problem, &run.summary);
  std::vector<Pose> solved;
  for (const auto& c : cameras) solved.push_back(PoseFromAmbient(c.data()));
  run.errors = ErrorsAgainstTruth(ba, solved, points);
  return run;
}

}  // namespace

int main() {
  const BundleAdjustment ba;
  const Errors start = ErrorsAgainstTruth(ba, ba.start_cameras, ba.start_points);
  const Run analytic = Solve(ba, false), numeric = Solve(ba, true);
  std::printf("bundle adjustment, initial cost %.17g, start error: %s\n",
              analytic.summary.initial_cost, start.Text().c_str());
  for (const auto* run : {&analytic, &numeric}) {
    std::printf("%s; error against ground truth: %s\n",
                Report(run == &analytic ? "Ceres, analytic (generated) Jacobians"
                                        : "Ceres, numeric differentiation        ", run->summary).c_str(),
                run->errors.Text().c_str());
  }
  const double jacobian_difference = RelativeDifference(analytic.start_jacobian, numeric.start_jacobian);
  std::printf("largest relative difference of the two Jacobians at the start: %.2e\n", jacobian_difference);

  Check check;
  check.Expect(std::min({start.rotation, start.camera_centre, start.point}) > 1e-2, "the start is perturbed");
  // Problem::Evaluate gives 6 columns per camera (tangent), not 7 (stored numbers).
  check.Expect(analytic.start_jacobian.cols() == 6 * BundleAdjustment::kCameras + 3 * BundleAdjustment::kPoints,
               "the Jacobian is w.r.t. the tangent spaces (6 columns per camera)");
  check.Expect(jacobian_difference < 1e-6, "analytic Jacobian matches numeric differentiation");
  for (const auto* run : {&analytic, &numeric}) {
    const char* name = run == &analytic ? "analytic" : "numeric";
    check.Expect(run->summary.termination_type == ceres::CONVERGENCE, std::string(name) + ": converged");
    check.Expect(run->summary.final_cost < 1e-18, std::string(name) + ": final cost < 1e-18");
    check.Expect(run->errors.Max() < 1e-9, std::string(name) + ": at the ground truth (< 1e-9)");
  }
  return check.failures == 0 ? 0 : 1;
}
