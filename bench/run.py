#!/usr/bin/env python3
"""slamjac benchmarks: one command, `python3 bench/run.py`, writes bench/RESULTS.md.

What it does (bench/README.md explains the method and how to read the tables):
  1. op counts of every generated kernel (generated/kernels.json, the header comments) and of
     SymForce 0.12 generating the same outputs (bench/symforce_ref.py, in bench/.venv);
  2. builds every bench program bench/cpp/<family>_bench.cpp (discovered: adding a family is
     that one file) with g++ -O3 -march=x86-64 against generated/cpp/include, for double and
     float, kernel inlined and not inlined; Ceres autodiff cases in the double builds;
  3. runs each program's own check (every hand-written and autodiff twin against its generated
     kernel, entry by entry, on every input) and refuses to measure a program whose check fails;
  4. counts instructions per call with callgrind (toggle-collect on the measured loop and, not
     inlined, on the kernel function; cross-checked by subtracting a 0-call run) and times
     ns/call with Google Benchmark;
  5. Python: batched NumPy kernels at N = 1, 10³, 10⁵ against a per-point loop and SymForce's
     generated Python (bench/python_bench.py, bench/symforce_ref.py);
  6. times `python3 -m derive generate --out <fresh dir>` (wall time, per-family lines from
     stderr, peak RSS from /usr/bin/time -v);
  7. writes bench/RESULTS.md, bench/instructions.png and bench/out/results.json (with --results
     PATH: PATH and the chart beside it as PATH.png, the committed chart left alone).

Intermediate files go to bench/out/ (gitignored). Exit status: 0 when everything ran, 1 when
a build, a check, a measurement or the generation failed (RESULTS.md says which). A part
whose tools are missing (Ceres, Google Benchmark, the SymForce venv) is skipped and said so.
Install everything with `bash scripts/install_bench.sh`.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import datetime as dt
import hashlib
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "bench"
OUT = BENCH / "out"
INCLUDE = ROOT / "generated" / "cpp" / "include"
KERNELS_JSON = ROOT / "generated" / "kernels.json"
EIGEN = Path(os.environ.get("EIGEN_INCLUDE", "/usr/include/eigen3"))
CXX = os.environ.get("CXX", "g++")
# -fno-ipa-sra: GCC 12 sometimes replaces a flattened kernel call by a call to an IPA-SRA
# clone of the kernel template (seen for PhotometricError<double>: 261 instead of 190 Ir,
# call overhead included); without it `flatten` really puts the whole kernel in kernel_<case>.
CXXFLAGS = ["-std=c++17", "-O3", "-march=x86-64", "-DNDEBUG", "-fno-ipa-sra"]
SCALARS = ["double", "float"]
MODES = {"inline": 0, "noinline": 1}
# A diagnostic build, not a target: noinline again, with GCC's basic-block (SLP) vectoriser
# off, to show how much of a gap to the hand-written twin is that pass's packing (shuffles
# and moves around a few packed multiplies) rather than arithmetic. Generated and hand
# cases only, kernel Ir only.
DIAGNOSTIC = {"noslp": ["-fno-tree-slp-vectorize"]}
VENV_PY = BENCH / ".venv" / "bin" / "python"
HAVE_CERES = Path("/usr/include/ceres/autodiff_cost_function.h").exists()
HAVE_GBENCH = Path("/usr/include/benchmark/benchmark.h").exists()
CHART = BENCH / "instructions.png"


@dataclass(frozen=True)
class Program:
    name: str                 # family
    source: str               # relative to the repository root
    headers: tuple[str, ...] = ()   # generated headers it includes (and measures)


def discover_programs() -> tuple[list[Program], list[str]]:
    """Every bench/cpp/<family>_bench.cpp; one whose generated headers are missing (a family
    that is not on this branch yet) is skipped with a note."""
    programs, skipped = [], []
    for src in sorted((BENCH / "cpp").glob("*_bench.cpp")):
        headers = tuple(re.findall(r'^#include "(slamjac/[^"]+)"', src.read_text(), re.M))
        missing = [h for h in headers if not (INCLUDE / h).exists()]
        if missing:
            skipped.append(f"{rel(src)}: not built, generated header(s) missing: {', '.join(missing)}")
            continue
        programs.append(Program(src.stem.removesuffix("_bench"), rel(src), headers))
    return programs, skipped


# Targets of issue 7: generated ≤ 1.0× its hand twin's instructions/call, ≤ 1/3 of Ceres
# autodiff's; op count ≤ 0.8× SymForce's; Python batched at 10⁵ ≤ 2% of SymForce's
# per-point time; generation ≤ 45 s.
HAND_RATIO = 1.0
AUTODIFF_RATIO = 1 / 3
SYMFORCE_OPS_RATIO = 0.8
PYTHON_RATIO = 0.02
GEN_TIME_TARGET_S = 45.0


# --------------------------------------------------------------------------- helpers

def run(cmd, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, **kw)


def first_line(cmd) -> str:
    try:
        r = run(cmd)
        return (r.stdout or r.stderr).strip().splitlines()[0]
    except (OSError, IndexError):
        return "unavailable"


def rel(p: Path) -> str:
    try:
        return str(p.relative_to(ROOT))
    except ValueError:
        return str(p)


def machine_info() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    eigen = "unknown"
    try:
        macros = (EIGEN / "Eigen/src/Core/util/Macros.h").read_text()
        v = [re.search(rf"#define EIGEN_{k}_VERSION (\d+)", macros).group(1)
             for k in ("WORLD", "MAJOR", "MINOR")]
        eigen = ".".join(v)
    except (OSError, AttributeError):
        pass
    versions = run([sys.executable, "-c",
                    "import sympy, numpy; print(sympy.__version__, numpy.__version__)"],
                   cwd=ROOT).stdout.split()
    head = run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"]).stdout.strip()
    dirty = run(["git", "-C", str(ROOT), "status", "--porcelain", "--",
                 "generated", "derive", "templates"]).stdout.strip()
    ceres = "not installed"
    try:
        v = Path("/usr/include/ceres/version.h").read_text()
        ceres = ".".join(re.search(rf"#define CERES_VERSION_{k} (\d+)", v).group(1)
                         for k in ("MAJOR", "MINOR", "REVISION"))
    except (OSError, AttributeError):
        pass
    gbench = run(["dpkg-query", "-W", "-f=${Version}", "libbenchmark-dev"]).stdout.strip() \
        if HAVE_GBENCH else "not installed"
    venv = "not installed (bash scripts/install_bench.sh)"
    if VENV_PY.exists():
        venv = run([str(VENV_PY), "-c", "import symforce, sympy, numpy, matplotlib; print("
                    "f'SymForce {symforce.__version__}, its SymPy {sympy.__version__}, NumPy "
                    "{numpy.__version__}, matplotlib {matplotlib.__version__}')"]).stdout.strip() or venv
    return {
        "ceres": ceres, "gbench": gbench or "unknown", "venv": venv,
        "date": dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z"),
        "nproc": os.cpu_count(),
        "cpu": cpu,
        "os": f"{platform.system()} {platform.release()}",
        "compiler": first_line([CXX, "--version"]),
        "flags": " ".join(CXXFLAGS),
        "valgrind": first_line(["valgrind", "--version"]),
        "eigen": eigen,
        "python": platform.python_version(),
        "sympy": versions[0] if len(versions) == 2 else "unavailable",
        "numpy": versions[1] if len(versions) == 2 else "unavailable",
        "git": head + (" (derive/, templates/ or generated/ modified)" if dirty else ""),
    }


# --------------------------------------------------------------------------- op counts

def op_counts() -> tuple[list[dict], list[str]]:
    problems = []
    try:
        listing = json.loads(KERNELS_JSON.read_text())
    except (OSError, ValueError) as exc:
        return [], [f"cannot read {rel(KERNELS_JSON)}: {exc}"]
    rows = []
    for k in listing:
        header = INCLUDE / k.get("cpp_header", "")
        comment = None
        try:
            m = re.search(r"Op count:\s*(\d+)", header.read_text())
            comment = int(m.group(1)) if m else None
        except OSError:
            problems.append(f"{k['name']}: header {rel(header)} missing")
        row = {"name": k["name"], "family": k.get("family"), "op_count": k.get("op_count"),
               "header_op_count": comment}
        if comment is not None and comment != k.get("op_count"):
            problems.append(f"{k['name']}: kernels.json says {k.get('op_count')} ops, "
                            f"the header comment {comment} (generated/ is stale?)")
        rows.append(row)
    return rows, problems


# --------------------------------------------------------------------------- build

def binary(prog: Program, scalar: str, mode: str) -> Path:
    return OUT / "bin" / f"{prog.name}_bench_{scalar}_{mode}"


def build(prog: Program, scalar: str, mode: str) -> dict:
    exe = binary(prog, scalar, mode)
    exe.parent.mkdir(parents=True, exist_ok=True)
    diagnostic = mode in DIAGNOSTIC
    ceres = HAVE_CERES and scalar == "double" and not diagnostic
    gbench = HAVE_GBENCH and not diagnostic
    cmd = [CXX, *CXXFLAGS, *DIAGNOSTIC.get(mode, []), f"-DBENCH_SCALAR={scalar}",
           f"-DBENCH_NOINLINE={MODES.get(mode, 1)}",
           f"-DBENCH_CERES={int(ceres)}", f"-DBENCH_GBENCH={int(gbench)}",
           f"-I{INCLUDE}", f"-I{EIGEN}", f"-I{BENCH / 'cpp'}", str(ROOT / prog.source),
           "-o", str(exe)]
    cmd += (["-lceres", "-lglog"] if ceres else []) + (["-lbenchmark", "-lpthread"] if gbench else [])
    r = run(cmd)
    return {"ok": r.returncode == 0, "cmd": " ".join(cmd), "log": (r.stdout + r.stderr)[-4000:]}


# --------------------------------------------------------------------------- callgrind

def callgrind_total(exe: Path, args: list[str], out: Path, toggle: str | None,
                    per_instruction: bool = False) -> int:
    cmd = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}"]
    if per_instruction:                 # same totals, plus the cost of every instruction
        cmd += ["--dump-instr=yes"]
    if toggle:
        cmd += ["--collect-atstart=no", f"--toggle-collect={toggle}"]
    r = run(cmd + [str(exe), *args])
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} {exe.name} {' '.join(args)} failed "
                           f"({r.returncode}): {r.stderr.strip()[-800:]}")
    for line in out.read_text().splitlines():
        if line.startswith("totals:") or line.startswith("summary:"):
            return int(line.split()[1])
    raise RuntimeError(f"no totals in {out}")


def measure_case(exe: Path, case: str, mode: str, calls: int) -> dict:
    cg = OUT / "callgrind"
    cg.mkdir(parents=True, exist_ok=True)
    stem = f"{exe.name}.{case}"
    res = {}
    if mode in DIAGNOSTIC:
        res["kernel"] = callgrind_total(exe, ["run", case, str(calls)], cg / f"{stem}.kernel.out",
                                        f"kernel_{case}") / calls
        return res
    loop = callgrind_total(exe, ["run", case, str(calls)], cg / f"{stem}.loop.out",
                           f"bench_loop_{case}")
    res["loop"] = loop / calls
    if mode == "noinline":
        kern = callgrind_total(exe, ["run", case, str(calls)], cg / f"{stem}.kernel.out",
                               f"kernel_{case}", per_instruction=True)
        if kern == 0:
            raise RuntimeError(f"{exe.name}: kernel_{case} never entered (was it inlined?)")
        res["kernel"] = kern / calls
        res["mix"] = {k: v / calls for k, v in
                      instruction_mix(exe, cg / f"{stem}.kernel.out").items()}
    full = callgrind_total(exe, ["run", case, str(calls)], cg / f"{stem}.full.out", None)
    zero = callgrind_total(exe, ["run", case, "0"], cg / f"{stem}.zero.out", None)
    res["baseline"] = (full - zero) / calls
    return res


def disassembly_stats(exe: Path, symbols: list[str]) -> dict:
    """Static size of each function: instructions, divisions, square roots, calls."""
    r = run(["objdump", "-d", "--no-show-raw-insn", str(exe)])
    stats, cur = {}, None
    for line in r.stdout.splitlines():
        m = re.match(r"^[0-9a-f]+ <([^>]+)>:$", line)
        if m:
            cur = m.group(1) if m.group(1) in symbols else None
            if cur:
                stats[cur] = {"instructions": 0, "div": 0, "sqrt": 0, "call": 0}
            continue
        if cur and re.match(r"^\s+[0-9a-f]+:\s+\S", line):
            mnem = line.split(":", 1)[1].split()[0]
            if mnem.startswith("nop"):
                continue
            s = stats[cur]
            s["instructions"] += 1
            s["div"] += mnem.startswith("div") and mnem[3:] in ("sd", "ss", "pd", "ps")
            s["sqrt"] += mnem.startswith("sqrt")
            s["call"] += mnem.startswith("call")
    return stats


# Classes of the instruction mix (diagnostic table): what a gap to the hand-written twin is
# made of. "arithmetic": floating-point +, −, ×, ÷, √, and the bitwise and/xor on them (a
# sign flip, an absolute value, or zeroing a register: xorps x, x); "copies": register-to-register moves; "memory": loads and stores
# (rep stos counts once per element it writes, as callgrind counts it); "shuffles": lane
# moves around packed operations; "other": calls, compares, branches, stack, and the
# instructions of called library functions.
MIX_CLASSES = ("arithmetic", "copies", "memory", "shuffles", "other")
_ARITH = re.compile(r"^(v?(add|sub|mul|div|sqrt|min|max)(ss|sd|ps|pd)|v?(xor|and|andn|or)(ps|pd)|cvt\w+)$")
_SHUFFLE = re.compile(r"^v?(unpck\w+|shufp\w|pshuf\w+|movlhps|movhlps|movddup|movsh?dup|insertps|blend\w*|perm\w*)$")


def instruction_class(mnemonic: str, operands: str) -> str:
    if _ARITH.match(mnemonic):
        return "arithmetic"
    if _SHUFFLE.match(mnemonic):
        return "shuffles"
    if mnemonic.startswith("rep") or mnemonic.startswith("stos"):
        return "memory"
    if mnemonic.startswith("mov") or mnemonic.startswith("vmov"):
        if "(" in operands:
            return "memory"
        return "copies" if "$" not in operands else "other"
    return "other"


def instruction_mix(exe: Path, callgrind_out: Path) -> dict:
    """Instructions executed, by class (MIX_CLASSES): callgrind's per-instruction costs
    (--dump-instr=yes) joined with objdump's mnemonics of the executable."""
    classes = {}
    for line in run(["objdump", "-d", "--no-show-raw-insn", str(exe)]).stdout.splitlines():
        m = re.match(r"^\s+([0-9a-f]+):\s+(\S+)\s*(.*)$", line)
        if m:
            mnemonic, operands = m.group(2), m.group(3)
            if mnemonic in ("rep", "repz", "repnz") and operands:
                mnemonic = operands.split()[0]
            classes[int(m.group(1), 16)] = instruction_class(mnemonic, operands)
    mix = dict.fromkeys(MIX_CLASSES, 0)
    objects, current, addr, skip = {}, None, 0, False
    position = re.compile(r"^(0x[0-9a-f]+|[+-]\d+|\*)$")
    for line in callgrind_out.read_text().splitlines():
        if line.startswith(("ob=", "cob=")):      # names are given once, by either
            m = re.match(r"^c?ob=\((\d+)\)\s*(.*)$", line)
            if m:
                if m.group(2):
                    objects[m.group(1)] = m.group(2)
                if line.startswith("ob="):
                    current = objects.get(m.group(1))
            continue
        if line.startswith("calls="):
            skip = True                 # the next cost line is the call's inclusive cost
            continue
        toks = line.split()
        if len(toks) < 3 or not position.match(toks[0]):
            continue
        a = toks[0]
        addr = int(a, 16) if a.startswith("0x") else addr + int(a) if a[0] in "+-" else addr
        if skip:
            skip = False
            continue
        ours = current is not None and Path(current).name == exe.name
        mix[classes.get(addr, "other") if ours else "other"] += int(toks[2])
    return mix


