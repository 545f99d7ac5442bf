"""The generated code used the ways docs/vendoring.md describes, outside this repository.

* Vendoring, C++: every generated header includes only Eigen and standard headers, so it
  is all a user copies; copied (flat, a few per folder) into empty folders next to a main
  that calls each, they compile warning-free with only Eigen on the include path, and run.
* Vendoring, Python: every generated module, copied alone into an empty folder, imports
  and runs in a fresh interpreter in which SymPy, Jinja2, derive and slamjac_kernels
  cannot be imported (NumPy only).
* For every kernel of generated/kernels.json the two vendored copies, fed the same valid
  inputs (the family samplers of py_tests/families/), must agree — a value check of what
  ran, not only that it ran.
* The wheel (built offline from a copy of the repository) holds the generator as the
  package slamjac (no top-level derive), the templates and the committed kernels.json
  and audit.json as its package data, and slamjac_kernels.
* Installed into a temporary --target, it gives an importable slamjac_kernels whose
  kernels run, again with SymPy and Jinja2 blocked, and return what generated/python
  returns.
* Installed into a fresh venv, its `slamjac` script, run from an unrelated folder,
  answers list/audit from its own copy of the JSON, refuses a missing --out, honours
  SLAMJAC_TEMPLATES, says in one line when its templates are missing, and a full
  `slamjac generate --out DIR` (the one full run of this file) gives generated/ byte for
  byte, keeping a file the user had put into DIR.

Everything is driven by generated/kernels.json and the files on disk, so a new family is
covered without editing this file.
"""

from __future__ import annotations

import concurrent.futures
import functools
import importlib
import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
GENERATED = REPO / "generated"
INCLUDE = GENERATED / "cpp" / "include"
PYTHON_PACKAGE = GENERATED / "python" / "slamjac_kernels"
KERNELS = json.loads((GENERATED / "kernels.json").read_text(encoding="utf-8"))
KERNEL_IDS = [k["name"] for k in KERNELS]
SAMPLE_ROWS = (0, 21, 47)   # of 48 sampled inputs: the samplers put edge cases first

def blocker(names) -> str:
    """Code prepended to every child interpreter: makes the packages `names` unimportable
    and proves it did (SymPy or Jinja2 still importing fails the child)."""
    return textwrap.dedent(f"""
        import importlib.abc, sys
        class _Blocker(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in {tuple(names)!r}:
                    raise ImportError(f"{{name}} is blocked in this test")
                return None
        sys.meta_path.insert(0, _Blocker())
        for _name in ("sympy", "jinja2"):
            try:
                __import__(_name)
            except ImportError:
                pass
            else:
                raise SystemExit(f"{{_name}} is still importable")
        """)


@functools.lru_cache(maxsize=None)
def _sample(name):
    meta = KERNELS[KERNEL_IDS.index(name)]
    family = importlib.import_module(f"{__package__}.families.{meta['family']}")
    rng = np.random.default_rng([20261213, KERNEL_IDS.index(meta["name"])])
    inputs = family.sample(meta, 48, rng)
    return {key: np.asarray(value, dtype=np.float64)[list(SAMPLE_ROWS)]
            for key, value in inputs.items()}


def sample_inputs(meta):
    """A few valid inputs from the family's sampler, {name: array (rows, ...)}."""
    return {key: value.copy() for key, value in _sample(meta["name"]).items()}


def output_flags(meta):
    """with_<name>=True for every output but the first (the Python calling convention)."""
    return {f"with_{o['name']}": True for o in meta["outputs"][1:]}


def run_python(code: str, cwd: Path, blocked) -> subprocess.CompletedProcess:
    """A fresh, isolated interpreter (-I: no PYTHONPATH, no user site, no script dir)
    with the packages `blocked` unimportable."""
    return subprocess.run([sys.executable, "-I", "-c", blocker(blocked) + code], cwd=cwd,
                          capture_output=True, text=True, timeout=1200)


# --- the files on disk are the ones kernels.json lists --------------------------------

def _family_helpers():
    """Files a family emits next to its kernels (EXTRA_TEMPLATES: the IMU propagation)."""
    from derive.errors import families
    targets = [t for m in families().values() for _, t in getattr(m, "EXTRA_TEMPLATES", ())]
    return ({t for t in targets if t.endswith(".h")},
            {f"slamjac_kernels.{Path(t).stem}" for t in targets if t.endswith(".py")})


