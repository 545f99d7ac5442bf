"""The camera-model kernels (derive/errors/cameras.py) against external oracles.

* OpenCV (opencv-python-headless): ``cv2.projectPoints`` (radial-tangential) and
  ``cv2.fisheye.projectPoints`` (equidistant) give pixels and Jacobians w.r.t. the rotation
  vector w, the translation t, [fx, fy], [cx, cy] and the distortion. The mapping to ours,
  for X_c = Exp(w)·X + t and e = p − π(X_c):
    Project<Model>:   rvec = 0, tvec = 0, the point X_c: J_point = ∂π/∂tvec.
    Reprojection TcwLeft (δξ = [δω; δv], T ← Exp(δξ)·T, so δX_c = δω × X_c + δv):
      J_tvec = −J_v,  J_rvec = (−J_ω − J_v·[t]×)·J_l(w)   (R·X = X_c − t),
      J_point = −J_tvec·R, J_intrinsics = −J_(f, c), J_distortion = −J_dist.
  Column layouts (checked in OpenCV 5.1): projectPoints [w, t, f, c, dist];
  fisheye.projectPoints [f, c, dist, w, t, skew].
* Double sphere: project∘unproject = id over the valid region, |bearing| = 1.
* The two pose conventions: J_pose(TwcRight at T_wc) = −J_pose(TcwLeft at T_wc⁻¹).
"""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from . import numeric as N
from .families import cameras as F

cv2 = pytest.importorskip("cv2", reason="opencv-python-headless (the test extras) is not installed")

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "generated" / "python"))
K = importlib.import_module("slamjac_kernels.cameras")

# Agreement target of issue 23: 1e-9 relative per Jacobian block. Measured worst ratio of
# error to that tolerance: see the commit that added this file.
RTOL = 1e-9
WORST: dict = {}      # worst error/tolerance per quantity, for the record (pytest -s)


_KERNELS = {m["name"]: m for m in json.loads(
    (Path(__file__).resolve().parents[1] / "generated" / "kernels.json").read_text(encoding="utf-8"))}


def _sample(name, n, seed):
    return F.sample(_KERNELS[name], n, np.random.default_rng(seed))


def _camera_matrix(k):
    return np.array([[k[0], 0, k[2]], [0, k[1], k[3]], [0, 0, 1.0]])


def _cv_project(model, X, k, d, rvec, tvec):
    """OpenCV's pixels (n, 2) and Jacobian blocks {w, t, f, c, dist} (n, 2, ·)."""
    X = np.asarray(X, float).reshape(-1, 1, 3)
    if model == "Radtan":
        p, J = cv2.projectPoints(X, rvec, tvec, _camera_matrix(k), d)
        cols = {"w": (0, 3), "t": (3, 6), "f": (6, 8), "c": (8, 10), "dist": (10, 15)}
    else:
        p, J = cv2.fisheye.projectPoints(X, rvec, tvec, _camera_matrix(k), d)
        cols = {"f": (0, 2), "c": (2, 4), "dist": (4, 8), "w": (8, 11), "t": (11, 14)}
    J = J.reshape(-1, 2, J.shape[1])
    return p.reshape(-1, 2), {b: J[:, :, i:j] for b, (i, j) in cols.items()}


def _close(got, expected, what):
    got, expected = np.asarray(got), np.asarray(expected)
    tol = RTOL * max(np.abs(expected).max(), 1e-300)
    err = np.abs(got - expected).max()
    assert err <= tol, f"{what}: off by {err:.3g} (tolerance {tol:.3g})"
    WORST[what] = max(WORST.get(what, 0.0), err / tol)


