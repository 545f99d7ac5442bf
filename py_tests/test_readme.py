"""README.md's snippets, run the way a reader would run them.

Every fenced block of README.md is collected in document order and tested by its
language. An HTML comment on the line before a fence (invisible when rendered) says
what else to do with it: `<!-- readme-test: file NAME -->`, `run`, `paths` or `as-is`
(several: separated by `;`).

* ```python: run in a fresh interpreter (`python -I`) in a scratch folder that mirrors
  the repository root (symlinks), where `slamjac_kernels` can be imported only from this
  checkout's generated/python (an installed copy is refused). A block gets generated/python
  on sys.path, as the README's `PYTHONPATH=generated/python`, unless it is marked `as-is`
  (the no-install quick start: it must find the kernels by itself). It must exit 0 and
  print something.
* ```cpp: a complete program. Compiled with only generated/cpp/include and Eigen on the
  include path, at C++17 `-Wall -Wextra -Wpedantic -Werror`, run; must exit 0 and print.
* ```sh: `run` runs it with bash in the scratch folder (cheap commands only); `paths`
  does not run it (it installs, or takes minutes) but it must parse (`bash -n`) and every
  repository path its commands name (comments aside) must exist. An sh block with neither is an error: each needs
  a decision.
* `file NAME` (any block) also writes the block into the scratch folder as NAME first,
  for a later `run` block.
* ```text right after a block that runs is that block's expected stdout, compared
  exactly (trailing spaces aside).
* Any other language is an error (add a rule here first).

Also: every Markdown table is one block of rows with a separator as its second line and
the same number of cells in every row (a blank line inside a table splits it into a
table and a header-less fragment).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
INCLUDE = REPO / "generated" / "cpp" / "include"
TIMEOUT = 300          # the slowest block (a C++ compile) takes a few seconds
MARKER = re.compile(r"^<!--\s*readme-test:\s*(.*?)\s*-->$")
# top-level folders of the repository whose paths a shell block may name
REPO_PATH = re.compile(
    r"(?<![\w./-])((?:scripts|examples|bench|docs|generated|derive|templates|cmake|cpp_tests|py_tests)"
    r"/[\w./-]*[\w])")


@dataclass
class Block:
    lang: str
    line: int            # 1-based line of the opening fence
    text: str
    marks: list[str]

    @property
    def id(self) -> str:
        return f"{self.lang or 'plain'}@L{self.line}"

    def mark(self, name: str) -> str | None:
        for m in self.marks:
            word, _, rest = m.partition(" ")
            if word == name:
                return rest.strip() or word
        return None


def parse(markdown: str) -> list[Block]:
    blocks, lines, i = [], markdown.split("\n"), 0
    while i < len(lines):
        if lines[i].startswith("```"):
            lang, start = lines[i][3:].strip(), i
            marks = []
            j = i - 1
            while j >= 0 and not lines[j].strip():
                j -= 1
            if j >= 0 and (m := MARKER.match(lines[j].strip())):
                marks = m.group(1).split(";")
            i += 1
            body = []
            while i < len(lines) and not lines[i].startswith("```"):
                body.append(lines[i])
                i += 1
            if i == len(lines):
                raise AssertionError(f"README.md:{start + 1}: unclosed ``` fence")
            blocks.append(Block(lang, start + 1, "\n".join(body) + "\n", [m.strip() for m in marks]))
        i += 1
    return blocks


BLOCKS = parse(README.read_text(encoding="utf-8"))
RUNNABLE = {"python", "cpp"}


def _runs(block: Block) -> bool:
    return block.lang in RUNNABLE or (block.lang == "sh" and block.mark("run") is not None)


# The interpreter prelude of a Python block: slamjac_kernels only from this checkout.
_RUNNER = r'''
import importlib.abc, importlib.machinery, os, sys
ALLOWED = os.path.realpath(sys.argv[3]) + os.sep
class _OnlyThisCheckout(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] != "slamjac_kernels":
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is None or not os.path.realpath(spec.origin).startswith(ALLOWED):
            raise ModuleNotFoundError(
                f"No module named {name!r} here (README test: only this checkout's generated/python)")
        return spec
sys.meta_path.insert(0, _OnlyThisCheckout())
source = open(sys.argv[1], encoding="utf-8").read()
if sys.argv[4] == "pythonpath":
    sys.path.insert(0, "generated/python")      # the README's PYTHONPATH=generated/python
sys.argv = [sys.argv[2]]
exec(compile(source, sys.argv[0], "exec"), {"__name__": "__main__"})
'''


def _eigen_include() -> str:
    for candidate in ("/usr/include/eigen3", "/usr/local/include/eigen3"):
        if (Path(candidate) / "Eigen" / "Core").exists():
            return candidate
    try:
        return subprocess.run(["pkg-config", "--cflags-only-I", "eigen3"], capture_output=True,
                              text=True, check=True).stdout.split()[0][2:]
    except (OSError, subprocess.CalledProcessError, IndexError):
        pytest.fail("Eigen 3 not found (/usr/include/eigen3, pkg-config eigen3)")


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    """A folder that looks like the repository root (symlinked entries) plus every
    `file NAME` block, so relative paths in the snippets work and nothing is written
    into the checkout."""
    root = tmp_path_factory.mktemp("readme")
    for entry in REPO.iterdir():
        if entry.name in {".git", ".venv"} or entry.name.startswith(("build", ".generated")):
            continue
        (root / entry.name).symlink_to(entry)
    for block in BLOCKS:
        if (name := block.mark("file")) is not None:
            (root / name).write_text(block.text, encoding="utf-8")
    return root


def _run_block(block: Block, scratch: Path, tmp_path: Path) -> str:
    where = f"README.md:{block.line}"
    if block.lang == "python":
        (tmp_path / "runner.py").write_text(_RUNNER, encoding="utf-8")
        (tmp_path / "block.py").write_text(block.text, encoding="utf-8")
        cmd = [sys.executable, "-I", str(tmp_path / "runner.py"), str(tmp_path / "block.py"), where,
               str(REPO / "generated" / "python"),
               "as-is" if block.mark("as-is") is not None else "pythonpath"]
    elif block.lang == "cpp":
        (tmp_path / "block.cpp").write_text(block.text, encoding="utf-8")
        compiled = subprocess.run(
            ["c++", "-std=c++17", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-I", str(INCLUDE),
             "-I", _eigen_include(), "block.cpp", "-o", "block"],
            cwd=tmp_path, capture_output=True, text=True, timeout=TIMEOUT)
        assert compiled.returncode == 0, f"{where} does not compile:\n{compiled.stderr}"
        cmd = [str(tmp_path / "block")]
    else:
        cmd = ["bash", "-euo", "pipefail", "-c", block.text]
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    ran = subprocess.run(cmd, cwd=scratch, env=env, capture_output=True, text=True, timeout=TIMEOUT)
    assert ran.returncode == 0, (f"{where} exits {ran.returncode}\n--- stdout\n{ran.stdout}"
                                 f"\n--- stderr\n{ran.stderr}")
    return ran.stdout


def _expected_output(index: int) -> str | None:
    if index + 1 < len(BLOCKS) and BLOCKS[index + 1].lang == "text":
        return BLOCKS[index + 1].text
    return None


def _normalise(text: str) -> str:
    return "\n".join(line.rstrip() for line in text.strip("\n").split("\n"))


@pytest.mark.parametrize("index", [i for i, b in enumerate(BLOCKS) if _runs(b)],
                         ids=[b.id for b in BLOCKS if _runs(b)])
def test_block_runs_as_shown(index, scratch, tmp_path):
    block = BLOCKS[index]
    stdout = _run_block(block, scratch, tmp_path)
    if block.lang in RUNNABLE:
        assert stdout.strip(), f"README.md:{block.line} prints nothing"
    expected = _expected_output(index)
    if expected is not None:
        assert _normalise(stdout) == _normalise(expected), (
            f"README.md:{block.line} prints\n{stdout}\nbut the README shows\n{expected}")


@pytest.mark.parametrize("block", [b for b in BLOCKS if b.lang == "sh" and not _runs(b)],
                         ids=lambda b: b.id)
def test_shell_block_not_run_parses_and_names_existing_paths(block):
    assert block.mark("paths") is not None, (
        f"README.md:{block.line}: mark the sh block `<!-- readme-test: run -->` (cheap) or "
        "`<!-- readme-test: paths -->` (not run; its paths are checked)")
    parsed = subprocess.run(["bash", "-n", "-c", block.text], capture_output=True, text=True)
    assert parsed.returncode == 0, f"README.md:{block.line}: {parsed.stderr}"
    commands = "\n".join(re.sub(r"(^|\s)#.*", "", line) for line in block.text.split("\n"))
    named = REPO_PATH.findall(commands)      # in the commands, not the comments (outputs)
    missing = [p for p in named if not (REPO / p).exists()]
    assert not missing, f"README.md:{block.line} names paths that do not exist: {missing}"


def test_every_block_has_a_rule():
    known = {"python", "cpp", "sh", "text"}
    unknown = [b.id for b in BLOCKS if b.lang not in known]
    assert not unknown, f"README blocks in a language this test has no rule for: {unknown}"
    stray = [b.id for i, b in enumerate(BLOCKS) if b.lang == "text" and (i == 0 or not _runs(BLOCKS[i - 1]))]
    assert not stray, f"```text blocks (expected output) not right after a block that runs: {stray}"
    assert any(b.lang == "python" for b in BLOCKS) and any(b.lang == "cpp" for b in BLOCKS)


def _cells(row: str) -> int:
    # split on | outside `code` spans
    inside, count = False, 0
    for ch in row.strip().strip("|"):
        if ch == "`":
            inside = not inside
        elif ch == "|" and not inside:
            count += 1
    return count + 1


def test_tables_are_whole():
    lines = README.read_text(encoding="utf-8").split("\n")
    in_fence, tables, current = False, [], []
    for number, line in enumerate(lines, 1):
        if line.startswith("```"):
            in_fence = not in_fence
        if not in_fence and line.startswith("|"):
            current.append((number, line))
        elif current:
            tables.append(current)
            current = []
    if current:
        tables.append(current)
    assert tables
    separator = re.compile(r"^\|(\s*:?-{3,}:?\s*\|)+$")
    for table in tables:
        first = table[0][0]
        assert len(table) >= 2 and separator.match(table[1][1].strip()), (
            f"README.md:{first}: a table row without a header and separator line above it "
            "(a blank line inside a table?)")
        widths = {_cells(line) for _, line in table}
        assert len(widths) == 1, f"README.md:{first}: rows with different numbers of cells {widths}"


def test_parse_reads_fences_and_markers():
    text = ("x\n<!-- readme-test: file a.cpp -->\n\n```cpp\nint main() {}\n```\n"
            "```text\nout\n```\n<!-- readme-test: run -->\n```sh\necho hi\n```\n")
    blocks = parse(text)
    assert [(b.lang, b.line, b.mark("file"), b.mark("run")) for b in blocks] == [
        ("cpp", 4, "a.cpp", None), ("text", 7, None, None), ("sh", 11, None, "run")]
    assert blocks[0].text == "int main() {}\n"
    with pytest.raises(AssertionError, match="unclosed"):
        parse("```python\nprint(1)\n")
