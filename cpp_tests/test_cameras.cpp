// Camera-model kernels (generated/cpp/include/slamjac/cameras/) against central finite
// differences under the perturbation each header documents, against an independent
// residual (the models re-typed below from their definitions), and for consistency across
// requested-Jacobian subsets. Tolerances and the float strategy: kernel_harness.h.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <tuple>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "slamjac/slamjac.h"

#include "kernel_harness.h"
#include "kernel_traits/cameras.h"
#include "manifold_fd.h"

namespace slamjac_test {
namespace cameras {

enum class Model { kPinhole, kRadtan, kEquidistant, kDoubleSphere };

template <Model M>
constexpr int kDist = M == Model::kRadtan ? 5 : M == Model::kEquidistant ? 4 : M == Model::kDoubleSphere ? 2 : 1;

// The models (OpenCV's radial-tangential and fisheye, Usenko et al.'s double sphere).
template <Model M>
Vec2<double> Project(const Vec3<double>& X, const Vec4<double>& k, const Eigen::VectorXd& d) {
  double a, b;
  if constexpr (M == Model::kDoubleSphere) {
    const double d1 = X.norm(), zeta = d(0) * d1 + X(2);
    const double d2 = std::sqrt(X(0) * X(0) + X(1) * X(1) + zeta * zeta);
    const double den = d(1) * d2 + (1 - d(1)) * zeta;
    a = X(0) / den;
    b = X(1) / den;
  } else {
    a = X(0) / X(2);
    b = X(1) / X(2);
    const double r2 = a * a + b * b;
    if constexpr (M == Model::kRadtan) {
      const double rho = 1 + d(0) * r2 + d(1) * r2 * r2 + d(4) * r2 * r2 * r2;
      const double a2 = a * rho + 2 * d(2) * a * b + d(3) * (r2 + 2 * a * a);
      b = b * rho + d(2) * (r2 + 2 * b * b) + 2 * d(3) * a * b;
      a = a2;
    } else if constexpr (M == Model::kEquidistant) {
      const double r = std::sqrt(r2), th = std::atan(r), t2 = th * th;
      const double s = r > 0 ? th * (1 + t2 * (d(0) + t2 * (d(1) + t2 * (d(2) + t2 * d(3))))) / r : 1.0;
      a *= s;
      b *= s;
    }
  }
  return Vec2<double>(k(0) * a + k(2), k(1) * b + k(3));
}

// Camera-frame points: depth 0.5–20 at angles (from the optical axis) 0.02 rad up to the
// model's field (radtan 0.6, equidistant 1.4, double sphere 1.7 rad where valid for
// d = [ξ, α] ∈ [−0.3, 0.5] × [0.4, 0.7]); azimuths kept 0.2 rad off the image axes.
template <Model M>
Vec3<double> CameraPoint(Sampler& s) {
  const double max_angle = M == Model::kEquidistant ? 1.4 : M == Model::kDoubleSphere ? 1.7 : 0.6;
  const double th = s.Uniform(0.02, max_angle);
  const double ph = s.Uniform(0.2, kPi / 2 - 0.2) + kPi / 2 * std::floor(s.Uniform(0, 4));
  return s.Uniform(0.5, 20) * Vec3<double>(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th));
}

template <Model M>
Eigen::Matrix<double, kDist<M>, 1> Distortion(Sampler& s) {
  Eigen::Matrix<double, kDist<M>, 1> d;
  if constexpr (M == Model::kRadtan) {
    d << s.Uniform(-0.3, 0.1), s.Uniform(-0.05, 0.1), s.Uniform(-2e-3, 2e-3), s.Uniform(-2e-3, 2e-3),
        s.Uniform(-0.02, 0.02);
  } else if constexpr (M == Model::kEquidistant) {
    d << s.Uniform(-0.05, 0.05), s.Uniform(-0.02, 0.02), s.Uniform(-0.01, 0.01), s.Uniform(-0.005, 0.005);
  } else if constexpr (M == Model::kDoubleSphere) {
    d << s.Uniform(-0.3, 0.5), s.Uniform(0.4, 0.7);
  } else {
    d << 0.0;
  }
  return d;
}

// Double-sphere points must be in the model's domain z > −w2·d1 (with margin).
inline bool DoubleSphereValid(const Vec3<double>& X, const Vec2<double>& d) {
  const double w1 = d(1) <= 0.5 ? d(1) / (1 - d(1)) : (1 - d(1)) / d(1);
  const double w2 = (w1 + d(0)) / std::sqrt(2 * w1 * d(0) + d(0) * d(0) + 1);
  return X(2) + w2 * X.norm() > 0.05 * X.norm();
}

template <Model M>
std::pair<Vec3<double>, Eigen::Matrix<double, kDist<M>, 1>> PointAndDistortion(Sampler& s) {
  for (;;) {
    const Eigen::Matrix<double, kDist<M>, 1> d = Distortion<M>(s);
    const Vec3<double> X = CameraPoint<M>(s);
    if constexpr (M == Model::kDoubleSphere) {
      if (!DoubleSphereValid(X, d)) continue;
    }
    return {X, d};
  }
}

inline Vec4<double> CameraIntrinsics(Sampler& s, bool fisheye) {
  return fisheye ? Vec4<double>(s.Uniform(200, 500), s.Uniform(200, 500), s.Uniform(200, 700), s.Uniform(150, 500))
                 : Vec4<double>(s.Uniform(300, 1200), s.Uniform(300, 1200), s.Uniform(200, 700),
                                s.Uniform(150, 500));
}

// The size of the terms a pixel is a sum of: |c| and f·|X|/|z| (double sphere: |z| floored
// at 0.2·|X|, its denominator's size).
inline double PixelScale(const Vec3<double>& X, const Vec4<double>& k) {
  const double depth = std::max(std::abs(X(2)), 0.2 * X.norm());
  return std::max(std::max(std::abs(k(2)), std::abs(k(3))),
                  std::max(std::abs(k(0)), std::abs(k(1))) * X.norm() / depth);
}

// Project<Model>: inputs (X_c, intrinsics, distortion), every Jacobian additive on input I.
template <class Traits, Model M>
struct ProjectCase : Traits {
  template <typename S>
  using Inputs = typename Traits::template Inputs<S>;
  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    std::get<I>(x) += d;
    return x;
  }
  static Inputs<double> Sample(Sampler& s, int) {
    const auto [X, d] = PointAndDistortion<M>(s);
    return {X, CameraIntrinsics(s, M != Model::kRadtan), d};
  }
  static Vec2<double> ReferenceResidual(const Inputs<double>& x) {
    return Project<M>(std::get<0>(x), std::get<1>(x), std::get<2>(x));
  }
  static double ResidualScale(const Inputs<double>& x) { return PixelScale(std::get<0>(x), std::get<1>(x)); }
};

