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
"""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from derive.linearization import block_name
from derive.verify import fd as verify_fd

REPO = Path(__file__).resolve().parents[1]
GENERATED = REPO / "generated"
sys.path.insert(0, str(GENERATED / "python"))

KERNELS = json.loads((GENERATED / "kernels.json").read_text(encoding="utf-8"))
CASES = [(k, lin) for k in KERNELS for lin in k.get("linearizations", ())]
N_SAMPLES = 6
SAMPLED = 30
SEED = 2424
RTOL_DOUBLE = 1e-12
# the same multiple of the unit roundoff in float: 1e-12 / ε_double ≈ 4500
RTOL_FLOAT = RTOL_DOUBLE / np.finfo(np.float64).eps * np.finfo(np.float32).eps


def function(module, name):
    return getattr(importlib.import_module(module), name)


def sample(kernel, rng):
    family = importlib.import_module(f"{__package__}.families.{kernel['family']}")
    # some samplers stratify over more samples than N_SAMPLES (line: 24 of one sign):
    # every fifth of 30
    pick = np.linspace(0, SAMPLED - 1, N_SAMPLES).astype(int)
    inputs = {k: np.asarray(v)[pick] for k, v in family.sample(kernel, SAMPLED, rng).items()}
    m = next(o for o in kernel["outputs"] if o["main"])["shape"][0]
    weights = {"weight": rng.uniform(0.05, 4.0, size=N_SAMPLES)}
    A = rng.normal(size=(N_SAMPLES, m, m))
    info = np.einsum("nki,nkj->nij", A, A) + np.eye(m)
    W = np.swapaxes(np.linalg.cholesky(info), 1, 2)          # upper: WᵀW = info
    W_read = W.copy()
    W_read[:, np.tril_indices(m, -1)[0], np.tril_indices(m, -1)[1]] = np.nan   # never read
    weights["sqrt_info"] = W_read
    return inputs, W, weights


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
    n, m = e.shape
    if lin["weight"] == "none":
        Wm = np.broadcast_to(np.eye(m), (n, m, m))
    elif lin["weight"] == "scalar":
        Wm = np.sqrt(np.asarray(w, dtype=np.float64))[:, None, None] * np.eye(m)
    else:
        Wm = np.asarray(W, dtype=np.float64)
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


def fused(lin, inputs, weights, dtype=np.float64):
    fn = function(next(k for k, _ in CASES if k["name"] == lin["of"])["python_module"],
                  lin["python_function"])
    args = [np.asarray({**inputs, **weights}[i["name"]], dtype=dtype) for i in lin["inputs"]]
    return dict(zip([o["name"] for o in lin["outputs"]], fn(*args)))


for kernel, lin in CASES:
    lin["of"] = kernel["name"]


@pytest.fixture(scope="module", params=CASES, ids=[lin["name"] for _, lin in CASES])
def case(request):
    kernel, lin = request.param
    rng = np.random.default_rng([SEED, CASES.index(request.param)])
    inputs, W, weights = sample(kernel, rng)
    return kernel, lin, inputs, W, weights


# The error terms that do not have all three weight forms, with the forms they have (the
# reason is in each spec's comment and docs/linearization.md).
PARTIAL = {"ImuErrorWeighted": set()}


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


def test_a_kernels_weight_forms_share_one_header():
    for k in KERNELS:
        headers = {lin["cpp_header"] for lin in k.get("linearizations", ())}
        if headers:
            assert headers == {k["cpp_header"][:-2] + "_linearization.h"}, k["name"]


def test_outputs_match_the_products_of_the_kernels_own_jacobians(case):
    kernel, lin, inputs, W, weights = case
    ref = reference(kernel, lin, inputs, W, weights["weight"])
    got = fused(lin, inputs, weights)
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


def test_float_outputs_match_to_the_same_number_of_ulps(case):
    """In float, e and J carry the kernel's own rounding, relative to the size of the
    terms they are computed from (poses, pixels) rather than to |e| and |J|: an output may
    also be off by 8× what the kernel's float e and J give through an exact product (the
    largest such error over the output, per sample)."""
    kernel, lin, inputs, W, weights = case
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


def test_diagonal_blocks_are_exactly_symmetric(case):
    _, lin, inputs, _, weights = case
    got = fused(lin, inputs, weights)
    names = [block_name(o["name"]) for o in case[0]["outputs"] if o["role"] == "jacobian"]
    diagonal = [f"H_{a}_{a}" for a in names]
    assert diagonal
    for name in diagonal:
        H = got[name] if got[name].ndim == 3 else got[name][..., None]    # 1×1: (n, 1)
        assert np.array_equal(H, np.swapaxes(H, -1, -2)), f"{lin['name']}.{name} is not exactly symmetric"


def test_g_is_the_finite_difference_of_the_cost_on_the_manifold(case):
    kernel, lin, inputs, _, weights = case
    outputs = fused(lin, inputs, weights)

    def cost(x):
        return fused(lin, x, weights)["cost"]
    # inputs the caller derives from the others (the photometric target image sampled at
    # the warped pixel) follow the perturbation, as in test_kernels_fd.py
    hook = getattr(importlib.import_module(f"{__package__}.families.{kernel['family']}"), "resample", None)
    derived = None if hook is None else (lambda moved: hook(kernel, inputs, moved))
    for jac in (o for o in kernel["outputs"] if o["role"] == "jacobian"):
        D, T = verify_fd.fd_jacobian(cost, inputs, jac["wrt"], jac["retraction"], jac["shape"][1],
                                     derived=derived)
        S = verify_fd.term_scale(outputs["cost"], [(D, [inputs[w] for w in jac["wrt"]])])
        name = block_name(jac["name"])
        # plus the rounding of g = Jᵀ·W·e itself at a near-zero e (the approximate
        # relative-pose kernels are sampled at e = 0, where the cost is ~1e-32): ε-level
        # terms of |WJ| times the inputs' size
        H = np.asarray(outputs[f"H_{name}_{name}"]).reshape(len(S), -1)
        size = np.max([np.abs(np.asarray(inputs[w], dtype=float)).reshape(len(S), -1).max(axis=1)
                       for w in jac["wrt"]], axis=0)
        floor = 1e-13 * np.sqrt(np.abs(H).max(axis=1)) * (1.0 + size)
        tol = verify_fd.tolerance(S, D, T)[:, 0, :] + floor[:, None]
        err = np.abs(outputs[f"g_{name}"] - D[:, 0, :])
        assert np.all(err <= tol), (
            f"{lin['name']}.g_{name}: worst |g − FD| / tolerance {np.max(err / tol):.3g}")


def test_a_bad_linearization_field_is_a_one_line_spec_error():
    from derive.errors.reprojection import SE3_LEFT_KERNEL
    from derive.kernel import derive
    from derive.spec import SpecError
    import dataclasses
    with pytest.raises(SpecError, match=r"linearization must name distinct weight forms among "
                                        r"none, scalar, sqrt_info, got \('diagonal',\)"):
        derive(dataclasses.replace(SE3_LEFT_KERNEL, linearization=("diagonal",)))
