"""The chain rule of the derivation: how a perturbation of the inputs reaches a Jacobian.

Contract. kernel.derive() computes every Jacobian of a kernel as

    J = d r(x ⊞ δ)/dδ |_{δ=0},

the perturbation δ applied by the Jacobian's retraction (derive/retractions.py, which
*is* the convention: tangent vectors put rotation first, ξ = [ω; v]). This module supplies
the three pieces it is assembled from, each a pure function of its arguments:

* :func:`tangent_map`: ∂(x ⊞ δ)/∂δ at δ = 0, per perturbed input (rows: the input's
  entries, row-major; columns: the tangent's). The "input tangent" T_x.
* forward mode, :func:`forward_tangent`: the tangent (1 × dim) of a scalar expression in
  inputs and intermediates, ∂e/∂x·T_x + Σ_y ∂e/∂y·T_y, given the tangents T_y of the
  intermediates it uses (so a named intermediate is differentiated once);
  reverse mode, :func:`reverse_adjoints` and :func:`pull_back`: the adjoints ∂r_i/∂y from
  the residual back to a cut in the intermediates, then J_i = Σ_y ∂r_i/∂y·T_y.
* the Lie-group rule: a group-valued quantity built with :func:`group_element` from
  inputs by products and inverses keeps the word it was built from; its right-trivialised
  tangent η, E(x ⊞ δ) ≈ E·Exp(η·δ), is :func:`right_tangent`, and e = Log(E) (named by
  kernel.let_log) gets the tangent J_r(e)⁻¹·η from :class:`LogRule` instead of being
  differentiated through Log's closed form (the derivation is in the section comment
  below). :data:`GROUP_RETRACTIONS` says which retractions are a group multiplication.

Symbols: δ entries are ``_delta<k>``; named adjoints ``_de<row>_d<name>`` (appended, with
their values, to the list the caller passes). Nothing here reads or sets the derivation's
context (the ``let`` scope and the Log rules of kernel.py): the caller passes what it needs.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Mapping, Sequence

import sympy as sp

from .lie import truncated_in_scale
from .retractions import Retraction
from .spec import SpecError

if TYPE_CHECKING:
    from .kernel import JacobianSpec


# ======================================================================================
# Tangent maps of the retractions
# ======================================================================================
def tangent_map(retraction: Retraction, values: Sequence[sp.Matrix]) -> list[sp.Matrix]:
    """∂(x ⊞ δ)/∂δ at δ = 0, one (entries of x_k) × dim matrix per perturbed input (new
    mutable matrices: the caller may change them)."""
    return [sp.Matrix(m) for m in _cached_tangent_map(
        retraction, tuple(sp.ImmutableMatrix(v) for v in values))]


@functools.cache
def _cached_tangent_map(retraction: Retraction, values: tuple) -> tuple:
    """tangent_map as immutable matrices, a pure function of its (hashable, immutable)
    arguments: a pose retraction is differentiated through Exp's series coefficients,
    which is slow, and the same (retraction, inputs) recurs across a family's kernels."""
    maps = _tangent_map(retraction, [sp.Matrix(v) for v in values])
    return tuple(sp.ImmutableMatrix(m) for m in maps)


def _tangent_map(retraction: Retraction, values: Sequence[sp.Matrix]) -> list[sp.Matrix]:
    delta = sp.Matrix(retraction.dim, 1, lambda i, _: sp.Symbol(f"_delta{i}", real=True))
    perturbed = retraction.apply(list(values), delta)
    at_zero = {d: 0 for d in delta}
    maps = []
    for x_new in perturbed:
        flat = sp.Matrix(list(x_new))          # row-major entries
        M = flat.jacobian(delta).xreplace(at_zero)
        maps.append(M.applyfunc(lambda e: sp.expand(sp.sympify(e).doit())))
    return maps


# ======================================================================================
# Forward and reverse mode
# ======================================================================================
def forward_tangent(expr_row: sp.Matrix, inputs: Sequence[sp.Symbol], input_tangent: sp.Matrix,
                    inter_tangents: Mapping[sp.Symbol, sp.Matrix]) -> sp.Matrix:
    """Tangent (1 × dim) of a scalar expression: ∂/∂inputs·T + Σ ∂/∂y·T_y (chain rule)."""
    (expr,) = expr_row
    out = sp.Matrix(expr_row).jacobian(list(inputs)) * input_tangent
    for y in sorted(expr.free_symbols & set(inter_tangents), key=sp.default_sort_key):
        out += sp.diff(expr, y) * inter_tangents[y]
    return out


