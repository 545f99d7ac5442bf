// Test-side numerics for checking slamjac kernels: retractions implemented
// independently of the generated code, a central finite-difference Jacobian, and
// deterministic samplers of valid inputs.
//
// Nothing here is derived from the generated kernels or from derive/: SO(3) Exp is
// Eigen::AngleAxis, SE(3) Exp is the matrix exponential of the 4×4 twist (Taylor series
// with scaling and squaring), so a wrong closed form in the generator cannot be copied
// into the reference.
//
// Conventions (docs: /work/shared/DESIGN.md): tangent vectors put rotation first,
// ξ = [ω; v]; "left" retractions are R ← Exp(δ)·R, T ← Exp(δξ)·T; "right" ones are
// R ← R·Exp(δ), T ← T·Exp(δξ), q ← q ⊗ Exp(δ). Quaternions are Hamilton
// (Eigen::Quaternion).
#pragma once

#include <cmath>
#include <cstdint>
#include <random>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace slamjac_test {

template <typename S>
using Vec2 = Eigen::Matrix<S, 2, 1>;
template <typename S>
using Vec3 = Eigen::Matrix<S, 3, 1>;
template <typename S>
using Vec4 = Eigen::Matrix<S, 4, 1>;
template <typename S>
using Vec6 = Eigen::Matrix<S, 6, 1>;
template <typename S>
using Mat3 = Eigen::Matrix<S, 3, 3>;
template <typename S>
using Mat4 = Eigen::Matrix<S, 4, 4>;

constexpr double kPi = 3.14159265358979323846;

// ---------------------------------------------------------------------------
// Lie groups, implemented independently of the generated code
// ---------------------------------------------------------------------------

// [w]× : the skew-symmetric matrix with hat(w)·x = w × x.
template <typename S>
Mat3<S> Hat(const Vec3<S>& w) {
  Mat3<S> W;
  W << S(0), -w(2), w(1),
       w(2), S(0), -w(0),
       -w(1), w(0), S(0);
  return W;
}

// SO(3) Exp through Eigen::AngleAxis (Rodrigues inside Eigen, not slamjac's code).
template <typename S>
Mat3<S> So3Exp(const Vec3<S>& w) {
  const S angle = w.norm();
  if (angle == S(0)) return Mat3<S>::Identity();
  return Eigen::AngleAxis<S>(angle, w / angle).toRotationMatrix();
}

// Unit quaternion of Exp(w).
template <typename S>
Eigen::Quaternion<S> QuatExp(const Vec3<S>& w) {
  const S angle = w.norm();
  if (angle == S(0)) return Eigen::Quaternion<S>::Identity();
  return Eigen::Quaternion<S>(Eigen::AngleAxis<S>(angle, w / angle));
}

// Matrix exponential of a small square matrix: Taylor series of exp(A / 2^s) with
// ‖A / 2^s‖₁ ≤ 1/2, then s squarings. 20 terms leave a remainder below
// 0.5^21 / 21! ≈ 1e-26, far under double rounding.
template <typename S, int N>
Eigen::Matrix<S, N, N> Expm(const Eigen::Matrix<S, N, N>& A) {
  using M = Eigen::Matrix<S, N, N>;
  S norm = A.cwiseAbs().colwise().sum().maxCoeff();
  int squarings = 0;
  S scale = S(1);
  while (norm > S(0.5)) {
    norm /= S(2);
    scale /= S(2);
    ++squarings;
  }
  const M B = A * scale;
  M term = M::Identity();
  M sum = M::Identity();
  for (int k = 1; k <= 20; ++k) {
    term = (term * B) / S(k);
    sum += term;
  }
  for (int i = 0; i < squarings; ++i) sum = (sum * sum).eval();
  return sum;
}

// A rigid transform x ↦ R·x + t.
template <typename S>
struct Pose {
  Mat3<S> R;
  Vec3<S> t;
  Pose operator*(const Pose& o) const { return {R * o.R, R * o.t + t}; }
};

// ξ^ = [[ω]× v; 0 0] for ξ = [ω; v].
template <typename S>
Mat4<S> Se3Hat(const Vec6<S>& xi) {
  Mat4<S> X = Mat4<S>::Zero();
  X.template topLeftCorner<3, 3>() = Hat<S>(xi.template head<3>());
  X.template topRightCorner<3, 1>() = xi.template tail<3>();
  return X;
}

// SE(3) Exp(ξ) = expm(ξ^): the definition, with no closed-form Jacobian J_l involved.
template <typename S>
Pose<S> Se3Exp(const Vec6<S>& xi) {
  const Mat4<S> T = Expm<S, 4>(Se3Hat<S>(xi));
  return {T.template topLeftCorner<3, 3>(), T.template topRightCorner<3, 1>()};
}

// --- Retractions. Each applies a perturbation δ exactly as a kernel's doc states. ---