// The double-sphere kernels return their validity through the first pointer: pass none.
template <class Traits>
struct WithValidity : Traits {
  template <typename S, typename... P>
  static auto Call(const typename Traits::template Inputs<S>& x, P... jacobians) {
    return std::apply(
        [&](const auto&... a) {
          return Traits::template Kernel<S>(a..., static_cast<Eigen::Matrix<S, 1, 1>*>(nullptr), jacobians...);
        },
        x);
  }
};

// ReprojectionError<Model><TcwLeft|TwcRight>: inputs (R, t, X, p, intrinsics[, distortion]).
template <class Traits, Model M, bool kTwc>
struct ReprojectionCase : Traits {
  template <typename S>
  using Inputs = typename Traits::template Inputs<S>;
  static Vec3<double> CameraFrame(const Inputs<double>& x) {
    const Mat3<double>& R = std::get<0>(x);
    const Vec3<double>& t = std::get<1>(x);
    return kTwc ? Vec3<double>(R.transpose() * (std::get<2>(x) - t)) : Vec3<double>(R * std::get<2>(x) + t);
  }
  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    if constexpr (I == 0) {
      const Pose<double> T0{std::get<0>(x), std::get<1>(x)};
      const Pose<double> T = kTwc ? Se3RetractRight<double>(T0, Vec6<double>(d)) : Se3RetractLeft<double>(T0, Vec6<double>(d));
      std::get<0>(x) = T.R;
      std::get<1>(x) = T.t;
    } else {
      constexpr std::size_t kInput = I == 1 ? 2 : I + 2;  // J_point → X, J_intrinsics → 4, J_distortion → 5
      std::get<kInput>(x) += d;
    }
    return x;
  }
  static Inputs<double> Sample(Sampler& s, int i) {
    const auto [Xc, d] = PointAndDistortion<M>(s);
    const Vec4<double> k = CameraIntrinsics(s, M == Model::kEquidistant || M == Model::kDoubleSphere);
    const Mat3<double> R = So3Exp<double>(s.StratifiedRotationVector(i));
    const Vec3<double> t = s.UniformVector<3>(-3.0, 3.0);
    const Vec3<double> X = kTwc ? Vec3<double>(R * Xc + t) : Vec3<double>(R.transpose() * (Xc - t));
    const Vec2<double> p = Project<M>(Xc, k, d) + s.UniformVector<2>(-3.0, 3.0);
    if constexpr (M == Model::kPinhole) {
      return {R, t, X, p, k};
    } else {
      return {R, t, X, p, k, d};
    }
  }
  static Eigen::VectorXd Dist(const Inputs<double>& x) {
    if constexpr (M == Model::kPinhole) {
      return Eigen::VectorXd::Zero(1);
    } else {
      return std::get<5>(x);
    }
  }
  static Vec2<double> ReferenceResidual(const Inputs<double>& x) {
    return std::get<3>(x) - Project<M>(CameraFrame(x), std::get<4>(x), Dist(x));
  }
  static double ResidualScale(const Inputs<double>& x) {
    const double size = std::get<1>(x).norm() + std::get<2>(x).norm() + CameraFrame(x).norm();
    return std::max(std::get<3>(x).cwiseAbs().maxCoeff(),
                    PixelScale(CameraFrame(x), std::get<4>(x)) * size / CameraFrame(x).norm());
  }
};

