"""Every derivation strategy the generator compares gives the same Jacobians.

The code generator keeps the cheapest of several derivations of each kernel (forward
mode plain or with named tangents, reverse mode from each cut: derive()'s docstring).
They must agree in value, or "the cheapest" could silently pick a wrong one. Here every
strategy's outputs, with all intermediates substituted, are evaluated at valid sample
points (the families' samplers) and compared with forward mode's. The generated kernels
themselves are checked against finite differences in test_kernels_fd.py; this test
covers the strategies that were *not* chosen, on the small kernels of each family where
reverse mode competes (the large ones take minutes to enumerate).
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import numpy as np
import pytest

from derive import kernel as K
from derive import series
from derive import strategy
from derive.codegen import ir as ir_mod
from derive.errors import families

KERNELS = {k["name"]: k for k in json.loads(
    (Path(__file__).resolve().parents[1] / "generated" / "kernels.json").read_text(encoding="utf-8"))}
CASES = ["ReprojectionErrorSe3Left", "ReprojectionErrorSo3xR3Left", "HostToTargetWarp",
         "PhotometricError", "PhotometricErrorBilinear"]
N_POINTS = 12


def _spec(name):
    meta = KERNELS[name]
    return next(s for s in families()[meta["family"]].KERNELS if s.name == name)


def _evaluate(derived, inputs, n):
    args, values = [], []
    for name, M in derived.symbols.items():
        a = np.asarray(inputs[name], dtype=float).reshape(n, -1)
        for k, s in enumerate(M):                 # row-major, like the arrays
            args.append(s)
            values.append(a[:, k])
    out = {}
    for name, M in derived.output_expressions().items():
        f = series.lambdify(args, list(M))
        rows = [np.broadcast_to(np.asarray(v, dtype=float), (n,)) for v in f(*values)]
        out[name] = np.stack(rows, axis=1)
    return out


@pytest.mark.parametrize("name", CASES)
def test_every_strategy_agrees_with_forward_mode(name):
    spec = _spec(name)
    family = importlib.import_module(f"py_tests.families.{KERNELS[name]['family']}")
    inputs = family.sample(KERNELS[name], N_POINTS, np.random.default_rng(7))
    candidates = strategy.strategies(spec)
    assert len(candidates) > 2, f"{name}: no reverse-mode strategy was compared"
    want = _evaluate(candidates[0], inputs, N_POINTS)
    for d in candidates[1:]:
        got = _evaluate(d, inputs, N_POINTS)
        for out, W in want.items():
            scale = np.max(np.abs(W)) + 1.0
            assert np.max(np.abs(got[out] - W)) <= 1e-10 * scale, f"{name}: {out} differs"


def test_the_generator_keeps_the_cheapest():
    spec = _spec("PhotometricError")
    counts = [ir_mod.build(d).op_count for d in strategy.strategies(spec)]
    assert strategy.cheapest(spec).op_count == min(counts)
    assert min(counts) < counts[0]         # reverse mode beats forward mode here


def test_reverse_mode_rejects_a_cut_before_a_lie_group_rule():
    spec = _spec("RelativePoseErrorSe3Left")
    with pytest.raises(K.SpecError, match="Lie-group rule"):
        K.derive(spec, reverse_from=0)


def test_reverse_mode_rejects_a_cut_outside_the_definitions():
    spec = _spec("PhotometricError")
    with pytest.raises(K.SpecError, match="outside"):
        K.derive(spec, reverse_from=10_000)


def test_derived_kernel_is_immutable():
    """derive() is cached and its result shared by the code generator and the audit, so
    nothing may change it: every field, matrix and mapping refuses a write (and a pickled
    copy, as the cache stores it, stays equal and immutable)."""
    import dataclasses
    import pickle

    derived = K.derive(_spec("ReprojectionErrorSe3Left"))
    assert derived is K.derive(_spec("ReprojectionErrorSe3Left"))
    name = next(iter(derived.jacobians))
    attempts = [
        lambda: setattr(derived, "residual", derived.residual),
        lambda: derived.residual.__setitem__((0, 0), 0),
        lambda: derived.jacobians[name].__setitem__((0, 0), 0),
        lambda: derived.jacobians.__setitem__(name, derived.residual),
        lambda: derived.jacobians.pop(name),
        lambda: derived.values.update({}),
        lambda: derived.symbols["R"].__setitem__((0, 0), 0),
        lambda: derived.intermediates.append(derived.intermediates[0]),
    ]
    for attempt in attempts:
        with pytest.raises((TypeError, AttributeError, dataclasses.FrozenInstanceError)):
            attempt()
    copy = pickle.loads(pickle.dumps(derived.jacobians))
    assert copy == derived.jacobians
    with pytest.raises(TypeError):
        copy[name] = derived.residual


# --- a pinned reverse cut: KernelSpec(tangents="reverse:<let name>") --------------------
def test_a_pinned_reverse_cut_is_the_named_quantitys_start():
    from derive.errors import vio
    spec = vio.PROJECTION_KERNEL
    assert spec.tangents == "reverse:f_bi"
    derived = K.derive(spec)
    cut = strategy.reverse_cut(spec, "f_bi")
    assert cut in derived.group_starts and derived.intermediates[cut][0].name == "_f_bi0"
    assert derived.intermediates[cut - 1][0].name.startswith("_R_bc")   # the let before it


def test_a_pinned_reverse_cut_must_name_a_let():
    import dataclasses
    from derive.errors import vio
    from derive.spec import SpecError
    with pytest.raises(SpecError, match=r"VioProjectionError: tangents='reverse:f_nowhere' names no"):
        strategy.cheapest(dataclasses.replace(vio.PROJECTION_KERNEL, tangents="reverse:f_nowhere"))
    with pytest.raises(SpecError, match=r"tangents must be .* got 'reverse:1x'"):
        K.derive(dataclasses.replace(vio.PROJECTION_KERNEL, tangents="reverse:1x"))


def test_a_fixed_reverse_cut_is_the_one_the_search_would_build():
    # KernelSpec(tangents="reverse:<let name>") builds exactly derive(reverse_from=<where that
    # quantity starts>), without the search; a name that is no let() quantity is refused.
    import dataclasses
    spec = _spec("PhotometricError")
    plain = K.derive(spec)
    first = plain.intermediates[plain.group_starts[1]][0].name.lstrip("_")[:-1]   # "_X_cam0" → "X_cam"
    fixed = dataclasses.replace(spec, tangents=f"reverse:{first}")
    assert strategy.reverse_cut(fixed, first) == plain.group_starts[1]
    got = K.derive(spec, reverse_from=strategy.reverse_cut(fixed, first)).jacobians
    assert got != K.derive(spec).jacobians           # not forward mode
    assert strategy.cheapest(fixed).op_count == min(
        ir_mod.build(K.derive(spec, named_tangents=named, reverse_from=plain.group_starts[1])).op_count
        for named in (False, True))
    with pytest.raises(K.SpecError, match="names no single let"):
        strategy.reverse_cut(dataclasses.replace(spec, tangents="reverse:no_such_quantity"), "no_such_quantity")
    with pytest.raises(K.SpecError, match="tangents must be"):
        K.derive(dataclasses.replace(spec, tangents="backwards"))



def test_cheapest_builds_each_distinct_derivation_once(monkeypatch):
    """Strategies that derive the very same kernel (ReprojectionErrorSe3Left: two reverse
    cuts with nothing to name give the same program as the plain ones) are built once per
    build kind."""
    from derive import strategy
    from derive.errors import families
    spec = next(s for s in families()["reprojection"].KERNELS if s.name == "ReprojectionErrorSe3Left")
    derivations = strategy.strategies(spec)
    distinct = len({strategy._identity(d) for d in derivations})
    assert distinct < len(derivations)          # the case this guards exists
    calls = []
    real = strategy.ir_mod.build

    class Counting:
        @staticmethod
        def build(d, **how):
            calls.append((strategy._identity(d), tuple(sorted(how.items()))))
            return real(d, **how)

    monkeypatch.setattr(strategy, "ir_mod", Counting)
    strategy.cheapest(spec)
    assert len(calls) == len(set(calls))
    assert sum(1 for _, how in calls if how == (("optimizations", None),)) == distinct
