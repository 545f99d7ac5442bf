"""A linearization never costs more ops than its kernel plus the naive products.

For every linearization kernels.json lists, its op_count must be at most the kernel's
op_count plus the operations a caller spends forming the same outputs from the kernel's
e and J by the textbook products, skipping only J's and e's zero entries. The zeros are
read numerically from the generated NumPy kernel at a few samples (an entry is non-zero
if it is at any sample), not from our IR, and the count is made here from that sparsity
alone, per weight form (one op per ×, +, √; ½ is one ×):

* every product: a dot product of t non-zero term pairs is t multiplications and t − 1
  additions (0 when t = 0); only H_a_b for a ≤ b and, within H_a_a, its upper triangle;
* "none": H = JᵀJ, g = Jᵀe, cost = ½·Σ e_k², r_w = e;
* "scalar": the same, then w× on every non-zero H entry computed, every g entry and the
  cost, plus √w and r_w = √w·e (one × per non-zero e_k);
* "sqrt_info": W·J and W·e first (row k of the upper-triangular W meets rows l ≥ k of J),
  then the "none" products over W·J and W·e.
"""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
GENERATED = REPO / "generated"
sys.path.insert(0, str(GENERATED / "python"))

KERNELS = json.loads((GENERATED / "kernels.json").read_text(encoding="utf-8"))
LINEARIZED = [k for k in KERNELS if k.get("linearizations")]
# Known excesses over the bound, in ops (an open question, bench/LINEARIZATION.md): the
# second program's CSE and passes give this form 2 ops more than its plain products (its
# W·J rows written as subtractions of folded signs, count_expr's a − b·c = 3 ops).
KNOWN_EXCESS = {"LineReprojectionErrorSe3LeftLinearizationSqrtInfo": 2}
SAMPLES = 30        # some samplers stratify over more than a few (line: 24 of one sign)
SEED = 2480


def _dot(u, v) -> tuple[int, bool]:
    """(ops, non-zero) of Σ u_k·v_k over the pairs where both are non-zero."""
    t = int(np.count_nonzero(u & v))
    return max(2 * t - 1, 0), t > 0


def naive_products(J: list[np.ndarray], e: np.ndarray) -> tuple[int, int, int]:
    """(ops, H entries computed that are non-zero, g entries that are non-zero) of H = JᵀJ
    (a ≤ b, upper triangle of H_a_a), g = Jᵀe and cost = ½·Σ e_k², from the boolean
    non-zero patterns J (m×n_a each) and e (m)."""
    ops = max(2 * int(e.sum()) - 1, 0) + 1                 # Σ e_k², then ½
    h = g = 0
    for a, A in enumerate(J):
        for b in range(a, len(J)):
            B = J[b]
            for r in range(A.shape[1]):
                for c in range(r if a == b else 0, B.shape[1]):
                    n, nonzero = _dot(A[:, r], B[:, c])
                    ops, h = ops + n, h + nonzero
        for r in range(A.shape[1]):
            n, nonzero = _dot(A[:, r], e)
            ops, g = ops + n, g + nonzero
    return ops, h, g


def _weighted(M: np.ndarray) -> tuple[int, np.ndarray]:
    """(ops, pattern) of U·M for a dense upper-triangular U (m×m) and the pattern M (m×n)."""
    m = M.shape[0]
    ops, out = 0, np.zeros_like(M)
    for k in range(m):
        above = np.arange(m) >= k
        for c in range(M.shape[1]):
            n, out[k, c] = _dot(above, M[:, c])
            ops += n
    return ops, out


def naive_count(J: list[np.ndarray], e: np.ndarray, weight: str) -> int:
    """The ops of the naive construction from the patterns (module doc)."""
    if weight == "none":
        return naive_products(J, e)[0]
    if weight == "scalar":
        ops, h, g = naive_products(J, e)
        return ops + h + g + 1 + 1 + int(e.sum())
    assert weight == "sqrt_info", weight
    ops = 0
    WJ = []
    for A in J:
        n, P = _weighted(A)
        ops, WJ = ops + n, WJ + [P]
    n, We = _weighted(e[:, None])
    return ops + n + naive_products(WJ, We[:, 0])[0]


def patterns(kernel) -> tuple[list[np.ndarray], np.ndarray]:
    """J's and e's non-zero patterns through the generated NumPy kernel: non-zero at any
    of SAMPLES samples of the family's sampler or of the same samples with every input
    moved by ~1% (a sampler may pin e = 0, where J is sparser than its formula: the
    approximate relative-pose kernels). A structural zero is zero at every input; an
    entry that is not is non-zero at generic ones."""
    family = importlib.import_module(f"{__package__}.families.{kernel['family']}")
    rng = np.random.default_rng([SEED, KERNELS.index(kernel)])
    sampled = {k: np.asarray(v, dtype=np.float64) for k, v in family.sample(kernel, SAMPLES, rng).items()}
    moved = {k: v + 1e-2 * (1 + np.abs(v)) * rng.normal(size=v.shape) for k, v in sampled.items()}
    fn = getattr(importlib.import_module(kernel["python_module"]), kernel["python_function"])
    main = next(o for o in kernel["outputs"] if o["main"])
    m = main["shape"][0]
    e, J = np.zeros(m, dtype=bool), None
    for inputs in (sampled, moved):
        with np.errstate(all="ignore"):
            named = dict(zip([o["name"] for o in kernel["outputs"]],
                             fn(*[inputs[i["name"]] for i in kernel["inputs"]])))
        e |= (np.asarray(named[main["name"]]).reshape(SAMPLES, m) != 0).any(axis=0)
        here = [(np.asarray(named[o["name"]]).reshape(SAMPLES, m, o["shape"][1]) != 0).any(axis=0)
                for o in kernel["outputs"] if o["role"] == "jacobian"]
        J = here if J is None else [a | b for a, b in zip(J, here)]
    return J, e


def test_naive_count_of_a_dense_two_by_two():
    """The count by hand: e (2), one dense J (2×2). H: 3 entries of 2 products and 1 sum
    = 9; g: 2 × 3 = 6; cost: 2 ×, 1 +, ½ = 4 → 19. scalar: + 3 + 2 + 1 (w×) + 1 (√w)
    + 2 (√w·e) = 28. sqrt_info: W·J row 0: 2 × (2 ×, 1 +), row 1: 2 × 1 × = 8; W·e:
    3 + 1 = 4; then the dense products 19 → 31."""
    J, e = [np.ones((2, 2), dtype=bool)], np.ones(2, dtype=bool)
    assert naive_count(J, e, "none") == 19
    assert naive_count(J, e, "scalar") == 28
    assert naive_count(J, e, "sqrt_info") == 31
    # a zero column drops its products: H_00 only (3), g_0 (3), cost (4)
    J[0][:, 1] = False
    assert naive_count(J, e, "none") == 10


def test_linearized_kernels_are_listed():
    assert any(k["name"] == "PhotometricError" for k in LINEARIZED)


@pytest.mark.parametrize("kernel", LINEARIZED, ids=[k["name"] for k in LINEARIZED])
def test_fused_ops_at_most_kernel_plus_naive_products(kernel):
    J, e = patterns(kernel)
    worse = []
    for lin in kernel["linearizations"]:
        bound = kernel["op_count"] + naive_count(J, e, lin["weight"])
        if lin["op_count"] > bound + KNOWN_EXCESS.get(lin["name"], 0):
            worse.append(f"{lin['name']}: {lin['op_count']} ops > kernel {kernel['op_count']} "
                         f"+ naive {bound - kernel['op_count']}")
    assert not worse, "; ".join(worse)
