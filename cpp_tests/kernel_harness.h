// Generic GoogleTest checks for a generated slamjac kernel, driven by a small
// "kernel descriptor" struct. A family's C++ test needs only descriptors (one per
// kernel) and one SLAMJAC_KERNEL_TYPED_TESTS(...) line; see test_reprojection.cpp.
//
// A descriptor K provides (the first six, from kernels.json, by deriving from the
// kernel's slamjac_test::traits::<Kernel> of kernel_traits/<family>.h):
//
//   static constexpr const char* kName;                 // short name for test names
//   template <typename S> using Inputs = std::tuple<...>;     // the kernel's inputs, in order
//   template <typename S> using Jacobians = std::tuple<Eigen::Matrix<S, M, N0>, ...>;
//                                                       // its Jacobian outputs, in order
//   static constexpr std::array<const char*, nJ> kJacobianNames;
//   static constexpr std::array<const char*, nIn> kInputNames;   // for failure messages
//   template <typename S, typename... P>
//   static Eigen::Matrix<S, M, 1> Call(const Inputs<S>&, P... jacobian_pointers);
//                                                       // calls the kernel; fewer pointers
//                                                       // than Jacobians → defaults (nullptr)
//   template <std::size_t I, typename D>
//   static Inputs<double> Retract(Inputs<double> x, const D& delta);
//                                                       // x ⊞ δ for Jacobian I, exactly as
//                                                       // the kernel's doc comment states
//   static Inputs<double> Sample(Sampler&, int i);      // a valid input; i = sample index
//   static Eigen::Matrix<double, M, 1> ReferenceResidual(const Inputs<double>&);
//                                                       // independent residual
//   static double ResidualScale(const Inputs<double>&); // magnitude of the terms the
//                                                       // residual is computed from
//
// Precision strategy. The FD reference is always computed in double. For the double
// instantiation this is the ordinary check. For float, the kernel is evaluated in float
// and its Jacobian compared against the FD of the DOUBLE instantiation at the same
// float-rounded inputs (so input rounding is not mistaken for kernel error). An FD taken
// in float would be limited by its own rounding, ε_f·|f|/h with |f| ≈ 1e3 px: even at
// the best step (h ≈ 0.03) its error is ~1e-4 of the Jacobian's scale, as large as the
// tolerance a float kernel needs. The double FD is accurate to ~1e-9, so the comparison
// measures the float kernel's own error only.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <functional>
#include <limits>
#include <sstream>
#include <string>
#include <tuple>
#include <type_traits>
#include <utility>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "manifold_fd.h"

