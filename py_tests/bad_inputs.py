"""Boundary and bad inputs for every generated kernel, with the behaviour each kernel's doc
comment promises for them (its "Preconditions" and "Non-finite inputs" paragraphs).

A case is one input sample (no batch dimension) and a check of the outputs. Generic cases
come from generated/kernels.json alone, so every kernel of every family gets them:

* NaN in each input entry, one at a time: every output entry that depends on that entry
  (it changes when the entry is nudged, at the same point) must be NaN;
* +Inf and −Inf in each input entry: no exception and outputs of the documented shapes
  (what they hold is unspecified; the C++ run must agree with NumPy entry by entry);
* each rotation input set to the identity (angle 0) and to exact rotations by π about
  x, y and z, and to π − 1e-6 about a generic axis: every output finite (a Log at a
  relative angle of exactly π included); and pushed off orthonormal by noise of 1e-6 and
  1e-2 per entry: every output finite.

Family cases add what each family's preconditions name (zero and negative depth, points
at infinity, degenerate lines, non-unit quaternions, an exact π in a Log): the function
boundary_cases(meta, base) of py_tests/families/<family>.py, which builds them with the
Case type and the checks below. A family without one fails
test_every_family_has_boundary_cases, naming itself.

Expected values are derived here or in numeric.py / py_tests/families, never from the
kernels' own formulas.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import numeric as N

PI_ROTATIONS = {"pi_x": np.diag([1.0, -1.0, -1.0]), "pi_y": np.diag([-1.0, 1.0, -1.0]),
                "pi_z": np.diag([-1.0, -1.0, 1.0])}
GENERIC_AXIS = np.array([0.48, -0.6, 0.64])      # unit: 0.2304 + 0.36 + 0.4096 = 1


@dataclass
class Case:
    kernel: str
    name: str
    inputs: dict                     # {input name: array}, one sample
    check: Callable                  # check(meta, inputs, outputs, f32=False) raises AssertionError
    fd: bool = False                 # also compare the Jacobians with finite differences
    kind: str = "family"             # "nan", "inf", "rotation" or "family" (for the counts)
    depends: dict = field(default_factory=dict)


# --- checks ---------------------------------------------------------------------------------
def all_finite(meta, inputs, outputs, f32=False):
    for spec, out in zip(ordered_outputs(meta), outputs):
        assert np.all(np.isfinite(out)), f"{spec['name']} is not finite: {out}"


def residual_not_finite(meta, inputs, outputs, f32=False):
    assert not np.all(np.isfinite(outputs[0])), f"residual is finite: {outputs[0]}"


def jacobians_not_finite(meta, inputs, outputs, f32=False):
    for spec, out in zip(ordered_outputs(meta), outputs):
        if spec["role"] == "jacobian":
            assert not np.all(np.isfinite(out)), f"{spec['name']} is finite: {out}"


def shapes_only(meta, inputs, outputs, f32=False):
    for spec, out in zip(ordered_outputs(meta), outputs):
        assert out.shape == tuple(spec["shape"]), (spec["name"], out.shape)


def close(got, expected, rel64, f32):
    """|got − expected| ≤ rel·max(1, max|expected|): rel64 in double; in float, 64 float32
    ulps (the expected value is computed in double, so float rounding is all that's left)."""
    rel = 64 * float(np.finfo(np.float32).eps) if f32 else rel64
    expected = np.asarray(expected, dtype=float)
    tol = rel * max(1.0, float(np.abs(expected).max()))
    err = float(np.abs(np.asarray(got, dtype=float) - expected).max())
    assert err <= tol, f"off by {err:.3g} (tolerance {tol:.3g}): {got} vs {expected}"


def ordered_outputs(meta):
    """The main output first, then the others in kernels.json order (the Python return order)."""
    main = [o for o in meta["outputs"] if o["main"]]
    return main + [o for o in meta["outputs"] if not o["main"]]


def both(*checks):
    def check(meta, inputs, outputs, f32=False):
        for c in checks:
            c(meta, inputs, outputs, f32)
    return check


# --- generic cases ---------------------------------------------------------------------------
def _entries(inputs, meta):
    for spec in meta["inputs"]:
        value = np.asarray(inputs[spec["name"]], dtype=float)
        for index in np.ndindex(value.shape):
            yield spec["name"], index


def _with(inputs, name, index, value):
    out = {k: np.array(v, dtype=float, copy=True) for k, v in inputs.items()}
    if index == ():
        out[name] = np.array(value, dtype=float)
    else:
        out[name][index] = value
    return out


def nan_check(depends):
    """Entries that depend on the NaN'd input entry must be NaN (the rest: anything)."""
    def check(meta, inputs, outputs, f32=False):
        for spec, out, dep in zip(ordered_outputs(meta), outputs, depends):
            missed = dep & ~np.isnan(out)
            assert not missed.any(), (f"{spec['name']}: entries {np.argwhere(missed).tolist()} depend on "
                                      f"the NaN input but are {out[missed]}")
    return check


def dependence(evaluate, meta, inputs, name, index):
    """Which output entries change when input entry (name, index) is nudged by ±1e-3
    (relative), at this point: a boolean mask per output."""
    base = evaluate(meta, inputs)
    x = float(np.asarray(inputs[name])[index])
    h = 1e-3 * max(1.0, abs(x))
    masks = [np.zeros(b.shape, dtype=bool) for b in base]
    for sign in (1.0, -1.0):
        moved = evaluate(meta, _with(inputs, name, index, x + sign * h))
        for m, a, b in zip(masks, moved, base):
            m |= (a != b) & np.isfinite(a) & np.isfinite(b)
    return masks


def generic_cases(meta, inputs, evaluate):
    cases = []
    for name, index in _entries(inputs, meta):
        where = f"{name}{list(index) if index else ''}"
        dep = dependence(evaluate, meta, inputs, name, index)
        cases.append(Case(meta["name"], f"nan in {where}", _with(inputs, name, index, np.nan),
                          nan_check(dep), kind="nan", depends={"masks": dep}))
        for sign in (1.0, -1.0):
            cases.append(Case(meta["name"], f"{'+' if sign > 0 else '-'}inf in {where}",
                              _with(inputs, name, index, sign * np.inf), shapes_only, kind="inf"))
    rotations = [i["name"] for i in meta["inputs"] if i["kind"] == "rotation"]
    specials = {"angle 0": np.eye(3), **{f"angle pi ({k[-1]})": v for k, v in PI_ROTATIONS.items()},
                "angle pi-1e-6": N.so3_exp((math.pi - 1e-6) * GENERIC_AXIS)}
    drift = np.random.default_rng(7).normal(size=(2, 3, 3))
    for rot in rotations:
        # documented: a rotation slightly off orthonormal still gives finite values
        for scale_, noise in zip((1e-6, 1e-2), drift):
            x = dict(inputs, **{rot: np.asarray(inputs[rot]) + scale_ * noise})
            cases.append(Case(meta["name"], f"{rot} off orthonormal by {scale_:g}", x, all_finite,
                              kind="rotation"))
        for label, R in specials.items():
            x = dict(inputs, **{rot: R.copy()})
            # (no FD check here: a rotation swapped in breaks the geometry the family's
            # FD scale model assumes; the family cases below place their points for it)
            cases.append(Case(meta["name"], f"{rot} at {label}", x, all_finite, kind="rotation"))
    return cases
