"""Camera models with lens distortion (notes §8.2: intrinsics c and distortion d).

Every model maps a point X_c = [x, y, z] in the camera frame to a pixel [u, v] through
c = [fx, fy, cx, cy] and a model-specific distortion vector d:

* **Radial-tangential** (OpenCV's ``projectPoints``), d = [k1, k2, p1, p2, k3] in OpenCV's
  order (k3 = 0 gives the four-parameter model of ORB-SLAM3 and VINS):
  a = x/z, b = y/z, r² = a² + b², ρ = 1 + k1·r² + k2·r⁴ + k3·r⁶,
  a' = a·ρ + 2·p1·a·b + p2·(r² + 2a²), b' = b·ρ + p1·(r² + 2b²) + 2·p2·a·b,
  [u, v] = [fx·a' + cx, fy·b' + cy].
* **Equidistant / Kannala-Brandt** (OpenCV's ``fisheye.projectPoints``), d = [k1, k2, k3, k4]:
  θ = atan(r) (= atan2(√(x² + y²), z) for z > 0), θ_d = θ·(1 + k1·θ² + k2·θ⁴ + k3·θ⁶ + k4·θ⁸),
  [a', b'] = (θ_d/r)·[a, b]. θ/r = atan(r)/r is a series function of r² (its Taylor branch
  below r² = 0.01), so the optical axis r = 0 is an ordinary point (no 0/0). Its
  unprojection (UnprojectEquidistant) solves for θ/θ_d by Newton.
* **Double sphere** (Usenko, Demmel, Cremers 2018), d = [ξ, α]:
  d1 = |X_c|, ζ = ξ·d1 + z, d2 = √(x² + y² + ζ²), m = α·d2 + (1 − α)·ζ,
  [u, v] = [fx·x/m + cx, fy·y/m + cy]. The model is defined on z > −w2·d1 with
  w1 = α/(1 − α) for α ≤ ½ and (1 − α)/α otherwise, w2 = (w1 + ξ)/√(2·w1·ξ + ξ² + 1);
  the kernels return validity = z + w2·d1 alongside (valid iff > 0), never NaN.
  Its unprojection is closed-form (UnprojectDoubleSphere).

Reprojection errors e = p − π(X_c) come in both pose conventions for the pinhole and each
model: T_cw (world → camera, X_c = R·X + t) with the left perturbation T_cw ← Exp(δξ)·T_cw,
and T_wc (camera → world, X_c = Rᵀ·(X − t)) with the right perturbation
T_wc ← T_wc·Exp(δξ). Since (T_wc·Exp(δξ))⁻¹ = Exp(−δξ)·T_cw, the two pose Jacobians are
exactly opposite at the same physical pose: J_pose(TwcRight at T_wc) = −J_pose(TcwLeft at
T_wc⁻¹) (py_tests/test_camera_models.py checks it).
"""

from __future__ import annotations

import sympy as sp

from .. import (SE3_LEFT, SE3_RIGHT, Input, JacobianSpec, KernelSpec, camera, euclidean, let,
               sampled_function)

FAMILY = "cameras"
SECTION = "8.2"   # orders the family after §8.2 (intrinsics c, distortion d); the notes give
                  # no formula for these models, so the kernels cite none
REFERENCES = ("OpenCV's projectPoints and fisheye models; Usenko, Demmel, Cremers, "
              "The Double Sphere Camera Model, 3DV 2018")

# --- the models: point in the camera frame → pixel ------------------------------------
def _normalised(X_c):
    return camera.normalised(X_c)


def _pixel(md, intrinsics):
    fx, fy, cx, cy = list(intrinsics)
    return sp.Matrix([fx * md[0] + cx, fy * md[1] + cy])


def project_pinhole(X_c, intrinsics):
    return _pixel(_normalised(X_c), intrinsics)


