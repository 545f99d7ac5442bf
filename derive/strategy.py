"""Derivation strategy: which of derive()'s equivalent derivations a kernel is built from.

derive() can differentiate a kernel in several ways that give the same values (forward
mode, plain or with named tangents; reverse mode from a cut). ``cheapest(spec)`` builds
the IR of each and keeps the one with the fewest ops; ``strategies(spec)`` lists the
candidates in a fixed order, so ties (and hence the output) never depend on anything
but the spec.
"""

from __future__ import annotations

from .codegen import ir as ir_mod
from .kernel import KernelSpec, derive, evaluate_residual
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


def reverse_cut(spec: KernelSpec, name: str) -> int:
    """The index of the definitions where the let() named `name` starts (its first
    entry is _<name>0 or _<name>00): the cut of KernelSpec(tangents="reverse:<name>")."""
    symbols = {inp.name: inp.symbols() for inp in spec.inputs}
    _, definitions, _, group_starts, rules = evaluate_residual(spec, symbols)
    starts = [k for k in group_starts if k < len(definitions)
              and definitions[k][0].name in (f"_{name}0", f"_{name}00")]
    if len(starts) != 1:
        raise SpecError(f"kernel {spec.name}: tangents='reverse:{name}' names no single let() "
                        f"quantity of its residual")
    if rules:
        raise SpecError(f"kernel {spec.name}: tangents='reverse:{name}' with a Lie-group rule "
                        f"tangent (let_log), which is forward-only")
    return starts[0]


def cheapest(spec: KernelSpec):
    """The IR with the fewest ops of the derivation strategies (same values; see
    derive()), or of the forward one the spec fixes (KernelSpec.tangents), or of the two
    reverse ones (plain, named) from the cut it names (tangents="reverse:<name>").

    Every strategy is first compiled with the fast CSE (no pre-optimisations), then again
    with SymPy's "basic" ones, which often save more but cost several times the time on
    large expressions: all of them for a small kernel (≤ SMALL_KERNEL_OPS), the
    BASIC_RECHECKS best for a large one (the fast count ranks them only roughly). Ties
    keep the earlier candidate. The fast builds skip the last, polishing passes
    (ir.build); a fast build that wins gets them. Strategies that derive the same kernel
    (equal _identity) share one build of each kind."""
    if spec.tangents in ("named", "plain"):
        derivations = [derive(spec, named_tangents=spec.tangents == "named")]
    elif spec.tangents.startswith("reverse:"):
        cut = reverse_cut(spec, spec.tangents[len("reverse:"):])
        derivations = [derive(spec, reverse_from=cut), derive(spec, named_tangents=True, reverse_from=cut)]
    else:
        derivations = strategies(spec)
    built: dict = {}

    def build(k: int, **how):
        # Two strategies may derive the very same kernel (a reverse cut with nothing to
        # name, a Jacobian no cut changes): built once, the same IR for both, so the
        # ranking and its ties are those of building each.
        key = (_identity(derivations[k]), tuple(sorted(how.items())))
        if key not in built:
            built[key] = ir_mod.build(derivations[k], **how)
        return built[key]

    fast = [build(k, optimizations=None) for k in range(len(derivations))]
    ranked = sorted(range(len(fast)), key=lambda k: (fast[k].op_count, k))
    if fast[ranked[0]].op_count > SMALL_KERNEL_OPS:
        ranked = ranked[:BASIC_RECHECKS]
    candidates = fast + [build(k) for k in ranked]
    best = min(range(len(candidates)), key=lambda k: (candidates[k].op_count, k))
    if best < len(fast):       # a fast build won: give it the last passes too
        polished = build(best, optimizations=None, polish=True)
        return min(polished, candidates[best], key=lambda ir: ir.op_count)
    return candidates[best]


def _identity(d) -> tuple:
    """What ir.build reads of a derivation (its spec is the same for all of one kernel's):
    equal identities build equal IRs."""
    return (d.residual, tuple(d.jacobians.items()), tuple(d.values.items()), d.intermediates,
            tuple(d.symbols.items()), d.group_starts, d.has_group_rules)
