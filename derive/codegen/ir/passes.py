"""The passes: one ordered list, run by one loop with one cost model and one rule.

Every pass is a function (candidates, outputs, ctx: Context) → outputs that may rewrite
`candidates` ({target: Assignment}) in place; run() hands each a copy of the program and
keeps the result only if cost.accepted(cost before, cost after) — the cost falls — and
records a PassRecord either way. Passes marked `polish` are skipped by strategy.py's
ranking builds (compiler.build(polish=False)).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Callable

import sympy as sp

from ..opcount import count_expr, count_printed
from . import cost as cost_model
from .lowering import cse_optimizations
from .model import ANONYMOUS_TEMPORARY, Assignment, copy_program, fresh_temporaries
from .products import (cover_products, hoist_factors, inline_single_uses, name_inline_products,
                       retire_single_uses)


@dataclass(frozen=True)
class Context:
    """What a pass may know beyond the program: the CSE's pre-optimisations (SymPy's
    "basic" or None) and the output each entry belongs to."""
    optimizations: str | None = "basic"
    owners: tuple = ()


def cover_and_share(candidates: dict, outputs: list, ctx: Context = Context(), rounds: int = 3) -> list:
    """Re-cover products with the temporaries the CSE made, and share what that exposes.

    Sums inside temporaries get their common factors hoisted first (x·a + x·b → x·(a + b)).
    Then, `rounds` times: each output entry is tried expanded, every product covered by
    the largest temporaries that divide it (R20·x·(1/z)·(fx/z) is the existing fx·x/z²),
    the cheaper form kept; one more CSE over the entries and the hoisted temporaries shares
    the products covering exposed (fx·y/z² in three J_point entries). A last cover without
    ties ends it."""
    current = list(outputs)
    hoisted_temporaries = []
    for sym in sorted(candidates, key=sp.default_sort_key):
        a = candidates[sym]
        if a.kind == "value" and isinstance(a.expr, sp.Add):
            hoisted = hoist_factors(a.expr)
            if count_expr(hoisted) < count_expr(a.expr):
                candidates[sym] = Assignment(sym, hoisted)
                hoisted_temporaries.append(sym)
    for _ in range(rounds):
        covered = cover_products(candidates, current)
        fresh = fresh_temporaries(candidates)
        hoisted_exprs = [candidates[s].expr for s in hoisted_temporaries]
        replacements, shared = sp.cse(covered + hoisted_exprs, symbols=fresh,
                                      optimizations=cse_optimizations(ctx.optimizations),
                                      order="canonical")
        shared, rewritten = shared[:len(covered)], shared[len(covered):]
        if not replacements and covered == current:
            break
        for sym, e in replacements:
            candidates[sym] = Assignment(sym, e)
        for sym, e in zip(hoisted_temporaries, rewritten):
            candidates[sym] = Assignment(sym, sp.sympify(e))
        current = [sp.sympify(e) for e in shared]
    return cover_products(candidates, current, ties=False)


def reuse_inline_products(candidates: dict, outputs: list, ctx: Context = Context()) -> list:
    """Products a hand writer would reuse: the product temporaries only one entry needs
    are given up where a cover of that entry without them is as cheap
    (products.retire_single_uses), the inline products another entry can be built from are
    named (products.name_inline_products), the entries covered again, and a named product
    that ended up used once written back inline."""
    retired = retire_single_uses(candidates, outputs)
    named = name_inline_products(candidates, retired)
    covered = cover_products(candidates, retired, ties=False) if named else retired
    return inline_single_uses(candidates, covered, named)


def common_number(e):
    """The rational g that divides every term's coefficient of the sum e, signed so that
    most terms of e/g are positive; None when there is none but ±1."""
    coeffs = [t.as_coeff_Mul()[0] for t in e.args]
    if not all(c.is_Rational for c in coeffs):
        return None
    num = functools.reduce(math.gcd, [abs(c.p) for c in coeffs])
    den = functools.reduce(lambda a, b: a * b // math.gcd(a, b), [c.q for c in coeffs])
    g = sp.Rational(num, den)
    if g == 1:
        return None
    return -g if 2 * sum(1 for c in coeffs if c < 0) > len(coeffs) else g


def factor_numbers(candidates: dict, outputs: list, ctx: Context = Context()) -> list:
    """Every sum (at any depth) with a common numeric factor g becomes g·s, s a new
    temporary, where that prints with fewer ops."""
    fresh = fresh_temporaries(candidates)
    made: dict = {}

    def visit(e):
        if e.is_Atom or isinstance(e, sp.Piecewise):
            return e
        args = [visit(a) for a in e.args]
        if any(a is not b for a, b in zip(args, e.args)):
            e = e.func(*args)
        if e.is_Add:
            g = common_number(e)
            if g is not None:
                inner = sp.Add(*[t / g for t in e.args])
                if count_printed(inner) + 1 < count_printed(e):
                    if inner not in made:
                        made[inner] = next(fresh)
                        candidates[made[inner]] = Assignment(made[inner], inner)
                    return g * made[inner]
        return e

    for a in list(candidates.values()):
        if a.kind == "value":
            a.expr = visit(sp.sympify(a.expr))
    return [visit(sp.sympify(e)) for e in outputs]


def fold_signs(candidates: dict, outputs: list, ctx: Context = Context()) -> list:
    """A temporary is stored with the opposite sign where that removes negations: SymPy
    keeps its own canonical order (cx − u, −(1/fx)·(cx − u)), a hand writer picks the sign
    that makes every use a plain product or subtraction. t := −t is tried for each value
    temporary in a fixed order and kept when the printed ops of its definition and of its
    uses go down (a − t·b and −t·b both count as they print), and the reported op count
    does not go up. A named value flipped this way is renamed neg_<name>, so that the
    generated code still says what it holds."""
    outputs = [sp.sympify(e) for e in outputs]
    taken = {s.name for s in candidates} | {s.name for e in outputs for s in e.free_symbols}
    users: dict = {}            # symbol → targets of the value temporaries / outputs using it
    blocked = set()             # used by a series argument or a branch: left as it is
    for sym, a in candidates.items():
        for s in a.expr.free_symbols:
            if a.kind == "value":
                users.setdefault(s, set()).add(("t", sym))
            else:
                blocked.add(s)
    for i, e in enumerate(outputs):
        for s in e.free_symbols:
            users.setdefault(s, set()).add(("o", i))

    def get(key):
        return candidates[key[1]].expr if key[0] == "t" else outputs[key[1]]

    costs: dict = {}            # key → (printed, reported) ops of what it holds now

    def cost(key):
        if key not in costs:
            e = get(key)
            costs[key] = (count_printed(e), count_expr(e))
        return costs[key]

    def put(key, e):
        if key[0] == "t":
            candidates[key[1]] = Assignment(key[1], e)
        else:
            outputs[key[1]] = e
        costs.pop(key, None)

    for sym in sorted(candidates, key=sp.default_sort_key):
        a = candidates[sym]
        if a.kind != "value" or sym in blocked or sym not in users:
            continue
        keys = sorted(users[sym], key=lambda k: (k[0], sp.default_sort_key(k[1]) if k[0] == "t" else k[1]))
        new = sym
        if not ANONYMOUS_TEMPORARY.match(sym.name):
            name = "_neg_" + sym.name.lstrip("_")
            if name in taken:
                continue
            new = sp.Symbol(name, real=True)
        flip = {sym: -new}
        new_def = -a.expr
        new_uses = [get(k).xreplace(flip) for k in keys]
        new_exprs = [new_def] + new_uses
        old_costs = [cost(("t", sym))] + [cost(k) for k in keys]
        # Fewer printed ops, and no more by the op count kernels report (and are ranked by).
        if not (sum(map(count_printed, new_exprs)) < sum(c[0] for c in old_costs)
                and sum(map(count_expr, new_exprs)) <= sum(c[1] for c in old_costs)):
            continue
        costs.pop(("t", sym), None)
        for k, e in zip(keys, new_uses):
            put(k, e)
        if new is not sym:
            del candidates[sym]
            taken.add(new.name)
            users[new] = users.pop(sym)
            for s in new_def.free_symbols:      # sym's own uses are now held by new
                if ("t", sym) in users.get(s, ()):
                    users[s] = (users[s] - {("t", sym)}) | {("t", new)}
        candidates[new] = Assignment(new, new_def)
    return outputs


def _needed_by(candidates: dict, outputs: list, owners: list) -> dict:
    """{live target: the owners (one per output entry) whose entries reach it}."""
    needed: dict = {}
    for e, owner in zip(outputs, owners):
        stack = [s for s in sp.sympify(e).free_symbols if s in candidates]
        while stack:
            s = stack.pop()
            if owner in needed.setdefault(s, set()):
                continue
            needed[s].add(owner)
            a = candidates[s]
            stack.extend(x for x in a.expr.free_symbols if x in candidates)
    return {s: frozenset(o) for s, o in needed.items()}


def has_cycle(units: dict, deps: dict) -> bool:
    """Whether the graph of units ({unit: its members, in order}), with an edge from a unit
    to the units its members read (deps: {member: symbols it reads}), has a cycle, counting
    a member that reads a later member of its unit (or itself) as one. A member may read an
    earlier one directly: the printers assign the members in order in every branch, so it
    reads that member's value on the same conditions."""
    unit_of = {m: u for u, members in units.items() for m in members}
    if any(unit_of.get(d) == u and members.index(d) >= members.index(m)
           for u, members in units.items() if len(members) > 1
           for m in members for d in deps[m]):
        return True               # a member reads itself or a later member directly
    edges = {u: sorted({unit_of[d] for m in members for d in deps[m] if d in unit_of} - {u},
                       key=sp.default_sort_key) for u, members in units.items()}
    state: dict = {}
    for start in units:
        if start in state:
            continue
        stack = [(start, iter(edges[start]))]
        state[start] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
            elif state.get(nxt) == 1:
                return True
            elif nxt not in state:
                state[nxt] = 1
                stack.append((nxt, iter(edges[nxt])))
    return False


