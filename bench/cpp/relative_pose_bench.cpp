// Benchmark of the generated relative-pose kernels against hand-written g2o/Sophus-style twins
// (below) and Ceres autodiff of the same residual. Built and run by bench/run.py; see
// bench/README.md.
//
// Residual (notes eq 114): e = Log(E), E = z_ij⁻¹·x_i⁻¹·x_j, x = [R t; 0 1], ξ = [ω; v]:
//   R_E = R_ijᵀ·R_iᵀ·R_j,  t_E = R_ijᵀ·(R_iᵀ·(t_j − t_i) − t_ij)
//   ω = Log(R_E): cos θ = (tr R_E − 1)/2, ω = θ/(2 sin θ)·vee(R_E − R_Eᵀ) (θ/sin θ by its series
//   below θ = 1e-4), v = V⁻¹(ω)·t_E, V⁻¹ = I − ½[ω]× + (1 − θ sin θ/(2(1 − cos θ)))/θ²·[ω]×²
//   (the coefficient by its series 1/12 + θ²/720 below θ = 1e-2).
// Jacobians for x ← Exp(δξ)·x, eq 125 with eq 126's approximation (in the block order of
// ξ = [ω; v]):  A = Ad(x_j⁻¹) = [[P, 0], [[s]×·P, P]], P = R_jᵀ, s = −R_jᵀ·t_j;
//   Approximate1: J_j = (I + ½·ad(e))·A = [[P + ½[ω]×P, 0], [[s]×P + ½([v]×P + [ω]×[s]×P), P + ½[ω]×P]],
//                 J_i = −J_j
//   Approximate0: J_j = A, J_i = −A.
// The exact kernels (J_r⁻¹(e) exact) are compared with Ceres autodiff only.
//
// Inputs: x_i, x_j random poses; E's rotation angle uniform in [0, 2) rad (so both the series
// and the closed-form branches run), |t_E| up to ~1.7. Not near θ = π, where Log's hand formula
// above loses accuracy (the generated kernel switches to the symmetric part there).
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "bench_harness.h"
#include "autodiff_support.h"
#include "slamjac/relative_pose/relative_pose_error_se3_left.h"
#include "slamjac/relative_pose/relative_pose_error_se3_left_approximate0.h"
#include "slamjac/relative_pose/relative_pose_error_se3_left_approximate1.h"
#include "slamjac/relative_pose/relative_pose_error_se3_right.h"

constexpr long kInputs = 1024;
static_assert((kInputs & (kInputs - 1)) == 0, "kInputs must be a power of two");

using M3 = Eigen::Matrix<Scalar, 3, 3>;
using V3 = Eigen::Matrix<Scalar, 3, 1>;
using V6 = Eigen::Matrix<Scalar, 6, 1>;
using M6 = Eigen::Matrix<Scalar, 6, 6>;

struct BenchInput {
  M3 R_i, R_j, R_ij;
  V3 t_i, t_j, t_ij;
};

struct BenchOutput {
  V6 e = V6::Zero();
  M6 J_i = M6::Zero();
  M6 J_j = M6::Zero();
  double sum() const { return double(e.sum()) + double(J_i.sum()) + double(J_j.sum()); }
};

static std::vector<BenchInput> g_in;
static std::vector<BenchOutput> g_out;

