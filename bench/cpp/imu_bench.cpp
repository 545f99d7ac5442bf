// Benchmark of the generated IMU error (ImuError, notes §7, eq 174) against a hand-written
// VINS-Mono-style twin (IMUFactor::Evaluate, below) and Ceres autodiff of the same residual.
// Built by bench/run.py only once the IMU family's header slamjac/imu/imu_error.h exists.
//
// Residual (error-state order [δα, δθ, δβ, δb_a, δb_g]), δb = b_i − b_lin:
//   α_c = α + J^α_ba·δb_a + J^α_bg·δb_g,  β_c = β + J^β_ba·δb_a + J^β_bg·δb_g,
//   γ_c = γ ⊗ Exp(φ), φ = J^γ_bg·δb_g
//   P = R_iᵀ(p_j − p_i − v_i·Δt + ½g·Δt²),  V = R_iᵀ(v_j − v_i + g·Δt)
//   e = [P − α_c;  2·vec(E), E = γ_c* ⊗ q_i* ⊗ q_j;  V − β_c;  b_aj − b_ai;  b_gj − b_gi]
// Jacobians for p ← p + δp, q ← q ⊗ Exp(δθ), v and b additive (VINS-Mono's J[0]..J[3], with
// its two approximations made exact: γ_c's correction through J_r(φ), and γ_c, not γ):
//   with L(q), R(q) the left/right product matrices (q⊗p = L(q)p, p⊗q = R(q)p), ()_br their
//   lower-right 3×3 block, M = q_i*⊗q_j:
//   J_pose_i:       α: [−R_iᵀ, [P]×];  θ: [0, −(L(γ_c*)·R(M))_br];  β: [0, [V]×]
//   J_speed_bias_i: α: [−R_iᵀΔt, −J^α_ba, −J^α_bg];  θ: [0, 0, −R(E)_br·J_r(φ)·J^γ_bg];
//                   β: [−R_iᵀ, −J^β_ba, −J^β_bg];  b_a: [0, −I, 0];  b_g: [0, 0, −I]
//   J_pose_j:       α: [R_iᵀ, 0];  θ: [0, L(E)_br]
//   J_speed_bias_j: β: [R_iᵀ, 0, 0];  b_a: [0, I, 0];  b_g: [0, 0, I]
//   J_r(φ) = I − (1 − cos θ)/θ²·[φ]× + (θ − sin θ)/θ³·[φ]×² = I − 2k²[φ]× + b[φ]×², from the
//   same c = cos(θ/2), k = sin(θ/2)/θ as Exp(φ) = [c, kφ] and b = (θ − sin θ)/θ³
//   (bench_imu::exp_terms: Taylor series below θ = 0.1, where every bias correction is).
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "bench_harness.h"
#include "autodiff_support.h"
#include "imu_bench_support.h"
#include "slamjac/imu/imu_error.h"

constexpr long kInputs = 1024;
static_assert((kInputs & (kInputs - 1)) == 0, "kInputs must be a power of two");

using V3 = Eigen::Matrix<Scalar, 3, 1>;
using M3 = Eigen::Matrix<Scalar, 3, 3>;
using Q = Eigen::Quaternion<Scalar>;

struct BenchInput {
  V3 p_i, v_i, ba_i, bg_i, p_j, v_j, ba_j, bg_j, alpha, beta, ba_lin, bg_lin, gravity;
  Q q_i, q_j, gamma;
  M3 J_alpha_ba, J_alpha_bg, J_beta_ba, J_beta_bg, J_gamma_bg;
  Scalar dt;
};

struct BenchOutput {
  Eigen::Matrix<Scalar, 15, 1> e = Eigen::Matrix<Scalar, 15, 1>::Zero();
  Eigen::Matrix<Scalar, 15, 6> J_pose_i = Eigen::Matrix<Scalar, 15, 6>::Zero();
  Eigen::Matrix<Scalar, 15, 9> J_sb_i = Eigen::Matrix<Scalar, 15, 9>::Zero();
  Eigen::Matrix<Scalar, 15, 6> J_pose_j = Eigen::Matrix<Scalar, 15, 6>::Zero();
  Eigen::Matrix<Scalar, 15, 9> J_sb_j = Eigen::Matrix<Scalar, 15, 9>::Zero();
  double sum() const {
    return double(e.sum()) + double(J_pose_i.sum()) + double(J_sb_i.sum()) + double(J_pose_j.sum()) +
           double(J_sb_j.sum());
  }
};

