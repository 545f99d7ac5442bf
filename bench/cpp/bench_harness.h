// Shared harness of the slamjac C++ benchmarks (see bench/README.md for the method).
//
// A family's bench program, bench/cpp/<family>_bench.cpp (discovered by bench/run.py: adding a
// family is that one file), defines
//   - BenchInput / BenchOutput (BenchOutput::sum() adds every output entry),
//   - kInputs (a power of two, >= 1024) and make_inputs(): fills g_in with varied, valid inputs,
//   - compare_outputs(in, a, b, what, index, worst): entry-by-entry comparison of two outputs,
//   - one SLAMJAC_BENCH_CASE(name, Functor, kernel, kind, twin) per measured kernel, where kind
//     is "baseline" (the empty loop), "generated", "hand" (a hand-written twin) or "autodiff"
//     (Ceres AutoDiffCostFunction of the same residual, double builds only) and twin is the
//     generated case a hand/autodiff case is checked against and compared with,
//   - extra_checks(worst): checks that are not twin-against-generated (may just return true),
// and ends with SLAMJAC_BENCH_MAIN("<family>_bench").
//
// The harness checks every case that has a twin against it on every input before anything is
// measured; a disagreement aborts the program (a wrong twin is worthless as a reference).
//
// Build switches (set by bench/run.py):
//   BENCH_SCALAR    double | float
//   BENCH_NOINLINE  0: the kernel is force-inlined into the measured loop
//                   1: the kernel sits in its own extern "C" noinline function kernel_<case>
//   BENCH_CERES     1: Ceres is available (double builds): autodiff cases are compiled
//   BENCH_GBENCH    1: Google Benchmark is linked: the `time` command exists
//
// The measured region is exactly the function bench_loop_<case> (extern "C", never inlined),
// which callgrind isolates with --toggle-collect=bench_loop_<case>. In the noinline build the
// kernel alone is isolated with --toggle-collect=kernel_<case>.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#if BENCH_GBENCH
#include <benchmark/benchmark.h>
#endif

#ifndef BENCH_SCALAR
#define BENCH_SCALAR double
#endif
#ifndef BENCH_NOINLINE
#define BENCH_NOINLINE 0
#endif
#ifndef BENCH_CERES
#define BENCH_CERES 0
#endif
#ifndef BENCH_GBENCH
#define BENCH_GBENCH 0
#endif

using Scalar = BENCH_SCALAR;

#define BENCH_STR2(x) #x
#define BENCH_STR(x) BENCH_STR2(x)
#define BENCH_FORCE_INLINE static inline __attribute__((always_inline))

// `flatten` inlines everything the kernel calls (the generated template, Eigen's internals,
// Ceres' templates; not libm), so "inline" means the whole kernel sits in the loop and
// "noinline" means the whole kernel sits in kernel_<case>, whatever GCC's size heuristics say.
#if BENCH_NOINLINE
// A real out-of-line call, as if from another translation unit: never inlined (noinline),
// and noipa so GCC neither clones it, nor drops a call it finds side-effect free, nor
// tailors the caller's register use to what the callee clobbers.
#define BENCH_KERNEL_FN extern "C" __attribute__((noinline, noipa, used, flatten))
#else
#define BENCH_KERNEL_FN static inline __attribute__((always_inline, flatten))
#endif

// Compiler barrier after every call: the outputs must be in memory, and nothing may be
// carried from one call to the next (no vectorisation across calls, no hoisting). Costs no
// instruction.
#define BENCH_BARRIER(ptr) asm volatile("" : : "r"(ptr) : "memory")

struct BenchInput;
struct BenchOutput;

