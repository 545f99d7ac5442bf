"""The product algebra the passes share: monomials, covers by product temporaries,
common-factor hoisting, and naming or inlining products.

A product temporary is a value assignment that is (recursively) ± a product of symbols
(fx/z, x·z⁻²·fx); written out in "atoms" (inputs and temporaries that are not products)
it is a monomial {atom: exponent}. Every function here is deterministic: ties go to
SymPy's sort order.
"""

from __future__ import annotations

import bisect
import functools

import sympy as sp

from ..opcount import count_expr
from .cost import live, total_ops
from .model import ANONYMOUS_TEMPORARY, Assignment, fresh_temporaries


_COVER_MAX_TERMS = 16        # expanded forms longer than this are not tried (cost, no gain)


def monomial(e) -> dict | None:
    """{base: exponent} of a product of symbols with coefficient 1, else None."""
    out: dict = {}
    for f in sp.Mul.make_args(e):
        base, exp = f.as_base_exp()
        if not (base.is_Symbol and exp.is_Integer and exp > 0):
            return None
        out[base] = out.get(base, 0) + int(exp)
    return out


@functools.lru_cache(maxsize=1 << 14)
def hoist_factors(e):
    """Greedy common-factor hoisting of a sum: the factor shared by most terms is pulled
    out (a·x + b·x + c → x·(a + b) + c), recursively, like a multivariate Horner scheme.
    Ties go to the first factor in SymPy's sort order (deterministic; remembered per
    expression: every build of a kernel hoists the same entries)."""
    terms = sp.Add.make_args(e)
    if len(terms) < 2:
        return e
    counts: dict = {}
    for t in terms:
        for f in set(sp.Mul.make_args(t.as_coeff_Mul()[1])):
            base = f.as_base_exp()[0]
            if base.is_Symbol:
                counts[base] = counts.get(base, 0) + 1
    best = [b for b, n in counts.items() if n >= 2]
    if not best:
        return e
    top = max(counts[b] for b in best)
    x = min((b for b in best if counts[b] == top), key=sp.default_sort_key)
    inner, rest = [], []
    for t in terms:
        (inner if t.has(x) and any(f.as_base_exp()[0] == x for f in sp.Mul.make_args(t)) else rest).append(t)
    inner_sum = hoist_factors(sp.Add(*[sp.cancel(t / x) for t in inner]))
    return x * inner_sum + hoist_factors(sp.Add(*rest))


def product_temporaries(candidates: dict, signs: dict | None = None) -> dict:
    """{temporary: its monomial over atoms} for every temporary that is (recursively) a
    product of symbols, ± (−fx/z covers fx/z: the sign costs nothing in a sum); atoms are
    inputs and temporaries that are not products. `signs`, if given, gets ±1 for each."""
    monos: dict[sp.Symbol, dict] = {}
    sign_of: dict[sp.Symbol, int] = {}

    def mono_of(sym, seen=()):
        if sym in monos:
            return monos[sym]
        a = candidates.get(sym)
        if a is None or a.kind != "value" or sym in seen:
            return None
        coeff, rest = a.expr.as_coeff_Mul()
        m = monomial(rest) if coeff in (1, -1) else None
        if m is None:
            return None
        flat: dict = {}
        sign = int(coeff)
        for base, k in m.items():
            sub = mono_of(base, seen + (sym,))
            sign *= sign_of.get(base, 1) ** k if sub else 1
            for b2, k2 in (sub or {base: 1}).items():
                flat[b2] = flat.get(b2, 0) + k * k2
        monos[sym] = flat
        sign_of[sym] = sign
        return flat

    for sym in sorted(candidates, key=sp.default_sort_key):
        mono_of(sym)
    if signs is not None:
        signs.update(sign_of)
    return monos


def _flatten(m: dict, monos: dict) -> dict:
    flat: dict = {}
    for base, k in m.items():
        for b2, k2 in (monos.get(base) or {base: 1}).items():
            flat[b2] = flat.get(b2, 0) + k * k2
    return flat


def _in_atoms(monos: dict, signs: dict) -> dict:
    """{product temporary: ± its monomial}, to write temporaries out in atoms."""
    return {s: signs[s] * sp.Mul(*[b ** k for b, k in m.items()]) for s, m in monos.items()}


