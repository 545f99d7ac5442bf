"""Operation count of the intermediate form, counted the way the code is printed.

One op per binary +, −, ×, ÷, per unary negation and per function call (sqrt, sin,
…); an integer power xⁿ is n − 1 multiplications (it is printed as a product). For a
series-function assignment the closed-form branch is counted (the common case of
larger angles); the Taylor branch is cheaper or comparable. Output writes and input
reads are free; an entry that is exactly 0 costs nothing.
"""

from __future__ import annotations

import functools

import sympy as sp

_MEMO_SIZE = 1 << 17     # the passes count the same subexpressions again and again


def _memoised(count):
    """count, remembered per expression (SymPy expressions are immutable and compare by
    structure, so equal ones count the same); an unhashable argument is counted afresh."""
    cached = functools.lru_cache(maxsize=_MEMO_SIZE)(count)

    @functools.wraps(count)
    def counted(e) -> int:
        try:
            return cached(e)
        except TypeError:             # unhashable (a mutable matrix, a list)
            return count(e)
    return counted


@_memoised
def count_expr(e) -> int:
    e = sp.sympify(e)
    if e.is_Atom:
        return 0
    if isinstance(e, sp.Add):
        return len(e.args) - 1 + sum(count_expr(a) for a in e.args)
    if isinstance(e, sp.Mul):
        coeff, rest = e.as_coeff_Mul()
        factors = sp.Mul.make_args(rest)
        n = len(factors) - 1 + sum(count_expr(f) for f in factors)
        if coeff == -1:
            n += 1
        elif coeff != 1:
            n += 1 + (1 if coeff.is_Rational and not coeff.is_Integer and coeff.p not in (1, -1) else 0)
        return n
    if isinstance(e, sp.Pow):
        base, exp = e.args
        n = count_expr(base)
        if exp.is_Integer:
            k = abs(int(exp))
            n += k - 1
            if exp < 0:
                n += 1
            return n
        if exp == sp.Rational(1, 2):
            return n + 1
        if exp.is_Rational and exp.q == 2:
            k = abs(int(exp.p))
            n += 1 + (k - 1) // 2 + (1 if k > 1 else 0) - (1 if k == 1 else 0)
            if exp < 0:
                n += 1
            return n
        return n + 1 + count_expr(exp)
    if isinstance(e, sp.Function):
        return 1 + sum(count_expr(a) for a in e.args)
    return 1 + sum(count_expr(a) for a in e.args)


@_memoised
def count_printed(e) -> int:
    """Like count_expr, but a sum's negative terms are subtractions, as the printers write
    them (a − b·c: two ops, not three); only a negation with nothing to subtract from costs
    one. For decisions about a rewrite's printed form; kernels report count_expr."""
    e = sp.sympify(e)
    if e.is_Atom:
        return 0
    if e.is_Add:
        neg = [t.could_extract_minus_sign() for t in e.args]
        return (len(e.args) - 1 + (1 if all(neg) else 0)
                + sum(count_printed(-t if n else t) for t, n in zip(e.args, neg)))
    if e.is_Mul:
        coeff, rest = e.as_coeff_Mul()
        if coeff.is_negative:
            return 1 + count_printed(-e)
        factors = sp.Mul.make_args(rest)
        return len(factors) - 1 + (coeff != 1) + sum(count_printed(f) for f in factors)
    return count_expr(e)


def count_assignment(a) -> int:
    """Series: the closed form + the comparison; select: the dearest branch + its test
    (tested once per merged branch: by its leader)."""
    if a.kind == "series":
        return count_expr(a.function.closed_form) + 1
    if a.kind == "select":
        if a.group and a.target != a.group[0]:     # its branch's leader tests the conditions
            return max(count_expr(v) for v, _ in a.expr.args)
        return max(count_expr(v) for v, _ in a.expr.args) + sum(
            count_expr(c) + 1 for _, c in a.expr.args if c is not sp.true)
    return count_expr(a.expr)


def count_kernel(ir) -> int:
    total = 0
    for a in ir.assignments:
        total += count_assignment(a)
    for out in ir.outputs:
        for row in out.entries:
            for e in row:
                total += count_expr(e)
    return total


def count_for(ir, requested: set[str]) -> int:
    """Ops when only the outputs in `requested` (names; the residual is always computed)
    are asked for: the work the generated code does for that call."""
    residual = next(o.name for o in ir.outputs if o.is_residual)
    wanted = set(requested) | {residual}
    total = 0
    for a in ir.assignments:
        if a.needed_by & wanted:
            total += count_assignment(a)
    for out in ir.outputs:
        if out.name in wanted:
            total += sum(count_expr(e) for row in out.entries for e in row)
    return total
