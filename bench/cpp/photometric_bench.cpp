// Benchmark of the generated direct-method kernels (HostToTargetWarp, PhotometricError) against
// hand-written DSO-style twins (below) and Ceres autodiff of the same residuals. Built and run by
// bench/run.py; see bench/README.md.
//
// Hand twins, from the notes' §4 chain rule (eqs 80–83, 93), §8.2 (eq 190) and §8.3:
//   ray = K⁻¹·[p1; 1] = [(u1 − cx)/fx, (v1 − cy)/fy, 1],  X = R·ray + ρ·t = [a, b, c]
//   (X is ρ·X', the host point moved to the target, scaled by ρ so ρ = 0 stays finite),
//   u = a/c, v = b/c, p2 = [fx·u + cx, fy·v + cy],  dp2/dX = [[fx/c, 0, −fx·u/c], [0, fy/c, −fy·v/c]]
//   J_pose (T ← Exp(δξ)·T, δξ = [δω; δv]) = dp2/dX·[−[X]× | ρ·I]:
//     [ −fx·u·v        fx(1 + u²)   −fx·v    ρ·fx/c    0        −ρ·fx·u/c ]
//     [ −fy(1 + v²)    fy·u·v        fy·u    0         ρ·fy/c   −ρ·fy·v/c ]
//   J_rho = dp2/dX·t
//   J_intrinsics: with q_k = dp2/dX·R[:, k]:  ∂/∂fx = [u, 0] − (u1 − cx)/fx²·q_0,
//     ∂/∂fy = [0, v] − (v1 − cy)/fy²·q_1,  ∂/∂cx = [1, 0] − q_0/fx,  ∂/∂cy = [0, 1] − q_1/fy.
// Photometric error e = I1 − I2 with ∇I2 = g given: every Jacobian is −g·(the warp's). Fused
// the DSO way, w = g·dp2/dX (1×3) first: J_pose = [w × X, −ρ·w], J_rho = −w·t,
// J_intrinsics = −[g0·u − (u1 − cx)/fx²·w·R[:,0], g1·v − (v1 − cy)/fy²·w·R[:,1],
//                  g0 − w·R[:,0]/fx, g1 − w·R[:,1]/fy].
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "bench_harness.h"
#include "autodiff_support.h"
#include "slamjac/photometric/host_to_target_warp.h"
#include "slamjac/photometric/photometric_error.h"

constexpr long kInputs = 1024;
static_assert((kInputs & (kInputs - 1)) == 0, "kInputs must be a power of two");

struct BenchInput {
  Eigen::Matrix<Scalar, 3, 3> R;   // host → target rotation
  Eigen::Matrix<Scalar, 3, 1> t;
  Eigen::Matrix<Scalar, 2, 1> p1;  // host pixel
  Scalar rho;                      // inverse depth in the host
  Eigen::Matrix<Scalar, 4, 1> K;   // fx, fy, cx, cy
  Scalar I1, I2;                   // host intensity, target intensity at p2
  Eigen::Matrix<Scalar, 2, 1> g;   // target image gradient at p2
};

struct BenchOutput {
  // HostToTargetWarp
  Eigen::Matrix<Scalar, 2, 1> p2 = Eigen::Matrix<Scalar, 2, 1>::Zero();
  Eigen::Matrix<Scalar, 2, 6> Jw_pose = Eigen::Matrix<Scalar, 2, 6>::Zero();
  Eigen::Matrix<Scalar, 2, 1> Jw_rho = Eigen::Matrix<Scalar, 2, 1>::Zero();
  Eigen::Matrix<Scalar, 2, 4> Jw_K = Eigen::Matrix<Scalar, 2, 4>::Zero();
  // PhotometricError
  Eigen::Matrix<Scalar, 1, 1> e = Eigen::Matrix<Scalar, 1, 1>::Zero();
  Eigen::Matrix<Scalar, 1, 6> J_pose = Eigen::Matrix<Scalar, 1, 6>::Zero();
  Eigen::Matrix<Scalar, 1, 1> J_rho = Eigen::Matrix<Scalar, 1, 1>::Zero();
  Eigen::Matrix<Scalar, 1, 4> J_K = Eigen::Matrix<Scalar, 1, 4>::Zero();
  double sum() const {
    return double(p2.sum()) + double(Jw_pose.sum()) + double(Jw_rho.sum()) + double(Jw_K.sum()) +
           double(e.sum()) + double(J_pose.sum()) + double(J_rho.sum()) + double(J_K.sum());
  }
};

