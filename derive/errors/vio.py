"""The visual factor of a visual-inertial window (VINS-Mono's projection factor), in the
conventions of ``ImuError`` (derive/errors/imu.py). Not in the notes: no section or
equation is cited (SECTION = "7" only orders the family next to the IMU factor it is
solved with; the notes' §7.1 names this residual r_C without printing it).

Conventions (every kernel of this module):

* Body poses (p_i, q_i), (p_j, q_j): p = p^w_b, q = q^w_b (body → world), Hamilton
  [w, x, y, z] (Eigen::Quaternion in C++), R(q) the rotation X ↦ q ⊗ X ⊗ q*. The
  camera–IMU extrinsic (p_bc, q_bc) maps the camera frame into the body frame:
  X_b = R_bc·X_c + p_bc (VINS-Mono's tic, qic). Unit quaternions are assumed (conjugates
  are used as inverses; nothing is normalised).
* Every pose and the extrinsic is perturbed p ← p + δp, q ← q ⊗ Exp(δθ) (retraction
  r3_quat_right, tangent [δp; δθ], position first), the inverse depth additively,
  ρ ← ρ + δρ, and the time offset t_d ← t_d + δt_d.
* The feature is anchored in camera frame i by its normalised observation z_i = [x, y]
  there (the bearing [x, y, 1]) and its inverse depth ρ: X_ci = [z_i; 1]/ρ. Chained into
  camera j: X_bi = R_bc·X_ci + p_bc, X_w = R_i·X_bi + p_i, X_bj = R_jᵀ(X_w − p_j),
  X_cj = R_bcᵀ(X_bj − p_bc).
* The kernels compute the scaled point f = ρ·X_cj = R_bcᵀ(R_jᵀ(R_i(R_bc·[z_i; 1] + ρ·p_bc)
  + ρ·(p_i − p_j)) − ρ·p_bc), which has the same projection as X_cj for every ρ ≠ 0 and
  stays finite at ρ = 0 (a point at infinity: the rotation-only limit). The residual and
  every Jacobian equal those of the X_cj form wherever that form is defined.
* Residual predicted − observed, as VINS-Mono: on the normalised image plane (the z = 1
  plane, VINS-Mono's default; its UNIT_SPHERE_ERROR tangent-plane variant is not made),
      r = [f_x/f_z, f_y/f_z] − z_j                         (VioProjectionError),
  no weight: VINS-Mono's residual is sqrt_info·r with sqrt_info = (FOCAL_LENGTH/1.5)·I₂,
  its Jacobians sqrt_info·J.

Kernels:

* ``VioProjectionError``: the residual above with J_pose_i, J_pose_j, J_extrinsic (each
  2×6 over [δp, δθ]) and J_rho (2×1).
* ``VioProjectionErrorPixel``: the same feature observed as pixels u_i, u_j of a pinhole
  camera c = [fx, fy, cx, cy]: the anchor bearing is K⁻¹[u_i; 1], and the residual is in
  pixels, r = π_K(f) − u_j = [fx·f_x/f_z + cx, fy·f_y/f_z + cy] − u_j, with the Jacobians
  of VioProjectionError and J_intrinsics (2×4, through the projection in j and the
  unprojection in i).
* ``VioProjectionErrorPixelEquidistant``: the pixel variant through a fisheye camera,
  OpenCV's equidistant (Kannala-Brandt) model with d = [k1, k2, k3, k4]: the anchor
  bearing is [a; 1] with a = camera.unproject_equidistant(u_i) (fixed-iteration Newton, the
  cameras family's UnprojectEquidistant), r = camera.project_equidistant(f) − u_j, with the
  Jacobians of VioProjectionError, J_intrinsics and J_distortion (2×4 each, through the
  projection in j and the unprojection in i).
* ``VioProjectionErrorTd``: VINS-Mono's ProjectionTdFactor. The camera–IMU time offset
  t_d (estimated) shifts each observation along its normalised-plane velocity v (a
  2-vector, per second): z_i' = z_i − (t_d − t_d_i)·v_i, z_j' = z_j − (t_d − t_d_j)·v_j,
  t_d_i, t_d_j the offset the observations were recorded (compensated) with. Then
  X_ci = [z_i'; 1]/ρ and r = [f_x/f_z, f_y/f_z] − z_j'. Jacobians as VioProjectionError
  plus J_td (2×1). VINS-Mono's rolling-shutter term (TR/ROW)·row enters the same place:
  pass t_d_i − (TR/ROW)·(row_i − ROW/2) for t_d_i (likewise for j).
"""