static void make_inputs() {
  std::mt19937_64 rng(20240603);
  auto uni = [&](double lo, double hi) { return bench::uniform(rng, lo, hi); };
  g_in.clear();
  for (long k = 0; k < kInputs; ++k) {
    const Eigen::Matrix3d Ri = bench::random_rotation(rng), Rj = bench::random_rotation(rng);
    const Eigen::Vector3d ti(uni(-5, 5), uni(-5, 5), uni(-5, 5)), tj(uni(-5, 5), uni(-5, 5), uni(-5, 5));
    // z_ij = x_i⁻¹·x_j·Δ⁻¹ so that E = z_ij⁻¹·x_i⁻¹·x_j = Δ.
    const Eigen::Matrix3d RD = bench::random_rotation(rng, 0.0, 2.0);
    const Eigen::Vector3d tD(uni(-1, 1), uni(-1, 1), uni(-1, 1));
    const Eigen::Matrix3d Rrel = Ri.transpose() * Rj;
    const Eigen::Vector3d trel = Ri.transpose() * (tj - ti);
    const Eigen::Matrix3d Rz = Rrel * RD.transpose();
    const Eigen::Vector3d tz = trel - Rz * tD;
    BenchInput in;
    in.R_i = Ri.cast<Scalar>(); in.t_i = ti.cast<Scalar>();
    in.R_j = Rj.cast<Scalar>(); in.t_j = tj.cast<Scalar>();
    in.R_ij = Rz.cast<Scalar>(); in.t_ij = tz.cast<Scalar>();
    g_in.push_back(in);
  }
}

namespace bench_hand {

using bench::hat;

// e = Log(z⁻¹·x_i⁻¹·x_j) (Sophus-style SE(3) Log).
template <typename S>
Eigen::Matrix<S, 6, 1> RelativePoseResidual(const Eigen::Matrix<S, 3, 3>& R_i, const Eigen::Matrix<S, 3, 1>& t_i,
                                            const Eigen::Matrix<S, 3, 3>& R_j, const Eigen::Matrix<S, 3, 1>& t_j,
                                            const Eigen::Matrix<S, 3, 3>& R_ij, const Eigen::Matrix<S, 3, 1>& t_ij) {
  const Eigen::Matrix<S, 3, 3> RiT_Rj = R_i.transpose() * R_j;
  const Eigen::Matrix<S, 3, 3> RE = R_ij.transpose() * RiT_Rj;
  const Eigen::Matrix<S, 3, 1> tE = R_ij.transpose() * (R_i.transpose() * (t_j - t_i) - t_ij);
  const S c = std::min(S(1), std::max(S(-1), (RE.trace() - S(1)) * S(0.5)));
  const S theta = std::acos(c);
  const Eigen::Matrix<S, 3, 1> axis2(RE(2, 1) - RE(1, 2), RE(0, 2) - RE(2, 0), RE(1, 0) - RE(0, 1));
  const S theta2 = theta * theta;
  const S k = theta < S(1e-4) ? S(0.5) * (S(1) + theta2 / S(6)) : S(0.5) * theta / std::sin(theta);
  const Eigen::Matrix<S, 3, 1> w = k * axis2;
  const S b = theta < S(1e-2) ? S(1) / S(12) + theta2 / S(720)
                              : (S(1) - theta * std::sin(theta) / (S(2) * (S(1) - c))) / theta2;
  // V⁻¹·t = t − ½ w×t + b·w×(w×t)
  const Eigen::Matrix<S, 3, 1> wt = w.cross(tE);
  const Eigen::Matrix<S, 3, 1> v = tE - S(0.5) * wt + b * w.cross(wt);
  Eigen::Matrix<S, 6, 1> e;
  e << w, v;
  return e;
}

template <typename S, int ORDER>
Eigen::Matrix<S, 6, 1> HandRelativePoseLeftApprox(
    const Eigen::Matrix<S, 3, 3>& R_i, const Eigen::Matrix<S, 3, 1>& t_i, const Eigen::Matrix<S, 3, 3>& R_j,
    const Eigen::Matrix<S, 3, 1>& t_j, const Eigen::Matrix<S, 3, 3>& R_ij, const Eigen::Matrix<S, 3, 1>& t_ij,
    Eigen::Matrix<S, 6, 6>* J_i, Eigen::Matrix<S, 6, 6>* J_j) {
  const Eigen::Matrix<S, 6, 1> e = RelativePoseResidual(R_i, t_i, R_j, t_j, R_ij, t_ij);
  if (J_i == nullptr && J_j == nullptr) return e;
  const Eigen::Matrix<S, 3, 3> P = R_j.transpose();
  const Eigen::Matrix<S, 3, 1> s = -(P * t_j);
  const Eigen::Matrix<S, 3, 3> sP = hat(s) * P;
  Eigen::Matrix<S, 3, 3> D, L;   // J_j = [[D, 0], [L, D]]
  if (ORDER == 0) {
    D = P;
    L = sP;
  } else {
    const Eigen::Matrix<S, 3, 3> W = hat(Eigen::Matrix<S, 3, 1>(e.template head<3>()));
    const Eigen::Matrix<S, 3, 3> V = hat(Eigen::Matrix<S, 3, 1>(e.template tail<3>()));
    D = P + S(0.5) * (W * P);
    L = sP + S(0.5) * (V * P + W * sP);
  }
  if (J_j != nullptr) {
    J_j->template topLeftCorner<3, 3>() = D;
    J_j->template topRightCorner<3, 3>().setZero();
    J_j->template bottomLeftCorner<3, 3>() = L;
    J_j->template bottomRightCorner<3, 3>() = D;
  }
  if (J_i != nullptr) {
    J_i->template topLeftCorner<3, 3>() = -D;
    J_i->template topRightCorner<3, 3>().setZero();
    J_i->template bottomLeftCorner<3, 3>() = -L;
    J_i->template bottomRightCorner<3, 3>() = -D;
  }
  return e;
}

}  // namespace bench_hand

