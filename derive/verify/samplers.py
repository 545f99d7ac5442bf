"""Seeded samplers per input kind, for `slamjac verify` (NumPy only).

Contract: ``sample_input(kind, shape, n, rng, domain=None)`` returns ``n`` values of one
input, an array (n, *shape) of float64, drawn from ``rng`` (a numpy.random.Generator) only,
so the same seed gives the same samples on every machine. By kind (derive/kernel.py KINDS):

* ``rotation`` (3, 3): proper rotations (RᵀR = I to rounding, det R = +1), from Rodrigues'
  formula of a uniformly random axis and an angle that covers every regime of the kernels'
  series switches: the first samples have angles exactly 0, 1e-8, 1e-4, 0.5, 1, 2, 3, the
  rest uniform in [0, π].
* ``quaternion`` (4,): unit quaternions [w, x, y, z] (uniform on S³, so both signs of w);
  the first is the identity.
* ``vector`` (k,) and ``scalar`` (): entries uniform in [-2, 2], unless the input declares a
  ``domain``: ``(lo, hi)`` for entries uniform in [lo, hi]; ``"positive"`` for entries
  log-uniform in [0.1, 10]; ``"unit"`` for vectors of unit norm (uniform on the sphere), e.g.
  the first column [cos φ, sin φ] of the SO(2) factor of an orthonormal line.
* ``intrinsics`` (4,): [fx, fy, cx, cy] of real cameras: fx, fy in [300, 1200] px,
  cx in [200, 700], cy in [150, 500].
* ``matrix`` (r, c): entries standard normal (any matrix; a ``domain`` (lo, hi) bounds them).

An orthonormal line (U, W) is the pair of a ``rotation`` U and a ``"unit"`` 2-vector w.
``check_domain`` names a malformed input domain (a ValueError, reported in one line).
"""

from __future__ import annotations

import math

import numpy as np

from .manifold import so3_exp

ROTATION_ANGLES = (0.0, 1e-8, 1e-4, 0.5, 1.0, 2.0, 3.0)
DEFAULT_BOUNDS = (-2.0, 2.0)
POSITIVE_BOUNDS = (0.1, 10.0)
NAMED_DOMAINS = ("positive", "unit")


def check_domain(kind: str, shape: tuple, domain) -> None:
    """Raise ValueError naming what is wrong with an input's declared domain."""
    if domain is None:
        return
    if isinstance(domain, str):
        if domain not in NAMED_DOMAINS:
            raise ValueError(f"domain {domain!r} is not one of {', '.join(NAMED_DOMAINS)} or (lo, hi)")
        if kind not in ("vector", "scalar"):
            raise ValueError(f"domain {domain!r} applies to vector and scalar inputs, not {kind}")
        if domain == "unit" and (len(shape) != 1 or shape[0] < 2):
            raise ValueError("domain 'unit' needs a vector of 2 or more entries")
        return
    try:
        lo, hi = (float(v) for v in domain)
    except (TypeError, ValueError):
        raise ValueError(f"domain {domain!r} is neither a name nor a pair (lo, hi) of numbers") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"domain bounds {domain!r} need finite lo < hi")
    if kind not in ("vector", "scalar", "matrix"):
        raise ValueError(f"bounds apply to vector, scalar and matrix inputs, not {kind}")


def random_rotations(n: int, rng: np.random.Generator) -> np.ndarray:
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = rng.uniform(0.0, math.pi, size=n)
    k = min(n, len(ROTATION_ANGLES))
    angles[:k] = ROTATION_ANGLES[:k]
    return np.stack([so3_exp(a * th) for a, th in zip(axes, angles)]).reshape(n, 3, 3)


def random_unit_quaternions(n: int, rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    if n:
        q[0] = [1.0, 0.0, 0.0, 0.0]
    return q


def _uniform(bounds, size, rng):
    lo, hi = (float(v) for v in bounds)
    return rng.uniform(lo, hi, size=size)


def sample_input(kind: str, shape, n: int, rng: np.random.Generator, domain=None) -> np.ndarray:
    """n samples of one input (see the module doc)."""
    shape = tuple(shape)
    check_domain(kind, shape, domain)
    size = (n, *shape)
    if kind == "rotation":
        return random_rotations(n, rng)
    if kind == "quaternion":
        return random_unit_quaternions(n, rng)
    if kind == "intrinsics":
        lo = np.array([300.0, 300.0, 200.0, 150.0])
        hi = np.array([1200.0, 1200.0, 700.0, 500.0])
        return lo + (hi - lo) * rng.random(size=(n, 4))
    if kind == "matrix":
        return rng.normal(size=size) if domain is None else _uniform(domain, size, rng)
    if kind in ("vector", "scalar"):
        if domain == "unit":
            v = rng.normal(size=size)
            return v / np.linalg.norm(v, axis=-1, keepdims=True)
        if domain == "positive":
            lo, hi = POSITIVE_BOUNDS
            return np.exp(rng.uniform(math.log(lo), math.log(hi), size=size))
        return _uniform(DEFAULT_BOUNDS if domain is None else domain, size, rng)
    raise ValueError(f"no sampler for input kind {kind!r}")


def sample_inputs(inputs, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """{name: samples} for a kernel's inputs (objects with name, kind, shape and an optional
    domain, e.g. derive.kernel.Input), in their order (so the stream of ``rng`` is fixed)."""
    return {i.name: sample_input(i.kind, i.shape, n, rng, getattr(i, "domain", None)) for i in inputs}
