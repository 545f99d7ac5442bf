// Photometric kernels (generated/cpp/include/slamjac/photometric/): HostToTargetWarp,
// PhotometricError (the caller samples the target image) and PhotometricErrorBilinear,
// against central finite differences under the perturbation each header documents,
// against an independent residual, and for consistency across requested-Jacobian
// subsets; plus the relations the headers document (point at infinity, e = I1 − I2 with
// Jacobians −∇I2·∂p2/∂(·)). Tolerances and the float strategy: kernel_harness.h.
//
// Everything on the reference side is written here by hand: the warp in its textbook
// form p2 = π(R·(K⁻¹[p1; 1]/ρ) + t) (ρ > 0) or π(R·K⁻¹[p1; 1]) (ρ = 0), a synthetic
// target image (a sum of plane waves, values ≈ 10–245, |∇I| ≲ 11 per px), and bilinear
// interpolation in the Σ (1 − a)(1 − b)·I00 + … form.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <tuple>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "slamjac/photometric/host_to_target_warp.h"
#include "slamjac/photometric/photometric_error.h"
#include "slamjac/photometric/photometric_error_bilinear.h"

#include "kernel_harness.h"
#include "kernel_traits/photometric.h"
#include "manifold_fd.h"

namespace slamjac_test {
namespace photometric {

// --- the synthetic target image -------------------------------------------------------
// I(u, v) = 128 + Σ_k a_k·sin(2π·(u cos θ_k + v sin θ_k)/λ_k + φ_k): the same image as
// py_tests/families/photometric.py.
struct Wave {
  double a, lambda, theta, phi;
};
constexpr std::array<Wave, 4> kWaves = {{{50.0, 160.0, 0.3, 0.1},
                                         {30.0, 90.0, 1.9, 1.3},
                                         {20.0, 55.0, -0.8, 2.2},
                                         {12.0, 30.0, 2.6, -0.7}}};

double Image(const Vec2<double>& p, Vec2<double>* grad = nullptr) {
  double value = 128.0;
  if (grad != nullptr) grad->setZero();
  for (const Wave& w : kWaves) {
    const Vec2<double> k =
        (2.0 * kPi / w.lambda) * Vec2<double>(std::cos(w.theta), std::sin(w.theta));
    const double phase = k.dot(p) + w.phi;
    value += w.a * std::sin(phase);
    if (grad != nullptr) *grad += w.a * std::cos(phase) * k;
  }
  return value;
}

// --- the warp, independently -------------------------------------------------------------
Vec3<double> Ray(const Vec2<double>& p1, const Vec4<double>& c) {
  return Vec3<double>((p1(0) - c(2)) / c(0), (p1(1) - c(3)) / c(1), 1.0);
}

Vec2<double> ReferenceWarp(const Mat3<double>& R, const Vec3<double>& t, const Vec2<double>& p1,
                           double rho, const Vec4<double>& c) {
  if (rho == 0.0) return PinholeProject<double>(R * Ray(p1, c), c);  // the direction
  const Vec3<double> X_host = Ray(p1, c) / rho;
  return PinholeProject<double>(R * X_host + t, c);
}

// Size of the terms p2 is computed from: the pixels, the principal point and
// f·(|K⁻¹[p1; 1]| + ρ|t| + |ρX'|)/|ρZ'|.
double WarpScale(const Mat3<double>& R, const Vec3<double>& t, const Vec2<double>& p1, double rho,
                 const Vec4<double>& c) {
  const Vec3<double> ray = Ray(p1, c);
  const Vec3<double> Xs = R * ray + rho * t;
  return p1.cwiseAbs().maxCoeff() + std::max(std::abs(c(2)), std::abs(c(3))) +
         std::max(std::abs(c(0)), std::abs(c(1))) * (ray.norm() + rho * t.norm() + Xs.norm()) /
             std::abs(Xs(2));
}

double Bilinear(const Vec2<double>& corner, const Vec4<double>& patch, const Vec2<double>& p2) {
  const double a = p2(0) - corner(0), b = p2(1) - corner(1);
  return (1 - a) * (1 - b) * patch(0) + a * (1 - b) * patch(1) + (1 - a) * b * patch(2) +
         a * b * patch(3);
}

Vec4<double> Patch(const Vec2<double>& corner) {
  return Vec4<double>(Image(corner), Image(corner + Vec2<double>(1, 0)),
                      Image(corner + Vec2<double>(0, 1)), Image(corner + Vec2<double>(1, 1)));
}

// --- sampling ----------------------------------------------------------------------------
struct WarpSample {
  Mat3<double> R;
  Vec3<double> t;
  Vec2<double> p1;
  double rho;
  Vec4<double> c;
  double I1, I2;
  Vec2<double> grad, corner;
  Vec4<double> patch;
};

bool InFront(const Vec3<double>& Xs, double fov) {
  return Xs(2) > 0.05 * Xs.norm() && std::abs(Xs(0)) <= fov * Xs(2) &&
         std::abs(Xs(1)) <= fov * Xs(2);
}

// As py_tests/families/photometric.py: image sizes 320×240 … 1920×1080, cx, cy within ±10%
// of the centre, fx = width·[0.45, 1.1], fy/fx ∈ [0.9, 0.995] ∪ [1.005, 1.1]; host pixels
// over the whole image (corners at i % 50 = 1…4); ρ log-uniform in [1/100, 1/0.3], and
// 0 (a point at infinity) at i % 13 = 5 unless the rotation is below 1e-2 rad (there
// J_intrinsics → 0: the degenerate case, tested on its own below); rotation angles
// stratified (Sampler::StratifiedAngle: 0, 1e-8, 1e-4, …, π). A baseline |t_i| ≤ 1 m when
// the point is then in front of the target (Z' ≥ 0.25 m, |X'/Z'|, |Y'/Z'| ≤ 1.2) with
// ρ-curvature κ = |t|/|ρZ'| ≤ 20, else t puts it at a random place in front at ½–2× the
// host depth (raising ρ until κ ≤ 20: with a plain central difference at h = 1e-5 the
// truncation h²κ²/6 relative then stays ≲ 1e-8). Points at infinity get their rotation
// halved until their direction is in front.
WarpSample SampleWarp(Sampler& s, int i) {
  static constexpr std::array<std::array<double, 2>, 6> kSizes = {
      {{640, 480}, {752, 480}, {1280, 720}, {320, 240}, {1920, 1080}, {1024, 768}}};
  constexpr double kKappa = 20.0;
  WarpSample out;
  const auto& size = kSizes[static_cast<std::size_t>(s.Uniform01() * 6.0) % 6];
  const double fx = size[0] * s.Uniform(0.45, 1.1);
  const double fy = fx * (s.Uniform01() < 0.5 ? s.Uniform(0.9, 0.995) : s.Uniform(1.005, 1.1));
  out.c << fx, fy, size[0] / 2 * s.Uniform(0.9, 1.1), size[1] / 2 * s.Uniform(0.9, 1.1);
  out.p1 << s.Uniform(0, size[0]), s.Uniform(0, size[1]);
  if (i % 50 >= 1 && i % 50 <= 4) {
    const int k = i % 50 - 1;
    out.p1 << (k & 1 ? size[0] : 0.0), (k & 2 ? size[1] : 0.0);
  }
  out.rho = 1.0 / std::exp(s.Uniform(std::log(0.3), std::log(100.0)));
  Vec3<double> w = s.StratifiedRotationVector(i);
  if (i % 13 == 5 && w.norm() >= 1e-2) out.rho = 0.0;
  out.R = So3Exp<double>(w);
  const Vec3<double> ray = Ray(out.p1, out.c);
  if (out.rho == 0.0) {
    for (int k = 0; k < 60 && !InFront(out.R * ray, 1.5); ++k) {
      w *= 0.5;
      out.R = So3Exp<double>(w);
    }
  }
  out.t = s.UniformVector<3>(-1.0, 1.0);
  const Vec3<double> Xs = out.R * ray + out.rho * out.t;
  if (out.rho > 0 && !(InFront(Xs, 1.2) && Xs(2) >= 0.25 * out.rho &&
                       out.t.norm() <= kKappa * std::abs(Xs(2)))) {
    const double m = std::exp(s.Uniform(std::log(0.5), std::log(2.0)));
    const Vec3<double> d(s.Uniform(-0.8, 0.8), s.Uniform(-0.6, 0.6), 1.0);
    for (int k = 0; k < 60; ++k) {
      const double depth = std::max(m / out.rho, 0.25);
      out.t = d * depth - out.R * (ray / out.rho);
      if (out.t.norm() <= kKappa * out.rho * depth) break;
      out.rho *= 1.25;  // t scales as 1/ρ, ρZ' stays: κ falls as 1/ρ
    }
  }
  const Vec2<double> p2 = ReferenceWarp(out.R, out.t, out.p1, out.rho, out.c);
  out.I2 = Image(p2, &out.grad);
  out.I1 = std::clamp(out.I2 + 6.0 * s.Normal(), 0.0, 255.0);
  out.corner << std::floor(p2(0)), std::floor(p2(1));
  out.patch = Patch(out.corner);
  return out;
}

enum : std::size_t { kR = 0, kT = 1, kP1 = 2, kRho = 3, kC = 4, kI1 = 5, kI2 = 6, kGrad = 7 };
enum : std::size_t { kCorner = 6, kPatch = 7 };

// Applies Jacobian I's documented perturbation to the shared inputs (R, t, ρ, c):
// I = 0: T ← Exp(δξ)·T through the 4×4 matrix exponential; I = 1: ρ ← ρ + δρ;
// I = 2: c ← c + δc.
template <std::size_t I, typename Tuple, typename D>
void RetractShared(Tuple& x, const D& d) {
  if constexpr (I == 0) {
    const Pose<double> T = Se3RetractLeft<double>({std::get<kR>(x), std::get<kT>(x)}, Vec6<double>(d));
    std::get<kR>(x) = T.R;
    std::get<kT>(x) = T.t;
  } else if constexpr (I == 1) {
    std::get<kRho>(x) += d(0);
  } else {
    std::get<kC>(x) += d;
  }
}

template <typename Tuple>
Vec2<double> WarpOf(const Tuple& x) {
  return ReferenceWarp(std::get<kR>(x), std::get<kT>(x), std::get<kP1>(x), std::get<kRho>(x),
                       std::get<kC>(x));
}
template <typename Tuple>
double WarpScaleOf(const Tuple& x) {
  return WarpScale(std::get<kR>(x), std::get<kT>(x), std::get<kP1>(x), std::get<kRho>(x),
                   std::get<kC>(x));
}

// Bounds on |∂p2/∂(·)| for Jacobian I (0: pose, 1: ρ, 2: intrinsics), with r = |ρX'|/|ρZ'|
// and f = max(fx, fy): pose ≲ f·(1 + r²) + f·ρ·(1 + r)/|ρZ'|, ρ ≲ f·|t|·(1 + r)/|ρZ'|,
// intrinsics ≲ 1 + r + WarpScale/min(fx, fy). The photometric Jacobians are dot products
// −∇I·∂p2/∂(·) of these with the image gradient; they can cancel far below |∇I|·|∂p2|
// (measured: a float J_rho of 2.7 from terms ≈ 2e3, 1.5e-3 relative error), so their
// JacobianScale is |∇I|₁ times this bound (kernel_harness.h).
template <std::size_t I, typename Tuple>
double WarpJacobianSize(const Tuple& x) {
  const Vec4<double>& c = std::get<kC>(x);
  const double rho = std::get<kRho>(x);
  const Vec3<double>& t = std::get<kT>(x);
  const Vec3<double> Xs = std::get<kR>(x) * Ray(std::get<kP1>(x), c) + rho * t;
  const double z = std::abs(Xs(2));
  const double r = Xs.norm() / z;
  const double f = std::max(std::abs(c(0)), std::abs(c(1)));
  if constexpr (I == 0) {
    return f * (1 + r * r) + f * rho * (1 + r) / z;
  } else if constexpr (I == 1) {
    return f * t.norm() * (1 + r) / z;
  } else {
    return 1 + r + WarpScaleOf(x) / std::min(std::abs(c(0)), std::abs(c(1)));
  }
}

// HostToTargetWarp: p2; J_pose for T ← Exp(δξ)·T, J_rho for ρ ← ρ + δρ, J_intrinsics for
// c ← c + δc.
struct Warp : traits::HostToTargetWarp {
  template <typename S>
  using Jacobians =
      std::tuple<Eigen::Matrix<S, 2, 6>, Eigen::Matrix<S, 2, 1>, Eigen::Matrix<S, 2, 4>>;

  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    RetractShared<I>(x, d);
    return x;
  }
  static Inputs<double> Sample(Sampler& s, int i) {
    const WarpSample w = SampleWarp(s, i);
    return {w.R, w.t, w.p1, w.rho, w.c};
  }
  static Vec2<double> ReferenceResidual(const Inputs<double>& x) { return WarpOf(x); }
  static double ResidualScale(const Inputs<double>& x) { return WarpScaleOf(x); }
};

// PhotometricError: e = I1 − I2 with I2, ∇I2 sampled by the caller at the current p2. The
// kernel's Jacobians are documented exact for that local linear model of the image, so
// the FD evaluates e at x ⊞ δ with I2 ← I2 + ∇I2·(p2(x ⊞ δ) − p2(x)), ∇I2 kept, p2 from
// the reference warp: its derivative is −∇I2·∂p2/∂δ, the contract. (Re-sampling the
// synthetic image instead would add the image's own curvature to the FD error.)
struct Photometric : traits::PhotometricError {
  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    const Vec2<double> before = WarpOf(x);
    RetractShared<I>(x, d);
    std::get<kI2>(x) += std::get<kGrad>(x).dot(WarpOf(x) - before);
    return x;
  }
  static Inputs<double> Sample(Sampler& s, int i) {
    const WarpSample w = SampleWarp(s, i);
    return {w.R, w.t, w.p1, w.rho, w.c, w.I1, w.I2, w.grad};
  }
  static Eigen::Matrix<double, 1, 1> ReferenceResidual(const Inputs<double>& x) {
    return Eigen::Matrix<double, 1, 1>(std::get<kI1>(x) - std::get<kI2>(x));
  }
  template <std::size_t I>
  static double JacobianScale(const Inputs<double>& x) {
    return std::get<kGrad>(x).cwiseAbs().sum() * WarpJacobianSize<I>(x);
  }
  // e's own terms are I1 and I2; its FD moves I2 by ∇I2·δp2, whose rounding is that of p2.
  static double ResidualScale(const Inputs<double>& x) {
    return std::abs(std::get<kI1>(x)) + std::abs(std::get<kI2>(x)) +
           std::get<kGrad>(x).cwiseAbs().sum() * WarpScaleOf(x);
  }
};

