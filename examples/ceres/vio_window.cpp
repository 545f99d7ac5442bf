// A small visual-inertial window with Ceres: the generated ImuError between consecutive
// keyframes and the generated VioProjectionErrorPixelEquidistant (VINS-Mono's visual
// factor, in pixels of a fisheye camera) for every feature, solved from a noisy start back
// to the ground truth.
//
// Problem (built below, deterministic):
// * IMU at 200 Hz for 0.5 s: smooth specific force and angular rate plus constant biases.
//   The true trajectory is the world-frame mid-point integration of those readings at
//   the same rate (gravity g^w = [0, 0, 9.81], f = Rᵀ(a^w + g^w)), so the preintegration
//   (the generated ImuPreintegrationStep, J ← F·J by slamjac/imu/imu_propagation.h) is
//   exact and the ground truth is the minimum, cost 0. The preintegration is linearised
//   at the true biases (b_lin); the solver starts from other biases.
// * 6 keyframes, 0.1 s apart. A calibrated fisheye camera looking along the body's x axis:
//   OpenCV's equidistant (Kannala-Brandt) model, f = 280 px, k = [−0.013, 0.021, −0.009,
//   0.0018], with a known camera–IMU extrinsic (a constant block). 40 points 3.5–8 m
//   ahead and up to ~60° off the optical axis, each anchored in keyframe 0 or 1 by its
//   exact pixel (the generated ProjectEquidistant) and inverse depth, observed in the
//   other 5 keyframes (exact pixels). The factor unprojects the anchor pixel by its
//   fixed-iteration Newton solve and reprojects through the same model.
// * Unknowns: poses 1..5 (keyframe 0 is held fixed: the gauge), velocities and biases of
//   all 6, and the 40 inverse depths. Start: positions off by 5 cm, rotations by ~0.02
//   rad, velocities by 5 cm/s, biases by 0.02 m/s² and 0.005 rad/s, depths by ~10 %.
// * Weights: the pixel residual times 1/1.5 (VINS-Mono's sqrt_info = FOCAL_LENGTH/1.5 on
//   the normalised plane is 1/1.5 per pixel), the IMU residual times 10 (exact data: the
//   weights change the path, not the minimum).
//
// Parameter blocks in VINS-Mono's layout: a pose is [p_x, p_y, p_z, q_x, q_y, q_z, q_w]
// (Eigen's coefficient order) with the manifold p ← p + δp, q ← q ⊗ Exp(δθ) — the
// perturbation of the kernels' Jacobians — and a speed-bias block is [v, b_a, b_g].
// The kernels' tangent Jacobians J (w.r.t. [δp, δθ]) become ambient ones by J·MinusJacobian
// (MinusJacobian·PlusJacobian = I, as examples/ceres/se3_manifold.h explains).
//
// Checks (exit status 1 if any fails): the start is perturbed, the solver converges, the
// final cost is at rounding level, and every pose, velocity, bias and depth is at the
// ground truth.
#include <slamjac/imu/imu_error.h>
#include <slamjac/imu/imu_preintegration_step.h>
#include <slamjac/imu/imu_propagation.h>
#include <slamjac/cameras/project_equidistant.h>
#include <slamjac/vio/vio_projection_error_pixel_equidistant.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "solve_report.h"