def test_kernels_json_lists_every_header_and_module():
    helper_headers, helper_modules = _family_helpers()
    on_disk = {str(p.relative_to(INCLUDE)) for p in INCLUDE.glob("slamjac/*/*.h")}
    linearizations = {lin["cpp_header"] for k in KERNELS for lin in k.get("linearizations", ())}
    assert on_disk == {k["cpp_header"] for k in KERNELS} | linearizations | helper_headers
    modules = {f"slamjac_kernels.{p.stem}" for p in PYTHON_PACKAGE.glob("*.py") if p.stem != "__init__"}
    assert modules == {k["python_module"] for k in KERNELS} | helper_modules


# --- vendored Python ------------------------------------------------------------------

_python_results: dict[str, dict] = {}


def vendored_python_outputs(meta, tmp_root: Path):
    """Outputs of every kernel of meta's module, computed by that module alone in an
    empty folder, NumPy only; cached per module."""
    module = meta["python_module"].split(".")[-1]
    if module not in _python_results:
        folder = tmp_root / f"vendor_py_{module}"
        folder.mkdir()
        shutil.copy(PYTHON_PACKAGE / f"{module}.py", folder)
        kernels = [k for k in KERNELS if k["python_module"] == meta["python_module"]]
        np.savez(folder / "inputs.npz", **{f"{k['name']}__{n}": v for k in kernels
                                          for n, v in sample_inputs(k).items()})
        calls = {k["name"]: (k["python_function"], [i["name"] for i in k["inputs"]],
                             output_flags(k)) for k in kernels}
        code = textwrap.dedent(f"""
            import sys
            sys.path.insert(0, {str(folder)!r})
            import numpy as np
            import {module} as kernels
            assert kernels.__file__.startswith({str(folder)!r}), kernels.__file__
            inputs = np.load("inputs.npz")
            results = {{}}
            for kernel, (function, names, flags) in {calls!r}.items():
                outputs = getattr(kernels, function)(*[inputs[f"{{kernel}}__{{n}}"] for n in names], **flags)
                for i, value in enumerate(outputs):
                    results[f"{{kernel}}__{{i}}"] = np.asarray(value)
            np.savez("outputs.npz", **results)
            print("modules loaded:", sorted(m for m in sys.modules if m.split(".")[0] in
                  ("sympy", "jinja2", "derive", "slamjac_kernels")))
            """)
        result = run_python(code, folder, ("sympy", "jinja2", "derive", "slamjac_kernels"))
        assert result.returncode == 0, f"vendored {module}.py failed:\n{result.stderr}"
        assert "modules loaded: []" in result.stdout, result.stdout
        with np.load(folder / "outputs.npz") as saved:
            _python_results[module] = {key: saved[key] for key in saved.files}
    outputs = _python_results[module]
    return [outputs[f"{meta['name']}__{i}"] for i in range(len(meta["outputs"]))]


# --- vendored C++ ---------------------------------------------------------------------

def eigen_include_dir() -> str:
    try:
        flags = subprocess.run(["pkg-config", "--cflags-only-I", "eigen3"], capture_output=True,
                               text=True, check=True).stdout.split()
        return flags[0][2:]
    except (OSError, subprocess.CalledProcessError, IndexError):
        for candidate in ("/usr/include/eigen3", "/usr/local/include/eigen3"):
            if (Path(candidate) / "Eigen" / "Core").exists():
                return candidate
    pytest.fail("Eigen 3 not found (pkg-config eigen3, /usr/include/eigen3); run scripts/install.sh --test")


def cpp_type(shape) -> str:
    rows, cols = (list(shape) + [1, 1])[:2] if len(shape) else (1, 1)
    return f"Eigen::Matrix<double, {rows}, {cols}>"


def cpp_literal(value: np.ndarray) -> str:
    return ", ".join(f"{x:.17g}" for x in np.ravel(value))


