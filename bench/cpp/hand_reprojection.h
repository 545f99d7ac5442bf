// Hand-written, g2o-style twins of the generated reprojection kernels: the reference a
// careful person would write, used by bench/ to judge the generated code. Not part of the
// library; same signatures and conventions as the generated kernels:
//
//   e = p − π(X'),   X' = R·X + t = [x, y, z],   π(X') = [fx·x/z + cx, fy·y/z + cy]
//   dπ/dX' = [[fx/z, 0, −fx·x/z²], [0, fy/z, −fy·y/z²]]
//
// HandReprojectionSe3Left — SE(3) left perturbation T ← Exp(δξ)·T, δξ = [δω; δv]:
//   dX'/dδω = −[X']×,  dX'/dδv = I, so J_pose = dπ/dX'·[X']× | −dπ/dX':
//   [ fx·x·y/z²     −fx(1 + x²/z²)   fx·y/z   −fx/z    0      fx·x/z² ]
//   [ fy(1 + y²/z²) −fy·x·y/z²       −fy·x/z    0     −fy/z   fy·y/z² ]
// HandReprojectionSo3xR3Left — R ← Exp(δw)·R, t ← t + δt: dX'/dδw = −[R·X]×, so with
//   R·X = [a, b, c] the rotation block is dπ/dX'·[R·X]×:
//   [ fx·x·b/z²          −fx(c/z + x·a/z²)   fx·b/z ]
//   [ fy(c/z + y·b/z²)   −fy·y·a/z²          −fy·a/z ]
//   and the translation block equals the SE(3) one.
// Both: J_point = −dπ/dX'·R = −[[fx/z, 0, −fx·x/z²], [0, fy/z, −fy·y/z²]]·R.
//
// "Careful" means: one division (z_inv), x/z and y/z formed once, dπ/dX' formed once and
// reused for the translation block and J_point, unrequested Jacobians skipped.
#pragma once

#include <Eigen/Core>

