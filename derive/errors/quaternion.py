"""Rotation of a point by a unit quaternion (notes §8.1, eqs 182–187): X' = q ⊗ X ⊗ q*.

Hamilton quaternions q = [w, x, y, z] = [w, v]. Four Jacobians of the same rotated
point, for four different ways of changing q — pick the one your state uses:

* ``J_q``: w.r.t. the raw coefficients, q ← q + δq (3×4, eq 184 both parts). Useful
  only with an explicit normalisation or a constraint; it is not a rotation update.
* ``J_v``: w.r.t. the vector part alone, v ← v + δv with w fixed (eq 184, ∂/∂v).
* ``J_theta_left``: q ← Exp(δθ) ⊗ q, = −[X']×.
* ``J_theta_right``: q ← q ⊗ Exp(δθ), = −R(q)·[X]×.

At q = identity, Exp(δθ) = [1, δθ/2] + O(|δθ|²), so J_v = 2·J_theta_left = 2·J_theta_right
= −2[X]× there (eq 186/187): the factor 2 is that of δv = δθ/2, the sign that of
∂(q ⊗ X ⊗ q*)/∂θ = −[X]× (a rotation of the point by δθ moves it by δθ × X = −[X]×·δθ).
"""

from __future__ import annotations

from .. import (QUAT_LEFT, QUAT_RIGHT, QUAT_VECTOR_ADDITIVE, Input, JacobianSpec, KernelSpec,
                euclidean, lie)

FAMILY = "quaternion"
SECTION = "8.1"


def rotate(q, X):
    """X' = q ⊗ [0; X] ⊗ q* (vector part); for a non-unit q it is |q|²·R(q/|q|)·X."""
    return lie.quat_rotate(q, X)


ROTATE_KERNEL = KernelSpec(
    name="QuaternionRotatePoint",
    snake_name="quaternion_rotate_point",
    family=FAMILY,
    summary="Point rotated by a unit quaternion, X' = q ⊗ X ⊗ q* (Hamilton, [w, x, y, z])",
    conventions=(
        "Output X' (no measurement). J_q: raw coefficients q ← q + δq (eq 184); J_v: vector part "
        "v ← v + δv, w fixed (eq 184); J_theta_left: q ← Exp(δθ) ⊗ q (global); J_theta_right: "
        "q ← q ⊗ Exp(δθ) (local); J_X: X ← X + δX. At q = identity J_v = 2·J_theta_{left,right} "
        "= −2[X]× (eqs 186, 187), the factor 2 being δv = δθ/2."
    ),
    section="8.1",
    equations=("182", "183", "184", "186", "187"),
    inputs=(Input("q", "quaternion", (4,), "unit quaternion [w, x, y, z] (C++: Eigen::Quaternion)"),
            Input("X", "vector", (3,), "the point X")),
    residual=rotate,
    residual_name="X_rot",
    main_role="value",
    output_docs=(("X_rot", "the rotated point X' = q ⊗ X ⊗ q*"),),
    jacobians=(
        JacobianSpec("J_q", ("q",), euclidean(4), "∂X'/∂[w, x, y, z]"),
        JacobianSpec("J_v", ("q",), QUAT_VECTOR_ADDITIVE, "∂X'/∂[x, y, z], w fixed"),
        JacobianSpec("J_theta_left", ("q",), QUAT_LEFT, "∂X'/∂δθ for q ← Exp(δθ) ⊗ q"),
        JacobianSpec("J_theta_right", ("q",), QUAT_RIGHT, "∂X'/∂δθ for q ← q ⊗ Exp(δθ)"),
        JacobianSpec("J_X", ("X",), euclidean(3), "∂X'/∂X = R(q)"),
    ),
    preconditions=(
        "q has unit norm for X' to be a rotation of X (a non-unit q scales X' by |q|²; nothing "
        "is normalised). Every finite input gives a finite result."
    ),
)

KERNELS = (ROTATE_KERNEL,)
