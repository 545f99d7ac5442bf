#!/usr/bin/env python3
"""Issue 23's agreement table: the camera and VIO kernels against their external oracles,
and the finite-difference tests that cover each kernel. One command, a few seconds:

    python bench/camera_agreement.py            # Markdown tables on stdout

Not a test (py_tests/test_camera_models.py and py_tests/test_vio_vins_oracle.py assert the
same agreements against tolerances); this prints the measured numbers. It runs on the
generated NumPy kernels of the checkout (generated/python), in double.

Agreement: for each output block, max over the sampled calls of
max|ours − oracle| / max|oracle| (the block's largest entry: the relative error a solver
sees). The oracles, and how each kernel is mapped onto them:

* OpenCV (opencv-python-headless, the test extras): cv2.projectPoints (radial-tangential)
  and cv2.fisheye.projectPoints (equidistant), with the mapping of test_camera_models.py's
  module doc: Project<Model> at rvec = tvec = 0; Reprojection TcwLeft through the rotation
  vector's left Jacobian; TwcRight at T_cw = T_wc⁻¹ with J_pose(TwcRight) = −J_pose(TcwLeft)
  (the relation the kernels' docs state), then as TcwLeft. Unproject<Model>: the point
  against cv2.undistortPoints / cv2.fisheye.undistortPoints (run to convergence), and its
  Jacobians against the implicit-function relation built from OpenCV's projection
  Jacobians at X_c = [u; 1]: J_pixel = D⁻¹, J_intrinsics = −D⁻¹·∂π/∂(f, c),
  J_distortion = −D⁻¹·∂π/∂d, D = ∂π/∂[u] (OpenCV's tvec columns x, y).
* VINS-Mono's ProjectionFactor / ProjectionTdFactor formulas as re-typed in
  py_tests/test_vio_vins_oracle.py (vins_projection), at the family sampler's states:
  the normalised factors directly (residual and Jacobians scaled by its sqrt_info), the
  pixel variant through diag(fx, fy), the fisheye pixel variant through ProjectEquidistant's
  J_point (itself OpenCV-checked above).

FD coverage: the Python tests parametrised over kernels.json in py_tests/test_kernels_fd.py
(collected by pytest, so the list is what pytest runs) and the C++ typed test cases of
cpp_tests/test_cameras.cpp and test_vio.cpp (read from the sources: the case list's order
gives the gtest name Suite/<index>.JacobiansMatchCentralFiniteDifferences).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "generated" / "python"))

try:
    import cv2  # noqa: F401
    import numpy as np
except ImportError as exc:
    print(f"camera_agreement.py: needs numpy and opencv-python-headless ({exc.name} is missing)",
          file=sys.stderr)
    sys.exit(2)

from py_tests import numeric as N                      # noqa: E402
from py_tests import test_camera_models as TC          # noqa: E402
from py_tests import test_vio_vins_oracle as TV        # noqa: E402
from py_tests.families import vio as vio_family        # noqa: E402
from slamjac_kernels import cameras as K               # noqa: E402
from slamjac_kernels import vio as V                   # noqa: E402

WORST: dict = {}          # {kernel: {block: worst relative difference}}


def record(kernel, block, got, expected):
    got, expected = np.asarray(got, float), np.asarray(expected, float)
    rel = float(np.abs(got - expected).max() / max(np.abs(expected).max(), 1e-300))
    blocks = WORST.setdefault(kernel, {})
    blocks[block] = max(blocks.get(block, 0.0), rel)


# --------------------------------------------------------------------------- OpenCV

def project(model):
    name = f"Project{model}"
    fn = getattr(K, f"project_{model.lower()}")
    x = TC._sample(name, 240, 7)
    for s in range(0, 240, 40):
        sl = slice(s, s + 40)
        k, d = x["intrinsics"][s], x["distortion"][s]
        pixel, J_point, J_k, J_d = fn(x["X_c"][sl], k, d)
        p_cv, J = TC._cv_project(model, x["X_c"][sl], k, d, np.zeros(3), np.zeros(3))
        for n in range(40):
            record(name, "pixel", pixel[n], p_cv[n])
            record(name, "J_point", J_point[n], J["t"][n])
            record(name, "J_intrinsics", J_k[n], np.concatenate([J["f"][n], J["c"][n]], axis=1))
            record(name, "J_distortion", J_d[n], J["dist"][n])


def _compare_tcw_left(name, model, R, t, X, p, k, d, e, J_pose, J_point, J_k, J_d):
    """One TcwLeft-convention call (e, J_pose = [J_ω | J_v], …) against OpenCV at (R, t)."""
    w = N.so3_log(R)
    p_cv, J = TC._cv_project(model, X, k, d, w, t)
    J = {b: v[0] for b, v in J.items()}
    J_w, J_v = J_pose[:, :3], J_pose[:, 3:]
    record(name, "e", e, p - p_cv[0])
    # OpenCV's pose Jacobian is [∂/∂rvec, ∂/∂tvec]; ours mapped onto it, as one block
    record(name, "J_pose", np.hstack([(-J_w - J_v @ N.hat(t)) @ N.so3_left_jacobian(w), -J_v]),
           np.hstack([J["w"], J["t"]]))
    record(name, "J_point", J_point, -J["t"] @ R)
    record(name, "J_intrinsics", J_k, -np.concatenate([J["f"], J["c"]], axis=1))
    record(name, "J_distortion", J_d, -J["dist"])


def _away_from_small_angles(x, key="R"):
    # OpenCV's Rodrigues Jacobian loses digits like ε/θ at small nonzero angles
    # (test_reprojection_tcw_left_matches_opencv): θ = 0 exactly, or θ ≥ 1e-3
    angle = np.array([np.linalg.norm(N.so3_log(R)) for R in x[key]])
    keep = (angle == 0) | (angle >= 1e-3)
    return {k: v[keep] for k, v in x.items()}


def reprojection(model, convention):
    name = f"ReprojectionError{model}{convention}"
    fn = getattr(K, f"reprojection_error_{model.lower()}_{'tcw_left' if convention == 'TcwLeft' else 'twc_right'}")
    x = TC._sample(name, 60, 8)
    out = fn(x["R"], x["t"], x["X"], x["p"], x["intrinsics"], x["distortion"])
    if convention == "TcwLeft":
        R_cw, t_cw, sign = x["R"], x["t"], 1.0
    else:        # T_cw = T_wc⁻¹, J_pose(TcwLeft) = −J_pose(TwcRight)
        R_cw = np.swapaxes(x["R"], 1, 2)
        t_cw = -np.einsum("nij,nj->ni", R_cw, x["t"])
        sign = -1.0
    angle = np.array([np.linalg.norm(N.so3_log(R)) for R in R_cw])
    for s in np.flatnonzero((angle == 0) | (angle >= 1e-3)):
        e, J_pose, J_point, J_k, J_d = (o[s] for o in out)
        _compare_tcw_left(name, model, R_cw[s], t_cw[s], x["X"][s], x["p"][s], x["intrinsics"][s],
                          x["distortion"][s], e, sign * J_pose, J_point, J_k, J_d)


def _implicit(name, model, u, k, d, J_pixel, J_k, J_d):
    """Unproject's Jacobians against OpenCV's projection Jacobians at X_c = [u; 1]."""
    _, J = TC._cv_project(model, np.append(u, 1.0), k, d, np.zeros(3), np.zeros(3))
    J = {b: v[0] for b, v in J.items()}
    Dinv = np.linalg.inv(J["t"][:, :2])
    record(name, "J_pixel", J_pixel, Dinv)
    record(name, "J_intrinsics", J_k, -Dinv @ np.concatenate([J["f"], J["c"]], axis=1))
    record(name, "J_distortion", J_d, -Dinv @ J["dist"])


def unproject_radtan():
    name = "UnprojectRadtan"
    x = TC._sample(name, 120, 11)
    u, _, J_pixel, J_k, J_d = K.unproject_radtan(x["p"], x["intrinsics"], x["distortion"])
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 1000, 1e-300)
    for s in range(120):
        k, d = x["intrinsics"][s], x["distortion"][s]
        got = cv2.undistortPoints(x["p"][s].reshape(1, 1, 2), TC._camera_matrix(k), d,
                                  R=np.eye(3), P=np.eye(3), criteria=criteria)
        record(name, "u", u[s], got.reshape(2))
        _implicit(name, "Radtan", u[s], k, d, J_pixel[s], J_k[s], J_d[s])


def unproject_equidistant():
    name = "UnprojectEquidistant"
    Xc, k, d = TC._equidistant_range(240, 13)
    t2 = np.arctan2(np.linalg.norm(Xc[:, :2], axis=1), Xc[:, 2]) ** 2
    theta_d = np.sqrt(t2) * (1 + t2 * (d[:, 0] + t2 * (d[:, 1] + t2 * (d[:, 2] + t2 * d[:, 3]))))
    p = K.project_equidistant(Xc, k, d)[0]
    u, _, J_pixel, J_k, J_d = K.unproject_equidistant(p, k, d)
    criteria = (cv2.TERM_CRITERIA_COUNT, 100, 0.0)
    # OpenCV clamps θ_d to π/2 and divides 0 by 0 at the principal point (the test's range)
    for s in np.flatnonzero((theta_d < np.pi / 2 - 1e-6) & (t2 > 0)):
        got = cv2.fisheye.undistortPoints(p[s].reshape(1, 1, 2), TC._camera_matrix(k[s]), d[s],
                                          R=np.eye(3), P=np.eye(3), criteria=criteria)
        record(name, "u", u[s], got.reshape(2))
        _implicit(name, "Equidistant", u[s], k[s], d[s], J_pixel[s], J_k[s], J_d[s])


# --------------------------------------------------------------------------- VINS-Mono

def vio_states(n=200, seed=2318):
    """The oracle test's states (its `states` fixture, with more of them)."""
    kernels = json.loads((ROOT / "generated" / "kernels.json").read_text(encoding="utf-8"))
    meta = next(k for k in kernels if k["name"] == "VioProjectionErrorTd")
    rng = np.random.default_rng(seed)
    x = vio_family.sample(meta, n, rng)
    x["row_i"] = rng.uniform(0, 480, n)
    x["row_j"] = rng.uniform(0, 480, n)
    x["TR"] = rng.uniform(0.0, 0.03, n)
    return [{k: v[s] for k, v in x.items()} for s in range(n)]


