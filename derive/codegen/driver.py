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
import difflib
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
from .render import (CORE_TEMPLATES, kernel_context, render_cpp_header, render_extra,
                     render_python_init, render_python_module, render_umbrella, template_dir)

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
    """The families to generate, in the notes' order: all of them, or those of the
    kernels and families named in `only` (a family, a kernel's C++ or Python name).
    An unknown name is a PipelineError that suggests the closest known names."""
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
            raise PipelineError(f"unknown kernel or family {name!r} ({_did_you_mean(name, fams)}"
                                f"families: {known}; 'slamjac list' shows the kernels)")
        chosen.add(by_name[name])
    return [f for f in fams if f in chosen]


def _did_you_mean(name: str, fams: dict) -> str:
    """'did you mean …? ' with up to three known names close to `name` (difflib, ignoring
    case), or "". A name written with capitals is compared with the families and the C++
    kernel names, else with the families and the Python ones, so one kernel is not
    suggested twice."""
    cpp = [spec.name for mod in fams.values() for spec in mod.KERNELS]
    python = [spec.python_name for mod in fams.values() for spec in mod.KERNELS]
    pools = [list(fams) + (cpp if name != name.lower() else python), list(fams) + cpp + python]
    for pool in pools:
        by_lower = {}
        for candidate in pool:
            by_lower.setdefault(candidate.lower(), candidate)
        close = difflib.get_close_matches(name.lower(), list(by_lower), n=3, cutoff=0.6)
        if close:
            return f"did you mean {' or '.join(repr(by_lower[c]) for c in close)}? "
    return ""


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


def _job_text(job, result: JobResult, cached: bool = False) -> str:
    parts = []
    if result.family is not None:
        how = "from the cache" if cached else f"derived in {result.family.seconds:.1f} s"
        parts.append(f"{result.family.name}: {result.family.kernels} kernels {how}")
    for a in result.audits:
        split = AUDIT_PARTS.get(a.family, 1)
        which = f"audit of {a.family}" + (f" (part {job[2] + 1}/{split})" if job[0] == "audit" and split > 1 else "")
        how = "from the cache" if cached else f"in {a.seconds:.1f} s"
        parts.append(f"{which}: {len(a.findings)} formulas {how}")
    return "; ".join(parts)


def job_modules(job: tuple, with_audit: bool) -> list[str]:
    """The derive/ modules (dotted, relative to the package) a job's code starts from: the
    pipeline's, the family's kernel definitions and, if it audits, the audit and the
    family's transcription. cache.job_key follows their imports from there."""
    name = job[1]
    modules = ["codegen.driver", f"errors.{name}"]
    if job[0] == "audit" or _audited_in_family_job(name, with_audit):
        modules += ["audit", f"notes.{name}"]
    return modules


def _open_cache(use_cache: bool):
    if not use_cache:
        return None
    from ..cache import JobCache, default_dir
    return JobCache(default_dir())


def _key(job: tuple, with_audit: bool) -> str:
    from ..cache import job_key
    from .render import template_dir
    return job_key(job, with_audit, job_modules(job, with_audit), template_dir())


