"""A verdict per printed line of a formula, and the finding's verdict as the worst of them.

Every printed line (HandFormula.steps and the final line) is compared on its own
(_compare_line: correct under the stated reading, convention under another, else the
formula's on_mismatch; dimension for a line that cannot be formed); a reading against the
notes' nomenclature or a Misprint makes a line that holds typo or inconsistent
(_against_nomenclature, _misprinted). A Step may print one block of the quantity (compared
with that block of each reading, _block), only name something (renames: correct; with
Step.names, judged by identity with what it names, _definition_line) or state only the
factors' shapes (_shapes_line). BADNESS orders the verdicts, best first; worst()
is the finding's verdict over its lines; _fix is the errata's one-line fix.
"""

from __future__ import annotations

import dataclasses
import re

import sympy as sp
from sympy.matrices.exceptions import ShapeError

from ..notes import HandFormula, Reading
from .compare import Comparison, compare
from .describe import _FIX_ENTRY_MAX, _convention_clause, _index, _number, _shape, _short

BADNESS = ("correct", "convention", "unverifiable", "dimension", "inconsistent", "typo")


def worst(verdicts) -> str:
    """The worst of some verdicts (BADNESS); "correct" for none."""
    return max(verdicts, key=BADNESS.index, default="correct")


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
    if decisive is not None and decisive in readings[1:]:  # the stated reading, then the final line's
        readings.remove(decisive)
        readings.insert(1, decisive)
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


def _block(formula: HandFormula, step, decisive: Reading | None):
    """The formula and decisive reading cut to the block a Step prints (Step.rows/cols)."""
    if step.rows is None and step.cols is None:
        return formula, decisive
    rows, cols = slice(*(step.rows or (None,))), slice(*(step.cols or (None,)))

    def cut(reading: Reading) -> Reading:
        return dataclasses.replace(reading, reference=lambda: sp.Matrix(reading.reference())[rows, cols])
    cuts = {id(r): cut(r) for r in formula.readings}
    block = dataclasses.replace(formula, claim=cuts[id(formula.claim)],
                                alternatives=tuple(cuts[id(r)] for r in formula.alternatives))
    return block, (cuts.get(id(decisive)) if decisive is not None else None)


def _block_text(step) -> str:
    """" (rows 3–5 of the quantity)" for a Step that prints a block, else ""."""
    parts = [f"{name} {a}–{b - 1}" if b - a > 1 else f"{name[:-1]} {a}"
             for name, block in (("rows", step.rows), ("columns", step.cols)) if block
             for a, b in (block,)]
    return f" (as {', '.join(parts)} of the whole)" if parts else ""


def _shapes_line(formula: HandFormula, step, decisive: Reading | None) -> dict:
    """The entry of `lines` for a Step that states the shapes of the chain's factors."""
    wrong = [f"{f.name} is stated R^{{{_shape(f.stated_shape)}}} but is {_shape(actual)}"
             for f in formula.factors
             for actual in (tuple(f.reference().shape),) if tuple(f.stated_shape) != actual]
    if formula.stated_shape:
        derived = tuple(sp.Matrix((decisive or formula.claim).reference()).shape)
        if tuple(formula.stated_shape) != derived:
            wrong.append(f"the product is stated R^{{{_shape(formula.stated_shape)}}} but is "
                         f"{_shape(derived)}")
    if wrong:
        return _line(step.line, step.expression, "dimension", None,
                     f"{'; '.join(wrong)[:1].upper()}{'; '.join(wrong)[1:]}.")
    return _line(step.line, step.expression, "correct", None,
                 "The shapes it states are those of the derived factors and their product.")


def _definition_line(formula: HandFormula, step) -> dict:
    """The entry of `lines` for a definition Step (Step.names): judged by identity, exactly."""
    try:
        printed, named = sp.Matrix(step.notes()), sp.Matrix(step.names())
    except ShapeError as exc:
        return _line(step.line, step.expression, "dimension", None,
                     f"Cannot be formed as printed: {str(exc).rstrip('.')}.")
    if printed.shape != named.shape:
        return _line(step.line, step.expression, "dimension", None,
                     f"It defines {step.renames} as {_shape(printed.shape)}, but that is "
                     f"{_shape(named.shape)}.")
    wrong = [(i, j) for i in range(printed.rows) for j in range(printed.cols)
             if sp.simplify(sp.sympify(printed[i, j]) - sp.sympify(named[i, j])) != 0]
    if wrong:
        shown = ", ".join(f"[{i},{j}]" for i, j in wrong[:8]) + (" …" if len(wrong) > 8 else "")
        return _line(step.line, step.expression, formula.on_mismatch, None,
                     f"It defines {step.renames}, but {len(wrong)} of {printed.rows * printed.cols} "
                     f"entries differ from it: {shown}.")
    return _line(step.line, step.expression, "correct", 0.0,
                 f"It defines {step.renames}, and is identical to it, entry by entry "
                 f"({_shape(printed.shape)}).")


def _step_line(formula: HandFormula, step, decisive: Reading | None, context, points) -> dict:
    """The entry of `lines` for one Step."""
    if step.names is not None:
        return _definition_line(formula, step)
    if step.renames:
        return _line(step.line, step.expression, "correct", None,
                     f"It only names {step.renames}: a definition, nothing to compare.")
    if step.factor_shapes:
        return _shapes_line(formula, step, decisive)
    formula, decisive = _block(formula, step, decisive)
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
    sentence = f"As printed, {sentence}{_block_text(step)}"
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


def _reading_status(c: Comparison) -> str:
    """One line per reading tried, for AUDIT.md."""
    if c.unbound:
        return f"{c.reading.label}: undefined symbol(s) {', '.join(c.unbound)}"
    if not c.comparable:
        return f"{c.reading.label}: {_shape(c.derived_shape)}, not comparable"
    if c.matches:
        return f"{c.reading.label}: equal"
    return f"{c.reading.label}: {len(c.wrong)} of {len(c.entries)} entries differ"