def _divisors(monos: dict) -> list:
    """The monomials of `monos` of degree > 1, as (bases, items) for _covers_inline."""
    return [(m.keys(), tuple(m.items())) for m in monos.values() if sum(m.values()) > 1]


def _covers_inline(e, monos: dict, divisors: list | None = None) -> bool:
    """Whether some term of e that is a product of atoms is divisible by a product
    temporary, so that a cover could use one (`divisors`: _divisors(monos), if known)."""
    if divisors is None:
        divisors = _divisors(monos)
    for term in sp.Add.make_args(e):
        m = monomial(term.as_coeff_Mul()[1])
        if m and any(bases <= m.keys() and all(m[b] >= k for b, k in items)
                     for bases, items in divisors):
            return True
    return False


def _expanded_terms(e, monos: dict, to_atoms: dict, divisors: list | None = None,
                    products: set | None = None):
    """The terms of entry e with its product temporaries written out in atoms, or None
    when no product temporary could cover a term (e reads none and no term is divisible
    by one) or the expansion is longer than the cover tries. `divisors` and `products`
    (_divisors(monos), set(monos)) may be passed by a caller that asks for many entries."""
    if e.is_Atom or not (e.free_symbols & (set(monos) if products is None else products)
                         or _covers_inline(e, monos, divisors)):
        return None
    terms = sp.Add.make_args(sp.expand(e.xreplace(to_atoms)))
    return terms if len(terms) <= _COVER_MAX_TERMS else None


def cover_products(candidates: dict, outputs: list, ties: bool = True,
                    exclude: frozenset = frozenset()) -> list:
    """Rewrite output entries as sums of products of existing temporaries where cheaper.

    A temporary whose definition is (recursively) a product of symbols — fx/z, x/z²·fx —
    is a monomial over "atoms" (inputs and non-product temporaries). An entry is expanded
    into such monomials (only if that stays short); each term is then covered by the
    fewest factors — temporaries that divide it, atoms for the rest (an exact search,
    memoised; ties go to the first found in a fixed order, so the result is deterministic).
    The form with fewer ops wins. Temporaries in `exclude` are not offered, and an entry
    that reads one gets it written out first.
    """

    signs: dict = {}
    monos = product_temporaries(candidates, signs)
    # Largest first; a temporary equal to a single atom to the first power is no help.
    # Of temporaries with the same product (tmp0 = fx/z and its negation −tmp0), only one
    # is offered: the positive one, so a sign is never bought where none was needed.
    same: dict = {}
    for s in sorted(monos, key=lambda s: (signs[s] < 0, sp.default_sort_key(s))):
        same.setdefault(frozenset(monos[s].items()), s)
    usable = sorted(((s, monos[s]) for s in same.values()
                     if sum(monos[s].values()) > 1 and s not in exclude),
                    key=lambda sm: (-sum(sm[1].values()), sp.default_sort_key(sm[0])))
    to_atoms = _in_atoms(monos, signs)
    sort_keys: dict = {}          # default_sort_key per atom: best_cover sorts the same ones often

    def atom_key(b):
        k = sort_keys.get(b)
        if k is None:
            k = sort_keys[b] = sp.default_sort_key(b)
        return k

    def signed(coeff, factors):
        """coeff·Π factors, the sign of every signed temporary among them undone."""
        for f in factors:
            coeff *= signs.get(f, 1)
        return coeff * sp.Mul(*factors)

    def best_cover(need: dict, memo: dict, pool: list | None = None) -> tuple:
        """Fewest factors whose product is the monomial `need`: temporaries (of `pool`,
        default: usable) or atoms."""
        key = frozenset((b, k) for b, k in need.items() if k)
        if key in memo:
            return memo[key]
        # Atoms alone: one factor per unit of exponent.
        best = tuple(sorted((b for b, k in key for _ in range(k)), key=atom_key))
        bases = {b for b, k in key}
        # What is left to cover has no other bases: the deeper searches need look only
        # at the temporaries over these (same order, so the same ties).
        fits = [(s, m) for s, m in (usable if pool is None else pool) if m.keys() <= bases]
        for s, m in fits:
            if all(need[b] >= k for b, k in m.items()):
                rest = dict(need)
                for b, k in m.items():
                    rest[b] -= k
                cand = (s,) + best_cover(rest, memo, fits)
                if len(cand) < len(best):
                    best = cand
        memo[key] = best
        return best

    def cover(term, memo):
        coeff, rest = term.as_coeff_Mul()
        need = monomial(rest)
        if need is None:
            return term
        return signed(coeff, best_cover(need, memo))

    # Products that are temporaries themselves (x·z⁻²·fx) are covered too, by strictly
    # smaller ones only (x/z and fx/z), so no temporary can end up defined by itself.
    # usable is sorted by decreasing degree: the temporaries of degree below d are the
    # suffix from the first one of degree < d on (bisected over the negated degrees).
    all_usable = usable
    negated_degrees = [-sum(m.values()) for _, m in all_usable]
    for sym in sorted(candidates, key=sp.default_sort_key):
        a = candidates[sym]
        if a.kind != "value":
            continue
        coeff, rest = a.expr.as_coeff_Mul()
        m = monomial(rest)
        if m is None:
            continue
        flat = _flatten(m, monos)
        for base, k in m.items():        # the atoms' product carries the bases' signs
            coeff *= signs.get(base, 1) ** k
        degree = sum(flat.values())
        usable = all_usable[bisect.bisect_right(negated_degrees, -degree):]
        form = signed(coeff, best_cover(flat, {}))
        # Compared without the sign: one left over costs no more than the product saved,
        # and fold_signs usually moves it into a subtraction at the uses.
        if count_expr(form.as_coeff_Mul()[1]) < count_expr(rest):
            candidates[sym] = Assignment(sym, form)
    usable = all_usable

    written_out = {t: to_atoms[t] for t in exclude if t in to_atoms}
    divisors, products = _divisors(monos), set(monos)
    result = []
    for e in outputs:
        e = sp.sympify(e).xreplace(written_out)
        best = e
        if isinstance(e, sp.Add):
            hoisted = hoist_factors(e)
            if count_expr(hoisted) < count_expr(e):
                best = hoisted
        terms = _expanded_terms(e, monos, to_atoms, divisors, products)
        if terms is not None:
            memo: dict = {}
            covered = sp.Add(*[cover(t, memo) for t in terms])
            for form in (covered, hoist_factors(covered)):
                old, new = count_expr(best), count_expr(form)
                if new < old or (ties and new == old):   # a tie: the next CSE may share it
                    best = form
        result.append(best)
    return result