def build_outputs(names: list[str], with_audit: bool, jobs: int | None = None, progress=None,
                  use_cache: bool = True):
    """{family: FamilyOutput} (and the audit's files) for `names`, `jobs` processes at a time.

    The jobs (see _job_list) run in one pool, longest first; a job whose result the
    derivation cache holds (derive/cache.py; use_cache=False: neither read nor written)
    is not run. Results are keyed by job and assembled in the notes' order, so the order
    in which workers finish, and which results came from the cache, change nothing but
    the progress lines."""
    jobs = default_jobs() if jobs is None else jobs
    work = _job_list(names, with_audit)
    tick = progress.step if hasattr(progress, "step") else None
    results: dict = {}
    cache = _open_cache(use_cache)
    keys = {job: _key(job, with_audit) for job in work} if cache else {}

    def report(job, result, cached=False):
        results[job] = result
        if cache and not cached:
            cache.put(keys[job], result)
        text = _job_text(job, result, cached)
        if tick:
            tick(len(results), len(work), text)
        elif progress:
            progress(f"[{len(results)}/{len(work)}] {text}")

    for job in work if cache else ():
        hit = cache.get(keys[job])
        if isinstance(hit, JobResult):
            report(job, hit, cached=True)
    todo = [job for job in work if job not in results]
    if jobs <= 1 or not todo:
        for job in todo:
            report(*_run_job((job, with_audit)))
    else:
        pool = _pool_context().Pool(processes=min(jobs, len(todo)), initializer=_worker_init)
        try:
            for job, result in pool.imap_unordered(_run_job, [(j, with_audit) for j in _longest_first(todo)]):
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
                # role: "residual" | "value" | "jacobian"; main: the output every call returns
                # first (never optional), the one the Jacobians differentiate (docs/conventions.md)
                "outputs": [{"name": o["name"], "role": o["role"], "main": o["main"], "kind": o["kind"], "shape": o["shape"],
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


def render_files(outputs: list, audit_files: dict | None = None, with_audit: bool = False,
                 previous: "PreviousOutput | None" = None) -> dict[Path, str]:
    """Every output file: the families' own (in the order given), the index files over
    them (umbrella header, Python __init__, kernels.json) and the marker (MARKER); the
    audit's files when given (or, with_audit, computed here). `outputs` may also be
    FamilyResults of build_family (rendered here).

    A partial run passes the folder it updates as `previous`: the index files then list
    the families given with their new entries and every other family of previous's
    kernels.json as it was, in the notes' order (a family no longer in derive/ last), and
    the marker lists what previous's did as well as the new files.

    The provenance line is put in here, over all files at once (provenance.stamp):
    `generate` and `check` both see it, and nothing rendered per family holds it."""
    outputs = [_rendered(o) if isinstance(o, FamilyResult) else o for o in outputs]
    if with_audit and audit_files is None:
        audit_files = _audit_files()
    files: dict[Path, str] = {}
    for out in outputs:
        files.update(out.files)
    new = {out.name: out for out in outputs}
    kept: dict[str, list] = {}
    if previous is not None:
        for entry in previous.listing:
            if entry["family"] not in new:
                kept.setdefault(entry["family"], []).append(entry)
    known = list(families())
    order = [f for f in known if f in new or f in kept] + [f for f in new if f not in known]
    order += [f for f in kept if f not in order]
    headers, listing = [], []
    for name in order:
        if name in new:
            headers += new[name].headers
            listing += new[name].listing
        else:                             # a kept family: its kernels and helpers as a full run has them
            headers += [entry["cpp_header"] for entry in kept[name]]
            if name in known:
                headers += [t for _, t in getattr(families()[name], "EXTRA_TEMPLATES", ()) if t.endswith(".h")]
            listing += kept[name]
    files[CPP_ROOT / "slamjac/slamjac.h"] = render_umbrella(sorted(headers))
    files[PY_ROOT / "__init__.py"] = render_python_init(order)
    files[Path("kernels.json")] = json.dumps(listing, indent=2, ensure_ascii=False) + "\n"
    files.update(audit_files or {})
    written = set(files) | (previous.written if previous is not None else set())
    files[MARKER] = marker_text(written)
    return provenance.stamp(files, provenance.provenance())


# --- the output folder: what slamjac wrote there, and everything else ------------------------

MARKER = Path(".slamjac-output")
_MARKER_HEAD = (
    "# SPDX-License-Identifier: Apache-2.0\n"
    "# Generated by @SLAMJAC_PROVENANCE@ — do not edit.\n"
    "# A slamjac output folder. `slamjac generate` wrote the files listed below: it replaces\n"
    "# and removes only these (and __pycache__/), keeps every other file in this folder, and\n"
    "# refuses to write into a folder that is not empty and has no such list.\n")


def marker_text(written) -> str:
    """The marker file: a comment, then every file slamjac wrote in the folder (relative,
    with /, sorted), the marker itself excepted."""
    names = sorted({Path(p).as_posix() for p in written} - {MARKER.as_posix()})
    return _MARKER_HEAD + "".join(f"{name}\n" for name in names)


@dataclass
class PreviousOutput:
    """An output folder as a run finds it: what its marker says slamjac wrote there, the
    entries nothing wrote (user files, folders and symbolic links; __pycache__/ aside) and
    its kernels.json (read for a partial run only; [] when it has none)."""
    path: Path
    written: set = field(default_factory=set)
    user_entries: list = field(default_factory=list)
    listing: list = field(default_factory=list)


def previous_output(out: Path, partial: bool = False) -> PreviousOutput:
    """What `out` holds (nothing if it does not exist or is empty). A folder that is not
    empty and has no marker is not slamjac's: PipelineError, before anything is written."""
    previous = PreviousOutput(out)
    try:
        if not out.is_dir() or not any(out.iterdir()):
            return previous
    except OSError as exc:
        raise PipelineError(f"cannot read output folder {out}: {exc.strerror or exc}") from None
    marker = out / MARKER
    if not marker.is_file():
        raise PipelineError(f"refusing to write into {out}: it is not empty and not a slamjac output "
                            f"folder (it has no {MARKER}); give a new or empty folder")
    try:
        lines = marker.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeError) as exc:
        raise PipelineError(f"cannot read {marker}: {getattr(exc, 'strerror', None) or exc}") from None
    previous.written = {Path(line) for line in lines if line.strip() and not line.startswith("#")}
    try:
        previous.user_entries = _user_entries(out, previous.written)
    except OSError as exc:
        raise PipelineError(f"cannot read output folder {out}: {exc.strerror or exc}") from None
    if partial and Path("kernels.json") in previous.written and (out / "kernels.json").exists():
        try:
            previous.listing = json.loads((out / "kernels.json").read_text(encoding="utf-8"))
            if not all(isinstance(e, dict) and {"family", "cpp_header"} <= set(e) for e in previous.listing):
                raise ValueError("not a list of kernels")
        except (OSError, UnicodeError, ValueError, TypeError) as exc:
            raise PipelineError(f"cannot merge the new kernels into {out / 'kernels.json'} ({exc}); "
                                f"run a full 'slamjac generate'") from None
    return previous


def _user_entries(out: Path, written: set) -> list[Path]:
    """The files, symbolic links and empty folders in `out` (relative) that slamjac did
    not write: neither listed in the marker nor the marker, nor inside __pycache__/."""
    found = []

    def unreadable(exc):               # a folder not listed would not be kept: stop instead
        raise exc

    for folder, dirs, names in os.walk(out, onerror=unreadable):
        rel = Path(folder).relative_to(out)
        dirs[:] = [d for d in dirs if d != "__pycache__"]
        for d in list(dirs):
            if os.path.islink(os.path.join(folder, d)):   # not followed: kept as a link
                dirs.remove(d)
                names.append(d)
        if not dirs and not names and rel != Path("."):
            found.append(rel)
        for name in names:
            path = rel / name
            if path not in written and path != MARKER:
                found.append(path)
    return sorted(found)


def _carry_user_entries(previous: PreviousOutput, staging: Path) -> None:
    """Copy into the staging tree what slamjac did not write in the previous folder (a full
    run's tree starts empty), so that the swap keeps it."""
    for rel in previous.user_entries:
        source, target = previous.path / rel, staging / rel
        if source.is_dir() and not source.is_symlink():
            target.mkdir(parents=True, exist_ok=True)
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(source, target, follow_symlinks=False)


def _refuse_overwriting_user_files(previous: PreviousOutput, files: dict) -> None:
    clash = sorted(str(rel) for rel in previous.user_entries if rel in files)
    if clash:
        raise PipelineError(f"refusing to overwrite {previous.path / clash[0]}: slamjac did not write it "
                            f"(it is not in {MARKER}); move it away"
                            + (f" ({len(clash) - 1} more such file(s))" if len(clash) > 1 else ""))


def check_templates(names: list[str]) -> None:
    """Fail before any derivation if a template the families `names` need is missing."""
    folder = template_dir()
    needed = list(CORE_TEMPLATES) + [t for n in names for t, _ in getattr(families()[n], "EXTRA_TEMPLATES", ())]
    missing = [t for t in needed if not (folder / t).is_file()]
    if missing:
        where = (f"SLAMJAC_TEMPLATES={folder}" if os.environ.get("SLAMJAC_TEMPLATES")
                 else f"the template folder {folder}")
        raise PipelineError(f"templates not found: {where} has no {missing[0]}"
                            + (f" (nor {len(missing) - 1} more)" if len(missing) > 1 else "")
                            + ("" if os.environ.get("SLAMJAC_TEMPLATES") else
                               "; reinstall slamjac, or set SLAMJAC_TEMPLATES to a folder with them"))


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


def generate(out: Path, only: list[str] | None = None, progress=None, jobs: int | None = None,
             use_cache: bool = True) -> dict[Path, str]:
    """Derive and write the families `only` names (all: a full run) into `out`.

    `out` must be new, empty, or a slamjac output folder (it has MARKER); anything else is
    refused before any work. Files the marker does not list (the user's) are kept, in
    every run. A full run replaces every file slamjac wrote; a partial run writes the
    selected families' files and merges their entries into the index files, keeping the
    audit's files as they were. use_cache=False: derive every job afresh (build_outputs)."""
    _check_writable(out)
    selected = select_families(only)
    everything = selected == list(families())
    check_templates(selected)
    previous = previous_output(out, partial=not everything)
    # The staging folder is made first: an unwritable place fails before the work.
    staging = _staging_dir(out)
    try:
        return _generate_into(out, staging, selected, everything, progress, jobs, previous, use_cache)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _generate_into(out: Path, staging: Path, selected, everything, progress, jobs,
                   previous: PreviousOutput | None = None, use_cache: bool = True) -> dict[Path, str]:
    previous = previous if previous is not None else PreviousOutput(out)
    outputs, audit_files = build_outputs(selected, everything, jobs, progress, use_cache)
    # A partial run merges its families into the folder's index files; the audit's files
    # (audit_files is empty) are kept as they were.
    files = render_files([outputs[name] for name in selected], audit_files,
                         previous=None if everything else previous)
    _refuse_overwriting_user_files(previous, files)
    try:
        if not everything and out.exists():
            # the staging tree starts as a copy of the current one (the user's files too),
            # so the swap below replaces it whole, as a full run does
            os.rmdir(staging)
            shutil.copytree(out, staging, symlinks=True,
                            ignore=shutil.ignore_patterns("__pycache__"))
        elif out.exists():
            _carry_user_entries(previous, staging)
        write_tree(files, staging)
        _swap_in(staging, out)
    except OSError as exc:
        raise PipelineError(f"cannot write output folder {out}: {exc.strerror or exc}") from None
    if progress and not everything:
        _say(progress, "partial run: kernels.json, the umbrella header and __init__ list the new "
                       "kernels next to the others; the audit (audit.json, AUDIT.md) is rewritten "
                       "by a full run only")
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


def check(out: Path, progress=None, jobs: int | None = None, use_cache: bool = True) -> list[str]:
    """Names of files in `out` that differ from a fresh generation (or are missing/extra);
    use_cache=False derives everything from scratch (as CI does)."""
    if not out.is_dir():
        raise PipelineError(f"nothing to check: {out} is not a folder (run 'slamjac generate')")
    names = list(families())
    check_templates(names)
    outputs, audit_files = build_outputs(names, True, jobs, progress, use_cache)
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