# --------------------------------------------------------------------------- timing

def time_program(exe: Path, inputs: int, min_time: float, repeats: int) -> tuple[dict, str | None]:
    """ns/call of every case: Google Benchmark runs the measured loop over all inputs per
    iteration; the median of `repeats` repetitions, divided by the number of inputs."""
    r = run([str(exe), "time", "--benchmark_format=json", f"--benchmark_min_time={min_time}",
             f"--benchmark_repetitions={repeats}", "--benchmark_report_aggregates_only=true"])
    if r.returncode != 0:
        return {}, f"{exe.name} time failed ({r.returncode}): {r.stderr.strip()[-500:]}"
    try:
        data = json.loads(r.stdout)
    except ValueError as exc:
        return {}, f"{exe.name} time: unreadable output ({exc})"
    out = {}
    for b in data.get("benchmarks", []):
        if b.get("aggregate_name") == "median":
            scale = {"ns": 1.0, "us": 1e3, "ms": 1e6, "s": 1e9}[b.get("time_unit", "ns")]
            out[b["run_name"]] = b["real_time"] * scale / inputs
    return out, None


# --------------------------------------------------------------------------- Python and SymForce

def run_json_script(python: Path | str, script: Path, out: Path, args=()) -> tuple[dict | None, str | None]:
    cmd = [str(python), str(script), "--out", str(out), *args]
    r = run(cmd, cwd=ROOT)
    if r.returncode != 0:
        return None, f"{rel(script)} failed ({r.returncode}): {(r.stderr or r.stdout).strip()[-1500:]}"
    return json.loads(out.read_text()), None


