"""Audit the notes' hand formulas (derive/notes/) against the derivation.

For every formula: the shapes (stated, printed, derived, and any chain-rule factors),
then, under each reading of what it claims to equal, an entry-by-entry comparison —
numerically at SAMPLES random valid points, and symbolically (notes − derived reduced
to a canonical form: exact for rational functions and for the SO(3) coefficient
functions, see :func:`symbolic_zero`). A formula whose symbolic check is known to take
minutes declares it (HandFormula.numeric_only, with the reason): it is then judged on
NUMERIC_ONLY_SAMPLES points, and its finding says so. One finding per formula, in the form of
DESIGN.md's audit.json.

Verdicts, in order of precedence:
  unverifiable  a symbol has no meaning, or the two checks disagree / are both inconclusive
  dimension     a stated or printed shape differs from the derived one
  correct       equal under the notes' stated reading
  convention    equal under an alternative reading (sign, perturbation, …)
  inconsistent  a definition that differs from another statement of the notes
  typo          some entries differ under every reading; those of the closest are listed

Evidence: a typo's and a dimension's come from the reading that decides it (the
closest one); a convention's and an inconsistency's from the stated reading (the
entries listed are what the stated convention gives); max_abs_diff is 0 where the
values agree to rounding (relative MATCH_TOL), so the output does not depend on the
platform's last bits.
"""

from __future__ import annotations

import contextlib
import functools
import json
import signal
import threading
import time
import zlib
from dataclasses import dataclass, field
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np
import sympy as sp
from sympy import QQ
from sympy.polys.fields import field as rational_field
from sympy.matrices.exceptions import ShapeError
from sympy.polys.rings import ring as polynomial_ring

from . import series
from .notes import (HandFormula, NotesContext, Part, Reading, TranscriptionError, families,
                    lambdify_closed_form)
from .report import VERDICTS, first_sentence, render_table
from .series import SeriesFunction

SOURCE = "Notes on Various Errors and Jacobian Derivations for SLAM"
SAMPLES = 50
SEED = 20240402                 # the notes' date; any fixed value keeps the output stable
MATCH_TOL = 1e-9                # relative: |a − b| ≤ tol·(1 + |b|) counts as equal
MISMATCH_TOL = 1e-6             # above: different; between the two: inconclusive
NUMERIC_ONLY_SAMPLES = 400      # points for a formula whose symbolic check is skipped
FALLBACK_SECONDS = 5.0          # sympy.simplify budget, only for unforeseen functions
_MAX_RESOLVE_PASSES = 10


# ======================================================================================
# Symbolic difference
# ======================================================================================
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
    numerator = _numerator(e, gens)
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


# ======================================================================================
# Numeric evaluation
# ======================================================================================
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


# ======================================================================================
# Comparing a formula with one reading
# ======================================================================================
@dataclass
class EntryCheck:
    index: tuple[int, int]
    printed: sp.Expr                 # the notes' entry, as printed
    derived: sp.Expr                 # the reference entry, in the notes' symbols
    max_abs: float
    max_rel: float
    max_rel_negated: float           # the same for notes + derived: 0 when only the sign differs
    finite: bool
    symbolic: bool | None = None     # filled in by Comparison.run_symbolic
    symbolic_done: bool = False
    difference: sp.Expr | None = None    # notes − derived in sampled variables (ditto)

    @property
    def numeric_equal(self) -> bool:
        return self.finite and self.max_rel <= MATCH_TOL

    @property
    def numeric_different(self) -> bool:
        return self.finite and self.max_rel > MISMATCH_TOL

    @property
    def conflict(self) -> bool:
        """The two checks contradict each other (a bug somewhere, never a verdict)."""
        return self.symbolic_done and (
            (self.symbolic is True and self.numeric_different)
            or (self.symbolic is False and self.numeric_equal))

    @property
    def undecided(self) -> bool:
        """Neither check settles this entry."""
        numeric_settled = self.numeric_equal or self.numeric_different
        return not numeric_settled and not (self.symbolic_done and self.symbolic is not None)

    @property
    def wrong(self) -> bool:
        if self.numeric_equal or self.numeric_different:
            return self.numeric_different
        return self.symbolic_done and self.symbolic is False   # numerics inconclusive


