// Relative pose kernels (generated/cpp/include/slamjac/relative_pose/) against central
// finite differences under the perturbation each header documents, against an
// independent residual, and for consistency across requested-Jacobian subsets
// (kernel_harness.h); then, on purpose, at the angles where Log is delicate: exactly 0,
// 1e-9, 1e-5 rad, π − 1e-3 … π − 1e-6 and exactly π, in double and float, against a
// long double reference.
//
// Independent references: SE(3) Exp is the matrix exponential of the twist
// (manifold_fd.h); Log's rotation is Eigen::AngleAxis of the matrix (Eigen's quaternion
// route, accurate up to π) and its translation solves J_l(ω)·v = t with J_l's columns read
// from that matrix exponential (Exp([ω; e_k]) has translation J_l(ω)·e_k) — no closed form.
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <tuple>
#include <type_traits>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/LU>
#include <gtest/gtest.h>

#include "slamjac/slamjac.h"

#include "kernel_harness.h"
#include "kernel_traits/relative_pose.h"
#include "manifold_fd.h"

namespace slamjac_test {
namespace relative_pose {

template <typename S>
using Mat6 = Eigen::Matrix<S, 6, 6>;

// --- independent SE(3) Log -----------------------------------------------------------
template <typename S>
Mat3<S> LeftJacobianFromExpm(const Vec3<S>& w) {
  Mat3<S> J;
  for (int k = 0; k < 3; ++k) {
    Vec6<S> xi = Vec6<S>::Zero();
    xi.template head<3>() = w;
    xi(3 + k) = S(1);
    J.col(k) = Se3Exp<S>(xi).t;
  }
  return J;
}

template <typename S>
Vec6<S> ReferenceLog(const Pose<S>& T) {
  const Eigen::AngleAxis<S> aa(T.R);
  const Vec3<S> w = aa.angle() * aa.axis();
  Vec6<S> xi;
  xi << w, LeftJacobianFromExpm<S>(w).lu().solve(T.t);
  return xi;
}

// ad_ξ = [[ω]×, 0], [[v]×, [ω]×]] and Ad_T = [[R, 0], [[t]×R, R]] for ξ = [ω; v].
template <typename S>
Mat6<S> SmallAdjoint(const Vec6<S>& xi) {
  Mat6<S> A = Mat6<S>::Zero();
  A.template topLeftCorner<3, 3>() = A.template bottomRightCorner<3, 3>() = Hat<S>(xi.template head<3>());
  A.template bottomLeftCorner<3, 3>() = Hat<S>(xi.template tail<3>());
  return A;
}
template <typename S>
Mat6<S> Adjoint(const Pose<S>& T) {
  Mat6<S> A = Mat6<S>::Zero();
  A.template topLeftCorner<3, 3>() = A.template bottomRightCorner<3, 3>() = T.R;
  A.template bottomLeftCorner<3, 3>() = Hat<S>(T.t) * T.R;
  return A;
}
// J_r(ξ) = ∫₀¹ exp(−s·ad_ξ) ds: the top-right block of exp([[−ad_ξ, I], [0, 0]]).
template <typename S>
Mat6<S> RightJacobianFromExpm(const Vec6<S>& xi) {
  Eigen::Matrix<S, 12, 12> M = Eigen::Matrix<S, 12, 12>::Zero();
  M.template topLeftCorner<6, 6>() = -SmallAdjoint<S>(xi);
  M.template topRightCorner<6, 6>() = Mat6<S>::Identity();
  return Expm<S, 12>(M).template topRightCorner<6, 6>();
}

template <typename S>
Pose<S> Inverse(const Pose<S>& T) {
  return {T.R.transpose(), -(T.R.transpose() * T.t)};
}

// Relative error angles, stratified by sample index: exactly 0, 1e-9, 1e-5, around the
// series switches (θ ≈ 0.45 for Log's θ/sin θ, θ = 1 for J_r⁻¹), large, up to π − 1e-3
// (the FD step 1e-5 must not carry the angle across π, where Log jumps).
constexpr std::array<double, 10> kErrorAngles = {0.0, 1e-9, 1e-5, 1e-3, 0.447, 0.448,
                                                 1.0, 2.0, 3.0, kPi - 1e-3};

Pose<double> RandomPose(Sampler& s, int i) {
  return {So3Exp<double>(s.StratifiedRotationVector(i)), s.UniformVector<3>(-3.0, 3.0)};
}

Vec6<double> RandomError(Sampler& s, int i) {
  const double angle = (i % 2 == 0) ? kErrorAngles[(i / 2) % kErrorAngles.size()]
                                    : s.Uniform(0.0, kPi - 1e-3);
  Vec6<double> e;
  e << s.RotationVector(angle), s.UniformVector<3>(-2.0, 2.0);
  return e;
}

enum : std::size_t { kRi = 0, kTi = 1, kRj = 2, kTj = 3, kRz = 4, kTz = 5 };
template <typename S>
using PoseInputs = std::tuple<Mat3<S>, Vec3<S>, Mat3<S>, Vec3<S>, Mat3<S>, Vec3<S>>;

// Which relative pose: E = z⁻¹·x_i⁻¹·x_j (eqs 97, 114) or g2o's E = x_j⁻¹·z·x_i (§5.2).
enum class Form { kNotes, kG2o };

template <Form F>
Pose<double> Relative(const PoseInputs<double>& x) {
  const Pose<double> xi{std::get<kRi>(x), std::get<kTi>(x)};
  const Pose<double> xj{std::get<kRj>(x), std::get<kTj>(x)};
  const Pose<double> z{std::get<kRz>(x), std::get<kTz>(x)};
  if constexpr (F == Form::kNotes) return Inverse(z) * (Inverse(xi) * xj);
  return Inverse(xj) * (z * xi);
}

// Inputs with E = Exp(e) for a chosen e: z = x_i⁻¹·x_j·Exp(e)⁻¹ (or x_j·Exp(e)·x_i⁻¹).
template <Form F>
PoseInputs<double> InputsFor(const Pose<double>& xi, const Pose<double>& xj, const Vec6<double>& e) {
  const Pose<double> E = Se3Exp<double>(e);
  const Pose<double> z = (F == Form::kNotes) ? Inverse(xi) * xj * Inverse(E) : xj * E * Inverse(xi);
  return {xi.R, xi.t, xj.R, xj.t, z.R, z.t};
}

// For the approximate kernels (J = J_r⁻¹(e)·A with J_r⁻¹ ≈ I + ½ad_e, or ≈ I): x_i, x_j of
// x with z re-made for a non-zero e at which the linearization's g = Jᵀ·info·e is still the
// exact gradient of the cost (kernel_harness.h, GradientInputs; the sampler puts these
// kernels at e = 0, where g = 0). The exact g is Aᵀ·J_r⁻¹(e)ᵀ·info·e, J_r⁻¹ a power series
// in ad_e, and ad_eᵀ·u = [−ω×u_ω − v×u_v; −ω×u_v] for e = [ω; v]: for info ∝ I a screw
// e = [a·u; b·u] has ad_eᵀ·e = 0; for any info, e = [0; v] with v an eigenvector of
// info's translation block gives ad_eᵀ·(info·e) = 0. Either way both approximations give
// the exact g (py_tests/families/relative_pose.py, gradient_inputs, says the same).
template <Form F>
PoseInputs<double> GradientInputsFor(const PoseInputs<double>& x, const Mat6<double>& info, Sampler& s) {
  Vec6<double> e = Vec6<double>::Zero();
  if ((info - info(0, 0) * Mat6<double>::Identity()).cwiseAbs().maxCoeff() <= 1e-14 * std::abs(info(0, 0))) {
    const Vec3<double> u = s.UnitVector();
    e << s.Uniform(0.1, 2.0) * u, s.Uniform(-2.0, 2.0) * u;
  } else {
    const Eigen::SelfAdjointEigenSolver<Mat3<double>> eig(info.template bottomRightCorner<3, 3>());
    const int k = std::min(2, static_cast<int>(s.Uniform(0.0, 3.0)));
    e.template tail<3>() = (s.Uniform01() < 0.5 ? -1.0 : 1.0) * s.Uniform(0.5, 2.0) * eig.eigenvectors().col(k);
  }
  return InputsFor<F>({std::get<kRi>(x), std::get<kTi>(x)}, {std::get<kRj>(x), std::get<kTj>(x)}, e);
}

// x ⊞ δ for Jacobian I (0: x_i, 1: x_j), left (Exp(δ)·x) or right (x·Exp(δ)).
template <bool kLeft, std::size_t I, typename D>
PoseInputs<double> RetractPose(PoseInputs<double> x, const D& d) {
  constexpr std::size_t r = I == 0 ? kRi : kRj;
  constexpr std::size_t t = I == 0 ? kTi : kTj;
  const Pose<double> T{std::get<r>(x), std::get<t>(x)};
  const Pose<double> moved = kLeft ? Se3RetractLeft<double>(T, Vec6<double>(d))
                                   : Se3RetractRight<double>(T, Vec6<double>(d));
  std::get<r>(x) = moved.R;
  std::get<t>(x) = moved.t;
  return x;
}

double TranslationScale(const PoseInputs<double>& x) {
  return kPi + std::get<kTi>(x).norm() + std::get<kTj>(x).norm() + std::get<kTz>(x).norm();
}

#define SLAMJAC_POSE_KERNEL(Desc, Kernel, kLeftRetraction, FormValue, ZeroError)               \
  struct Desc : traits::Kernel {                                                             \
    template <std::size_t I, typename D>                                                     \
    static Inputs<double> Retract(Inputs<double> x, const D& d) {                            \
      return RetractPose<kLeftRetraction, I>(x, d);                                          \
    }                                                                                        \
    static Inputs<double> Sample(Sampler& s, int i) {                                        \
      const Pose<double> xi = RandomPose(s, i), xj = RandomPose(s, i + 3);                   \
      Vec6<double> e = RandomError(s, i);                                                    \
      if (ZeroError) e.setZero();                                                            \
      return InputsFor<FormValue>(xi, xj, e);                                                \
    }                                                                                        \
    static Vec6<double> ReferenceResidual(const Inputs<double>& x) {                         \
      return ReferenceLog<double>(Relative<FormValue>(x));                                   \
    }                                                                                        \
    static double ResidualScale(const Inputs<double>& x) { return TranslationScale(x); }     \
    static Inputs<double> GradientInputs(const Inputs<double>& x, const Mat6<double>& info,  \
                                         Sampler& s) {                                       \
      return ZeroError ? GradientInputsFor<FormValue>(x, info, s) : x;                       \
    }                                                                                        \
  }

SLAMJAC_POSE_KERNEL(Se3Left, RelativePoseErrorSe3Left, true, Form::kNotes, false);
SLAMJAC_POSE_KERNEL(Se3Right, RelativePoseErrorSe3Right, false, Form::kNotes, false);
SLAMJAC_POSE_KERNEL(G2o, RelativePoseErrorG2o, true, Form::kG2o, false);
// The approximate kernels equal the exact Jacobians only at e = 0: the generic FD check
// runs there (their growth with |e| is tested below); their linearizations' g check at
// GradientInputsFor's errors.
SLAMJAC_POSE_KERNEL(Approx1, RelativePoseErrorSe3LeftApproximate1, true, Form::kNotes, true);
SLAMJAC_POSE_KERNEL(Approx0, RelativePoseErrorSe3LeftApproximate0, true, Form::kNotes, true);

// Se3Log: ξ = Log(R, t); J_right for T ← T·Exp(δ), J_left for T ← Exp(δ)·T.
struct Log : traits::Se3Log {
  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    const Pose<double> T{std::get<0>(x), std::get<1>(x)};
    const Pose<double> moved =
        I == 0 ? Se3RetractRight<double>(T, Vec6<double>(d)) : Se3RetractLeft<double>(T, Vec6<double>(d));
    return {moved.R, moved.t};
  }
  static Inputs<double> Sample(Sampler& s, int i) {
    const Pose<double> T = Se3Exp<double>(RandomError(s, i));
    return {T.R, T.t};
  }
  static Vec6<double> ReferenceResidual(const Inputs<double>& x) {
    return ReferenceLog<double>({std::get<0>(x), std::get<1>(x)});
  }
  static double ResidualScale(const Inputs<double>& x) { return kPi + std::get<1>(x).norm(); }
};

}  // namespace relative_pose
}  // namespace slamjac_test