static std::vector<BenchInput> g_in;
static std::vector<BenchOutput> g_out;

// Body poses anywhere, Δt 0.05–0.5 s, velocities ±3 m/s, biases ±0.2 / ±0.02, preintegrated
// values consistent with the states up to noise (so E is near identity with w > 0, as in a
// solver), bias Jacobian blocks of the size a real propagation gives (±0.5·Δt²… ±Δt).
static void make_inputs() {
  std::mt19937_64 rng(20240605);
  auto uni = [&](double lo, double hi) { return bench::uniform(rng, lo, hi); };
  auto vec = [&](double a) { return Eigen::Vector3d(uni(-a, a), uni(-a, a), uni(-a, a)); };
  auto mat = [&](double a) {
    Eigen::Matrix3d m;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) m(r, c) = uni(-a, a);
    return m;
  };
  g_in.clear();
  for (long k = 0; k < kInputs; ++k) {
    const double dt = uni(0.05, 0.5);
    const Eigen::Quaterniond qi(bench::random_rotation(rng));
    const Eigen::Quaterniond rel(bench::random_rotation(rng, 0.0, 1.0));
    const Eigen::Quaterniond qj = (qi * rel).normalized();
    const Eigen::Quaterniond noise(bench::random_rotation(rng, 0.0, 0.05));
    Eigen::Quaterniond gamma = (rel * noise).normalized();
    if (gamma.w() < 0) gamma.coeffs() = -gamma.coeffs();
    const Eigen::Vector3d g(0, 0, 9.81);
    const Eigen::Vector3d pi = vec(10), vi = vec(3), pj = pi + vi * dt + vec(0.5), vj = vi + vec(1);
    BenchInput in;
    in.dt = Scalar(dt);
    in.q_i = qi.cast<Scalar>();
    in.q_j = qj.cast<Scalar>();
    in.gamma = gamma.cast<Scalar>();
    in.p_i = pi.cast<Scalar>(); in.v_i = vi.cast<Scalar>();
    in.p_j = pj.cast<Scalar>(); in.v_j = vj.cast<Scalar>();
    in.ba_i = vec(0.2).cast<Scalar>(); in.bg_i = vec(0.02).cast<Scalar>();
    in.ba_j = vec(0.2).cast<Scalar>(); in.bg_j = vec(0.02).cast<Scalar>();
    in.ba_lin = vec(0.2).cast<Scalar>(); in.bg_lin = vec(0.02).cast<Scalar>();
    const Eigen::Matrix3d Ri = qi.toRotationMatrix();
    in.alpha = (Ri.transpose() * (pj - pi - vi * dt + 0.5 * g * dt * dt) + vec(0.05)).cast<Scalar>();
    in.beta = (Ri.transpose() * (vj - vi + g * dt) + vec(0.05)).cast<Scalar>();
    in.gravity = g.cast<Scalar>();
    in.J_alpha_ba = mat(0.5 * dt * dt).cast<Scalar>();
    in.J_alpha_bg = mat(0.5 * dt * dt).cast<Scalar>();
    in.J_beta_ba = mat(dt).cast<Scalar>();
    in.J_beta_bg = mat(dt).cast<Scalar>();
    in.J_gamma_bg = mat(dt).cast<Scalar>();
    g_in.push_back(in);
  }
}