namespace slamjac_test {

// ---------------------------------------------------------------------------
// Tolerances
// ---------------------------------------------------------------------------
//
// A Jacobian J (analytic, scalar S) is accepted against the FD reference F when, for
// every entry, |J_ij − F_ij| ≤ jacobian_rtol · max(1, max_kl |F_kl|). The scale is the
// whole matrix's, not the entry's: FD error (rounding ε·|f|/h and truncation
// h²/6·|f'''|) and kernel rounding are both absolute errors of the size of the largest
// terms, so an entry that happens to be near 0 must not get a near-0 tolerance.
//
// double: FD step h = 1e-5 on every tangent coordinate (all are O(1): radians, and
//   translations/points of size 1–10). Central-difference error = truncation
//   h²/6·|f'''| + rounding ≈ ε·|f|/h. For reprojection, |f|'s terms are ≲ 1e3 px, so
//   rounding ≈ 2.2e-16·1e3/1e-5 ≈ 2e-8; the Jacobian scale is ≥ fx/Z' ≥ 30 (and is
//   large, ~fx·|X|/Z', exactly where |f'''| is large), so both terms stay ≲ 1e-9 of the
//   scale. Measured over 1000 samples (worst normalised error for each step):
//     h = 1e-3: 8e-6    1e-4: 8e-8    1e-5: 8e-10    1e-6: 2e-9    1e-7: 2e-8
//   i.e. truncation-limited (∝ h²) down to 1e-5, rounding-limited (∝ 1/h) below.
//   Tolerance 1e-6: three orders above the worst observed 8e-10 (room for other
//   kernels' larger third derivatives and other compilers), yet any wrong entry above
//   1e-6 of the matrix scale fails — a flipped sign, a wrong term, even a 0.1% error in
//   one Taylor coefficient of the Rotvec kernel's series branch (tried: 127/1000 fail).
// float: the kernel's own rounding, ε_f ≈ 6e-8 amplified by the CSE'd expression;
//   measured worst 7e-7 normalised (the double-FD reference contributes ~1e-9).
//   Tolerance 1e-4 (≈ 140× margin): catches sign and term errors, not errors below
//   1e-4 of the scale — those are the double instantiation's job.
// Residual vs an independent computation, relative to ResidualScale (the size of the
//   terms, e.g. p, c and f·X'/Z', that the residual is a difference of): measured worst
//   1.1e-15 (double) and 4.5e-7 (float); tolerances 1e-12 and 2e-5.
template <typename S>
struct Precision;

template <>
struct Precision<double> {
  static constexpr const char* kName = "double";
  static constexpr double kJacobianRtol = 1e-6;
  static constexpr double kResidualRtol = 1e-12;
};

template <>
struct Precision<float> {
  static constexpr const char* kName = "float";
  static constexpr double kJacobianRtol = 1e-4;
  static constexpr double kResidualRtol = 2e-5;
};

// Per-kernel tolerances; specialise for a kernel that needs different ones (and say why).
template <class K, typename S>
struct KernelTolerance {
  static constexpr double kFdStep = 1e-5;  // FD is always taken in double
  static constexpr double kJacobianRtol = Precision<S>::kJacobianRtol;
  static constexpr double kResidualRtol = Precision<S>::kResidualRtol;
};

// Optional member of a KernelTolerance specialisation: `static constexpr bool kRichardson
// = true` takes the FD reference with one Richardson step (RichardsonCentralDifference in
// manifold_fd.h) instead of the plain central difference; absent, it is false.
template <class Tol, class = void>
struct UsesRichardson : std::false_type {};
template <class Tol>
struct UsesRichardson<Tol, std::void_t<decltype(Tol::kRichardson)>>
    : std::bool_constant<Tol::kRichardson> {};

// Optional descriptor member: `template <std::size_t I> static double
// JacobianScale(const Inputs<double>&)`, the size of the terms Jacobian I's entries are
// computed from when they can cancel to well below it (a dot product −∇I·∂p2/∂ρ of a
// one-row Jacobian, say). The FD check is then relative to max(1, max|J_fd|, that).
// Absent: 0 (the matrix's own scale, as before).
template <class K, std::size_t I, class In, class = void>
struct HasJacobianScale : std::false_type {};
template <class K, std::size_t I, class In>
struct HasJacobianScale<
    K, I, In, std::void_t<decltype(K::template JacobianScale<I>(std::declval<const In&>()))>>
    : std::true_type {};
template <class K, std::size_t I, class In>
double JacobianTermScale(const In& x) {
  if constexpr (HasJacobianScale<K, I, In>::value) {
    return K::template JacobianScale<I>(x);
  } else {
    static_cast<void>(x);
    return 0.0;
  }
}

// Seeded samples per check. The sanitizer build (cpp_tests/CMakeLists.txt) sets
// SLAMJAC_TEST_SAMPLES=200: it looks for memory errors and undefined behaviour on the first
// 200 of the same samples, at -O0 under ASan where each costs tens of times more; the
// accuracy checks over all 1000 are the Release build's.
#ifndef SLAMJAC_TEST_SAMPLES
#define SLAMJAC_TEST_SAMPLES 1000
#endif
constexpr int kDefaultSamples = SLAMJAC_TEST_SAMPLES;

// ---------------------------------------------------------------------------
// Tuple utilities
// ---------------------------------------------------------------------------

template <typename S, typename Derived>
Eigen::Matrix<S, Derived::RowsAtCompileTime, Derived::ColsAtCompileTime> CastTo(
    const Eigen::MatrixBase<Derived>& m) {
  return m.template cast<S>();
}
template <typename S, typename Q>
Eigen::Quaternion<S> CastTo(const Eigen::Quaternion<Q>& q) {
  return q.template cast<S>();
}
template <typename S>
S CastTo(double x) {
  return static_cast<S>(x);
}
template <typename S, typename... T>
auto CastTuple(const std::tuple<T...>& t) {
  return std::apply([](const auto&... x) { return std::make_tuple(CastTo<S>(x)...); }, t);
}

template <typename F, std::size_t... I>
void ForEachIndexImpl(F&& f, std::index_sequence<I...>) {
  (f(std::integral_constant<std::size_t, I>{}), ...);
}
template <std::size_t N, typename F>
void ForEachIndex(F&& f) {
  ForEachIndexImpl(std::forward<F>(f), std::make_index_sequence<N>{});
}

template <class K, typename S>
using JacobiansOf = typename K::template Jacobians<S>;
template <class K>
constexpr std::size_t kNumJacobians = std::tuple_size_v<JacobiansOf<K, double>>;

// Calls the kernel with a pointer to every Jacobian of J.
template <class K, typename S, typename In>
auto CallWithAll(const In& x, JacobiansOf<K, S>& J) {
  return std::apply([&](auto&... j) { return K::template Call<S>(x, &j...); }, J);
}

// Calls the kernel requesting Jacobian I only when bit I of mask is set.
template <class K, typename S, typename In, std::size_t... I>
auto CallWithMaskImpl(const In& x, JacobiansOf<K, S>& J, unsigned mask,
                      std::index_sequence<I...>) {
  return K::template Call<S>(
      x, ((mask >> I) & 1u ? &std::get<I>(J)
                           : static_cast<std::tuple_element_t<I, JacobiansOf<K, S>>*>(nullptr))...);
}
template <class K, typename S, typename In>
auto CallWithMask(const In& x, JacobiansOf<K, S>& J, unsigned mask) {
  return CallWithMaskImpl<K, S>(x, J, mask, std::make_index_sequence<kNumJacobians<K>>{});
}

// ---------------------------------------------------------------------------
// Printing (failure messages)
// ---------------------------------------------------------------------------

template <typename Derived>
void PrintValue(std::ostream& os, const Eigen::MatrixBase<Derived>& m) {
  os << "[";
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    if (r > 0) os << "; ";
    for (Eigen::Index c = 0; c < m.cols(); ++c) os << (c > 0 ? " " : "") << m(r, c);
  }
  os << "]";
}
template <typename Q>
void PrintValue(std::ostream& os, const Eigen::Quaternion<Q>& q) {
  os << "quat(w=" << q.w() << ", x=" << q.x() << ", y=" << q.y() << ", z=" << q.z() << ")";
}
inline void PrintValue(std::ostream& os, double x) { os << x; }

// The inputs, one a line, named by the descriptor (full precision, to reproduce).
template <class K, typename Tuple>
std::string Describe(const Tuple& t) {
  static_assert(std::tuple_size_v<Tuple> == K::kInputNames.size(), "kInputNames size");
  std::ostringstream os;
  os.precision(17);
  std::size_t k = 0;
  std::apply(
      [&](const auto&... x) {
        ((os << "\n    " << K::kInputNames[k++] << " = ", PrintValue(os, x)), ...);
      },
      t);
  return os.str();
}

inline std::string Fmt(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3g", x);
  return buf;
}

template <typename A, typename B>
std::string DescribeMatrices(const A& analytic, const B& reference) {
  std::ostringstream os;
  os.precision(10);
  os << "\n    kernel    = ";
  PrintValue(os, analytic);
  os << "\n    reference = ";
  PrintValue(os, reference);
  os << "\n    diff      = ";
  PrintValue(os, (analytic - reference).eval());
  return os.str();
}

// Running maximum of a normalised error, and failure bookkeeping.
struct ErrorStats {
  double worst = 0.0;
  int worst_sample = -1;
  int failures = 0;
  void Add(double normalised_error, int sample) {
    // NaN counts as worst.
    if (!(normalised_error <= worst)) {
      worst = std::isnan(normalised_error) ? std::numeric_limits<double>::infinity()
                                           : normalised_error;
      worst_sample = sample;
    }
  }
};

inline void PrintStats(const std::string& what, const ErrorStats& s, double tol, int n) {
  std::printf("[   stats  ] %s: worst normalised error %.3g (sample %d), tolerance %.3g, "
              "%d/%d samples over tolerance\n",
              what.c_str(), s.worst, s.worst_sample, tol, s.failures, n);
}

// ---------------------------------------------------------------------------
// The checks
// ---------------------------------------------------------------------------

