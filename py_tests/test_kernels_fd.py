"""Every generated Python kernel against finite differences on the manifold.

Driven by generated/kernels.json: for each kernel, random valid inputs come from its
family's sampler (py_tests/families/<family>.py), and every Jacobian output is compared with a
central difference of the residual, perturbing the inputs it is taken w.r.t. exactly
as its "retraction" says (derive/verify/manifold.py implements the retractions again in
NumPy, independently of derive/'s SymPy; the finite differences are derive/verify/fd.py's,
shared with `slamjac verify`). A new family needs one module there (sampler, reference residual, scale); a new retraction needs one function in derive/verify/manifold.py's RETRACTIONS — the tests below
fail, naming what is missing, until they exist. Optional family hooks (absent: no effect):
resample(meta, inputs, moved) for inputs derived from others (an image sampled at the
warped pixel), keep_in_front(meta, inputs) for the special-points test, and
jacobian_scale(meta, inputs, name) for the float32 test (see py_tests/families/photometric.py).
"""

from __future__ import annotations

import importlib
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from derive.verify import fd as verify_fd

from . import numeric as N

REPO = Path(__file__).resolve().parents[1]
GENERATED = REPO / "generated"
sys.path.insert(0, str(GENERATED / "python"))

KERNELS = json.loads((GENERATED / "kernels.json").read_text(encoding="utf-8"))
KERNEL_IDS = [k["name"] for k in KERNELS]
SEED = 1234
N_SAMPLES = 240


def kernel_function(meta):
    return getattr(importlib.import_module(meta["python_module"]), meta["python_function"])


def residual_index(meta):
    """The main output (a residual, or a map's value: kernels.json "main")."""
    (idx,) = [i for i, o in enumerate(meta["outputs"]) if o["main"]]
    return idx


def jacobian_outputs(meta):
    return [(i, o) for i, o in enumerate(meta["outputs"]) if o["role"] == "jacobian"]


def call(fn, meta, inputs, jacobians=True):
    """Call a kernel with inputs {name: array} in its declared order; jacobians may be
    True/False (all) or a set of Jacobian names to request."""
    flags = {}
    for _, o in jacobian_outputs(meta):
        want = jacobians if isinstance(jacobians, bool) else o["name"] in jacobians
        flags[f"with_{o['name']}"] = want
    return fn(*[inputs[i["name"]] for i in meta["inputs"]], **flags)


# --- per-family pieces: py_tests/families/<family>.py ---------------------------------
# Each defines sample(meta, n, rng) -> {input: array}, reference(meta, inputs) -> residual
# (from numeric.py only) and scale(meta, inputs) -> S per sample (see the tolerance below).
def family_module(name):
    try:
        return importlib.import_module(f"{__package__}.families.{name}")
    except ModuleNotFoundError:
        pytest.fail(f"no py_tests/families/{name}.py (sampler, reference residual, scale)")


def sample_inputs(meta, n, rng):
    return family_module(meta["family"]).sample(meta, n, rng)


@pytest.fixture(scope="module", params=KERNELS, ids=KERNEL_IDS)
def case(request):
    meta = request.param
    rng = np.random.default_rng([SEED, KERNEL_IDS.index(meta["name"])])
    inputs = sample_inputs(meta, N_SAMPLES, rng)
    return meta, kernel_function(meta), inputs


# --- the finite-difference checker -----------------------------------------------------
# Step and tolerance. A central difference C(h) = (e(x ⊞ h) − e(x ⊞ −h))/2h has a
# truncation error h²/6·|e‴| and a rounding error ≈ ε·S/h, where S (residual_scale)
# is the size of the terms the residual is computed from — pixels, up to a few 10⁴ for
# near points seen by a long lens — not of the residual itself. Every tangent coordinate
# is O(1) (rad, m, world units), so one step fits all: h = 1e-5. One Richardson step,
# D = (4·C(h/2) − C(h))/3, removes the h² term (plain central differences at this h
# measured up to 2.7e-5 px per unit of error on these samples, from truncation); what
# is left is rounding, amplified ×3 by the extrapolation; measured, it is at most
# 1.2·ε·S/h over all kernels and samples (S from 1.5e3 to 2.2e4 px here).
# Tolerance per sample: |J − J_fd| ≤ 8·ε·S/h + 1e-12·max|J| (the second term only
# covers the O(h⁴) remainder, ≈ h⁴·(2/Z')⁴ ≈ 1e-18 relative). Worst error/tolerance
# measured: 0.08, 0.09, 0.15 for the three reprojection kernels, and
# test_fd_error_is_well_below_tolerance keeps it under 0.5. With |J_ij| ~ f/Z' ~ 10²–10³
# px per unit and a tolerance of 3e-7–4e-6 px per unit (8·ε·S/h for S = 1.5e3–2.2e4), a
# sign error in one entry exceeds it by ~10⁶×, and even a 1e-6 relative error in one
# entry is caught (test_checker_catches_a_broken_entry).
FD_STEP = 1e-5
FD_ROUNDING = 8.0
FD_RTOL = 1e-12


