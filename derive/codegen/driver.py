"""The pipeline end to end: derive → IR → render, plus the audit reports.

``generate`` writes into a temporary sibling folder and swaps it in at the end, so an
interrupted run never leaves a half-written output folder.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from ..errors import families
from ..kernel import KernelSpec, derive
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
    """The IR with fewer ops of the two derivation strategies (same values; see derive()),
    or the one the spec fixes (KernelSpec.tangents)."""
    if spec.tangents in ("named", "plain"):
        return ir_mod.build(derive(spec, named_tangents=spec.tangents == "named"))
    plain_derived = derive(spec)
    named_derived = derive(spec, named_tangents=True)
    plain = ir_mod.build(plain_derived)
    if len(named_derived.intermediates) == len(plain_derived.intermediates):
        return plain               # nothing was named (e.g. Lie-group rule tangents): identical
    named = ir_mod.build(named_derived)
    return named if named.op_count < plain.op_count else plain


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
                "outputs": [{"name": o["name"], "role": o["role"], "shape": o["shape"],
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


def render_files(results: list[FamilyResult], with_audit: bool) -> dict[Path, str]:
    files: dict[Path, str] = {}
    headers = []
    for res in results:
        for ir in res.irs:
            rel = Path(kernel_context(ir)["cpp_header"])
            files[CPP_ROOT / rel] = render_cpp_header(ir)
            headers.append(str(rel))
        files[PY_ROOT / f"{res.name}.py"] = render_python_module(res.name, res.irs, family_summary(res.name))
        # A family may ship helpers next to its kernels: (template, path under cpp/include
        # or python/slamjac_kernels) pairs in its EXTRA_TEMPLATES.
        for template, target in getattr(families()[res.name], "EXTRA_TEMPLATES", ()):
            root = CPP_ROOT if target.endswith(".h") else PY_ROOT
            files[root / target] = render_extra(template)
            if target.endswith(".h"):
                headers.append(target)
    names = [r.name for r in results]
    files[CPP_ROOT / "slamjac/slamjac.h"] = render_umbrella(sorted(headers))
    files[PY_ROOT / "__init__.py"] = render_python_init(names)
    files[Path("kernels.json")] = json.dumps(kernel_listing(results), indent=2, ensure_ascii=False) + "\n"
    if with_audit:
        from .. import audit
        report = audit.run_audit()
        files[Path("audit.json")] = audit.render_json(report)
        files[Path("AUDIT.md")] = audit.render_markdown(report)
    return files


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


def generate(out: Path, only: list[str] | None = None, progress=None) -> dict[Path, str]:
    _check_writable(out)
    selected = select_families(only)
    everything = selected == list(families())
    # The staging folder is made first: an unwritable place fails before the work.
    staging = _staging_dir(out)
    try:
        return _generate_into(out, staging, selected, everything, progress)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _generate_into(out: Path, staging: Path, selected, everything, progress) -> dict[Path, str]:
    results = [build_family(f, progress) for f in selected]
    start = time.perf_counter()
    files = render_files(results, with_audit=everything)
    if progress:
        progress(f"rendered {len(files)} files{' and the audit' if everything else ''} "
                 f"in {time.perf_counter() - start:.1f} s")
    if not everything:
        # Partial run: refresh only the selected families' files in place (the index
        # files would list only the selected families, so they are left alone).
        index = {CPP_ROOT / "slamjac/slamjac.h", PY_ROOT / "__init__.py", Path("kernels.json")}
        files = {k: v for k, v in files.items() if k not in index}
        try:
            out.mkdir(parents=True, exist_ok=True)
            write_tree(files, out)
        except OSError as exc:
            raise PipelineError(f"cannot write output folder {out}: {exc.strerror}") from None
        if progress:
            progress("partial run: index files (umbrella header, __init__, kernels.json) and the audit left as they were")
        return files
    try:
        write_tree(files, staging)
        if out.exists():
            # Swap: the old tree is moved aside, the new one moved in, then the old removed.
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=out.resolve().parent))
            os.rmdir(old)
            os.replace(out, old)
            os.replace(staging, out)
            shutil.rmtree(old)
        else:
            os.replace(staging, out)
    except OSError as exc:
        raise PipelineError(f"cannot write output folder {out}: {exc.strerror}") from None
    return files


def check(out: Path, progress=None) -> list[str]:
    """Names of files in `out` that differ from a fresh generation (or are missing/extra)."""
    if not out.is_dir():
        raise PipelineError(f"nothing to check: {out} is not a folder (run 'slamjac generate')")
    results = [build_family(f, progress) for f in families()]
    fresh = render_files(results, with_audit=True)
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
