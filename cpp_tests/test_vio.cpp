// VIO projection kernels (generated/cpp/include/slamjac/vio/): VioProjectionError,
// VioProjectionErrorPixel, VioProjectionErrorPixelEquidistant and VioProjectionErrorTd
// against central finite differences under the documented updates (p ← p + δp,
// q ← q ⊗ Exp(δθ) for both body poses and the extrinsic; ρ, t_d, the intrinsics and the
// distortion additive), against an independent residual (Eigen's quaternions, the point
// X_cj = R_bcᵀ(R_jᵀ(R_i(R_bc·X_ci + p_bc) + p_i − p_j) − p_bc) with X_ci = bearing/ρ, not
// the kernels' scaled form), and for consistency across requested-Jacobian subsets, in
// double and float (kernel_harness.h).
#include <cmath>
#include <cstddef>
#include <tuple>
#include <type_traits>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "kernel_harness.h"
#include "kernel_traits/vio.h"
#include "manifold_fd.h"

namespace slamjac_test {
namespace vio {

template <typename S>
using Quat = Eigen::Quaternion<S>;
using Vec2d = Eigen::Matrix<double, 2, 1>;
using Vec4d = Eigen::Matrix<double, 4, 1>;

// The inputs every kernel starts with, in kernels.json order.
enum : std::size_t { kPi_ = 0, kQi, kPj, kQj, kPbc, kQbc, kRho };

// As py_tests/families/vio.py: a point in front of both cameras; rotations random (a
// quarter negated), the anchor at depth 0.3–30 within ±0.8 on the normalised plane, the
// point in camera j at 0.5–2 times that depth, p_j solved for it.
struct Geometry {
  Vec3<double> p_i, p_j, p_bc;
  Quat<double> q_i, q_j, q_bc;
  double rho;
  Vec2d z_i, z_cj;   // the anchor's and the exact j projection (normalised)
};

Quat<double> RandomRotation(Sampler& s, int i) {
  Quat<double> q = (i % 2 == 0) ? QuatExp<double>(s.StratifiedRotationVector(i / 2)) : s.UnitQuaternion();
  if (s.Uniform01() < 0.25) q.coeffs() = -q.coeffs();
  return q;
}

Geometry SampleGeometry(Sampler& s, int i) {
  Geometry g;
  g.p_i = s.UniformVector<3>(-5, 5);
  g.p_bc = s.UniformVector<3>(-0.3, 0.3);
  g.q_i = RandomRotation(s, i);
  g.q_j = s.UnitQuaternion();
  g.q_bc = s.UnitQuaternion();
  const double depth_i = std::exp(s.Uniform(std::log(0.3), std::log(30.0)));
  const double depth_j = depth_i * std::exp(s.Uniform(std::log(0.5), std::log(2.0)));
  g.z_i = s.UniformVector<2>(-0.8, 0.8);
  g.z_cj = s.UniformVector<2>(-0.8, 0.8);
  g.rho = 1.0 / depth_i;
  const Vec3<double> X_ci = Vec3<double>(g.z_i(0), g.z_i(1), 1.0) * depth_i;
  const Vec3<double> X_cj = Vec3<double>(g.z_cj(0), g.z_cj(1), 1.0) * depth_j;
  const Vec3<double> X_w = g.q_i * (g.q_bc * X_ci + g.p_bc) + g.p_i;
  g.p_j = X_w - g.q_j * (g.q_bc * X_cj + g.p_bc);
  return g;
}

// X_cj for the anchor bearing (X_ci = bearing/ρ), by Eigen's quaternions.
template <class Tuple>
Vec3<double> CameraJPoint(const Tuple& x, const Vec3<double>& bearing) {
  const Vec3<double> X_ci = bearing / std::get<kRho>(x);
  const Vec3<double> X_w = std::get<kQi>(x) * (std::get<kQbc>(x) * X_ci + std::get<kPbc>(x)) + std::get<kPi_>(x);
  return std::get<kQbc>(x).conjugate() * (std::get<kQj>(x).conjugate() * (X_w - std::get<kPj>(x)) - std::get<kPbc>(x));
}

// The terms the residual is computed from (py_tests/families/vio.py's scale): those of
// f = ρ·X_cj over |f_z|.
template <class Tuple>
double NormalisedScale(const Tuple& x, const Vec3<double>& bearing) {
  const double rho = std::get<kRho>(x);
  const Vec3<double> f = CameraJPoint(x, bearing) * rho;
  const double p = std::get<kPi_>(x).cwiseAbs().sum() + std::get<kPj>(x).cwiseAbs().sum() +
                   2 * std::get<kPbc>(x).cwiseAbs().sum();
  return (f.cwiseAbs().sum() + std::abs(rho) * p + bearing.cwiseAbs().sum()) / std::abs(f(2)) + 1.0;
}

// The terms J_rho is a difference of (py_tests/families/vio.py's jacobian_scale):
// ∂(f_xy/f_z)/∂ρ = B_xy/f_z − f_xy·B_z/f_z², B = ∂f/∂ρ the translations rotated into j.
template <class Tuple>
double RhoTermScale(const Tuple& x, const Vec3<double>& bearing) {
  const Vec3<double> f = CameraJPoint(x, bearing) * std::get<kRho>(x);
  const double p = std::get<kPi_>(x).cwiseAbs().sum() + std::get<kPj>(x).cwiseAbs().sum() +
                   2 * std::get<kPbc>(x).cwiseAbs().sum();
  return p / std::abs(f(2)) * (1.0 + f.cwiseAbs().sum() / std::abs(f(2)));
}

// x ⊞ δ for the pose Jacobians 0, 1, 2 (p ← p + δp, q ← q ⊗ Exp(δθ)) and ρ (3).
template <std::size_t I, typename Tuple, typename D>
void RetractPoses(Tuple& x, const D& d) {
  static_assert(I <= 3, "the poses and rho only");
  if constexpr (I <= 2) {
    constexpr std::size_t p = 2 * I;
    std::get<p>(x) += d.template head<3>();
    std::get<p + 1>(x) = QuatRetractRight<double>(std::get<p + 1>(x), Vec3<double>(d.template tail<3>()));
  } else {
    std::get<kRho>(x) += d(0);
  }
}

template <typename Tuple>
void SetPoses(Tuple& x, const Geometry& g) {
  std::get<kPi_>(x) = g.p_i;
  std::get<kQi>(x) = g.q_i;
  std::get<kPj>(x) = g.p_j;
  std::get<kQj>(x) = g.q_j;
  std::get<kPbc>(x) = g.p_bc;
  std::get<kQbc>(x) = g.q_bc;
  std::get<kRho>(x) = g.rho;
}

struct Normalised : traits::VioProjectionError {
  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    RetractPoses<I>(x, d);
    return x;
  }
  static Inputs<double> Sample(Sampler& s, int i) {
    const Geometry g = SampleGeometry(s, i);
    Inputs<double> x;
    SetPoses(x, g);
    std::get<7>(x) = g.z_i;
    std::get<8>(x) = g.z_cj + Vec2d(0.01 * s.Normal(), 0.01 * s.Normal());
    return x;
  }
  static Vec3<double> Bearing(const Inputs<double>& x) { return Vec3<double>(std::get<7>(x)(0), std::get<7>(x)(1), 1.0); }
  static Vec2d ReferenceResidual(const Inputs<double>& x) {
    const Vec3<double> X = CameraJPoint(x, Bearing(x));
    return X.head<2>() / X(2) - std::get<8>(x);
  }
  static double ResidualScale(const Inputs<double>& x) {
    return NormalisedScale(x, Bearing(x)) + std::get<8>(x).cwiseAbs().maxCoeff();
  }
  template <std::size_t I>
  static double JacobianScale(const Inputs<double>& x) {
    return I == 3 ? RhoTermScale(x, Bearing(x)) : 0.0;
  }
};

struct Pixel : traits::VioProjectionErrorPixel {
  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    if constexpr (I == 4) {
      std::get<9>(x) += d;                                  // J_intrinsics: c ← c + δc
    } else {
      RetractPoses<I>(x, d);
    }
    return x;
  }
  static Inputs<double> Sample(Sampler& s, int i) {
    const Geometry g = SampleGeometry(s, i);
    Inputs<double> x;
    SetPoses(x, g);
    const Vec4d K(s.Uniform(300, 1200), s.Uniform(300, 1200), s.Uniform(200, 700), s.Uniform(150, 500));
    std::get<9>(x) = K;
    std::get<7>(x) = K.head<2>().cwiseProduct(g.z_i) + K.tail<2>();
    std::get<8>(x) = K.head<2>().cwiseProduct(g.z_cj) + K.tail<2>() + Vec2d(3.0 * s.Normal(), 3.0 * s.Normal());
    return x;
  }
  static Vec3<double> Bearing(const Inputs<double>& x) {
    const Vec4d& K = std::get<9>(x);
    return Vec3<double>((std::get<7>(x)(0) - K(2)) / K(0), (std::get<7>(x)(1) - K(3)) / K(1), 1.0);
  }
  static Vec2d ReferenceResidual(const Inputs<double>& x) {
    const Vec3<double> X = CameraJPoint(x, Bearing(x));
    const Vec4d& K = std::get<9>(x);
    return Vec2d(K(0) * X(0) / X(2) + K(2), K(1) * X(1) / X(2) + K(3)) - std::get<8>(x);
  }
  static double ResidualScale(const Inputs<double>& x) {
    const Vec4d& K = std::get<9>(x);
    return NormalisedScale(x, Bearing(x)) * K.head<2>().cwiseAbs().maxCoeff() +
           K.tail<2>().cwiseAbs().maxCoeff() + std::get<8>(x).cwiseAbs().maxCoeff();
  }
  template <std::size_t I>
  static double JacobianScale(const Inputs<double>& x) {
    return I == 3 ? RhoTermScale(x, Bearing(x)) * std::get<9>(x).head<2>().cwiseAbs().maxCoeff() : 0.0;
  }
};

