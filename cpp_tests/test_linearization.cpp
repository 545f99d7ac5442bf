// The fused linearization kernels (docs/linearization.md) in C++, double and float:
// ReprojectionErrorSe3Left and RelativePoseErrorSe3Right, each weight form (the other
// linearizations are tested in NumPy: py_tests/test_linearization.py; here the C++
// instantiations are kept few, for compile time).
//
// The reference is the contract evaluated here from the kernel's own e and J (the
// generated J-kernel in double): W·e, ½‖W·e‖², (W·J)ᵀ(W·J) and (W·J)ᵀ(W·e) as Eigen
// products. Every output must match to 1e-12 in double and to the same number of ulps
// (≈ 4500) in float, relative to the sum of |terms| each entry adds (the products of
// |W|·|J|, the size its rounding scales with); the diagonal blocks must be exactly
// symmetric; g must equal the central finite difference of the cost, the inputs moved
// through each Jacobian's own retraction (manifold_fd.h); the sqrt_info form must not read
// W's lower triangle (NaN there).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <type_traits>
#include <utility>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <gtest/gtest.h>

#include "slamjac/relative_pose/relative_pose_error_se3_right.h"
#include "slamjac/relative_pose/relative_pose_error_se3_right_linearization.h"
#include "slamjac/reprojection/reprojection_error_se3_left.h"
#include "slamjac/reprojection/reprojection_error_se3_left_linearization.h"

#include "manifold_fd.h"

