// Benchmark of the generated reprojection kernels against hand-written g2o-style twins
// (bench/cpp/hand_reprojection.h) and Ceres autodiff of the same residual. Built and run by
// bench/run.py; see bench/README.md for the method (`list`, `check`, `run`, `time`).
//
// Every case evaluates the residual and both Jacobians (J_pose 2×6, J_point 2×3).
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "bench_harness.h"
#include "autodiff_support.h"
#include "hand_reprojection.h"
#include "slamjac/reprojection/reprojection_error_rotvec.h"
#include "slamjac/reprojection/reprojection_error_se3_left.h"
#include "slamjac/reprojection/reprojection_error_so3xr3_left.h"

constexpr long kInputs = 1024;   // power of two: the loop cycles with a mask
static_assert((kInputs & (kInputs - 1)) == 0, "kInputs must be a power of two");

struct BenchInput {
  Eigen::Matrix<Scalar, 3, 3> R;   // world → camera rotation, R = Exp(w)
  Eigen::Matrix<Scalar, 3, 1> w;   // its rotation vector (for the rotvec kernel)
  Eigen::Matrix<Scalar, 3, 1> t;
  Eigen::Matrix<Scalar, 3, 1> X;   // world point, in front of the camera
  Eigen::Matrix<Scalar, 2, 1> p;   // observed pixel
  Eigen::Matrix<Scalar, 4, 1> K;   // fx, fy, cx, cy
};

struct BenchOutput {
  Eigen::Matrix<Scalar, 2, 1> e = Eigen::Matrix<Scalar, 2, 1>::Zero();
  Eigen::Matrix<Scalar, 2, 6> J_pose = Eigen::Matrix<Scalar, 2, 6>::Zero();
  Eigen::Matrix<Scalar, 2, 3> J_point = Eigen::Matrix<Scalar, 2, 3>::Zero();
  double sum() const { return double(e.sum()) + double(J_pose.sum()) + double(J_point.sum()); }
};

static std::vector<BenchInput> g_in;
static std::vector<BenchOutput> g_out;

// Varied valid inputs, built in double and rounded to Scalar: rotation angle uniform in
// [0, π) about a uniform axis (about a third below 1 rad, where the rotvec kernel uses its
// series branch), a pixel in a 640×480 image at depth 1..20 along its ray, a random
// translation, intrinsics that differ per input, and ±1.5 px of measurement noise.
static void make_inputs() {
  std::mt19937_64 rng(20240601);
  auto uni = [&](double lo, double hi) { return bench::uniform(rng, lo, hi); };
  g_in.clear();
  g_in.reserve(kInputs);
  for (long i = 0; i < kInputs; ++i) {
    Eigen::Vector3d axis;
    do {
      axis = Eigen::Vector3d(uni(-1, 1), uni(-1, 1), uni(-1, 1));
    } while (axis.norm() < 0.1 || axis.norm() > 1.0);
    axis.normalize();
    const double angle = uni(0.0, 3.14159);
    const Eigen::Matrix3d R = Eigen::AngleAxisd(angle, axis).toRotationMatrix();
    const double fx = uni(400, 900), fy = fx * uni(0.98, 1.02);
    const double cx = 320 + uni(-10, 10), cy = 240 + uni(-10, 10);
    const double u = uni(0, 640), v = uni(0, 480), z = uni(1, 20);
    const Eigen::Vector3d Xc((u - cx) * z / fx, (v - cy) * z / fy, z);
    const Eigen::Vector3d t(uni(-2, 2), uni(-2, 2), uni(-2, 2));
    const Eigen::Vector3d X = R.transpose() * (Xc - t);
    BenchInput in;
    in.R = R.cast<Scalar>();
    in.w = (angle * axis).cast<Scalar>();
    in.t = t.cast<Scalar>();
    in.X = X.cast<Scalar>();
    in.p = Eigen::Vector2d(u + uni(-1.5, 1.5), v + uni(-1.5, 1.5)).cast<Scalar>();
    in.K = Eigen::Vector4d(fx, fy, cx, cy).cast<Scalar>();
    g_in.push_back(in);
  }
}

struct GenSe3Left {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.e = slamjac::ReprojectionErrorSe3Left<Scalar>(in.R, in.t, in.X, in.p, in.K,
                                                    &o.J_pose, &o.J_point);
  }
};
struct HandSe3Left {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.e = bench_hand::HandReprojectionSe3Left<Scalar>(in.R, in.t, in.X, in.p, in.K,
                                                      &o.J_pose, &o.J_point);
  }
};
struct GenSo3xR3Left {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.e = slamjac::ReprojectionErrorSo3xR3Left<Scalar>(in.R, in.t, in.X, in.p, in.K,
                                                       &o.J_pose, &o.J_point);
  }
};
struct HandSo3xR3Left {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.e = bench_hand::HandReprojectionSo3xR3Left<Scalar>(in.R, in.t, in.X, in.p, in.K,
                                                         &o.J_pose, &o.J_point);
  }
};
struct GenRotvec {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.e = slamjac::ReprojectionErrorRotvec<Scalar>(in.w, in.t, in.X, in.p, in.K,
                                                   &o.J_pose, &o.J_point);
  }
};

