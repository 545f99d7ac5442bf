"""VIO family (VINS-Mono's projection factors, derive/errors/vio.py): valid inputs,
independent references (numeric.py only), scales, boundary cases.

Samples are built from a point in front of both cameras: body i, the extrinsic and body
j's orientation at random (angles up to π), the feature at depth 0.3–30 inside a ±40°
field of view of camera i (z_i its exact normalised observation, ρ = 1/depth), a point
in camera j likewise, and p_j solved so that both are the same world point. z_j is the
projection in j plus noise (0.01 on the normalised plane, 3 px in the pixel variant). A
quarter of the samples negate a quaternion (the same rotation). The time-offset variant
adds t_d, t_d_i, t_d_j within ±50 ms and velocities within ±2 /s.
"""

import numpy as np

from .. import bad_inputs as B
from .. import numeric as N
from . import cameras as C

FISHEYE = "VioProjectionErrorPixelEquidistant"


def _rotations(rng, n):
    q = np.stack([N.quat_exp(w) for w in N.rotation_vectors(rng, n, np.pi)])
    q[rng.random(n) < 0.25] *= -1.0
    return q


def _R(q):
    return np.stack([N.quat_to_rotation(x) for x in q])


def _in_front(rng, n):
    depth = np.exp(rng.uniform(np.log(0.3), np.log(30.0), size=n))
    z = rng.uniform(-0.8, 0.8, size=(n, 2))
    return z, depth


def sample(meta, n, rng):
    v = {"p_i": rng.uniform(-5, 5, (n, 3)), "p_bc": rng.uniform(-0.3, 0.3, (n, 3)),
         "q_i": _rotations(rng, n), "q_j": _rotations(rng, n), "q_bc": _rotations(rng, n)}
    z_i, depth_i = _in_front(rng, n)
    z_cj, _ = _in_front(rng, n)
    depth_j = depth_i * np.exp(rng.uniform(np.log(0.5), np.log(2.0), size=n))   # a real baseline
    X_ci = np.concatenate([z_i, np.ones((n, 1))], axis=1) * depth_i[:, None]
    X_cj = np.concatenate([z_cj, np.ones((n, 1))], axis=1) * depth_j[:, None]
    R_i, R_j, R_bc = _R(v["q_i"]), _R(v["q_j"]), _R(v["q_bc"])
    X_w = np.einsum("nab,nb->na", R_i, np.einsum("nab,nb->na", R_bc, X_ci) + v["p_bc"]) + v["p_i"]
    v["p_j"] = X_w - np.einsum("nab,nb->na", R_j, np.einsum("nab,nb->na", R_bc, X_cj) + v["p_bc"])
    v["rho"] = 1.0 / depth_i
    v["z_i"] = z_i
    v["z_j"] = z_cj + rng.normal(scale=0.01, size=(n, 2))
    K = np.stack([rng.uniform(300, 1200, n), rng.uniform(300, 1200, n),
                  rng.uniform(200, 700, n), rng.uniform(150, 500, n)], axis=1)
    v["intrinsics"] = K
    v["u_i"] = K[:, :2] * z_i + K[:, 2:]
    v["u_j"] = K[:, :2] * z_cj + K[:, 2:] + rng.normal(scale=3.0, size=(n, 2))
    if meta["name"] == FISHEYE:
        # a fisheye camera (focal 200–500 px) with OpenCV-typical equidistant distortion; the
        # anchor is ≤ 0.85 rad off the axis, inside UnprojectEquidistant's convergence range
        K[:, :2] = rng.uniform(*C.FISHEYE_FOCAL, (n, 2))
        d = C.equidistant_distortion(rng, n)
        v["distortion"] = d
        v["u_i"] = C.project("Equidistant", X_ci, K, d)
        v["u_j"] = C.project("Equidistant", X_cj, K, d) + rng.normal(scale=3.0, size=(n, 2))
    for name in ("td", "td_i", "td_j"):
        v[name] = rng.uniform(-0.05, 0.05, n)
    v["vel_i"] = rng.uniform(-2, 2, (n, 2))
    v["vel_j"] = rng.uniform(-2, 2, (n, 2))
    return {i["name"]: v[i["name"]] for i in meta["inputs"]}


# --- independent reference (numeric.py's quaternions) ------------------------------------
def camera_j_point(x, bearing):
    """X_cj (3,) for one sample x and the anchor bearing [x, y, 1] (X_ci = bearing/ρ)."""
    R = lambda name: N.quat_to_rotation(x[name])                     # noqa: E731
    X_ci = bearing / x["rho"]
    X_w = R("q_i") @ (R("q_bc") @ X_ci + x["p_bc"]) + x["p_i"]
    return R("q_bc").T @ (R("q_j").T @ (X_w - x["p_j"]) - x["p_bc"])