def name_inline_products(candidates: dict, outputs: list) -> set:
    """Products written inline (fx·x·(1/z) inside the residual) become temporaries when
    the cover can build another entry from them (fx·x/z² = that·(1/z)): a hand writer
    reuses x/z from the residual in the Jacobian. Every inline product that divides some
    other product is offered to a trial cover; those it picks are added to candidates
    (returned, so that one ending up used once can be written back inline)."""
    signs: dict = {}
    monos = product_temporaries(candidates, signs)
    known = {frozenset(m.items()) for m in monos.values()}
    inline: dict = {}
    needs: set = set()          # every product the cover will try to build
    sources = [a.expr for _, a in sorted(candidates.items(), key=lambda kv: sp.default_sort_key(kv[0]))
               if a.kind == "value"] + [sp.sympify(e) for e in outputs]
    to_atoms = _in_atoms(monos, signs)
    for e in sources:
        for node in sp.preorder_traversal(e):
            if not isinstance(node, sp.Mul):
                continue
            rest = node.as_coeff_Mul()[1]
            m = monomial(rest)
            if m is None:
                continue
            flat = _flatten(m, monos)
            key = frozenset(flat.items())
            needs.add(key)
            if sum(flat.values()) >= 2 and key not in known and key not in inline:
                inline[key] = rest
    divisors, products = _divisors(monos), set(monos)
    for e in outputs:
        for t in _expanded_terms(sp.sympify(e), monos, to_atoms, divisors, products) or ():
            m = monomial(t.as_coeff_Mul()[1])
            if m is not None:
                needs.add(frozenset(m.items()))

    need_list = [dict(n) for n in needs]
    containing: dict = {}            # atom → indices of the needs it appears in
    for i, n in enumerate(need_list):
        for b in n:
            containing.setdefault(b, set()).add(i)

    def divides_another(key):
        m = dict(key)
        common = set.intersection(*(containing.get(b, set()) for b in m))
        return any(need_list[i] != m and all(need_list[i][b] >= k for b, k in m.items())
                   for i in common)

    useful = sorted((k for k in inline if divides_another(k)), key=lambda k: sp.default_sort_key(inline[k]))
    if not useful:
        return set()
    fresh = fresh_temporaries(candidates)
    offered = {}
    trial = dict(candidates)
    for key in useful:
        sym = next(fresh)
        offered[sym] = inline[key]
        trial[sym] = Assignment(sym, inline[key])
    covered = cover_products(trial, list(outputs))
    picked = set()
    for e in [a.expr for s, a in trial.items() if s not in offered] + covered:
        picked |= sp.sympify(e).free_symbols & set(offered)
    for sym in sorted(picked, key=sp.default_sort_key):
        candidates[sym] = Assignment(sym, offered[sym])
    return picked


