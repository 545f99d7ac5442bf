#!/usr/bin/env python3
"""Print docs/linearization.md's op table from generated/kernels.json.

For every kernel with linearizations: its residual rows m and tangent columns n, its
op_count, and per weight form the linearization's op_count next to the kernel's plus the
naive products over J's non-zero entries (py_tests/test_linearization_ops.py counts
them from the generated NumPy kernel's J at samples; that test checks fused ≤ kernel +
naive). Run from the repository root:

    python scripts/linearization_table.py
"""

from __future__ import annotations

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from py_tests.test_linearization_ops import LINEARIZED, naive_count, patterns  # noqa: E402

FORMS = ("none", "scalar", "sqrt_info")


def main() -> int:
    print("| kernel (m, n) | kernel | " + " | ".join(f"{f} (kernel + naive)" for f in FORMS) + " |")
    print("|---|---|" + "---|" * len(FORMS))
    for k in LINEARIZED:
        J, e = patterns(k)
        ops = {lin["weight"]: lin["op_count"] for lin in k["linearizations"]}
        cells = [f"{ops[f]} ({k['op_count'] + naive_count(J, e, f)})" if f in ops else "—"
                 for f in FORMS]
        n = sum(A.shape[1] for A in J)
        print(f"| {k['name']} ({len(e)}, {n}) | {k['op_count']} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
