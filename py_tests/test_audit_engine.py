"""The audit engine on inputs made to fail: a transcription that cannot be audited is an
error naming the formula (one line from the CLI, exit 2), never a traceback and never a
finding; checks that cannot decide are reported, never passed.

Run: pytest py_tests/test_audit_engine.py
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import sympy as sp

from derive import audit, cli, lie
from derive.notes import (Factor, HandFormula, Interpretation, Misprint, NotesContext, Part, Reading,
                          Step, TranscriptionError)

x, y = sp.symbols("x y", real=True)
CONTEXT = NotesContext(bindings=lambda: {}, sample=lambda rng, n: {x: rng.uniform(1.0, 2.0, n)})


def _formula(notes, reference, **kw):
    return HandFormula(family="toy", equation="1", section="0", quantity="q", notes_name="q",
                       notes=lambda: sp.Matrix([notes]), claim=Reading("q", lambda: sp.Matrix([reference])),
                       **kw)


def _audit(formula):
    points = CONTEXT.sample(np.random.default_rng(0), audit.SAMPLES)
    return audit.audit_formula(formula, CONTEXT, points)[0]


def test_a_correct_toy_formula_passes():
    assert _audit(_formula(x**2 - 1, (x - 1) * (x + 1)))["verdict"] == "correct"


def test_a_wrong_rational_entry_is_proven_wrong():
    f = _audit(_formula(x**2, (x - 1) * (x + 1)))
    assert f["verdict"] == "typo" and f["evidence"]["symbolic_zero"] is False


def test_an_unknown_symbol_is_a_transcription_error():
    with pytest.raises(TranscriptionError, match=r"toy\.eq1: unknown symbol\(s\) y\b"):
        _audit(_formula(x + y, x))


def test_a_declared_undefined_symbol_makes_it_unverifiable():
    f = _audit(_formula(x + y, x, undefined=(y,)))
    assert f["verdict"] == "unverifiable" and "y" in f["explanation"]


def test_a_printed_matrix_that_cannot_be_formed_is_a_transcription_error():
    bad = dataclasses.replace(_formula(x, x), notes=lambda: sp.Matrix([[x, x]]) * sp.Matrix([[x, x]]))
    with pytest.raises(TranscriptionError, match=r"toy\.eq1: the printed expression cannot be formed"):
        _audit(bad)


def test_a_failing_reference_is_a_transcription_error():
    def broken():
        raise sp.PolynomialError("boom")
    bad = dataclasses.replace(_formula(x, x), claim=Reading("q", broken))
    with pytest.raises(TranscriptionError, match=r"toy\.eq1: the reference of reading 'q' cannot be built: "
                                                 r"PolynomialError: boom"):
        _audit(bad)


@pytest.mark.parametrize("field, value, message", [
    ("on_mismatch", "typos", "on_mismatch must be"),
    ("stated_shape", (3,), "stated_shape must be"),
])
def test_malformed_formula_fields_are_rejected_at_once(field, value, message):
    with pytest.raises(TranscriptionError, match=message):
        _formula(x, x, **{field: value})


def test_undecidable_and_inconclusive_is_unverifiable_not_a_pass():
    # A relative difference of ~5e-8 (between MATCH_TOL and MISMATCH_TOL) in a function the
    # symbolic check cannot decide (atan: only the time-limited simplify applies).
    f = _audit(_formula(sp.atan(x) * (1 + sp.Float(1e-7)), sp.atan(x)))
    assert f["verdict"] == "unverifiable"
    assert "Neither check is conclusive" in f["explanation"]


def test_the_cli_reports_a_transcription_error_in_one_line(monkeypatch, capsys):
    import types
    module = types.SimpleNamespace(FAMILY="toy", FORMULAS=(_formula(x + y, x),), CONTEXT=CONTEXT)
    monkeypatch.setattr(audit, "families", lambda: {"toy": module})
    from derive import pipeline
    monkeypatch.setattr(pipeline, "audited_families", lambda: ["toy"])
    # --fresh: audit now (a bare `audit` prints the committed audit.json); in this process
    assert cli.main(["audit", "--fresh", "-j", "1", "--no-cache", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("slamjac: error: toy.eq1: unknown symbol(s) y")


# --- the zero tests' numerators (built in the ring, no gcds) --------------------------------
z = sp.Symbol("z", real=True)


@pytest.mark.parametrize("expr", [
    x / (x + y) + y / (x + y) - 1,                               # one shared denominator
    1 / (x * (x + 1)) - 1 / x + 1 / (x + 1),                     # partial fractions
    (x**2 - y**2) / (x - y) - x - y,                             # a common factor, never cancelled
    1 / (1 / x + 1 / y) - x * y / (x + y),                       # a nested fraction
    ((x + z) / y) ** 2 - (x**2 + 2 * x * z + z**2) / y**2,       # a power of a fraction
])
def test_identically_zero_rational_functions_are_proven_zero(expr):
    assert audit.symbolic_zero(expr) is True


@pytest.mark.parametrize("expr", [
    x / (x + y) + y / (x + y) - 1 + 1 / (x + y) ** 3,
    1 / (1 / x + 1 / y) - x * y / (x - y),
    (x**2 - y**2) / (x - y) - x + y,
    sp.Rational(1, 10**12) * x / (x + z),                        # tiny, but not zero
])
def test_non_zero_rational_functions_are_proven_non_zero(expr):
    assert audit.symbolic_zero(expr) is False


def test_ring_numerator_agrees_with_together():
    # the numerator over the expression's own denominators is together()'s up to a
    # non-zero polynomial factor: the two vanish together
    from sympy.polys.rings import ring as polynomial_ring
    R, *_ = polynomial_ring([x, y, z], sp.QQ)
    for expr in [1 / (x * (x + 1)) - 1 / x + 1 / (x + 1) + z, x / (y + z) ** 2 - 1 / (y + z)]:
        numerator, denominator = audit._ring_fraction(sp.sympify(expr), R)
        den = R.one
        for factor, power in denominator.items():
            den *= factor**power
        assert sp.cancel(numerator.as_expr() / den.as_expr() - expr) == 0
    assert audit._ring_fraction(sp.sin(x) + 1, R) is None          # not rational: the caller falls back


# --- the audit in parts (parallel jobs) ------------------------------------------------------
def test_a_family_audited_in_parts_merges_to_the_whole():
    whole = audit.audit_family("quaternion")
    parts = [audit.audit_family("quaternion", k, 3) for k in range(3)]
    assert sum(len(p.findings) for p in parts) == len(whole.findings) > 3
    merged, alone = audit.merge_audits(parts), audit.merge_audits([whole])
    assert audit.render_json(merged) == audit.render_json(alone)
    assert audit.render_markdown_files(merged) == audit.render_markdown_files(alone)
    assert merged.sections and set(merged.sections) == set(alone.sections)   # a section to compare


# --- the engine's decisions on SO(3) identities, rational functions and square roots -----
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


def test_part_is_exported():
    assert Part.__name__ == "Part" and "Part" in __import__("derive.notes", fromlist=["x"]).__all__


# --- every printed line has its own verdict (issue 19) -----------------------------------
LINE_KEYS = {"index", "expression", "verdict", "max_abs_diff", "explanation", "final"}


def _lines(notes, reference, steps, **kw):
    return _audit(_formula(notes, reference, steps=steps, **kw))


def test_each_printed_line_has_an_entry_in_print_order():
    # line 1 right, line 2 wrong by (x + 1)² − (x² + 1) = 2x, the final line 3 right
    f = _lines((x + 1)**2, x**2 + 2 * x + 1,
               (Step("line 2, x² + 1", lambda: sp.Matrix([x**2 + 1])),
                Step("line 1, (x + 1)(x + 1)", lambda: sp.Matrix([(x + 1) * (x + 1)]))))
    assert [l["index"] for l in f["lines"]] == [1, 2, 3]
    for line in f["lines"]:
        assert set(line) == LINE_KEYS and line["verdict"] in audit.VERDICTS
        assert isinstance(line["expression"], str) and line["expression"]
        assert isinstance(line["explanation"], str) and line["explanation"].endswith(".")
    assert [l["verdict"] for l in f["lines"]] == ["correct", "typo", "correct"]
    assert [l["final"] for l in f["lines"]] == [False, False, True]
    assert f["lines"][1]["expression"] == "x² + 1" and f["lines"][1]["max_abs_diff"] > 1
    assert f["lines"][0]["max_abs_diff"] == 0
    # the finding: the worst line's verdict, the final line's evidence
    assert f["verdict"] == "typo" and f["final_line_correct"] is True
    assert f["entries"] == [] and f["evidence"]["symbolic_zero"] is True
    assert f["explanation"].startswith("Not every printed line holds: line 2")
    assert "line 2" in f["fix"]


def test_the_worst_line_decides_in_the_documented_order():
    assert audit.BADNESS == ("correct", "convention", "unverifiable", "dimension",
                                     "inconsistent", "typo")
    assert audit.worst(["correct", "dimension", "convention"]) == "dimension"
    assert audit.worst(["unverifiable", "typo"]) == "typo"
    assert audit.worst([]) == "correct"


def test_a_line_that_cannot_be_formed_is_a_finding_about_that_line():
    unformable = Step("line 1, [x, x]·[x, x]", lambda: sp.Matrix([[x, x]]) * sp.Matrix([[x, x]]),
                      garbled="a 1×2 row times a 1×2 row")
    garbled = Step("line 2, [x 1]", None, garbled="the second entry is illegible", garbled_verdict="typo")
    f = _lines(x, x, (unformable, garbled))
    one, two, final = f["lines"]
    assert one["verdict"] == "dimension" and "Cannot be formed as printed" in one["explanation"]
    assert "1×2 row" in one["explanation"]
    assert two["verdict"] == "typo" and "illegible" in two["explanation"]
    assert final["verdict"] == "correct" and f["final_line_correct"]
    assert f["verdict"] == "typo"


def test_a_suggested_fix_of_a_line_is_checked():
    step = Step("line 1 as printed, x − x", lambda: sp.Matrix([x - x]),
                fix_label="x alone", fix=lambda: sp.Matrix([x]))
    line = _lines(x, x, (step,))["lines"][0]
    assert line["verdict"] == "typo" and "identically zero" in line["explanation"]
    assert "with x alone it holds (correct)" in line["explanation"]
    assert line["expression"] == "x − x"


def _stacked(line1, line2_of_final):
    """A formula stacking two printed lines, [line 1; line 2], with line 1 also on its own."""
    f = HandFormula(family="toy", equation="1", section="0", quantity="q", notes_name="q",
                    notes=lambda: sp.Matrix([line1, line2_of_final]),
                    claim=Reading("q", lambda: sp.Matrix([(x + 1)**2, x**2 - 1])), line=2,
                    steps=(Step("line 1, x² + 2x + 1", lambda: sp.Matrix([line1]), rows=(0, 1)),))
    return _audit(f)


def test_a_line_that_prints_a_block_is_compared_with_that_block():
    f = _stacked(x**2 + 2 * x + 1, (x - 1) * (x + 1))
    assert [(l["index"], l["verdict"]) for l in f["lines"]] == [(1, "correct"), (2, "correct")]
    assert "(as row 0 of the whole)" in f["lines"][0]["explanation"]
    # a wrong line 1 is its own finding, [0,0] of its block; with the other row it would be 1×1 vs 2×1
    f = _stacked(x**2 + 1, (x - 1) * (x + 1))
    assert f["lines"][0]["verdict"] == "typo" and "[0,0]" in f["lines"][0]["explanation"]


def test_a_line_that_only_names_is_correct_and_says_so():
    f = _lines(x, x, (Step("line 1, q = x", None, renames="q, the quantity x"),))
    one = f["lines"][0]
    assert one["verdict"] == "correct" and one["max_abs_diff"] is None
    assert one["explanation"] == "It only names q, the quantity x: a definition, nothing to compare."


def test_a_wrong_entry_with_a_root_beside_a_series_coefficient_is_not_a_crash():
    # the exact test of an entry with a series coefficient (lie.py's closed forms) assumed the
    # rest rational; a √ there (a unit quaternion's w = √(1 − vᵀv)) raised from sympy
    f = _audit(_formula(lie.HalfAngleCos(x**2) * sp.sqrt(3 - x), lie.HalfAngleCos(x**2)))
    assert f["verdict"] == "typo" and f["evidence"]["symbolic_zero"] is None and "[0,0]" in f["explanation"]


def test_a_definition_line_is_judged_by_identity_with_what_it_names():
    def defined(printed, named):
        return _lines(x, x, (Step("line 1, q = [x, y]", lambda: sp.Matrix(printed), renames="q, the pair",
                                  names=lambda: sp.Matrix(named)),))["lines"][0]
    one = defined([x, x**2], [x, x * x])
    assert one["verdict"] == "correct" and "identical to it" in one["explanation"]
    wrong = defined([x, x**2], [x**2, x**2])
    assert wrong["verdict"] == "typo" and "1 of 2 entries differ from it: [0,0]" in wrong["explanation"]
    assert defined([x], [x, x])["verdict"] == "dimension"
    with pytest.raises(TranscriptionError, match="definition line"):
        Step("line 1, q", None, renames="q", names=lambda: sp.Matrix([x]))


def test_a_line_of_factor_shapes_is_dimension_when_a_stated_shape_is_wrong():
    def shaped(stated):
        f = HandFormula(family="toy", equation="1", section="0", quantity="q", notes_name="q",
                        notes=lambda: sp.Matrix([[x, x]]), claim=Reading("q", lambda: sp.Matrix([[x, x]])),
                        stated_shape=(1, 2), line=1,
                        factors=(Factor("∂a/∂b", stated, lambda: sp.zeros(3, 2)),),
                        steps=(Step("line 2, R^{1×3}·R^{3×2} = R^{1×2}", None, factor_shapes=True),))
        return _audit(f)["lines"][1]
    assert shaped((3, 2))["verdict"] == "correct"
    wrong = shaped((3, 3))
    assert wrong["verdict"] == "dimension" and "∂a/∂b is stated R^{3×3} but is 3×2" in wrong["explanation"]


def test_a_reading_against_the_nomenclature_is_not_correct():
    # X̃ printed where the nomenclature defines a point, read as x so that the line holds
    X = sp.Symbol("X̃", real=True)
    read = Interpretation(X, x, "only x fits", against="the nomenclature's X̃, a point",
                          verdict="typo")
    f = _lines(X, x, (), interpretations=(read,))
    line = f["lines"][0]
    assert f["verdict"] == line["verdict"] == "typo" and f["final_line_correct"] is False
    assert "X̃ read as x, against the nomenclature's X̃, a point" in line["explanation"]
    assert f["fix"] == "line 1: x in place of X̃"
    # without `against` the same reading is a remark only
    plain = Interpretation(X, x, "the notes never define X̃")
    assert _lines(X, x, (), interpretations=(plain,))["verdict"] == "correct"


def test_a_misprint_of_a_line_sets_its_verdict():
    f = _lines(x, x, (), misprints=(Misprint(1, "inconsistent", "its x is eq 2's y"),))
    assert f["verdict"] == "inconsistent" and "eq 2's y" in f["lines"][0]["explanation"]


@pytest.mark.parametrize("kw, message", [
    (dict(steps=(Step("line 1, x", lambda: sp.Matrix([x])), Step("line 1, x", lambda: sp.Matrix([x])))),
     "two transcriptions of one printed line"),
    (dict(misprints=(Misprint(5, "typo", "?"),)), "misprint of line"),
])
def test_malformed_lines_are_rejected_at_once(kw, message):
    with pytest.raises(TranscriptionError, match=message):
        _formula(x, x, **kw)


def test_malformed_steps_are_rejected_at_once():
    with pytest.raises(TranscriptionError, match="give its printed index"):
        Step("the middle form", lambda: sp.Matrix([x]))
    with pytest.raises(TranscriptionError, match="must say why"):
        Step("line 1, x", None)
    with pytest.raises(TranscriptionError, match="garbled_verdict"):
        Step("line 1, x", None, garbled="?", garbled_verdict="convention")
    with pytest.raises(TranscriptionError, match="renaming or shapes line has no matrix"):
        Step("line 1, x", lambda: sp.Matrix([x]), renames="x")
    with pytest.raises(TranscriptionError, match="rows must be a range"):
        Step("line 1, x", lambda: sp.Matrix([x]), rows=(2, 1))
    with pytest.raises(TranscriptionError, match="needs the factors"):
        _formula(x, x, steps=(Step("line 1, R^{1×1}", None, factor_shapes=True),))
    with pytest.raises(TranscriptionError, match="against"):
        Interpretation(x, y, "?", verdict="typo")


def test_changing_an_intermediate_line_changes_the_verdict_not_the_final_line():
    # eq 57 (reprojection) is right on every line; break line 2 of its derivation only
    from derive.notes import families
    notes = families()["reprojection"]
    formula = next(f for f in notes.FORMULAS if f.equation == "57")
    points = notes.CONTEXT.sample(np.random.default_rng(audit.SEED), audit.SAMPLES)
    before = audit.audit_formula(formula, notes.CONTEXT, points)[0]
    assert before["verdict"] == "correct" and before["final_line_correct"]
    step = formula.steps[0]
    assert step.line == 2
    broken = dataclasses.replace(step, notes=lambda: 2 * sp.Matrix(step.notes()))
    formula = dataclasses.replace(formula, steps=(broken,) + formula.steps[1:])
    after = audit.audit_formula(formula, notes.CONTEXT, points)[0]
    assert after["verdict"] == "typo" and after["final_line_correct"] is True
    assert [l["verdict"] for l in after["lines"] if l["index"] == 2] == ["typo"]
    assert [l["verdict"] for l in after["lines"] if l["final"]] == ["correct"]
