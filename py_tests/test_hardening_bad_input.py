"""Every kernel fed its boundary and bad inputs (py_tests/bad_inputs.py: the generic cases;
py_tests/families/<family>.py: boundary_cases, the family's own), checked against
the behaviour its doc comment promises — NumPy always, and the C++ kernels (double and
float) when SLAMJAC_CPP_DRIVER names the driver program CMake builds from kernels.json
(cpp_tests/bad_input_driver.py; ctest runs this file that way, in the plain and the
sanitizer build, so a sanitizer report or a crash fails the C++ run).

The C++ outputs must also agree with NumPy's on every case: the same entries non-finite,
the finite ones equal to rounding (double: 1e-9 of the output's largest entry, as the
two evaluate the same expressions with different libm calls; float: 1e-3 of it, since
float32 rounding in a ~10³-operation expression can reach ~10⁻⁴ relative).
"""

from __future__ import annotations

import os
import subprocess
import warnings

import numpy as np
import pytest

from . import bad_inputs as B
from .test_kernels_fd import (KERNELS, SEED, call, check_jacobians_fd, family_module,
                              kernel_function, sample_inputs)

DRIVER = os.environ.get("SLAMJAC_CPP_DRIVER")
BACKENDS = ["python"] + (["cpp-double", "cpp-float"] if DRIVER else [])
FAMILIES = sorted({k["family"] for k in KERNELS})


def python_evaluate(meta, inputs, dtype=np.float64):
    fn = kernel_function(meta)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")      # NaN/Inf inputs warn under NumPy's defaults
        out = call(fn, meta, {k: np.asarray(v, dtype=dtype) for k, v in inputs.items()})
    return [np.asarray(o) for o in out]


