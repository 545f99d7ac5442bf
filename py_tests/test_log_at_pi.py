"""Every kernel that takes a Log (Se3Log and the relative-pose kernels) at a rotation of
exactly π and just below it, in float64 and float32, with every NumPy warning an error.

At θ = π, ω and −ω are the same rotation; the kernels choose ω = π·n with the
component of n of largest magnitude positive (derive/lie.py, so3_log_stable). The
references share no formula with the kernels:
* the axis from the symmetric part alone: (R + I)/2 = n·nᵀ at θ = π (numerically, the
  unit eigenvector of (R + Rᵀ)/2 for its largest eigenvalue, by numpy.linalg.eigh), and
  the angle from the construction of R;
* J_r(ξ) and J_l(ξ) by their power series in ad_ξ (numeric.se3_jacobian_by_series),
  inverted with numpy.linalg.inv, at the ξ the kernel returned;
* for the relative-pose kernels' Jacobians: continuity, J at π equals the limit of J
  from below along the same axis, and central finite differences slightly below π.
"""

from __future__ import annotations

import json
import math
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from . import numeric as N

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "generated" / "python"))
from slamjac_kernels import relative_pose as rp  # noqa: E402

KERNELS = {k["name"]: k for k in json.loads((ROOT / "generated" / "kernels.json").read_text())}
pytestmark = pytest.mark.filterwarnings("error")

# The relative-pose kernels whose residual is Log(E) of a product E of their poses, and
# how to put a given E there with the other poses the identity: Left/Right and their
# approximations take E = z⁻¹·x_i⁻¹·x_j (so x_j = E), g2o takes E = x_j⁻¹·z·x_i (so z = E).
_I, _0 = np.eye(3), np.zeros(3)
RELATIVE = {
    "RelativePoseErrorSe3Right": lambda R, t: (_I, _0, R, t, _I, _0),
    "RelativePoseErrorSe3Left": lambda R, t: (_I, _0, R, t, _I, _0),
    "RelativePoseErrorSe3LeftApproximate0": lambda R, t: (_I, _0, R, t, _I, _0),
    "RelativePoseErrorSe3LeftApproximate1": lambda R, t: (_I, _0, R, t, _I, _0),
    "RelativePoseErrorG2o": lambda R, t: (_I, _0, _I, _0, R, t),
}
LOG_KERNELS = ["Se3Log", *RELATIVE]
T = np.array([0.3, -0.7, 0.45])


def _kernel(name):
    return getattr(rp, KERNELS[name]["python_function"])


def _call(name, R, t, dtype):
    args = (R, t) if name == "Se3Log" else RELATIVE[name](R, t)
    return _kernel(name)(*(np.asarray(a, dtype=dtype) for a in args))


def _rotation(n, angle):
    """Rodrigues' formula in float64: a rotation by `angle` about the unit axis n."""
    K = N.hat(n)
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * (K @ K)


def _axes_at_pi(count=12, seed=7):
    """The three coordinate axes (R = diag(±1), exact) and random axes with R = 2·n·nᵀ − I,
    which is exactly symmetric in floating point (n_i·n_j = n_j·n_i), so R − Rᵀ = 0."""
    rng = np.random.default_rng(seed)
    return list(np.eye(3)) + list(N.random_unit_vectors(rng, count))


def _symmetric_axis(R):
    """±n from the symmetric part only: the eigenvector of (R + Rᵀ)/2 for eigenvalue 1
    (the largest: the others are cos θ ≈ −1 near π)."""
    _, vectors = np.linalg.eigh((R + R.T) / 2)
    return vectors[:, -1]


def _at_pi(n):
    return 2.0 * np.outer(n, n) - np.eye(3)


# 12 random axes beside the three coordinate ones: every sign pattern of n and each of the
# three choices of the largest |n_k| occur (checked for seed 7), which is what the branch
# structure of so3_log_stable distinguishes.
CASES_AT_PI = _axes_at_pi()


