"""Independent NumPy reference implementations shared by the tests.

Nothing here imports derive/'s derivation: these are the textbook formulas written again,
by hand, so that a test comparing derive/ or generated/ against them is a real cross-check
(the retractions and the few formulas they need come from derive/verify/manifold.py, NumPy
code shared with `slamjac verify` and written separately from derive/'s SymPy).

Conventions (DESIGN.md): tangent vectors put rotation first, ξ = [ω; v];
Exp(w) = exp([w]×); J_l: Exp(w + δ) ≈ Exp(J_l(w)·δ)·Exp(w); J_r(w) = J_l(−w).
All functions act on single elements (no batch dimensions) unless they say otherwise.
"""

from __future__ import annotations

import math

import numpy as np

# The Lie-group pieces the retractions need, and the retractions themselves (x ⊞ δ by the
# names kernels.json uses), are NumPy code of derive/verify/manifold.py, shared with
# `slamjac verify`; written there by hand, separately from derive/'s SymPy (derive/lie.py,
# derive/retractions.py), so they are still a cross-check of the generated kernels.
from derive.verify.manifold import (RETRACTIONS, hat, quat_exp, quat_multiply, retract,  # noqa: F401
                                    so2, so3_exp, so3_left_jacobian)

EPS = np.finfo(np.float64).eps


# --- SO(3) -----------------------------------------------------------------------------
def vee(M) -> np.ndarray:
    M = np.asarray(M, dtype=float)
    return np.array([M[2, 1], M[0, 2], M[1, 0]])


def so3_log(R) -> np.ndarray:
    """Rotation vector of R with |w| ≤ π, accurate on the whole range.

    θ = atan2(|vee(R − Rᵀ)|/2, (tr R − 1)/2) is well conditioned everywhere (unlike
    acos of the trace). Near π the axis is read from the symmetric part,
    (R + Rᵀ)/2 − cos θ·I = (1 − cos θ)·n nᵀ, with the sign taken from vee(R − Rᵀ).
    """
    R = np.asarray(R, dtype=float)
    a = vee(R - R.T) / 2.0          # sin θ · n
    s = float(np.linalg.norm(a))
    c = (np.trace(R) - 1.0) / 2.0
    th = math.atan2(s, c)
    if th < 1e-4:
        # θ/sin θ = 1 + θ²/6 + 7θ⁴/360; the θ⁴ term is < 1e-18 here.
        return (1.0 + th * th / 6.0) * a
    if th < math.pi - 1e-2:
        return (th / s) * a
    B = (R + R.T) / 2.0 - c * np.eye(3)   # (1 − c)·n nᵀ
    k = int(np.argmax(np.diag(B)))
    n = B[:, k] / math.sqrt(B[k, k] * (1.0 - c))
    if n @ a < 0:
        n = -n
    return th * n


def so3_right_jacobian(w) -> np.ndarray:
    return so3_left_jacobian(-np.asarray(w, dtype=float))


