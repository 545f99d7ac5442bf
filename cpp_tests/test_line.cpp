// Line kernels (generated/cpp/include/slamjac/line/, notes §6) against central finite
// differences under the perturbation each header documents — the orthonormal update
// U ← U·Exp(δθ), W ← W·R(δφ) and the SE(3) left/right pose updates — against independent
// computations, and for consistency across requested outputs (Jacobians, and the extra
// value output w of PluckerToOrthonormal). Also: what the doc comments promise for
// degenerate lines, and J_right = J_left·Ad(T). Tolerances and the float strategy:
// kernel_harness.h.
//
// The references do not use the Plücker transform or K_L: a line (world) is a point P and a
// direction δ in the camera, P = R·p0 + t (p0 = d × m/|d|², its point closest to the world
// origin), δ = R·d; its transform is [P × δ; δ], its image l = (K·P) × (K·δ) (the line
// through the images of P and P + δ), which is K_L·m_c exactly, sign included.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <limits>
#include <tuple>
#include <type_traits>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "slamjac/slamjac.h"

#include "kernel_harness.h"
#include "kernel_traits/line.h"
#include "manifold_fd.h"

namespace slamjac_test {
namespace line {

template <typename S, int R, int C>
using Mat = Eigen::Matrix<S, R, C>;

// --- independent references --------------------------------------------------------------

// L = [w1·u1; w2·u2]
Vec6<double> PluckerFromOrthonormal(const Mat3<double>& U, const Vec2<double>& w) {
  Vec6<double> L;
  L << w(0) * U.col(0), w(1) * U.col(1);
  return L;
}

// U = [m̂, d̂, unit(m̂ × d̂)], w = (|m|, |d|)/hypot(|m|, |d|)
struct Orthonormal {
  Mat3<double> U;
  Vec2<double> w;
};
Orthonormal OrthonormalFromPlucker(const Vec6<double>& L) {
  const Vec3<double> m = L.head<3>(), d = L.tail<3>();
  Orthonormal o;
  o.U.col(0) = m / m.norm();
  o.U.col(1) = d / d.norm();
  const Vec3<double> c = o.U.col(0).cross(o.U.col(1));
  o.U.col(2) = c / c.norm();
  o.w = Vec2<double>(m.norm(), d.norm()) / std::hypot(m.norm(), d.norm());
  return o;
}

// A point P and the direction δ of the world line L in the camera (X_c = R·X_w + t).
struct CameraLine {
  Vec3<double> P, delta;
};
CameraLine InCamera(const Vec6<double>& L, const Mat3<double>& R, const Vec3<double>& t) {
  const Vec3<double> m = L.head<3>(), d = L.tail<3>();
  return {R * (d.cross(m) / d.squaredNorm()) + t, R * d};
}

Mat3<double> CameraMatrix(const Vec4<double>& k) {
  Mat3<double> K;
  K << k(0), 0.0, k(2),
       0.0, k(1), k(3),
       0.0, 0.0, 1.0;
  return K;
}

// l = (K·P) × (K·δ)
Vec3<double> ImageLine(const Vec6<double>& L, const Mat3<double>& R, const Vec3<double>& t,
                       const Vec4<double>& k) {
  const CameraLine c = InCamera(L, R, t);
  const Mat3<double> K = CameraMatrix(k);
  return (K * c.P).cross(K * c.delta);
}

Vec2<double> ReferenceLineResidual(const Vec6<double>& L, const Mat3<double>& R,
                                   const Vec3<double>& t, const Vec4<double>& k,
                                   const Vec2<double>& x_s, const Vec2<double>& x_e) {
  const Vec3<double> l = ImageLine(L, R, t, k);
  const double n = std::hypot(l(0), l(1));
  return Vec2<double>(x_s.homogeneous().dot(l) / n, x_e.homogeneous().dot(l) / n);
}

// Size of the terms m_c = R·m + t × R·d is summed from.
double MomentTerms(const Vec6<double>& L, const Vec3<double>& t) {
  return L.head<3>().cwiseAbs().sum() + t.cwiseAbs().sum() * L.tail<3>().cwiseAbs().sum();
}

// The residual's term scale (as py_tests/families/line.py): a rounding ε·M of m_c moves
// x̃ᵀK_L·m_c by ε·M·(fy·(|u| + cx) + fx·(|v| + cy) + fx·fy), divided by |(l1, l2)|.
double LineResidualScale(const Vec6<double>& L, const Mat3<double>& R, const Vec3<double>& t,
                         const Vec4<double>& k, const Vec2<double>& x_s,
                         const Vec2<double>& x_e) {
  const Vec3<double> l = ImageLine(L, R, t, k);
  const Vec2<double> x = x_s.cwiseAbs().cwiseMax(x_e.cwiseAbs());
  const double gain = k(1) * (x(0) + std::abs(k(2))) + k(0) * (x(1) + std::abs(k(3))) + k(0) * k(1);
  return MomentTerms(L, t) * gain / std::hypot(l(0), l(1));
}

// --- sampling ------------------------------------------------------------------------------

struct LineSample {
  Mat3<double> U, R;
  Vec2<double> w, x_s, x_e;
  Vec3<double> t;
  Vec4<double> intrinsics;
  Vec6<double> L;
};

// As py_tests/families/line.py: a world line {−ρ·u3 + s·u2} (U₀ = Exp of a stratified
// rotation vector for i ≡ 0 mod 3 — exactly 0, 1e-8, … π —, else uniformly random; ρ ∈
// [0.2, 10] log-uniform), so m = ρ·u1 ⊥ d = u2; R stratified for odd i, uniform for even;
// put in front of the camera through a camera point P (depth 1.5–10, inside ±27°, or ±39°
// after 20 tries) whose ray is ≥ 17° from the line's camera direction: t = P − R·p for a
// point p of the line. L = c·[m; d], c = ±(0.1 to 10) (negative for i ≡ 3 mod 4); (U, w)
// from L by the independent conversion above. fx ≠ fy (fy/fx ∈ [0.6, 0.9] or [1.1, 1.6]);
// end points: images of P and of a second point of the line (depth ≥ Z/2), ±2 px off.
LineSample SampleLine(Sampler& s, int i) {
  LineSample out;
  out.R = (i % 2 == 1) ? So3Exp<double>(s.StratifiedRotationVector(i / 2)) : s.Rotation();
  const Mat3<double> U0 =
      (i % 3 == 0) ? So3Exp<double>(s.StratifiedRotationVector(i / 3 + 1)) : s.Rotation();
  const double rho = std::exp(s.Uniform(std::log(0.2), std::log(10.0)));
  const Vec3<double> d_c = out.R * U0.col(1);
  Vec3<double> P;
  for (int k = 0;; ++k) {
    P = s.PointInFront(1.5, 10.0, k < 20 ? 0.5 : 0.8);
    if (P.normalized().cross(d_c).norm() >= 0.3) break;
  }
  const Vec3<double> p = -rho * U0.col(2) + s.Uniform(-1.0, 1.0) * U0.col(1);
  out.t = P - out.R * p;
  const double c = std::exp(s.Uniform(std::log(0.1), std::log(10.0))) * (i % 4 == 3 ? -1.0 : 1.0);
  out.L << c * rho * U0.col(0), c * U0.col(1);
  const Orthonormal o = OrthonormalFromPlucker(out.L);
  out.U = o.U;
  out.w = o.w;
  const double fx = s.Uniform(300, 1200);
  const double ratio = (i % 2 == 1) ? s.Uniform(0.6, 0.9) : s.Uniform(1.1, 1.6);
  out.intrinsics = Vec4<double>(fx, fx * ratio, s.Uniform(200, 700), s.Uniform(150, 500));
  double step = s.Uniform(0.1, 0.5) * P(2) / d_c.norm();
  if (P(2) + step * d_c(2) < 0.5 * P(2)) step = -step;
  out.x_s = PinholeProject<double>(P, out.intrinsics) + s.UniformVector<2>(-2.0, 2.0);
  out.x_e = PinholeProject<double>(P + step * d_c, out.intrinsics) + s.UniformVector<2>(-2.0, 2.0);
  return out;
}

// --- descriptors ---------------------------------------------------------------------------

enum : std::size_t { kU = 0, kW = 1, kR = 2, kT = 3, kK = 4, kXs = 5, kXe = 6 };

// LineReprojectionErrorSe3Left/Right: J_line for U ← U·Exp(δθ), W ← W·R(δφ); J_pose for
// T ← Exp(δξ)·T (left) or T ← T·Exp(δξ) (right), δξ = [δω; δv], through the 4×4 matrix
// exponential.
// (Derived from the kernel's traits for its linearizations: kernel_harness.h.)
template <bool kRight>
struct LineResidual : std::conditional_t<kRight, traits::LineReprojectionErrorSe3Right,
                                         traits::LineReprojectionErrorSe3Left> {
  static constexpr const char* kName = kRight ? "LineSe3Right" : "LineSe3Left";
  static constexpr std::array<const char*, 2> kJacobianNames = {"J_line", "J_pose"};
  static constexpr std::array<const char*, 7> kInputNames = {"U", "w", "R", "t",
                                                             "intrinsics", "x_s", "x_e"};
  template <typename S>
  using Inputs = std::tuple<Mat3<S>, Vec2<S>, Mat3<S>, Vec3<S>, Vec4<S>, Vec2<S>, Vec2<S>>;
  template <typename S>
  using Jacobians = std::tuple<Mat<S, 2, 4>, Mat<S, 2, 6>>;

  template <typename S, typename... P>
  static Vec2<S> Call(const Inputs<S>& x, P... jacobians) {
    return std::apply(
        [&](const auto&... a) {
          if constexpr (kRight) {
            return slamjac::LineReprojectionErrorSe3Right<S>(a..., jacobians...);
          } else {
            return slamjac::LineReprojectionErrorSe3Left<S>(a..., jacobians...);
          }
        },
        x);
  }
  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    if constexpr (I == 0) {
      LineOrthonormalRetract<double>(std::get<kU>(x), std::get<kW>(x), Vec4<double>(d));
    } else {
      const Pose<double> T0{std::get<kR>(x), std::get<kT>(x)};
      const Pose<double> T = kRight ? Se3RetractRight<double>(T0, Vec6<double>(d))
                                    : Se3RetractLeft<double>(T0, Vec6<double>(d));
      std::get<kR>(x) = T.R;
      std::get<kT>(x) = T.t;
    }
    return x;
  }
  static Inputs<double> Sample(Sampler& s, int i) {
    const LineSample r = SampleLine(s, i);
    return {r.U, r.w, r.R, r.t, r.intrinsics, r.x_s, r.x_e};
  }
  static Vec2<double> ReferenceResidual(const Inputs<double>& x) {
    return ReferenceLineResidual(PluckerFromOrthonormal(std::get<kU>(x), std::get<kW>(x)),
                                 std::get<kR>(x), std::get<kT>(x), std::get<kK>(x),
                                 std::get<kXs>(x), std::get<kXe>(x));
  }
  static double ResidualScale(const Inputs<double>& x) {
    return LineResidualScale(PluckerFromOrthonormal(std::get<kU>(x), std::get<kW>(x)),
                             std::get<kR>(x), std::get<kT>(x), std::get<kK>(x),
                             std::get<kXs>(x), std::get<kXe>(x));
  }
};

// OrthonormalToPlucker: L = [w1·u1; w2·u2], J_line for U ← U·Exp(δθ), W ← W·R(δφ).
struct ToPlucker : traits::OrthonormalToPlucker {
  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    LineOrthonormalRetract<double>(std::get<0>(x), std::get<1>(x), Vec4<double>(d));
    return x;
  }
  static Inputs<double> Sample(Sampler& s, int i) {
    const LineSample r = SampleLine(s, i);
    return {r.U, r.w};
  }
  static Vec6<double> ReferenceResidual(const Inputs<double>& x) {
    return PluckerFromOrthonormal(std::get<0>(x), std::get<1>(x));
  }
  // L_i = w_k·Σ_j U_ij·E_jk: three products per entry once the FD has applied U·Exp(δθ).
  static double ResidualScale(const Inputs<double>& x) {
    return 3.0 * std::get<1>(x).cwiseAbs().sum();
  }
};