# --------------------------------------------------------------------------- generation

# Progress lines of `generate` ("slamjac: [3/8] line: 6 kernels derived in 7.7 s; audit of
# line: 15 formulas in 2.6 s", "… audit of imu (part 1/2): 34 formulas in 10.0 s") and of
# NO_AUDIT ("line: 6 kernels derived in 7.7 s"): searched, not anchored.
FAMILY_LINE = re.compile(r"(?:^|\] )([A-Za-z_]\w*): (\d+) kernels? derived in ([\d.]+) s")
AUDIT_LINE = re.compile(r"audit of (\w+)(?: \(part \d+/\d+\))?: \d+ formulas? in ([\d.]+) s")
RENDER_LINE = re.compile(r"^rendered (\d+) files.* in ([\d.]+) s$")


# The same pipeline steps as `generate` minus the audit, through derive.pipeline's functions
# (an internal API: if it changes, this run reports its own failure). Separates the audit's cost
# and still gives a timing when `generate` fails.
NO_AUDIT = """
import sys, time
from pathlib import Path
from derive import output, pipeline
results = []
for f in pipeline.select_families(None):
    results.append(pipeline.build_family(f))
    print(f"{f}: {len(results[-1].irs)} kernels derived in {results[-1].seconds:.1f} s",
          file=sys.stderr, flush=True)
start = time.perf_counter()
files = pipeline.render_files([pipeline.render_family(r) for r in results])
output.write_tree(files, Path(sys.argv[1]))
print(f"rendered {len(files)} files in {time.perf_counter() - start:.1f} s", file=sys.stderr, flush=True)
"""