def vio():
    W = TV.SQRT_INFO
    Kp = np.array([480.0, 470.0, 322.0, 241.0])
    Ke = np.array([285.0, 281.0, 372.0, 243.0])
    de = np.array([-0.013, 0.021, -0.009, 0.0018])
    names = ("J_pose_i", "J_pose_j", "J_extrinsic")
    for x in vio_states():
        args, blocks = TV._pose_args(x), TV._blocks(x)
        res, (V_i, V_j, V_ex, V_f, _) = TV.vins_projection(*blocks, x["rho"], x["z_i"], x["z_j"])
        theirs = (V_i[:, :6], V_j[:, :6], V_ex[:, :6])

        ours = V.vio_projection_error(*args, x["z_i"], x["z_j"])
        record("VioProjectionError", "r", W @ ours[0], res)
        for b, J, T in zip(names, ours[1:4], theirs):
            record("VioProjectionError", b, W @ J, T)
        record("VioProjectionError", "J_rho", W @ ours[4][:, 0], V_f)

        ROW = 480.0
        td_i = x["td_i"] - x["TR"] / ROW * (x["row_i"] - ROW / 2)
        td_j = x["td_j"] - x["TR"] / ROW * (x["row_j"] - ROW / 2)
        ours = V.vio_projection_error_td(*args, x["td"], x["z_i"], x["z_j"], x["vel_i"], x["vel_j"],
                                         td_i, td_j)
        r_td, (T_i, T_j, T_ex, T_f, T_td) = TV.vins_projection(
            *blocks, x["rho"], x["z_i"], x["z_j"], td=x["td"], td_i=x["td_i"], td_j=x["td_j"],
            velocity_i=x["vel_i"], velocity_j=x["vel_j"], row_i=x["row_i"], row_j=x["row_j"],
            TR=x["TR"], ROW=ROW)
        record("VioProjectionErrorTd", "r", W @ ours[0], r_td)
        for b, J, T in zip(names, ours[1:4], (T_i, T_j, T_ex)):
            record("VioProjectionErrorTd", b, W @ J, T[:, :6])
        record("VioProjectionErrorTd", "J_rho", W @ ours[4][:, 0], T_f)
        record("VioProjectionErrorTd", "J_td", W @ ours[5][:, 0], T_td)

        F = np.diag(Kp[:2]) @ np.linalg.inv(W)
        ours = V.vio_projection_error_pixel(*args, Kp[:2] * x["z_i"] + Kp[2:],
                                            Kp[:2] * x["z_j"] + Kp[2:], Kp)
        record("VioProjectionErrorPixel", "r", ours[0], F @ res)
        for b, J, T in zip(names, ours[1:4], theirs):
            record("VioProjectionErrorPixel", b, J, F @ T)
        record("VioProjectionErrorPixel", "J_rho", ours[4][:, 0], F @ V_f)

        u_i = K.project_equidistant(np.append(x["z_i"], 1.0), Ke, de)[0]
        u_j = K.project_equidistant(np.append(x["z_j"], 1.0), Ke, de)[0]
        ours = V.vio_projection_error_pixel_equidistant(*args, u_i, u_j, Ke, de)
        n = np.linalg.solve(W, res) + x["z_j"]
        g, J_point = K.project_equidistant(np.append(n, 1.0), Ke, de)[:2]
        D = J_point[:, :2] @ np.linalg.inv(W)
        record("VioProjectionErrorPixelEquidistant", "r", ours[0], g - u_j)
        for b, J, T in zip(names, ours[1:4], theirs):
            record("VioProjectionErrorPixelEquidistant", b, J, D @ T)
        record("VioProjectionErrorPixelEquidistant", "J_rho", ours[4][:, 0], D @ V_f)


