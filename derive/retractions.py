"""How a tangent perturbation δ is applied to a variable (x ⊞ δ).

A Jacobian is always d r(x ⊞ δ)/dδ at δ = 0, so the retraction *is* the Jacobian's
convention: changing it here changes every kernel that uses it, and nothing else.
Tangent vectors put rotation first (ξ = [ω; v]).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import sympy as sp

from . import lie


@dataclass(frozen=True)
class Retraction:
    """How a Jacobian's perturbation δ ∈ R^dim is applied to the `arity` inputs it names:
    apply(values, δ) returns the perturbed values, (x ⊞ δ). The Jacobian is
    d r(x ⊞ δ)/dδ at δ = 0; `name` and `update` appear in kernels.json and the docs.
    Use the predefined ones or euclidean/euclidean_stack; a custom one needs a stable
    `name` and an `apply` that is the identity at δ = 0."""

    name: str                 # stable identifier used in list --json and docs
    dim: int                  # tangent dimension
    arity: int                # how many inputs it acts on jointly (R and t: 2)
    update: str               # the update in words/formula, for doc comments
    apply: Callable[[Sequence[sp.Matrix], sp.Matrix], list[sp.Matrix]]


def _euclidean(n: int) -> Retraction:
    return Retraction(
        name="euclidean", dim=n, arity=1, update="x ← x + δ",
        apply=lambda xs, d: [xs[0] + d])


EUCLIDEAN = {n: _euclidean(n) for n in range(1, 10)}


def euclidean(n: int) -> Retraction:
    """One n-vector input (or n-entry input) perturbed additively: x ← x + δ, δ ∈ Rⁿ."""
    return EUCLIDEAN[n] if n in EUCLIDEAN else _euclidean(n)


def euclidean_stack(*sizes: int) -> Retraction:
    """Several vector inputs perturbed additively together, δ = [δ_1; δ_2; …]."""
    offsets = [sum(sizes[:k]) for k in range(len(sizes) + 1)]

    def apply(xs, d):
        return [x + d[offsets[k]:offsets[k + 1], 0] for k, x in enumerate(xs)]

    return Retraction(name="euclidean", dim=offsets[-1], arity=len(sizes),
                      update="x_k ← x_k + δ_k for each input", apply=apply)


SO3_LEFT = Retraction(
    name="so3_left", dim=3, arity=1, update="R ← Exp(δw)·R",
    apply=lambda xs, d: [lie.so3_exp(d) * xs[0]])

SO3_RIGHT = Retraction(
    name="so3_right", dim=3, arity=1, update="R ← R·Exp(δw)",
    apply=lambda xs, d: [xs[0] * lie.so3_exp(d)])

# The notes' eq 43: rotation updated globally, translation additively, independently.
SO3xR3_LEFT = Retraction(
    name="so3xr3_left", dim=6, arity=2,
    update="R ← Exp(δw)·R, t ← t + δt (δ = [δw; δt], notes eq 43)",
    apply=lambda xs, d: [lie.so3_exp(d[0:3, 0]) * xs[0], xs[1] + d[3:6, 0]])


def _se3_left(xs, d):
    R, t = xs
    dw, dv = d[0:3, 0], d[3:6, 0]
    E = lie.so3_exp(dw)
    return [E * R, E * t + lie.so3_left_jacobian(dw) * dv]


def _se3_right(xs, d):
    R, t = xs
    dw, dv = d[0:3, 0], d[3:6, 0]
    return [R * lie.so3_exp(dw), t + R * (lie.so3_left_jacobian(dw) * dv)]


SE3_LEFT = Retraction(
    name="se3_left", dim=6, arity=2,
    update="T ← Exp(δξ)·T, δξ = [δω; δv], T = [R t; 0 1] (notes eq 77)",
    apply=_se3_left)

SE3_RIGHT = Retraction(
    name="se3_right", dim=6, arity=2,
    update="T ← T·Exp(δξ), δξ = [δω; δv], T = [R t; 0 1]",
    apply=_se3_right)


# Quaternions [w, x, y, z] (Hamilton). Exact Exp(δθ) and the notes' small-angle
# δq = [1, δθ/2] (eq 172) have the same derivative at δ = 0, so Jacobians agree.
QUAT_RIGHT = Retraction(
    name="quat_right", dim=3, arity=1, update="q ← q ⊗ Exp(δθ) (local)",
    apply=lambda xs, d: [lie.quat_multiply(xs[0], lie.quat_exp(d))])

QUAT_LEFT = Retraction(
    name="quat_left", dim=3, arity=1, update="q ← Exp(δθ) ⊗ q (global)",
    apply=lambda xs, d: [lie.quat_multiply(lie.quat_exp(d), xs[0])])

QUAT_RIGHT_SMALL_ANGLE = Retraction(
    name="quat_right_small_angle", dim=3, arity=1,
    update="q ← q ⊗ [1, δθ/2] (the notes' small-angle δq, eq 172)",
    apply=lambda xs, d: [lie.quat_multiply(xs[0], lie.quat_small_angle(d))])

# Only the vector part [x, y, z] of a quaternion moves, w held fixed (eq 184's ∂/∂v).
QUAT_VECTOR_ADDITIVE = Retraction(
    name="quat_vector_additive", dim=3, arity=1,
    update="[w, v] ← [w, v + δv] (raw vector part, w fixed; not a rotation update)",
    apply=lambda xs, d: [xs[0] + sp.Matrix([0, d[0], d[1], d[2]])])


def _line_orthonormal(xs, d):
    U, w = xs
    dphi = d[3, 0]
    c, s = sp.cos(dphi), sp.sin(dphi)
    # W = [[w1, −w2], [w2, w1]] ← W·R(δφ): its first column is the new w.
    return [U * lie.so3_exp(d[0:3, 0]), sp.Matrix([w[0] * c - w[1] * s, w[1] * c + w[0] * s])]


# A 3D line in orthonormal representation (U, W) ∈ SO(3) × SO(2), W stored as its first
# column w = [cos φ, sin φ]; δ = [δθ; δφ] ∈ R⁴ (notes §6.3, eq 134's update).
LINE_ORTHONORMAL = Retraction(
    name="line_orthonormal", dim=4, arity=2,
    update="U ← U·Exp(δθ), W ← W·R(δφ) (δ = [δθ; δφ], W = [[w1, −w2], [w2, w1]])",
    apply=_line_orthonormal)


# A position and an orientation quaternion perturbed together, δ = [δp; δθ] (position
# first, the order of VINS-Mono's [p, q] parameter blocks, notes eqs 163, 168).
R3_QUAT_RIGHT = Retraction(
    name="r3_quat_right", dim=6, arity=2,
    update="p ← p + δp, q ← q ⊗ Exp(δθ) (δ = [δp; δθ], local rotation update, notes eq 168)",
    apply=lambda xs, d: [xs[0] + d[0:3, 0], lie.quat_multiply(xs[1], lie.quat_exp(d[3:6, 0]))])

R3_QUAT_RIGHT_SMALL_ANGLE = Retraction(
    name="r3_quat_right_small_angle", dim=6, arity=2,
    update="p ← p + δp, q ← q ⊗ [1, δθ/2] (δ = [δp; δθ], the notes' small-angle δq, eq 172)",
    apply=lambda xs, d: [xs[0] + d[0:3, 0], lie.quat_multiply(xs[1], lie.quat_small_angle(d[3:6, 0]))])
