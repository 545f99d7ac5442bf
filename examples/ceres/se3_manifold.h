// SE(3) for Ceres, with exactly the retractions of the generated kernels.
//
// A pose is stored as 7 doubles, x = [q_w, q_x, q_y, q_z, t_x, t_y, t_z] (a unit Hamilton
// quaternion for R, and t; T = [R t; 0 1]). Its tangent is δξ = [δω; δv], rotation first,
// and Se3Manifold<side>::Plus applies
//   Side::kLeft:  T ← Exp(δξ)·T   (the kernels' `se3_left`, e.g. ReprojectionErrorSe3Left)
//   Side::kRight: T ← T·Exp(δξ)   (`se3_right`, e.g. RelativePoseErrorSe3Right)
// with Exp(δξ) = (Exp(δω), J_l(δω)·δv). Minus is its inverse, Log(y·x⁻¹) or Log(x⁻¹·y),
// through the generated Se3Log.
//
// The generated kernels return Jacobians w.r.t. δξ, while a Ceres CostFunction must
// return them w.r.t. the 7 stored numbers, which Ceres then multiplies by PlusJacobian.
// AmbientJacobian() bridges the two: J_ambient = J_δξ · MinusJacobian(x), by the chain
// rule through y ↦ δξ = Minus(y, x). Since MinusJacobian(x)·PlusJacobian(x) = I, Ceres
// recovers exactly J_δξ. This is where the kernel's retraction must be matched: the
// conversion has to use the Minus of the side the kernel's Jacobian is taken for (using
// the other side's breaks the pose graph example: Jacobians off by 300%, no convergence).
// The result is the true derivative of e(R(q/|q|), t) w.r.t. the 7 stored numbers (zero
// along q itself), so Ceres's steps then follow the Manifold's Plus; the examples give
// each block the Manifold of its kernel's side, so the steps are the kernel's update too.
#pragma once

#include <ceres/manifold.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cmath>

#include <slamjac/relative_pose/se3_log.h>

namespace slamjac_examples {

using Matrix3 = Eigen::Matrix3d;
using Vector3 = Eigen::Vector3d;

inline Matrix3 Hat(const Vector3& w) {
  Matrix3 W;
  W << 0, -w.z(), w.y(), w.z(), 0, -w.x(), -w.y(), w.x(), 0;
  return W;
}

// Exp(w) (Rodrigues), J_l(w) and the unit quaternion of Exp(w). Below θ = 1e-4 the
// coefficients use their Taylor series (error below θ⁴/120: under double rounding).
struct So3Exp {
  Matrix3 R, J_left;
  Eigen::Quaterniond q;
  explicit So3Exp(const Vector3& w) {
    const double theta = w.norm(), t2 = theta * theta;
    const bool small = theta < 1e-4;
    const double a = small ? 1 - t2 / 6 : std::sin(theta) / theta;
    const double b = small ? 0.5 - t2 / 24 : (1 - std::cos(theta)) / t2;
    const double c = small ? 1.0 / 6 - t2 / 120 : (theta - std::sin(theta)) / (t2 * theta);
    const double half_sinc = small ? 0.5 - t2 / 48 : std::sin(theta / 2) / theta;
    const Matrix3 W = Hat(w), W2 = W * W;
    R = Matrix3::Identity() + a * W + b * W2;
    J_left = Matrix3::Identity() + b * W + c * W2;
    q = Eigen::Quaterniond(std::cos(theta / 2), half_sinc * w.x(), half_sinc * w.y(), half_sinc * w.z());
  }
};

struct Pose {
  Matrix3 R;
  Vector3 t;
};

inline Pose PoseFromAmbient(const double* x) {
  const Eigen::Quaterniond q = Eigen::Quaterniond(x[0], x[1], x[2], x[3]).normalized();
  return {q.toRotationMatrix(), Vector3(x[4], x[5], x[6])};
}

inline void AmbientFromPose(const Pose& pose, double* x) {
  const Eigen::Quaterniond q(pose.R);
  x[0] = q.w(); x[1] = q.x(); x[2] = q.y(); x[3] = q.z();
  x[4] = pose.t.x(); x[5] = pose.t.y(); x[6] = pose.t.z();
}

enum class Side { kLeft, kRight };

template <Side side>
class Se3Manifold final : public ceres::Manifold {
 public:
  using PlusMatrix = Eigen::Matrix<double, 7, 6, Eigen::RowMajor>;
  using MinusMatrix = Eigen::Matrix<double, 6, 7, Eigen::RowMajor>;