// R ← Exp(δ)·R
template <typename S>
Mat3<S> So3RetractLeft(const Mat3<S>& R, const Vec3<S>& d) {
  return So3Exp<S>(d) * R;
}
// R ← R·Exp(δ)
template <typename S>
Mat3<S> So3RetractRight(const Mat3<S>& R, const Vec3<S>& d) {
  return R * So3Exp<S>(d);
}
// T ← Exp(δξ)·T, δξ = [δω; δv]: R ← Exp(δω)R, t ← Exp(δω)t + J_l(δω)δv.
template <typename S>
Pose<S> Se3RetractLeft(const Pose<S>& T, const Vec6<S>& d) {
  return Se3Exp<S>(d) * T;
}
// T ← T·Exp(δξ), δξ = [δω; δv]: R ← R·Exp(δω), t ← t + R·J_l(δω)δv.
template <typename S>
Pose<S> Se3RetractRight(const Pose<S>& T, const Vec6<S>& d) {
  return T * Se3Exp<S>(d);
}
// q ← Exp(δ) ⊗ q (Hamilton).
template <typename S>
Eigen::Quaternion<S> QuatRetractLeft(const Eigen::Quaternion<S>& q, const Vec3<S>& d) {
  return QuatExp<S>(d) * q;
}
// q ← q ⊗ Exp(δ) (Hamilton). The notes' small-angle δq = [1, δθ/2] agrees with Exp(δ)
// to first order, so it has the same Jacobian at δ = 0; QuatRetractRightSmallAngle
// applies it literally (unnormalised) for kernels documented that way.
template <typename S>
Eigen::Quaternion<S> QuatRetractRight(const Eigen::Quaternion<S>& q, const Vec3<S>& d) {
  return q * QuatExp<S>(d);
}
template <typename S>
Eigen::Quaternion<S> QuatRetractRightSmallAngle(const Eigen::Quaternion<S>& q,
                                                const Vec3<S>& d) {
  return q * Eigen::Quaternion<S>(S(1), d(0) / S(2), d(1) / S(2), d(2) / S(2));
}
// x ← x + δ
template <typename S, int N>
Eigen::Matrix<S, N, 1> AdditiveRetract(const Eigen::Matrix<S, N, 1>& x,
                                       const Eigen::Matrix<S, N, 1>& d) {
  return x + d;
}

// ---------------------------------------------------------------------------
// Central finite differences
// ---------------------------------------------------------------------------

// J(:, k) = (f(h·e_k) − f(−h·e_k)) / (2h), where f maps a tangent perturbation
// δ ∈ R^N to a residual in R^M (f must apply the retraction itself, so the derivative
// is taken in exactly the kernel's convention). Truncation error ≈ h²/6·|f'''|,
// rounding error ≈ ε·|f|/h. M and N may be Eigen::Dynamic: then n gives N, and M is the
// size of f's result (one instantiation for every size, where compile time matters).
template <int M, int N, typename S, typename F>
Eigen::Matrix<S, M, N> CentralDifference(const F& f, S h, Eigen::Index n = N) {
  Eigen::Matrix<S, M, N> J;
  for (Eigen::Index k = 0; k < n; ++k) {
    Eigen::Matrix<S, N, 1> d = Eigen::Matrix<S, N, 1>::Zero(n);
    d(k) = h;
    const Eigen::Matrix<S, M, 1> plus = f(d);
    d(k) = -h;
    const Eigen::Matrix<S, M, 1> minus = f(d);
    if (k == 0) J.resize(plus.size(), n);
    J.col(k) = (plus - minus) / (S(2) * h);
  }
  return J;
}

// One Richardson step on the central difference, D = (4·C(h/2) − C(h))/3: the h² term
// cancels, leaving h⁴/480·|f⁽⁵⁾| truncation and ≈ 3·ε·|f|/h rounding. For residuals whose
// third derivative is too large for the plain difference at the one step every tangent
// coordinate shares (opt-in per kernel: KernelTolerance<K, S>::kRichardson).
template <int M, int N, typename S, typename F>
Eigen::Matrix<S, M, N> RichardsonCentralDifference(const F& f, S h) {
  return (S(4) * CentralDifference<M, N>(f, h / S(2)) - CentralDifference<M, N>(f, h)) / S(3);
}

// ---------------------------------------------------------------------------
// Deterministic sampling
// ---------------------------------------------------------------------------

// Built directly on std::mt19937's output (fully specified by the standard), not on
// <random>'s distributions (implementation-defined), so a given seed gives the same
// samples with every standard library.
class Sampler {
 public:
  static constexpr std::uint32_t kDefaultSeed = 20240611u;

  explicit Sampler(std::uint32_t seed = kDefaultSeed) : engine_(seed) {}

