"""The pipeline end to end: derive → IR → render, plus the audit reports.

``generate`` writes the whole tree into a temporary sibling folder and swaps it in at the
end (a partial ``--only`` run starts the staging tree as a copy of the current one), so an
interrupted or crashing run never leaves a half-written output folder. The work runs as
jobs in parallel processes (``jobs``, default: the CPUs available, at most 4): one job per
family (derive, render, and audit the family's formulas, which reuse its derivations),
plus slices of a long audit that reuses none (AUDIT_PARTS). A job returns plain data (the
family's files, its findings and their AUDIT.md sections), and the parent assembles it in
the notes' order, so the output does not depend on ``jobs`` or on which process finished
first.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import json
import multiprocessing
import os
import shutil
import signal
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import jinja2

from ..errors import families
from ..kernel import KernelSpec, derive
from .. import provenance
from . import ir as ir_mod
from .opcount import count_for
from .render import (kernel_context, render_cpp_header, render_extra, render_python_init,
                     render_python_module, render_umbrella)

CPP_ROOT = Path("cpp/include")
PY_ROOT = Path("python/slamjac_kernels")


class PipelineError(Exception):
    """A problem the user can fix (bad name, unwritable folder); one line, exit 2."""


@dataclass
class FamilyResult:
    name: str
    irs: list
    seconds: float


def all_kernels() -> dict[str, KernelSpec]:
    out = {}
    for fam in families().values():
        for spec in fam.KERNELS:
            out[spec.name] = spec
    return out


def select_families(only: list[str] | None) -> list[str]:
    fams = families()
    if not only:
        return list(fams)
    chosen = set()
    by_name = {}
    for fname, mod in fams.items():
        by_name[fname] = fname
        for spec in mod.KERNELS:
            by_name[spec.name] = fname
            by_name[spec.python_name] = fname
    for name in only:
        if name not in by_name:
            known = ", ".join(sorted(fams))
            raise PipelineError(f"unknown kernel or family {name!r} (families: {known}; "
                                f"'slamjac list' shows the kernels)")
        chosen.add(by_name[name])
    return [f for f in fams if f in chosen]


def build_family(name: str, progress=None) -> FamilyResult:
    start = time.perf_counter()
    mod = families()[name]
    irs = [_cheapest(spec) for spec in mod.KERNELS]
    result = FamilyResult(name, irs, time.perf_counter() - start)
    if progress:
        progress(f"{name}: {len(irs)} kernels derived in {result.seconds:.1f} s")
    return result


def _cheapest(spec: KernelSpec):
    """The IR with the fewest ops of the derivation strategies (same values; see
    derive()), or of the forward one the spec fixes (KernelSpec.tangents).

    Every strategy is first compiled with the fast CSE (no pre-optimisations), then again
    with SymPy's "basic" ones, which often save more but cost several times the time on
    large expressions: all of them for a small kernel, the three best for a large one
    (the fast count ranks them only roughly). Ties keep the earlier candidate. The fast
    builds skip the last, polishing passes (ir.build); a fast build that wins gets them."""
    if spec.tangents in ("named", "plain"):
        derivations = [derive(spec, named_tangents=spec.tangents == "named")]
    else:
        derivations = strategies(spec)
    fast = [ir_mod.build(d, optimizations=None) for d in derivations]
    ranked = sorted(range(len(fast)), key=lambda k: (fast[k].op_count, k))
    if fast[ranked[0]].op_count > _SMALL_KERNEL_OPS:
        ranked = ranked[:_BASIC_RECHECKS]
    candidates = fast + [ir_mod.build(derivations[k]) for k in ranked]
    best = min(range(len(candidates)), key=lambda k: (candidates[k].op_count, k))
    if best < len(fast):       # a fast build won: give it the last passes too
        polished = ir_mod.build(derivations[best], optimizations=None, polish=True)
        return min(polished, candidates[best], key=lambda ir: ir.op_count)
    return candidates[best]


_BASIC_RECHECKS = 3
_SMALL_KERNEL_OPS = 300


def strategies(spec: KernelSpec) -> list:
    """The derivations the generator compares, in a fixed order (ties keep the first):
    forward plain, forward with named tangents, and — for a residual with fewer rows than
    the Jacobians have columns, where a pull-back can pay — reverse mode from each named
    quantity's start (the cut), the quantities before it forward (plain and named).
    Lie-group rule tangents (let_log) are forward-only: such kernels stay forward."""
    plain = derive(spec)
    out = [plain]
    named = derive(spec, named_tangents=True)
    if len(named.intermediates) != len(plain.intermediates):
        out.append(named)          # else nothing was named (e.g. Lie-group rule tangents)
    columns = sum(j.retraction.dim for j in spec.jacobians)
    if plain.has_group_rules or plain.residual.rows >= columns:
        return out
    n = len(plain.intermediates)
    for cut in sorted(set(plain.group_starts) | {0, n}):
        out.append(derive(spec, reverse_from=cut))
        if cut > 0:                # with nothing before the cut there is nothing to name
            out.append(derive(spec, named_tangents=True, reverse_from=cut))
    return out


@dataclass
class FamilyOutput:
    """What one family contributes to the output, as plain picklable data (the IR holds
    SymPy objects and the specs hold functions, which don't cross process boundaries)."""
    name: str
    files: dict = field(default_factory=dict)      # {relative path: text}
    headers: list = field(default_factory=list)    # C++ headers, relative to cpp/include
    listing: list = field(default_factory=list)    # its kernels.json entries
    kernels: int = 0
    seconds: float = 0.0


def family_output(name: str) -> FamilyOutput:
    """Derive one family and render its files (a worker process's whole job)."""
    return _rendered(build_family(name))


def _rendered(res: FamilyResult) -> FamilyOutput:
    name = res.name
    files, headers = {}, []
    for ir in res.irs:
        rel = Path(kernel_context(ir)["cpp_header"])
        files[CPP_ROOT / rel] = render_cpp_header(ir)
        headers.append(str(rel))
    files[PY_ROOT / f"{name}.py"] = render_python_module(name, res.irs, family_summary(name))
    # A family may ship helpers next to its kernels: (template, path under cpp/include or
    # python/slamjac_kernels) pairs in its EXTRA_TEMPLATES.
    for template, target in getattr(families()[name], "EXTRA_TEMPLATES", ()):
        root = CPP_ROOT if target.endswith(".h") else PY_ROOT
        files[root / target] = render_extra(template)
        if target.endswith(".h"):
            headers.append(target)
    return FamilyOutput(name, files, headers, kernel_listing([res]), len(res.irs), res.seconds)


def _audit_files(parts=None) -> dict:
    """audit.json and AUDIT.md from the families' audits (FamilyAudit, in the notes'
    order), or from a fresh audit of every family."""
    from .. import audit
    report = audit.merge_audits(parts) if parts is not None else audit.run_audit()
    return {Path("audit.json"): audit.render_json(report), Path("AUDIT.md"): audit.render_markdown(report)}


def audited_families() -> list[str]:
    from ..notes import families as notes_families
    return list(notes_families())


# A family's audit is split into this many jobs (consecutive slices of its formulas) when
# it alone would take about as long as a fair share of the whole run; the IMU's notes do
# not reuse its kernels' derivations, so the parts lose nothing by running elsewhere.
# Every other family is audited in the job that derives it: its notes reuse those
# derivations (derive() is cached per process), which a separate job would redo.
AUDIT_PARTS = {"imu": 2}

# CPU seconds each job takes (measured on a 2-core VM, each job in a fresh worker): only
# the ORDER in which the jobs are handed out depends on them (longest first, so no long
# job starts last and leaves the other processes idle); the output never does. A job not
# listed (a new family) counts as the longest, so it starts early.
EXPECTED_SECONDS = {
    ("family", "relative_pose"): 19.1, ("family", "line"): 7.4, ("family", "imu"): 8.5,
    ("family", "photometric"): 4.1, ("family", "reprojection"): 3.9, ("family", "quaternion"): 1.0,
    ("audit", "imu", 0): 11.9, ("audit", "imu", 1): 6.4,
}
MAX_DEFAULT_JOBS = 4        # beyond this the longest single job bounds the wall time


def default_jobs() -> int:
    """The processes `generate` and `check` use unless told: the CPUs this process may
    run on, at most MAX_DEFAULT_JOBS (each worker holds its own SymPy caches, ~150 MiB)."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    return max(1, min(cpus, MAX_DEFAULT_JOBS))


def _job_list(names: list[str], with_audit: bool) -> list[tuple]:
    """The jobs of a run, in the notes' order: ("family", name) derives and renders a family
    (and audits it, unless its audit is split); ("audit", name, part) audits a slice."""
    jobs = [("family", name) for name in names]
    if with_audit:
        for name in audited_families():
            if name not in names or AUDIT_PARTS.get(name, 1) > 1:
                jobs += [("audit", name, part) for part in range(AUDIT_PARTS.get(name, 1))]
    return jobs


def _audited_in_family_job(name: str, with_audit: bool) -> bool:
    return with_audit and name in audited_families() and AUDIT_PARTS.get(name, 1) == 1


def _longest_first(jobs: list[tuple]) -> list[tuple]:
    order = {job: k for k, job in enumerate(jobs)}
    return sorted(jobs, key=lambda job: (-EXPECTED_SECONDS.get(job, float("inf")), order[job]))


def _pool_context():
    # fork: the workers start with derive/ already imported (spawn would re-import SymPy
    # and every family, ~2 s each); nothing here runs threads that fork could break.
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else None)


def _worker_init():
    # Ctrl-C reaches the whole process group: only the parent reacts (it terminates the
    # workers), so no worker prints a traceback of its own.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@dataclass
class JobResult:
    """What one job returns, as plain picklable data: a family's files (or None) and the
    audited slices (audit.FamilyAudit) it computed."""
    family: FamilyOutput | None = None
    audits: list = field(default_factory=list)


def _run_job(job_and_audit):
    try:
        return _run_job_here(*job_and_audit)
    except jinja2.TemplateError as exc:
        # An error raised while rendering (an undefined variable) is located by the
        # template's frame in its traceback, which does not survive the trip from a worker
        # process: note the place on the exception itself (its attributes do survive).
        if getattr(exc, "lineno", None) is None:
            tb = exc.__traceback__
            while tb is not None:
                if tb.tb_frame.f_code.co_filename.endswith(".j2"):
                    exc.filename, exc.lineno = tb.tb_frame.f_code.co_filename, tb.tb_lineno
                tb = tb.tb_next
        raise


def _run_job_here(job, with_audit):
    from .. import audit
    if job[0] == "family":
        out = JobResult(family_output(job[1]))
        if _audited_in_family_job(job[1], with_audit):
            out.audits.append(audit.audit_family(job[1]))
        return job, out
    _, name, part = job
    return job, JobResult(audits=[audit.audit_family(name, part, AUDIT_PARTS.get(name, 1))])


def _job_text(job, result: JobResult) -> str:
    parts = []
    if result.family is not None:
        parts.append(f"{result.family.name}: {result.family.kernels} kernels derived in "
                     f"{result.family.seconds:.1f} s")
    for a in result.audits:
        split = AUDIT_PARTS.get(a.family, 1)
        which = f"audit of {a.family}" + (f" (part {job[2] + 1}/{split})" if job[0] == "audit" and split > 1 else "")
        parts.append(f"{which}: {len(a.findings)} formulas in {a.seconds:.1f} s")
    return "; ".join(parts)


def build_outputs(names: list[str], with_audit: bool, jobs: int | None = None, progress=None):
    """{family: FamilyOutput} (and the audit's files) for `names`, `jobs` processes at a time.

    The jobs (see _job_list) run in one pool, longest first. Results are keyed by job and
    assembled in the notes' order, so the order in which workers finish changes nothing
    but the progress lines."""
    jobs = default_jobs() if jobs is None else jobs
    work = _job_list(names, with_audit)
    tick = progress.step if hasattr(progress, "step") else None
    results: dict = {}

    def report(job, result):
        results[job] = result
        text = _job_text(job, result)
        if tick:
            tick(len(results), len(work), text)
        elif progress:
            progress(f"[{len(results)}/{len(work)}] {text}")

    if jobs <= 1:
        for job in work:
            report(*_run_job((job, with_audit)))
    else:
        pool = _pool_context().Pool(processes=min(jobs, len(work)), initializer=_worker_init)
        try:
            for job, result in pool.imap_unordered(_run_job, [(j, with_audit) for j in _longest_first(work)]):
                report(job, result)
            pool.close()
        except BaseException:
            pool.terminate()              # Ctrl-C or a failing family: stop the others now
            raise
        finally:
            pool.join()
    outputs = {name: results[("family", name)].family for name in names}
    audit_files = {}
    if with_audit:
        audits = [a for job in work for a in results[job].audits]
        by_family = {name: [a for a in audits if a.family == name] for name in audited_families()}
        audit_files = _audit_files([a for name in audited_families() for a in by_family[name]])
    return outputs, audit_files


def family_summary(name: str) -> str:
    doc = families()[name].__doc__ or name
    return doc.strip().splitlines()[0]


def kernel_listing(results: list[FamilyResult]) -> list[dict]:
    listing = []
    for res in results:
        for ir in res.irs:
            ctx = kernel_context(ir)
            listing.append({
                "name": ctx["cpp_name"],
                "family": ctx["family"],
                "cpp_header": ctx["cpp_header"],
                "python_module": ctx["python_module"],
                "python_function": ctx["python_name"],
                "inputs": [{"name": i["name"], "kind": i["kind"], "shape": i["shape"],
                            "retraction": i["retraction"]} for i in ctx["inputs"]],
                # kind: "quaternion" for a unit-quaternion value ([w, x, y, z] in Python,
                # Eigen::Quaternion in C++), else "array"
                "outputs": [{"name": o["name"], "role": o["role"], "kind": o["kind"], "shape": o["shape"],
                             "jacobian_of": ctx["residual"]["name"] if o["role"] == "jacobian" else None,
                             "wrt": o["wrt"], "retraction": o["retraction"] or None,
                             "tangent_update": o["tangent_update"] or None}
                            for o in ctx["outputs"]],
                "op_count": ctx["op_count"],
                # what a call costs when it asks for the residual and just one Jacobian
                "op_count_residual_only": count_for(ir, set()),
                "op_count_with_one_jacobian": {j["name"]: count_for(ir, {j["name"]})
                                               for j in ctx["jacobians"]},
                "equations": ctx["equations"],
                "section": ctx["section"],
            })
    return listing


def render_files(outputs: list, audit_files: dict | None = None, with_audit: bool = False) -> dict[Path, str]:
    """Every output file: the families' own (in the order given) and the index files over
    them; the audit's files when given (or, with_audit, computed here). `outputs` may
    also be FamilyResults of build_family (rendered here). The provenance line is put in
    here, over all files at once (provenance.stamp): `generate` and `check` both see it,
    and nothing rendered per family holds it."""
    outputs = [_rendered(o) if isinstance(o, FamilyResult) else o for o in outputs]
    if with_audit and audit_files is None:
        audit_files = _audit_files()
    files: dict[Path, str] = {}
    headers, listing = [], []
    for out in outputs:
        files.update(out.files)
        headers += out.headers
        listing += out.listing
    files[CPP_ROOT / "slamjac/slamjac.h"] = render_umbrella(sorted(headers))
    files[PY_ROOT / "__init__.py"] = render_python_init([o.name for o in outputs])
    files[Path("kernels.json")] = json.dumps(listing, indent=2, ensure_ascii=False) + "\n"
    files.update(audit_files or {})
    return provenance.stamp(files, provenance.provenance())


def _check_writable(out: Path) -> None:
    """Fail early, before any derivation, if `out` cannot be written."""
    parent = out.resolve().parent
    if out.exists() and not out.is_dir():
        raise PipelineError(f"cannot write output folder {out}: it exists and is not a folder")
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise PipelineError(f"cannot write output folder {out}: {probe} is a file, not a folder")
    if not parent.exists():
        raise PipelineError(f"cannot write output folder {out}: {parent} does not exist")


def _staging_dir(out: Path) -> Path:
    try:
        return Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.resolve().parent))
    except OSError as exc:
        raise PipelineError(f"cannot write output folder {out}: cannot create a folder in "
                            f"{out.resolve().parent} ({exc.strerror})") from None


def write_tree(files: dict[Path, str], root: Path) -> None:
    for rel, text in sorted(files.items()):
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)


def generate(out: Path, only: list[str] | None = None, progress=None, jobs: int | None = None) -> dict[Path, str]:
    _check_writable(out)
    selected = select_families(only)
    everything = selected == list(families())
    # The staging folder is made first: an unwritable place fails before the work.
    staging = _staging_dir(out)
    try:
        return _generate_into(out, staging, selected, everything, progress, jobs)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _generate_into(out: Path, staging: Path, selected, everything, progress, jobs) -> dict[Path, str]:
    outputs, audit_files = build_outputs(selected, everything, jobs, progress)
    files = render_files([outputs[name] for name in selected], audit_files)
    if not everything:
        # Partial run: only the selected families' files change; the index files (which
        # would list only the selected families) and the audit are kept as they were.
        index = {CPP_ROOT / "slamjac/slamjac.h", PY_ROOT / "__init__.py", Path("kernels.json")}
        files = {k: v for k, v in files.items() if k not in index}
    try:
        if not everything and out.exists():
            # the staging tree starts as a copy of the current one, so the swap below
            # replaces it whole, as a full run does
            os.rmdir(staging)
            shutil.copytree(out, staging, symlinks=True,
                            ignore=shutil.ignore_patterns("__pycache__"))
        write_tree(files, staging)
        _swap_in(staging, out)
    except OSError as exc:
        raise PipelineError(f"cannot write output folder {out}: {exc.strerror or exc}") from None
    if progress and not everything:
        _say(progress, "partial run: index files (umbrella header, __init__, kernels.json) "
                       "and the audit left as they were")
    return files


def _say(progress, text):
    (progress.say if hasattr(progress, "say") else progress)(text)


_RENAME_EXCHANGE = 2      # renameat2 flag (Linux ≥ 3.15): swap two paths atomically
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two existing folders; False where the system cannot."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (22, 38, 95):               # EINVAL, ENOSYS, EOPNOTSUPP: not supported here
        return False
    raise OSError(err, os.strerror(err))


def _swap_in(staging: Path, out: Path) -> None:
    """Put the finished tree `staging` in the place of `out`. Ctrl-C is held back for the
    few system calls this takes, so the swap is never stopped halfway; with an atomic
    exchange there is no moment at which `out` is missing or mixed."""
    blocked = hasattr(signal, "pthread_sigmask")
    if blocked:
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        if not out.exists():
            os.replace(staging, out)
            return
        if _exchange(staging, out):
            shutil.rmtree(staging)        # now the old tree
            staging.mkdir()               # generate()'s cleanup expects it
            return
        # fallback: the old tree is moved aside, the new one moved in, then the old removed
        old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=out.resolve().parent))
        os.rmdir(old)
        os.replace(out, old)
        os.replace(staging, out)
        shutil.rmtree(old)
    finally:
        if blocked:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)


def check(out: Path, progress=None, jobs: int | None = None) -> list[str]:
    """Names of files in `out` that differ from a fresh generation (or are missing/extra)."""
    if not out.is_dir():
        raise PipelineError(f"nothing to check: {out} is not a folder (run 'slamjac generate')")
    names = list(families())
    outputs, audit_files = build_outputs(names, True, jobs, progress)
    fresh = render_files([outputs[n] for n in names], audit_files)
    stale = []
    for rel, text in sorted(fresh.items()):
        path = out / rel
        if not path.is_file() or path.read_bytes() != text.encode("utf-8"):
            stale.append(str(rel))
    if out.is_dir():
        for path in sorted(out.rglob("*")):
            if path.is_file() and path.relative_to(out) not in fresh and "__pycache__" not in path.parts:
                stale.append(f"{path.relative_to(out)} (not generated by slamjac)")
    return stale


def eprint(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)
