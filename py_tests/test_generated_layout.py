"""Generated code fits in printers.WIDTH (100) columns, and the line breaker that makes
it fit changes only layout: the same tokens (C++), the same syntax tree (Python)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest
import sympy as sp

from derive.codegen import printers
from derive.codegen.printers import CppPrinter, PythonPrinter, break_line, reflow

ROOT = Path(__file__).resolve().parents[1]
GENERATED = sorted(p for sub in ("generated/cpp", "generated/python")
                   for p in (ROOT / sub).rglob("*") if p.suffix in (".h", ".py"))
LIMIT = 100


def test_the_generated_tree_is_there():
    assert len(GENERATED) > 20


@pytest.mark.parametrize("path", GENERATED, ids=lambda p: p.name)
def test_every_generated_line_fits(path):
    long = [(n, len(line)) for n, line in enumerate(path.read_text().splitlines(), 1)
            if len(line) > LIMIT]
    assert not long, f"{path.name}: lines over {LIMIT} columns (line, length): {long[:5]}"


def _cpp_tokens(text):
    return re.findall(r"\w+(?:\.\w+)?|\S", text)


# names long enough that a sum of eight products needs three lines of 100 columns
A = [f"alpha_coefficient_{k}" for k in range(8)]
B = [f"beta_{k}" for k in range(8)]


def test_a_long_cpp_sum_breaks_before_its_operators_aligned_under_the_first_operand():
    line = "  const Scalar total = " + " + ".join(f"{a}*{b}" for a, b in zip(A, B)) + ";"
    assert break_line(line, "cpp") == [
        "  const Scalar total = alpha_coefficient_0*beta_0 + alpha_coefficient_1*beta_1",
        "                       + alpha_coefficient_2*beta_2 + alpha_coefficient_3*beta_3",
        "                       + alpha_coefficient_4*beta_4 + alpha_coefficient_5*beta_5",
        "                       + alpha_coefficient_6*beta_6 + alpha_coefficient_7*beta_7;",
    ]


def test_a_long_python_sum_gets_parentheses_rather_than_backslashes():
    line = "    total = " + " - ".join(f"{a}*{b}" for a, b in zip(A, B))
    assert break_line(line, "python") == [
        "    total = (alpha_coefficient_0*beta_0 - alpha_coefficient_1*beta_1"
        " - alpha_coefficient_2*beta_2",
        "             - alpha_coefficient_3*beta_3 - alpha_coefficient_4*beta_4"
        " - alpha_coefficient_5*beta_5",
        "             - alpha_coefficient_6*beta_6 - alpha_coefficient_7*beta_7)",
    ]


def test_a_long_call_breaks_after_its_commas_inside_the_brackets():
    line = "        np.add(" + ", ".join(A[:4]) + ", " + " + ".join(B) + ", out=J[..., 0, 1])"
    assert break_line(line, "python") == [
        "        np.add(alpha_coefficient_0, alpha_coefficient_1, alpha_coefficient_2,"
        " alpha_coefficient_3,",
        "               beta_0 + beta_1 + beta_2 + beta_3 + beta_4 + beta_5 + beta_6 + beta_7,",
        "               out=J[..., 0, 1])",
    ]


def test_arguments_too_long_to_align_under_the_bracket_hang_instead():
    """A long function name leaves under 35 columns after its bracket: a keyword argument
    longer than that must not run past the margin (a linearization's signature with
    with_H_intrinsics_distortion=True did, at column 101)."""
    name = "reprojection_error_radtan_tcw_left_linearization_scalar_weight"
    flags = ", ".join(f"with_H_{a}_{b}=True" for a, b in
                      (("pose", "pose"), ("intrinsics", "distortion"), ("distortion", "distortion")))
    lines = break_line(f"def {name}(R, t, X, p, intrinsics, distortion, weight, *, {flags}):", "python")
    assert all(len(x) <= LIMIT for x in lines), [len(x) for x in lines]
    assert lines[0].startswith(f"def {name}(R, t,") and lines[-1].endswith("=True):")
    compile("\n".join(lines) + "\n    pass\n", "<signature>", "exec")


def test_a_short_line_is_left_alone():
    assert break_line("  const Scalar t = a*b + c;", "cpp") == ["  const Scalar t = a*b + c;"]


def test_a_comment_wraps_at_words_keeping_its_marker():
    words = " ".join(f"word{k}" for k in range(30))
    lines = break_line("    // J: " + words, "cpp")
    assert len(lines) == 3 and all(len(x) <= LIMIT for x in lines)
    assert lines[1].startswith("    //   word")
    assert " ".join(x.strip().lstrip("/").strip() for x in lines) == "J: " + words
    assert reflow("short") == ["short"]


def _big_expression():
    xs = sp.symbols("x0:12", real=True)
    e = sum(xs[k] * xs[(k + 1) % 12] * (xs[(k + 2) % 12] - sp.sqrt(xs[(k + 3) % 12]))
            for k in range(12))
    return e * sp.cos(sum(xs) ** 2) + sp.atan2(xs[0] + xs[1] * xs[2], xs[3] - xs[4] * xs[5]) \
        - sp.Piecewise((xs[6], True)) * (1 + xs[7] * (2 + xs[8] * (3 + xs[9] * (4 + xs[10]
                                                                             * (5 + xs[11])))))


@pytest.mark.parametrize("pad", [4, 12, 40])
def test_python_layout_keeps_the_syntax_tree_and_fits(pad):
    text = PythonPrinter({}).doprint(_big_expression())
    line = " " * pad + "result_value = " + text
    lines = break_line(line, "python")
    assert len(lines) > 1 and all(len(x) <= LIMIT for x in lines)
    broken = "\n".join(x[pad:] for x in lines)
    assert ast.dump(ast.parse(broken)) == ast.dump(ast.parse(line.strip()))


@pytest.mark.parametrize("pad", [2, 10, 40])
def test_cpp_layout_keeps_the_tokens_and_fits(pad):
    text = CppPrinter({}).doprint(_big_expression())
    line = " " * pad + "const Scalar result_value = " + text + ";"
    lines = break_line(line, "cpp")
    assert len(lines) > 1 and all(len(x) <= LIMIT for x in lines)
    assert _cpp_tokens("\n".join(lines)) == _cpp_tokens(line)


def test_the_limit_is_the_printers_width():
    assert printers.WIDTH == LIMIT