def cpp_run_function(meta, inputs) -> str:
    """Run_<kernel>(): the kernel on each sample row, every output with all Jacobians
    requested, printed row-major ("<kernel> <output index> <values…>") with round-trip
    precision."""
    lines = [f"void Run_{meta['name']}() {{"]
    for row in range(len(SAMPLE_ROWS)):
        lines.append("  {")
        args = []
        for spec in meta["inputs"]:
            name, value = spec["name"], inputs[spec["name"]][row]
            if spec["kind"] == "quaternion":      # [w, x, y, z]; Eigen's constructor order
                lines.append(f"    const Eigen::Quaterniond {name}({cpp_literal(value)});")
            elif len(spec["shape"]) == 0:
                lines.append(f"    const double {name} = {cpp_literal(value)};")
            else:
                lines.append(f"    {cpp_type(spec['shape'])} {name};")
                lines.append(f"    {name} << {cpp_literal(value)};")   # comma init: row-major
            args.append(name)
        first, *rest = meta["outputs"]
        for out in rest:
            kind = "Eigen::Quaterniond" if out["kind"] == "quaternion" else cpp_type(out["shape"])
            lines.append(f"    {kind} {out['name']};")
            args.append(f"&{out['name']}")
        lines.append(f"    const auto {first['name']} = slamjac::{meta['name']}({', '.join(args)});")
        for index, out in enumerate(meta["outputs"]):
            if out["kind"] == "quaternion":       # printed [w, x, y, z], as Python returns it
                lines.append(f'    Print("{meta["name"]}", {index}, Eigen::Vector4d({out["name"]}.w(), '
                             f'{out["name"]}.x(), {out["name"]}.y(), {out["name"]}.z()));')
            else:
                lines.append(f'    Print("{meta["name"]}", {index}, {out["name"]});')
        lines.append("  }")
    lines += ["}", ""]
    return "\n".join(lines)


def cpp_main(metas) -> str:
    """main.cpp of one vendoring folder: includes each header by its bare file name (the
    folder holds only those headers), defines Run_<kernel>() for each and calls them all."""
    lines = [f'#include "{Path(meta["cpp_header"]).name}"' for meta in metas]
    lines += ["", "#include <cstdio>", "", "namespace {",
              "template <typename M> void Print(const char* kernel, int index, const M& m) {",
              '  std::printf("%s %d", kernel, index);',
              "  for (int r = 0; r < m.rows(); ++r)",
              '    for (int c = 0; c < m.cols(); ++c) std::printf(" %.17g", double(m(r, c)));',
              '  std::printf("\\n");', "}", ""]
    lines += [cpp_run_function(meta, sample_inputs(meta)) for meta in metas]
    lines += ["}  // namespace", "", "int main() {"]
    lines += [f"  Run_{meta['name']}();" for meta in metas]
    lines += ["  return 0;", "}", ""]
    return "\n".join(lines)


CXX = os.environ.get("CXX", "g++")
CXXFLAGS = ["-std=c++17", "-O0", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]
# What a vendored header may include: Eigen and the standard library, never another file
# (so the header copied alone into a folder is all a user needs).
ALLOWED_INCLUDE = re.compile(r"#include <(Eigen/[A-Za-z]+|[a-z_]+)>")


def test_every_header_includes_only_eigen_and_the_standard_library():
    # every kernel's header and every fused-linearization header (kernels.json lists those
    # under their kernel; several forms share one)
    headers = dict.fromkeys([k["cpp_header"] for k in KERNELS] +
                            [lin["cpp_header"] for k in KERNELS for lin in k.get("linearizations", ())])
    assert len(headers) > len(KERNELS)
    for header in headers:
        text = (INCLUDE / header).read_text(encoding="utf-8")
        includes = re.findall(r"^\s*#\s*include\b.*$", text, flags=re.MULTILINE)
        assert includes, header
        for line in includes:
            assert ALLOWED_INCLUDE.fullmatch(line.strip()), f"{header}: {line.strip()}"


