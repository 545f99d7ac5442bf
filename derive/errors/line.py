"""Line reprojection error with Plücker lines and their orthonormal representation (notes §6).

A 3D line is L = [m; d] (eq 127): d its direction, m = p × d its moment for any point p
on it; m ⊥ d (the Klein constraint), defined up to scale. World → camera with the
pose T_cw = (R, t) (X_c = R·X_w + t) is

    m_c = R·m_w + [t]×·R·d_w,   d_c = R·d_w,

the projection is l = K_L·m_c with K_L = det(K)·K⁻ᵀ (eqs 129–130), and the residual is
the distance of the observed end points x_s, x_e (pixels, used as [u, v, 1]) to l,
e = [x_sᵀl, x_eᵀl] / √(l1² + l2²) (eq 131).

For optimisation the line is (U, W) ∈ SO(3)×SO(2) (eqs 132–135): U = [m/|m|, d/|d|,
m×d/|m×d|], W = [[w1, −w2], [w2, w1]] with (w1, w2) = (|m|, |d|)/√(|m|² + |d|²), stored
as w = [w1, w2]; back to Plücker, L = [w1·u1; w2·u2]. The 4-dof update is
U ← U·Exp(δθ), W ← W·R(δφ).
"""

from __future__ import annotations

import sympy as sp

from .. import (LINE_ORTHONORMAL, SE3_LEFT, SE3_RIGHT, Input, JacobianSpec, KernelSpec, camera,
                euclidean, let, lie)

FAMILY = "line"
SECTION = "6"

_U = Input("U", "rotation", (3, 3), "line rotation U ∈ SO(3) of the orthonormal representation")
_W = Input("w", "vector", (2,), "first column [w1, w2] = [cos φ, sin φ] of W ∈ SO(2)", domain="unit")
_R = Input("R", "rotation", (3, 3), "camera rotation R_cw (world → camera)")
_T = Input("t", "vector", (3,), "camera translation t_cw (world → camera)")
_K = Input("intrinsics", "intrinsics", (4,), "pinhole intrinsics [fx, fy, cx, cy]")
_XS = Input("x_s", "vector", (2,), "observed start point [u, v] of the line segment (used as [u, v, 1])")
_XE = Input("x_e", "vector", (2,), "observed end point [u, v] of the line segment")
_L = Input("L", "vector", (6,), "Plücker line [m; d] (moment, direction), m ⊥ d")

_DEGENERATE = (
    "A line through the camera centre projects to l with l1² + l2² = 0: the residual and "
    "its Jacobians are then not finite (inf or NaN); so does a line in the camera's principal "
    "plane Z_c = 0 that misses the centre (e = ±inf). Check l1² + l2² > 0 before use."
)


def line_intrinsics(intrinsics) -> sp.Matrix:
    """K_L = det(K)·K⁻ᵀ = [[fy, 0, 0], [0, fx, 0], [−fy·cx, −fx·cy, fx·fy]] (eq 130)."""
    K = camera.intrinsics_matrix(intrinsics)
    return (K.det() * K.inv().T).applyfunc(sp.simplify)


def plucker_from_orthonormal(U, w) -> sp.Matrix:
    """L = [w1·u1; w2·u2] (eq 135)."""
    return sp.Matrix.vstack(w[0] * U[:, 0], w[1] * U[:, 1])


def plucker_transform(L, R, t) -> sp.Matrix:
    """L_c = [[R, [t]×·R], [0, R]]·L_w for X_c = R·X_w + t."""
    m, d = L[0:3, 0], L[3:6, 0]
    Rd = let("d_c", R * d)                 # named: the moment reuses it, as does a hand derivation
    return sp.Matrix.vstack(R * m + lie.hat(t) * Rd, Rd)


def line_residual(U, w, R, t, intrinsics, x_s, x_e):
    L_w = let("L_w", plucker_from_orthonormal(U, w))
    L_c = let("L_c", plucker_transform(L_w, R, t))
    l = let("l", line_intrinsics(intrinsics) * L_c[0:3, 0])
    inv_norm = let("inv_norm", sp.Matrix([1 / sp.sqrt(l[0] * l[0] + l[1] * l[1])]))[0]
    start = x_s[0] * l[0] + x_s[1] * l[1] + l[2]
    end = x_e[0] * l[0] + x_e[1] * l[1] + l[2]
    return sp.Matrix([start * inv_norm, end * inv_norm])


def _orthonormal_to_plucker(U, w):
    return plucker_from_orthonormal(U, w)


def _plucker_transform(L, R, t):
    return plucker_transform(L, R, t)


def _plucker_to_orthonormal(L):
    m, d = L[0:3, 0], L[3:6, 0]
    n_m = let("norm_m", sp.Matrix([sp.sqrt(m.dot(m))]))[0]
    n_d = let("norm_d", sp.Matrix([sp.sqrt(d.dot(d))]))[0]
    c = m.cross(d)
    n_c = sp.sqrt(c.dot(c))
    U = sp.Matrix.hstack(m / n_m, d / n_d, c / n_c)
    s = 1 / sp.sqrt(n_m * n_m + n_d * n_d)
    return {"U": U, "w": sp.Matrix([n_m * s, n_d * s])}


_J_LINE = JacobianSpec("J_line", ("U", "w"), LINE_ORTHONORMAL, "∂/∂[δθ; δφ]")


