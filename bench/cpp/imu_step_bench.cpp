// Benchmark of the generated mid-point IMU preintegration step (ImuPreintegrationStep, notes
// §7.2, eqs 154, 179) against a hand-written VINS-Mono-style twin (midPointIntegration's F and
// V, entry by entry, but in the kernel's exact conventions) and Ceres autodiff of the same
// step. Every case computes α', β', γ', F (15×15) and V (15×18).
//
// Conventions (the generated header's): ω̄ = ½(ω_0 + ω_1) − b_g, q_inc = Exp(ω̄δt) exact,
// γ' = γ ⊗ q_inc, u_k = a_k − b_a, R_0 = R(γ), R_inc = R(q_inc), R_1 = R_0·R_inc,
// ā = ½(R_0·u_0 + R_1·u_1), α' = α + β·δt + ½ā·δt², β' = β + ā·δt.
// Error state δx = [δα, δθ, δβ, δb_a, δb_g] with γ_true = γ ⊗ Exp(δθ); noise
// n = [n_a0, n_g0, n_a1, n_g1, n_ba, n_bg], readings = true + noise (so the step sees
// u_k − δb_a − n_ak and ω̄ − δb_g − ½(n_g0 + n_g1)), b_{t+1} = b_t + n_b·δt.
//
// The hand twin, derived on paper from those conventions (VINS-Mono's blocks with its
// first-order R_incᵀ ≈ I − [ω̄]×δt and J_r ≈ I made exact), with φ = ω̄δt and J_r = J_r(φ):
//   A_θ = −½(R_0[u_0]× + R_1[u_1]×R_incᵀ)      (∂ā/∂δθ)
//   A_ω = −½ R_1[u_1]× J_r δt                   (∂ā/∂δω̄)
//   F: αα = I, αθ = ½δt²A_θ, αβ = δt·I, αb_a = −¼δt²(R_0 + R_1), αb_g = −½δt²A_ω
//      θθ = R_incᵀ, θb_g = −J_r δt
//      βθ = δt·A_θ, ββ = I, βb_a = −½δt(R_0 + R_1), βb_g = −δt·A_ω
//      b_a b_a = I, b_g b_g = I
//   V: α: n_a0 −¼δt²R_0, n_g0 −¼δt²A_ω, n_a1 −¼δt²R_1, n_g1 −¼δt²A_ω
//      θ: n_g0 = n_g1 = −½J_r δt
//      β: n_a0 −½δt R_0, n_g0 −½δt A_ω, n_a1 −½δt R_1, n_g1 −½δt A_ω
//      b_a: n_ba δt·I;  b_g: n_bg δt·I
//   J_r(φ) = I − (1 − cos θ)/θ²[φ]× + (θ − sin θ)/θ³[φ]×² = I − 2k²[φ]× + b[φ]×², with the
//   quaternion Exp(φ) = [c, kφ], c = cos(θ/2), k = sin(θ/2)/θ, b = (θ − sin θ)/θ³ from one
//   helper (bench_imu::exp_terms: Taylor series below θ = 0.1, closed forms above).
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "bench_harness.h"
#include "autodiff_support.h"
#include "imu_bench_support.h"
#include "slamjac/imu/imu_preintegration_step.h"

constexpr long kInputs = 1024;
static_assert((kInputs & (kInputs - 1)) == 0, "kInputs must be a power of two");

using V3 = Eigen::Matrix<Scalar, 3, 1>;
using M3 = Eigen::Matrix<Scalar, 3, 3>;
using Q = Eigen::Quaternion<Scalar>;

struct BenchInput {
  V3 alpha, beta, acc_0, gyr_0, acc_1, gyr_1, ba, bg;
  Q gamma;
  Scalar dt;
};

struct BenchOutput {
  V3 alpha_next = V3::Zero();
  V3 beta_next = V3::Zero();
  Q gamma_next = Q(Scalar(0), Scalar(0), Scalar(0), Scalar(0));
  Eigen::Matrix<Scalar, 15, 15> F = Eigen::Matrix<Scalar, 15, 15>::Zero();
  Eigen::Matrix<Scalar, 15, 18> V = Eigen::Matrix<Scalar, 15, 18>::Zero();
  double sum() const {
    return double(alpha_next.sum()) + double(beta_next.sum()) + double(gamma_next.coeffs().sum()) +
           double(F.sum()) + double(V.sum());
  }
};

static std::vector<BenchInput> g_in;
static std::vector<BenchOutput> g_out;

