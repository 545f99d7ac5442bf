"""The pipeline end to end: which jobs a run has, in what order they run, and how their
results become the output tree (the families' files, the index files, kernels.json and
the audit's files). The folder itself (staging, swap, the --out rules) is output.py's.

Jobs run in parallel processes (``jobs``, default: the CPUs available, at most
MAX_DEFAULT_JOBS): one job per family (derive and render the family and audit its
formulas, which reuse its derivations: derive() is cached per process), plus the audit of
a family whose transcription derives nothing of its own in AUDIT_SLICES jobs of its own
(see ``audit_in_own_jobs``). A job returns plain data (the family's files, its findings and
their AUDIT.md sections), which the derivation cache (cache.py) may hold, and the parent
assembles it in the notes' order, so the output depends neither on ``jobs``, nor on the
order the jobs run or finish in, nor on which results came from the cache.

Order (``schedule``): longest expected first, so no long job starts last and leaves the
other processes idle. The expected length is a committed estimate (EXPECTED_SECONDS,
measured once), never a timing of the run itself, so the order is the same in every run.
A job the estimate does not know (a new family, a user's) is handed out before those it
knows, audit-only jobs first and the others by their kernels' Jacobian count (each
Jacobian is a differentiation and a CSE build), ties in the notes' order.
"""

from __future__ import annotations

import ast
import difflib
import json
import multiprocessing
import os
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path

import jinja2

from . import output, provenance
from .codegen.opcount import count_for
from .codegen.render import (CORE_TEMPLATES, kernel_context, render_cpp_header,
                             render_cpp_linearizations, render_extra,
                             render_python_init, render_python_module, render_umbrella, template_dir)
from .errors import families, selected
from .output import MARKER, PipelineError, PreviousOutput, marker_text
from .spec import SpecError
from .linearization import build_linearizations, listing_entry
from .strategy import cheapest

CPP_ROOT = Path("cpp/include")
PY_ROOT = Path("python/slamjac_kernels")   # the default; a run's own: py_root()
MAX_DEFAULT_JOBS = 4        # beyond this the longest single job bounds the wall time
AUDIT_SLICES = 1            # jobs an audit that shares no derivation is split into (1: the
                            # IMU's two halves would derive the same reference Jacobians twice)


@dataclass
class FamilyResult:
    """One family's kernels as built (their IRs, in the family's order) and the time taken."""
    name: str
    irs: list
    seconds: float
    linearizations: list = field(default_factory=list)   # their IRs (derive/linearization.py)


def py_root() -> Path:
    """Where the NumPy modules go: python/<the run's package> (derive.families.names())."""
    from .families import names
    return Path("python") / names()[1]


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


def build_family(name: str) -> FamilyResult:
    """Derive every kernel of family `name` by its cheapest strategy (strategy.cheapest)."""
    start = time.perf_counter()
    module = families()[name]
    irs, linearizations = [], []
    for spec in module.KERNELS:
        try:
            irs.append(cheapest(spec))
            linearizations += build_linearizations(irs[-1])
        except Exception as exc:
            if not selected() or isinstance(exc, SpecError) and str(exc).startswith(module.__file__):
                raise
            # a user's family (derive/families.py checked it): one line naming its file
            raise SpecError(f"{module.__file__}: kernel {spec.name}: {exc}") from None
    return FamilyResult(name, irs, time.perf_counter() - start, linearizations)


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
    return render_family(build_family(name))


