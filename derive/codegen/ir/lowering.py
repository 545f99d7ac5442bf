"""Lowering: a derived kernel → a flat program (assignments by target, output entries).

In order, each step deterministic (SymPy's CSE is, given the same input and version):
1. named aliases (x := y) are substituted away, so equal series arguments look equal;
2. every SeriesFunction application f(arg) is lifted out: arg gets a name _arg<k>, f(arg)
   becomes one "series" assignment _f<k>, which the printers emit as a guarded branch;
3. every Piecewise becomes a "select" assignment _p<k>, kept whole and out of the CSE
   (in C++ a branch not taken is never evaluated: it may divide by zero there);
4. divisions by a named quantity become products with its reciprocal _inv<x>;
5. one CSE over every definition and every output entry (temporaries _t<k>; SymPy's
   "basic" pre-optimisations or none), then aliases among the results are substituted.
The passes (passes.py) then rewrite the program; compiler.build schedules it.
"""

from __future__ import annotations

import functools

import sympy as sp
from sympy.simplify.cse_main import basic_optimizations

from ...kernel import DerivedKernel, SpecError
from ...series import SeriesFunction, series_functions_in
from .model import Assignment


def input_symbols(derived: DerivedKernel) -> dict[sp.Symbol, tuple[str, tuple[int, ...]]]:
    """{input symbol: (input name, index)} for every scalar of every input."""
    table = {}
    for inp in derived.spec.inputs:
        M = derived.symbols[inp.name]
        for i in range(M.rows):
            for j in range(M.cols):
                index = () if len(inp.shape) == 0 else (i,) if len(inp.shape) == 1 else (i, j)
                table[M[i, j]] = (inp.name, index)
    return table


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


def lift_series(named: list, outputs: list) -> tuple[list, list, list]:
    """Series-function applications out of the definitions `named` [(symbol, value)] and
    the output matrices `outputs` [(name, Matrix)]: returns the definitions (argument
    definitions first), the flat output entries, and [(target, function, arg symbol)]."""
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
    return defs, [lift(e) for _, M in outputs for e in M], series_defs


def lift_selects(defs, outputs):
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


def reciprocals(defs, outputs):
    """x⁻ⁿ of a symbol x becomes _invx^n, _invx = 1/x defined once (after x, or first for
    an input): one division instead of several."""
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


@functools.lru_cache(maxsize=None)
def _memoised(pre):
    return functools.lru_cache(maxsize=1 << 16)(pre)


def cse_optimizations(optimizations: str | None):
    """sympy.cse's `optimizations` for ours ("basic" or None): SymPy's "basic" list with
    each pre-optimisation (pure functions of one expression: sub_pre, factor_terms)
    memoised, so an expression the CSE sees again (every strategy's candidate shares the
    residual's definitions; cover_and_share runs the CSE three times) is rewritten once.
    The results are those of "basic" itself."""
    if optimizations != "basic":
        return optimizations
    return [(_memoised(pre), post) for pre, post in basic_optimizations]


def lower(derived: DerivedKernel, optimizations: str | None = "basic") -> tuple[dict, list, list]:
    """The program of a derived kernel: ({target: Assignment}, flat output entries in
    derived.outputs() order, row-major, and the output matrices [(name, Matrix)])."""
    named, outputs = resolve_named_aliases(list(derived.intermediates), derived.outputs())
    defs, flat_outputs, series_defs = lift_series(named, outputs)
    defs, flat_outputs, select_defs = lift_selects(defs, flat_outputs)
    defs, flat_outputs = reciprocals(defs, flat_outputs)

    exprs = [e for _, e in defs] + flat_outputs
    replacements, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_t", real=True),
                                   optimizations=cse_optimizations(optimizations),
                                   order="canonical")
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
    return candidates, substitute_aliases(candidates, reduced[n_defs:]), outputs


def substitute_aliases(candidates: dict, outputs: list) -> list:
    """Value assignments that are a symbol or a number (x = y) are substituted away and
    removed (in place); returns the outputs rewritten."""
    alias = {sym: a.expr for sym, a in candidates.items() if a.kind == "value" and a.expr.is_Atom}

    def resolve(e):
        prev = None
        while prev != e:
            prev, e = e, e.xreplace(alias)
        return e
    for sym in alias:
        del candidates[sym]
    for a in candidates.values():
        a.expr = resolve(a.expr)
    return [resolve(sp.sympify(e)) for e in outputs]