namespace rpe = slamjac_test::relative_pose;
SLAMJAC_KERNEL_CASE(Se3Left_double, rpe::Se3Left, double);
SLAMJAC_KERNEL_CASE(Se3Left_float, rpe::Se3Left, float);
SLAMJAC_KERNEL_CASE(Se3Right_double, rpe::Se3Right, double);
SLAMJAC_KERNEL_CASE(Se3Right_float, rpe::Se3Right, float);
SLAMJAC_KERNEL_CASE(G2o_double, rpe::G2o, double);
SLAMJAC_KERNEL_CASE(G2o_float, rpe::G2o, float);
SLAMJAC_KERNEL_CASE(Approx1_double, rpe::Approx1, double);
SLAMJAC_KERNEL_CASE(Approx1_float, rpe::Approx1, float);
SLAMJAC_KERNEL_CASE(Approx0_double, rpe::Approx0, double);
SLAMJAC_KERNEL_CASE(Approx0_float, rpe::Approx0, float);
SLAMJAC_KERNEL_CASE(Se3Log_double, rpe::Log, double);
SLAMJAC_KERNEL_CASE(Se3Log_float, rpe::Log, float);

using RelativePoseCases =
    ::testing::Types<Se3Left_double, Se3Left_float, Se3Right_double, Se3Right_float, G2o_double,
                     G2o_float, Approx1_double, Approx1_float, Approx0_double, Approx0_float,
                     Se3Log_double, Se3Log_float>;
