// Shared harness for the slamjac instruction-count benchmarks (see bench/README.md).
//
// A family's bench program (e.g. reprojection_bench.cpp) defines
//   - BenchInput / BenchOutput structs and kInputs (a power of two, >= 1024),
//   - make_inputs(): fills g_in with varied, valid inputs (done before any measurement),
//   - run_checks(): compares every hand-written twin with its generated kernel and
//     returns false on disagreement (the program then aborts before measuring),
//   - one SLAMJAC_BENCH_CASE(name, Functor, kernel, kind, twin) per measured kernel,
// and then includes this header's main via SLAMJAC_BENCH_MAIN().
//
// Build switches (set by bench/run.py):
//   BENCH_SCALAR    double | float
//   BENCH_NOINLINE  0: the kernel is force-inlined into the measured loop
//                   1: the kernel sits in its own extern "C" noinline function kernel_<case>
//
// The measured region is exactly the function bench_loop_<case> (extern "C", never inlined),
// which callgrind isolates with --toggle-collect=bench_loop_<case>. In the noinline build
// the kernel alone is isolated with --toggle-collect=kernel_<case>.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#ifndef BENCH_SCALAR
#define BENCH_SCALAR double
#endif
#ifndef BENCH_NOINLINE
#define BENCH_NOINLINE 0
#endif

using Scalar = BENCH_SCALAR;

#define BENCH_STR2(x) #x
#define BENCH_STR(x) BENCH_STR2(x)

// `flatten` inlines everything the kernel calls (the generated template and Eigen's
// internals; not libm), so "inline" means the whole kernel sits in the loop and "noinline"
// means the whole kernel sits in kernel_<case>, whatever GCC's size heuristics think.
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

namespace bench {

struct Case {
  const char* name;     // case name: bench_loop_<name>, kernel_<name>
  const char* kernel;   // generated kernel it measures (or the one it twins)
  const char* kind;     // "generated" or "hand"
  const char* twin;     // for "hand": the generated case it is checked against; "" otherwise
  void (*loop)(long n);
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

// |a - b| <= tol * max(1, floor, scale): scale is the largest magnitude in the compared
// block, so sign errors and wrong entries fail while rounding differences in cancelling
// entries do not. `floor` is the magnitude the block was cancelled from (a residual
// p − π is a difference of pixel coordinates: pass |p|).
inline double check_tolerance() { return sizeof(Scalar) == sizeof(float) ? 2e-4 : 1e-10; }

template <typename A, typename B>
bool close_block(const A& a, const B& b, const char* what, long index, double* worst,
                 double floor = 1.0) {
  const double scale = std::max(std::max(1.0, floor), std::max(double(a.cwiseAbs().maxCoeff()),
                                              double(b.cwiseAbs().maxCoeff())));
  bool ok = true;
  for (int r = 0; r < a.rows(); ++r) {
    for (int c = 0; c < a.cols(); ++c) {
      const double d = std::abs(double(a(r, c)) - double(b(r, c))) / scale;
      if (!(d <= check_tolerance())) {   // also catches NaN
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
  static double checksum_##NAME() {                                                        \
    double s = 0;                                                                          \
    for (const BenchOutput& o : g_out) s += o.sum();                                       \
    return s;                                                                              \
  }                                                                                        \
  static bench::Register register_##NAME(                                                  \
      {#NAME, KERNEL, KIND, TWIN, &bench_loop_##NAME, &checksum_##NAME});

// Consumes the results: the sum of every output entry lands in a volatile.
static volatile double g_sink;

#define SLAMJAC_BENCH_MAIN(FAMILY)                                                          \
  int main(int argc, char** argv) {                                                        \
    const char* usage =                                                                    \
        "usage: %s list | check | run <case> <calls>\n"                                    \
        "  list   one line a case: name kernel kind twin\n"                                \
        "  check  hand twins against the generated kernels; exit 1 on disagreement\n"      \
        "  run    build inputs, check, then call <case>'s kernel <calls> times\n";         \
    if (argc < 2) { std::fprintf(stderr, usage, argv[0]); return 2; }                      \
    if (std::strcmp(argv[1], "list") == 0) {                                               \
      for (const bench::Case& c : bench::registry())                                       \
        std::printf("%s %s %s %s\n", c.name, c.kernel, c.kind, c.twin[0] ? c.twin : "-");  \
      return 0;                                                                            \
    }                                                                                      \
    make_inputs();                                                                         \
    g_out.assign(g_in.size(), BenchOutput());                                              \
    double worst = 0;                                                                      \
    const bool ok = run_checks(&worst);                                                    \
    if (!ok) {                                                                             \
      std::fprintf(stderr, "%s: %ld mismatching blocks: a hand-written twin disagrees "     \
                   "with its generated kernel; not measuring\n", FAMILY,                   \
                   bench::mismatches());                                                   \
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
    std::fprintf(stderr, usage, argv[0]);                                                  \
    return 2;                                                                              \
  }
