#!/usr/bin/env python3
"""Compile every generated C++ header alone, instantiated for float and double, at the
strictest warning level the project promises: -Wall -Wextra -Wpedantic -Wconversion
-Werror, C++17; and the umbrella header with every kernel instantiated in one unit.

-fsyntax-only instantiates the templates without generating code. Each kernel is
instantiated by two calls with plain Eigen arguments (every Jacobian requested): one naming
the scalar type (Kernel<float>(…)) and one deducing it. The list of headers comes from
generated/kernels.json (one header per kernel, and its linearizations) plus the umbrella
header, so a new family is covered without touching this script. (The other argument
forms — Map, blocks, nullptr, expressions — are compiled by cpp_tests/test_call_forms.cpp,
also at -Wconversion by py_tests/test_cpp_call_forms.py.)

Two kinds of compiler:
* --cxx: compiles each header alone (that it is self-contained: it includes all it uses)
  and the umbrella unit. About a second per header, nearly all of it parsing Eigen.
* --umbrella-cxx: compiles the umbrella unit only. That unit instantiates every kernel
  of every header for both scalars, so it gives the same warnings as the headers one by
  one; what it cannot show is a header that relies on another's includes, which the
  --cxx compilers check. scripts/test.sh passes --cxx clang++ --umbrella-cxx g++ (one
  Eigen parse with g++ instead of one per header: ~40 s of a CI run).

A header's unit compiled by clang++ starts from a precompiled header of the header's own
leading #include block (the standard and Eigen headers it includes before anything else:
two distinct blocks in the committed headers, one PCH each): Eigen's parse is then made once
per block instead of once per header. What the unit sees is unchanged: the header's text
begins with that same block, whose headers are include-guarded, so its own #include lines
become no-ops and every name it uses must still come from what it includes. A header with
anything else before or inside its leading includes (a macro, a quoted include, <cassert>)
is compiled without one, as is every unit with g++ (--no-pch: none at all).

Usage: python3 scripts/check_generated_cpp.py [--cxx clang++] [--umbrella-cxx g++]
       [--gen generated] [-j N] [--no-pch]  (no compiler option: --cxx g++ --cxx clang++)
Exit 1 naming every header × compiler that failed.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # derive/, for its C++ checks
from derive.verify.cpp import FLAGS as STRICT, header_units, instantiation  # noqa: E402

# The per-header units and the instantiation are `slamjac verify --cpp`'s (derive/verify/cpp.py).
FLAGS = [STRICT[0], "-fsyntax-only", *STRICT[1:]]
SCALARS = ("float", "double")
UMBRELLA = "slamjac/slamjac.h"


def eigen_include() -> str:
    try:
        out = subprocess.run(["pkg-config", "--cflags-only-I", "eigen3"], capture_output=True,
                             text=True, check=True).stdout.split()
        if out:
            return out[0][2:]
    except (OSError, subprocess.CalledProcessError):
        pass
    return "/usr/include/eigen3"


# standard headers without an include guard: included twice, they are not a no-op
_UNGUARDED = {"cassert", "assert.h"}


def leading_includes(text: str) -> tuple[str, ...] | None:
    """The <...> headers a header includes before anything else (after comments, blank lines
    and #pragma once), in order; None if that block has anything but such #include lines,
    or an unguarded header, or there is none."""
    names = []
    for line in text.splitlines():
        stripped = line.strip()
        if not stripped or stripped.startswith("//") or stripped == "#pragma once":
            if names and stripped == "#pragma once":
                return None
            continue
        if stripped.startswith("#include <") and stripped.endswith(">"):
            names.append(stripped[len("#include <"):-1])
            continue
        break
    if not names or _UNGUARDED & set(names):
        return None
    return tuple(names)


def is_clang(cxx: str) -> bool:
    try:
        out = subprocess.run([cxx, "--version"], capture_output=True, text=True, timeout=60).stdout
    except (OSError, subprocess.SubprocessError):
        return False
    return "clang" in out.lower()


def translation_units(kernels: list[dict]) -> dict[str, str]:
    """{header: source} — each header included twice (#pragma once) and every kernel it
    defines instantiated for each scalar type, plus the umbrella header with every kernel."""
    units = header_units(kernels)
    umbrella = ['#include "slamjac/slamjac.h"'] + [instantiation(k, s, "all") for k in kernels for s in SCALARS]
    units[UMBRELLA] = "\n".join(umbrella) + "\n"
    return units


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cxx", action="append", default=[],
                    help="compiler of every header alone and the umbrella (repeatable)")
    ap.add_argument("--umbrella-cxx", action="append", default=[],
                    help="compiler of the umbrella unit only (repeatable)")
    ap.add_argument("--gen", type=Path, default=Path(__file__).resolve().parents[1] / "generated")
    ap.add_argument("-j", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--no-pch", action="store_true",
                    help="parse every unit from scratch (no precompiled include block)")
    args = ap.parse_args(argv)
    alone = args.cxx or ([] if args.umbrella_cxx else ["g++", "clang++"])
    umbrella_only = [c for c in args.umbrella_cxx if c not in alone]
    compilers = alone + umbrella_only
    missing = [c for c in compilers if shutil.which(c) is None]
    if missing:
        print(f"check_generated_cpp: compiler not found: {', '.join(missing)} "
              f"(scripts/install.sh --test installs g++ and clang)", file=sys.stderr)
        return 2
    kernels = json.loads((args.gen / "kernels.json").read_text(encoding="utf-8"))
    # the fused linearization kernels (docs/linearization.md), listed under their kernel
    kernels += [lin for k in kernels for lin in k.get("linearizations", ())]
    units = translation_units(kernels)
    include = args.gen / "cpp" / "include"
    eigen = eigen_include()
    clang = {c for c in alone if not args.no_pch and is_clang(c)}
    blocks = {}                       # header → its leading include block (None: no PCH)
    for header in units:
        path = include / header
        blocks[header] = leading_includes(path.read_text(encoding="utf-8")) if (
            header != UMBRELLA and path.is_file()) else None
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="slamjac-hdr-") as tmp, \
            ThreadPoolExecutor(max_workers=max(1, args.j)) as pool:
        def run(job):
            header, cxx, cmd, pch = job
            if pch is not None and pch.result() is not None:
                cmd = [*cmd[:-1], "-include-pch", pch.result(), cmd[-1]]
            proc = subprocess.run(cmd, capture_output=True, text=True)
            return header, cxx, proc.returncode, proc.stderr

        def build_pch(job):
            cmd, out = job
            # a block that does not build alone: its units then compile without it, and
            # report whatever is wrong themselves
            return out if subprocess.run(cmd, capture_output=True).returncode == 0 else None

        jobs = []
        # the umbrella first: its unit is the longest, so it does not finish last alone
        order = sorted(units.items(), key=lambda item: (item[0] != UMBRELLA, item[0]))
        for n, (header, source) in enumerate(order):
            path = Path(tmp) / f"unit{n}.cpp"
            path.write_text(source, encoding="utf-8")
            for cxx in (compilers if header == UMBRELLA else alone):
                jobs.append((header, cxx, [cxx, *FLAGS, "-I", str(include), "-isystem", eigen, str(path)]))
        futures = [pool.submit(run, (*job, None)) for job in jobs if job[0] == UMBRELLA]
        # then one PCH per (compiler, include block), queued before the units that use it
        pchs = {}
        for cxx in sorted(clang):
            for block in sorted({b for b in blocks.values() if b is not None}):
                n = len(pchs)
                source = Path(tmp) / f"block{n}.h"
                source.write_text("".join(f"#include <{name}>\n" for name in block), encoding="utf-8")
                out = str(Path(tmp) / f"block{n}.pch")
                flags = [f for f in FLAGS if f != "-fsyntax-only"]
                pchs[cxx, block] = pool.submit(build_pch, ([cxx, *flags, "-isystem", eigen, "-x", "c++-header",
                                                            str(source), "-o", out], out))
        futures += [pool.submit(run, (*job, pchs.get((job[1], blocks[job[0]]))))
                    for job in jobs if job[0] != UMBRELLA]
        results = [f.result() for f in futures]
    failed = [(h, c, err) for h, c, rc, err in results if rc != 0]
    for header, cxx, err in failed:
        print(f"FAILED {cxx}: {header}\n{err}", file=sys.stderr)
    also = f"; the umbrella also with {', '.join(umbrella_only)}" if umbrella_only else ""
    print(f"check_generated_cpp: {len(units)} headers alone × {len(alone)} compilers "
          f"({', '.join(alone)}){also}; {{float, double}} at {' '.join(FLAGS[2:])}: "
          f"{len(results) - len(failed)} of {len(results)} compiles clean "
          f"({len(pchs)} precompiled include blocks) "
          f"in {time.perf_counter() - start:.1f} s")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
