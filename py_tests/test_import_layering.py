"""The import graph of derive/, read statically (ast, nothing is imported), keeps its layers.

* derive/codegen/ turns a derived kernel into text: it imports nothing from the audit,
  the notes' transcriptions, the pipeline, the output folder's module or the CLI.
* No import cycle among derive/'s modules, counting imports inside functions too (a lazy
  import is still a dependency), but not those under `if TYPE_CHECKING:` (never run).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "derive"
CODEGEN_MUST_NOT_IMPORT = ("audit", "notes", "pipeline", "output", "cli")


def _module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _targets(node: ast.AST, module: str, is_package: bool, known: set[str]) -> set[str]:
    """The package modules (dotted, relative to derive/) that one import statement names;
    `from . import x` counts as importing x when x is a module (and then, from inside the
    package, not as importing the package itself)."""
    package = module.split(".") if module else []
    if not is_package:
        package = package[:-1]
    if isinstance(node, ast.Import):
        names = [a.name.split(".") for a in node.names]
        return {".".join(n[1:]) for n in names if n[0] == "derive" and ".".join(n[1:]) in known}
    if node.level:
        if node.level - 1 > len(package):
            return set()
        base = package[:len(package) - (node.level - 1)]
    elif node.module and node.module.split(".")[0] == "derive":
        base = []
    else:
        return set()
    named = node.module.split(".") if node.module else []
    if not node.level:
        named = named[1:]
    target = ".".join(base + named)
    subs = {".".join(base + named + [alias.name]) for alias in node.names}
    found = subs & known
    # `from . import x` (x a sibling module) needs only x: the package holding the importer
    # is always initialised first. A name that is not a module is the package's own.
    ancestor = target == "" or module.startswith(target + ".")
    if target in known and not (ancestor and subs <= known):
        found.add(target)
    return found


def _type_checking_only(tree: ast.AST) -> set[int]:
    """ids of the nodes under `if TYPE_CHECKING:` (annotations only: never run)."""
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and (
                (isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING")
                or (isinstance(node.test, ast.Attribute) and node.test.attr == "TYPE_CHECKING")):
            found |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return found


def import_graph(root: Path = PACKAGE) -> dict[str, set[str]]:
    """{module: the package modules it imports}, module names dotted relative to `root`
    ("" is the package itself)."""
    files = {_module_name(p, root): p for p in root.rglob("*.py") if "__pycache__" not in p.parts}
    known = set(files)
    graph = {}
    for name, path in files.items():
        tree = ast.parse(path.read_bytes(), filename=str(path))
        edges, annotations_only = set(), _type_checking_only(tree)
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)) and id(node) not in annotations_only:
                edges |= _targets(node, name, path.name == "__init__.py", known)
        graph[name] = edges - {name}
    return graph


def _layer(module: str) -> str:
    return module.split(".")[0]


def forbidden_codegen_imports(graph: dict[str, set[str]]) -> list[str]:
    return sorted(f"{m} imports {t}" for m, targets in graph.items() if _layer(m) == "codegen"
                  for t in targets if _layer(t) in CODEGEN_MUST_NOT_IMPORT)


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_codegen_imports_neither_the_audit_nor_the_pipeline():
    graph = import_graph()
    assert "codegen.render" in graph and "pipeline" in graph, sorted(graph)   # the walk found them
    assert forbidden_codegen_imports(graph) == []


def test_no_import_cycles():
    assert cycles(import_graph()) == []


@pytest.mark.parametrize("line, forbidden", [
    ("from .. import audit\n", True), ("from ..notes import families\n", True),
    ("from ..pipeline import build_outputs\n", True), ("import derive.output\n", True),
    ("from ..kernel import SpecError\n", False), ("import sympy\n", False)])
def test_the_checks_see_a_forbidden_import(tmp_path, line, forbidden):
    # the checks on a small made-up package: codegen/x.py with one more import line
    (tmp_path / "codegen").mkdir()
    for name in ("__init__.py", "audit.py", "kernel.py", "output.py", "pipeline.py",
                 "codegen/__init__.py", "notes.py"):
        (tmp_path / name).write_text("", encoding="utf-8")
    (tmp_path / "codegen" / "x.py").write_text(line, encoding="utf-8")
    assert bool(forbidden_codegen_imports(import_graph(tmp_path))) == forbidden


def test_the_cycle_check_sees_a_cycle(tmp_path):
    (tmp_path / "__init__.py").write_text("", encoding="utf-8")
    (tmp_path / "a.py").write_text("from . import b\n", encoding="utf-8")
    (tmp_path / "b.py").write_text("def f():\n    from .a import g\n", encoding="utf-8")
    (tmp_path / "c.py").write_text("from .a import g\n", encoding="utf-8")
    # an import for annotations only is no dependency: d → e and e ⇢ d is no cycle
    (tmp_path / "d.py").write_text("from . import e\n", encoding="utf-8")
    (tmp_path / "e.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                                   "    from .d import h\n", encoding="utf-8")
    # inside a subpackage p, `from . import q` needs the module q only, but a name of p's
    # own __init__ (which imports t) closes the cycle p → t → p
    (tmp_path / "p").mkdir()
    (tmp_path / "p" / "__init__.py").write_text("from .q import r\nfrom .t import u\nv = 1\n",
                                                encoding="utf-8")
    (tmp_path / "p" / "q.py").write_text("from . import s\nr = 1\n", encoding="utf-8")
    (tmp_path / "p" / "s.py").write_text("", encoding="utf-8")
    (tmp_path / "p" / "t.py").write_text("from . import v\nu = 1\n", encoding="utf-8")
    assert sorted(cycles(import_graph(tmp_path))) == [["a", "b"], ["p", "p.t"]]
