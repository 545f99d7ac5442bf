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
* every fused linearization kernels.json lists under the kernel ("linearizations",
  docs/linearization.md), per weight form, at the same samples with a weight w ∈ [0.05, 4]
  and an upper W (WᵀW = AᵀA + I, A normal, NaN below the diagonal, which must not be read):
  r_w, cost, each H and g block equal to the products W·e, ½‖W·e‖², (WJ)ᵀ(WJ), (WJ)ᵀ(W·e)
  formed here from the kernel's own e and J, to 1e-12 of the sum of the absolute values of
  each entry's terms (plus 1e-12 of the output's largest); each diagonal block H_a_a
  exactly symmetric; and, for the last form listed (sqrt_info where there is one: the
  general W; the forms share the kernel's J, which the products above tie them to), g
  equal to the finite difference of the cost through each Jacobian's retraction (fd.py), S there the larger of fd.term_scale and the cost's own
  term size cost + Σ_k |W·e|_k·(|W|·1)_k·S (S the residual's term scale), plus g's own
  rounding from e's, 8·ε·S·(|WJ|ᵀ|W|·1);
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
LINEARIZATION_RTOL = 1e-12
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


def _block_name(jacobian: str) -> str:
    return jacobian[2:] if jacobian.startswith("J_") else jacobian


def check_linearizations(meta, functions, inputs, S, rng, derived=None) -> str:
    """The linearization checks of the module doc for every linearization of `meta`;
    functions: {linearization name: its Python function}. "-" when it has none."""
    lins = meta.get("linearizations") or []
    if not lins:
        return "-"
    outputs = call(functions[meta["name"]], meta, inputs)
    e = np.asarray(outputs[main_index(meta)], dtype=float)
    jacobians = jacobian_outputs(meta)
    Js = [np.asarray(outputs[i], dtype=float) for i, _ in jacobians]
    n, m = e.shape
    J = np.concatenate(Js, axis=2)
    A = rng.normal(size=(n, m, m))
    W = np.swapaxes(np.linalg.cholesky(np.einsum("nki,nkj->nij", A, A) + np.eye(m)), 1, 2)
    W_read = W.copy()
    W_read[:, np.tril_indices(m, -1)[0], np.tril_indices(m, -1)[1]] = np.nan
    w = rng.uniform(0.05, 4.0, size=n)
    names = [_block_name(o["name"]) for _, o in jacobians]
    starts = np.cumsum([0] + [o["shape"][-1] for _, o in jacobians])
    unknown = sorted({lin["weight"] for lin in lins} - {"none", "scalar", "sqrt_info"})
    if unknown:
        return f"skipped: weight form {unknown[0]!r} is not one verify knows"
    for lin in lins:
        Wm = {"none": np.broadcast_to(np.eye(m), (n, m, m)), "scalar": np.sqrt(w)[:, None, None] * np.eye(m),
              "sqrt_info": W}[lin["weight"]]
        weight = {"none": (), "scalar": (w,), "sqrt_info": (W_read,)}[lin["weight"]]
        fn = functions[lin["name"]]

        def run(x, fn=fn, weight=weight):
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore")
                out = fn(*[x[i["name"]] for i in meta["inputs"]], *weight)
            return {o["name"]: np.asarray(v, dtype=float) for o, v in zip(lin["outputs"], out)}

        got = run(inputs)
        WJ, We = Wm @ J, np.einsum("nij,nj->ni", Wm, e)
        aWJ, aWe = np.abs(Wm) @ np.abs(J), np.einsum("nij,nj->ni", np.abs(Wm), np.abs(e))
        ref = {"r_w": (We, aWe), "cost": (0.5 * (We * We).sum(axis=1), 0.5 * (aWe * aWe).sum(axis=1))}
        g, ag = np.einsum("nki,nk->ni", WJ, We), np.einsum("nki,nk->ni", aWJ, aWe)
        H, aH = np.swapaxes(WJ, 1, 2) @ WJ, np.swapaxes(aWJ, 1, 2) @ aWJ
        for a, name_a in enumerate(names):
            sa = slice(starts[a], starts[a + 1])
            ref[f"g_{name_a}"] = (g[:, sa], ag[:, sa])
            for b in range(a, len(names)):
                sb = slice(starts[b], starts[b + 1])
                ref[f"H_{name_a}_{names[b]}"] = (H[:, sa, sb], aH[:, sa, sb])
        for name, (value, scale) in ref.items():
            if name not in got or got[name].size != value.size:
                return f"{lin['name']}: output {name} missing or of the wrong shape"
            err = np.abs(got[name].reshape(value.shape) - value)
            largest = scale.reshape(n, -1).max(axis=1).reshape((-1,) + (1,) * (scale.ndim - 1))
            tol = LINEARIZATION_RTOL * (scale + largest)
            if not np.all(err <= tol):
                ratio = (err / np.maximum(tol, 1e-300)).reshape(n, -1)
                s, k = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
                return (f"{lin['name']}.{name} differs from the product of the kernel's own e and J at "
                        f"sample {s} by {err.reshape(n, -1)[s, k]:.3g} (tolerance {tol.reshape(n, -1)[s, k]:.3g})")
        for name_a in names:
            block = got[f"H_{name_a}_{name_a}"]
            block = block if block.ndim == 3 else block.reshape(n, 1, 1)
            if not np.array_equal(block, np.swapaxes(block, 1, 2)):
                return f"{lin['name']}.H_{name_a}_{name_a} is not exactly symmetric"
        if lin is not lins[-1]:
            continue                  # the finite differences for one form (below)
        aW1 = np.abs(Wm).sum(axis=2)
        S_cost = got["cost"].reshape(n) + np.sum(np.abs(We) * aW1, axis=1) * S
        for (idx, o), name_a, Jk in zip(jacobians, names, Js):
            D, T = fd.fd_jacobian(lambda x: run(x)["cost"], inputs, o["wrt"], o["retraction"],
                                  o["shape"][-1], derived=derived)
            Sg = np.maximum(fd.term_scale(got["cost"], [(D, [inputs[v] for v in o["wrt"]])]), S_cost)
            own = fd.ROUNDING * fd.EPS * np.einsum("nki,nk->ni", np.abs(Wm @ Jk), aW1) * S[:, None]
            tol = fd.tolerance(Sg, D, T)[:, 0, :] + own
            err = np.abs(got[f"g_{name_a}"].reshape(tol.shape) - D[:, 0, :])
            if not np.all(err <= tol):
                s, k = np.unravel_index(int(np.argmax(err / tol)), err.shape)
                return (f"{lin['name']}.g_{name_a}[{k}] sample {s}: {got[f'g_{name_a}'].reshape(tol.shape)[s, k]:.10g}, "
                        f"finite difference of the cost {D[s, 0, k]:.10g}, tolerance {tol[s, k]:.3g}")
    return "ok"


def verify_kernel(spec, meta, fn, samples: int, rng, mask=None, derived=None, adjust=None,
                  linearizations=None) -> KernelResult:
    """The checks of one kernel (module doc). derived: domain.sampled_inputs; adjust: the
    family's optional verify_sample(spec, inputs, rng) hook; linearizations: {name: Python
    function} of the linearizations kernels.json lists for it."""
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
    result.checks["linearization"] = check_linearizations(
        meta, {meta["name"]: fn, **(linearizations or {})}, inputs, S, rng, derived)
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
        lins = {lin["name"]: kernel_function(out, dict(meta, python_function=lin["python_function"]))
                for lin in meta.get("linearizations") or ()}
        results.append(verify_kernel(spec, meta, kernel_function(out, meta), samples, rng,
                                     compile_domain(spec),
                                     sampled_inputs(spec) if spec.jacobians else None,
                                     getattr(family, "verify_sample", None), lins))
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
            "float32", "lin", "C++", "result")
    rows = []
    for r in results:
        flags = [_flag(r.checks.get(c, "-")) for c in ("batched", "float32", "linearization", "C++")]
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
