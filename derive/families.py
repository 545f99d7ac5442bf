"""Families from outside the tree: a user's own kernel definitions, in their own files.

A family file is a Python module that sets

* ``FAMILY``: its name (a lowercase identifier: the Python module and the C++ folder of
  its kernels; not a Python keyword or builtin, nor a C++ keyword);
* ``KERNELS``: a tuple of KernelSpec (``from slamjac import KernelSpec, …``, docs/api.md),
  each with ``family=FAMILY``;
* optionally ``REFERENCES`` (text: where the formulas come from, shown in the generated
  docs of every kernel that gives no ``references`` of its own) and ``SECTION`` (a notes
  section such as "3.1": only the project's own families have one).

:func:`load` reads one such file (or names a project family) and checks it; every
malformed definition is a SpecError whose message is one line naming the file, the
kernel and the field. :func:`use` makes a set of loaded families the ones a run
generates (derive.errors.families() then returns them), under the C++ namespace and
Python package a slamjac.toml may name (:func:`read_names`, :func:`names`).
"""

from __future__ import annotations

import builtins
import contextlib
import dataclasses
import hashlib
import importlib.util
import keyword
import re
import sys
import traceback
from pathlib import Path
from types import ModuleType

from .spec import SpecError

_FAMILY_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
_IDENTIFIER = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
_SECTION = re.compile(r"^[0-9]+(\.[0-9]+)*$")

# Names a generated kernel cannot use for itself or an argument: C++ keywords and the
# names the generated code itself relies on (NumPy as np, the Scalar template parameter,
# the detail namespace).
CPP_KEYWORDS = frozenset("""
    alignas alignof and and_eq asm auto bitand bitor bool break case catch char char8_t
    char16_t char32_t class compl concept const consteval constexpr constinit const_cast
    continue co_await co_return co_yield decltype default delete do double dynamic_cast
    else enum explicit export extern false float for friend goto if inline int long mutable
    namespace new noexcept not not_eq nullptr operator or or_eq private protected public
    register reinterpret_cast requires return short signed sizeof static static_assert
    static_cast struct switch template this thread_local throw true try typedef typeid
    typename union unsigned using virtual void volatile wchar_t while xor xor_eq
    """.split())
RESERVED = frozenset({"np", "Scalar", "ExplicitScalar", "detail", "Eigen", "std"})

# Shapes an input of each kind may have (None: any of that length).
_SHAPES = {"vector": 1, "rotation": (3, 3), "intrinsics": (4,), "scalar": (),
           "quaternion": (4,), "matrix": 2}


def _clash(name: str) -> str | None:
    """Why `name` cannot name a generated Python or C++ entity, or None."""
    if keyword.iskeyword(name):
        return "is a Python keyword"
    if name in CPP_KEYWORDS:
        return "is a C++ keyword"
    if name in RESERVED:
        return "is reserved by the generated code"
    return None


def _fail(where: str, kernel: str | None, field: str, message: str):
    who = f"kernel {kernel}, " if kernel else ""
    raise SpecError(f"{where}: {who}{field}: {message}")


def _user_frame(exc: BaseException, path: Path) -> str:
    """':line' of the deepest frame of `exc`'s traceback inside the user's file, or ''."""
    line = ""
    for frame in traceback.extract_tb(exc.__traceback__):
        try:
            if Path(frame.filename).resolve() == path:
                line = f":{frame.lineno}"
        except OSError:
            pass
    return line