def project_radtan(X_c, intrinsics, distortion):
    """OpenCV's radial-tangential model (module doc), d = [k1, k2, p1, p2, k3]."""
    k1, k2, p1, p2, k3 = list(distortion)
    m = _normalised(X_c)
    a, b = m[0], m[1]
    r2 = let("r2", sp.Matrix([a**2 + b**2]))[0]
    radial = let("radial", sp.Matrix([1 + r2 * (k1 + r2 * (k2 + r2 * k3))]))[0]
    ab = let("ab", sp.Matrix([2 * a * b]))[0]
    # m_d = D(m; d), differentiated through its local Jacobian: ∂D/∂m (symmetric off the
    # diagonal) and ∂D/∂d, named (let) after m_d so that only the Jacobians compute them.
    # The chain rule then multiplies fx, fy and 1/z onto four entries of ∂D/∂m, as a
    # careful hand does, instead of carrying fx, fy through each term of D's derivative.
    J = [sp.Symbol(f"_dm_d_dm{i}", real=True) for i in range(3)]
    grads = ([J[0], J[1], a * r2, a * r2**2, ab, r2 + 2 * a**2, a * r2**3],
             [J[1], J[2], b * r2, b * r2**2, r2 + 2 * b**2, ab, b * r2**3])
    values = (a * radial + p1 * ab + p2 * (r2 + 2 * a**2), b * radial + p1 * (r2 + 2 * b**2) + p2 * ab)
    md = let("m_d", sp.Matrix([sampled_function(f"cam_radtan_distort{i}", values[i], grads[i])(
        a, b, k1, k2, p1, p2, k3) for i in range(2)]))
    drho = let("drho", sp.Matrix([k1 + r2 * (2 * k2 + 3 * k3 * r2)]))[0]
    let("dm_d_dm", sp.Matrix([radial + 2 * a * (a * drho + 3 * p2) + 2 * p1 * b,
                              ab * drho + 2 * (p1 * a + p2 * b),
                              radial + 2 * b * (b * drho + 3 * p1) + 2 * p2 * a]))
    return _pixel(md, intrinsics)


def project_equidistant(X_c, intrinsics, distortion):
    """OpenCV's fisheye (Kannala-Brandt) model (module doc), d = [k1, k2, k3, k4]:
    camera.project_equidistant, the model the vio family's fisheye factor shares."""
    return camera.project_equidistant(X_c, intrinsics, distortion)


def double_sphere_validity(X_c, distortion):
    """z + w2·d1 (> 0 inside the model's domain, Usenko et al. eq. 43–45)."""
    xi, alpha = list(distortion)
    w1 = sp.Piecewise((alpha / (1 - alpha), alpha <= sp.Rational(1, 2)), ((1 - alpha) / alpha, True))
    w2 = (w1 + xi) / sp.sqrt(2 * w1 * xi + xi**2 + 1)
    d1 = sp.sqrt(X_c[0]**2 + X_c[1]**2 + X_c[2]**2)
    return sp.Matrix([X_c[2] + w2 * d1])


def project_double_sphere(X_c, intrinsics, distortion):
    """Double sphere (module doc), d = [ξ, α]."""
    xi, alpha = list(distortion)
    x, y, z = X_c[0], X_c[1], X_c[2]
    xy2 = let("xy2", sp.Matrix([x**2 + y**2]))[0]
    d1 = let("d1", sp.Matrix([sp.sqrt(xy2 + z**2)]))[0]
    zeta = let("zeta", sp.Matrix([xi * d1 + z]))[0]
    d2 = let("d2", sp.Matrix([sp.sqrt(xy2 + zeta**2)]))[0]
    inv_m = let("inv_m", sp.Matrix([1 / (alpha * d2 + (1 - alpha) * zeta)]))[0]
    return _pixel(sp.Matrix([x * inv_m, y * inv_m]), intrinsics)


def unproject_double_sphere(p, intrinsics, distortion):
    """Closed-form inverse of the double sphere (Usenko et al. eqs. 46–51): the unit bearing.

    Returns {"bearing": unit vector, "validity": 1 − (2α − 1)·r²}; the pixel is in the
    image of the model iff validity ≥ 0 (always for α ≤ ½). Outside, √q is taken as 0
    and its derivative as 0 (finite, meaningless result, never NaN).
    """
    fx, fy, cx, cy = list(intrinsics)
    xi, alpha = list(distortion)
    m = let("m", sp.Matrix([(p[0] - cx) / fx, (p[1] - cy) / fy]))
    r2 = let("r2", sp.Matrix([m[0]**2 + m[1]**2]))[0]
    q = 1 - (2 * alpha - 1) * r2
    q = let("q", sp.Matrix([q]))[0]
    sqrt_q = let("sqrt_q", sp.Matrix([sp.Piecewise((sp.sqrt(q), q > 0), (0, True))]))[0]
    mz = let("m_z", sp.Matrix([(1 - alpha**2 * r2) / (alpha * sqrt_q + 1 - alpha)]))[0]
    s = let("s", sp.Matrix([(mz * xi + sp.sqrt(mz**2 + (1 - xi**2) * r2)) / (mz**2 + r2)]))[0]
    bearing = sp.Matrix([s * m[0], s * m[1], s * mz - xi])
    return {"bearing": bearing, "validity": sp.Matrix([q])}


