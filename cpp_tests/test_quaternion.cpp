// QuaternionRotatePoint (generated/cpp/include/slamjac/quaternion/): X' = q ⊗ X ⊗ q*
// with Eigen::Quaternion<Scalar> q (read through w(), x(), y(), z()), against central
// finite differences under each Jacobian's documented perturbation, against an
// independent residual (Eigen's own q.toRotationMatrix()·X), for consistency across
// requested-Jacobian subsets, and for the relations the header documents.
// Tolerances and the float strategy: kernel_harness.h.
//
// Perturbations (manifold_fd.h, independent of the generated code):
//   J_q           q ← q + δq on the raw coefficients [w, x, y, z]
//   J_v           [w, v] ← [w, v + δv]
//   J_theta_left  q ← Exp(δθ) ⊗ q   (QuatRetractLeft, Exp through Eigen::AngleAxis)
//   J_theta_right q ← q ⊗ Exp(δθ)   (QuatRetractRight)
//   J_X           X ← X + δX
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <tuple>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "slamjac/quaternion/quaternion_rotate_point.h"

#include "kernel_harness.h"
#include "kernel_traits/quaternion.h"
#include "manifold_fd.h"

namespace slamjac_test {
namespace quaternion {

enum : std::size_t { kQ = 0, kX = 1 };

// q: exactly the identity at i % 16 == 0; Exp of a stratified rotation vector
// (Sampler::StratifiedAngle: 0, 1e-8, 1e-4, small, ≈ 1 rad, large, up to π) for odd i;
// uniformly random (normalised 4-D Gaussian) otherwise; negated (w < 0, the same rotation)
// for i % 3 == 1. X: a random direction with |X| log-uniform in [1e-2, 1e2].
std::tuple<Eigen::Quaterniond, Vec3<double>> SampleQuaternion(Sampler& s, int i) {
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  if (i % 16 != 0) q = (i % 2 == 1) ? QuatExp<double>(s.StratifiedRotationVector(i / 2)) : s.UnitQuaternion();
  if (i % 3 == 1) q.coeffs() = -q.coeffs();
  const Vec3<double> X = s.UnitVector() * std::exp(s.Uniform(std::log(1e-2), std::log(1e2)));
  return {q, X};
}

struct RotatePoint : traits::QuaternionRotatePoint {
  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    Eigen::Quaterniond& q = std::get<kQ>(x);
    if constexpr (I == 0) {
      // [w, x, y, z] ← [w, x, y, z] + δq  (Eigen's constructor takes w first)
      q = Eigen::Quaterniond(q.w() + d(0), q.x() + d(1), q.y() + d(2), q.z() + d(3));
    } else if constexpr (I == 1) {
      q = Eigen::Quaterniond(q.w(), q.x() + d(0), q.y() + d(1), q.z() + d(2));
    } else if constexpr (I == 2) {
      q = QuatRetractLeft<double>(q, Vec3<double>(d));
    } else if constexpr (I == 3) {
      q = QuatRetractRight<double>(q, Vec3<double>(d));
    } else {
      std::get<kX>(x) += d;
    }
    return x;
  }
  static Inputs<double> Sample(Sampler& s, int i) { return SampleQuaternion(s, i); }
  // Eigen's rotation matrix (the inhomogeneous form, exact for |q| = 1; the samples are
  // unit to rounding, ~1e-16 in double and ~1e-7 for the float-rounded inputs).
  static Vec3<double> ReferenceResidual(const Inputs<double>& x) {
    return std::get<kQ>(x).toRotationMatrix() * std::get<kX>(x);
  }
  // X' is summed from the products q_i·q_j·X_k: (Σ|q_i|)²·Σ|X_k|.
  static double ResidualScale(const Inputs<double>& x) {
    const double q1 = std::get<kQ>(x).coeffs().cwiseAbs().sum();
    return q1 * q1 * std::get<kX>(x).cwiseAbs().sum();
  }
};

}  // namespace quaternion
}  // namespace slamjac_test

namespace qt = slamjac_test::quaternion;
SLAMJAC_KERNEL_CASE(RotatePoint_double, qt::RotatePoint, double);
SLAMJAC_KERNEL_CASE(RotatePoint_float, qt::RotatePoint, float);
using QuaternionCases = ::testing::Types<RotatePoint_double, RotatePoint_float>;
SLAMJAC_KERNEL_TYPED_TESTS(Quaternion, QuaternionCases);