@dataclass
class Comparison:
    reading: Reading
    printed_shape: tuple[int, int]
    derived: sp.Matrix                         # reference in the notes' symbols (for reports)
    unbound: tuple[str, ...] = ()              # symbols without a meaning
    entries: list[EntryCheck] = field(default_factory=list)
    symbolic_skipped: str = ""                 # HandFormula.numeric_only: why no symbolic check
    resolve: Callable[[], sp.Matrix] | None = None   # notes − derived, symbolically (slow)
    at_rational_point: Callable[[], list | None] | None = None   # (notes, derived) exactly

    @property
    def derived_shape(self) -> tuple[int, int]:
        return tuple(self.derived.shape)

    @property
    def comparable(self) -> bool:
        return not self.unbound and self.printed_shape == self.derived_shape

    @property
    def wrong(self) -> list[EntryCheck]:
        return [e for e in self.entries if e.wrong]

    @property
    def matches(self) -> bool:
        return self.comparable and not self.wrong and not self.conflicts and not self.undecided

    @property
    def conflicts(self) -> list[EntryCheck]:
        return [e for e in self.entries if e.conflict]

    @property
    def undecided(self) -> list[EntryCheck]:
        return [e for e in self.entries if e.undecided]

    def run_symbolic(self) -> "Comparison":
        pending = [e for e in self.entries if not e.symbolic_done]
        if pending and not self.symbolic_skipped:
            exact = self.at_rational_point() if self.at_rational_point else None
            if exact is not None:               # non-zero at an exact point: proven different
                for e in pending:
                    if exact[0][e.index] != exact[1][e.index]:
                        e.symbolic, e.symbolic_done = False, True
                pending = [e for e in pending if not e.symbolic_done]
        if pending and not self.symbolic_skipped:
            difference = self.resolve()
            for e in pending:
                e.difference = difference[e.index]
                e.symbolic = symbolic_zero(e.difference)
        for e in pending:
            e.symbolic_done = True
        return self

    def symbolic_zero(self) -> bool | None:
        results = [e.symbolic for e in self.entries]
        if any(r is False for r in results):
            return False
        return True if results and all(r is True for r in results) else None

    def max_abs(self) -> float:
        return max((_reported_diff(e) for e in self.entries), default=0.0)

    def only_sign_differs(self) -> bool:
        """Every entry is the negative of the derived one (and some are non-zero)."""
        return bool(self.wrong) and all(e.max_rel_negated <= MATCH_TOL for e in self.entries)


def _reported_diff(e: EntryCheck) -> float:
    if not e.finite:
        return float("nan")
    return 0.0 if e.max_rel <= MATCH_TOL else e.max_abs


def _resolve(M: sp.Matrix, bindings: Mapping, variables: Iterable[sp.Symbol]):
    """Apply the bindings until no bound symbol is left; also the unbound rest.

    A binding wins over a sampled variable of the same name (eq 54 binds R = Exp(w)).
    """
    for _ in range(_MAX_RESOLVE_PASSES):
        if not M.free_symbols & bindings.keys():
            break
        M = M.xreplace(bindings)
    else:
        raise ValueError("bindings are cyclic")
    unbound = tuple(sorted(s.name for s in M.free_symbols - set(variables)))
    return M, unbound


def _unbound(M: sp.Matrix, bindings: Mapping, variables: Iterable[sp.Symbol]) -> tuple[str, ...]:
    """The symbols _resolve would leave unbound, found without substituting anything
    (substituting large expressions into each other is what makes resolving slow)."""
    variables, seen, unbound = set(variables), set(), set()
    todo = list(M.free_symbols)
    while todo:                       # ends: each symbol is expanded at most once
        s = todo.pop()
        if s in seen:
            continue
        seen.add(s)
        if s in bindings:
            todo.extend(sp.sympify(bindings[s]).free_symbols)
        elif s not in variables:
            unbound.add(s.name)
    return tuple(sorted(unbound))


def _read(formula: HandFormula, M: sp.Matrix) -> sp.Matrix:
    """The printed matrix with the formula's interpretations (y' → Y', …) applied."""
    return M.xreplace({i.printed: i.read_as for i in formula.interpretations})


def _bindings(context: NotesContext, formula: HandFormula, reading: Reading) -> dict:
    return {**context.bindings(), **formula.bindings, **reading.bindings}