@pytest.mark.parametrize("model", ["Radtan", "Equidistant"])
def test_project_matches_opencv(model):
    fn = getattr(K, f"project_{model.lower()}")
    x = _sample(f"Project{model}", 240, 7)
    for s in range(0, 240, 40):          # 6 calibrations × 40 points (OpenCV shares K, d per call)
        sl = slice(s, s + 40)
        k, d = x["intrinsics"][s], x["distortion"][s]
        pixel, J_point, J_k, J_d = fn(x["X_c"][sl], k, d)
        p_cv, J_cv = _cv_project(model, x["X_c"][sl], k, d, np.zeros(3), np.zeros(3))
        _close(pixel, p_cv, "pixel")
        _close(J_point, J_cv["t"], "J_point")
        _close(J_k, np.concatenate([J_cv["f"], J_cv["c"]], axis=2), "J_intrinsics")
        _close(J_d, J_cv["dist"], "J_distortion")
        # rvec = 0: ∂π/∂w = ∂π/∂X_c·(−[X_c]×), a second use of J_point
        _close(-np.einsum("nij,njk->nik", J_point, np.stack([N.hat(v) for v in x["X_c"][sl]])),
               J_cv["w"], "J_rvec")


@pytest.mark.parametrize("model", ["Radtan", "Equidistant"])
def test_reprojection_tcw_left_matches_opencv(model):
    name = f"ReprojectionError{model}TcwLeft"
    fn = getattr(K, f"reprojection_error_{model.lower()}_tcw_left")
    x = _sample(name, 60, 8)
    # OpenCV's Rodrigues Jacobian loses digits like ε/θ at small nonzero angles (4e-9
    # relative at θ = 1e-8, measured): compare at θ = 0 exactly and θ ≥ 1e-3 only
    # (our small-angle accuracy is the FD tests' business).
    angle = np.array([np.linalg.norm(N.so3_log(R)) for R in x["R"]])
    keep = (angle == 0) | (angle >= 1e-3)
    x = {k: v[keep] for k, v in x.items()}
    e, J_pose, J_point, J_k, J_d = fn(x["R"], x["t"], x["X"], x["p"], x["intrinsics"], x["distortion"])
    for s in range(len(x["R"])):
        R, t = x["R"][s], x["t"][s]
        w = N.so3_log(R)
        p_cv, J = _cv_project(model, x["X"][s], x["intrinsics"][s], x["distortion"][s], w, t)
        J = {b: v[0] for b, v in J.items()}
        J_w, J_v = J_pose[s][:, :3], J_pose[s][:, 3:]
        _close(e[s], x["p"][s] - p_cv[0], "e")
        _close(-J_v, J["t"], "J_pose translation block")
        _close((-J_w - J_v @ N.hat(t)) @ N.so3_left_jacobian(w), J["w"], "J_pose rotation block")
        _close(J_point[s], -J["t"] @ R, "J_point")
        _close(J_k[s], -np.concatenate([J["f"], J["c"]], axis=1), "J_intrinsics")
        _close(J_d[s], -J["dist"], "J_distortion")


@pytest.mark.parametrize("model", ["", "Radtan", "Equidistant", "DoubleSphere"])
def test_twc_right_pose_jacobian_is_minus_the_tcw_left_one(model):
    # (T_wc·Exp(δξ))⁻¹ = Exp(−δξ)·T_wc⁻¹: the same residual, J_pose exactly opposite.
    lower = {"": "", "Radtan": "radtan", "Equidistant": "equidistant", "DoubleSphere": "double_sphere"}[model]
    x = _sample(f"ReprojectionError{model}TwcRight", 50, 9)
    right = getattr(K, f"reprojection_error{'_' + lower if model else ''}_twc_right")
    extra = (x["distortion"],) if model else ()
    out_r = right(x["R"], x["t"], x["X"], x["p"], x["intrinsics"], *extra)
    if model:
        left = getattr(K, f"reprojection_error_{lower}_tcw_left")
    else:
        left = importlib.import_module("slamjac_kernels.reprojection").reprojection_error_se3_left
    R_cw = np.swapaxes(x["R"], 1, 2)
    t_cw = -np.einsum("nij,nj->ni", R_cw, x["t"])
    out_l = left(R_cw, t_cw, x["X"], x["p"], x["intrinsics"], *extra)
    # outputs: e, [validity (double sphere)], J_pose, J_point, J_intrinsics, [J_distortion]
    off = 1 if model == "DoubleSphere" else 0
    np.testing.assert_allclose(out_r[0], out_l[0], rtol=0, atol=1e-9)
    J_r, J_l = out_r[1 + off], out_l[1 + off]
    np.testing.assert_allclose(J_r, -J_l, rtol=0, atol=1e-10 * np.abs(J_l).max())
    for a, b in zip(out_r[2 + off:], out_l[2 + off:]):        # J_point, J_intrinsics, J_distortion
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-10 * np.abs(b).max())


