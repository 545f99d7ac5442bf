"""The C++ checks of `slamjac verify --cpp` (a C++17 compiler and Eigen 3).

Contract:

* ``header_units(kernels)`` — {header: source}: each generated header included alone (twice:
  #pragma once) and every kernel it defines instantiated for float and double, with plain
  Eigen arguments and every optional output requested (``instantiation``); compiled with
  ``-fsyntax-only`` at FLAGS (-Wall -Wextra -Wpedantic -Wconversion -Werror, C++17), which
  instantiates the templates without generating code (about a second per header).
  scripts/check_generated_cpp.py compiles the same units for the whole output folder.
* ``check_family(out, kernels, inputs, numpy_outputs)`` — compiles those units for one
  family's headers and one driver program for all its kernels (the only full compile, at
  -O0, same warning flags), runs the driver on the samples (written as %.17g text, which
  round-trips doubles exactly) and compares every output with NumPy's within 64·ε·(max|output| + 1)
  per sample (the + 1 for outputs near zero) (the two evaluate the same expressions; the math libraries'
  sin/cos/sqrt differ by an ulp or so, and rounding differences then propagate through a
  few hundred operations). Returns {kernel: "ok" or what failed}, with "header: …" for a
  header that did not compile alone.
* ``find_compiler()`` / ``eigen_include()`` — $CXX, else g++, else clang++; the Eigen folder
  from pkg-config, else /usr/include/eigen3. None when not found.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

FLAGS = ["-std=c++17", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Werror"]
SCALARS = ("float", "double")
AGREEMENT_ULPS = 64


def find_compiler() -> str | None:
    for cxx in (os.environ.get("CXX"), "g++", "clang++"):
        if cxx and shutil.which(cxx):
            return cxx
    return None


def eigen_include() -> str | None:
    candidates = []
    try:
        out = subprocess.run(["pkg-config", "--cflags-only-I", "eigen3"], capture_output=True,
                             text=True, check=True).stdout.split()
        candidates += [o[2:] for o in out if o.startswith("-I")]
    except (OSError, subprocess.CalledProcessError):
        pass
    candidates += ["/usr/include/eigen3", "/usr/local/include/eigen3"]
    for c in candidates:
        if (Path(c) / "Eigen" / "Core").is_file():
            return c
    return None


def cpp_type(shape, kind: str, scalar: str) -> str:
    if kind == "quaternion":
        return f"Eigen::Quaternion<{scalar}>"
    if not shape:
        return scalar
    rows, cols = (list(shape) + [1])[:2]
    return f"Eigen::Matrix<{scalar}, {rows}, {cols}>"


def namespace(k: dict) -> str:
    return k.get("cpp_namespace", "slamjac")


def instantiation(k: dict, scalar: str, tag: str) -> str:
    """A function that calls kernel `k` twice (explicit and deduced scalar) with plain
    arguments and every optional output requested: both instantiate its whole body."""
    params = [f"const {cpp_type(i['shape'], i['kind'], scalar)}& {i['name']}" for i in k["inputs"]]
    optional = [o for o in k["outputs"] if not o["main"]]       # the main output is returned
    params += [f"{cpp_type(o['shape'], o['kind'], scalar)}* {o['name']}" for o in optional]
    args = ", ".join([i["name"] for i in k["inputs"]] + [o["name"] for o in optional])
    ns = namespace(k)
    return (f"[[maybe_unused]] static void {tag}_{k['name']}_{scalar}({', '.join(params)}) {{\n"
            f"  (void){ns}::{k['name']}<{scalar}>({args});\n"
            f"  (void){ns}::{k['name']}({args});\n"
            f"}}")


def header_units(kernels: list[dict]) -> dict[str, str]:
    """{header: source} (see the module doc)."""
    units: dict[str, list[str]] = {}
    for k in kernels:
        lines = units.setdefault(k["cpp_header"], [f'#include "{k["cpp_header"]}"'] * 2)
        for scalar in SCALARS:
            lines.append(instantiation(k, scalar, "use"))
    return {h: "\n".join(lines) + "\n" for h, lines in units.items()}


_DRIVER_HEAD = """\
#include <cstdio>
#include <iostream>
#include <string>
#include <Eigen/Core>
#include <Eigen/Geometry>
{includes}