# --- kernels ---------------------------------------------------------------------------
_XC = Input("X_c", "vector", (3,), "point X_c = [x, y, z] in the camera frame")
_K = Input("intrinsics", "intrinsics", (4,), "intrinsics [fx, fy, cx, cy]")
_PIXEL = Input("p", "vector", (2,), "pixel [u, v]")
_POINT = Input("X", "vector", (3,), "world point X")
_OBS = Input("p", "vector", (2,), "observed pixel [u, v]")
_R_CW = Input("R", "rotation", (3, 3), "rotation R_cw (world → camera), a proper rotation matrix")
_T_CW = Input("t", "vector", (3,), "translation t_cw (world → camera)")
_R_WC = Input("R", "rotation", (3, 3), "rotation R_wc (camera → world), a proper rotation matrix")
_T_WC = Input("t", "vector", (3,), "translation t_wc (camera → world: the camera centre)")


class _Model:
    def __init__(self, name, title, project, dist, dist_doc, precondition, validity=None,
                 project_tangents="cheapest"):
        self.name, self.title, self.project = name, title, project
        self.project_tangents = project_tangents    # Project<Model>'s strategy, measured once
        self.dist, self.dist_doc, self.precondition, self.validity = dist, dist_doc, precondition, validity

    def input(self):
        if self.dist == 0:
            return ()
        return (Input("distortion", "vector", (self.dist,), self.dist_doc),)

    def jacobians(self, point_doc):
        js = (JacobianSpec("J_intrinsics", ("intrinsics",), euclidean(4), "∂/∂[fx, fy, cx, cy]"),)
        if self.dist:
            js += (JacobianSpec("J_distortion", ("distortion",), euclidean(self.dist),
                                f"∂/∂d, d = {self.dist_doc}"),)
        return js

    def call(self, X_c, intrinsics, distortion=None):
        if self.dist == 0:
            return self.project(X_c, intrinsics)
        return self.project(X_c, intrinsics, distortion)


_Z_POSITIVE = ("z > 0 (the model divides by z); at z = 0 the result is not finite. "
               "The optical axis x = y = 0 is an ordinary point.")
PINHOLE = _Model("Pinhole", "pinhole", project_pinhole, 0, "", _Z_POSITIVE)
RADTAN = _Model("Radtan", "radial-tangential (OpenCV)", project_radtan, 5,
                "[k1, k2, p1, p2, k3] (OpenCV's order; k3 = 0 for the four-parameter model)",
                _Z_POSITIVE + " The polynomial is not monotonic for every d: far off-axis points "
                "may fold back (the model's own limit, as in OpenCV).", project_tangents="reverse:m")
EQUIDISTANT = _Model("Equidistant", "equidistant / Kannala-Brandt (OpenCV fisheye)",
                     project_equidistant, 4, "[k1, k2, k3, k4]",
                     "z > 0 (θ = atan(r) < 90°, OpenCV fisheye's domain); at z = 0 the result is "
                     "not finite. The optical axis x = y = 0 is an ordinary point (θ/r by its "
                     "Taylor series below r² = 0.01).", project_tangents="reverse:m")
DOUBLE_SPHERE = _Model("DoubleSphere", "double sphere (Usenko et al. 2018)", project_double_sphere, 2,
                       "[ξ, α]",
                       "X_c ≠ 0, α ∈ [0, 1], ξ > −1. The projection is meaningful iff validity = "
                       "z + w2·d1 > 0 (returned alongside, see the module doc); outside it the "
                       "result is finite but meaningless, and on the boundary the denominator "
                       "α·d2 + (1 − α)·ζ may vanish (not finite).",
                       validity=double_sphere_validity, project_tangents="reverse:d2")
MODELS = (RADTAN, EQUIDISTANT, DOUBLE_SPHERE)