SLAMJAC_KERNEL_TYPED_TESTS(RelativePose, RelativePoseCases);

// ---------------------------------------------------------------------------------------
// The delicate angles, on purpose: relative rotation exactly 0, 1e-9, 1e-5, and up to
// π − 1e-6 (kernel RelativePoseErrorSe3Right). References in long double (ε ≈ 1e-19),
// at the exact inputs the kernel sees: ReferenceLog for the residual, J_r⁻¹ from a matrix
// exponential for the Jacobians (below). Errors are relative to max(1, max|reference|).
// (The finite-difference check at π − 1e-6, with a step that cannot cross π, is in
// py_tests/test_se3.py.)
// ---------------------------------------------------------------------------------------
namespace slamjac_test {
namespace relative_pose {

using LD = long double;
constexpr std::array<double, 8> kDelicate = {0.0, 1e-9, 1e-5, 0.5, 2.0, kPi - 1e-3,
                                             kPi - 1e-5, kPi - 1e-6};

template <typename S>
struct Delicate;
// Measured worst over the eight angles × 25 poses (the [ accuracy ] lines): double
// residual 1.7e-15, Jacobians 1.9e-15; float residual 5e-7, Jacobians 4.9e-7 (a few
// float ulps). Tolerances: 6× / 50× (double), 10× / 20× (float) above those.
template <>
struct Delicate<double> {
  static constexpr double kResidual = 1e-14, kJacobian = 1e-13;
};
template <>
struct Delicate<float> {
  static constexpr double kResidual = 5e-6, kJacobian = 1e-5;
};

template <typename S>
void CheckDelicateAngles() {
  Sampler sampler(7u);
  double worst_r = 0, worst_j = 0;
  for (const double angle : kDelicate) {
    double angle_r = 0, angle_j = 0;
    for (int rep = 0; rep < 25; ++rep) {
      const Pose<double> xi = RandomPose(sampler, rep), xj = RandomPose(sampler, rep + 1);
      Vec6<double> e;
      e << sampler.RotationVector(angle), sampler.UniformVector<3>(-2.0, 2.0);
      const auto x_d = InputsFor<Form::kNotes>(xi, xj, e);
      const auto x_s = CastTuple<S>(x_d);
      const auto x_ld = CastTuple<LD>(x_s);      // the exact inputs S sees
      Mat6<S> Ji, Jj;
      const Vec6<S> r = Se3Right::Call<S>(x_s, &Ji, &Jj);
      // residual vs the long double reference Log
      const Pose<LD> Ti{std::get<kRi>(x_ld), std::get<kTi>(x_ld)};
      const Pose<LD> Tj{std::get<kRj>(x_ld), std::get<kTj>(x_ld)};
      const Pose<LD> Tz{std::get<kRz>(x_ld), std::get<kTz>(x_ld)};
      const Vec6<LD> r_ref = ReferenceLog<LD>(Inverse(Tz) * (Inverse(Ti) * Tj));
      ASSERT_TRUE(r.allFinite()) << "angle " << angle;
      const double err_r = double((r.template cast<LD>() - r_ref).cwiseAbs().maxCoeff() /
                                  std::max<LD>(1, r_ref.cwiseAbs().maxCoeff()));
      angle_r = std::max(angle_r, err_r);
      // Jacobians vs the exact ones in long double, formula-free: for x ← x·Exp(δ),
      // J_j = J_r(e)⁻¹ and J_i = −J_r(e)⁻¹·Ad_{x_j⁻¹x_i} (the identities of kernel.py's
      // Lie-group rule, checked against FD by the typed tests above), with
      // J_r(e) = ∫₀¹ exp(−s·ad_e) ds read from the matrix exponential of [[−ad_e, I], [0, 0]].
      const Mat6<LD> Jr_inv = RightJacobianFromExpm<LD>(r_ref).inverse();
      const Pose<LD> Tji = Inverse(Tj) * Ti;
      const Mat6<LD> ref_i = -Jr_inv * Adjoint<LD>(Tji);
      for (int which = 0; which < 2; ++which) {
        const Mat6<S>& J = which == 0 ? Ji : Jj;
        const Mat6<LD>& ref = which == 0 ? ref_i : Jr_inv;
        ASSERT_TRUE(J.allFinite()) << "angle " << angle;
        const double err_j = double((J.template cast<LD>() - ref).cwiseAbs().maxCoeff() /
                                    std::max<LD>(1, ref.cwiseAbs().maxCoeff()));
        angle_j = std::max(angle_j, err_j);
      }
    }
    std::printf("[ accuracy ] %s relative angle %.17g: residual %.2g, Jacobians %.2g\n",
                Precision<S>::kName, angle, angle_r, angle_j);
    EXPECT_LE(angle_r, Delicate<S>::kResidual) << "angle " << angle;
    EXPECT_LE(angle_j, Delicate<S>::kJacobian) << "angle " << angle;
    worst_r = std::max(worst_r, angle_r);
    worst_j = std::max(worst_j, angle_j);
  }
  std::printf("[ accuracy ] %s worst: residual %.2g, Jacobians %.2g\n",
              Precision<S>::kName, worst_r, worst_j);
}

}  // namespace relative_pose
}  // namespace slamjac_test

