"""Kernel → intermediate form, as a small compiler.

model.py     the program: Assignment, Output, KernelIR
lowering.py  derived kernel → program (aliases, series and selects lifted, reciprocals, CSE)
passes.py    PASSES, one ordered list run by passes.run under cost.py's one rule
products.py  the product algebra the passes share (covers, hoisting, inline products)
cost.py      the one cost model and the acceptance rule
schedule.py  topological order, needed_by, the nested output blocks
compiler.py  build(): lowering → passes → schedule
"""

from .compiler import build
from .lowering import resolve_named_aliases
from .model import ANONYMOUS_TEMPORARY, Assignment, KernelIR, Output
from .passes import PASSES, Context, Pass, PassRecord, merge_selects
from .schedule import build_blocks

__all__ = ["ANONYMOUS_TEMPORARY", "Assignment", "Context", "KernelIR", "Output", "PASSES",
           "Pass", "PassRecord", "build", "build_blocks", "merge_selects",
           "resolve_named_aliases"]
