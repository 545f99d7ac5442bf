"""Direct-method terms (notes §4, §8.2, §8.3): host-to-target warp and photometric error.

A host pixel p1 with inverse depth ρ is back-projected, moved by the relative pose
(R, t) from the host to the target camera and projected with the same intrinsics
c = [fx, fy, cx, cy] (eq 190):

    p2 = π(R·π⁻¹(p1, ρ) + t),   π⁻¹(p1, ρ) = K⁻¹·[u1, v1, 1] / ρ.

Because π is invariant to a positive scale, the kernels evaluate π(ρ·X') with
ρ·X' = R·K⁻¹·[p1; 1] + ρ·t (as DSO does): identical values and derivatives, and still
finite for a point at infinity (ρ = 0). The photometric error e = I1(p1) − I2(p2)
(eq 68) takes the target image's value and gradient at p2 from the caller.
"""

from __future__ import annotations

import sympy as sp

from .. import (SE3_LEFT, Input, JacobianSpec, KernelSpec, camera, euclidean, let,
                sampled_function)

FAMILY = "photometric"
SECTION = "4"

_R = Input("R", "rotation", (3, 3), "rotation of the host → target transform, a proper rotation")
_T = Input("t", "vector", (3,), "translation of the host → target transform")
_P1 = Input("p1", "vector", (2,), "host pixel p1 = [u1, v1]")
_RHO = Input("rho", "scalar", (), "inverse depth ρ = 1/Z of the point in the host camera",
             domain="positive")
_K = Input("intrinsics", "intrinsics", (4,), "pinhole intrinsics [fx, fy, cx, cy], shared by both cameras")
_I1 = Input("I1", "scalar", (), "host intensity I1(p1)")
_I2 = Input("I2", "scalar", (), "target intensity I2 sampled by the caller at the current p2")
_G2 = Input("grad_I2", "vector", (2,), "target image gradient [∂I2/∂u, ∂I2/∂v] at the current p2")

_PRECONDITIONS = (
    "R is a proper rotation; ρ ≥ 0 (ρ = 0: a point at infinity, still finite); the point is "
    "in front of the target camera, (R·K⁻¹·[p1; 1] + ρ·t)_z > 0, and fx, fy ≠ 0. At a zero "
    "target depth the result is not finite (division by zero); a negative one gives the finite "
    "but meaningless warp of a point behind the target camera."
)

# Where `slamjac verify` samples: the point in front of the target camera, ρ·Z' > 0.1.
_DOMAIN = ("X_s[2] > 0.1",)

_J_POSE = JacobianSpec("J_pose", ("R", "t"), SE3_LEFT, "∂/∂δξ for T ← Exp(δξ)·T (eqs 77, 93)")
_J_RHO = JacobianSpec("J_rho", ("rho",), euclidean(1), "∂/∂ρ for ρ ← ρ + δρ (eq 201)")
_J_K = JacobianSpec("J_intrinsics", ("intrinsics",), euclidean(4),
                    "∂/∂[fx, fy, cx, cy] through back-projection and projection (eq 190)")


def warp(R, t, p1, rho, intrinsics):
    """p2 = π(R·K⁻¹·[p1; 1] + ρ·t) = π(R·π⁻¹(p1, ρ) + t) for ρ > 0."""
    ray = let("ray", camera.unproject(p1, intrinsics))        # host bearing at depth 1
    X_s = let("X_s", R * ray + rho[0] * t)                     # ρ·X' (target frame, scaled)
    return camera.project(X_s, intrinsics)


def _warp_residual(R, t, p1, rho, intrinsics):
    return warp(R, t, p1, rho, intrinsics)


def photometric_residual(R, t, p1, rho, intrinsics, I1, I2, grad_I2):
    """e = I1(p1) − I2(p2) with I2 known through its value and gradient at p2."""
    p2 = let("p2", warp(R, t, p1, rho, intrinsics))
    target = sampled_function("I2_at", I2[0], list(grad_I2))
    return sp.Matrix([I1[0] - target(p2[0], p2[1])])


_CORNER = Input("corner", "vector", (2,), "integer pixel [u0, v0] = floor(p2) of the current p2, "
                "the top-left of the 2×2 neighbourhood")
_PATCH = Input("patch", "vector", (4,), "target intensities [I(u0, v0), I(u0+1, v0), I(u0, v0+1), "
               "I(u0+1, v0+1)]")


