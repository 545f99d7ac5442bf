// Pose graph with Ceres and the generated relative pose kernel.
//
// Cost: RelativePoseErrorSe3Right, e = Log(z⁻¹·x_i⁻¹·x_j), as an analytic
// ceres::SizedCostFunction<6, 7, 7>. Its J_i, J_j are for x ← x·Exp(δξ), so every pose
// gets the Se3Manifold<Side::kRight> that applies exactly that update. Solved a second
// time with ceres::NumericDiffCostFunction on the same manifold.
//
// Checks (exit status 1 if any fails): as examples/ceres/bundle_adjustment.cpp — the
// start is perturbed, the analytic Jacobian matches numeric differentiation at the start
// (relative 1e-6; measured 2.5e-8), and both runs reach the ground truth (errors < 1e-9, cost < 1e-18).
#include <slamjac/relative_pose/relative_pose_error_se3_right.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <string>
#include <vector>

#include "problems.h"
#include "solve_report.h"

namespace {

using namespace slamjac_examples;
using RightSe3 = Se3Manifold<Side::kRight>;

class RelativePoseCost final : public ceres::SizedCostFunction<6, 7, 7> {
 public:
  explicit RelativePoseCost(const Pose& z) : z_(z) {}

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const Pose xi = PoseFromAmbient(parameters[0]), xj = PoseFromAmbient(parameters[1]);
    const bool want_i = jacobians != nullptr && jacobians[0] != nullptr;
    const bool want_j = jacobians != nullptr && jacobians[1] != nullptr;
    Eigen::Matrix<double, 6, 6> J_i, J_j;
    Eigen::Map<Eigen::Matrix<double, 6, 1>> out(residuals); out = slamjac::RelativePoseErrorSe3Right<double>(
        xi.R, xi.t, xj.R, xj.t, z_.R, z_.t, want_i ? &J_i : nullptr, want_j ? &J_j : nullptr);
    if (want_i) RightSe3::AmbientJacobian<6>(J_i, parameters[0], jacobians[0]);
    if (want_j) RightSe3::AmbientJacobian<6>(J_j, parameters[1], jacobians[1]);
    return true;
  }

 private:
  Pose z_;
};

struct RelativePoseResidual {   // the residual alone, for NumericDiffCostFunction
  Pose z;
  bool operator()(const double* pose_i, const double* pose_j, double* residual) const {
    const Pose xi = PoseFromAmbient(pose_i), xj = PoseFromAmbient(pose_j);
    Eigen::Map<Eigen::Matrix<double, 6, 1>> out(residual);
    out =
        slamjac::RelativePoseErrorSe3Right<double>(xi.R, xi.t, xj.R, xj.t, z.R, z.t);
    return true;
  }
};

struct Errors {
  double rotation = 0, position = 0;
  double Max() const { return std::max(rotation, position); }
  std::string Text() const {
    char line[120];
    std::snprintf(line, sizeof line, "rotation %.2e, position %.2e", rotation, position);
    return line;
  }
};

Errors ErrorsAgainstTruth(const PoseGraph& graph, const std::vector<Pose>& poses) {
  Errors e;
  for (int k = 0; k < PoseGraph::kPoses; ++k) {
    e.rotation = std::max(e.rotation, RotationAngle(graph.true_poses[k].R.transpose() * poses[k].R));
    e.position = std::max(e.position, (poses[k].t - graph.true_poses[k].t).norm());
  }
  return e;
}

struct Run {
  ceres::Solver::Summary summary;
  Eigen::MatrixXd start_jacobian;
  Errors errors;
};

Run Solve(const PoseGraph& graph, bool numeric) {
  std::vector<std::array<double, 7>> poses(PoseGraph::kPoses);
  for (int k = 0; k < PoseGraph::kPoses; ++k) AmbientFromPose(graph.start_poses[k], poses[k].data());

  RightSe3 manifold;
  ceres::Problem::Options problem_options;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  for (size_t e = 0; e < graph.edges.size(); ++e) {
    const Pose& z = graph.measurements[e];
    ceres::CostFunction* cost =
        numeric ? static_cast<ceres::CostFunction*>(
                      new ceres::NumericDiffCostFunction<RelativePoseResidual, ceres::CENTRAL, 6, 7, 7>(
                          new RelativePoseResidual{z}))
                : new RelativePoseCost(z);
    problem.AddResidualBlock(cost, nullptr, poses[graph.edges[e][0]].data(), poses[graph.edges[e][1]].data());
  }
  for (auto& pose : poses) problem.SetManifold(pose.data(), &manifold);
  problem.SetParameterBlockConstant(poses[0].data());   // the gauge
  Run run;
  run.start_jacobian = TangentJacobian(problem);
  ceres::Solve(SolverOptions(ceres::DENSE_QR), &problem, &run.summary);
  std::vector<Pose> solved;
  for (const auto& p : poses) solved.push_back(PoseFromAmbient(p.data()));
  run.errors = ErrorsAgainstTruth(graph, solved);
  return run;
}

}  // namespace

int main() {
  const PoseGraph graph;
  const Errors start = ErrorsAgainstTruth(graph, graph.start_poses);
  const Run analytic = Solve(graph, false), numeric = Solve(graph, true);
  std::printf("pose graph, initial cost %.17g, start error: %s\n", analytic.summary.initial_cost,
              start.Text().c_str());
  for (const auto* run : {&analytic, &numeric}) {
    std::printf("%s; error against ground truth: %s\n",
                Report(run == &analytic ? "Ceres, analytic (generated) Jacobians"
                                        : "Ceres, numeric differentiation        ", run->summary).c_str(),
                run->errors.Text().c_str());
  }
  const double jacobian_difference = RelativeDifference(analytic.start_jacobian, numeric.start_jacobian);
  std::printf("largest relative difference of the two Jacobians at the start: %.2e\n", jacobian_difference);

  // The manifolds of both examples, checked on their own.
  const double left = ManifoldSelfCheck<Side::kLeft>(), right = ManifoldSelfCheck<Side::kRight>();
  std::printf("manifold self-checks (discrepancy / tolerance): left %.2g, right %.2g\n", left, right);

  Check check;
  check.Expect(left <= 1 && right <= 1,
               "Se3Manifold: Minus inverts Plus, PlusJacobian = d Plus, MinusJacobian·PlusJacobian = I");
  check.Expect(std::min(start.rotation, start.position) > 1e-2, "the start is perturbed");
  check.Expect(analytic.start_jacobian.cols() == 6 * PoseGraph::kPoses,
               "the Jacobian is w.r.t. the tangent spaces (6 columns per pose)");
  check.Expect(jacobian_difference < 1e-6, "analytic Jacobian matches numeric differentiation");
  for (const auto* run : {&analytic, &numeric}) {
    const char* name = run == &analytic ? "analytic" : "numeric";
    check.Expect(run->summary.termination_type == ceres::CONVERGENCE, std::string(name) + ": converged");
    check.Expect(run->summary.final_cost < 1e-18, std::string(name) + ": final cost < 1e-18");
    check.Expect(run->errors.Max() < 1e-9, std::string(name) + ": at the ground truth (< 1e-9)");
  }
  return check.failures == 0 ? 0 : 1;
}