struct Td : traits::VioProjectionErrorTd {
  enum : std::size_t { kTd = 7, kZi, kZj, kVi, kVj, kTdi, kTdj };
  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    if constexpr (I == 4) {
      std::get<kTd>(x) += d(0);                             // J_td: t_d ← t_d + δt_d
    } else {
      RetractPoses<I>(x, d);
    }
    return x;
  }
  static Inputs<double> Sample(Sampler& s, int i) {
    const Geometry g = SampleGeometry(s, i);
    Inputs<double> x;
    SetPoses(x, g);
    std::get<kTd>(x) = s.Uniform(-0.05, 0.05);
    std::get<kTdi>(x) = s.Uniform(-0.05, 0.05);
    std::get<kTdj>(x) = s.Uniform(-0.05, 0.05);
    std::get<kVi>(x) = s.UniformVector<2>(-2, 2);
    std::get<kVj>(x) = s.UniformVector<2>(-2, 2);
    std::get<kZi>(x) = g.z_i;
    std::get<kZj>(x) = g.z_cj + Vec2d(0.01 * s.Normal(), 0.01 * s.Normal());
    return x;
  }
  static Vec2d Shifted(const Inputs<double>& x, std::size_t z, std::size_t v, std::size_t t) {
    const Vec2d& zz = (z == kZi) ? std::get<kZi>(x) : std::get<kZj>(x);
    const Vec2d& vv = (v == kVi) ? std::get<kVi>(x) : std::get<kVj>(x);
    const double tt = (t == kTdi) ? std::get<kTdi>(x) : std::get<kTdj>(x);
    return zz - (std::get<kTd>(x) - tt) * vv;
  }
  static Vec3<double> Bearing(const Inputs<double>& x) {
    const Vec2d z = Shifted(x, kZi, kVi, kTdi);
    return Vec3<double>(z(0), z(1), 1.0);
  }
  static Vec2d ReferenceResidual(const Inputs<double>& x) {
    const Vec3<double> X = CameraJPoint(x, Bearing(x));
    return X.head<2>() / X(2) - Shifted(x, kZj, kVj, kTdj);
  }
  static double ResidualScale(const Inputs<double>& x) {
    return NormalisedScale(x, Bearing(x)) + std::get<kZj>(x).cwiseAbs().maxCoeff() +
           std::get<kVj>(x).cwiseAbs().maxCoeff() * (std::abs(std::get<kTd>(x)) + std::abs(std::get<kTdj>(x)));
  }
  template <std::size_t I>
  static double JacobianScale(const Inputs<double>& x) {
    return I == 3 ? RhoTermScale(x, Bearing(x)) : 0.0;
  }
};