def is_simple(e) -> bool:
    """Cheap enough to repeat inline: a number, a symbol, or a number times a symbol."""
    e = sp.sympify(e)
    if e.is_Atom:
        return True
    coeff, rest = e.as_coeff_Mul()
    return coeff.is_Number and rest.is_Atom


def reverse_adjoints(residual: sp.Matrix, definitions, cut: int,
                     named: list) -> tuple[list[dict], dict]:
    """Per residual row i: {x: ∂r_i/∂x} for the inputs and the intermediates before the
    cut, by one reverse sweep over the definitions [(symbol, value), …] from the cut on.
    Every adjoint that is more than a (scaled) symbol is named (``_de<i>_d<y>``) and
    appended to `named` as (symbol, value), so each is computed once; the second result
    maps the named adjoints that are monomials to their values (_times)."""
    later = dict(definitions[cut:])
    order = [sym for sym, _ in definitions[cut:]]
    monomials: dict = {}
    out = []
    for i, r in enumerate(residual):
        adj: dict[sp.Symbol, sp.Expr] = {}

        def add(expr, weight):
            for z in sorted(sp.sympify(expr).free_symbols, key=sp.default_sort_key):
                d = sp.diff(expr, z)
                if d != 0:
                    adj[z] = adj.get(z, sp.Integer(0)) + _times(weight, d, monomials)

        add(r, sp.Integer(1))
        for sym in reversed(order):
            a = adj.pop(sym, None)
            if a is None or a == 0:
                continue
            add(later[sym], _name_adjoint(named, i, sym, a, monomials))
        out.append({z: _name_adjoint(named, i, z, a, monomials) for z, a in
                    sorted(adj.items(), key=lambda kv: sp.default_sort_key(kv[0])) if a != 0})
    return out, monomials


def _name_adjoint(named: list, row: int, sym: sp.Symbol, a, monomials: dict):
    if is_simple(a):
        return a
    d = sp.Symbol(f"_de{row}_d{sym.name.lstrip('_')}", real=True)
    named.append((d, a))
    if _is_monomial(a):
        monomials[d] = a
    return d


def _is_monomial(e) -> bool:
    """c·Πx^k with symbols x and integer k (e.g. −fx·z⁻¹)."""
    return all(f.is_Number or f.is_Symbol or (f.is_Pow and f.base.is_Symbol and f.exp.is_Integer)
               for f in sp.Mul.make_args(sp.sympify(e)))


def _times(a, t, monomials: dict):
    """a·t, where a named monomial adjoint is written out in the terms of t that cancel
    its denominator (z·(fx/z) = fx: what a hand derivation simplifies, and CSE cannot)."""
    if a not in monomials or _denominator_free(monomials[a]):
        return a * t
    m = monomials[a]
    terms = sp.Add.make_args(sp.expand(t))
    cancels = [_denominator_free(m * u) for u in terms]
    if not any(cancels):
        return a * t
    return sp.Add(*[m * u if c else a * u for u, c in zip(terms, cancels)])


def _denominator_free(e) -> bool:
    return not any(f.is_Pow and f.exp.is_negative for f in sp.Mul.make_args(e))


def pull_back(adj: dict, monomials: dict, flat_inputs, input_tangent: sp.Matrix, inter_tangents,
               dim: int) -> sp.Matrix:
    """One Jacobian row: Σ_x ∂r/∂x·T_x over the perturbed inputs and the forward-mode
    intermediates (T_x a row of the tangent map, T_y an intermediate's tangent)."""
    row = [sp.Integer(0)] * dim
    for k, x in enumerate(flat_inputs):
        if x in adj:
            row = [row[c] + _times(adj[x], input_tangent[k, c], monomials) for c in range(dim)]
    for y, T in inter_tangents.items():
        if y in adj:
            row = [row[c] + _times(adj[y], T[0, c], monomials) for c in range(dim)]
    return sp.Matrix([row])