// What a preintegrator sees: γ a rotation anywhere (the interval so far), α ±5 m, β ±3 m/s,
// IMU rate 50–500 Hz (δt 0.002–0.02 s), rates ±3 rad/s per axis with ω_1 close to ω_0,
// accelerations = gravity in a random body direction + ±3 m/s², biases ±0.2 m/s² / ±0.02
// rad/s. |ω̄δt| stays below 0.1 rad, as in any real step.
static void make_inputs() {
  std::mt19937_64 rng(20240607);
  auto uni = [&](double lo, double hi) { return bench::uniform(rng, lo, hi); };
  auto vec = [&](double a) { return Eigen::Vector3d(uni(-a, a), uni(-a, a), uni(-a, a)); };
  g_in.clear();
  for (long k = 0; k < kInputs; ++k) {
    const Eigen::Quaterniond gamma(bench::random_rotation(rng));
    const Eigen::Matrix3d R_grav = bench::random_rotation(rng);
    const Eigen::Vector3d g_body = R_grav * Eigen::Vector3d(0, 0, 9.81);
    const Eigen::Vector3d w0 = vec(3), a0 = g_body + vec(3);
    BenchInput in;
    in.gamma = gamma.cast<Scalar>();
    in.alpha = vec(5).cast<Scalar>();
    in.beta = vec(3).cast<Scalar>();
    in.gyr_0 = w0.cast<Scalar>();
    in.gyr_1 = (w0 + vec(0.2)).cast<Scalar>();
    in.acc_0 = a0.cast<Scalar>();
    in.acc_1 = (a0 + vec(0.5)).cast<Scalar>();
    in.ba = vec(0.2).cast<Scalar>();
    in.bg = vec(0.02).cast<Scalar>();
    in.dt = Scalar(uni(0.002, 0.02));
    g_in.push_back(in);
  }
}

namespace bench_hand {

using bench::hat;

// The mid-point step with F and V (formulas in the file's header comment).
template <typename S>
void HandImuStep(const BenchInput& in, Eigen::Matrix<S, 3, 1>* alpha_next, Eigen::Matrix<S, 3, 1>* beta_next,
                 Eigen::Quaternion<S>* gamma_next, Eigen::Matrix<S, 15, 15>* F, Eigen::Matrix<S, 15, 18>* V) {
  using Vec = Eigen::Matrix<S, 3, 1>;
  using Mat = Eigen::Matrix<S, 3, 3>;
  const S dt = in.dt;
  const Vec w_mid = S(0.5) * (in.gyr_0 + in.gyr_1) - in.bg;
  const Vec phi = w_mid * dt;
  // q_inc = Exp(φ) = [c, k·φ]; b for J_r (imu_bench_support.h)
  S c, k, b;
  bench_imu::exp_terms(phi.squaredNorm(), &c, &k, &b);
  const Eigen::Quaternion<S> q_inc(c, k * phi(0), k * phi(1), k * phi(2));
  const Eigen::Quaternion<S> g1 = in.gamma * q_inc;
  const Mat R0 = in.gamma.toRotationMatrix();
  const Mat R_inc = q_inc.toRotationMatrix();
  const Mat R1 = R0 * R_inc;
  const Vec u0 = in.acc_0 - in.ba, u1 = in.acc_1 - in.ba;
  const Vec a_mid = S(0.5) * (R0 * u0 + R1 * u1);
  *alpha_next = in.alpha + in.beta * dt + S(0.5) * dt * dt * a_mid;
  if (beta_next != nullptr) *beta_next = in.beta + a_mid * dt;
  if (gamma_next != nullptr) *gamma_next = g1;
  if (F == nullptr && V == nullptr) return;

  const Mat W = hat(phi);
  const Mat Jr = Mat::Identity() - (S(2) * k * k) * W + b * (W * W);
  const Mat Jr_dt = Jr * dt;
  const Mat R1_u1x = R1 * hat(u1);
  const Mat A_theta = S(-0.5) * (R0 * hat(u0) + R1_u1x * R_inc.transpose());
  const Mat A_w = S(-0.5) * R1_u1x * Jr_dt;
  const Mat R01 = R0 + R1;
  const S h = S(0.5) * dt * dt;   // ½δt²
  const Mat I = Mat::Identity();

  if (F != nullptr) {
    F->setZero();
    F->template block<3, 3>(0, 0) = I;
    F->template block<3, 3>(0, 3) = h * A_theta;
    F->template block<3, 3>(0, 6) = dt * I;
    F->template block<3, 3>(0, 9) = (S(-0.5) * h) * R01;
    F->template block<3, 3>(0, 12) = -h * A_w;
    F->template block<3, 3>(3, 3) = R_inc.transpose();
    F->template block<3, 3>(3, 12) = -Jr_dt;
    F->template block<3, 3>(6, 3) = dt * A_theta;
    F->template block<3, 3>(6, 6) = I;
    F->template block<3, 3>(6, 9) = (S(-0.5) * dt) * R01;
    F->template block<3, 3>(6, 12) = -dt * A_w;
    F->template block<3, 3>(9, 9) = I;
    F->template block<3, 3>(12, 12) = I;
  }
  if (V == nullptr) return;
  V->setZero();
  const Mat Va_w = (S(-0.5) * h) * A_w, Vb_w = (S(-0.5) * dt) * A_w, Vt_w = S(-0.5) * Jr_dt;
  V->template block<3, 3>(0, 0) = (S(-0.5) * h) * R0;
  V->template block<3, 3>(0, 3) = Va_w;
  V->template block<3, 3>(0, 6) = (S(-0.5) * h) * R1;
  V->template block<3, 3>(0, 9) = Va_w;
  V->template block<3, 3>(3, 3) = Vt_w;
  V->template block<3, 3>(3, 9) = Vt_w;
  V->template block<3, 3>(6, 0) = (S(-0.5) * dt) * R0;
  V->template block<3, 3>(6, 3) = Vb_w;
  V->template block<3, 3>(6, 6) = (S(-0.5) * dt) * R1;
  V->template block<3, 3>(6, 9) = Vb_w;
  V->template block<3, 3>(9, 12) = dt * I;
  V->template block<3, 3>(12, 15) = dt * I;
}

}  // namespace bench_hand