static std::vector<BenchInput> g_in;
static std::vector<BenchOutput> g_out;

// Host pixel anywhere in a 640×480 image, depth 0.5–20 (ρ = 1/depth), relative rotation up to
// 0.6 rad, translation ±0.5, intrinsics varied per input; kept only when the point is in front
// of the target camera (target depth > 0.2). Intensities 0–255, gradients ±60 per pixel.
static void make_inputs() {
  std::mt19937_64 rng(20240602);
  auto uni = [&](double lo, double hi) { return bench::uniform(rng, lo, hi); };
  g_in.clear();
  while (long(g_in.size()) < kInputs) {
    const Eigen::Matrix3d R = bench::random_rotation(rng, 0.0, 0.6);
    const Eigen::Vector3d t(uni(-0.5, 0.5), uni(-0.5, 0.5), uni(-0.5, 0.5));
    const double fx = uni(400, 900), fy = fx * uni(0.98, 1.02);
    const double cx = 320 + uni(-10, 10), cy = 240 + uni(-10, 10);
    const Eigen::Vector2d p1(uni(0, 640), uni(0, 480));
    const double depth = uni(0.5, 20), rho = 1 / depth;
    const Eigen::Vector3d ray((p1(0) - cx) / fx, (p1(1) - cy) / fy, 1.0);
    const Eigen::Vector3d Xt = R * (ray * depth) + t;
    if (Xt(2) < 0.2) continue;
    BenchInput in;
    in.R = R.cast<Scalar>();
    in.t = t.cast<Scalar>();
    in.p1 = p1.cast<Scalar>();
    in.rho = Scalar(rho);
    in.K = Eigen::Vector4d(fx, fy, cx, cy).cast<Scalar>();
    in.I1 = Scalar(uni(0, 255));
    in.I2 = Scalar(uni(0, 255));
    in.g = Eigen::Vector2d(uni(-60, 60), uni(-60, 60)).cast<Scalar>();
    g_in.push_back(in);
  }
}

