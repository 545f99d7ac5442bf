// Fused linearization kernels (docs/linearization.md) against the generated J-kernel plus
// the normal-equation product a careful Eigen user writes: fixed sizes, noalias(),
// selfadjointView<Lower>().rankUpdate for the diagonal blocks (then the upper triangle
// copied, as the fused kernels write both; case *_eigen) or the plain product AᵀA (*_plain),
// triangularView<Upper> for the square-root information; and the J-kernel alone (*_jonly,
// its Jacobians stored), which splits the Eigen cases into the J part and the product part.
// Not a run.py program (its name does not end in _bench): bench/linearization_instructions.py
// builds and measures it (bench/LINEARIZATION.md).
//
// Build options: -DLIN_SCALAR=double|float; -DLIN_NOINLINE=0 (each case's work inlined into
// its measured loop bench_CASE) or 1 (in its own function kernel_CASE, noinline and noipa, as if
// called from another translation unit; `flatten` pulls the generated code and Eigen into it).
//
//   ./linearization_compare check            every case against its twin on all inputs
//   ./linearization_compare run CASE CALLS   CALLS calls of CASE (callgrind counts bench_CASE
//                                            or kernel_CASE);
//   CASE: {rep,rel,imu}_{fused,eigen,plain,jonly}, or empty (the loop alone)
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "slamjac/imu/imu_error.h"
#include "slamjac/imu/imu_error_linearization.h"
#include "slamjac/relative_pose/relative_pose_error_se3_right.h"
#include "slamjac/relative_pose/relative_pose_error_se3_right_linearization.h"
#include "slamjac/reprojection/reprojection_error_se3_left.h"
#include "slamjac/reprojection/reprojection_error_se3_left_linearization.h"

#ifndef LIN_SCALAR
#define LIN_SCALAR double
#endif
#ifndef LIN_NOINLINE
#define LIN_NOINLINE 0
#endif
using S = LIN_SCALAR;
template <int R, int C>
using Mat = Eigen::Matrix<S, R, C>;
constexpr int kInputs = 1024;

#define BARRIER(p) asm volatile("" : : "r"(p) : "memory")
#define MEASURED extern "C" __attribute__((noinline, noipa, used))
#if LIN_NOINLINE
#define KERNEL extern "C" __attribute__((noinline, noipa, flatten, used))
#else
#define KERNEL static inline __attribute__((always_inline, flatten))
#endif
// The measured loop of a case: one call of kernel_CASE per input, cycling over the inputs.
#define LOOP(CASE, IN, OUT)                                                    \
  MEASURED void bench_##CASE(long n) {                                         \
    for (long c = 0, i = 0; c < n; ++c, i = (i + 1) & (kInputs - 1)) {         \
      kernel_##CASE(IN[i], OUT[i]);                                            \
      BARRIER(&OUT[i]);                                                        \
    }                                                                          \
  }

std::mt19937_64 rng(7);
S U(S lo, S hi) { return lo + (hi - lo) * S(rng() >> 11) * S(1.0 / 9007199254740992.0); }
Mat<3, 3> Rot() {
  Eigen::Quaternion<S> q(U(-1, 1), U(-1, 1), U(-1, 1), U(-1, 1));
  return q.normalized().toRotationMatrix();
}

// H = AᵀA for a diagonal block: kRank, the lower triangle by rankUpdate, then mirrored;
// else the plain fixed-size product (Eigen unrolls it; no symmetry used).
template <bool kRank, int N, int M>
inline __attribute__((always_inline)) void Gram(Mat<N, N>& H, const Mat<M, N>& A) {
  if (kRank) {
    H.setZero();
    H.template selfadjointView<Eigen::Lower>().rankUpdate(A.transpose());
    H.template triangularView<Eigen::StrictlyUpper>() = H.transpose();
  } else {
    H.noalias() = A.transpose() * A;
  }
}

// --- reprojection: e 2, J_pose 2×6, J_point 2×3 -------------------------------------
struct Rep {
  Mat<3, 3> R;
  Mat<3, 1> t, X;
  Mat<2, 1> p;
  Mat<4, 1> k;
};
struct RepOut {
  Mat<2, 1> r;
  Mat<1, 1> cost;
  Mat<6, 6> Hpp;
  Mat<6, 3> Hpl;
  Mat<3, 3> Hll;
  Mat<6, 1> gp;
  Mat<3, 1> gl;
};
Rep rep_in[kInputs];
RepOut rep_out[kInputs];

struct RepJ {
  Mat<2, 6> Jp;
  Mat<2, 3> Jl;
};
RepJ rep_j[kInputs];