namespace bench_hand {

using bench::hat;
// Lower-right 3×3 blocks of the quaternion product matrices, [w, x, y, z] Hamilton.
template <typename S>
Eigen::Matrix<S, 3, 3> left_br(const Eigen::Quaternion<S>& q) {
  return q.w() * Eigen::Matrix<S, 3, 3>::Identity() + hat<S>(q.vec());
}
template <typename S>
Eigen::Matrix<S, 3, 3> right_br(const Eigen::Quaternion<S>& q) {
  return q.w() * Eigen::Matrix<S, 3, 3>::Identity() - hat<S>(q.vec());
}
// (L(a)·R(b))_br = −vec(a)·vec(b)ᵀ + L(a)_br·R(b)_br
template <typename S>
Eigen::Matrix<S, 3, 3> left_right_br(const Eigen::Quaternion<S>& a, const Eigen::Quaternion<S>& b) {
  return left_br(a) * right_br(b) - a.vec() * b.vec().transpose();
}
template <typename S>
Eigen::Matrix<S, 15, 1> HandImuError(const BenchInput& in, Eigen::Matrix<S, 15, 6>* J_pose_i,
                                     Eigen::Matrix<S, 15, 9>* J_sb_i, Eigen::Matrix<S, 15, 6>* J_pose_j,
                                     Eigen::Matrix<S, 15, 9>* J_sb_j) {
  using Vec = Eigen::Matrix<S, 3, 1>;
  using Mat = Eigen::Matrix<S, 3, 3>;
  const S dt = in.dt;
  const Vec dba = in.ba_i - in.ba_lin, dbg = in.bg_i - in.bg_lin;
  const Vec phi = in.J_gamma_bg * dbg;
  S c, k, b;   // Exp(φ) = [c, k·φ], J_r(φ) = I − 2k²[φ]× + b[φ]×² (imu_bench_support.h)
  bench_imu::exp_terms(phi.squaredNorm(), &c, &k, &b);
  const Eigen::Quaternion<S> corr = in.gamma * Eigen::Quaternion<S>(c, k * phi(0), k * phi(1), k * phi(2));
  const Mat RiT = in.q_i.toRotationMatrix().transpose();
  const Vec P = RiT * (in.p_j - in.p_i - in.v_i * dt + S(0.5) * in.gravity * dt * dt);
  const Vec V = RiT * (in.v_j - in.v_i + in.gravity * dt);
  const Eigen::Quaternion<S> M = in.q_i.conjugate() * in.q_j;
  const Eigen::Quaternion<S> E = corr.conjugate() * M;
  Eigen::Matrix<S, 15, 1> e;
  e.template segment<3>(0) = P - (in.alpha + in.J_alpha_ba * dba + in.J_alpha_bg * dbg);
  e.template segment<3>(3) = S(2) * E.vec();
  e.template segment<3>(6) = V - (in.beta + in.J_beta_ba * dba + in.J_beta_bg * dbg);
  e.template segment<3>(9) = in.ba_j - in.ba_i;
  e.template segment<3>(12) = in.bg_j - in.bg_i;
  const Mat I = Mat::Identity();
  if (J_pose_i != nullptr) {
    auto& J = *J_pose_i;
    J.setZero();
    J.template block<3, 3>(0, 0) = -RiT;
    J.template block<3, 3>(0, 3) = hat(P);
    J.template block<3, 3>(3, 3) = -left_right_br(corr.conjugate(), M);
    J.template block<3, 3>(6, 3) = hat(V);
  }
  if (J_sb_i != nullptr) {
    auto& J = *J_sb_i;
    J.setZero();
    J.template block<3, 3>(0, 0) = -RiT * dt;
    J.template block<3, 3>(0, 3) = -in.J_alpha_ba;
    J.template block<3, 3>(0, 6) = -in.J_alpha_bg;
    const Mat W = hat(phi);
    const Mat Jr = I - (S(2) * k * k) * W + b * (W * W);
    J.template block<3, 3>(3, 6) = -right_br(E) * Jr * in.J_gamma_bg;
    J.template block<3, 3>(6, 0) = -RiT;
    J.template block<3, 3>(6, 3) = -in.J_beta_ba;
    J.template block<3, 3>(6, 6) = -in.J_beta_bg;
    J.template block<3, 3>(9, 3) = -I;
    J.template block<3, 3>(12, 6) = -I;
  }
  if (J_pose_j != nullptr) {
    auto& J = *J_pose_j;
    J.setZero();
    J.template block<3, 3>(0, 0) = RiT;
    J.template block<3, 3>(3, 3) = left_br(E);
  }
  if (J_sb_j != nullptr) {
    auto& J = *J_sb_j;
    J.setZero();
    J.template block<3, 3>(6, 0) = RiT;
    J.template block<3, 3>(9, 3) = I;
    J.template block<3, 3>(12, 6) = I;
  }
  return e;
}

}  // namespace bench_hand

