// Calls two generated kernels through slamjac::kernels and checks them against values
// worked out by hand. Exit status 0 only if every value matches.
#include <slamjac/slamjac.h>  // the umbrella header: every generated kernel

#include <cmath>
#include <cstdio>

namespace {

int failures = 0;

void Expect(const char* what, double got, double want) {
  const bool ok = std::abs(got - want) <= 1e-9 * (1.0 + std::abs(want));
  std::printf("%-28s %14.9f  (want %14.9f)%s\n", what, got, want, ok ? "" : "  MISMATCH");
  if (!ok) ++failures;
}

}  // namespace

int main() {
  // Reprojection: R = I, t = (0.1, −0.2, 1), X = (0.3, 0.4, 3), so X' = (0.4, 0.2, 4) and
  // π(X') = (cx + fx·0.1, cy + fy·0.05) = (370, 260) for fx = 500, fy = 400.
  // e = p − π = (2, −1) for p = (372, 259). J_point = −∂π/∂X'·R with
  // ∂π/∂X' = [[fx/Z, 0, −fx·X/Z²], [0, fy/Z, −fy·Y/Z²]] = [[125, 0, −12.5], [0, 100, −5]].
  const Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  const Eigen::Vector3d t(0.1, -0.2, 1.0), X(0.3, 0.4, 3.0);
  const Eigen::Vector2d p(372.0, 259.0);
  const Eigen::Vector4d K(500.0, 400.0, 320.0, 240.0);
  Eigen::Matrix<double, 2, 3> J_point;
  // nullptr skips J_pose; Scalar (double) comes from the Eigen arguments.
  const Eigen::Vector2d e = slamjac::ReprojectionErrorSe3Left(R, t, X, p, K, nullptr, &J_point);
  Expect("e[0]", e(0), 2.0);
  Expect("e[1]", e(1), -1.0);
  Expect("J_point[0,0]", J_point(0, 0), -125.0);
  Expect("J_point[0,2]", J_point(0, 2), 12.5);
  Expect("J_point[1,1]", J_point(1, 1), -100.0);
  Expect("J_point[1,2]", J_point(1, 2), 5.0);

  // SE(3) Log of a pure translation: ξ = [ω; v] = [0; t] (J_l(0) = I).
  const Eigen::Matrix<double, 6, 1> xi = slamjac::Se3Log(R, t);
  Expect("Se3Log(I, t) omega norm", xi.head<3>().norm(), 0.0);
  Expect("Se3Log(I, t) v[0]", xi(3), 0.1);
  Expect("Se3Log(I, t) v[1]", xi(4), -0.2);
  Expect("Se3Log(I, t) v[2]", xi(5), 1.0);

  std::printf("%s\n", failures == 0 ? "consumer: all values match" : "consumer: FAILED");
  return failures == 0 ? 0 : 1;
}