# A select only some Jacobians need joins a branch on the same conditions that more
# outputs need (the residual's, say) only if each of its values costs at most this many ops:
# a call without those Jacobians then computes it for nothing, a call with them tests the
# conditions and jumps once instead of twice.
HOIST_OPS = 32


def merge_selects(candidates: dict, outputs: list, ctx: Context = Context()) -> list:
    """Selects on the same conditions become one branch: those needed by the same outputs,
    and a select needed by fewer outputs (a subset) whose every value costs at most
    HOIST_OPS ops, which then is computed whenever the branch is (the derivative of
    atan(√x)/√x beside its value, in camera.py's projections).

    Each member gets `group` = the targets of its branch (leader first: the one needed by
    the most outputs, then SymPy's sort order); the printers test the conditions once and
    assign every member in one if/else chain, in group order, and the op count counts the
    tests once. A select joins a group only if the program stays acyclic with each group
    as one node (a member may read an earlier member directly, nothing else in the group).
    ctx.owners names the output of each entry (default: all one output)."""
    owners = ctx.owners or (0,) * len(outputs)
    needed = _needed_by(candidates, outputs, owners)
    live = [s for s in sorted(needed, key=sp.default_sort_key)]
    deps = {s: {x for x in candidates[s].expr.free_symbols if x in needed} for s in live}
    units: dict = {s: [s] for s in live}
    buckets: dict = {}
    for s in live:
        a = candidates[s]
        if a.kind == "select":
            buckets.setdefault(tuple(c for _, c in a.expr.args), []).append(s)

    def cheap(s):
        return max(count_expr(v) for v, _ in candidates[s].expr.args) <= HOIST_OPS

    for members in buckets.values():
        leaders: list = []
        for m in sorted(members, key=lambda s: -len(needed[s])):    # stable: sort order kept
            for g in leaders:
                if not (needed[m] == needed[g] or (needed[m] < needed[g] and cheap(m))):
                    continue
                trial = {u: ms for u, ms in units.items() if u != m}
                trial[g] = units[g] + [m]
                if not has_cycle(trial, deps):
                    units = trial
                    break
            else:
                leaders.append(m)
    for u, ms in units.items():
        if len(ms) > 1:
            for m in ms:
                candidates[m].group = tuple(ms)
    return outputs