// PluckerToOrthonormal: U (3×3, the primary output) and the extra value output w; no
// Jacobians.
struct ToOrthonormal {
  static constexpr const char* kName = "PluckerToOrthonormal";
  static constexpr std::array<const char*, 1> kInputNames = {"L"};
  static constexpr std::array<const char*, 1> kValueNames = {"w"};
  template <typename S>
  using Inputs = std::tuple<Vec6<S>>;
  template <typename S>
  using Values = std::tuple<Vec2<S>>;

  template <typename S>
  static Mat3<S> Call(const Inputs<S>& x) {
    return slamjac::PluckerToOrthonormal<S>(std::get<0>(x));
  }
  template <typename S, typename... P>
  static Mat3<S> CallValues(const Inputs<S>& x, P... values) {
    return slamjac::PluckerToOrthonormal<S>(std::get<0>(x), values...);
  }
  static Inputs<double> Sample(Sampler& s, int i) { return {SampleLine(s, i).L}; }
  static Mat3<double> ReferenceResidual(const Inputs<double>& x) {
    return OrthonormalFromPlucker(std::get<0>(x)).U;
  }
  static std::tuple<Vec2<double>> ReferenceValues(const Inputs<double>& x) {
    return {OrthonormalFromPlucker(std::get<0>(x)).w};
  }
  static double ResidualScale(const Inputs<double>&) { return 1.0; }  // unit-vector entries
};

