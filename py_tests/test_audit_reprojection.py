"""The audit of the notes' §3 (reprojection error): every verdict pinned, with why.

Run: pytest py_tests/test_audit_reprojection.py
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from derive import audit, lie
from derive.notes import all_formulas, families
from derive.notes import reprojection as notes

ROOT = Path(__file__).resolve().parents[1]

# (id, verdict, why — checkable by hand against the notes)
EXPECTED = [
    ("reprojection.eq46", "correct", "∂(K̃p̃)/∂p̃ = K̃ = [[f, 0, c_x], [0, f, c_y]]"),
    ("reprojection.eq47", "correct", "∂(X'/Z')/∂Z' = −X'/Z'², the constant 1 and W give zero row/column"),
    ("reprojection.eq48", "correct", "∂(R·X + t)/∂t = I, the homogeneous 1 gives a zero row"),
    ("reprojection.eq50", "inconsistent", "R·(X + t) = R·X + R·t, not eq 33's R·X + t"),
    ("reprojection.eq53", "correct", "both BCH lines hold to first order in Δw (J_l·J_l⁻¹ = I)"),
    ("reprojection.eq54", "correct", "−[R·X_t]×·J_l is ∂(Exp(w)X_t)/∂w; the printed '(…X_t − …X_t)' line is 0"),
    ("reprojection.eq57", "correct", "−[R·X_t]× under R ← Exp(Δw)R, with eq 50's X' = R·X_t"),
    ("reprojection.eq59", "convention", "−[X']× is the SE(3)-left block; eq 43's update gives −[R·X]×"),
    ("reprojection.eq60", "typo", "[0,1] f(1+X'²)/Z'² and [1,0] −f(1+y'²)/Z'² should have Z'² for the 1"),
    ("reprojection.eq62", "dimension", "∂X'/∂X = [R; 0] is 4×3, so J_p is 2×3, not 2×4"),
    ("reprojection.eq63", "correct", "∂[R·X + t; 1]/∂X = [R; 0]"),
    ("reprojection.eq64", "dimension", "the product with [R; 0] is 2×3, stated ∈ R^{2×4}"),
    ("reprojection.eq65", "convention", "it is ∂p̂/∂X = −∂e/∂X, the '+ sign' announced after eq 45"),
]

FINDING_KEYS = {"id", "equation", "section", "quantity", "verdict", "entries", "explanation", "evidence"}
ENTRY_KEYS = {"index", "notes", "derived", "max_abs_diff"}
EVIDENCE_KEYS = {"symbolic_zero", "samples", "max_abs_diff"}


def _this_family():
    return audit.merge_audits([audit.audit_family("reprojection")])


@pytest.fixture(scope="module")
def report():
    """A report audited now, of this family only: the pins, and the report's rendering and
    determinism (every family's audit is derived afresh once per session by the full
    generation of test_cli.py, compared there with the committed audit.json)."""
    return _this_family()


@pytest.fixture(scope="module")
def committed():
    """generated/audit.json, every family's findings: what the contract tests check is
    the shipped file (test_cli.py and CI's `check --no-cache` prove it is a fresh audit)."""
    return json.loads((ROOT / "generated" / "audit.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def findings(report):
    """This family's findings."""
    return {f["id"]: f for f in report["findings"] if f["id"].startswith("reprojection.")}


@pytest.fixture(scope="module")
def points():
    return notes.CONTEXT.sample(np.random.default_rng(audit.SEED), audit.SAMPLES)


def _formula(equation: str):
    return next(f for f in notes.FORMULAS if f.equation == equation)


def _indices(finding) -> list[list[int]]:
    return [e["index"] for e in finding["entries"]]


# --- every §3 verdict -------------------------------------------------------------------
@pytest.mark.parametrize("fid, verdict, why", EXPECTED, ids=[e[0] for e in EXPECTED])
def test_verdict(findings, fid, verdict, why):
    assert findings[fid]["verdict"] == verdict, f"{fid} should be {verdict}: {why}"


def test_every_formula_is_pinned(findings):
    assert sorted(findings) == sorted(e[0] for e in EXPECTED)


def test_eq60_lists_exactly_the_two_misprinted_entries(findings):
    f = findings["reprojection.eq60"]
    assert _indices(f) == [[0, 1], [1, 0]]
    assert "y'" in f["entries"][1]["notes"]                 # transcribed as printed
    assert "Z'**2" in f["entries"][0]["derived"]
    assert "SE(3)" in f["explanation"] and "sign" in f["explanation"]
    assert "3×6" in f["explanation"]                        # line 1's ∂p̃/∂p̃ makes it 3×6


def test_eq59_lists_the_rotation_block(findings):
    # Under eq 43's update the rotation block is −[R·X]×: its six off-diagonal entries.
    assert _indices(findings["reprojection.eq59"]) == [[0, 1], [0, 2], [1, 0], [1, 2], [2, 0], [2, 1]]


def test_eq65_is_a_pure_sign_flip(findings):
    f = findings["reprojection.eq65"]
    assert len(f["entries"]) == 6 and "opposite sign" in f["explanation"]


def test_eq50_lists_all_three_rows(findings):
    f = findings["reprojection.eq50"]
    assert _indices(f) == [[0, 0], [1, 0], [2, 0]]
    assert "eq 33" in f["explanation"]


def test_eq54_mentions_the_misplaced_parenthesis(findings):
    assert "identically zero" in findings["reprojection.eq54"]["explanation"]


def test_eq62_names_the_wrong_factor(findings):
    text = findings["reprojection.eq62"]["explanation"]
    assert "∂X'/∂X is stated R^{4×4} but is 4×3" in text


# --- the contract of audit.json -----------------------------------------------------
def test_findings_have_the_contract_fields(committed):
    assert committed["source"] == "Notes on Various Errors and Jacobian Derivations for SLAM"
    assert {f["id"].split(".")[0] for f in committed["findings"]} == set(families())
    for f in committed["findings"]:
        assert set(f) == FINDING_KEYS, f["id"]
        assert f["verdict"] in audit.VERDICTS
        family = f["id"].split(".")[0]
        assert family in families() and f["id"] == f"{family}.eq{f['equation']}"
        assert isinstance(f["explanation"], str) and f["explanation"]
        assert set(f["evidence"]) == EVIDENCE_KEYS
        assert f["evidence"]["samples"] >= 20
        for e in f["entries"]:
            assert set(e) == ENTRY_KEYS
            assert len(e["index"]) == 2 and all(isinstance(i, int) and i >= 0 for i in e["index"])


def test_non_correct_verdicts_carry_both_kinds_of_evidence(committed):
    for f in committed["findings"]:
        ev = f["evidence"]
        if f["verdict"] == "correct":
            # symbolically zero, or a formula declared numeric-only (its explanation says so)
            assert f["entries"] == [], f["id"]
            assert ev["symbolic_zero"] is True or "Numeric evidence only" in f["explanation"], f["id"]
            continue
        if f["verdict"] == "unverifiable" and "are not defined in the notes" in f["explanation"]:
            continue                  # nothing to evaluate: the explanation names what is missing
        assert ev["max_abs_diff"] is not None, f["id"]
        assert ev["symbolic_zero"] is not None or "could not simplify" in f["explanation"], f["id"]
        if f["verdict"] in ("typo", "convention", "inconsistent"):
            assert ev["symbolic_zero"] is False and ev["max_abs_diff"] > 0 and f["entries"], f["id"]


# --- the engine catches what it should ------------------------------------------------
def _flip(matrix_builder, i, j):
    def builder():
        M = sp.Matrix(matrix_builder())
        M[i, j] = -M[i, j]
        return M
    return builder


@pytest.mark.parametrize("equation, index", [("47", (0, 2)), ("63", (1, 2)), ("65", (0, 0))])
def test_a_broken_transcription_is_caught(points, equation, index):
    formula = _formula(equation)
    broken = dataclasses.replace(formula, notes=_flip(formula.notes, *index))
    finding, _ = audit.audit_formula(broken, notes.CONTEXT, points)
    assert finding["verdict"] == "typo"
    assert _indices(finding) == [list(index)]
    assert finding["evidence"]["symbolic_zero"] is False


def test_an_undefined_symbol_is_unverifiable(points):
    # Without reading y' as Y', eq 60 contains a symbol the notes never define.
    formula = _formula("60")
    # declared as printed-but-undefined; undeclared, it is a transcription error
    formula = dataclasses.replace(formula, interpretations=(),
                                  undefined=tuple(i.printed for i in formula.interpretations))
    finding, _ = audit.audit_formula(formula, notes.CONTEXT, points)
    assert finding["verdict"] == "unverifiable" and "y'" in finding["explanation"]


def test_inconclusive_checks_are_never_a_pass():
    # Numerics in the grey zone and no symbolic decision: undecided, neither right nor wrong.
    e = audit.EntryCheck(index=(0, 0), printed=sp.S(1), derived=sp.S(1), difference=sp.S(0),
                         max_abs=1e-7, max_rel=1e-7, max_rel_negated=1.0, finite=True)
    assert e.undecided and not e.wrong
    e.symbolic, e.symbolic_done = None, True
    assert e.undecided
    e.symbolic = False
    assert not e.undecided and e.wrong
    e.symbolic = True
    assert not e.undecided and not e.wrong and not e.conflict


def test_symbolic_zero_decides_so3_identities():
    w = lie.vector_symbols("w", 3)
    identity = lie.so3_left_jacobian(w) * lie.so3_left_jacobian_inverse(w) - sp.eye(3)
    assert all(audit.symbolic_zero(e) is True for e in identity)
    R = lie.so3_exp(w)
    assert all(audit.symbolic_zero(e) is True for e in R * R.T - sp.eye(3))
    assert audit.symbolic_zero((R * R.T)[0, 0] - sp.Rational(1, 2)) is False


def test_symbolic_zero_decides_rational_functions():
    x, y = sp.symbols("x y", real=True)
    assert audit.symbolic_zero((x**2 - y**2) / (x - y) - x - y) is True
    assert audit.symbolic_zero(x / y - 1) is False


# --- output ---------------------------------------------------------------------------
def test_json_is_deterministic(report):
    first = audit.render_json(report)
    assert first.endswith("\n") and json.loads(first)["findings"]
    assert audit.render_json(_this_family()) == first


def test_output_does_not_depend_on_the_hash_seed(report):
    # this family (every family: test_cli.py's full run under seed 0 against the committed
    # files, made under a random seed)
    code = ("from derive import audit; import sys; "
            "r = audit.merge_audits([audit.audit_family('reprojection')]); "
            "sys.stdout.write(audit.render_json(r) + '\\0' + audit.render_markdown(r))")
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                         text=True, check=True).stdout
    assert out == audit.render_json(report) + "\0" + audit.render_markdown(report)


def test_markdown_has_the_table_and_a_section_per_problem(report):
    md = audit.render_markdown(report)
    assert "| id | eq | quantity | verdict | explanation |" in md
    for f in report["findings"]:
        assert f"| {f['id']} |" in md
        heading = f"## {f['id']} —"
        assert (heading in md) == (f["verdict"] != "correct"), f["id"]
    assert "$$" in md and md.endswith("\n") and audit.render_markdown(report) == md


def test_table_lists_every_finding(report):
    table = audit.render_table(report)
    for f in report["findings"]:
        assert f["id"] in table and f["verdict"] in table


def test_registry_lists_the_family():
    assert "reprojection" in families()
    assert [f.id for f in all_formulas() if f.family == "reprojection"] == [e[0] for e in EXPECTED]