struct GenStep {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    o.alpha_next = slamjac::ImuPreintegrationStep<Scalar>(in.alpha, in.beta, in.gamma, in.acc_0, in.gyr_0,
                                                          in.acc_1, in.gyr_1, in.ba, in.bg, in.dt,
                                                          &o.beta_next, &o.gamma_next, &o.F, &o.V);
  }
};
struct HandStep {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    bench_hand::HandImuStep<Scalar>(in, &o.alpha_next, &o.beta_next, &o.gamma_next, &o.F, &o.V);
  }
};
struct Empty {
  BENCH_FORCE_INLINE void call(const BenchInput&, BenchOutput&) {}
};

#if BENCH_CERES
// The error state at t+1 as a function of (δx, n), the kernel's conventions applied inside:
//   [α'(δ), 2·vec(γ'⁻¹ ⊗ γ'(δ)), β'(δ), δb_a + n_ba·δt, δb_g + n_bg·δt]
// with γ'(δ) = γ ⊗ Exp(δθ) ⊗ Exp((ω̄ − δb_g − ½(n_g0 + n_g1))·δt) and u_k − δb_a − n_ak.
// Exp(δθ) at δθ = 0 goes through Ceres' small-angle branch (first-order exact); the
// increment's Exp is at a nonzero angle (its closed form, differentiated exactly). γ' is the
// value part of γ'(δ); the functor also hands it (and α', β') back as plain numbers.
struct StepCost {
  const BenchInput* in = nullptr;
  mutable double gamma_next[4] = {0, 0, 0, 0};
  static double value(double x) { return x; }
  template <typename J>
  static double value(const J& x) { return x.a; }
  template <typename T>
  bool operator()(const T* dx, const T* n, T* r) const {
    using V = Eigen::Matrix<T, 3, 1>;
    using Qt = Eigen::Quaternion<T>;
    auto v3 = [](const T* p) { return V(p[0], p[1], p[2]); };
    auto exp_q = [](const V& w) {
      T q[4];
      ceres::AngleAxisToQuaternion(w.data(), q);   // [w, x, y, z]
      return Qt(q[0], q[1], q[2], q[3]);
    };
    const T dt = T(in->dt);
    const V ba = in->ba.cast<T>() + v3(dx + 9), bg = in->bg.cast<T>() + v3(dx + 12);
    const V u0 = in->acc_0.cast<T>() - v3(n + 0) - ba;
    const V u1 = in->acc_1.cast<T>() - v3(n + 6) - ba;
    const V w_mid = T(0.5) * (in->gyr_0.cast<T>() - v3(n + 3) + in->gyr_1.cast<T>() - v3(n + 9)) - bg;
    const Qt g0 = Qt(in->gamma.cast<T>()) * exp_q(v3(dx + 3));
    const Qt g1 = g0 * exp_q(V(w_mid * dt));
    const V a_mid = T(0.5) * (g0 * u0 + g1 * u1);
    const V beta = in->beta.cast<T>() + v3(dx + 6);
    const V alpha = in->alpha.cast<T>() + v3(dx + 0) + beta * dt + T(0.5) * dt * dt * a_mid;
    const Qt g1_nominal(bench_ad::constant(g1.w()), bench_ad::constant(g1.x()), bench_ad::constant(g1.y()),
                        bench_ad::constant(g1.z()));
    const Qt d_theta = g1_nominal.conjugate() * g1;
    Eigen::Map<Eigen::Matrix<T, 15, 1>> out(r);
    out.template segment<3>(0) = alpha;
    out.template segment<3>(3) = T(2) * d_theta.vec();
    out.template segment<3>(6) = beta + a_mid * dt;
    out.template segment<3>(9) = v3(dx + 9) + v3(n + 12) * dt;
    out.template segment<3>(12) = v3(dx + 12) + v3(n + 15) * dt;
    gamma_next[0] = value(g1.w());
    gamma_next[1] = value(g1.x());
    gamma_next[2] = value(g1.y());
    gamma_next[3] = value(g1.z());
    return true;
  }
};
struct AdStep {
  BENCH_FORCE_INLINE void call(const BenchInput& in, BenchOutput& o) {
    static StepCost* functor = new StepCost;
    static const ceres::AutoDiffCostFunction<StepCost, 15, 15, 18> cost(functor);
    static const double zero[18] = {0};
    functor->in = &in;
    const double* params[2] = {zero, zero};
    double r[15], J0[225], J1[270];
    double* jac[2] = {J0, J1};
    cost.Evaluate(params, r, jac);
    o.alpha_next = Eigen::Map<const Eigen::Vector3d>(r);
    o.beta_next = Eigen::Map<const Eigen::Vector3d>(r + 6);
    o.gamma_next = Eigen::Quaterniond(functor->gamma_next[0], functor->gamma_next[1], functor->gamma_next[2],
                                      functor->gamma_next[3]);
    bench_ad::copy_jacobian<15, 15>(J0, &o.F);
    bench_ad::copy_jacobian<15, 18>(J1, &o.V);
  }
};
#endif