namespace slamjac_test {
namespace linearization {

template <typename S, int R, int C>
using Mat = Eigen::Matrix<S, R, C>;

enum class Form { kNone, kScalar, kSqrtInfo };

constexpr double kRtolDouble = 1e-12;
constexpr double kRtolFloat = kRtolDouble / std::numeric_limits<double>::epsilon() *
                              double(std::numeric_limits<float>::epsilon());

// The outputs of a two-Jacobian linearization, in double, and the full H and g.
template <int M, int NA, int NB>
struct Outputs {
  static constexpr int N = NA + NB;
  Mat<double, M, 1> r;
  double cost;
  Mat<double, N, N> H;
  Mat<double, N, 1> g;
  bool symmetric = false;   // both diagonal blocks exactly symmetric (set by Assemble)
};

template <int M, int NA, int NB, typename S>
Outputs<M, NA, NB> Assemble(const Mat<S, M, 1>& r, const Mat<S, 1, 1>& cost, const Mat<S, NA, NA>& Haa,
                            const Mat<S, NA, NB>& Hab, const Mat<S, NB, NB>& Hbb,
                            const Mat<S, NA, 1>& ga, const Mat<S, NB, 1>& gb) {
  Outputs<M, NA, NB> o;
  o.r = r.template cast<double>();
  o.cost = double(cost(0));
  o.H.template topLeftCorner<NA, NA>() = Haa.template cast<double>();
  o.H.template topRightCorner<NA, NB>() = Hab.template cast<double>();
  o.H.template bottomLeftCorner<NB, NA>() = Hab.transpose().template cast<double>();
  o.H.template bottomRightCorner<NB, NB>() = Hbb.template cast<double>();
  o.g << ga.template cast<double>(), gb.template cast<double>();
  o.symmetric = Haa == Haa.transpose() && Hbb == Hbb.transpose();
  return o;
}

// A weight of each form for an m-row residual: w ∈ [0.05, 4]; W upper triangular with
// WᵀW = AᵀA + I (A normal), NaN below its diagonal.
template <int M>
struct Weight {
  Form form;
  double w;
  Mat<double, M, M> W;       // with NaN below the diagonal, as passed
  Mat<double, M, M> Wm;      // the matrix W·e means (zeros below; √w·I; I)
};

template <int M>
Weight<M> SampleWeight(Sampler& s, Form form) {
  Weight<M> k{form, s.Uniform(0.05, 4.0), {}, {}};
  Mat<double, M, M> A;
  for (int i = 0; i < M; ++i)
    for (int j = 0; j < M; ++j) A(i, j) = s.Normal();
  const Mat<double, M, M> info = A.transpose() * A + Mat<double, M, M>::Identity();
  const Mat<double, M, M> U = info.llt().matrixL().transpose();
  k.W = U;
  for (int i = 0; i < M; ++i)
    for (int j = 0; j < i; ++j) k.W(i, j) = std::numeric_limits<double>::quiet_NaN();
  k.Wm = form == Form::kSqrtInfo ? U
       : form == Form::kScalar   ? Mat<double, M, M>(std::sqrt(k.w) * Mat<double, M, M>::Identity())
                                 : Mat<double, M, M>::Identity();
  return k;
}

// The contract from e and J: the outputs and the scale of each entry.
template <int M, int NA, int NB>
std::pair<Outputs<M, NA, NB>, Outputs<M, NA, NB>> Reference(const Mat<double, M, 1>& e,
                                                            const Mat<double, M, NA + NB>& J,
                                                            const Mat<double, M, M>& W) {
  Outputs<M, NA, NB> v, a;
  const Mat<double, M, NA + NB> WJ = W * J, aWJ = W.cwiseAbs() * J.cwiseAbs();
  v.r = W * e;
  a.r = W.cwiseAbs() * e.cwiseAbs();
  v.cost = 0.5 * v.r.squaredNorm();
  a.cost = 0.5 * a.r.squaredNorm();
  v.H = WJ.transpose() * WJ;
  a.H = aWJ.transpose() * aWJ;
  v.g = WJ.transpose() * v.r;
  a.g = aWJ.transpose() * a.r;
  return {v, a};
}

// |got − ref| ≤ rtol·scale + floor, entry by entry (floor: one bound per output, 0 in double).
struct Floor {
  double r = 0, cost = 0, H = 0, g = 0;
};

template <int M, int NA, int NB>
Floor ErrorOf(const Outputs<M, NA, NB>& a, const Outputs<M, NA, NB>& b) {
  return {(a.r - b.r).cwiseAbs().maxCoeff(), std::abs(a.cost - b.cost), (a.H - b.H).cwiseAbs().maxCoeff(),
          (a.g - b.g).cwiseAbs().maxCoeff()};
}

template <int M, int NA, int NB>
void ExpectClose(const Outputs<M, NA, NB>& got, const Outputs<M, NA, NB>& ref,
                 const Outputs<M, NA, NB>& scale, double rtol, const Floor& floor, const char* what) {
  for (int i = 0; i < M; ++i)
    EXPECT_LE(std::abs(got.r(i) - ref.r(i)), rtol * scale.r(i) + floor.r) << what << " r_w(" << i << ")";
  EXPECT_LE(std::abs(got.cost - ref.cost), rtol * scale.cost + floor.cost) << what << " cost";
  for (int i = 0; i < NA + NB; ++i) {
    EXPECT_LE(std::abs(got.g(i) - ref.g(i)), rtol * scale.g(i) + floor.g) << what << " g(" << i << ")";
    for (int j = 0; j < NA + NB; ++j)
      EXPECT_LE(std::abs(got.H(i, j) - ref.H(i, j)), rtol * scale.H(i, j) + floor.H)
          << what << " H(" << i << ", " << j << ")";
  }
  EXPECT_TRUE(got.symmetric) << what << ": a diagonal block is not exactly symmetric";
}

// --- ReprojectionErrorSe3Left: J_pose (se3_left on R, t), J_point (euclidean on X) ----
struct Reprojection {
  static constexpr int M = 2, NA = 6, NB = 3;
  template <typename S>
  struct In {
    Mat3<S> R;
    Vec3<S> t, X;
    Vec2<S> p;
    Vec4<S> k;
    template <typename T>
    In<T> Cast() const {
      return {R.template cast<T>(), t.template cast<T>(), X.template cast<T>(), p.template cast<T>(),
              k.template cast<T>()};
    }
  };
  static In<double> Sample(Sampler& s, int i) {
    In<double> x;
    x.R = So3Exp<double>(s.StratifiedRotationVector(i));
    x.t = s.UniformVector<3>(-2.0, 2.0);
    const Vec3<double> Xc = s.PointInFront();
    x.X = x.R.transpose() * (Xc - x.t);
    x.k = s.Intrinsics();
    x.p = PinholeProject<double>(Xc, x.k) + s.UniformVector<2>(-3.0, 3.0);
    return x;
  }
  template <typename S>
  static void Kernel(const In<S>& x, Mat<S, M, 1>* e, Mat<S, M, NA + NB>* J) {
    Mat<S, 2, 6> Jp;
    Mat<S, 2, 3> Jl;
    *e = slamjac::ReprojectionErrorSe3Left(x.R, x.t, x.X, x.p, x.k, &Jp, &Jl);
    *J << Jp, Jl;
  }
  template <typename S>
  static Outputs<M, NA, NB> Fused(const In<S>& x, Form form, S w, const Mat<S, M, M>& W) {
    Mat<S, 1, 1> c;
    Mat<S, 6, 6> Hpp;
    Mat<S, 6, 3> Hpl;
    Mat<S, 3, 3> Hll;
    Mat<S, 6, 1> gp;
    Mat<S, 3, 1> gl;
    Mat<S, 2, 1> r;
    if (form == Form::kNone)
      r = slamjac::ReprojectionErrorSe3LeftLinearization(x.R, x.t, x.X, x.p, x.k, &c, &Hpp, &Hpl, &Hll, &gp, &gl);
    else if (form == Form::kScalar)
      r = slamjac::ReprojectionErrorSe3LeftLinearizationScalarWeight(x.R, x.t, x.X, x.p, x.k, w, &c, &Hpp,
                                                                     &Hpl, &Hll, &gp, &gl);
    else
      r = slamjac::ReprojectionErrorSe3LeftLinearizationSqrtInfo(x.R, x.t, x.X, x.p, x.k, W, &c, &Hpp, &Hpl,
                                                                 &Hll, &gp, &gl);
    return Assemble<M, NA, NB>(r, c, Hpp, Hpl, Hll, gp, gl);
  }
  static In<double> RetractA(const In<double>& x, const Vec6<double>& d) {
    In<double> y = x;
    const Pose<double> T = Se3RetractLeft<double>({x.R, x.t}, d);
    y.R = T.R;
    y.t = T.t;
    return y;
  }
  static In<double> RetractB(const In<double>& x, const Vec3<double>& d) {
    In<double> y = x;
    y.X = AdditiveRetract<double, 3>(x.X, d);
    return y;
  }
};

// --- RelativePoseErrorSe3Right: J_i, J_j (se3_right on R, t) -------------------------
struct RelativePose {
  static constexpr int M = 6, NA = 6, NB = 6;
  template <typename S>
  struct In {
    Mat3<S> Ri, Rj, Rz;
    Vec3<S> ti, tj, tz;
    template <typename T>
    In<T> Cast() const {
      return {Ri.template cast<T>(), Rj.template cast<T>(), Rz.template cast<T>(),
              ti.template cast<T>(), tj.template cast<T>(), tz.template cast<T>()};
    }
  };
  static In<double> Sample(Sampler& s, int i) {
    In<double> x;
    x.Ri = s.Rotation();
    x.Rj = s.Rotation();
    x.ti = s.UniformVector<3>(-3.0, 3.0);
    x.tj = s.UniformVector<3>(-3.0, 3.0);
    // z_ij = x_i⁻¹·x_j·Exp(ε)⁻¹ with an error of angle up to 1.5 rad
    Vec6<double> eps;
    eps << s.RotationVector(std::min(1.5, s.StratifiedAngle(i))), s.UniformVector<3>(-0.5, 0.5);
    const Pose<double> xi{x.Ri, x.ti}, xj{x.Rj, x.tj}, E = Se3Exp<double>(eps);
    const Pose<double> xi_inv{xi.R.transpose(), -(xi.R.transpose() * xi.t)};
    const Pose<double> E_inv{E.R.transpose(), -(E.R.transpose() * E.t)};
    const Pose<double> z = xi_inv * xj * E_inv;
    x.Rz = z.R;
    x.tz = z.t;
    return x;
  }
  template <typename S>
  static void Kernel(const In<S>& x, Mat<S, M, 1>* e, Mat<S, M, NA + NB>* J) {
    Mat<S, 6, 6> Ji, Jj;
    *e = slamjac::RelativePoseErrorSe3Right(x.Ri, x.ti, x.Rj, x.tj, x.Rz, x.tz, &Ji, &Jj);
    *J << Ji, Jj;
  }
  template <typename S>
  static Outputs<M, NA, NB> Fused(const In<S>& x, Form form, S w, const Mat<S, M, M>& W) {
    Mat<S, 1, 1> c;
    Mat<S, 6, 6> Hii, Hij, Hjj;
    Mat<S, 6, 1> gi, gj, r;
    if (form == Form::kNone)
      r = slamjac::RelativePoseErrorSe3RightLinearization(x.Ri, x.ti, x.Rj, x.tj, x.Rz, x.tz, &c, &Hii, &Hij,
                                                          &Hjj, &gi, &gj);
    else if (form == Form::kScalar)
      r = slamjac::RelativePoseErrorSe3RightLinearizationScalarWeight(x.Ri, x.ti, x.Rj, x.tj, x.Rz, x.tz, w, &c,
                                                                      &Hii, &Hij, &Hjj, &gi, &gj);
    else
      r = slamjac::RelativePoseErrorSe3RightLinearizationSqrtInfo(x.Ri, x.ti, x.Rj, x.tj, x.Rz, x.tz, W, &c,
                                                                  &Hii, &Hij, &Hjj, &gi, &gj);
    return Assemble<M, NA, NB>(r, c, Hii, Hij, Hjj, gi, gj);
  }
  static Pose<double> Retract(const Mat3<double>& R, const Vec3<double>& t, const Vec6<double>& d) {
    return Se3RetractRight<double>({R, t}, d);
  }
  static In<double> RetractA(const In<double>& x, const Vec6<double>& d) {
    In<double> y = x;
    const Pose<double> T = Retract(x.Ri, x.ti, d);
    y.Ri = T.R;
    y.ti = T.t;
    return y;
  }
  static In<double> RetractB(const In<double>& x, const Vec6<double>& d) {
    In<double> y = x;
    const Pose<double> T = Retract(x.Rj, x.tj, d);
    y.Rj = T.R;
    y.tj = T.t;
    return y;
  }
};

constexpr int kSamples = 16;
constexpr Form kForms[] = {Form::kNone, Form::kScalar, Form::kSqrtInfo};
constexpr const char* kFormNames[] = {"none", "scalar", "sqrt_info"};

// Every output against the reference from the kernel's own J, in Scalar S.
template <typename Case, typename S>
void CheckAgainstKernel(std::uint32_t seed) {
  constexpr int M = Case::M, NA = Case::NA, NB = Case::NB;
  Sampler s(seed);
  for (int i = 0; i < kSamples; ++i) {
    for (Form form : kForms) {
      const auto x = Case::Sample(s, i).template Cast<S>();
      const Weight<M> k = SampleWeight<M>(s, form);
      const S w = S(k.w);
      const Mat<S, M, M> W = k.W.template cast<S>();
      // the reference at the inputs exactly as the kernel sees them (a float rotation is
      // not quite orthonormal)
      const auto xd = x.template Cast<double>();
      const Mat<double, M, M> Wm = form == Form::kScalar
          ? Mat<double, M, M>(std::sqrt(double(w)) * Mat<double, M, M>::Identity())
          : form == Form::kSqrtInfo ? Mat<double, M, M>(W.template cast<double>().template triangularView<Eigen::Upper>())
                                    : Mat<double, M, M>::Identity();
      Mat<double, M, 1> e;
      Mat<double, M, NA + NB> J;
      Case::template Kernel<double>(xd, &e, &J);
      const auto ref = Reference<M, NA, NB>(e, J, Wm);
      const Outputs<M, NA, NB> got = Case::template Fused<S>(x, form, w, W);
      Floor floor;
      if (std::is_same<S, float>::value) {
        // In float, e and J carry the kernel's own rounding, relative to the size of the
        // terms they are computed from (poses, pixels), not to |e| and |J|: the fused
        // outputs may also be off by 8× what the kernel's float e and J give through an
        // exact product (a block's largest such error).
        Mat<S, M, 1> ef;
        Mat<S, M, NA + NB> Jf;
        Case::template Kernel<S>(x, &ef, &Jf);
        const Floor kernel = ErrorOf(Reference<M, NA, NB>(ef.template cast<double>(), Jf.template cast<double>(),
                                                          Wm).first, ref.first);
        floor = {8 * kernel.r, 8 * kernel.cost, 8 * kernel.H, 8 * kernel.g};
      }
      const std::string what = std::string(std::is_same<S, float>::value ? "float" : "double") + " sample " +
                               std::to_string(i) + " weight " + kFormNames[int(form)];
      ExpectClose(got, ref.first, ref.second, std::is_same<S, float>::value ? kRtolFloat : kRtolDouble, floor,
                  what.c_str());
    }
  }
}

// g against the central difference of the cost through each Jacobian's retraction.
template <typename Case>
void CheckGradientByFiniteDifferences(std::uint32_t seed) {
  constexpr int M = Case::M, NA = Case::NA, NB = Case::NB;
  Sampler s(seed);
  for (int i = 0; i < kSamples; ++i) {
    for (Form form : kForms) {
      const auto x = Case::Sample(s, i);
      const Weight<M> k = SampleWeight<M>(s, form);
      const auto cost = [&](const auto& y) {
        return Mat<double, 1, 1>(Case::template Fused<double>(y, form, k.w, k.W).cost);
      };
      const Mat<double, 1, NA> Da = RichardsonCentralDifference<1, NA>(
          [&](const Mat<double, NA, 1>& d) { return cost(Case::RetractA(x, d)); }, 1e-4);
      const Mat<double, 1, NB> Db = RichardsonCentralDifference<1, NB>(
          [&](const Mat<double, NB, 1>& d) { return cost(Case::RetractB(x, d)); }, 1e-4);
      Mat<double, NA + NB, 1> D;
      D << Da.transpose(), Db.transpose();
      const auto got = Case::template Fused<double>(x, form, k.w, k.W);
      // rounding of the differenced cost: ≈ 3·ε·cost/h; truncation h⁴·|c⁽⁵⁾| is far below
      const double tol = 1e-7 * (1.0 + got.g.cwiseAbs().maxCoeff() + got.cost);
      for (int j = 0; j < NA + NB; ++j)
        EXPECT_NEAR(got.g(j), D(j), tol) << "sample " << i << " weight " << kFormNames[int(form)] << " g(" << j
                                         << ")";
    }
  }
}

TEST(Linearization, ReprojectionSe3LeftDouble) { CheckAgainstKernel<Reprojection, double>(91u); }
TEST(Linearization, ReprojectionSe3LeftFloat) { CheckAgainstKernel<Reprojection, float>(92u); }
TEST(Linearization, ReprojectionSe3LeftGradientIsTheCostsDerivative) {
  CheckGradientByFiniteDifferences<Reprojection>(93u);
}
TEST(Linearization, RelativePoseSe3RightDouble) { CheckAgainstKernel<RelativePose, double>(94u); }
TEST(Linearization, RelativePoseSe3RightFloat) { CheckAgainstKernel<RelativePose, float>(95u); }
TEST(Linearization, RelativePoseSe3RightGradientIsTheCostsDerivative) {
  CheckGradientByFiniteDifferences<RelativePose>(96u);
}

}  // namespace linearization
}  // namespace slamjac_test