REFERENCE = BENCH / "reference_workload.py"
REFERENCE_LINE = re.compile(r"reference workload \d+/\d+: ([\d.]+) s wall, ([\d.]+) s CPU")


def time_reference_workload() -> dict | None:
    """bench/reference_workload.py (a fixed SymPy workload, 3 repetitions) run right after
    a generation, so both see the same machine and load: {"wall_s", "cpu_s"} summed."""
    r = run([sys.executable, str(REFERENCE)], cwd=ROOT)
    found = [REFERENCE_LINE.search(line) for line in r.stdout.splitlines()]
    found = [m for m in found if m]
    if r.returncode or not found:
        return None
    return {"wall_s": sum(float(m.group(1)) for m in found), "cpu_s": sum(float(m.group(2)) for m in found)}


def time_generation(repeats: int, no_audit: bool = False) -> list[dict]:
    """no_audit: time derive + render without the audit (NO_AUDIT) instead of `generate`."""
    gen = OUT / "gen"
    gen.mkdir(parents=True, exist_ok=True)
    have_time = Path("/usr/bin/time").exists()
    runs = []
    for i in range(repeats):
        target = gen / f"run{i}"
        shutil.rmtree(target, ignore_errors=True)
        timefile = gen / f"run{i}.time.txt"
        # --no-cache: a full derivation every time (the derivation cache would time hits)
        base = [sys.executable, "-m", "derive", "generate", "--no-cache", "--out", str(target)]
        if no_audit:
            base = [sys.executable, "-c", NO_AUDIT, str(target)]
        if have_time:
            cmd = ["/usr/bin/time", "-v", "-o", str(timefile), *base]
        else:   # fallback: peak RSS of the child through getrusage in a wrapper process
            cmd = [sys.executable, "-c",
                   "import resource, subprocess, sys\n"
                   "rc = subprocess.call(sys.argv[2:])\n"
                   "open(sys.argv[1], 'w').write('Maximum resident set size (kbytes): %d\\n'"
                   " % resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
                   "sys.exit(rc)", str(timefile), *base]
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
        start = time.perf_counter()
        r = run(cmd, cwd=ROOT)
        wall = time.perf_counter() - start
        families, audits, render = {}, {}, None
        for line in r.stderr.splitlines():
            if m := FAMILY_LINE.search(line.strip()):
                families[m.group(1)] = float(m.group(3))
            if m := AUDIT_LINE.search(line.strip()):
                audits[m.group(1)] = audits.get(m.group(1), 0.0) + float(m.group(2))
            if m := RENDER_LINE.match(line.strip()):
                render = float(m.group(2))
        rss_kb, cpu_s = None, None
        try:
            text = timefile.read_text()
            if m := re.search(r"Maximum resident set size \(kbytes\): (\d+)", text):
                rss_kb = int(m.group(1))
            times = [float(m.group(1)) for m in re.finditer(r"(?:User|System) time \(seconds\): ([\d.]+)", text)]
            cpu_s = sum(times) if len(times) == 2 else None
        except OSError:
            pass
        reference = time_reference_workload()
        files = sum(1 for p in target.rglob("*") if p.is_file()) if target.exists() else 0
        runs.append({"run": i + 1, "no_audit": no_audit, "wall_s": wall, "exit": r.returncode,
                     "load": load, "families": families, "audits": audits, "render_s": render, "peak_rss_kb": rss_kb, "files": files,
                     "cpu_s": cpu_s, "reference": reference,
                     "stderr_tail": r.stderr.strip().splitlines()[-3:] if r.returncode else []})
        shutil.rmtree(target, ignore_errors=True)
    return runs


# --------------------------------------------------------------------------- report

def mark(value, target) -> str:
    if value is None:
        return "—"
    text = f"{value:.1f}" if isinstance(value, float) and value != int(value) else f"{value:g}"
    if target is None:
        return text
    return f"{text} {'✓' if value <= target else '✗'}"


def header_digest(path: Path) -> str:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()[:12]
    except OSError:
        return "missing"


