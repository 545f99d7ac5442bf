// Calls the three generated user kernels (beacon, lidar, gps) and checks each output
// against the value worked out by hand in the comments. Exit status 0 only if all match.
#include <slamjac/slamjac.h>

#include <cmath>
#include <cstdio>

namespace {

int failures = 0;

template <typename A, typename B>
void Expect(const char* what, const A& got, const B& want) {
  const double err = (got - want).cwiseAbs().maxCoeff();
  const bool ok = err <= 1e-12;
  std::printf("%-34s max |got - want| = %.3g%s\n", what, err, ok ? "" : "  MISMATCH");
  if (!ok) ++failures;
}

Eigen::Matrix3d Hat(const Eigen::Vector3d& w) {
  Eigen::Matrix3d m;
  m << 0, -w.z(), w.y(), w.z(), 0, -w.x(), -w.y(), w.x(), 0;
  return m;
}

}  // namespace

int main() {
  // R: 90° about z, so R·(x, y, z) = (−y, x, z).
  Eigen::Matrix3d R;
  R << 0, -1, 0, 1, 0, 0, 0, 0, 1;

  // Range: X = (2, −1, 2), t = 0, a = 0: X_w − a = R·X = (1, 2, 2),
  // ‖·‖ = 3; r = 3 − 2.5 = 0.5. With u = (1, 2, 2)/3: J_a = −uᵀ; J_pose (left) =
  // uᵀ·[−[X_w]×, I] = [0, uᵀ] (u is parallel to X_w − a = X_w when a = 0).
  {
    const Eigen::Vector3d X(2, -1, 2), t(0, 0, 0), a(0, 0, 0);   // R·X = (1, 2, 2)
    const Eigen::RowVector3d u = Eigen::RowVector3d(1, 2, 2) / 3.0;
    Eigen::Matrix<double, 1, 6> J_pose;
    Eigen::Matrix<double, 1, 3> J_a;
    const auto r = slamjac::RangeBeaconError(R, t, X, a, 2.5, &J_pose, &J_a);
    Expect("range r", r, Eigen::Matrix<double, 1, 1>(0.5));
    Eigen::Matrix<double, 1, 6> want;
    want << 0, 0, 0, u;
    Expect("range J_pose (SE(3) left)", J_pose, want);
    Expect("range J_a", J_a, -u);
  }

  // Point to plane: p = (1, 2, 3), t = (0, 0, 1): q = R·p + t = (−2, 1, 4); n = e_z, d = 2:
  // r = 4 − 2 = 2. Left: [−(n × q)ᵀ, nᵀ] = [1, 2, 0, 0, 0, 1]. Right: [−(Rᵀn × p)ᵀ, (Rᵀn)ᵀ]
  // = [2, −1, 0, 0, 0, 1] (Rᵀn = n for a rotation about z).
  {
    const Eigen::Vector3d p(1, 2, 3), t(0, 0, 1), n(0, 0, 1);
    Eigen::Matrix<double, 1, 6> J_left, J_right, want_left, want_right;
    const auto r = slamjac::PointToPlaneSe3Left(R, t, p, n, 2.0, &J_left);
    slamjac::PointToPlaneSe3Right(R, t, p, n, 2.0, &J_right);
    want_left << 1, 2, 0, 0, 0, 1;
    want_right << 2, -1, 0, 0, 0, 1;
    Expect("point-to-plane r", r, Eigen::Matrix<double, 1, 1>(2.0));
    Expect("point-to-plane J_pose (left)", J_left, want_left);
    Expect("point-to-plane J_pose (right)", J_right, want_right);
  }

  // GPS with lever arm: t = (1, 0, 0), l = (1, 0, 0): t + R·l = (1, 1, 0); g = (1, 1, 0.5):
  // r = (0, 0, −0.5). Right perturbation: J_pose = [−R·[l]×, R]; J_l = R.
  {
    const Eigen::Vector3d t(1, 0, 0), l(1, 0, 0), g(1, 1, 0.5);
    Eigen::Matrix<double, 3, 6> J_pose, want;
    Eigen::Matrix3d J_l;
    const Eigen::Vector3d r = slamjac::GpsLeverArmPrior(R, t, l, g, &J_pose, &J_l);
    want << -R * Hat(l), R;
    Expect("gps r", r, Eigen::Vector3d(0, 0, -0.5));
    Expect("gps J_pose (SE(3) right)", J_pose, want);
    Expect("gps J_l", J_l, R);
  }
  std::printf(failures ? "%d MISMATCH(ES)\n" : "all values match\n", failures);
  return failures ? 1 : 0;
}