def test_unproject_radtan_matches_opencv_undistort_points():
    # Inside the stated convergence range (the sampler's: undistorted points up to 0.6 rad
    # off the axis, OpenCV-typical distortion). cv2.undistortPoints iterates a fixed point
    # (5 steps by default, 1e-4 off here); asked for 1000 steps it converges, and then
    # agrees with our 5 Newton steps. R = P = I: the output is the normalised point.
    x = _sample("UnprojectRadtan", 120, 11)
    u, newton_residual, J_pixel, J_k, J_d = K.unproject_radtan(x["p"], x["intrinsics"], x["distortion"])
    assert np.all(newton_residual < 1e-28)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 1000, 1e-300)
    for s in range(120):
        got = cv2.undistortPoints(x["p"][s].reshape(1, 1, 2), _camera_matrix(x["intrinsics"][s]),
                                  x["distortion"][s], R=np.eye(3), P=np.eye(3), criteria=criteria)
        _close(u[s], got.reshape(2), "undistorted point")
    # the implicit-function Jacobian inverts Project's: J_pixel·(∂pixel/∂u) = I, with
    # ∂pixel/∂u = ∂pixel/∂X_c at X_c = [u, 1] restricted to its first two columns
    Xc = np.concatenate([u, np.ones((120, 1))], axis=1)
    J_point = K.project_radtan(Xc, x["intrinsics"], x["distortion"])[1][:, :, :2]
    eye = np.einsum("nij,njk->nik", J_pixel, J_point)
    np.testing.assert_allclose(eye, np.broadcast_to(np.eye(2), eye.shape), rtol=0, atol=1e-12)


def test_double_sphere_round_trip():
    x = _sample("ProjectDoubleSphere", 400, 10)
    pixel, validity, *_ = K.project_double_sphere(x["X_c"], x["intrinsics"], x["distortion"])
    assert np.all(validity > 0)
    bearing, q, *_ = K.unproject_double_sphere(pixel, x["intrinsics"], x["distortion"])
    assert np.all(q >= 0)
    unit = x["X_c"] / np.linalg.norm(x["X_c"], axis=1, keepdims=True)
    np.testing.assert_allclose(np.linalg.norm(bearing, axis=1), 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(bearing, unit, rtol=0, atol=1e-12)
    again = K.project_double_sphere(bearing, x["intrinsics"], x["distortion"])[0]
    np.testing.assert_allclose(again, pixel, rtol=0, atol=1e-12 * np.abs(pixel).max())
    # and J_pixel·J_point = I on the unit sphere's tangent: ∂(unproject)/∂p·∂π/∂X_c projects
    # onto the bearing's orthogonal complement for a unit X_c
    _, _, J_point, *_ = K.project_double_sphere(unit, x["intrinsics"], x["distortion"])
    _, _, J_pixel, *_ = K.unproject_double_sphere(pixel, x["intrinsics"], x["distortion"])
    eye = np.einsum("nij,njk->nik", J_point, J_pixel)
    np.testing.assert_allclose(eye, np.broadcast_to(np.eye(2), eye.shape), rtol=0, atol=1e-9)


def _equidistant_range(n, seed, max_angle=1.4, wide=False):
    """Points and distortion inside UnprojectEquidistant's stated range: θ up to 1.4 rad with
    |k| ≤ [0.05, 0.02, 0.01, 0.005], or (wide) up to 1.2 rad with |k| ≤ [0.2, 0.05, 0.02,
    0.01], redrawn until θ_d' ≥ 0.2 on [0, θ]; the azimuth anywhere."""
    rng = np.random.default_rng(seed)
    bound = np.array([0.2, 0.05, 0.02, 0.01] if wide else [0.05, 0.02, 0.01, 0.005])
    theta = np.concatenate([[1e-3, 0.0999, 0.1001, max_angle], rng.uniform(0.0, max_angle, n - 4)])
    d = rng.uniform(-bound, bound, (n, 4))
    for _ in range(100):
        bad = ~F.equidistant_monotonic(theta, d)
        if not bad.any():
            break
        d[bad] = rng.uniform(-bound, bound, (int(bad.sum()), 4))
    phi = rng.uniform(0.0, 2 * np.pi, n)
    Xc = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=1)
    k = np.stack([rng.uniform(200, 500, n), rng.uniform(200, 500, n),
                  rng.uniform(200, 700, n), rng.uniform(150, 500, n)], axis=1)
    return Xc, k, d