def _built(formula: HandFormula, what: str, builder) -> sp.Matrix:
    """builder() as a matrix; a failure is the transcription's, named as such."""
    try:
        return sp.Matrix(builder())
    except TranscriptionError:
        raise
    except Exception as exc:        # whatever SymPy raised: one line naming the formula
        raise TranscriptionError(f"{formula.id}: {what} cannot be built: "
                                 f"{type(exc).__name__}: {exc}") from None


def compare(formula: HandFormula, reading: Reading, printed: sp.Matrix,
            context: NotesContext, points: Mapping[sp.Symbol, np.ndarray]) -> Comparison:
    """Numeric comparison of a printed matrix with a reading's reference (symbolic: later)."""
    derived = _built(formula, f"the reference of reading {reading.label!r}", reading.reference)
    comparison = Comparison(reading, tuple(printed.shape), derived,
                            symbolic_skipped=formula.numeric_only)
    bindings = _bindings(context, formula, reading)
    read = _read(formula, printed)
    comparison.unbound = tuple(sorted(set(_unbound(read, bindings, points))
                                      | set(_unbound(derived, bindings, points))))
    if not comparison.comparable:
        return comparison
    a, b = _evaluate(read, bindings, points), _evaluate(derived, bindings, points)
    diff = np.abs(a - b)
    rel = diff / (1.0 + np.abs(b))
    rel_negated = np.abs(a + b) / (1.0 + np.abs(b))
    finite = np.isfinite(a) & np.isfinite(b)
    rows, cols = printed.shape
    for i in range(rows):
        for j in range(cols):
            comparison.entries.append(EntryCheck(
                index=(i, j), printed=printed[i, j], derived=derived[i, j],
                max_abs=float(np.max(diff[:, i, j])), max_rel=float(np.max(rel[:, i, j])),
                max_rel_negated=float(np.max(rel_negated[:, i, j])),
                finite=bool(np.all(finite[:, i, j]))))
    # notes − derived in the sampled variables, built only when the symbolic check runs.
    comparison.resolve = lambda: (_resolve(read, bindings, points)[0]
                                  - _resolve(derived, bindings, points)[0])
    comparison.at_rational_point = lambda: _exact_at_rational_point(
        [read, derived], bindings, points, SEED)
    return comparison


# ======================================================================================
# One finding per formula
# ======================================================================================
def _shape(s: Sequence[int]) -> str:
    return f"{s[0]}×{s[1]}"


def _index(e: EntryCheck) -> str:
    return f"[{e.index[0]},{e.index[1]}]"


def _number(x: float):
    """Fixed precision, so the JSON does not depend on the last bits of a platform."""
    if x is None or not np.isfinite(x):
        return None
    return float(f"{x:.6g}")


@functools.lru_cache(maxsize=4096)
def _display(expr: sp.Expr) -> sp.Expr:
    """A derived entry in a readable form: factored when it is rational (cached: a finding
    shows the same entries in its table and its matrices)."""
    expr = sp.sympify(expr)
    if expr.atoms(sp.Function) or expr.is_Atom:
        return expr
    ops = sp.count_ops(expr)
    if ops > _DISPLAY_MAX_OPS or (_square_roots(expr) and ops > _DISPLAY_MAX_OPS_RADICAL):
        return expr       # factoring a large expression costs seconds (a radical one: minutes)
    return sp.factor(expr)


_DISPLAY_MAX_OPS = 100            # every family's entries but a few IMU ones are below
_DISPLAY_MAX_OPS_RADICAL = 200


def _shape_problems(formula: HandFormula, printed: sp.Matrix, stated: Comparison) -> list[str]:
    problems = []
    derived = stated.derived_shape
    if formula.stated_shape and tuple(formula.stated_shape) != derived:
        same = " (as is the printed expression)" if tuple(printed.shape) == derived else ""
        problems.append(f"the notes state ∈ R^{{{_shape(formula.stated_shape)}}}, but "
                        f"{stated.reading.label} is {_shape(derived)}{same}")
    if tuple(printed.shape) != derived:
        problems.append(f"the printed expression is {_shape(printed.shape)}, the derived {_shape(derived)}")
    for factor in formula.factors:
        actual = tuple(factor.reference().shape)
        if tuple(factor.stated_shape) != actual:
            problems.append(f"the factor {factor.name} is stated R^{{{_shape(factor.stated_shape)}}} "
                            f"but is {_shape(actual)}")
    return problems