// OpenCV's fisheye (equidistant) model, re-typed from its definition: pixel of a
// camera-frame point, and the undistorted normalised point of a pixel by 30 Newton steps on
// θ·(1 + k1θ² + k2θ⁴ + k3θ⁶ + k4θ⁸) = θ_d.
inline Vec2d FisheyeProject(const Vec3<double>& X, const Vec4d& K, const Vec4d& d) {
  const double a = X(0) / X(2), b = X(1) / X(2), r = std::sqrt(a * a + b * b);
  const double th = std::atan(r), t2 = th * th;
  const double sc = r > 0 ? th * (1 + t2 * (d(0) + t2 * (d(1) + t2 * (d(2) + t2 * d(3))))) / r : 1.0;
  return Vec2d(K(0) * sc * a + K(2), K(1) * sc * b + K(3));
}
inline Vec3<double> FisheyeBearing(const Vec2d& u, const Vec4d& K, const Vec4d& d) {
  const Vec2d m((u(0) - K(2)) / K(0), (u(1) - K(3)) / K(1));
  const double theta_d = m.norm();
  double th = theta_d;
  for (int it = 0; it < 30; ++it) {
    const double t2 = th * th;
    th -= (th * (1 + t2 * (d(0) + t2 * (d(1) + t2 * (d(2) + t2 * d(3))))) - theta_d) /
          (1 + t2 * (3 * d(0) + t2 * (5 * d(1) + t2 * (7 * d(2) + t2 * 9 * d(3)))));
  }
  const Vec2d a = theta_d > 0 ? Vec2d(m * (std::tan(th) / theta_d)) : Vec2d::Zero();
  return Vec3<double>(a(0), a(1), 1.0);
}