// Every Jacobian of the kernel (instantiated in S) against central FD of the double
// kernel under the documented retraction, at `samples` random valid inputs.
template <class K, typename S>
void CheckJacobiansAgainstFiniteDifferences(int samples = kDefaultSamples) {
  using Tol = KernelTolerance<K, S>;
  constexpr std::size_t nJ = kNumJacobians<K>;
  Sampler sampler;
  std::array<ErrorStats, nJ> stats{};
  for (int i = 0; i < samples; ++i) {
    const auto x_d = K::Sample(sampler, i);
    const auto x_s = CastTuple<S>(x_d);
    const auto x_ref = CastTuple<double>(x_s);  // the exact inputs the S kernel sees
    JacobiansOf<K, S> J;  // NaN-filled: an entry the kernel does not write fails
    std::apply([](auto&... j) { ((j.setConstant(std::numeric_limits<S>::quiet_NaN())), ...); },
               J);
    CallWithAll<K, S>(x_s, J);
    ForEachIndex<nJ>([&](auto index) {
      constexpr std::size_t I = decltype(index)::value;
      using JType = std::tuple_element_t<I, JacobiansOf<K, double>>;
      constexpr int M = JType::RowsAtCompileTime;
      constexpr int N = JType::ColsAtCompileTime;
      const auto f = [&](const Eigen::Matrix<double, N, 1>& d) -> Eigen::Matrix<double, M, 1> {
        return K::template Call<double>(K::template Retract<I>(x_ref, d));
      };
      JType fd;
      if constexpr (UsesRichardson<Tol>::value) {
        fd = RichardsonCentralDifference<M, N>(f, Tol::kFdStep);
      } else {
        fd = CentralDifference<M, N>(f, Tol::kFdStep);
      }
      const JType analytic = std::get<I>(J).template cast<double>();
      const double scale =
          std::max({1.0, fd.cwiseAbs().maxCoeff(), JacobianTermScale<K, I>(x_ref)});
      // Eigen's maxCoeff skips NaN, so a non-finite (e.g. unwritten) entry is made +inf.
      const double err = analytic.allFinite()
                             ? (analytic - fd).cwiseAbs().maxCoeff() / scale
                             : std::numeric_limits<double>::infinity();
      stats[I].Add(err, i);
      if (!(err <= Tol::kJacobianRtol)) {
        if (stats[I].failures++ == 0) {
          ADD_FAILURE() << K::kName << "<" << Precision<S>::kName << "> "
                        << K::kJacobianNames[I] << " differs from central FD at sample " << i
                        << ": max |ΔJ| / max(1, max|J_fd|) = " << Fmt(err) << " > "
                        << Fmt(Tol::kJacobianRtol) << " (FD step " << Fmt(Tol::kFdStep)
                        << ", FD in double)" << Describe<K>(x_ref)
                        << DescribeMatrices(analytic, fd);
        }
      }
    });
  }
  for (std::size_t I = 0; I < nJ; ++I) {
    const std::string what = std::string(K::kName) + "<" + Precision<S>::kName + "> " +
                             K::kJacobianNames[I] + " vs central FD";
    PrintStats(what, stats[I], Tol::kJacobianRtol, samples);
    EXPECT_EQ(stats[I].failures, 0)
        << what << ": " << stats[I].failures << " of " << samples << " samples failed";
  }
}

// The residual against an independent computation (ReferenceResidual, in double, at the
// same rounded inputs).
template <class K, typename S>
void CheckResidualAgainstReference(int samples = kDefaultSamples) {
  using Tol = KernelTolerance<K, S>;
  Sampler sampler;
  ErrorStats stats;
  for (int i = 0; i < samples; ++i) {
    const auto x_s = CastTuple<S>(K::Sample(sampler, i));
    const auto x_ref = CastTuple<double>(x_s);
    const auto r = K::template Call<S>(x_s).template cast<double>().eval();
    const auto r_ref = K::ReferenceResidual(x_ref);
    const double scale = std::max(1.0, K::ResidualScale(x_ref));
    const double err = r.allFinite() ? (r - r_ref).cwiseAbs().maxCoeff() / scale
                                     : std::numeric_limits<double>::infinity();
    stats.Add(err, i);
    if (!(err <= Tol::kResidualRtol)) {
      if (stats.failures++ == 0) {
        ADD_FAILURE() << K::kName << "<" << Precision<S>::kName
                      << "> residual differs from the independent computation at sample " << i
                      << ": max |Δe| / scale = " << Fmt(err) << " > "
                      << Fmt(Tol::kResidualRtol) << " (scale " << Fmt(scale) << ")"
                      << Describe<K>(x_ref)
                      << DescribeMatrices(r, r_ref);
      }
    }
  }
  const std::string what =
      std::string(K::kName) + "<" + Precision<S>::kName + "> residual vs reference";
  PrintStats(what, stats, Tol::kResidualRtol, samples);
  EXPECT_EQ(stats.failures, 0) << what << ": " << stats.failures << " of " << samples
                               << " samples failed";
}

// For every subset of requested Jacobians (including none): the residual is bit-for-bit
// the one computed with all Jacobians requested, and every requested Jacobian is
// bit-for-bit the one computed with all requested. Requested outputs are pre-filled with
// NaN, so an entry the kernel forgets to write is caught too.
template <class K, typename S>
void CheckRequestedSubsetsAgree(int samples = kDefaultSamples) {
  constexpr std::size_t nJ = kNumJacobians<K>;
  static_assert(nJ < 16, "too many Jacobians for a subset mask");
  Sampler sampler;
  int failures = 0;
  for (int i = 0; i < samples && failures < 5; ++i) {
    const auto x_s = CastTuple<S>(K::Sample(sampler, i));
    JacobiansOf<K, S> J_all;
    const auto r_all = CallWithAll<K, S>(x_s, J_all).eval();
    for (unsigned mask = 0; mask < (1u << nJ); ++mask) {
      JacobiansOf<K, S> J;
      std::apply([](auto&... j) { ((j.setConstant(std::numeric_limits<S>::quiet_NaN())), ...); },
                 J);
      const auto r = CallWithMask<K, S>(x_s, J, mask).eval();
      if (!(r.array() == r_all.array()).all()) {
        ++failures;
        ADD_FAILURE() << K::kName << "<" << Precision<S>::kName << "> residual with Jacobian mask "
                      << mask << " differs from the residual with all Jacobians, sample " << i
                      << Describe<K>(x_s) << DescribeMatrices(r, r_all);
      }
      ForEachIndex<nJ>([&](auto index) {
        constexpr std::size_t I = decltype(index)::value;
        if (((mask >> I) & 1u) == 0) return;
        const auto& a = std::get<I>(J);
        const auto& b = std::get<I>(J_all);
        if (!(a.array() == b.array()).all()) {
          ++failures;
          ADD_FAILURE() << K::kName << "<" << Precision<S>::kName << "> "
                        << K::kJacobianNames[I] << " with Jacobian mask " << mask
                        << " differs from it with all Jacobians requested (NaN = entry not "
                           "written), sample "
                        << i << Describe<K>(x_s) << DescribeMatrices(a, b);
        }
      });
    }
  }
}

