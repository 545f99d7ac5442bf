// IMU kernels (generated/cpp/include/slamjac/imu/): ImuError and ImuErrorWeighted against
// central finite differences under the documented update (p ← p + δp, q ← q ⊗ Exp(δθ),
// v and biases additive), against an independent residual (Eigen's quaternion product
// and rotation matrix), for consistency across requested-Jacobian subsets, in double and
// float (kernel_harness.h); then ImuPreintegrationStep's F and V against central finite
// differences of the step on the error state, and the propagation helper against the
// dense products.
#include <array>
#include <cmath>
#include <cstddef>
#include <tuple>
#include <type_traits>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "slamjac/imu/imu_error.h"
#include "slamjac/imu/imu_error_weighted.h"
#include "slamjac/imu/imu_preintegration_step.h"
#include "slamjac/imu/imu_propagation.h"

#include "kernel_harness.h"
#include "kernel_traits/imu.h"
#include "manifold_fd.h"

namespace slamjac_test {
namespace imu {

template <typename S>
using Vec15 = Eigen::Matrix<S, 15, 1>;
template <typename S>
using Mat15 = Eigen::Matrix<S, 15, 15>;
template <typename S>
using Quat = Eigen::Quaternion<S>;

template <typename S>
using ErrorInputs = std::tuple<Vec3<S>, Quat<S>, Vec3<S>, Vec3<S>, Vec3<S>,    // i
                               Vec3<S>, Quat<S>, Vec3<S>, Vec3<S>, Vec3<S>,    // j
                               Vec3<S>, Vec3<S>, Quat<S>, Vec3<S>, Vec3<S>,    // α β γ b_lin
                               Mat3<S>, Mat3<S>, Mat3<S>, Mat3<S>, Mat3<S>,    // J blocks
                               S, Vec3<S>>;                                    // Δt, g^w
enum : std::size_t { kPi_ = 0, kQi, kVi, kBai, kBgi, kPj, kQj, kVj, kBaj, kBgj, kAlpha, kBeta,
                     kGamma, kBaLin, kBgLin, kJaBa, kJaBg, kJbBa, kJbBg, kJgBg, kDt, kG };

Mat3<double> UniformMat3(Sampler& s, double lo, double hi) {
  Mat3<double> M;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) M(r, c) = s.Uniform(lo, hi);
  return M;
}

// As py_tests/families/imu.py: random states; q_j = q_i ⊗ γ̂_c ⊗ Exp(ε), ε ~ 0.05 rad, so
// the error quaternion has w > 0 (negated for i % 4 == 3: the same rotation, e_θ of the
// other sign); bias changes small for even i, up to ~1 rad/s for odd i (Exp's closed form).
ErrorInputs<double> SampleError(Sampler& s, int i) {
  ErrorInputs<double> x;
  auto v = [&s](double lo, double hi) { return s.UniformVector<3>(lo, hi); };
  std::get<kPi_>(x) = v(-5, 5);
  std::get<kVi>(x) = v(-3, 3);
  std::get<kBai>(x) = v(-0.2, 0.2);
  std::get<kBgi>(x) = v(-0.05, 0.05);
  std::get<kPj>(x) = v(-5, 5);
  std::get<kVj>(x) = v(-3, 3);
  std::get<kBaj>(x) = v(-0.2, 0.2);
  std::get<kBgj>(x) = v(-0.05, 0.05);
  std::get<kAlpha>(x) = v(-3, 3);
  std::get<kBeta>(x) = v(-3, 3);
  std::get<kBaLin>(x) = v(-0.2, 0.2);
  std::get<kBgLin>(x) = (i % 2 == 1) ? v(-1, 1) : v(-0.05, 0.05);
  std::get<kJaBa>(x) = UniformMat3(s, -1, 1);
  std::get<kJaBg>(x) = UniformMat3(s, -1, 1);
  std::get<kJbBa>(x) = UniformMat3(s, -1, 1);
  std::get<kJbBg>(x) = UniformMat3(s, -1, 1);
  std::get<kJgBg>(x) = UniformMat3(s, -1, 1);
  std::get<kDt>(x) = s.Uniform(0.01, 0.5);
  std::get<kG>(x) = s.UnitVector() * 9.81;
  std::get<kQi>(x) = (i % 2 == 0) ? QuatExp<double>(s.StratifiedRotationVector(i / 2)) : s.UnitQuaternion();
  std::get<kGamma>(x) = s.UnitQuaternion();
  const Quat<double> gamma_c =
      std::get<kGamma>(x) *
      QuatExp<double>(Vec3<double>(std::get<kJgBg>(x) * (std::get<kBgi>(x) - std::get<kBgLin>(x))));
  const Vec3<double> eps(0.05 * s.Normal(), 0.05 * s.Normal(), 0.05 * s.Normal());
  Quat<double> q_j = std::get<kQi>(x) * gamma_c * QuatExp<double>(eps);
  if (i % 4 == 3) q_j.coeffs() = -q_j.coeffs();
  std::get<kQj>(x) = q_j;
  return x;
}

// e of eq 174 with the bias correction, by Eigen's quaternion algebra.
Vec15<double> ReferenceError(const ErrorInputs<double>& x) {
  const Vec3<double> dba = std::get<kBai>(x) - std::get<kBaLin>(x);
  const Vec3<double> dbg = std::get<kBgi>(x) - std::get<kBgLin>(x);
  const Vec3<double> alpha_c = std::get<kAlpha>(x) + std::get<kJaBa>(x) * dba + std::get<kJaBg>(x) * dbg;
  const Vec3<double> beta_c = std::get<kBeta>(x) + std::get<kJbBa>(x) * dba + std::get<kJbBg>(x) * dbg;
  const Quat<double> gamma_c = std::get<kGamma>(x) * QuatExp<double>(Vec3<double>(std::get<kJgBg>(x) * dbg));
  const double dt = std::get<kDt>(x);
  const Vec3<double>& g = std::get<kG>(x);
  const Mat3<double> RiT = std::get<kQi>(x).toRotationMatrix().transpose();
  const Quat<double> e_q = gamma_c.conjugate() * std::get<kQi>(x).conjugate() * std::get<kQj>(x);
  Vec15<double> e;
  e << RiT * (std::get<kPj>(x) - std::get<kPi_>(x) - std::get<kVi>(x) * dt + 0.5 * g * dt * dt) - alpha_c,
      2.0 * e_q.vec(), RiT * (std::get<kVj>(x) - std::get<kVi>(x) + g * dt) - beta_c,
      std::get<kBaj>(x) - std::get<kBai>(x), std::get<kBgj>(x) - std::get<kBgi>(x);
  return e;
}

// The terms e is a sum or difference of (as the Python family's scale()).
double ErrorScale(const ErrorInputs<double>& x) {
  const double dt = std::get<kDt>(x);
  const double db = (std::get<kBai>(x) - std::get<kBaLin>(x)).cwiseAbs().sum() +
                    (std::get<kBgi>(x) - std::get<kBgLin>(x)).cwiseAbs().sum();
  const double blocks = std::get<kJaBa>(x).cwiseAbs().sum() + std::get<kJaBg>(x).cwiseAbs().sum() +
                        std::get<kJbBa>(x).cwiseAbs().sum() + std::get<kJbBg>(x).cwiseAbs().sum();
  return std::get<kPi_>(x).cwiseAbs().sum() + std::get<kPj>(x).cwiseAbs().sum() +
         (std::get<kVi>(x).cwiseAbs().sum() + std::get<kVj>(x).cwiseAbs().sum()) * (1 + dt) +
         std::get<kG>(x).cwiseAbs().sum() * (dt + dt * dt) + std::get<kAlpha>(x).cwiseAbs().sum() +
         std::get<kBeta>(x).cwiseAbs().sum() + blocks * db + 4.0;
}

// x ⊞ δ for Jacobian I of the error, on the inputs starting at `first` (p or v).
template <std::size_t I, std::size_t Offset, typename Tuple, typename D>
void RetractError(Tuple& x, const D& d) {
  if constexpr (I == 0 || I == 2) {
    constexpr std::size_t p = Offset + (I == 0 ? kPi_ : kPj);
    std::get<p>(x) += d.template head<3>();
    std::get<p + 1>(x) = QuatRetractRight<double>(std::get<p + 1>(x), Vec3<double>(d.template tail<3>()));
  } else {
    constexpr std::size_t v = Offset + (I == 1 ? kVi : kVj);
    std::get<v>(x) += d.template segment<3>(0);
    std::get<v + 1>(x) += d.template segment<3>(3);
    std::get<v + 2>(x) += d.template segment<3>(6);
  }
}

struct Error : traits::ImuError {
  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    RetractError<I, 0>(x, d);
    return x;
  }
  static Inputs<double> Sample(Sampler& s, int i) { return SampleError(s, i); }
  static Vec15<double> ReferenceResidual(const Inputs<double>& x) { return ReferenceError(x); }
  static double ResidualScale(const Inputs<double>& x) { return ErrorScale(x); }
};

