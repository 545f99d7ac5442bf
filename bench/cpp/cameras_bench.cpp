// Benchmark of the generated camera-model projections ProjectRadtan and ProjectEquidistant
// (pixel, J_point, J_intrinsics, J_distortion) against hand-written twins (below). Built and
// run by bench/run.py; see bench/README.md.
//
// Hand twins, from the models' definitions (OpenCV's projectPoints and fisheye.projectPoints):
//   a = x/z, b = y/z, r² = a² + b²; ∂(a, b)/∂X_c = [1/z, 0, −a/z; 0, 1/z, −b/z].
// Radtan, d = [k1, k2, p1, p2, k3]: ρ = 1 + k1·r² + k2·r⁴ + k3·r⁶, ρ' = dρ/dr²,
//   a' = a·ρ + 2p1·ab + p2·(r² + 2a²), b' = b·ρ + p1·(r² + 2b²) + 2p2·ab;
//   ∂a'/∂a = ρ + 2a²ρ' + 2p1·b + 6p2·a, ∂a'/∂b = ∂b'/∂a = 2ab·ρ' + 2p1·a + 2p2·b,
//   ∂b'/∂b = ρ + 2b²ρ' + 6p1·b + 2p2·a;
//   J_distortion = [fx·a·r², fx·a·r⁴, 2fx·ab, fx·(r² + 2a²), fx·a·r⁶; fy·b·r², fy·b·r⁴,
//   fy·(r² + 2b²), 2fy·ab, fy·b·r⁶].
// Equidistant, d = [k1..k4]: θ = atan r, θ_d = θ·(1 + k1θ² + k2θ⁴ + k3θ⁶ + k4θ⁸), s = θ_d/r,
//   [a', b'] = s·[a, b]; ds/dr² = (θ_d'(θ)/(1 + r²) − s)/(2r²), so ∂a'/∂a = s + 2a²·ds/dr²,
//   ∂a'/∂b = ∂b'/∂a = 2ab·ds/dr², ∂b'/∂b = s + 2b²·ds/dr²; J_distortion = fx·a·(θ/r)·θ^{2k}.
//   On the axis (r² < 1e-12): s = 1 + (k1 − ⅓)·r², ds/dr² = k1 − ⅓ (the limits).
// J_intrinsics = [a', 0, 1, 0; 0, b', 0, 1] for both.
#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Core>

#include "bench_harness.h"
#include "slamjac/cameras/project_equidistant.h"
#include "slamjac/cameras/project_radtan.h"

constexpr long kInputs = 1024;
static_assert((kInputs & (kInputs - 1)) == 0, "kInputs must be a power of two");

using V2 = Eigen::Matrix<Scalar, 2, 1>;
using V3 = Eigen::Matrix<Scalar, 3, 1>;
using V4 = Eigen::Matrix<Scalar, 4, 1>;
using V5 = Eigen::Matrix<Scalar, 5, 1>;

struct BenchInput {
  V3 Xr, Xe;  // camera-frame points: in a ±35° field (radtan), up to 80° off-axis (fisheye)
  V4 K, Ke;
  V5 dr;
  V4 de;
};

struct BenchOutput {
  V2 pixel = V2::Zero();
  Eigen::Matrix<Scalar, 2, 3> J_point = Eigen::Matrix<Scalar, 2, 3>::Zero();
  Eigen::Matrix<Scalar, 2, 4> J_intrinsics = Eigen::Matrix<Scalar, 2, 4>::Zero();
  Eigen::Matrix<Scalar, 2, 5> J_dr = Eigen::Matrix<Scalar, 2, 5>::Zero();
  Eigen::Matrix<Scalar, 2, 4> J_de = Eigen::Matrix<Scalar, 2, 4>::Zero();
  double sum() const {
    return double(pixel.sum()) + double(J_point.sum()) + double(J_intrinsics.sum()) + double(J_dr.sum()) +
           double(J_de.sum());
  }
};

static std::vector<BenchInput> g_in;
static std::vector<BenchOutput> g_out;