namespace bench {

// [w]×, the skew-symmetric matrix of w (w × v = [w]×·v), for any scalar (Ceres Jets too):
// shared by the hand-written twins and the autodiff retractions.
template <typename S>
Eigen::Matrix<S, 3, 3> hat(const Eigen::Matrix<S, 3, 1>& w) {
  Eigen::Matrix<S, 3, 3> W;
  W << S(0), -w(2), w(1), w(2), S(0), -w(0), -w(1), w(0), S(0);
  return W;
}

struct Case {
  const char* name;     // case name: bench_loop_<name>, kernel_<name>
  const char* kernel;   // generated kernel it measures (or the one it twins)
  const char* kind;     // "baseline", "generated", "hand" or "autodiff"
  const char* twin;     // for "hand"/"autodiff": the generated case it is checked against
  void (*loop)(long n);
  void (*one)(const BenchInput&, BenchOutput&);   // one evaluation, for the checks
  double (*checksum)();
};

inline std::vector<Case>& registry() {
  static std::vector<Case> cases;
  return cases;
}

struct Register {
  Register(const Case& c) { registry().push_back(c); }
};

inline long& mismatches() {
  static long n = 0;
  return n;
}

// Uniform double in [lo, hi) from a 64-bit engine (the same stream on every platform).
inline double uniform(std::mt19937_64& rng, double lo, double hi) {
  return lo + (hi - lo) * (double(rng() >> 11) * (1.0 / 9007199254740992.0));
}

// |a - b| <= tol * max(1, floor, scale): scale is the largest magnitude in the compared
// block, so sign errors and wrong entries fail while rounding differences in cancelling
// entries do not. `floor` is the magnitude the block was cancelled from (a residual
// p − π is a difference of pixel coordinates: pass |p|).
inline double check_tolerance() { return sizeof(Scalar) == sizeof(float) ? 2e-4 : 1e-10; }

template <typename A, typename B>
bool close_block(const A& a, const B& b, const char* what, long index, double* worst,
                 double floor = 1.0, double tol_scale = 1.0) {
  const double scale = std::max(std::max(1.0, floor), std::max(double(a.cwiseAbs().maxCoeff()),
                                                               double(b.cwiseAbs().maxCoeff())));
  bool ok = true;
  for (int r = 0; r < a.rows(); ++r) {
    for (int c = 0; c < a.cols(); ++c) {
      const double d = std::abs(double(a(r, c)) - double(b(r, c))) / scale;
      if (!(d <= check_tolerance() * tol_scale)) {   // also catches NaN
        if (ok && ++mismatches() <= 10) {   // the first bad entry of a block, 10 blocks at most
          std::fprintf(stderr, "MISMATCH %s input %ld entry (%d,%d): %.17g vs %.17g (rel %.3g)\n",
                       what, index, r, c, double(a(r, c)), double(b(r, c)), d);
        }
        ok = false;
      }
      if (d > *worst) *worst = d;
    }
  }
  return ok;
}

}  // namespace bench

