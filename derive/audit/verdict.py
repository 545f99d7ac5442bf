"""One finding per formula: the verdict and the explanation, from its comparisons.

The final line's verdict (the formula's result, HandFormula.notes), in order of precedence:
  unverifiable  a symbol has no meaning, or the two checks disagree / are both inconclusive
  dimension     a stated or printed shape differs from the derived one
  correct       equal under the notes' stated reading
  convention    equal under an alternative reading (sign, perturbation, …)
  inconsistent  a definition that differs from another statement of the notes
  typo          some entries differ under every reading; those of the closest are listed

Every printed line of a formula (HandFormula.steps and the final line) gets a verdict of
its own (_compare_line: correct under the stated reading, convention under another, else
the formula's on_mismatch; dimension for a line that cannot be formed; a reading against
the notes' nomenclature or a Misprint makes a line that holds typo or inconsistent); the
finding's verdict is the worst over its lines, in the order of
BADNESS (best first): correct, convention, unverifiable, dimension, inconsistent, typo. An
error in the notes (typo, inconsistent, dimension) is worse than a check that could not
decide (unverifiable), which is worse than a convention the reader must know.
`final_line_correct` is whether the final line alone is correct; the finding's entries
and evidence are the final line's.

Evidence: a typo's and a dimension's come from the reading that decides it (the
closest one); a convention's and an inconsistency's from the stated reading (the
entries listed are what the stated convention gives); max_abs_diff is 0 where the
values agree to rounding (relative MATCH_TOL), so the output does not depend on the
platform's last bits.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import sympy as sp
from sympy.matrices.exceptions import ShapeError

from ..notes import HandFormula, NotesContext, Part, Reading, TranscriptionError
from ..report import first_sentence
from .compare import Comparison, EntryCheck, _reported_diff, compare
from .describe import (_convention_clause, _describe_entries, _display, _index, _notes_sentences,
                       _number, _printed_text, _shape)
from .lines import _against_nomenclature, _line, _reading_status, _with_lines
from .parameters import MATCH_TOL, MISMATCH_TOL, NUMERIC_ONLY_SAMPLES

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
    decisive = None
    if outcome.evidence is not None and outcome.evidence.comparable:
        decisive = (outcome.shown[-1] if outcome.verdict == "convention" else outcome.evidence).reading
    final = _line(formula.final_line, _printed_text(formula, printed), outcome.verdict,
                  finding["evidence"]["max_abs_diff"], _final_sentence(formula, outcome), final=True)
    final = _against_nomenclature(formula, printed, final)
    finding = _with_lines(formula, finding, final, decisive, context, points)
    details = {
        "notes_name": formula.notes_name,
        "printed": printed,
        "shown": [(c.reading.label, c.derived.applyfunc(_display)) for c in outcome.shown],
        "readings": [_reading_status(c) for c in comparisons],
    }
    return finding, details


def _final_sentence(formula: HandFormula, outcome: _Outcome) -> str:
    """The final line's one-sentence explanation."""
    c = outcome.evidence
    if outcome.verdict == "correct":
        return f"Equals {c.reading.label}."
    if outcome.verdict == "convention":
        alt = outcome.shown[-1].reading
        return f"Equals {alt.label}{_convention_clause(alt)}, not the stated {c.reading.label}."
    if outcome.verdict in ("typo", "inconsistent"):
        what = (f"contradicts {formula.contradicts}: " if outcome.verdict == "inconsistent" else "")
        return (f"{what[:1].upper() + what[1:]}{len(c.wrong)} of {len(c.entries)} entries differ under "
                f"{c.reading.label}: {', '.join(_index(e) for e in c.wrong[:8])}"
                + (" …." if len(c.wrong) > 8 else "."))
    return first_sentence(outcome.sentences[0])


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
    final = _line(formula.final_line, _printed_text(formula, None), verdict,
                  finding["evidence"]["max_abs_diff"], sentences[0], final=True)
    finding = _with_lines(formula, finding, final, formula.claim, context, points)
    details = {
        "notes_name": formula.notes_name,
        "printed": None,
        "shown": [(formula.claim.label, derived.applyfunc(_display))]
                 + [(f"{part.name}, as it should be", reference.applyfunc(_display))
                    for part, _, reference in parts],
        "readings": [_reading_status(c) for _, c in compared],
    }
    return finding, details