// Depth 0.5–20; radtan points within ±0.7 of the axis in normalised coordinates, fisheye
// points at angles 0–80° from the axis; intrinsics and distortion varied per input
// (radtan k1 ∈ [−0.3, 0.1], k2 ∈ [−0.05, 0.1], p ∈ ±2e-3, k3 ∈ ±0.02; fisheye k ∈ ±0.05…±0.005).
static void make_inputs() {
  std::mt19937_64 rng(20261220);
  auto uni = [&](double lo, double hi) { return bench::uniform(rng, lo, hi); };
  g_in.clear();
  while (long(g_in.size()) < kInputs) {
    BenchInput in;
    const double z = uni(0.5, 20);
    in.Xr = Eigen::Vector3d(uni(-0.7, 0.7) * z, uni(-0.7, 0.7) * z, z).cast<Scalar>();
    const double th = uni(0, 1.4), ph = uni(-3.14159, 3.14159);
    in.Xe = (z * Eigen::Vector3d(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th)))
                .cast<Scalar>();
    in.K = Eigen::Vector4d(uni(300, 1200), uni(300, 1200), uni(200, 700), uni(150, 500)).cast<Scalar>();
    in.Ke = Eigen::Vector4d(uni(200, 500), uni(200, 500), uni(200, 700), uni(150, 500)).cast<Scalar>();
    Eigen::Matrix<double, 5, 1> dr;
    dr << uni(-0.3, 0.1), uni(-0.05, 0.1), uni(-2e-3, 2e-3), uni(-2e-3, 2e-3), uni(-0.02, 0.02);
    in.dr = dr.cast<Scalar>();
    in.de = Eigen::Vector4d(uni(-0.05, 0.05), uni(-0.02, 0.02), uni(-0.01, 0.01), uni(-0.005, 0.005))
                .cast<Scalar>();
    g_in.push_back(in);
  }
}

namespace bench_hand {

template <typename S>
Eigen::Matrix<S, 2, 1> HandProjectRadtan(const Eigen::Matrix<S, 3, 1>& X, const Eigen::Matrix<S, 4, 1>& K,
                                         const Eigen::Matrix<S, 5, 1>& d, Eigen::Matrix<S, 2, 3>* J_point,
                                         Eigen::Matrix<S, 2, 4>* J_k, Eigen::Matrix<S, 2, 5>* J_d) {
  const S fx = K(0), fy = K(1), k1 = d(0), k2 = d(1), p1 = d(2), p2 = d(3), k3 = d(4);
  const S iz = S(1) / X(2);
  const S a = X(0) * iz, b = X(1) * iz;
  const S a2 = a * a, b2 = b * b, r2 = a2 + b2, ab = a * b;
  const S rho = S(1) + r2 * (k1 + r2 * (k2 + r2 * k3));
  const S ad = a * rho + S(2) * p1 * ab + p2 * (r2 + S(2) * a2);
  const S bd = b * rho + p1 * (r2 + S(2) * b2) + S(2) * p2 * ab;
  const Eigen::Matrix<S, 2, 1> pixel(fx * ad + K(2), fy * bd + K(3));
  if (J_point != nullptr) {
    const S drho = k1 + r2 * (S(2) * k2 + S(3) * k3 * r2);
    const S off = S(2) * (ab * drho + p1 * a + p2 * b);
    const S daa = rho + S(2) * a2 * drho + S(2) * p1 * b + S(6) * p2 * a;
    const S dbb = rho + S(2) * b2 * drho + S(6) * p1 * b + S(2) * p2 * a;
    const S u_a = fx * daa * iz, u_b = fx * off * iz, v_a = fy * off * iz, v_b = fy * dbb * iz;
    *J_point << u_a, u_b, -(u_a * a + u_b * b), v_a, v_b, -(v_a * a + v_b * b);
  }
  if (J_k != nullptr) *J_k << ad, S(0), S(1), S(0), S(0), bd, S(0), S(1);
  if (J_d != nullptr) {
    const S r4 = r2 * r2, r6 = r4 * r2, fa = fx * a, fb = fy * b;
    *J_d << fa * r2, fa * r4, S(2) * fx * ab, fx * (r2 + S(2) * a2), fa * r6, fb * r2, fb * r4,
        fy * (r2 + S(2) * b2), S(2) * fy * ab, fb * r6;
  }
  return pixel;
}

template <typename S>
Eigen::Matrix<S, 2, 1> HandProjectEquidistant(const Eigen::Matrix<S, 3, 1>& X, const Eigen::Matrix<S, 4, 1>& K,
                                              const Eigen::Matrix<S, 4, 1>& d, Eigen::Matrix<S, 2, 3>* J_point,
                                              Eigen::Matrix<S, 2, 4>* J_k, Eigen::Matrix<S, 2, 4>* J_d) {
  const S fx = K(0), fy = K(1), k1 = d(0), k2 = d(1), k3 = d(2), k4 = d(3);
  const S iz = S(1) / X(2);
  const S a = X(0) * iz, b = X(1) * iz;
  const S r2 = a * a + b * b;
  S s, ds, g, t2;  // s = θ_d/r, ds = ds/dr², g = θ/r, t2 = θ²
  if (r2 < S(1e-12)) {
    g = S(1);
    t2 = r2;
    s = S(1) + (k1 - S(1) / S(3)) * r2;
    ds = k1 - S(1) / S(3);
  } else {
    using std::atan;
    using std::sqrt;
    const S r = sqrt(r2), th = atan(r);
    g = th / r;
    t2 = th * th;
    const S poly = S(1) + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)));
    const S dpoly = S(1) + t2 * (S(3) * k1 + t2 * (S(5) * k2 + t2 * (S(7) * k3 + t2 * S(9) * k4)));
    s = g * poly;
    ds = (dpoly / (S(1) + r2) - s) / (S(2) * r2);
  }
  const Eigen::Matrix<S, 2, 1> pixel(fx * s * a + K(2), fy * s * b + K(3));
  if (J_point != nullptr) {
    const S off = S(2) * a * b * ds;
    const S u_a = fx * (s + S(2) * a * a * ds) * iz, u_b = fx * off * iz;
    const S v_a = fy * off * iz, v_b = fy * (s + S(2) * b * b * ds) * iz;
    *J_point << u_a, u_b, -(u_a * a + u_b * b), v_a, v_b, -(v_a * a + v_b * b);
  }
  if (J_k != nullptr) *J_k << s * a, S(0), S(1), S(0), S(0), s * b, S(0), S(1);
  if (J_d != nullptr) {
    const S t4 = t2 * t2, t6 = t4 * t2, fa = fx * a * g * t2, fb = fy * b * g * t2;
    *J_d << fa, fa * t2, fa * t4, fa * t6, fb, fb * t2, fb * t4, fb * t6;
  }
  return pixel;
}

}  // namespace bench_hand