// PluckerTransformSe3Left/Right: J_L for L ← L + δ; J_pose as for the residual.
template <bool kRight>
struct Transform {
  static constexpr const char* kName = kRight ? "PluckerTransformSe3Right" : "PluckerTransformSe3Left";
  static constexpr std::array<const char*, 2> kJacobianNames = {"J_L", "J_pose"};
  static constexpr std::array<const char*, 3> kInputNames = {"L", "R", "t"};
  template <typename S>
  using Inputs = std::tuple<Vec6<S>, Mat3<S>, Vec3<S>>;
  template <typename S>
  using Jacobians = std::tuple<Mat<S, 6, 6>, Mat<S, 6, 6>>;

  template <typename S, typename... P>
  static Vec6<S> Call(const Inputs<S>& x, P... jacobians) {
    if constexpr (kRight) {
      return slamjac::PluckerTransformSe3Right<S>(std::get<0>(x), std::get<1>(x), std::get<2>(x),
                                                  jacobians...);
    } else {
      return slamjac::PluckerTransformSe3Left<S>(std::get<0>(x), std::get<1>(x), std::get<2>(x),
                                                 jacobians...);
    }
  }
  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    if constexpr (I == 0) {
      std::get<0>(x) += d;
    } else {
      const Pose<double> T0{std::get<1>(x), std::get<2>(x)};
      const Pose<double> T = kRight ? Se3RetractRight<double>(T0, Vec6<double>(d))
                                    : Se3RetractLeft<double>(T0, Vec6<double>(d));
      std::get<1>(x) = T.R;
      std::get<2>(x) = T.t;
    }
    return x;
  }
  static Inputs<double> Sample(Sampler& s, int i) {
    const LineSample r = SampleLine(s, i);
    return {r.L, r.R, r.t};
  }
  static Vec6<double> ReferenceResidual(const Inputs<double>& x) {
    const CameraLine c = InCamera(std::get<0>(x), std::get<1>(x), std::get<2>(x));
    Vec6<double> L;
    L << c.P.cross(c.delta), c.delta;
    return L;
  }
  static double ResidualScale(const Inputs<double>& x) {
    return MomentTerms(std::get<0>(x), std::get<2>(x)) + std::get<0>(x).tail<3>().cwiseAbs().sum();
  }
};