// (the helpers above take ErrorInputs: the kernels.json types must be those)
static_assert(std::is_same_v<Error::Inputs<double>, ErrorInputs<double>>);

struct Weighted : traits::ImuErrorWeighted {
  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    RetractError<I, 1>(x, d);
    return x;
  }
  // W: upper triangular, entries in [−0.5, 0.5] plus 3·I (a square-root information).
  static Inputs<double> Sample(Sampler& s, int i) {
    Mat15<double> W = Mat15<double>::Zero();
    for (int r = 0; r < 15; ++r)
      for (int c = r; c < 15; ++c) W(r, c) = s.Uniform(-0.5, 0.5) + (r == c ? 3.0 : 0.0);
    return std::tuple_cat(std::make_tuple(W), SampleError(s, i));
  }
  static ErrorInputs<double> Unweighted(const Inputs<double>& x) {
    return std::apply([](const auto&, const auto&... rest) { return std::make_tuple(rest...); }, x);
  }
  static Vec15<double> ReferenceResidual(const Inputs<double>& x) {
    return std::get<0>(x) * ReferenceError(Unweighted(x));
  }
  static double ResidualScale(const Inputs<double>& x) {
    return ErrorScale(Unweighted(x)) * std::get<0>(x).cwiseAbs().rowwise().sum().maxCoeff();
  }
};

}  // namespace imu
}  // namespace slamjac_test

