"""Finite-difference Jacobians on the manifold and their tolerance (NumPy only).

Contract: ``fd_jacobian(residual, inputs, wrt, retraction, dim)`` returns D (n, m, dim), the
derivative of ``residual(inputs) -> (n, m)`` along each tangent coordinate k of the inputs
``wrt`` perturbed together through the named retraction (manifold.retract, per sample), and
T (n, m, dim), an estimate of D's truncation error. ``derived(moved)``, if given, recomputes
inputs that the caller derives from others (a target image sampled at the warped pixel)
after each perturbation.

Step. A central difference C(h) = (e(x ⊞ h·e_k) − e(x ⊞ −h·e_k))/2h has truncation error
h²/6·|e‴| and rounding error ≈ ε·S/h, where S is the size of the terms e is computed from
(not of e itself: pixels, a focal length times X/Z). Tangent coordinates are O(1) (rad, m,
the inputs' own units), so one step fits: h = 1e-5 balances the two for |e‴|/S ≲ 1e5. One
Richardson step D = (4·C(h/2) − C(h))/3 removes the h² term; what is left is O(h⁴) and the
rounding, amplified ×3 by the extrapolation (measured ≤ 1.2·ε·S/h on the project's kernels).

Tolerance per sample and entry (``tolerance``):
  8·ε·S/h  +  |C(h) − C(h/2)|  +  1e-9·max|D|
— the rounding (a margin of ~7× over the measured worst), the truncation of the
unextrapolated difference (|C(h) − C(h/2)| ≈ ¾·h²/6·|e‴|, an upper bound of D's O(h⁴) error
wherever the Taylor series converges, so strongly curved samples are not failed for it),
and a relative floor. S (``term_scale``) is estimated from the samples themselves: the
largest of |e| and, per Jacobian, max|D|·(1 + max|x_wrt|) (a term of e changes with x at
the rate D, so its size is about D·x). Nothing in the tolerance uses the Jacobian under
test, so a wrong entry cannot widen it. A sign error in an entry J_ij is caught when
2|J_ij| exceeds it: for the project's kernels the tolerance is 1e-9 to 1e-6 of max|J|.
"""

from __future__ import annotations

import numpy as np

from .manifold import retract

STEP = 1e-5
ROUNDING = 8.0
RTOL = 1e-9
EPS = float(np.finfo(np.float64).eps)


def _perturbed(residual, inputs, wrt, retraction, dim, step, derived):
    """Residuals at x ⊞ (±step·e_k): (n, 2, dim, m)."""
    n = len(next(iter(inputs.values())))
    res = []
    for sign in (1.0, -1.0):
        cols = []
        for k in range(dim):
            d = np.zeros(dim)
            d[k] = sign * step
            moved = dict(inputs)
            new = [np.empty_like(np.asarray(inputs[name], dtype=float)) for name in wrt]
            for s in range(n):
                for slot, value in zip(new, retract(retraction, [inputs[name][s] for name in wrt], d)):
                    slot[s] = value
            moved.update(zip(wrt, new))
            if derived is not None:
                moved = derived(moved)
            cols.append(np.asarray(residual(moved), dtype=float).reshape(n, -1))
        res.append(np.stack(cols, axis=1))
    return np.stack(res, axis=1)


def fd_jacobian(residual, inputs, wrt, retraction, dim, step=STEP, derived=None):
    """(D, T): Richardson-extrapolated central differences (n, m, dim) and the truncation
    estimate |C(h) − C(h/2)| (see the module doc)."""
    c_h = _perturbed(residual, inputs, wrt, retraction, dim, step, derived)
    c_h2 = _perturbed(residual, inputs, wrt, retraction, dim, step / 2, derived)
    d_h = (c_h[:, 0] - c_h[:, 1]) / (2 * step)
    d_h2 = (c_h2[:, 0] - c_h2[:, 1]) / step
    D = np.swapaxes((4 * d_h2 - d_h) / 3, 1, 2)
    T = np.swapaxes(np.abs(d_h - d_h2), 1, 2)
    return D, T


def term_scale(residual_value, fds) -> np.ndarray:
    """S per sample (n,): max(|e|, max|D|·(1 + max|x_wrt|) over the Jacobians); `fds` is a
    list of (D (n, m, dim), [x (n, …) for each perturbed input])."""
    e = np.abs(np.asarray(residual_value, dtype=float))
    n = e.shape[0]
    S = e.reshape(n, -1).max(axis=1) if e.size else np.zeros(n)
    for D, xs in fds:
        size = np.zeros(n)
        for x in xs:
            x = np.abs(np.asarray(x, dtype=float)).reshape(n, -1)
            if x.size:
                size = np.maximum(size, x.max(axis=1))
        S = np.maximum(S, np.abs(D).reshape(n, -1).max(axis=1) * (1.0 + size))
    return S


def tolerance(S, D, T, step=STEP) -> np.ndarray:
    """Tolerance (n, m, dim) for |J − D| (see the module doc)."""
    n = D.shape[0]
    floor = ROUNDING * EPS * np.asarray(S, dtype=float) / step + RTOL * np.abs(D).reshape(n, -1).max(axis=1)
    return floor[:, None, None] + T