KERNEL void kernel_rep_fused(const Rep& x, RepOut& o) {
  o.r = slamjac::ReprojectionErrorSe3LeftLinearization(x.R, x.t, x.X, x.p, x.k, &o.cost, &o.Hpp, &o.Hpl,
                                                       &o.Hll, &o.gp, &o.gl);
}

template <bool kRank>
inline __attribute__((always_inline)) void rep_eigen(const Rep& x, RepOut& o) {
  Mat<2, 6> Jp;
  Mat<2, 3> Jl;
  o.r = slamjac::ReprojectionErrorSe3Left(x.R, x.t, x.X, x.p, x.k, &Jp, &Jl);
  o.cost(0) = S(0.5) * o.r.squaredNorm();
  Gram<kRank>(o.Hpp, Jp);
  o.Hpl.noalias() = Jp.transpose() * Jl;
  Gram<kRank>(o.Hll, Jl);
  o.gp.noalias() = Jp.transpose() * o.r;
  o.gl.noalias() = Jl.transpose() * o.r;
}
KERNEL void kernel_rep_eigen(const Rep& x, RepOut& o) { rep_eigen<true>(x, o); }
KERNEL void kernel_rep_plain(const Rep& x, RepOut& o) { rep_eigen<false>(x, o); }
KERNEL void kernel_rep_jonly(const Rep& x, RepJ& o) {
  BARRIER(slamjac::ReprojectionErrorSe3Left(x.R, x.t, x.X, x.p, x.k, &o.Jp, &o.Jl).data());
}
LOOP(rep_fused, rep_in, rep_out)
LOOP(rep_eigen, rep_in, rep_out)
LOOP(rep_plain, rep_in, rep_out)
LOOP(rep_jonly, rep_in, rep_j)

// --- relative pose (exact, right): e 6, J_i, J_j 6×6 ----------------------------------
struct Rel {
  Mat<3, 3> Ri, Rj, Rz;
  Mat<3, 1> ti, tj, tz;
};
struct RelOut {
  Mat<6, 1> r, gi, gj;
  Mat<1, 1> cost;
  Mat<6, 6> Hii, Hij, Hjj;
};
Rel rel_in[kInputs];
RelOut rel_out[kInputs];

struct RelJ {
  Mat<6, 6> Ji, Jj;
};
RelJ rel_j[kInputs];

KERNEL void kernel_rel_fused(const Rel& x, RelOut& o) {
  o.r = slamjac::RelativePoseErrorSe3RightLinearization(x.Ri, x.ti, x.Rj, x.tj, x.Rz, x.tz, &o.cost, &o.Hii,
                                                        &o.Hij, &o.Hjj, &o.gi, &o.gj);
}

template <bool kRank>
inline __attribute__((always_inline)) void rel_eigen(const Rel& x, RelOut& o) {
  Mat<6, 6> Ji, Jj;
  o.r = slamjac::RelativePoseErrorSe3Right(x.Ri, x.ti, x.Rj, x.tj, x.Rz, x.tz, &Ji, &Jj);
  o.cost(0) = S(0.5) * o.r.squaredNorm();
  Gram<kRank>(o.Hii, Ji);
  o.Hij.noalias() = Ji.transpose() * Jj;
  Gram<kRank>(o.Hjj, Jj);
  o.gi.noalias() = Ji.transpose() * o.r;
  o.gj.noalias() = Jj.transpose() * o.r;
}
KERNEL void kernel_rel_eigen(const Rel& x, RelOut& o) { rel_eigen<true>(x, o); }
KERNEL void kernel_rel_plain(const Rel& x, RelOut& o) { rel_eigen<false>(x, o); }
KERNEL void kernel_rel_jonly(const Rel& x, RelJ& o) {
  BARRIER(slamjac::RelativePoseErrorSe3Right(x.Ri, x.ti, x.Rj, x.tj, x.Rz, x.tz, &o.Ji, &o.Jj).data());
}
LOOP(rel_fused, rel_in, rel_out)
LOOP(rel_eigen, rel_in, rel_out)
LOOP(rel_plain, rel_in, rel_out)
LOOP(rel_jonly, rel_in, rel_j)

// --- ImuError with a 15×15 upper-triangular square-root information -------------------
struct Imu {
  Mat<3, 1> p_i, v_i, ba_i, bg_i, p_j, v_j, ba_j, bg_j, alpha, beta, ba_lin, bg_lin, gravity;
  Eigen::Quaternion<S> q_i, q_j, gamma;
  Mat<3, 3> Jab, Jag, Jbb, Jbg, Jgg;
  S dt;
  Mat<15, 15> W;
};
struct ImuOut {
  Mat<15, 1> r;
  Mat<1, 1> cost;
  Mat<6, 6> H00, H02, H22;
  Mat<6, 9> H01, H03, H23;
  Mat<9, 6> H12;
  Mat<9, 9> H11, H13, H33;
  Mat<6, 1> g0, g2;
  Mat<9, 1> g1, g3;
};
Imu imu_in[kInputs];
ImuOut imu_out[kInputs];