def _project_kernel(model):
    def residual(X_c, intrinsics, distortion=None):
        pixel = model.call(X_c, intrinsics, distortion)
        if model.validity is None:
            return pixel
        return {"pixel": pixel, "validity": model.validity(X_c, distortion)}

    inputs = (_XC, _K) + model.input()
    docs = (("pixel", "the pixel [u, v]"),)
    if model.validity is not None:
        docs += (("validity", "z + w2·d1: the point is in the model's domain iff > 0"),)
    return KernelSpec(
        name=f"Project{model.name}", family=FAMILY,
        summary=f"Pixel of a camera-frame point under the {model.title} model, with its Jacobians",
        conventions=("[u, v] = π(X_c; c, d) (module doc of derive/errors/cameras.py). J_point = "
                     "∂[u, v]/∂X_c, J_intrinsics = ∂/∂[fx, fy, cx, cy], J_distortion = ∂/∂d, all "
                     "for additive updates."),
        section="", references=REFERENCES,
        inputs=inputs, residual=residual, residual_name="pixel", main_role="value",
        output_docs=docs,
        jacobians=(JacobianSpec("J_point", ("X_c",), euclidean(3), "∂[u, v]/∂X_c"),)
        + model.jacobians("X_c"),
        preconditions=model.precondition,
        tangents=model.project_tangents)


# The derivation each reprojection kernel is built from (KernelSpec.tangents), fixed after
# measuring every strategy once: reverse mode from X_c (double sphere, TcwLeft) or from 1/z,
# the first quantity after it (the models built on camera.normalised), the pull-back a
# hand-written kernel does.
_TANGENTS = {("Pinhole", "TwcRight"): "reverse:inv_z",
             ("Radtan", "TcwLeft"): "reverse:inv_z", ("Radtan", "TwcRight"): "reverse:inv_z",
             ("Equidistant", "TcwLeft"): "reverse:inv_z", ("Equidistant", "TwcRight"): "reverse:inv_z",
             ("DoubleSphere", "TcwLeft"): "reverse:X_cam", ("DoubleSphere", "TwcRight"): "reverse:xy2"}


def _reprojection_kernel(model, convention):
    tcw = convention == "TcwLeft"

    def residual(R, t, X, p, intrinsics, distortion=None):
        if tcw:
            X_cam = let("X_cam", let("X_rot", R * X) + t)
        else:
            X_cam = let("X_cam", R.T * let("X_rel", X - t))
        e = p - model.call(X_cam, intrinsics, distortion)
        if model.validity is None:
            return e
        return {"e": e, "validity": model.validity(X_cam, distortion)}

    if tcw:
        pose = (_R_CW, _T_CW)
        jpose = JacobianSpec("J_pose", ("R", "t"), SE3_LEFT,
                             "∂e/∂δξ, δξ = [δω; δv], T_cw ← Exp(δξ)·T_cw")
        text = ("X_c = R·X + t with T_cw = [R t; 0 1] world → camera. J_pose = ∂e/∂δξ, "
                "δξ = [δω; δv], for the left perturbation T_cw ← Exp(δξ)·T_cw.")
    else:
        pose = (_R_WC, _T_WC)
        jpose = JacobianSpec("J_pose", ("R", "t"), SE3_RIGHT,
                             "∂e/∂δξ, δξ = [δω; δv], T_wc ← T_wc·Exp(δξ)")
        text = ("X_c = Rᵀ·(X − t) with T_wc = [R t; 0 1] camera → world (GTSAM's PinholeCamera "
                "pose). J_pose = ∂e/∂δξ, δξ = [δω; δv], for the right perturbation "
                "T_wc ← T_wc·Exp(δξ); it equals −J_pose of the TcwLeft kernel at T_cw = T_wc⁻¹.")
    docs = (("e", "the reprojection error p − π(X_c)"),)
    if model.validity is not None:
        docs += (("validity", "z + w2·d1 of X_c: the point is in the model's domain iff > 0"),)
    model_name = "" if model is PINHOLE else model.name
    return KernelSpec(
        name=f"ReprojectionError{model_name}{convention}", family=FAMILY,
        summary=(f"Reprojection error e = p − π(X_c) through the {model.title} model, pose "
                 f"{'T_cw, left' if tcw else 'T_wc, right'} perturbation"),
        conventions=("Residual measured − predicted. " + text + " J_point = ∂e/∂X, J_intrinsics "
                     "= ∂e/∂[fx, fy, cx, cy]" + (", J_distortion = ∂e/∂d" if model.dist else "")
                     + ", additive updates."),
        section="", references=REFERENCES,
        inputs=pose + (_POINT, _OBS, _K) + model.input(), residual=residual, residual_name="e",
        output_docs=docs,
        jacobians=(jpose, JacobianSpec("J_point", ("X",), euclidean(3), "∂e/∂X"))
        + model.jacobians("X"),
        preconditions="R is a proper rotation. " + model.precondition,
        tangents=_TANGENTS[model.name, convention],
        # an error term: fused blocks in every weight form (docs/linearization.md)
        linearization=("none", "scalar", "sqrt_info"))