def fd_tolerance(scale, J):
    return FD_ROUNDING * N.EPS * scale / FD_STEP + FD_RTOL * np.abs(J).max(axis=(1, 2))


def _resampled(meta, inputs, moved):
    """Inputs the caller derives from the others — a target image sampled at the warped
    pixel — re-evaluated at the perturbed inputs `moved` (optional family hook
    resample(meta, inputs, moved))."""
    hook = getattr(family_module(meta["family"]), "resample", None)
    return moved if hook is None else hook(meta, inputs, moved)


def fd_jacobian(fn, meta, inputs, out, step=FD_STEP):
    """Central difference with one Richardson step: (n, m, dim) — derive/verify/fd.py's, the
    one `slamjac verify` uses, with this family's resample hook for derived inputs."""
    def residual(x):
        return call(fn, meta, x, jacobians=False)[residual_index(meta)]

    D, _ = verify_fd.fd_jacobian(residual, inputs, out["wrt"], out["retraction"], out["shape"][-1], step,
                                 derived=lambda moved: _resampled(meta, inputs, moved))
    return D


def residual_scale(meta, inputs):
    """S per sample: the size of the terms the residual is computed from."""
    return family_module(meta["family"]).scale(meta, inputs)


@dataclass
class Failure:
    jacobian: str
    sample: int
    entry: tuple
    analytic: float
    fd: float
    tolerance: float

    def __str__(self):
        return (f"{self.jacobian}[{self.entry[0]},{self.entry[1]}] at sample {self.sample}: "
                f"analytic {self.analytic:.12g}, finite difference {self.fd:.12g}, "
                f"tolerance {self.tolerance:.3g}")


def check_jacobians_fd(fn, meta, inputs, retraction_override=None):
    """Compare every Jacobian of fn with finite differences; returns (failures, worst
    error/tolerance ratio). Each Jacobian is checked against its own retraction from
    kernels.json unless retraction_override {name: retraction} says otherwise."""
    outputs = call(fn, meta, inputs)
    scale = residual_scale(meta, inputs)
    failures, worst = [], 0.0
    for idx, out in jacobian_outputs(meta):
        if retraction_override and out["name"] in retraction_override:
            out = dict(out, retraction=retraction_override[out["name"]])
        J = np.asarray(outputs[idx])
        assert J.shape == (len(scale), *out["shape"]), (out["name"], J.shape)
        J_fd = fd_jacobian(fn, meta, inputs, out)
        tol = fd_tolerance(scale, J)
        err = np.abs(J - J_fd)
        ratio = err / tol[:, None, None]
        worst = max(worst, float(ratio.max()))
        for s, i, j in zip(*np.nonzero(ratio > 1.0)):
            failures.append(Failure(out["name"], int(s), (int(i), int(j)), float(J[s, i, j]),
                                    float(J_fd[s, i, j]), float(tol[s])))
    return failures, worst


# --- metadata sanity ----------------------------------------------------------------------
@pytest.mark.numpy_only
def test_kernels_json_is_covered():
    assert KERNELS, "generated/kernels.json lists no kernels"
    for meta in KERNELS:
        family = family_module(meta["family"])
        for piece in ("sample", "reference", "scale"):
            assert hasattr(family, piece), f"py_tests/families/{meta['family']}.py lacks {piece}()"
        for _, out in jacobian_outputs(meta):
            assert out["retraction"] in N.RETRACTIONS, (
                f"{meta['name']}.{out['name']}: no numeric retraction {out['retraction']!r}")
            names = {i["name"] for i in meta["inputs"]}
            assert set(out["wrt"]) <= names
        kernel_function(meta)   # importable