#define RP_ARGS in.R_i, in.t_i, in.R_j, in.t_j, in.R_ij, in.t_ij, &o.J_i, &o.J_j
struct GenSe3Left {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.e = slamjac::RelativePoseErrorSe3Left<Scalar>(RP_ARGS);
  }
};
struct GenSe3Right {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.e = slamjac::RelativePoseErrorSe3Right<Scalar>(RP_ARGS);
  }
};
struct GenApprox1 {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.e = slamjac::RelativePoseErrorSe3LeftApproximate1<Scalar>(RP_ARGS);
  }
};
struct HandApprox1 {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.e = bench_hand::HandRelativePoseLeftApprox<Scalar, 1>(RP_ARGS);
  }
};
struct GenApprox0 {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.e = slamjac::RelativePoseErrorSe3LeftApproximate0<Scalar>(RP_ARGS);
  }
};
struct HandApprox0 {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.e = bench_hand::HandRelativePoseLeftApprox<Scalar, 0>(RP_ARGS);
  }
};
struct Empty {
  BENCH_FORCE_INLINE void call(const BenchInput&, BenchOutput&) {}
};

#if BENCH_CERES
// SE(3) Log for any scalar (Jets included): ω by Ceres' RotationMatrixToAngleAxis, v = V⁻¹·t.
template <typename T>
Eigen::Matrix<T, 6, 1> se3_log(const bench_ad::Mat3<T>& R, const bench_ad::Vec3<T>& t) {
  bench_ad::Vec3<T> w;
  ceres::RotationMatrixToAngleAxis(ceres::ColumnMajorAdapter3x3(R.data()), w.data());
  const T theta2 = w.squaredNorm();
  T b;
  if (theta2 < T(1e-4)) {
    b = T(1.0 / 12.0) + theta2 / T(720.0);
  } else {
    using std::cos;
    using std::sin;
    using std::sqrt;
    const T theta = sqrt(theta2);
    b = (T(1) - theta * sin(theta) / (T(2) * (T(1) - cos(theta)))) / theta2;
  }
  const bench_ad::Vec3<T> wt = w.cross(t);
  Eigen::Matrix<T, 6, 1> e;
  e << w, t - T(0.5) * wt + b * w.cross(wt);
  return e;
}