// UnprojectDoubleSphere: inputs (p, intrinsics, distortion); the reference is the paper's
// closed form; pixels are projections of valid points.
template <class Traits>
struct UnprojectCase : Traits {
  template <typename S>
  using Inputs = typename Traits::template Inputs<S>;
  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    std::get<I>(x) += d;
    return x;
  }
  // Pixels with q = 1 − (2α − 1)·r² ≥ 0.1: at the rim of the image disc (q → 0) √q's
  // derivative grows without bound and the central difference's truncation error with it
  // (a pixel near the rim gave 5e-6 of the scale against FD before this, measured).
  static Inputs<double> Sample(Sampler& s, int) {
    for (;;) {
      const auto [X, d] = PointAndDistortion<Model::kDoubleSphere>(s);
      const Vec4<double> k = CameraIntrinsics(s, true);
      const Vec2<double> p = Project<Model::kDoubleSphere>(X, k, d);
      const double mx = (p(0) - k(2)) / k(0), my = (p(1) - k(3)) / k(1);
      if (1 - (2 * d(1) - 1) * (mx * mx + my * my) >= 0.1) return {p, k, d};
    }
  }
  static Vec3<double> ReferenceResidual(const Inputs<double>& x) {
    const Vec2<double>& p = std::get<0>(x);
    const Vec4<double>& k = std::get<1>(x);
    const double xi = std::get<2>(x)(0), alpha = std::get<2>(x)(1);
    const double mx = (p(0) - k(2)) / k(0), my = (p(1) - k(3)) / k(1), r2 = mx * mx + my * my;
    const double mz = (1 - alpha * alpha * r2) / (alpha * std::sqrt(1 - (2 * alpha - 1) * r2) + 1 - alpha);
    const double sc = (mz * xi + std::sqrt(mz * mz + (1 - xi * xi) * r2)) / (mz * mz + r2);
    return Vec3<double>(sc * mx, sc * my, sc * mz - xi);
  }
  // a unit bearing from normalised coordinates of size (|p| + |c|)/f
  static double ResidualScale(const Inputs<double>& x) {
    const Vec4<double>& k = std::get<1>(x);
    const Vec2<double> m((std::abs(std::get<0>(x)(0)) + std::abs(k(2))) / std::abs(k(0)),
                         (std::abs(std::get<0>(x)(1)) + std::abs(k(3))) / std::abs(k(1)));
    return 1.0 + 4.0 * m.squaredNorm();
  }
};

