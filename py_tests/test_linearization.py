"""The fused linearization kernels (derive/linearization.py, docs/linearization.md) in NumPy.

Every linearization kernels.json lists (under its kernel's "linearizations") is checked
against its own kernel: the generated J-kernel gives e and J, and this file forms W, W·J,
the products JᵀWᵀWJ and JᵀWᵀW·e itself (NumPy matmul), so the fused kernel's code is
compared with an independent evaluation of the contract, per weight form:
* every output (r_w, cost, each H block, each g block) to 1e-12 relative in double, and
  to the same ~4500 ulps in float; "relative" is to the sum of the absolute values of
  the products each entry adds (|W||J| products), the size its rounding scales with (in
  float, plus 8× the error the kernel's own float e and J carry into the products);
* the diagonal blocks H_a_a exactly symmetric;
* g equal to the central finite difference of the cost, each Jacobian's inputs moved
  through its own retraction (derive/verify/fd.py with the retractions numeric.py
  shares, derive/verify/manifold.py);
* the sqrt_info form never reads the entries below W's diagonal (they hold NaN here).

Samples: every sample of the family sampler (SAMPLED of them, so every stratum it draws:
the relative-pose angles 0, 1e-9 … π − 1e-3 around the series switches, the line signs)
and every boundary case of the family (py_tests/families/<family>.py boundary_cases: an
exact π in a Log, the identity, a point at infinity, …) at which the kernel's e and J are
finite; the g check uses every other sampler sample (the even ones: relative pose's
stratified angles) and the boundary cases marked for finite differences, at a non-zero
residual (a family's ``gradient_inputs`` hook gives inputs at
which a kernel with documented approximate Jacobians still has g = ∇cost: the approximate
relative-pose kernels, whose sampler puts them at e = 0, where the check says nothing).
The checks are functions (check_products, check_symmetric, check_gradient) so that
test_the_checks_reject_a_broken_linearization can run them on a mutated copy of a
generated linearization.

Everything here needs only NumPy and generated/python (numpy_only: the NumPy floor venv,
scripts/test_numpy_floor.sh, runs it), but the spec-error test (which needs SymPy).
"""

from __future__ import annotations

import functools
import importlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from derive.verify import fd as verify_fd

REPO = Path(__file__).resolve().parents[1]
GENERATED = REPO / "generated"
sys.path.insert(0, str(GENERATED / "python"))

KERNELS = json.loads((GENERATED / "kernels.json").read_text(encoding="utf-8"))
CASES = [(k, lin) for k in KERNELS for lin in k.get("linearizations", ())]
SAMPLED = 30
SEED = 2424
RTOL_DOUBLE = 1e-12
# the same multiple of the unit roundoff in float: 1e-12 / ε_double ≈ 4500
RTOL_FLOAT = RTOL_DOUBLE / np.finfo(np.float64).eps * np.finfo(np.float32).eps


def block_name(jacobian):
    """The suffix of a Jacobian's blocks (docs/linearization.md): its name without "J_"."""
    return jacobian[2:] if jacobian.startswith("J_") else jacobian


def function(module, name):
    return getattr(importlib.import_module(module), name)


def family_module(kernel):
    return importlib.import_module(f"{__package__}.families.{kernel['family']}")


def finite_boundary_cases(kernel, base):
    """The family's boundary cases at which the kernel's e and J are all finite (where the
    contract is defined): [(inputs of one sample, FD-able)]."""
    hook = getattr(family_module(kernel), "boundary_cases", None)
    found = []
    for case in (hook(kernel, base) if hook is not None else ()):
        one = {k: np.asarray(v, dtype=float)[None] for k, v in case.inputs.items()}
        with np.errstate(all="ignore"):
            e, J = kernel_outputs(kernel, one)
        if np.all(np.isfinite(e)) and all(np.all(np.isfinite(j)) for j in J):
            found.append((case.inputs, case.fd))
    return found


