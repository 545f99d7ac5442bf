#!/usr/bin/env python3
"""slamjac benchmarks: one command, `python3 bench/run.py`, writes bench/RESULTS.md.

What it does (bench/README.md explains the method and how to read the tables):
  1. op counts of every generated kernel, from generated/kernels.json and the header comments;
  2. builds each bench program in bench/cpp/ with g++ -O3 -march=x86-64 against
     generated/cpp/include, for double and float, kernel inlined and not inlined;
  3. runs each program's own check (hand-written twins against the generated kernels) and
     refuses to measure a program whose check fails;
  4. counts instructions per call with callgrind (toggle-collect on the measured loop and,
     not inlined, on the kernel function; cross-checked by subtracting a 0-call run);
  5. times `python3 -m derive generate --out <fresh dir>` (wall time, per-family lines from
     stderr, peak RSS from /usr/bin/time -v);
  6. writes bench/RESULTS.md and bench/out/results.json.

Intermediate files go to bench/out/ (gitignored). Exit status: 0 when everything ran, 1 when
a build, a check, a measurement or the generation failed (RESULTS.md says which).

To add a family: write bench/cpp/<family>_bench.cpp on bench/cpp/bench_harness.h (its cases
register themselves; `list` prints them) and add it to PROGRAMS; add targets to TARGETS.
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
CXXFLAGS = ["-std=c++17", "-O3", "-march=x86-64", "-DNDEBUG"]
SCALARS = ["double", "float"]
MODES = {"inline": 0, "noinline": 1}


@dataclass(frozen=True)
class Program:
    name: str                 # family
    source: str               # relative to the repository root
    headers: tuple[str, ...] = ()   # generated headers it measures


PROGRAMS = [
    Program("reprojection", "bench/cpp/reprojection_bench.cpp",
            ("slamjac/reprojection/reprojection_error_se3_left.h",
             "slamjac/reprojection/reprojection_error_so3xr3_left.h",
             "slamjac/reprojection/reprojection_error_rotvec.h")),
]

# Targets of the foundation issue, per generated kernel. "ir" applies to every case that
# measures that kernel (generated and hand), residual + all Jacobians.
TARGETS = {
    "ReprojectionErrorSe3Left": {"ops": 125, "ops_ref": ("SymForce 0.12", 156), "ir": 150},
    "ReprojectionErrorSo3xR3Left": {"ops": 125, "ops_ref": ("SymForce 0.12", 156), "ir": 150},
}
GEN_TIME_TARGET_S = 10.0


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
    return {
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
        t = TARGETS.get(k["name"], {})
        row = {"name": k["name"], "family": k.get("family"), "op_count": k.get("op_count"),
               "header_op_count": comment, "target": t.get("ops"), "ref": t.get("ops_ref")}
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
    cmd = [CXX, *CXXFLAGS, f"-DBENCH_SCALAR={scalar}", f"-DBENCH_NOINLINE={MODES[mode]}",
           f"-I{INCLUDE}", f"-I{EIGEN}", f"-I{BENCH / 'cpp'}", str(ROOT / prog.source),
           "-o", str(exe)]
    r = run(cmd)
    return {"ok": r.returncode == 0, "cmd": " ".join(cmd), "log": (r.stdout + r.stderr)[-4000:]}


# --------------------------------------------------------------------------- callgrind

def callgrind_total(exe: Path, args: list[str], out: Path, toggle: str | None) -> int:
    cmd = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}"]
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
    loop = callgrind_total(exe, ["run", case, str(calls)], cg / f"{stem}.loop.out",
                           f"bench_loop_{case}")
    res["loop"] = loop / calls
    if mode == "noinline":
        kern = callgrind_total(exe, ["run", case, str(calls)], cg / f"{stem}.kernel.out",
                               f"kernel_{case}")
        if kern == 0:
            raise RuntimeError(f"{exe.name}: kernel_{case} never entered (was it inlined?)")
        res["kernel"] = kern / calls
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


# --------------------------------------------------------------------------- generation

FAMILY_LINE = re.compile(r"^(\S+): (\d+) kernels? derived in ([\d.]+) s$")
RENDER_LINE = re.compile(r"^rendered (\d+) files.* in ([\d.]+) s$")


# The same driver steps as `generate` minus the audit, through the driver's functions (an
# internal API: if it changes, this run reports its own failure). Separates the audit's cost
# and still gives a timing when `generate` fails.
NO_AUDIT = """
import sys, time
from pathlib import Path
from derive.codegen import driver
results = [driver.build_family(f, driver.eprint) for f in driver.select_families(None)]
start = time.perf_counter()
files = driver.render_files(results, with_audit=False)
driver.write_tree(files, Path(sys.argv[1]))
driver.eprint(f"rendered {len(files)} files in {time.perf_counter() - start:.1f} s")
"""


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
        base = [sys.executable, "-m", "derive", "generate", "--out", str(target)]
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
        families, render = {}, None
        for line in r.stderr.splitlines():
            if m := FAMILY_LINE.match(line.strip()):
                families[m.group(1)] = float(m.group(3))
            elif m := RENDER_LINE.match(line.strip()):
                render = float(m.group(2))
        rss_kb = None
        try:
            if m := re.search(r"Maximum resident set size \(kbytes\): (\d+)", timefile.read_text()):
                rss_kb = int(m.group(1))
        except OSError:
            pass
        files = sum(1 for p in target.rglob("*") if p.is_file()) if target.exists() else 0
        runs.append({"run": i + 1, "no_audit": no_audit, "wall_s": wall, "exit": r.returncode,
                     "load": load, "families": families, "render_s": render, "peak_rss_kb": rss_kb, "files": files,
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
    L = []
    fams = sorted({f for r in runs for f in r["families"]})
    L.append("| run | wall (s) | " + " | ".join(f"{f} derive (s)" for f in fams) +
             " | render (+ audit) (s) | peak RSS (MiB) | files | exit | load before |")
    L.append("| ---: | ---: | " + " | ".join("---:" for _ in fams) +
             " | ---: | ---: | ---: | ---: | ---: |")
    for r in runs:
        rss = f"{r['peak_rss_kb'] / 1024:.0f}" if r["peak_rss_kb"] else "—"
        render_s = f"{r['render_s']:.1f}" if r["render_s"] is not None else "—"
        L.append(f"| {r['run']} | {r['wall_s']:.2f} | " +
                 " | ".join(f"{r['families'][f]:.1f}" if f in r["families"] else "—"
                            for f in fams) +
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
    L.append("")
    L.append(f"Median wall time {med:.2f} s (min {min(walls):.2f}, max {max(walls):.2f}) over "
             f"{len(runs)} runs{verdict}. Peak RSS "
             f"{max((r['peak_rss_kb'] or 0) for r in runs) / 1024:.0f} MiB "
             f"({'/usr/bin/time -v' if have_time else 'getrusage wrapper'}).")
    L.append("")
    return L


def render(results: dict) -> str:
    m = results["machine"]
    L = []
    L.append("# slamjac benchmark results")
    L.append("")
    L.append("Written by `python3 bench/run.py` — do not edit; see bench/README.md for the method.")
    L.append("")
    L.append("## Machine")
    L.append("")
    L.append("| | |")
    L.append("| --- | --- |")
    for key, label in [("date", "date"), ("cpu", "CPU"), ("nproc", "nproc"), ("os", "OS"),
                       ("compiler", "compiler"), ("flags", "flags"), ("valgrind", "valgrind"),
                       ("eigen", "Eigen"), ("python", "Python"), ("sympy", "SymPy"),
                       ("numpy", "NumPy"), ("git", "git HEAD")]:
        L.append(f"| {label} | {m[key]} |")
    L.append(f"| calls per measurement | {results['calls']} (over {results['inputs']} inputs) |")
    L.append("")

    L.append("## Summary against the targets")
    L.append("")
    L.append("| target | kernel | measured | verdict |")
    L.append("| --- | --- | --- | --- |")
    for r in results["ops"]:
        if r["target"] is not None and r["op_count"] is not None:
            L.append(f"| op count ≤ {r['target']} | {r['name']} | {r['op_count']} | "
                     f"{'met' if r['op_count'] <= r['target'] else 'MISSED by ' + str(r['op_count'] - r['target'])} |")
    for c in results["cases"]:
        t = TARGETS.get(c["kernel"], {}).get("ir")
        if t is None or c["kind"] != "generated":
            continue
        vals = {"inline net": c.get("inline", {}).get("net"),
                "noinline kernel": c.get("noinline", {}).get("kernel")}
        shown = ", ".join(f"{k} {v:.0f}" for k, v in vals.items() if v is not None)
        worst = max((v for v in vals.values() if v is not None), default=None)
        verdict = "not measured" if worst is None else (
            "met" if worst <= t else f"MISSED by {worst - t:.0f}")
        L.append(f"| instructions/call ≤ {t} ({c['scalar']}) | {c['kernel']} | {shown} | {verdict} |")
    runs = results["generation"]
    if runs:
        med = statistics.median(r["wall_s"] for r in runs)
        ok = all(r["exit"] == 0 for r in runs)
        verdict = "FAILED to run" if not ok else (
            "met" if med <= GEN_TIME_TARGET_S else f"MISSED by {med - GEN_TIME_TARGET_S:.1f} s")
        L.append(f"| generation ≤ {GEN_TIME_TARGET_S:g} s (median wall) | all | {med:.2f} s | {verdict} |")
    L.append("")

    if results["problems"]:
        L.append("## Problems")
        L.append("")
        for p in results["problems"]:
            L.append(f"- {p}")
        L.append("")

    L.append("## Op counts (after CSE)")
    L.append("")
    L.append("From `generated/kernels.json` (`op_count`) and the header comment; residual and "
             "every Jacobian together.")
    L.append("")
    L.append("| kernel | family | op count | header comment | target | reference |")
    L.append("| --- | --- | ---: | ---: | ---: | --- |")
    for r in results["ops"]:
        ref = f"{r['ref'][0]}: {r['ref'][1]}" if r["ref"] else ""
        tgt = f"≤ {r['target']}" if r["target"] else ""
        L.append(f"| {r['name']} | {r['family']} | {mark(r['op_count'], r['target'])} | "
                 f"{r['header_op_count'] if r['header_op_count'] is not None else '—'} | {tgt} | {ref} |")
    L.append("")

    L.append("## Instructions per call (callgrind `Ir`, residual + all Jacobians)")
    L.append("")
    L.append("*loop*: instructions of the measured loop function per call (the kernel plus "
             "the loop's own overhead, which the *baseline* case `empty` measures alone). "
             "*inline: net*: *loop* minus `empty`'s *loop*, the inlined kernel's share. "
             "*kernel*: the `noinline` kernel function alone (its body and `ret`). *0-call diff*: "
             "(whole program with N calls − whole program with 0 calls) / N, a cross-check "
             "of *loop*. Static columns are from `objdump` of the noinline kernel function.")
    L.append("")
    for scalar in SCALARS:
        L.append(f"### {scalar}")
        L.append("")
        L.append("| case | kind | kernel | inline: loop | inline: net | noinline: loop | "
                 "noinline: kernel | 0-call diff inline / noinline | static instrs | divs | "
                 "calls | target |")
        L.append("| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
        for c in results["cases"]:
            if c["scalar"] != scalar:
                continue
            t = TARGETS.get(c["kernel"], {}).get("ir")
            inl, noi = c.get("inline", {}), c.get("noinline", {})
            st = c.get("static", {})
            net = inl.get("net")
            L.append(
                f"| {c['case']} | {c['kind']} | {c['kernel']} | {mark(inl.get('loop'), t)} | "
                f"{mark(net, t)} | "
                f"{mark(noi.get('loop'), t)} | {mark(noi.get('kernel'), t)} | "
                f"{mark(inl.get('baseline'), None)} / {mark(noi.get('baseline'), None)} | "
                f"{st.get('instructions', '—')} | {st.get('div', '—')} | {st.get('call', '—')} | "
                f"{'≤ ' + str(t) if t else ''} |")
        L.append("")

    pairs = [(c, h) for c in results["cases"] for h in results["cases"]
             if h["kind"] == "hand" and h["twin"] == c["case"] and h["scalar"] == c["scalar"]
             and h["program"] == c["program"]]
    if pairs:
        L.append("## Generated vs hand-written (instructions per call; ratio generated / hand)")
        L.append("")
        L.append("| kernel | scalar | inline (net): generated / hand | noinline kernel: generated / hand |")
        L.append("| --- | --- | --- | --- |")
        for g, h in pairs:
            cells = []
            for mode, key in (("inline", "net"), ("noinline", "kernel")):
                a, b = g.get(mode, {}).get(key), h.get(mode, {}).get(key)
                cells.append(f"{a:.1f} / {b:.1f} = {a / b:.2f}" if a and b else "—")
            L.append(f"| {g['kernel']} | {g['scalar']} | {cells[0]} | {cells[1]} |")
        L.append("")

    L.append("## Generation time (`python3 -m derive generate --out <fresh dir>`)")
    L.append("")
    if not results["generation"]:
        L.append("not measured (--skip-gen)")
        L.append("")
    else:
        L += generation_table(results["generation"], results["have_time"], target=True)
    if results.get("generation_noaudit"):
        L.append("### Breakdown: the same without the audit")
        L.append("")
        L.append("Every family's `driver.build_family`, then `driver.render_files(with_audit=False)` "
                 "and `driver.write_tree`, in a fresh process (NO_AUDIT in bench/run.py). The "
                 "difference from the table above is the audit's cost; when `generate` fails "
                 "this is the only timing, a lower bound and no verdict on the target.")
        L.append("")
        L += generation_table(results["generation_noaudit"], results["have_time"], target=False)

    L.append("## Measured sources")
    L.append("")
    L.append("| file | sha256 (first 12) |")
    L.append("| --- | --- |")
    for name, digest in results["digests"].items():
        L.append(f"| {name} | {digest} |")
    L.append("")
    return "\n".join(L)


# --------------------------------------------------------------------------- main

def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=100000, help="kernel calls per measurement")
    ap.add_argument("--gen-repeats", type=int, default=3, help="generation runs to time")
    ap.add_argument("--skip-gen", action="store_true", help="do not time the generation")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="parallel builds/runs")
    ap.add_argument("--results", type=Path, default=BENCH / "RESULTS.md")
    args = ap.parse_args(argv)

    OUT.mkdir(parents=True, exist_ok=True)
    problems: list[str] = []
    print("machine info ...", file=sys.stderr)
    machine = machine_info()
    ops, p = op_counts()
    problems += p

    print(f"building {len(PROGRAMS) * len(SCALARS) * len(MODES)} bench binaries ...", file=sys.stderr)
    variants = [(prog, s, mode) for prog in PROGRAMS for s in SCALARS for mode in MODES]
    with cf.ThreadPoolExecutor(args.jobs) as pool:
        builds = dict(zip(variants, pool.map(lambda v: build(*v), variants)))
    for v, b in builds.items():
        if not b["ok"]:
            problems.append(f"build of {binary(*v).name} failed:\n\n```\n{b['log'].strip()}\n```")

    cases: dict[tuple, dict] = {}
    jobs = []
    inputs = None
    for (prog, scalar, mode), b in builds.items():
        if not b["ok"]:
            continue
        exe = binary(prog, scalar, mode)
        chk = run([str(exe), "check"])
        if chk.returncode != 0:
            problems.append(f"{exe.name} check failed (hand twin vs generated), not measured:\n\n"
                            f"```\n{(chk.stdout + chk.stderr).strip()[-3000:]}\n```")
            continue
        if m := re.search(r"check ok: (\d+) inputs", chk.stdout):
            inputs = int(m.group(1))
        for line in run([str(exe), "list"]).stdout.splitlines():
            name, kernel, kind, twin = line.split()
            key = (prog.name, scalar, name)
            cases.setdefault(key, {"program": prog.name, "case": name, "kernel": kernel,
                                   "kind": kind, "twin": "" if twin == "-" else twin,
                                   "scalar": scalar, "check": chk.stdout.strip()})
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

    for (prog, scalar, mode), b in builds.items():
        if b["ok"] and mode == "noinline":
            exe = binary(prog, scalar, mode)
            names = [c["case"] for k, c in cases.items() if k[0] == prog.name and k[1] == scalar]
            stats = disassembly_stats(exe, [f"kernel_{n}" for n in names])
            for n in names:
                cases[(prog.name, scalar, n)]["static"] = stats.get(f"kernel_{n}", {})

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
    for prog in PROGRAMS:
        for h in prog.headers:
            digests[rel(INCLUDE / h)] = header_digest(INCLUDE / h)

    results = {"machine": machine, "calls": args.calls, "inputs": inputs, "problems": problems,
               "ops": ops, "cases": list(cases.values()), "generation": generation,
               "generation_noaudit": no_audit,
               "have_time": Path("/usr/bin/time").exists(), "digests": digests,
               "builds": {binary(*v).name: b["cmd"] for v, b in builds.items()}}
    (OUT / "results.json").write_text(json.dumps(results, indent=2, ensure_ascii=False) + "\n")
    args.results.write_text(render(results), encoding="utf-8")
    print(f"wrote {rel(args.results)} and {rel(OUT / 'results.json')}", file=sys.stderr)
    for p in problems:
        print(f"problem: {p.splitlines()[0]}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