// UnprojectRadtan: inputs (p, intrinsics, distortion); the reference solves radtan(u) = m
// by 30 Newton steps written out here; pixels are projections of the sampler's points.
template <class Traits>
struct UnprojectRadtanCase : Traits {
  template <typename S>
  using Inputs = typename Traits::template Inputs<S>;
  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    std::get<I>(x) += d;
    return x;
  }
  static Inputs<double> Sample(Sampler& s, int) {
    const auto [X, d] = PointAndDistortion<Model::kRadtan>(s);
    const Vec4<double> k = CameraIntrinsics(s, false);
    return {Project<Model::kRadtan>(X, k, d), k, d};
  }
  static Vec2<double> ReferenceResidual(const Inputs<double>& x) {
    const Vec2<double>& p = std::get<0>(x);
    const Vec4<double>& k = std::get<1>(x);
    const Eigen::Matrix<double, 5, 1>& d = std::get<2>(x);
    const Vec2<double> m((p(0) - k(2)) / k(0), (p(1) - k(3)) / k(1));
    Vec2<double> u = m;
    for (int it = 0; it < 30; ++it) {
      const double a = u(0), b = u(1), r2 = a * a + b * b;
      const double rho = 1 + d(0) * r2 + d(1) * r2 * r2 + d(4) * r2 * r2 * r2;
      const double drho = d(0) + 2 * d(1) * r2 + 3 * d(4) * r2 * r2;
      const Vec2<double> f(a * rho + 2 * d(2) * a * b + d(3) * (r2 + 2 * a * a) - m(0),
                           b * rho + d(2) * (r2 + 2 * b * b) + 2 * d(3) * a * b - m(1));
      Eigen::Matrix2d J;
      J << rho + 2 * a * a * drho + 2 * d(2) * b + 6 * d(3) * a, 2 * a * b * drho + 2 * d(2) * a + 2 * d(3) * b,
          2 * a * b * drho + 2 * d(2) * a + 2 * d(3) * b, rho + 2 * b * b * drho + 6 * d(2) * b + 2 * d(3) * a;
      u -= J.inverse() * f;
    }
    return u;
  }
  static double ResidualScale(const Inputs<double>& x) {
    const Vec4<double>& k = std::get<1>(x);
    const double m = std::max((std::abs(std::get<0>(x)(0)) + std::abs(k(2))) / std::abs(k(0)),
                              (std::abs(std::get<0>(x)(1)) + std::abs(k(3))) / std::abs(k(1)));
    return 1.0 + 4.0 * m * m;
  }
};

