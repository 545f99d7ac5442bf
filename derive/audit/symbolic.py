"""Is an expression identically zero? The audit's exact check (see :func:`symbolic_zero`).

Decides exactly for rational functions (with square roots of polynomials) and for the
SO(3) coefficient functions of derive/series.py; anything else gets a time-limited
sympy.simplify that can only prove zero. Every function here is pure.
"""

from __future__ import annotations

import contextlib
import functools
import signal
import threading
from typing import Sequence

import sympy as sp
from sympy import QQ
from sympy.polys.fields import field as rational_field
from sympy.polys.rings import ring as polynomial_ring

from .. import series
from ..series import SeriesFunction
from .parameters import FALLBACK_SECONDS

_PHI = sp.Symbol("_phi", positive=True)   # θ/2; θ = |w|
_SIN = sp.Symbol("_S", real=True)         # sin φ
_COS = sp.Symbol("_C", real=True)         # cos φ


def symbolic_zero(expr) -> bool | None:
    """Is expr identically zero? True / False, or None when it could not be decided.

    Rational functions: their canonical form (decides exactly). SeriesFunction
    coefficients of θ² = |w|² (sin θ/θ, …): replaced by their closed forms in
    S = sin(θ/2), C = cos(θ/2), φ = θ/2, after which the numerator is reduced modulo
    S² + C² − 1 and |w|² − 4φ² (a Gröbner basis, so remainder 0 ⇔ identically zero).
    Anything else: a time-limited sympy.simplify that can only prove zero.
    Cached up to sign: formulas that print the same matrix (eqs 124 and 125) are decided once.
    """
    expr = sp.sympify(expr)
    key = expr if sp.default_sort_key(expr) <= sp.default_sort_key(-expr) else -expr
    return _symbolic_zero(key)


@functools.lru_cache(maxsize=8192)
def _symbolic_zero(expr) -> bool | None:
    expr = sp.sympify(expr)
    if expr == 0:
        return True
    apps = series.series_functions_in(expr)
    if apps:
        return _series_zero(expr, apps)
    if expr.atoms(sp.Function):
        return _fallback_zero(expr)
    return _rational_zero(expr)


def _rational_zero(expr: sp.Expr) -> bool | None:
    gens = sorted(expr.free_symbols, key=sp.default_sort_key)
    if not gens:
        return bool(sp.nsimplify(expr) == 0)
    if _square_roots(expr):
        decided = _radical_zero(expr)
        return decided if decided is not None else _fallback_zero(expr)
    numerator = _together_numerator(expr, gens)
    if numerator is not None:
        return numerator == 0
    try:
        K, *_ = rational_field(gens, QQ)
        return K.from_expr(expr) == 0
    except (ValueError, TypeError, sp.PolynomialError, sp.CoercionFailed):
        return _fallback_zero(expr)


def _together_numerator(expr: sp.Expr, gens: Sequence[sp.Symbol]):
    """The numerator of sympy.together(expr) as a polynomial in gens, or None.

    Zero exactly when expr is (its denominator is a product of expr's, never zero as a
    polynomial). Unlike the field's canonical form it needs no gcds, which for nested
    fractions in many variables (the intrinsics Jacobians) is orders of magnitude faster.
    """
    try:
        ring, *_ = polynomial_ring(gens, QQ)
    except (ValueError, TypeError, sp.PolynomialError, sp.CoercionFailed):
        return None
    fraction = _ring_fraction(expr, ring)
    if fraction is not None:
        return fraction[0]
    numerator, _ = sp.fraction(sp.together(expr))
    try:
        return ring.from_expr(numerator)
    except (ValueError, TypeError, sp.PolynomialError, sp.CoercionFailed):
        return None