using LineLeft = LineResidual<false>;
using LineRight = LineResidual<true>;
using TransformLeft = Transform<false>;
using TransformRight = Transform<true>;

}  // namespace line

// The residual's FD with one Richardson step. Its δφ direction moves the line's distance
// from the world origin, ρ = w1/w2 = cot φ, whose k-th derivative grows like 1/φ^(k+1):
// for lines far from the origin (ρ up to 10, φ down to 0.1) the plain central difference's
// h²/6·|f'''| reached 6.5e-7 of |J| at h = 1e-5 (sample 535; ∝ h², 6.5e-5 at h = 1e-4 —
// truncation, not rounding), too close to the 1e-6 tolerance. With Richardson: 1.6e-12 at
// that sample. Tolerances unchanged.
template <bool kRight, typename S>
struct KernelTolerance<line::LineResidual<kRight>, S> {
  static constexpr double kFdStep = 1e-5;
  static constexpr double kJacobianRtol = Precision<S>::kJacobianRtol;
  static constexpr double kResidualRtol = Precision<S>::kResidualRtol;
  static constexpr bool kRichardson = true;
};

}  // namespace slamjac_test

namespace ln = slamjac_test::line;
SLAMJAC_KERNEL_CASE(LineSe3Left_double, ln::LineLeft, double);
SLAMJAC_KERNEL_CASE(LineSe3Left_float, ln::LineLeft, float);
SLAMJAC_KERNEL_CASE(LineSe3Right_double, ln::LineRight, double);
SLAMJAC_KERNEL_CASE(LineSe3Right_float, ln::LineRight, float);
SLAMJAC_KERNEL_CASE(OrthonormalToPlucker_double, ln::ToPlucker, double);
SLAMJAC_KERNEL_CASE(OrthonormalToPlucker_float, ln::ToPlucker, float);
SLAMJAC_KERNEL_CASE(PluckerTransformSe3Left_double, ln::TransformLeft, double);
SLAMJAC_KERNEL_CASE(PluckerTransformSe3Left_float, ln::TransformLeft, float);
SLAMJAC_KERNEL_CASE(PluckerTransformSe3Right_double, ln::TransformRight, double);
SLAMJAC_KERNEL_CASE(PluckerTransformSe3Right_float, ln::TransformRight, float);

