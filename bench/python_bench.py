"""Python speed of the generated NumPy kernels: ns per point, batched and per-point.

Run by bench/run.py with the project's Python:  python_bench.py --out python.json
For every kernel of generated/kernels.json whose family has a sampler in py_tests/families/
(valid inputs, the same ones the finite-difference tests use), with every Jacobian requested:
  batched N   one call on N points (leading batch dimension), N = 1, 10³, 10⁵; time / N
  loop        the same kernel called once per point on single points (300 points); time / point
Times are the best of 5 timeit repeats, each at least ~0.1 s long.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import timeit
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "generated" / "python"))

SIZES = (1, 1000, 100000)
LOOP_POINTS = 300


def best_ns(fn, min_seconds=0.1, repeats=5) -> float:
    """Best time of one call of fn, in ns (timeit picks the count for ≥ min_seconds)."""
    timer = timeit.Timer(fn)
    number = 1
    while True:
        t = timer.timeit(number)
        if t >= min_seconds or number >= 1 << 20:
            break
        number *= max(2, int(min_seconds / max(t, 1e-9)))
    return min(timer.repeat(repeats, number)) / number * 1e9


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--kernels", nargs="*", help="only these kernels")
    args = ap.parse_args(argv)

    listing = json.loads((ROOT / "generated" / "kernels.json").read_text())
    rng = np.random.default_rng(7)
    results = {"numpy": np.__version__, "kernels": {}}
    for meta in listing:
        if args.kernels and meta["name"] not in args.kernels:
            continue
        try:
            sampler = importlib.import_module(f"py_tests.families.{meta['family']}")
        except ImportError:
            continue
        module = importlib.import_module(meta["python_module"])
        fn = getattr(module, meta["python_function"])
        inputs = sampler.sample(meta, SIZES[-1], rng)
        names = [i["name"] for i in meta["inputs"]]
        arrays = [np.asarray(inputs[n], dtype=np.float64) for n in names]
        entry = {"batched": {}}
        for n in SIZES:
            batch = [a[:n] for a in arrays]
            entry["batched"][str(n)] = best_ns(lambda: fn(*batch)) / n
        singles = [[a[i] for a in arrays] for i in range(LOOP_POINTS)]

        def loop():
            for args_i in singles:
                fn(*args_i)
        entry["loop"] = best_ns(loop, repeats=3) / LOOP_POINTS
        results["kernels"][meta["name"]] = entry
        print(f"{meta['name']}: " + ", ".join(f"N={n}: {v:.1f} ns/pt" for n, v in entry["batched"].items())
              + f", loop {entry['loop']:.0f} ns/pt", file=sys.stderr)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