def _describe(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def load(arg: str | Path) -> ModuleType:
    """The family `arg` names, checked (see the module doc): a project family's name
    (derive/errors/<name>.py) or the path of a .py file. Raises SpecError (one line
    naming the file, the kernel and the field) for anything malformed, including a file
    that cannot be read or raises while it is imported."""
    text = str(arg)
    if not text.endswith(".py") and "/" not in text and "\\" not in text:
        from .errors import discover
        from . import errors
        project = discover(errors.__name__, errors.__path__)
        if text in project:
            return project[text]
        raise SpecError(f"--family {text}: not a project family ({', '.join(project)}) "
                        f"nor a .py file")
    path = Path(text).expanduser().resolve()
    where = str(arg)
    if not path.is_file():
        raise SpecError(f"{where}: no such file")
    if path.suffix != ".py":
        raise SpecError(f"{where}: a family file is a .py file")
    digest = hashlib.sha256(str(path).encode()).hexdigest()[:12]
    stem = re.sub(r"\W", "_", path.stem)
    module_name = f"slamjac_family_{stem}_{digest}"
    # `from slamjac import …` in the file must give this generator's classes, also when it
    # runs from a checkout (as the package derive): alias it
    own = __name__.rpartition(".")[0]
    if own != "slamjac":
        sys.modules["slamjac"] = sys.modules[own]
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module          # dataclasses and pickling look modules up
    try:
        spec.loader.exec_module(module)
    except SpecError as exc:
        del sys.modules[module_name]
        raise SpecError(f"{where}{_user_frame(exc, path)}: {exc}") from None
    except Exception as exc:                   # the user's code: report it in one line
        del sys.modules[module_name]
        raise SpecError(f"{where}{_user_frame(exc, path)}: raised {_describe(exc)}") from None
    check(module, where)
    return module


def check(module: ModuleType, where: str) -> None:
    """Check a family module's fields and its kernels' definitions, and build each
    residual once; SpecError naming `where`, the kernel and the field otherwise. A
    family-wide REFERENCES is applied to kernels that give none."""
    from .kernel import KINDS, Input, JacobianSpec, KernelSpec
    from .retractions import Retraction
    family = getattr(module, "FAMILY", None)
    if not isinstance(family, str) or not _FAMILY_NAME.match(family):
        _fail(where, None, "FAMILY", f"must be a lowercase identifier (the Python module and C++ "
                                     f"folder of its kernels), got {family!r}")
    if hasattr(builtins, family) or _clash(family):
        _fail(where, None, "FAMILY", f"{family!r} {_clash(family) or 'is a Python builtin'} "
                                     f"(it would be shadowed in the generated package); rename it")
    if hasattr(module, "SECTION") and not (isinstance(module.SECTION, str) and _SECTION.match(module.SECTION)):
        _fail(where, None, "SECTION", f"must be a notes section such as \"3.1\" (or left out), "
                                      f"got {module.SECTION!r}")
    references = getattr(module, "REFERENCES", "")
    if not isinstance(references, str):
        _fail(where, None, "REFERENCES", f"must be text, got {type(references).__name__}")
    kernels = getattr(module, "KERNELS", None)
    if not isinstance(kernels, (tuple, list)) or not kernels:
        _fail(where, None, "KERNELS", "must be a non-empty tuple of KernelSpec, got "
                                      f"{type(kernels).__name__}")
    checked, names = [], {}
    for k, spec in enumerate(kernels):
        if not isinstance(spec, KernelSpec):
            _fail(where, None, f"KERNELS[{k}]", f"is a {type(spec).__name__}, not a KernelSpec")
        name = spec.name if isinstance(spec.name, str) else repr(spec.name)
        for field, kind in (("name", str), ("family", str), ("summary", str), ("conventions", str),
                            ("section", str), ("references", str), ("preconditions", str),
                            ("residual_name", str), ("inputs", tuple), ("jacobians", tuple),
                            ("equations", tuple)):
            if not isinstance(getattr(spec, field), kind):
                _fail(where, name, field, f"must be a {kind.__name__}, got "
                                          f"{type(getattr(spec, field)).__name__}")
        if not _IDENTIFIER.match(spec.name) or _clash(spec.name):
            _fail(where, name, "name", f"{spec.name!r} is not a usable C++ name "
                                       f"({_clash(spec.name) or 'not an identifier'})")
        if spec.family != family:
            _fail(where, name, "family", f"is {spec.family!r}, but the file's FAMILY is {family!r}")
        if spec.section and not _SECTION.match(spec.section):
            _fail(where, name, "section", f"must be a notes section such as \"3.1\" or empty, got "
                                          f"{spec.section!r}")
        if not all(isinstance(e, str) for e in spec.equations):
            _fail(where, name, "equations", "must be a tuple of text (equation numbers)")
        py = spec.python_name
        if not _IDENTIFIER.match(py) or keyword.iskeyword(py) or hasattr(builtins, py) or py in RESERVED:
            _fail(where, name, "snake_name" if spec.snake_name else "name",
                  f"its Python name {py!r} is a Python keyword or builtin, or not an identifier")
        for other in (spec.name, py):
            if other in names and names[other] is not spec:
                _fail(where, name, "name", f"{other!r} is used by another kernel of the family")
            names[other] = spec
        outputs = {spec.residual_name} | {j.name for j in spec.jacobians if isinstance(j, JacobianSpec)}
        seen = set()
        for inp in spec.inputs:
            if not isinstance(inp, Input):
                _fail(where, name, "inputs", f"holds a {type(inp).__name__}, not an Input")
            field = f"input {inp.name}"
            if not isinstance(inp.name, str) or not _IDENTIFIER.match(inp.name) or inp.name in seen:
                _fail(where, name, "inputs", f"input name {inp.name!r} is not an identifier or is repeated")
            seen.add(inp.name)
            if _clash(inp.name) or inp.name in outputs:
                _fail(where, name, field, f"the name {_clash(inp.name) or 'is also an output'}")
            if inp.kind not in KINDS:
                _fail(where, name, field, f"unknown kind {inp.kind!r} (one of {', '.join(KINDS)})")
            shape, want = inp.shape, _SHAPES[inp.kind]
            ok = (isinstance(shape, tuple) and all(isinstance(s, int) and s > 0 for s in shape)
                  and (len(shape) == want if isinstance(want, int) else shape == want))
            if not ok:
                _fail(where, name, field, f"shape {shape!r} does not fit kind {inp.kind!r}")
            if not isinstance(inp.doc, str):
                _fail(where, name, field, "doc must be text")
        for jac in spec.jacobians:
            if not isinstance(jac, JacobianSpec):
                _fail(where, name, "jacobians", f"holds a {type(jac).__name__}, not a JacobianSpec")
            field = f"jacobian {jac.name}"
            if not isinstance(jac.name, str) or not _IDENTIFIER.match(jac.name) or _clash(jac.name):
                _fail(where, name, "jacobians", f"Jacobian name {jac.name!r} is not a usable identifier")
            if isinstance(jac.wrt, str) or not isinstance(jac.wrt, tuple):
                _fail(where, name, field, f"wrt must be a tuple of input names, got {jac.wrt!r}")
            missing = [w for w in jac.wrt if w not in seen]
            if missing:
                _fail(where, name, field, f"wrt names {missing[0]!r}, which is not an input "
                                          f"(inputs: {', '.join(sorted(seen))})")
            if not isinstance(jac.retraction, Retraction):
                _fail(where, name, field, f"retraction must be a Retraction, got "
                                          f"{type(jac.retraction).__name__}")
            if jac.retraction.arity != len(jac.wrt):
                _fail(where, name, field, f"perturbs {len(jac.wrt)} inputs but retraction "
                                          f"{jac.retraction.name} acts on {jac.retraction.arity}")
        if references and not spec.references and not spec.section:
            spec = dataclasses.replace(spec, references=references)
        _build(spec, where)
        checked.append(spec)
    module.KERNELS = tuple(checked)


def _build(spec, where: str) -> None:
    """Derive the kernel once (derive() is cached, so the run reuses it): a residual that
    raises, or an output that is not finite symbolically, is reported here."""
    import sympy as sp

    from .kernel import derive
    try:
        derived = derive(spec)
    except SpecError as exc:
        text = str(exc).removeprefix(f"kernel {spec.name}: ")
        _fail(where, spec.name, "residual", text)
    except Exception as exc:
        _fail(where, spec.name, "residual",
              f"raised {_describe(exc)} while building it (an input is a SymPy Matrix: "
              f"a scalar input s is used as s[0])")
    bad = (sp.zoo, sp.nan, sp.oo, -sp.oo)
    for name, matrix in derived.outputs():
        value = derived.expand_intermediates(matrix)
        for entry in value:
            hit = next((b for b in bad if sp.sympify(entry).has(b)), None)
            if hit is not None:
                _fail(where, spec.name, name, f"is not finite symbolically ({hit} in an entry: "
                                              f"a division by zero or a log of 0?)")


def load_all(args) -> dict[str, ModuleType]:
    """{FAMILY: module} for the families `args` names (load), in the order given; two
    families with one name, or two kernels with one C++ or Python name, are a SpecError."""
    found: dict[str, ModuleType] = {}
    where: dict[str, str] = {}
    kernels: dict[str, str] = {}
    for arg in args:
        module = load(arg)
        if module.FAMILY in found:
            raise SpecError(f"{arg}: FAMILY: {module.FAMILY!r} is also the family of {where[module.FAMILY]}")
        found[module.FAMILY], where[module.FAMILY] = module, str(arg)
        for spec in module.KERNELS:
            for name in {spec.name, spec.python_name}:
                if name in kernels:
                    raise SpecError(f"{arg}: kernel {spec.name}, name: {name!r} is also a kernel of "
                                    f"{kernels[name]}")
                kernels[name] = str(arg)
    return found


DEFAULT_NAMESPACE = "slamjac"            # the C++ namespace of the kernels
DEFAULT_PACKAGE = "slamjac_kernels"      # the Python package of the NumPy modules
_NAMES = (DEFAULT_NAMESPACE, DEFAULT_PACKAGE)


def names() -> tuple[str, str]:
    """(C++ namespace, Python package) the run writes its kernels under (use())."""
    return _NAMES


@contextlib.contextmanager
def use(modules: dict[str, ModuleType], namespace: str = DEFAULT_NAMESPACE,
        package: str = DEFAULT_PACKAGE):
    """Within the block, derive.errors.families() is `modules` (a run generates those
    families only, without the notes' audit and without the derivation cache), written
    under the C++ namespace and Python package given (names())."""
    global _NAMES
    from . import errors
    _check_names("use()", namespace, package)
    previous = errors._SELECTED, _NAMES
    errors._SELECTED, _NAMES = dict(modules), (namespace, package)
    try:
        yield
    finally:
        errors._SELECTED, _NAMES = previous


CONFIG_NAME = "slamjac.toml"
CONFIG_KEYS = ("families", "out", "namespace", "package")
def _check_names(where, namespace: str, package: str) -> None:
    if not (isinstance(namespace, str) and _IDENTIFIER.match(namespace)) or _clash(namespace):
        raise SpecError(f"{where}: namespace must be a C++ identifier (not a keyword nor one of "
                        f"{', '.join(sorted(RESERVED))}), got {namespace!r}")
    if (not (isinstance(package, str) and _IDENTIFIER.match(package)) or keyword.iskeyword(package)
            or hasattr(builtins, package) or package in sys.stdlib_module_names
            or package in ("numpy", "slamjac")):
        raise SpecError(f"{where}: package must be a Python identifier that is no keyword, builtin "
                        f"or module it would shadow (numpy, slamjac, the standard library's), "
                        f"got {package!r}")


def read_names(path: Path) -> tuple[str, str]:
    """(C++ namespace, Python package) a slamjac.toml sets (read_config), the defaults
    slamjac and slamjac_kernels for keys it leaves out."""
    data = _read_toml(path)
    namespace, package = data.get("namespace", DEFAULT_NAMESPACE), data.get("package", DEFAULT_PACKAGE)
    _check_names(path, namespace, package)
    return namespace, package


def read_config(path: Path) -> tuple[list[str], Path | None]:
    """(family files, output folder or None) from a slamjac.toml:

        families = ["my_errors.py", "more/other_errors.py"]   # relative to the file
        out = "generated_factors"                             # optional
        namespace = "my_factors"   # optional: the C++ namespace (default slamjac)
        package = "my_kernels"     # optional: the Python package (default slamjac_kernels)

    (read_names reads the last two.) SpecError (one line) for an unreadable file, bad
    TOML, an unknown key or a value of the wrong type. TOML is read with tomllib
    (Python ≥ 3.11) or, on 3.10, the tomli package if it is installed."""
    data = _read_toml(path)
    fams = data.get("families")
    if not isinstance(fams, list) or not fams or not all(isinstance(f, str) for f in fams):
        raise SpecError(f"{path}: families must be a non-empty list of file names, got {fams!r}")
    out = data.get("out")
    if out is not None and not isinstance(out, str):
        raise SpecError(f"{path}: out must be a folder name, got {out!r}")
    read_names(path)
    base = path.resolve().parent
    return ([f if not f.endswith(".py") else str(base / f) for f in fams],
            None if out is None else base / out)


def _read_toml(path: Path) -> dict:
    """A slamjac.toml's table, its keys checked against CONFIG_KEYS (SpecError otherwise)."""
    try:
        import tomllib
    except ModuleNotFoundError:              # Python 3.10
        try:
            import tomli as tomllib
        except ModuleNotFoundError:
            raise SpecError(f"{path}: reading it needs Python ≥ 3.11 or the tomli package "
                            f"(pip install tomli); or give --family FILE and --out DIR") from None
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise SpecError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    except (UnicodeError, tomllib.TOMLDecodeError) as exc:
        raise SpecError(f"{path}: not valid TOML ({exc})") from None
    unknown = sorted(set(data) - set(CONFIG_KEYS))
    if unknown:
        raise SpecError(f"{path}: unknown key {unknown[0]!r} (known: {', '.join(CONFIG_KEYS)})")
    return data
