// Benchmark of the generated line reprojection kernel (LineReprojectionErrorSe3Left) against a
// hand-written PL-VINS-style twin (below) and Ceres autodiff of the same residual. Built and run
// by bench/run.py; see bench/README.md.
//
// Hand twin (notes §6, eqs 127–135, with the chain of eq 144 worked out correctly):
//   L_w = [m; d] = [w1·u1; w2·u2] (u_k the columns of U, w = [cos φ, sin φ])
//   m_c = R·m + [t]×·R·d, d_c = R·d;  l = K_L·m_c = [fy·m0, fx·m1, −fy·cx·m0 − fx·cy·m1 + fx·fy·m2]
//   e_k = x_kᵀ·l/n (x_k = [u, v, 1]), n = √(l1² + l2²)
//   de_k/dl = [u_k/n − e_k·l1/n², v_k/n − e_k·l2/n², 1/n];  g_k = de_k/dl·K_L = de_k/dm_c
//   J_pose (T ← Exp(δξ)·T): dm_c/dδω = −[m_c]×, dm_c/dδv = −[d_c]×, so row k = [m_c × g_k, d_c × g_k]
//   J_line (U ← U·Exp(δθ), W ← W·R(δφ)): dm/d[δθ; δφ] = [0, −w1·u3, w1·u2, −w2·u1],
//     dd/d[δθ; δφ] = [w2·u3, 0, −w2·u1, w1·u2]; with h_m = g_k·R and h_d = (g_k × t)ᵀ·R (= g_k·[t]×·R)
//     row k = [h_d·w2·u3, −h_m·w1·u3, h_m·w1·u2 − h_d·w2·u1, −h_m·w2·u1 + h_d·w1·u2].
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "bench_harness.h"
#include "autodiff_support.h"
#include "slamjac/line/line_reprojection_error_se3_left.h"

constexpr long kInputs = 1024;
static_assert((kInputs & (kInputs - 1)) == 0, "kInputs must be a power of two");

using M3 = Eigen::Matrix<Scalar, 3, 3>;
using V3 = Eigen::Matrix<Scalar, 3, 1>;
using V2 = Eigen::Matrix<Scalar, 2, 1>;

struct BenchInput {
  M3 U;
  V2 w;
  M3 R;
  V3 t;
  Eigen::Matrix<Scalar, 4, 1> K;
  V2 x_s, x_e;
};

struct BenchOutput {
  V2 e = V2::Zero();
  Eigen::Matrix<Scalar, 2, 4> J_line = Eigen::Matrix<Scalar, 2, 4>::Zero();
  Eigen::Matrix<Scalar, 2, 6> J_pose = Eigen::Matrix<Scalar, 2, 6>::Zero();
  double sum() const { return double(e.sum()) + double(J_line.sum()) + double(J_pose.sum()); }
};

static std::vector<BenchInput> g_in;
static std::vector<BenchOutput> g_out;

// A line through a camera-frame point P_c (depth 2–10, in view) with a random direction, kept
// when it passes at least 0.3 from the camera centre; end points observed where P_c ± 0.5·d_c
// project, with ±1 px noise. Camera pose random (any rotation, translation ±3).
static void make_inputs() {
  std::mt19937_64 rng(20240604);
  auto uni = [&](double lo, double hi) { return bench::uniform(rng, lo, hi); };
  g_in.clear();
  while (long(g_in.size()) < kInputs) {
    const Eigen::Matrix3d R = bench::random_rotation(rng);
    const Eigen::Vector3d t(uni(-3, 3), uni(-3, 3), uni(-3, 3));
    const double fx = uni(400, 900), fy = fx * uni(0.98, 1.02);
    const double cx = 320 + uni(-10, 10), cy = 240 + uni(-10, 10);
    const double z = uni(2, 10);
    const Eigen::Vector3d Pc((uni(0, 640) - cx) * z / fx, (uni(0, 480) - cy) * z / fy, z);
    Eigen::Vector3d dc(uni(-1, 1), uni(-1, 1), uni(-0.3, 0.3));
    if (dc.norm() < 0.2) continue;
    dc.normalize();
    const Eigen::Vector3d mc = Pc.cross(dc);
    if (mc.norm() < 0.3) continue;
    const Eigen::Vector3d A = Pc - 0.5 * dc, B = Pc + 0.5 * dc;
    if (A(2) < 0.5 || B(2) < 0.5) continue;
    // World line: P = Rᵀ(P_c − t), d = Rᵀ d_c, m = P × d; scaled by a random positive factor.
    const Eigen::Vector3d P = R.transpose() * (Pc - t), d = R.transpose() * dc;
    const double scale = uni(0.5, 2.0);
    const Eigen::Vector3d m = scale * P.cross(d), dd = scale * d;
    Eigen::Matrix3d U;
    U.col(0) = m.normalized();
    U.col(1) = dd.normalized();
    U.col(2) = m.cross(dd).normalized();
    const double nm = m.norm(), nd = dd.norm(), nn = std::sqrt(nm * nm + nd * nd);
    BenchInput in;
    in.U = U.cast<Scalar>();
    in.w = Eigen::Vector2d(nm / nn, nd / nn).cast<Scalar>();
    in.R = R.cast<Scalar>();
    in.t = t.cast<Scalar>();
    in.K = Eigen::Vector4d(fx, fy, cx, cy).cast<Scalar>();
    in.x_s = Eigen::Vector2d(fx * A(0) / A(2) + cx + uni(-1, 1), fy * A(1) / A(2) + cy + uni(-1, 1)).cast<Scalar>();
    in.x_e = Eigen::Vector2d(fx * B(0) / B(2) + cx + uni(-1, 1), fy * B(1) / B(2) + cy + uni(-1, 1)).cast<Scalar>();
    g_in.push_back(in);
  }
}