// UnprojectEquidistant: inputs (p, intrinsics, distortion); the reference solves
// θ·P(θ²) = θ_d by 30 Newton steps on θ written out here (the kernel iterates on θ/θ_d).
// Pixels are projections of points up to 1.3 rad off the axis where θ_d' ≥ 0.5 on
// [0, θ] (inside the kernel's stated range; nearer 1.4 rad or the fold the central
// difference's own truncation error in k4 passes the tolerance, as in the Python sampler).
template <class Traits>
struct UnprojectEquidistantCase : Traits {
  template <typename S>
  using Inputs = typename Traits::template Inputs<S>;
  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    std::get<I>(x) += d;
    return x;
  }
  static double Slope(double th, const Vec4<double>& d) {  // θ_d'(θ)
    const double t2 = th * th;
    return 1 + t2 * (3 * d(0) + t2 * (5 * d(1) + t2 * (7 * d(2) + t2 * 9 * d(3))));
  }
  static Inputs<double> Sample(Sampler& s, int) {
    for (;;) {
      const Vec4<double> d = Distortion<Model::kEquidistant>(s);
      const double th = s.Uniform(0.02, 1.3);
      const double ph = s.Uniform(0.2, kPi / 2 - 0.2) + kPi / 2 * std::floor(s.Uniform(0, 4));
      bool monotonic = true;
      for (int i = 0; i <= 64; ++i) monotonic = monotonic && Slope(th * i / 64.0, d) >= 0.5;
      if (!monotonic) continue;
      const Vec3<double> X(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th));
      const Vec4<double> k = CameraIntrinsics(s, true);
      return {Project<Model::kEquidistant>(X, k, d), k, d};
    }
  }
  static Vec2<double> ReferenceResidual(const Inputs<double>& x) {
    const Vec2<double>& p = std::get<0>(x);
    const Vec4<double>& k = std::get<1>(x);
    const Vec4<double>& d = std::get<2>(x);
    const Vec2<double> m((p(0) - k(2)) / k(0), (p(1) - k(3)) / k(1));
    const double theta_d = m.norm();
    double th = theta_d;
    for (int it = 0; it < 30; ++it) {
      const double t2 = th * th;
      th -= (th * (1 + t2 * (d(0) + t2 * (d(1) + t2 * (d(2) + t2 * d(3))))) - theta_d) / Slope(th, d);
    }
    return theta_d > 0 ? Vec2<double>(m * (std::tan(th) / theta_d)) : Vec2<double>::Zero();
  }
  // the normalised point tan(θ)·m/θ_d and the distorted m it is computed from
  static double ResidualScale(const Inputs<double>& x) {
    const Vec4<double>& k = std::get<1>(x);
    const double m = std::max((std::abs(std::get<0>(x)(0)) + std::abs(k(2))) / std::abs(k(0)),
                              (std::abs(std::get<0>(x)(1)) + std::abs(k(3))) / std::abs(k(1)));
    return 1.0 + 4.0 * m * m + ReferenceResidual(x).norm();
  }
};

}  // namespace cameras

namespace traits {
struct UnprojectRadtanCall : UnprojectRadtan {
  template <typename S, typename... A>
  static auto Kernel(A&&... a) { return slamjac::UnprojectRadtan<S>(std::forward<A>(a)...); }
};
struct UnprojectEquidistantCall : UnprojectEquidistant {
  template <typename S, typename... A>
  static auto Kernel(A&&... a) { return slamjac::UnprojectEquidistant<S>(std::forward<A>(a)...); }
};
// The double-sphere kernels' plain call (kernel_traits.py gives kernels with a value
// output no Call), for WithValidity.
struct ProjectDoubleSphereCall : ProjectDoubleSphere {
  template <typename S, typename... A>
  static auto Kernel(A&&... a) { return slamjac::ProjectDoubleSphere<S>(std::forward<A>(a)...); }
};
struct UnprojectDoubleSphereCall : UnprojectDoubleSphere {
  template <typename S, typename... A>
  static auto Kernel(A&&... a) { return slamjac::UnprojectDoubleSphere<S>(std::forward<A>(a)...); }
};
struct ReprojectionErrorDoubleSphereTcwLeftCall : ReprojectionErrorDoubleSphereTcwLeft {
  template <typename S, typename... A>
  static auto Kernel(A&&... a) { return slamjac::ReprojectionErrorDoubleSphereTcwLeft<S>(std::forward<A>(a)...); }
};
struct ReprojectionErrorDoubleSphereTwcRightCall : ReprojectionErrorDoubleSphereTwcRight {
  template <typename S, typename... A>
  static auto Kernel(A&&... a) { return slamjac::ReprojectionErrorDoubleSphereTwcRight<S>(std::forward<A>(a)...); }
};
}  // namespace traits