struct GenImu {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.e = slamjac::ImuError<Scalar>(in.p_i, in.q_i, in.v_i, in.ba_i, in.bg_i, in.p_j, in.q_j, in.v_j, in.ba_j,
                                    in.bg_j, in.alpha, in.beta, in.gamma, in.ba_lin, in.bg_lin, in.J_alpha_ba,
                                    in.J_alpha_bg, in.J_beta_ba, in.J_beta_bg, in.J_gamma_bg, in.dt, in.gravity,
                                    &o.J_pose_i, &o.J_sb_i, &o.J_pose_j, &o.J_sb_j);
  }
};
struct HandImu {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.e = bench_hand::HandImuError<Scalar>(in, &o.J_pose_i, &o.J_sb_i, &o.J_pose_j, &o.J_sb_j);
  }
};
struct Empty {
  BENCH_FORCE_INLINE void call(const BenchInput&, BenchOutput&) {}
};

#if BENCH_CERES
// e(x ⊞ δ) with parameter blocks δpose_i (6), δ[v, b_a, b_g]_i (9), δpose_j, δ[v, b_a, b_g]_j.
struct ImuCost {
  const BenchInput* in = nullptr;
  template <typename T>
  bool operator()(const T* dpi, const T* dsi, const T* dpj, const T* dsj, T* r) const {
    using V = Eigen::Matrix<T, 3, 1>;
    auto plus_q = [](const Eigen::Quaterniond& q, const T* d) {
      T dq[4];
      ceres::AngleAxisToQuaternion(d, dq);   // [w, x, y, z]
      return Eigen::Quaternion<T>(q.cast<T>()) * Eigen::Quaternion<T>(dq[0], dq[1], dq[2], dq[3]);
    };
    const V pi = in->p_i.cast<T>() + V(dpi[0], dpi[1], dpi[2]);
    const V pj = in->p_j.cast<T>() + V(dpj[0], dpj[1], dpj[2]);
    const Eigen::Quaternion<T> qi = plus_q(in->q_i, dpi + 3), qj = plus_q(in->q_j, dpj + 3);
    const V vi = in->v_i.cast<T>() + V(dsi[0], dsi[1], dsi[2]);
    const V bai = in->ba_i.cast<T>() + V(dsi[3], dsi[4], dsi[5]);
    const V bgi = in->bg_i.cast<T>() + V(dsi[6], dsi[7], dsi[8]);
    const V vj = in->v_j.cast<T>() + V(dsj[0], dsj[1], dsj[2]);
    const V baj = in->ba_j.cast<T>() + V(dsj[3], dsj[4], dsj[5]);
    const V bgj = in->bg_j.cast<T>() + V(dsj[6], dsj[7], dsj[8]);
    const V dba = bai - in->ba_lin.cast<T>(), dbg = bgi - in->bg_lin.cast<T>();
    const V phi = in->J_gamma_bg.cast<T>() * dbg;
    T cq[4];
    ceres::AngleAxisToQuaternion(phi.data(), cq);
    const Eigen::Quaternion<T> corr = Eigen::Quaternion<T>(in->gamma.cast<T>()) *
                                      Eigen::Quaternion<T>(cq[0], cq[1], cq[2], cq[3]);
    const T dt = T(in->dt);
    const V g = in->gravity.cast<T>();
    const Eigen::Matrix<T, 3, 3> RiT = qi.toRotationMatrix().transpose();
    const Eigen::Quaternion<T> E = corr.conjugate() * (qi.conjugate() * qj);
    Eigen::Map<Eigen::Matrix<T, 15, 1>> out(r);
    out.template segment<3>(0) = RiT * (pj - pi - vi * dt + T(0.5) * g * dt * dt) -
                                 (in->alpha.cast<T>() + in->J_alpha_ba.cast<T>() * dba + in->J_alpha_bg.cast<T>() * dbg);
    out.template segment<3>(3) = T(2) * E.vec();
    out.template segment<3>(6) = RiT * (vj - vi + g * dt) -
                                 (in->beta.cast<T>() + in->J_beta_ba.cast<T>() * dba + in->J_beta_bg.cast<T>() * dbg);
    out.template segment<3>(9) = baj - bai;
    out.template segment<3>(12) = bgj - bgi;
    return true;
  }
};
struct AdImu {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    static ImuCost* functor = new ImuCost;
    static const ceres::AutoDiffCostFunction<ImuCost, 15, 6, 9, 6, 9> cost(functor);
    static const double zero[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
    functor->in = &in;
    const double* params[4] = {zero, zero, zero, zero};
    double r[15], J0[90], J1[135], J2[90], J3[135];
    double* jac[4] = {J0, J1, J2, J3};
    cost.Evaluate(params, r, jac);
    o.e = Eigen::Map<const Eigen::Matrix<double, 15, 1>>(r);
    bench_ad::copy_jacobian<15, 6>(J0, &o.J_pose_i);
    bench_ad::copy_jacobian<15, 9>(J1, &o.J_sb_i);
    bench_ad::copy_jacobian<15, 6>(J2, &o.J_pose_j);
    bench_ad::copy_jacobian<15, 9>(J3, &o.J_sb_j);
  }
};
#endif