#if BENCH_CERES
// Ceres autodiff of e = p − π(R·X + t): the pose parameter block is δ = 0 with the kernel's
// retraction applied inside (PLUS), the point block is X itself.
template <typename Plus>
struct ReprojectionCost {
  const BenchInput* in = nullptr;
  template <typename T>
  bool operator()(const T* d, const T* X, T* r) const {
    const bench_ad::Vec3<T> Xc =
        Plus::point(in->R, in->t, d, bench_ad::Vec3<T>(Eigen::Map<const bench_ad::Vec3<T>>(X)));
    r[0] = T(in->p(0)) - (T(in->K(0)) * Xc(0) / Xc(2) + T(in->K(2)));
    r[1] = T(in->p(1)) - (T(in->K(1)) * Xc(1) / Xc(2) + T(in->K(3)));
    return true;
  }
};

template <typename Cost>
struct AdReprojection {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    static Cost* functor = new Cost;
    static const ceres::AutoDiffCostFunction<Cost, 2, 6, 3> cost(functor);
    static const double zero[6] = {0, 0, 0, 0, 0, 0};
    functor->in = &in;
    const double* params[2] = {zero, in.X.data()};
    double r[2], J0[12], J1[6];
    double* jac[2] = {J0, J1};
    cost.Evaluate(params, r, jac);
    o.e = Eigen::Map<const Eigen::Vector2d>(r);
    bench_ad::copy_jacobian<2, 6>(J0, &o.J_pose);
    bench_ad::copy_jacobian<2, 3>(J1, &o.J_point);
  }
};
using AdSe3Left = AdReprojection<ReprojectionCost<bench_ad::Se3LeftPlus>>;
using AdSo3xR3Left = AdReprojection<ReprojectionCost<bench_ad::So3xR3LeftPlus>>;
#endif

// The loop alone (index cycling, address arithmetic, the call in noinline builds): its
// per-call count is the harness overhead inside every other case's "loop" number.
struct Empty {
  BENCH_FORCE_INLINE void call(const BenchInput&, BenchOutput&) {}
};

// name, functor, generated kernel, kind, generated case a hand twin is checked against
SLAMJAC_BENCH_CASE(empty, Empty, "-", "baseline", "")
SLAMJAC_BENCH_CASE(gen_se3_left, GenSe3Left, "ReprojectionErrorSe3Left", "generated", "")
SLAMJAC_BENCH_CASE(hand_se3_left, HandSe3Left, "ReprojectionErrorSe3Left", "hand", "gen_se3_left")
SLAMJAC_BENCH_CASE(gen_so3xr3_left, GenSo3xR3Left, "ReprojectionErrorSo3xR3Left", "generated", "")
SLAMJAC_BENCH_CASE(hand_so3xr3_left, HandSo3xR3Left, "ReprojectionErrorSo3xR3Left", "hand",
                   "gen_so3xr3_left")
SLAMJAC_BENCH_CASE(gen_rotvec, GenRotvec, "ReprojectionErrorRotvec", "generated", "")
#if BENCH_CERES
SLAMJAC_BENCH_CASE(ad_se3_left, AdSe3Left, "ReprojectionErrorSe3Left", "autodiff", "gen_se3_left")
SLAMJAC_BENCH_CASE(ad_so3xr3_left, AdSo3xR3Left, "ReprojectionErrorSo3xR3Left", "autodiff",
                   "gen_so3xr3_left")
#endif

static bool compare_outputs(const BenchInput& in, const BenchOutput& a, const BenchOutput& b,
                            const char* what, long i, double* worst) {
  bool ok = bench::close_block(a.e, b.e, what, i, worst, double(in.p.cwiseAbs().maxCoeff()));
  ok &= bench::close_block(a.J_pose, b.J_pose, what, i, worst);
  ok &= bench::close_block(a.J_point, b.J_point, what, i, worst);
  return ok;
}

// The rotvec kernel has no twin: its residual must equal the SO(3)×R³ kernel's (R = Exp(w)).
static bool extra_checks(double* worst) {
  bool ok = true;
  for (long i = 0; i < kInputs; ++i) {
    BenchOutput o, r;
    GenRotvec::call(g_in[i], o);
    GenSo3xR3Left::call(g_in[i], r);
    ok &= bench::close_block(o.e, r.e, "gen_rotvec residual vs gen_so3xr3_left", i, worst,
                             double(g_in[i].p.cwiseAbs().maxCoeff()));
  }
  return ok;
}

SLAMJAC_BENCH_MAIN("reprojection_bench")
