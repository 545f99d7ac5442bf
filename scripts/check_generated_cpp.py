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

Usage: python3 scripts/check_generated_cpp.py [--cxx clang++] [--umbrella-cxx g++]
       [--gen generated] [-j N]  (no compiler option: --cxx g++ --cxx clang++)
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
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="slamjac-hdr-") as tmp:
        jobs = []
        # the umbrella first: its unit is the longest, so it does not finish last alone
        order = sorted(units.items(), key=lambda item: (item[0] != UMBRELLA, item[0]))
        for n, (header, source) in enumerate(order):
            path = Path(tmp) / f"unit{n}.cpp"
            path.write_text(source, encoding="utf-8")
            for cxx in (compilers if header == UMBRELLA else alone):
                jobs.append((header, cxx, [cxx, *FLAGS, "-I", str(include), "-isystem", eigen, str(path)]))

        def run(job):
            header, cxx, cmd = job
            proc = subprocess.run(cmd, capture_output=True, text=True)
            return header, cxx, proc.returncode, proc.stderr

        with ThreadPoolExecutor(max_workers=max(1, args.j)) as pool:
            results = list(pool.map(run, jobs))
    failed = [(h, c, err) for h, c, rc, err in results if rc != 0]
    for header, cxx, err in failed:
        print(f"FAILED {cxx}: {header}\n{err}", file=sys.stderr)
    also = f"; the umbrella also with {', '.join(umbrella_only)}" if umbrella_only else ""
    print(f"check_generated_cpp: {len(units)} headers alone × {len(alone)} compilers "
          f"({', '.join(alone)}){also}; {{float, double}} at {' '.join(FLAGS[2:])}: "
          f"{len(results) - len(failed)} of {len(results)} compiles clean "
          f"in {time.perf_counter() - start:.1f} s")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