from __future__ import annotations

import sympy as sp

from .. import R3_QUAT_RIGHT, Input, JacobianSpec, KernelSpec, camera, euclidean, let

FAMILY = "vio"
SECTION = "7"

_V3 = lambda name, doc: Input(name, "vector", (3,), doc)               # noqa: E731
_V2 = lambda name, doc: Input(name, "vector", (2,), doc)               # noqa: E731
_Q = lambda name, doc: Input(name, "quaternion", (4,), doc)            # noqa: E731
_S = lambda name, doc: Input(name, "scalar", (), doc)                  # noqa: E731

_POSES = (
    _V3("p_i", "position p^w_{b_i} of body i (the anchor frame) in the world"),
    _Q("q_i", "orientation q^w_{b_i} (body i → world), unit [w, x, y, z] (C++: Eigen::Quaternion)"),
    _V3("p_j", "position p^w_{b_j} of body j (the observing frame)"),
    _Q("q_j", "orientation q^w_{b_j}, unit [w, x, y, z] (C++: Eigen::Quaternion)"),
    _V3("p_bc", "camera–IMU translation p^b_c (camera origin in the body frame; VINS-Mono's tic)"),
    _Q("q_bc", "camera–IMU rotation q^b_c (camera → body; VINS-Mono's qic), unit [w, x, y, z] "
       "(C++: Eigen::Quaternion)"),
    _S("rho", "inverse depth ρ of the feature in camera i (1/Z_ci)"),
)


def _rotation(q):
    """R(q) in the homogeneous form (w² − |v|²)·I + 2·v·vᵀ + 2w·[v]× (= the rotation for a
    unit q, |q|² times it otherwise). It is multiplicative as a polynomial,
    R(q ⊗ p) = R(q)·R(p), so its tangent under q ← q ⊗ Exp(δθ) expands to R(q)·[e_k]×
    entry for entry and the derivation re-expresses it in R's own entries (the
    ``fold`` of kernel.derive) instead of quadratics in q."""
    w, x, y, z = list(q)
    return sp.Matrix([
        [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z],
    ])


def _scaled_point(p_i, q_i, p_j, q_j, p_bc, q_bc, rho, bearing):
    """f = ρ·X_cj for X_ci = bearing/ρ (module doc), as named intermediates."""
    rho = rho[0]
    R_i = let("R_i", _rotation(q_i))
    R_j = let("R_j", _rotation(q_j))
    R_bc = let("R_bc", _rotation(q_bc))
    f_bi = let("f_bi", R_bc * bearing + p_bc * rho)            # ρ·X_bi
    f_w = let("f_w", R_i * f_bi + p_i * rho)                    # ρ·X_w
    f_bj = let("f_bj", R_j.T * (f_w - p_j * rho))               # ρ·X_bj
    return let("f_cj", R_bc.T * (f_bj - p_bc * rho))            # ρ·X_cj


def _bearing(z):
    return sp.Matrix([z[0], z[1], 1])


def vio_projection_error(p_i, q_i, p_j, q_j, p_bc, q_bc, rho, z_i, z_j):
    """r = π_h(ρ·X_cj) − z_j (2×1, module doc)."""
    f = _scaled_point(p_i, q_i, p_j, q_j, p_bc, q_bc, rho, _bearing(z_i))
    return camera.pi_h(f) - z_j


def vio_projection_error_pixel(p_i, q_i, p_j, q_j, p_bc, q_bc, rho, u_i, u_j, intrinsics):
    """r = π_K(ρ·X_cj) − u_j with the anchor bearing K⁻¹[u_i; 1] (2×1, module doc)."""
    bearing = let("bearing_i", camera.unproject(u_i, intrinsics))
    f = _scaled_point(p_i, q_i, p_j, q_j, p_bc, q_bc, rho, bearing)
    return camera.project(f, intrinsics) - u_j