def inline_single_uses(candidates: dict, outputs: list, named: set) -> list:
    """A named inline product that ended up used once shares nothing: write it back."""
    uses = {s: 0 for s in named if s in candidates}
    for e in [a.expr for a in candidates.values()] + [sp.sympify(e) for e in outputs]:
        for s in e.free_symbols & set(uses):
            uses[s] += e.count(s)
    back = {s: candidates[s].expr for s, n in uses.items() if n <= 1}
    if not back:
        return outputs
    while any(e.free_symbols & set(back) for e in back.values()):
        back = {s: e.xreplace(back) for s, e in back.items()}
    for s in back:
        del candidates[s]
    for s, a in list(candidates.items()):
        if a.kind == "value" and a.expr.free_symbols & set(back):
            candidates[s] = Assignment(s, a.expr.xreplace(back))
    return [sp.sympify(e).xreplace(back) for e in outputs]


def use_counts(candidates: dict, outputs: list) -> dict:
    """{symbol: how often the live assignments and the outputs read it}."""
    counts: dict = {}
    exprs = [sp.sympify(e) for e in outputs] + [
        candidates[s].expr for s in sorted(live(candidates, outputs), key=sp.default_sort_key)]
    for e in exprs:
        for s in e.free_symbols:
            counts[s] = counts.get(s, 0) + e.count(s)
    return counts


def retire_single_uses(candidates: dict, outputs: list) -> list:
    """An anonymous product temporary read by a single output entry is given up where
    covering that entry without it costs no more: the cover breaks ties by the largest
    temporary, so it keeps t = (1/f)·r for J = g·t while K = (1/f)·g is written inline;
    without t, J = r·((1/f)·g) and the product it shares with K can be named next
    (name_inline_products). Ties are taken; the caller keeps the result only if the
    kernel ends up cheaper."""
    monos = product_temporaries(candidates)
    outputs = list(outputs)
    tried: set = set()
    while True:
        uses = use_counts(candidates, outputs)
        single = sorted((s for s, n in uses.items() if n == 1 and s in monos and s not in tried
                         and ANONYMOUS_TEMPORARY.match(s.name)), key=sp.default_sort_key)
        if not single:
            return outputs
        for t in single:
            tried.add(t)
            users = [i for i, e in enumerate(outputs) if t in sp.sympify(e).free_symbols]
            if len(users) != 1:
                continue            # read by another temporary: not this pass
            i = users[0]
            trial = dict(candidates)
            recovered = cover_products(trial, [outputs[i]], exclude=frozenset({t}))[0]
            trial_outputs = outputs[:i] + [recovered] + outputs[i + 1:]
            if total_ops(trial, trial_outputs) <= total_ops(candidates, outputs):
                definition = trial.pop(t).expr
                for s, a in list(trial.items()):     # dead ones may still name it
                    if a.kind == "value" and t in a.expr.free_symbols:
                        trial[s] = Assignment(s, a.expr.xreplace({t: definition}))
                candidates.clear()
                candidates.update(trial)
                outputs = trial_outputs
                monos = product_temporaries(candidates)
                break               # uses changed: count again
        else:
            return outputs