namespace {

using slamjac_examples::Check;
using slamjac_examples::Report;
using slamjac_examples::SolverOptions;
using Vec3 = Eigen::Vector3d;
using Vec2 = Eigen::Vector2d;
using Mat3 = Eigen::Matrix3d;
using Quat = Eigen::Quaterniond;
using Mat15 = Eigen::Matrix<double, 15, 15>;
using Mat15x18 = Eigen::Matrix<double, 15, 18>;
using Vec4 = Eigen::Vector4d;

constexpr double kImuRate = 200.0, kDt = 1.0 / kImuRate;
constexpr int kStepsPerKeyframe = 20, kKeyframes = 6, kPoints = 40;
constexpr double kVisualWeight = 1.0 / 1.5, kImuWeight = 10.0;
const Vec3 kGravity(0.0, 0.0, 9.81);

Quat QuatExp(const Vec3& w) {
  const double angle = w.norm();
  if (angle < 1e-12) return Quat(1.0, 0.5 * w.x(), 0.5 * w.y(), 0.5 * w.z()).normalized();
  return Quat(Eigen::AngleAxisd(angle, w / angle));
}

// --- the manifold p ← p + δp, q ← q ⊗ Exp(δθ) on [p, q_x, q_y, q_z, q_w] -------------------
class PoseManifold final : public ceres::Manifold {
 public:
  using PlusMatrix = Eigen::Matrix<double, 7, 6, Eigen::RowMajor>;
  using MinusMatrix = Eigen::Matrix<double, 6, 7, Eigen::RowMajor>;
  int AmbientSize() const override { return 7; }
  int TangentSize() const override { return 6; }
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override {
    Eigen::Map<const Vec3> p(x), dp(delta), dtheta(delta + 3);
    Eigen::Map<const Quat> q(x + 3);
    Eigen::Map<Vec3>{x_plus_delta} = p + dp;
    Eigen::Map<Quat>{x_plus_delta + 3} = (q * QuatExp(dtheta)).normalized();
    return true;
  }
  // ∂Plus/∂δ at 0: ∂q/∂δθ = ½·q ⊗ [0; e_k], i.e. ½[w·I + [v]×; −vᵀ] in (x, y, z, w) rows.
  static PlusMatrix PlusJacobianAt(const double* x) {
    const Vec3 v(x[3], x[4], x[5]);
    const double w = x[6];
    PlusMatrix J = PlusMatrix::Zero();
    J.block<3, 3>(0, 0).setIdentity();
    J.block<3, 3>(3, 3) = 0.5 * (w * Mat3::Identity() + Hat(v));
    J.block<1, 3>(6, 3) = -0.5 * v.transpose();
    return J;
  }
  // ∂Minus(y, x)/∂y at y = x for δθ = 2·vec(q_x⁻¹ ⊗ q_y) to first order:
  // 2·[w·I − [v]×, −v] in (x, y, z, w) columns; MinusJacobianAt·PlusJacobianAt = I (unit q).
  static MinusMatrix MinusJacobianAt(const double* x) {
    const Vec3 v(x[3], x[4], x[5]);
    const double w = x[6];
    MinusMatrix J = MinusMatrix::Zero();
    J.block<3, 3>(0, 0).setIdentity();
    J.block<3, 3>(3, 3) = 2.0 * (w * Mat3::Identity() - Hat(v));
    J.block<3, 1>(3, 6) = -2.0 * v;
    return J;
  }
  bool PlusJacobian(const double* x, double* jacobian) const override {
    Eigen::Map<PlusMatrix>{jacobian} = PlusJacobianAt(x);
    return true;
  }
  bool Minus(const double* y, const double* x, double* y_minus_x) const override {
    Eigen::Map<const Quat> qx(x + 3), qy(y + 3);
    Eigen::Map<Vec3>{y_minus_x} = Eigen::Map<const Vec3>(y) - Eigen::Map<const Vec3>(x);
    const Eigen::AngleAxisd aa(qx.conjugate() * qy);
    Eigen::Map<Vec3>{y_minus_x + 3} = aa.angle() * aa.axis();
    return true;
  }
  bool MinusJacobian(const double* x, double* jacobian) const override {
    Eigen::Map<MinusMatrix>{jacobian} = MinusJacobianAt(x);
    return true;
  }
  static Mat3 Hat(const Vec3& v) {
    Mat3 H;
    H << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
    return H;
  }
};

template <int Rows>
void AmbientJacobian(const Eigen::Matrix<double, Rows, 6>& J, const double* x, double* out) {
  Eigen::Map<Eigen::Matrix<double, Rows, 7, Eigen::RowMajor>>{out} = J * PoseManifold::MinusJacobianAt(x);
}

struct State {
  Vec3 p, v, ba, bg;
  Quat q;
};

// --- the synthetic problem -----------------------------------------------------------------
struct Preintegration {
  Vec3 alpha = Vec3::Zero(), beta = Vec3::Zero();
  Quat gamma = Quat::Identity();
  Mat15 J = Mat15::Identity();
  double delta_t = 0;
};

struct Window {
  std::vector<State> truth;                     // one per keyframe
  std::vector<Preintegration> imu;              // keyframe k → k+1
  Vec3 ba_lin, bg_lin;
  Vec3 p_bc = Vec3(0.05, 0.02, -0.01);
  Quat q_bc;                                    // camera → body
  Vec4 intrinsics = Vec4(280.0, 282.0, 376.0, 240.0);             // [fx, fy, cx, cy]
  Vec4 distortion = Vec4(-0.013, 0.021, -0.009, 0.0018);          // [k1, k2, k3, k4]
  struct Feature {
    int anchor;
    Vec2 u_anchor;
    double rho;
    std::vector<std::pair<int, Vec2>> seen;     // (keyframe, observed pixel)
  };
  std::vector<Feature> features;