def vio_projection_error_pixel_equidistant(p_i, q_i, p_j, q_j, p_bc, q_bc, rho, u_i, u_j, intrinsics,
                                           distortion):
    """r = π_eq(ρ·X_cj) − u_j with the anchor bearing [U_eq(u_i); 1] (2×1, module doc)."""
    anchor, _ = camera.unproject_equidistant(u_i, intrinsics, distortion, prefix="anchor_")
    f = _scaled_point(p_i, q_i, p_j, q_j, p_bc, q_bc, rho, sp.Matrix([anchor[0], anchor[1], 1]))
    return camera.project_equidistant(f, intrinsics, distortion) - u_j


def vio_projection_error_td(p_i, q_i, p_j, q_j, p_bc, q_bc, rho, td, z_i, z_j, vel_i, vel_j,
                            td_i, td_j):
    """r = π_h(ρ·X_cj) − z_j' with the time-shifted observations z' (module doc)."""
    z_i_td = let("z_i_td", z_i - vel_i * (td[0] - td_i[0]))
    z_j_td = z_j - vel_j * (td[0] - td_j[0])
    f = _scaled_point(p_i, q_i, p_j, q_j, p_bc, q_bc, rho, _bearing(z_i_td))
    return camera.pi_h(f) - z_j_td


_POSE_DOC = "∂r/∂[δp_{0}, δθ_{0}] for p_{0} ← p_{0} + δp, q_{0} ← q_{0} ⊗ Exp(δθ) (VINS-Mono's jacobians[{1}], first 6 columns)"


def _jacobians(extra=()):
    return (
        JacobianSpec("J_pose_i", ("p_i", "q_i"), R3_QUAT_RIGHT, _POSE_DOC.format("i", 0)),
        JacobianSpec("J_pose_j", ("p_j", "q_j"), R3_QUAT_RIGHT, _POSE_DOC.format("j", 1)),
        JacobianSpec("J_extrinsic", ("p_bc", "q_bc"), R3_QUAT_RIGHT,
                     "∂r/∂[δp_bc, δθ_bc] for p_bc ← p_bc + δp, q_bc ← q_bc ⊗ Exp(δθ) "
                     "(VINS-Mono's jacobians[2], first 6 columns)"),
        JacobianSpec("J_rho", ("rho",), euclidean(1), "∂r/∂ρ (VINS-Mono's jacobians[3])"),
    ) + extra


_CONVENTIONS = (
    "Feature anchored in camera i with inverse depth ρ: X_ci = [z_i; 1]/ρ, X_cj = "
    "R_bcᵀ(R_jᵀ(R_i(R_bc·X_ci + p_bc) + p_i − p_j) − p_bc), computed as f = ρ·X_cj (same "
    "projection, finite at ρ = 0). Body poses q = q^w_b, extrinsic X_b = R_bc·X_c + p_bc. "
    "Residual predicted − observed on the normalised (z = 1) plane, VINS-Mono's default, "
    "unweighted (VINS-Mono applies sqrt_info = (FOCAL_LENGTH/1.5)·I₂ to r and J). "
    "Jacobians over [δp, δθ] for p ← p + δp, q ← q ⊗ Exp(δθ) (the 6 tangent columns of "
    "VINS-Mono's 2×7 blocks, whose 7th column is zero), ρ ← ρ + δρ. Quaternions Hamilton "
    "[w, x, y, z].")

_PRECONDITIONS = (
    "q_i, q_j, q_bc have unit norm (conjugates are used as inverses; nothing is normalised). "
    "The point is in front of camera j: f_z = ρ·Z_cj > 0 for ρ > 0 (at f_z = 0 the result is "
    "not finite). ρ = 0 is allowed (a point at infinity).")

# The strategy the search picks for all three kernels, pinned so that generation builds two
# derivations instead of every cut's (docs/adding-a-family.md, tangents="reverse:<name>").
_TANGENTS = "reverse:f_bi"
# The weight forms of the pixel and t_d factors, error terms: all three (docs/linearization.md)
_PIXEL_LINEARIZATION = ("none", "scalar", "sqrt_info")

PROJECTION_KERNEL = KernelSpec(
    name="VioProjectionError",
    snake_name="vio_projection_error",
    family=FAMILY,
    summary="VIO projection factor (VINS-Mono's ProjectionFactor): an inverse-depth feature "
            "anchored in camera i, reprojected into camera j on the normalised plane",
    conventions="r = [f_x/f_z, f_y/f_z] − z_j. " + _CONVENTIONS,
    section="",
    equations=(),
    inputs=_POSES + (_V2("z_i", "normalised observation [x, y] in camera i (the anchor; bearing [x, y, 1])"),
                     _V2("z_j", "normalised observation [x, y] in camera j")),
    residual=vio_projection_error,
    residual_name="r",
    output_docs=(("r", "the normalised-plane residual, predicted − observed"),),
    jacobians=_jacobians(),
    preconditions=_PRECONDITIONS,
    tangents=_TANGENTS,
    linearization=("none", "scalar", "sqrt_info"),   # an error term (docs/linearization.md)
)