def generation_table(runs: list[dict], have_time: bool, target: bool) -> list[str]:
    """Per family: the derivation (and code generation) job's seconds and its audit's
    (the jobs run in parallel at -j > 1, so they add up to more than the wall time)."""
    L = []
    fams = sorted({f for r in runs for f in r["families"]} | {f for r in runs for f in r.get("audits", {})})
    with_audit = any(r.get("audits") for r in runs)
    cols = [f"{f} derive{' / audit' if with_audit else ''} (s)" for f in fams]
    L.append("| run | wall (s) | CPU (s) | reference wall / CPU (s) | wall ÷ reference wall | " +
             " | ".join(cols) + " | render (s) | peak RSS (MiB) | files | exit | load before |")
    L.append("| ---: | ---: | ---: | ---: | ---: | " + " | ".join("---:" for _ in fams) +
             " | ---: | ---: | ---: | ---: | ---: |")

    def cell(r, f):
        d = f"{r['families'][f]:.1f}" if f in r["families"] else "—"
        if not with_audit:
            return d
        a = r.get("audits", {}).get(f)
        return f"{d} / {'—' if a is None else format(a, '.1f')}"

    for r in runs:
        rss = f"{r['peak_rss_kb'] / 1024:.0f}" if r["peak_rss_kb"] else "—"
        render_s = f"{r['render_s']:.1f}" if r["render_s"] is not None else "—"
        ref = r.get("reference")
        ref_cell = f"{ref['wall_s']:.2f} / {ref['cpu_s']:.2f}" if ref else "—"
        ratio = f"{r['wall_s'] / ref['wall_s']:.2f}" if ref else "—"
        cpu = f"{r['cpu_s']:.1f}" if r.get("cpu_s") is not None else "—"
        L.append(f"| {r['run']} | {r['wall_s']:.2f} | {cpu} | {ref_cell} | {ratio} | " +
                 " | ".join(cell(r, f) for f in fams) +
                 f" | {render_s} | {rss} | {r['files']} | {r['exit']} | "
                 f"{'—' if r['load'] is None else format(r['load'], '.1f')} |")
    walls = [r["wall_s"] for r in runs]
    ok = all(r["exit"] == 0 for r in runs)
    med = statistics.median(walls)
    verdict = ""
    if target:
        verdict = (f"; target ≤ {GEN_TIME_TARGET_S:g} s: "
                   f"{'✓' if ok and med <= GEN_TIME_TARGET_S else '✗'}"
                   f"{'' if ok else ' (generation FAILED, see Problems)'}")
    refs = [r["reference"]["wall_s"] for r in runs if r.get("reference")]
    L.append("")
    if refs:
        L.append(f"As a ratio to the reference workload (bench/reference_workload.py, a fixed "
                 f"SymPy job timed right after each run on the same machine): median "
                 f"{statistics.median(r['wall_s'] / r['reference']['wall_s'] for r in runs if r.get('reference')):.2f}× "
                 f"its wall time (reference median {statistics.median(refs):.2f} s). The ratio, "
                 f"not the seconds, is what compares across machines.")
        L.append("")
    L.append(f"Median wall time {med:.2f} s (min {min(walls):.2f}, max {max(walls):.2f}) over "
             f"{len(runs)} runs{verdict}. Peak RSS "
             f"{max((r['peak_rss_kb'] or 0) for r in runs) / 1024:.0f} MiB "
             f"({'/usr/bin/time -v' if have_time else 'getrusage wrapper'}).")
    L.append("")
    return L


def fmt(v, digits=0) -> str:
    if v is None:
        return "—"
    return f"{v:.{digits}f}"


def ratio_cell(a, b, target=None) -> str:
    if not a or not b:
        return "—"
    r = a / b
    return f"{r:.2f}" + ("" if target is None else (" ✓" if r <= target + 1e-12 else " ✗"))


def comparisons(results: dict) -> list[dict]:
    """One row per (generated case, scalar): its hand and autodiff twins' numbers."""
    rows = []
    cases = results["cases"]
    for g in cases:
        if g["kind"] != "generated":
            continue
        twins = {k: next((c for c in cases if c["kind"] == k and c["twin"] == g["case"]
                          and c["scalar"] == g["scalar"] and c["program"] == g["program"]), None)
                 for k in ("hand", "autodiff")}
        rows.append({"gen": g, **twins})
    return rows


def ir_of(c, key=("noinline", "kernel")):
    return None if c is None else c.get(key[0], {}).get(key[1])


