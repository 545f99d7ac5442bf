"""The audit of the notes' §6 (line reprojection error): every verdict pinned, with why.

Run: pytest py_tests/test_audit_line.py
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import sympy as sp

from derive import audit, lie
from derive.notes import Part, TranscriptionError, all_formulas, families
from derive.notes import line as notes

# (id, verdict, why — checkable by hand against the notes)
EXPECTED = [
    ("line.eq127", "correct", "L = [m; d], the order every line kernel reads"),
    ("line.eq128", "dimension", "top-right block tᵀR_cw is 1×3 where [t]×R_cw (3×3) belongs; R, 0, R right"),
    ("line.eq129", "correct", "K_L·m_c with K_L = [[f_y,0,0],[0,f_x,0],[−f_y c_x, −f_x c_y, f_x f_y]]"),
    ("line.eq130", "correct", "det(K)·K⁻ᵀ for K = [[f_x,0,c_x],[0,f_y,c_y],[0,0,1]] (the text's K is garbled)"),
    ("line.eq131", "correct", "[x_sᵀl, x_eᵀl]/√(l_1² + l_2²), x homogeneous"),
    ("line.eq133", "correct", "[m_w | d_w] = U·[[w_1,0],[0,w_2],[0,0]] for the unit-norm representative"),
    ("line.eq134", "typo", "W's last form [[|m|,|d|],[−|d|,|m|]]/… is Wᵀ: entries [3,4], [4,3] have the wrong sign"),
    ("line.eq135", "dimension", "[w_1u_1ᵀ w_2u_2ᵀ] is a 1×6 row; L_w is a 6-vector (values right)"),
    ("line.eq143", "correct", "J = [J_θ, J_ξ] is ∂e/∂[δ_θ, δ_ξ] with both updated together"),
    ("line.eq144", "dimension", "the chain is right, but eqs 147/148/149 state 3×3, 2×4, 6×1 for 6×6, 6×4, 6×6"),
    ("line.eq145", "typo", "∂/∂l_1 needs l_1·x_sᵀl/(l_1² + l_2²), printed over √(l_1² + l_2²): 4 entries"),
    ("line.eq146", "dimension", "printed 3×4 with f_y, f_x, 1 in column 0; [K_L, 0] is 3×6"),
    ("line.eq147", "dimension", "stated 3×3 with undefined x_c, y_c; ∂L_c/∂L_w is the 6×6 line transform"),
    ("line.eq148", "dimension", "2×3 times 4×4 cannot be formed; stated 2×4, ∂L_w/∂δ_θ is 6×4"),
    ("line.eq149", "dimension", "stated 6×1, printed 6×3 in sin θ, cos θ; ∂L_c/∂δξ is 6×6"),
]


@pytest.fixture(scope="module")
def points():
    """The points run_audit uses for this family (one stream per family)."""
    return notes.CONTEXT.sample(np.random.default_rng(audit.SEED), audit.SAMPLES)


@pytest.fixture(scope="module")
def audited(points):
    return {f.id: audit.audit_formula(f, notes.CONTEXT, points) for f in notes.FORMULAS}


@pytest.fixture(scope="module")
def findings(audited):
    return {fid: finding for fid, (finding, _) in audited.items()}


def _formula(equation: str):
    return next(f for f in notes.FORMULAS if f.equation == equation)


def _indices(finding) -> list[list[int]]:
    return [e["index"] for e in finding["entries"]]


# --- every §6 verdict -------------------------------------------------------------------
@pytest.mark.parametrize("fid, verdict, why", EXPECTED, ids=[e[0] for e in EXPECTED])
def test_verdict(findings, fid, verdict, why):
    assert findings[fid]["verdict"] == verdict, f"{fid} should be {verdict}: {why}"


def test_every_formula_is_pinned(findings):
    assert sorted(findings) == sorted(e[0] for e in EXPECTED)
    assert [f.id for f in all_formulas() if f.family == "line"] == [e[0] for e in EXPECTED]
    assert "line" in families()


def test_non_correct_findings_carry_both_kinds_of_evidence(findings):
    for f in findings.values():
        ev = f["evidence"]
        if f["verdict"] == "correct":
            assert f["entries"] == [] and ev["symbolic_zero"] is True and ev["max_abs_diff"] == 0, f["id"]
            continue
        assert ev["max_abs_diff"] is not None and ev["symbolic_zero"] is not None, f["id"]
        if f["verdict"] == "typo":
            assert ev["symbolic_zero"] is False and ev["max_abs_diff"] > 0 and f["entries"], f["id"]


# --- the wrong entries, notes vs derived ----------------------------------------------
def test_eq134_lists_the_two_swapped_signs(findings):
    f = findings["line.eq134"]
    assert _indices(f) == [[3, 4], [4, 3]]
    assert f["entries"][0]["derived"].startswith("-") and not f["entries"][0]["notes"].startswith("-")
    assert "first form" in f["explanation"] and "equals it" in f["explanation"]


def test_eq134_last_form_is_the_transpose(points):
    # The remark "the last form is Wᵀ": printed W + derived W is diagonal-only (Wᵀ + W = 2w_1·I).
    printed = notes._eq134_W_last()
    derived = notes._orthonormal_from_plucker()[3:5, 3:5]
    assert all(audit.symbolic_zero(e) for e in printed - derived.T)


def test_eq145_lists_the_four_lx_terms(findings):
    f = findings["line.eq145"]
    assert _indices(f) == [[0, 0], [0, 1], [1, 0], [1, 1]]     # the "1" column is right
    assert all("x_s·l" in e["notes"] or "x_e·l" in e["notes"] for e in f["entries"])
    assert all("(3/2)" in e["derived"] for e in f["entries"])


def test_eq145_would_be_right_with_the_distance(points):
    # The remark: with x_sᵀl read as d_s = x_sᵀl/√(l1² + l2²) every entry is right.
    n = sp.sqrt(notes.l[0] ** 2 + notes.l[1] ** 2)
    as_distance = notes._eq145().xreplace({notes.xs_l: notes.X_s.dot(notes.l) / n,
                                           notes.xe_l: notes.X_e.dot(notes.l) / n})
    assert all(audit.symbolic_zero(e) for e in as_distance - notes._de_dl())


def test_eq146_names_column_0_and_the_missing_entries(findings):
    f = findings["line.eq146"]
    assert _indices(f) == [[1, 0], [1, 1], [2, 0], [2, 1], [2, 2]]
    assert [e["derived"] for e in f["entries"]] == ["0", "f_x", "-c_x*f_y", "-c_y*f_x", "f_x*f_y"]
    assert "3×4, the derived 3×6" in f["explanation"]


def test_eq146_correct_factor_is_K_L_and_zeros():
    assert notes._dl_dLc() == notes._line_intrinsics().row_join(sp.zeros(3, 3))


def test_eq147_is_compared_with_the_top_left_block(findings):
    f = findings["line.eq147"]
    assert len(f["entries"]) == 9 and "R^{3×3}" in f["explanation"] and "6×6" in f["explanation"]
    assert "x_c is read as t0" in f["explanation"]


def test_eq148_first_factor_drops_w(findings):
    f = findings["line.eq148"]
    assert _indices(f) == [[0, 0], [1, 1]]
    assert [e["derived"] for e in f["entries"]] == ["w_1", "w_2"]
    text = f["explanation"]
    assert "cannot be formed" in text and "R^{2×4}" in text and "6×4" in text and "4×4" in text


def test_eq148_derived_factor_closed_form():
    # The remark's closed form of ∂L_w/∂δ_θ (6×4), and that it is the chain of the two parts.
    u1, u2, u3, w1, w2 = notes.u1, notes.u2, notes.u3, notes.w_1, notes.w_2
    z = sp.zeros(3, 1)
    closed = sp.Matrix.vstack(sp.Matrix.hstack(z, -w1 * u3, w1 * u2, -w2 * u1),
                              sp.Matrix.hstack(w2 * u3, z, -w2 * u1, w1 * u2))
    J = notes._orthonormal_J_line()
    assert (J - closed).expand() == sp.zeros(6, 4)
    assert (notes._dLw_dUW() * notes._dUW_ddelta() - J).expand() == sp.zeros(6, 4)


def test_eq149_lists_the_rotation_columns(findings):
    f = findings["line.eq149"]
    assert f["evidence"]["symbolic_zero"] is False
    assert all(0 <= e["index"][1] < 3 for e in f["entries"]) and len(f["entries"]) >= 12
    assert "R^{6×1}" in f["explanation"] and "6×3" in f["explanation"]


def test_eq149_derived_factor_closed_form():
    # The remark: for T ← Exp(δξ)·T, ∂L_c/∂δξ = [[−[m_c]×, −[d_c]×], [−[d_c]×, 0]].
    m_c, d_c = notes.m_c, notes.d_c
    closed = sp.Matrix.vstack(sp.Matrix.hstack(-lie.hat(m_c), -lie.hat(d_c)),
                              sp.Matrix.hstack(-lie.hat(d_c), sp.zeros(3, 3)))
    bindings = notes._level_bindings()
    resolve = lambda M: M.xreplace(bindings).xreplace(bindings).expand()   # noqa: E731
    assert resolve(notes._transform_J_pose("Left") - closed) == sp.zeros(6, 6)


def test_eq128_other_blocks_are_right(findings):
    f = findings["line.eq128"]
    text = f["explanation"]
    assert "printed 1×3 where the derived one is 3×3" in text
    assert text.count("equals the derived one") == 3
    assert f["evidence"]["symbolic_zero"] is True


def test_eq128_with_the_hat_would_be_right():
    # The remark: read tᵀ as t^∧ = [t]× and the printed matrix is ∂L_c/∂L_w.
    hat = sp.Matrix.vstack(sp.Matrix.hstack(notes.R, lie.hat(notes.t) * notes.R),
                           sp.Matrix.hstack(sp.zeros(3, 3), notes.R))
    assert (hat - notes._transform_J_L()).expand() == sp.zeros(6, 6)


def test_eq144_chain_is_right_and_the_sizes_are_not(findings):
    f = findings["line.eq144"]
    text = f["explanation"]
    for problem in ("∂L_c/∂L_w (eq 147) is stated R^{3×3} but is 6×6",
                    "∂L_w/∂δ_θ (eq 148) is stated R^{2×4} but is 6×4",
                    "∂L_c/∂δ_ξ (eq 149) is stated R^{6×1} but is 6×6"):
        assert problem in text
    assert "eq 145" not in text.split(".")[0] and "eq 146" not in text.split(".")[0]
    assert "The values are right" in text and "Se3Left" in text
    assert "cannot be formed" in text                     # with the printed factors


def test_eq135_values_right_but_a_row(findings):
    f = findings["line.eq135"]
    assert "1×6" in f["explanation"] and "values are right" in f["explanation"]


# --- the engine catches what it should ------------------------------------------------
def _flip(matrix_builder, i, j):
    def builder():
        M = sp.Matrix(matrix_builder())
        M[i, j] = -M[i, j]
        return M
    return builder


@pytest.mark.parametrize("equation, index", [("130", (2, 1)), ("133", (1, 1)), ("131", (0, 0)),
                                             ("145", (0, 2))])
def test_a_broken_transcription_is_caught(points, equation, index):
    formula = _formula(equation)
    broken = dataclasses.replace(formula, notes=_flip(formula.notes, *index))
    finding, _ = audit.audit_formula(broken, notes.CONTEXT, points)
    assert finding["verdict"] == "typo"
    wrong = [e["index"] for e in finding["entries"]]
    assert list(index) in wrong and (equation == "145" or wrong == [list(index)])
    assert finding["evidence"]["symbolic_zero"] is False


def test_a_broken_block_is_caught(points):
    formula = _formula("128")
    parts = tuple(dataclasses.replace(p, printed=(lambda: -notes.R)) if "bottom-right" in p.name else p
                  for p in formula.parts)
    finding, _ = audit.audit_formula(dataclasses.replace(formula, parts=parts), notes.CONTEXT, points)
    assert finding["verdict"] == "dimension" and len(finding["entries"]) == 9
    assert finding["evidence"]["symbolic_zero"] is False


def test_an_undefined_symbol_is_unverifiable(points):
    # Without reading x_c, y_c, eq 147 contains symbols the notes never define.
    formula = _formula("147")
    # declared as printed-but-undefined; undeclared, it is a transcription error
    formula = dataclasses.replace(formula, interpretations=(),
                                  undefined=tuple(i.printed for i in formula.interpretations))
    finding, _ = audit.audit_formula(formula, notes.CONTEXT, points)
    assert finding["verdict"] == "unverifiable" and "x_c" in finding["explanation"]


def test_an_unformable_print_needs_parts(points):
    formula = dataclasses.replace(_formula("148"), parts=())
    with pytest.raises(TranscriptionError, match=r"line\.eq148: the printed expression cannot be formed"):
        audit.audit_formula(formula, notes.CONTEXT, points)


# --- the symbolic check with square roots ------------------------------------------------
def test_symbolic_zero_decides_square_roots():
    x, y, z = sp.symbols("x y z", real=True)
    n = sp.sqrt(x**2 + y**2)
    assert audit.symbolic_zero(x / n - x * n / (x**2 + y**2)) is True
    assert audit.symbolic_zero(1 / (x**2 * n + y**2 * n) - n**-3) is True
    assert audit.symbolic_zero(x / n - x / (x**2 + y**2)) is False
    assert audit.symbolic_zero(2 * n / sp.sqrt(x**2 + y**2 + z**2)) is False
    # Dependent radicands (√(2(x²+1))·√2 = 2√(x²+1)): zero is proved, non-zero is not claimed.
    m = sp.sqrt(x**2 + 1)
    assert audit.symbolic_zero(sp.sqrt(2 * x**2 + 2) * sp.sqrt(2) - 2 * m) is True
    assert audit._independent_modulo_squares([x**2 + 1, 4 * x**2 + 4]) is False
    assert audit._independent_modulo_squares([x**2 + 1, 2 * x**2 + 2]) is True


# --- the sample points are valid --------------------------------------------------------
def test_samples_are_consistent_lines_in_front_of_the_camera(points):
    v = {s: np.asarray(a) for s, a in points.items()}
    col = lambda syms: np.stack([v[s] for s in syms], axis=1)   # noqa: E731
    m_w, d_w, m_c, d_c, l = (col(notes.m_w), col(notes.d_w), col(notes.m_c), col(notes.d_c),
                             col(notes.l))
    U = np.stack([col(notes.U[:, j]) for j in range(3)], axis=2)
    R = np.stack([col(notes.R[:, j]) for j in range(3)], axis=2)
    t = col(notes.t)
    assert np.allclose(np.sum(m_w * d_w, axis=1), 0) and np.allclose(np.sum(m_c * d_c, axis=1), 0)
    assert np.allclose(np.sum(m_w**2 + d_w**2, axis=1), 1)
    assert np.allclose(U @ np.transpose(U, (0, 2, 1)), np.eye(3)) and np.allclose(np.linalg.det(U), 1)
    assert np.allclose(np.linalg.det(R), 1)
    assert np.allclose(v[notes.w_1] ** 2 + v[notes.w_2] ** 2, 1) and np.all(v[notes.w_1] > 0)
    assert np.allclose(U[:, :, 0] * v[notes.w_1][:, None], m_w)
    # The transform and the projection hold although the sampler uses neither formula.
    Rd = np.einsum("nij,nj->ni", R, d_w)
    assert np.allclose(d_c, Rd) and np.allclose(m_c, np.einsum("nij,nj->ni", R, m_w) + np.cross(t, Rd))
    fx, fy, cx, cy = (v[s] for s in (notes.f_x, notes.f_y, notes.c_x, notes.c_y))
    assert np.allclose(l[:, 0], fy * m_c[:, 0]) and np.all(np.abs(fx - fy) > 1e-6)
    assert np.all(l[:, 0] ** 2 + l[:, 1] ** 2 > 0)
    # The observed end points lie within a few pixels of the projected line.
    for x, y in ((notes.x_s, notes.y_s), (notes.x_e, notes.y_e)):
        distance = (v[x] * l[:, 0] + v[y] * l[:, 1] + l[:, 2]) / np.hypot(l[:, 0], l[:, 1])
        assert np.all(np.abs(distance) < 15)


def test_part_is_exported():
    assert Part.__name__ == "Part" and "Part" in __import__("derive.notes", fromlist=["x"]).__all__