SLAMJAC_BENCH_CASE(empty, Empty, "-", "baseline", "")
SLAMJAC_BENCH_CASE(gen_imu_error, GenImu, "ImuError", "generated", "")
SLAMJAC_BENCH_CASE(hand_imu_error, HandImu, "ImuError", "hand", "gen_imu_error")
#if BENCH_CERES
SLAMJAC_BENCH_CASE(ad_imu_error, AdImu, "ImuError", "autodiff", "gen_imu_error")
#endif

static bool compare_outputs(const BenchInput& in, const BenchOutput& a, const BenchOutput& b, const char* what,
                            long i, double* worst) {
  // e_α and e_β are differences of terms of the size of the positions and velocities.
  const double size = double(in.p_i.cwiseAbs().maxCoeff() + in.p_j.cwiseAbs().maxCoeff() + 10.0);
  bool ok = bench::close_block(a.e, b.e, what, i, worst, size);
  // The Jacobians block by block (J_speed_bias_i's J^α_ba ≈ δt² sits next to R_iᵀ).
  ok &= bench_imu::close_by_blocks(a.J_pose_i, b.J_pose_i, what, "J_pose_i", i, worst);
  ok &= bench_imu::close_by_blocks(a.J_sb_i, b.J_sb_i, what, "J_speed_bias_i", i, worst);
  ok &= bench_imu::close_by_blocks(a.J_pose_j, b.J_pose_j, what, "J_pose_j", i, worst);
  ok &= bench_imu::close_by_blocks(a.J_sb_j, b.J_sb_j, what, "J_speed_bias_j", i, worst);
  return ok;
}

// The measured inputs keep |φ| = |J^γ_bg·δb_g| < 0.1, so neither kernel leaves its Taylor
// branch there. The same inputs with J^γ_bg × 60 (|φ| up to 1.9) check the twin's closed
// forms against the kernel's (both branches of both), unmeasured.
static bool extra_checks(double* worst) {
  bool ok = true;
  for (long i = 0; i < kInputs; ++i) {
    BenchInput in = g_in[i];
    in.J_gamma_bg *= Scalar(60);
    BenchOutput a, b;
    HandImu::call(in, a);
    GenImu::call(in, b);
    ok &= compare_outputs(in, a, b, "hand_imu_error vs gen_imu_error at 60x J_gamma_bg", i, worst);
  }
  return ok;
}

SLAMJAC_BENCH_MAIN("imu_bench")