SLAMJAC_BENCH_CASE(empty, Empty, "-", "baseline", "")
SLAMJAC_BENCH_CASE(gen_imu_step, GenStep, "ImuPreintegrationStep", "generated", "")
SLAMJAC_BENCH_CASE(hand_imu_step, HandStep, "ImuPreintegrationStep", "hand", "gen_imu_step")
#if BENCH_CERES
SLAMJAC_BENCH_CASE(ad_imu_step, AdStep, "ImuPreintegrationStep", "autodiff", "gen_imu_step")
#endif

static bool compare_outputs(const BenchInput& in, const BenchOutput& a, const BenchOutput& b, const char* what,
                            long i, double* worst) {
  // α' and β' are sums of terms of the size of α and β.
  const double size = double(in.alpha.cwiseAbs().maxCoeff() + in.beta.cwiseAbs().maxCoeff());
  bool ok = bench::close_block(a.alpha_next, b.alpha_next, what, i, worst, size);
  ok &= bench::close_block(a.beta_next, b.beta_next, what, i, worst, size);
  ok &= bench::close_block(a.gamma_next.coeffs(), b.gamma_next.coeffs(), what, i, worst);
  ok &= bench_imu::close_by_blocks(a.F, b.F, what, "F", i, worst);
  ok &= bench_imu::close_by_blocks(a.V, b.V, what, "V", i, worst);
  return ok;
}

// The measured inputs keep |ω̄δt| < 0.09, so neither kernel leaves its Taylor branch there.
// The same inputs with 15× the rates (|ω̄δt| up to 1.3) check the twin's closed forms
// against the kernel's (both branches of both), unmeasured.
static bool extra_checks(double* worst) {
  bool ok = true;
  for (long i = 0; i < kInputs; ++i) {
    BenchInput in = g_in[i];
    in.gyr_0 *= Scalar(15);
    in.gyr_1 *= Scalar(15);
    BenchOutput a, b;
    HandStep::call(in, a);
    GenStep::call(in, b);
    ok &= compare_outputs(in, a, b, "hand_imu_step vs gen_imu_step at 15x rates", i, worst);
  }
  return ok;
}

SLAMJAC_BENCH_MAIN("imu_step_bench")
