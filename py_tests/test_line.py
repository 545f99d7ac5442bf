"""Properties of the line kernels (notes §6) that the generic FD test (test_kernels_fd.py)
does not state: the conversions round-trip, the Klein constraint survives updates, a true
line's own end points give zero residual, left and right pose Jacobians are related by
the adjoint, the orthonormal Jacobian depends on the update's side, and degenerate lines
give what the doc comments promise.

References are numeric.py and py_tests/families/line.py, never derive/. Tolerances: these
are identities, so the only error is rounding — a few ε of the size of the terms
(|L| = 1 after a conversion; the residual's term scale S of families/line.py; |J|·|Ad| for
a product with the adjoint): 64ε of that scale (measured worst in the comments), far below
any wrong entry (O(1) relative).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from . import numeric as N
from .families import line as LF
from .test_kernels_fd import check_jacobians_fd

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "generated" / "python"))
from slamjac_kernels import line as K  # noqa: E402

pytestmark = pytest.mark.numpy_only   # also run under the oldest NumPy: scripts/test_numpy_floor.sh

EPS = N.EPS
TOL = 64 * EPS
KERNELS = {k["name"]: k for k in json.loads(
    (Path(__file__).resolve().parents[1] / "generated" / "kernels.json").read_text(encoding="utf-8"))}


@pytest.fixture(scope="module")
def lines():
    """200 valid lines with every input any line kernel takes (U, w, R, t, K, x_s, x_e, L)."""
    meta = {"inputs": [{"name": n} for n in ("U", "w", "R", "t", "intrinsics", "x_s", "x_e", "L")]}
    return LF.sample(meta, 200, np.random.default_rng(20261213))


# --- conversions -------------------------------------------------------------------------------
def test_plucker_orthonormal_plucker_round_trip_up_to_positive_scale(lines):
    # L → (U, w) → L' is L/|L|: the same homogeneous line, scaled by 1/|L| > 0, so the
    # sign of d (the line's orientation) is kept — also for the samples with c < 0.
    L = lines["L"]
    U, w = K.plucker_to_orthonormal(L)
    L2, _ = K.orthonormal_to_plucker(U, w, with_J_line=False)
    norm = np.linalg.norm(L, axis=1, keepdims=True)
    np.testing.assert_allclose(L2, L / norm, rtol=0, atol=TOL)             # measured ≤ 2ε
    assert np.all(np.sum(L2[:, 3:] * L[:, 3:], axis=1) > 0)                # d keeps its sign
    Ln, _ = K.orthonormal_to_plucker(*K.plucker_to_orthonormal(-L), with_J_line=False)
    np.testing.assert_allclose(Ln, -L / norm, rtol=0, atol=TOL)           # −L: the other orientation
    # (U, w) is a valid orthonormal representation: U ∈ SO(3), w unit with w > 0
    np.testing.assert_allclose(np.einsum("nji,njk->nik", U, U), np.broadcast_to(np.eye(3), U.shape),
                               rtol=0, atol=TOL)
    np.testing.assert_allclose(np.linalg.det(U), 1.0, rtol=0, atol=TOL)
    np.testing.assert_allclose(np.linalg.norm(w, axis=1), 1.0, rtol=0, atol=TOL)
    assert np.all(w > 0)


def test_orthonormal_plucker_orthonormal_round_trip(lines):
    # (U, w) with w > 0 → L → (U, w): the same representation.
    L, _ = K.orthonormal_to_plucker(lines["U"], lines["w"], with_J_line=False)
    U, w = K.plucker_to_orthonormal(L)
    np.testing.assert_allclose(U, lines["U"], rtol=0, atol=TOL)
    np.testing.assert_allclose(w, lines["w"], rtol=0, atol=TOL)


def test_plucker_to_orthonormal_scale_and_sign(lines):
    # Documented: invariant to a positive scale of L; −L flips u1 and u2 (U stays a proper
    # rotation, u3 = u1 × u2 unchanged), w unchanged.
    L = lines["L"]
    U, w = K.plucker_to_orthonormal(L)
    for c in (1e-3, 0.37, 8.0, 1e4):
        Uc, wc = K.plucker_to_orthonormal(c * L)
        np.testing.assert_allclose(Uc, U, rtol=0, atol=TOL)
        np.testing.assert_allclose(wc, w, rtol=0, atol=TOL)
    Un, wn = K.plucker_to_orthonormal(-L)
    np.testing.assert_allclose(Un, U * np.array([-1.0, -1.0, 1.0]), rtol=0, atol=TOL)
    np.testing.assert_allclose(wn, w, rtol=0, atol=TOL)


def test_value_output_w_is_optional(lines):
    # The extra value output w ("role": "value"): with_w=False gives None and the same U.
    U, w = K.plucker_to_orthonormal(lines["L"])
    U2, w2 = K.plucker_to_orthonormal(lines["L"], with_w=False)
    assert w2 is None and np.array_equal(U, U2)
    _, w_ref = LF.plucker_to_orthonormal(lines["L"])
    np.testing.assert_allclose(w, w_ref, rtol=0, atol=8 * EPS)


# --- the Klein constraint --------------------------------------------------------------------
def test_klein_constraint_holds_after_updates(lines):
    # Random updates δ = [δθ; δφ] (|δθ| up to 3 rad, δφ up to ±3 rad), applied by
    # numeric.py's retraction 20 times in a row: the line from OrthonormalToPlucker stays on
    # the Klein quadric (mᵀd = 0) with |L| = 1, and U, w stay in SO(3) × SO(2).
    rng = np.random.default_rng(7)
    U, w = lines["U"].copy(), lines["w"].copy()
    for _ in range(20):
        d = np.concatenate([N.rotation_vectors(rng, len(U), 3.0), rng.uniform(-3, 3, (len(U), 1))], axis=1)
        for s in range(len(U)):
            U[s], w[s] = N.retract("line_orthonormal", [U[s], w[s]], d[s])
        L, J = K.orthonormal_to_plucker(U, w)
        assert np.abs(np.sum(L[:, :3] * L[:, 3:], axis=1)).max() <= TOL      # measured ≤ 4ε
        np.testing.assert_allclose(np.linalg.norm(L, axis=1), 1.0, rtol=0, atol=TOL)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", U, U), np.broadcast_to(np.eye(3), U.shape),
                               rtol=0, atol=TOL)                        # measured 17ε after 20 updates
    np.testing.assert_allclose(np.linalg.norm(w, axis=1), 1.0, rtol=0, atol=TOL)
    # J_line's columns are tangent to both constraints: d(mᵀd) = [d; m]ᵀ·J = 0, d|L|²/2 = Lᵀ·J = 0
    swapped = np.concatenate([L[:, 3:], L[:, :3]], axis=1)
    assert np.abs(np.einsum("ni,nij->nj", swapped, J)).max() <= TOL
    assert np.abs(np.einsum("ni,nij->nj", L, J)).max() <= TOL


def test_plucker_transform_keeps_the_klein_constraint(lines):
    # L_c = T·L_w is a line again (the 6×6 line transform preserves mᵀd = 0) with the same
    # |d|: d_c = R·d.
    L = lines["L"] / np.linalg.norm(lines["L"], axis=1, keepdims=True)
    Lc, _, _ = K.plucker_transform_se3_left(L, lines["R"], lines["t"], with_J_L=False, with_J_pose=False)
    scale = 1.0 + np.linalg.norm(lines["t"], axis=1)
    assert np.all(np.abs(np.sum(Lc[:, :3] * Lc[:, 3:], axis=1)) <= TOL * scale)
    np.testing.assert_allclose(np.linalg.norm(Lc[:, 3:], axis=1), np.linalg.norm(L[:, 3:], axis=1),
                               rtol=0, atol=TOL)


# --- residual ----------------------------------------------------------------------------------
@pytest.mark.parametrize("kernel", [K.line_reprojection_error_se3_left, K.line_reprojection_error_se3_right])
def test_projected_end_points_of_the_true_line_give_zero_residual(lines, kernel):
    # End points observed exactly at the images of two points of the line, P and P + s·δ
    # (both in front): e = 0 up to rounding, ≤ 8ε·S (S: families/line.py scale; measured
    # ≤ 0.3ε·S). And moving an end point by a px along the image line's normal changes
    # its residual by ±a (e is a signed distance in pixels).
    L = LF.orthonormal_to_plucker(lines["U"], lines["w"])
    P, delta = LF.camera_point_and_direction(L, lines["R"], lines["t"])
    k = lines["intrinsics"]
    Xc = np.stack([_point_in_front_on_line(p, d) for p, d in zip(P, delta)])
    x_s = N.project(Xc, k)
    x_e = N.project(Xc + 0.3 * Xc[:, 2:] * delta / np.linalg.norm(delta, axis=1, keepdims=True)
                    * np.sign(delta[:, 2:] + 1e-300), k)                  # deeper along the line
    inputs = dict(lines, x_s=x_s, x_e=x_e)
    e, _, _ = kernel(lines["U"], lines["w"], lines["R"], lines["t"], k, x_s, x_e,
                     with_J_line=False, with_J_pose=False)
    meta = KERNELS["LineReprojectionErrorSe3Left"]
    S = LF.scale(meta, inputs)
    assert np.all(np.abs(e) <= 8 * EPS * S[:, None]), float((np.abs(e) / (EPS * S[:, None])).max())
    # signed distance: shift x_s by a along the unit normal n = (l1, l2)/|(l1, l2)|
    l = LF.image_line(L, lines["R"], lines["t"], k)
    n = l[:, :2] / np.hypot(l[:, 0], l[:, 1])[:, None]
    for a in (-3.0, 0.5, 40.0):
        e2, _, _ = kernel(lines["U"], lines["w"], lines["R"], lines["t"], k, x_s + a * n, x_e - a * n,
                          with_J_line=False, with_J_pose=False)
        np.testing.assert_allclose(e2[:, 0], a, rtol=0, atol=1e-9 * (1 + S).max())
        np.testing.assert_allclose(e2[:, 1], -a, rtol=0, atol=1e-9 * (1 + S).max())


def _point_in_front_on_line(P, delta):
    """The point of the camera line {P + s·δ} nearest to the camera centre, then moved along
    the line until its depth is ≥ 1 (the sampled lines all pass through points in front)."""
    s = -(P @ delta) / (delta @ delta)
    X = P + s * delta
    if X[2] < 1.0:
        X = X + (1.0 - X[2]) / delta[2] * delta if abs(delta[2]) > 1e-3 else X
    assert X[2] > 0.5
    return X


# --- left vs right pose Jacobians --------------------------------------------------------------
def test_adjoint_of_numeric_se3_is_the_one_we_use():
    # T·Exp(ξ)·T⁻¹ = Exp(Ad_T·ξ) with Ad_T = [[R, 0], [[t]×R, R]] for ξ = [ω; v] — checked
    # on the group through the matrix exponential (no closed form): so T·Exp(ξ) =
    # Exp(Ad_T ξ)·T, and the right-perturbation Jacobian is J_right = J_left·Ad_T.
    rng = np.random.default_rng(3)
    for _ in range(20):
        R, t = N.so3_exp(N.rotation_vectors(rng, 1, 3.0)[0] * rng.uniform()), rng.uniform(-5, 5, 3)
        xi = rng.normal(size=6)
        lhs = N.se3_compose(N.se3_compose((R, t), N.se3_exp(xi)), N.se3_inverse((R, t)))
        rhs = N.se3_exp(N.se3_adjoint(R, t) @ xi)
        np.testing.assert_allclose(lhs[0], rhs[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(lhs[1], rhs[1], rtol=0, atol=1e-11)


def _adjoint_check(J_left, J_right, R, t):
    Ad = np.stack([N.se3_adjoint(r, x) for r, x in zip(R, t)])
    mapped = np.einsum("nij,njk->nik", J_left, Ad)
    size = np.einsum("nij,njk->nik", np.abs(J_left), np.abs(Ad))      # the terms of the product
    err = np.abs(J_right - mapped) / size.max(axis=(1, 2), keepdims=True)
    assert err.max() <= TOL, float(err.max() / EPS)
    # and they are really different perturbations (R ≠ I or t ≠ 0 in most samples)
    assert np.median(np.abs(J_right - J_left).max(axis=(1, 2)) / np.abs(J_left).max(axis=(1, 2))) > 1e-2


def test_line_residual_right_jacobian_is_left_times_adjoint(lines):
    args = (lines["U"], lines["w"], lines["R"], lines["t"], lines["intrinsics"], lines["x_s"], lines["x_e"])
    e_l, _, J_left = K.line_reprojection_error_se3_left(*args, with_J_line=False)
    e_r, _, J_right = K.line_reprojection_error_se3_right(*args, with_J_line=False)
    np.testing.assert_array_equal(e_l, e_r)
    _adjoint_check(J_left, J_right, lines["R"], lines["t"])                  # measured ≤ 4ε


def test_plucker_transform_right_jacobian_is_left_times_adjoint(lines):
    args = (lines["L"], lines["R"], lines["t"])
    Lc_l, JL_l, J_left = K.plucker_transform_se3_left(*args)
    Lc_r, JL_r, J_right = K.plucker_transform_se3_right(*args)
    np.testing.assert_array_equal(Lc_l, Lc_r)
    np.testing.assert_array_equal(JL_l, JL_r)
    _adjoint_check(J_left, J_right, lines["R"], lines["t"])                  # measured ≤ 4ε
    # J_L is the 6×6 line transform [[R, [t]×R], [0, R]] itself
    T6 = np.zeros((len(args[1]), 6, 6))
    T6[:, :3, :3] = T6[:, 3:, 3:] = lines["R"]
    T6[:, :3, 3:] = np.einsum("nij,njk->nik", np.stack([N.hat(x) for x in lines["t"]]), lines["R"])
    np.testing.assert_allclose(JL_l, T6, rtol=0, atol=TOL * (1 + np.abs(lines["t"]).max()))


def test_line_residual_jacobians_chain_through_the_conversion_and_transform(lines):
    # J_line of the residual = ∂e/∂L_c · J_L(transform) · J_line(OrthonormalToPlucker), and
    # J_pose = ∂e/∂L_c · J_pose(transform), with ∂e/∂L_c taken by central differences in
    # L_c (a chain of three kernels against the fused kernel).
    n = 40
    x = {k: v[:n] for k, v in lines.items()}
    L, J_on = K.orthonormal_to_plucker(x["U"], x["w"])
    Lc, J_T, J_Tp = K.plucker_transform_se3_left(L, x["R"], x["t"])
    _, J_line, J_pose = K.line_reprojection_error_se3_left(x["U"], x["w"], x["R"], x["t"], x["intrinsics"],
                                                           x["x_s"], x["x_e"])

    def e_of_Lc(Lc_):       # e from a camera-frame line: identity pose
        U_, w_ = LF.plucker_to_orthonormal(Lc_)
        scale = np.linalg.norm(Lc_, axis=-1, keepdims=True)
        # e is invariant to a positive scale of L, so (U_, w_) of Lc_ gives the same e
        assert np.all(scale > 0)
        I = np.broadcast_to(np.eye(3), U_.shape)
        return K.line_reprojection_error_se3_left(U_, w_, I, np.zeros(U_.shape[:-2] + (3,)), x["intrinsics"],
                                                  x["x_s"], x["x_e"], with_J_line=False, with_J_pose=False)[0]

    h = 1e-6
    de = np.stack([(e_of_Lc(Lc + h * np.eye(6)[j]) - e_of_Lc(Lc - h * np.eye(6)[j])) / (2 * h)
                   for j in range(6)], axis=-1)
    for got, chain in ((J_line, de @ J_T @ J_on), (J_pose, de @ J_Tp)):
        rel = np.abs(got - chain).max(axis=(1, 2)) / np.abs(got).max(axis=(1, 2))
        assert rel.max() < 1e-5, float(rel.max())


# --- the orthonormal update's side ----------------------------------------------------------------
def _line_orthonormal_left(xs, d):
    U, w = xs
    return [N.so3_exp(d[:3]) @ U, (np.array([[w[0], -w[1]], [w[1], w[0]]]) @ N.so2(d[3]))[:, 0]]


def _line_orthonormal_phi_negated(xs, d):
    return N.RETRACTIONS["line_orthonormal"](xs, np.concatenate([d[:3], -d[3:]]))


@pytest.mark.parametrize("name", ["LineReprojectionErrorSe3Left", "OrthonormalToPlucker"])
def test_checker_distinguishes_the_orthonormal_update(lines, monkeypatch, name):
    # J_line checked against U ← Exp(δθ)·U (the other side) fails in its δθ columns only,
    # against W ← W·R(−δφ) in its δφ column only: the FD check depends on the retraction.
    meta = KERNELS[name]
    fn = getattr(K, meta["python_function"])
    x = {i["name"]: lines[i["name"]][:40] for i in meta["inputs"]}
    monkeypatch.setitem(N.RETRACTIONS, "test_line_left", _line_orthonormal_left)
    monkeypatch.setitem(N.RETRACTIONS, "test_line_phi_negated", _line_orthonormal_phi_negated)
    assert not check_jacobians_fd(fn, meta, x)[0]
    for other, columns in (("test_line_left", {0, 1, 2}), ("test_line_phi_negated", {3})):
        failures, _ = check_jacobians_fd(fn, meta, x, {"J_line": other})
        assert failures and {f.jacobian for f in failures} == {"J_line"}
        assert {f.entry[1] for f in failures} == columns


# --- degenerate input ----------------------------------------------------------------------------
K4 = np.array([520.0, 480.0, 320.0, 240.0])
X_S, X_E = np.array([100.0, 50.0]), np.array([400.0, 300.0])


def _residual_all(U, w, R, t):
    out = []
    for kernel in (K.line_reprojection_error_se3_left, K.line_reprojection_error_se3_right):
        with np.errstate(divide="ignore", invalid="ignore"):
            out.append(kernel(U, w, R, t, K4, X_S, X_E))
    return out


def _degenerate_through_centre():
    """Lines through the camera centre with m_c = 0 exactly in floating point."""
    s = 1.0 / np.sqrt(5.0)
    perm = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])       # a proper rotation
    rng = np.random.default_rng(5)
    U_rand = N.so3_exp(rng.normal(size=3))
    return [
        # camera centre at the world origin (t = 0), line through it (m = 0, w = [0, 1])
        (U_rand, np.array([0.0, 1.0]), N.so3_exp(np.array([0.3, -1.2, 2.0])), np.zeros(3)),
        (np.eye(3), np.array([0.0, 1.0]), np.eye(3), np.zeros(3)),
        # centre C = −Rᵀt = (0, 0, 2); line through C along x: m = C × d = (0, 2, 0)·|d|
        (np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]), np.array([2 * s, s]),
         np.eye(3), np.array([0.0, 0.0, -2.0])),
        # the same with a permutation rotation: R = perm, t = −R·C
        (np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]), np.array([2 * s, s]),
         perm, -perm @ np.array([0.0, 0.0, 2.0])),
    ]


@pytest.mark.parametrize("case", range(4))
def test_line_through_the_camera_centre_is_not_finite(case):
    # Documented: l1² + l2² = 0 → residual and Jacobians not finite (inf or NaN).
    U, w, R, t = _degenerate_through_centre()[case]
    L = LF.orthonormal_to_plucker(U, w)
    mc = R @ L[:3] + np.cross(t, R @ L[3:])
    assert np.all(mc == 0.0)                         # really through the centre, exactly
    for e, J_line, J_pose in _residual_all(U, w, R, t):
        assert not np.any(np.isfinite(e))
        assert not np.any(np.isfinite(J_line)) and not np.any(np.isfinite(J_pose))


def test_line_in_the_principal_plane_is_not_finite():
    # l1² + l2² = 0 also for a line in the camera's plane Z_c = 0 that misses the centre (it
    # projects to the line at infinity, l = [0, 0, l3]): e = ±inf. The doc's condition
    # "l1² + l2² = 0 … check l1² + l2² > 0" covers it; its "a line through the camera centre"
    # is only one of the two cases.
    U = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])       # [−e3, e1, −e2]
    w = np.array([1.0, 1.0]) / np.sqrt(2.0)                                 # the line y = 1, z = 0
    assert np.isclose(np.linalg.det(U), 1.0)
    for e, J_line, J_pose in _residual_all(U, w, np.eye(3), np.zeros(3)):
        assert np.all(np.isinf(e))
        assert not np.all(np.isfinite(J_line)) and not np.all(np.isfinite(J_pose))


def test_plucker_to_orthonormal_of_d_zero_or_m_zero_is_nan():
    # Documented: m = 0 (a line through the origin) or d = 0 gives NaN (in U).
    rng = np.random.default_rng(11)
    v = rng.normal(size=(5, 3))
    for L in (np.concatenate([np.zeros((5, 3)), v], axis=1),        # m = 0
              np.concatenate([v, np.zeros((5, 3))], axis=1),        # d = 0
              np.zeros((5, 6))):
        with np.errstate(divide="ignore", invalid="ignore"):
            U, w = K.plucker_to_orthonormal(L)
        assert np.all(np.isnan(U).any(axis=(1, 2)))
        assert np.all(np.isnan(U[:, :, 2]))             # u3 = m×d/|m×d| = 0/0


def test_conversion_and_transform_are_finite_for_every_input():
    # Documented "any input gives a finite result": OrthonormalToPlucker (w = [1, 0], i.e.
    # d = 0; w = [0, 1], i.e. m = 0; w = 0; non-unit U) and PluckerTransform (L = 0, m = 0, d = 0).
    rng = np.random.default_rng(13)
    U = np.stack([N.so3_exp(v) for v in rng.normal(size=(4, 3))])
    ws = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0], [3.0, -7.0]])
    for out in K.orthonormal_to_plucker(U * np.array([1.0, 1.0, 1.0, 5.0])[:, None, None], ws):
        assert np.all(np.isfinite(out))
    L = np.zeros((3, 6))
    L[1, 3:] = [1.0, 2.0, 3.0]
    L[2, :3] = [1.0, 2.0, 3.0]
    for kernel in (K.plucker_transform_se3_left, K.plucker_transform_se3_right):
        for out in kernel(L, U[:3], rng.normal(size=(3, 3))):
            assert np.all(np.isfinite(out))