@pytest.mark.parametrize("dtype, tol", [(np.float64, 1e-14), (np.float32, 2e-6)])
@pytest.mark.parametrize("name", LOG_KERNELS)
def test_log_at_exactly_pi_is_pi_times_the_axis_with_its_largest_component_positive(name, dtype, tol):
    # Tolerances: ω is read from entries of R of size ≤ 1 with a direction error ≈ ε
    # (so3_log_stable) and θ = atan2(|a|, c) exact at a = 0: a few ε·π (double 2.2e-16,
    # float 1.2e-7; measured worst 4e-16 and 3.6e-7 over these cases).
    for n in CASES_AT_PI:
        R = _at_pi(n)
        out = _call(name, R, T, dtype)
        assert all(np.all(np.isfinite(o)) for o in out if o is not None), (name, n)
        w = out[0][:3].astype(np.float64)
        ref = _symmetric_axis(R.astype(dtype).astype(np.float64))
        k = int(np.argmax(np.abs(ref)))
        ref = ref * math.copysign(1.0, ref[k]) * math.pi     # the documented sign
        assert np.abs(w - ref).max() <= tol * math.pi, (name, n, w, ref)


@pytest.mark.parametrize("delta", [1e-12, 1e-9, 1e-6])
@pytest.mark.parametrize("name", LOG_KERNELS)
def test_log_just_below_pi_in_double(name, delta):
    # Below π, Log is unique: ω = (π − δ)·n. Rodrigues' R has entries with rounding ε, and
    # near π the axis is conditioned like ε (so3_log_stable): tolerance 16ε·π.
    rng = np.random.default_rng(int(-math.log10(delta)))
    for n in list(np.eye(3)) + list(N.random_unit_vectors(rng, 8)):
        R = _rotation(n, math.pi - delta)
        out = _call(name, R, T, np.float64)
        assert all(np.all(np.isfinite(o)) for o in out if o is not None), (name, n)
        w = out[0][:3]
        assert np.abs(w - (math.pi - delta) * n).max() <= 16 * N.EPS * math.pi, (name, n, delta)


@pytest.mark.parametrize("delta", [0.0, 1e-12, 1e-9, 1e-6])
@pytest.mark.parametrize("name", LOG_KERNELS)
def test_log_near_pi_in_float_is_a_log_of_the_rotation(name, delta):
    # In float32 a rotation within 1e-6 of π is within rounding of one at π, so ω and −ω
    # are both a Log of it to rounding: the check is that Exp(ω) is the float rotation
    # (to 1e-6: a few float ulps of entries ≤ 1, measured worst 3.6e-7) and |ω| = π − δ
    # to the same tolerance.
    rng = np.random.default_rng(11)
    for n in list(np.eye(3)) + list(N.random_unit_vectors(rng, 12)):
        R = (_at_pi(n) if delta == 0.0 else _rotation(n, math.pi - delta)).astype(np.float32)
        out = _call(name, R, T.astype(np.float32), np.float32)
        assert all(np.all(np.isfinite(o)) for o in out if o is not None), (name, n)
        assert out[0].dtype == np.float32
        w = out[0][:3].astype(np.float64)
        assert abs(np.linalg.norm(w) - (math.pi - delta)) <= 1e-6, (name, n, delta)
        assert np.abs(N.so3_exp(w) - R.astype(np.float64)).max() <= 1e-6, (name, n, delta)


@pytest.mark.parametrize("dtype, tol", [(np.float64, 1e-13), (np.float32, 2e-5)])
def test_se3_log_jacobians_at_pi_are_the_inverse_jacobians_of_the_returned_xi(dtype, tol):
    # J_right = J_r(ξ)⁻¹ and J_left = J_l(ξ)⁻¹ (docs/conventions.md), finite at |ω| = π
    # (J_r is singular only at |ω| = 2π). The reference inverts the power series of J_r,
    # J_l at the kernel's own ξ in float64. Tolerance relative to max|J|: double 1e-13
    # (measured 1e-15), float 2e-5 (measured 1.5e-6; the float ξ enters the reference).
    for n in CASES_AT_PI:
        xi, J_right, J_left = rp.se3_log(_at_pi(n).astype(dtype), T.astype(dtype))
        x = xi.astype(np.float64)
        for J, side in ((J_right, "right"), (J_left, "left")):
            ref = np.linalg.inv(N.se3_jacobian_by_series(x, side))
            assert np.all(np.isfinite(J))
            assert np.abs(J - ref).max() <= tol * np.abs(ref).max(), (side, n)


def _jacobian_names(name):
    return [o["name"] for o in KERNELS[name]["outputs"] if o["role"] == "jacobian"]