namespace bench_hand {

template <typename S>
Eigen::Matrix<S, 2, 1> HandHostToTargetWarp(const Eigen::Matrix<S, 3, 3>& R, const Eigen::Matrix<S, 3, 1>& t,
                                            const Eigen::Matrix<S, 2, 1>& p1, const S& rho,
                                            const Eigen::Matrix<S, 4, 1>& K, Eigen::Matrix<S, 2, 6>* J_pose,
                                            Eigen::Matrix<S, 2, 1>* J_rho, Eigen::Matrix<S, 2, 4>* J_K) {
  const S fx = K(0), fy = K(1), cx = K(2), cy = K(3);
  const S ifx = S(1) / fx, ify = S(1) / fy;
  const S du = p1(0) - cx, dv = p1(1) - cy;
  const S r0 = du * ifx, r1 = dv * ify;
  const S a = R(0, 0) * r0 + R(0, 1) * r1 + R(0, 2) + rho * t(0);
  const S b = R(1, 0) * r0 + R(1, 1) * r1 + R(1, 2) + rho * t(1);
  const S c = R(2, 0) * r0 + R(2, 1) * r1 + R(2, 2) + rho * t(2);
  const S iz = S(1) / c;
  const S u = a * iz, v = b * iz;
  Eigen::Matrix<S, 2, 1> p2(fx * u + cx, fy * v + cy);
  const S gx = fx * iz, gy = fy * iz;      // dp2/dX = [[gx, 0, −gx·u], [0, gy, −gy·v]]
  if (J_pose != nullptr) {
    Eigen::Matrix<S, 2, 6>& J = *J_pose;
    const S fxu = fx * u, fyv = fy * v;
    const S rgx = rho * gx, rgy = rho * gy;
    J(0, 0) = -fxu * v;
    J(0, 1) = fx + fxu * u;
    J(0, 2) = -fx * v;
    J(0, 3) = rgx;
    J(0, 4) = S(0);
    J(0, 5) = -rgx * u;
    J(1, 0) = -fy - fyv * v;
    J(1, 1) = fyv * u;
    J(1, 2) = fy * u;
    J(1, 3) = S(0);
    J(1, 4) = rgy;
    J(1, 5) = -rgy * v;
  }
  if (J_rho != nullptr) {
    (*J_rho)(0) = gx * (t(0) - u * t(2));
    (*J_rho)(1) = gy * (t(1) - v * t(2));
  }
  if (J_K != nullptr) {
    Eigen::Matrix<S, 2, 4>& J = *J_K;
    const S q00 = gx * (R(0, 0) - u * R(2, 0)), q01 = gy * (R(1, 0) - v * R(2, 0));   // q_0
    const S q10 = gx * (R(0, 1) - u * R(2, 1)), q11 = gy * (R(1, 1) - v * R(2, 1));   // q_1
    const S s0 = r0 * ifx, s1 = r1 * ify;   // (u1 − cx)/fx², (v1 − cy)/fy²
    J(0, 0) = u - s0 * q00;
    J(1, 0) = -s0 * q01;
    J(0, 1) = -s1 * q10;
    J(1, 1) = v - s1 * q11;
    J(0, 2) = S(1) - ifx * q00;
    J(1, 2) = -ifx * q01;
    J(0, 3) = -ify * q10;
    J(1, 3) = S(1) - ify * q11;
  }
  return p2;
}

template <typename S>
Eigen::Matrix<S, 1, 1> HandPhotometricError(const Eigen::Matrix<S, 3, 3>& R, const Eigen::Matrix<S, 3, 1>& t,
                                            const Eigen::Matrix<S, 2, 1>& p1, const S& rho,
                                            const Eigen::Matrix<S, 4, 1>& K, const S& I1, const S& I2,
                                            const Eigen::Matrix<S, 2, 1>& g, Eigen::Matrix<S, 1, 6>* J_pose,
                                            Eigen::Matrix<S, 1, 1>* J_rho, Eigen::Matrix<S, 1, 4>* J_K) {
  Eigen::Matrix<S, 1, 1> e;
  e(0) = I1 - I2;
  if (J_pose == nullptr && J_rho == nullptr && J_K == nullptr) return e;
  const S fx = K(0), fy = K(1), cx = K(2), cy = K(3);
  const S ifx = S(1) / fx, ify = S(1) / fy;
  const S r0 = (p1(0) - cx) * ifx, r1 = (p1(1) - cy) * ify;
  const S a = R(0, 0) * r0 + R(0, 1) * r1 + R(0, 2) + rho * t(0);
  const S b = R(1, 0) * r0 + R(1, 1) * r1 + R(1, 2) + rho * t(1);
  const S c = R(2, 0) * r0 + R(2, 1) * r1 + R(2, 2) + rho * t(2);
  const S iz = S(1) / c;
  const S u = a * iz, v = b * iz;
  const S gu = g(0) * fx, gv = g(1) * fy;
  const S w0 = gu * iz, w1 = gv * iz, w2 = -(w0 * u + w1 * v);   // w = g·dp2/dX
  if (J_pose != nullptr) {
    Eigen::Matrix<S, 1, 6>& J = *J_pose;
    J(0) = w1 * c - w2 * b;   // w × X
    J(1) = w2 * a - w0 * c;
    J(2) = w0 * b - w1 * a;
    J(3) = -rho * w0;
    J(4) = -rho * w1;
    J(5) = -rho * w2;
  }
  if (J_rho != nullptr) (*J_rho)(0) = -(w0 * t(0) + w1 * t(1) + w2 * t(2));
  if (J_K != nullptr) {
    const S wr0 = w0 * R(0, 0) + w1 * R(1, 0) + w2 * R(2, 0);   // w·R[:, 0]
    const S wr1 = w0 * R(0, 1) + w1 * R(1, 1) + w2 * R(2, 1);
    Eigen::Matrix<S, 1, 4>& J = *J_K;
    J(0) = r0 * ifx * wr0 - g(0) * u;
    J(1) = r1 * ify * wr1 - g(1) * v;
    J(2) = ifx * wr0 - g(0);
    J(3) = ify * wr1 - g(1);
  }
  return e;
}

}  // namespace bench_hand

