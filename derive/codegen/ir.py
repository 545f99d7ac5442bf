"""Kernel → intermediate form: a flat, ordered list of scalar assignments.

Steps, each deterministic (SymPy's CSE is, given the same input and SymPy version):
1. every SeriesFunction application f(arg) is lifted out: arg gets a name, f(arg)
   becomes one "series" assignment that the printers emit as a guarded branch;
2. CSE over the residual and all Jacobians together (one shared set of temporaries;
   SymPy's "basic" pre-optimisations, which find a − b patterns, or none: several times
   faster on large expressions, and the driver uses it to rank its candidates);
2b. products re-covered by the temporaries CSE made (also by negated ones: −fx/z covers
   fx/z in a sum), common factors hoisted, one more CSE; then products the residual writes
   inline that another entry can be built from are named (x·fx/z for x·fx/z²);
2c. numeric factors pulled out of sums; 2d. temporaries stored with the sign that saves
   negations at their uses (a named one renamed neg_<name>). Each rewrite is kept only
   where it lowers the op count (2b), the printed ops (2c), or the printed ops without
   raising the op count (2d);
3. a topological order, computed from the outputs so values are computed near use;
4. each assignment is tagged with the outputs that need it, so the printers can
   skip work for a Jacobian the caller did not request.
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass, field

import sympy as sp

from ..kernel import DerivedKernel, SpecError
from ..series import SeriesFunction, series_functions_in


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
    blocks: list = field(default_factory=list)   # see build_blocks

    @property
    def spec(self):
        return self.derived.spec


def _input_symbols(derived: DerivedKernel) -> dict[sp.Symbol, tuple[str, tuple[int, ...]]]:
    table = {}
    for inp in derived.spec.inputs:
        M = derived.symbols[inp.name]
        for i in range(M.rows):
            for j in range(M.cols):
                index = () if len(inp.shape) == 0 else (i,) if len(inp.shape) == 1 else (i, j)
                table[M[i, j]] = (inp.name, index)
    return table


def _reciprocals(defs, outputs):
    bases = set()
    for e in [e for _, e in defs] + outputs:
        for p in sp.sympify(e).atoms(sp.Pow):
            if p.exp.is_Integer and p.exp < 0 and p.base.is_Symbol:
                bases.add(p.base)
    if not bases:
        return defs, outputs
    inverse = {b: sp.Symbol(f"_inv{b.name}", real=True) for b in sorted(bases, key=sp.default_sort_key)}

    def rewrite(e):
        e = sp.sympify(e)
        return e.replace(
            lambda x: x.is_Pow and x.exp.is_Integer and x.exp < 0 and x.base in inverse,
            lambda x: inverse[x.base] ** (-x.exp))

    new_defs = []
    for sym, e in defs:
        new_defs.append((sym, rewrite(e)))
        if sym in inverse:
            new_defs.append((inverse[sym], 1 / sym))
    # Reciprocals of inputs (not defined above) go first.
    head = [(inverse[b], 1 / b) for b in sorted(bases, key=sp.default_sort_key)
            if b not in {s for s, _ in defs}]
    return head + new_defs, [rewrite(e) for e in outputs]


def _lift_piecewise(defs, outputs):
    """Every Piecewise becomes a symbol _p<k> defined by it (kind "select")."""
    found = set()
    for e in [e for _, e in defs] + list(outputs):
        found |= sp.sympify(e).atoms(sp.Piecewise)
    if not found:
        return defs, outputs, []
    table = {}
    select_defs = []
    for k, pw in enumerate(sorted(found, key=sp.default_sort_key)):
        if any(arg.has(sp.Piecewise) for arg in pw.args):
            raise SpecError(f"nested branches are not supported: {pw}")
        table[pw] = sp.Symbol(f"_p{k}", real=True)
        select_defs.append((table[pw], pw))
    return ([(s, sp.sympify(e).xreplace(table)) for s, e in defs],
            [sp.sympify(e).xreplace(table) for e in outputs], select_defs)


_COVER_MAX_TERMS = 16        # expanded forms longer than this are not tried (cost, no gain)


def _monomial(e) -> dict | None:
    """{base: exponent} of a product of symbols with coefficient 1, else None."""
    out: dict = {}
    for f in sp.Mul.make_args(e):
        base, exp = f.as_base_exp()
        if not (base.is_Symbol and exp.is_Integer and exp > 0):
            return None
        out[base] = out.get(base, 0) + int(exp)
    return out


def _hoist_factors(e):
    """Greedy common-factor hoisting of a sum: the factor shared by most terms is pulled
    out (a·x + b·x + c → x·(a + b) + c), recursively, like a multivariate Horner scheme.
    Ties go to the first factor in SymPy's sort order (deterministic)."""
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
    inner_sum = _hoist_factors(sp.Add(*[sp.cancel(t / x) for t in inner]))
    return x * inner_sum + _hoist_factors(sp.Add(*rest))


