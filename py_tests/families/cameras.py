"""Camera models (derive/errors/cameras.py): valid inputs, independent references, scale.

The references re-implement each model from its published definition with NumPy (OpenCV's
radial-tangential and fisheye formulas, Usenko et al.'s double sphere), not from derive/.
"""

import importlib

import numpy as np

from .. import bad_inputs as B
from .. import numeric as N


# --- the models, independently -------------------------------------------------------
def _model(meta):
    name = meta["name"]
    for model in ("Radtan", "Equidistant", "DoubleSphere"):
        if model in name:
            return model
    return "Pinhole"


def project(model, Xc, k, d=None):
    """Pixel (..., 2) of camera-frame points (..., 3)."""
    Xc, k = np.asarray(Xc, float), np.asarray(k, float)
    x, y, z = Xc[..., 0], Xc[..., 1], Xc[..., 2]
    if model == "DoubleSphere":
        xi, alpha = d[..., 0], d[..., 1]
        d1 = np.sqrt(x * x + y * y + z * z)
        zeta = xi * d1 + z
        d2 = np.sqrt(x * x + y * y + zeta * zeta)
        den = alpha * d2 + (1 - alpha) * zeta
        a, b = x / den, y / den
    else:
        a, b = x / z, y / z
        r2 = a * a + b * b
        if model == "Radtan":
            k1, k2, p1, p2, k3 = np.moveaxis(d, -1, 0)
            radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
            a, b = (a * radial + 2 * p1 * a * b + p2 * (r2 + 2 * a * a),
                    b * radial + p1 * (r2 + 2 * b * b) + 2 * p2 * a * b)
        elif model == "Equidistant":
            k1, k2, k3, k4 = np.moveaxis(d, -1, 0)
            r = np.sqrt(r2)
            theta = np.arctan(r)
            th2 = theta * theta
            theta_d = theta * (1 + k1 * th2 + k2 * th2**2 + k3 * th2**3 + k4 * th2**4)
            # θ_d/r → 1 + … on the axis; the exact limit there is 1 (θ/r → 1)
            ratio = np.where(r > 0, theta_d / np.where(r > 0, r, 1.0), 1.0)
            a, b = ratio * a, ratio * b
    return np.stack([k[..., 0] * a + k[..., 2], k[..., 1] * b + k[..., 3]], axis=-1)


def double_sphere_validity(Xc, d):
    xi, alpha = d[..., 0], d[..., 1]
    w1 = np.where(alpha <= 0.5, alpha / (1 - alpha), (1 - alpha) / alpha)
    w2 = (w1 + xi) / np.sqrt(2 * w1 * xi + xi * xi + 1)
    return Xc[..., 2] + w2 * np.linalg.norm(Xc, axis=-1)


def unproject_double_sphere(p, k, d):
    """Usenko et al.'s closed form, (bearing, validity)."""
    xi, alpha = d[..., 0], d[..., 1]
    mx, my = (p[..., 0] - k[..., 2]) / k[..., 0], (p[..., 1] - k[..., 3]) / k[..., 1]
    r2 = mx * mx + my * my
    q = 1 - (2 * alpha - 1) * r2
    mz = (1 - alpha * alpha * r2) / (alpha * np.sqrt(np.maximum(q, 0)) + 1 - alpha)
    s = (mz * xi + np.sqrt(mz * mz + (1 - xi * xi) * r2)) / (mz * mz + r2)
    return np.stack([s * mx, s * my, s * mz - xi], axis=-1), q


def undistort_radtan(p, k, d, iterations=30):
    """The normalised point u with radtan(u) = m = [(u − cx)/fx, (v − cy)/fy]: 30 Newton
    steps on the forward model (its 2×2 Jacobian written out here), from u = m."""
    m = np.stack([(p[..., 0] - k[..., 2]) / k[..., 0], (p[..., 1] - k[..., 3]) / k[..., 1]], axis=-1)
    k1, k2, p1, p2, k3 = np.moveaxis(np.asarray(d, float), -1, 0)
    u = m.copy()
    for _ in range(iterations):
        a, b = u[..., 0], u[..., 1]
        r2 = a * a + b * b
        rho = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
        drho = k1 + 2 * k2 * r2 + 3 * k3 * r2**2
        f0 = a * rho + 2 * p1 * a * b + p2 * (r2 + 2 * a * a) - m[..., 0]
        f1 = b * rho + p1 * (r2 + 2 * b * b) + 2 * p2 * a * b - m[..., 1]
        j00 = rho + 2 * a * a * drho + 2 * p1 * b + 6 * p2 * a
        j01 = 2 * a * b * drho + 2 * p1 * a + 2 * p2 * b
        j11 = rho + 2 * b * b * drho + 6 * p1 * b + 2 * p2 * a
        det = j00 * j11 - j01 * j01
        u = u - np.stack([(j11 * f0 - j01 * f1) / det, (j00 * f1 - j01 * f0) / det], axis=-1)
    return u