@dataclass(frozen=True)
class Pass:
    name: str
    run: Callable
    polish: bool = False      # skipped by the fast ranking builds


@dataclass(frozen=True)
class PassRecord:
    name: str
    before: tuple[int, int]   # cost.cost of the program it was given
    after: tuple[int, int]    # of its result
    kept: bool


PASSES: list[Pass] = [
    Pass("cover_and_share", cover_and_share),
    Pass("reuse_inline_products", reuse_inline_products, polish=True),
    Pass("factor_numbers", factor_numbers),
    Pass("fold_signs", fold_signs, polish=True),
    Pass("merge_selects", merge_selects),
]


def run(candidates: dict, outputs: list, passes: list[Pass] | None = None, polish: bool = True,
        ctx: Context = Context()):
    """Run the passes in order; each result is kept only if cost.accepted. Returns the
    program (candidates, outputs) and a PassRecord per pass run."""
    log = []
    current = cost_model.cost(candidates, outputs)
    for p in PASSES if passes is None else passes:
        if p.polish and not polish:
            continue
        trial, trial_outputs = copy_program(candidates, outputs)
        trial_outputs = p.run(trial, trial_outputs, ctx)
        after = cost_model.cost(trial, trial_outputs)
        kept = cost_model.accepted(current, after)
        log.append(PassRecord(p.name, current, after, kept))
        if kept:
            candidates, outputs, current = trial, trial_outputs, after
    return candidates, outputs, log
