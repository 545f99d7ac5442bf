"""Chunked evaluation of the generated Python kernels is bit-identical to one whole-batch pass.

A batch of more than _CHUNK points is evaluated in slices of its leading axis (the
`_evaluate` helper of every generated module). These tests call each kernel of kernels.json
once through that path and once with _CHUNK raised above the batch size (one pass over
everything), and require every output to be equal bit for bit. The per-kernel chunk function
is wrapped to count its calls, so a test fails if the path it claims to cover was not taken.

The samplers are slow for some families (lines: ~2 ms a sample), so each kernel draws 61
valid samples once and the batches repeat them: 61 is prime and divides no chunk boundary, so
a slice taken at the wrong offset, a chunk written twice or one left unwritten (np.empty)
changes some output.
"""

from __future__ import annotations

import functools
import importlib

import numpy as np
import pytest

from .test_kernels_fd import KERNEL_IDS, KERNELS, call, kernel_function, sample_inputs

pytestmark = pytest.mark.numpy_only   # also run under the oldest NumPy: scripts/test_numpy_floor.sh


PERIOD = 61


@functools.lru_cache(maxsize=None)
def _samples(name):
    meta = KERNELS[KERNEL_IDS.index(name)]
    drawn = sample_inputs(meta, PERIOD, np.random.default_rng([71, KERNEL_IDS.index(name)]))
    return {k: np.asarray(v) for k, v in drawn.items()}


def _repeated(meta, n):
    """n points: the kernel's PERIOD samples, cycled along a new leading axis."""
    index = np.arange(n) % PERIOD
    return {k: v[index] for k, v in _samples(meta["name"]).items()}


def _counting_chunk(monkeypatch, meta):
    """Wrap the kernel's chunk function; returns the list its calls are appended to."""
    module = importlib.import_module(meta["python_module"])
    name = f"_{meta['python_function']}_chunk"
    inner, calls = getattr(module, name), []

    def counted(*args):
        calls.append(1)
        return inner(*args)

    monkeypatch.setattr(module, name, counted)
    return module, calls


def _assert_bit_identical(meta, chunked, whole):
    for o, a, b in zip(meta["outputs"], chunked, whole):
        assert (a is None) == (b is None), o["name"]
        if a is None:
            continue
        assert a.shape == b.shape and a.dtype == b.dtype, o["name"]
        differing = np.count_nonzero(np.ascontiguousarray(a).view(np.uint8) != np.ascontiguousarray(b).view(np.uint8))
        assert differing == 0, (f"{meta['name']}: {o['name']} differs between chunked and "
                                f"whole-batch evaluation in {differing} bytes")


@pytest.mark.parametrize("meta", KERNELS, ids=KERNEL_IDS)
def test_chunked_equals_whole_batch(meta, monkeypatch):
    """The module's own chunk size, 3 full chunks and a remainder of 123 points."""
    module, calls = _counting_chunk(monkeypatch, meta)
    n = 3 * module._CHUNK + 123
    inputs = _repeated(meta, n)
    fn = kernel_function(meta)
    chunked = call(fn, meta, inputs)
    assert len(calls) == 4
    monkeypatch.setattr(module, "_CHUNK", n)
    whole = call(fn, meta, inputs)
    assert len(calls) == 5
    _assert_bit_identical(meta, chunked, whole)


@pytest.mark.parametrize("meta", [k for k in KERNELS if len(k["inputs"]) >= 3],
                         ids=[k["name"] for k in KERNELS if len(k["inputs"]) >= 3])
def test_chunked_with_broadcast_inputs(meta, monkeypatch):
    """A (40, 7) batch in chunks of 9 rows (_CHUNK = 63): the second input has size 1 along
    the chunked axis and the third has no such axis (both are passed whole to every chunk);
    only some Jacobians are requested (the others stay None in every chunk)."""
    module, calls = _counting_chunk(monkeypatch, meta)
    rows, cols = 40, 7
    sampled = _repeated(meta, rows * cols)
    inputs = {}
    for k, i in enumerate(meta["inputs"]):
        a = np.asarray(sampled[i["name"]]).reshape((rows, cols) + tuple(i["shape"]))
        inputs[i["name"]] = a[:1] if k == 1 else a[0] if k == 2 else a
    jacobians = {o["name"] for o in meta["outputs"] if o["role"] == "jacobian"}
    wanted = set(sorted(jacobians)[:1])
    fn = kernel_function(meta)
    monkeypatch.setattr(module, "_CHUNK", 63)
    with np.errstate(all="ignore"):     # mixed samples need not be valid inputs
        chunked = call(fn, meta, inputs, jacobians=wanted)
        assert len(calls) == 5              # 4 × 9 rows + 4
        monkeypatch.setattr(module, "_CHUNK", rows * cols)
        whole = call(fn, meta, inputs, jacobians=wanted)
    assert len(calls) == 6
    _assert_bit_identical(meta, chunked, whole)
    assert chunked[0].shape[:2] == (rows, cols)