def scaled_point(x, bearing):
    """ρ·X_cj (3,), finite at ρ = 0: the size of the terms the kernels compute."""
    R = lambda name: N.quat_to_rotation(x[name])                     # noqa: E731
    rho = x["rho"]
    f_w = R("q_i") @ (R("q_bc") @ bearing + rho * x["p_bc"]) + rho * x["p_i"]
    return R("q_bc").T @ (R("q_j").T @ (f_w - rho * x["p_j"]) - rho * x["p_bc"])


def anchor_bearing(name, x):
    """The anchor bearing [x, y, 1] of a pixel variant: K⁻¹·u_i, or the fisheye's
    undistorted normalised point (cameras' independent 30-step Newton on θ)."""
    if name == FISHEYE:
        return np.append(C.undistort_equidistant(x["u_i"], x["intrinsics"], x["distortion"]), 1.0)
    fx, fy, cx, cy = x["intrinsics"]
    return np.array([(x["u_i"][0] - cx) / fx, (x["u_i"][1] - cy) / fy, 1.0])


def project_pixel(name, X, x):
    """Pixel of camera-frame points X (n, 3) through the variant's camera."""
    if name == FISHEYE:
        return C.project("Equidistant", X, x["intrinsics"][None], x["distortion"][None])
    return N.project(X, x["intrinsics"][None])


def _bearing(meta, x):
    if meta["name"] == FISHEYE:
        return anchor_bearing(FISHEYE, x)
    if meta["name"] == "VioProjectionErrorPixel":
        fx, fy, cx, cy = x["intrinsics"]
        return np.array([(x["u_i"][0] - cx) / fx, (x["u_i"][1] - cy) / fy, 1.0])
    z_i = shifted(x)[0] if meta["name"] == "VioProjectionErrorTd" else x["z_i"]
    return np.append(z_i, 1.0)


def shifted(x):
    """(z_i', z_j') of the time-offset variant."""
    return (x["z_i"] - (x["td"] - x["td_i"]) * x["vel_i"],
            x["z_j"] - (x["td"] - x["td_j"]) * x["vel_j"])


def residual_one(name, x):
    if name in ("VioProjectionErrorPixel", FISHEYE):
        X = camera_j_point(x, anchor_bearing(name, x))
        return project_pixel(name, X[None], x)[0] - x["u_j"]
    if name == "VioProjectionErrorTd":
        z_i, z_j = shifted(x)
    else:
        z_i, z_j = x["z_i"], x["z_j"]
    X = camera_j_point(x, np.append(z_i, 1.0))
    return X[:2] / X[2] - z_j


def _one(inputs, s):
    return {k: v[s] for k, v in inputs.items()}


def reference(meta, inputs):
    n = len(next(iter(inputs.values())))
    return np.stack([residual_one(meta["name"], _one(inputs, s)) for s in range(n)])


def _translations(x):
    return np.abs(x["p_i"]).sum() + np.abs(x["p_j"]).sum() + 2 * np.abs(x["p_bc"]).sum()


def scale(meta, inputs):
    """S per sample: the terms of f = ρ·X_cj (|f|, ρ·|p|, |bearing|) over |f_z| (those of
    the projection f_xy/f_z), and |z_j|; in pixels times f, plus |c| and |u_j|."""
    n = len(next(iter(inputs.values())))
    S = np.empty(n)
    for s in range(n):
        x = _one(inputs, s)
        bearing = _bearing(meta, x)
        f = scaled_point(x, bearing)
        terms = np.abs(f).sum() + abs(x["rho"]) * _translations(x) + np.abs(bearing).sum()
        S[s] = terms / abs(f[2]) + 1.0
        if meta["name"] in ("VioProjectionErrorPixel", FISHEYE):
            S[s] = S[s] * np.abs(x["intrinsics"][:2]).max() + np.abs(x["intrinsics"][2:]).max()
            S[s] += np.abs(x["u_j"]).max()
        else:
            S[s] += np.abs(x["z_j"]).max()
        if meta["name"] == "VioProjectionErrorTd":
            S[s] += np.abs(x["vel_j"]).max() * (abs(x["td"]) + abs(x["td_j"]))
    return S


