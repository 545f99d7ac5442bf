"""A fixed SymPy workload: the yardstick bench/run.py times next to `slamjac generate`.

Generation time in seconds says little across machines (hosts of the same kind differ by
about 3× in single-thread speed, and load changes it further). This workload does the same
kind of work as the generator, in the same Python and SymPy: build a rotation-vector
reprojection error (Rodrigues' formula, a pinhole projection), differentiate it with
respect to the rotation vector, translation and point, and run SymPy's CSE with its "basic"
optimisations over residual and Jacobian, with SymPy's caches cleared between repetitions.
It never changes with slamjac's sources, so `generation wall / reference wall`, measured in
the same run, compares across machines and over the project's history.

Run alone: `python3 bench/reference_workload.py [REPEATS]` prints the seconds of each
repetition (wall, and CPU of this process).
"""

from __future__ import annotations

import sys
import time

import sympy as sp
from sympy.core.cache import clear_cache

REPEATS = 3


def workload() -> int:
    """One repetition; returns the number of CSE subexpressions (a checksum of the work)."""
    w = sp.Matrix(sp.symbols("w0:3", real=True))
    t = sp.Matrix(sp.symbols("t0:3", real=True))
    X = sp.Matrix(sp.symbols("X0:3", real=True))
    fx, fy, cx, cy = sp.symbols("fx fy cx cy", positive=True)
    theta = sp.sqrt(w.dot(w))
    K = sp.Matrix([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    R = sp.eye(3) + sp.sin(theta) / theta * K + (1 - sp.cos(theta)) / theta**2 * (K * K)
    Xc = R * X + t
    e = sp.Matrix([fx * Xc[0] / Xc[2] + cx, fy * Xc[1] / Xc[2] + cy])
    J = e.jacobian(sp.Matrix.vstack(w, t, X))
    replacements, _ = sp.cse(list(e) + list(J), optimizations="basic")
    return len(replacements)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    repeats = int(argv[0]) if argv else REPEATS
    for k in range(repeats):
        clear_cache()
        wall, cpu = time.perf_counter(), time.process_time()
        n = workload()
        print(f"reference workload {k + 1}/{repeats}: {time.perf_counter() - wall:.2f} s wall, "
              f"{time.process_time() - cpu:.2f} s CPU ({n} subexpressions)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