def _closest(comparisons: Sequence[Comparison]) -> Comparison | None:
    """The comparable reading with the fewest wrong entries (the first on a tie)."""
    candidates = [c for c in comparisons if c.comparable]
    return min(candidates, key=lambda c: len(c.wrong)) if candidates else None


def _describe_entries(entries: Sequence[EntryCheck], limit: int = 4, difference: bool = False) -> str:
    parts = []
    for e in entries[:limit]:
        text = f"{_index(e)} printed {e.printed}, derived {_display(e.derived)}"
        if difference:
            text += f", a difference of {sp.expand(e.printed - e.derived)}"
        parts.append(text)
    if len(entries) > limit:
        parts.append(f"and {len(entries) - limit} more")
    return "; ".join(parts)


def _convention_clause(reading: Reading) -> str:
    return f" (convention: {reading.convention})" if reading.convention else ""


def _step_sentence(formula: HandFormula, decisive: Comparison, context, points) -> str:
    """How each other printed line of the equation compares with the decisive reading."""
    parts = []
    for step in formula.steps:
        printed = sp.Matrix(step.notes())
        if printed.shape != decisive.derived.shape:
            parts.append(f"{step.label} is {_shape(printed.shape)}, not {_shape(decisive.derived_shape)}")
            continue
        c = compare(formula, decisive.reading, printed, context, points).run_symbolic()
        if c.matches:
            parts.append(f"{step.label} equals it")
        elif printed.is_zero_matrix:
            parts.append(f"{step.label} is identically zero")
        else:
            parts.append(f"{step.label} differs at {len(c.wrong)} entries")
    return ("Printed lines: " + "; ".join(parts) + ".") if parts else ""


def _notes_sentences(formula: HandFormula) -> list[str]:
    out = [f"{i.printed} is read as {i.read_as}: {i.reason}." for i in formula.interpretations]
    return out + list(formula.remarks)


def _reading_status(c: Comparison) -> str:
    """One line per reading tried, for AUDIT.md."""
    if c.unbound:
        return f"{c.reading.label}: undefined symbol(s) {', '.join(c.unbound)}"
    if not c.comparable:
        return f"{c.reading.label}: {_shape(c.derived_shape)}, not comparable"
    if c.matches:
        return f"{c.reading.label}: equal"
    return f"{c.reading.label}: {len(c.wrong)} of {len(c.entries)} entries differ"


@dataclass
class _Outcome:
    verdict: str
    sentences: list[str]
    evidence: Comparison | None
    entries: list[EntryCheck]
    shown: list[Comparison]            # derived matrices worth printing in AUDIT.md


def _unverifiable_symbols(stated: Comparison) -> _Outcome:
    return _Outcome("unverifiable", [
        f"The symbol(s) {', '.join(stated.unbound)} are not defined in the notes, so the formula "
        "cannot be evaluated."], None, [], [])


def _dimension(formula: HandFormula, printed: sp.Matrix, comparisons: list[Comparison],
               problems: list[str]) -> _Outcome:
    """Shapes are wrong; the values are still compared where a reading has the printed shape."""
    sentences = ["Dimension: " + "; ".join(problems) + "."]
    closest = _closest(comparisons)
    if closest is None:
        sentences.append("No reading has the printed shape, so no entry could be compared "
                         "(symbolic check not applicable: shapes differ).")
    elif closest.run_symbolic().matches:
        sentences.append(f"The values are right: they equal {closest.reading.label}.")
    else:
        sentences.append(f"Under {closest.reading.label} {len(closest.wrong)} entries also differ: "
                         f"{_describe_entries(closest.wrong)}.")
    for c in comparisons:
        if formula.stated_shape and c.derived_shape == tuple(formula.stated_shape):
            sentences.append(f"Of the readings tried only {c.reading.label} is {_shape(c.derived_shape)} "
                             f"as stated, and the printed expression ({_shape(printed.shape)}) is not "
                             "that quantity.")
    shown = [closest] if closest is not None else []
    stated = comparisons[0]
    if stated is not closest and not stated.comparable:
        shown.append(stated)                   # the quantity as it should be
    return _Outcome("dimension", sentences, closest, closest.wrong if closest else [], shown)