  int AmbientSize() const override { return 7; }
  int TangentSize() const override { return 6; }

  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override {
    const Eigen::Map<const Eigen::Matrix<double, 6, 1>> d(delta);
    const So3Exp exp(d.head<3>());
    const Vector3 t_delta = exp.J_left * d.tail<3>();
    const Eigen::Quaterniond q = Eigen::Quaterniond(x[0], x[1], x[2], x[3]).normalized();
    const Vector3 t(x[4], x[5], x[6]);
    Eigen::Quaterniond q_new;
    Vector3 t_new;
    if (side == Side::kLeft) {   // (R, t) ← (R_δ·R, R_δ·t + t_δ)
      q_new = exp.q * q;
      t_new = exp.R * t + t_delta;
    } else {                     // (R, t) ← (R·R_δ, R·t_δ + t)
      q_new = q * exp.q;
      t_new = q.toRotationMatrix() * t_delta + t;
    }
    q_new.normalize();
    x_plus_delta[0] = q_new.w(); x_plus_delta[1] = q_new.x();
    x_plus_delta[2] = q_new.y(); x_plus_delta[3] = q_new.z();
    x_plus_delta[4] = t_new.x(); x_plus_delta[5] = t_new.y(); x_plus_delta[6] = t_new.z();
    return true;
  }

  // ∂Plus(x, δ)/∂δ at δ = 0. With Exp(δω) ≈ [1, δω/2]: left, ∂q/∂δω = ½[−q_vᵀ; q_w·I − [q_v]×]
  // (from [0, δω/2] ⊗ q), ∂t/∂δω = −[t]×, ∂t/∂δv = I; right, ∂q/∂δω = ½[−q_vᵀ; q_w·I + [q_v]×]
  // (from q ⊗ [0, δω/2]), ∂t/∂δω = 0, ∂t/∂δv = R.
  static PlusMatrix PlusJacobianAt(const double* x) {
    const Eigen::Quaterniond q = Eigen::Quaterniond(x[0], x[1], x[2], x[3]).normalized();
    const Vector3 v = q.vec(), t(x[4], x[5], x[6]);
    const double s = side == Side::kLeft ? -1.0 : 1.0;
    PlusMatrix J = PlusMatrix::Zero();
    J.block<1, 3>(0, 0) = -0.5 * v.transpose();
    J.block<3, 3>(1, 0) = 0.5 * (q.w() * Matrix3::Identity() + s * Hat(v));
    if (side == Side::kLeft) {
      J.block<3, 3>(4, 0) = -Hat(t);
      J.block<3, 3>(4, 3) = Matrix3::Identity();
    } else {
      J.block<3, 3>(4, 3) = q.toRotationMatrix();
    }
    return J;
  }

  // ∂Minus(y, x)/∂y at y = x; a left inverse of PlusJacobianAt(x). Left, δ = Log(y·x⁻¹):
  // δω ≈ 2·vec(q_y ⊗ q_x*), δv ≈ (t_y − t_x) + [t_x]×·δω. Right, δ = Log(x⁻¹·y):
  // δω ≈ 2·vec(q_x* ⊗ q_y), δv ≈ R_xᵀ·(t_y − t_x).
  static MinusMatrix MinusJacobianAt(const double* x) {
    const Eigen::Quaterniond q = Eigen::Quaterniond(x[0], x[1], x[2], x[3]).normalized();
    const Vector3 v = q.vec(), t(x[4], x[5], x[6]);
    const double s = side == Side::kLeft ? 1.0 : -1.0;
    Eigen::Matrix<double, 3, 4> d_omega_d_q;
    d_omega_d_q.col(0) = -2.0 * v;
    d_omega_d_q.rightCols<3>() = 2.0 * (q.w() * Matrix3::Identity() + s * Hat(v));
    MinusMatrix J = MinusMatrix::Zero();
    J.block<3, 4>(0, 0) = d_omega_d_q;
    if (side == Side::kLeft) {
      J.block<3, 4>(3, 0) = Hat(t) * d_omega_d_q;
      J.block<3, 3>(3, 4) = Matrix3::Identity();
    } else {
      J.block<3, 3>(3, 4) = q.toRotationMatrix().transpose();
    }
    return J;
  }