#define IMU_ARGS(x) x.p_i, x.q_i, x.v_i, x.ba_i, x.bg_i, x.p_j, x.q_j, x.v_j, x.ba_j, x.bg_j, x.alpha, x.beta, \
                    x.gamma, x.ba_lin, x.bg_lin, x.Jab, x.Jag, x.Jbb, x.Jbg, x.Jgg, x.dt, x.gravity

struct ImuJ {
  Mat<15, 6> J0, J2;
  Mat<15, 9> J1, J3;
};
ImuJ imu_j[kInputs];

KERNEL void kernel_imu_fused(const Imu& x, ImuOut& o) {
  o.r = slamjac::ImuErrorLinearizationSqrtInfo(IMU_ARGS(x), x.W, &o.cost, &o.H00, &o.H01, &o.H02, &o.H03,
                                               &o.H11, &o.H12, &o.H13, &o.H22, &o.H23, &o.H33, &o.g0, &o.g1,
                                               &o.g2, &o.g3);
}

template <bool kRank>
inline __attribute__((always_inline)) void imu_eigen(const Imu& x, ImuOut& o) {
  Mat<15, 6> J0, J2;
  Mat<15, 9> J1, J3;
  const Mat<15, 1> e = slamjac::ImuError(IMU_ARGS(x), &J0, &J1, &J2, &J3);
  const auto W = x.W.triangularView<Eigen::Upper>();
  Mat<15, 6> A0, A2;
  Mat<15, 9> A1, A3;
  A0.noalias() = W * J0;
  A1.noalias() = W * J1;
  A2.noalias() = W * J2;
  A3.noalias() = W * J3;
  o.r.noalias() = W * e;
  o.cost(0) = S(0.5) * o.r.squaredNorm();
  Gram<kRank>(o.H00, A0);
  Gram<kRank>(o.H11, A1);
  Gram<kRank>(o.H22, A2);
  Gram<kRank>(o.H33, A3);
  o.H01.noalias() = A0.transpose() * A1;
  o.H02.noalias() = A0.transpose() * A2;
  o.H03.noalias() = A0.transpose() * A3;
  o.H12.noalias() = A1.transpose() * A2;
  o.H13.noalias() = A1.transpose() * A3;
  o.H23.noalias() = A2.transpose() * A3;
  o.g0.noalias() = A0.transpose() * o.r;
  o.g1.noalias() = A1.transpose() * o.r;
  o.g2.noalias() = A2.transpose() * o.r;
  o.g3.noalias() = A3.transpose() * o.r;
}
KERNEL void kernel_imu_eigen(const Imu& x, ImuOut& o) { imu_eigen<true>(x, o); }
KERNEL void kernel_imu_plain(const Imu& x, ImuOut& o) { imu_eigen<false>(x, o); }
KERNEL void kernel_imu_jonly(const Imu& x, ImuJ& o) {
  BARRIER(slamjac::ImuError(IMU_ARGS(x), &o.J0, &o.J1, &o.J2, &o.J3).data());
}
LOOP(imu_fused, imu_in, imu_out)
LOOP(imu_eigen, imu_in, imu_out)
LOOP(imu_plain, imu_in, imu_out)
LOOP(imu_jonly, imu_in, imu_j)

// The loop alone (the inline build's overhead per call).
KERNEL void kernel_empty(const Rep&, RepOut&) {}
LOOP(empty, rep_in, rep_out)