// --- documented relations -----------------------------------------------------------------
namespace {
using slamjac_test::Hat;
using slamjac_test::Mat3;
using slamjac_test::Vec3;

struct All {
  Vec3<double> Xr;
  Eigen::Matrix<double, 3, 4> J_q;
  Mat3<double> J_v, J_l, J_r, J_X;
};
All Evaluate(const Eigen::Quaterniond& q, const Vec3<double>& X) {
  All a;
  a.Xr = slamjac::QuaternionRotatePoint<double>(q, X, &a.J_q, &a.J_v, &a.J_l, &a.J_r, &a.J_X);
  return a;
}
double MaxAbs(const Eigen::MatrixXd& m) { return m.cwiseAbs().maxCoeff(); }
constexpr double kEps = 2.220446049250313e-16;

// At q = identity: J_v = 2·J_theta_left = 2·J_theta_right = −2[X]× (eqs 186/187).
TEST(QuaternionRelations, AtIdentityJvIsTwiceJthetaIsMinusTwoHatX) {
  slamjac_test::Sampler s(11u);
  for (int i = 0; i < 200; ++i) {
    const Vec3<double> X = s.UnitVector() * std::exp(s.Uniform(std::log(1e-3), std::log(1e3)));
    const All a = Evaluate(Eigen::Quaterniond::Identity(), X);
    const double tol = 64 * kEps * X.cwiseAbs().maxCoeff();
    EXPECT_LE(MaxAbs(a.Xr - X), tol) << i;
    EXPECT_LE(MaxAbs(a.J_v + 2 * Hat<double>(X)), tol) << i;
    EXPECT_LE(MaxAbs(a.J_l + Hat<double>(X)), tol) << i;
    EXPECT_LE(MaxAbs(a.J_r + Hat<double>(X)), tol) << i;
    EXPECT_LE(MaxAbs(a.J_v - 2 * a.J_l), tol) << i;
    EXPECT_LE(MaxAbs(a.J_v - 2 * a.J_r), tol) << i;
    EXPECT_LE(MaxAbs(a.J_X - Mat3<double>::Identity()), 64 * kEps) << i;
  }
}

// Any unit q: J_theta_left = −[X']×, J_theta_right = −R(q)·[X]×, J_X = R(q), J_v = J_q's
// last three columns; with R(q) from Eigen.
TEST(QuaternionRelations, ClosedForms) {
  slamjac_test::Sampler s(12u);
  for (int i = 0; i < 1000; ++i) {
    const auto [q, X] = qt::SampleQuaternion(s, i);
    const All a = Evaluate(q, X);
    const Mat3<double> R = q.toRotationMatrix();
    const Vec3<double> Xp = R * X;
    const double tol = 64 * kEps * X.cwiseAbs().sum();
    EXPECT_LE(MaxAbs(a.J_l + Hat<double>(Xp)), tol) << i;
    EXPECT_LE(MaxAbs(a.J_r + R * Hat<double>(X)), tol) << i;
    EXPECT_LE(MaxAbs(a.J_X - R), 64 * kEps) << i;
    EXPECT_TRUE((a.J_v.array() == a.J_q.rightCols<3>().array()).all()) << i;
  }
}

// A non-unit q scales X' by |q|² (nothing is normalised): X'(c·q) = c²·R(q)·X.
TEST(QuaternionRelations, NonUnitQuaternionScalesByNormSquared) {
  slamjac_test::Sampler s(13u);
  for (int i = 0; i < 200; ++i) {
    const auto [q, X] = qt::SampleQuaternion(s, i);
    for (double c : {1e-3, 0.5, 3.0}) {
      Eigen::Quaterniond cq;
      cq.coeffs() = c * q.coeffs();
      const All a = Evaluate(cq, X);
      EXPECT_LE(MaxAbs(a.Xr - c * c * (q.toRotationMatrix() * X)), 64 * kEps * c * c * X.cwiseAbs().sum())
          << i << " c=" << c;
      EXPECT_LE(MaxAbs(a.J_X - c * c * q.toRotationMatrix()), 64 * kEps * c * c) << i;
    }
  }
}
}  // namespace