def undistort_equidistant(p, k, d, iterations=30):
    """The normalised point tan(θ)/θ_d·m, m = [(u − cx)/fx, (v − cy)/fy], θ_d = |m|, with θ
    the root of θ·(1 + k1θ² + k2θ⁴ + k3θ⁶ + k4θ⁸) = θ_d: 30 Newton steps on θ itself (not
    on the kernel's θ/θ_d), from θ = θ_d; [0, 0] at the principal point."""
    m = np.stack([(p[..., 0] - k[..., 2]) / k[..., 0], (p[..., 1] - k[..., 3]) / k[..., 1]], axis=-1)
    k1, k2, k3, k4 = np.moveaxis(np.asarray(d, float), -1, 0)
    theta_d = np.linalg.norm(m, axis=-1)
    theta = theta_d.copy()
    for _ in range(iterations):
        t2 = theta * theta
        f = theta * (1 + k1 * t2 + k2 * t2**2 + k3 * t2**3 + k4 * t2**4) - theta_d
        theta = theta - f / (1 + 3 * k1 * t2 + 5 * k2 * t2**2 + 7 * k3 * t2**3 + 9 * k4 * t2**4)
    safe = np.where(theta_d > 0, theta_d, 1.0)
    return m * np.where(theta_d > 0, np.tan(theta) / safe, 0.0)[..., None]


def equidistant_monotonic(theta, d, margin=0.2):
    """θ_d'(·) ≥ margin on [0, θ] (checked at 64 points): where Newton's root is the model's."""
    k1, k2, k3, k4 = np.moveaxis(np.asarray(d, float), -1, 0)
    ok = np.ones(np.shape(theta), bool)
    for f in np.linspace(0.0, 1.0, 64):
        t2 = (f * theta) ** 2
        ok &= 1 + 3 * k1 * t2 + 5 * k2 * t2**2 + 7 * k3 * t2**3 + 9 * k4 * t2**4 >= margin
    return ok


# --- sampling ----------------------------------------------------------------------------
def _directions(rng, n, max_angle):
    """Unit directions at angles from the optical axis covering the equidistant series
    branch (r² < 0.01), its threshold (r = 0.1: θ = atan 0.1) and up to max_angle. The
    axis itself and 1e-300 off it are boundary cases (FD-checked there): on the axis
    J_distortion vanishes, and the mutation test needs entries nonzero in every sample."""
    special = [0.02, 0.05, 0.09, np.arctan(0.1) - 1e-9, np.arctan(0.1),
               np.arctan(0.1) + 1e-9, 0.5, max_angle]
    angles = np.concatenate([special, rng.uniform(0.02, max_angle, n - len(special))])[:n]
    # azimuths kept 0.2 rad off the image axes, so that every J_distortion entry is nonzero
    # in every sample (the FD mutation test flips one); the axes are a boundary case
    phi = rng.uniform(0.2, np.pi / 2 - 0.2, n) + np.pi / 2 * rng.integers(0, 4, n)
    return np.stack([np.sin(angles) * np.cos(phi), np.sin(angles) * np.sin(phi), np.cos(angles)], axis=1)


# A fisheye camera's focal lengths (px), for the equidistant and double sphere samplers here
# and the VIO fisheye factor's (py_tests/families/vio.py).
FISHEYE_FOCAL = (200, 500)


def equidistant_distortion(rng, n):
    """(n, 4) OpenCV-typical equidistant k1..k4: |k| ≤ [0.05, 0.02, 0.01, 0.005]."""
    return np.stack([rng.uniform(-0.05, 0.05, n), rng.uniform(-0.02, 0.02, n),
                     rng.uniform(-0.01, 0.01, n), rng.uniform(-0.005, 0.005, n)], axis=1)