def _correct(stated: Comparison, alternatives: list[Comparison]) -> _Outcome:
    sentences = [f"Equals {stated.reading.label}, entry by entry."]
    sentences += [f"It would not hold under {c.reading.label} ({len(c.wrong)} of {len(c.entries)} "
                  "entries differ)." for c in alternatives if c.comparable and not c.matches]
    return _Outcome("correct", sentences, stated, [], [])


def _matching_alternative(alternatives: list[Comparison]) -> Comparison | None:
    """The first alternative reading under which every entry is equal, by both checks."""
    for alt in alternatives:
        if alt.matches and alt.run_symbolic().matches:
            return alt
    return None


def _convention(stated: Comparison, alt: Comparison) -> _Outcome:
    how = ("as stated, every entry has the opposite sign" if stated.only_sign_differs() else
           f"as stated, {len(stated.wrong)} of {len(stated.entries)} entries differ (listed with "
           "the stated convention's values)")
    sentences = [f"Holds exactly under {alt.reading.label}{_convention_clause(alt.reading)}, but not "
                 f"under the stated {stated.reading.label}: {how}."]
    return _Outcome("convention", sentences, stated, stated.wrong, [stated, alt])


def _inconsistent(formula: HandFormula, stated: Comparison) -> _Outcome:
    sentences = [f"Contradicts {formula.contradicts}: {len(stated.wrong)} of {len(stated.entries)} "
                 f"entries differ; {_describe_entries(stated.wrong, limit=1, difference=True)}."]
    return _Outcome("inconsistent", sentences, stated, stated.wrong, [stated])


def _typo(comparisons: list[Comparison]) -> _Outcome:
    closest = _closest(comparisons).run_symbolic()
    agree = len(closest.entries) - len(closest.wrong)
    sentences = [f"Under {closest.reading.label}{_convention_clause(closest.reading)}, the closest "
                 f"reading, {agree} of {len(closest.entries)} entries agree and {len(closest.wrong)} "
                 f"are wrong: {_describe_entries(closest.wrong)}."]
    return _Outcome("typo", sentences, closest, closest.wrong, [closest])


def _decide(formula: HandFormula, printed: sp.Matrix, comparisons: list[Comparison]) -> _Outcome:
    """The verdict, in the precedence of the module docstring."""
    stated, alternatives = comparisons[0], comparisons[1:]
    if stated.unbound:
        declared = {s.name for s in formula.undefined}
        unknown = [name for name in stated.unbound if name not in declared]
        if unknown:
            raise TranscriptionError(
                f"{formula.id}: unknown symbol(s) {', '.join(unknown)}: bind them (context, formula "
                "or reading bindings), or list them in HandFormula.undefined if the notes print "
                "them without a definition")
        return _unverifiable_symbols(stated)
    if stated.comparable:
        stated.run_symbolic()
    problems = _shape_problems(formula, printed, stated)
    if problems:
        return _dimension(formula, printed, comparisons, problems)
    if stated.matches:
        return _correct(stated, alternatives)
    alt = _matching_alternative(alternatives)
    if alt is not None:
        return _convention(stated, alt)
    if formula.on_mismatch == "inconsistent":
        return _inconsistent(formula, stated)
    return _typo(comparisons)


def _guard(outcome: _Outcome) -> _Outcome:
    """Never pass silently: disagreeing or inconclusive checks make it unverifiable."""
    c = outcome.evidence
    if c is None or outcome.verdict == "unverifiable":
        return outcome
    if c.conflicts:
        return _Outcome("unverifiable", [
            f"The numeric and symbolic checks disagree at {', '.join(_index(e) for e in c.conflicts)} "
            f"under {c.reading.label}; the finding would have been '{outcome.verdict}'."],
            c, c.conflicts, outcome.shown)
    if c.undecided:
        return _Outcome("unverifiable", [
            f"Neither check is conclusive at {', '.join(_index(e) for e in c.undecided)} under "
            f"{c.reading.label} (symbolic: could not simplify; numeric: non-finite or within "
            f"{MISMATCH_TOL:g} relative)."], c, c.undecided, outcome.shown)
    if c.symbolic_skipped:
        outcome.sentences.append(
            f"Numeric evidence only: the exact symbolic check is not run for this formula "
            f"({c.symbolic_skipped}); every entry is compared at {NUMERIC_ONLY_SAMPLES} random points "
            f"(equal within {MATCH_TOL:g}, different beyond {MISMATCH_TOL:g} relative).")
    elif c.symbolic_zero() is None:
        outcome.sentences.append("The symbolic check could not simplify every entry; the "
                                 "verdict rests on the numeric one.")
    return outcome