// Defines kernel_<NAME> (inline or noinline), the measured loop bench_loop_<NAME>, a
// checksum over the outputs, and registers the case. FUNCTOR::call(const BenchInput&,
// BenchOutput&) evaluates the residual and every Jacobian into the output slot.
#define SLAMJAC_BENCH_CASE(NAME, FUNCTOR, KERNEL, KIND, TWIN)                                \
  BENCH_KERNEL_FN void kernel_##NAME(const BenchInput& in, BenchOutput& out) {             \
    FUNCTOR::call(in, out);                                                                \
  }                                                                                        \
  extern "C" __attribute__((noinline, noclone, used, flatten))                              \
  void bench_loop_##NAME(long n) {                                                         \
    const BenchInput* ins = g_in.data();                                                   \
    BenchOutput* outs = g_out.data();                                                      \
    long i = 0;                                                                            \
    for (long k = 0; k < n; ++k) {                                                         \
      kernel_##NAME(ins[i], outs[i]);                                                      \
      BENCH_BARRIER(&outs[i]);                                                             \
      i = (i + 1) & (kInputs - 1);                                                         \
    }                                                                                      \
  }                                                                                        \
  static void one_##NAME(const BenchInput& in, BenchOutput& out) { FUNCTOR::call(in, out); } \
  static double checksum_##NAME() {                                                        \
    double s = 0;                                                                          \
    for (const BenchOutput& o : g_out) s += o.sum();                                       \
    return s;                                                                              \
  }                                                                                        \
  static bench::Register register_##NAME(                                                  \
      {#NAME, KERNEL, KIND, TWIN, &bench_loop_##NAME, &one_##NAME, &checksum_##NAME});

// Consumes the results: the sum of every output entry lands in a volatile.
static volatile double g_sink;

namespace bench {

// Every case with a twin against that twin, on every input; every output finite.
template <typename In, typename Out, typename Compare>
bool check_twins(const std::vector<In>& inputs, Compare compare, double* worst) {
  bool ok = true;
  const std::vector<Case>& cases = registry();
  for (const Case& c : cases) {
    if (std::strcmp(c.kind, "baseline") == 0) continue;
    const Case* twin = nullptr;
    if (c.twin[0]) {
      for (const Case& t : cases)
        if (std::strcmp(t.name, c.twin) == 0) twin = &t;
      if (twin == nullptr) {
        std::fprintf(stderr, "case %s: twin %s not registered\n", c.name, c.twin);
        ok = false;
        continue;
      }
    }
    const std::string what = std::string(c.name) + " vs " + (twin ? twin->name : "itself");
    for (size_t i = 0; i < inputs.size(); ++i) {
      Out a, b;
      c.one(inputs[i], a);
      if (!std::isfinite(a.sum())) {
        if (++mismatches() <= 10)
          std::fprintf(stderr, "%s: non-finite output at input %zu\n", c.name, i);
        ok = false;
      }
      if (twin != nullptr) {
        twin->one(inputs[i], b);
        ok &= compare(inputs[i], a, b, what.c_str(), long(i), worst);
      }
    }
  }
  return ok;
}

#if BENCH_GBENCH
// ns/call: each benchmark iteration runs the measured loop over all kInputs inputs once.
inline int time_cases(int argc, char** argv, long inputs, const char* only) {
  for (const Case& c : registry()) {
    if (only != nullptr && std::strcmp(only, c.name) != 0) continue;
    void (*loop)(long) = c.loop;
    benchmark::RegisterBenchmark(c.name, [loop, inputs](benchmark::State& state) {
      for (auto _ : state) loop(inputs);
      state.SetItemsProcessed(state.iterations() * inputs);
    });
  }
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
#endif

}  // namespace bench

#define SLAMJAC_BENCH_MAIN(FAMILY)                                                          \
  int main(int argc, char** argv) {                                                        \
    const char* usage =                                                                    \
        "usage: %s list | check | run <case> <calls> | time [google-benchmark flags]\n"    \
        "  list   one line a case: name kernel kind twin\n"                                \
        "  check  every twin (hand, autodiff) against its generated kernel; exit 1 if any\n" \
        "         entry disagrees or an output is not finite\n"                            \
        "  run    build inputs, check, then call <case>'s kernel <calls> times\n"          \
        "  time   build inputs, check, then time every case with Google Benchmark\n";      \
    if (argc < 2) { std::fprintf(stderr, usage, argv[0]); return 2; }                      \
    if (std::strcmp(argv[1], "list") == 0) {                                               \
      for (const bench::Case& c : bench::registry())                                       \
        std::printf("%s %s %s %s\n", c.name, c.kernel, c.kind, c.twin[0] ? c.twin : "-");  \
      return 0;                                                                            \
    }                                                                                      \
    make_inputs();                                                                         \
    g_out.assign(g_in.size(), BenchOutput());                                              \
    double worst = 0;                                                                      \
    const bool ok = bench::check_twins<BenchInput, BenchOutput>(g_in, compare_outputs, &worst) & extra_checks(&worst); \
    if (!ok) {                                                                             \
      std::fprintf(stderr, "%s: %ld mismatching blocks: a twin disagrees with its "        \
                   "generated kernel; not measuring\n", FAMILY, bench::mismatches());      \
      return 1;                                                                            \
    }                                                                                      \
    if (std::strcmp(argv[1], "check") == 0) {                                              \
      std::printf("check ok: %zu inputs, scalar %s, worst scaled difference %.3g "         \
                  "(tolerance %.3g)\n", g_in.size(), BENCH_STR(BENCH_SCALAR), worst,       \
                  bench::check_tolerance());                                               \
      return 0;                                                                            \
    }                                                                                      \
    if (std::strcmp(argv[1], "run") == 0 && argc == 4) {                                   \
      const long n = std::atol(argv[3]);                                                   \
      for (const bench::Case& c : bench::registry()) {                                     \
        if (std::strcmp(c.name, argv[2]) == 0) {                                           \
          g_out.assign(g_in.size(), BenchOutput());                                        \
          c.loop(n);                                                                       \
          g_sink = c.checksum();                                                           \
          std::printf("%s calls=%ld checksum=%.17g\n", c.name, n, double(g_sink));         \
          return 0;                                                                        \
        }                                                                                  \
      }                                                                                    \
      std::fprintf(stderr, "unknown case %s\n", argv[2]);                                  \
      return 2;                                                                            \
    }                                                                                      \
    if (std::strcmp(argv[1], "time") == 0) {                                               \
      if (!BENCH_GBENCH) { std::fprintf(stderr, "built without Google Benchmark\n"); return 2; } \
      SLAMJAC_BENCH_TIME                                                                   \
    }                                                                                      \
    std::fprintf(stderr, usage, argv[0]);                                                  \
    return 2;                                                                              \
  }

#if BENCH_GBENCH
#define SLAMJAC_BENCH_TIME                                                                 \
  {                                                                                        \
    int bargc = argc - 1;                                                                  \
    const int rc = bench::time_cases(bargc, argv + 1, long(g_in.size()), nullptr);         \
    g_sink = 0;                                                                            \
    for (const BenchOutput& o : g_out) g_sink = g_sink + o.sum();                          \
    return rc;                                                                             \
  }
#else
#define SLAMJAC_BENCH_TIME
#endif

// ---------------------------------------------------------------- shared input samplers

namespace bench {

// A rotation by an angle uniform in [lo, hi) about a uniform axis.
inline Eigen::Matrix3d random_rotation(std::mt19937_64& rng, double lo = 0.0, double hi = 3.14159) {
  Eigen::Vector3d axis;
  do {
    axis = Eigen::Vector3d(uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1));
  } while (axis.norm() < 0.1 || axis.norm() > 1.0);
  axis.normalize();
  return Eigen::AngleAxisd(uniform(rng, lo, hi), axis).toRotationMatrix();
}

}  // namespace bench