// e = Log(z⁻¹·(x_i ⊞ δ_i)⁻¹·(x_j ⊞ δ_j)), parameter blocks δ_i, δ_j (= 0).
template <typename Plus>
struct RelativePoseCost {
  const BenchInput* in = nullptr;
  template <typename T>
  bool operator()(const T* di, const T* dj, T* r) const {
    bench_ad::Mat3<T> Ri, Rj;
    bench_ad::Vec3<T> ti, tj;
    Plus::apply(in->R_i, in->t_i, di, &Ri, &ti);
    Plus::apply(in->R_j, in->t_j, dj, &Rj, &tj);
    const bench_ad::Mat3<T> RzT = in->R_ij.transpose().template cast<T>();
    const bench_ad::Mat3<T> RE = RzT * (Ri.transpose() * Rj);
    const bench_ad::Vec3<T> tE = RzT * (Ri.transpose() * (tj - ti) - in->t_ij.template cast<T>());
    Eigen::Map<Eigen::Matrix<T, 6, 1>> out(r);
    out = se3_log(RE, tE);
    return true;
  }
};

template <typename Plus>
struct AdRelativePose {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    static RelativePoseCost<Plus>* functor = new RelativePoseCost<Plus>;
    static const ceres::AutoDiffCostFunction<RelativePoseCost<Plus>, 6, 6, 6> cost(functor);
    static const double zero[6] = {0, 0, 0, 0, 0, 0};
    functor->in = &in;
    const double* params[2] = {zero, zero};
    double r[6], J0[36], J1[36];
    double* jac[2] = {J0, J1};
    cost.Evaluate(params, r, jac);
    o.e = Eigen::Map<const Eigen::Matrix<double, 6, 1>>(r);
    bench_ad::copy_jacobian<6, 6>(J0, &o.J_i);
    bench_ad::copy_jacobian<6, 6>(J1, &o.J_j);
  }
};
#endif

SLAMJAC_BENCH_CASE(empty, Empty, "-", "baseline", "")
SLAMJAC_BENCH_CASE(gen_se3_left, GenSe3Left, "RelativePoseErrorSe3Left", "generated", "")
SLAMJAC_BENCH_CASE(gen_se3_right, GenSe3Right, "RelativePoseErrorSe3Right", "generated", "")
SLAMJAC_BENCH_CASE(gen_approx1, GenApprox1, "RelativePoseErrorSe3LeftApproximate1", "generated", "")
SLAMJAC_BENCH_CASE(hand_approx1, HandApprox1, "RelativePoseErrorSe3LeftApproximate1", "hand", "gen_approx1")
SLAMJAC_BENCH_CASE(gen_approx0, GenApprox0, "RelativePoseErrorSe3LeftApproximate0", "generated", "")
SLAMJAC_BENCH_CASE(hand_approx0, HandApprox0, "RelativePoseErrorSe3LeftApproximate0", "hand", "gen_approx0")
#if BENCH_CERES
SLAMJAC_BENCH_CASE(ad_se3_left, AdRelativePose<bench_ad::Se3LeftPose>, "RelativePoseErrorSe3Left", "autodiff",
                   "gen_se3_left")
SLAMJAC_BENCH_CASE(ad_se3_right, AdRelativePose<bench_ad::Se3RightPose>, "RelativePoseErrorSe3Right",
                   "autodiff", "gen_se3_right")
#endif

static bool compare_outputs(const BenchInput&, const BenchOutput& a, const BenchOutput& b, const char* what,
                            long i, double* worst) {
  bool ok = bench::close_block(a.e, b.e, what, i, worst);
  ok &= bench::close_block(a.J_i, b.J_i, what, i, worst);
  ok &= bench::close_block(a.J_j, b.J_j, what, i, worst);
  return ok;
}

// All the left kernels share the residual; at e → 0 the approximations meet the exact one.
static bool extra_checks(double* worst) {
  bool ok = true;
  for (long i = 0; i < kInputs; ++i) {
    BenchOutput x, a;
    GenSe3Left::call(g_in[i], x);
    GenApprox0::call(g_in[i], a);
    ok &= bench::close_block(x.e, a.e, "gen_se3_left vs gen_approx0 residual", i, worst);
  }
  return ok;
}

SLAMJAC_BENCH_MAIN("relative_pose_bench")
