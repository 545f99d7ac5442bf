"""The audit of the notes' §4 (photometric error) and §8.2–8.3 (intrinsics, inverse depth):
every verdict pinned, with why, the misprinted entries listed by index.

Only this family is audited here (as run_audit does it: the family's own random stream
from audit.SEED), so the module stays fast. Run: pytest py_tests/test_audit_photometric.py
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import sympy as sp

from derive import audit, lie
from derive.notes import all_formulas, families
from derive.notes import photometric as notes

# (id, verdict, why — checkable by hand against the notes)
EXPECTED = [
    ("photometric.eq79", "correct", "I1(p1) does not depend on T: ∂e/∂T = ∂(−I2(π(X')))/∂T"),
    ("photometric.eq80", "convention", "the chain starts with +∂I/∂p2, eq 79 has −I2: ∇I·∂p2/∂ξ = −∂e/∂ξ"),
    ("photometric.eq81", "correct", "∂I2/∂p2 is the image gradient [∇I_u, ∇I_v]"),
    ("photometric.eq82", "correct", "∂(K̃p̃)/∂p̃ = K̃ = [[f, 0, c_x], [0, f, c_y]]"),
    ("photometric.eq83", "correct", "∂(X'/Z')/∂Z' = −X'/Z'², the constant 1 and W give zero row/column"),
    ("photometric.eq92", "correct", "X' ← Exp(δξ)X' gives [−[X']× I; 0 0], every printed line agrees"),
    ("photometric.eq94", "correct", "[ξ]×ᵏ = [[w]×ᵏ, [w]×ᵏ⁻¹v; 0, 0]: the 1/3! block is [w]×²v, as printed"),
    ("photometric.eq96", "typo", "f(1+X'²)/Z'² and −f(1+Y'²)/Z'² need Z'² for the 1 (eq 60's misprint)"),
    ("photometric.eq188", "inconsistent", "the chain misses π_k's direct dependence on c, as eq 190's text says"),
    ("photometric.eq190", "correct", "π_h then K̃ is linear on [ũ, ṽ, 1]: (Z/Z')K̃RK⁻¹p1 + K̃t/Z'"),
    ("photometric.eq191", "typo", "row 2's '+1' belongs under ∂/∂c_y, not ∂/∂c_x"),
    ("photometric.eq193", "correct", "(Z/Z')·R·K⁻¹p1 + t/Z' = X'/Z'; the garbled K⁻¹ line is not compared"),
    ("photometric.eq194", "typo", "dividing by Z/Z' turns t/Z' into t/Z = ρt, not t/Z'"),
    ("photometric.eq195", "correct", "∂(A/C)/∂f_x = (r31ũ2 − r11)(u1 − c_x)/f_x²/C with 1/C = Z/Z'"),
    ("photometric.eq196", "typo", "[0,3] has a spurious '+1', [1,3] copies ũ_2, r_12 for ṽ_2, r_22"),
    ("photometric.eq197", "convention", "the chain starts with +∂I/∂p2: ∇I·∂p2/∂ρ = −∂e/∂ρ"),
    ("photometric.eq198", "correct", "eq 83 with ρ' = 1/Z'"),
    ("photometric.eq199", "correct", "X' = R·K⁻¹[u1, v1, 1]/ρ + t, reading K⁻¹X̃ as K⁻¹ of the host pixel"),
    ("photometric.eq200", "correct", "∂(R·K⁻¹p̃1/ρ + t)/∂ρ = −R·K⁻¹p̃1/ρ² = −(X' − t)/ρ"),
    ("photometric.eq201", "correct", "f_x(ρ'(X'−t_x)·… ) collapses to −ρ⁻¹ρ'f_x(ũ2t_z − t_x)"),
]

TYPO_ENTRIES = {
    "photometric.eq96": [[0, 0], [0, 1]],
    "photometric.eq191": [[1, 2], [1, 3]],
    "photometric.eq194": [[0, 0], [1, 0]],
    "photometric.eq196": [[0, 3], [1, 3]],
}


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


def _entry(finding, index):
    return next(e for e in finding["entries"] if e["index"] == index)


# --- every verdict -----------------------------------------------------------------------
@pytest.mark.parametrize("fid, verdict, why", EXPECTED, ids=[e[0] for e in EXPECTED])
def test_verdict(findings, fid, verdict, why):
    assert findings[fid]["verdict"] == verdict, f"{fid} should be {verdict}: {why}"


def test_every_formula_is_pinned_in_the_notes_order():
    assert [f.id for f in all_formulas() if f.family == "photometric"] == [e[0] for e in EXPECTED]
    assert "photometric" in families()


def test_correct_findings_list_no_entries(findings):
    for fid, verdict, _ in EXPECTED:
        if verdict == "correct":
            assert findings[fid]["entries"] == [] and findings[fid]["evidence"]["symbolic_zero"] is True


# --- the misprinted entries, and only those ----------------------------------------------
@pytest.mark.parametrize("fid", sorted(TYPO_ENTRIES))
def test_typo_lists_exactly_the_wrong_entries(findings, fid):
    f = findings[fid]
    assert _indices(f) == TYPO_ENTRIES[fid]
    assert f["evidence"]["symbolic_zero"] is False and f["evidence"]["max_abs_diff"] > 0


def test_eq191_plus_one_is_in_the_wrong_column(findings):
    f = findings["photometric.eq191"]
    # [1,2] carries a +1 it should not have, [1,3] lacks one: both off by exactly 1.
    assert _entry(f, [1, 2])["notes"].endswith("+ 1") and _entry(f, [1, 2])["max_abs_diff"] == 1.0
    assert "+ 1" not in _entry(f, [1, 3])["notes"] and _entry(f, [1, 3])["max_abs_diff"] == 1.0
    assert "Eq 196's second line" in f["explanation"]


def test_eq196_entries(findings):
    f = findings["photometric.eq196"]
    assert _entry(f, [0, 3])["max_abs_diff"] == 1.0            # a spurious +1, nothing else
    e13 = _entry(f, [1, 3])
    assert "ũ_2" in e13["notes"] and "r_12" in e13["notes"]     # printed: the u row's terms
    assert "ṽ_2" in e13["derived"] and "r_22" in e13["derived"]  # derived: the v row's
    assert "line 2, in the partials of ũ_2, ṽ_2 (eq 192) equals it" in f["explanation"]


def test_eq194_has_t_over_z_prime_where_rho_t_belongs(findings):
    f = findings["photometric.eq194"]
    for index in ([0, 0], [1, 0]):
        e = _entry(f, index)
        assert "/Z'" in e["notes"] and "ρ" in e["derived"] and "Z'" not in e["derived"]


def test_eq96_is_the_gradient_times_eq60s_matrix(findings):
    f = findings["photometric.eq96"]
    assert "sign" in f["explanation"] and "line 2, the product of eqs 81, 82, 83 and 92 equals it" in f["explanation"]
    assert "(X'**2 + 1)" in _entry(f, [0, 1])["notes"] and "Z'**2" in _entry(f, [0, 1])["derived"]


def test_eq188_misses_exactly_the_direct_term(findings, points):
    """Under the sign reading, notes − derived = −∇I·∂π_k/∂c|_p̃ = −∇I·[[ũ2, 0, 1, 0], [0, ṽ2, 0, 1]]."""
    f = findings["photometric.eq188"]
    assert _indices(f) == [[0, 0], [0, 1], [0, 2], [0, 3]] and "eq 191" in f["explanation"]
    formula = _formula("188")
    sign = formula.alternatives[0]
    c = audit.compare(formula, sign, sp.Matrix(formula.notes()), notes.CONTEXT, points)
    direct = sp.Matrix([[notes.g_u * notes.u_2t, notes.g_v * notes.v_2t, notes.g_u, notes.g_v]])
    bindings = audit._bindings(notes.CONTEXT, formula, sign)
    direct, unbound = audit._resolve(direct, bindings, points)
    assert not unbound
    difference = c.resolve()                    # notes − derived, in the sampled variables
    for e, d in zip(c.entries, direct):
        assert audit.symbolic_zero(difference[e.index] + d) is True, e.index


@pytest.mark.parametrize("fid", ["photometric.eq80", "photometric.eq197"])
def test_sign_only_conventions(findings, fid):
    f = findings[fid]
    assert "every entry has the opposite sign" in f["explanation"]
    assert f["evidence"]["symbolic_zero"] is False


def test_eq80_and_eq188_check_the_stated_factor_shapes(points):
    # A wrong stated factor shape is a dimension finding.
    formula = _formula("188")
    factors = (formula.factors[0], formula.factors[1], formula.factors[2],
               dataclasses.replace(formula.factors[3], stated_shape=(4, 3)))
    finding, _ = audit.audit_formula(dataclasses.replace(formula, factors=factors), notes.CONTEXT, points)
    assert finding["verdict"] == "dimension" and "∂X'/∂c is stated R^{4×3} but is 4×4" in finding["explanation"]


# --- transcription notes ------------------------------------------------------------------
def test_eq193_says_the_k_inverse_line_is_garbled(findings):
    text = findings["photometric.eq193"]["explanation"]
    assert "garbled" in text and "3×2" in text and "not compared" in text
    assert "line 6, (Z/Z')·R·[f_x⁻¹(u_1 − c_x); f_y⁻¹(v_1 − c_y); 1] + t/Z' equals it" in text


@pytest.mark.parametrize("fid", ["photometric.eq199", "photometric.eq200"])
def test_x_tilde_in_k_inverse_is_read_as_the_host_pixel(findings, fid):
    assert "X̃_0 is read as u_1" in findings[fid]["explanation"]


def test_eq92_and_eq94_every_line_agrees(findings):
    for fid in ("photometric.eq92", "photometric.eq94"):
        text = findings[fid]["explanation"]
        assert "differs" not in text and text.count("equals it") >= 1


# --- the engine catches what it should ------------------------------------------------------
def _replace_entry(formula, index, value=None):
    def builder():
        M = sp.Matrix(formula.notes())
        M[index] = -M[index] if value is None else value(M[index])
        return M
    return dataclasses.replace(formula, notes=builder)


@pytest.mark.parametrize("equation, index", [("195", (1, 2)), ("198", (1, 2)), ("201", (1, 0)),
                                             ("83", (0, 2)), ("200", (2, 0))])
def test_a_broken_transcription_is_caught(points, equation, index):
    finding, _ = audit.audit_formula(_replace_entry(_formula(equation), index), notes.CONTEXT, points)
    assert finding["verdict"] == "typo"
    assert _indices(finding) == [list(index)]
    assert finding["evidence"]["symbolic_zero"] is False


def test_a_dropped_factor_is_caught(points):
    # Eq 195 [0,0] without its f_x⁻² (a plausible slip): caught, alone.
    broken = _replace_entry(_formula("195"), (0, 0), lambda e: e * notes.f_x**2)
    finding, _ = audit.audit_formula(broken, notes.CONTEXT, points)
    assert finding["verdict"] == "typo" and _indices(finding) == [[0, 0]]


def test_correcting_one_misprint_leaves_only_the_other(points):
    # Eq 196 with [1,3] as it should read: only [0,3] is left, the right entries stay unflagged.
    k = notes.Z / notes.Zp
    fixed = _replace_entry(_formula("196"), (1, 3),
                           lambda _: k * (notes.r[2, 1] * notes.v_2t - notes.r[1, 1]) + 1)
    finding, _ = audit.audit_formula(fixed, notes.CONTEXT, points)
    assert finding["verdict"] == "typo" and _indices(finding) == [[0, 3]]


def test_a_wrong_series_block_is_caught(points):
    # Eq 94's 1/3! term with [w]×³v in its top-right block instead of [w]×²v.
    formula = _formula("94")
    W = lie.hat(notes.w)
    wrong = (W * W * W * notes.v) / 6

    def builder():
        M = sp.Matrix(formula.notes())
        M[12:15, 3] = wrong
        return M
    finding, _ = audit.audit_formula(dataclasses.replace(formula, notes=builder), notes.CONTEXT, points)
    assert finding["verdict"] == "typo" and _indices(finding) == [[12, 3], [13, 3], [14, 3]]


def test_an_unread_symbol_is_unverifiable(points):
    # Without reading X̃ inside K⁻¹X̃ as the host pixel, eq 199 has symbols with no meaning.
    formula = _formula("199")
    # declared as printed-but-undefined; undeclared, it is a transcription error
    formula = dataclasses.replace(formula, interpretations=(),
                                  undefined=tuple(i.printed for i in formula.interpretations))
    finding, _ = audit.audit_formula(formula, notes.CONTEXT, points)
    assert finding["verdict"] == "unverifiable" and "X̃_0" in finding["explanation"]


# --- valid points ----------------------------------------------------------------------------
def test_sample_points_are_valid(points):
    n = audit.SAMPLES
    R = np.stack([[points[notes.r[i, j]] for j in range(3)] for i in range(3)]).transpose(2, 0, 1)
    assert np.allclose(np.einsum("nji,njk->nik", R, R), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)
    assert np.all(points[notes.rho] > 0) and np.all(points[notes.Zp] > 0)
    assert np.all(np.abs(points[notes.f_x] - points[notes.f_y]) > 0)
    assert all(len(v) == n for v in points.values())
