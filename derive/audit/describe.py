"""The text of findings: expressions, shapes, entries and numbers as explanations quote
them (cut to a readable length), and the printed form of a formula."""

from __future__ import annotations

import functools
from typing import Sequence

import numpy as np
import sympy as sp

from ..notes import HandFormula, Reading
from .compare import EntryCheck
from .symbolic import _square_roots


_DESCRIBE_MAX = 160               # characters of an expression quoted in an explanation
_FIX_ENTRY_MAX = 60               # an entry longer than this is not spelt out in a fix


def _short(expr) -> str:
    """An expression as quoted in an explanation: cut at _DESCRIBE_MAX characters (the
    finding's entries hold it in full)."""
    text = str(expr)
    return text if len(text) <= _DESCRIBE_MAX else text[:_DESCRIBE_MAX] + " …"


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


def _describe_entries(entries: Sequence[EntryCheck], limit: int = 4, difference: bool = False) -> str:
    parts = []
    for e in entries[:limit]:
        text = f"{_index(e)} printed {_short(e.printed)}, derived {_short(_display(e.derived))}"
        if difference:
            text += f", a difference of {_short(sp.expand(e.printed - e.derived))}"
        parts.append(text)
    if len(entries) > limit:
        parts.append(f"and {len(entries) - limit} more")
    return "; ".join(parts)


def _convention_clause(reading: Reading) -> str:
    return f" (convention: {reading.convention})" if reading.convention else ""


def _notes_sentences(formula: HandFormula) -> list[str]:
    out = [f"{i.printed} is read as {i.read_as}: {i.reason}." for i in formula.interpretations]
    return out + list(formula.remarks)


_PRINTED_TEXT_MAX = 300


def _surely_longer(exprs, limit: int) -> bool:
    """Is str() of `exprs` (SymPy expressions) surely longer than `limit` characters? True
    when their symbol occurrences, counted with repetition, have more than `limit`
    characters of names in all: the printer spells out every occurrence. Counting costs a
    walk of the trees; printing a large one (a Log's Piecewise entries) costs seconds."""
    total, todo = 0, list(exprs)
    while todo:
        e = todo.pop()
        if isinstance(e, sp.Symbol):
            total += len(e.name)
            if total > limit:
                return True
        elif isinstance(e, sp.Basic):
            todo.extend(e.args)
    return False


def _printed_text(formula: HandFormula, printed: sp.Matrix | None) -> str:
    """The final line as printed, in one line of text."""
    if formula.printed_text:
        return formula.printed_text
    too_long = printed is None or _surely_longer(list(printed), _PRINTED_TEXT_MAX)
    text = "" if too_long else str(printed.tolist() if printed.shape[1] > 1 else list(printed))
    if too_long or len(text) > _PRINTED_TEXT_MAX:
        shape = f" ({_shape(printed.shape)})" if printed is not None else ""
        return f"{formula.notes_name}{shape}, as printed (entries: see `entries` and AUDIT.md)"
    return text