  Window() {
    Mat3 R_bc;                                  // camera z = body x, camera x = −body y
    R_bc << 0, 0, 1, -1, 0, 0, 0, -1, 0;
    q_bc = Quat(R_bc);
    const Vec3 ba(0.08, -0.05, 0.03), bg(0.01, -0.02, 0.015);
    ba_lin = ba;
    bg_lin = bg;
    auto force = [](double t) {                 // specific force in the body frame
      return Vec3(0.6 * std::sin(2.0 * t) + 0.3, 0.4 * std::cos(1.5 * t), 9.81 + 0.3 * std::sin(3.0 * t));
    };
    auto rate = [](double t) { return Vec3(0.2 * std::sin(t), 0.15 * std::cos(1.3 * t), 0.25); };
    State s{Vec3::Zero(), Vec3(1.0, 0.1, 0.05), ba, bg, Quat::Identity()};
    truth.push_back(s);
    for (int k = 0; k + 1 < kKeyframes; ++k) {
      Preintegration pre;
      for (int step = 0; step < kStepsPerKeyframe; ++step) {
        const double t = (k * kStepsPerKeyframe + step) * kDt;
        const Vec3 acc_0 = force(t) + ba, acc_1 = force(t + kDt) + ba;   // readings
        const Vec3 gyr_0 = rate(t) + bg, gyr_1 = rate(t + kDt) + bg;
        // truth: the world-frame mid-point step
        const Quat q_next = s.q * QuatExp((0.5 * (gyr_0 + gyr_1) - bg) * kDt);
        const Vec3 a_w = 0.5 * (s.q * (acc_0 - ba) + q_next * (acc_1 - ba)) - kGravity;
        s.p += s.v * kDt + 0.5 * a_w * kDt * kDt;
        s.v += a_w * kDt;
        s.q = q_next;
        // preintegration with the generated step and Jacobian propagation
        Vec3 beta_next;
        Quat gamma_next;
        Mat15 F;
        Mat15x18 V;
        const Vec3 alpha_next = slamjac::ImuPreintegrationStep<double>(
            pre.alpha, pre.beta, pre.gamma, acc_0, gyr_0, acc_1, gyr_1, ba_lin, bg_lin, kDt,
            &beta_next, &gamma_next, &F, &V);
        slamjac::ImuPropagate<double>(F, V, Eigen::Matrix<double, 18, 1>::Zero(), &pre.J, nullptr);
        pre.alpha = alpha_next;
        pre.beta = beta_next;
        pre.gamma = gamma_next;
        pre.delta_t += kDt;
      }
      truth.push_back(s);
      imu.push_back(pre);
    }
    std::mt19937 rng(2318u);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int f = 0; f < kPoints; ++f) {
      // a fisheye's field: lateral and vertical up to ~1.3× the depth (≈ 60° off the axis)
      const double depth = 3.5 + 4.5 * u(rng);
      const Vec3 X_w(depth, depth * (-1.3 + 2.6 * u(rng)), depth * (-1.0 + 2.0 * u(rng)));
      Feature feature;
      feature.anchor = f % 2;
      for (int k = 0; k < kKeyframes; ++k) {
        const Vec3 X_c = q_bc.conjugate() * (truth[k].q.conjugate() * (X_w - truth[k].p) - p_bc);
        const Vec2 z = slamjac::ProjectEquidistant<double>(X_c, intrinsics, distortion);
        if (k == feature.anchor) {
          feature.u_anchor = z;
          feature.rho = 1.0 / X_c.z();
        } else {
          feature.seen.emplace_back(k, z);
        }
      }
      features.push_back(feature);
    }
  }
};