def sample(kernel, rng):
    """(inputs, fd, W, weights): the sampler's SAMPLED samples and then the finite boundary
    cases, stacked; fd (n,) marks the samples the g check differences (the sampler's even
    ones and the FD-able boundary cases); W (n, m, m) upper with WᵀW = AᵀA + I, weights the
    fused kernels' weight inputs (sqrt_info: W with NaN below the diagonal, never read)."""
    inputs = {k: np.asarray(v, dtype=float) for k, v in family_module(kernel).sample(kernel, SAMPLED, rng).items()}
    boundary = finite_boundary_cases(kernel, {k: v[5] for k, v in inputs.items()})
    inputs = {k: np.concatenate([v] + [np.asarray(x[k], dtype=float)[None] for x, _ in boundary])
              for k, v in inputs.items()}
    # the g check (per-sample retractions: most of this file's time) on every other sample
    # of the sampler: relative pose puts its stratified angles on the even ones
    fd = np.array([s % 2 == 0 for s in range(SAMPLED)] + [f for _, f in boundary])
    n = len(fd)
    m = next(o for o in kernel["outputs"] if o["main"])["shape"][0]
    weights = {"weight": rng.uniform(0.05, 4.0, size=n)}
    A = rng.normal(size=(n, m, m))
    info = np.einsum("nki,nkj->nij", A, A) + np.eye(m)
    W = np.swapaxes(np.linalg.cholesky(info), 1, 2)          # upper: WᵀW = info
    W_read = W.copy()
    W_read[:, np.tril_indices(m, -1)[0], np.tril_indices(m, -1)[1]] = np.nan   # never read
    weights["sqrt_info"] = W_read
    return inputs, fd, W, weights


def weight_matrix(lin, W, w, m):
    """W of the linearization's weight form (n, m, m), in float64."""
    if lin["weight"] == "none":
        return np.broadcast_to(np.eye(m), (len(w), m, m))
    if lin["weight"] == "scalar":
        return np.sqrt(np.asarray(w, dtype=np.float64))[:, None, None] * np.eye(m)
    assert lin["weight"] == "sqrt_info", f"{lin['name']}: weight form {lin['weight']!r}: add it here and to sample()"
    return np.asarray(W, dtype=np.float64)


def kernel_outputs(kernel, inputs):
    fn = function(kernel["python_module"], kernel["python_function"])
    out = fn(*[inputs[i["name"]] for i in kernel["inputs"]])
    named = dict(zip([o["name"] for o in kernel["outputs"]], out))
    e = named[next(o["name"] for o in kernel["outputs"] if o["main"])]
    J = [named[o["name"]] for o in kernel["outputs"] if o["role"] == "jacobian"]
    return e, J


def reference(kernel, lin, inputs, W, w):
    """The contract evaluated from the kernel's own e and J in float64, for the weight
    matrix W (upper, zeros below) or the scalar weight w: {output: (value, scale)}, scale
    the sum of |terms| each entry is made of."""
    e, Js = kernel_outputs(kernel, inputs)
    e, J = np.asarray(e, dtype=np.float64), np.concatenate(Js, axis=2).astype(np.float64)
    Wm = weight_matrix(lin, W, w, e.shape[1])
    WJ, We = Wm @ J, np.einsum("nij,nj->ni", Wm, e)
    aWJ = np.abs(Wm) @ np.abs(J)
    aWe = np.einsum("nij,nj->ni", np.abs(Wm), np.abs(e))
    H = np.swapaxes(WJ, 1, 2) @ WJ
    aH = np.swapaxes(aWJ, 1, 2) @ aWJ
    g = np.einsum("nki,nk->ni", WJ, We)
    ag = np.einsum("nki,nk->ni", aWJ, aWe)
    out = {"r_w": (We, aWe), "cost": (0.5 * (We * We).sum(axis=1, keepdims=True),
                                      0.5 * (aWe * aWe).sum(axis=1, keepdims=True))}
    sizes = [o["shape"][1] for o in kernel["outputs"] if o["role"] == "jacobian"]
    names = [block_name(o["name"]) for o in kernel["outputs"] if o["role"] == "jacobian"]
    starts = np.cumsum([0] + sizes)
    for a in range(len(names)):
        sa = slice(starts[a], starts[a + 1])
        out[f"g_{names[a]}"] = (g[:, sa], ag[:, sa])
        for b in range(a, len(names)):
            sb = slice(starts[b], starts[b + 1])
            out[f"H_{names[a]}_{names[b]}"] = (H[:, sa, sb], aH[:, sa, sb])
    return out