def render_family(res: FamilyResult) -> FamilyOutput:
    """The files of one built family: a C++ header per kernel (and one for each kernel's
    fused linearizations, every weight form), the Python module, and the
    helpers the family ships next to them (its EXTRA_TEMPLATES: (template, path under
    cpp/include or python/slamjac_kernels) pairs)."""
    name = res.name
    files, headers = {}, []
    for ir in res.irs:
        rel = Path(kernel_context(ir)["cpp_header"])
        files[CPP_ROOT / rel] = render_cpp_header(ir)
        headers.append(str(rel))
        lins = [lin for lin in res.linearizations if lin.spec.of.name == ir.spec.name]
        if lins:                  # one header for all of a kernel's weight forms
            rel = Path(kernel_context(lins[0])["cpp_header"])
            files[CPP_ROOT / rel] = render_cpp_linearizations(lins)
            headers.append(str(rel))
    files[py_root() / f"{name}.py"] = render_python_module(name, res.irs + res.linearizations,
                                                          family_summary(name))
    for template, target in getattr(families()[name], "EXTRA_TEMPLATES", ()):
        root = CPP_ROOT if target.endswith(".h") else py_root()
        files[root / target] = render_extra(template)
        if target.endswith(".h"):
            headers.append(target)
    return FamilyOutput(name, files, headers, kernel_listing([res]), len(res.irs), res.seconds)


def _audit_files(parts: list) -> dict:
    """audit.json, AUDIT.md and audit/<family>.md from the families' audits (FamilyAudit, in
    the notes' order)."""
    from . import audit
    report = audit.merge_audits(parts)
    return {Path("audit.json"): audit.render_json(report), **audit.render_markdown_files(report)}


def audited_families() -> list[str]:
    """The families whose notes formulas a full run audits: none in a run of the user's
    own families (derive/families.py)."""
    if selected():
        return []
    from .notes import families as notes_families
    return list(notes_families())


def audit_in_own_jobs(name: str) -> bool:
    """Does family `name`'s audit run in jobs of its own (audit_parts of them), rather than
    in the job that derives the family? It does when its transcription (notes/<name>.py)
    does not import derive() and so reuses none of the family's derivations: running
    elsewhere then costs nothing, and the two jobs' lengths add up in neither."""
    from .notes import families as notes_families
    source = getattr(notes_families().get(name), "__file__", None)
    if source is None:
        return False
    for node in ast.walk(ast.parse(Path(source).read_bytes(), filename=source)):
        if (isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[-1] == "kernel"
                and any(alias.name == "derive" for alias in node.names)):
            return False
    return True


def audit_parts(name: str) -> int:
    """How many jobs family `name`'s audit runs in (consecutive slices of its formulas):
    AUDIT_SLICES when it runs in jobs of its own (audit_in_own_jobs), else 1 (the family's
    job)."""
    return AUDIT_SLICES if audit_in_own_jobs(name) else 1