// ---------------------------------------------------------------------------
// Fused linearizations (docs/linearization.md)
// ---------------------------------------------------------------------------
//
// A kernel with linearizations (its traits have kLinearizationForms, kernel_traits.py) is
// checked, for every weight form, in S against the contract evaluated in double from the
// kernel's own e and J (K::Call at the same S-rounded inputs): r_w = W·e, cost = ½‖W·e‖²,
// H = (WJ)ᵀ(WJ) (both triangles, from the blocks and their transposes), g = (WJ)ᵀ(W·e).
// An entry passes when |got − ref| ≤ rtol·scale + floor, scale the same products over
// |W|, |e| and |J| (the size its rounding scales with); rtol 1e-12 in double and the same
// number of ulps (≈ 4500) in float. In float, e and J carry the kernel's own rounding,
// relative to the terms they are computed from (poses, pixels) rather than to |e| and
// |J|: floor is 8× the largest error the kernel's float e and J give through an exact
// product, per output; and, in both, rtol times the output's largest term. Also: each
// diagonal block H_a_a exactly symmetric; no output entry left unwritten (NaN-filled); the
// sqrt_info form reads no entry below W's diagonal (NaN there); and, in double, g equal to
// the central difference (one Richardson step, the kernel's FD step) of the cost through
// each Jacobian's retraction (K::Retract), within GradientTolerance (relative to the terms
// g is made of), at the descriptor's GradientInputs if it has them, and with max|g| above
// 1e3× that tolerance in most samples (else the check says nothing: a zero residual);
// and, at the first two samples, the bad weights of CheckBadWeights (w < 0, NaN, 0).
template <class K, class = void>
struct HasLinearizations : std::false_type {};
template <class K>
struct HasLinearizations<K, std::void_t<decltype(K::kLinearizationForms)>> : std::true_type {};

constexpr int kLinearizationSamples = 16;

// Only the calls into kernel K (K::Call, K::Linearize, K::Assemble, K::Retract) are
// templates below; the reference products, scales, tolerances, comparisons and failure
// messages are functions on dynamic-size double matrices, compiled once per test file
// rather than once per (kernel, scalar).

// The outputs of a linearization in double, H full: r (m), cost, H (n × n), g (n).
struct LinearizationValues {
  Eigen::VectorXd r;
  double cost = 0.0;
  Eigen::MatrixXd H;
  Eigen::VectorXd g;
};

// Records a failed linearization check (CheckLinearizations reports the first few).
using LinearizationFail = std::function<void(const std::string&)>;

