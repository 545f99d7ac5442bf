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

import functools
import re
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import sympy as sp
from sympy.matrices.exceptions import ShapeError

from ..notes import HandFormula, NotesContext, Part, Reading, TranscriptionError
from .compare import Comparison, EntryCheck, _reported_diff, compare
from .parameters import MATCH_TOL, MISMATCH_TOL, NUMERIC_ONLY_SAMPLES
from ..report import first_sentence
from .symbolic import _square_roots

BADNESS = ("correct", "convention", "unverifiable", "dimension", "inconsistent", "typo")
_DESCRIBE_MAX = 160               # characters of an expression quoted in an explanation
_FIX_ENTRY_MAX = 60               # an entry longer than this is not spelt out in a fix


def worst(verdicts) -> str:
    """The worst of some verdicts (BADNESS); "correct" for none."""
    return max(verdicts, key=BADNESS.index, default="correct")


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
        text = f"{_index(e)} printed {_short(e.printed)}, derived {_short(_display(e.derived))}"
        if difference:
            text += f", a difference of {_short(sp.expand(e.printed - e.derived))}"
        parts.append(text)
    if len(entries) > limit:
        parts.append(f"and {len(entries) - limit} more")
    return "; ".join(parts)


def _convention_clause(reading: Reading) -> str:
    return f" (convention: {reading.convention})" if reading.convention else ""


def _line(index: int, expression: str, verdict: str, max_abs, explanation: str,
          final: bool = False) -> dict:
    return {"index": index, "expression": expression, "verdict": verdict,
            "max_abs_diff": _number(max_abs) if max_abs is not None else None,
            "explanation": explanation, "final": final}


def _compare_line(formula: HandFormula, printed: sp.Matrix, decisive: Reading | None, context,
                  points) -> tuple[str, float | None, str]:
    """(verdict, max_abs_diff, sentence) of one printed line against the formula's readings:
    correct under the stated one, convention under another, else what the decisive reading
    (the final line's) finds wrong: a typo, or an inconsistency for a formula that is a
    definition contradicting another statement (HandFormula.on_mismatch)."""
    readings = list(formula.readings)
    if decisive is not None and decisive in readings:      # the final line's reading first
        readings.remove(decisive)
        readings.insert(0, decisive)
    decided = None
    for reading in readings:
        c = compare(formula, reading, printed, context, points)
        if c.unbound:
            return ("unverifiable", None, f"the symbol(s) {', '.join(c.unbound)} are not defined "
                    "in the notes")
        if c.comparable and c.matches and c.run_symbolic().matches:
            if reading is formula.claim:
                return "correct", 0.0, f"equals {reading.label}"
            return ("convention", 0.0, f"equals {reading.label}{_convention_clause(reading)}, not "
                    f"the stated {formula.claim.label}")
        if reading is (decisive or formula.claim):
            decided = c
    if decided is None or not decided.comparable:
        want = decided.derived_shape if decided is not None else None
        return ("dimension", None, f"it is {_shape(printed.shape)}" +
                (f", not {_shape(want)}" if want else ""))
    decided.run_symbolic()
    if decided.conflicts or decided.undecided:
        return ("unverifiable", decided.max_abs(), f"the checks are inconclusive or disagree under "
                f"{decided.reading.label}")
    zero = " (it is identically zero)" if printed.is_zero_matrix else ""
    wrong = decided.wrong
    return (formula.on_mismatch, decided.max_abs(), f"{len(wrong)} of {len(decided.entries)} entries differ under "
            f"{decided.reading.label}{zero}: {', '.join(_index(e) for e in wrong[:8])}"
            + (" …" if len(wrong) > 8 else ""))


def _fixed(formula: HandFormula, step, decisive: Reading | None, context, points) -> str:
    """"; with <fix> it holds (…)" for a step with a suggested fix, else ""."""
    if step.fix is None:
        return ""
    v, _, _ = _compare_line(formula, sp.Matrix(step.fix()), decisive, context, points)
    return (f"; with {step.fix_label} it holds ({v})" if v in ("correct", "convention")
            else f"; with {step.fix_label} it still does not hold ({v})")


def _step_line(formula: HandFormula, step, decisive: Reading | None, context, points) -> dict:
    """The entry of `lines` for one Step."""
    if step.notes is None:
        return _line(step.line, step.expression, step.garbled_verdict, None,
                     f"{step.garbled[:1].upper()}{step.garbled[1:]}{_fixed(formula, step, decisive, context, points)}.")
    try:
        printed = sp.Matrix(step.notes())
    except ShapeError as exc:
        reason = f" ({step.garbled})" if step.garbled else ""
        return _line(step.line, step.expression, "dimension", None,
                     f"Cannot be formed as printed: {str(exc).rstrip('.')}{reason}"
                     f"{_fixed(formula, step, decisive, context, points)}.")
    verdict, max_abs, sentence = _compare_line(formula, printed, decisive, context, points)
    sentence = f"As printed, {sentence}"
    if verdict != "correct":
        sentence += _fixed(formula, step, decisive, context, points)
    if step.garbled:
        sentence += f"; {step.garbled}"
    line = _line(step.line, step.expression, verdict, max_abs, sentence + ".")
    return _against_nomenclature(formula, printed, line)


def _against_nomenclature(formula: HandFormula, printed: sp.Matrix, line: dict) -> dict:
    """A line that holds only under a reading contradicting the notes' own definitions
    (Interpretation.against) takes that reading's verdict, naming symbol, readings and
    evidence; the reading stays as the suggested fix."""
    if line["verdict"] not in ("correct", "convention"):
        return line
    used = [i for i in formula.interpretations if i.against and i.printed in printed.free_symbols]
    if not used:
        return line
    groups: dict[str, list] = {}
    for i in used:
        groups.setdefault(i.against, []).append(i)
    parts = []
    for against, group in groups.items():
        names = ", ".join(str(i.printed) for i in group)
        reads = ", ".join(str(i.read_as) for i in group)
        parts.append(f"it holds only with {names} read as {reads}, against {against}")
    line = dict(line)
    line["verdict"] = worst([line["verdict"]] + [i.verdict for i in used])
    line["explanation"] = line["explanation"].rstrip(".") + "; but " + "; ".join(parts) + "."
    return line


