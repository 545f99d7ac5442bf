#!/usr/bin/env python3
"""Whether two generated trees hold the same code, differing at most in layout.

    python scripts/compare_generated.py OLD NEW

OLD and NEW are generated trees (cpp/, python/, kernels.json). Checks, and prints a line
per check: the same files; every C++ header the same token sequence once comments are
removed; every Python module the same syntax tree once docstrings are removed and each
`del a, b` is read as `del a; del b`; kernels.json the same; and every kernel's NumPy
function from OLD and from NEW giving bit-identical outputs on the same random inputs
(float64 and float32, large and small rotation angles). Exit status 1 on any difference.
"""

from __future__ import annotations

import ast
import importlib.util
import json
import re
import sys
from pathlib import Path

import numpy as np


def _cpp_tokens(text: str) -> list[str]:
    text = re.sub(r'"(?:[^"\\]|\\.)*"', lambda m: m.group().replace("//", "\0\0"), text)
    text = re.sub(r"//[^\n]*", "", text)
    return re.findall(r'"(?:[^"\\]|\\.)*"|\w+|\S', text)


class _Normalise(ast.NodeTransformer):
    def visit_Delete(self, node):
        return [ast.Delete(targets=[t]) for t in node.targets] if len(node.targets) > 1 \
            else [ast.Delete(targets=[t]) for t in node.targets[0].elts] \
            if isinstance(node.targets[0], ast.Tuple) else node

    def _drop_docstring(self, node):
        self.generic_visit(node)
        body = node.body
        if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                and isinstance(body[0].value.value, str):
            node.body = body[1:] or [ast.Pass()]
        return node

    visit_Module = visit_FunctionDef = _drop_docstring


def _python_tree(text: str) -> str:
    return ast.dump(_Normalise().visit(ast.parse(text)))


def _load(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _rotation(rng, n, small):
    w = rng.normal(size=(n, 3))
    w *= (1e-3 if small else rng.uniform(0.1, 3.0, size=(n, 1))) / np.linalg.norm(w, axis=1)[:, None]
    th = np.linalg.norm(w, axis=1)[:, None, None]
    k = np.zeros((n, 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    k -= np.transpose(k, (0, 2, 1))
    return np.eye(3) + np.sin(th) / th * k + (1 - np.cos(th)) / th**2 * (k @ k)


def _inputs(kernel, rng, n, small, dtype):
    args = []
    for inp in kernel["inputs"]:
        shape = tuple(inp["shape"])
        if inp["kind"] == "rotation":
            a = _rotation(rng, n, small)
        elif inp["kind"] == "quaternion":
            a = rng.normal(size=(n, 4)) * (1e-3 if small else 1.0)
            a[:, 0] += 1.0
            a /= np.linalg.norm(a, axis=1)[:, None]
        elif inp["kind"] == "intrinsics":
            a = np.array([500.0, 480.0, 320.0, 240.0]) * rng.uniform(0.9, 1.1, size=(n, 4))
        elif not shape:
            a = rng.uniform(0.05, 1.0, size=n)
        else:
            a = rng.normal(size=(n,) + shape) * (1e-3 if small else 1.0)
            if len(shape) == 1 and shape[0] == 3 and inp["name"] in ("X", "P"):
                a[:, 2] = np.abs(a[:, 2]) + 2.0      # points in front of a camera
        args.append(a.astype(dtype))
    return args


def main(argv) -> int:
    old, new = (Path(a) for a in argv[1:3])
    bad = 0

    def report(ok, what):
        nonlocal bad
        bad += not ok
        print(("ok   " if ok else "DIFF ") + what)

    files = lambda root: sorted(p.relative_to(root) for p in root.rglob("*")  # noqa: E731
                                if p.is_file() and p.suffix in (".h", ".py"))
    report(files(old) == files(new), f"same {len(files(new))} header and module files")
    for rel in files(new):
        a, b = (old / rel).read_text(), (new / rel).read_text()
        if rel.suffix == ".h":
            report(_cpp_tokens(a) == _cpp_tokens(b), f"C++ tokens: {rel}")
        else:
            report(_python_tree(a) == _python_tree(b), f"Python syntax tree: {rel}")
    kernels = json.loads((new / "kernels.json").read_text())
    report(json.loads((old / "kernels.json").read_text()) == kernels, "kernels.json (op counts)")
    rng = np.random.default_rng(20261220)
    modules = {}
    compared = finite = 0
    for k in kernels:
        fam = k["family"]
        if fam not in modules:
            modules[fam] = tuple(_load(root / "python/slamjac_kernels" / f"{fam}.py", f"{tag}_{fam}")
                                 for tag, root in (("old", old), ("new", new)))
        f_old, f_new = (getattr(m, k["python_function"]) for m in modules[fam])
        same = True
        for dtype in (np.float64, np.float32):
            for small in (False, True):
                args = _inputs(k, rng, 257, small, dtype)
                with np.errstate(all="ignore"):
                    out_old, out_new = f_old(*args), f_new(*args)
                for x, y in zip(out_old, out_new):
                    same &= x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()
                    compared += x.size
                    finite += int(np.isfinite(x).sum())
        report(same, f"NumPy bits: {k['python_function']}")
    print(f"{compared} output values compared bit for bit ({finite} finite)")
    print("no difference" if not bad else f"{bad} differences")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
