// The argument forms a user naturally passes, without naming the scalar type, for one
// kernel of every family (and ImuPropagate), in float and in double:
//   - an explicit nullptr for a Jacobian that comes before a requested one;
//   - Eigen::Map of raw arrays (column- and row-major, const and not), Map<Quaternion>;
//   - .block<>() / .col() / .head<>() / .segment<>() / .tail<>() of larger matrices,
//     dynamic-size blocks (.block(i, j, r, c)), a transpose;
//   - Isometry3::rotation() (a temporary Matrix), .linear() and .translation() (blocks);
//   - expressions (a product, a sum, UnitZ() * g), which the kernel evaluates once;
//   - scalar inputs as literals or coefficients of a dynamic image;
//   - the explicit Kernel<S>(…) form, with plain and with non-plain arguments.
// That this file compiles (-Wall -Wextra -Wpedantic -Werror) is the first half of the
// test. The second: every form must give bit-identical outputs to the same kernel called
// with plain Eigen::Matrix / Eigen::Quaternion copies of the same values and every
// Jacobian requested: a form is another way to pass the same numbers, never a
// different computation.
#include <cmath>
#include <string>
#include <type_traits>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "slamjac/imu/imu_error.h"
#include "slamjac/imu/imu_propagation.h"
#include "slamjac/line/line_reprojection_error_se3_left.h"
#include "slamjac/photometric/photometric_error.h"
#include "slamjac/quaternion/quaternion_rotate_point.h"
#include "slamjac/relative_pose/relative_pose_error_se3_right.h"
#include "slamjac/reprojection/reprojection_error_se3_left.h"