def _ring_fraction(expr: sp.Expr, ring):
    """expr as (numerator, {denominator factor: power}) over ring's polynomials, or None
    when expr is not a rational function of ring's generators.

    Built bottom-up in the ring's sparse arithmetic: a sum is brought to the union of its
    terms' denominator factors (each factor, identified by equality, to its highest
    power), so no gcd is ever computed. The denominator is a product of the expression's
    own (non-zero) denominators, so the numerator is zero exactly when expr is; this is
    what sympy.together followed by ring.from_expr computes, without rebuilding SymPy
    trees (which dominated the audit's symbolic checks)."""
    memo: dict = {}

    def frac(e):
        if e in memo:
            return memo[e]
        if e.is_Add:
            parts = [frac(a) for a in e.args]
            den: dict = {}
            for _, d in parts:
                for f, k in d.items():
                    den[f] = max(den.get(f, 0), k)
            num = ring.zero
            for n, d in parts:
                for f, k in den.items():
                    if k > d.get(f, 0):
                        n = n * f ** (k - d.get(f, 0))
                num += n
            out = (num, den)
        elif e.is_Mul:
            num, den = ring.one, {}
            for a in e.args:
                n, d = frac(a)
                num *= n
                for f, k in d.items():
                    den[f] = den.get(f, 0) + k
            out = (num, den)
        elif e.is_Pow and e.exp.is_Integer:
            n, d = frac(e.base)
            k = int(e.exp)
            if k >= 0:
                out = (n**k, {f: p * k for f, p in d.items()})
            else:
                if n == 0:
                    raise ZeroDivisionError
                num = ring.one
                for f, p in d.items():
                    num *= f ** (p * -k)
                out = (num, {n: -k})
        elif e.is_Symbol or e.is_Rational:
            out = (ring(e), {})
        else:
            raise ValueError(e)
        memo[e] = out
        return out

    try:
        return frac(expr)
    except (ValueError, TypeError, ZeroDivisionError, sp.PolynomialError, sp.CoercionFailed):
        return None


def _square_roots(expr: sp.Expr) -> list[sp.Pow]:
    """The powers b^(n/2), n odd, in expr (square roots and their powers)."""
    return [p for p in expr.atoms(sp.Pow) if p.exp.is_Rational and p.exp.q == 2]


def _radical_zero(expr: sp.Expr) -> bool | None:
    """Zero test for a rational function of variables and square roots of polynomials.

    Each √b becomes a symbol r with r² = b; the numerator, reduced modulo these relations
    (leading terms r_k² are coprime in lex order with the r's first, so they are a
    Gröbner basis), is 0 exactly when expr is. A non-zero remainder proves expr non-zero
    when no product of the radicands is a square (then the monomials in the r's are
    independent over the rational functions); otherwise None.
    """
    roots = _square_roots(expr)
    bases = {}
    for p in roots:
        base = sp.expand(p.base)
        if _square_roots(base) or not base.is_polynomial(*base.free_symbols):
            return None                        # nested or non-polynomial radicand
        bases.setdefault(base, sp.Dummy(f"r{len(bases)}", positive=True))
    e = expr.replace(lambda a: a in roots, lambda a: bases[sp.expand(a.base)] ** a.exp.p)
    radicals = list(bases.values())
    variables = e.free_symbols.union(*(b.free_symbols for b in bases))
    others = sorted(variables - set(radicals), key=sp.default_sort_key)
    try:
        ring, *_ = polynomial_ring(radicals + others, QQ, order="lex")
        fraction = _ring_fraction(e, ring)     # a numerator over e's own denominators
        if fraction is not None:
            poly = fraction[0]
        else:
            numerator, _ = sp.fraction(sp.together(e))
            poly = ring.from_expr(sp.expand(numerator))
        relations = [ring.from_expr(r**2 - b) for b, r in bases.items()]
    except (ValueError, TypeError, sp.PolynomialError, sp.CoercionFailed):
        return None
    if poly.rem(relations) == 0:
        return True
    return False if _independent_modulo_squares(list(bases)) else None


def _independent_modulo_squares(radicands: Sequence[sp.Expr]) -> bool:
    """No product of a non-empty subset of the radicands is a square (over QQ)."""
    vectors = []
    for b in radicands:
        coeff, factors = sp.factor_list(b)
        odd = {sp.Poly(f).monic().as_expr() for f, k in factors if k % 2}
        coeff = sp.Rational(coeff) * sp.Mul(*[sp.Poly(f).LC() ** k for f, k in factors])
        odd |= {sp.Integer(q) for q, k in sp.factorint(abs(coeff.p) * coeff.q).items() if k % 2}
        if coeff < 0:
            odd.add(sp.Integer(-1))
        vectors.append(odd)
    basis: dict = {}                           # echelon form over GF(2), by largest element
    for v in vectors:
        while v and max(v, key=sp.default_sort_key) in basis:
            v = v ^ basis[max(v, key=sp.default_sort_key)]
        if not v:
            return False
        basis[max(v, key=sp.default_sort_key)] = v
    return True


_TO_SIN_COS = (
    (sp.tan, lambda a: sp.sin(a) / sp.cos(a)), (sp.cot, lambda a: sp.cos(a) / sp.sin(a)),
    (sp.sec, lambda a: 1 / sp.cos(a)), (sp.csc, lambda a: 1 / sp.sin(a)),
)


