// Self-tests of the test harness (manifold_fd.h): the references the kernel tests rely on
// must be right on their own, independently of any generated code.
#include <cmath>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "manifold_fd.h"

namespace slamjac_test {
namespace {

constexpr int kSamples = 200;

TEST(ManifoldFd, So3ExpIsAProperRotationAndMatchesTheMatrixExponential) {
  Sampler s;
  for (int i = 0; i < kSamples; ++i) {
    const Vec3<double> w = s.StratifiedRotationVector(i);
    const Mat3<double> R = So3Exp<double>(w);
    EXPECT_LT((R.transpose() * R - Mat3<double>::Identity()).cwiseAbs().maxCoeff(), 1e-14);
    EXPECT_NEAR(R.determinant(), 1.0, 1e-14);
    // AngleAxis (axis-angle → Rodrigues) against expm([w]×), the definition.
    EXPECT_LT((R - Expm<double, 3>(Hat<double>(w))).cwiseAbs().maxCoeff(), 1e-13) << "i=" << i;
    // Exp(w)·w = w (w is the rotation axis), and the quaternion form agrees.
    EXPECT_LT((R * w - w).norm(), 1e-14);
    EXPECT_LT((QuatExp<double>(w).toRotationMatrix() - R).cwiseAbs().maxCoeff(), 1e-14);
  }
  EXPECT_EQ(So3Exp<double>(Vec3<double>::Zero()), Mat3<double>::Identity());
}

TEST(ManifoldFd, Se3ExpHasTheExpectedBlocks) {
  Sampler s;
  for (int i = 0; i < kSamples; ++i) {
    Vec6<double> xi;
    xi << s.StratifiedRotationVector(i), s.UniformVector<3>(-3.0, 3.0);
    const Pose<double> T = Se3Exp<double>(xi);
    const Vec3<double> w = xi.head<3>(), v = xi.tail<3>();
    EXPECT_LT((T.R - So3Exp<double>(w)).cwiseAbs().maxCoeff(), 1e-13) << "i=" << i;
    // Exp(ξ) translation = J_l(w)·v, with J_l = Σ [w]×^k / (k+1)!; and [w]× commutes with J_l, so
    // the component of t along w is exactly that of v.
    const double theta = w.norm();
    if (theta > 0) {
      EXPECT_NEAR(T.t.dot(w), v.dot(w), 1e-12 * (1.0 + v.norm()) * theta);
    } else {
      EXPECT_LT((T.t - v).norm(), 1e-15);
    }
  }
  // Pure translation and the first-order term.
  Vec6<double> xi;
  xi << 0, 0, 0, 1.5, -2.0, 0.25;
  EXPECT_LT((Se3Exp<double>(xi).t - xi.tail<3>()).norm(), 1e-15);
  EXPECT_LT((Se3Exp<double>(xi).R - Mat3<double>::Identity()).norm(), 1e-15);
}

// d/dδ [Exp(δ)·R·x] at 0 = −[R·x]×, d/dδ [R·Exp(δ)·x] at 0 = −R·[x]×: confirms both the
// retraction order and the FD routine.
TEST(ManifoldFd, CentralDifferenceOfRetractionsGivesKnownDerivatives) {
  Sampler s;
  for (int i = 0; i < kSamples; ++i) {
    const Mat3<double> R = s.Rotation();
    const Vec3<double> x = s.UniformVector<3>(-5.0, 5.0);
    const auto left = [&](const Vec3<double>& d) -> Vec3<double> {
      return So3RetractLeft<double>(R, d) * x;
    };
    const auto right = [&](const Vec3<double>& d) -> Vec3<double> {
      return So3RetractRight<double>(R, d) * x;
    };
    const auto quat_right = [&](const Vec3<double>& d) -> Vec3<double> {
      return QuatRetractRight<double>(Eigen::Quaterniond(R), d) * x;
    };
    const auto quat_right_small = [&](const Vec3<double>& d) -> Vec3<double> {
      return QuatRetractRightSmallAngle<double>(Eigen::Quaterniond(R), d)
                 .normalized()
                 .toRotationMatrix() *
             x;
    };
    const Mat3<double> J_left = -Hat<double>(R * x);
    const Mat3<double> J_right = -R * Hat<double>(x);
    EXPECT_LT((CentralDifference<3, 3>(left, 1e-5) - J_left).cwiseAbs().maxCoeff(), 1e-8);
    EXPECT_LT((CentralDifference<3, 3>(right, 1e-5) - J_right).cwiseAbs().maxCoeff(), 1e-8);
    EXPECT_LT((CentralDifference<3, 3>(quat_right, 1e-5) - J_right).cwiseAbs().maxCoeff(), 1e-8);
    EXPECT_LT((CentralDifference<3, 3>(quat_right_small, 1e-5) - J_right).cwiseAbs().maxCoeff(),
              1e-8);

    // SE(3): d/dδξ [Exp(δξ)·T·x] = [−[T·x]×, I]; d/dδξ [T·Exp(δξ)·x] = [−R[x]×, R].
    const Pose<double> T{R, s.UniformVector<3>(-3.0, 3.0)};
    const auto se3_left = [&](const Vec6<double>& d) -> Vec3<double> {
      const Pose<double> P = Se3RetractLeft<double>(T, d);
      return P.R * x + P.t;
    };
    const auto se3_right = [&](const Vec6<double>& d) -> Vec3<double> {
      const Pose<double> P = Se3RetractRight<double>(T, d);
      return P.R * x + P.t;
    };
    Eigen::Matrix<double, 3, 6> J_se3_left, J_se3_right;
    J_se3_left << -Hat<double>(R * x + T.t), Mat3<double>::Identity();
    J_se3_right << -R * Hat<double>(x), R;
    EXPECT_LT((CentralDifference<3, 6>(se3_left, 1e-5) - J_se3_left).cwiseAbs().maxCoeff(), 1e-8);
    EXPECT_LT((CentralDifference<3, 6>(se3_right, 1e-5) - J_se3_right).cwiseAbs().maxCoeff(),
              1e-8);
  }
}

TEST(ManifoldFd, SamplerIsDeterministicAndInRange) {
  Sampler a, b;
  for (int i = 0; i < kSamples; ++i) {
    EXPECT_EQ(a.Uniform01(), b.Uniform01());
    const Vec3<double> X = a.PointInFront(1.0, 10.0, 0.6);
    b.PointInFront(1.0, 10.0, 0.6);
    EXPECT_GE(X.z(), 1.0);
    EXPECT_LE(X.z(), 10.0);
    EXPECT_LE(std::abs(X.x() / X.z()), 0.6);
    const Vec4<double> K = a.Intrinsics();
    b.Intrinsics();
    EXPECT_TRUE(K(0) >= 300 && K(0) <= 800 && K(1) >= 300 && K(1) <= 800);
    EXPECT_TRUE(K(2) >= 200 && K(2) <= 400 && K(3) >= 200 && K(3) <= 400);
    const Mat3<double> R = a.Rotation();
    b.Rotation();
    EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
  }
  // The strata include the exact special angles.
  Sampler c;
  EXPECT_EQ(c.StratifiedAngle(0), 0.0);
  EXPECT_EQ(c.StratifiedAngle(1), 1e-8);
  EXPECT_EQ(c.StratifiedAngle(2), 1e-4);
}

}  // namespace
}  // namespace slamjac_test
