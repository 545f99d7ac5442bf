"""The audit of the notes' §8.1 (Jacobian of a unit quaternion): every verdict pinned,
with why, and the factor 2 between ∂X̃'/∂v and the rotation-vector Jacobians.

Only this family is audited here (its own random stream from audit.SEED, as run_audit
does). Run: pytest py_tests/test_audit_quaternion.py
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import sympy as sp

from derive import audit, lie
from derive.notes import all_formulas, families
from derive.notes import quaternion as notes

# (id, verdict, why — checkable by hand against the notes)
EXPECTED = [
    ("quaternion.eq183", "correct", "q⊗X⊗q* = (w² − vᵀv)X + 2(vᵀX)v + 2w(v × X); every printed line agrees"),
    ("quaternion.eq184", "correct", "differentiating eq 183: ∂/∂w = 2(wX + v × X), ∂/∂v = 2(vᵀX I + vXᵀ − Xvᵀ − w[X]×)"),
    ("quaternion.eq186", "correct", "at q1 = [1, 0, 0, 0] eq 184's ∂/∂v is −2[X]×"),
    ("quaternion.eq187", "convention", "−2[X]× only at q = q1: the box drops eq 186's condition"),
]


@pytest.fixture(scope="module")
def points():
    return notes.CONTEXT.sample(np.random.default_rng(audit.SEED), audit.SAMPLES)


@pytest.fixture(scope="module")
def findings(points):
    return {f.id: audit.audit_formula(f, notes.CONTEXT, points)[0] for f in notes.FORMULAS}


def _formula(equation: str):
    return next(f for f in notes.FORMULAS if f.equation == equation)


def _indices(finding) -> list[list[int]]:
    return [e["index"] for e in finding["entries"]]


@pytest.mark.parametrize("fid, verdict, why", EXPECTED, ids=[e[0] for e in EXPECTED])
def test_verdict(findings, fid, verdict, why):
    assert findings[fid]["verdict"] == verdict, f"{fid} should be {verdict}: {why}"


def test_every_formula_is_pinned_in_the_notes_order():
    assert [f.id for f in all_formulas() if f.family == "quaternion"] == [e[0] for e in EXPECTED]
    assert list(families()).index("quaternion") > list(families()).index("photometric")


def test_eq183_every_printed_line_agrees(findings):
    text = findings["quaternion.eq183"]["explanation"]
    assert text.count("equals it") == 5 and "differs" not in text and "Line 6" in text


def test_eq186_names_the_factor_two_against_j_theta(findings):
    text = findings["quaternion.eq186"]["explanation"]
    assert text.count("would not hold under ∂X̃'/∂δθ") == 2 and "6 of 9 entries differ" in text


def test_eq187_holds_only_at_the_identity(findings):
    f = findings["quaternion.eq187"]
    assert "at q = q1" in f["explanation"] and "drops" in f["explanation"]
    assert len(f["entries"]) == 9                    # at a general q every entry differs
    assert f["evidence"]["symbolic_zero"] is False


def test_j_v_is_twice_j_theta_at_the_identity():
    # The relation the notes rely on (δq = [1, δθ/2]), from the derivation itself.
    at_q1 = notes._IDENTITY
    J_v = notes._output("J_v").xreplace(at_q1)
    for name in ("J_theta_left", "J_theta_right"):
        assert (J_v - 2 * notes._output(name).xreplace(at_q1)).expand() == sp.zeros(3, 3)
    assert (J_v + 2 * lie.hat(notes.X_t)).expand() == sp.zeros(3, 3)


# --- the engine catches what it should ------------------------------------------------------
def _flip(formula, index):
    def builder():
        M = sp.Matrix(formula.notes())
        M[index] = -M[index]
        return M
    return dataclasses.replace(formula, notes=builder)


@pytest.mark.parametrize("equation, index", [("183", (1, 0)), ("184", (0, 0)), ("184", (2, 3))])
def test_a_broken_transcription_is_caught(points, equation, index):
    finding, _ = audit.audit_formula(_flip(_formula(equation), index), notes.CONTEXT, points)
    assert finding["verdict"] == "typo" and _indices(finding) == [list(index)]
    assert finding["evidence"]["symbolic_zero"] is False


def test_a_sign_error_in_the_box_is_caught(points):
    # +2[X̃]× matches no reading (J_v at q1 is −2[X̃]×, J_theta −[X̃]×).
    formula = dataclasses.replace(_formula("187"), notes=lambda: 2 * lie.hat(notes.X_t))
    finding, _ = audit.audit_formula(formula, notes.CONTEXT, points)
    assert finding["verdict"] == "typo"


def test_a_missing_factor_two_is_caught(points):
    # −[X̃]× in eq 186 would be J_theta, not the stated ∂X̃'/∂v.
    formula = dataclasses.replace(_formula("186"), notes=lambda: -lie.hat(notes.X_t))
    finding, _ = audit.audit_formula(formula, notes.CONTEXT, points)
    assert finding["verdict"] == "convention" and "rotation-vector perturbation" in finding["explanation"]


def test_sample_quaternions_are_unit(points):
    q = np.stack([points[s] for s in notes.q], axis=1)
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