# --- the tests -----------------------------------------------------------------------------
@pytest.mark.numpy_only
def test_residual_matches_reference(case):
    meta, fn, inputs = case
    e = call(fn, meta, inputs, jacobians=False)[residual_index(meta)]
    ref = family_module(meta["family"]).reference(meta, inputs)
    # Same formula, different order of operations: round-off ≲ ε·S (measured worst
    # 0.65·ε·S, S = residual_scale); tolerance 8·ε·S.
    scale = residual_scale(meta, inputs)
    scale = scale.reshape(-1, *[1] * (e.ndim - 1))        # a vector or a matrix (U) output
    assert np.all(np.abs(e - ref) <= 8 * N.EPS * scale)


def _skip_without_jacobians(meta):
    # A kernel with value outputs only (Se3Exp, PluckerToOrthonormal, the IMU step) has
    # nothing for these tests to check: say so, rather than pass them vacuously.
    if not jacobian_outputs(meta):
        pytest.skip(f"{meta['name']} has no Jacobian outputs")


@pytest.mark.numpy_only
def test_jacobians_against_finite_differences_on_the_manifold(case):
    meta, fn, inputs = case
    _skip_without_jacobians(meta)
    failures, worst = check_jacobians_fd(fn, meta, inputs)
    assert not failures, "\n".join(map(str, failures[:10]))
    assert np.all(np.isfinite(call(fn, meta, inputs)[1]))


@pytest.mark.numpy_only
def test_fd_error_is_well_below_tolerance(case):
    # Margin: the worst error stays under half the tolerance, so the FD test is not
    # passing at the edge (if this fails, revisit the scale model, don't just bump it).
    meta, fn, inputs = case
    _skip_without_jacobians(meta)
    _, worst = check_jacobians_fd(fn, meta, inputs)
    assert worst < 0.5, worst


def _broken(fn, meta, jacobian, entry, how):
    idx = [i for i, o in jacobian_outputs(meta) if o["name"] == jacobian][0]

    def wrapped(*args, **kwargs):
        out = list(fn(*args, **kwargs))
        if out[idx] is not None:
            J = out[idx].copy()
            J[(..., *entry)] = how(J[(..., *entry)])
            out[idx] = J
        return tuple(out)

    return wrapped


def _nonzero_entry(fn, meta, inputs, jacobian):
    idx = [i for i, o in jacobian_outputs(meta) if o["name"] == jacobian][0]
    J = call(fn, meta, inputs)[idx]
    mags = np.abs(J).min(axis=0)                # an entry nonzero in every sample
    return tuple(int(v) for v in np.unravel_index(np.argmax(mags), mags.shape))


@pytest.mark.parametrize("how", ["sign", "relative_1e-6"])
def test_checker_catches_a_broken_entry(case, how):
    # Mutation test: the same checker must reject a kernel with one entry wrong —
    # a flipped sign, or an error of only 1e-6 relative.
    meta, fn, inputs = case
    _skip_without_jacobians(meta)
    mutate = (lambda v: -v) if how == "sign" else (lambda v: v * (1 + 1e-6))
    for _, out in jacobian_outputs(meta):
        entry = _nonzero_entry(fn, meta, inputs, out["name"])
        failures, _ = check_jacobians_fd(_broken(fn, meta, out["name"], entry, mutate), meta, inputs)
        assert failures, f"broken {out['name']}{list(entry)} was not caught"
        assert {(f.jacobian, f.entry) for f in failures} == {(out["name"], entry)}
        if how == "sign":
            assert len(failures) == len(next(iter(inputs.values())))   # every sample


RETRACTION_SWAPS = {"so3xr3_left": "se3_left", "se3_left": "so3xr3_left", "so3_left": "so3_right",
                    "so3_right": "so3_left", "se3_right": "se3_left"}