def fused(lin, inputs, weights, dtype=np.float64, fn=None):
    """The linearization's outputs {name: array} (`fn`: a stand-in for the generated
    function, same signature)."""
    if fn is None:
        fn = function(next(k for k, _ in CASES if k["name"] == lin["of"])["python_module"],
                      lin["python_function"])
    args = [np.asarray({**inputs, **weights}[i["name"]], dtype=dtype) for i in lin["inputs"]]
    return dict(zip([o["name"] for o in lin["outputs"]], fn(*args)))


def rows(values, mask):
    return {k: np.asarray(v)[mask] for k, v in values.items()}


def check_products(kernel, lin, inputs, W, weights, fn=None):
    ref = reference(kernel, lin, inputs, W, weights["weight"])
    got = fused(lin, inputs, weights, fn=fn)
    assert set(got) == set(ref), "the outputs are r_w, cost and one block per pair / Jacobian"
    for name, (value, scale) in ref.items():
        assert got[name].size == value.size, f"{lin['name']}.{name}: shape {got[name].shape}"
        # a block with one column (H_pose_rho: 6×1) comes as a vector, as every such output
        err = np.abs(got[name].reshape(value.shape) - value)
        # plus rtol of the output's largest term: an entry whose J entries cancel to far
        # below their own terms carries their rounding (the kernel's and ours differ)
        floor = RTOL_DOUBLE * scale.reshape(len(scale), -1).max(axis=1).reshape((-1,) + (1,) * (scale.ndim - 1))
        assert np.all(err <= RTOL_DOUBLE * scale + floor + 1e-300), (
            f"{lin['name']}.{name}: worst error / scale {np.max(err / np.maximum(scale, 1e-300)):.3g}")


def check_symmetric(kernel, lin, inputs, weights, fn=None):
    got = fused(lin, inputs, weights, fn=fn)
    names = [block_name(o["name"]) for o in kernel["outputs"] if o["role"] == "jacobian"]
    diagonal = [f"H_{a}_{a}" for a in names]
    assert diagonal
    for name in diagonal:
        H = got[name] if got[name].ndim == 3 else got[name][..., None]    # 1×1: (n, 1)
        assert np.array_equal(H, np.swapaxes(H, -1, -2)), f"{lin['name']}.{name} is not exactly symmetric"


def gradient_samples(kernel, lin, inputs, fd, W, weights, rng):
    """The inputs, W and weights of the g check: the FD-able samples, or the family's
    gradient_inputs(kernel, inputs, info, rng) for them where it has one (inputs at which
    g is the exact gradient of the cost at a non-zero residual, for information WᵀW)."""
    x, w, W = rows(inputs, fd), rows(weights, fd), W[fd]
    hook = getattr(family_module(kernel), "gradient_inputs", None)
    if hook is not None:
        m = next(o for o in kernel["outputs"] if o["main"])["shape"][0]
        Wm = weight_matrix(lin, W, w["weight"], m)
        moved = hook(kernel, x, np.swapaxes(Wm, 1, 2) @ Wm, rng)
        x = x if moved is None else moved
    return x, W, w