def random_unit_vectors(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def rotation_vectors(rng: np.random.Generator, n: int, max_angle: float = 3.0) -> np.ndarray:
    """n rotation vectors whose angles deliberately cover every regime: exactly 0,
    1e-8 (series branch, products at round-off), tiny, around the series/closed-form
    threshold θ = 1 (θ² = 1) of derive/lie.py, medium, and large up to max_angle."""
    special = [0.0, 1e-12, 1e-8, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 0.1, 0.5,
               1.0 - 1e-9, 1.0, 1.0 + 1e-9, 1.5, 2.0, 2.5, max_angle]
    special = [a for a in special if a <= max_angle]
    rest = n - len(special)
    if rest < 0:
        special, rest = special[:n], 0
    k1 = rest // 3
    log_angles = 10.0 ** rng.uniform(-9, 0, size=k1)           # tiny to 1 rad
    lin_angles = rng.uniform(0.0, max_angle, size=rest - k1)  # up to max_angle
    angles = np.concatenate([np.array(special), log_angles, lin_angles])
    axes = random_unit_vectors(rng, n)
    return axes * angles[:, None]


# --- pinhole -------------------------------------------------------------------------
def project(Xc, intrinsics):
    """π(X') for points X' (..., 3) and [fx, fy, cx, cy] (..., 4)."""
    Xc = np.asarray(Xc, dtype=float)
    k = np.asarray(intrinsics, dtype=float)
    return np.stack([k[..., 0] * Xc[..., 0] / Xc[..., 2] + k[..., 2],
                     k[..., 1] * Xc[..., 1] / Xc[..., 2] + k[..., 3]], axis=-1)


def expm(A) -> np.ndarray:
    """Matrix exponential by scaling and squaring of the Taylor series (a third,
    formula-free way to get Exp, used to check the Rodrigues implementations)."""
    A = np.asarray(A, dtype=float)
    norm = float(np.abs(A).sum(axis=1).max())
    s = max(0, int(math.ceil(math.log2(norm))) + 1) if norm > 0 else 0
    B = A / (2.0 ** s)
    out, term = np.eye(A.shape[0]), np.eye(A.shape[0])
    for k in range(1, 30):
        term = term @ B / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


# --- unit quaternions (Hamilton, [w, x, y, z]) ------------------------------------------
# Written again by hand (not from derive/lie.py; the Hamilton product and the exact
# Exp(δθ) = [cos(θ/2), sin(θ/2)/θ·δθ] are manifold.py's, imported above), and R(q) from the product definition
# q ⊗ [0; X] ⊗ q* applied to the basis vectors, so it is also exact for non-unit q
# (where it is |q|²·R(q/|q|)).
def quat_conjugate(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_rotate(q, X) -> np.ndarray:
    """Vector part of q ⊗ [0; X] ⊗ q* (|q|²·R(q/|q|)·X for a non-unit q)."""
    return quat_multiply(quat_multiply(q, np.concatenate([[0.0], np.asarray(X, float)])),
                         quat_conjugate(q))[1:]


def quat_to_rotation(q) -> np.ndarray:
    """The matrix of X ↦ q ⊗ X ⊗ q*, column by column (R(q) for a unit q)."""
    return np.stack([quat_rotate(q, e) for e in np.eye(3)], axis=1)


# --- SE(3) (ξ = [ω; v], poses as (R, t)) ----------------------------------------------
# Written again by hand: Exp through the matrix exponential of the 4×4 twist (no closed
# form), Log through so3_log above and a linear solve of J_l(ω)·v = t (no J_l⁻¹ formula).
def se3_compose(a, b):
    (Ra, ta), (Rb, tb) = a, b
    return Ra @ Rb, Ra @ tb + ta


def se3_inverse(a):
    R, t = a
    return R.T, -(R.T @ t)


def se3_hat(xi) -> np.ndarray:
    xi = np.asarray(xi, dtype=float)
    X = np.zeros((4, 4))
    X[:3, :3] = hat(xi[:3])
    X[:3, 3] = xi[3:]
    return X


def se3_exp(xi):
    T = expm(se3_hat(xi))
    return T[:3, :3], T[:3, 3]


def se3_log(R, t) -> np.ndarray:
    w = so3_log(R)
    return np.concatenate([w, np.linalg.solve(so3_left_jacobian(w), np.asarray(t, dtype=float))])


def se3_adjoint(R, t) -> np.ndarray:
    """Ad_T for ξ = [ω; v]: [[R, 0], [[t]×R, R]]."""
    A = np.zeros((6, 6))
    A[:3, :3] = A[3:, 3:] = R
    A[3:, :3] = hat(t) @ R
    return A


def se3_ad(xi) -> np.ndarray:
    """ad_ξ for ξ = [ω; v]: [[ω]×, 0], [[v]×, [ω]×]]."""
    xi = np.asarray(xi, dtype=float)
    A = np.zeros((6, 6))
    A[:3, :3] = A[3:, 3:] = hat(xi[:3])
    A[3:, :3] = hat(xi[3:])
    return A


def se3_jacobian_by_series(xi, side: str) -> np.ndarray:
    """J_l(ξ) = Σ_k ad_ξ^k/(k+1)!, J_r(ξ) = Σ_k (−ad_ξ)^k/(k+1)! — the power series of
    (e^x − 1)/x at x = ±ad_ξ, summed until the terms vanish (a route that shares
    nothing with the closed forms: no sin, cos or Q matrix)."""
    A = se3_ad(xi) * (1.0 if side == "left" else -1.0)
    out, term = np.eye(6), np.eye(6)
    for k in range(1, 200):
        term = term @ A / (k + 1)
        out = out + term
        if np.abs(term).max() < 1e-18 * np.abs(out).max():
            break
    return out


def so3_log_via_quaternion(R) -> np.ndarray:
    """Rotation vector of R (|w| ≤ π) by another route than so3_log: the unit quaternion
    from Shepperd's method (the largest of 1 + tr R, 1 + 2R_kk − tr R under the square
    root, so no cancellation), then θ = 2·atan2(|q_v|, q_w). Accurate to a few ε on the
    whole range, π included (where it returns one of the two equivalent ±π·n)."""
    R = np.asarray(R, dtype=float)
    tr = float(np.trace(R))
    k = int(np.argmax([tr, R[0, 0], R[1, 1], R[2, 2]]))
    if k == 0:
        w = math.sqrt(1.0 + tr) / 2.0
        q = np.array([w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w),
                      (R[1, 0] - R[0, 1]) / (4 * w)])
    else:
        i = k - 1
        j, m = (i + 1) % 3, (i + 2) % 3
        qi = math.sqrt(max(1.0 + 2.0 * R[i, i] - tr, 0.0)) / 2.0
        q = np.zeros(4)
        q[1 + i] = qi
        q[0] = (R[m, j] - R[j, m]) / (4 * qi)
        q[1 + j] = (R[j, i] + R[i, j]) / (4 * qi)
        q[1 + m] = (R[m, i] + R[i, m]) / (4 * qi)
    if q[0] < 0:
        q = -q
    s = float(np.linalg.norm(q[1:]))
    if s == 0.0:
        return np.zeros(3)
    th = 2.0 * math.atan2(s, q[0])
    return th / s * q[1:]


def se3_log_via_quaternion(R, t) -> np.ndarray:
    w = so3_log_via_quaternion(R)
    return np.concatenate([w, np.linalg.solve(so3_left_jacobian(w), np.asarray(t, dtype=float))])


def rounding_sensitivity(fn, meta, inputs, output: str, draws: int = 4, seed: int = 0) -> np.ndarray:
    """Per sample: the largest change of the float64 output `output` of kernel `fn` when
    every input entry is moved by float32's ε relative (random signs, `draws` times),
    divided by ε. That is how much the output amplifies a one-ulp rounding of its inputs:
    its condition, in the output's units. A float32 evaluation rounds its intermediates
    as it rounds its inputs, so where the output is ill-conditioned (a cancellation, an
    implicit-function solve) its float32 error is a small multiple of ε times this; the
    float32 test (py_tests/test_properties.py) adds it as a family's term scale."""
    eps = float(np.finfo(np.float32).eps)
    index = [o["name"] for o in meta["outputs"]].index(output)
    names = [i["name"] for i in meta["inputs"]]
    base = np.asarray(fn(*[np.asarray(inputs[n], np.float64) for n in names])[index])
    rng = np.random.default_rng(seed)
    worst = np.zeros(base.shape[0])
    for _ in range(draws):
        moved = [np.asarray(inputs[n], np.float64) * (1 + eps * rng.choice([-1.0, 1.0], np.shape(inputs[n])))
                 for n in names]
        change = np.abs(np.asarray(fn(*moved)[index]) - base)
        worst = np.maximum(worst, change.reshape(base.shape[0], -1).max(axis=1))
    return worst / eps