def audit_formula(formula: HandFormula, context: NotesContext,
                  points: Mapping[sp.Symbol, np.ndarray]) -> tuple[dict, dict]:
    """(the finding for audit.json, extra material for AUDIT.md)."""
    try:
        printed = sp.Matrix(formula.notes())
    except ShapeError as exc:
        if not formula.parts:
            raise TranscriptionError(
                f"{formula.id}: the printed expression cannot be formed ({exc}); if the notes "
                "really print it so, give its blocks or factors as HandFormula.parts") from None
        return _audit_unformable(formula, context, points)
    except TranscriptionError:
        raise
    except Exception as exc:
        raise TranscriptionError(f"{formula.id}: the printed matrix cannot be built: "
                                 f"{type(exc).__name__}: {exc}") from None
    comparisons = [compare(formula, r, printed, context, points) for r in formula.readings]
    outcome = _guard(_decide(formula, printed, comparisons))
    sentences = list(outcome.sentences)
    if outcome.evidence is not None and outcome.evidence.comparable and formula.steps:
        step = _step_sentence(formula, outcome.evidence if outcome.verdict != "convention"
                              else outcome.shown[-1], context, points)
        sentences.append(step)
    if formula.index_note and outcome.verdict != "correct":
        sentences.append(formula.index_note)
    sentences += _notes_sentences(formula)
    evidence = outcome.evidence
    finding = {
        "id": formula.id,
        "equation": formula.equation,
        "section": formula.section,
        "quantity": formula.quantity,
        "verdict": outcome.verdict,
        "entries": [{"index": list(e.index), "notes": str(e.printed), "derived": str(_display(e.derived)),
                     "max_abs_diff": _number(_reported_diff(e))} for e in outcome.entries],
        "explanation": " ".join(s for s in sentences if s),
        "evidence": {
            "symbolic_zero": evidence.symbolic_zero() if evidence and evidence.comparable else None,
            "samples": len(next(iter(points.values()))),
            "max_abs_diff": _number(evidence.max_abs()) if evidence and evidence.comparable else None,
        },
    }
    details = {
        "notes_name": formula.notes_name,
        "printed": printed,
        "shown": [(c.reading.label, c.derived.applyfunc(_display)) for c in outcome.shown],
        "readings": [_reading_status(c) for c in comparisons],
    }
    return finding, details