namespace bench_hand {

template <typename S>
Eigen::Matrix<S, 2, 1> HandLineReprojectionSe3Left(
    const Eigen::Matrix<S, 3, 3>& U, const Eigen::Matrix<S, 2, 1>& w, const Eigen::Matrix<S, 3, 3>& R,
    const Eigen::Matrix<S, 3, 1>& t, const Eigen::Matrix<S, 4, 1>& K, const Eigen::Matrix<S, 2, 1>& x_s,
    const Eigen::Matrix<S, 2, 1>& x_e, Eigen::Matrix<S, 2, 4>* J_line, Eigen::Matrix<S, 2, 6>* J_pose) {
  using V = Eigen::Matrix<S, 3, 1>;
  const S fx = K(0), fy = K(1), cx = K(2), cy = K(3);
  const V m = w(0) * U.col(0), d = w(1) * U.col(1);
  const V dc = R * d;
  const V mc = R * m + t.cross(dc);
  const S l1 = fy * mc(0), l2 = fx * mc(1), l3 = fx * fy * mc(2) - cx * l1 - cy * l2;
  const S n2 = l1 * l1 + l2 * l2;
  const S inv_n = S(1) / std::sqrt(n2);
  const S inv_n2 = inv_n * inv_n;
  Eigen::Matrix<S, 2, 1> e;
  e(0) = (x_s(0) * l1 + x_s(1) * l2 + l3) * inv_n;
  e(1) = (x_e(0) * l1 + x_e(1) * l2 + l3) * inv_n;
  if (J_line == nullptr && J_pose == nullptr) return e;
  const S fxfy = fx * fy;
  for (int k = 0; k < 2; ++k) {
    const Eigen::Matrix<S, 2, 1>& x = k == 0 ? x_s : x_e;
    const S a0 = x(0) * inv_n - e(k) * l1 * inv_n2;   // de_k/dl
    const S a1 = x(1) * inv_n - e(k) * l2 * inv_n2;
    const S a2 = inv_n;
    const V g(fy * (a0 - cx * a2), fx * (a1 - cy * a2), fxfy * a2);   // de_k/dm_c
    if (J_pose != nullptr) {
      J_pose->template block<1, 3>(k, 0) = mc.cross(g).transpose();
      J_pose->template block<1, 3>(k, 3) = dc.cross(g).transpose();
    }
    if (J_line != nullptr) {
      const V hm = R.transpose() * g;                 // (g·R)ᵀ
      const V hd = R.transpose() * g.cross(t);        // (g·[t]×·R)ᵀ
      const S hm_u1 = hm.dot(U.col(0)), hm_u2 = hm.dot(U.col(1)), hm_u3 = hm.dot(U.col(2));
      const S hd_u1 = hd.dot(U.col(0)), hd_u2 = hd.dot(U.col(1)), hd_u3 = hd.dot(U.col(2));
      (*J_line)(k, 0) = w(1) * hd_u3;
      (*J_line)(k, 1) = -w(0) * hm_u3;
      (*J_line)(k, 2) = w(0) * hm_u2 - w(1) * hd_u1;
      (*J_line)(k, 3) = w(0) * hd_u2 - w(1) * hm_u1;
    }
  }
  return e;
}

}  // namespace bench_hand

