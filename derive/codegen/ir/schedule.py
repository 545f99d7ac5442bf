"""Scheduling: a program's assignments in a topological order, tagged with the outputs
that need them, and grouped into the nested blocks the printers emit."""

from __future__ import annotations

import heapq

import sympy as sp

from .model import Assignment, KernelIR, Output


def schedule(candidates: dict, outputs: list[Output]) -> list[Assignment]:
    """The live assignments in a topological order computed from the outputs (depth
    first, so values are computed near their first use), each with `needed_by` set to the
    outputs that reach it. The members of a merged select (`group`) are placed together,
    in group order, at the first point all their inputs are ready; everything else keeps
    the depth-first order."""
    order: list[Assignment] = []
    state: dict[sp.Symbol, int] = {}
    dep_cache: dict[sp.Symbol, list] = {}

    def deps(a: Assignment):
        if a.target not in dep_cache:
            dep_cache[a.target] = sorted((s for s in a.expr.free_symbols if s in candidates),
                                         key=sp.default_sort_key)
        return dep_cache[a.target]

    def visit(sym, owner):
        a = candidates[sym]
        if state.get(sym) == 2 and owner in a.needed_by:
            return                     # its dependencies already carry this owner
        a.needed_by = a.needed_by | {owner}
        if state.get(sym) == 2:
            for d in deps(a):
                visit(d, owner)
            return
        state[sym] = 1
        for d in deps(a):
            visit(d, owner)
        state[sym] = 2
        order.append(a)

    for a in candidates.values():
        a.needed_by = frozenset()
    for out in outputs:
        for row in out.entries:
            for e in row:
                for s in sorted(sp.sympify(e).free_symbols, key=sp.default_sort_key):
                    if s in candidates:
                        visit(s, out.name)
    if not any(a.group for a in order):
        return order
    # Kahn's algorithm over units (a group, or one assignment), the earliest ready first.
    position = {a.target: k for k, a in enumerate(order)}
    unit_of = {a.target: (a.group[0] if a.group else a.target) for a in order}
    members: dict = {}
    for a in order:
        members.setdefault(unit_of[a.target], []).append(a)
    waiting = {u: {unit_of[d] for a in ms for d in deps(a)} - {u} for u, ms in members.items()}
    users: dict = {}
    for u, ds in waiting.items():
        for d in ds:
            users.setdefault(d, set()).add(u)
    first = {u: min(position[a.target] for a in ms) for u, ms in members.items()}
    ready = [(first[u], u.name, u) for u in members if not waiting[u]]
    heapq.heapify(ready)
    result: list[Assignment] = []
    while ready:
        _, _, u = heapq.heappop(ready)
        group = members[u][0].group
        result.extend(sorted(members[u], key=lambda a: group.index(a.target)) if group else members[u])
        for v in sorted(users.get(u, ()), key=sp.default_sort_key):
            waiting[v].discard(u)
            if not waiting[v]:
                heapq.heappush(ready, (first[v], v.name, v))
    assert len(result) == len(order), "a merged select's group is not acyclic"
    return result


def build_blocks(ir: KernelIR):
    """Group assignments into nested blocks by which outputs need them.

    Returns a tree: [("always", [items]), ...] where an item is an Assignment, an
    ("output", Output), or a ("block", condition_names, [items]). A temporary needed
    only by some Jacobians lives in the innermost block whose condition covers all of
    them. Masks are first made laminar (nested or disjoint) so the blocks can nest.
    """
    residual = next(o.name for o in ir.outputs if o.is_residual)
    jac_names = [o.name for o in ir.outputs if not o.is_residual]
    rank = {n: k for k, n in enumerate(jac_names)}

    masks = {}
    for a in ir.assignments:
        masks[a.target] = None if residual in a.needed_by else frozenset(a.needed_by)

    # Laminarise: merge overlapping, non-nested masks until none remain; a dependency's
    # mask must always contain the masks of the assignments that use it.
    changed = True
    while changed:
        changed = False
        distinct = sorted({m for m in masks.values() if m is not None},
                          key=lambda m: (len(m), sorted(rank[n] for n in m)))
        for m1 in distinct:
            for m2 in distinct:
                if m1 & m2 and not (m1 <= m2 or m2 <= m1):
                    union = m1 | m2
                    for k, m in masks.items():
                        if m in (m1, m2):
                            masks[k] = union
                    changed = True
                    break
            if changed:
                break
        by_target = {a.target: a for a in ir.assignments}
        for a in ir.assignments:        # a merged branch's members share one mask
            if a.group and a.target == a.group[0]:
                ms = [masks[t] for t in a.group]
                joined = None if None in ms else frozenset().union(*ms)
                for t in a.group:
                    if masks[t] != joined:
                        masks[t] = joined
                        changed = True
        for a in reversed(ir.assignments):
            m = masks[a.target]
            for s in a.expr.free_symbols:
                if s in by_target:
                    dm = masks[s]
                    if dm is None:
                        continue
                    new = None if m is None else dm | m
                    if new != dm:
                        masks[s] = new
                        changed = True

    def subtree(cond: frozenset | None, pool: list[Assignment], outs: list[Output]):
        items: list = [a for a in pool if masks[a.target] == cond]
        rest = [a for a in pool if masks[a.target] != cond]
        if cond is not None and len(cond) == 1:
            (only,) = cond
            items += [("output", o) for o in outs if o.name == only]
        # Children: the maximal masks strictly inside cond (or any, at top level).
        inner = {masks[a.target] for a in rest}
        singles = {frozenset([o.name]) for o in outs if not o.is_residual and
                   (cond is None or (o.name in cond and len(cond) > 1))}
        inner |= singles
        maximal = [m for m in inner if not any(m < other for other in inner)]
        maximal.sort(key=lambda m: min(rank[n] for n in m))
        for m in maximal:
            sub_pool = [a for a in rest if masks[a.target] <= m]
            sub_outs = [o for o in outs if not o.is_residual and o.name in m]
            items.append(("block", tuple(sorted(m, key=rank.get)), subtree(m, sub_pool, sub_outs)))
        return items

    top = subtree(None, list(ir.assignments), list(ir.outputs))
    # The residual is written unconditionally, right after the unconditional temps.
    first_block = next((k for k, it in enumerate(top) if isinstance(it, tuple)), len(top))
    residual_out = next(o for o in ir.outputs if o.is_residual)
    top.insert(first_block, ("output", residual_out))
    return top