// Full precision: the values a linearization check compares differ in few digits.
inline std::string FmtFull(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

// The contract from e (m), J (m × n) and the weight matrix Wm (m × m) (first), and its
// entries' scale, the same products over |Wm|, |e| and |J| (second).
inline std::pair<LinearizationValues, LinearizationValues> LinearizationReference(
    const Eigen::VectorXd& e, const Eigen::MatrixXd& J, const Eigen::MatrixXd& Wm) {
  LinearizationValues v, a;
  const Eigen::MatrixXd WJ = Wm * J, aWJ = Wm.cwiseAbs() * J.cwiseAbs();
  v.r = Wm * e;
  a.r = Wm.cwiseAbs() * e.cwiseAbs();
  v.cost = 0.5 * v.r.squaredNorm();
  a.cost = 0.5 * a.r.squaredNorm();
  v.H = WJ.transpose() * WJ;
  a.H = aWJ.transpose() * aWJ;
  v.g = WJ.transpose() * v.r;
  a.g = aWJ.transpose() * a.r;
  return {v, a};
}

// e and J (the Jacobians side by side), in double, of kernel K in S at x.
template <class K, typename S, typename In>
std::pair<Eigen::VectorXd, Eigen::MatrixXd> KernelResidualAndJacobian(const In& x) {
  JacobiansOf<K, S> Js;
  const Eigen::VectorXd e = CallWithAll<K, S>(x, Js).template cast<double>();
  Eigen::MatrixXd J(K::kResidualRows, K::kTangentSize);
  Eigen::Index col = 0;
  ForEachIndex<kNumJacobians<K>>([&](auto index) {
    const auto& j = std::get<decltype(index)::value>(Js);
    J.middleCols(col, j.cols()) = j.template cast<double>();
    col += j.cols();
  });
  return {e, J};
}

// The linearization of form `form` of K in S at x, in double.
template <class K, typename S, typename In>
LinearizationValues Linearized(std::size_t form, const In& x, S w,
                               const Eigen::Matrix<S, K::kResidualRows, K::kResidualRows>& W,
                               bool* symmetric = nullptr) {
  typename K::template Blocks<S> b;
  std::apply([](auto&... o) { ((o.setConstant(std::numeric_limits<S>::quiet_NaN())), ...); }, b);
  Eigen::Matrix<double, K::kTangentSize, K::kTangentSize> H;
  Eigen::Matrix<double, K::kTangentSize, 1> g;
  LinearizationValues v;
  v.r = K::template Linearize<S>(form, x, w, W, &b).template cast<double>();
  v.cost = double(std::get<0>(b)(0));
  K::Assemble(b, &H, &g);
  v.H = H;
  v.g = g;
  if (symmetric != nullptr) *symmetric = K::DiagonalBlocksSymmetric(b);
  return v;
}

// Optional descriptor member: `static Inputs<double> GradientInputs(const Inputs<double>&
// x, const Eigen::Matrix<double, M, M>& info, Sampler&)`, inputs near x at which the
// linearization's g is the exact gradient of the cost for information WᵀW = info at a
// non-zero residual, for a kernel the sampler puts at e = 0 (the approximate relative-pose
// kernels, whose Jacobians are exact only there). Absent: x.
template <class K, class = void>
struct HasGradientInputs : std::false_type {};
template <class K>
struct HasGradientInputs<K, std::void_t<decltype(&K::GradientInputs)>> : std::true_type {};

template <class K, typename In, typename Info>
In GradientInputsOf(const In& x, const Info& info, Sampler& s) {
  if constexpr (HasGradientInputs<K>::value) {
    return K::GradientInputs(x, info, s);
  } else {
    static_cast<void>(info);
    static_cast<void>(s);
    return x;
  }
}

// Tolerance of |g_c − D_c|, D the Richardson central difference (4·C(h/2) − C(h))/3 of
// the cost at step h (the kernel's FD step), per entry c; e, J, W in double at the
// inputs, S_e the size of the terms e is computed from (the descriptor's ResidualScale),
// truncation_c = |C(h) − C(h/2)|:
//   8·ε·δ/h + truncation_c + 1e-9·(|WJ|ᵀ|We|)_c + 8·ε·S_e·(|WJ|ᵀ|W|·1)_c.
// * Rounding of the difference: the cost ½‖We‖² carries e's rounding ε·S_e through W·e,
//   δ = cost + Σ_k |We|_k·(|W|·1)_k·S_e, and D divides differences of costs by h (×3 at
//   most through the extrapolation; ×8 as the NumPy check, derive/verify/fd.py).
// * Truncation: |C(h) − C(h/2)| ≈ ¾·h²/6·|cost‴| bounds D's remaining O(h⁴) error where
//   the Taylor series converges.
// * 1e-9 of the terms g_c is a sum of (|WJ|ᵀ|We|): what the h⁴ remainder leaves where
//   the estimate above is loose, and far below a wrong term (a wrong entry of J off by 1e-4
//   of itself moves g_c by ~1e-4 of those terms).
// * g's own rounding from that of e (all there is at e ≈ 0): ε·S_e·(|WJ|ᵀ|W|·1)_c, ×8.
// No term is relative to |g| or to 1: a g much smaller than 1 is checked as closely.
inline Eigen::VectorXd GradientTolerance(const Eigen::VectorXd& e, const Eigen::MatrixXd& J,
                                         const Eigen::MatrixXd& W, double cost,
                                         double residual_scale, double h,
                                         const Eigen::VectorXd& truncation) {
  constexpr double eps = std::numeric_limits<double>::epsilon();
  const Eigen::VectorXd aWe = (W * e).cwiseAbs(), aW1 = W.cwiseAbs().rowwise().sum();
  const Eigen::MatrixXd aWJ = (W * J).cwiseAbs();
  const Eigen::VectorXd terms = aWJ.transpose() * aWe, w_terms = aWJ.transpose() * aW1;
  const double delta = cost + aWe.dot(aW1) * residual_scale;
  return (8.0 * eps * delta / h + truncation.array() + 1e-9 * terms.array() +
          8.0 * eps * residual_scale * w_terms.array())
      .matrix();
}

// Entries [col, col + n) of D (Richardson central difference of the scalar function
// cost of an n-vector, steps h and h/2) and of truncation (|C(h) − C(h/2)|), as above.
inline void RichardsonCostDifference(const std::function<double(const Eigen::VectorXd&)>& cost,
                                     Eigen::Index n, double h, Eigen::Index col,
                                     Eigen::VectorXd* fd, Eigen::VectorXd* truncation) {
  const auto f = [&](const Eigen::VectorXd& d) { return Eigen::Matrix<double, 1, 1>(cost(d)); };
  const Eigen::RowVectorXd c_h = CentralDifference<1, Eigen::Dynamic>(f, h, n);
  const Eigen::RowVectorXd c_h2 = CentralDifference<1, Eigen::Dynamic>(f, h / 2, n);
  fd->segment(col, n) = ((4.0 * c_h2 - c_h) / 3.0).transpose();
  truncation->segment(col, n) = (c_h - c_h2).cwiseAbs().transpose();
}

// The linearization's outputs r_w, cost, H, g as one vector.
inline Eigen::VectorXd Flat(const LinearizationValues& v) {
  Eigen::VectorXd f(v.r.size() + 1 + v.H.size() + v.g.size());
  f << v.r, v.cost, Eigen::Map<const Eigen::VectorXd>(v.H.data(), v.H.size()), v.g;
  return f;
}

// A random weight matrix for CheckLinearizations: W upper triangular (m × m) with
// WᵀW = AᵀA + I, A's entries standard normal from `weights` (row by row).
inline Eigen::MatrixXd RandomSqrtInformation(Sampler& weights, int m) {
  Eigen::MatrixXd A(m, m);
  for (int r = 0; r < m; ++r)
    for (int c = 0; c < m; ++c) A(r, c) = weights.Normal();
  const Eigen::MatrixXd info = A.transpose() * A + Eigen::MatrixXd::Identity(m, m);
  return info.llt().matrixL().transpose();
}

// The weight matrix of form `name`, in double: U (sqrt_info), √w·I (scalar), else I.
inline Eigen::MatrixXd WeightMatrixOf(const std::string& name, const Eigen::MatrixXd& U, double w) {
  const Eigen::Index m = U.rows();
  if (name == "sqrt_info") return U;
  if (name == "scalar") return std::sqrt(w) * Eigen::MatrixXd::Identity(m, m);
  return Eigen::MatrixXd::Identity(m, m);
}

// Each output's floor: rtol times its largest term (scale).
struct LinearizationFloors {
  double r = 0, cost = 0, H = 0, g = 0;
};
inline LinearizationFloors FloorsOf(const LinearizationValues& scale, double rtol) {
  return {rtol * scale.r.maxCoeff(), 0.0, rtol * scale.H.maxCoeff(), rtol * scale.g.maxCoeff()};
}
// Float: plus 8× the difference the kernel's own float e and J (`through`, their exact
// product) make from the reference, per output.
inline void AddThroughFloors(const LinearizationValues& through, const LinearizationValues& ref,
                             LinearizationFloors* f) {
  f->r += 8 * (through.r - ref.r).cwiseAbs().maxCoeff();
  f->cost += 8 * std::abs(through.cost - ref.cost);
  f->H += 8 * (through.H - ref.H).cwiseAbs().maxCoeff();
  f->g += 8 * (through.g - ref.g).cwiseAbs().maxCoeff();
}

// Every entry of got against ref: |got − ref| ≤ rtol·scale + floor.
inline void CompareLinearization(const LinearizationValues& got, const LinearizationValues& ref,
                                 const LinearizationValues& scale, double rtol,
                                 const LinearizationFloors& floor, const std::string& what,
                                 const LinearizationFail& fail) {
  const Eigen::Index M = ref.r.size(), N = ref.g.size();
  for (Eigen::Index r = 0; r < M; ++r)
    if (!(std::abs(got.r(r) - ref.r(r)) <= rtol * scale.r(r) + floor.r))
      fail(what + "r_w(" + std::to_string(r) + ") = " + FmtFull(got.r(r)) + ", expected " +
           FmtFull(ref.r(r)));
  if (!(std::abs(got.cost - ref.cost) <= rtol * scale.cost + floor.cost))
    fail(what + "cost = " + FmtFull(got.cost) + ", expected " + FmtFull(ref.cost));
  for (Eigen::Index r = 0; r < N; ++r) {
    if (!(std::abs(got.g(r) - ref.g(r)) <= rtol * scale.g(r) + floor.g))
      fail(what + "g(" + std::to_string(r) + ") = " + FmtFull(got.g(r)) + ", expected " +
           FmtFull(ref.g(r)));
    for (Eigen::Index c = 0; c < N; ++c)
      if (!(std::abs(got.H(r, c) - ref.H(r, c)) <= rtol * scale.H(r, c) + floor.H))
        fail(what + "H(" + std::to_string(r) + ", " + std::to_string(c) + ") = " +
             FmtFull(got.H(r, c)) + ", expected " + FmtFull(ref.H(r, c)));
  }
}

// g against D (RichardsonCostDifference) within tol (GradientTolerance); counts in
// *telling whether max|g| is above 1e3× the tolerance (else the check says little).
inline void CompareGradient(const Eigen::VectorXd& g, const Eigen::VectorXd& fd,
                            const Eigen::VectorXd& tol, const std::string& what,
                            const LinearizationFail& fail, int* telling) {
  for (Eigen::Index c = 0; c < g.size(); ++c)
    if (!(std::abs(g(c) - fd(c)) <= tol(c)))
      fail(what + "g(" + std::to_string(c) + ") = " + FmtFull(g(c)) +
           ", the cost's central difference (Richardson) through the retraction " +
           FmtFull(fd(c)) + " (tolerance " + FmtFull(tol(c)) + ")");
  *telling += g.cwiseAbs().maxCoeff() > 1e3 * tol.maxCoeff();
}

// Bad weights, as docs/linearization.md and the NumPy tests (test_linearization.py) state
// them: scalar w = −1 or NaN (outside the contract) make NaN every entry that is non-zero
// at w = 1 (a structural zero of H may stay 0), w = 0 every entry 0; sqrt_info with NaN
// in W's first row makes (W·e)_0 and the cost NaN and leaves (W·e)_k, k > 0, finite (W
// upper: row k reads columns j ≥ k). `one`, `bad_v`, `zero`: Flat outputs at w = 1, bad,
// 0; `nan_row`: the outputs with NaN in W(0, m−1).
inline void CheckScalarBadWeight(const Eigen::VectorXd& one, const Eigen::VectorXd& v, double bad,
                                 const LinearizationFail& fail, const std::string& what) {
  for (Eigen::Index k = 0; k < v.size(); ++k)
    if (one(k) != 0 ? !std::isnan(v(k)) : !(v(k) == 0 || std::isnan(v(k))))
      fail(what + "weight " + std::to_string(bad) + ": output entry " + std::to_string(k) + " = " +
           std::to_string(v(k)) + " (NaN expected where w = 1 gives non-zero)");
}
inline void CheckZeroWeight(const Eigen::VectorXd& zero, const LinearizationFail& fail,
                            const std::string& what) {
  if (!(zero.array() == 0).all()) fail(what + "weight 0: an output entry is not 0");
}
inline void CheckSqrtInfoNaNRow(const LinearizationValues& nan_row, const LinearizationFail& fail,
                                const std::string& what) {
  bool ok = std::isnan(nan_row.r(0)) && std::isnan(nan_row.cost);
  for (Eigen::Index k = 1; k < nan_row.r.size(); ++k) ok = ok && std::isfinite(nan_row.r(k));
  if (!ok) fail(what + "NaN in W(0, m-1): r_w(0) and cost must be NaN, r_w(k > 0) finite");
}

template <class K, typename S, typename In>
void CheckBadWeights(std::size_t form, const std::string& name, const In& x,
                     const Eigen::Matrix<S, K::kResidualRows, K::kResidualRows>& W,
                     const LinearizationFail& fail, const std::string& what) {
  constexpr int M = K::kResidualRows;
  const S nan = std::numeric_limits<S>::quiet_NaN();
  if (name == "scalar") {
    const Eigen::VectorXd one = Flat(Linearized<K, S>(form, x, S(1), W));
    for (const S bad : {S(-1), nan})
      CheckScalarBadWeight(one, Flat(Linearized<K, S>(form, x, bad, W)), double(bad), fail, what);
    CheckZeroWeight(Flat(Linearized<K, S>(form, x, S(0), W)), fail, what);
  } else if (name == "sqrt_info") {
    Eigen::Matrix<S, M, M> bad = W;
    bad(0, M - 1) = nan;
    CheckSqrtInfoNaNRow(Linearized<K, S>(form, x, S(1), bad), fail, what);
  }
}

// The final expectations of CheckLinearizations for kernel `name` in `precision`.
inline void ExpectLinearizationChecks(const char* name, const char* precision, bool is_float,
                                      int failures, int telling, int gradient_checks) {
  if (!is_float) {
    EXPECT_GT(2 * telling, gradient_checks)
        << name << ": the g check says nothing in " << gradient_checks - telling << " of "
        << gradient_checks
        << " samples (max|g| <= 1e3 x its tolerance: a zero residual? give the descriptor "
           "GradientInputs)";
  }
  EXPECT_EQ(failures, 0) << name << "<" << precision << ">: " << failures
                         << " linearization checks failed (the first 5 reported)";
}

template <class K, typename S>
void CheckLinearizations(int samples = kLinearizationSamples) {
  constexpr int M = K::kResidualRows;
  constexpr bool kFloat = std::is_same<S, float>::value;
  constexpr double rtol = 1e-12 / std::numeric_limits<double>::epsilon() *
                          double(std::numeric_limits<S>::epsilon());
  Sampler sampler;                  // the inputs of the other checks
  Sampler weights(2424u);
  Sampler gradient_sampler(2425u);
  int failures = 0, telling = 0, gradient_checks = 0;
  const LinearizationFail fail = [&](const std::string& what) {
    if (failures++ < 5) ADD_FAILURE() << what;
  };
  for (int i = 0; i < samples; ++i) {
    const auto x_s = CastTuple<S>(K::Sample(sampler, i));
    const auto x_ref = CastTuple<double>(x_s);       // the exact inputs the S kernel sees
    const auto [e, J] = KernelResidualAndJacobian<K, double>(x_ref);
    for (std::size_t form = 0; form < K::kLinearizationForms.size(); ++form) {
      const std::string name = K::kLinearizationForms[form];
      // w ∈ [0.05, 4]; W upper triangular with WᵀW = AᵀA + I (A normal), NaN below
      const S w = S(weights.Uniform(0.05, 4.0));
      Eigen::Matrix<S, M, M> W = RandomSqrtInformation(weights, M).template cast<S>();
      const Eigen::MatrixXd U = W.template cast<double>().template triangularView<Eigen::Upper>();
      for (int r = 0; r < M; ++r)
        for (int c = 0; c < r; ++c) W(r, c) = std::numeric_limits<S>::quiet_NaN();
      const Eigen::MatrixXd Wm = WeightMatrixOf(name, U, double(w));
      const auto [ref, scale] = LinearizationReference(e, J, Wm);
      bool symmetric = false;
      const LinearizationValues got = Linearized<K, S>(form, x_s, w, W, &symmetric);
      // rtol of each output's largest term: an entry whose J entries cancel to far below
      // their own terms carries their rounding (the kernel's J and the fused one's differ)
      LinearizationFloors floor = FloorsOf(scale, rtol);
      if constexpr (kFloat) {
        const auto [ef, Jf] = KernelResidualAndJacobian<K, S>(x_s);
        AddThroughFloors(LinearizationReference(ef, Jf, Wm).first, ref, &floor);
      }
      const std::string what = std::string(K::kName) + " linearization " + name + "<" +
                               Precision<S>::kName + ">, sample " + std::to_string(i) + ": ";
      CompareLinearization(got, ref, scale, rtol, floor, what, fail);
      if (!symmetric) fail(what + "a diagonal block H_a_a is not exactly symmetric");
      if (i < 2) CheckBadWeights<K, S>(form, name, x_s, W, fail, what);
      if constexpr (!kFloat) {
        // g against the FD of the cost (GradientTolerance), at the descriptor's
        // GradientInputs (a non-zero residual where the sampler's is zero) if it has them
        using Tol = KernelTolerance<K, double>;
        const Eigen::Matrix<double, M, M> info = Eigen::MatrixXd(Wm.transpose() * Wm);
        const auto x_g = GradientInputsOf<K>(x_ref, info, gradient_sampler);
        const auto [e_g, J_g] = KernelResidualAndJacobian<K, double>(x_g);
        const LinearizationValues got_g = Linearized<K, double>(form, x_g, w, W);
        Eigen::VectorXd fd(K::kTangentSize), truncation(K::kTangentSize);
        Eigen::Index col = 0;
        ForEachIndex<kNumJacobians<K>>([&](auto index) {
          constexpr std::size_t I = decltype(index)::value;
          constexpr int NI = std::tuple_element_t<I, JacobiansOf<K, double>>::ColsAtCompileTime;
          const auto cost = [&](const Eigen::VectorXd& d) {
            const Eigen::Matrix<double, NI, 1> delta = d;
            return Linearized<K, double>(form, K::template Retract<I>(x_g, delta), w, W).cost;
          };
          RichardsonCostDifference(cost, NI, Tol::kFdStep, col, &fd, &truncation);
          col += NI;
        });
        CompareGradient(got_g.g, fd,
                        GradientTolerance(e_g, J_g, Wm, got_g.cost, K::ResidualScale(x_g),
                                          Tol::kFdStep, truncation),
                        what, fail, &telling);
        ++gradient_checks;
      }
    }
  }
  ExpectLinearizationChecks(K::kName, Precision<S>::kName, kFloat, failures, telling,
                            gradient_checks);
}

// The check for a kernel with linearizations; skipped (visibly) for one without.
template <class K, typename S>
void CheckLinearizationsIfAny() {
  if constexpr (HasLinearizations<K>::value) {
    CheckLinearizations<K, S>();
  } else {
    GTEST_SKIP() << K::kName << " has no linearizations (not an error term, docs/linearization.md)";
  }
}

}  // namespace slamjac_test