namespace slamjac_verify {{
template <typename M>
inline void Read(std::istream& in, Eigen::MatrixBase<M>& m) {{
  for (Eigen::Index i = 0; i < m.rows(); ++i)
    for (Eigen::Index j = 0; j < m.cols(); ++j) in >> m(i, j);
}}
inline void Read(std::istream& in, double& v) {{ in >> v; }}
inline void Read(std::istream& in, Eigen::Quaternion<double>& q) {{
  double w = 0, x = 0, y = 0, z = 0;
  in >> w >> x >> y >> z;
  q = Eigen::Quaternion<double>(w, x, y, z);
}}
inline void Put(double v) {{ std::printf("%.17g\\n", v); }}
template <typename M>
inline void Write(const Eigen::MatrixBase<M>& m) {{
  for (Eigen::Index i = 0; i < m.rows(); ++i)
    for (Eigen::Index j = 0; j < m.cols(); ++j) Put(static_cast<double>(m(i, j)));
}}
inline void Write(double v) {{ Put(v); }}
inline void Write(const Eigen::Quaternion<double>& q) {{ Put(q.w()); Put(q.x()); Put(q.y()); Put(q.z()); }}
}}  // namespace slamjac_verify
"""


def _driver_kernel(index: int, k: dict) -> str:
    lines = [f"void Run{index}(std::istream& in, long n) {{", "  for (long s = 0; s < n; ++s) {"]
    for i in k["inputs"]:
        lines.append(f"    {cpp_type(i['shape'], i['kind'], 'double')} in_{i['name']}{{}};")
        lines.append(f"    Read(in, in_{i['name']});")
    optional = [o for o in k["outputs"] if not o["main"]]
    for o in optional:
        lines.append(f"    {cpp_type(o['shape'], o['kind'], 'double')} out_{o['name']};")
    args = [f"in_{i['name']}" for i in k["inputs"]] + [f"&out_{o['name']}" for o in optional]
    lines.append(f"    const auto main_out = {namespace(k)}::{k['name']}<double>({', '.join(args)});")
    for o in k["outputs"]:
        lines.append("    Write(main_out);" if o["main"] else f"    Write(out_{o['name']});")
    lines += ["  }", "}"]
    return "\n".join(lines)


def driver_source(kernels: list[dict]) -> str:
    """One program for all `kernels`: reads 'index n' then n samples of that kernel's inputs
    (row-major, quaternions [w, x, y, z]), prints every output (in kernels.json order,
    row-major), until the end of its input."""
    includes = "\n".join(f'#include "{h}"' for h in sorted({k["cpp_header"] for k in kernels}))
    body = [_DRIVER_HEAD.format(includes=includes), "namespace {", "using namespace slamjac_verify;"]
    body += [_driver_kernel(n, k) for n, k in enumerate(kernels)]
    body.append("}  // namespace\n")
    body.append("int main() {\n  long index = 0, n = 0;\n  while (std::cin >> index >> n) {\n    switch (index) {")
    body += [f"      case {n}: Run{n}(std::cin, n); break;" for n in range(len(kernels))]
    body.append("      default: return 2;\n    }\n  }\n  return 0;\n}\n")
    return "\n".join(body)


def _flat(x) -> list[str]:
    return [f"{v:.17g}" for v in np.asarray(x, dtype=float).reshape(-1)]


def _compile(cmd) -> tuple[int, str]:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    return proc.returncode, proc.stderr


def check_family(out: Path, kernels: list[dict], inputs: list[dict], numpy_outputs: list[tuple],
                 cxx: str | None = None, eigen: str | None = None) -> dict[str, str]:
    """{kernel: verdict} (see the module doc); raises RuntimeError when no compiler or
    Eigen is found."""
    cxx = cxx or find_compiler()
    eigen = eigen or eigen_include()
    if cxx is None:
        raise RuntimeError("no C++ compiler found (set CXX, or install g++ or clang++)")
    if eigen is None:
        raise RuntimeError("Eigen 3 not found (pkg-config eigen3, /usr/include/eigen3)")
    include = str((Path(out) / "cpp" / "include").resolve())
    verdicts = {k["name"]: "ok" for k in kernels}
    with tempfile.TemporaryDirectory(prefix="slamjac-verify-") as tmp:
        tmp = Path(tmp)
        jobs = []
        for n, (header, source) in enumerate(sorted(header_units(kernels).items())):
            unit = tmp / f"header{n}.cpp"
            unit.write_text(source, encoding="utf-8")
            jobs.append((header, [cxx, *FLAGS, "-fsyntax-only", "-I", include, "-isystem", eigen, str(unit)]))
        driver = tmp / "driver.cpp"
        driver.write_text(driver_source(kernels), encoding="utf-8")
        exe = tmp / "driver"
        jobs.insert(0, (None, [cxx, *FLAGS, "-O0", "-I", include, "-isystem", eigen, str(driver), "-o", str(exe)]))
        with ThreadPoolExecutor(max_workers=2) as pool:
            results = list(pool.map(lambda job: (job[0], *_compile(job[1])), jobs))
        for header, rc, err in results:
            if rc != 0 and header is not None:
                first = next((line for line in err.splitlines() if "error" in line), err.strip()[:200])
                for k in kernels:
                    if k["cpp_header"] == header:
                        verdicts[k["name"]] = f"header {header} does not compile alone: {first}"
        rc, err = results[0][1], results[0][2]
        if rc != 0:
            first = next((line for line in err.splitlines() if "error" in line), err.strip()[:200])
            return {name: (v if v != "ok" else f"driver does not compile: {first}") for name, v in verdicts.items()}
        feed = []
        for n, (k, x) in enumerate(zip(kernels, inputs)):
            count = len(next(iter(x.values())))
            feed.append(f"{n} {count}")
            for s in range(count):
                for i in k["inputs"]:
                    feed.extend(_flat(x[i["name"]][s]))
        proc = subprocess.run([str(exe)], input="\n".join(feed) + "\n", capture_output=True, text=True)
        if proc.returncode != 0:
            return {name: f"driver exited with {proc.returncode}" for name in verdicts}
        values = np.array([float(v) for v in proc.stdout.split()])
    pos = 0
    for k, x, outs in zip(kernels, inputs, numpy_outputs):
        count = len(next(iter(x.values())))
        sizes = [int(np.prod(o["shape"])) if o["shape"] else 1 for o in k["outputs"]]
        block = values[pos:pos + count * sum(sizes)].reshape(count, sum(sizes)) if count else np.zeros((0, 0))
        pos += count * sum(sizes)
        col = 0
        for o, size, ref in zip(k["outputs"], sizes, outs):
            got = block[:, col:col + size]
            col += size
            ref = np.asarray(ref, dtype=float).reshape(count, size)
            scale = np.abs(ref).max(axis=1, initial=0.0)
            tol = AGREEMENT_ULPS * np.finfo(float).eps * (scale + 1.0)
            err = np.abs(got - ref).max(axis=1, initial=0.0)
            bad = ~(err <= tol)
            if bad.any() and verdicts[k["name"]] == "ok":
                s = int(np.argmax(np.where(bad, err / tol, -1)))
                verdicts[k["name"]] = (f"{o['name']}: C++ differs from NumPy by {err[s]:.3g} at sample {s} "
                                       f"(tolerance {tol[s]:.3g})")
    return verdicts