// PhotometricErrorBilinear: e = I1 − bilinear(patch at corner, p2); corner and patch are
// inputs (the kernel extrapolates linearly outside the cell), fixed under δ.
struct PhotometricBilinear : traits::PhotometricErrorBilinear {
  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    RetractShared<I>(x, d);
    return x;
  }
  static Inputs<double> Sample(Sampler& s, int i) {
    const WarpSample w = SampleWarp(s, i);
    return {w.R, w.t, w.p1, w.rho, w.c, w.I1, w.corner, w.patch};
  }
  static Eigen::Matrix<double, 1, 1> ReferenceResidual(const Inputs<double>& x) {
    return Eigen::Matrix<double, 1, 1>(std::get<kI1>(x) -
                                       Bilinear(std::get<kCorner>(x), std::get<kPatch>(x), WarpOf(x)));
  }
  // The interpolated gradient is bounded by 2·(max − min of the patch).
  template <std::size_t I>
  static double JacobianScale(const Inputs<double>& x) {
    const Vec4<double>& patch = std::get<kPatch>(x);
    return 2 * (patch.maxCoeff() - patch.minCoeff()) * WarpJacobianSize<I>(x);
  }
  // I1, the patch values (≈ 128) and their differences times the pixel scale of p2.
  static double ResidualScale(const Inputs<double>& x) {
    const Vec4<double>& patch = std::get<kPatch>(x);
    return std::abs(std::get<kI1>(x)) + 2 * patch.cwiseAbs().maxCoeff() +
           (patch.maxCoeff() - patch.minCoeff()) *
               (WarpScaleOf(x) + std::get<kCorner>(x).cwiseAbs().maxCoeff());
  }
};

}  // namespace photometric

