// What both Ceres examples share: solver options, the Jacobian comparison and the report.
#pragma once

#include <ceres/ceres.h>

#include <cstdio>
#include <string>
#include <vector>

namespace slamjac_examples {

inline ceres::Solver::Options SolverOptions(ceres::LinearSolverType linear_solver) {
  ceres::Solver::Options options;
  options.linear_solver_type = linear_solver;
  options.max_num_iterations = 50;
  options.function_tolerance = 1e-16;   // stop at rounding level: exact data, minimum 0
  options.gradient_tolerance = 1e-20;
  options.parameter_tolerance = 1e-16;
  options.num_threads = 1;
  return options;
}

// The Jacobian Ceres works with (w.r.t. the tangent spaces: the cost functions' ambient
// Jacobians times the manifolds' PlusJacobian) at the current parameters, dense.
inline Eigen::MatrixXd TangentJacobian(ceres::Problem& problem) {
  ceres::CRSMatrix crs;
  problem.Evaluate(ceres::Problem::EvaluateOptions(), nullptr, nullptr, nullptr, &crs);
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(crs.num_rows, crs.num_cols);
  for (int r = 0; r < crs.num_rows; ++r)
    for (int i = crs.rows[r]; i < crs.rows[r + 1]; ++i) J(r, crs.cols[i]) = crs.values[i];
  return J;
}

// Largest |a − b| relative to the largest |b| of its row (rows are residual components of
// one scale); rows that are zero in both are skipped.
inline double RelativeDifference(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  double worst = 0;
  for (int r = 0; r < a.rows(); ++r) {
    const double scale = b.row(r).cwiseAbs().maxCoeff();
    if (scale > 0) worst = std::max(worst, (a.row(r) - b.row(r)).cwiseAbs().maxCoeff() / scale);
  }
  return worst;
}

struct Check {
  int failures = 0;
  void Expect(bool ok, const std::string& what) {
    std::printf("  %-4s %s\n", ok ? "ok" : "FAIL", what.c_str());
    if (!ok) ++failures;
  }
};

inline std::string Report(const char* name, const ceres::Solver::Summary& summary) {
  char line[256];
  std::snprintf(line, sizeof line, "%s: %d iterations (%d successful), cost %.6e -> %.3e",
                name, summary.num_successful_steps + summary.num_unsuccessful_steps,
                summary.num_successful_steps, summary.initial_cost, summary.final_cost);
  return line;
}

}  // namespace slamjac_examples