def _product_temporaries(candidates: dict, signs: dict | None = None) -> dict:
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
        m = _monomial(rest) if coeff in (1, -1) else None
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


# The CSE's anonymous temporaries (_t<k>); every other name was given with let().
ANONYMOUS_TEMPORARY = re.compile(r"^_t\d+$")


def _fresh_temporaries(candidates: dict):
    used = [int(s.name[2:]) for s in candidates if ANONYMOUS_TEMPORARY.match(s.name)]
    return sp.numbered_symbols("_t", start=max(used, default=-1) + 1, real=True)


def _in_atoms(monos: dict, signs: dict) -> dict:
    """{product temporary: ± its monomial}, to write temporaries out in atoms."""
    return {s: signs[s] * sp.Mul(*[b ** k for b, k in m.items()]) for s, m in monos.items()}


def _covers_inline(e, monos: dict) -> bool:
    """Whether some term of e that is a product of atoms is divisible by a product
    temporary, so that a cover could use one."""
    for term in sp.Add.make_args(e):
        m = _monomial(term.as_coeff_Mul()[1])
        if m and any(sum(mt.values()) > 1 and all(m.get(b, 0) >= k for b, k in mt.items())
                     for mt in monos.values()):
            return True
    return False


def _expanded_terms(e, monos: dict, to_atoms: dict):
    """The terms of entry e with its product temporaries written out in atoms, or None
    when no product temporary could cover a term (e reads none and no term is divisible
    by one) or the expansion is longer than the cover tries."""
    if e.is_Atom or not (e.free_symbols & set(monos) or _covers_inline(e, monos)):
        return None
    terms = sp.Add.make_args(sp.expand(e.xreplace(to_atoms)))
    return terms if len(terms) <= _COVER_MAX_TERMS else None


def _name_inline_products(candidates: dict, outputs: list) -> set:
    """Products written inline (fx·x·(1/z) inside the residual) become temporaries when
    the cover can build another entry from them (fx·x/z² = that·(1/z)): a hand writer
    reuses x/z from the residual in the Jacobian. Every inline product that divides some
    other product is offered to a trial cover; those it picks are added to candidates
    (returned, so that one ending up used once can be written back inline)."""
    signs: dict = {}
    monos = _product_temporaries(candidates, signs)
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
            m = _monomial(rest)
            if m is None:
                continue
            flat = _flatten(m, monos)
            key = frozenset(flat.items())
            needs.add(key)
            if sum(flat.values()) >= 2 and key not in known and key not in inline:
                inline[key] = rest
    for e in outputs:
        for t in _expanded_terms(sp.sympify(e), monos, to_atoms) or ():
            m = _monomial(t.as_coeff_Mul()[1])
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
    fresh = _fresh_temporaries(candidates)
    offered = {}
    trial = dict(candidates)
    for key in useful:
        sym = next(fresh)
        offered[sym] = inline[key]
        trial[sym] = Assignment(sym, inline[key])
    covered = _cover_products(trial, list(outputs))
    picked = set()
    for e in [a.expr for s, a in trial.items() if s not in offered] + covered:
        picked |= sp.sympify(e).free_symbols & set(offered)
    for sym in sorted(picked, key=sp.default_sort_key):
        candidates[sym] = Assignment(sym, offered[sym])
    return picked