struct GenWarp {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.p2 = slamjac::HostToTargetWarp<Scalar>(in.R, in.t, in.p1, in.rho, in.K, &o.Jw_pose, &o.Jw_rho, &o.Jw_K);
  }
};
struct HandWarp {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.p2 = bench_hand::HandHostToTargetWarp<Scalar>(in.R, in.t, in.p1, in.rho, in.K, &o.Jw_pose, &o.Jw_rho,
                                                    &o.Jw_K);
  }
};
struct GenPhoto {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.e = slamjac::PhotometricError<Scalar>(in.R, in.t, in.p1, in.rho, in.K, in.I1, in.I2, in.g, &o.J_pose,
                                            &o.J_rho, &o.J_K);
  }
};
struct HandPhoto {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.e = bench_hand::HandPhotometricError<Scalar>(in.R, in.t, in.p1, in.rho, in.K, in.I1, in.I2, in.g,
                                                   &o.J_pose, &o.J_rho, &o.J_K);
  }
};
struct Empty {
  BENCH_FORCE_INLINE void call(const BenchInput&, BenchOutput&) {}
};

#if BENCH_CERES
// p2 = π(Exp(δξ)·T·(K⁻¹[p1; 1]/ρ)) with parameter blocks δξ (= 0), ρ and K.
template <typename T>
static Eigen::Matrix<T, 2, 1> warp(const BenchInput& in, const T* d, const T* rho, const T* K) {
  const bench_ad::Vec3<T> X((T(in.p1(0)) - K[2]) / K[0] / rho[0], (T(in.p1(1)) - K[3]) / K[1] / rho[0],
                            T(1) / rho[0]);
  const bench_ad::Vec3<T> Xc = bench_ad::Se3LeftPlus::point(in.R, in.t, d, X);
  return Eigen::Matrix<T, 2, 1>(K[0] * Xc(0) / Xc(2) + K[2], K[1] * Xc(1) / Xc(2) + K[3]);
}

struct WarpCost {
  const BenchInput* in = nullptr;
  template <typename T>
  bool operator()(const T* d, const T* rho, const T* K, T* r) const {
    const Eigen::Matrix<T, 2, 1> p2 = warp(*in, d, rho, K);
    r[0] = p2(0);
    r[1] = p2(1);
    return true;
  }
};

// e = I1 − I2 − g·(p2 − p2₀): the local linear image model the kernel uses (I2 and g sampled
// at the current p2₀), so its Jacobians are −g·∂p2.
struct PhotoCost {
  const BenchInput* in = nullptr;
  template <typename T>
  bool operator()(const T* d, const T* rho, const T* K, T* r) const {
    const Eigen::Matrix<T, 2, 1> p2 = warp(*in, d, rho, K);
    r[0] = T(in->I1 - in->I2) - T(in->g(0)) * (p2(0) - bench_ad::constant(p2(0))) -
           T(in->g(1)) * (p2(1) - bench_ad::constant(p2(1)));
    return true;
  }
};