// A typed-test case: kernel descriptor K instantiated with scalar S. Declare cases with
// SLAMJAC_KERNEL_CASE at global scope so that gtest prints a short TypeParam and
// gtest_discover_tests names the ctest tests "<Suite>.<Test><<Case>>", e.g.
// "Reprojection.JacobiansMatchCentralFiniteDifferences<Rotvec_float>". (A gtest name
// generator would give nicer gtest names, but CMake's discovery cannot parse those.)
namespace slamjac_test {
template <class K, typename S>
struct KernelCase {
  using Kernel = K;
  using Scalar = S;
};
}  // namespace slamjac_test

#define SLAMJAC_KERNEL_CASE(Name, Kernel, Scalar) \
  struct Name : ::slamjac_test::KernelCase<Kernel, Scalar> {}

// The linearization check of every case (CheckLinearizationsIfAny). It instantiates every
// fused linearization in float and double, which is most of a family test's compile time;
// -DSLAMJAC_NO_CPP_LINEARIZATION_TESTS leaves it out (py_tests/test_linearization.py still
// checks every linearization in NumPy).
#ifdef SLAMJAC_NO_CPP_LINEARIZATION_TESTS
#define SLAMJAC_LINEARIZATION_TYPED_TEST(Suite)
#else
#define SLAMJAC_LINEARIZATION_TYPED_TEST(Suite)                                             \
  TYPED_TEST(Suite, LinearizationsMatchTheKernelsJacobians) {                              \
    ::slamjac_test::CheckLinearizationsIfAny<typename TypeParam::Kernel,                  \
                                             typename TypeParam::Scalar>();               \
  }