struct GenRadtan {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.pixel = slamjac::ProjectRadtan<Scalar>(in.Xr, in.K, in.dr, &o.J_point, &o.J_intrinsics, &o.J_dr);
  }
};
struct HandRadtan {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.pixel = bench_hand::HandProjectRadtan<Scalar>(in.Xr, in.K, in.dr, &o.J_point, &o.J_intrinsics, &o.J_dr);
  }
};
struct GenEquidistant {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.pixel = slamjac::ProjectEquidistant<Scalar>(in.Xe, in.Ke, in.de, &o.J_point, &o.J_intrinsics, &o.J_de);
  }
};
struct HandEquidistant {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.pixel =
        bench_hand::HandProjectEquidistant<Scalar>(in.Xe, in.Ke, in.de, &o.J_point, &o.J_intrinsics, &o.J_de);
  }
};
struct Empty {
  BENCH_FORCE_INLINE void call(const BenchInput&, BenchOutput&) {}
};

SLAMJAC_BENCH_CASE(empty, Empty, "-", "baseline", "")
SLAMJAC_BENCH_CASE(gen_project_radtan, GenRadtan, "ProjectRadtan", "generated", "")
SLAMJAC_BENCH_CASE(hand_project_radtan, HandRadtan, "ProjectRadtan", "hand", "gen_project_radtan")
SLAMJAC_BENCH_CASE(gen_project_equidistant, GenEquidistant, "ProjectEquidistant", "generated", "")
SLAMJAC_BENCH_CASE(hand_project_equidistant, HandEquidistant, "ProjectEquidistant", "hand",
                   "gen_project_equidistant")

static bool compare_outputs(const BenchInput& in, const BenchOutput& a, const BenchOutput& b, const char* what,
                            long i, double* worst) {
  // The pixel is a sum of terms of the size of the pixel coordinates.
  bool ok = bench::close_block(a.pixel, b.pixel, what, i, worst, double(in.K.cwiseAbs().maxCoeff()));
  ok &= bench::close_block(a.J_point, b.J_point, what, i, worst);
  ok &= bench::close_block(a.J_intrinsics, b.J_intrinsics, what, i, worst);
  ok &= bench::close_block(a.J_dr, b.J_dr, what, i, worst);
  ok &= bench::close_block(a.J_de, b.J_de, what, i, worst);
  return ok;
}

static bool extra_checks(double*) { return true; }

SLAMJAC_BENCH_MAIN("cameras_bench")
