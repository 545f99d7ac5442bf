"""Quaternion family (notes §8.1): a point rotated by a unit quaternion, X' = q ⊗ X ⊗ q*.

Hamilton, q = [w, x, y, z]. The reference is R(q)·X with R(q) the textbook matrix
(written out below, independently of derive/ and of numeric.quat_rotate, which the
property tests use as a second route)."""

import numpy as np

from .. import numeric as N


def rotation_matrix(q):
    """R(q) for q (..., 4): the homogeneous textbook form, which equals the map
    X ↦ q ⊗ X ⊗ q* for every q (|q|²·R(q/|q|) when |q| ≠ 1)."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z], -1),
    ], -2)


def sample(meta, n, rng):
    """q: first exactly the identity, then Exp of angles 1e-12, 1e-8, 1e-6, …, 3 rad
    (numeric.rotation_vectors: 0, tiny, around 1, large), and up to π; every third of the
    rest a uniformly random unit quaternion (normalised 4-D Gaussian); a random half of
    the samples after the first 8 negated (w < 0, the same rotation). X: random
    directions, |X| log-uniform in [1e-2, 1e2] (never 0: every Jacobian entry the
    mutation test picks is then nonzero in every sample)."""
    w = N.rotation_vectors(rng, n, np.pi)
    q = np.stack([N.quat_exp(v) for v in w])
    rest = np.arange(8, n)
    uniform = rest[rng.random(rest.size) < 1 / 3]
    g = rng.normal(size=(uniform.size, 4))
    q[uniform] = g / np.linalg.norm(g, axis=1, keepdims=True)
    flip = rest[rng.random(rest.size) < 0.5]
    q[flip] *= -1.0
    X = N.random_unit_vectors(rng, n) * np.exp(rng.uniform(np.log(1e-2), np.log(1e2), n))[:, None]
    values = {"q": q, "X": X}
    return {i["name"]: values[i["name"]] for i in meta["inputs"]}


def reference(meta, inputs):
    """X' = R(q)·X."""
    return np.einsum("nij,nj->ni", rotation_matrix(inputs["q"]), inputs["X"])


def scale(meta, inputs):
    """S per sample: (Σ|q_i|)²·Σ|X_k|, the sum of |q_i·q_j·X_k| over the products X' is
    summed from. (|q|²·|X| measured up to 0.54 of the FD tolerance: the FD's own
    rounding of Exp(δθ) ⊗ q enters through ∂X'/∂q ≈ 2|q||X| per coefficient.)"""
    q, X = inputs["q"], inputs["X"]
    return np.abs(q).sum(axis=1) ** 2 * np.abs(X).sum(axis=1)