def _audit_unformable(formula: HandFormula, context: NotesContext,
                      points: Mapping[sp.Symbol, np.ndarray]) -> tuple[dict, dict]:
    """A printed expression that cannot be formed (blocks that do not fit, factors that do
    not multiply): a dimension finding; each part is checked on its own (formula.parts)."""
    derived = sp.Matrix(formula.claim.reference())
    parts = [(part, sp.Matrix(part.printed()), sp.Matrix(part.reference())) for part in formula.parts]
    listing = ", ".join(f"{part.name} ({_shape(printed.shape)})" for part, printed, _ in parts)
    problems = [f"the printed expression cannot be formed from its parts ({listing})"]
    if formula.stated_shape and tuple(formula.stated_shape) != tuple(derived.shape):
        problems.append(f"the notes state ∈ R^{{{_shape(formula.stated_shape)}}}, but "
                        f"{formula.claim.label} is {_shape(derived.shape)}")
    compared: list[tuple[Part, Comparison]] = []
    for part, printed, reference in parts:
        if printed.shape != reference.shape:
            problems.append(f"{part.name} is printed {_shape(printed.shape)} where the derived one is "
                            f"{_shape(reference.shape)}")
            continue
        reading = Reading(part.name, lambda reference=reference: reference)
        compared.append((part, compare(formula, reading, printed, context, points).run_symbolic()))
    for factor in formula.factors:
        actual = tuple(factor.reference().shape)
        if tuple(factor.stated_shape) != actual:
            problems.append(f"the factor {factor.name} is stated R^{{{_shape(factor.stated_shape)}}} "
                            f"but is {_shape(actual)}")
    verdict, sentences = "dimension", ["Dimension: " + "; ".join(problems) + "."]
    for part, c in compared:
        if c.conflicts or c.undecided or c.unbound:
            verdict = "unverifiable"
            sentences.append(f"The checks of {part.name} are inconclusive or disagree.")
        elif c.matches:
            sentences.append(f"{part.name[0].upper()}{part.name[1:]} equals the derived one, entry by entry.")
        else:
            sentences.append(f"In {part.name} {len(c.wrong)} of {len(c.entries)} entries differ: "
                             f"{_describe_entries(c.wrong)}.")
    if not compared:
        sentences.append("No part has the derived shape, so no entry could be compared "
                         "(symbolic check not applicable: shapes differ).")
    elif any(c.symbolic_zero() is None for _, c in compared):
        sentences.append("The symbolic check could not simplify every entry; the verdict rests on "
                         "the numeric one.")
    if formula.index_note:
        sentences.append(formula.index_note)
    sentences += _notes_sentences(formula)
    symbolic = [c.symbolic_zero() for _, c in compared]
    wrong = [e for _, c in compared for e in c.wrong]
    finding = {
        "id": formula.id,
        "equation": formula.equation,
        "section": formula.section,
        "quantity": formula.quantity,
        "verdict": verdict,
        "entries": [{"index": list(e.index), "notes": str(e.printed), "derived": str(_display(e.derived)),
                     "max_abs_diff": _number(_reported_diff(e))} for e in wrong],
        "explanation": " ".join(s for s in sentences if s),
        "evidence": {
            "symbolic_zero": (False if False in symbolic else True if symbolic and all(symbolic)
                              else None),
            "samples": len(next(iter(points.values()))),
            "max_abs_diff": _number(max(c.max_abs() for _, c in compared)) if compared else None,
        },
    }
    details = {
        "notes_name": formula.notes_name,
        "printed": None,
        "shown": [(formula.claim.label, derived.applyfunc(_display))]
                 + [(f"{part.name}, as it should be", reference.applyfunc(_display))
                    for part, _, reference in parts],
        "readings": [_reading_status(c) for _, c in compared],
    }
    return finding, details


# ======================================================================================
# The whole audit and its renderings
# ======================================================================================
class AuditReport(dict):
    """The audit.json object; ``sections`` keeps what AUDIT.md shows besides it: per
    non-correct finding id, its section's lines (rendered where the finding was made)."""

    sections: dict


@dataclass
class FamilyAudit:
    """One family's share of the audit, as plain picklable data (the findings, and their
    AUDIT.md sections already rendered), so families can be audited in separate processes
    and merged in the notes' order (see merge_audits)."""
    family: str
    findings: list = field(default_factory=list)
    sections: dict = field(default_factory=dict)
    seconds: float = 0.0


def _numeric_only_points(context: NotesContext, formula: HandFormula, seed: int):
    """More points for a formula judged on numbers alone; its own stream, keyed by its id."""
    rng = np.random.default_rng([seed, zlib.crc32(formula.id.encode())])
    return context.sample(rng, NUMERIC_ONLY_SAMPLES)