def check_gradient(kernel, lin, inputs, W, weights, fn=None):
    """g against the FD of the cost, per entry within verify_fd.tolerance (8·ε·S/h for
    the FD's rounding, |C(h) − C(h/2)| for its truncation, 1e-9·max|D|) with S the larger
    of verify_fd.term_scale and the cost's own term size: the cost ½‖W·e‖² carries e's
    rounding ε·S_e (S_e the family's scale(): pixels, intensities, translations, not |e|)
    through W·e, δcost ≈ ε·(cost + Σ_k |W·e|_k·(|W|·1)_k·S_e); plus g's own rounding from
    that of e, ε·(|W·J|ᵀ·|W|·1)·S_e (×8, as the FD's), which is all there is at e ≈ 0.
    Also that the check says something: in most samples a g block's largest entry is 1e3×
    its tolerance (at e = 0, g = 0 and the cost ~1e-32, and this fails)."""
    outputs = fused(lin, inputs, weights, fn=fn)
    e, Js = kernel_outputs(kernel, inputs)
    m = e.shape[1]
    Wm = weight_matrix(lin, W, weights["weight"], m)
    S_e = np.asarray(family_module(kernel).scale(kernel, inputs), dtype=float)
    aW1 = np.abs(Wm).sum(axis=2)                                   # (n, m): |W|·1
    We = np.einsum("nij,nj->ni", Wm, e)
    S_cost = outputs["cost"].reshape(-1) + np.sum(np.abs(We) * aW1, axis=1) * S_e

    def cost(x):
        return fused(lin, x, weights, fn=fn)["cost"]
    # inputs the caller derives from the others (the photometric target image sampled at
    # the warped pixel) follow the perturbation, as in test_kernels_fd.py
    hook = getattr(family_module(kernel), "resample", None)
    derived = None if hook is None else (lambda moved: hook(kernel, inputs, moved))
    for jac, J in zip((o for o in kernel["outputs"] if o["role"] == "jacobian"), Js):
        D, T = verify_fd.fd_jacobian(cost, inputs, jac["wrt"], jac["retraction"], jac["shape"][1],
                                     derived=derived)
        S = np.maximum(verify_fd.term_scale(outputs["cost"], [(D, [inputs[w] for w in jac["wrt"]])]), S_cost)
        name = block_name(jac["name"])
        own = verify_fd.ROUNDING * verify_fd.EPS * np.einsum("nki,nk->ni", np.abs(Wm @ J), aW1) * S_e[:, None]
        tol = verify_fd.tolerance(S, D, T)[:, 0, :] + own
        g = np.asarray(outputs[f"g_{name}"]).reshape(tol.shape)
        err = np.abs(g - D[:, 0, :])
        assert np.all(err <= tol), (
            f"{lin['name']}.g_{name}: worst |g − FD| / tolerance {np.max(err / tol):.3g}")
        telling = np.abs(g).max(axis=1) > 1e3 * tol.max(axis=1)
        assert telling.mean() > 0.5, (
            f"{lin['name']}.g_{name}: the check says nothing in {np.sum(~telling)} of {len(telling)} "
            f"samples (|g| ≤ 1e3 × tolerance: a zero residual?)")


for kernel, lin in CASES:
    lin["of"] = kernel["name"]


@functools.lru_cache(maxsize=None)
def sampled(index):
    """sample() for CASES[index], once per session (the checks do not write to it)."""
    return sample(CASES[index][0], np.random.default_rng([SEED, index]))


@pytest.fixture(scope="module", params=CASES, ids=[lin["name"] for _, lin in CASES])
def case(request):
    kernel, lin = request.param
    index = CASES.index(request.param)
    inputs, fd, W, weights = sampled(index)
    return kernel, lin, inputs, fd, W, weights, np.random.default_rng([SEED, index, 1])


# The error terms that do not have all three weight forms, with the forms they have (the
# reason is in each spec's comment and docs/linearization.md).
PARTIAL = {"ImuErrorWeighted": set()}


@pytest.mark.numpy_only
def test_every_error_term_has_its_linearizations_and_no_map_has_one():
    """docs/linearization.md's rule: every kernel whose main output is a residual (an error
    term) and that has Jacobians is linearized, in every weight form unless PARTIAL says
    otherwise; a map (main output a value) never is."""
    for k in KERNELS:
        forms = {lin["weight"] for lin in k.get("linearizations", ())}
        main = next(o for o in k["outputs"] if o["main"])
        if main["role"] != "residual" or not any(o["role"] == "jacobian" for o in k["outputs"]):
            assert not forms, f"{k['name']} is not an error term and has linearizations"
        else:
            assert forms == PARTIAL.get(k["name"], {"none", "scalar", "sqrt_info"}), (
                f"{k['name']}: linearizations {sorted(forms)}")
    for name in ("ReprojectionErrorSe3Left", "RelativePoseErrorSe3Right", "ImuError"):
        assert any(k["name"] == name for k, _ in CASES)