# --------------------------------------------------------------------------- FD coverage

FD_PY = ("test_jacobians_against_finite_differences_on_the_manifold", "test_fd_error_is_well_below_tolerance")
FD_CPP = "JacobiansMatchCentralFiniteDifferences"


def python_fd_tests() -> dict:
    """{kernel: [pytest ids]} of the FD tests pytest collects in test_kernels_fd.py."""
    r = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider",
                        "py_tests/test_kernels_fd.py"], cwd=ROOT, capture_output=True, text=True)
    out: dict = {}
    for line in r.stdout.splitlines():
        m = re.match(r"py_tests/test_kernels_fd\.py::(\w+)\[(\w+)\]$", line.strip())
        if m and m.group(1) in FD_PY:
            out.setdefault(m.group(2), []).append(m.group(1))
    return out


def cpp_fd_tests() -> dict:
    """{kernel: [gtest names]} of the typed FD test cases (double and float)."""
    out: dict = {}
    for source, suite, cases in (("test_cameras.cpp", "Cameras", "CameraCases"),
                                 ("test_vio.cpp", "Vio", "VioCases")):
        text = (ROOT / "cpp_tests" / source).read_text(encoding="utf-8")
        kernel_of = {}
        for alias, body in re.findall(r"using (\w+) =([^;]+);", text):
            m = re.search(r"tr::(\w+?)(?:Call)?[,>]", body)
            if m:
                kernel_of[alias] = m.group(1)
        for alias, kernel in re.findall(r"struct (\w+) : traits::(\w+) \{", text):
            kernel_of[alias] = kernel
        listed = re.search(rf"using {cases} = ::testing::Types<([^;]+)>;", text).group(1)
        for index, case in enumerate(c.strip() for c in listed.split(",")):
            alias, scalar = case.rsplit("_", 1)
            out.setdefault(kernel_of[alias], []).append(f"{suite}/{index}.{FD_CPP} ({scalar})")
    return out