using LineCases =
    ::testing::Types<LineSe3Left_double, LineSe3Left_float, LineSe3Right_double, LineSe3Right_float,
                     OrthonormalToPlucker_double, OrthonormalToPlucker_float,
                     PluckerTransformSe3Left_double, PluckerTransformSe3Left_float,
                     PluckerTransformSe3Right_double, PluckerTransformSe3Right_float>;
SLAMJAC_KERNEL_TYPED_TESTS(Line, LineCases);

// PluckerToOrthonormal has no Jacobian: its U against the independent conversion, and its
// value output w (requested or not, against the independent w).
SLAMJAC_KERNEL_CASE(PluckerToOrthonormal_double, ln::ToOrthonormal, double);
SLAMJAC_KERNEL_CASE(PluckerToOrthonormal_float, ln::ToOrthonormal, float);
using ConversionCases = ::testing::Types<PluckerToOrthonormal_double, PluckerToOrthonormal_float>;
template <typename T>
class LineConversion : public ::testing::Test {};
TYPED_TEST_SUITE(LineConversion, ConversionCases);
TYPED_TEST(LineConversion, ResidualMatchesIndependentComputation) {
  ::slamjac_test::CheckResidualAgainstReference<typename TypeParam::Kernel,
                                                typename TypeParam::Scalar>();
}
TYPED_TEST(LineConversion, ValueOutputsMatchAndAreOptional) {
  ::slamjac_test::CheckValueOutputs<typename TypeParam::Kernel, typename TypeParam::Scalar>();
}