def render(results: dict) -> str:
    m = results["machine"]
    L = []
    A = L.append
    A("# slamjac benchmark results")
    A("")
    A("Written by `python3 bench/run.py` — do not edit; see bench/README.md for the method.")
    A("")
    A("## Machine")
    A("")
    A("| | |")
    A("| --- | --- |")
    for key, label in [("date", "date"), ("cpu", "CPU"), ("nproc", "nproc"), ("os", "OS"),
                       ("compiler", "compiler"), ("flags", "flags"), ("valgrind", "valgrind"),
                       ("eigen", "Eigen"), ("ceres", "Ceres"), ("gbench", "Google Benchmark"),
                       ("python", "Python"), ("sympy", "SymPy"), ("numpy", "NumPy"),
                       ("venv", "bench venv"), ("git", "git HEAD")]:
        A(f"| {label} | {m.get(key, '—')} |")
    A(f"| calls per callgrind measurement | {results['calls']} (cycling over {results['inputs']} inputs) |")
    A("")

    rows = comparisons(results)
    A("## Summary against the targets")
    A("")
    A("Instructions/call are callgrind's `Ir` of the not-inlined kernel function (*noinline: kernel*) "
      "and of the inlined kernel (*inline: net*); the verdict takes the worse of the two.")
    A("")
    A("| target | kernel | scalar | measured | verdict |")
    A("| --- | --- | --- | --- | --- |")
    for r in rows:
        g = r["gen"]
        for kind, target, label in (("hand", HAND_RATIO, "≤ 1.0× hand-written"),
                                    ("autodiff", AUTODIFF_RATIO, "≤ ⅓ Ceres autodiff")):
            t = r[kind]
            if t is None:
                continue
            ratios = []
            for key in (("noinline", "kernel"), ("inline", "net")):
                a, b = ir_of(g, key), ir_of(t, key)
                if a and b:
                    ratios.append((key, a, b, a / b))
            if not ratios:
                A(f"| instructions/call {label} | {g['kernel']} | {g['scalar']} | not measured | — |")
                continue
            worst = max(x[3] for x in ratios)
            shown = "; ".join(f"{k[0]} {a:.0f} / {b:.0f} = {q:.2f}" for k, a, b, q in ratios)
            verdict = "met" if worst <= target + 1e-12 else f"MISSED ({worst:.2f}×)"
            A(f"| instructions/call {label} | {g['kernel']} | {g['scalar']} | {shown} | {verdict} |")
    sf = results.get("symforce") or {}
    for row in results["ops"]:
        ref = sf.get("kernels", {}).get(row["name"])
        if ref and ref.get("ops"):
            q = row["op_count"] / ref["ops"]
            verdict = "met" if q <= SYMFORCE_OPS_RATIO else f"MISSED ({q:.2f}×)"
            A(f"| op count ≤ 0.8× SymForce | {row['name']} | — | {row['op_count']} / {ref['ops']} = {q:.2f} | {verdict} |")
    py = results.get("python") or {}
    for name, ref in sf.get("kernels", {}).items():
        ours = py.get("kernels", {}).get(name, {}).get("batched", {}).get("100000")
        theirs = ref.get("python_ns")
        if ours and theirs:
            q = ours / theirs
            verdict = "met" if q <= PYTHON_RATIO else f"MISSED ({100 * q:.1f} %)"
            A(f"| Python batched N = 10⁵ ≤ 2% of SymForce per point | {name} | float64 | "
              f"{ours:.0f} ns / {theirs:.0f} ns = {100 * q:.2f} % | {verdict} |")
    runs = results["generation"]
    if runs:
        med = statistics.median(r["wall_s"] for r in runs)
        ok = all(r["exit"] == 0 for r in runs)
        verdict = "FAILED to run" if not ok else (
            "met" if med <= GEN_TIME_TARGET_S else f"MISSED by {med - GEN_TIME_TARGET_S:.1f} s")
        A(f"| generation ≤ {GEN_TIME_TARGET_S:g} s (median wall) | all | — | {med:.2f} s | {verdict} |")
    A("")

    if results["problems"]:
        A("## Problems")
        A("")
        for p in results["problems"]:
            A(f"- {p}")
        A("")
    if results.get("notes"):
        A("## Notes")
        A("")
        for p in results["notes"]:
            A(f"- {p}")
        A("")

    A("## Generated vs hand-written vs Ceres autodiff")
    A("")
    A("Instructions per call (*noinline: kernel*, callgrind) and ns per call (Google Benchmark, "
      "median of the repetitions, *noinline* build: loop and call included). Every twin was checked "
      "against the generated kernel on all inputs before it was measured. Ceres is double only.")
    A("")
    A("| kernel | scalar | Ir generated | Ir hand | gen / hand | Ir autodiff | gen / autodiff | "
      "ns generated | ns hand | ns autodiff |")
    A("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in rows:
        g, h, a = r["gen"], r["hand"], r["autodiff"]
        ns = lambda c: None if c is None else c.get("time_ns", {}).get("noinline")
        A(f"| {g['kernel']} | {g['scalar']} | {fmt(ir_of(g))} | {fmt(ir_of(h))} | "
          f"{ratio_cell(ir_of(g), ir_of(h), HAND_RATIO) if h else '—'} | {fmt(ir_of(a))} | "
          f"{ratio_cell(ir_of(g), ir_of(a), AUTODIFF_RATIO) if a else '—'} | "
          f"{fmt(ns(g), 1)} | {fmt(ns(h), 1)} | {fmt(ns(a), 1)} |")
    A("")
    if results.get("chart"):
        A(f"![instructions per call]({results['chart']})")
        A("")

    A("### Diagnostic: the same without GCC's SLP vectoriser")
    A("")
    A("Not a target; the verdicts above use the flags in the machine table. The *noinline* build "
      f"again with `{' '.join(DIAGNOSTIC['noslp'])}` added, kernel Ir per call, for the kernels that "
      "have a hand-written twin. Where *gen / hand* is below 1 here but not above, the gap is that "
      "pass's packing (shuffles and moves around a few packed operations), not more arithmetic.")
    A("")
    A("| kernel | scalar | Ir generated | Ir hand | gen / hand | gen / hand with SLP |")
    A("| --- | --- | ---: | ---: | ---: | ---: |")
    for r in rows:
        g, h = r["gen"], r["hand"]
        if not h:
            continue
        key = ("noslp", "kernel")
        A(f"| {g['kernel']} | {g['scalar']} | {fmt(ir_of(g, key))} | {fmt(ir_of(h, key))} | "
          f"{ratio_cell(ir_of(g, key), ir_of(h, key), HAND_RATIO)} | "
          f"{ratio_cell(ir_of(g), ir_of(h), HAND_RATIO)} |")
    A("")

    A("### Diagnostic: where the instructions go")
    A("")
    A("Not a target. The *noinline* kernel's instructions per call by class, from callgrind's "
      "per-instruction counts joined with `objdump`: *arith* floating-point +, −, ×, ÷, √ and the "
      "bitwise and/xor on them (sign flips, absolute values, zeroing a register); *copies* register-to-register moves; *memory* loads and stores (`rep stos`, "
      "Eigen's setZero, counts once per 8 bytes it writes); *shuffles* lane moves around packed "
      "operations; *other* calls, compares, branches, stack, and called library code. Packed "
      "arithmetic counts once per instruction, whatever its lanes do.")
    A("")
    A("| kernel | scalar | generated: arith / copies / memory / shuffles / other | "
      "hand: arith / copies / memory / shuffles / other | gen / hand |")
    A("| --- | --- | --- | --- | ---: |")
    for r in rows:
        g, h = r["gen"], r["hand"]
        if not h:
            continue
        gm, hm = g.get("noinline", {}).get("mix"), h.get("noinline", {}).get("mix")
        if not gm or not hm:
            continue
        cells = [" / ".join(fmt(m.get(k)) for k in MIX_CLASSES) for m in (gm, hm)]
        A(f"| {g['kernel']} | {g['scalar']} | {cells[0]} | {cells[1]} | "
          f"{ratio_cell(ir_of(g), ir_of(h), HAND_RATIO)} |")
    A("")

    A("## Op counts (after CSE)")
    A("")
    A("Ours: `generated/kernels.json` `op_count` (= the header's `Op count:` comment), residual and every "
      "Jacobian together. SymForce: SymForce 0.12 generating the same outputs from the same inputs "
      "(bench/symforce_ref.py), its CSE output counted by *our* counter (`derive/codegen/opcount.py` "
      "`count_expr`, one op per +, −, ×, ÷, negation, call; xⁿ = n − 1 products); SymForce's own "
      "`total_ops` (SymPy's `count_ops`) for reference.")
    A("")
    A("| kernel | family | ours | header | SymForce (our counter) | ours / SymForce | SymForce's own count | what SymForce generates |")
    A("| --- | --- | ---: | ---: | ---: | ---: | ---: | --- |")
    for row in results["ops"]:
        ref = sf.get("kernels", {}).get(row["name"], {})
        A(f"| {row['name']} | {row['family']} | {row['op_count']} | "
          f"{row['header_op_count'] if row['header_op_count'] is not None else '—'} | "
          f"{ref.get('ops', '')} | {ratio_cell(row['op_count'], ref.get('ops'), SYMFORCE_OPS_RATIO) if ref.get('ops') else ''} | "
          f"{ref.get('symforce_total_ops', '')} | {ref.get('what', '')} |")
    A("")

    A("## Python (ns per point, float64)")
    A("")
    if not py:
        A("not measured" + (f": {results.get('python_error')}" if results.get("python_error") else ""))
    else:
        A("*batched N*: one call of the generated NumPy kernel on N points (leading batch dimension), "
          "time / N. *loop*: the same kernel called once per point on single points (300 points). "
          "*SymForce*: SymForce's generated Python function for the same outputs, one call per point "
          "(it is scalar code). Best of several repeats (timeit).")
        A("")
        A("| kernel | batched N = 1 | batched N = 10³ | batched N = 10⁵ | loop | SymForce per point | N = 10⁵ / SymForce |")
        A("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
        for name, d in py.get("kernels", {}).items():
            b = d.get("batched", {})
            theirs = sf.get("kernels", {}).get(name, {}).get("python_ns")
            q = f"{100 * b['100000'] / theirs:.2f} %" if theirs and b.get("100000") else ""
            A(f"| {name} | {fmt(b.get('1'))} | {fmt(b.get('1000'), 1)} | {fmt(b.get('100000'), 1)} | "
              f"{fmt(d.get('loop'))} | {fmt(theirs)} | {q} |")
    A("")

    A("## Instructions per call (callgrind `Ir`, residual + all Jacobians)")
    A("")
    A("*loop*: instructions of the measured loop function per call (the kernel plus the loop's own "
      "overhead, which the *baseline* case `empty` measures alone). *inline: net*: *loop* minus "
      "`empty`'s *loop*, the inlined kernel's share. *kernel*: the `noinline` kernel function alone "
      "(its body and `ret`, and what it calls). *0-call diff*: (whole program with N calls − whole "
      "program with 0 calls) / N, a cross-check of *loop*. Static columns are from `objdump` of the "
      "noinline kernel function. *ns*: Google Benchmark, per call, inline / noinline build.")
    A("")
    for scalar in SCALARS:
        A(f"### {scalar}")
        A("")
        A("| program | case | kind | kernel | inline: loop | inline: net | noinline: loop | "
          "noinline: kernel | 0-call diff inline / noinline | static instrs | divs | calls | ns inline / noinline |")
        A("| --- | --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
        for c in results["cases"]:
            if c["scalar"] != scalar:
                continue
            inl, noi = c.get("inline", {}), c.get("noinline", {})
            st = c.get("static", {})
            tn = c.get("time_ns", {})
            A(f"| {c['program']} | {c['case']} | {c['kind']} | {c['kernel']} | {mark(inl.get('loop'), None)} | "
              f"{mark(inl.get('net'), None)} | {mark(noi.get('loop'), None)} | {mark(noi.get('kernel'), None)} | "
              f"{mark(inl.get('baseline'), None)} / {mark(noi.get('baseline'), None)} | "
              f"{st.get('instructions', '—')} | {st.get('div', '—')} | {st.get('call', '—')} | "
              f"{fmt(tn.get('inline'), 1)} / {fmt(tn.get('noinline'), 1)} |")
        A("")

    A("## Generation time (`python3 -m derive generate --out <fresh dir>`)")
    A("")
    if not results["generation"]:
        A("not measured (--skip-gen)")
        A("")
    else:
        L += generation_table(results["generation"], results["have_time"], target=True)
    if results.get("generation_noaudit"):
        A("### Breakdown: the same without the audit")
        A("")
        A("Every family's `pipeline.build_family`, then `pipeline.render_family` and "
          "`pipeline.render_files` (no audit) and `output.write_tree`, in a fresh process (NO_AUDIT in bench/run.py). The "
          "difference from the table above is the audit's cost.")
        A("")
        L += generation_table(results["generation_noaudit"], results["have_time"], target=False)

    A("## Measured sources")
    A("")
    A("| file | sha256 (first 12) |")
    A("| --- | --- |")
    for name, digest in results["digests"].items():
        A(f"| {name} | {digest} |")
    A("")
    return "\n".join(L)


# --------------------------------------------------------------------------- main

def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=20000, help="kernel calls per callgrind measurement")
    ap.add_argument("--gen-repeats", type=int, default=3, help="generation runs to time")
    ap.add_argument("--skip-gen", action="store_true", help="do not time the generation")
    ap.add_argument("--skip-time", action="store_true", help="no Google Benchmark timings")
    ap.add_argument("--skip-python", action="store_true", help="no Python / SymForce measurements")
    ap.add_argument("--min-time", type=float, default=0.2, help="Google Benchmark min time per repetition (s)")
    ap.add_argument("--only", nargs="*", help="bench programs (families) to build and measure")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="parallel builds/callgrind runs")
    ap.add_argument("--results", type=Path, default=BENCH / "RESULTS.md")
    args = ap.parse_args(argv)

    OUT.mkdir(parents=True, exist_ok=True)
    problems: list[str] = []
    print("machine info ...", file=sys.stderr)
    machine = machine_info()
    ops, p = op_counts()
    problems += p
    programs, notes = discover_programs()
    if args.only:
        programs = [q for q in programs if q.name in args.only]
    if not HAVE_CERES:
        notes.append("Ceres not installed: no autodiff cases (bash scripts/install_bench.sh)")
    if not HAVE_GBENCH:
        notes.append("Google Benchmark not installed: no ns/call (bash scripts/install_bench.sh)")

    modes = [*MODES, *DIAGNOSTIC]
    print(f"building {len(programs) * len(SCALARS) * len(modes)} bench binaries ...", file=sys.stderr)
    variants = [(prog, s, mode) for prog in programs for s in SCALARS for mode in modes]
    with cf.ThreadPoolExecutor(args.jobs) as pool:
        builds = dict(zip(variants, pool.map(lambda v: build(*v), variants)))
    for v, b in builds.items():
        if not b["ok"]:
            problems.append(f"build of {binary(*v).name} failed:\n\n```\n{b['log'].strip()}\n```")

    cases: dict[tuple, dict] = {}
    jobs = []
    inputs = None
    checked = {}
    for (prog, scalar, mode), b in builds.items():
        if not b["ok"]:
            continue
        exe = binary(prog, scalar, mode)
        chk = run([str(exe), "check"])
        if chk.returncode != 0:
            problems.append(f"{exe.name} check failed (a twin disagrees with its generated kernel), "
                            f"not measured:\n\n```\n{(chk.stdout + chk.stderr).strip()[-3000:]}\n```")
            continue
        checked[(prog, scalar, mode)] = exe
        if mm := re.search(r"check ok: (\d+) inputs", chk.stdout):
            inputs = int(mm.group(1))
        for line in run([str(exe), "list"]).stdout.splitlines():
            name, kernel, kind, twin = line.split()
            key = (prog.name, scalar, name)
            cases.setdefault(key, {"program": prog.name, "case": name, "kernel": kernel,
                                   "kind": kind, "twin": "" if twin == "-" else twin,
                                   "scalar": scalar, "check": chk.stdout.strip()})
            if mode not in DIAGNOSTIC or kind in ("generated", "hand"):
                jobs.append((key, exe, name, mode))

    print(f"callgrind: {len(jobs)} measurements ...", file=sys.stderr)

    def work(job):
        key, exe, name, mode = job
        try:
            return key, mode, measure_case(exe, name, mode, args.calls), None
        except RuntimeError as exc:
            return key, mode, None, str(exc)

    with cf.ThreadPoolExecutor(args.jobs) as pool:
        for key, mode, res, err in pool.map(work, jobs):
            if err:
                problems.append(err)
            else:
                cases[key][mode] = res

    # inline: net = the case's loop minus the baseline case's loop (same program and scalar)
    for (pname, scalar, name), c in cases.items():
        base = next((b.get("inline", {}).get("loop") for k, b in cases.items()
                     if b["kind"] == "baseline" and k[0] == pname and k[1] == scalar), None)
        if c["kind"] != "baseline" and base is not None and "inline" in c:
            c["inline"]["net"] = c["inline"]["loop"] - base

    for (prog, scalar, mode), exe in checked.items():
        if mode == "noinline":
            names = [c["case"] for k, c in cases.items() if k[0] == prog.name and k[1] == scalar]
            stats = disassembly_stats(exe, [f"kernel_{n}" for n in names])
            for n in names:
                cases[(prog.name, scalar, n)]["static"] = stats.get(f"kernel_{n}", {})

    timed = {v: exe for v, exe in checked.items() if v[2] in MODES}
    if HAVE_GBENCH and not args.skip_time:
        print(f"timing {len(timed)} binaries with Google Benchmark (one at a time) ...", file=sys.stderr)
        for (prog, scalar, mode), exe in timed.items():
            times, err = time_program(exe, inputs or 1024, args.min_time, 5)
            if err:
                problems.append(err)
            for name, ns in times.items():
                if (prog.name, scalar, name) in cases:
                    cases[(prog.name, scalar, name)].setdefault("time_ns", {})[mode] = ns

    symforce = python = None
    python_error = None
    if not args.skip_python:
        print("Python kernels (batched, per-point loop) ...", file=sys.stderr)
        python, err = run_json_script(sys.executable, BENCH / "python_bench.py", OUT / "python.json")
        if err:
            problems.append(err)
            python_error = err.splitlines()[0]
        if VENV_PY.exists():
            print("SymForce 0.12: op counts and generated Python (bench/.venv) ...", file=sys.stderr)
            symforce, err = run_json_script(VENV_PY, BENCH / "symforce_ref.py", OUT / "symforce.json",
                                            ["--work", str(OUT / "symforce")])
            if err:
                problems.append(err)
        else:
            notes.append("bench/.venv missing: no SymForce comparison (bash scripts/install_bench.sh)")

    generation, no_audit = [], []
    if not args.skip_gen:
        print(f"timing generation ({args.gen_repeats} runs) ...", file=sys.stderr)
        generation = time_generation(args.gen_repeats)
        for r in generation:
            if r["exit"] != 0:
                problems.append(f"generation run {r['run']} exited {r['exit']}: "
                                + " / ".join(r["stderr_tail"]))
        print(f"timing derive + render without the audit ({args.gen_repeats} runs) ...",
              file=sys.stderr)
        no_audit = time_generation(args.gen_repeats, no_audit=True)
        for r in no_audit:
            if r["exit"] != 0:
                problems.append(f"no-audit generation run {r['run']} exited {r['exit']}: "
                                + " / ".join(r["stderr_tail"]))

    digests = {rel(f): header_digest(f) for f in sorted((BENCH / "cpp").iterdir()) if f.is_file()}
    for f in ("python_bench.py", "symforce_ref.py"):
        digests[f"bench/{f}"] = header_digest(BENCH / f)
    for prog in programs:
        for h in prog.headers:
            digests[rel(INCLUDE / h)] = header_digest(INCLUDE / h)

    results = {"machine": machine, "calls": args.calls, "inputs": inputs, "problems": problems,
               "notes": notes, "ops": ops, "cases": list(cases.values()), "generation": generation,
               "generation_noaudit": no_audit, "symforce": symforce, "python": python,
               "python_error": python_error,
               "have_time": Path("/usr/bin/time").exists(), "digests": digests,
               "builds": {binary(*v).name: b["cmd"] for v, b in builds.items()}}
    (OUT / "results.json").write_text(json.dumps(results, indent=2, ensure_ascii=False) + "\n")
    # The chart goes next to the results file: bench/instructions.png for the default,
    # <results>.png for --results elsewhere (a trial run leaves the committed chart alone).
    chart = CHART if args.results.resolve() == (BENCH / "RESULTS.md").resolve() \
        else args.results.with_suffix(".png")
    if VENV_PY.exists():
        r = run([str(VENV_PY), str(BENCH / "chart.py"), str(OUT / "results.json"), str(chart)])
        if r.returncode != 0:
            problems.append(f"chart failed: {r.stderr.strip()[-500:]}")
        elif chart.exists():
            results["chart"] = chart.name
    args.results.write_text(render(results), encoding="utf-8")
    print(f"wrote {rel(args.results)} and {rel(OUT / 'results.json')}", file=sys.stderr)
    for p in problems:
        print(f"problem: {p.splitlines()[0]}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
