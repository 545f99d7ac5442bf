"""Property-based tests (Hypothesis) over every generated Python kernel in kernels.json.

Hypothesis draws the seed and batch size of each kernel's family sampler
(py_tests/families/<family>.py, which knows what a valid input is: rotations over every
angle regime, points in front, proper lines, …) and checks, on every sample:

* FD agreement: the Jacobians against central differences on the manifold, with the
  checker and tolerance model of test_kernels_fd.py (8·ε·S/h + 1e-12·max|J|);
* batched ≡ unbatched: one call on the batch equals a call per sample (1e-12 relative,
  the same statement as test_kernels_fd's, over many more samplings);
* float32 vs float64: the float32 evaluation on float32-rounded inputs stays within
  64 float32 ulps of the output's size (+ the family's term scale) of the float64
  evaluation on the same inputs — the bound test_kernels_fd states (measured worst 9 ulps).

CI runs the "ci" profile: derandomized (a fixed seed), no example database, a fixed
number of examples; `HYPOTHESIS_PROFILE=dev` explores new seeds each run. Every property
counts the samples it checked and asserts the floor it promises (the report's numbers).
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from . import numeric as N
from .test_kernels_fd import (KERNELS, family_module, call, check_jacobians_fd, kernel_function,
                              residual_scale, sample_inputs)

COMMON = dict(deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("ci", derandomize=True, **COMMON)
settings.register_profile("dev", **COMMON)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

IDS = [k["name"] for k in KERNELS]
MIN_BATCH = 24            # the line sampler draws its first 24 samples with c > 0
seeds = st.integers(min_value=0, max_value=2**63 - 1)

# examples × samples per example: FD 20 × 24 = 480, batched 16 × 24–64, float32 28 × 24–64
FD_EXAMPLES, BATCH_EXAMPLES, F32_EXAMPLES = 20, 16, 28


def _report(meta, checked):
    if os.environ.get("SLAMJAC_PRINT_COUNTS"):
        import inspect
        print(f"\n{inspect.stack()[1].function} {meta['name']}: {len(checked)} examples, "
              f"{sum(checked)} samples")


def _sample(meta, seed, n):
    return sample_inputs(meta, n, np.random.default_rng([seed, IDS.index(meta["name"])]))


@pytest.mark.parametrize("meta", KERNELS, ids=IDS)
def test_jacobians_agree_with_finite_differences(meta):
    fn, checked = kernel_function(meta), []

    @settings(max_examples=FD_EXAMPLES)
    @given(seed=seeds)
    def prop(seed):
        inputs = _sample(meta, seed, MIN_BATCH)
        failures, _ = check_jacobians_fd(fn, meta, inputs)
        assert not failures, "\n".join(map(str, failures[:5]))
        checked.append(MIN_BATCH)

    prop()
    _report(meta, checked)
    assert sum(checked) >= FD_EXAMPLES * MIN_BATCH


@pytest.mark.parametrize("meta", KERNELS, ids=IDS)
def test_batched_equals_unbatched(meta):
    fn, checked = kernel_function(meta), []

    @settings(max_examples=BATCH_EXAMPLES)
    @given(seed=seeds, n=st.integers(MIN_BATCH, 64))
    def prop(seed, n):
        inputs = _sample(meta, seed, n)
        batched = call(fn, meta, inputs)
        for s in range(n):
            single = call(fn, meta, {k: v[s] for k, v in inputs.items()})
            for b, o in zip(batched, single):
                np.testing.assert_allclose(o, b[s], rtol=1e-12, atol=1e-12 * np.abs(b[s]).max())
        checked.append(n)

    prop()
    _report(meta, checked)
    assert sum(checked) >= BATCH_EXAMPLES * MIN_BATCH


@pytest.mark.parametrize("meta", KERNELS, ids=IDS)
def test_float32_agrees_with_float64(meta):
    fn, checked = kernel_function(meta), []
    eps32 = float(np.finfo(np.float32).eps)
    hook = getattr(family_module(meta["family"]), "jacobian_scale", None)

    @settings(max_examples=F32_EXAMPLES)
    @given(seed=seeds, n=st.integers(MIN_BATCH, 64))
    def prop(seed, n):
        inputs = _sample(meta, seed, n)
        rounded = {k: v.astype(np.float32) for k, v in inputs.items()}
        got = call(fn, meta, rounded)
        ref = call(fn, meta, {k: v.astype(np.float64) for k, v in rounded.items()})
        scale = residual_scale(meta, {k: v.astype(np.float64) for k, v in rounded.items()})
        for g, r, spec in zip(got, ref, meta["outputs"]):
            assert g.dtype == np.float32, spec["name"]
            axes = tuple(range(1, g.ndim))
            terms = scale if spec["jacobian_of"] is None else (hook(meta, inputs, spec["name"]) if hook else 0)
            tol = 64 * eps32 * (np.abs(r).max(axis=axes) + terms)
            err = np.abs(g.astype(np.float64) - r).max(axis=axes)
            assert np.all(err <= tol), (spec["name"], float((err / tol).max()))
        checked.append(n)

    prop()
    _report(meta, checked)
    assert sum(checked) >= F32_EXAMPLES * MIN_BATCH


def test_properties_cover_every_kernel():
    assert {k["name"] for k in KERNELS} == set(IDS) and len(IDS) == len(set(IDS))
    assert N.EPS > 0