def _line_kernel(name, snake, retraction, side_text):
    return KernelSpec(
        name=name, snake_name=snake, family=FAMILY,
        summary=f"Line reprojection error of a Plücker line (orthonormal representation), pose {side_text}",
        conventions=(
            "Residual e = [x_sᵀl, x_eᵀl]/√(l1² + l2²) (eq 131), signed point-to-line distances in "
            "pixels, l = K_L·m_c. J_line = ∂e/∂[δθ; δφ] for U ← U·Exp(δθ), W ← W·R(δφ) (§6.3); "
            f"J_pose = ∂e/∂δξ, δξ = [δω; δv], for T_cw ← {side_text}."
        ),
        section="6.4.1",
        equations=("127", "128", "129", "130", "131", "134", "135", "143", "144"),
        inputs=(_U, _W, _R, _T, _K, _XS, _XE),
        residual=line_residual, residual_name="e",
        jacobians=(_J_LINE, JacobianSpec("J_pose", ("R", "t"), retraction, "∂e/∂δξ")),
        preconditions="U a proper rotation, w a unit 2-vector, R a proper rotation. " + _DEGENERATE,
        linearization=("none", "scalar", "sqrt_info"),   # an error term (docs/linearization.md)
    )


LINE_LEFT_KERNEL = _line_kernel("LineReprojectionErrorSe3Left", "line_reprojection_error_se3_left",
                                SE3_LEFT, "Exp(δξ)·T_cw")
LINE_RIGHT_KERNEL = _line_kernel("LineReprojectionErrorSe3Right", "line_reprojection_error_se3_right",
                                 SE3_RIGHT, "T_cw·Exp(δξ)")

ORTHONORMAL_TO_PLUCKER_KERNEL = KernelSpec(
    name="OrthonormalToPlucker", snake_name="orthonormal_to_plucker", family=FAMILY,
    summary="Plücker line L = [w1·u1; w2·u2] from its orthonormal representation (U, W)",
    conventions="J_line = ∂L/∂[δθ; δφ] for U ← U·Exp(δθ), W ← W·R(δφ) (eq 135).",
    section="6.3", equations=("133", "134", "135"),
    inputs=(_U, _W), residual=_orthonormal_to_plucker, residual_name="L", main_role="value",
    output_docs=(("L", "the Plücker line [m; d]"),),
    jacobians=(JacobianSpec("J_line", ("U", "w"), LINE_ORTHONORMAL, "∂L/∂[δθ; δφ]"),),
    preconditions="U a proper rotation, w a unit 2-vector; the result satisfies mᵀd = 0 and "
                  "|L| = 1. Any finite input gives a finite result.",
)

PLUCKER_TO_ORTHONORMAL_KERNEL = KernelSpec(
    name="PluckerToOrthonormal", snake_name="plucker_to_orthonormal", family=FAMILY,
    summary="Orthonormal representation (U, w) of a Plücker line L = [m; d] (eqs 133–134)",
    conventions=(
        "U = [m/|m|, d/|d|, m×d/|m×d|], w = [|m|, |d|]/√(|m|² + |d|²) (the first column of W). "
        "Invariant to a positive scale of L; a negative scale flips the signs of u1 and u2 "
        "(m and d), so (U, w) and L agree in the sign of d."
    ),
    section="6.3", equations=("133", "134"),
    inputs=(_L,), residual=_plucker_to_orthonormal, residual_name="U", main_role="value",
    output_docs=(("U", "U = [m/|m|, d/|d|, m×d/|m×d|]"), ("w", "w = [|m|, |d|]/√(|m|² + |d|²)")),
    jacobians=(),
    preconditions="m ⊥ d (Klein constraint; not enforced: U is orthonormal only if it holds), "
                  "m ≠ 0 and d ≠ 0: a line through the origin (m = 0) or d = 0 gives NaN in U; w stays "
                  "finite unless L = 0.",
)


def _transform_kernel(name, snake, retraction, side_text):
    return KernelSpec(
        name=name, snake_name=snake, family=FAMILY,
        summary=f"Plücker line from world to camera, L_c = T_cw·L_w, pose {side_text}",
        conventions=(
            "L_c = [[R, [t]×·R], [0, R]]·L_w for X_c = R·X_w + t. J_L = ∂L_c/∂L_w; J_pose = "
            f"∂L_c/∂δξ, δξ = [δω; δv], for T_cw ← {side_text}."
        ),
        section="6.1", equations=("128",),
        inputs=(_L, _R, _T), residual=_plucker_transform, residual_name="L_c", main_role="value",
        output_docs=(("L_c", "the line in the camera frame"),),
        jacobians=(JacobianSpec("J_L", ("L",), euclidean(6), "∂L_c/∂L_w"),
                   JacobianSpec("J_pose", ("R", "t"), retraction, "∂L_c/∂δξ")),
        preconditions="R a proper rotation. Any finite input gives a finite result.",
    )


PLUCKER_TRANSFORM_LEFT_KERNEL = _transform_kernel(
    "PluckerTransformSe3Left", "plucker_transform_se3_left", SE3_LEFT, "Exp(δξ)·T_cw")
PLUCKER_TRANSFORM_RIGHT_KERNEL = _transform_kernel(
    "PluckerTransformSe3Right", "plucker_transform_se3_right", SE3_RIGHT, "T_cw·Exp(δξ)")

KERNELS = (LINE_LEFT_KERNEL, LINE_RIGHT_KERNEL, ORTHONORMAL_TO_PLUCKER_KERNEL,
           PLUCKER_TO_ORTHONORMAL_KERNEL, PLUCKER_TRANSFORM_LEFT_KERNEL, PLUCKER_TRANSFORM_RIGHT_KERNEL)