PIXEL_KERNEL = KernelSpec(
    name="VioProjectionErrorPixel",
    snake_name="vio_projection_error_pixel",
    family=FAMILY,
    summary="VIO projection factor in pixels through a pinhole camera: anchor pixel u_i "
            "unprojected, the feature reprojected into camera j",
    conventions=("r = [fx·f_x/f_z + cx, fy·f_y/f_z + cy] − u_j with the anchor bearing "
                 "[(u_i,x − cx)/fx, (u_i,y − cy)/fy, 1]. " + _CONVENTIONS.replace(
                     "on the normalised (z = 1) plane, VINS-Mono's default, unweighted (VINS-Mono "
                     "applies sqrt_info = (FOCAL_LENGTH/1.5)·I₂ to r and J)", "in pixels, unweighted")
                 + " J_intrinsics over [fx, fy, cx, cy], additive."),
    section="",
    equations=(),
    inputs=_POSES + (_V2("u_i", "observed pixel [u, v] in camera i (the anchor)"),
                     _V2("u_j", "observed pixel [u, v] in camera j"),
                     Input("intrinsics", "intrinsics", (4,), "pinhole intrinsics [fx, fy, cx, cy] "
                           "of the camera (both frames)")),
    residual=vio_projection_error_pixel,
    residual_name="r",
    output_docs=(("r", "the pixel residual, predicted − observed"),),
    jacobians=_jacobians((JacobianSpec("J_intrinsics", ("intrinsics",), euclidean(4),
                                       "∂r/∂[fx, fy, cx, cy] (projection in j and unprojection in i)"),)),
    preconditions=_PRECONDITIONS.replace("ρ = 0 is allowed", "fx, fy ≠ 0; ρ = 0 is allowed"),
    tangents=_TANGENTS,
    linearization=_PIXEL_LINEARIZATION,
)

PIXEL_EQUIDISTANT_KERNEL = KernelSpec(
    name="VioProjectionErrorPixelEquidistant",
    snake_name="vio_projection_error_pixel_equidistant",
    family=FAMILY,
    summary="VIO projection factor in pixels through a fisheye (equidistant / Kannala-Brandt) "
            "camera: anchor pixel u_i unprojected by Newton, the feature reprojected into camera j",
    conventions=("r = π_eq(f) − u_j, π_eq OpenCV's fisheye model (camera.project_equidistant: "
                 "θ = atan(r), θ_d = θ(1 + k1θ² + k2θ⁴ + k3θ⁶ + k4θ⁸), pixel = [fx, fy]·(θ_d/r)·"
                 "[f_x/f_z, f_y/f_z] + [cx, cy]), with the anchor bearing [a; 1], a = "
                 "camera.unproject_equidistant(u_i) (the normalised point, by fixed-iteration "
                 "Newton; its Jacobian by the implicit-function theorem). "
                 + _CONVENTIONS.replace(
                     "on the normalised (z = 1) plane, VINS-Mono's default, unweighted (VINS-Mono "
                     "applies sqrt_info = (FOCAL_LENGTH/1.5)·I₂ to r and J)", "in pixels, unweighted")
                 + " J_intrinsics over [fx, fy, cx, cy], J_distortion over [k1, k2, k3, k4], "
                   "additive, each through the projection in j and the unprojection in i."),
    section="",
    equations=(),
    inputs=_POSES + (_V2("u_i", "observed pixel [u, v] in camera i (the anchor)"),
                     _V2("u_j", "observed pixel [u, v] in camera j"),
                     Input("intrinsics", "intrinsics", (4,), "intrinsics [fx, fy, cx, cy] of the "
                           "fisheye camera (both frames)"),
                     Input("distortion", "vector", (4,), "equidistant distortion [k1, k2, k3, k4] "
                           "(OpenCV fisheye's order)")),
    residual=vio_projection_error_pixel_equidistant,
    residual_name="r",
    output_docs=(("r", "the pixel residual, predicted − observed"),),
    jacobians=_jacobians((
        JacobianSpec("J_intrinsics", ("intrinsics",), euclidean(4),
                     "∂r/∂[fx, fy, cx, cy] (projection in j and unprojection in i)"),
        JacobianSpec("J_distortion", ("distortion",), euclidean(4),
                     "∂r/∂[k1, k2, k3, k4] (projection in j and unprojection in i)"))),
    preconditions=_PRECONDITIONS.replace(
        "The point is in front of camera j: f_z = ρ·Z_cj > 0 for ρ > 0",
        "The point is in front of camera j: f_z = ρ·Z_cj > 0 (ρ ≥ 0; the fisheye model's "
        "domain, θ < 90°)").replace(
        "ρ = 0 is allowed", "fx, fy ≠ 0; the anchor pixel inside UnprojectEquidistant's "
        "convergence range (θ ≤ 1.4 rad for OpenCV-typical distortion, its preconditions); "
        "ρ = 0 is allowed"),
    tangents=_TANGENTS,
    linearization=_PIXEL_LINEARIZATION,
)