struct GenLine {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.e = slamjac::LineReprojectionErrorSe3Left<Scalar>(in.U, in.w, in.R, in.t, in.K, in.x_s, in.x_e, &o.J_line,
                                                        &o.J_pose);
  }
};
struct HandLine {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.e = bench_hand::HandLineReprojectionSe3Left<Scalar>(in.U, in.w, in.R, in.t, in.K, in.x_s, in.x_e,
                                                          &o.J_line, &o.J_pose);
  }
};
struct Empty {
  BENCH_FORCE_INLINE void call(const BenchInput&, BenchOutput&) {}
};

#if BENCH_CERES
// e((U, W) ⊞ δ_line, T ⊞ δξ) with both parameter blocks zero.
struct LineCost {
  const BenchInput* in = nullptr;
  template <typename T>
  bool operator()(const T* dl, const T* dp, T* r) const {
    using V = bench_ad::Vec3<T>;
    const bench_ad::Mat3<T> U = in->U.template cast<T>() * bench_ad::so3_exp(dl);
    using std::cos;
    using std::sin;
    const T c = cos(dl[3]), s = sin(dl[3]);
    const T w1 = T(in->w(0)) * c - T(in->w(1)) * s, w2 = T(in->w(1)) * c + T(in->w(0)) * s;
    bench_ad::Mat3<T> R;
    V t;
    bench_ad::se3_left_plus(in->R, in->t, dp, &R, &t);
    const V dc = R * (w2 * U.col(1));
    const V mc = R * (w1 * U.col(0)) + t.cross(dc);
    const T fx = T(in->K(0)), fy = T(in->K(1)), cx = T(in->K(2)), cy = T(in->K(3));
    const T l1 = fy * mc(0), l2 = fx * mc(1), l3 = fx * fy * mc(2) - cx * l1 - cy * l2;
    using std::sqrt;
    const T n = sqrt(l1 * l1 + l2 * l2);
    r[0] = (T(in->x_s(0)) * l1 + T(in->x_s(1)) * l2 + l3) / n;
    r[1] = (T(in->x_e(0)) * l1 + T(in->x_e(1)) * l2 + l3) / n;
    return true;
  }
};
struct AdLine {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    static LineCost* functor = new LineCost;
    static const ceres::AutoDiffCostFunction<LineCost, 2, 4, 6> cost(functor);
    static const double zero[6] = {0, 0, 0, 0, 0, 0};
    functor->in = &in;
    const double* params[2] = {zero, zero};
    double r[2], J0[8], J1[12];
    double* jac[2] = {J0, J1};
    cost.Evaluate(params, r, jac);
    o.e = Eigen::Map<const Eigen::Vector2d>(r);
    bench_ad::copy_jacobian<2, 4>(J0, &o.J_line);
    bench_ad::copy_jacobian<2, 6>(J1, &o.J_pose);
  }
};
#endif

SLAMJAC_BENCH_CASE(empty, Empty, "-", "baseline", "")
SLAMJAC_BENCH_CASE(gen_line_se3_left, GenLine, "LineReprojectionErrorSe3Left", "generated", "")
SLAMJAC_BENCH_CASE(hand_line_se3_left, HandLine, "LineReprojectionErrorSe3Left", "hand", "gen_line_se3_left")
#if BENCH_CERES
SLAMJAC_BENCH_CASE(ad_line_se3_left, AdLine, "LineReprojectionErrorSe3Left", "autodiff", "gen_line_se3_left")
#endif

static bool compare_outputs(const BenchInput& in, const BenchOutput& a, const BenchOutput& b, const char* what,
                            long i, double* worst) {
  // The residual is a difference of terms of the size of the pixel coordinates.
  bool ok = bench::close_block(a.e, b.e, what, i, worst, double(in.x_s.cwiseAbs().maxCoeff()));
  ok &= bench::close_block(a.J_line, b.J_line, what, i, worst);
  ok &= bench::close_block(a.J_pose, b.J_pose, what, i, worst);
  return ok;
}

static bool extra_checks(double*) { return true; }

SLAMJAC_BENCH_MAIN("line_bench")