// --- cost functions ----------------------------------------------------------------------
class ImuCost final : public ceres::SizedCostFunction<15, 7, 9, 7, 9> {
 public:
  ImuCost(const Preintegration& pre, const Window& w) : pre_(pre), ba_lin_(w.ba_lin), bg_lin_(w.bg_lin) {}
  bool Evaluate(double const* const* x, double* residuals, double** jacobians) const override {
    const auto P = [](const double* b) { return Eigen::Map<const Vec3>(b); };
    const auto Q = [](const double* b) { return Eigen::Map<const Quat>(b + 3); };
    const double* sb_i = x[1];
    const double* sb_j = x[3];
    const bool want = jacobians != nullptr;
    Eigen::Matrix<double, 15, 6> J_pi, J_pj;
    Eigen::Matrix<double, 15, 9> J_si, J_sj;
    const auto& J = pre_.J;
    Eigen::Map<Eigen::Matrix<double, 15, 1>>{residuals} = kImuWeight * slamjac::ImuError<double>(
        P(x[0]), Q(x[0]), P(sb_i), P(sb_i + 3), P(sb_i + 6), P(x[2]), Q(x[2]), P(sb_j), P(sb_j + 3), P(sb_j + 6),
        pre_.alpha, pre_.beta, pre_.gamma, ba_lin_, bg_lin_, Mat3(J.block<3, 3>(0, 9)),
        Mat3(J.block<3, 3>(0, 12)), Mat3(J.block<3, 3>(6, 9)), Mat3(J.block<3, 3>(6, 12)),
        Mat3(J.block<3, 3>(3, 12)), pre_.delta_t, kGravity,
        want && jacobians[0] ? &J_pi : nullptr, want && jacobians[1] ? &J_si : nullptr,
        want && jacobians[2] ? &J_pj : nullptr, want && jacobians[3] ? &J_sj : nullptr);
    if (!want) return true;
    if (jacobians[0]) AmbientJacobian<15>(kImuWeight * J_pi, x[0], jacobians[0]);
    if (jacobians[1]) Eigen::Map<Eigen::Matrix<double, 15, 9, Eigen::RowMajor>>{jacobians[1]} = kImuWeight * J_si;
    if (jacobians[2]) AmbientJacobian<15>(kImuWeight * J_pj, x[2], jacobians[2]);
    if (jacobians[3]) Eigen::Map<Eigen::Matrix<double, 15, 9, Eigen::RowMajor>>{jacobians[3]} = kImuWeight * J_sj;
    return true;
  }

 private:
  Preintegration pre_;
  Vec3 ba_lin_, bg_lin_;
};

class ProjectionCost final : public ceres::SizedCostFunction<2, 7, 7, 7, 1> {
 public:
  ProjectionCost(const Vec2& u_i, const Vec2& u_j, const Window& w)
      : u_i_(u_i), u_j_(u_j), intrinsics_(w.intrinsics), distortion_(w.distortion) {}
  bool Evaluate(double const* const* x, double* residuals, double** jacobians) const override {
    const auto P = [](const double* b) { return Eigen::Map<const Vec3>(b); };
    const auto Q = [](const double* b) { return Eigen::Map<const Quat>(b + 3); };
    const bool want = jacobians != nullptr;
    Eigen::Matrix<double, 2, 6> J_i, J_j, J_ex;
    Eigen::Matrix<double, 2, 1> J_rho;
    Eigen::Map<Vec2>{residuals} = kVisualWeight * slamjac::VioProjectionErrorPixelEquidistant<double>(
        P(x[0]), Q(x[0]), P(x[1]), Q(x[1]), P(x[2]), Q(x[2]), x[3][0], u_i_, u_j_, intrinsics_, distortion_,
        want && jacobians[0] ? &J_i : nullptr, want && jacobians[1] ? &J_j : nullptr,
        want && jacobians[2] ? &J_ex : nullptr, want && jacobians[3] ? &J_rho : nullptr);
    if (!want) return true;
    if (jacobians[0]) AmbientJacobian<2>(kVisualWeight * J_i, x[0], jacobians[0]);
    if (jacobians[1]) AmbientJacobian<2>(kVisualWeight * J_j, x[1], jacobians[1]);
    if (jacobians[2]) AmbientJacobian<2>(kVisualWeight * J_ex, x[2], jacobians[2]);
    if (jacobians[3]) Eigen::Map<Vec2>{jacobians[3]} = kVisualWeight * J_rho;
    return true;
  }

 private:
  Vec2 u_i_, u_j_;
  Vec4 intrinsics_, distortion_;       // a calibrated camera: constants, no J requested
};

// --- errors against the truth ---------------------------------------------------------------
struct Errors {
  double position = 0, rotation = 0, velocity = 0, bias = 0, depth = 0;
  std::string Text() const {
    char line[200];
    std::snprintf(line, sizeof line, "position %.2e m, rotation %.2e rad, velocity %.2e m/s, bias %.2e, "
                  "inverse depth %.2e (relative)", position, rotation, velocity, bias, depth);
    return line;
  }
  double Max() const { return std::max({position, rotation, velocity, bias, depth}); }
};

using Block7 = std::array<double, 7>;
using Block9 = std::array<double, 9>;