def _distortion(model, rng, n):
    if model == "Radtan":
        return np.stack([rng.uniform(-0.3, 0.1, n), rng.uniform(-0.05, 0.1, n), rng.uniform(-2e-3, 2e-3, n),
                         rng.uniform(-2e-3, 2e-3, n), rng.uniform(-0.02, 0.02, n)], axis=1)
    if model == "Equidistant":
        return equidistant_distortion(rng, n)
    if model == "DoubleSphere":
        return np.stack([rng.uniform(-0.4, 0.6, n), rng.uniform(0.3, 0.75, n)], axis=1)
    return np.zeros((n, 0))


MAX_ANGLE = {"Pinhole": 0.7, "Radtan": 0.6, "Equidistant": 1.4, "DoubleSphere": 1.75}


# UnprojectEquidistant's FD samples stop at 1.3 rad and keep θ_d' ≥ 0.5, inside its stated
# range (1.4 rad, θ_d' ≥ 0.2): towards 1.4 or the fold the central difference's own
# truncation error in k4 (∂θ/∂k4 = −θ⁹/θ_d', near tan's pole) passes the tolerance — it
# shrinks as h² onto the kernel's value. test_camera_models.py checks
# every Jacobian up to 1.4 against ProjectEquidistant's by the implicit-function relation.
UNPROJECT_FD_MAX_ANGLE = 1.3


def camera_points(model, rng, n, d, max_angle=None):
    """Camera-frame points inside the model's domain (double sphere: validity > 0.05·d1)."""
    depth = np.exp(rng.uniform(np.log(0.5), np.log(20.0), size=n))
    dirs = _directions(rng, n, max_angle or MAX_ANGLE[model])
    if model == "DoubleSphere":
        for _ in range(50):
            bad = double_sphere_validity(dirs, d) <= 0.05
            if not bad.any():
                break
            dirs[bad] = _directions(rng, int(bad.sum()) + 10, 1.2)[-int(bad.sum()):]
    return dirs * depth[:, None]


def _pose_point(meta, R, t, Xc):
    """The world point with X_c = R·X + t (TcwLeft) or X_c = Rᵀ·(X − t) (TwcRight)."""
    if "TwcRight" in meta["name"]:
        return np.einsum("nij,nj->ni", R, Xc) + t
    return np.einsum("nji,nj->ni", R, Xc - t)


def camera_point(meta, inputs):
    if "X_c" in inputs:
        return inputs["X_c"]
    R, t, X = inputs["R"], inputs["t"], inputs["X"]
    if "TwcRight" in meta["name"]:
        return np.einsum("nji,nj->ni", R, X - t)
    return np.einsum("nij,nj->ni", R, X) + t


def sample(meta, n, rng):
    model = _model(meta)
    d = _distortion(model, rng, n)
    fish = model in ("Equidistant", "DoubleSphere")
    f_lo, f_hi = FISHEYE_FOCAL if fish else (300, 1200)
    k = np.stack([rng.uniform(f_lo, f_hi, n), rng.uniform(f_lo, f_hi, n),
                  rng.uniform(200, 700, n), rng.uniform(150, 500, n)], axis=1)
    Xc = camera_points(model, rng, n, d,
                       UNPROJECT_FD_MAX_ANGLE if meta["name"] == "UnprojectEquidistant" else None)
    if meta["name"] == "UnprojectEquidistant":
        # inside UnprojectEquidistant's stated range: the model monotonic up to the point's θ
        # (with the FD samples' margin, UNPROJECT_FD_MAX_ANGLE)
        theta = np.arctan2(np.linalg.norm(Xc[:, :2], axis=1), Xc[:, 2])
        bad = ~equidistant_monotonic(theta, d, margin=0.5)
        d[bad] *= 0.25
    values = {"intrinsics": k, "distortion": d, "X_c": Xc}
    if meta["name"].startswith("Unproject"):
        values["p"] = project(model, Xc, k, d)
    elif "R" in {i["name"] for i in meta["inputs"]}:
        w = N.rotation_vectors(rng, n, 3.0)
        R = np.stack([N.so3_exp(v) for v in w])
        t = rng.uniform(-3.0, 3.0, size=(n, 3))
        values.update(R=R, t=t, X=_pose_point(meta, R, t, Xc),
                      p=project(model, Xc, k, d) + rng.normal(scale=3.0, size=(n, 2)))
    return {i["name"]: values[i["name"]] for i in meta["inputs"]}


