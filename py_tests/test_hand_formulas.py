"""A user family's own hand formulas (HAND_FORMULAS, derive/hand.py), judged by
`slamjac audit --family FILE` with the engine of the notes' audit (derive/audit/).

A toy family with two kernels of one input set, r = a·x − y (ToyError) and its negative
r = y − a·x (ToyNegated), so ∂r/∂x is a and −a; expected verdicts are worked out here:

* a hand formula equal to the kernel's derivative is `correct`; −a for ToyError, with
  ToyNegated as an alternative, holds only there: `convention`; a wrong one is a `typo`
  naming the entry; exit 0 only when every hand formula is correct, 1 otherwise;
* `--json` holds the findings with kernel, output and references; the table and
  `--wrong` are those of `slamjac audit`; the same through a slamjac.toml;
* each bad transcription (unknown kernel or output, another shape, a symbol that is not
  an input, a formula that raises, a bad alternative, HAND_FORMULAS not a tuple) is one
  line naming the file, the kernel and the field, exit 2; a family without hand formulas
  has nothing to audit (exit 2).

Everything runs in this process (cli.main), in a temporary folder.
"""

from __future__ import annotations

import json
import textwrap

import pytest

from derive import cli

TOY = '''
"""A toy family: r = a·x − y, and its negative."""
import sympy as sp
from slamjac import HandFormulaSpec, Input, JacobianSpec, KernelSpec, euclidean

FAMILY = "toy"
INPUTS = (Input("x", "vector", (2,), "the state"), Input("a", "scalar", (), "the scale"),
          Input("y", "vector", (2,), "the measurement"))


def kernel(name, sign):
    return KernelSpec(name=name, family=FAMILY, summary="Scaled difference", conventions="-",
                      inputs=INPUTS, residual=lambda x, a, y: sign * (a[0] * x - y),
                      jacobians=(JacobianSpec("J_x", ("x",), euclidean(2), "∂r/∂x"),))


KERNELS = (kernel("ToyError", 1), kernel("ToyNegated", -1))
HAND_FORMULAS = (
    HandFormulaSpec("ToyError", "J_x", lambda x, a, y: a[0] * sp.eye(2), references="by hand, a·I"),
    HandFormulaSpec("ToyNegated", "J_x", lambda x, a, y: sp.Matrix([[-a[0], 0], [0, -a[0]]])),
    HandFormulaSpec("ToyNegated", "r", lambda x, a, y: y - a[0] * x),
)
'''

# The second formula as a slip in one entry, and as the other kernel's derivative.
SLIP = ("sp.Matrix([[-a[0], 0], [0, -a[0]]])", "sp.Matrix([[-a[0], 0], [0, a[0]]])")
SWAP = ('a[0] * sp.eye(2), references="by hand, a·I"', '-a[0] * sp.eye(2), alternatives=("ToyNegated",)')


def _write(folder, *changes) -> str:
    text = textwrap.dedent(TOY)
    for old, new in changes:
        assert old in text, old
        text = text.replace(old, new)
    (folder / "toy.py").write_text(text, encoding="utf-8")
    return "toy.py"


def _audit(capsys, *args) -> tuple[int, str, str]:
    code = cli.main(["audit", *args])
    out, err = capsys.readouterr()
    return code, out, err


def _findings(capsys, *args) -> tuple[int, dict]:
    code, out, _ = _audit(capsys, "--json", *args)
    return code, {f["id"]: f for f in json.loads(out)["findings"]}