@pytest.mark.numpy_only
def test_a_kernels_weight_forms_share_one_header():
    for k in KERNELS:
        headers = {lin["cpp_header"] for lin in k.get("linearizations", ())}
        if headers:
            assert headers == {k["cpp_header"][:-2] + "_linearization.h"}, k["name"]


@pytest.mark.numpy_only
def test_outputs_match_the_products_of_the_kernels_own_jacobians(case):
    kernel, lin, inputs, _, W, weights, _ = case
    check_products(kernel, lin, inputs, W, weights)


@pytest.mark.numpy_only
def test_float_outputs_match_to_the_same_number_of_ulps(case):
    """In float, e and J carry the kernel's own rounding, relative to the size of the
    terms they are computed from (poses, pixels) rather than to |e| and |J|: an output may
    also be off by 8× what the kernel's float e and J give through an exact product (the
    largest such error over the output, per sample)."""
    kernel, lin, inputs, _, W, weights, _ = case
    # the sampler's samples: the boundary cases are the double checks' (at an exact ρ = 0
    # the kernel's float J is exact where the fused one is off by an ulp of a larger term)
    inputs, weights = rows(inputs, slice(SAMPLED)), rows(weights, slice(SAMPLED))
    single = {k: np.asarray(v, dtype=np.float32) for k, v in {**inputs, **weights}.items()}
    # the reference at the float inputs exactly (a float rotation is not quite orthonormal)
    as_double = {k: v.astype(np.float64) for k, v in single.items()}
    W_double = np.where(np.isnan(as_double["sqrt_info"]), 0.0, as_double["sqrt_info"])
    ref = reference(kernel, lin, {k: as_double[k] for k in inputs}, W_double, as_double["weight"])
    kernel_float = reference(kernel, lin, {k: single[k] for k in inputs}, W_double, as_double["weight"])
    got = fused(lin, {k: single[k] for k in inputs}, {k: single[k] for k in weights}, np.float32)
    for name, (value, scale) in ref.items():
        assert got[name].dtype == np.float32
        err = np.abs(got[name].astype(np.float64).reshape(value.shape) - value)
        floor = 8 * np.abs(kernel_float[name][0] - value).reshape(len(value), -1).max(axis=1)
        floor = floor + RTOL_FLOAT * scale.reshape(len(value), -1).max(axis=1)
        tol = RTOL_FLOAT * scale + floor.reshape((-1,) + (1,) * (value.ndim - 1))
        assert np.all(err <= tol), f"{lin['name']}.{name} (float): worst error / tolerance {np.max(err / tol):.3g}"


@pytest.mark.numpy_only
def test_diagonal_blocks_are_exactly_symmetric(case):
    kernel, lin, inputs, _, _, weights, _ = case
    check_symmetric(kernel, lin, inputs, weights)


@pytest.mark.numpy_only
def test_g_is_the_finite_difference_of_the_cost_on_the_manifold(case):
    kernel, lin, inputs, fd, W, weights, rng = case
    check_gradient(kernel, lin, *gradient_samples(kernel, lin, inputs, fd, W, weights, rng))


def test_a_bad_linearization_field_is_a_one_line_spec_error():
    from derive.errors.reprojection import SE3_LEFT_KERNEL
    from derive.kernel import derive
    from derive.spec import SpecError
    import dataclasses
    with pytest.raises(SpecError, match=r"linearization must name distinct weight forms among "
                                        r"none, scalar, sqrt_info, got \('diagonal',\)"):
        derive(dataclasses.replace(SE3_LEFT_KERNEL, linearization=("diagonal",)))