// VioProjectionErrorPixelEquidistant: inputs (poses, ρ, u_i, u_j, intrinsics, distortion);
// a fisheye camera (focal 200–500 px, OpenCV-typical k), the anchor ≤ 0.85 rad off the axis
// (inside UnprojectEquidistant's convergence range), as py_tests/families/vio.py.
struct Fisheye : traits::VioProjectionErrorPixelEquidistant {
  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    if constexpr (I == 4) {
      std::get<9>(x) += d;                                  // J_intrinsics: c ← c + δc
    } else if constexpr (I == 5) {
      std::get<10>(x) += d;                                 // J_distortion: k ← k + δk
    } else {
      RetractPoses<I>(x, d);
    }
    return x;
  }
  static Inputs<double> Sample(Sampler& s, int i) {
    const Geometry g = SampleGeometry(s, i);
    Inputs<double> x;
    SetPoses(x, g);
    const Vec4d K(s.Uniform(200, 500), s.Uniform(200, 500), s.Uniform(200, 700), s.Uniform(150, 500));
    const Vec4d d(s.Uniform(-0.05, 0.05), s.Uniform(-0.02, 0.02), s.Uniform(-0.01, 0.01), s.Uniform(-0.005, 0.005));
    std::get<9>(x) = K;
    std::get<10>(x) = d;
    std::get<7>(x) = FisheyeProject(Vec3<double>(g.z_i(0), g.z_i(1), 1.0), K, d);
    std::get<8>(x) = FisheyeProject(Vec3<double>(g.z_cj(0), g.z_cj(1), 1.0), K, d) +
                     Vec2d(3.0 * s.Normal(), 3.0 * s.Normal());
    return x;
  }
  static Vec3<double> Bearing(const Inputs<double>& x) {
    return FisheyeBearing(std::get<7>(x), std::get<9>(x), std::get<10>(x));
  }
  static Vec2d ReferenceResidual(const Inputs<double>& x) {
    return FisheyeProject(CameraJPoint(x, Bearing(x)), std::get<9>(x), std::get<10>(x)) - std::get<8>(x);
  }
  static double ResidualScale(const Inputs<double>& x) {
    const Vec4d& K = std::get<9>(x);
    return NormalisedScale(x, Bearing(x)) * K.head<2>().cwiseAbs().maxCoeff() +
           K.tail<2>().cwiseAbs().maxCoeff() + std::get<8>(x).cwiseAbs().maxCoeff();
  }
  template <std::size_t I>
  static double JacobianScale(const Inputs<double>& x) {
    return I == 3 ? RhoTermScale(x, Bearing(x)) * std::get<9>(x).head<2>().cwiseAbs().maxCoeff() : 0.0;
  }
};

}  // namespace vio

// r(ρ) = a(ρ)/b(ρ) with both affine in ρ: its third derivative in ρ is ~(B_z/f_z)³ times
// r's scale, large for a near point seen from a long baseline, and the plain central
// difference came within 0.6× of the 1e-6 tolerance (J_rho, double, 1000 samples). One
// Richardson step removes the h² term.
template <typename S>
struct KernelTolerance<vio::Normalised, S> {
  static constexpr double kFdStep = 1e-5;
  static constexpr double kJacobianRtol = Precision<S>::kJacobianRtol;
  static constexpr double kResidualRtol = Precision<S>::kResidualRtol;
  static constexpr bool kRichardson = true;
};
template <typename S>
struct KernelTolerance<vio::Pixel, S> : KernelTolerance<vio::Normalised, S> {};
template <typename S>
struct KernelTolerance<vio::Td, S> : KernelTolerance<vio::Normalised, S> {};
template <typename S>
struct KernelTolerance<vio::Fisheye, S> : KernelTolerance<vio::Normalised, S> {};

}  // namespace slamjac_test

namespace vt = slamjac_test::vio;
SLAMJAC_KERNEL_CASE(Normalised_double, vt::Normalised, double);
SLAMJAC_KERNEL_CASE(Normalised_float, vt::Normalised, float);
SLAMJAC_KERNEL_CASE(Pixel_double, vt::Pixel, double);
SLAMJAC_KERNEL_CASE(Pixel_float, vt::Pixel, float);
SLAMJAC_KERNEL_CASE(Td_double, vt::Td, double);
SLAMJAC_KERNEL_CASE(Td_float, vt::Td, float);
SLAMJAC_KERNEL_CASE(Fisheye_double, vt::Fisheye, double);
SLAMJAC_KERNEL_CASE(Fisheye_float, vt::Fisheye, float);
using VioCases = ::testing::Types<Normalised_double, Normalised_float, Pixel_double, Pixel_float,
                                  Td_double, Td_float, Fisheye_double, Fisheye_float>;
SLAMJAC_KERNEL_TYPED_TESTS(Vio, VioCases);
