"""Evaluating the audit's matrices: in floating point at many sampled points (NumPy), or
exactly at one random rational point. Bound symbols are evaluated through their
bindings (symbol -> expression), one symbol at a time."""

from __future__ import annotations

import functools
from typing import Iterable, Mapping, Sequence

import numpy as np
import sympy as sp

from ..notes import lambdify_closed_form

@functools.lru_cache(maxsize=4096)
def _compiled(M: sp.ImmutableMatrix):
    """(arguments, NumPy function of them) for a matrix; compiled once per matrix."""
    args = tuple(sorted(M.free_symbols, key=sp.default_sort_key))
    return args, lambdify_closed_form(list(args), list(M))


def _evaluate(M: sp.Matrix, bindings: Mapping, points: Mapping[sp.Symbol, np.ndarray]) -> np.ndarray:
    """M at every point, an array (n, rows, cols).

    Bound symbols are evaluated through their bindings, one small compiled function
    each, rather than by compiling the fully substituted (much larger) expression.
    """
    n = len(next(iter(points.values())))
    values: dict[sp.Symbol, np.ndarray] = {}

    def value(s: sp.Symbol) -> np.ndarray:
        if s not in bindings:
            return points[s]
        if s not in values:
            values[s] = run(sp.ImmutableMatrix([bindings[s]]))[:, 0, 0]
        return values[s]

    def run(m: sp.ImmutableMatrix) -> np.ndarray:
        args, fn = _compiled(m)
        with np.errstate(all="ignore"):
            out = fn(*[value(a) for a in args])
        flat = [np.broadcast_to(np.asarray(v, dtype=float), (n,)) for v in out]
        return np.stack(flat, axis=1).reshape(n, *m.shape)

    return run(sp.ImmutableMatrix(M))


def _exact_at_rational_point(matrices: Sequence[sp.Matrix], bindings: Mapping,
                             variables: Iterable[sp.Symbol], seed: int) -> list[sp.Matrix] | None:
    """The matrices evaluated EXACTLY (rational arithmetic) at one random rational point
    of the sampled variables, through the bindings one symbol at a time; None when some
    expression is not rational there (a function, a square root, a pole).

    A difference that is non-zero at such a point is non-zero as a function — a proof,
    found in milliseconds, where reducing the difference to a canonical form can take
    seconds. (A zero value proves nothing: those entries still get the exact test.)
    """
    rng = np.random.default_rng([seed, 7])
    point = {v: sp.Rational(int(rng.integers(-997, 998)), int(rng.integers(1, 998)))
             for v in sorted(variables, key=sp.default_sort_key)}
    values: dict = {}

    def value(expr):
        expr = sp.sympify(expr)
        for s in sorted(expr.free_symbols, key=sp.default_sort_key):
            if s not in values:
                if s in bindings:
                    values[s] = value(bindings[s])
                elif s in point:
                    values[s] = point[s]
                else:
                    raise _NotRational()
        out = expr.xreplace(values)
        if not out.is_Rational:
            raise _NotRational()
        return out

    try:
        return [M.applyfunc(value) for M in matrices]
    except (_NotRational, ZeroDivisionError, RecursionError):
        return None


class _NotRational(Exception):
    pass
