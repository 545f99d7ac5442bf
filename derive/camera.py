"""Pinhole camera chain of the notes (§3): π_h, then π_k with fx, fy, cx, cy.

The intrinsics are one 4-vector c = [fx, fy, cx, cy]. Where the notes write a single
f, the audit substitutes fx = fy = f.
"""

from __future__ import annotations

import sympy as sp

# docs/api.md: `from slamjac import camera`
__all__ = ["pi_h", "pi_k", "project", "intrinsics_matrix", "unproject"]


def pi_h(X_c) -> sp.Matrix:
    """π_h: camera-frame point [X', Y', Z'] → normalised image point [X'/Z', Y'/Z'].

    The notes write the homogeneous [ũ, ṽ, 1]; the constant 1 carries no information
    and is dropped. Undefined at Z' = 0.
    """
    X_c = sp.Matrix(X_c)
    if X_c.shape != (3, 1):
        raise ValueError(f"pi_h: expected a 3-vector, got shape {X_c.shape}")
    inv_z = 1 / X_c[2]
    return sp.Matrix([X_c[0] * inv_z, X_c[1] * inv_z])


def pi_k(p_tilde, intrinsics) -> sp.Matrix:
    """π_k: normalised [ũ, ṽ] → pixel [fx·ũ + cx, fy·ṽ + cy] (no distortion)."""
    p_tilde = sp.Matrix(p_tilde)
    fx, fy, cx, cy = list(intrinsics)
    return sp.Matrix([fx * p_tilde[0] + cx, fy * p_tilde[1] + cy])


def project(X_c, intrinsics) -> sp.Matrix:
    """π = π_k ∘ π_h: camera-frame point X_c → pixel [u, v] for intrinsics [fx, fy, cx, cy]."""
    return pi_k(pi_h(X_c), intrinsics)


def intrinsics_matrix(intrinsics) -> sp.Matrix:
    """K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]."""
    fx, fy, cx, cy = list(intrinsics)
    return sp.Matrix([[fx, 0, cx], [0, fy, cy], [0, 0, 1]])


def unproject(p, intrinsics) -> sp.Matrix:
    """K⁻¹·[u, v, 1] = [(u − cx)/fx, (v − cy)/fy, 1]: the bearing of pixel p at depth 1."""
    p = sp.Matrix(p)
    fx, fy, cx, cy = list(intrinsics)
    return sp.Matrix([(p[0] - cx) / fx, (p[1] - cy) / fy, 1])