  // Uniform in [0, 1) with 53 random bits.
  double Uniform01() {
    const std::uint64_t a = engine_() >> 5;  // 27 bits
    const std::uint64_t b = engine_() >> 6;  // 26 bits
    return static_cast<double>((a << 26) | b) * (1.0 / 9007199254740992.0);
  }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform01(); }
  // Standard normal (Box–Muller).
  double Normal() {
    const double u1 = 1.0 - Uniform01();  // (0, 1]
    const double u2 = Uniform01();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
  }
  template <int N>
  Eigen::Matrix<double, N, 1> UniformVector(double lo, double hi) {
    Eigen::Matrix<double, N, 1> v;
    for (int i = 0; i < N; ++i) v(i) = Uniform(lo, hi);
    return v;
  }
  Vec3<double> UnitVector() {
    Vec3<double> v;
    do {
      v << Normal(), Normal(), Normal();
    } while (v.norm() < 1e-6);
    return v.normalized();
  }
  // Uniform on SO(3): a normalised 4-D Gaussian.
  Eigen::Quaterniond UnitQuaternion() {
    Vec4<double> v;
    do {
      v << Normal(), Normal(), Normal(), Normal();
    } while (v.norm() < 1e-6);
    v.normalize();
    return Eigen::Quaterniond(v(0), v(1), v(2), v(3));
  }
  Mat3<double> Rotation() { return UnitQuaternion().toRotationMatrix(); }

  // Rotation angles stratified by sample index so that every test run visits:
  // exactly 0, 1e-8, 1e-4, small angles, angles below and around 1 rad (where
  // series/closed-form branches of the kernels switch on θ² < 1), large angles, and
  // angles near π.
  static constexpr int kAngleStrata = 8;
  double StratifiedAngle(int i) {
    switch (((i % kAngleStrata) + kAngleStrata) % kAngleStrata) {
      case 0: return 0.0;
      case 1: return 1e-8;
      case 2: return 1e-4;
      case 3: return Uniform(1e-3, 0.1);
      case 4: return Uniform(0.1, 1.0);
      case 5: return 1.0 + Uniform(-1e-3, 1e-3);  // straddles the θ² < 1 switch
      case 6: return Uniform(1.0, 3.0);
      default: return Uniform(3.0, kPi);
    }
  }
  Vec3<double> RotationVector(double angle) { return angle * UnitVector(); }
  Vec3<double> StratifiedRotationVector(int i) { return RotationVector(StratifiedAngle(i)); }

  // Pinhole intrinsics [fx, fy, cx, cy].
  Vec4<double> Intrinsics() {
    return Vec4<double>(Uniform(300, 800), Uniform(300, 800), Uniform(200, 400),
                        Uniform(200, 400));
  }
  // A camera-frame point with depth in [z_min, z_max] and |X/Z|, |Y/Z| ≤ half_tan_fov.
  Vec3<double> PointInFront(double z_min = 1.0, double z_max = 10.0,
                            double half_tan_fov = 0.6) {
    const double z = Uniform(z_min, z_max);
    return Vec3<double>(Uniform(-half_tan_fov, half_tan_fov) * z,
                        Uniform(-half_tan_fov, half_tan_fov) * z, z);
  }

  std::mt19937& engine() { return engine_; }

 private:
  std::mt19937 engine_;
};

// ---------------------------------------------------------------------------
// Camera reference (independent of the generated code)
// ---------------------------------------------------------------------------

// π(X') = [fx X'/Z' + cx, fy Y'/Z' + cy]
template <typename S>
Vec2<S> PinholeProject(const Vec3<S>& Xc, const Vec4<S>& intrinsics) {
  return Vec2<S>(intrinsics(0) * Xc(0) / Xc(2) + intrinsics(2),
                 intrinsics(1) * Xc(1) / Xc(2) + intrinsics(3));
}

}  // namespace slamjac_test

// ---------------------------------------------------------------------------
// 3D lines in orthonormal representation (U, W) ∈ SO(3) × SO(2), notes §6.3
// ---------------------------------------------------------------------------
namespace slamjac_test {

// "line_orthonormal": U ← U·Exp(δθ), W ← W·R(δφ) for δ = [δθ; δφ] ∈ R⁴, with W =
// [[w1, −w2], [w2, w1]] stored as its first column w (Exp: Eigen::AngleAxis, R(δφ) from
// Eigen::Rotation2D — nothing from the generated code).
template <typename S>
void LineOrthonormalRetract(Mat3<S>& U, Vec2<S>& w, const Vec4<S>& d) {
  U = So3RetractRight<S>(U, d.template head<3>());
  Eigen::Matrix<S, 2, 2> W;
  W << w(0), -w(1),
       w(1), w(0);
  w = (W * Eigen::Rotation2D<S>(d(3)).toRotationMatrix()).col(0);
}

}  // namespace slamjac_test
