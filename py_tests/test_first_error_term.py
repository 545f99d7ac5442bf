"""docs/first-error-term.md, run verbatim: the tutorial's steps in an empty folder outside
the repository, with slamjac installed from its wheel into a fresh venv (conftest's
session `venv`), in document order.

The page's blocks and markers are read by test_readme's parser, with the README's
markers (`<!-- readme-test: … -->`): `file NAME` writes the block into the folder;
`run` runs a ```sh block with bash (the venv's bin first on PATH, no PYTHONPATH) or a
```python block with the venv's interpreter; a ```text block right after a run block is
its expected stdout, compared exactly (trailing spaces aside); `paths` is not run (an
install step) but must parse; `pending NAME` marks a step whose command is not on this
branch yet: not run, must parse, and reported as a skipped test naming it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

from .test_readme import _normalise, parse

REPO = Path(__file__).resolve().parents[1]
PAGE = REPO / "docs" / "first-error-term.md"
BLOCKS = parse(PAGE.read_text(encoding="utf-8"))
EIGEN = Path("/usr/include/eigen3")      # the path the tutorial's compile line names


def _decision(block) -> str:
    for word in ("file", "run", "paths", "pending"):
        if block.mark(word) is not None:
            return word
    return ""


def test_every_block_has_a_decision():
    for block in BLOCKS:
        if block.lang == "text":
            continue
        assert _decision(block), f"docs/first-error-term.md:{block.line}: a {block.lang} block without a marker"
        assert block.lang in ("python", "sh", "cpp"), block.id
        if block.lang == "sh":
            parsed = subprocess.run(["bash", "-n", "-c", block.text], capture_output=True, text=True, timeout=60)
            assert parsed.returncode == 0, (block.id, parsed.stderr)


@pytest.mark.skipif(not (EIGEN / "Eigen" / "Core").is_file() or shutil.which("c++") is None,
                    reason="the tutorial compiles with c++ and Eigen in /usr/include/eigen3")
def test_the_tutorial_runs_as_written(venv, tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "SLAMJAC_TEMPLATES")}
    env["PATH"] = str(venv / "bin") + os.pathsep + env.get("PATH", "")
    ran = 0
    for index, block in enumerate(BLOCKS):
        where = f"docs/first-error-term.md:{block.line}"
        if block.mark("file") is not None:
            (tmp_path / block.mark("file")).write_text(block.text, encoding="utf-8")
            continue
        if block.mark("run") is None:
            continue
        if block.lang == "python":
            cmd = [str(venv / "bin" / "python"), "-c", block.text]
        else:
            cmd = ["bash", "-euo", "pipefail", "-c", block.text]
        proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=1200)
        assert proc.returncode == 0, f"{where} exits {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
        ran += 1
        if index + 1 < len(BLOCKS) and BLOCKS[index + 1].lang == "text":
            want = BLOCKS[index + 1].text
            assert _normalise(proc.stdout) == _normalise(want), \
                f"{where} prints\n{proc.stdout}\nbut the page shows\n{want}"
    assert ran >= 5


@pytest.mark.parametrize("block", [b for b in BLOCKS if b.mark("pending") is not None], ids=lambda b: b.id)
def test_pending_steps(block):
    pytest.skip(f"docs/first-error-term.md:{block.line}: step pending ({block.mark('pending')}), not run")
