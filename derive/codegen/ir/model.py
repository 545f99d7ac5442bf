"""The intermediate form: a flat, ordered list of scalar assignments and the outputs.

An Assignment defines one symbol: a value (an expression over inputs and earlier
targets), a series function of one argument symbol, or a select (a Piecewise, printed as
a branch). Selects on the same conditions may form one branch (`group`). A KernelIR is
what the printers read: assignments in program order, each tagged with the outputs that
need it, the outputs' entries, and the nested blocks (compiler.build_blocks).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace

import sympy as sp

from ...kernel import DerivedKernel
from ...series import SeriesFunction


@dataclass
class Assignment:
    target: sp.Symbol
    expr: sp.Expr                       # for kind "series": the argument symbol
    kind: str = "value"                 # "value", "series" or "select" (a Piecewise)
    function: type[SeriesFunction] | None = None
    needed_by: frozenset[str] = frozenset()   # names of outputs that use it
    group: tuple[sp.Symbol, ...] = ()   # select: the targets of its merged branch, leader first


@dataclass
class Output:
    name: str
    shape: tuple[int, int]
    entries: list[list[sp.Expr]]         # in terms of inputs and assignment targets
    is_residual: bool                    # the main output (spec.residual_name), residual or not
    role: str = "jacobian"               # "residual" or "value" (main: spec.main_role; extra
                                         # values: "value") or "jacobian" (kernel.OUTPUT_ROLES)
    wrt: tuple[str, ...] = ()
    retraction: str = ""
    tangent_update: str = ""
    doc: str = ""


@dataclass
class KernelIR:
    derived: DerivedKernel
    inputs: dict[sp.Symbol, tuple[str, tuple[int, ...]]]    # symbol → (input name, index)
    assignments: list[Assignment]
    outputs: list[Output]
    op_count: int = 0
    blocks: list = field(default_factory=list)   # see schedule.build_blocks
    pass_log: list = field(default_factory=list)  # PassRecord per pass run (passes.run)

    @property
    def spec(self):
        return self.derived.spec


# The CSE's anonymous temporaries (_t<k>); every other name was given with let().
ANONYMOUS_TEMPORARY = re.compile(r"^_t\d+$")


def fresh_temporaries(candidates: dict):
    """New anonymous temporaries _t<k>, numbered after the highest one in candidates."""
    used = [int(s.name[2:]) for s in candidates if ANONYMOUS_TEMPORARY.match(s.name)]
    return sp.numbered_symbols("_t", start=max(used, default=-1) + 1, real=True)


def copy_program(candidates: dict, outputs: list) -> tuple[dict, list]:
    """An independent copy of a program (passes may rewrite assignments in place)."""
    return {s: replace(a) for s, a in candidates.items()}, list(outputs)