// --- relations and degenerate input ------------------------------------------------------------
namespace slamjac_test {
namespace line {

// Ad_T = [[R, 0], [[t]×R, R]] for ξ = [ω; v]: T·Exp(ξ) = Exp(Ad_T·ξ)·T, so
// J_right = J_left·Ad_T (derived, and checked on the group in py_tests/test_line.py).
Mat<double, 6, 6> Adjoint(const Mat3<double>& R, const Vec3<double>& t) {
  Mat<double, 6, 6> A = Mat<double, 6, 6>::Zero();
  A.topLeftCorner<3, 3>() = R;
  A.bottomRightCorner<3, 3>() = R;
  A.bottomLeftCorner<3, 3>() = Hat<double>(t) * R;
  return A;
}

template <int M>
double AdjointError(const Mat<double, M, 6>& J_left, const Mat<double, M, 6>& J_right,
                    const Mat3<double>& R, const Vec3<double>& t) {
  const Mat<double, 6, 6> Ad = Adjoint(R, t);
  const double size = (J_left.cwiseAbs() * Ad.cwiseAbs()).maxCoeff();
  return (J_right - J_left * Ad).cwiseAbs().maxCoeff() / size;
}

// U, w of a line; the camera; whether m_c is exactly 0 (through the centre).
struct Degenerate {
  Mat3<double> U;
  Vec2<double> w;
  Mat3<double> R;
  Vec3<double> t;
};

std::array<Degenerate, 3> ThroughTheCentre() {
  const double s = 1.0 / std::sqrt(5.0);
  Mat3<double> swap_xy;  // [e2, e1, −e3], a proper rotation
  swap_xy << 0, 1, 0,
             1, 0, 0,
             0, 0, -1;
  Mat3<double> perm;     // a proper rotation with exact entries
  perm << 0, 0, 1,
          1, 0, 0,
          0, 1, 0;
  return {{
      // centre at the world origin (t = 0), line through it (m = 0: w = [0, 1])
      {So3Exp<double>(Vec3<double>(0.4, -1.1, 2.0)), Vec2<double>(0.0, 1.0),
       So3Exp<double>(Vec3<double>(0.3, -1.2, 2.0)), Vec3<double>::Zero()},
      // centre C = −Rᵀt = (0, 0, 2), line through C along x: m = C × d = (0, 2, 0)·|d|
      {swap_xy, Vec2<double>(2 * s, s), Mat3<double>::Identity(), Vec3<double>(0, 0, -2)},
      {swap_xy, Vec2<double>(2 * s, s), perm, -perm * Vec3<double>(0, 0, 2)},
  }};
}

template <typename S>
void ExpectLineResidualNotFinite(const Degenerate& g, const char* what) {
  const Vec4<S> k(S(520), S(480), S(320), S(240));
  const Vec2<S> x_s(S(100), S(50)), x_e(S(400), S(300));
  const Mat3<S> U = g.U.cast<S>(), R = g.R.cast<S>();
  const Vec2<S> w = g.w.cast<S>();
  const Vec3<S> t = g.t.cast<S>();
  Mat<S, 2, 4> J_line;
  Mat<S, 2, 6> J_pose;
  const Vec2<S> e_l = slamjac::LineReprojectionErrorSe3Left<S>(U, w, R, t, k, x_s, x_e, &J_line, &J_pose);
  EXPECT_FALSE(e_l.allFinite()) << what << ": e = " << e_l.transpose();
  EXPECT_FALSE(J_line.allFinite()) << what;
  EXPECT_FALSE(J_pose.allFinite()) << what;
  const Vec2<S> e_r = slamjac::LineReprojectionErrorSe3Right<S>(U, w, R, t, k, x_s, x_e, &J_line, &J_pose);
  EXPECT_FALSE(e_r.allFinite()) << what << ": e = " << e_r.transpose();
  EXPECT_FALSE(J_line.allFinite()) << what;
  EXPECT_FALSE(J_pose.allFinite()) << what;
}

template <typename S>
void CheckDegenerate() {
  // Documented: l1² + l2² = 0 (a line through the camera centre) → residual and
  // Jacobians not finite.
  for (const Degenerate& g : ThroughTheCentre()) {
    const Vec6<double> L = PluckerFromOrthonormal(g.U, g.w);
    const Vec3<S> m_c = (g.R * L.head<3>() + g.t.cross(g.R * L.tail<3>())).cast<S>();
    ASSERT_TRUE((m_c.array() == S(0)).all()) << "not exactly through the centre";
    ExpectLineResidualNotFinite<S>(g, "line through the camera centre");
  }
  // l1² + l2² = 0 also for a line in the principal plane Z_c = 0 missing the centre
  // (the line y = 1, z = 0 with R = I, t = 0): its image is the line at infinity, e = ±inf.
  Mat3<double> U;
  U << 0, 1, 0,
       0, 0, -1,
       -1, 0, 0;  // [−e3, e1, −e2]
  ExpectLineResidualNotFinite<S>({U, Vec2<double>(1.0, 1.0) / std::sqrt(2.0), Mat3<double>::Identity(),
                                  Vec3<double>::Zero()},
                                 "line in the principal plane");
  // Documented: PluckerToOrthonormal of m = 0 or d = 0 gives NaN (U's third column 0/0).
  const Vec3<S> v(S(0.3), S(-1.2), S(2.5));
  for (int which = 0; which < 3; ++which) {
    Vec6<S> L = Vec6<S>::Zero();
    if (which == 0) L.template tail<3>() = v;  // m = 0
    if (which == 1) L.template head<3>() = v;  // d = 0
    const Mat3<S> Uc = slamjac::PluckerToOrthonormal<S>(L);
    EXPECT_TRUE(Uc.col(2).array().isNaN().all()) << "case " << which << ": U = " << Uc;
  }
  // Documented "any input gives a finite result": OrthonormalToPlucker at w = [1, 0]
  // (d = 0), [0, 1] (m = 0), 0, non-unit; the transforms at L = 0, m = 0, d = 0.
  const Mat3<S> R = So3Exp<double>(Vec3<double>(0.3, -1.2, 2.0)).cast<S>();
  const Vec3<S> t(S(1), S(-2), S(3));
  for (const Vec2<S>& w : {Vec2<S>(S(1), S(0)), Vec2<S>(S(0), S(1)), Vec2<S>(S(0), S(0)), Vec2<S>(S(3), S(-7))}) {
    Mat<S, 6, 4> J;
    EXPECT_TRUE(slamjac::OrthonormalToPlucker<S>(S(5) * R, w, &J).allFinite());
    EXPECT_TRUE(J.allFinite());
  }
  for (int which = 0; which < 3; ++which) {
    Vec6<S> L = Vec6<S>::Zero();
    if (which == 1) L.template tail<3>() = v;
    if (which == 2) L.template head<3>() = v;
    Mat<S, 6, 6> J_L, J_pose;
    EXPECT_TRUE(slamjac::PluckerTransformSe3Left<S>(L, R, t, &J_L, &J_pose).allFinite());
    EXPECT_TRUE(J_L.allFinite() && J_pose.allFinite());
    EXPECT_TRUE(slamjac::PluckerTransformSe3Right<S>(L, R, t, &J_L, &J_pose).allFinite());
    EXPECT_TRUE(J_L.allFinite() && J_pose.allFinite());
  }
}

}  // namespace line
}  // namespace slamjac_test