UNPROJECT_DOUBLE_SPHERE = KernelSpec(
    name="UnprojectDoubleSphere", family=FAMILY,
    summary="Unit bearing of a pixel under the double sphere model (closed form), with its Jacobians",
    conventions=("bearing = unit vector b with π(b) = p (Usenko et al. eqs. 46–51): m = [(u − cx)/fx, "
                 "(v − cy)/fy], r² = |m|², m_z = (1 − α²r²)/(α·√(1 − (2α − 1)r²) + 1 − α), "
                 "b = (m_z·ξ + √(m_z² + (1 − ξ²)r²))/(m_z² + r²)·[m; m_z] − [0; 0; ξ]. "
                 "J_pixel = ∂b/∂[u, v], J_intrinsics = ∂b/∂[fx, fy, cx, cy], J_distortion = "
                 "∂b/∂[ξ, α], additive updates."),
    section="", references=REFERENCES,
    inputs=(_PIXEL, _K, Input("distortion", "vector", (2,), "[ξ, α]")),
    residual=unproject_double_sphere, residual_name="bearing", main_role="value",
    output_docs=(("bearing", "the unit bearing [x, y, z] of the pixel"),
                 ("validity", "1 − (2α − 1)·r²: the pixel is in the model's image iff ≥ 0")),
    jacobians=(JacobianSpec("J_pixel", ("p",), euclidean(2), "∂b/∂[u, v]"),
               JacobianSpec("J_intrinsics", ("intrinsics",), euclidean(4), "∂b/∂[fx, fy, cx, cy]"),
               JacobianSpec("J_distortion", ("distortion",), euclidean(2), "∂b/∂[ξ, α]")),
    preconditions=("fx, fy ≠ 0, α ∈ [0, 1], |ξ| ≤ 1. The result is the model's inverse iff "
                   "validity ≥ 0 (always for α ≤ ½); outside, √ of the negative argument is taken "
                   "as 0 (finite, meaningless)."),
    tangents="reverse:m")       # the search's choice, pinned (far fewer ops than forward mode)

# --- radial-tangential unprojection: fixed-iteration Newton, Jacobian by the implicit-
# function theorem ---------------------------------------------------------------------
NEWTON_ITERATIONS = 5


def _radtan_map(u, distortion):
    """D(u) (the distorted normalised point) and its 2×2 Jacobian entries A00, A01 = A10, A11."""
    k1, k2, p1, p2, k3 = list(distortion)
    a, b = u[0], u[1]
    r2 = a**2 + b**2
    rho = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    drho = k1 + r2 * (2 * k2 + 3 * k3 * r2)
    D = (a * rho + 2 * p1 * a * b + p2 * (r2 + 2 * a**2), b * rho + p1 * (r2 + 2 * b**2) + 2 * p2 * a * b)
    A = (rho + 2 * a**2 * drho + 2 * p1 * b + 6 * p2 * a, 2 * a * b * drho + 2 * p1 * a + 2 * p2 * b,
         rho + 2 * b**2 * drho + 6 * p1 * b + 2 * p2 * a)
    return D, A, r2


