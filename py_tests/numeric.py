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


# --- unit quaternions (Hamilton, [w, x, y, z]) and their retractions --------------------
# Written again by hand (not from derive/lie.py): the Hamilton product, the exact
# Exp(δθ) = [cos(θ/2), sin(θ/2)/θ·δθ], and R(q) from the product definition
# q ⊗ [0; X] ⊗ q* applied to the basis vectors, so it is also exact for non-unit q
# (where it is |q|²·R(q/|q|)).
def quat_multiply(q, r) -> np.ndarray:
    """Hamilton product q ⊗ r of [w, x, y, z] quaternions."""
    w1, x1, y1, z1 = (float(c) for c in q)
    w2, x2, y2, z2 = (float(c) for c in r)
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def quat_conjugate(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_exp(d) -> np.ndarray:
    """Unit quaternion of rotation vector δθ, [cos(θ/2), sin(θ/2)/θ·δθ], exact for every θ:
    sin(θ/2)/θ is evaluated directly (no cancellation; → 1/2 at θ = 0)."""
    d = np.asarray(d, dtype=float)
    th = math.sqrt(float(d @ d))
    s = 0.5 if th == 0.0 else math.sin(th / 2.0) / th
    return np.concatenate([[math.cos(th / 2.0)], s * d])


def quat_rotate(q, X) -> np.ndarray:
    """Vector part of q ⊗ [0; X] ⊗ q* (|q|²·R(q/|q|)·X for a non-unit q)."""
    return quat_multiply(quat_multiply(q, np.concatenate([[0.0], np.asarray(X, float)])),
                         quat_conjugate(q))[1:]


def quat_to_rotation(q) -> np.ndarray:
    """The matrix of X ↦ q ⊗ X ⊗ q*, column by column (R(q) for a unit q)."""
    return np.stack([quat_rotate(q, e) for e in np.eye(3)], axis=1)


def _quat_left(xs, d):
    (q,) = xs
    return [quat_multiply(quat_exp(d), q)]         # q ← Exp(δθ) ⊗ q


def _quat_right(xs, d):
    (q,) = xs
    return [quat_multiply(q, quat_exp(d))]         # q ← q ⊗ Exp(δθ)


def _quat_vector_additive(xs, d):
    (q,) = xs
    q = np.asarray(q, dtype=float)
    return [np.concatenate([q[:1], q[1:] + d])]    # [w, v] ← [w, v + δv]


RETRACTIONS.update({"quat_left": _quat_left, "quat_right": _quat_right,
                    "quat_vector_additive": _quat_vector_additive})


def _r3_quat_right(xs, d):
    p, q = xs                                      # δ = [δp; δθ]
    return [np.asarray(p, dtype=float) + d[:3], quat_multiply(q, quat_exp(d[3:]))]


def _r3_quat_right_small_angle(xs, d):
    p, q = xs                                      # q ← q ⊗ [1, δθ/2] (not unit)
    return [np.asarray(p, dtype=float) + d[:3], quat_multiply(q, np.concatenate([[1.0], d[3:] / 2]))]


RETRACTIONS.update({"r3_quat_right": _r3_quat_right,
                    "r3_quat_right_small_angle": _r3_quat_right_small_angle})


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


# --- 3D lines in orthonormal representation (U, W) ∈ SO(3) × SO(2) -------------------------
# W = [[w1, −w2], [w2, w1]] is stored as its first column w; δ = [δθ; δφ] ∈ R⁴. Written
# again by hand: U·Exp(δθ) with Rodrigues above, and W·R(δφ) as the 2×2 matrix product.
def so2(phi) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s], [s, c]])


def _line_orthonormal(xs, d):
    # U ← U·Exp(δθ), W ← W·R(δφ) (notes §6.3)
    U, w = (np.asarray(x, dtype=float) for x in xs)
    W = np.array([[w[0], -w[1]], [w[1], w[0]]])
    return [U @ so3_exp(d[:3]), (W @ so2(d[3]))[:, 0]]


RETRACTIONS.update({"line_orthonormal": _line_orthonormal})