@pytest.mark.numpy_only
def test_checker_distinguishes_retractions(case):
    # Checking a pose Jacobian against a different (wrong) perturbation must fail: the
    # check really depends on the retraction, it does not just test smoothness.
    # (Kernels whose Jacobians are all Euclidean have nothing to swap.)
    meta, fn, inputs = case
    if not any(o["retraction"] in RETRACTION_SWAPS for _, o in jacobian_outputs(meta)):
        pytest.skip(f"{meta['name']}: no Jacobian with a retraction to swap")
    for _, out in jacobian_outputs(meta):
        if out["retraction"] in RETRACTION_SWAPS:
            other = RETRACTION_SWAPS[out["retraction"]]
            failures, _ = check_jacobians_fd(fn, meta, inputs, {out["name"]: other})
            assert failures, f"{out['name']} also passes with {other}"
            # only the rotation columns differ between these conventions
            assert {f.jacobian for f in failures} == {out["name"]}


@pytest.mark.numpy_only
def test_some_kernel_has_a_manifold_retraction():
    assert any(o["retraction"] in RETRACTION_SWAPS for m in KERNELS for _, o in jacobian_outputs(m))


@pytest.mark.numpy_only
def test_batched_equals_unbatched(case):
    meta, fn, inputs = case
    batched = call(fn, meta, inputs)
    n = len(next(iter(inputs.values())))
    for s in range(n):
        single = call(fn, meta, {k: v[s] for k, v in inputs.items()})
        for b, o, spec in zip(batched, single, meta["outputs"]):
            assert o.shape == tuple(spec["shape"])
            # A single point below every series threshold takes the series-only path of the
            # generated code, the mixed batch np.where: this also checks that they agree.
            # Elementwise NumPy: the same operations on the same numbers (bit-identical on
            # the development machine). Allow 1e-12 relative in case a vectorised
            # transcendental (SIMD sin/cos loops) differs by an ulp on another CPU.
            np.testing.assert_allclose(o, b[s], rtol=1e-12, atol=1e-12 * np.abs(b[s]).max())


@pytest.mark.numpy_only
def test_broadcasting(case):
    meta, fn, inputs = case
    n = 24
    sub = {k: v[:n] for k, v in inputs.items()}
    # 1. one shared intrinsics vector for the whole batch
    shared = dict(sub, intrinsics=sub["intrinsics"][0]) if "intrinsics" in sub else None
    if shared is not None:
        got = call(fn, meta, shared)
        for s in range(n):
            one = call(fn, meta, {k: (v if k == "intrinsics" else v[s]) for k, v in shared.items()})
            for b, o in zip(got, one):
                np.testing.assert_allclose(b[s], o, rtol=1e-12, atol=1e-12 * np.abs(o).max())
    # 2. a grid: the first input over axis 0, every other input over axis 1 → (4, 6)
    #    ((4, 1) for a kernel of one input, which has no other)
    first = meta["inputs"][0]["name"]
    cols = 6 if len(meta["inputs"]) > 1 else 1
    grid = {k: (v[:4, None] if k == first else v[None, 4:10]) for k, v in sub.items()}
    got = call(fn, meta, grid)
    for out, spec in zip(got, meta["outputs"]):
        assert out.shape == (4, cols, *spec["shape"])
    for a in range(4):
        for b in range(cols):
            one = call(fn, meta, {k: (v[a, 0] if k == first else v[0, b]) for k, v in grid.items()})
            for g, o in zip(got, one):
                np.testing.assert_allclose(g[a, b], o, rtol=1e-12, atol=1e-12 * np.abs(o).max())
    # 3. incompatible batch shapes are refused (a kernel of one input has none)
    if len(meta["inputs"]) > 1:
        bad = {k: (v[:3] if k == first else v[:5]) for k, v in sub.items()}
        with pytest.raises(ValueError):
            call(fn, meta, bad)


@pytest.mark.numpy_only
def test_unrequested_jacobians_are_none(case):
    meta, fn, inputs = case
    _skip_without_jacobians(meta)
    full = call(fn, meta, inputs)
    jac = jacobian_outputs(meta)
    names = [o["name"] for _, o in jac]
    for requested in [set(), set(names)] + [{name} for name in names]:
        got = call(fn, meta, inputs, jacobians=requested)
        assert np.array_equal(got[residual_index(meta)], full[residual_index(meta)])
        for idx, o in jac:
            if o["name"] in requested:
                assert np.array_equal(got[idx], full[idx])
            else:
                assert got[idx] is None