def audit_family(name: str, part: int = 0, parts: int = 1, samples: int = SAMPLES,
                 seed: int = SEED) -> FamilyAudit:
    """The findings of one family's formulas, in the notes' order: all of them, or the
    part-th of `parts` consecutive slices (for a family too long to audit in one process
    job). Depends on nothing but these arguments: each family has its own random stream
    (adding one changes no other), so the result is the same in whatever process, and
    with whatever other formulas, it is computed."""
    start = time.perf_counter()
    module = families()[name]
    formulas = module.FORMULAS
    formulas = formulas[part * len(formulas) // parts:(part + 1) * len(formulas) // parts]
    points = module.CONTEXT.sample(np.random.default_rng(seed), samples)
    out = FamilyAudit(name)
    for formula in formulas:
        finding, extra = audit_formula(formula, module.CONTEXT,
                                       _numeric_only_points(module.CONTEXT, formula, seed)
                                       if formula.numeric_only else points)
        out.findings.append(finding)
        if finding["verdict"] != "correct":
            out.sections[finding["id"]] = _finding_section(
                finding, {**extra, "latex_names": dict(module.CONTEXT.latex_names)})
    out.seconds = time.perf_counter() - start
    return out


def merge_audits(parts: Iterable[FamilyAudit]) -> AuditReport:
    """The whole report from the families' shares, in the order given (the notes')."""
    findings, sections = [], {}
    for part in parts:
        findings += part.findings
        sections.update(part.sections)
    report = AuditReport(source=SOURCE, findings=findings)
    report.sections = sections
    return report


def run_audit(samples: int = SAMPLES, seed: int = SEED) -> AuditReport:
    return merge_audits(audit_family(name, samples=samples, seed=seed) for name in families())


def render_json(report: Mapping) -> str:
    data = {"source": report["source"], "findings": list(report["findings"])}
    return json.dumps(data, indent=2, ensure_ascii=False) + "\n"


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _latex(M, names: Mapping) -> str:
    return sp.latex(M, symbol_names=dict(names), mat_delim="[")


def render_markdown(report: Mapping) -> str:
    """generated/AUDIT.md: the summary table, then one section per non-correct finding."""
    sections = getattr(report, "sections", {})
    findings = report["findings"]
    counts = {v: sum(f["verdict"] == v for f in findings) for v in VERDICTS}
    out = [
        "<!-- SPDX-License-Identifier: Apache-2.0 -->",
        "<!-- Generated by @SLAMJAC_PROVENANCE@ — do not edit. -->",
        f"# Audit of “{report['source']}”",
        "",
        "Generated by `slamjac generate` — do not edit. Every hand formula is compared, entry by "
        "entry, with the quantity it claims to equal as derived by `derive/` (where the notes write a "
        f"single focal length f: fx = fy = f), numerically at {SAMPLES} random valid points and "
        "symbolically.",
        "",
        ", ".join(f"**{n}** {v}" for v, n in counts.items() if n) + ".",
        "",
        "| id | eq | quantity | verdict | explanation |",
        "| --- | --- | --- | --- | --- |",
    ]
    for f in findings:
        out.append(f"| {f['id']} | {f['equation']} | {f['quantity']} | {f['verdict']} | "
                   f"{_md_cell(first_sentence(f['explanation']))} |")
    for f in findings:
        if f["verdict"] != "correct":
            out += sections[f["id"]] if f["id"] in sections else _finding_section(f, {})
    return "\n".join(out).rstrip("\n") + "\n"


def _finding_section(f: Mapping, extra: Mapping) -> list[str]:
    """A non-correct finding's AUDIT.md section (its lines, after a blank one): the
    explanation, the printed and derived matrices (extra, from audit_formula), the entries
    that differ, the readings tried and the evidence."""
    names = extra.get("latex_names", {})
    out = ["", f"## {f['id']} — eq ({f['equation']}), §{f['section']}: {f['verdict']}", "",
           f["explanation"], ""]
    if extra.get("printed") is not None:
        out += [f"The notes' ${extra['notes_name']}$, as printed (products multiplied out):", "",
                "$$", _latex(extra["printed"], names), "$$", ""]
    for label, M in extra.get("shown", []):
        out += [f"Derived, {label}:", "", "$$", _latex(M, names), "$$", ""]
    if f["entries"]:
        out += ["| entry | notes | derived | max abs diff |", "| --- | --- | --- | --- |"]
        for e in f["entries"]:
            out.append(f"| {e['index']} | `{_md_cell(e['notes'])}` | `{_md_cell(e['derived'])}` | "
                       f"{e['max_abs_diff']} |")
        out.append("")
    if extra.get("readings"):
        out += ["Readings checked:", ""] + [f"- {_md_cell(r)}" for r in extra["readings"]] + [""]
    ev = f["evidence"]
    symbolic = {True: "yes", False: "no", None: "undecided"}[ev["symbolic_zero"]]
    out.append(f"Evidence: symbolic difference zero: {symbolic}; {ev['samples']} samples, "
               f"max abs diff {ev['max_abs_diff']}.")
    return out


__all__ = [
    "SOURCE", "VERDICTS", "SAMPLES", "SEED", "symbolic_zero", "compare", "audit_formula",
    "audit_family", "merge_audits", "FamilyAudit", "run_audit", "render_json", "render_markdown", "render_table", "AuditReport",
]