@pytest.mark.parametrize("name", LOG_KERNELS)
def test_jacobians_at_pi_are_the_limit_from_below(name):
    # Along the axis the kernel chose at π, the rotations by π − δ have the Log (π − δ)·n̂:
    # the same sheet. Every Jacobian is smooth in ξ there (J_r⁻¹ is analytic for
    # |ω| < 2π), so J(π) − J(π − δ) = O(δ): with δ = 1e-7 and derivatives of J of order
    # |t| + π ≈ 5, a tolerance of 1e-5·max|J| is 20× the expected difference, while the
    # wrong sheet (−n̂) or a wrong limit would differ by O(1).
    delta = 1e-7
    for n in CASES_AT_PI:
        at = _call(name, _at_pi(n), T, np.float64)
        n_hat = at[0][:3] / np.linalg.norm(at[0][:3])
        below = _call(name, _rotation(n_hat, math.pi - delta), T, np.float64)
        for k, jac in enumerate(_jacobian_names(name), start=1):
            J_pi, J_below = at[k], below[k]
            assert np.all(np.isfinite(J_pi)), (name, jac)
            assert np.abs(J_pi - J_below).max() <= 1e-5 * np.abs(J_below).max(), (name, jac, n)


EXACT_LOG_KERNELS = [k for k in LOG_KERNELS if "Approximate" not in k]   # the others' J are
# truncations of J_r⁻¹ for small |e| (their own tests), not derivatives near π


@pytest.mark.parametrize("name", EXACT_LOG_KERNELS)
def test_jacobians_slightly_below_pi_against_finite_differences(name):
    # At π − 1e-3, central differences with h = 1e-7 under each Jacobian's own retraction
    # (kernels.json; numeric.retract) cannot cross π (a step moves the angle by ≤ |h|·|J|
    # ≈ 1e-6). Error ≈ ε·|r|/h + h²·|r'''| ≈ 3e-8 + 1e-13: tolerance 1e-6·max|J|; a wrong
    # sign or entry is ≥ 1e-2 of it (mutation: flipping one entry fails here).
    rng = np.random.default_rng(5)
    meta = KERNELS[name]
    h = 1e-7
    for n in N.random_unit_vectors(rng, 4):
        args = [np.asarray(a, dtype=np.float64) for a in
                ((_rotation(n, math.pi - 1e-3), T) if name == "Se3Log"
                 else RELATIVE[name](_rotation(n, math.pi - 1e-3), T))]
        out = _kernel(name)(*args)
        inputs = [i["name"] for i in meta["inputs"]]
        no_jacobians = {f"with_{j}": False for j in _jacobian_names(name)}
        for k, o in enumerate(meta["outputs"]):
            if o["role"] != "jacobian":
                continue
            slots = [inputs.index(w) for w in o["wrt"]]
            fd = np.empty_like(out[k])
            for c in range(fd.shape[1]):
                d = np.zeros(fd.shape[1])
                d[c] = h
                plus, minus = list(args), list(args)
                for sign, target in ((1, plus), (-1, minus)):
                    moved = N.retract(o["retraction"], [args[s] for s in slots], sign * d)
                    for s, value in zip(slots, moved):
                        target[s] = value
                fd[:, c] = (_kernel(name)(*plus, **no_jacobians)[0]
                            - _kernel(name)(*minus, **no_jacobians)[0]) / (2 * h)
            assert np.abs(out[k] - fd).max() <= 1e-6 * np.abs(fd).max(), (name, o["name"], n)


def test_a_batch_mixing_pi_and_ordinary_rotations_raises_no_warning():
    # NumPy evaluates both branches of every select for the whole chunk: the closed form
    # of θ/sin θ at θ = π (u = 2) and the near-π axis at θ = 0 must not warn or leak.
    rng = np.random.default_rng(3)
    w = np.concatenate([N.rotation_vectors(rng, 40, 3.0), np.zeros((1, 3))])
    Rs = np.stack([N.so3_exp(x) for x in w] + [_at_pi(n) for n in CASES_AT_PI])
    for dtype in (np.float64, np.float32):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            xi, J_right, J_left = rp.se3_log(Rs.astype(dtype), T.astype(dtype))
        assert np.all(np.isfinite(xi)) and np.all(np.isfinite(J_right)) and np.all(np.isfinite(J_left))
        ref = np.stack([N.so3_log_via_quaternion(R) for R in Rs[:len(w)]])
        assert np.abs(xi[:len(w), :3] - ref).max() <= (1e-13 if dtype == np.float64 else 1e-5)
