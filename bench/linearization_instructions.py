#!/usr/bin/env python3
"""Issue 24's instruction target, one command: the fused linearization kernels against the
generated J-kernel plus the best normal-equation product in Eigen, callgrind Ir per call.

    python bench/linearization_instructions.py [--calls 2048] [-j 2]

Builds bench/cpp/linearization_compare.cpp four times (double and float × inline and
noinline, run.py's compiler flags) against generated/cpp/include, runs each build's `check`
(every Eigen case against the fused kernel on all 1024 inputs) and then callgrind on every
case, and prints Markdown (bench/LINEARIZATION.md's tables are this output):

* per kernel and build: fused, J-kernel + rankUpdate, J-kernel + AᵀA, the J-kernel alone,
  and fused / best Eigen; the verdict on issue 24's ≤ 0.7× takes the worse of inline and
  noinline. *inline*: the measured loop bench_CASE per call minus the empty loop's;
  *noinline*: the function kernel_CASE alone (callgrind --toggle-collect, inclusive).
* where the instructions go (noinline builds): the fused kernel's instruction mix
  (run.py's classes: arithmetic / register copies / loads and stores / shuffles / other),
  beside the Eigen path split into its J part (the J-kernel alone, its Jacobians stored)
  and its product part (the best Eigen case minus the J part).

It measures whatever generated/ holds (the kernels are called by their generated names and
argument lists); binaries and callgrind files go to bench/out/linearization/. Needs g++,
valgrind, objdump and Eigen (scripts/install_bench.sh). Exit 1 if a build, a check or a
measurement fails, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("bench_run", ROOT / "bench" / "run.py")
R = importlib.util.module_from_spec(_spec)
sys.modules["bench_run"] = R         # (dataclasses look their module up there)
_spec.loader.exec_module(R)          # run.py's flags, callgrind and instruction-mix helpers

SOURCE = ROOT / "bench" / "cpp" / "linearization_compare.cpp"
OUT = ROOT / "bench" / "out" / "linearization"
KERNELS = [("rep", "ReprojectionErrorSe3Left", "no weight"),
           ("rel", "RelativePoseErrorSe3Right", "no weight"),
           ("imu", "ImuError", "15×15 sqrt_info")]
FORMS = ("fused", "eigen", "plain", "jonly")
TARGET = 0.7


def build(scalar: str, mode: str) -> tuple[Path, str | None, float]:
    exe = OUT / f"linearization_compare_{scalar}_{mode}"
    exe.parent.mkdir(parents=True, exist_ok=True)
    cmd = [R.CXX, *R.CXXFLAGS, f"-DLIN_SCALAR={scalar}", f"-DLIN_NOINLINE={R.MODES[mode]}",
           f"-I{R.INCLUDE}", "-isystem", str(R.EIGEN), str(SOURCE), "-o", str(exe)]
    r = R.run(cmd)
    if r.returncode != 0:
        return exe, f"build {scalar} {mode} failed:\n{(r.stdout + r.stderr)[-3000:]}", 0.0
    r = R.run([str(exe), "check"])
    if r.returncode != 0:
        return exe, f"check {scalar} {mode} failed:\n{r.stdout}{r.stderr}", 0.0
    worst = max(float(line.split()[-1]) for line in r.stdout.splitlines() if line.strip())
    return exe, None, worst


def measure(exe: Path, mode: str, case: str, calls: int) -> tuple[float, dict | None]:
    """Ir per call of `case` (inline: its loop; noinline: its kernel function), and for the
    noinline fused kernels the instruction mix per call."""
    cg = OUT / "callgrind"
    cg.mkdir(parents=True, exist_ok=True)
    out = cg / f"{exe.name}.{case}.out"
    mix = mode == "noinline" and case.endswith("_fused")
    toggle = f"kernel_{case}" if mode == "noinline" else f"bench_{case}"
    total = R.callgrind_total(exe, ["run", case, str(calls)], out, toggle, per_instruction=mix)
    if total == 0:
        raise RuntimeError(f"{exe.name}: {toggle} never entered (was it inlined?)")
    return total / calls, ({k: v / calls for k, v in R.instruction_mix(exe, out).items()} if mix else None)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--calls", type=int, default=2048, help="calls per callgrind run (cycling over 1024 inputs)")
    ap.add_argument("-j", "--jobs", type=int, default=2, help="parallel builds and callgrind runs")
    args = ap.parse_args()
    if args.calls < 1 or args.jobs < 1:
        print("linearization_instructions.py: --calls and --jobs must be positive", file=sys.stderr)
        return 2

    builds = [(s, m) for s in R.SCALARS for m in R.MODES]
    print(f"building {len(builds)} variants of {SOURCE.name} ...", file=sys.stderr)
    with ThreadPoolExecutor(args.jobs) as pool:
        built = dict(zip(builds, pool.map(lambda b: build(*b), builds)))
    failed = [err for _, err, _ in built.values() if err]
    if failed:
        print("\n".join(failed), file=sys.stderr)
        return 1

    jobs = [(b, case) for b in builds
            for case in [f"{k}_{f}" for k, _, _ in KERNELS for f in FORMS] + ["empty"]]
    print(f"callgrind: {len(jobs)} runs ...", file=sys.stderr)
    try:
        with ThreadPoolExecutor(args.jobs) as pool:
            got = dict(zip(jobs, pool.map(lambda j: measure(built[j[0]][0], j[0][1], j[1], args.calls), jobs)))
    except RuntimeError as exc:
        print(exc, file=sys.stderr)
        return 1

    def ir(scalar, mode, case):
        v = got[((scalar, mode), case)][0]
        return v - got[((scalar, mode), "empty")][0] if mode == "inline" else v

    print("Checks, every Eigen case against the fused kernel on all inputs (worst difference / "
          "largest entry): " + ", ".join(f"{s} {m} {built[(s, m)][2]:.2g}" for s, m in builds) + ".\n")
    print("| kernel | scalar | build | fused | J-kernel + rankUpdate | J-kernel + AᵀA | J-kernel alone | fused / best Eigen |")
    print("| --- | --- | --- | ---: | ---: | ---: | ---: | ---: |")
    verdicts = []
    for key, name, weight in KERNELS:
        for scalar in R.SCALARS:
            ratios = {}
            for mode in R.MODES:
                f, e, p, j = (ir(scalar, mode, f"{key}_{form}") for form in FORMS)
                ratios[mode] = f / min(e, p)
                print(f"| {name}, {weight} | {scalar} | {mode} | {f:.0f} | {e:.0f} | {p:.0f} | {j:.0f} | "
                      f"{ratios[mode]:.2f} |")
            worse = max(ratios, key=ratios.get)
            verdicts.append((name, scalar, worse, ratios[worse]))
    print(f"\nIssue 24's target, fused ≤ {TARGET}× (J-kernel + best Eigen product), the worse of inline "
          "and noinline:\n")
    print("| kernel | scalar | worse build | fused / best Eigen | verdict |")
    print("| --- | --- | --- | ---: | --- |")
    for name, scalar, worse, ratio in verdicts:
        print(f"| {name} | {scalar} | {worse} | {ratio:.2f} | {'met' if ratio <= TARGET else 'MISSED'} |")

    print("\nWhere the instructions go (noinline builds, Ir per call). Fused: the kernel's mix "
          "(arithmetic / copies / memory / shuffles / other, run.py's classes). Eigen path: its J part "
          "(the J-kernel alone, Jacobians stored) and its product part (best Eigen case − J part).\n")
    print("| kernel | scalar | fused | fused: arith / copies / memory / shuffles / other | "
          "Eigen: J part + product part | fused / J part |")
    print("| --- | --- | ---: | --- | --- | ---: |")
    for key, name, _ in KERNELS:
        for scalar in R.SCALARS:
            f, mix = got[((scalar, "noinline"), f"{key}_fused")]
            j = ir(scalar, "noinline", f"{key}_jonly")
            best = min(ir(scalar, "noinline", f"{key}_eigen"), ir(scalar, "noinline", f"{key}_plain"))
            cells = " / ".join(f"{mix[c]:.0f}" for c in R.MIX_CLASSES)
            print(f"| {name} | {scalar} | {f:.0f} | {cells} | {j:.0f} + {best - j:.0f} | {f / j:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