# ======================================================================================
# Group-valued intermediates and the Lie-group chain rule
# ======================================================================================
# A residual such as Log(z⁻¹·x_i⁻¹·x_j) differentiated through the entries of the
# product and of Log's closed form gives large expressions that are ill-conditioned near
# a rotation of π (Log's coefficients blow up there while their product stays finite).
# Instead, a group-valued quantity is built from group-valued inputs ("letters") by
# products and inverses, and keeps the word it was built from. Its tangent is then the
# right-trivialised one, η with E(δ) ≈ E·Exp(η), written once from two identities:
#
#   (a·b)·Exp(η) :  a·Exp(η_a)·b·Exp(η_b) = a·b·Exp(Ad_{b⁻¹}·η_a + η_b)
#   x⁻¹         :  (x·Exp(η_x))⁻¹ = x⁻¹·Exp(−Ad_x·η_x)
#
# so for E = ℓ_1·…·ℓ_n each occurrence ℓ_k = x^{±1} of a perturbed input contributes
# ±Ad_{w}·η_x, w the reduced word (ℓ_{k+1}…ℓ_n)⁻¹ (times x when ℓ_k = x⁻¹). A group
# retraction gives η_x directly: δ for x ← x·Exp(δ), Ad_{x⁻¹}·δ for x ← Exp(δ)·x; any
# other retraction gets η_x = vee(x⁻¹·dx) by the plain chain rule. And
#
#   Log(E·Exp(η)) = Log(E) + J_r(Log E)⁻¹·η + O(|η|²)
#
# gives the tangent of e = Log(E) without differentiating Log. Jacobians come out as
# J_r⁻¹(e)·Σ ±Ad_w: products of small structured matrices, finite wherever J_r⁻¹ is.

@dataclass(frozen=True)
class Letter:
    """A group-valued input: the tuple of input matrices that make the element."""

    group_name: str
    value: tuple              # of sp.ImmutableMatrix, e.g. (R_i, t_i)


class GroupElement:
    """An element of a Lie group (lie.LieGroup) with the word of letters it is made of."""

    def __init__(self, group, value, word):
        self.group = group
        self.value = tuple(sp.Matrix(v) for v in value)
        self.word = _reduce_word(word)

    def __mul__(self, other: "GroupElement") -> "GroupElement":
        if other.group is not self.group:
            raise SpecError(f"cannot multiply elements of {self.group} and {other.group}")
        return GroupElement(self.group, self.group.compose(self.value, other.value),
                            self.word + other.word)

    def inverse(self) -> "GroupElement":
        return GroupElement(self.group, self.group.inverse(self.value), _invert_word(self.word))


def group_element(group, *value) -> GroupElement:
    """The element made of input matrices (e.g. a pose (R, t)): one letter."""
    letter = Letter(group.name, tuple(sp.ImmutableMatrix(v) for v in value))
    return GroupElement(group, value, ((letter, 1),))


def _invert_word(word):
    return tuple((letter, -s) for letter, s in reversed(word))


def _reduce_word(word):
    out: list = []
    for letter, s in word:
        if out and out[-1][0] == letter and out[-1][1] == -s:
            out.pop()
        else:
            out.append((letter, s))
    return tuple(out)


# Retractions that are a group multiplication: name → (group, side). Declared here once;
# py_tests/test_se3.py checks each against vee(x⁻¹·dx) of the retraction itself.
GROUP_RETRACTIONS = {"se3_left": ("se3", "left"), "se3_right": ("se3", "right")}


@dataclass
class LogRule:
    """e = Log(E): its tangent is J_r⁻¹(e)·η_E (or a truncation, see let_log)."""

    symbols: tuple            # the intermediate symbols of e
    element: GroupElement
    jacobian_order: int | None
    cache: dict = field(default_factory=dict)

    def tangent(self, jac: JacobianSpec, symbols: Mapping[str, sp.Matrix], flat_inputs,
                input_tangent, inter_tangents) -> sp.Matrix:
        if jac.name in self.cache:
            return self.cache[jac.name]
        group = self.element.group
        if "Jinv" not in self.cache:
            e = sp.Matrix(self.symbols)
            if self.jacobian_order is None:
                self.cache["Jinv"] = group.right_jacobian_inverse(e)
            else:
                self.cache["Jinv"] = truncated_in_scale(group.right_jacobian_inverse, e,
                                                        self.jacobian_order)
        eta = right_tangent(self.element, jac, symbols, flat_inputs, input_tangent, inter_tangents)
        T = _matmul(self.cache["Jinv"], eta)
        self.cache[jac.name] = T
        return T