namespace {

template <typename S, int R, int C>
using Mat = Eigen::Matrix<S, R, C>;
template <typename S, int N>
using Vec = Eigen::Matrix<S, N, 1>;

template <typename A, typename B>
::testing::AssertionResult Same(const Eigen::MatrixBase<A>& a, const Eigen::MatrixBase<B>& b) {
  if (a.rows() == b.rows() && a.cols() == b.cols() && (a.array() == b.array()).all())
    return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "\n" << a << "\n  differs from\n" << b;
}

template <typename S>
Eigen::Transform<S, 3, Eigen::Isometry> Pose(double angle, double ax, double ay, double az, double x, double y,
                                             double z) {
  Eigen::Transform<S, 3, Eigen::Isometry> T = Eigen::Transform<S, 3, Eigen::Isometry>::Identity();
  T.linear() = Eigen::AngleAxis<S>(S(angle), Vec<S, 3>(S(ax), S(ay), S(az)).normalized()).toRotationMatrix();
  T.translation() = Vec<S, 3>(S(x), S(y), S(z));
  return T;
}

template <typename S>
class CallForms : public ::testing::Test {};
using Scalars = ::testing::Types<float, double>;
struct ScalarName {
  template <typename S>
  static std::string GetName(int) {
    return std::is_same<S, float>::value ? "float" : "double";
  }
};
TYPED_TEST_SUITE(CallForms, Scalars, ScalarName);

TYPED_TEST(CallForms, ReprojectionErrorSe3Left) {
  using S = TypeParam;
  const auto T = Pose<S>(0.3, 1, 2, 3, 0.1, -0.2, 0.5);
  const Mat<S, 3, 3> R = T.linear();
  const Vec<S, 3> t = T.translation(), X(S(0.4), S(-0.3), S(4));
  const Vec<S, 2> p(S(330), S(250));
  const Vec<S, 4> K(S(500), S(505), S(320), S(240));
  Mat<S, 2, 6> J_pose;
  Mat<S, 2, 3> J_point;
  const Vec<S, 2> e = slamjac::ReprojectionErrorSe3Left(R, t, X, p, K, &J_pose, &J_point);

  // Isometry3::rotation() / translation(), the point as a Map, an explicit nullptr
  S X_raw[3] = {X(0), X(1), X(2)};
  const Eigen::Map<const Vec<S, 3>> X_map(X_raw);
  Mat<S, 2, 3> J_point_1;
  EXPECT_TRUE(Same(slamjac::ReprojectionErrorSe3Left(T.rotation(), T.translation(), X_map, p, K, nullptr, &J_point_1), e));
  EXPECT_TRUE(Same(J_point_1, J_point));

  // blocks of a 4×4 pose matrix, a row-major Map of the rotation (a Ceres parameter block),
  // the intrinsics and pixel as segments of one vector
  const Mat<S, 4, 4> M = T.matrix();
  S R_row_major[9];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R_row_major[3 * r + c] = R(r, c);
  const Eigen::Map<const Eigen::Matrix<S, 3, 3, Eigen::RowMajor>> R_map(R_row_major);
  Vec<S, 6> camera;
  camera << K, p;
  Mat<S, 2, 6> J_pose_2;
  EXPECT_TRUE(Same(slamjac::ReprojectionErrorSe3Left(M.template block<3, 3>(0, 0), M.col(3).template head<3>(), X,
                                                     camera.template tail<2>(), camera.template head<4>(), &J_pose_2),
                   e));
  EXPECT_TRUE(Same(J_pose_2, J_pose));
  EXPECT_TRUE(Same(slamjac::ReprojectionErrorSe3Left(R_map, t, X, p, K), e));

  // dynamic-size blocks; expressions; the explicit scalar with the same arguments
  const Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic> D = M;
  EXPECT_TRUE(Same(slamjac::ReprojectionErrorSe3Left(D.block(0, 0, 3, 3), D.col(3).head(3), X, p, K), e));
  EXPECT_TRUE(Same(slamjac::ReprojectionErrorSe3Left(Mat<S, 3, 3>::Identity() * R, t + Vec<S, 3>::Zero(),
                                                     X.transpose(), p, K),
                   e));
  EXPECT_TRUE(Same(slamjac::ReprojectionErrorSe3Left<S>(T.linear(), T.translation(), X_map, p, K, nullptr, nullptr), e));
  EXPECT_TRUE(Same(slamjac::ReprojectionErrorSe3Left<S>(R, t, X, p, K), e));
}

TYPED_TEST(CallForms, PhotometricError) {
  using S = TypeParam;
  const auto T = Pose<S>(0.05, 0, 1, 0, 0.02, 0.01, -0.03);
  const Mat<S, 3, 3> R = T.linear();
  const Vec<S, 3> t = T.translation();
  const Vec<S, 2> p1(S(300), S(220)), grad(S(12), S(-7));
  const Vec<S, 4> K(S(500), S(505), S(320), S(240));
  Mat<S, 1, 6> J_pose;
  Mat<S, 1, 1> J_rho;
  Mat<S, 1, 4> J_K;
  const S rho = S(0.25), I1 = S(0.5), I2 = S(0.75);
  const Vec<S, 1> e = slamjac::PhotometricError(R, t, p1, rho, K, I1, I2, grad, &J_pose, &J_rho, &J_K);

  // scalars as literals and as coefficients of an image; the gradient from a Map into
  // an interleaved buffer; nullptr for J_pose and J_rho
  Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic> image(4, 4);
  image.setZero();
  image(1, 2) = I1;
  image(2, 3) = I2;
  S gradients[4] = {S(0), grad(0), grad(1), S(0)};
  const Eigen::Map<const Vec<S, 2>> grad_map(gradients + 1);
  Mat<S, 1, 4> J_K_1;
  EXPECT_TRUE(Same(slamjac::PhotometricError(T.rotation(), T.translation(), p1, 0.25, K, image(1, 2), image(2, 3),
                                             grad_map, nullptr, nullptr, &J_K_1),
                   e));
  EXPECT_TRUE(Same(J_K_1, J_K));
  Mat<S, 1, 1> J_rho_2;
  EXPECT_TRUE(Same(slamjac::PhotometricError<S>(R, t, p1, rho, K, I1, I2, grad_map, nullptr, &J_rho_2), e));
  EXPECT_TRUE(Same(J_rho_2, J_rho));
}

TYPED_TEST(CallForms, QuaternionRotatePoint) {
  using S = TypeParam;
  const auto T = Pose<S>(2.0, 1, -1, 0.5, 1, 2, 3);
  const Eigen::Quaternion<S> q(T.linear());
  const Vec<S, 3> X(S(0.3), S(-1.5), S(2));
  Mat<S, 3, 4> J_q;
  Mat<S, 3, 3> J_v, J_l, J_r, J_X;
  const Vec<S, 3> Xr = slamjac::QuaternionRotatePoint(q, X, &J_q, &J_v, &J_l, &J_r, &J_X);

  // a Map<const Quaternion> of a 7-number pose block [x, y, z, w | X] (Eigen's order), the
  // point as a segment of the same buffer
  S block[7] = {q.x(), q.y(), q.z(), q.w(), X(0), X(1), X(2)};
  const Eigen::Map<const Eigen::Quaternion<S>> q_map(block);
  const Eigen::Map<const Vec<S, 7>> all(block);
  Mat<S, 3, 3> J_r_1;
  EXPECT_TRUE(Same(slamjac::QuaternionRotatePoint(q_map, all.template segment<3>(4), nullptr, nullptr, nullptr, &J_r_1,
                                                  nullptr),
                   Xr));
  EXPECT_TRUE(Same(J_r_1, J_r));
  Eigen::Quaternion<S> q_mutable = q;
  Eigen::Map<Eigen::Quaternion<S>> q_map_mutable(q_mutable.coeffs().data());
  EXPECT_TRUE(Same(slamjac::QuaternionRotatePoint<S>(q_map_mutable, X), Xr));
}

TYPED_TEST(CallForms, RelativePoseErrorSe3Right) {
  using S = TypeParam;
  const auto Ti = Pose<S>(0.4, 1, 0, 0, 1, 0, 0);
  const auto Tj = Pose<S>(0.6, 0, 1, 1, 1.5, 0.2, -0.1);
  const auto Tij = Pose<S>(0.25, 0.2, 1, 1.1, 0.45, 0.25, -0.05);
  const Mat<S, 3, 3> Ri = Ti.linear(), Rj = Tj.linear(), Rij = Tij.linear();
  const Vec<S, 3> ti = Ti.translation(), tj = Tj.translation(), tij = Tij.translation();
  Mat<S, 6, 6> J_i, J_j;
  const Vec<S, 6> e = slamjac::RelativePoseErrorSe3Right(Ri, ti, Rj, tj, Rij, tij, &J_i, &J_j);

  // the poses as Isometry3 objects, nullptr for J_i
  Mat<S, 6, 6> J_j_1;
  EXPECT_TRUE(Same(slamjac::RelativePoseErrorSe3Right(Ti.rotation(), Ti.translation(), Tj.linear(), Tj.translation(),
                                                      Tij.rotation(), Tij.translation(), nullptr, &J_j_1),
                   e));
  EXPECT_TRUE(Same(J_j_1, J_j));
  // the measurement as a product of poses' blocks (evaluated), the rest as Maps
  const Mat<S, 3, 3> half = (Ti.linear().transpose() * Tij.linear());
  EXPECT_TRUE(Same(slamjac::RelativePoseErrorSe3Right(Eigen::Map<const Mat<S, 3, 3>>(Ri.data()),
                                                      Eigen::Map<const Vec<S, 3>>(ti.data()), Rj, tj,
                                                      Ti.linear() * half, tij),
                   slamjac::RelativePoseErrorSe3Right(Ri, ti, Rj, tj, Mat<S, 3, 3>(Ri * half), tij)));
  EXPECT_TRUE(Same(slamjac::RelativePoseErrorSe3Right<S>(Ti.rotation(), Ti.translation(), Tj.rotation(),
                                                         Tj.translation(), Rij, tij),
                   e));
}

TYPED_TEST(CallForms, LineReprojectionErrorSe3Left) {
  using S = TypeParam;
  const auto Line = Pose<S>(0.8, 1, 2, -1, 0, 0, 0);
  const auto T = Pose<S>(0.2, 0, 0, 1, 0.1, 0.2, 0.3);
  const Mat<S, 3, 3> U = Line.linear(), R = T.linear();
  const Vec<S, 2> w(S(0.8), S(0.6));
  const Vec<S, 3> t = T.translation();
  const Vec<S, 4> K(S(500), S(505), S(320), S(240)), segment(S(100), S(120), S(400), S(300));
  const Vec<S, 2> x_s = segment.template head<2>(), x_e = segment.template tail<2>();
  Mat<S, 2, 4> J_line;
  Mat<S, 2, 6> J_pose;
  const Vec<S, 2> e = slamjac::LineReprojectionErrorSe3Left(U, w, R, t, K, x_s, x_e, &J_line, &J_pose);

  Mat<S, 2, 6> J_pose_1;
  EXPECT_TRUE(Same(slamjac::LineReprojectionErrorSe3Left(Line.rotation(), w, T.rotation(), T.translation(), K,
                                                         segment.template head<2>(), segment.template tail<2>(),
                                                         nullptr, &J_pose_1),
                   e));
  EXPECT_TRUE(Same(J_pose_1, J_pose));
}

// ImuError: the states as VINS-style parameter blocks ([p, q] with q as x, y, z, w, and
// [v, b_a, b_g]), the bias Jacobians as blocks of the preintegration's 15×15 Jacobian,
// gravity as an expression, delta_t as a literal; nullptr for J_pose_i.
TYPED_TEST(CallForms, ImuError) {
  using S = TypeParam;
  const auto Ti = Pose<S>(0.3, 0, 0, 1, 1, 2, 3);
  const auto Tj = Pose<S>(0.35, 0, 0.1, 1, 1.2, 2.1, 3.05);
  const auto G = Pose<S>(0.05, 0, 0.1, 1, 0.1, 0.05, 0);
  const Eigen::Quaternion<S> qi(Ti.linear()), qj(Tj.linear()), gamma(G.linear());
  Vec<S, 7> pose_i, pose_j;
  pose_i << Ti.translation(), qi.coeffs();
  pose_j << Tj.translation(), qj.coeffs();
  Vec<S, 9> sb_i, sb_j;
  sb_i << S(0.5), S(0.1), S(0), S(0.01), S(-0.02), S(0.03), S(0.001), S(0.002), S(-0.001);
  sb_j << S(0.55), S(0.12), S(0.01), S(0.011), S(-0.021), S(0.03), S(0.0011), S(0.002), S(-0.0012);
  Mat<S, 15, 15> jacobian;
  for (int r = 0; r < 15; ++r)
    for (int c = 0; c < 15; ++c) jacobian(r, c) = S(std::sin(1.0 + r + 15 * c) * 0.1);
  const Vec<S, 3> alpha(S(0.2), S(0.05), S(0.01)), beta(S(0.04), S(0.02), S(0.1)), ba_lin(S(0.01), S(-0.02), S(0.03)),
      bg_lin(S(0.001), S(0.002), S(-0.001)), gravity(S(0), S(0), S(9.81));
  const S dt = S(0.125);
  // the plain call
  const Vec<S, 3> p_i = pose_i.template head<3>(), p_j = pose_j.template head<3>(), v_i = sb_i.template head<3>(),
                  ba_i = sb_i.template segment<3>(3), bg_i = sb_i.template tail<3>(), v_j = sb_j.template head<3>(),
                  ba_j = sb_j.template segment<3>(3), bg_j = sb_j.template tail<3>();
  const Mat<S, 3, 3> J_a_ba = jacobian.template block<3, 3>(0, 9), J_a_bg = jacobian.template block<3, 3>(0, 12),
                     J_b_ba = jacobian.template block<3, 3>(6, 9), J_b_bg = jacobian.template block<3, 3>(6, 12),
                     J_g_bg = jacobian.template block<3, 3>(3, 12);
  Mat<S, 15, 6> J_pose_i, J_pose_j;
  Mat<S, 15, 9> J_sb_i, J_sb_j;
  const Vec<S, 15> e = slamjac::ImuError(p_i, qi, v_i, ba_i, bg_i, p_j, qj, v_j, ba_j, bg_j, alpha, beta, gamma, ba_lin,
                                         bg_lin, J_a_ba, J_a_bg, J_b_ba, J_b_bg, J_g_bg, dt, gravity, &J_pose_i,
                                         &J_sb_i, &J_pose_j, &J_sb_j);

  const Eigen::Map<const Eigen::Quaternion<S>> qi_map(pose_i.data() + 3), qj_map(pose_j.data() + 3);
  Mat<S, 15, 9> J_sb_i_1;
  Mat<S, 15, 6> J_pose_j_1;
  EXPECT_TRUE(Same(slamjac::ImuError(pose_i.template head<3>(), qi_map, sb_i.template head<3>(),
                                     sb_i.template segment<3>(3), sb_i.template tail<3>(), pose_j.template head<3>(),
                                     qj_map, sb_j.template head<3>(), sb_j.template segment<3>(3),
                                     sb_j.template tail<3>(), alpha, beta, gamma, ba_lin, bg_lin,
                                     jacobian.template block<3, 3>(0, 9), jacobian.template block<3, 3>(0, 12),
                                     jacobian.template block<3, 3>(6, 9), jacobian.template block<3, 3>(6, 12),
                                     jacobian.template block<3, 3>(3, 12), 0.125, Vec<S, 3>::UnitZ() * S(9.81),
                                     nullptr, &J_sb_i_1, &J_pose_j_1),
                   e));
  EXPECT_TRUE(Same(J_sb_i_1, J_sb_i));
  EXPECT_TRUE(Same(J_pose_j_1, J_pose_j));
}

TYPED_TEST(CallForms, ImuPropagate) {
  using S = TypeParam;
  Mat<S, 15, 15> F;
  Mat<S, 15, 18> V;
  for (int r = 0; r < 15; ++r) {
    for (int c = 0; c < 15; ++c) F(r, c) = S(std::cos(0.5 + r + 15 * c) * 0.2) + (r == c ? S(1) : S(0));
    for (int c = 0; c < 18; ++c) V(r, c) = S(std::sin(0.25 + r + 15 * c) * 0.1);
  }
  const Vec<S, 18> noise = Vec<S, 18>::Constant(S(1e-3));
  const Mat<S, 15, 15> J0 = Mat<S, 15, 15>::Identity(), P0 = Mat<S, 15, 15>::Identity() * S(0.01);
  Mat<S, 15, 15> J = J0, P = P0;
  slamjac::ImuPropagate<S>(F, V, noise, &J, &P);
  Mat<S, 15, 15> P_only = P0, J_only = J0;
  slamjac::ImuPropagate(F, V, noise, nullptr, &P_only);
  slamjac::ImuPropagate(F, V, noise, &J_only, nullptr);
  EXPECT_TRUE(Same(P_only, P));
  EXPECT_TRUE(Same(J_only, J));
}

}  // namespace
