"""The public authoring API (derive/api.py, re-exported by the package root; installed as
`slamjac`) and its reference page docs/api.md.

* docs/api.md is what scripts/api_reference.py writes from the docstrings (up to date);
* every name the page documents imports from the package root (`lie.x`: from its module);
* every public export (the root's __all__, lie's and camera's __all__) has an entry with a
  contract (a non-empty paragraph), and the root's __all__ is api.py's;
* the project's families are written against the API: their kernel definitions import
  nothing from derive's internal modules, only `from .. import …` of public names;
* importing the package alone loads no SymPy (so `slamjac --version` and `list` stay light).
"""

from __future__ import annotations

import ast
import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

import derive
from derive import api

REPO = Path(__file__).resolve().parents[1]
PAGE = REPO / "docs" / "api.md"


def _script():
    spec = importlib.util.spec_from_file_location("api_reference", REPO / "scripts" / "api_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _entries() -> dict[str, str]:
    """{documented name: its text} from the page's `### \\`name(...)\\`` headings."""
    text = PAGE.read_text(encoding="utf-8")
    found = {}
    for block in re.split(r"^### ", text, flags=re.MULTILINE)[1:]:
        head, _, body = block.partition("\n")
        name = re.match(r"`([A-Za-z_][\w.]*)", head).group(1)
        found[name] = body.split("\n## ")[0].strip()
    return found


def test_the_page_is_what_the_docstrings_give():
    assert _script().render() == PAGE.read_text(encoding="utf-8"), \
        "docs/api.md is out of date: run python scripts/api_reference.py"


def test_every_documented_name_imports_from_the_package_root():
    for name in _entries():
        head, _, rest = name.partition(".")
        obj = getattr(derive, head)                 # the lazy root, as `from slamjac import head`
        if rest:
            assert rest in obj.__all__, name
            getattr(obj, rest)
        assert head in derive.__all__, name


def test_every_public_export_has_a_contract():
    entries = _entries()
    assert set(derive.__all__) == set(api.__all__)
    public = [n for n in derive.__all__ if n not in ("lie", "camera")]
    public += [f"{m}.{n}" for m in ("lie", "camera") for n in getattr(derive, m).__all__]
    missing = [n for n in public if n not in entries]
    assert not missing, f"not in docs/api.md: {missing}"
    empty = [n for n in public if len(entries[n]) < 20]
    assert not empty, f"no contract in docs/api.md: {empty}"
    for module in ("lie", "camera"):
        for name in getattr(derive, module).__all__:
            assert not name.startswith("_")


def test_the_families_use_only_the_public_api():
    for path in sorted((REPO / "derive" / "errors").glob("*.py")):
        if path.name == "__init__.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.level:
                assert node.level == 2 and node.module is None, \
                    f"{path.name}: imports from an internal module: {ast.unparse(node)}"
                names = [a.name for a in node.names]
                assert set(names) <= set(derive.__all__), (path.name, set(names) - set(derive.__all__))
            elif isinstance(node, ast.Import):
                assert all(a.name.split(".")[0] != "derive" for a in node.names), path.name


def test_importing_the_package_loads_no_sympy():
    code = "import sys, derive; assert 'sympy' not in sys.modules; from derive import KernelSpec; " \
           "assert 'sympy' in sys.modules; print(KernelSpec.__name__)"
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0 and proc.stdout.strip() == "KernelSpec", proc.stderr


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError):
        derive.no_such_name
