"""Op counts of SymForce 0.12's Codegen.with_linearization against our fused linearization
kernels ("none" form), for the same function (bench/LINEARIZATION.md). Run in bench/.venv:

    bench/.venv/bin/python bench/symforce_linearization.py

The residual and its Jacobians are bench/symforce_ref.py's (the same inputs and the same
perturbation at δ = 0 as our kernels); they are handed to with_linearization as its
custom_jacobian (FULL_LINEARIZATION mode), which then forms what SymForce's factor code
returns: residual, jacobian, hessian = JᵀJ (lower triangle, symforce compute_AtA) and
rhs = Jᵀe. Counted by our counter over SymForce's own CSE (symforce_ref.our_count), both
with the jacobian output and without it (ours never outputs J; it outputs the cost ½‖e‖²,
which SymForce's does not).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import symforce_ref as ref  # noqa: E402  (sets SymForce's epsilon to a symbol first)
from symforce import codegen  # noqa: E402
from symforce.values import Values  # noqa: E402
import symforce.symbolic as sf  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

CASES = {
    "ReprojectionErrorSe3Left": (ref.reprojection_se3_left, "e", ("J_pose", "J_point")),
    "RelativePoseErrorSe3Right": (lambda: ref._relative_pose(ref.first_order_right), "e", ("J_i", "J_j")),
}


def main() -> int:
    listing = {k["name"]: k for k in json.loads((ROOT / "generated" / "kernels.json").read_text())}
    print("| kernel | ours fused (none) | SymForce with_linearization | without its jacobian output "
          "| ours / SymForce (without J) |")
    print("|---|---|---|---|---|")
    for name, (build, res, jacs) in CASES.items():
        inputs, outputs = build()
        inputs["epsilon"] = sf.epsilon()
        J = sf.Matrix.block_matrix([[outputs[j] for j in jacs]])
        cg = codegen.Codegen(inputs=inputs, outputs=Values(e=outputs[res]),
                             config=codegen.PythonConfig(), name="sf_" + name.lower())
        lin = cg.with_linearization(custom_jacobian=J)
        full = lin.outputs
        without_j = Values(**{k: v for k, v in full.items() if k != "jacobian"})
        n_full, n_noj = ref.our_count(full), ref.our_count(without_j)
        ours = next(x for x in listing[name]["linearizations"] if x["weight"] == "none")["op_count"]
        print(f"| {name} | {ours} | {n_full} | {n_noj} | {ours / n_noj:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