def unproject_radtan(p, intrinsics, distortion):
    """The undistorted normalised point u with D(u) = m = [(u − cx)/fx, (v − cy)/fy].

    NEWTON_ITERATIONS Newton steps u ← u − A(u)⁻¹·(D(u) − m) from u = m, unrolled (each
    iterate a let). The Jacobian is the implicit-function theorem's at the result, never the
    iterations' derivative: ∂u/∂m = A⁻¹, ∂u/∂d = −A⁻¹·∂D/∂d. Returned alongside:
    newton_residual = |D(u) − m|² (≈ 1e-32 when converged)."""
    fx, fy, cx, cy = list(intrinsics)
    m = let("m", sp.Matrix([(p[0] - cx) / fx, (p[1] - cy) / fy]))
    k1, k2, p1, p2, k3 = list(distortion)
    u = m
    for k in range(NEWTON_ITERATIONS):
        a, b = u[0], u[1]
        n = k + 1
        r2 = let(f"r2_{n}", sp.Matrix([a**2 + b**2]))[0]
        rho = let(f"rho_{n}", sp.Matrix([1 + r2 * (k1 + r2 * (k2 + r2 * k3))]))[0]
        drho2 = let(f"drho_{n}", sp.Matrix([2 * (k1 + r2 * (2 * k2 + 3 * k3 * r2))]))[0]
        e = let(f"e_{n}", sp.Matrix([a * rho + 2 * p1 * a * b + p2 * (r2 + 2 * a**2) - m[0],
                                     b * rho + p1 * (r2 + 2 * b**2) + 2 * p2 * a * b - m[1]]))
        A = let(f"A_{n}", sp.Matrix([rho + a**2 * drho2 + 2 * p1 * b + 6 * p2 * a,
                                     a * b * drho2 + 2 * p1 * a + 2 * p2 * b,
                                     rho + b**2 * drho2 + 6 * p1 * b + 2 * p2 * a]))
        inv_det = let(f"inv_det_{n}", sp.Matrix([1 / (A[0] * A[2] - A[1]**2)]))[0]
        u = let(f"newton{n}", sp.Matrix([a - (A[2] * e[0] - A[1] * e[1]) * inv_det,
                                         b - (A[0] * e[1] - A[1] * e[0]) * inv_det]))
    # the result, differentiated by the implicit-function theorem at itself: the gradient
    # refers to the quantities A* = A(u*), 1/det A* and ∂D/∂d at u*, named (let) after u*
    # (only the Jacobians use them, so they are computed after the value).
    def sym(name):
        return sp.Symbol(f"_{name}", real=True)
    A = [sym(f"A_star{i}") for i in range(3)]
    inv_det = sym("inv_det_star0")
    dD = [(sym(f"dD_star{2 * j}"), sym(f"dD_star{2 * j + 1}")) for j in range(5)]
    rows = []
    for i in range(2):
        # row i of A⁻¹ = [[A11, −A01], [−A01, A00]]/det
        inv = (A[2] * inv_det, -A[1] * inv_det) if i == 0 else (-A[1] * inv_det, A[0] * inv_det)
        grad = [inv[0], inv[1]] + [-(inv[0] * g0 + inv[1] * g1) for g0, g1 in dD]
        rows.append(sampled_function(f"cam_radtan_newton_{i}", u[i], grad)(m[0], m[1], *list(distortion)))
    u_star = let("u", sp.Matrix(rows))
    (D0, D1), (A00, A01, A11), r2 = _radtan_map(u_star, distortion)
    r2 = let("r2_star", sp.Matrix([r2]))[0]
    let("A_star", sp.Matrix([A00, A01, A11]).xreplace({u_star[0]**2 + u_star[1]**2: r2}))
    let("inv_det_star", sp.Matrix([1 / (A[0] * A[2] - A[1]**2)]))
    a, b = u_star[0], u_star[1]
    let("dD_star", sp.Matrix([a * r2, b * r2, a * r2**2, b * r2**2, 2 * a * b, r2 + 2 * b**2,
                              r2 + 2 * a**2, 2 * a * b, a * r2**3, b * r2**3]))
    return {"u": u_star, "newton_residual": sp.Matrix([(D0 - m[0])**2 + (D1 - m[1])**2])}