# --- the checks reject a broken linearization ---------------------------------------------
# One linearization per family (its sqrt_info form where it has one: W's full triangle),
# and for g also two forms of the approximate relative-pose kernels (checked at a non-zero
# residual by gradient_inputs).
def _mutation_cases():
    chosen, families = [], set()
    for kernel, lin in sorted(CASES, key=lambda c: c[1]["weight"] != "sqrt_info"):
        if kernel["family"] not in families:
            families.add(kernel["family"])
            chosen.append((kernel, lin, ("H entry", "g entry", "triangle")))
    for kernel, lin in CASES:
        if lin["name"] in ("RelativePoseErrorSe3LeftApproximate0LinearizationSqrtInfo",
                           "RelativePoseErrorSe3LeftApproximate1Linearization"):
            chosen.append((kernel, lin, ("g entry",)))
    return [(k, lin, m) for k, lin, ms in chosen for m in ms]


MUTATION_CASES = _mutation_cases()


def mutated(lin, mutation):
    """The generated function of `lin` with one output entry broken in the sample of the
    call's largest cost (H: H_a_b's entry [0, −1] (a ≠ b if there is such a pair) moved by
    1e-9 of the block's largest entry; g: the largest entry of the first g block times
    1 + 1e-4; triangle: the strict lower triangle of the first diagonal block one ulp off
    its upper), the other outputs as generated."""
    real = function(next(k for k, _ in CASES if k["name"] == lin["of"])["python_module"],
                    lin["python_function"])
    names = [o["name"] for o in lin["outputs"]]

    def broken(*args):
        out = dict(zip(names, (np.array(o, copy=True) for o in real(*args))))
        s = int(np.argmax(out["cost"].reshape(-1)))
        H = [n for n in names if n.startswith("H_")]
        if mutation == "H entry":
            off = [n for n in H if n.split("_")[1] != n.split("_")[2]] if len(H) > 1 else H
            block = out[off[0]].reshape(len(out["cost"]), *(out[off[0]].shape[1:] + (1,))[:2])
            block[s, 0, -1] += 1e-9 * np.abs(block[s]).max()
        elif mutation == "g entry":
            g = out[next(n for n in names if n.startswith("g_"))]
            k = int(np.argmax(np.abs(g[s])))
            g[s, k] *= 1.0 + 1e-4
        else:
            block = out[H[0]]
            lower = np.tril_indices(block.shape[1], -1)
            block[s][lower] = np.nextafter(block[s][lower], np.inf)
        return tuple(out[n] for n in names)
    return broken


@pytest.mark.numpy_only
@pytest.mark.parametrize("kernel, lin, mutation", MUTATION_CASES,
                         ids=[f"{lin['name']}-{m}" for _, lin, m in MUTATION_CASES])
def test_the_checks_reject_a_broken_linearization(kernel, lin, mutation):
    index = CASES.index((kernel, lin))
    inputs, fd, W, weights = sampled(index)
    rng = np.random.default_rng([SEED, index, 1])
    fn = mutated(lin, mutation)
    if mutation == "H entry":
        with pytest.raises(AssertionError, match="worst error / scale"):
            check_products(kernel, lin, inputs, W, weights, fn=fn)
    elif mutation == "g entry":
        # the FD check alone: g off by 1e-4 of itself, at a non-zero residual
        x, Wg, w = gradient_samples(kernel, lin, inputs, fd, W, weights, rng)
        with pytest.raises(AssertionError, match=r"worst \|g − FD\| / tolerance"):
            check_gradient(kernel, lin, x, Wg, w, fn=fn)
    else:
        with pytest.raises(AssertionError, match="is not exactly symmetric"):
            check_symmetric(kernel, lin, inputs, weights, fn=fn)


# --- bad weights (docs/linearization.md "Weights"; the functions' docs) ---------------------
def _two_samples(kernel, lin):
    rng = np.random.default_rng([SEED, 7])
    x = {k: np.asarray(v, dtype=float)[:2] for k, v in family_module(kernel).sample(kernel, SAMPLED, rng).items()}
    fn = function(kernel["python_module"], lin["python_function"])
    m = next(o for o in kernel["outputs"] if o["main"])["shape"][0]
    return x, fn, m


