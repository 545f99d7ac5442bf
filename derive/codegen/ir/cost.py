"""The one cost model of the passes and their one acceptance rule.

cost(program) = (ops, printed): `ops` is the operation count the kernels report
(opcount.count_assignment / count_expr) of the outputs and of the assignments they reach;
`printed` the same program counted as the printers write it (opcount.count_printed: a − b·c
is a subtraction, not a negation and an addition), the tie-breaker. A pass's result is
kept only if the cost falls (lexicographically), so no pass can raise the reported count.
"""

from __future__ import annotations

import sympy as sp

from ..opcount import count_assignment, count_expr, count_printed


def live(candidates: dict, outputs: list) -> set:
    """The temporaries the outputs reach (dead ones are never printed)."""
    reached, stack = set(), [s for e in outputs for s in sp.sympify(e).free_symbols]
    while stack:
        s = stack.pop()
        if s in candidates and s not in reached:
            reached.add(s)
            a = candidates[s]
            stack.extend(a.expr.free_symbols if a.kind != "series" else {a.expr})
    return reached


def total_ops(candidates: dict, outputs: list, reached: set | None = None) -> int:
    """Ops of the outputs and of the temporaries they reach (the reported count;
    `reached`: live(candidates, outputs), if known)."""
    if reached is None:
        reached = live(candidates, outputs)
    return (sum(count_assignment(candidates[s]) for s in reached)
            + sum(count_expr(e) for e in outputs))


def printed_ops(candidates: dict, outputs: list, reached: set | None = None) -> int:
    """Like total_ops, with values and outputs counted as printed (count_printed)."""
    if reached is None:
        reached = live(candidates, outputs)
    return (sum(count_printed(a.expr) if a.kind == "value" else count_assignment(a)
                for a in (candidates[s] for s in reached))
            + sum(count_printed(e) for e in outputs))


def cost(candidates: dict, outputs: list) -> tuple[int, int]:
    reached = live(candidates, outputs)
    return total_ops(candidates, outputs, reached), printed_ops(candidates, outputs, reached)


def accepted(before: tuple[int, int], after: tuple[int, int]) -> bool:
    """The acceptance rule: a pass's result is kept only if it is cheaper."""
    return after < before