UNPROJECT_RADTAN = KernelSpec(
    name="UnprojectRadtan", family=FAMILY,
    summary="Undistorted normalised point of a pixel under OpenCV's radial-tangential model (Newton)",
    conventions=(f"u = [a, b] with D(u) = m = [(u − cx)/fx, (v − cy)/fy] (the bearing is [a, b, 1]); "
                 f"{NEWTON_ITERATIONS} Newton steps from u = m, emitted unrolled. J_pixel = ∂u/∂[u, v], "
                 "J_intrinsics = ∂u/∂[fx, fy, cx, cy], J_distortion = ∂u/∂[k1, k2, p1, p2, k3], by the "
                 "implicit-function theorem at the result (∂u/∂m = A⁻¹, ∂u/∂d = −A⁻¹·∂D/∂d, "
                 "A = ∂D/∂u), additive updates."),
    section="", references=REFERENCES,
    inputs=(_PIXEL, _K, Input("distortion", "vector", (5,), "[k1, k2, p1, p2, k3] (OpenCV's order)")),
    residual=unproject_radtan, residual_name="u", main_role="value",
    output_docs=(("u", "the undistorted normalised point [a, b] (bearing [a, b, 1])"),
                 ("newton_residual", "|D(u) − m|²: ≈ 1e-32 when Newton has converged")),
    jacobians=(JacobianSpec("J_pixel", ("p",), euclidean(2), "∂u/∂[u, v]"),
               JacobianSpec("J_intrinsics", ("intrinsics",), euclidean(4), "∂u/∂[fx, fy, cx, cy]"),
               JacobianSpec("J_distortion", ("distortion",), euclidean(5), "∂u/∂[k1, k2, p1, p2, k3]")),
    preconditions=(f"fx, fy ≠ 0. Convergence range (tested): undistorted points up to 0.6 rad "
                   f"(34°) off the axis with k1 ∈ [−0.3, 0.1], k2 ∈ [−0.05, 0.1], |p1|, |p2| ≤ 2e-3, "
                   f"|k3| ≤ 0.02: {NEWTON_ITERATIONS} steps reach 2e-16 (4 reach 1e-15). Outside it "
                   "check newton_residual; where A is singular (the model folds back) the result "
                   "is not finite."),
    tangents="plain")


# --- equidistant unprojection: fixed-iteration Newton on θ/θ_d, Jacobian by the
# implicit-function theorem ---------------------------------------------------------------
EQUIDISTANT_NEWTON_ITERATIONS = camera.EQUIDISTANT_NEWTON_ITERATIONS


def _unproject_equidistant_kernel(p, intrinsics, distortion):
    u, newton_residual = camera.unproject_equidistant(p, intrinsics, distortion)
    return {"u": u, "newton_residual": newton_residual}


EQUIDISTANT_RANGE = (
    "θ = atan(|u|) ≤ 1.4 rad (80°) with |k1| ≤ 0.05, |k2| ≤ 0.02, |k3| ≤ 0.01, |k4| ≤ 0.005, "
    "and θ ≤ 1.2 rad (69°) with |k1| ≤ 0.2, |k2| ≤ 0.05, |k3| ≤ 0.02, |k4| ≤ 0.01, wherever "
    "the model is monotonic there (θ_d'(θ) ≥ 0.2 on [0, θ])")

UNPROJECT_EQUIDISTANT = KernelSpec(
    name="UnprojectEquidistant", family=FAMILY,
    summary="Undistorted normalised point of a pixel under OpenCV's fisheye (equidistant) model (Newton)",
    conventions=("u = tan(θ)/θ_d·m with m = [(u − cx)/fx, (v − cy)/fy], θ_d = |m| and θ·(1 + k1·θ² + "
                 "k2·θ⁴ + k3·θ⁶ + k4·θ⁸) = θ_d (the bearing is [u; 1]; u = m·s·tan(θ)/θ with s = "
                 f"θ/θ_d); s from s₀ = 1/P(θ_d²) by {EQUIDISTANT_NEWTON_ITERATIONS} Newton steps, "
                 "emitted unrolled. J_pixel = ∂u/∂[u, v], J_intrinsics = ∂u/∂[fx, fy, cx, cy], "
                 "J_distortion = ∂u/∂[k1, k2, k3, k4], by the implicit-function theorem at the result "
                 "(∂s/∂θ_d² = −s³·P'(θ²)/θ_d'(θ), ∂s/∂k_j = −s·θ^(2j)/θ_d'(θ)), additive updates."),
    section="", references=REFERENCES,
    inputs=(_PIXEL, _K, Input("distortion", "vector", (4,), "[k1, k2, k3, k4]")),
    residual=_unproject_equidistant_kernel,
    residual_name="u", main_role="value",
    output_docs=(("u", "the undistorted normalised point [a, b] (bearing [a, b, 1])"),
                 ("newton_residual", "(θ·P(θ²) − θ_d)²: ≈ 1e-32 when Newton has converged")),
    jacobians=(JacobianSpec("J_pixel", ("p",), euclidean(2), "∂u/∂[u, v]"),
               JacobianSpec("J_intrinsics", ("intrinsics",), euclidean(4), "∂u/∂[fx, fy, cx, cy]"),
               JacobianSpec("J_distortion", ("distortion",), euclidean(4), "∂u/∂[k1, k2, k3, k4]")),
    preconditions=("fx, fy ≠ 0. Convergence range (tested): " + EQUIDISTANT_RANGE + f"; there "
                   f"{EQUIDISTANT_NEWTON_ITERATIONS} steps reach 2e-15 relative. The principal point "
                   "(θ = 0) is an ordinary point (tan(θ)/θ by its Taylor series below θ² = 0.01). "
                   "Outside the range check newton_residual; θ ≥ π/2 (behind the camera) has no "
                   "normalised point (not finite at π/2)."),
    tangents="reverse:m")       # the search's choice, pinned (293 ops; plain: 397)


