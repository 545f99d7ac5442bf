"""Families from outside the tree (derive/families.py, `generate --family FILE`).

* A user's family file outside the repository is generated alone (its kernels only, no
  audit files), deterministically, and `check --family` agrees with it; a slamjac.toml
  gives the same tree.
* A family outside the notes cites no notes: no "notes §", no "eqs " in its files; its
  `references` text is shown instead (C++ header and Python docstring).
* Every malformed definition is one line on stderr naming the file, the kernel and the
  field, with exit 2 and no traceback (each case below is run as its own process).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

GOOD = '''
"""A toy family: r = a·x − y."""
from slamjac import Input, JacobianSpec, KernelSpec, euclidean
FAMILY = "{family}"
SECTION_LINE
REFERENCES = "a toy scaling factor"

def residual(x, a, y):
    return [a[0] * x[0] - y[0]]

KERNELS = (KernelSpec(name="{name}", family=FAMILY, summary="Scaled difference r = a·x − y",
                      conventions="Residual predicted − measured.",
                      inputs=(Input("x", "vector", (1,), "the state"),
                              Input("a", "scalar", (), "the scale"),
                              Input("y", "vector", (1,), "the measurement")),
                      residual=residual,
                      jacobians=(JacobianSpec("J_x", ("x",), euclidean(1), "∂r/∂x"),)),)
'''


def family_text(family="toy", name="ToyError", section="", **replace) -> str:
    text = GOOD.format(family=family, name=name).replace("SECTION_LINE", section)
    for old, new in replace.items():
        old = old.replace("__", " ")
        assert old in text, old
        text = text.replace(old, new)
    return textwrap.dedent(text)


def slamjac(*args, cwd: Path, **extra) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO), **extra)
    return subprocess.run([sys.executable, "-m", "derive", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_user_family_is_generated_alone_and_checked(tmp_path):
    (tmp_path / "toy.py").write_text(family_text(), encoding="utf-8")
    proc = slamjac("generate", "--family", "toy.py", "--out", "out", "--quiet", cwd=tmp_path,
                   PYTHONHASHSEED="1")
    assert proc.returncode == 0, proc.stderr
    files = _files(tmp_path / "out")
    assert set(files) == {".slamjac-output", "kernels.json", "cpp/include/slamjac/slamjac.h",
                          "cpp/include/slamjac/toy/toy_error.h", "python/slamjac_kernels/__init__.py",
                          "python/slamjac_kernels/toy.py"}
    header = files["cpp/include/slamjac/toy/toy_error.h"].decode()
    module = files["python/slamjac_kernels/toy.py"].decode()
    for text in (header, module):
        assert "notes" not in text.lower() and "eqs" not in text, text[:600]
        assert "eferences: a toy scaling factor" in text
    assert "// Scaled difference r = a·x − y; references: a toy scaling factor\n" in header
    assert "a (scalar): the scale" in header
    # deterministic: again (another hash seed, -j 2), and from a slamjac.toml, byte for byte
    again = slamjac("generate", "--family", "toy.py", "--out", "again", "--quiet", "-j", "2", cwd=tmp_path,
                    PYTHONHASHSEED="2")
    assert again.returncode == 0, again.stderr
    (tmp_path / "slamjac.toml").write_text('families = ["toy.py"]\nout = "configured"\n', encoding="utf-8")
    configured = slamjac("generate", "--quiet", cwd=tmp_path)
    assert configured.returncode == 0, configured.stderr
    assert _files(tmp_path / "again") == files == _files(tmp_path / "configured")
    ok = slamjac("check", "--family", "toy.py", "--out", "out", cwd=tmp_path)
    assert ok.returncode == 0 and "up to date" in ok.stdout, ok.stdout + ok.stderr
    header_path = tmp_path / "out/cpp/include/slamjac/toy/toy_error.h"
    header_path.write_text(header.replace("a·x", "a*x"), encoding="utf-8")
    stale = slamjac("check", "--family", "toy.py", "--out", "out", cwd=tmp_path)
    assert stale.returncode == 1 and "toy_error.h" in stale.stdout


def test_the_generated_kernel_computes_the_residual(tmp_path):
    (tmp_path / "toy.py").write_text(family_text(), encoding="utf-8")
    assert slamjac("generate", "--family", "toy.py", "--out", "out", "--quiet", cwd=tmp_path).returncode == 0
    code = ("import numpy as np, slamjac_kernels.toy as t; r, J = t.toy_error(np.array([2.0]), 3.0, "
            "np.array([1.0])); print(float(r[0]), float(J[0, 0]))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path / "out" / "python",
                          capture_output=True, text=True, timeout=600)
    assert proc.stdout.split() == ["5.0", "3.0"], proc.stderr      # 3·2 − 1, ∂/∂x = a


# (what the file says, what to change, the words the one line must hold)
BAD = {
    "unknown input kind": (dict(vector__1_="matrixx\", (1,"), ["toy.py", "kernel ToyError", "input x", "unknown kind"]),
    "jacobian of a missing input": (dict(J_x_____x__="J_x\", (\"q\","),
                                    ["toy.py", "kernel ToyError", "jacobian J_x", "'q'"]),
    "not finite symbolically": (dict(a_0_____x_0_="a[0] * x[0] / (x[0] - x[0])"),
                                ["toy.py", "kernel ToyError", "r:", "not finite"]),
    "family named like a builtin": (dict(FAMILY_____toy_="FAMILY = \"range\""), ["toy.py", "FAMILY", "'range'", "builtin"]),
    "non-numeric SECTION": ({"REFERENCES": "SECTION = 'nine'\nREFERENCES"}, ["toy.py", "SECTION", "'nine'"]),
    "a field of the wrong type": ({'summary="Scaled difference r = a·x − y"': "summary=42"},
                                  ["toy.py", "kernel ToyError", "summary", "str"]),
    "a scalar used as a number": (dict(a_0_____x_0_="a * x[0]"),
                                  ["toy.py", "kernel ToyError", "residual", "raised", "s[0]"]),
    "an input named like a keyword": ({'Input("y"': 'Input("lambda"', "x, a, y)": "x, a, **kw)",
                                       "- y[0]": "- kw['lambda'][0]"},
                                      ["toy.py", "kernel ToyError", "input lambda", "keyword"]),
    "a kernel named like a builtin": ({'name="ToyError"': 'name="Sorted"'},
                                      ["toy.py", "kernel Sorted", "name", "'sorted'", "builtin"]),
    "a syntax error": ({"def residual(x, a, y):": "def residual(x, a, y)"}, ["toy.py:", "SyntaxError"]),
}


def _fixed_keys(changes: dict) -> dict:
    """BAD's dict(...) keys spell the text to replace with _ for punctuation: map back."""
    spelled = {"vector__1_": 'vector", (1,', "J_x_____x__": 'J_x", ("x",', "a_0_____x_0_": "a[0] * x[0]",
               "FAMILY_____toy_": 'FAMILY = "toy"'}
    return {spelled.get(k, k): v for k, v in changes.items()}


