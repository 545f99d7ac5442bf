// Ceres autodiff counterparts of the generated kernels: the retractions the generated
// Jacobians are taken for, written for any scalar T (double or ceres::Jet), and a helper that
// evaluates an AutoDiffCostFunction into the bench's Eigen outputs.
//
// The autodiff Jacobian of a kernel is d r(x ⊞ δ)/dδ at δ = 0: the cost function's parameter
// block is δ (all zero), the base state x is held by the functor, and ⊞ is applied inside the
// functor exactly as the kernel's retraction says — Exp through its small-angle branch, which
// is where δ = 0 lands (first-order exact, like Sophus and Ceres' own AngleAxisRotatePoint).
// Euclidean inputs (a point, an inverse depth, intrinsics) are parameter blocks themselves.
//
// Only compiled with BENCH_CERES (Ceres is double only).
#pragma once

#if BENCH_CERES
#include <ceres/autodiff_cost_function.h>
#include <ceres/rotation.h>

#include <Eigen/Core>

#include "bench_harness.h"

namespace bench_ad {

template <typename T>
using Vec3 = Eigen::Matrix<T, 3, 1>;
template <typename T>
using Mat3 = Eigen::Matrix<T, 3, 3>;

using bench::hat;

// Exp of so(3) (Ceres' AngleAxisToRotationMatrix: Rodrigues, first-order series at θ² = 0).
template <typename T>
Mat3<T> so3_exp(const T* w) {
  Mat3<T> R;
  ceres::AngleAxisToRotationMatrix(w, ceres::ColumnMajorAdapter3x3(R.data()));
  return R;
}

// J_l(φ)·v, the left Jacobian of SO(3) applied to v: v + (1−cos θ)/θ²·φ×v + (θ−sin θ)/θ³·φ×(φ×v),
// with the Taylor branch near θ = 0 (where δ = 0 evaluates it).
template <typename T>
Vec3<T> so3_left_jacobian_times(const Vec3<T>& phi, const Vec3<T>& v) {
  const T theta2 = phi.squaredNorm();
  const Vec3<T> pv = phi.cross(v), ppv = phi.cross(pv);
  if (theta2 < T(1e-8)) return v + T(0.5) * pv + T(1.0 / 6.0) * ppv;
  using std::cos;
  using std::sin;
  using std::sqrt;
  const T theta = sqrt(theta2);
  return v + (T(1) - cos(theta)) / theta2 * pv + (theta - sin(theta)) / (theta2 * theta) * ppv;
}

// The retractions as a careful Ceres user writes them when only the transformed point
// X' = R·X + t is needed (the residual sees the pose through X' alone, so this is x ⊞ δ
// composed with the residual, rotating one point instead of building R'):
//   se3_left    T ← Exp(δξ)·T:      X' ← Exp(δω)·X' + J_l(δω)·δv
//   se3_right   T ← T·Exp(δξ):      X' ← R·(Exp(δω)·X + J_l(δω)·δv) + t
//   so3xr3_left R ← Exp(δw)·R, t ← t + δt:   X' ← Exp(δw)·(R·X) + t + δt
template <typename T>
Vec3<T> rotate(const T* w, const Vec3<T>& x) {
  Vec3<T> y;
  ceres::AngleAxisRotatePoint(w, x.data(), y.data());
  return y;
}

struct Se3LeftPlus {
  template <typename T, typename S>
  static Vec3<T> point(const Mat3<S>& R, const Vec3<S>& t, const T* d, const Vec3<T>& X) {
    const Vec3<T> Xc = R.template cast<T>() * X + t.template cast<T>();
    return rotate(d, Xc) + so3_left_jacobian_times(Vec3<T>(d[0], d[1], d[2]), Vec3<T>(d[3], d[4], d[5]));
  }
};
struct Se3RightPlus {
  template <typename T, typename S>
  static Vec3<T> point(const Mat3<S>& R, const Vec3<S>& t, const T* d, const Vec3<T>& X) {
    const Vec3<T> local = rotate(d, X) + so3_left_jacobian_times(Vec3<T>(d[0], d[1], d[2]), Vec3<T>(d[3], d[4], d[5]));
    return R.template cast<T>() * local + t.template cast<T>();
  }
};
struct So3xR3LeftPlus {
  template <typename T, typename S>
  static Vec3<T> point(const Mat3<S>& R, const Vec3<S>& t, const T* d, const Vec3<T>& X) {
    return rotate(d, Vec3<T>(R.template cast<T>() * X)) + t.template cast<T>() + Vec3<T>(d[3], d[4], d[5]);
  }
};

// Whole-pose retractions, for residuals that need R' and t' themselves (relative pose).
// T ← Exp(δξ)·T, δξ = [δω; δv]: R ← Exp(δω)·R, t ← Exp(δω)·t + J_l(δω)·δv.
template <typename T, typename S>
void se3_left_plus(const Mat3<S>& R, const Vec3<S>& t, const T* d, Mat3<T>* R_out, Vec3<T>* t_out) {
  const Mat3<T> E = so3_exp(d);
  *R_out = E * R.template cast<T>();
  *t_out = E * t.template cast<T>() + so3_left_jacobian_times(Vec3<T>(d[0], d[1], d[2]), Vec3<T>(d[3], d[4], d[5]));
}

// T ← T·Exp(δξ): R ← R·Exp(δω), t ← t + R·J_l(δω)·δv.
template <typename T, typename S>
void se3_right_plus(const Mat3<S>& R, const Vec3<S>& t, const T* d, Mat3<T>* R_out, Vec3<T>* t_out) {
  const Mat3<T> Rt = R.template cast<T>();
  *R_out = Rt * so3_exp(d);
  *t_out = t.template cast<T>() + Rt * so3_left_jacobian_times(Vec3<T>(d[0], d[1], d[2]), Vec3<T>(d[3], d[4], d[5]));
}

struct Se3LeftPose {
  template <typename T, typename S>
  static void apply(const Mat3<S>& R, const Vec3<S>& t, const T* d, Mat3<T>* Ro, Vec3<T>* to) {
    se3_left_plus(R, t, d, Ro, to);
  }
};
struct Se3RightPose {
  template <typename T, typename S>
  static void apply(const Mat3<S>& R, const Vec3<S>& t, const T* d, Mat3<T>* Ro, Vec3<T>* to) {
    se3_right_plus(R, t, d, Ro, to);
  }
};

// x with its derivative part dropped (a value the model treats as a constant).
template <typename T>
T constant(const T& x) { return x; }
template <typename S, int N>
ceres::Jet<S, N> constant(const ceres::Jet<S, N>& x) { return ceres::Jet<S, N>(x.a); }

// Copies a row-major Ceres Jacobian into an Eigen (column-major) block.
template <int M, int N, typename Out>
void copy_jacobian(const double* J, Out* out) {
  *out = Eigen::Map<const Eigen::Matrix<double, M, N, (N == 1 ? Eigen::ColMajor : Eigen::RowMajor)>>(J);
}

}  // namespace bench_ad
#endif