// PhotometricErrorBilinear: e is quadratic in p2 (the a·b term, weight the patch's second
// difference H = I00 − I10 − I01 + I11), and p2 moves by up to ~0.3 px per FD step in ρ
// (|∂p2/∂ρ| ≲ 3e4 px), so the plain central difference's truncation h²/6·|e‴| ≈
// h²·H·|∂p2/∂ρ|·|∂²p2/∂ρ²| reached 2.7e-4 of max|J| and 8.3e-7 of the JacobianScale
// (too close to 1e-6). One Richardson step removes that term: measured worst 3e-11.
template <typename S>
struct KernelTolerance<photometric::PhotometricBilinear, S> {
  static constexpr double kFdStep = 1e-5;
  static constexpr bool kRichardson = true;
  static constexpr double kJacobianRtol = Precision<S>::kJacobianRtol;
  static constexpr double kResidualRtol = Precision<S>::kResidualRtol;
};

}  // namespace slamjac_test

namespace ph = slamjac_test::photometric;
SLAMJAC_KERNEL_CASE(Warp_double, ph::Warp, double);
SLAMJAC_KERNEL_CASE(Warp_float, ph::Warp, float);
SLAMJAC_KERNEL_CASE(Photometric_double, ph::Photometric, double);
SLAMJAC_KERNEL_CASE(Photometric_float, ph::Photometric, float);
SLAMJAC_KERNEL_CASE(Bilinear_double, ph::PhotometricBilinear, double);
SLAMJAC_KERNEL_CASE(Bilinear_float, ph::PhotometricBilinear, float);