def keep_in_front(meta, inputs):
    """After the special-points test replaced R: the world point that puts X_c at a fixed
    point in front of the camera under the kernel's pose convention."""
    if "R" not in inputs:
        return inputs
    n = len(inputs["R"])
    return dict(inputs, X=_pose_point(meta, inputs["R"], inputs["t"], np.tile([0.3, -0.2, 2.0], (n, 1))))


def reference(meta, inputs):
    model = _model(meta)
    d = inputs.get("distortion")
    if meta["name"] == "UnprojectDoubleSphere":
        return unproject_double_sphere(inputs["p"], inputs["intrinsics"], d)[0]
    if meta["name"] == "UnprojectRadtan":
        return undistort_radtan(inputs["p"], inputs["intrinsics"], d)
    if meta["name"] == "UnprojectEquidistant":
        return undistort_equidistant(inputs["p"], inputs["intrinsics"], d)
    pixel = project(model, camera_point(meta, inputs), inputs["intrinsics"], d)
    return pixel if "X_c" in inputs else inputs["p"] - pixel


def scale(meta, inputs):
    """S per sample: pixels, principal point and f·|X|/|z|-sized terms (a bearing: 1 plus
    the normalised coordinates' magnitude)."""
    k = inputs["intrinsics"]
    if meta["name"].startswith("Unproject"):
        m = (np.abs(inputs["p"]) + np.abs(k[:, 2:])) / np.abs(k[:, :2])
        return 1.0 + 4 * m.max(axis=1) ** 2
    Xc = camera_point(meta, inputs)
    size = np.linalg.norm(Xc, axis=1)
    if "R" in inputs:
        size = size + np.linalg.norm(inputs["X"], axis=1) + np.linalg.norm(inputs["t"], axis=1)
    depth = np.abs(Xc[:, 2])
    if _model(meta) == "DoubleSphere":
        # the projection divides by m = α·d2 + (1 − α)·ζ, not by z: near the model's fold
        # (z < 0 with ξ < 0) m is several times smaller than |X_c|, and the terms f·X/m
        # that large
        xi, alpha = inputs["distortion"][:, 0], inputs["distortion"][:, 1]
        d1 = np.linalg.norm(Xc, axis=1)
        zeta = xi * d1 + Xc[:, 2]
        depth = np.abs(alpha * np.sqrt(Xc[:, 0]**2 + Xc[:, 1]**2 + zeta**2) + (1 - alpha) * zeta)
    obs = np.abs(inputs["p"]).max(axis=1) if "p" in inputs else 0.0
    return obs + np.abs(k[:, 2:]).max(axis=1) + np.abs(k[:, :2]).max(axis=1) * size / depth


def jacobian_scale(meta, inputs, name):
    """Float32 term scale of J_distortion: its entries are f·θ^(2k+1)-sized powers of θ
    (r²), whose float32 relative error is (2k + 1)× that of X_c — itself ε·|X|/|X_c| from
    the cancellation in R·X + t. So 10·max|J_distortion|·(|X| + |t| + |X_c|)/|X_c|.
    An unprojection's J_distortion comes from an implicit-function solve (or, for double
    sphere, a square root that cancels near the validity boundary), whose conditioning
    the sample decides: its term scale is the measured one (numeric.rounding_sensitivity)."""
    if name != "J_distortion":
        return 0.0
    fn = getattr(importlib.import_module("slamjac_kernels.cameras"), meta["python_function"])
    if meta["name"].startswith("Unproject"):
        return N.rounding_sensitivity(fn, meta, inputs, name)
    Xc = camera_point(meta, inputs)
    size = np.linalg.norm(Xc, axis=1)
    if "R" in inputs:
        size = size + np.linalg.norm(inputs["X"], axis=1) + np.linalg.norm(inputs["t"], axis=1)
    J = fn(*[inputs[i["name"]] for i in meta["inputs"]])[-1]
    return 10 * np.abs(J).max(axis=(1, 2)) * size / np.linalg.norm(Xc, axis=1)