#endif

// Defines a typed test suite `Suite` over `CaseTypes` (a ::testing::Types of
// SLAMJAC_KERNEL_CASE types) with the standard checks.
#define SLAMJAC_KERNEL_TYPED_TESTS(Suite, CaseTypes)                                          \
  template <typename T>                                                                      \
  class Suite : public ::testing::Test {};                                                   \
  TYPED_TEST_SUITE(Suite, CaseTypes);                                                      \
  TYPED_TEST(Suite, JacobiansMatchCentralFiniteDifferences) {                                \
    ::slamjac_test::CheckJacobiansAgainstFiniteDifferences<typename TypeParam::Kernel,       \
                                                           typename TypeParam::Scalar>();    \
  }                                                                                          \
  TYPED_TEST(Suite, ResidualMatchesIndependentComputation) {                                 \
    ::slamjac_test::CheckResidualAgainstReference<typename TypeParam::Kernel,                \
                                                  typename TypeParam::Scalar>();             \
  }                                                                                          \
  TYPED_TEST(Suite, RequestedJacobianSubsetsAgree) {                                         \
    ::slamjac_test::CheckRequestedSubsetsAgree<typename TypeParam::Kernel,                   \
                                               typename TypeParam::Scalar>();                \
  }                                                                                          \
  SLAMJAC_LINEARIZATION_TYPED_TEST(Suite)                                                    \
  static_assert(true, "require a semicolon")

