"""Relations docs/conventions.md and the kernels' docstrings state about other projects'
conventions and about the approximate kernels, checked on the generated Python:

* which relative pose each RelativePoseError* computes, and how g2o's EdgeSE3Expmap
  (world→camera vertices, a measurement that is the inverse of the .g2o file's value)
  maps onto RelativePoseErrorSe3Left for the file's camera-to-world poses;
* the constants of the Approximate kernels' Jacobian error, ‖Δ‖₂ for J̃ = (I + Δ)·J;
* the sign of VINS-Mono's IMU noise matrix V against the IMU step's;
* kernels.json's output roles, and that no kernel cites a section number as an equation.

References come from numeric.py only; the expected constants are derived in the comments.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from . import numeric as N

pytestmark = pytest.mark.numpy_only

GENERATED = Path(__file__).resolve().parents[1] / "generated"
sys.path.insert(0, str(GENERATED / "python"))
from slamjac_kernels import imu, relative_pose as RP  # noqa: E402

KERNELS = {k["name"]: k for k in json.loads((GENERATED / "kernels.json").read_text(encoding="utf-8"))}


def _pose(rng, angle=2.0, scale=3.0):
    w = N.random_unit_vectors(rng, 1)[0] * rng.uniform(0.1, angle)
    return N.so3_exp(w), rng.uniform(-scale, scale, 3)


def _log(T):
    return N.se3_log_via_quaternion(*T)


def _args(x_i, x_j, z):
    return (x_i[0], x_i[1], x_j[0], x_j[1], z[0], z[1])


# --- relative pose: which product, and g2o's conventions ------------------------------------
def test_each_relative_pose_kernel_computes_its_documented_product():
    rng = np.random.default_rng(7)
    inv, dot = N.se3_inverse, N.se3_compose
    for _ in range(20):
        x_i, x_j, z = _pose(rng), _pose(rng), _pose(rng)
        standard = _log(dot(inv(z), dot(inv(x_i), x_j)))      # Log(z⁻¹·x_i⁻¹·x_j)
        g2o = _log(dot(inv(x_j), dot(z, x_i)))                # Log(x_j⁻¹·z·x_i)
        assert np.abs(standard - g2o).max() > 1e-3            # the two forms differ here
        for name in ("relative_pose_error_se3_left", "relative_pose_error_se3_right",
                     "relative_pose_error_se3_left_approximate1", "relative_pose_error_se3_left_approximate0"):
            e = getattr(RP, name)(*_args(x_i, x_j, z))[0]
            np.testing.assert_allclose(e, standard, atol=1e-12, err_msg=name)
        e = RP.relative_pose_error_g2o(*_args(x_i, x_j, z))[0]
        np.testing.assert_allclose(e, g2o, atol=1e-12)


def test_g2o_edge_from_a_g2o_file_against_se3_left_on_camera_to_world_poses():
    # A .g2o file stores camera-to-world vertex poses P and, for the edge, Z; g2o's reader
    # makes the vertices x = P⁻¹ (world → camera) and the edge's _measurement z = Z⁻¹.
    # Then x_j⁻¹·z·x_i = P_j·(Z⁻¹·P_i⁻¹·P_j)·P_j⁻¹, so e_g2o = Ad(P_j)·e_Se3Left(P_i, P_j, Z).
    rng = np.random.default_rng(11)
    inv, dot = N.se3_inverse, N.se3_compose
    for k in range(20):
        P_i, P_j = _pose(rng), _pose(rng)
        Z = dot(dot(inv(P_i), P_j), N.se3_exp(rng.normal(size=6) * (0.0 if k == 0 else 0.3)))
        e_left = RP.relative_pose_error_se3_left(*_args(P_i, P_j, Z))[0]
        e_g2o = RP.relative_pose_error_g2o(*_args(inv(P_i), inv(P_j), inv(Z)))[0]
        np.testing.assert_allclose(e_g2o, N.se3_adjoint(*P_j) @ e_left, atol=1e-12)
        if k == 0:      # the file's Z = P_i⁻¹·P_j = x_i·x_j⁻¹: both residuals vanish
            assert np.abs(e_left).max() < 1e-14 and np.abs(e_g2o).max() < 1e-14


def test_g2o_kernel_and_docs_say_so():
    doc = RP.relative_pose_error_g2o.__doc__
    assert "Notes §5.2, eqs 5.2a." in doc
    flat = " ".join(doc.split())
    for phrase in ("world → camera", "_measurement", "inverse of the pose a .g2o file stores",
                   "x ← Exp(δξ)·x"):
        assert phrase in flat, phrase
    conventions = " ".join((Path(__file__).resolve().parents[1] / "docs" / "conventions.md")
                           .read_text(encoding="utf-8").split())
    assert "| `RelativePoseErrorG2o` | Log(x_j⁻¹·z·x_i) |" in conventions
    assert "`RelativePoseErrorG2o` computes g2o's e_ij = Log(x_j⁻¹·z_ij·x_i)" in conventions


def test_no_kernel_cites_its_section_number_as_an_equation():
    for name, k in KERNELS.items():
        assert k["section"] not in k["equations"], (name, k["section"], k["equations"])


# --- the Approximate kernels: J̃ = (I + Δ)·J ------------------------------------------------
# J_r(e)⁻¹ = I + ½·ad + (1/12)·ad² + O(ad⁴), J_r(e) = I − ½·ad + (1/6)·ad² + O(ad³) (ad = ad_e).
# Approximate0 (M = I): Δ = M·J_r − I = −½·ad + O(|e|²). ‖ad‖₂ over unit e: |ω| alone or |v|
#   alone give 1; for ω ∥ v the singular values are those of [[a, 0], [b, a]] (a = |ω|,
#   b = |v|), largest (b + √(b² + 4a²))/2, maximal 2/√3 at b² = 1/3 (again the maximum of a
#   numerical search over all unit e): ‖Δ‖ ∈ [1/2, 1/√3]·|e|.
# Approximate1 (M = I + ½·ad): Δ = −ad²/4 + ad²/6 + O(|e|³) = −ad²/12 + O(|e|³). For ω ∥ v,
#   ad² has the singular values of [[a², 0], [2ab, a²]], largest ab + a·√(a² + b²) = a(b + 1)
#   for a² + b² = 1, maximal 3√3/4 at b = 1/2 (a numerical search over all unit e finds the
#   same maximum): ‖Δ‖ ≤ √3/16·|e|²; a pure rotation gives |e|²/12, a pure translation
#   ad² = 0 (M = J_r⁻¹ exactly).
APPROX0_MIN, APPROX0_MAX = 0.5, 1 / math.sqrt(3)
APPROX1_MAX, APPROX1_ROTATION = math.sqrt(3) / 16, 1 / 12
SIZES = (1e-3, 1e-2, 0.1, 0.3, 1.0)


def _directions(rng, order):
    n = N.random_unit_vectors(rng, 1)[0]
    a = math.sqrt(2 / 3) if order == 0 else math.sqrt(3) / 2          # the maximisers' |ω|
    named = {"rotation": np.r_[n, 0, 0, 0], "translation": np.r_[0, 0, 0, n],
             "extremal": np.r_[a * n, math.sqrt(1 - a * a) * n]}
    random = rng.normal(size=(200, 6))
    return named, random / np.linalg.norm(random, axis=1, keepdims=True)


def _delta_norm(order, e, rng):
    """‖J̃·J⁻¹ − I‖₂ for J_i and for J_j of the kernels at an error e (random poses)."""
    x_i, x_j = _pose(rng), _pose(rng)
    inv, dot = N.se3_inverse, N.se3_compose
    z = dot(dot(inv(x_i), x_j), inv(N.se3_exp(e)))                  # E = Exp(e)
    _, J_i, J_j = RP.relative_pose_error_se3_left(*_args(x_i, x_j, z))
    _, A_i, A_j = getattr(RP, f"relative_pose_error_se3_left_approximate{order}")(*_args(x_i, x_j, z))
    return [np.linalg.norm(A @ np.linalg.inv(J) - np.eye(6), 2) for A, J in ((A_i, J_i), (A_j, J_j))]


@pytest.mark.parametrize("order", [0, 1])
def test_approximate_jacobian_error_constants(order):
    rng = np.random.default_rng(100 + order)
    named, random = _directions(rng, order)
    power = 1 if order == 0 else 2
    ratios = {}
    for s in SIZES:
        for key, d in list(named.items()) + [(k, d) for k, d in enumerate(random)]:
            di, dj = _delta_norm(order, s * d, rng)
            assert abs(di - dj) <= 1e-9 * max(1.0, di), (s, key, di, dj)   # the same Δ for J_i, J_j
            ratios[s, key] = di / s ** power
    near = [s for s in SIZES if s <= 0.1]        # where the leading term is the whole story (< 1 %)
    every = list(ratios.values())
    if order == 0:
        for s in near:
            assert ratios[s, "rotation"] == pytest.approx(APPROX0_MIN, rel=0.01)
            assert ratios[s, "translation"] == pytest.approx(APPROX0_MIN, rel=0.01)
            assert ratios[s, "extremal"] == pytest.approx(APPROX0_MAX, rel=0.01)
        # every size and direction up to |e| = 1: measured 0.486 … 0.5774
        assert 0.48 <= min(every) and max(every) <= APPROX0_MAX * 1.001, (min(every), max(every))
    else:
        for s in near:
            assert ratios[s, "rotation"] == pytest.approx(APPROX1_ROTATION, rel=0.01)
            assert ratios[s, "extremal"] == pytest.approx(APPROX1_MAX, rel=0.01)
            assert ratios[s, "translation"] <= 1e-9          # I + ½·ad_e is exact there
        # every size and direction up to |e| = 1: measured at most 0.1083 (√3/16 = 0.10825)
        assert max(every) <= APPROX1_MAX * 1.01, max(every)
    # the random directions lie inside the stated ranges, some near the top
    top = max(v for (s, k), v in ratios.items() if isinstance(k, int) and s <= 0.1)
    assert top >= 0.9 * (APPROX0_MAX if order == 0 else APPROX1_MAX), top


@pytest.mark.parametrize("order, stated", [
    (0, ("between |e|/2", "|e|/√3 ≈ 0.577·|e|")),
    (1, ("√3/16·|e|² ≈ |e|²/9.2", "|e|²/12 for a pure rotation error", "0 for a pure translation"))])
def test_approximate_docstrings_state_the_measured_constants(order, stated):
    doc = " ".join(getattr(RP, f"relative_pose_error_se3_left_approximate{order}").__doc__.split())
    for phrase in stated:
        assert phrase in doc, phrase
    assert "grows like |e|/2" not in doc and "grows like |e|²/12" not in doc


# --- VINS-Mono's noise matrix V ------------------------------------------------------------
def _vins_mono_V(gamma, gamma_next, acc_1, ba, dt):
    """VINS-Mono's V (IntegrationBase::midPointIntegration), block by block as its paper's
    mid-point noise model states it: readings = true − noise in the four reading-noise
    columns, bias random walks b' = b + n_b·δt. Rows [δα, δθ, δβ, δb_a, δb_g], columns
    [n_a0, n_g0, n_a1, n_g1, n_ba, n_bg]; R1 [a_1 − b_a]× the only gyro coupling kept."""
    R0, R1, I = N.quat_to_rotation(gamma), N.quat_to_rotation(gamma_next), np.eye(3)
    coupling = R1 @ N.hat(acc_1 - ba)
    V = np.zeros((15, 18))
    V[0:3, 0:3], V[0:3, 6:9] = R0 * dt * dt / 4, R1 * dt * dt / 4
    V[0:3, 3:6] = V[0:3, 9:12] = -coupling * dt ** 3 / 8
    V[3:6, 3:6] = V[3:6, 9:12] = I * dt / 2
    V[6:9, 0:3], V[6:9, 6:9] = R0 * dt / 2, R1 * dt / 2
    V[6:9, 3:6] = V[6:9, 9:12] = -coupling * dt * dt / 4
    V[9:12, 12:15] = V[12:15, 15:18] = I * dt
    return V


@pytest.mark.parametrize("dt", [5e-3, 5e-4])
def test_vins_mono_noise_matrix_has_the_opposite_reading_noise_sign(dt):
    rng = np.random.default_rng(3)
    S = np.diag([-1.0] * 12 + [1.0] * 6)             # the documented V = V_VINS·S
    for _ in range(10):
        gamma = N.quat_exp(N.rotation_vectors(rng, 1, 3.0)[0])
        acc_0, gyr_0 = rng.normal(size=3) * 3 + [0, 0, 9.81], rng.normal(size=3)
        acc_1, gyr_1 = acc_0 + rng.normal(size=3) * 0.1, gyr_0 + rng.normal(size=3) * 0.01
        ba, bg = rng.normal(size=3) * 0.1, rng.normal(size=3) * 0.01
        _, _, gamma_next, _, V = imu.imu_preintegration_step(
            np.zeros(3), rng.normal(size=3), gamma, acc_0, gyr_0, acc_1, gyr_1, ba, bg, dt)
        ours = _vins_mono_V(gamma, gamma_next, acc_1, ba, dt) @ S
        acc_cols = np.r_[0:3, 6:9, 12:18]            # n_a0, n_a1 and the bias walks: exact
        np.testing.assert_allclose(V[:, acc_cols], ours[:, acc_cols], rtol=0, atol=1e-15)
        # the gyro columns to leading order: off by O(|ω̄|δt) relative (|ω̄| ≲ 3 rad/s here)
        for rows in (slice(0, 3), slice(3, 6), slice(6, 9)):
            for cols in (slice(3, 6), slice(9, 12)):
                scale = np.abs(ours[rows, cols]).max()
                assert np.abs(V[rows, cols] - ours[rows, cols]).max() <= 5 * dt * scale
                assert np.sum(V[rows, cols] * ours[rows, cols]) > 0      # and the same sign
        # without the flip the reading-noise columns disagree in sign
        assert np.sum(V[:, 0:12] * _vins_mono_V(gamma, gamma_next, acc_1, ba, dt)[:, 0:12]) < 0


def test_imu_step_docstring_and_docs_state_the_vins_mono_sign():
    doc = " ".join(imu.imu_preintegration_step.__doc__.split())
    assert "V = V_VINS·diag(−I₁₂, I₆)" in doc
    conventions = (Path(__file__).resolve().parents[1] / "docs" / "conventions.md").read_text(encoding="utf-8")
    assert "V = V_VINS · diag(−I₁₂, I₆)" in conventions


# --- kernels.json's output roles ------------------------------------------------------------
def test_output_roles_say_what_each_output_is():
    # "residual": an error term (every kernel named …Error…); "value": the result of a map
    # (Exp, Log, a warp, a transform, a rotation, an integration step) or an extra output;
    # "jacobian": a derivative of the main output. "main" marks the one output every call
    # returns first.
    maps = {"HostToTargetWarp": "p2", "Se3Log": "xi", "Se3Exp": "R", "Se3ExpJacobians": "J_r",
            "OrthonormalToPlucker": "L", "PluckerToOrthonormal": "U", "PluckerTransformSe3Left": "L_c",
            "PluckerTransformSe3Right": "L_c", "ImuPreintegrationStep": "alpha_next",
            "QuaternionRotatePoint": "X_rot", "ProjectRadtan": "pixel", "ProjectEquidistant": "pixel",
            "ProjectDoubleSphere": "pixel", "UnprojectDoubleSphere": "bearing", "UnprojectRadtan": "u",
            "UnprojectEquidistant": "u"}
    assert set(maps) <= set(KERNELS)
    for name, k in KERNELS.items():
        main = [o for o in k["outputs"] if o["main"]]
        assert len(main) == 1 and main[0] is k["outputs"][0], name
        assert main[0]["role"] == ("value" if name in maps else "residual"), (name, main[0])
        assert ("Error" in name) == (main[0]["role"] == "residual"), name
        if name in maps:
            assert main[0]["name"] == maps[name]
        for o in k["outputs"][1:]:
            assert o["role"] in ("value", "jacobian"), (name, o)
            assert (o["jacobian_of"] == main[0]["name"]) == (o["role"] == "jacobian"), (name, o)
