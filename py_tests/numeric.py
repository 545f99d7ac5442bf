"""Independent NumPy reference implementations shared by the tests.

Nothing here imports derive/: these are the textbook formulas written again, by hand,
so that a test comparing derive/ or generated/ against them is a real cross-check.

Conventions (DESIGN.md): tangent vectors put rotation first, ξ = [ω; v];
Exp(w) = exp([w]×); J_l: Exp(w + δ) ≈ Exp(J_l(w)·δ)·Exp(w); J_r(w) = J_l(−w).
All functions act on single elements (no batch dimensions) unless they say otherwise.
"""

from __future__ import annotations

import math

import numpy as np

EPS = np.finfo(np.float64).eps


# --- SO(3) -----------------------------------------------------------------------------
def hat(w) -> np.ndarray:
    w = np.asarray(w, dtype=float)
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def vee(M) -> np.ndarray:
    M = np.asarray(M, dtype=float)
    return np.array([M[2, 1], M[0, 2], M[1, 0]])


def _coeff(kind: str, th: float) -> float:
    """sin θ/θ ("a"), (1 − cos θ)/θ² ("b") or (θ − sin θ)/θ³ ("c").

    Below θ = 0.5 the alternating Taylor series in θ² with 8 terms (first omitted term
    θ¹⁶/17! < 5e-20, below double round-off); above, the closed form, whose
    cancellation there costs at most ~25ε relative (θ − sin θ at θ = 0.5)."""
    if th < 0.5:
        start = {"a": 1, "b": 2, "c": 3}[kind]
        th2, total, term = th * th, 0.0, 1.0
        for k in range(8):
            total += term / math.factorial(2 * k + start)
            term *= -th2
        return total
    if kind == "a":
        return math.sin(th) / th
    if kind == "b":
        return (1.0 - math.cos(th)) / (th * th)
    return (th - math.sin(th)) / (th * th * th)


def so3_exp(w) -> np.ndarray:
    """Rodrigues: Exp(w) = I + (sin θ/θ)[w]× + ((1 − cos θ)/θ²)[w]×²."""
    w = np.asarray(w, dtype=float)
    th = math.sqrt(float(w @ w))
    W = hat(w)
    return np.eye(3) + _coeff("a", th) * W + _coeff("b", th) * (W @ W)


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


def so3_left_jacobian(w) -> np.ndarray:
    """J_l(w) = I + ((1 − cos θ)/θ²)[w]× + ((θ − sin θ)/θ³)[w]×²."""
    w = np.asarray(w, dtype=float)
    th = math.sqrt(float(w @ w))
    W = hat(w)
    return np.eye(3) + _coeff("b", th) * W + _coeff("c", th) * (W @ W)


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


# --- retractions: x ⊞ δ, exactly as kernels.json names them ----------------------------
# Each takes the list of the perturbed inputs (one sample, no batch dimension) and a
# tangent vector δ, and returns the perturbed inputs. Rotation comes first in δ.
def _euclidean(xs, d):
    out, k = [], 0
    for x in xs:
        x = np.asarray(x, dtype=float)
        out.append(x + d[k:k + x.size].reshape(x.shape))
        k += x.size
    assert k == d.size, "tangent dimension does not match the inputs"
    return out


def _so3_left(xs, d):
    (R,) = xs
    return [so3_exp(d) @ R]


def _so3_right(xs, d):
    (R,) = xs
    return [R @ so3_exp(d)]


def _so3xr3_left(xs, d):
    R, t = xs
    return [so3_exp(d[:3]) @ R, t + d[3:]]


def _se3_left(xs, d):
    # Exp(δξ) = [Exp(δω), J_l(δω)·δv; 0, 1];  Exp(δξ)·[R t; 0 1] = [E·R, E·t + J_l·δv]
    R, t = xs
    E = so3_exp(d[:3])
    return [E @ R, E @ t + so3_left_jacobian(d[:3]) @ d[3:]]


def _se3_right(xs, d):
    # [R t; 0 1]·Exp(δξ) = [R·E, t + R·J_l(δω)·δv]
    R, t = xs
    return [R @ so3_exp(d[:3]), t + R @ (so3_left_jacobian(d[:3]) @ d[3:])]


RETRACTIONS = {
    "euclidean": _euclidean,
    "so3_left": _so3_left,
    "so3_right": _so3_right,
    "so3xr3_left": _so3xr3_left,
    "se3_left": _se3_left,
    "se3_right": _se3_right,
}


def retract(name: str, xs, d):
    if name not in RETRACTIONS:
        raise KeyError(f"no numeric retraction {name!r} in py_tests/numeric.py; add one")
    return RETRACTIONS[name](xs, np.asarray(d, dtype=float))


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