def jacobian_scale(meta, inputs, name):
    """The term scale of a Jacobian whose entries cancel (float32 test).

    J_rho: ∂(f_xy/f_z)/∂ρ = B_xy/f_z − f_xy·B_z/f_z² with B = ∂f/∂ρ, the translations
    rotated into camera j: |p|/|f_z|·(1 + |f|/|f_z|) (times f in pixels).
    J_intrinsics (the pixel kernel): the anchor bearing b = K⁻¹·u_i depends on K too, so
    ∂r/∂c = 1 − f·∂π/∂b·(1/f) and ∂r/∂f = π − f·∂π/∂b·(b/f): differences of terms of size
    1 + |∂π/∂b|·(1 + |b|) and |π|, with |∂π/∂b| ≤ (1 + |f|/|f_z|)/|f_z| (f = ρ·X_cj, as
    for J_rho); they cancel to 0 when both cameras see the point alike.
    J_distortion (the fisheye kernel): through the anchor's implicit-function unprojection,
    the measured conditioning (numeric.rounding_sensitivity), as for UnprojectEquidistant.
    Other Jacobians: 0 (the largest entry is the scale)."""
    if name == "J_distortion" and meta["name"] == FISHEYE:
        import slamjac_kernels.vio as kernels
        return N.rounding_sensitivity(getattr(kernels, meta["python_function"]), meta, inputs, name)
    if name not in ("J_rho", "J_intrinsics"):
        return 0
    n = len(next(iter(inputs.values())))
    out = np.empty(n)
    for s in range(n):
        x = _one(inputs, s)
        bearing = _bearing(meta, x)
        f = scaled_point(x, bearing)
        d_projection = (1 + np.abs(f).sum() / abs(f[2])) / abs(f[2])
        if name == "J_intrinsics":
            out[s] = 1 + d_projection * (1 + np.abs(bearing).sum()) + np.abs(f[:2]).sum() / abs(f[2])
            continue
        out[s] = _translations(x) * d_projection
        if meta["name"] in ("VioProjectionErrorPixel", FISHEYE):
            out[s] *= np.abs(x["intrinsics"][:2]).max()
    return out


# --- boundary and bad inputs (py_tests/test_hardening_bad_input.py) ----------------------
def boundary_cases(meta, base):
    """Zero depth in camera j (f_z = 0: not finite), the point at infinity ρ = 0 (finite:
    the rotation-only projection, FD-checked), a point behind camera j (finite), and
    non-unit and negated quaternions (finite)."""
    name, cases = meta["name"], []
    identity = np.array([1.0, 0.0, 0.0, 0.0])
    pixel = name in ("VioProjectionErrorPixel", FISHEYE)
    flat = dict(base, q_i=identity, q_j=identity, q_bc=identity, p_bc=np.zeros(3), p_i=np.zeros(3),
                rho=np.array(1.0))
    anchor = np.array([0.3, -0.2])
    if pixel:
        flat["intrinsics"] = np.array([500.0, 500.0, 320.0, 240.0])
        # the pixel of X_ci = [0.3, −0.2, 1] (the fisheye's keeps base's distortion)
        anchor = project_pixel(name, np.array([[0.3, -0.2, 1.0]]), flat)[0]
        flat["u_i"] = anchor
    else:
        flat["z_i"] = anchor
    if name == "VioProjectionErrorTd":
        flat["td"] = flat["td_i"].copy()             # no shift in i: the bearing stays exact
    # X_w = [0.3, −0.2, 1] (exact); p_j = [0, 0, 1] puts it on camera j's principal plane
    cases.append(B.Case(name, "zero depth in camera j (f_z = 0)", dict(flat, p_j=np.array([0.0, 0.0, 1.0])),
                        B.residual_not_finite))
    behind = dict(flat, p_j=np.array([0.0, 0.0, 3.0]))          # X_cj = [0.3, −0.2, −2]

    def behind_check(meta, inputs, outputs, f32=False):
        B.all_finite(meta, inputs, outputs)
        B.close(outputs[0], residual_one(name, inputs), 1e-12, f32)
    cases.append(B.Case(name, "point behind camera j (Z_cj = -2)", behind, behind_check, fd=True))

    at_infinity = dict(base, rho=np.array(0.0))

    def infinity_check(meta, inputs, outputs, f32=False):
        # ρ = 0: X_cj ∝ R_bcᵀR_jᵀR_iR_bc·bearing (the translations drop out)
        B.all_finite(meta, inputs, outputs)
        x = inputs
        R = lambda k: N.quat_to_rotation(x[k])                        # noqa: E731
        if pixel:
            bearing = anchor_bearing(name, x)
            z_j = x["u_j"]
        else:
            z_i, z_j = shifted(x) if name == "VioProjectionErrorTd" else (x["z_i"], x["z_j"])
            bearing = np.append(z_i, 1.0)
        X = R("q_bc").T @ R("q_j").T @ R("q_i") @ R("q_bc") @ bearing
        want = (project_pixel(name, X[None], x)[0] if pixel else X[:2] / X[2]) - z_j
        B.close(outputs[0], want, 1e-12, f32)
    cases.append(B.Case(name, "rho = 0 (point at infinity)", at_infinity, infinity_check, fd=True))
    cases += [B.Case(name, "q_i scaled by 2 (not unit)", dict(base, q_i=2.0 * base["q_i"]), B.all_finite),
              B.Case(name, "q_bc = -q_bc (same rotation)", dict(base, q_bc=-base["q_bc"]), B.all_finite)]
    return cases