namespace it = slamjac_test::imu;
SLAMJAC_KERNEL_CASE(Error_double, it::Error, double);
SLAMJAC_KERNEL_CASE(Error_float, it::Error, float);
SLAMJAC_KERNEL_CASE(Weighted_double, it::Weighted, double);
SLAMJAC_KERNEL_CASE(Weighted_float, it::Weighted, float);
using ImuCases = ::testing::Types<Error_double, Error_float, Weighted_double, Weighted_float>;
SLAMJAC_KERNEL_TYPED_TESTS(Imu, ImuCases);

// --- the preintegration step: F and V against FD on the error state ----------------------
namespace {
using slamjac_test::Mat3;
using slamjac_test::QuatExp;
using slamjac_test::Vec3;
using Mat15d = Eigen::Matrix<double, 15, 15>;
using Mat15x18d = Eigen::Matrix<double, 15, 18>;

struct StepInput {
  Vec3<double> alpha, beta;
  Eigen::Quaterniond gamma;
  Vec3<double> acc0, gyr0, acc1, gyr1, ba, bg;
  double dt;
};

StepInput SampleStep(slamjac_test::Sampler& s) {
  StepInput x;
  x.alpha = s.UniformVector<3>(-3, 3);
  x.beta = s.UniformVector<3>(-3, 3);
  x.gamma = s.UnitQuaternion();
  x.acc0 = s.UniformVector<3>(-20, 20);
  x.gyr0 = s.UniformVector<3>(-3, 3);
  x.acc1 = s.UniformVector<3>(-20, 20);
  x.gyr1 = s.UniformVector<3>(-3, 3);
  x.ba = s.UniformVector<3>(-0.3, 0.3);
  x.bg = s.UniformVector<3>(-0.1, 0.1);
  x.dt = std::exp(s.Uniform(std::log(1e-3), std::log(0.1)));
  return x;
}

template <typename S>
void Step(const StepInput& x, Vec3<S>* alpha, Vec3<S>* beta, Eigen::Quaternion<S>* gamma,
          Eigen::Matrix<S, 15, 15>* F = nullptr, Eigen::Matrix<S, 15, 18>* V = nullptr) {
  *alpha = slamjac::ImuPreintegrationStep<S>(
      x.alpha.cast<S>(), x.beta.cast<S>(), x.gamma.cast<S>(), x.acc0.cast<S>(), x.gyr0.cast<S>(),
      x.acc1.cast<S>(), x.gyr1.cast<S>(), x.ba.cast<S>(), x.bg.cast<S>(), S(x.dt), beta, gamma, F, V);
}

// The error state at t+1 of the step on x ⊞ δx with readings â − n, relative to the step
// on x: [α'(δ) − α', 2·vec(γ'⁻¹ ⊗ γ'(δ)), β'(δ) − β', δb + n_b·δt] (derive/errors/imu.py).
Eigen::Matrix<double, 15, 1> ErrorAfter(const StepInput& x, const Eigen::Matrix<double, 33, 1>& d) {
  StepInput y = x;
  y.alpha += d.segment<3>(0);
  y.gamma = slamjac_test::QuatRetractRight<double>(x.gamma, Vec3<double>(d.segment<3>(3)));
  y.beta += d.segment<3>(6);
  y.ba += d.segment<3>(9);
  y.bg += d.segment<3>(12);
  y.acc0 -= d.segment<3>(15);
  y.gyr0 -= d.segment<3>(18);
  y.acc1 -= d.segment<3>(21);
  y.gyr1 -= d.segment<3>(24);
  Vec3<double> a0, b0, a1, b1;
  Eigen::Quaterniond q0, q1;
  Step<double>(x, &a0, &b0, &q0);
  Step<double>(y, &a1, &b1, &q1);
  Eigen::Matrix<double, 15, 1> e;
  e << a1 - a0, 2.0 * (q0.conjugate() * q1).vec(), b1 - b0,
      d.segment<3>(9) + d.segment<3>(27) * x.dt, d.segment<3>(12) + d.segment<3>(30) * x.dt;
  return e;
}

// F and V of the double and float kernels against the Richardson central difference (in
// double) of ErrorAfter, relative to max(1, max|FD|) as the harness: double 1e-6, float
// 1e-4 (kernel_harness.h's reasoning; measured worst printed).
template <typename S>
void CheckStepFV(double tol) {
  slamjac_test::Sampler s(77u);
  double worst = 0.0;
  for (int i = 0; i < 300; ++i) {
    StepInput x = SampleStep(s);
    if constexpr (std::is_same_v<S, float>) {      // the float-rounded inputs, in double
      auto r = [](Vec3<double>& v) { v = v.cast<float>().cast<double>(); };
      r(x.alpha); r(x.beta); r(x.acc0); r(x.gyr0); r(x.acc1); r(x.gyr1); r(x.ba); r(x.bg);
      x.gamma = x.gamma.cast<float>().cast<double>();
      x.dt = static_cast<double>(static_cast<float>(x.dt));
    }
    Vec3<S> a, b;
    Eigen::Quaternion<S> g;
    Eigen::Matrix<S, 15, 15> F;
    Eigen::Matrix<S, 15, 18> V;
    Step<S>(x, &a, &b, &g, &F, &V);
    const auto fd = slamjac_test::RichardsonCentralDifference<15, 33>(
        [&x](const Eigen::Matrix<double, 33, 1>& d) { return ErrorAfter(x, d); }, 1e-5);
    const Mat15d F_fd = fd.template leftCols<15>();
    const Mat15x18d V_fd = fd.template rightCols<18>();
    const double eF = (F.template cast<double>() - F_fd).cwiseAbs().maxCoeff() /
                      std::max(1.0, F_fd.cwiseAbs().maxCoeff());
    const double eV = (V.template cast<double>() - V_fd).cwiseAbs().maxCoeff() /
                      std::max(1.0, V_fd.cwiseAbs().maxCoeff());
    worst = std::max({worst, eF, eV});
    EXPECT_LE(eF, tol) << "F at sample " << i;
    EXPECT_LE(eV, tol) << "V at sample " << i;
  }
  std::printf("[   stats  ] ImuPreintegrationStep F, V vs FD: worst normalised error %.3g\n", worst);
}

TEST(ImuPreintegrationStep, FAndVMatchFiniteDifferencesDouble) { CheckStepFV<double>(1e-6); }
TEST(ImuPreintegrationStep, FAndVMatchFiniteDifferencesFloat) { CheckStepFV<float>(1e-4); }

// γ' is returned as an Eigen::Quaternion: γ ⊗ Exp(ω̄δt) with Exp through Eigen::AngleAxis.
TEST(ImuPreintegrationStep, GammaNextIsGammaTimesExp) {
  slamjac_test::Sampler s(79u);
  for (int i = 0; i < 200; ++i) {
    const StepInput x = SampleStep(s);
    Vec3<double> a, b;
    Eigen::Quaterniond g;
    Step<double>(x, &a, &b, &g);
    const Vec3<double> w = 0.5 * (x.gyr0 + x.gyr1) - x.bg;
    const Eigen::Quaterniond ref = x.gamma * QuatExp<double>(Vec3<double>(w * x.dt));
    EXPECT_LE((g.coeffs() - ref.coeffs()).cwiseAbs().maxCoeff(), 1e-15) << i;
  }
}

// The helper's block-sparse products against the dense ones, with F, V from the kernel.
TEST(ImuPropagate, EqualsDenseProducts) {
  slamjac_test::Sampler s(78u);
  for (int i = 0; i < 100; ++i) {
    const StepInput x = SampleStep(s);
    Vec3<double> a, b;
    Eigen::Quaterniond g;
    Mat15d F;
    Mat15x18d V;
    Step<double>(x, &a, &b, &g, &F, &V);
    Mat15d J, A;
    for (int r = 0; r < 15; ++r)
      for (int c = 0; c < 15; ++c) {
        J(r, c) = s.Normal();
        A(r, c) = s.Normal();
      }
    const Mat15d P = A * A.transpose();
    Eigen::Matrix<double, 18, 1> q;
    for (int k = 0; k < 18; ++k) q(k) = s.Uniform(1e-6, 1e-2);
    Mat15d J1 = J, P1 = P;
    slamjac::ImuPropagate<double>(F, V, q, &J1, &P1);
    const Mat15d J_dense = F * J;
    const Mat15d P_dense = F * P * F.transpose() + V * q.asDiagonal() * V.transpose();
    EXPECT_LE((J1 - J_dense).cwiseAbs().maxCoeff(), 1e-13 * J_dense.cwiseAbs().maxCoeff()) << i;
    EXPECT_LE((P1 - P_dense).cwiseAbs().maxCoeff(), 1e-13 * P_dense.cwiseAbs().maxCoeff()) << i;
  }
}
}  // namespace
