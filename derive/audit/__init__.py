"""Audit the notes' hand formulas (derive/notes/) against the derivation.

For every formula: the shapes (stated, printed, derived, and any chain-rule factors),
then, under each reading of what it claims to equal, an entry-by-entry comparison —
numerically at SAMPLES random valid points, and symbolically (notes − derived reduced
to a canonical form: exact for rational functions and for the SO(3) coefficient
functions, see :func:`symbolic_zero`). A formula whose symbolic check is known to take
minutes declares it (HandFormula.numeric_only, with the reason): it is then judged on
NUMERIC_ONLY_SAMPLES points, and its finding says so. One finding per formula, in the form of
DESIGN.md's audit.json.

The package, in the order a formula passes through it: parameters (samples, seed,
tolerances), symbolic (the exact zero test), numeric (evaluation at points), compare (one
formula against one reading), verdict (one finding per formula, and the precedence of the
verdicts), render (audit.json and AUDIT.md). This module runs a family's formulas through
them and merges the families' shares; its names are the audit's public interface.
"""

from __future__ import annotations

import time
import zlib
from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

from ..notes import HandFormula, NotesContext, families
from ..report import VERDICTS, render_table
from .compare import Comparison, EntryCheck, compare
from .lines import BADNESS, worst
from .parameters import (FALLBACK_SECONDS, MATCH_TOL, MISMATCH_TOL, NUMERIC_ONLY_SAMPLES,
                         SAMPLES, SEED, SOURCE)
from .render import (_finding_section, render_family_markdown, render_json, render_markdown,
                     render_markdown_files)
from .symbolic import symbolic_zero
from .verdict import audit_formula

# Private helpers some tests call directly; their home is the module named.
from .compare import _bindings, _resolve  # noqa: F401
from .symbolic import _independent_modulo_squares, _ring_fraction  # noqa: F401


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
    prose: list = field(default_factory=list)      # the family's PROSE findings (part 0 only)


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
    return audit_module(families()[name], part, parts, samples, seed)


def audit_module(module, part: int = 0, parts: int = 1, samples: int = SAMPLES,
                 seed: int = SEED) -> FamilyAudit:
    """audit_family for a notes module given as such (FAMILY, FORMULAS, CONTEXT, optionally
    PROSE): a project family's derive/notes/ module, or a user family's hand formulas
    (derive/hand.py notes_module)."""
    start = time.perf_counter()
    name = module.FAMILY
    formulas = module.FORMULAS
    formulas = formulas[part * len(formulas) // parts:(part + 1) * len(formulas) // parts]
    points = module.CONTEXT.sample(np.random.default_rng(seed), samples)
    out = FamilyAudit(name)
    if part == 0:
        out.prose = [prose_finding(name, p) for p in getattr(module, "PROSE", ())]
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


def prose_finding(family: str, prose) -> dict:
    """A Prose misstatement as audit.json's `prose` entry (never an equation's finding)."""
    return {"id": f"{family}.prose.{prose.key}", "kind": "prose", "section": prose.section,
            "says": prose.says, "explanation": prose.explanation, "fix": prose.fix}


def merge_audits(parts: Iterable[FamilyAudit]) -> AuditReport:
    """The whole report from the families' shares, in the order given (the notes')."""
    findings, sections, prose = [], {}, []
    for part in parts:
        findings += part.findings
        sections.update(part.sections)
        prose += part.prose
    report = AuditReport(source=SOURCE, findings=findings, prose=prose)
    report.sections = sections
    return report


def run_audit(samples: int = SAMPLES, seed: int = SEED) -> AuditReport:
    return merge_audits(audit_family(name, samples=samples, seed=seed) for name in families())


__all__ = [
    "SOURCE", "VERDICTS", "SAMPLES", "SEED", "NUMERIC_ONLY_SAMPLES", "MATCH_TOL", "MISMATCH_TOL",
    "FALLBACK_SECONDS", "symbolic_zero", "compare", "Comparison", "EntryCheck", "audit_formula",
    "audit_family", "audit_module", "merge_audits", "FamilyAudit", "run_audit", "render_json", "render_markdown",
    "render_table", "render_family_markdown", "render_markdown_files", "AuditReport", "BADNESS", "worst", "prose_finding",
]