@pytest.fixture(scope="module")
def vendored_cpp(tmp_path_factory):
    """The headers copied into as many folders as there are CPUs (each folder holds only
    its headers, flat, and one main.cpp that runs all of them), compiled in parallel and
    run; {kernel: (returncode, stdout lines of that kernel, stderr)}. One translation unit
    per folder parses Eigen once for several kernels (one per kernel took ~50 s of CI);
    that no header needs another slamjac file is the include test above."""
    root = tmp_path_factory.mktemp("vendor_cpp")
    eigen = eigen_include_dir()
    workers = max(1, min(os.cpu_count() or 2, len(KERNELS)))
    groups = [KERNELS[i::workers] for i in range(workers)]

    def build_and_run(index):
        metas = groups[index]
        folder = root / f"vendor{index}"
        folder.mkdir()
        for meta in metas:
            shutil.copy(INCLUDE / meta["cpp_header"], folder)
        (folder / "main.cpp").write_text(cpp_main(metas), encoding="utf-8")
        compiled = subprocess.run([CXX, *CXXFLAGS, f"-I{eigen}", "main.cpp", "-o", "main"],
                                  cwd=folder, capture_output=True, text=True)
        if compiled.returncode != 0:
            return {m["name"]: (compiled.returncode, "", f"compile failed:\n{compiled.stderr}")
                    for m in metas}
        ran = subprocess.run(["./main"], cwd=folder, capture_output=True, text=True, timeout=600)
        mine = {m["name"]: [] for m in metas}
        for line in ran.stdout.splitlines():
            kernel, rest = line.split(" ", 1)
            mine[kernel].append(rest)
        return {name: (ran.returncode, "\n".join(out), ran.stderr) for name, out in mine.items()}

    results = {}
    with concurrent.futures.ThreadPoolExecutor(max_workers=workers) as pool:
        for part in pool.map(build_and_run, range(workers)):
            results.update(part)
    return results


def parse_cpp_outputs(meta, stdout: str):
    """[output index] -> array (samples, prod(shape))."""
    values = {i: [] for i in range(len(meta["outputs"]))}
    for line in stdout.splitlines():
        index, *numbers = line.split()
        values[int(index)].append([float(x) for x in numbers])
    return [np.array(values[i]) for i in range(len(meta["outputs"]))]


@pytest.mark.parametrize("meta", KERNELS, ids=KERNEL_IDS)
def test_vendored_header_and_module_compile_run_and_agree(meta, vendored_cpp, tmp_path_factory):
    returncode, stdout, stderr = vendored_cpp[meta["name"]]
    assert returncode == 0, f"{meta['cpp_header']} vendored: {stderr}"
    cpp = parse_cpp_outputs(meta, stdout)
    python = vendored_python_outputs(meta, tmp_path_factory.mktemp(meta["name"]))
    for out, c, p in zip(meta["outputs"], cpp, python):
        p = p.reshape(len(SAMPLE_ROWS), -1)
        assert c.shape == p.shape, f"{out['name']}: C++ {c.shape}, Python {p.shape}"
        assert np.all(np.isfinite(c)) and np.all(np.isfinite(p)), f"{out['name']} not finite"
        # The same generated expressions in double: only rounding differs (operation
        # order, libm). 1e-10 of the output's largest entry allows for cancellation in
        # the longest (≈ 800-operation) kernels and is far below any real discrepancy.
        size = np.maximum(1.0, np.abs(p).max(axis=1, keepdims=True))
        worst = np.abs(c - p).max() / size.min()
        assert np.all(np.abs(c - p) <= 1e-10 * size), f"{out['name']}: C++ and Python differ by {worst:.3g}"


# --- the wheel --------------------------------------------------------------------------

# the `wheel` and `venv` fixtures are session-wide: py_tests/conftest.py


def test_the_wheel_holds_the_generator_and_what_it_reads(wheel):
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        read = z.read
        top = {n.split("/")[0] for n in names if ".dist-info/" not in n}
        assert top == {"slamjac", "slamjac_kernels"}           # no top-level derive
        for path in sorted((REPO / "derive").rglob("*.py")):
            assert f"slamjac/{path.relative_to(REPO / 'derive').as_posix()}" in names, path
        templates = [p for p in sorted((REPO / "templates").rglob("*")) if p.is_file()]
        assert templates
        for path in templates:
            name = f"slamjac/templates/{path.relative_to(REPO / 'templates').as_posix()}"
            assert name in names and read(name) == path.read_bytes(), name
        for json_file in ("kernels.json", "audit.json"):
            assert read(f"slamjac/generated/{json_file}") == (GENERATED / json_file).read_bytes()
        entry_points = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
        assert "slamjac = slamjac.cli:main" in read(entry_points).decode("utf-8")


