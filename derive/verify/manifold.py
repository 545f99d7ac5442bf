"""Retractions x ⊞ δ in NumPy, by the names kernels.json gives them (``"retraction"``).

Contract: ``retract(name, xs, d)`` takes the list of the inputs a Jacobian perturbs
together (one sample each, no batch dimension, in the Jacobian's ``wrt`` order) and a
tangent vector δ of the retraction's dimension, and returns the perturbed inputs. Tangent
vectors put rotation first (ξ = [ω; v]) except where the retraction says otherwise
(r3_quat_*: [δp; δθ]). Quaternions are Hamilton [w, x, y, z].

These are NumPy transcriptions of the updates derive/retractions.py states in SymPy, written
separately from it (Rodrigues and the Hamilton product by hand), so a check of generated code
against them is a cross-check of the derivation's convention, not of itself. A retraction
missing here makes ``retract`` raise KeyError naming it.
"""

from __future__ import annotations

import math

import numpy as np


def hat(w) -> np.ndarray:
    w = np.asarray(w, dtype=float)
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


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


def so3_left_jacobian(w) -> np.ndarray:
    """J_l(w) = I + ((1 − cos θ)/θ²)[w]× + ((θ − sin θ)/θ³)[w]×²."""
    w = np.asarray(w, dtype=float)
    th = math.sqrt(float(w @ w))
    W = hat(w)
    return np.eye(3) + _coeff("b", th) * W + _coeff("c", th) * (W @ W)


def quat_multiply(q, r) -> np.ndarray:
    """Hamilton product q ⊗ r of [w, x, y, z] quaternions."""
    w1, x1, y1, z1 = (float(c) for c in q)
    w2, x2, y2, z2 = (float(c) for c in r)
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def quat_exp(d) -> np.ndarray:
    """Unit quaternion of rotation vector δθ, [cos(θ/2), sin(θ/2)/θ·δθ], exact for every θ:
    sin(θ/2)/θ is evaluated directly (no cancellation; → 1/2 at θ = 0)."""
    d = np.asarray(d, dtype=float)
    th = math.sqrt(float(d @ d))
    s = 0.5 if th == 0.0 else math.sin(th / 2.0) / th
    return np.concatenate([[math.cos(th / 2.0)], s * d])


def so2(phi) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s], [s, c]])


def _euclidean(xs, d):
    out, k = [], 0
    for x in xs:
        x = np.asarray(x, dtype=float)
        out.append(x + d[k:k + x.size].reshape(x.shape))
        k += x.size
    if k != d.size:
        raise ValueError("tangent dimension does not match the inputs")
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


def _quat_left(xs, d):
    (q,) = xs
    return [quat_multiply(quat_exp(d), q)]         # q ← Exp(δθ) ⊗ q


def _quat_right(xs, d):
    (q,) = xs
    return [quat_multiply(q, quat_exp(d))]         # q ← q ⊗ Exp(δθ)


def _quat_right_small_angle(xs, d):
    (q,) = xs
    return [quat_multiply(q, np.concatenate([[1.0], d / 2]))]   # q ← q ⊗ [1, δθ/2] (not unit)


def _quat_vector_additive(xs, d):
    (q,) = xs
    q = np.asarray(q, dtype=float)
    return [np.concatenate([q[:1], q[1:] + d])]    # [w, v] ← [w, v + δv]


def _r3_quat_right(xs, d):
    p, q = xs                                      # δ = [δp; δθ]
    return [np.asarray(p, dtype=float) + d[:3], quat_multiply(q, quat_exp(d[3:]))]


def _r3_quat_right_small_angle(xs, d):
    p, q = xs                                      # q ← q ⊗ [1, δθ/2] (not unit)
    return [np.asarray(p, dtype=float) + d[:3], quat_multiply(q, np.concatenate([[1.0], d[3:] / 2]))]


def _line_orthonormal(xs, d):
    # U ← U·Exp(δθ), W ← W·R(δφ), W = [[w1, −w2], [w2, w1]] stored as its first column w
    U, w = (np.asarray(x, dtype=float) for x in xs)
    W = np.array([[w[0], -w[1]], [w[1], w[0]]])
    return [U @ so3_exp(d[:3]), (W @ so2(d[3]))[:, 0]]


RETRACTIONS = {
    "euclidean": _euclidean,
    "so3_left": _so3_left,
    "so3_right": _so3_right,
    "so3xr3_left": _so3xr3_left,
    "se3_left": _se3_left,
    "se3_right": _se3_right,
    "quat_left": _quat_left,
    "quat_right": _quat_right,
    "quat_right_small_angle": _quat_right_small_angle,
    "quat_vector_additive": _quat_vector_additive,
    "r3_quat_right": _r3_quat_right,
    "r3_quat_right_small_angle": _r3_quat_right_small_angle,
    "line_orthonormal": _line_orthonormal,
}


def retract(name: str, xs, d):
    """x ⊞ δ for the inputs xs (see the module doc)."""
    if name not in RETRACTIONS:
        raise KeyError(f"no numeric retraction {name!r} in derive/verify/manifold.py")
    return RETRACTIONS[name](xs, np.asarray(d, dtype=float))
