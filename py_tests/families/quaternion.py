"""Quaternion family (notes §8.1): a point rotated by a unit quaternion, X' = q ⊗ X ⊗ q*.

Hamilton, q = [w, x, y, z]. The reference is R(q)·X with R(q) the textbook matrix
(written out below, independently of derive/ and of numeric.quat_rotate, which the
property tests use as a second route)."""

import numpy as np

from .. import bad_inputs as B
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


# --- boundary and bad inputs (py_tests/test_hardening_bad_input.py) ----------------------
# boundary_cases(meta, base): what the preconditions of the family's kernels name, for
# one valid sample `base` (py_tests/bad_inputs.py: the Case type, the checks, the generic cases).
def boundary_cases(meta, base):
    cases = []
    q_unit = N.quat_exp(1.3 * B.GENERIC_AXIS)
    X = np.array([0.7, -1.1, 2.3])
    for label, q in (("q scaled by 2", 2.0 * q_unit), ("q scaled by 0.5", 0.5 * q_unit),
                     ("q scaled by 1e-3", 1e-3 * q_unit), ("q = -q (same rotation)", -q_unit),
                     ("q = 0", np.zeros(4)), ("angle 0", np.array([1.0, 0, 0, 0])),
                     ("angle pi", np.concatenate([[0.0], B.GENERIC_AXIS]))):
        expected = N.quat_rotate(q, X)           # |q|²·R(q/|q|)·X: exact for any q

        def check(meta, inputs, outputs, f32=False, expected=expected):
            B.all_finite(meta, inputs, outputs)
            B.close(outputs[0], expected, 1e-13, f32)
        # (no FD at q = 0: every Jacobian is 0 there and so is the FD tolerance's scale)
        cases.append(B.Case(meta["name"], label, dict(base, q=q, X=X), check, fd=bool(np.any(q))))
    return cases