Errors Compare(const Window& w, const std::vector<Block7>& poses, const std::vector<Block9>& sb,
               const std::vector<double>& rho) {
  Errors e;
  for (int k = 0; k < kKeyframes; ++k) {
    const State& t = w.truth[k];
    e.position = std::max(e.position, (Eigen::Map<const Vec3>(poses[k].data()) - t.p).norm());
    e.rotation = std::max(e.rotation, t.q.angularDistance(Eigen::Map<const Quat>(poses[k].data() + 3)));
    e.velocity = std::max(e.velocity, (Eigen::Map<const Vec3>(sb[k].data()) - t.v).norm());
    e.bias = std::max({e.bias, (Eigen::Map<const Vec3>(sb[k].data() + 3) - t.ba).norm(),
                       (Eigen::Map<const Vec3>(sb[k].data() + 6) - t.bg).norm()});
  }
  for (int f = 0; f < kPoints; ++f)
    e.depth = std::max(e.depth, std::abs(rho[f] / w.features[f].rho - 1.0));
  return e;
}

}  // namespace

int main() {
  const Window w;
  std::mt19937 rng(7u);
  std::normal_distribution<double> n(0.0, 1.0);
  const auto noise = [&](double sigma) { return Vec3(sigma * n(rng), sigma * n(rng), sigma * n(rng)); };

  std::vector<Block7> poses(kKeyframes);
  std::vector<Block9> sb(kKeyframes);
  std::vector<double> rho(kPoints);
  for (int k = 0; k < kKeyframes; ++k) {
    const State& t = w.truth[k];
    const bool fixed = k == 0;
    Eigen::Map<Vec3>(poses[k].data()) = t.p + (fixed ? Vec3::Zero() : noise(0.05));
    Eigen::Map<Quat>(poses[k].data() + 3) = fixed ? t.q : (t.q * QuatExp(noise(0.02))).normalized();
    Eigen::Map<Vec3>(sb[k].data()) = t.v + noise(0.05);
    Eigen::Map<Vec3>(sb[k].data() + 3) = t.ba + noise(0.02);
    Eigen::Map<Vec3>(sb[k].data() + 6) = t.bg + noise(0.005);
  }
  for (int f = 0; f < kPoints; ++f) rho[f] = w.features[f].rho * (1.0 + 0.1 * n(rng));
  Block7 extrinsic;
  Eigen::Map<Vec3>(extrinsic.data()) = w.p_bc;
  Eigen::Map<Quat>(extrinsic.data() + 3) = w.q_bc;
  const Errors start = Compare(w, poses, sb, rho);

  PoseManifold manifold;
  ceres::Problem::Options problem_options;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  for (int k = 0; k + 1 < kKeyframes; ++k)
    problem.AddResidualBlock(new ImuCost(w.imu[k], w), nullptr, poses[k].data(), sb[k].data(),
                             poses[k + 1].data(), sb[k + 1].data());
  int observations = 0;
  for (int f = 0; f < kPoints; ++f) {
    const auto& feature = w.features[f];
    for (const auto& [k, z] : feature.seen) {
      problem.AddResidualBlock(new ProjectionCost(feature.u_anchor, z, w), nullptr, poses[feature.anchor].data(),
                               poses[k].data(), extrinsic.data(), &rho[f]);
      ++observations;
    }
  }
  for (auto& pose : poses) problem.SetManifold(pose.data(), &manifold);
  problem.SetManifold(extrinsic.data(), &manifold);
  problem.SetParameterBlockConstant(poses[0].data());     // the gauge
  problem.SetParameterBlockConstant(extrinsic.data());    // a calibrated camera–IMU extrinsic

  ceres::Solver::Summary summary;
  ceres::Solver::Options options = SolverOptions(ceres::DENSE_QR);
  options.max_num_iterations = 200;     // the last steps polish rounding-level residuals
  ceres::Solve(options, &problem, &summary);
  const Errors end = Compare(w, poses, sb, rho);

  std::printf("VIO window: %d keyframes, IMU at %.0f Hz (%d steps), %d features, %d visual residuals\n",
              kKeyframes, kImuRate, (kKeyframes - 1) * kStepsPerKeyframe, kPoints, observations);
  std::printf("start error: %s\n", start.Text().c_str());
  std::printf("%s\n", Report("Ceres, generated ImuError + VioProjectionErrorPixelEquidistant", summary).c_str());
  std::printf("error against ground truth: %s\n", end.Text().c_str());

  Check check;
  check.Expect(start.position > 1e-2 && start.rotation > 1e-2 && start.depth > 1e-2, "the start is perturbed");
  check.Expect(summary.termination_type == ceres::CONVERGENCE, "converged");
  check.Expect(summary.final_cost < 1e-16, "final cost < 1e-16 (exact data: the minimum is 0)");
  check.Expect(end.Max() < 1e-7, "every pose, velocity, bias and depth at the ground truth (< 1e-7)");
  return check.failures == 0 ? 0 : 1;
}