void make_inputs() {
  for (int i = 0; i < kInputs; ++i) {
    Rep& r = rep_in[i];
    r.R = Rot();
    r.t << U(-2, 2), U(-2, 2), U(-2, 2);
    const S z = U(1, 10);
    const Mat<3, 1> Xc(U(-0.6, 0.6) * z, U(-0.6, 0.6) * z, z);
    r.X = r.R.transpose() * (Xc - r.t);
    r.k << U(300, 800), U(300, 800), U(200, 400), U(200, 400);
    r.p << r.k(0) * Xc(0) / Xc(2) + r.k(2) + U(-3, 3), r.k(1) * Xc(1) / Xc(2) + r.k(3) + U(-3, 3);
    Rel& p = rel_in[i];
    p.Ri = Rot();
    p.Rj = Rot();
    p.Rz = (p.Ri.transpose() * p.Rj) * Eigen::AngleAxis<S>(U(0, 0.5), Mat<3, 1>(U(-1, 1), U(-1, 1), 1).normalized())
                                           .toRotationMatrix();
    p.ti << U(-3, 3), U(-3, 3), U(-3, 3);
    p.tj << U(-3, 3), U(-3, 3), U(-3, 3);
    p.tz << U(-3, 3), U(-3, 3), U(-3, 3);
    Imu& m = imu_in[i];
    for (Mat<3, 1>* v : {&m.p_i, &m.v_i, &m.ba_i, &m.bg_i, &m.p_j, &m.v_j, &m.ba_j, &m.bg_j, &m.alpha, &m.beta,
                         &m.ba_lin, &m.bg_lin})
      *v << U(-1, 1), U(-1, 1), U(-1, 1);
    m.gravity << 0, 0, 9.81;
    m.q_i = Eigen::Quaternion<S>(Rot());
    m.q_j = Eigen::Quaternion<S>(Rot());
    m.gamma = Eigen::Quaternion<S>(m.q_i.conjugate() * m.q_j);
    if (m.gamma.w() < 0) m.gamma.coeffs() *= -1;
    for (Mat<3, 3>* M : {&m.Jab, &m.Jag, &m.Jbb, &m.Jbg, &m.Jgg})
      for (int a = 0; a < 9; ++a) (*M)(a / 3, a % 3) = U(-0.1, 0.1);
    m.dt = U(0.005, 0.1);
    Mat<15, 15> A;
    for (int a = 0; a < 225; ++a) A(a / 15, a % 15) = U(-1, 1);
    m.W = Mat<15, 15>((A.transpose() * A + Mat<15, 15>::Identity()).llt().matrixL().transpose());
  }
}

template <typename O>
double check_pair(void (*a)(long), void (*b)(long), O* out, const char* what) {
  static O first[kInputs];
  a(kInputs);
  std::memcpy(static_cast<void*>(first), static_cast<const void*>(out), sizeof(first));
  b(kInputs);
  const S* x = reinterpret_cast<const S*>(first);
  const S* y = reinterpret_cast<const S*>(out);
  const std::size_t n = sizeof(O) * kInputs / sizeof(S);
  double worst = 0, size = 0;
  for (std::size_t k = 0; k < n; ++k) size = std::fmax(size, std::fabs(x[k]));
  for (std::size_t k = 0; k < n; ++k) worst = std::fmax(worst, std::fabs(x[k] - y[k]) / size);
  std::printf("%s: fused vs Eigen, worst difference / largest entry %.3g\n", what, worst);
  return worst;
}

int main(int argc, char** argv) {
  make_inputs();
  if (argc >= 2 && std::string(argv[1]) == "check") {
    // double: rounding of sums of a few hundred terms; float: the same in float's epsilon
    const double tol = sizeof(S) == sizeof(double) ? 1e-12 : 1e-5;
    const bool ok = check_pair(bench_rep_fused, bench_rep_eigen, rep_out, "reprojection") < tol &&
                    check_pair(bench_rep_fused, bench_rep_plain, rep_out, "reprojection (plain)") < tol &&
                    check_pair(bench_rel_fused, bench_rel_eigen, rel_out, "relative pose") < tol &&
                    check_pair(bench_rel_fused, bench_rel_plain, rel_out, "relative pose (plain)") < tol &&
                    check_pair(bench_imu_fused, bench_imu_eigen, imu_out, "imu") < tol &&
                    check_pair(bench_imu_fused, bench_imu_plain, imu_out, "imu (plain)") < tol;
    return ok ? 0 : 1;
  }
  if (argc != 4 || std::string(argv[1]) != "run") {
    std::fprintf(stderr, "usage: %s check | run CASE CALLS\n", argv[0]);
    return 2;
  }
  const long calls = std::atol(argv[3]);
  const std::string c = argv[2];
  if (c == "rep_fused") bench_rep_fused(calls);
  else if (c == "rep_eigen") bench_rep_eigen(calls);
  else if (c == "rep_plain") bench_rep_plain(calls);
  else if (c == "rel_fused") bench_rel_fused(calls);
  else if (c == "rel_eigen") bench_rel_eigen(calls);
  else if (c == "rel_plain") bench_rel_plain(calls);
  else if (c == "imu_fused") bench_imu_fused(calls);
  else if (c == "imu_eigen") bench_imu_eigen(calls);
  else if (c == "imu_plain") bench_imu_plain(calls);
  else if (c == "rep_jonly") bench_rep_jonly(calls);
  else if (c == "rel_jonly") bench_rel_jonly(calls);
  else if (c == "imu_jonly") bench_imu_jonly(calls);
  else if (c == "empty") bench_empty(calls);
  else return 2;
  return 0;
}