def default_jobs() -> int:
    """The processes `generate` and `check` use unless told: the CPUs this process may
    run on, at most MAX_DEFAULT_JOBS (each worker holds its own SymPy caches, ~150 MiB)."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    return max(1, min(cpus, MAX_DEFAULT_JOBS))


def job_list(names: list[str], with_audit: bool) -> list[tuple]:
    """The jobs of a run, in the notes' order: ("family", name) derives and renders a family
    (and audits it, if audit_parts says so); ("audit", name, part) audits a slice."""
    jobs = [("family", name) for name in names]
    if with_audit:
        for name in audited_families():
            if name not in names or audit_in_own_jobs(name):
                jobs += [("audit", name, part) for part in range(audit_parts(name))]
    return jobs


def _audited_in_family_job(name: str, with_audit: bool) -> bool:
    return with_audit and name in audited_families() and not audit_in_own_jobs(name)


# The schedule's estimate of each job of a full run: CPU-s in one process on the machine
# bench/README.md measured on ("Generation time and memory"); only their order matters.
# An audit in jobs of its own is estimated as a whole (each slice: its share).
EXPECTED_SECONDS = {
    ("family", "relative_pose"): 30, ("audit", "imu"): 21, ("family", "vio"): 16,
    ("family", "line"): 15, ("family", "photometric"): 14, ("family", "imu"): 14,
    ("family", "cameras"): 13, ("family", "reprojection"): 8, ("family", "quaternion"): 1.5,
}


def schedule(jobs: list[tuple]) -> list[tuple]:
    """`jobs` in the order they are handed to the workers (see the module docstring)."""
    order = {job: k for k, job in enumerate(jobs)}

    def expected(job):
        if job[:2] in EXPECTED_SECONDS:
            share = audit_parts(job[1]) if job[0] == "audit" else 1
            return (1, -EXPECTED_SECONDS[job[:2]] / share, order[job])
        if job[0] == "audit":
            return (0, 0, order[job])
        jacobians = sum(len(spec.jacobians) for spec in families()[job[1]].KERNELS)
        return (0, -jacobians, order[job])
    return sorted(jobs, key=expected)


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
    from . import audit
    if job[0] == "family":
        out = JobResult(family_output(job[1]))
        if _audited_in_family_job(job[1], with_audit):
            out.audits.append(audit.audit_family(job[1]))
        return job, out
    _, name, part = job
    return job, JobResult(audits=[audit.audit_family(name, part, audit_parts(name))])


def _job_text(job, result: JobResult, cached: bool = False) -> str:
    parts = []
    if result.family is not None:
        how = "from the cache" if cached else f"derived in {result.family.seconds:.1f} s"
        parts.append(f"{result.family.name}: {result.family.kernels} kernels {how}")
    for a in result.audits:
        split = audit_parts(a.family) if job[0] == "audit" else 1
        which = f"audit of {a.family}" + (f" (part {job[2] + 1}/{split})" if split > 1 else "")
        how = "from the cache" if cached else f"in {a.seconds:.1f} s"
        parts.append(f"{which}: {len(a.findings)} formulas {how}")
    return "; ".join(parts)


def job_modules(job: tuple, with_audit: bool) -> list[str]:
    """The derive/ modules (dotted, relative to the package) a job's code starts from: the
    pipeline's, the family's kernel definitions and, if it audits, the audit and the
    family's transcription. cache.job_key follows their imports from there."""
    name = job[1]
    modules = ["pipeline", f"errors.{name}"]
    if job[0] == "audit" or _audited_in_family_job(name, with_audit):
        modules += ["audit", f"notes.{name}"]
    return modules


def _open_cache(use_cache: bool):
    if not use_cache:
        return None
    from .cache import JobCache, default_dir
    return JobCache(default_dir())


def _key(job: tuple, with_audit: bool) -> str:
    from .cache import job_key
    return job_key(job, with_audit, job_modules(job, with_audit), template_dir())


def build_outputs(names: list[str], with_audit: bool, jobs: int | None = None, progress=None,
                  use_cache: bool = True):
    """{family: FamilyOutput} (and the audit's files) for `names`, `jobs` processes at a time.

    The jobs (job_list) run in one pool, in schedule's order; a job whose result the
    derivation cache holds (derive/cache.py; use_cache=False: neither read nor written)
    is not run. Results are keyed by job and assembled in the notes' order, so the order
    in which workers finish, and which results came from the cache, change nothing but
    the progress lines."""
    jobs = default_jobs() if jobs is None else jobs
    work = job_list(names, with_audit)
    tick = progress.step if hasattr(progress, "step") else None
    results: dict = {}
    cache = _open_cache(use_cache and not selected())   # a user's family: not cached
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
            for job, result in pool.imap_unordered(_run_job, [(j, with_audit) for j in schedule(todo)]):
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


def family_audit(name: str, use_cache: bool = True) -> list:
    """Family `name`'s audit (its audit.FamilyAudit parts, in order), computed by the very
    jobs a full run audits it in, so a full run's derivation cache answers at once
    (use_cache=False, or a miss: derived here, in this process, and stored)."""
    if not audit_in_own_jobs(name):
        work = [("family", name)]
    else:
        work = [("audit", name, part) for part in range(audit_parts(name))]
    cache = _open_cache(use_cache)
    parts = []
    for job in work:
        key = _key(job, True) if cache else None
        result = cache.get(key) if cache else None
        if not isinstance(result, JobResult):
            _, result = _run_job_here(job, True)
            if cache:
                cache.put(key, result)
        parts += [a for a in result.audits if a.family == name]
    return parts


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
                # only for a run under another namespace than slamjac (families.names())
                **({"cpp_namespace": ctx["cpp_namespace"]} if ctx["cpp_namespace"] != "slamjac" else {}),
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
            lins = [listing_entry(lin) for lin in res.linearizations if lin.spec.of.name == ir.spec.name]
            if lins:              # only a kernel whose spec asks (KernelSpec.linearization)
                listing[-1]["linearizations"] = lins
    return listing


