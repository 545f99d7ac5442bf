// Shared by the IMU bench programs (imu_bench.cpp, imu_step_bench.cpp).
#pragma once

#include <algorithm>
#include <cmath>
#include <string>

#include <Eigen/Core>

#include "bench_harness.h"

namespace bench_imu {

// The three functions of θ² an exact SO(3) Exp and its right Jacobian need, at φ with
// θ = |φ|, t2 = θ²:
//   c = cos(θ/2),  k = sin(θ/2)/θ   (the unit quaternion Exp(φ) = [c, k·φ])
//   b = (θ − sin θ)/θ³              (J_r(φ) = I − 2k²·[φ]× + b·[φ]×², as (1 − cos θ)/θ² = 2k²)
// Below θ = 0.1 (every IMU step and bias correction) four Taylor terms each, exact to
// < 1e-15 there and free of the cancellation in 1 − 2kc = θ²·b; above, the closed forms.
template <typename S>
void exp_terms(S t2, S* c, S* k, S* b) {
  if (t2 < S(1e-2)) {
    *c = S(1) + t2 * (S(-1.0 / 8) + t2 * (S(1.0 / 384) + t2 * S(-1.0 / 46080)));
    *k = S(0.5) + t2 * (S(-1.0 / 48) + t2 * (S(1.0 / 3840) + t2 * S(-1.0 / 645120)));
    *b = S(1.0 / 6) + t2 * (S(-1.0 / 120) + t2 * (S(1.0 / 5040) + t2 * S(-1.0 / 362880)));
  } else {
    const S t = std::sqrt(t2);
    *c = std::cos(S(0.5) * t);
    *k = std::sin(S(0.5) * t) / t;
    *b = (S(1) - S(2) * *k * *c) / t2;
  }
}

// a and b compared 3×3 block by 3×3 block, each block relative to its own largest entry
// (bench::close_block on the scaled block). The IMU matrices mix blocks of very different
// size — I next to ¼δt²·R ≈ 1e-6 in the step's V, R_iᵀ next to J^α_ba ≈ δt² in the error's
// J_speed_bias_i — and a comparison against the whole matrix's scale would let a wrong small
// block through. A mismatch is reported with the block's row and column offsets.
template <typename A, typename B>
bool close_by_blocks(const A& a, const B& b, const char* what, const char* name, long i, double* worst) {
  bool ok = true;
  for (int r = 0; r < a.rows(); r += 3) {
    for (int c = 0; c < a.cols(); c += 3) {
      const Eigen::Matrix3d x = a.template block<3, 3>(r, c).template cast<double>();
      const Eigen::Matrix3d y = b.template block<3, 3>(r, c).template cast<double>();
      const double s = std::max(x.cwiseAbs().maxCoeff(), y.cwiseAbs().maxCoeff());
      if (!(s > 0)) {
        if (s != 0) ok &= bench::close_block(x, y, what, i, worst);   // NaN: reported
        continue;                                                     // both exactly zero
      }
      const std::string label = std::string(what) + " " + name + " block at (" + std::to_string(r) + "," +
                                std::to_string(c) + ")";
      ok &= bench::close_block(Eigen::Matrix3d(x / s), Eigen::Matrix3d(y / s), label.c_str(), i, worst);
    }
  }
  return ok;
}

}  // namespace bench_imu