namespace bench_hand {

template <typename Scalar>
Eigen::Matrix<Scalar, 2, 1> HandReprojectionSe3Left(
    const Eigen::Matrix<Scalar, 3, 3>& R, const Eigen::Matrix<Scalar, 3, 1>& t,
    const Eigen::Matrix<Scalar, 3, 1>& X, const Eigen::Matrix<Scalar, 2, 1>& p,
    const Eigen::Matrix<Scalar, 4, 1>& intrinsics,
    Eigen::Matrix<Scalar, 2, 6>* J_pose = nullptr,
    Eigen::Matrix<Scalar, 2, 3>* J_point = nullptr) {
  const Scalar fx = intrinsics(0), fy = intrinsics(1), cx = intrinsics(2), cy = intrinsics(3);
  // X' = R X + t
  const Scalar x = R(0, 0) * X(0) + R(0, 1) * X(1) + R(0, 2) * X(2) + t(0);
  const Scalar y = R(1, 0) * X(0) + R(1, 1) * X(1) + R(1, 2) * X(2) + t(1);
  const Scalar z = R(2, 0) * X(0) + R(2, 1) * X(1) + R(2, 2) * X(2) + t(2);
  const Scalar z_inv = Scalar(1) / z;
  const Scalar xz = x * z_inv;          // x/z
  const Scalar yz = y * z_inv;          // y/z
  Eigen::Matrix<Scalar, 2, 1> e;
  e(0) = p(0) - (fx * xz + cx);
  e(1) = p(1) - (fy * yz + cy);
  if (J_pose == nullptr && J_point == nullptr) return e;
  const Scalar fx_z = fx * z_inv;       // fx/z
  const Scalar fy_z = fy * z_inv;       // fy/z
  const Scalar fxx_z2 = fx_z * xz;      // fx x/z²
  const Scalar fyy_z2 = fy_z * yz;      // fy y/z²
  if (J_pose != nullptr) {
    Eigen::Matrix<Scalar, 2, 6>& J = *J_pose;
    J(0, 0) = fxx_z2 * y;               //  fx x y/z²
    J(0, 1) = -fx - fxx_z2 * x;         // −fx (1 + x²/z²)
    J(0, 2) = fx_z * y;                 //  fx y/z
    J(0, 3) = -fx_z;                    // −fx/z
    J(0, 4) = Scalar(0);
    J(0, 5) = fxx_z2;                   //  fx x/z²
    J(1, 0) = fy + fyy_z2 * y;          //  fy (1 + y²/z²)
    J(1, 1) = -fyy_z2 * x;              // −fy x y/z²
    J(1, 2) = -fy_z * x;                // −fy x/z
    J(1, 3) = Scalar(0);
    J(1, 4) = -fy_z;                    // −fy/z
    J(1, 5) = fyy_z2;                   //  fy y/z²
  }
  if (J_point != nullptr) {
    Eigen::Matrix<Scalar, 2, 3>& J = *J_point;
    // Entry by entry (a loop here gets vectorised behind a runtime alias check of J
    // against R, which costs more than it saves for six entries).
    J(0, 0) = fxx_z2 * R(2, 0) - fx_z * R(0, 0);
    J(0, 1) = fxx_z2 * R(2, 1) - fx_z * R(0, 1);
    J(0, 2) = fxx_z2 * R(2, 2) - fx_z * R(0, 2);
    J(1, 0) = fyy_z2 * R(2, 0) - fy_z * R(1, 0);
    J(1, 1) = fyy_z2 * R(2, 1) - fy_z * R(1, 1);
    J(1, 2) = fyy_z2 * R(2, 2) - fy_z * R(1, 2);
  }
  return e;
}

template <typename Scalar>
Eigen::Matrix<Scalar, 2, 1> HandReprojectionSo3xR3Left(
    const Eigen::Matrix<Scalar, 3, 3>& R, const Eigen::Matrix<Scalar, 3, 1>& t,
    const Eigen::Matrix<Scalar, 3, 1>& X, const Eigen::Matrix<Scalar, 2, 1>& p,
    const Eigen::Matrix<Scalar, 4, 1>& intrinsics,
    Eigen::Matrix<Scalar, 2, 6>* J_pose = nullptr,
    Eigen::Matrix<Scalar, 2, 3>* J_point = nullptr) {
  const Scalar fx = intrinsics(0), fy = intrinsics(1), cx = intrinsics(2), cy = intrinsics(3);
  // R X = [a, b, c];  X' = R X + t = [x, y, z]
  const Scalar a = R(0, 0) * X(0) + R(0, 1) * X(1) + R(0, 2) * X(2);
  const Scalar b = R(1, 0) * X(0) + R(1, 1) * X(1) + R(1, 2) * X(2);
  const Scalar c = R(2, 0) * X(0) + R(2, 1) * X(1) + R(2, 2) * X(2);
  const Scalar x = a + t(0), y = b + t(1), z = c + t(2);
  const Scalar z_inv = Scalar(1) / z;
  const Scalar xz = x * z_inv;
  const Scalar yz = y * z_inv;
  Eigen::Matrix<Scalar, 2, 1> e;
  e(0) = p(0) - (fx * xz + cx);
  e(1) = p(1) - (fy * yz + cy);
  if (J_pose == nullptr && J_point == nullptr) return e;
  const Scalar fx_z = fx * z_inv;
  const Scalar fy_z = fy * z_inv;
  const Scalar fxx_z2 = fx_z * xz;      // fx x/z²
  const Scalar fyy_z2 = fy_z * yz;      // fy y/z²
  if (J_pose != nullptr) {
    Eigen::Matrix<Scalar, 2, 6>& J = *J_pose;
    J(0, 0) = fxx_z2 * b;               //  fx x b/z²
    J(0, 1) = -fx_z * c - fxx_z2 * a;   // −fx (c/z + x a/z²)
    J(0, 2) = fx_z * b;                 //  fx b/z
    J(0, 3) = -fx_z;
    J(0, 4) = Scalar(0);
    J(0, 5) = fxx_z2;
    J(1, 0) = fy_z * c + fyy_z2 * b;    //  fy (c/z + y b/z²)
    J(1, 1) = -fyy_z2 * a;              // −fy y a/z²
    J(1, 2) = -fy_z * a;                // −fy a/z
    J(1, 3) = Scalar(0);
    J(1, 4) = -fy_z;
    J(1, 5) = fyy_z2;
  }
  if (J_point != nullptr) {
    Eigen::Matrix<Scalar, 2, 3>& J = *J_point;
    // Entry by entry (a loop here gets vectorised behind a runtime alias check of J
    // against R, which costs more than it saves for six entries).
    J(0, 0) = fxx_z2 * R(2, 0) - fx_z * R(0, 0);
    J(0, 1) = fxx_z2 * R(2, 1) - fx_z * R(0, 1);
    J(0, 2) = fxx_z2 * R(2, 2) - fx_z * R(0, 2);
    J(1, 0) = fyy_z2 * R(2, 0) - fy_z * R(1, 0);
    J(1, 1) = fyy_z2 * R(2, 1) - fy_z * R(1, 1);
    J(1, 2) = fyy_z2 * R(2, 2) - fy_z * R(1, 2);
  }
  return e;
}

}  // namespace bench_hand