def _misprinted(formula: HandFormula, line: dict) -> dict:
    """The line with the formula's Misprints of it applied (verdict, explanation)."""
    found = [m for m in formula.misprints if m.line == line["index"]]
    if not found:
        return line
    line = dict(line)
    line["verdict"] = worst([line["verdict"]] + [m.verdict for m in found])
    line["explanation"] = line["explanation"].rstrip(".") + "; but " + "; ".join(m.text for m in found) + "."
    return line


def _with_lines(formula: HandFormula, finding: dict, final: dict, decisive: Reading | None,
                context, points) -> dict:
    """The finding with `lines` (print order), `final_line_correct`, its verdict the worst
    over the lines and, when an intermediate line is the worse, a first sentence saying so."""
    lines = [_step_line(formula, step, decisive, context, points) for step in formula.steps]
    lines.append(final)
    lines = [_misprinted(formula, l) for l in lines]
    final = next(l for l in lines if l["final"])
    lines.sort(key=lambda l: l["index"])
    verdict = worst(l["verdict"] for l in lines)
    finding = dict(finding)
    worse = [l for l in lines if not l["final"] and BADNESS.index(l["verdict"]) > BADNESS.index(final["verdict"])]
    if worse:
        lead = "; ".join(f"line {l['index']} ({l['expression']}) is {l['verdict']}: "
                         f"{l['explanation'].rstrip('.')}" for l in worse)
        finding["explanation"] = (f"Not every printed line holds: {lead}. The final line, line "
                                  f"{final['index']}: {finding['explanation']}")
    elif final["verdict"] != finding["verdict"]:
        finding["explanation"] = (f"Line {final['index']}: {final['explanation'].rstrip('.')}. "
                                  f"{finding['explanation']}")
    others = [l for l in lines if not l["final"] and l not in worse and l["verdict"] != "correct"]
    if others:
        finding["explanation"] += " Other printed lines: " + "; ".join(
            f"line {l['index']} ({l['expression']}) is {l['verdict']}: {l['explanation'].rstrip('.')}"
            for l in others) + "."
    finding["verdict"] = verdict
    finding["final_line_correct"] = final["verdict"] == "correct"
    finding["lines"] = lines
    finding["fix"] = _fix(formula, finding, lines)
    return finding


def _fix(formula: HandFormula, finding: dict, lines: list[dict]) -> str:
    """The suggested fix in one short expression or sentence ("" for a correct finding):
    HandFormula.fix if given, else per non-correct line its Step.fix, a reading against
    the nomenclature, the derived entries of a wrong final line, or the convention."""
    if finding["verdict"] == "correct":
        return ""
    if formula.fix:
        return formula.fix
    steps = {s.line: s for s in formula.steps}
    error = finding["verdict"] in ("typo", "inconsistent", "dimension")
    parts = []
    for l in lines:
        step = steps.get(l["index"]) if not l["final"] else None
        text = l["explanation"].rstrip(".")
        if l["verdict"] == "correct":
            continue
        if l["verdict"] in ("convention", "unverifiable") and error:
            continue                  # the errors are the fix; the rest is in the explanation
        reading = re.search(r"; but it holds only with (.*?) read as (.*?), against", text)
        if reading:
            parts.append(f"line {l['index']}: {reading.group(2)} in place of {reading.group(1)}")
        elif "; but " in text and l["verdict"] in ("typo", "inconsistent") and not (l["final"] and finding["entries"]):
            parts.append(f"line {l['index']}: " + _short(text.split("; but ", 1)[1]))
        elif step is not None and step.fix is not None:
            parts.append(f"line {l['index']}: {step.fix_label}")
        elif l["final"] and finding["entries"] and l["verdict"] in ("typo", "inconsistent"):
            entries = finding["entries"]
            if len(entries) <= 2 and all(len(e["derived"]) <= _FIX_ENTRY_MAX for e in entries):
                parts.append(f"line {l['index']}: " + "; ".join(
                    f"[{e['index'][0]},{e['index'][1]}] → {e['derived']}" for e in entries))
            else:
                shown = ", ".join(f"[{e['index'][0]},{e['index'][1]}]" for e in entries[:6])
                parts.append(f"line {l['index']}: entries {shown}{' …' if len(entries) > 6 else ''} "
                             "as derived (listed in the finding)")
        elif l["verdict"] == "convention":
            match = re.search(r"\(convention: (.*?)\), not the stated", text)
            parts.append(f"line {l['index']}: right only under another convention ("
                         f"{match.group(1) if match else 'see the explanation'})")
        else:
            parts.append(f"line {l['index']}: {_short(re.sub(r'^As printed, ', '', text))}")
    return "; ".join(parts)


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


_PRINTED_TEXT_MAX = 300


def _printed_text(formula: HandFormula, printed: sp.Matrix | None) -> str:
    """The final line as printed, in one line of text."""
    if formula.printed_text:
        return formula.printed_text
    text = str(printed.tolist() if printed.shape[1] > 1 else list(printed)) if printed is not None else ""
    if printed is None or len(text) > _PRINTED_TEXT_MAX:
        shape = f" ({_shape(printed.shape)})" if printed is not None else ""
        return f"{formula.notes_name}{shape}, as printed (entries: see `entries` and AUDIT.md)"
    return text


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