struct AdWarp {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    static WarpCost* functor = new WarpCost;
    static const ceres::AutoDiffCostFunction<WarpCost, 2, 6, 1, 4> cost(functor);
    static const double zero[6] = {0, 0, 0, 0, 0, 0};
    functor->in = &in;
    const double* params[3] = {zero, &in.rho, in.K.data()};
    double r[2], J0[12], J1[2], J2[8];
    double* jac[3] = {J0, J1, J2};
    cost.Evaluate(params, r, jac);
    o.p2 = Eigen::Map<const Eigen::Vector2d>(r);
    bench_ad::copy_jacobian<2, 6>(J0, &o.Jw_pose);
    bench_ad::copy_jacobian<2, 1>(J1, &o.Jw_rho);
    bench_ad::copy_jacobian<2, 4>(J2, &o.Jw_K);
  }
};
struct AdPhoto {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    static PhotoCost* functor = new PhotoCost;
    static const ceres::AutoDiffCostFunction<PhotoCost, 1, 6, 1, 4> cost(functor);
    static const double zero[6] = {0, 0, 0, 0, 0, 0};
    functor->in = &in;
    const double* params[3] = {zero, &in.rho, in.K.data()};
    double r[1], J0[6], J1[1], J2[4];
    double* jac[3] = {J0, J1, J2};
    cost.Evaluate(params, r, jac);
    o.e(0) = r[0];
    bench_ad::copy_jacobian<1, 6>(J0, &o.J_pose);
    bench_ad::copy_jacobian<1, 1>(J1, &o.J_rho);
    bench_ad::copy_jacobian<1, 4>(J2, &o.J_K);
  }
};
#endif

SLAMJAC_BENCH_CASE(empty, Empty, "-", "baseline", "")
SLAMJAC_BENCH_CASE(gen_warp, GenWarp, "HostToTargetWarp", "generated", "")
SLAMJAC_BENCH_CASE(hand_warp, HandWarp, "HostToTargetWarp", "hand", "gen_warp")
SLAMJAC_BENCH_CASE(gen_photometric, GenPhoto, "PhotometricError", "generated", "")
SLAMJAC_BENCH_CASE(hand_photometric, HandPhoto, "PhotometricError", "hand", "gen_photometric")
#if BENCH_CERES
SLAMJAC_BENCH_CASE(ad_warp, AdWarp, "HostToTargetWarp", "autodiff", "gen_warp")
SLAMJAC_BENCH_CASE(ad_photometric, AdPhoto, "PhotometricError", "autodiff", "gen_photometric")
#endif

static bool compare_outputs(const BenchInput& in, const BenchOutput& a, const BenchOutput& b,
                            const char* what, long i, double* worst) {
  bool ok = bench::close_block(a.p2, b.p2, what, i, worst, double(in.K.cwiseAbs().maxCoeff()));
  ok &= bench::close_block(a.Jw_pose, b.Jw_pose, what, i, worst);
  ok &= bench::close_block(a.Jw_rho, b.Jw_rho, what, i, worst);
  ok &= bench::close_block(a.Jw_K, b.Jw_K, what, i, worst, 1.0, sizeof(Scalar) == 4 ? 4.0 : 1.0);
  ok &= bench::close_block(a.e, b.e, what, i, worst, 255.0);
  ok &= bench::close_block(a.J_pose, b.J_pose, what, i, worst);
  ok &= bench::close_block(a.J_rho, b.J_rho, what, i, worst, 1.0, sizeof(Scalar) == 4 ? 4.0 : 1.0);
  // ∂/∂ρ (−w·t), ∂/∂fx and ∂/∂fy cancel terms a few hundred times their result; in float that costs a few
  // units of the 2e-4 tolerance (seen up to 2.7e-4), so those blocks get 4× in float builds.
  ok &= bench::close_block(a.J_K, b.J_K, what, i, worst, 1.0, sizeof(Scalar) == 4 ? 4.0 : 1.0);
  return ok;
}

// The photometric Jacobians are −g times the warp's (independent of how either is written).
static bool extra_checks(double* worst) {
  bool ok = true;
  for (long i = 0; i < kInputs; ++i) {
    BenchOutput w, p;
    GenWarp::call(g_in[i], w);
    GenPhoto::call(g_in[i], p);
    const Eigen::Matrix<Scalar, 1, 2> gt = -g_in[i].g.transpose();
    ok &= bench::close_block(p.J_pose, (gt * w.Jw_pose).eval(), "gen_photometric J_pose vs −g·warp", i, worst);
    ok &= bench::close_block(p.J_K, (gt * w.Jw_K).eval(), "gen_photometric J_K vs −g·warp", i, worst);
  }
  return ok;
}

SLAMJAC_BENCH_MAIN("photometric_bench")