# --------------------------------------------------------------------------- main

def main() -> int:
    for model in ("Radtan", "Equidistant"):
        project(model)
    unproject_radtan()
    unproject_equidistant()
    for model in ("Radtan", "Equidistant"):
        for convention in ("TcwLeft", "TwcRight"):
            reprojection(model, convention)
    vio()

    print("### Agreement with the external oracles (double)\n")
    print("Max over the sampled calls of max|ours − oracle| / max|oracle| per output block "
          "(bench/camera_agreement.py; target of issue 23: ≤ 1e-9 against OpenCV). A residual's "
          "(e, r) is relative to the residual itself, which is small beside the pixel.\n")
    print("| kernel | oracle | " + "block: max relative difference |")
    print("| --- | --- | --- |")
    for kernel, blocks in WORST.items():
        oracle = ("VINS-Mono (re-typed)" if kernel.startswith("Vio") else
                  "OpenCV undistortPoints + projection Jacobians" if kernel.startswith("Unproject")
                  else "OpenCV projectPoints")
        cells = ", ".join(f"{b} {v:.1e}" for b, v in blocks.items())
        print(f"| {kernel} | {oracle} | {cells} |")
    worst_cv = max(v for k, b in WORST.items() if not k.startswith("Vio") for v in b.values())
    worst_vins = max(v for k, b in WORST.items() if k.startswith("Vio") for v in b.values())
    print(f"\nWorst: OpenCV {worst_cv:.1e}, VINS-Mono {worst_vins:.1e}.\n")

    py, cpp = python_fd_tests(), cpp_fd_tests()
    kernels = [k["name"] for k in json.loads((ROOT / "generated" / "kernels.json").read_text(encoding="utf-8"))
               if k.get("family") in ("cameras", "vio")]
    print("### Finite-difference tests of each issue-23 kernel\n")
    print("Python: py_tests/test_kernels_fd.py (double; its float32 test compares float32 with "
          "float64 outputs, not FD). C++: cpp_tests (typed cases, double and float).\n")
    print("| kernel | Python FD (test_kernels_fd.py) | C++ FD (gtest) |")
    print("| --- | --- | --- |")
    missing = []
    for k in kernels:
        p, c = py.get(k, []), cpp.get(k, [])
        if not p or len(c) < 2:
            missing.append(k)
        print(f"| {k} | {', '.join(p) or '—'} | {', '.join(c) or '—'} |")
    if missing:
        print(f"\nNot covered in both languages and scalars: {', '.join(missing)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