def photometric_bilinear_residual(R, t, p1, rho, intrinsics, I1, corner, patch):
    """e = I1 − I2(p2) with I2 bilinear in the 2×2 neighbourhood: the gradient is the exact
    derivative of the interpolated image (no caller-side gradient estimate)."""
    p2 = let("p2", warp(R, t, p1, rho, intrinsics))
    a = let("frac", p2 - corner)                                # position inside the cell
    i00, i10, i01, i11 = list(patch)
    top = i00 + a[0] * (i10 - i00)
    bottom = i01 + a[0] * (i11 - i01)
    return sp.Matrix([I1[0] - (top + a[1] * (bottom - top))])


WARP_KERNEL = KernelSpec(
    name="HostToTargetWarp",
    snake_name="host_to_target_warp",
    family=FAMILY,
    summary="Host pixel with inverse depth to target pixel, p2 = π(R·π⁻¹(p1, ρ) + t)",
    conventions=(
        "Output p2 (the warped pixel; no measurement is subtracted). J_pose = ∂p2/∂δξ, "
        "δξ = [δω; δv], for the SE(3) left perturbation of the host → target pose T ← Exp(δξ)·T "
        "(eqs 77, 93); J_rho = ∂p2/∂ρ (eq 201); J_intrinsics = ∂p2/∂[fx, fy, cx, cy] with the "
        "intrinsics in both the back-projection and the projection (eq 190)."
    ),
    section="8.2",
    equations=("67", "77", "93", "190", "191", "196", "199", "200", "201"),
    inputs=(_R, _T, _P1, _RHO, _K),
    residual=_warp_residual,
    residual_name="p2",
    main_role="value",
    output_docs=(("p2", "the target pixel [u2, v2]"),),
    jacobians=(_J_POSE, _J_RHO, _J_K),
    preconditions=_PRECONDITIONS,
    domain=_DOMAIN,
)

PHOTOMETRIC_KERNEL = KernelSpec(
    name="PhotometricError",
    snake_name="photometric_error",
    family=FAMILY,
    summary="Photometric error e = I1(p1) − I2(p2) of a host pixel with inverse depth",
    conventions=(
        "Residual e = I1(p1) − I2(p2) (eq 68), host − target. The caller samples the target "
        "image at the current p2 (host_to_target_warp gives it) and passes I2 and its gradient; "
        "the Jacobians are −∇I2·∂p2/∂(·): J_pose for T ← Exp(δξ)·T, δξ = [δω; δv] (eqs 93, 96), "
        "J_rho for ρ ← ρ + δρ (eq 201), J_intrinsics for c ← c + δc (eqs 188–196)."
    ),
    section="4.1",
    equations=("68", "79", "80", "81", "82", "83", "92", "96", "188", "197"),
    inputs=(_R, _T, _P1, _RHO, _K, _I1, _I2, _G2),
    residual=photometric_residual,
    residual_name="e",
    jacobians=(_J_POSE, _J_RHO, _J_K),
    preconditions=_PRECONDITIONS + " Here the residual I1 − I2 does not involve the warp, "
    "so at a zero target depth it stays finite and the Jacobians are not finite. The gradient "
    "is that of the image as the caller interpolates it; the Jacobians are exact for that "
    "local linear model of I2.",
    domain=_DOMAIN,
    linearization=("none", "scalar", "sqrt_info"),   # an error term (docs/linearization.md)
)

PHOTOMETRIC_BILINEAR_KERNEL = KernelSpec(
    name="PhotometricErrorBilinear",
    snake_name="photometric_error_bilinear",
    family=FAMILY,
    summary="Photometric error e = I1(p1) − I2(p2) with I2 bilinearly interpolated from a 2×2 patch",
    conventions=(
        "Residual e = I1(p1) − I2(p2) (eq 68) with I2 the bilinear interpolation of the 2×2 patch "
        "whose top-left pixel is corner = floor(p2) (the caller picks it from the current p2). The "
        "Jacobians are exact for the interpolated image: J_pose for T ← Exp(δξ)·T, δξ = [δω; δv], "
        "J_rho for ρ ← ρ + δρ, J_intrinsics for c ← c + δc."
    ),
    section="4.1",
    equations=("68", "96", "188", "197"),
    inputs=(_R, _T, _P1, _RHO, _K, _I1, _CORNER, _PATCH),
    residual=photometric_bilinear_residual,
    residual_name="e",
    jacobians=(_J_POSE, _J_RHO, _J_K),
    preconditions=_PRECONDITIONS + " The interpolation is exact for corner ≤ p2 < corner + 1; "
    "outside that cell it extrapolates linearly (the derivative is then that of the extrapolation).",
    domain=_DOMAIN,
    linearization=("none", "scalar", "sqrt_info"),   # an error term (docs/linearization.md)
)

KERNELS = (WARP_KERNEL, PHOTOMETRIC_KERNEL, PHOTOMETRIC_BILINEAR_KERNEL)
