"""What a family's audit pins are, and the helpers its extra audit checks use.

Every family with hand formulas (a `derive/notes/<family>.py`) pins its audit in its
`py_tests/families/<family>.py`; py_tests/test_audit_families.py checks every table:

* ``AUDIT_PINS`` (required): ``((finding id, verdict, why), …)``, one per formula, in the
  notes' order; ``why`` is the one-line reason, checkable by hand against the notes.
* ``AUDIT_ENTRIES``: ``{finding id: [[i, j], …]}``, exactly the entries the finding
  lists as wrong, in its order.
* ``AUDIT_EXPLAINS``: ``{finding id: (phrase, …)}``, phrases its explanation contains.
* ``AUDIT_MUTATIONS``: ``((equation, (i, j)), …)``: the transcription with that one
  entry changed by ``AUDIT_MUTATE`` (default `flip`) must be a typo naming exactly that
  entry; a third element (a reason) admits further entries, the changed one among them.
* ``AUDIT_UNREAD``: ``((equation, symbol), …)``: without its interpretations (the
  printed symbols declared undefined instead) the formula is unverifiable, naming symbol.
* ``AUDIT_FROM_COMMITTED``: a reason to pin generated/audit.json instead of auditing the
  family in the test session (its audit takes minutes; `slamjac check` keeps the file
  fresh).
* functions ``audit_<what>(…)``: further checks of this family's audit, each run as one
  test. Their arguments are passed by name: ``findings`` ({id: finding}), ``points`` (the
  audit's sample points), ``notes`` (the notes module), ``formula`` (equation → its
  HandFormula).

A family is audited once per test session (audit.SEED's stream and audit.SAMPLES points,
as `slamjac audit` does), however many of these tests run.
"""

from __future__ import annotations

import sympy as sp


def indices(finding) -> list[list[int]]:
    """The indices of the entries a finding lists as wrong, in its order."""
    return [e["index"] for e in finding["entries"]]


def entry(finding, index):
    """The listed entry at index [i, j]."""
    return next(e for e in finding["entries"] if e["index"] == index)


def flip(value: sp.Expr) -> sp.Expr:
    """The default mutation of one printed entry: its negation (1 for a zero)."""
    return -value if value != 0 else sp.Integer(1)


def with_entry(formula, index, change=flip):
    """The formula with printed entry `index` replaced by change(entry)."""
    import dataclasses

    def builder():
        M = sp.Matrix(formula.notes())
        M[index] = change(M[index])
        return M
    return dataclasses.replace(formula, notes=builder)