def _matmul(A: sp.Matrix, B: sp.Matrix) -> sp.Matrix:
    """A·B term by term, skipping zeros (SymPy's matrix product is slow on large entries)."""
    return sp.Matrix(A.rows, B.cols, lambda i, j: sp.Add(*[
        A[i, k] * B[k, j] for k in range(A.cols) if A[i, k] != 0 and B[k, j] != 0]))


def _word_adjoint(group, word) -> sp.Matrix:
    if not word:
        return sp.eye(group.dim)
    value = None
    for letter, s in word:
        v = tuple(sp.Matrix(m) for m in letter.value)
        v = v if s > 0 else group.inverse(v)
        value = v if value is None else group.compose(value, v)
    return group.adjoint(value)


def right_tangent(element: GroupElement, jac: JacobianSpec, symbols, flat_inputs,
                  input_tangent, inter_tangents) -> sp.Matrix:
    """η (group dim × tangent dim) with E(x ⊞ δ) ≈ E·Exp(η·δ) (section comment).

    element: E, with its word of letters; jac: the Jacobian (its wrt inputs and their
    retraction); symbols: input name → symbol matrix; flat_inputs, input_tangent: the
    perturbed inputs' entries and their tangent map stacked (as forward_tangent takes
    them); inter_tangents: the tangents of the intermediates a letter may contain.
    """
    group = element.group
    wrt = tuple(sp.ImmutableMatrix(symbols[w]) for w in jac.wrt)
    wrt_symbols = {s for m in wrt for s in m}
    side = GROUP_RETRACTIONS.get(jac.retraction.name)
    eta = sp.zeros(group.dim, jac.retraction.dim)
    word = element.word
    for k, (letter, s) in enumerate(word):
        letter_symbols = {x for m in letter.value for x in m.free_symbols}
        if not letter_symbols & wrt_symbols and not letter_symbols & set(inter_tangents):
            continue                                   # a constant letter
        suffix_inverse = _invert_word(word[k + 1:])
        if letter.value == wrt and side is not None and side[0] == group.name:
            w = suffix_inverse + (((letter, 1),) if s < 0 else ())
            if side[1] == "left":
                w = w + ((letter, -1),)                # η_x = Ad_{x⁻¹}·δ
            eta += s * _word_adjoint(group, _reduce_word(w))
            continue
        # Any other retraction: η_x = vee(x⁻¹·dx), dx by the chain rule, column by column.
        columns = []
        value = tuple(sp.Matrix(m) for m in letter.value)
        d_entries = [[forward_tangent(sp.Matrix([x]), flat_inputs, input_tangent, inter_tangents)
                      for x in m] for m in value]
        for c in range(jac.retraction.dim):
            d_value = tuple(sp.Matrix(m.rows, m.cols, [row[0, c] for row in d])
                            for m, d in zip(value, d_entries))
            columns.append(group.right_tangent(value, d_value))
        eta_x = sp.Matrix.hstack(*columns)
        w = suffix_inverse + (((letter, 1),) if s < 0 else ())
        eta += s * _matmul(_word_adjoint(group, _reduce_word(w)), eta_x)
    return eta


def needed_intermediates(residual: sp.Matrix, definitions, rules) -> set:
    """Intermediates whose tangent the residual's needs: reachable from it, where a rule
    symbol stands for its letters (its own definition is never differentiated)."""
    value_of = dict(definitions)
    needed: set = set()
    stack = [s for s in residual.free_symbols if s in value_of]
    while stack:
        sym = stack.pop()
        if sym in needed:
            continue
        needed.add(sym)
        if sym in rules:
            rule, _ = rules[sym]
            deps = {x for letter, _ in rule.element.word for m in letter.value for x in m.free_symbols}
        else:
            deps = sp.sympify(value_of[sym]).free_symbols
        stack.extend(s for s in deps if s in value_of and s not in needed)
    return needed