// ---------------------------------------------------------------------------
// Extra value outputs (kernels.json "role": "value")
// ---------------------------------------------------------------------------
// Some kernels return, through optional pointers, values computed alongside the residual
// (PluckerToOrthonormal's w). A descriptor with value outputs adds:
//
//   template <typename S> using Values = std::tuple<Eigen::Matrix<S, r, c>, ...>;
//   static constexpr std::array<const char*, nV> kValueNames;
//   template <typename S, typename... P>
//   static <residual type> CallValues(const Inputs<S>&, P... value_pointers);
//                                             // the kernel with these value pointers (in
//                                             // order) and no Jacobians
//   static Values<double> ReferenceValues(const Inputs<double>&);   // independent values
//
// CheckValueOutputs<K, S> then checks, for every subset of requested values: the residual
// is bit-for-bit the one with no value requested (K::Call), a requested value bit-for-bit
// the one with all requested (NaN-prefilled, so an unwritten entry fails); and with all
// requested, each value against ReferenceValues relative to max(1, ResidualScale) with
// the residual's tolerance (values are computed like the residual, from the same terms).
namespace slamjac_test {

template <class K, typename S>
using ValuesOf = typename K::template Values<S>;
template <class K>
constexpr std::size_t kNumValues = std::tuple_size_v<ValuesOf<K, double>>;

template <class K, typename S, typename In, std::size_t... I>
auto CallValuesWithMaskImpl(const In& x, ValuesOf<K, S>& v, unsigned mask,
                            std::index_sequence<I...>) {
  return K::template CallValues<S>(
      x, ((mask >> I) & 1u ? &std::get<I>(v)
                           : static_cast<std::tuple_element_t<I, ValuesOf<K, S>>*>(nullptr))...);
}

template <class K, typename S>
void CheckValueOutputs(int samples = kDefaultSamples) {
  using Tol = KernelTolerance<K, S>;
  constexpr std::size_t nV = kNumValues<K>;
  static_assert(nV > 0 && nV < 16, "CheckValueOutputs needs 1 to 15 value outputs");
  constexpr unsigned kAll = (1u << nV) - 1u;
  Sampler sampler;
  std::array<ErrorStats, nV> stats{};
  int failures = 0;
  for (int i = 0; i < samples && failures < 5; ++i) {
    const auto x_s = CastTuple<S>(K::Sample(sampler, i));
    const auto x_ref = CastTuple<double>(x_s);
    const auto r_none = K::template Call<S>(x_s).eval();
    ValuesOf<K, S> v_all;
    static_cast<void>(
        CallValuesWithMaskImpl<K, S>(x_s, v_all, kAll, std::make_index_sequence<nV>{}));
    for (unsigned mask = 0; mask <= kAll; ++mask) {
      ValuesOf<K, S> v;
      std::apply([](auto&... x) { ((x.setConstant(std::numeric_limits<S>::quiet_NaN())), ...); },
                 v);
      const auto r = CallValuesWithMaskImpl<K, S>(x_s, v, mask, std::make_index_sequence<nV>{})
                         .eval();
      if (!(r.array() == r_none.array()).all()) {
        ++failures;
        ADD_FAILURE() << K::kName << "<" << Precision<S>::kName << "> residual with value mask "
                      << mask << " differs from the residual with no value requested, sample "
                      << i << Describe<K>(x_s) << DescribeMatrices(r, r_none);
      }
      ForEachIndex<nV>([&](auto index) {
        constexpr std::size_t I = decltype(index)::value;
        if (((mask >> I) & 1u) == 0) return;
        if (!(std::get<I>(v).array() == std::get<I>(v_all).array()).all()) {
          ++failures;
          ADD_FAILURE() << K::kName << "<" << Precision<S>::kName << "> " << K::kValueNames[I]
                        << " with value mask " << mask
                        << " differs from it with all values requested (NaN = entry not "
                           "written), sample "
                        << i << Describe<K>(x_s) << DescribeMatrices(std::get<I>(v), std::get<I>(v_all));
        }
      });
    }
    const auto ref = K::ReferenceValues(x_ref);
    const double scale = std::max(1.0, K::ResidualScale(x_ref));
    ForEachIndex<nV>([&](auto index) {
      constexpr std::size_t I = decltype(index)::value;
      const auto got = std::get<I>(v_all).template cast<double>().eval();
      const double err = got.allFinite() ? (got - std::get<I>(ref)).cwiseAbs().maxCoeff() / scale
                                         : std::numeric_limits<double>::infinity();
      stats[I].Add(err, i);
      if (!(err <= Tol::kResidualRtol) && ++failures > 0 && stats[I].failures++ == 0) {
        ADD_FAILURE() << K::kName << "<" << Precision<S>::kName << "> " << K::kValueNames[I]
                      << " differs from the independent computation at sample " << i << ": "
                      << Fmt(err) << " > " << Fmt(Tol::kResidualRtol) << Describe<K>(x_ref)
                      << DescribeMatrices(got, std::get<I>(ref));
      }
    });
  }
  for (std::size_t I = 0; I < nV; ++I) {
    PrintStats(std::string(K::kName) + "<" + Precision<S>::kName + "> " + K::kValueNames[I] +
                   " vs reference",
               stats[I], Tol::kResidualRtol, samples);
  }
  EXPECT_EQ(failures, 0);
}

}  // namespace slamjac_test
