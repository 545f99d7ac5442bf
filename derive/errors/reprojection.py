"""Reprojection error (notes §3, eqs 32–65): e = p − π(R·X + t).

Three kernels share the residual and differ only in how the pose is perturbed:

* ``ReprojectionErrorSo3xR3Left`` — the update the notes state in eq 43:
  R ← Exp(δw)·R and t ← t + δt, independently. Then ∂X'/∂δw = −[R·X]×.
* ``ReprojectionErrorSe3Left`` — the pose as one SE(3) element, T ← Exp(δξ)·T. Then
  ∂X'/∂δω = −[X']×, the form of eqs 59/60 (X' = R·X + t).
* ``ReprojectionErrorRotvec`` — rotation stored as a rotation vector w and updated
  additively, w ← w + δw (the "Lie algebra update" [1] of eqs 52/54). Then
  ∂X'/∂w = −[R·X]×·J_l(w).
"""

from __future__ import annotations

from .. import (SE3_LEFT, Input, JacobianSpec, KernelSpec, SO3xR3_LEFT, camera, euclidean,
                euclidean_stack, let, lie)

FAMILY = "reprojection"
SECTION = "3"

_POINT = Input("X", "vector", (3,), "world point X_j")
_OBS = Input("p", "vector", (2,), "observed pixel p_ij = [u, v]")
_K = Input("intrinsics", "intrinsics", (4,), "pinhole intrinsics [fx, fy, cx, cy]")
_R = Input("R", "rotation", (3, 3), "rotation R_i (world → camera), a proper rotation matrix")
_T = Input("t", "vector", (3,), "translation t_i (world → camera)")
_W = Input("w", "vector", (3,), "rotation vector w with R = Exp(w) (world → camera)")

_PRECONDITIONS = (
    "R is a proper rotation; the point is in front of the camera, Z' = (R·X + t)_z > 0. "
    "At Z' = 0 the result is not finite (division by zero); Z' < 0 gives the finite "
    "but meaningless projection of a point behind the camera."
)


# Where `slamjac verify` samples: in front of the camera, Z' = (R·X + t)_z > 0.1.
_DOMAIN = ("X_cam[2] > 0.1",)


def reprojection_residual(R, t, X, p, intrinsics):
    """e = p − π_k(π_h(R·X + t)) (eq 33), with X_rot = R·X and X' = X_rot + t named."""
    X_rot = let("X_rot", R * X)
    X_cam = let("X_cam", X_rot + t)
    return p - camera.project(X_cam, intrinsics)


def _residual_rotvec(w, t, X, p, intrinsics):
    return reprojection_residual(let("R", lie.so3_exp(w)), t, X, p, intrinsics)


_J_POINT = JacobianSpec("J_point", ("X",), euclidean(3), "∂e/∂X, X ← X + δX (eq 65 without the sign convention)")

SO3xR3_LEFT_KERNEL = KernelSpec(
    name="ReprojectionErrorSo3xR3Left",
    snake_name="reprojection_error_so3xr3_left",
    family=FAMILY,
    summary="Reprojection error e = p − π(R·X + t) with pose Jacobian for R ← Exp(δw)·R, t ← t + δt",
    conventions=(
        "Residual measured − predicted (eq 33). J_pose = ∂e/∂[δw; δt] for the update of eq 43: "
        "R ← Exp(δw)·R, t ← t + δt (rotation and translation perturbed independently). "
        "J_point = ∂e/∂X for X ← X + δX."
    ),
    section="3.1",
    equations=("33", "43", "46", "47", "48", "57", "63", "65"),
    inputs=(_R, _T, _POINT, _OBS, _K),
    residual=reprojection_residual,
    residual_name="e",
    jacobians=(
        JacobianSpec("J_pose", ("R", "t"), SO3xR3_LEFT, "∂e/∂[δw; δt]"),
        _J_POINT,
    ),
    preconditions=_PRECONDITIONS,
    domain=_DOMAIN,
    linearization=("none", "scalar", "sqrt_info"),   # an error term (docs/linearization.md)
)

SE3_LEFT_KERNEL = KernelSpec(
    name="ReprojectionErrorSe3Left",
    snake_name="reprojection_error_se3_left",
    family=FAMILY,
    summary="Reprojection error e = p − π(R·X + t) with pose Jacobian for T ← Exp(δξ)·T",
    conventions=(
        "Residual measured − predicted (eq 33). J_pose = ∂e/∂δξ, δξ = [δω; δv], for the SE(3) "
        "left perturbation T ← Exp(δξ)·T (the sense of eqs 59/60 and 77): the rotation block is "
        "built from −[X']×, X' = R·X + t. J_point = ∂e/∂X for X ← X + δX."
    ),
    section="3.1.2",
    equations=("33", "46", "47", "59", "60", "63", "65"),
    inputs=(_R, _T, _POINT, _OBS, _K),
    residual=reprojection_residual,
    residual_name="e",
    jacobians=(
        JacobianSpec("J_pose", ("R", "t"), SE3_LEFT, "∂e/∂δξ"),
        _J_POINT,
    ),
    preconditions=_PRECONDITIONS,
    domain=_DOMAIN,
    linearization=("none", "scalar", "sqrt_info"),   # an error term (docs/linearization.md)
)

ROTVEC_KERNEL = KernelSpec(
    name="ReprojectionErrorRotvec",
    snake_name="reprojection_error_rotvec",
    family=FAMILY,
    summary="Reprojection error e = p − π(Exp(w)·X + t) with Jacobian w.r.t. the rotation vector w itself",
    conventions=(
        "Residual measured − predicted (eq 33). J_pose = ∂e/∂[w; t] for the additive update "
        "w ← w + δw, t ← t + δt (the Lie-algebra update [1] of eq 52); its rotation block "
        "involves the left Jacobian J_l(w) (eq 54). J_point = ∂e/∂X for X ← X + δX."
    ),
    section="3.1.2",
    equations=("33", "52", "53", "54"),
    inputs=(_W, _T, _POINT, _OBS, _K),
    residual=_residual_rotvec,
    residual_name="e",
    jacobians=(
        JacobianSpec("J_pose", ("w", "t"), euclidean_stack(3, 3), "∂e/∂[w; t]"),
        _J_POINT,
    ),
    preconditions=(
        "Any rotation vector w (angle 0 included: the coefficients switch to their Taylor "
        "series below 1 rad); Z' > 0 as for the other reprojection kernels. The map w → Exp(w) "
        "is not injective beyond |w| = π; J_l(w) is singular at |w| = 2π."
    ),
    domain=_DOMAIN,
    linearization=("none", "scalar", "sqrt_info"),   # an error term (docs/linearization.md)
)

KERNELS = (SO3xR3_LEFT_KERNEL, SE3_LEFT_KERNEL, ROTVEC_KERNEL)
