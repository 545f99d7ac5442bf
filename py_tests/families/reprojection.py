"""Reprojection family (notes §3): valid inputs, an independent residual, its scale."""

import math

import numpy as np

from .. import bad_inputs as B
from .. import numeric as N


def sample(meta, n, rng):
    """Poses from rotation vectors spanning 0, 1e-8, tiny, the series threshold θ = 1,
    medium and up to 3 rad; points in front of the camera (depth Z' ∈ [0.5, 20], inside
    a ±40° field of view); intrinsics of real cameras; observations a few pixels off."""
    w = N.rotation_vectors(rng, n, 3.0)
    R = np.stack([N.so3_exp(v) for v in w])
    t = rng.uniform(-3.0, 3.0, size=(n, 3))
    depth = np.exp(rng.uniform(np.log(0.5), np.log(20.0), size=n))
    Xc = np.stack([rng.uniform(-0.8, 0.8, n) * depth, rng.uniform(-0.8, 0.8, n) * depth, depth], axis=1)
    X = np.einsum("nji,nj->ni", R, Xc - t)          # Rᵀ(X' − t)
    intrinsics = np.stack([rng.uniform(300, 1200, n), rng.uniform(300, 1200, n),
                           rng.uniform(200, 700, n), rng.uniform(150, 500, n)], axis=1)
    p = N.project(Xc, intrinsics) + rng.normal(scale=3.0, size=(n, 2))
    values = {"R": R, "w": w, "t": t, "X": X, "p": p, "intrinsics": intrinsics}
    return {i["name"]: values[i["name"]] for i in meta["inputs"]}


def _rotation(inputs):
    return inputs["R"] if "R" in inputs else np.stack([N.so3_exp(v) for v in inputs["w"]])


def reference(meta, inputs):
    """e = p − π(R·X + t), R given or Exp(w), from numeric.py only."""
    Xc = np.einsum("nij,nj->ni", _rotation(inputs), inputs["X"]) + inputs["t"]
    return inputs["p"] - N.project(Xc, inputs["intrinsics"])


def scale(meta, inputs):
    """S per sample: pixels and f·|X|/Z', the size of the terms e is computed from."""
    k = inputs["intrinsics"]
    Xc = np.einsum("nij,nj->ni", _rotation(inputs), inputs["X"]) + inputs["t"]
    size = (np.linalg.norm(inputs["X"], axis=1) + np.linalg.norm(inputs["t"], axis=1)
            + np.linalg.norm(Xc, axis=1))
    return (np.abs(inputs["p"]).max(axis=1) + np.abs(k[:, 2:]).max(axis=1)
            + np.abs(k[:, :2]).max(axis=1) * size / np.abs(Xc[:, 2]))


# --- boundary and bad inputs (py_tests/test_hardening_bad_input.py) ----------------------
# boundary_cases(meta, base): what the preconditions of the family's kernels name, for
# one valid sample `base` (py_tests/bad_inputs.py: the Case type, the checks, the generic cases).
def boundary_cases(meta, base):
    cases = []
    rot = "R" if "R" in base else "w"
    identity = np.eye(3) if rot == "R" else np.zeros(3)
    t = np.array([0.4, -0.3, 1.5])
    for label, Xc, check in (("zero depth Z' = 0", [0.3, -0.2, 0.0], B.residual_not_finite),
                             ("negative depth Z' = -2", [0.3, -0.2, -2.0], None)):
        # R = I exactly and X = X' − t: the kernel's X' = R·X + t is X' to the last bit
        x = dict(base, **{rot: identity, "t": t, "X": np.array(Xc) - t})
        if check is None:
            p, k = x["p"], x["intrinsics"]
            expected = p - N.project(np.array(Xc), k)      # the projection of a point behind

            def check(meta, inputs, outputs, f32=False, expected=expected):
                B.all_finite(meta, inputs, outputs)
                B.close(outputs[0], expected, 1e-12, f32)
        cases.append(B.Case(meta["name"], label, x, check, fd=check is not B.residual_not_finite))
    if rot == "w":
        for label, angle in (("|w| = 0", 0.0), ("|w| = pi", math.pi), ("|w| = 2 pi (J_l singular)", 2 * math.pi)):
            x = dict(base, w=angle * B.GENERIC_AXIS)
            Xc = np.array([0.3, -0.2, 2.0])
            x["X"] = N.so3_exp(x["w"]).T @ (Xc - x["t"])
            cases.append(B.Case(meta["name"], label, x, B.all_finite, fd=True))
    return cases