@pytest.fixture(scope="module")
def pip_target(wheel, tmp_path_factory):
    """The wheel installed (offline) into a --target folder."""
    target = tmp_path_factory.mktemp("pip") / "target"
    result = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                             "--no-index", "--disable-pip-version-check", "--target", str(target),
                             str(wheel)],
                            capture_output=True, text=True, timeout=1200)
    assert result.returncode == 0, f"pip install of the wheel failed:\n{result.stdout}\n{result.stderr}"
    return target


def test_pip_installed_kernels_run_without_sympy_or_jinja2(pip_target, tmp_path):
    assert not (pip_target / "slamjac_kernels" / "__init__.py").is_symlink()
    np.savez(tmp_path / "inputs.npz", **{f"{k['name']}__{n}": v for k in KERNELS
                                        for n, v in sample_inputs(k).items()})
    calls = {k["name"]: (k["python_module"], k["python_function"],
                         [i["name"] for i in k["inputs"]], output_flags(k)) for k in KERNELS}
    code = textwrap.dedent(f"""
        import importlib, sys
        sys.path.insert(0, {str(pip_target)!r})
        import numpy as np
        import slamjac_kernels
        assert slamjac_kernels.__file__.startswith({str(pip_target)!r}), slamjac_kernels.__file__
        inputs = np.load("inputs.npz")
        results = {{}}
        for kernel, (module, function, names, flags) in {calls!r}.items():
            fn = getattr(importlib.import_module(module), function)
            for i, value in enumerate(fn(*[inputs[f"{{kernel}}__{{n}}"] for n in names], **flags)):
                results[f"{{kernel}}__{{i}}"] = np.asarray(value)
        np.savez("outputs.npz", **results)
        """)
    result = run_python(code, tmp_path, ("sympy", "jinja2", "derive"))
    assert result.returncode == 0, f"installed slamjac_kernels failed:\n{result.stderr}"
    sys.path.insert(0, str(GENERATED / "python"))
    try:
        with np.load(tmp_path / "outputs.npz") as saved:
            for meta in KERNELS:
                module = importlib.import_module(meta["python_module"])
                assert Path(module.__file__).is_relative_to(GENERATED), module.__file__
                fn = getattr(module, meta["python_function"])
                inputs = sample_inputs(meta)
                expected = fn(*[inputs[i["name"]] for i in meta["inputs"]], **output_flags(meta))
                for i, value in enumerate(expected):
                    np.testing.assert_array_equal(saved[f"{meta['name']}__{i}"], value,
                                                  err_msg=f"{meta['name']} output {i}")
    finally:
        sys.path.remove(str(GENERATED / "python"))


# --- the installed generator -------------------------------------------------------------

def _installed(venv: Path, cwd: Path, *args, timeout=600, **env):
    """The venv's `slamjac` script, run in `cwd` with no PYTHONPATH (nothing of this checkout)."""
    environ = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "SLAMJAC_TEMPLATES", "PYTHONHASHSEED")}
    environ.update(env)
    return subprocess.run([str(venv / "bin" / "slamjac"), *map(str, args)], cwd=cwd, env=environ,
                          capture_output=True, text=True, timeout=timeout)


def _files(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and "__pycache__" not in p.parts}


def _one_error(proc, *needles):
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("slamjac: error: "), proc.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def test_the_installed_generator_runs_from_its_own_files(venv, tmp_path):
    code = ("import slamjac, slamjac.codegen.render as r; print(slamjac.__file__); print(r.template_dir()); "
            "import importlib.util; print(importlib.util.find_spec('derive'))")
    where = subprocess.run([str(venv / "bin" / "python"), "-c", code], cwd=tmp_path, capture_output=True,
                           text=True, timeout=60, env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})
    package, templates, derive = where.stdout.split("\n")[:3]
    assert Path(package).is_relative_to(venv), where.stdout
    assert Path(templates) == Path(package).parent / "templates", where.stdout
    assert derive == "None", derive                      # the wheel installs no package named derive