def cpp_evaluate(meta, cases, scalar):
    """All cases of one kernel through the driver in one process: outputs per case."""
    lines = []
    for inputs in cases:
        values = np.concatenate([np.asarray(inputs[i["name"]], dtype=float).reshape(-1) for i in meta["inputs"]])
        lines.append(" ".join([meta["name"], scalar] + [repr(float(v)) for v in values]))
    proc = subprocess.run([DRIVER], input="\n".join(lines) + "\n", capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"driver exit {proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}"
    rows = proc.stdout.splitlines()
    assert len(rows) == len(cases), (len(rows), len(cases), proc.stderr[-2000:])
    results = []
    for row in rows:
        flat = np.array([float(v) for v in row.split()])
        outs, k = [], 0
        for spec in B.ordered_outputs(meta):
            size = int(np.prod(spec["shape"]))
            outs.append(flat[k:k + size].reshape(spec["shape"]))
            k += size
        assert k == flat.size
        results.append(outs)
    return results


def base_sample(meta):
    """One valid sample of the kernel's family sampler (sample 5: past the special ones)."""
    rng = np.random.default_rng([SEED, 99])
    inputs = sample_inputs(meta, 32, rng)     # (the line sampler wants ≥ 24)
    return {k: np.array(v[5], dtype=float) for k, v in inputs.items()}


def cases_for(meta):
    base = base_sample(meta)
    cases = B.generic_cases(meta, base, python_evaluate)
    family = getattr(family_module(meta["family"]), "boundary_cases", None)
    if family is not None:
        cases += family(meta, base)
    return cases


_CASES: dict[str, list] = {}


def cached_cases(meta):
    if meta["name"] not in _CASES:
        _CASES[meta["name"]] = cases_for(meta)
    return _CASES[meta["name"]]


def test_every_family_has_boundary_cases():
    missing = [f for f in FAMILIES if not callable(getattr(family_module(f), "boundary_cases", None))]
    assert not missing, (f"no boundary_cases(meta, base) in py_tests/families/ for {missing} "
                         "(the cases its preconditions name: depth, degeneracies, …)")


@pytest.mark.parametrize("meta", KERNELS, ids=[k["name"] for k in KERNELS])
def test_doc_comment_states_preconditions_and_non_finite_behaviour(meta):
    from .test_kernels_fd import GENERATED
    header = (GENERATED / "cpp" / "include" / meta["cpp_header"]).read_text(encoding="utf-8")
    module = (GENERATED / "python" / (meta["python_module"].replace(".", "/") + ".py")).read_text(encoding="utf-8")
    fn_doc = kernel_function(meta).__doc__
    assert "// Preconditions: " in header and "Preconditions: " in fn_doc
    assert "// Non-finite inputs: " in header and "Non-finite inputs: " in fn_doc
    assert "def " + meta["python_function"] in module


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("meta", KERNELS, ids=[k["name"] for k in KERNELS])
def test_bad_and_boundary_inputs(meta, backend):
    cases = cached_cases(meta)
    reference = [python_evaluate(meta, c.inputs) for c in cases]
    if backend == "python":
        got = reference
    else:
        scalar = backend.split("-")[1]
        got = cpp_evaluate(meta, [c.inputs for c in cases], scalar)
        if scalar == "float":
            reference = [python_evaluate(meta, c.inputs, np.float32) for c in cases]
    failures = []
    for case, outputs, ref in zip(cases, got, reference):
        try:
            case.check(meta, case.inputs, outputs, f32=backend == "cpp-float")
            if backend != "python":
                _agree(meta, outputs, ref, 1e-9 if backend == "cpp-double" else 1e-3)
        except AssertionError as exc:
            failures.append(f"{case.name}: {str(exc)[:400]}")
    assert not failures, f"{len(failures)} of {len(cases)} cases:\n" + "\n".join(failures[:20])


def _agree(meta, got, ref, rel):
    for spec, g, r in zip(B.ordered_outputs(meta), got, ref):
        r = np.asarray(r, dtype=float)
        assert g.shape == r.shape, (spec["name"], g.shape, r.shape)
        assert np.array_equal(np.isnan(g), np.isnan(r)), (spec["name"], "NaN pattern differs", g, r)
        assert np.array_equal(np.isinf(g), np.isinf(r)), (spec["name"], "Inf pattern differs", g, r)
        fin = np.isfinite(r)
        if fin.any():
            tol = rel * max(1.0, float(np.abs(r[fin]).max()))
            assert np.all(np.abs(g[fin] - r[fin]) <= tol), (spec["name"], float(np.abs(g[fin] - r[fin]).max()), tol)


@pytest.mark.parametrize("meta", KERNELS, ids=[k["name"] for k in KERNELS])
def test_boundary_jacobians_against_finite_differences(meta):
    # At the boundary points that the doc calls finite and accurate (angles 0, π and
    # π − 1e-6, a point at infinity, behind the camera, non-unit quaternions): the FD check.
    fn = kernel_function(meta)
    failures = []
    for case in cached_cases(meta):
        if not case.fd:
            continue
        batch = {k: np.asarray(v, dtype=float)[None] for k, v in case.inputs.items()}
        found, _ = check_jacobians_fd(fn, meta, batch)
        failures += [f"{case.name}: {f}" for f in found[:3]]
    assert not failures, "\n".join(failures[:20])


def test_nan_dependence_is_not_empty():
    # The NaN checks are only as strong as the dependence masks: every kernel's residual
    # depends on some input entry, so the masks cannot all be empty.
    for meta in KERNELS:
        masks = [c.depends["masks"][0] for c in cached_cases(meta) if c.kind == "nan"]
        assert any(m.any() for m in masks), meta["name"]


def test_case_counts(capsys):
    # The counts the report quotes (printed with -s; asserted to be the documented floor).
    rows = []
    for meta in KERNELS:
        cases = cached_cases(meta)
        kinds = {k: sum(c.kind == k for c in cases) for k in ("nan", "inf", "rotation", "family")}
        rows.append((meta["name"], len(cases), kinds))
        assert kinds["nan"] > 0 and kinds["inf"] == 2 * kinds["nan"]
    with capsys.disabled():
        if os.environ.get("SLAMJAC_PRINT_COUNTS"):
            for name, total, kinds in rows:
                print(f"{name:<40} {total:4d}  " + "  ".join(f"{k} {v}" for k, v in kinds.items()))
