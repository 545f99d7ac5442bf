"""The checks of `slamjac verify`, per kernel, and the table it prints.

Contract: ``verify_family(family, out, samples=20, seed=0, cpp=False)`` takes a family
module (any object with ``FAMILY`` and ``KERNELS``, a tuple of KernelSpec) and the output
folder generation wrote for it (its kernels.json, python/ and cpp/include/), and returns one
:class:`KernelResult` per kernel. For each kernel, ``samples`` inputs are drawn with
``numpy.random.default_rng([seed, k])`` (k: the kernel's index in KERNELS) from the samplers
per input kind (samplers.py) and kept where the kernel's declared domain holds (domain.py,
rejection sampling); then

* every Jacobian output is compared with finite differences on the manifold through its
  declared retraction (fd.py: step and tolerance);
* the batched call equals the per-sample calls (to 1e-12 relative: elementwise NumPy does the
  same operations on the same numbers);
* float32 inputs give float32 outputs within 256 float32 ulps of the float64 outputs at the
  same rounded inputs, relative to each output's size plus the residual's term scale S
  (fd.term_scale; a Jacobian's terms are S per unit of tangent, tangents being O(1)): the
  kernel's own float32 arithmetic, a few hundred operations on terms of size S, measured
  worst 63 ulps on the project's kernels (400 samples each), so a 4× margin;
* with cpp=True (cpp.py): each header compiled alone at -Wall -Wextra -Wpedantic
  -Wconversion -Werror, and one driver per family computing every kernel in C++ on the
  same samples, compared with NumPy.

Errors the user can fix (no kernels.json, a kernel missing from it, a domain no sample
meets) raise VerifyError, reported in one line with exit 2.
"""

from __future__ import annotations

import importlib.util
import json
import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import fd
from .samplers import sample_inputs

F32_ULPS = 256
BATCH_RTOL = 1e-12
MAX_DRAWS = 64          # rejection sampling: at most this many draws of `samples` candidates


class VerifyError(Exception):
    """A bad request (missing output, unsatisfiable domain): one line, exit 2."""


@dataclass
class JacobianResult:
    name: str
    error: float            # |J − D| at the worst entry (largest error/tolerance)
    tol: float              # the tolerance there
    ratio: float            # worst error/tolerance over all samples and entries
    bad: list = field(default_factory=list)    # [(sample, (i, j), J, D, tol)] of failures

    @property
    def ok(self) -> bool:
        return self.ratio <= 1.0


@dataclass
class KernelResult:
    name: str
    samples: int
    jacobians: list[JacobianResult] = field(default_factory=list)
    checks: dict[str, str] = field(default_factory=dict)   # check → "ok", "-", "skipped: …" or what failed
    inputs: dict = field(default_factory=dict, repr=False)  # the samples checked

    @property
    def ok(self) -> bool:
        return all(j.ok for j in self.jacobians) and all(_passed(v) for v in self.checks.values())


def _passed(verdict: str) -> bool:
    """A check passed, was not asked for ("-"), or could not run here ("skipped: …")."""
    return verdict in ("ok", "-") or verdict.startswith("skipped")


# --- the output folder ---------------------------------------------------------------------
def read_listing(out: Path) -> list[dict]:
    path = Path(out) / "kernels.json"
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise VerifyError(f"{path} not found: generate the family into {out} first") from None
    except (OSError, UnicodeError, ValueError) as exc:
        raise VerifyError(f"{path} is not readable JSON: {exc}") from None


_LOADED: dict[str, str] = {}