def _one_line_error(proc, words):
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith("slamjac: error: "), lines[0]
    for word in words:
        assert word in lines[0], (word, lines[0])


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_definition_is_one_line_naming_file_kernel_and_field(tmp_path, case):
    changes, words = BAD[case]
    text = family_text()
    for old, new in _fixed_keys(changes).items():
        assert old in text, (case, old)
        text = text.replace(old, new)
    (tmp_path / "toy.py").write_text(text, encoding="utf-8")
    proc = slamjac("generate", "--family", "toy.py", "--out", "out", "--quiet", cwd=tmp_path)
    _one_line_error(proc, words)
    assert not (tmp_path / "out").exists()


def test_two_families_with_one_kernel_name(tmp_path):
    (tmp_path / "toy.py").write_text(family_text(), encoding="utf-8")
    (tmp_path / "other.py").write_text(family_text(family="other"), encoding="utf-8")
    proc = slamjac("generate", "--family", "toy.py", "--family", "other.py", "--out", "out", cwd=tmp_path)
    _one_line_error(proc, ["other.py", "kernel ToyError", "name", "toy.py"])


def test_family_needs_out_and_a_real_file(tmp_path):
    (tmp_path / "toy.py").write_text(family_text(), encoding="utf-8")
    _one_line_error(slamjac("generate", "--family", "toy.py", cwd=tmp_path), ["--out"])
    _one_line_error(slamjac("generate", "--family", "missing.py", "--out", "o", cwd=tmp_path),
                    ["missing.py", "no such file"])
    (tmp_path / "slamjac.toml").write_text('families = ["toy.py"]\ncolour = "red"\n', encoding="utf-8")
    _one_line_error(slamjac("generate", cwd=tmp_path), ["slamjac.toml", "'colour'"])