KERNELS = (
    tuple(_project_kernel(m) for m in MODELS)
    + (UNPROJECT_DOUBLE_SPHERE, UNPROJECT_RADTAN, UNPROJECT_EQUIDISTANT)
    + (_reprojection_kernel(PINHOLE, "TwcRight"),)
    + tuple(_reprojection_kernel(m, c) for m in MODELS for c in ("TcwLeft", "TwcRight"))
)


def verify_sample(spec, inputs, rng):
    """`slamjac verify`'s hook: an unprojection's pixel is the projection of a point where
    its kernel is documented to hold — UnprojectRadtan's and UnprojectEquidistant's
    convergence ranges (their preconditions; for the latter θ ≤ 1.2 rad with the narrow
    distortion box, monotonic throughout), UnprojectDoubleSphere's valid region with
    α ∈ [0.3, 0.7], ξ ∈ [−0.2, 0.8] — and its distortion is drawn there; the other kernels
    keep the generic samples."""
    if spec.name not in ("UnprojectRadtan", "UnprojectDoubleSphere", "UnprojectEquidistant"):
        return inputs
    import numpy as np
    K = inputs["intrinsics"]
    n = len(K)
    angle, phi = rng.uniform(0.0, 0.6, n), rng.uniform(0.0, 2 * np.pi, n)
    if spec.name == "UnprojectEquidistant":
        theta = 2 * angle                                # up to 1.2 rad off the axis
        d = rng.uniform(-1.0, 1.0, (n, 4)) * np.array([0.05, 0.02, 0.01, 0.005])
        t2 = theta * theta
        scale = theta * (1 + t2 * (d[:, 0] + t2 * (d[:, 1] + t2 * (d[:, 2] + t2 * d[:, 3]))))
        m = np.stack([np.cos(phi), np.sin(phi)], axis=1) * scale[:, None]
    elif spec.name == "UnprojectRadtan":
        d = np.stack([rng.uniform(-0.3, 0.1, n), rng.uniform(-0.05, 0.1, n), rng.uniform(-2e-3, 2e-3, n),
                      rng.uniform(-2e-3, 2e-3, n), rng.uniform(-0.02, 0.02, n)], axis=1)
        a, b = np.tan(angle) * np.cos(phi), np.tan(angle) * np.sin(phi)
        r2 = a * a + b * b
        radial = 1 + d[:, 0] * r2 + d[:, 1] * r2**2 + d[:, 4] * r2**3
        m = np.stack([a * radial + 2 * d[:, 2] * a * b + d[:, 3] * (r2 + 2 * a * a),
                      b * radial + d[:, 2] * (r2 + 2 * b * b) + 2 * d[:, 3] * a * b], axis=1)
    else:
        xi, alpha = rng.uniform(-0.2, 0.8, n), rng.uniform(0.3, 0.7, n)
        angle = 2.5 * angle                              # up to 1.5 rad off the axis
        X = np.stack([np.sin(angle) * np.cos(phi), np.sin(angle) * np.sin(phi), np.cos(angle)], axis=1)
        zeta = xi * 1.0 + X[:, 2]                        # |X| = 1
        denominator = alpha * np.sqrt(X[:, 0]**2 + X[:, 1]**2 + zeta**2) + (1 - alpha) * zeta
        m = X[:, :2] / denominator[:, None]
        # the unprojection's own domain: 1 − (2α − 1)·r² > 0; α = ½ where it is not (always valid)
        alpha = np.where(1 - (2 * alpha - 1) * (m**2).sum(axis=1) > 0.05, alpha, 0.5)
        d = np.stack([xi, alpha], axis=1)
        denominator = alpha * np.sqrt(X[:, 0]**2 + X[:, 1]**2 + zeta**2) + (1 - alpha) * zeta
        m = X[:, :2] / denominator[:, None]
    return dict(inputs, distortion=d, p=K[:, :2] * m + K[:, 2:])
