"""derived kernel → KernelIR: lowering, the pass list, scheduling."""

from __future__ import annotations

from ...kernel import DerivedKernel
from ..opcount import count_kernel
from . import passes as pass_list
from .lowering import input_symbols, lower
from .model import KernelIR, Output
from .schedule import build_blocks, schedule


def build(derived: DerivedKernel, optimizations: str | None = "basic",
          polish: bool | None = None, passes: list | None = None) -> KernelIR:
    """The intermediate form of a derived kernel.

    optimizations: the CSE's pre-optimisations (SymPy's "basic", or None: several times
    faster on large expressions; derive/strategy.py ranks its candidates with it). polish (default:
    with optimizations) runs the passes marked `polish` too. passes: the pass list
    (default passes.PASSES), e.g. with one left out to measure what it saves."""
    if polish is None:
        polish = optimizations is not None
    spec = derived.spec
    candidates, flat, matrices = lower(derived, optimizations)
    owners = tuple(name for name, M in matrices for _ in range(M.rows * M.cols))
    candidates, flat, log = pass_list.run(candidates, flat, passes, polish=polish,
                                          ctx=pass_list.Context(optimizations, owners))

    out_list: list[Output] = []
    pos = 0
    jac_specs = {j.name: j for j in spec.jacobians}
    for name, M in matrices:
        entries = [[flat[pos + i * M.cols + j] for j in range(M.cols)] for i in range(M.rows)]
        pos += M.rows * M.cols
        if name == spec.residual_name:
            out_list.append(Output(name, (M.rows, M.cols), entries, True, role=spec.main_role,
                                   doc=dict(spec.output_docs).get(name, "the residual")))
        elif name in derived.values:
            out_list.append(Output(name, (M.rows, M.cols), entries, False, role="value",
                                   doc=dict(spec.output_docs).get(name, "computed alongside the residual")))
        else:
            js = jac_specs[name]
            out_list.append(Output(name, (M.rows, M.cols), entries, False, wrt=js.wrt,
                                   retraction=js.retraction.name,
                                   tangent_update=js.retraction.update, doc=js.doc))

    ir = KernelIR(derived=derived, inputs=input_symbols(derived),
                  assignments=schedule(candidates, out_list), outputs=out_list, pass_log=log)
    ir.op_count = count_kernel(ir)
    ir.blocks = build_blocks(ir)
    return ir