def test_load_names_a_project_family_or_a_file(tmp_path):
    from derive import errors, families
    from derive.spec import SpecError
    assert families.load("quaternion") is errors.families()["quaternion"]
    with pytest.raises(SpecError, match="not a project family"):
        families.load("quaternions")
    (tmp_path / "toy.py").write_text(family_text(), encoding="utf-8")
    module = families.load(tmp_path / "toy.py")
    assert module.FAMILY == "toy" and [k.name for k in module.KERNELS] == ["ToyError"]
    assert module.KERNELS[0].references == "a toy scaling factor"      # the file's REFERENCES
    with families.use({"toy": module}):
        assert list(errors.families()) == ["toy"] and errors.selected()
    assert not errors.selected() and "toy" not in errors.families()


NAMED_MAIN = r'''
#include <my_factors_h/toy/toy_error.h>
#include <cstdio>
int main() {
  Eigen::Matrix<double, 1, 1> x, y, J;
  x << 2.0;
  y << 1.0;
  const auto r = my_factors::ToyError(x, 3.0, y, &J);
  std::printf("%g %g\n", r(0), J(0, 0));
  return 0;
}
'''


def test_slamjac_toml_names_the_cpp_namespace_and_the_python_package(tmp_path):
    import shutil
    (tmp_path / "toy.py").write_text(family_text(), encoding="utf-8")
    (tmp_path / "slamjac.toml").write_text('families = ["toy.py"]\nout = "out"\nnamespace = "my_factors"\n'
                                           'package = "my_kernels"\n', encoding="utf-8")
    proc = slamjac("generate", "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert not (tmp_path / "out" / "python" / "slamjac_kernels").exists()
    code = ("import my_kernels.toy as t, numpy as np; r, J = t.toy_error(np.array([2.0]), 3.0, np.array([1.0])); "
            "print(float(r[0]), float(J[0, 0]))")
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path / "out" / "python",
                         capture_output=True, text=True, timeout=600)
    assert run.stdout.split() == ["5.0", "3.0"], run.stderr      # 3·2 − 1, ∂/∂x = a
    eigen = Path("/usr/include/eigen3")
    if shutil.which("g++") and (eigen / "Eigen" / "Core").is_file():
        # the header alone, in the namespace named, warning-free; its include folder renamed
        # so that no other slamjac header could supply the kernel
        include = tmp_path / "include"
        shutil.copytree(tmp_path / "out" / "cpp" / "include" / "slamjac", include / "my_factors_h")
        (tmp_path / "main.cpp").write_text(NAMED_MAIN, encoding="utf-8")
        build = subprocess.run(["g++", "-std=c++17", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Werror",
                                "-I", str(include), "-I", str(eigen), "main.cpp", "-o", "main"], cwd=tmp_path,
                               capture_output=True, text=True, timeout=1200)
        assert build.returncode == 0, build.stderr
        ran = subprocess.run([str(tmp_path / "main")], capture_output=True, text=True, timeout=600)
        assert ran.stdout.split() == ["5", "3"], ran.stdout


@pytest.mark.parametrize("key, value", [("namespace", "class"), ("namespace", "detail"),
                                        ("package", "numpy"), ("package", "my-kernels")])
def test_a_bad_namespace_or_package_is_one_line(tmp_path, monkeypatch, capsys, key, value):
    from derive import cli
    monkeypatch.chdir(tmp_path)
    (tmp_path / "toy.py").write_text(family_text(), encoding="utf-8")
    (tmp_path / "slamjac.toml").write_text(f'families = ["toy.py"]\nout = "bad"\n{key} = "{value}"\n',
                                           encoding="utf-8")
    assert cli.main(["generate", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and all(w in err[0] for w in ("slamjac.toml", key, repr(value))), err
    assert not (tmp_path / "bad").exists()
