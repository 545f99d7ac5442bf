"""A content-addressed cache of the pipeline's jobs (derive, render and audit a family).

A job's result (pipeline.JobResult: rendered files, kernels.json entries, audit findings, all
plain data) is stored under a key that is a SHA-256 of everything the result depends on:

* the job itself: its kind, family and audit slice, and whether it audits;
* the bytes of every derive/ module the job's code imports, followed transitively from the
  family's modules and the pipeline's (found by reading their import statements: a module
  nobody in that closure imports, e.g. another family's, is not part of the key), and of
  the package __init__ files that discover the families;
* the bytes and names of every template file;
* the versions of Python (major.minor), SymPy and Jinja2, and this file's FORMAT.

So an edit to one family re-derives that family only; an edit to a shared module
(lie.py, kernel.py, the code generator) re-derives every job that imports it. Entries are
written atomically (a temporary file renamed into place); an unreadable entry is a miss.

Where: ``SLAMJAC_CACHE_DIR`` if set; else ``.slamjac-cache/`` at the root of the source
tree when the generator runs from one (a folder holding pyproject.toml and derive/, the
entry is git-ignored there), else the user's cache folder (``$XDG_CACHE_HOME/slamjac``
or ``~/.cache/slamjac``). ``generate --no-cache`` and ``check --no-cache`` neither read
nor write it.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import os
import pickle
import sys
import tempfile
from pathlib import Path

FORMAT = 1                                  # bump when JobResult's shape changes
PACKAGE_ROOT = Path(__file__).resolve().parent   # derive/ (installed: the package folder)
PACKAGE = "derive"


def default_dir() -> Path:
    if os.environ.get("SLAMJAC_CACHE_DIR"):
        return Path(os.environ["SLAMJAC_CACHE_DIR"])
    tree = PACKAGE_ROOT.parent
    if (tree / "pyproject.toml").is_file() and (tree / "derive").is_dir():
        return tree / ".slamjac-cache"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "slamjac"


def _module_file(root: Path, dotted: str) -> Path | None:
    """The file of module `dotted` (relative to the package, "" for the package itself)."""
    base = root.joinpath(*dotted.split(".")) if dotted else root
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    return None


def _imports(root: Path, dotted: str, path: Path) -> set[str]:
    """Modules of the package that `path` (module `dotted`) imports, as dotted names
    relative to the package: `from . import x`, `from ..y import z`, `import derive.w`."""
    package = dotted.split(".") if dotted else []
    if path.name != "__init__.py":
        package = package[:-1]            # a module's own package
    found = set()
    for node in ast.walk(ast.parse(path.read_bytes(), filename=str(path))):
        if isinstance(node, ast.ImportFrom):
            named = node.module.split(".") if node.module else []
            if node.level:                # relative: up level − 1 packages
                if node.level - 1 > len(package):
                    continue
                module = package[:len(package) - (node.level - 1)] + named
            elif named and named[0] == PACKAGE:
                module = named[1:]
            else:
                continue
            found.add(".".join(module))
            found |= {".".join(module + [a.name]) for a in node.names}   # `from . import x`
        elif isinstance(node, ast.Import):
            found |= {".".join(a.name.split(".")[1:]) for a in node.names
                      if a.name.split(".")[0] == PACKAGE}
    # importing a module runs its packages' __init__ first
    closure = set()
    for name in found:
        parts = name.split(".") if name else []
        closure |= {".".join(parts[:k]) for k in range(len(parts) + 1)}
    return {name for name in closure if _module_file(root, name) is not None}


def module_closure(roots: list[str], root: Path = PACKAGE_ROOT) -> list[Path]:
    """The files of `roots` (dotted names relative to the package) and of every package
    module they import, transitively; sorted, so the key does not depend on the order."""
    seen: dict[str, Path] = {}
    stack = list(roots)
    while stack:
        name = stack.pop()
        if name in seen:
            continue
        path = _module_file(root, name)
        if path is None:
            raise FileNotFoundError(f"no module {PACKAGE}.{name} under {root}")
        seen[name] = path
        stack.extend(_imports(root, name, path) - set(seen))
    return sorted(seen.values())


def _digest_files(h, files, relative_to: Path) -> None:
    for path in files:
        name = path.relative_to(relative_to).as_posix().encode()
        data = path.read_bytes()
        h.update(len(name).to_bytes(8, "little") + name + len(data).to_bytes(8, "little") + data)


@functools.lru_cache(maxsize=None)
def _versions() -> bytes:
    import jinja2
    import sympy
    return f"{FORMAT} py{sys.version_info[0]}.{sys.version_info[1]} sympy {sympy.__version__} " \
           f"jinja2 {jinja2.__version__}".encode()


def job_key(job: tuple, with_audit: bool, modules: list[str], template_dir: Path,
            root: Path = PACKAGE_ROOT, versions: bytes | None = None) -> str:
    """The cache key of one job: `job` (pipeline's job tuple), whether it audits, the
    dotted modules its code starts from (pipeline.job_modules lists them), the template folder."""
    h = hashlib.sha256()
    h.update(versions if versions is not None else _versions())
    h.update(repr((tuple(job), bool(with_audit))).encode())
    _digest_files(h, module_closure(modules, root), root)
    templates = sorted(p for p in Path(template_dir).rglob("*")
                       if p.is_file() and "__pycache__" not in p.parts)
    _digest_files(h, templates, Path(template_dir))
    return h.hexdigest()


# The package is `derive` in a checkout and `slamjac` when installed, with the same files:
# the key (job_key) is the same for both, so an entry one wrote the other reads, its
# classes found under this package's name.
_OWN_ROOT = __name__.split(".")[0]
_PACKAGE_ROOTS = {"derive", "slamjac"}


class _Unpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str):
        root, dot, rest = module.partition(".")
        if root in _PACKAGE_ROOTS:
            module = _OWN_ROOT + dot + rest
        return super().find_class(module, name)


class JobCache:
    """get/put of pickled job results under their keys, in `folder` (made on first put)."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.hits = self.misses = 0

    def _path(self, key: str) -> Path:
        return self.folder / key[:2] / f"{key}.pickle"

    def get(self, key: str):
        try:
            with open(self._path(key), "rb") as fh:
                value = _Unpickler(fh).load()
        except Exception:               # missing, truncated or from another format: a miss
            self.misses += 1
            return None
        self.hits += 1
        return value

    def put(self, key: str, value) -> None:
        path = self._path(key)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=".tmp.", dir=path.parent)
        except OSError:
            return                      # a cache that cannot be written is only slower
        try:
            with os.fdopen(fd, "wb") as fh:
                pickle.dump(value, fh, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, path)
        except OSError:
            Path(tmp).unlink(missing_ok=True)