def test_the_installed_queries_and_errors(venv, tmp_path):
    # All quick: nothing here derives more than the one-kernel family.
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    bare = _installed(venv, elsewhere)
    assert bare.returncode == 0 and "generate" in bare.stdout and "list" in bare.stdout, bare
    _one_error(_installed(venv, elsewhere, "generate", "--only", "quaternion"), "--out")
    assert list(elsewhere.iterdir()) == []
    for command, name in (("list", "kernels.json"), ("audit", "audit.json")):
        proc = _installed(venv, elsewhere, command, "--json")
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout == (GENERATED / name).read_text(encoding="utf-8"), command
    # the installed templates: a partial run gives the committed family's files
    proc = _installed(venv, elsewhere, "generate", "--only", "quaternion", "--quiet", "--out", "plain")
    assert proc.returncode == 0, proc.stderr
    quaternion = [f"cpp/include/{k['cpp_header']}" for k in KERNELS if k["family"] == "quaternion"]
    for rel in quaternion + ["python/slamjac_kernels/quaternion.py"]:
        assert (elsewhere / "plain" / rel).read_bytes() == (GENERATED / rel).read_bytes(), rel
    # SLAMJAC_TEMPLATES still chooses the templates: an edited set shows in the output …
    templates = tmp_path / "templates"
    shutil.copytree(REPO / "templates", templates)
    umbrella = templates / "cpp" / "umbrella.h.j2"
    umbrella.write_text(umbrella.read_text(encoding="utf-8") + "// edited umbrella\n", encoding="utf-8")
    proc = _installed(venv, elsewhere, "generate", "--only", "quaternion", "--quiet", "--out", "edited",
                      SLAMJAC_TEMPLATES=str(templates))
    assert proc.returncode == 0, proc.stderr
    assert (elsewhere / "edited/cpp/include/slamjac/slamjac.h").read_text(encoding="utf-8").endswith("// edited umbrella\n")
    # … and an incomplete one is one line, before any derivation
    (templates / "python" / "family.py.j2").unlink()
    proc = _installed(venv, elsewhere, "generate", "--only", "quaternion", "--out", "incomplete",
                      SLAMJAC_TEMPLATES=str(templates))
    _one_error(proc, "python/family.py.j2", "SLAMJAC_TEMPLATES")
    assert not (elsewhere / "incomplete").exists()


def test_the_installed_generator_reproduces_generated(venv, tmp_path, full_generation):
    # From an unrelated folder: a partial run into a new folder, a file of the user's added
    # there, then the full run (-j 2, PYTHONHASHSEED=12345): generated/ byte for byte, and
    # the user's file kept. The partial run derives and renders from scratch with the
    # installed package and its templates (--no-cache); the full run takes every job from
    # the session's derivation cache (conftest.py: the checkout's full generation filled
    # it), whose keys are the bytes of the modules and templates: a hit requires that the
    # wheel ships exactly the repository's, and that the installed `slamjac` reads entries
    # the checkout's `derive` wrote.
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = elsewhere / "kernels"
    partial = _installed(venv, elsewhere, "generate", "--only", "quaternion", "--quiet", "--no-cache",
                         "--out", "kernels")
    assert partial.returncode == 0, partial.stderr
    (out / "README.mine").write_text("my notes on these kernels\n", encoding="utf-8")
    full = _installed(venv, elsewhere, "generate", "-j", "2", "--out", "kernels",
                      timeout=3000, PYTHONHASHSEED="12345")
    assert full.returncode == 0, full.stderr
    steps = [line for line in full.stderr.splitlines() if line.startswith("slamjac: [")]
    derived = [step for step in steps if re.search(r"in \d+\.\d s", step)]   # not from the cache
    assert steps and derived == [], full.stderr
    produced = _files(out)
    assert produced.pop("README.mine") == b"my notes on these kernels\n"
    committed = _files(GENERATED)
    assert sorted(set(produced) ^ set(committed)) == []
    assert [name for name in committed if produced[name] != committed[name]] == []
    assert sorted(p.name for p in elsewhere.iterdir()) == ["kernels"]      # no staging folder left


def test_the_installed_generator_without_its_templates(venv, tmp_path):
    # The original failure (templates missing from the install), made on purpose: one
    # line, before any derivation. (Last in this file: it breaks the install, then mends it.)
    template = next(venv.glob("lib/python*/site-packages/slamjac/templates/cpp/kernel.h.j2"))
    saved = template.read_bytes()
    template.unlink()
    try:
        proc = _installed(venv, tmp_path, "generate", "--only", "quaternion", "--out", "x")
    finally:
        template.write_bytes(saved)
    _one_error(proc, "templates not found", "cpp/kernel.h.j2", "reinstall")
    assert not (tmp_path / "x").exists()