def load_python_package(out: Path, package: str) -> str:
    """Import out/python/<package> under a private name (so a copy in another folder does
    not collide with an installed package of the same name); returns that name."""
    folder = (Path(out) / "python" / package).resolve()
    key = str(folder)
    if key in _LOADED:
        return _LOADED[key]
    init = folder / "__init__.py"
    if not init.is_file():
        raise VerifyError(f"{init} not found: generate the family into {out} first")
    alias = f"_slamjac_verify_{len(_LOADED)}_{package}"
    spec = importlib.util.spec_from_file_location(alias, init, submodule_search_locations=[str(folder)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[alias] = module
    spec.loader.exec_module(module)
    _LOADED[key] = alias
    return alias


def kernel_function(out: Path, meta: dict):
    package, _, rest = meta["python_module"].partition(".")
    alias = load_python_package(out, package)
    module = importlib.import_module(f"{alias}.{rest}" if rest else alias)
    return getattr(module, meta["python_function"])


# --- calling a kernel as kernels.json describes it ----------------------------------------
def jacobian_outputs(meta):
    return [(i, o) for i, o in enumerate(meta["outputs"]) if o["role"] == "jacobian"]


def main_index(meta) -> int:
    return [i for i, o in enumerate(meta["outputs"]) if o["main"]][0]


def call(fn, meta, inputs, jacobians=True):
    flags = {f"with_{o['name']}": jacobians for _, o in jacobian_outputs(meta)}
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = fn(*[inputs[i["name"]] for i in meta["inputs"]], **flags)
    return out if isinstance(out, tuple) else (out,)


# --- sampling --------------------------------------------------------------------------------
def draw(spec, n: int, rng: np.random.Generator, mask=None) -> dict[str, np.ndarray]:
    """n samples of the kernel's inputs inside its domain (mask: domain.compile_domain)."""
    if mask is None:
        return sample_inputs(spec.inputs, n, rng)
    kept, have, tried = [], 0, 0
    for _ in range(MAX_DRAWS):
        batch = sample_inputs(spec.inputs, max(n, 8), rng)
        ok = mask(batch)
        tried += len(ok)
        if ok.any():
            kept.append({k: v[ok] for k, v in batch.items()})
            have += int(ok.sum())
        if have >= n:
            break
    if have < n:
        conditions = "; ".join(c if isinstance(c, str) else getattr(c, "__name__", "a function")
                               for c in spec.domain)
        raise VerifyError(f"kernel {spec.name}: only {have} of {tried} samples met its domain "
                          f"({conditions}); widen the inputs' domains or the condition")
    return {k: np.concatenate([b[k] for b in kept])[:n] for k in kept[0]}


# --- the checks ---------------------------------------------------------------------------
def check_jacobians(fn, meta, inputs, derived=None):
    """[JacobianResult] for every Jacobian output, and S (n,) (fd.term_scale)."""
    outputs = call(fn, meta, inputs)
    r = main_index(meta)

    def residual(x):
        return call(fn, meta, x, jacobians=False)[r]

    fds = []
    for idx, o in jacobian_outputs(meta):
        D, T = fd.fd_jacobian(residual, inputs, o["wrt"], o["retraction"], o["shape"][-1], derived=derived)
        fds.append((idx, o, D, T))
    S = fd.term_scale(outputs[r], [(D, [inputs[w] for w in o["wrt"]]) for _, o, D, T in fds])
    results = []
    for idx, o, D, T in fds:
        J = np.asarray(outputs[idx], dtype=float).reshape(D.shape)
        tol = fd.tolerance(S, D, T)
        err = np.abs(J - D)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.where(np.isfinite(err), err / tol, np.inf)
        worst = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        bad = [(int(s), (int(i), int(j)), float(J[s, i, j]), float(D[s, i, j]), float(tol[s, i, j]))
               for s, i, j in zip(*np.nonzero(~(ratio <= 1.0)))]
        results.append(JacobianResult(o["name"], float(err[worst]), float(tol[worst]),
                                      float(ratio[worst]), bad))
    return results, S


def check_batched(fn, meta, inputs) -> str:
    batched = call(fn, meta, inputs)
    n = len(next(iter(inputs.values())))
    for s in range(n):
        single = call(fn, meta, {k: v[s] for k, v in inputs.items()})
        for b, o, spec in zip(batched, single, meta["outputs"]):
            o = np.asarray(o)
            if o.shape != tuple(spec["shape"]):
                return f"{spec['name']}: shape {o.shape} for one sample, expected {tuple(spec['shape'])}"
            b = np.asarray(b)[s]
            if not np.allclose(o, b, rtol=BATCH_RTOL, atol=BATCH_RTOL * float(np.abs(b).max(initial=0.0)),
                               equal_nan=True):
                return f"{spec['name']}: sample {s} alone differs from the batch"
    return "ok"


def check_float32(fn, meta, inputs, S) -> str:
    got = call(fn, meta, {k: v.astype(np.float32) for k, v in inputs.items()})
    ref = call(fn, meta, {k: v.astype(np.float32).astype(np.float64) for k, v in inputs.items()})
    eps32 = float(np.finfo(np.float32).eps)
    n = len(S)
    for g, r, spec in zip(got, ref, meta["outputs"]):
        g, r = np.asarray(g), np.asarray(r, dtype=float)
        if g.dtype != np.float32:
            return f"{spec['name']}: float32 inputs gave {g.dtype}"
        g, r = g.reshape(n, -1).astype(float), r.reshape(n, -1)
        # the outputs are computed from terms of size S (the residual) or S per unit of tangent
        # (tangent coordinates are O(1), as fd.py assumes: S per unit of tangent)
        terms = S
        tol = F32_ULPS * eps32 * (np.abs(r).max(axis=1, initial=0.0) + terms)
        err = np.abs(g - r).max(axis=1, initial=0.0)
        if not np.all(err <= tol):
            s = int(np.argmax(err / np.maximum(tol, 1e-300)))
            return f"{spec['name']}: float32 off by {err[s]:.3g} at sample {s} (tolerance {tol[s]:.3g})"
    return "ok"


def verify_kernel(spec, meta, fn, samples: int, rng, mask=None, derived=None, adjust=None) -> KernelResult:
    """The checks of one kernel (module doc). derived: domain.sampled_inputs; adjust: the
    family's optional verify_sample(spec, inputs, rng) hook."""
    inputs = draw(spec, samples, rng, mask)
    if adjust is not None:
        inputs = adjust(spec, inputs, rng)
    if derived is not None:
        inputs = derived(inputs)
    result = KernelResult(spec.name, samples)
    outputs = call(fn, meta, inputs)
    bad = [o["name"] for o, v in zip(meta["outputs"], outputs) if not np.all(np.isfinite(v))]
    result.checks["finite"] = "ok" if not bad else f"not finite: {', '.join(bad)}"
    if jacobian_outputs(meta):
        result.jacobians, S = check_jacobians(fn, meta, inputs, derived)
    else:
        S = fd.term_scale(outputs[main_index(meta)], [])
    result.checks["batched"] = check_batched(fn, meta, inputs)
    result.checks["float32"] = check_float32(fn, meta, inputs, S)
    result.inputs = inputs
    return result


def select_families(names, out: Path) -> list:
    """The family modules to verify: the project's families (derive/errors/) named, or, with
    no names, every family of the project that has kernels in out/kernels.json."""
    from ..errors import families
    known = families()
    if names:
        unknown = [n for n in names if n not in known]
        if unknown:
            raise VerifyError(f"unknown family {unknown[0]!r} (known: {', '.join(known)})")
        return [known[n] for n in dict.fromkeys(names)]
    present = {k["family"] for k in read_listing(out)}
    chosen = [m for name, m in known.items() if name in present]
    if not chosen:
        raise VerifyError(f"{Path(out) / 'kernels.json'} lists no kernel of a known family")
    return chosen


def verify_family(family, out: Path, samples: int = 20, seed: int = 0, cpp: bool = False,
                  progress=None) -> list[KernelResult]:
    """Verify every kernel of `family` (FAMILY, KERNELS) in the output folder `out`."""
    from .domain import compile_domain, sampled_inputs
    out = Path(out)
    listing = {k["name"]: k for k in read_listing(out)}
    results, metas = [], []
    for index, spec in enumerate(family.KERNELS):
        meta = listing.get(spec.name)
        if meta is None:
            raise VerifyError(f"kernel {spec.name} of family {family.FAMILY} is not in {out / 'kernels.json'}: "
                              f"generate it into {out} first")
        rng = np.random.default_rng([seed, index])
        results.append(verify_kernel(spec, meta, kernel_function(out, meta), samples, rng,
                                     compile_domain(spec),
                                     sampled_inputs(spec) if spec.jacobians else None,
                                     getattr(family, "verify_sample", None)))
        metas.append(meta)
        if progress:
            progress(spec.name)
    for r in results:
        r.checks["C++"] = "-"
    if cpp:
        from . import cpp as cpp_check
        try:
            verdicts = cpp_check.check_family(out, metas, [r.inputs for r in results],
                                              [call(kernel_function(out, m), m, r.inputs)
                                               for m, r in zip(metas, results)])
        except RuntimeError as exc:          # no compiler or no Eigen: said once, not a failure
            verdicts = {r.name: f"skipped: {exc}" for r in results}
        for r in results:
            r.checks["C++"] = verdicts.get(r.name, "not checked")
    return results


# --- the table ------------------------------------------------------------------------------
def _flag(verdict: str) -> str:
    return {"ok": "ok", "-": "-"}.get(verdict, "skip" if verdict.startswith("skipped") else "FAIL")


def render_table(results: list[KernelResult]) -> str:
    head = ("kernel", "Jacobian", "worst |J-FD|", "tolerance", "err/tol", "samples", "batched",
            "float32", "C++", "result")
    rows = []
    for r in results:
        flags = [_flag(r.checks.get(c, "-")) for c in ("batched", "float32", "C++")]
        if not r.jacobians:
            rows.append((r.name, "(none)", "-", "-", "-", str(r.samples), *flags, "pass" if r.ok else "FAIL"))
        for j in r.jacobians:
            passed = j.ok and all(_passed(v) for v in r.checks.values())
            rows.append((r.name, j.name, f"{j.error:.2e}", f"{j.tol:.2e}", f"{j.ratio:.3f}",
                         str(r.samples), *flags, "pass" if passed else "FAIL"))
    widths = [max(len(h), *(len(row[k]) for row in rows)) if rows else len(h) for k, h in enumerate(head)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(head, widths)).rstrip()]
    lines += ["  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in rows]
    notes = []
    for r in results:
        for j in r.jacobians:
            for s, (i, k), J, D, tol in j.bad[:3]:
                notes.append(f"FAIL {r.name} {j.name}[{i},{k}] sample {s}: kernel {J:.10g}, "
                             f"finite difference {D:.10g}, tolerance {tol:.3g}")
        for check, verdict in r.checks.items():
            if not _passed(verdict):
                notes.append(f"FAIL {r.name} {check}: {verdict}")
    return "\n".join(lines + notes) + "\n"