@functools.cache
def _closed_form_in_half_angle(cls: type[SeriesFunction]) -> sp.Expr:
    """cls's closed form at θ = 2φ as a rational function of S, C, φ."""
    e = cls.closed_form_of((2 * _PHI) ** 2)
    for fn, rewrite in _TO_SIN_COS:
        e = e.replace(fn, rewrite)
    e = sp.expand_trig(e).xreplace({sp.sin(_PHI): _SIN, sp.cos(_PHI): _COS})
    e = sp.factor(sp.together(e))
    if e.atoms(sp.Function) or (e.free_symbols - {_SIN, _COS, _PHI}):
        raise ValueError(f"{cls.__name__}: closed form is not rational in sin, cos of θ/2")
    return e


def _sum_of_squares_lead(arg: sp.Expr):
    """The first variable of arg = v₀² + v₁² + … (None if arg has another form)."""
    terms = sp.Add.make_args(sp.expand(arg))
    squares = [term.base for term in terms if term.is_Pow and term.exp == 2 and term.base.is_Symbol]
    if len(squares) != len(terms):
        return None
    return sorted(squares, key=sp.default_sort_key)[0]


def _series_zero(expr: sp.Expr, apps: Sequence[sp.Expr]) -> bool | None:
    args = {a.args[0] for a in apps}
    if len(args) != 1:
        return _fallback_zero(expr)            # several angles: not needed so far
    (arg,) = args
    lead = _sum_of_squares_lead(arg)
    if lead is None:
        return _fallback_zero(expr)
    try:
        forms = [_closed_form_in_half_angle(type(a)) for a in apps]
    except ValueError:
        return _fallback_zero(expr)
    dummies = [sp.Symbol(f"_a{k}") for k in range(len(apps))]
    e = expr.xreplace(dict(zip(apps, dummies)))
    # the argument's other variables too: one may occur only inside the coefficients
    others = sorted((e.free_symbols | arg.free_symbols) - {lead, *dummies}, key=sp.default_sort_key)
    # lex order with lead and S first: the two relations' leading terms lead², S² are
    # coprime, so they are a Gröbner basis and the remainder is a normal form.
    gens = [lead, _SIN, *others, _COS, _PHI, *dummies]
    try:
        numerator = _numerator(e, gens)
    except ValueError:                         # not rational outside the coefficients (a √)
        return _fallback_zero(expr)
    ring = numerator.ring
    for k, dummy in enumerate(dummies):
        numerator = _substitute_fraction(numerator, gens.index(dummy), forms[k], ring)
    relations = [ring.from_expr(arg - 4 * _PHI**2), ring.from_expr(_SIN**2 + _COS**2 - 1)]
    return numerator.rem(relations) == 0


def _numerator(e: sp.Expr, gens: Sequence[sp.Symbol]):
    """A numerator of e as a polynomial in gens (lex order): N with e = N/D, D a product of
    e's own denominators (not necessarily in lowest terms: a common factor of N and D is
    a non-zero function, as D is, so it changes neither N's zero set nor its remainder
    being 0 modulo the relations, whose ideal is prime)."""
    ring, *_ = polynomial_ring(gens, QQ, order="lex")
    fraction = _ring_fraction(e, ring)         # no gcds: much faster (see there)
    if fraction is not None:
        return fraction[0]
    K, *_ = rational_field(gens, QQ, order="lex")
    return K.from_expr(e).numer


def _substitute_fraction(poly, index: int, form: sp.Expr, ring):
    """poly with generator #index replaced by form = n/d, times d^degree (a numerator)."""
    n_expr, d_expr = sp.fraction(form)
    n, d = ring.from_expr(n_expr), ring.from_expr(d_expr)
    by_power: dict[int, object] = {}
    for monom, coeff in poly.terms():
        reduced = list(monom)
        power, reduced[index] = reduced[index], 0
        by_power[power] = by_power.get(power, ring.zero) + ring({tuple(reduced): coeff})
    degree = max(by_power, default=0)
    out = ring.zero
    for power, part in by_power.items():
        out += part * n**power * d ** (degree - power)
    return out


class _Timeout(Exception):
    pass


@contextlib.contextmanager
def _time_limit(seconds: float):
    """SIGALRM-based limit; a no-op off the main thread or without SIGALRM."""
    usable = hasattr(signal, "SIGALRM") and threading.current_thread() is threading.main_thread()
    if not usable:
        yield
        return

    def handler(signum, frame):
        raise _Timeout()

    previous = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _fallback_zero(expr: sp.Expr) -> bool | None:
    """simplify can prove zero but not non-zero: True or None."""
    try:
        with _time_limit(FALLBACK_SECONDS):
            return True if sp.simplify(expr) == 0 else None
    except _Timeout:
        return None