TEST(RelativePoseDelicateAngles, Double) { slamjac_test::relative_pose::CheckDelicateAngles<double>(); }
TEST(RelativePoseDelicateAngles, Float) { slamjac_test::relative_pose::CheckDelicateAngles<float>(); }

// ---------------------------------------------------------------------------------------
// Se3Exp and Se3ExpJacobians against long double references that share no formula with
// them: R, t from the matrix exponential of ξ^, J_r(ξ) from the exponential of
// [[−ad_ξ, I], [0, 0]] and J_l(ξ) = J_r(−ξ). At exactly 0, at 1e-9 and 1e-5 rad, around
// the series switch θ² = 1, up to π − 1e-6 and beyond π (Exp has no singularity).
// Errors relative to max(1, max|reference|).
// ---------------------------------------------------------------------------------------
namespace slamjac_test {
namespace relative_pose {

template <typename S>
struct ExpTolerance;
// Measured worst (the [ accuracy ] lines): double 7.5e-16, float 2.4e-7; tolerances
// 13× and 20× above.
template <>
struct ExpTolerance<double> {
  static constexpr double kValue = 1e-14;
};
template <>
struct ExpTolerance<float> {
  static constexpr double kValue = 5e-6;
};

template <typename S>
void CheckExpKernels() {
  constexpr std::array<double, 10> kAngles = {0.0, 1e-9, 1e-5, 0.999, 1.0, 1.001, 2.0,
                                              kPi - 1e-6, 4.0, 6.0};
  Sampler sampler(11u);
  double worst = 0;
  for (const double angle : kAngles) {
    for (int rep = 0; rep < 10; ++rep) {
      Vec6<double> xi_d;
      xi_d << sampler.RotationVector(angle), sampler.UniformVector<3>(-2.0, 2.0);
      const Vec6<S> xi = xi_d.cast<S>();
      const Vec6<LD> xi_ld = xi.template cast<LD>();     // the exact input S sees
      Vec3<S> t;
      const Mat3<S> R = slamjac::Se3Exp<S>(xi, &t);
      Mat6<S> J_l;
      const Mat6<S> J_r = slamjac::Se3ExpJacobians<S>(xi, &J_l);
      const Pose<LD> T_ref = slamjac_test::Se3Exp<LD>(xi_ld);
      const Mat6<LD> Jr_ref = RightJacobianFromExpm<LD>(xi_ld);
      const Mat6<LD> Jl_ref = RightJacobianFromExpm<LD>(Vec6<LD>(-xi_ld));
      ASSERT_TRUE(R.allFinite() && t.allFinite() && J_r.allFinite() && J_l.allFinite())
          << "angle " << angle;
      const auto rel = [](const auto& got, const auto& ref) {
        return double((got.template cast<LD>() - ref).cwiseAbs().maxCoeff() /
                      std::max<LD>(1, ref.cwiseAbs().maxCoeff()));
      };
      const double err = std::max({rel(R, T_ref.R), rel(t, T_ref.t), rel(J_r, Jr_ref),
                                   rel(J_l, Jl_ref)});
      EXPECT_LE(err, ExpTolerance<S>::kValue) << "angle " << angle << " rep " << rep;
      worst = std::max(worst, err);
    }
  }
  std::printf("[ accuracy ] %s Se3Exp/Se3ExpJacobians worst: %.2g\n", Precision<S>::kName, worst);
}

}  // namespace relative_pose
}  // namespace slamjac_test