TEST(LineDegenerate, Double) { ln::CheckDegenerate<double>(); }
TEST(LineDegenerate, Float) { ln::CheckDegenerate<float>(); }

// J_right = J_left·Ad(T) for the residual and the transform, at every harness sample.
// Only rounding separates them: 64ε of the size of the product's terms (measured below).
TEST(LineRelations, RightPoseJacobianIsLeftTimesAdjoint) {
  using namespace slamjac_test;
  Sampler sampler;
  double worst_e = 0.0, worst_t = 0.0;
  for (int i = 0; i < kDefaultSamples; ++i) {
    const ln::LineSample r = ln::SampleLine(sampler, i);
    ln::Mat<double, 2, 6> Jl, Jr;
    slamjac::LineReprojectionErrorSe3Left<double>(r.U, r.w, r.R, r.t, r.intrinsics, r.x_s, r.x_e,
                                                  nullptr, &Jl);
    slamjac::LineReprojectionErrorSe3Right<double>(r.U, r.w, r.R, r.t, r.intrinsics, r.x_s, r.x_e,
                                                   nullptr, &Jr);
    worst_e = std::max(worst_e, ln::AdjointError<2>(Jl, Jr, r.R, r.t));
    ln::Mat<double, 6, 6> Tl, Tr;
    slamjac::PluckerTransformSe3Left<double>(r.L, r.R, r.t, nullptr, &Tl);
    slamjac::PluckerTransformSe3Right<double>(r.L, r.R, r.t, nullptr, &Tr);
    worst_t = std::max(worst_t, ln::AdjointError<6>(Tl, Tr, r.R, r.t));
  }
  const double eps = std::numeric_limits<double>::epsilon();
  std::printf("[   stats  ] |J_right − J_left·Ad| / |J_left|·|Ad|: residual %.3g ε, transform %.3g ε\n",
              worst_e / eps, worst_t / eps);
  EXPECT_LE(worst_e, 64 * eps);
  EXPECT_LE(worst_t, 64 * eps);
}