def render_files(outputs: list, audit_files: dict | None = None,
                 previous: PreviousOutput | None = None) -> dict[Path, str]:
    """Every output file: the families' own (in the order given), the index files over
    them (umbrella header, Python __init__, kernels.json) and the marker (MARKER); the
    audit's files when given. `outputs` are FamilyOutputs (family_output, render_family).

    A partial run passes the folder it updates as `previous`: the index files then list
    the families given with their new entries and every other family of previous's
    kernels.json as it was, in the notes' order (a family no longer in derive/ last), and
    the marker lists what previous's did as well as the new files.

    The provenance line is put in here, over all files at once (provenance.stamp):
    `generate` and `check` both see it, and nothing rendered per family holds it."""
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
            headers += [h for entry in kept[name] for h in
                        [entry["cpp_header"]] + sorted({lin["cpp_header"] for lin in entry.get("linearizations", ())})]
            if name in known:
                headers += [t for _, t in getattr(families()[name], "EXTRA_TEMPLATES", ()) if t.endswith(".h")]
            listing += kept[name]
    files[CPP_ROOT / "slamjac/slamjac.h"] = render_umbrella(sorted(headers))
    files[py_root() / "__init__.py"] = render_python_init(order)
    files[Path("kernels.json")] = json.dumps(listing, indent=2, ensure_ascii=False) + "\n"
    files.update(audit_files or {})
    written = set(files) | (previous.written if previous is not None else set())
    files[MARKER] = marker_text(written)
    return provenance.stamp(files, provenance.provenance())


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


def generate(out: Path, only: list[str] | None = None, progress=None, jobs: int | None = None,
             use_cache: bool = True) -> dict[Path, str]:
    """Derive and write the families `only` names (all: a full run) into `out`.

    `out` must be new, empty, or a slamjac output folder (output.py's rules); anything
    else is refused before any work. Files the marker does not list (the user's) are
    kept, in every run. A full run replaces every file slamjac wrote; a partial run writes
    the selected families' files and merges their entries into the index files, keeping
    the audit's files as they were. use_cache=False: derive every job afresh."""
    output.check_writable(out)
    chosen = select_families(only)
    everything = chosen == list(families())
    check_templates(chosen)
    previous = output.previous_output(out, partial=not everything)
    with output.staging(out) as staging:      # made first: an unwritable place fails now
        # a run of the user's own families (derive/families.py) has no notes to audit
        outputs, audit_files = build_outputs(chosen, everything and not selected(), jobs, progress,
                                             use_cache)
        # a partial run merges its families into the folder's index files; the audit's
        # files (audit_files is empty) are kept as they were
        files = render_files([outputs[name] for name in chosen], audit_files,
                             previous=None if everything else previous)
        output.install(out, staging, files, previous, partial=not everything)
    if progress and not everything:
        _say(progress, "partial run: kernels.json, the umbrella header and __init__ list the new "
                       "kernels next to the others; the audit (audit.json, AUDIT.md) is rewritten "
                       "by a full run only")
    return files


def _say(progress, text):
    (progress.say if hasattr(progress, "say") else progress)(text)


def check(out: Path, progress=None, jobs: int | None = None, use_cache: bool = True) -> list[str]:
    """Names of files in `out` that differ from a fresh generation (or are missing/extra,
    see output.check); use_cache=False derives everything from scratch (as CI does)."""
    if not out.is_dir():
        raise PipelineError(f"nothing to check: {out} is not a folder (run 'slamjac generate')")
    names = list(families())
    check_templates(names)
    outputs, audit_files = build_outputs(names, not selected(), jobs, progress, use_cache)
    return output.check(out, render_files([outputs[n] for n in names], audit_files))
