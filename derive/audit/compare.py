"""Comparing a printed formula with one reading of what it claims to equal.

:func:`compare` evaluates both at the sampled points and keeps one :class:`EntryCheck`
per entry; the exact check (:meth:`Comparison.run_symbolic`) runs later, only where a
verdict needs it. Equality is relative: |a − b| ≤ MATCH_TOL·(1 + |b|); a difference
beyond MISMATCH_TOL is a difference; in between is inconclusive.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Iterable, Mapping

import numpy as np
import sympy as sp

from ..notes import HandFormula, NotesContext, Reading, TranscriptionError
from .numeric import _evaluate, _exact_at_rational_point
from .parameters import MATCH_TOL, MISMATCH_TOL, SEED
from .symbolic import symbolic_zero

_MAX_RESOLVE_PASSES = 10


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