using PhotometricCases = ::testing::Types<Warp_double, Warp_float, Photometric_double,
                                          Photometric_float, Bilinear_double, Bilinear_float>;
SLAMJAC_KERNEL_TYPED_TESTS(Photometric, PhotometricCases);

// --- documented relations -----------------------------------------------------------------
namespace {
using slamjac_test::Mat3;
using slamjac_test::Vec2;
using slamjac_test::Vec3;
using slamjac_test::Vec4;

// ρ = 0: finite, p2 = π(R·K⁻¹[p1; 1]) whatever t, J_pose's translation columns are 0.
TEST(PhotometricRelations, PointAtInfinityIsTheRotatedRay) {
  slamjac_test::Sampler s(7u);
  int checked = 0;
  for (int i = 0; i < 1000; ++i) {
    ph::WarpSample w = ph::SampleWarp(s, i);
    if (!ph::InFront(w.R * ph::Ray(w.p1, w.c), 1.5)) continue;
    ++checked;
    Eigen::Matrix<double, 2, 6> J_pose;
    Eigen::Matrix<double, 2, 1> J_rho;
    Eigen::Matrix<double, 2, 4> J_c;
    const Vec2<double> p2 = slamjac::HostToTargetWarp<double>(w.R, w.t, w.p1, 0.0, w.c, &J_pose, &J_rho, &J_c);
    ASSERT_TRUE(p2.allFinite() && J_pose.allFinite() && J_rho.allFinite() && J_c.allFinite()) << i;
    const Vec2<double> expected = slamjac_test::PinholeProject<double>(w.R * ph::Ray(w.p1, w.c), w.c);
    EXPECT_LE((p2 - expected).cwiseAbs().maxCoeff(), 1e-12 * ph::WarpScale(w.R, w.t, w.p1, 0.0, w.c)) << i;
    EXPECT_TRUE((J_pose.rightCols<3>().array() == 0.0).all()) << i;
    const Vec2<double> moved = slamjac::HostToTargetWarp<double>(w.R, Vec3<double>(w.t * 7.0), w.p1, 0.0, w.c);
    EXPECT_TRUE((moved.array() == p2.array()).all()) << i;
  }
  EXPECT_GT(checked, 300);
}

// R = I, ρ = 0: p2 = p1 and the intrinsics are unobservable (J_intrinsics = 0).
TEST(PhotometricRelations, PureIdentityAtInfinityIsUnobservable) {
  slamjac_test::Sampler s(8u);
  for (int i = 0; i < 100; ++i) {
    const Vec4<double> c = s.Intrinsics();
    const Vec2<double> p1(s.Uniform(0, 640), s.Uniform(0, 480));
    Eigen::Matrix<double, 2, 4> J_c;
    const Vec2<double> p2 = slamjac::HostToTargetWarp<double>(Mat3<double>::Identity(), s.UniformVector<3>(-1, 1),
                                                              p1, 0.0, c, nullptr, nullptr, &J_c);
    EXPECT_LE((p2 - p1).cwiseAbs().maxCoeff(), 1e-12) << i;
    EXPECT_LE(J_c.cwiseAbs().maxCoeff(), 1e-14) << i;
  }
}

// PhotometricError shares the warp's work: e = I1 − I2 exactly and its Jacobians are
// −∇I2·(the warp's), to rounding (64ε of |∇I2|₁·(max|J_warp| + the warp's term size)).
TEST(PhotometricRelations, JacobiansAreMinusGradientTimesWarpJacobians) {
  slamjac_test::Sampler s(9u);
  for (int i = 0; i < 1000; ++i) {
    const ph::WarpSample w = ph::SampleWarp(s, i);
    Eigen::Matrix<double, 2, 6> Jw_pose;
    Eigen::Matrix<double, 2, 1> Jw_rho;
    Eigen::Matrix<double, 2, 4> Jw_c;
    slamjac::HostToTargetWarp<double>(w.R, w.t, w.p1, w.rho, w.c, &Jw_pose, &Jw_rho, &Jw_c);
    Eigen::Matrix<double, 1, 6> J_pose;
    Eigen::Matrix<double, 1, 1> J_rho;
    Eigen::Matrix<double, 1, 4> J_c;
    const auto e = slamjac::PhotometricError<double>(w.R, w.t, w.p1, w.rho, w.c, w.I1, w.I2, w.grad,
                                                     &J_pose, &J_rho, &J_c);
    EXPECT_EQ(e(0), w.I1 - w.I2) << i;
    const double g = w.grad.cwiseAbs().sum();
    const double terms = ph::WarpScale(w.R, w.t, w.p1, w.rho, w.c) / std::min(w.c(0), w.c(1)) +
                         Jw_pose.cwiseAbs().maxCoeff() + Jw_rho.cwiseAbs().maxCoeff() +
                         w.c.head<2>().maxCoeff() * w.t.norm() * 4.0 /
                             std::pow(std::abs((w.R * ph::Ray(w.p1, w.c) + w.rho * w.t)(2)), 2);
    const double tol = 64 * 2.220446049250313e-16 * g * terms;
    EXPECT_LE((J_pose + w.grad.transpose() * Jw_pose).cwiseAbs().maxCoeff(), tol) << i;
    EXPECT_LE((J_rho + w.grad.transpose() * Jw_rho).cwiseAbs().maxCoeff(), tol) << i;
    EXPECT_LE((J_c + w.grad.transpose() * Jw_c).cwiseAbs().maxCoeff(), tol) << i;
  }
}
}  // namespace