@pytest.mark.parametrize("wide", [False, True])
def test_unproject_equidistant_inverts_project_inside_its_range(wide):
    # Round trip: UnprojectEquidistant(ProjectEquidistant(X_c)) = X_c's normalised point,
    # and Newton's residual is at rounding level. Every Jacobian by the implicit-function
    # relation (ProjectEquidistant's Jacobians are OpenCV's, test_project_matches_opencv):
    # with π(u) = pixel of [u; 1], π(u(p, c, d); c, d) = p for all p, c, d, so
    # ∂π/∂u·J_pixel = I, ∂π/∂u·J_intrinsics = −∂π/∂c, ∂π/∂u·J_distortion = −∂π/∂d.
    Xc, k, d = _equidistant_range(400, 12 + wide, 1.2 if wide else 1.4, wide)
    p = K.project_equidistant(Xc, k, d)[0]
    u, newton_residual, J_pixel, J_k, J_d = K.unproject_equidistant(p, k, d)
    want = Xc[:, :2] / Xc[:, 2:]
    np.testing.assert_allclose(u, want, rtol=0, atol=2e-14 * (1 + np.abs(want).max()))
    assert np.all(newton_residual < 1e-28), newton_residual.max()
    Xu = np.concatenate([u, np.ones((len(u), 1))], axis=1)
    _, J_point, Jp_k, Jp_d = K.project_equidistant(Xu, k, d)
    D = J_point[:, :, :2]
    for what, got, expected in (("J_pixel", J_pixel, np.broadcast_to(np.eye(2), J_pixel.shape)),
                                ("J_intrinsics", J_k, -Jp_k), ("J_distortion", J_d, -Jp_d)):
        lhs = np.einsum("nij,njk->nik", D, got)
        size = np.abs(expected).max(axis=(1, 2)) + np.abs(D).max(axis=(1, 2)) * np.abs(got).max(axis=(1, 2))
        err = (np.abs(lhs - expected).max(axis=(1, 2)) / size).max()
        assert err < 1e-13, (what, err)
        WORST[f"{what} (implicit relation)"] = max(WORST.get(f"{what} (implicit relation)", 0.0), err)


def test_unproject_equidistant_matches_opencv_fisheye_undistort_points():
    # cv2.fisheye.undistortPoints solves θ·P(θ²) = θ_d by Newton too; given enough steps
    # (COUNT only: with an EPS criterion it flags a non-converged point) it agrees with ours
    # wherever it inverts the model: it clamps θ_d to [−π/2, π/2], so the comparison keeps
    # θ_d < π/2 (θ up to 1.4 rad nevertheless), and off the principal point (where OpenCV
    # divides 0 by 0). R = P = I: the output is the normalised point.
    Xc, k, d = _equidistant_range(240, 13)
    t2 = np.arctan2(np.linalg.norm(Xc[:, :2], axis=1), Xc[:, 2]) ** 2
    theta_d = np.sqrt(t2) * (1 + t2 * (d[:, 0] + t2 * (d[:, 1] + t2 * (d[:, 2] + t2 * d[:, 3]))))
    keep = theta_d < np.pi / 2 - 1e-6
    assert keep.sum() > 200
    p = K.project_equidistant(Xc, k, d)[0]
    u = K.unproject_equidistant(p, k, d)[0]
    criteria = (cv2.TERM_CRITERIA_COUNT, 100, 0.0)
    for s in np.flatnonzero(keep):
        got = cv2.fisheye.undistortPoints(p[s].reshape(1, 1, 2), _camera_matrix(k[s]), d[s],
                                          R=np.eye(3), P=np.eye(3), criteria=criteria)
        _close(u[s], got.reshape(2), "fisheye undistorted point")