@pytest.mark.numpy_only
def test_float32_in_float32_out(case):
    meta, fn, inputs = case
    sub = {k: v[:64] for k, v in inputs.items()}
    got32 = call(fn, meta, {k: v.astype(np.float32) for k, v in sub.items()})
    # Compare with float64 evaluated at the same (rounded) inputs, so only the kernel's
    # own float32 arithmetic is measured. Error model: a few float32 ulps of the largest
    # entry (Jacobians) or of the residual's term scale S (residual); measured worst
    # 9 ulps (rotvec J_point, ~400-operation expressions), tolerance 64 ulps.
    ref = call(fn, meta, {k: v.astype(np.float32).astype(np.float64) for k, v in sub.items()})
    scale = residual_scale(meta, sub)
    eps32 = float(np.finfo(np.float32).eps)
    for g, r, spec in zip(got32, ref, meta["outputs"]):
        assert g.dtype == np.float32, (spec["name"], g.dtype)
        axes = tuple(range(1, g.ndim))
        # a Jacobian whose entries are differences of larger terms (e.g. ∂p2/∂fx) adds its
        # term scale (optional family hook jacobian_scale(meta, inputs, name), default 0)
        hook = getattr(family_module(meta["family"]), "jacobian_scale", None)
        terms = scale if spec["jacobian_of"] is None else (hook(meta, sub, spec["name"]) if hook else 0)
        tol = 64 * eps32 * (np.abs(r).max(axis=axes) + terms)
        err = np.abs(g.astype(np.float64) - r).max(axis=axes)
        assert np.all(err <= tol), (spec["name"], float((err / tol).max()))
    # and float64 (or integer) inputs give float64
    assert call(fn, meta, sub)[0].dtype == np.float64
    ints = dict(sub, intrinsics=np.array([500, 500, 320, 240])) if "intrinsics" in sub else sub
    assert call(fn, meta, ints)[0].dtype == np.float64


@pytest.mark.numpy_only
def test_bad_shape_names_the_argument(case):
    meta, fn, inputs = case
    one = {k: v[0] for k, v in inputs.items()}
    for spec in meta["inputs"]:
        name = spec["name"]
        if not spec["shape"]:
            continue        # a scalar input: every array is a valid batch of scalars
        wrong = np.zeros(tuple(spec["shape"][:-1]) + (spec["shape"][-1] + 1,))
        for bad in (wrong, np.float64(1.0), wrong[..., :0]):
            with pytest.raises(ValueError, match=rf"\b{name} must have shape"):
                call(fn, meta, dict(one, **{name: bad}))


@pytest.mark.numpy_only
def test_special_points_are_finite_and_accurate(case):
    # Rotation exactly 0 and at 1e-8, for every kernel; the FD check at these points.
    meta, fn, inputs = case
    sub = {k: v[:8].copy() for k, v in inputs.items()}
    w = np.array([[0, 0, 0], [1e-8, 0, 0], [0, 1e-8, -1e-8], [1e-300, 0, 0],
                  [1.0, 0, 0], [0, 0, np.nextafter(1.0, 0)], [3.0, 0, 0], [0, 0, -3.1]], dtype=float)
    if "w" in sub and sub["w"].shape[-1] == 3:     # a rotation vector (the line family's w is W ∈ SO(2))
        sub["w"] = w
    if "R" in sub:
        sub["R"] = np.stack([N.so3_exp(v) for v in w])
    if "q" in sub:
        sub["q"] = np.stack([N.quat_exp(v) for v in w])
    # keep the points in front of the camera for the new rotations
    keep_in_front = getattr(family_module(meta["family"]), "keep_in_front", None)
    if keep_in_front is not None:       # families whose point is not an input X
        sub = keep_in_front(meta, sub)
    elif "X" in sub and ("R" in sub or "w" in sub):
        R = sub["R"] if "R" in sub else np.stack([N.so3_exp(v) for v in sub["w"]])
        Xc = np.tile([0.3, -0.2, 2.0], (8, 1))
        sub["X"] = np.einsum("nji,nj->ni", R, Xc - sub["t"])
    out = call(fn, meta, sub)
    for o in out:
        assert np.all(np.isfinite(o))
    failures, _ = check_jacobians_fd(fn, meta, sub)
    assert not failures, "\n".join(map(str, failures))