def _inline_single_uses(candidates: dict, outputs: list, named: set) -> list:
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


def _cover_products(candidates: dict, outputs: list, ties: bool = True,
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
    from .opcount import count_expr

    signs: dict = {}
    monos = _product_temporaries(candidates, signs)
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

    def signed(coeff, factors):
        """coeff·Π factors, the sign of every signed temporary among them undone."""
        for f in factors:
            coeff *= signs.get(f, 1)
        return coeff * sp.Mul(*factors)

    def best_cover(need: dict, memo: dict) -> tuple:
        """Fewest factors whose product is the monomial `need`: temporaries or atoms."""
        key = frozenset((b, k) for b, k in need.items() if k)
        if key in memo:
            return memo[key]
        # Atoms alone: one factor per unit of exponent.
        best = tuple(sorted((b for b, k in key for _ in range(k)), key=sp.default_sort_key))
        for s, m in usable:
            if all(need.get(b, 0) >= k for b, k in m.items()):
                rest = dict(need)
                for b, k in m.items():
                    rest[b] -= k
                cand = (s,) + best_cover(rest, memo)
                if len(cand) < len(best):
                    best = cand
        memo[key] = best
        return best

    def cover(term, memo):
        coeff, rest = term.as_coeff_Mul()
        need = _monomial(rest)
        if need is None:
            return term
        return signed(coeff, best_cover(need, memo))

    # Products that are temporaries themselves (x·z⁻²·fx) are covered too, by strictly
    # smaller ones only (x/z and fx/z), so no temporary can end up defined by itself.
    all_usable = usable
    for sym in sorted(candidates, key=sp.default_sort_key):
        a = candidates[sym]
        if a.kind != "value":
            continue
        coeff, rest = a.expr.as_coeff_Mul()
        m = _monomial(rest)
        if m is None:
            continue
        flat = _flatten(m, monos)
        for base, k in m.items():        # the atoms' product carries the bases' signs
            coeff *= signs.get(base, 1) ** k
        degree = sum(flat.values())
        usable = [(t, mt) for t, mt in all_usable if sum(mt.values()) < degree]
        form = signed(coeff, best_cover(flat, {}))
        # Compared without the sign: one left over costs no more than the product saved,
        # and _fold_signs usually moves it into a subtraction at the uses.
        if count_expr(form.as_coeff_Mul()[1]) < count_expr(rest):
            candidates[sym] = Assignment(sym, form)
    usable = all_usable

    written_out = {t: to_atoms[t] for t in exclude if t in to_atoms}
    result = []
    for e in outputs:
        e = sp.sympify(e).xreplace(written_out)
        best = e
        if isinstance(e, sp.Add):
            hoisted = _hoist_factors(e)
            if count_expr(hoisted) < count_expr(e):
                best = hoisted
        terms = _expanded_terms(e, monos, to_atoms)
        if terms is not None:
            memo: dict = {}
            covered = sp.Add(*[cover(t, memo) for t in terms])
            for form in (covered, _hoist_factors(covered)):
                old, new = count_expr(best), count_expr(form)
                if new < old or (ties and new == old):   # a tie: the next CSE may share it
                    best = form
        result.append(best)
    return result


def _live(candidates: dict, outputs: list) -> set:
    """The temporaries the outputs reach (dead ones are never printed)."""
    live, stack = set(), [s for e in outputs for s in sp.sympify(e).free_symbols]
    while stack:
        s = stack.pop()
        if s in candidates and s not in live:
            live.add(s)
            a = candidates[s]
            stack.extend(a.expr.free_symbols if a.kind != "series" else {a.expr})
    return live


def _total_ops(candidates: dict, outputs: list) -> int:
    """Ops of the outputs and of the temporaries they reach."""
    from .opcount import count_assignment, count_expr
    return (sum(count_assignment(candidates[s]) for s in _live(candidates, outputs))
            + sum(count_expr(e) for e in outputs))


def _recover_and_share(candidates: dict, outputs: list, rounds: int = 3, optimizations="basic",
                       polish: bool = True) -> list:
    """Cover products with temporaries, share what that exposes by one more CSE, repeat
    (new temporaries can cover more); keep the result only if the kernel got cheaper."""
    from .opcount import count_expr
    trial, current = dict(candidates), list(outputs)
    hoisted_temporaries = []
    for sym in sorted(trial, key=sp.default_sort_key):   # sums inside temporaries, too
        a = trial[sym]
        if a.kind == "value" and isinstance(a.expr, sp.Add):
            hoisted = _hoist_factors(a.expr)
            if count_expr(hoisted) < count_expr(a.expr):
                trial[sym] = Assignment(sym, hoisted)
                hoisted_temporaries.append(sym)
    for _ in range(rounds):
        covered = _cover_products(trial, current)
        fresh = _fresh_temporaries(trial)
        # Hoisting exposes sums shared between temporaries (x·(a − b) and y·(a − b)):
        # the CSE sees the hoisted temporaries beside the outputs.
        hoisted_exprs = [trial[s].expr for s in hoisted_temporaries]
        replacements, shared = sp.cse(covered + hoisted_exprs, symbols=fresh,
                                      optimizations=optimizations, order="canonical")
        shared, rewritten = shared[:len(covered)], shared[len(covered):]
        if not replacements and covered == current:
            break
        for sym, e in replacements:
            trial[sym] = Assignment(sym, e)
        for sym, e in zip(hoisted_temporaries, rewritten):
            trial[sym] = Assignment(sym, sp.sympify(e))
        current = [sp.sympify(e) for e in shared]
    current = _cover_products(trial, current, ties=False)
    if _total_ops(trial, current) < _total_ops(candidates, outputs):
        candidates.clear()
        candidates.update(trial)
        outputs = current
    return _reuse_inline_products(candidates, outputs) if polish else outputs


def _uses(candidates: dict, outputs: list) -> dict:
    """{symbol: how often the live assignments and the outputs read it}."""
    counts: dict = {}
    exprs = [sp.sympify(e) for e in outputs] + [
        candidates[s].expr for s in sorted(_live(candidates, outputs), key=sp.default_sort_key)]
    for e in exprs:
        for s in e.free_symbols:
            counts[s] = counts.get(s, 0) + e.count(s)
    return counts


def _retire_single_uses(candidates: dict, outputs: list) -> list:
    """An anonymous product temporary read by a single output entry is given up where
    covering that entry without it costs no more: the cover breaks ties by the largest
    temporary, so it keeps t = (1/f)·r for J = g·t while K = (1/f)·g is written inline;
    without t, J = r·((1/f)·g) and the product it shares with K can be named next
    (_name_inline_products). Ties are taken; the caller keeps the result only if the
    kernel ends up cheaper."""
    monos = _product_temporaries(candidates)
    outputs = list(outputs)
    tried: set = set()
    while True:
        uses = _uses(candidates, outputs)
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
            recovered = _cover_products(trial, [outputs[i]], exclude=frozenset({t}))[0]
            trial_outputs = outputs[:i] + [recovered] + outputs[i + 1:]
            if _total_ops(trial, trial_outputs) <= _total_ops(candidates, outputs):
                definition = trial.pop(t).expr
                for s, a in list(trial.items()):     # dead ones may still name it
                    if a.kind == "value" and t in a.expr.free_symbols:
                        trial[s] = Assignment(s, a.expr.xreplace({t: definition}))
                candidates.clear()
                candidates.update(trial)
                outputs = trial_outputs
                monos = _product_temporaries(candidates)
                break               # uses changed: count again
        else:
            return outputs


def _reuse_inline_products(candidates: dict, outputs: list) -> list:
    """Give up the product temporaries that only one entry needs where a cover of that
    entry without them is as cheap (_retire_single_uses), name the inline products
    another entry can be built from (_name_inline_products) and cover again; kept only
    if the kernel got cheaper. A separate last step, so it can only improve on what the
    CSE rounds found."""
    trial = dict(candidates)
    retired = _retire_single_uses(trial, outputs)
    named = _name_inline_products(trial, retired)
    covered = _cover_products(trial, retired, ties=False) if named else retired
    covered = _inline_single_uses(trial, covered, named)
    if _total_ops(trial, covered) < _total_ops(candidates, outputs):
        candidates.clear()
        candidates.update(trial)
        return covered
    return outputs


def _common_number(e):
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


def _factor_numbers(candidates: dict, outputs: list) -> list:
    """Every sum (at any depth) with a common numeric factor g becomes g·s, s a new
    temporary, where that prints with fewer ops."""
    from .opcount import count_printed
    fresh = _fresh_temporaries(candidates)
    made: dict = {}

    def visit(e):
        if e.is_Atom or isinstance(e, sp.Piecewise):
            return e
        args = [visit(a) for a in e.args]
        if any(a is not b for a, b in zip(args, e.args)):
            e = e.func(*args)
        if e.is_Add:
            g = _common_number(e)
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




def _fold_signs(candidates: dict, outputs: list) -> list:
    """A temporary is stored with the opposite sign where that removes negations: SymPy
    keeps its own canonical order (cx − u, −(1/fx)·(cx − u)), a hand writer picks the sign
    that makes every use a plain product or subtraction. t := −t is tried for each value
    temporary in a fixed order and kept when the printed ops of its definition and of its
    uses go down (a − t·b and −t·b both count as they print), and the reported op count
    does not go up. A named value flipped this way is renamed neg_<name>, so that the
    generated code still says what it holds."""
    from .opcount import count_expr, count_printed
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


def resolve_named_aliases(named: list, outputs: list) -> tuple[list, list]:
    """Named intermediates that are another symbol or a number (x := y, as a value output
    names the quantity it returns) are substituted away in every definition and output.

    Runs before series functions are lifted: f(x²) and f(y²) are then one application,
    computed once. `named` is [(symbol, value)], `outputs` [(name, Matrix)]; returns both
    without the aliases."""
    alias = {s: sp.sympify(e) for s, e in named if sp.sympify(e).is_Atom}
    if not alias:
        return named, outputs
    while any(e.free_symbols & alias.keys() for e in alias.values()):
        alias = {s: e.xreplace(alias) for s, e in alias.items()}
    kept = [(s, sp.sympify(e).xreplace(alias)) for s, e in named if s not in alias]
    return kept, [(name, M.xreplace(alias)) for name, M in outputs]


def build(derived: DerivedKernel, optimizations: str | None = "basic",
          polish: bool | None = None) -> KernelIR:
    """The intermediate form of a derived kernel. `polish` (default: with optimizations)
    runs the last passes, inline-product reuse and sign folding; the driver's fast
    ranking builds skip them and it polishes the one it keeps."""
    if polish is None:
        polish = optimizations is not None
    spec = derived.spec
    outputs = derived.outputs()
    named, outputs = resolve_named_aliases(list(derived.intermediates), outputs)

    # 1. Lift series-function applications into their own assignments.
    everything = [e for _, e in named] + [e for _, M in outputs for e in M]
    applications = series_functions_in(everything)
    lifted: dict[sp.Expr, sp.Symbol] = {}
    series_defs: list[tuple[sp.Symbol, type[SeriesFunction], sp.Symbol]] = []
    arg_defs: list[tuple[sp.Symbol, sp.Expr]] = []
    arg_names: dict[sp.Expr, sp.Symbol] = {}
    for k, app in enumerate(applications):
        (arg,) = app.args
        if arg not in arg_names:
            arg_names[arg] = sp.Symbol(f"_arg{len(arg_names)}", real=True)
            arg_defs.append((arg_names[arg], arg))
        sym = sp.Symbol(f"_f{k}", real=True)
        lifted[app] = sym
        series_defs.append((sym, type(app), arg_names[arg]))

    def lift(e):
        return sp.sympify(e).xreplace(lifted) if lifted else sp.sympify(e)

    defs = [(s, lift(e)) for s, e in arg_defs + named]
    flat_outputs = [lift(e) for _, M in outputs for e in M]

    # 1b. Lift branches (Piecewise, e.g. Log near a rotation of π) into "select"
    # assignments, kept whole and out of CSE: in C++ a branch not taken is never
    # evaluated (it may divide by zero there); NumPy evaluates both under np.errstate.
    defs, flat_outputs, select_defs = _lift_piecewise(defs, flat_outputs)

    # Divisions by a named quantity become products with its reciprocal, computed once
    # (1/Z' then 1/Z'² = (1/Z')·(1/Z'): one division instead of several).
    defs, flat_outputs = _reciprocals(defs, flat_outputs)

    # 2. One CSE over every definition and every output entry.
    exprs = [e for _, e in defs] + flat_outputs
    replacements, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_t", real=True),
                                   optimizations=optimizations, order="canonical")
    n_defs = len(defs)
    candidates: dict[sp.Symbol, Assignment] = {}
    for sym, e in replacements:
        candidates[sym] = Assignment(sym, e)
    for (sym, _), e in zip(defs, reduced[:n_defs]):
        candidates[sym] = Assignment(sym, e)
    for sym, fn, arg in series_defs:
        candidates[sym] = Assignment(sym, arg, kind="series", function=fn)
    for sym, piecewise in select_defs:
        candidates[sym] = Assignment(sym, piecewise, kind="select")
    reduced_outputs = reduced[n_defs:]

    # Aliases (x = y or x = constant) are substituted away: they cost nothing but noise.
    alias = {}
    for sym, a in list(candidates.items()):
        if a.kind == "value" and a.expr.is_Atom:
            alias[sym] = a.expr
    def resolve(e):
        prev = None
        while prev != e:
            prev, e = e, e.xreplace(alias)
        return e
    for sym in alias:
        del candidates[sym]
    for a in candidates.values():
        a.expr = resolve(a.expr)
    reduced_outputs = [resolve(sp.sympify(e)) for e in reduced_outputs]

    # 2b. Re-cover products with the temporaries CSE made (e.g. R20·x·(1/z)·(fx/z) is the
    # existing fx·x/z²): each output entry is tried expanded, every product covered by the
    # largest temporaries that divide it; the cheaper form is kept.
    # Then one more CSE over the output entries shares the products that covering exposed
    # (fx·y/z² in three J_point entries); kept only if the whole kernel gets cheaper.
    reduced_outputs = _recover_and_share(candidates, reduced_outputs, optimizations=optimizations,
                                         polish=polish)

    # 2c. A sum whose terms share a numeric factor is computed once and scaled
    # (2·a·b + 2·c → 2·(a·b + c)): SymPy distributes numbers over sums, a hand writer doesn't.
    reduced_outputs = _factor_numbers(candidates, reduced_outputs)

    # 2d. Signs: store a temporary negated where that saves negations at its uses.
    if polish:
        reduced_outputs = _fold_signs(candidates, reduced_outputs)

    # Rebuild output matrices.
    out_list: list[Output] = []
    pos = 0
    jac_specs = {j.name: j for j in spec.jacobians}
    for name, M in outputs:
        entries = [[reduced_outputs[pos + i * M.cols + j] for j in range(M.cols)] for i in range(M.rows)]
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

    # 3. Topological order from the outputs, 4. which outputs need each assignment.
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

    for out in out_list:
        for row in out.entries:
            for e in row:
                for s in sorted(sp.sympify(e).free_symbols, key=sp.default_sort_key):
                    if s in candidates:
                        visit(s, out.name)

    order = merge_selects(order)
    ir = KernelIR(derived=derived, inputs=_input_symbols(derived), assignments=order, outputs=out_list)
    from .opcount import count_kernel
    ir.op_count = count_kernel(ir)
    ir.blocks = build_blocks(ir)
    return ir