TD_KERNEL = KernelSpec(
    name="VioProjectionErrorTd",
    snake_name="vio_projection_error_td",
    family=FAMILY,
    summary="VIO projection factor with camera–IMU time offset t_d and feature velocities "
            "(VINS-Mono's ProjectionTdFactor)",
    conventions=("z_i' = z_i − (t_d − t_d_i)·v_i, z_j' = z_j − (t_d − t_d_j)·v_j, X_ci = [z_i'; 1]/ρ, "
                 "r = [f_x/f_z, f_y/f_z] − z_j'. " + _CONVENTIONS
                 + " t_d ← t_d + δt_d. VINS-Mono's rolling-shutter term: pass t_d_i − (TR/ROW)·"
                   "(row_i − ROW/2) for t_d_i (likewise j)."),
    section="",
    equations=(),
    inputs=_POSES + (
        _S("td", "camera–IMU time offset t_d being estimated (s)"),
        _V2("z_i", "normalised observation [x, y] in camera i (the anchor)"),
        _V2("z_j", "normalised observation [x, y] in camera j"),
        _V2("vel_i", "velocity of the observation z_i on the normalised plane (1/s)"),
        _V2("vel_j", "velocity of the observation z_j on the normalised plane (1/s)"),
        _S("td_i", "time offset the observation in i was recorded with (s)"),
        _S("td_j", "time offset the observation in j was recorded with (s)")),
    residual=vio_projection_error_td,
    residual_name="r",
    output_docs=(("r", "the normalised-plane residual of the time-shifted observations"),),
    jacobians=_jacobians((JacobianSpec("J_td", ("td",), euclidean(1),
                                       "∂r/∂t_d (VINS-Mono's jacobians[4])"),)),
    preconditions=_PRECONDITIONS,
    tangents=_TANGENTS,
    linearization=_PIXEL_LINEARIZATION,
)

KERNELS = (PROJECTION_KERNEL, PIXEL_KERNEL, PIXEL_EQUIDISTANT_KERNEL, TD_KERNEL)


def verify_sample(spec, inputs, rng):
    """`slamjac verify`'s hook: VioProjectionErrorPixelEquidistant's anchor pixel is the
    fisheye projection of a direction up to 0.85 rad off the axis under distortion drawn
    from |k| ≤ [0.05, 0.02, 0.01, 0.005] — inside UnprojectEquidistant's documented
    convergence range (its preconditions); the other kernels keep the generic samples."""
    if spec.name != PIXEL_EQUIDISTANT_KERNEL.name:
        return inputs
    import numpy as np
    K = inputs["intrinsics"]
    n = len(K)
    d = rng.uniform(-1.0, 1.0, (n, 4)) * np.array([0.05, 0.02, 0.01, 0.005])
    theta, phi = rng.uniform(0.0, 0.85, n), rng.uniform(0.0, 2 * np.pi, n)
    t2 = theta * theta
    theta_d = theta * (1 + t2 * (d[:, 0] + t2 * (d[:, 1] + t2 * (d[:, 2] + t2 * d[:, 3]))))
    m = np.stack([np.cos(phi), np.sin(phi)], axis=1) * theta_d[:, None]
    return dict(inputs, distortion=d, u_i=K[:, :2] * m + K[:, 2:])
