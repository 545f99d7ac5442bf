// Reprojection kernels (generated/cpp/include/slamjac/reprojection/) against central
// finite differences under the perturbation each header documents, against an
// independent residual, and for consistency across requested-Jacobian subsets.
// Tolerances and the float strategy: kernel_harness.h.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <tuple>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "slamjac/slamjac.h"

#include "kernel_harness.h"
#include "kernel_traits/reprojection.h"
#include "manifold_fd.h"

namespace slamjac_test {
namespace reprojection {

// Inputs shared by the three kernels, apart from how the rotation is given.
struct ReprojectionSample {
  Vec3<double> w;  // rotation vector, R = Exp(w)
  Mat3<double> R;
  Vec3<double> t, X;
  Vec2<double> p;
  Vec4<double> intrinsics;
};

// R: uniformly random for even i; for odd i, and always when stratified_rotation is set,
// Exp(w) with |w| from Sampler::StratifiedAngle (0, 1e-8, 1e-4, …, near 1 rad, … π).
// The point is placed in front of the camera, Z' ∈ [1, 10], |X'/Z'|, |Y'/Z'| ≤ 0.6;
// t ∈ [−3, 3]³; the observation is the projection plus up to ±3 px.
ReprojectionSample SampleReprojection(Sampler& s, int i, bool stratified_rotation) {
  ReprojectionSample out;
  if (stratified_rotation || i % 2 == 1) {
    out.w = s.StratifiedRotationVector(stratified_rotation ? i : i / 2);
    out.R = So3Exp<double>(out.w);
  } else {
    const Eigen::AngleAxisd aa(s.UnitQuaternion());
    out.w = aa.angle() * aa.axis();
    out.R = aa.toRotationMatrix();
  }
  const Vec3<double> Xc = s.PointInFront(1.0, 10.0, 0.6);
  out.t = s.UniformVector<3>(-3.0, 3.0);
  out.X = out.R.transpose() * (Xc - out.t);
  out.intrinsics = s.Intrinsics();
  out.p = PinholeProject<double>(Xc, out.intrinsics) + s.UniformVector<2>(-3.0, 3.0);
  return out;
}

Vec2<double> ReferenceReprojection(const Mat3<double>& R, const Vec3<double>& t,
                                   const Vec3<double>& X, const Vec2<double>& p,
                                   const Vec4<double>& intrinsics) {
  return p - PinholeProject<double>(R * X + t, intrinsics);
}

// Size of the terms e = p − π(·) is the difference of: |p|, |c| and |f·X'/Z'|.
double ReprojectionScale(const Mat3<double>& R, const Vec3<double>& t, const Vec3<double>& X,
                         const Vec2<double>& p, const Vec4<double>& intrinsics) {
  const Vec3<double> Xc = R * X + t;
  return std::max({p.cwiseAbs().maxCoeff(), intrinsics.cwiseAbs().maxCoeff(),
                   std::abs(intrinsics(0) * Xc(0) / Xc(2)),
                   std::abs(intrinsics(1) * Xc(1) / Xc(2))});
}

enum : std::size_t { kRot = 0, kT = 1, kX = 2, kP = 3, kK = 4 };

// ReprojectionErrorSo3xR3Left: J_pose for R ← Exp(δw)·R, t ← t + δt; J_point for X ← X + δX.
struct So3xR3Left : traits::ReprojectionErrorSo3xR3Left {
  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    if constexpr (I == 0) {
      std::get<kRot>(x) = So3RetractLeft<double>(std::get<kRot>(x), d.template head<3>());
      std::get<kT>(x) += d.template tail<3>();
    } else {
      std::get<kX>(x) += d;
    }
    return x;
  }
  static Inputs<double> Sample(Sampler& s, int i) {
    const ReprojectionSample r = SampleReprojection(s, i, false);
    return {r.R, r.t, r.X, r.p, r.intrinsics};
  }
  static Vec2<double> ReferenceResidual(const Inputs<double>& x) {
    return std::apply(ReferenceReprojection, x);
  }
  static double ResidualScale(const Inputs<double>& x) { return std::apply(ReprojectionScale, x); }
};

// ReprojectionErrorSe3Left: J_pose for T ← Exp(δξ)·T, δξ = [δω; δv], applied through the
// 4×4 matrix exponential (so t ← Exp(δω)t + J_l(δω)δv); J_point for X ← X + δX.
struct Se3Left : traits::ReprojectionErrorSe3Left {
  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    if constexpr (I == 0) {
      const Pose<double> T =
          Se3RetractLeft<double>({std::get<kRot>(x), std::get<kT>(x)}, Vec6<double>(d));
      std::get<kRot>(x) = T.R;
      std::get<kT>(x) = T.t;
    } else {
      std::get<kX>(x) += d;
    }
    return x;
  }
  static Inputs<double> Sample(Sampler& s, int i) {
    const ReprojectionSample r = SampleReprojection(s, i, false);
    return {r.R, r.t, r.X, r.p, r.intrinsics};
  }
  static Vec2<double> ReferenceResidual(const Inputs<double>& x) {
    return std::apply(ReferenceReprojection, x);
  }
  static double ResidualScale(const Inputs<double>& x) { return std::apply(ReprojectionScale, x); }
};

// ReprojectionErrorRotvec: R = Exp(w); J_pose for the additive w ← w + δw, t ← t + δt;
// J_point for X ← X + δX. Every sample's |w| is stratified (0, 1e-8, 1e-4, small, just
// under/over 1 rad where the kernel's series/closed-form branches switch, up to π).
struct Rotvec : traits::ReprojectionErrorRotvec {
  template <std::size_t I, typename D>
  static Inputs<double> Retract(Inputs<double> x, const D& d) {
    if constexpr (I == 0) {
      std::get<kRot>(x) += d.template head<3>();
      std::get<kT>(x) += d.template tail<3>();
    } else {
      std::get<kX>(x) += d;
    }
    return x;
  }
  static Inputs<double> Sample(Sampler& s, int i) {
    const ReprojectionSample r = SampleReprojection(s, i, true);
    return {r.w, r.t, r.X, r.p, r.intrinsics};
  }
  static Vec2<double> ReferenceResidual(const Inputs<double>& x) {
    return ReferenceReprojection(So3Exp<double>(std::get<kRot>(x)), std::get<kT>(x),
                                 std::get<kX>(x), std::get<kP>(x), std::get<kK>(x));
  }
  static double ResidualScale(const Inputs<double>& x) {
    return ReprojectionScale(So3Exp<double>(std::get<kRot>(x)), std::get<kT>(x),
                             std::get<kX>(x), std::get<kP>(x), std::get<kK>(x));
  }
};

}  // namespace reprojection
}  // namespace slamjac_test

namespace rp = slamjac_test::reprojection;
SLAMJAC_KERNEL_CASE(So3xR3Left_double, rp::So3xR3Left, double);
SLAMJAC_KERNEL_CASE(So3xR3Left_float, rp::So3xR3Left, float);
SLAMJAC_KERNEL_CASE(Se3Left_double, rp::Se3Left, double);
SLAMJAC_KERNEL_CASE(Se3Left_float, rp::Se3Left, float);
SLAMJAC_KERNEL_CASE(Rotvec_double, rp::Rotvec, double);
SLAMJAC_KERNEL_CASE(Rotvec_float, rp::Rotvec, float);

using ReprojectionCases =
    ::testing::Types<So3xR3Left_double, So3xR3Left_float, Se3Left_double, Se3Left_float,
                     Rotvec_double, Rotvec_float>;
SLAMJAC_KERNEL_TYPED_TESTS(Reprojection, ReprojectionCases);