def _call(fn, lin, x, weight):
    with np.errstate(all="ignore"):
        out = fn(*[x[i["name"]] for i in lin["inputs"] if i["name"] in x], weight)
    return {o["name"]: np.asarray(v) for o, v in zip(lin["outputs"], out)}


FORMS = {w: [(k, lin) for k, lin in CASES if lin["weight"] == w] for w in ("scalar", "sqrt_info")}


@pytest.mark.numpy_only
@pytest.mark.parametrize("kernel, lin", FORMS["sqrt_info"], ids=[lin["name"] for _, lin in FORMS["sqrt_info"]])
def test_sqrt_info_of_a_wrong_shape_is_a_one_line_error_and_nan_follows_the_rows_read(kernel, lin):
    x, fn, m = _two_samples(kernel, lin)
    for shape in [(m + 1, m + 1), (2, m + 1, m + 1), (2, m, m + 1), (2, m + 1, m), (m,)]:
        with pytest.raises(ValueError) as raised:
            _call(fn, lin, x, np.ones(shape))
        message = str(raised.value)
        assert "\n" not in message and message.startswith(lin["python_function"] + ": ")
        assert f"sqrt_info must have shape (..., {m}, {m}), got {shape}" in message, message
    # NaN in W's first row (read): (W·e)_0, the cost and whatever uses them NaN; (W·e)_k for
    # k > 0 does not read row 0 (W upper: (W·e)_k = Σ_{j ≥ k} W_kj·e_j) and stays finite
    W = np.broadcast_to(np.eye(m) * 2.0, (2, m, m)).copy()
    W[:, 0, m - 1] = np.nan
    got = _call(fn, lin, x, W)
    assert np.all(np.isnan(got["r_w"][:, 0])) and np.all(np.isnan(got["cost"]))
    assert np.all(np.isfinite(got["r_w"][:, 1:]))
    # below the diagonal: not read, nothing NaN
    W = np.broadcast_to(np.eye(m) * 2.0, (2, m, m)).copy()
    W[:, np.tril_indices(m, -1)[0], np.tril_indices(m, -1)[1]] = np.nan
    assert all(np.all(np.isfinite(v)) for v in _call(fn, lin, x, W).values())


@pytest.mark.numpy_only
@pytest.mark.parametrize("kernel, lin", FORMS["scalar"], ids=[lin["name"] for _, lin in FORMS["scalar"]])
def test_a_negative_or_nan_weight_gives_nan_and_a_zero_weight_zeros(kernel, lin):
    # documented: w ≥ 0 (w multiplies the squared error); w < 0 is outside the contract,
    # NaN outputs (√w applied to the rows): every entry that depends on w, i.e. all but the
    # structural zeros of H (a product with a zero of J is never formed: 0 at any w); the
    # same for w = NaN; w = 0: every output 0
    x, fn, _ = _two_samples(kernel, lin)
    one = _call(fn, lin, x, np.ones(2))
    for w in (-1.0, np.nan):
        got = _call(fn, lin, x, np.full(2, w))
        for name, v in got.items():
            assert np.all(np.isnan(v[one[name] != 0])), (w, name)
            zero = v[one[name] == 0]                     # structural (or a sample's own) zeros
            assert np.all((zero == 0) | np.isnan(zero)), (w, name)
    # (an output block that is structurally zero, such as ImuError's H between bias
    # blocks no residual row shares, stays zero)
    assert all(np.any(np.isnan(v)) for name, v in _call(fn, lin, x, np.full(2, -1.0)).items()
               if np.any(one[name] != 0))
    got = _call(fn, lin, x, np.zeros(2))
    assert all(np.all(v == 0) for v in got.values()), {k for k, v in got.items() if not np.all(v == 0)}
    # the batch's weights are per sample: a negative one spoils its own sample only
    got = _call(fn, lin, x, np.array([1.0, -1.0]))
    assert all(np.all(np.isfinite(v[0])) and (np.any(np.isnan(v[1])) or not np.any(one[name] != 0))
               for name, v in got.items())