# --- boundary cases (py_tests/test_hardening_bad_input.py) -----------------------------------
def _with_camera_point(meta, base, Xc):
    x = dict(base)
    Xc = np.asarray(Xc, float)
    if "X_c" in base:
        x["X_c"] = Xc
    else:
        x.update(R=np.eye(3), t=np.array([0.4, -0.3, 1.5]))
        x["X"] = Xc + x["t"] if "TwcRight" in meta["name"] else Xc - x["t"]
    return x


def boundary_cases(meta, base):
    model = _model(meta)
    name = meta["name"]
    cases = []
    if name in ("UnprojectRadtan", "UnprojectEquidistant"):
        k = base["intrinsics"]
        far = ([0.3, 0.25] if name == "UnprojectRadtan"            # distorted radius 0.39
               else [1.2, 0.5])                                     # θ_d = 1.3 (θ ≈ 1.3 rad)
        for label, m in (("principal point", [0.0, 0.0]), ("1e-300 off the principal point", [1e-300, 0.0]),
                         ("1e-8 off the principal point", [0.0, 1e-8]),
                         ("tan(θ)/θ near its series threshold (θ_d = 0.1)", [0.06, 0.08]),
                         (f"distorted radius {np.hypot(*far):.2g}", far)):
            if name == "UnprojectRadtan" and label.startswith(("1e-8", "tan")):
                continue
            x = dict(base, p=k[2:] + k[:2] * np.array(m))

            def check(meta, inputs, outputs, f32=False):
                B.all_finite(meta, inputs, outputs)
                assert outputs[1][0] <= (1e-10 if f32 else 1e-28), outputs[1]   # Newton converged
            cases.append(B.Case(name, label, x, check, fd=True))
        return cases
    if name == "UnprojectDoubleSphere":
        k, d = base["intrinsics"], np.array([0.2, 0.7])    # α > ½: the image is a disc
        radius = 1 / np.sqrt(2 * 0.7 - 1)                    # r² = 1/(2α − 1)
        for label, r, valid in (("centre pixel", 0.0, True), ("inside the image disc", 0.9 * radius, True),
                                ("outside the image disc", 1.5 * radius, False)):
            x = dict(base, distortion=d, p=k[2:] + k[:2] * np.array([r, 0.0]))

            def check(meta, inputs, outputs, f32=False, valid=valid):
                B.all_finite(meta, inputs, outputs)
                assert (outputs[1][0] >= 0) == valid, outputs[1]
                if valid:
                    B.close(np.linalg.norm(outputs[0]), 1.0, 1e-12, f32)
            cases.append(B.Case(name, label, x, check, fd=valid))
        return cases
    if model != "DoubleSphere":
        cases.append(B.Case(name, "zero depth z = 0", _with_camera_point(meta, base, [0.3, -0.2, 0.0]),
                            B.residual_not_finite))
    for label, Xc in (("optical axis x = y = 0", [0.0, 0.0, 2.0]), ("on the image's x axis", [0.7, 0.0, 2.0]),
                      ("1e-300 off the optical axis", [1e-300, 0.0, 2.0])):
        cases.append(B.Case(name, label, _with_camera_point(meta, base, Xc), B.all_finite, fd=True))
    if model == "Equidistant":
        # r² exactly at the series threshold 0.01 (r = 0.1): the closed-form side
        cases.append(B.Case(name, "r² at the series threshold", _with_camera_point(meta, base, [0.2, 0.0, 2.0]),
                            B.all_finite, fd=True))
    if model == "DoubleSphere":
        d = np.array([0.3, 0.6])
        for label, Xc, valid in (("behind the camera, valid (110°)", [np.sin(1.92), 0.0, np.cos(1.92)], True),
                                 ("behind the camera, invalid", [0.1, 0.0, -1.0], False)):
            x = dict(_with_camera_point(meta, base, Xc), distortion=d)

            def check(meta, inputs, outputs, f32=False, valid=valid):
                B.all_finite(meta, inputs, outputs)
                assert (outputs[1][0] > 0) == valid, outputs[1]
            cases.append(B.Case(name, label, x, check, fd=valid))
    return cases
