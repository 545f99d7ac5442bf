"""Derivation strategy: which of derive()'s equivalent derivations a kernel is built from.

derive() can differentiate a kernel in several ways that give the same values (forward
mode, plain or with named tangents; reverse mode from a cut). ``cheapest(spec)`` builds
the IR of each and keeps the one with the fewest ops; ``strategies(spec)`` lists the
candidates in a fixed order, so ties (and hence the output) never depend on anything
but the spec.
"""

from __future__ import annotations

from .codegen import ir as ir_mod
from .kernel import KernelSpec, derive
from .spec import SpecError

BASIC_RECHECKS = 3        # large kernels: rebuild only this many best fast candidates
SMALL_KERNEL_OPS = 300    # a kernel whose best fast build has at most this many ops is small


def strategies(spec: KernelSpec) -> list:
    """The derivations the generator compares, in a fixed order (ties keep the first):
    forward plain, forward with named tangents, and — for a residual with fewer rows than
    the Jacobians have columns, where a pull-back can pay — reverse mode from each named
    quantity's start (the cut), the quantities before it forward (plain and named).
    Lie-group rule tangents (let_log) are forward-only: such kernels stay forward."""
    plain = derive(spec)
    out = [plain]
    named = derive(spec, named_tangents=True)
    if len(named.intermediates) != len(plain.intermediates):
        out.append(named)          # else nothing was named (e.g. Lie-group rule tangents)
    columns = sum(j.retraction.dim for j in spec.jacobians)
    if plain.has_group_rules or plain.residual.rows >= columns:
        return out
    n = len(plain.intermediates)
    for cut in sorted(set(plain.group_starts) | {0, n}):
        out.append(derive(spec, reverse_from=cut))
        if cut > 0:                # with nothing before the cut there is nothing to name
            out.append(derive(spec, named_tangents=True, reverse_from=cut))
    return out


def reverse_cut(spec: KernelSpec) -> int:
    """The reverse_from index of a spec whose tangents are "reverse[-named]:<name>": where
    the let() quantity <name> starts among the definitions ("residual": after them all)."""
    name = spec.tangents.split(":", 1)[1]
    plain = derive(spec)
    for k in plain.group_starts:
        sym = plain.intermediates[k][0].name
        if sym in (f"_{name}0", f"_{name}00"):
            return k
    if name == "residual":
        return len(plain.intermediates)
    raise SpecError(f"kernel {spec.name}: tangents={spec.tangents!r} names no let() quantity")


def fixed_derivations(spec: KernelSpec) -> list:
    """The one derivation a spec's tangents fixes (none for "cheapest")."""
    if spec.tangents in ("named", "plain"):
        return [derive(spec, named_tangents=spec.tangents == "named")]
    if spec.tangents.startswith("reverse"):
        return [derive(spec, named_tangents=spec.tangents.startswith("reverse-named"),
                       reverse_from=reverse_cut(spec))]
    return []


def cheapest(spec: KernelSpec):
    """The IR with the fewest ops of the derivation strategies (same values; see
    derive()), or of the forward one the spec fixes (KernelSpec.tangents).

    Every strategy is first compiled with the fast CSE (no pre-optimisations), then again
    with SymPy's "basic" ones, which often save more but cost several times the time on
    large expressions: all of them for a small kernel (≤ SMALL_KERNEL_OPS), the
    BASIC_RECHECKS best for a large one (the fast count ranks them only roughly). Ties
    keep the earlier candidate. The fast builds skip the last, polishing passes
    (ir.build); a fast build that wins gets them."""
    derivations = fixed_derivations(spec) or strategies(spec)
    fast = [ir_mod.build(d, optimizations=None) for d in derivations]
    ranked = sorted(range(len(fast)), key=lambda k: (fast[k].op_count, k))
    if fast[ranked[0]].op_count > SMALL_KERNEL_OPS:
        ranked = ranked[:BASIC_RECHECKS]
    candidates = fast + [ir_mod.build(derivations[k]) for k in ranked]
    best = min(range(len(candidates)), key=lambda k: (candidates[k].op_count, k))
    if best < len(fast):       # a fast build won: give it the last passes too
        polished = ir_mod.build(derivations[best], optimizations=None, polish=True)
        return min(polished, candidates[best], key=lambda ir: ir.op_count)
    return candidates[best]