  bool PlusJacobian(const double* x, double* jacobian) const override {
    Eigen::Map<PlusMatrix> out(jacobian); out = PlusJacobianAt(x);
    return true;
  }

  bool Minus(const double* y, const double* x, double* y_minus_x) const override {
    const Pose a = PoseFromAmbient(y), b = PoseFromAmbient(x);
    Pose d;
    if (side == Side::kLeft) {   // y·x⁻¹
      d.R = a.R * b.R.transpose();
      d.t = a.t - d.R * b.t;
    } else {                     // x⁻¹·y
      d.R = b.R.transpose() * a.R;
      d.t = b.R.transpose() * (a.t - b.t);
    }
    Eigen::Map<Eigen::Matrix<double, 6, 1>> out(y_minus_x); out = slamjac::Se3Log(d.R, d.t);
    return true;
  }

  bool MinusJacobian(const double* x, double* jacobian) const override {
    Eigen::Map<MinusMatrix> out(jacobian); out = MinusJacobianAt(x);
    return true;
  }

  // J_δξ (rows × 6) → the Jacobian w.r.t. the 7 stored numbers, Ceres's row-major layout.
  template <int rows>
  static void AmbientJacobian(const Eigen::Matrix<double, rows, 6>& J_tangent, const double* x,
                              double* ambient) {
    Eigen::Map<Eigen::Matrix<double, rows, 7, Eigen::RowMajor>> out(ambient); out = J_tangent * MinusJacobianAt(x);
  }
};

}  // namespace slamjac_examples

namespace slamjac_examples {

// Self-check of Se3Manifold<side> at a few poses (numbers in the comments are the
// reasons for the tolerances): Minus inverts Plus (exact up to rounding: 1e-12 for
// |δ| ≈ 0.6), PlusJacobian matches a central difference of Plus (step 1e-6: error
// O(h²) ≈ 1e-12, tolerance 1e-8), MinusJacobian·PlusJacobian = I (exact: 1e-12).
// Returns the largest of the three discrepancies, each divided by its tolerance.
template <Side side>
double ManifoldSelfCheck() {
  const Se3Manifold<side> manifold;
  double worst = 0;
  for (int k = 0; k < 4; ++k) {
    Eigen::Matrix<double, 6, 1> pose_xi, delta;
    pose_xi << 0.9 * std::sin(k + 1.0), 1.1 * std::cos(2.0 * k), 0.7 * std::sin(3.0 * k + 0.5),
               std::cos(k + 0.3), -2.0 * std::sin(k), 0.5 * k;
    delta << 0.2 * std::cos(k), -0.3 * std::sin(k + 1.0), 0.25, 0.1 * k, -0.4, 0.3 * std::cos(2.0 * k);
    const So3Exp exp(pose_xi.head<3>());
    double x[7];
    AmbientFromPose({exp.R, pose_xi.tail<3>()}, x);
    double y[7], back[6];
    manifold.Plus(x, delta.data(), y);
    manifold.Minus(y, x, back);
    worst = std::max(worst, (Eigen::Map<Eigen::Matrix<double, 6, 1>>(back) - delta).cwiseAbs().maxCoeff() / 1e-12);
    const auto P = Se3Manifold<side>::PlusJacobianAt(x);
    const auto M = Se3Manifold<side>::MinusJacobianAt(x);
    worst = std::max(worst, (M * P - Eigen::Matrix<double, 6, 6>::Identity()).cwiseAbs().maxCoeff() / 1e-12);
    const double h = 1e-6;
    for (int i = 0; i < 6; ++i) {
      double step[6] = {0, 0, 0, 0, 0, 0}, plus[7], minus[7];
      step[i] = h;
      manifold.Plus(x, step, plus);
      step[i] = -h;
      manifold.Plus(x, step, minus);
      for (int r = 0; r < 7; ++r)
        worst = std::max(worst, std::abs((plus[r] - minus[r]) / (2 * h) - P(r, i)) / 1e-8);
    }
  }
  return worst;
}

}  // namespace slamjac_examples