def test_correct_hand_formulas_are_correct_and_exit_0(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, found = _findings(capsys, "--family", _write(tmp_path))
    assert code == 0
    assert {i: f["verdict"] for i, f in found.items()} == {
        "toy.ToyError.J_x": "correct", "toy.ToyNegated.J_x": "correct", "toy.ToyNegated.r": "correct"}
    first = found["toy.ToyError.J_x"]
    assert (first["kernel"], first["output"], first["references"]) == ("ToyError", "J_x", "by hand, a·I")
    assert first["evidence"]["symbolic_zero"] is True and first["evidence"]["samples"] > 1


def test_a_slip_in_one_entry_is_a_typo_naming_it(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    toy = _write(tmp_path, SLIP)
    code, found = _findings(capsys, "--family", toy)
    assert code == 1
    slip = found["toy.ToyNegated.J_x"]
    assert slip["verdict"] == "typo" and [e["index"] for e in slip["entries"]] == [[1, 1]]
    assert slip["entries"][0]["derived"] == "-a"
    assert found["toy.ToyError.J_x"]["verdict"] == "correct"
    code, table, err = _audit(capsys, "--family", toy)
    row = next(line for line in table.splitlines() if line.startswith("toy.ToyNegated.J_x "))
    assert code == 1 and "typo" in row and "2 correct, 1 typo" in table
    assert "1 of 3 hand formulas not correct (toy.ToyNegated.J_x)" in err
    code, errata, _ = _audit(capsys, "--wrong", "--family", toy)
    assert code == 1 and "toy.ToyNegated.J_x" in errata and "[1,1] → -a" in errata
    assert "toy.ToyError.J_x" not in errata


def test_the_other_kernels_derivative_is_a_convention(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, found = _findings(capsys, "--family", _write(tmp_path, SWAP))
    swapped = found["toy.ToyError.J_x"]
    assert code == 1 and swapped["verdict"] == "convention", swapped["explanation"]
    assert "ToyNegated" in swapped["explanation"]


def test_a_slamjac_toml_names_the_families(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    _write(tmp_path, SLIP)
    (tmp_path / "slamjac.toml").write_text('families = ["toy.py"]\nout = "gen"\n', encoding="utf-8")
    code, found = _findings(capsys)
    assert code == 1 and found["toy.ToyNegated.J_x"]["verdict"] == "typo"


BAD = {
    "unknown kernel": (('HandFormulaSpec("ToyError", "J_x"', 'HandFormulaSpec("ToyErr", "J_x"'),
                       ["toy.py", "kernel ToyErr", "HAND_FORMULAS[0].kernel", "'ToyErr'", "ToyError, ToyNegated"]),
    "unknown output": (('"ToyError", "J_x"', '"ToyError", "J_y"'),
                       ["toy.py", "kernel ToyError", "HAND_FORMULAS[0].output", "'J_y'", "r, J_x"]),
    "another shape": (("a[0] * sp.eye(2), references", "a[0] * sp.ones(2, 3), references"),
                      ["toy.py", "kernel ToyError", "hand formula J_x", "is 2×3", "J_x is 2×2"]),
    "a symbol that is not an input": (("a[0] * sp.eye(2), references", "sp.Symbol('b') * sp.eye(2), references"),
                                      ["toy.py", "kernel ToyError", "hand formula J_x", "symbol(s) b",
                                       "x, a, y"]),
    "a formula that raises": (("a[0] * sp.eye(2), references", "a * x * y, references"),
                              ["toy.py", "kernel ToyError", "hand formula J_x", "raised ShapeError"]),
    "an alternative that is no kernel": (("references=\"by hand, a·I\"", "alternatives=(\"Toy\",)"),
                                         ["toy.py", "kernel ToyError", "hand formula J_x alternatives",
                                          "'Toy'"]),
    "not a tuple": (("HAND_FORMULAS = (", "HAND_FORMULAS = 3\nUNUSED = ("),
                    ["toy.py", "HAND_FORMULAS", "tuple of HandFormulaSpec", "int"]),
    "twice the same": (('HandFormulaSpec("ToyNegated", "r"', 'HandFormulaSpec("ToyNegated", "J_x"'),
                       ["toy.py", "kernel ToyNegated", "hand formula J_x", "twice"]),
}


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_transcription_is_one_line_naming_file_kernel_and_field(tmp_path, monkeypatch, capsys, case):
    monkeypatch.chdir(tmp_path)
    change, words = BAD[case]
    code, out, err = _audit(capsys, "--family", _write(tmp_path, change))
    lines = err.strip().splitlines()
    assert code == 2 and out == "" and len(lines) == 1 and "Traceback" not in err, (code, out, err)
    assert lines[0].startswith("slamjac: error: "), lines[0]
    for word in words:
        assert word in lines[0], (word, lines[0])


def test_a_family_without_hand_formulas_has_nothing_to_audit(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    toy = _write(tmp_path, ("HAND_FORMULAS = (", "UNUSED = ("))
    code, out, err = _audit(capsys, "--family", toy)
    assert code == 2 and out == "" and "toy set no HAND_FORMULAS" in err, err


QUATERNION = '''
from slamjac import HandFormulaSpec, Input, JacobianSpec, KernelSpec, euclidean, lie

FAMILY = "turn"
KERNELS = (KernelSpec(name="TurnError", family=FAMILY, summary="r = q ⊗ p ⊗ q* − y", conventions="-",
                      inputs=(Input("q", "quaternion", (4,), "the rotation"), Input("p", "vector", (3,), "a point"),
                              Input("y", "vector", (3,), "the measurement")),
                      residual=lambda q, p, y: lie.quat_rotate(q, p) - y,
                      jacobians=(JacobianSpec("J_p", ("p",), euclidean(3), "∂r/∂p"),)),)
HAND_FORMULAS = (HandFormulaSpec("TurnError", "J_p", lambda q, p, y: lie.quat_to_rotation(q)),)
'''


def test_a_formula_exact_only_for_a_unit_quaternion_is_correct(tmp_path, monkeypatch, capsys):
    # ∂(q ⊗ p ⊗ q*)/∂p is the homogeneous form (w² + x² − y² − z², …); R(q) = (1 − 2(y² + z²), …)
    # equals it only where |q| = 1, which the exact check must know.
    monkeypatch.chdir(tmp_path)
    (tmp_path / "turn.py").write_text(textwrap.dedent(QUATERNION), encoding="utf-8")
    code, found = _findings(capsys, "--family", "turn.py")
    finding = found["turn.TurnError.J_p"]
    assert code == 0 and finding["verdict"] == "correct", finding["explanation"]
    assert finding["evidence"]["symbolic_zero"] is True