TEST(Se3ExpKernels, Double) { slamjac_test::relative_pose::CheckExpKernels<double>(); }
TEST(Se3ExpKernels, Float) { slamjac_test::relative_pose::CheckExpKernels<float>(); }

// ---------------------------------------------------------------------------------------
// Log at a rotation of exactly π and just below it: Se3Log and the exact relative-pose
// kernels, double and float. At θ = π, ω and −ω are the same rotation; the kernels
// return ω = π·n with n's component of largest magnitude positive (derive/lie.py,
// so3_log_stable). The poses other than the one carrying E are the identity, so each
// kernel's Log(E) is E's, and its Jacobians are ±J_r(e)⁻¹ times I or Ad_{E⁻¹} (the
// Lie-group rule's identities; J_r from the matrix exponential, in long double, at the
// kernel's own e). References share no formula with the kernels: at π the axis is the
// unit eigenvector of (R + Rᵀ)/2 for its largest eigenvalue (SelfAdjointEigenSolver),
// v = J_l(ω)⁻¹·t by a linear solve with J_l from the matrix exponential.
// ---------------------------------------------------------------------------------------
namespace slamjac_test {
namespace relative_pose {

// E = (R, t) placed as each kernel's Log argument; J_i, J_j as ±J_r⁻¹·(I or Ad_{E⁻¹}).
enum class AtPi { kSe3Log, kRight, kLeft, kG2o };

template <typename S>
void CallAtPi(AtPi which, const Pose<S>& E, Vec6<S>* r, Mat6<S>* J1, Mat6<S>* J2) {
  const Mat3<S> I = Mat3<S>::Identity();
  const Vec3<S> z = Vec3<S>::Zero();
  switch (which) {
    case AtPi::kSe3Log: *r = slamjac::Se3Log<S>(E.R, E.t, J1, J2); break;
    case AtPi::kRight: *r = slamjac::RelativePoseErrorSe3Right<S>(I, z, E.R, E.t, I, z, J1, J2); break;
    case AtPi::kLeft: *r = slamjac::RelativePoseErrorSe3Left<S>(I, z, E.R, E.t, I, z, J1, J2); break;
    case AtPi::kG2o: *r = slamjac::RelativePoseErrorG2o<S>(I, z, I, z, E.R, E.t, J1, J2); break;
  }
}

// The two Jacobians each kernel returns, from J_r(e)⁻¹ and Ad_{E⁻¹} (see above):
// Se3Log: J_right = J_r⁻¹, J_left = J_l⁻¹ = J_r⁻¹·Ad_{E⁻¹}; Right (x_j = E):
// J_i = −J_r⁻¹·Ad_{E⁻¹}, J_j = J_r⁻¹; Left (x_j = E): J_i = −J_r⁻¹·Ad_{E⁻¹},
// J_j = J_r⁻¹·Ad_{E⁻¹}; g2o (z = E, Log(x_j⁻¹·z·x_i), left): J_i = J_r⁻¹,
// J_j = −J_r⁻¹·Ad_{E⁻¹}.
inline void ReferenceJacobiansAtPi(AtPi which, const Mat6<LD>& Jr_inv, const Mat6<LD>& Ad_inv,
                                   Mat6<LD>* J1, Mat6<LD>* J2) {
  switch (which) {
    case AtPi::kSe3Log: *J1 = Jr_inv; *J2 = Jr_inv * Ad_inv; break;
    case AtPi::kRight: *J1 = -Jr_inv * Ad_inv; *J2 = Jr_inv; break;
    case AtPi::kLeft: *J1 = -Jr_inv * Ad_inv; *J2 = Jr_inv * Ad_inv; break;
    case AtPi::kG2o: *J1 = Jr_inv; *J2 = -Jr_inv * Ad_inv; break;
  }
}

template <typename S>
Mat3<S> RotationAbout(const Vec3<S>& n, S angle) {    // Rodrigues
  const Mat3<S> K = Hat<S>(n);
  return Mat3<S>::Identity() + std::sin(angle) * K + (S(1) - std::cos(angle)) * (K * K);
}

// Tolerances (relative to max(1, max|reference|)). At π the axis has a direction error
// ≈ ε and θ is exact: measured worst residual 2.3e-16 / 1.1e-7 and Jacobians 2.8e-16 /
// 1.3e-7 (double / float, GCC 12 -O2); tolerances about 15× above. Below π in float the
// matrix is within rounding of one at π: checked through Exp(ω) = R and |ω| instead of
// the sign.
template <typename S>
struct PiTolerance;
template <>
struct PiTolerance<double> {
  static constexpr double kResidual = 4e-15, kJacobian = 4e-15;
};
template <>
struct PiTolerance<float> {
  static constexpr double kResidual = 2e-6, kJacobian = 2e-6;
};

template <typename S>
void CheckLogAtPi(AtPi which) {
  Sampler sampler(31u);
  std::vector<Vec3<double>> axes = {Vec3<double>::UnitX(), Vec3<double>::UnitY(), Vec3<double>::UnitZ()};
  for (int k = 0; k < 12; ++k) axes.push_back(sampler.UnitVector());
  const Vec3<S> t(S(0.3), S(-0.7), S(0.45));
  double worst_r = 0, worst_j = 0;
  for (const double delta : {0.0, 1e-12, 1e-9}) {
    for (const Vec3<double>& n : axes) {
      // Exactly π: R = 2·n·nᵀ − I, exactly symmetric in S (n_i·n_j = n_j·n_i).
      const Vec3<S> n_s = n.cast<S>();
      const Mat3<S> R = delta == 0.0 ? Mat3<S>(S(2) * n_s * n_s.transpose() - Mat3<S>::Identity())
                                     : RotationAbout<long double>(n.cast<LD>(), LD(kPi) - LD(delta)).cast<S>();
      const Pose<S> E{R, t};
      Vec6<S> r;
      Mat6<S> J1, J2;
      CallAtPi<S>(which, E, &r, &J1, &J2);
      ASSERT_TRUE(r.allFinite() && J1.allFinite() && J2.allFinite()) << "delta " << delta << " axis " << n.transpose();
      const Pose<LD> E_ld{R.template cast<LD>(), t.template cast<LD>()};
      Vec3<LD> w_ref;
      if (delta == 0.0 || std::is_same<S, float>::value) {
        // ±n from the symmetric part; at π the documented sign, else the kernel's own
        // (in float, below π is within rounding of π: either sign is a Log of R)
        const Eigen::SelfAdjointEigenSolver<Mat3<LD>> eig((E_ld.R + E_ld.R.transpose()) / LD(2));
        Vec3<LD> axis = eig.eigenvectors().col(2);
        int k = 0;
        axis.cwiseAbs().maxCoeff(&k);
        if (delta == 0.0) {
          if (axis(k) < 0) axis = -axis;
        } else if (axis.dot(r.template head<3>().template cast<LD>()) < 0) {
          axis = -axis;
        }
        const LD angle = delta == 0.0 ? LD(kPi) : r.template head<3>().template cast<LD>().norm();
        w_ref = angle * axis;
        if (delta != 0.0) {   // float below π: |ω| and Exp(ω) = R instead
          EXPECT_NEAR(double(angle), kPi - delta, 1e-6);
          const Mat3<LD> back = So3Exp<LD>(r.template head<3>().template cast<LD>());
          EXPECT_LE(double((back - E_ld.R).cwiseAbs().maxCoeff()), 1e-6);
        }
      } else {
        w_ref = ReferenceLog<LD>(E_ld).template head<3>();
      }
      Vec6<LD> r_ref;
      r_ref << w_ref, LeftJacobianFromExpm<LD>(w_ref).lu().solve(E_ld.t);
      const double err_r = double((r.template cast<LD>() - r_ref).cwiseAbs().maxCoeff() /
                                  std::max<LD>(1, r_ref.cwiseAbs().maxCoeff()));
      EXPECT_LE(err_r, PiTolerance<S>::kResidual) << "delta " << delta << " axis " << n.transpose()
                                                   << "\n r " << r.transpose() << "\n ref " << r_ref.transpose();
      worst_r = std::max(worst_r, err_r);
      // Jacobians at the kernel's own e (its sign), in long double
      const Mat6<LD> Jr_inv = RightJacobianFromExpm<LD>(r.template cast<LD>()).inverse();
      const Mat6<LD> Ad_inv = Adjoint<LD>(Inverse(E_ld));
      Mat6<LD> ref1, ref2;
      ReferenceJacobiansAtPi(which, Jr_inv, Ad_inv, &ref1, &ref2);
      for (const auto& pair : {std::make_pair(&J1, &ref1), std::make_pair(&J2, &ref2)}) {
        const double err_j = double((pair.first->template cast<LD>() - *pair.second).cwiseAbs().maxCoeff() /
                                    std::max<LD>(1, pair.second->cwiseAbs().maxCoeff()));
        EXPECT_LE(err_j, PiTolerance<S>::kJacobian) << "delta " << delta << " axis " << n.transpose();
        worst_j = std::max(worst_j, err_j);
      }
    }
  }
  std::printf("[ accuracy ] %s Log at and just below π (kernel %d): residual %.2g, Jacobians %.2g\n",
              Precision<S>::kName, static_cast<int>(which), worst_r, worst_j);
}

}  // namespace relative_pose
}  // namespace slamjac_test

namespace {
using slamjac_test::relative_pose::AtPi;
using slamjac_test::relative_pose::CheckLogAtPi;
}  // namespace
TEST(LogAtPi, Se3LogDouble) { CheckLogAtPi<double>(AtPi::kSe3Log); }
TEST(LogAtPi, Se3LogFloat) { CheckLogAtPi<float>(AtPi::kSe3Log); }
TEST(LogAtPi, RightDouble) { CheckLogAtPi<double>(AtPi::kRight); }
TEST(LogAtPi, RightFloat) { CheckLogAtPi<float>(AtPi::kRight); }
TEST(LogAtPi, LeftDouble) { CheckLogAtPi<double>(AtPi::kLeft); }
TEST(LogAtPi, LeftFloat) { CheckLogAtPi<float>(AtPi::kLeft); }
TEST(LogAtPi, G2oDouble) { CheckLogAtPi<double>(AtPi::kG2o); }
TEST(LogAtPi, G2oFloat) { CheckLogAtPi<float>(AtPi::kG2o); }
