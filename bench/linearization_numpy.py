"""NumPy ns per observation of a fused linearization kernel against the J-kernel followed by
the normal-equation products in einsum (bench/LINEARIZATION.md).

    python bench/linearization_numpy.py [--n 100000] [--repeats 5]

For each kernel below, at N observations from its family's test sampler
(py_tests/families), best of `repeats` wall times of:
  fused    <kernel>_linearization(...) (weight form "none"): r_w, cost, H blocks, g blocks
  einsum   <kernel>(...) for e and every J, then cost = ½Σe², H_a_b = einsum(J_aᵀJ_b) for
           each pair a ≤ b, g_a = einsum(J_aᵀe): the same outputs
The two are first checked equal (largest difference relative to the largest entry).
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "generated" / "python"))

from derive.linearization import block_name  # noqa: E402

KERNELS = ("ReprojectionErrorSe3Left", "RelativePoseErrorSe3Right")


def einsum_path(fn, kernel, args):
    out = dict(zip([o["name"] for o in kernel["outputs"]], fn(*args)))
    e = out[next(o["name"] for o in kernel["outputs"] if o["main"])]
    jac = [(block_name(o["name"]), out[o["name"]]) for o in kernel["outputs"] if o["role"] == "jacobian"]
    res = {"cost": 0.5 * np.einsum("nk,nk->n", e, e)}
    for i, (a, Ja) in enumerate(jac):
        for b, Jb in jac[i:]:
            res[f"H_{a}_{b}"] = np.einsum("nki,nkj->nij", Ja, Jb)
        res[f"g_{a}"] = np.einsum("nki,nk->ni", Ja, e)
    return res


def best(f, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        f()
        times.append(time.perf_counter() - start)
    return min(times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    listing = {k["name"]: k for k in json.loads((ROOT / "generated" / "kernels.json").read_text())}
    print(f"| kernel | N | fused ns/obs | kernel + einsum ns/obs | ratio | max rel. diff |")
    print("|---|---|---|---|---|---|")
    for name in KERNELS:
        k = listing[name]
        lin = next(x for x in k["linearizations"] if x["weight"] == "none")
        family = importlib.import_module(f"py_tests.families.{k['family']}")
        inputs = family.sample(k, args.n, np.random.default_rng(24))
        module = importlib.import_module(k["python_module"])
        kernel_fn, fused_fn = getattr(module, k["python_function"]), getattr(module, lin["python_function"])
        kargs = [inputs[i["name"]] for i in k["inputs"]]
        fused = dict(zip([o["name"] for o in lin["outputs"]], fused_fn(*kargs)))
        ref = einsum_path(kernel_fn, k, kargs)
        diff = max(np.max(np.abs(np.reshape(fused[n], v.shape) - v)) / max(1.0, np.max(np.abs(v)))
                   for n, v in ref.items())
        t_fused = best(lambda: fused_fn(*kargs), args.repeats)
        t_ein = best(lambda: einsum_path(kernel_fn, k, kargs), args.repeats)
        print(f"| {name} | {args.n} | {t_fused / args.n * 1e9:.0f} | {t_ein / args.n * 1e9:.0f} | "
              f"{t_fused / t_ein:.2f} | {diff:.1e} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