def _dependencies(a: Assignment, known) -> set:
    return {s for s in sp.sympify(a.expr).free_symbols if s in known}


def _has_cycle(units: dict, deps: dict) -> bool:
    """Whether the graph of units (unit → its members) with edges from each member's
    dependencies has a cycle other than a unit's own members."""
    unit_of = {m: u for u, members in units.items() for m in members}
    edges = {u: {unit_of[d] for m in members for d in deps[m]} - {u} for u, members in units.items()}
    state: dict = {}
    for start in units:
        if start in state:
            continue
        stack = [(start, iter(sorted(edges[start], key=sp.default_sort_key)))]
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
                stack.append((nxt, iter(sorted(edges[nxt], key=sp.default_sort_key))))
    return False


def merge_selects(order: list[Assignment]) -> list[Assignment]:
    """Selects on the same conditions, needed by the same outputs, become one branch.

    Each such select gets `group` = the targets of its branch (leader first, in program
    order); the printers test the conditions once and assign every member inside one
    if/else chain. A select joins a group only if no member then depends on another through
    the rest of the program (the group must be one node of an acyclic graph). Returns the
    assignments in a topological order with each group's members contiguous, otherwise as
    close to `order` as it allows (program order is kept where nothing is merged)."""
    known = {a.target for a in order}
    deps = {a.target: _dependencies(a, known) for a in order}
    units: dict = {a.target: [a.target] for a in order}
    buckets: dict = {}
    for a in order:
        if a.kind == "select":
            key = (tuple(c for _, c in a.expr.args), a.needed_by)
            buckets.setdefault(key, []).append(a.target)
    merged = False
    for members in buckets.values():
        groups: list = []
        for m in members:
            for g in groups:
                trial = {u: ms for u, ms in units.items() if u != m}
                trial[g] = units[g] + [m]
                if not _has_cycle(trial, deps):
                    units = trial
                    merged = True
                    break
            else:
                groups.append(m)
    if not merged:
        return order
    position = {a.target: k for k, a in enumerate(order)}
    by_target = {a.target: a for a in order}
    unit_of = {m: u for u, ms in units.items() for m in ms}
    # Kahn's algorithm over the units, the earliest (by `order`) ready unit first.
    import heapq
    waiting = {u: {unit_of[d] for m in ms for d in deps[m]} - {u} for u, ms in units.items()}
    users: dict = {}
    for u, ds in waiting.items():
        for d in ds:
            users.setdefault(d, set()).add(u)
    ready = [(min(position[m] for m in ms), u.name, u) for u, ms in units.items() if not waiting[u]]
    heapq.heapify(ready)
    result: list[Assignment] = []
    while ready:
        _, _, u = heapq.heappop(ready)
        members = sorted(units[u], key=position.get)
        group = tuple(members) if len(members) > 1 else ()
        for m in members:
            by_target[m].group = group
            result.append(by_target[m])
        for v in sorted(users.get(u, ()), key=sp.default_sort_key):
            waiting[v].discard(u)
            if not waiting[v]:
                heapq.heappush(ready, (min(position[m] for m in units[v]), v.name, v))
    assert len(result) == len(order)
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
