"""A new family is its files and nothing else (docs/adding-a-family.md).

In a copy of the tree, a toy family is added as exactly two files, derive/errors/toy.py
and py_tests/families/toy.py; `generate --only toy` adds its kernel to that copy's
generated/, and the generic tests collect and pass it there: finite differences
(test_kernels_fd.py), bad and boundary inputs (test_hardening_bad_input.py), and the audit
pin tests (test_audit_families.py, which a family without hand formulas leaves alone).
No other file of the copy is edited.

Run: pytest py_tests/test_adding_a_family.py
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# r = s·x − y: the smallest kernel with two Jacobians (one of a scalar, one of a vector)
TOY_ERRORS = '''\
"""A toy family: a scaled point against an observation, r = s·x − y."""

from ..kernel import Input, JacobianSpec, KernelSpec
from ..retractions import euclidean

FAMILY = "toy"
SECTION = "99"

KERNELS = (KernelSpec(
    name="ToyScaledPoint", family=FAMILY, summary="A scaled point against an observation, r = s·x − y",
    conventions="r = s·x − y; J_s: s ← s + δs; J_x: x ← x + δx.", section="99", equations=(),
    inputs=(Input("s", "scalar", (), "the scale"), Input("x", "vector", (3,), "the point"),
            Input("y", "vector", (3,), "the observation")),
    residual=lambda s, x, y: s[0] * x - y, residual_name="r",
    jacobians=(JacobianSpec("J_s", ("s",), euclidean(1), "∂r/∂s = x"),
               JacobianSpec("J_x", ("x",), euclidean(3), "∂r/∂x = s·I")),
    preconditions="none: every finite input gives a finite result."),)
'''

TOY_TESTS = '''\
"""Toy family: valid inputs, an independent residual, its scale, its boundary cases."""

import numpy as np

from .. import bad_inputs as B


def sample(meta, n, rng):
    return {"s": rng.uniform(-2.0, 2.0, n), "x": rng.uniform(-3.0, 3.0, (n, 3)),
            "y": rng.uniform(-3.0, 3.0, (n, 3))}


def reference(meta, inputs):
    return inputs["s"][:, None] * inputs["x"] - inputs["y"]


def scale(meta, inputs):
    return 1.0 + np.abs(inputs["s"]) * np.abs(inputs["x"]).max(axis=1) + np.abs(inputs["y"]).max(axis=1)


def boundary_cases(meta, base):
    def zero(meta, inputs, outputs, f32=False):
        B.close(outputs[0], -inputs["y"], 0.0, f32)
    return [B.Case(meta["name"], "s = 0", dict(base, s=np.array(0.0)), zero, fd=True)]
'''


def _copy_tree(dest: Path) -> None:
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache")
    for name in ("derive", "templates", "generated", "py_tests"):
        shutil.copytree(ROOT / name, dest / name, ignore=ignore)
    shutil.copy2(ROOT / "pyproject.toml", dest / "pyproject.toml")


def _snapshot(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and "__pycache__" not in p.parts and ".pytest_cache" not in p.parts}


def _run(args, cwd, **kw):
    env = dict(os.environ, PYTHONPATH=str(cwd))
    # a pytest run in the tree shares this session's derivation cache (conftest.py): the
    # project's families are the same files there, so their audits are not made again
    if os.environ.get("SLAMJAC_CACHE_DIR"):
        env["SLAMJAC_TEST_CACHE_DIR"] = os.environ["SLAMJAC_CACHE_DIR"]
    # safety net only: each step takes seconds
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=1200, **kw)


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    root = tmp_path_factory.mktemp("toy-tree")
    _copy_tree(root)
    before = _snapshot(root)
    (root / "derive" / "errors" / "toy.py").write_text(TOY_ERRORS, encoding="utf-8")
    (root / "py_tests" / "families" / "toy.py").write_text(TOY_TESTS, encoding="utf-8")
    proc = _run(["-m", "derive", "generate", "--only", "toy", "-j", "1", "--quiet"], root)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return root, before


def test_only_the_two_family_files_are_written_by_hand(tree):
    root, before = tree
    after = _snapshot(root)
    edited = sorted(k for k in before if not k.startswith("generated/") and after.get(k) != before[k])
    added = sorted(k for k in set(after) - set(before) if not k.startswith("generated/"))
    assert edited == [] and added == ["derive/errors/toy.py", "py_tests/families/toy.py"]


def test_generate_lists_the_toy_kernel(tree):
    root, _ = tree
    kernels = json.loads((root / "generated" / "kernels.json").read_text(encoding="utf-8"))
    (toy,) = [k for k in kernels if k["family"] == "toy"]
    assert toy["name"] == "ToyScaledPoint"
    assert (root / "generated" / "cpp" / "include" / toy["cpp_header"]).is_file()
    assert (root / "generated" / "python" / "slamjac_kernels" / "toy.py").is_file()


@pytest.mark.parametrize("test_file, selection, at_least", [
    ("test_kernels_fd.py", "ToyScaledPoint", 5),
    ("test_hardening_bad_input.py", "ToyScaledPoint or every_family", 4),
    ("test_audit_families.py", "every_audited_family or notes_order", 2),
])
def test_the_generic_tests_pick_the_family_up(tree, test_file, selection, at_least):
    root, _ = tree
    proc = _run(["-m", "pytest", "-q", "-rA", "-p", "no:cacheprovider", "-p", "no:xdist",
                 f"py_tests/{test_file}", "-k", selection], root)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    summary = proc.stdout.strip().splitlines()[-1]
    passed = int(summary.split(" passed")[0].split()[-1])
    assert passed >= at_least and "failed" not in summary and "error" not in summary, summary
    if test_file != "test_audit_families.py":       # the toy kernel's own tests among them
        assert "[ToyScaledPoint" in proc.stdout, textwrap.shorten(proc.stdout, 2000)