// UnprojectEquidistant's FD with one Richardson step (as the Python harness takes it): its
// J_distortion's k4 column, du/dk4 = -(tan θ)'·θ⁹/θ_d' near tan's pole, has a large third
// derivative; the plain central difference's truncation error reached 6.8e-6 of |J| at
// 1.3 rad (21 of 1000 samples over the 1e-6 tolerance; ∝ h²: truncation, not rounding).
template <class Traits, typename S>
struct KernelTolerance<cameras::WithValidity<cameras::UnprojectEquidistantCase<Traits>>, S> {
  static constexpr double kFdStep = 1e-5;
  static constexpr double kJacobianRtol = Precision<S>::kJacobianRtol;
  static constexpr double kResidualRtol = Precision<S>::kResidualRtol;
  static constexpr bool kRichardson = true;
};
}  // namespace slamjac_test

namespace cam = slamjac_test::cameras;
namespace tr = slamjac_test::traits;
using cam::Model;
using Radtan = cam::ProjectCase<tr::ProjectRadtan, Model::kRadtan>;
using Equidistant = cam::ProjectCase<tr::ProjectEquidistant, Model::kEquidistant>;
using DoubleSphere = cam::WithValidity<cam::ProjectCase<tr::ProjectDoubleSphereCall, Model::kDoubleSphere>>;
using UnprojectDS = cam::WithValidity<cam::UnprojectCase<tr::UnprojectDoubleSphereCall>>;
using UnprojectRT = cam::WithValidity<cam::UnprojectRadtanCase<tr::UnprojectRadtanCall>>;
using UnprojectEQ = cam::WithValidity<cam::UnprojectEquidistantCase<tr::UnprojectEquidistantCall>>;
using PinholeTwc = cam::ReprojectionCase<tr::ReprojectionErrorTwcRight, Model::kPinhole, true>;
using RadtanTcw = cam::ReprojectionCase<tr::ReprojectionErrorRadtanTcwLeft, Model::kRadtan, false>;
using RadtanTwc = cam::ReprojectionCase<tr::ReprojectionErrorRadtanTwcRight, Model::kRadtan, true>;
using EquidistantTcw = cam::ReprojectionCase<tr::ReprojectionErrorEquidistantTcwLeft, Model::kEquidistant, false>;
using EquidistantTwc = cam::ReprojectionCase<tr::ReprojectionErrorEquidistantTwcRight, Model::kEquidistant, true>;
using DoubleSphereTcw = cam::WithValidity<
    cam::ReprojectionCase<tr::ReprojectionErrorDoubleSphereTcwLeftCall, Model::kDoubleSphere, false>>;
using DoubleSphereTwc = cam::WithValidity<
    cam::ReprojectionCase<tr::ReprojectionErrorDoubleSphereTwcRightCall, Model::kDoubleSphere, true>>;

#define CAMERA_CASES(X) \
  X(Radtan) X(Equidistant) X(DoubleSphere) X(UnprojectDS) X(UnprojectRT) X(UnprojectEQ) X(PinholeTwc) X(RadtanTcw) X(RadtanTwc) \
  X(EquidistantTcw) X(EquidistantTwc) X(DoubleSphereTcw) X(DoubleSphereTwc)
#define CAMERA_CASE(K)                            \
  SLAMJAC_KERNEL_CASE(K##_double, K, double); \
  SLAMJAC_KERNEL_CASE(K##_float, K, float);
CAMERA_CASES(CAMERA_CASE)

using CameraCases = ::testing::Types<
    Radtan_double, Radtan_float, Equidistant_double, Equidistant_float, DoubleSphere_double, DoubleSphere_float,
    UnprojectDS_double, UnprojectDS_float, UnprojectRT_double, UnprojectRT_float, UnprojectEQ_double, UnprojectEQ_float, PinholeTwc_double, PinholeTwc_float, RadtanTcw_double, RadtanTcw_float,
    RadtanTwc_double, RadtanTwc_float, EquidistantTcw_double, EquidistantTcw_float, EquidistantTwc_double,
    EquidistantTwc_float, DoubleSphereTcw_double, DoubleSphereTcw_float, DoubleSphereTwc_double,
    DoubleSphereTwc_float>;
SLAMJAC_KERNEL_TYPED_TESTS(Cameras, CameraCases);
