"""Kernel definitions and the generic Jacobian derivation.

An error family declares a :class:`KernelSpec`: typed inputs, a residual written in
terms of them, and the Jacobians to provide, each with the inputs it is taken with
respect to and the retraction that says how a perturbation is applied. Every
Jacobian is then *derived*, never typed in:

    J = d r(x ⊞ δ) / dδ |_{δ=0} = Σ_k ∂r/∂x_k · ∂(x ⊞ δ)_k/∂δ |_{δ=0}

The chain-rule form keeps the expressions as small as r itself; both factors are
computed by SymPy from the residual and the retraction.

A residual may name intermediate quantities with :func:`let` (X' = R·X + t, say).
Inside a derivation they become symbols, differentiated by the chain rule, so the
Jacobians come out in terms of X' the way a hand derivation writes them and the code
generator computes X' once. Outside a derivation ``let`` returns its value unchanged.
"""

from __future__ import annotations

import contextvars
import functools
import re
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import sympy as sp

from .retractions import Retraction

KINDS = ("vector", "rotation", "intrinsics", "scalar", "quaternion", "matrix")
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


class SpecError(ValueError):
    """A kernel or formula definition is malformed (reported as one clear line)."""


@dataclass(frozen=True)
class Input:
    name: str
    kind: str                 # one of KINDS; "quaternion": [w, x, y, z], Eigen::Quaternion in C++;
                              # "matrix": any rows×cols matrix (a Jacobian block, a weight)
    shape: tuple[int, ...]    # (n,) for vectors, (3, 3) for rotations, (4,) for quaternions
    doc: str

    def symbols(self) -> sp.Matrix:
        if len(self.shape) == 0:          # a scalar: one symbol named like the input
            return sp.Matrix([[sp.Symbol(self.name, real=True)]])
        if len(self.shape) == 1:
            return sp.Matrix(self.shape[0], 1, lambda i, _: sp.Symbol(f"{self.name}{i}", real=True))
        rows, cols = self.shape
        # From 10 rows or columns on, "W110" could be (1, 10) or (11, 0): separate them.
        sep = "_" if max(rows, cols) > 10 else ""
        return sp.Matrix(rows, cols, lambda i, j: sp.Symbol(f"{self.name}{i}{sep}{j}", real=True))


# The roles of a kernel's outputs in kernels.json: its main output is a "residual" or a
# "value" (KernelSpec.main_role), further outputs computed alongside are "value"s, and
# the derivatives of the main output are "jacobian"s.
MAIN_ROLES = ("residual", "value")
OUTPUT_ROLES = ("residual", "value", "jacobian")


@dataclass(frozen=True)
class JacobianSpec:
    name: str                 # e.g. "J_pose"
    wrt: tuple[str, ...]      # the inputs perturbed together, in tangent order
    retraction: Retraction
    doc: str


@dataclass(frozen=True)
class KernelSpec:
    name: str                 # CamelCase C++ name; Python uses snake_case of it
    family: str               # module name under derive/errors/
    summary: str              # one line: what it computes
    conventions: str          # perturbations, signs, orderings, in a few sentences
    section: str              # notes section, e.g. "3.1"
    equations: tuple[str, ...]
    inputs: tuple[Input, ...]
    residual: Callable[..., sp.Matrix]   # residual(**{input name: symbol matrix})
    residual_name: str        # a residual function may also return {name: Matrix, …}: the
                              # first entry (named residual_name) is the residual, the
                              # others extra values computed alongside (no Jacobians)
    jacobians: tuple[JacobianSpec, ...]
    preconditions: str = ""
    output_docs: tuple[tuple[str, str], ...] = ()   # (output name, what it is) for docs;
                                                   # default: "the residual" / "computed alongside"
    snake_name: str = ""      # Python name; default: snake_case of name
    output_kinds: tuple[tuple[str, str], ...] = ()  # (value output, "quaternion"): a 4-vector
                              # [w, x, y, z] returned as Eigen::Quaternion in C++ (Python: (…, 4))
    tangents: str = "cheapest"  # derivation strategy (derive()'s named_tangents): "named",
                              # "plain", or "cheapest" (the generator tries both); a family
                              # whose kernels are slow to derive fixes the one it measured
    main_role: str = "residual"  # what the main output (residual_name) is: "residual", an
                              # error term, zero when the measurement is met; or "value", the
                              # result of a map (Exp, Log, a warp, a transform, a step).
                              # kernels.json's output "role" (docs/conventions.md)

    def __post_init__(self):
        if self.main_role not in MAIN_ROLES:
            raise SpecError(f"kernel {self.name}: main_role must be one of {', '.join(MAIN_ROLES)}, "
                            f"got {self.main_role!r}")

    @property
    def python_name(self) -> str:
        return self.snake_name or camel_to_snake(self.name)

    def input(self, name: str) -> Input:
        for inp in self.inputs:
            if inp.name == name:
                return inp
        raise SpecError(f"kernel {self.name}: no input named {name!r}")


def camel_to_snake(name: str) -> str:
    s = re.sub(r"(?<=[a-z0-9])([A-Z])", r"_\1", name)
    return s.lower()


class _Scope:
    def __init__(self) -> None:
        self.definitions: list[tuple[sp.Symbol, sp.Expr]] = []
        self.names: set[str] = set()
        self.group_starts: list[int] = []   # index of each let()'s first definition


_SCOPE: contextvars.ContextVar[_Scope | None] = contextvars.ContextVar("slamjac_scope", default=None)


def let(name: str, value) -> sp.Matrix:
    """Name an intermediate quantity of a residual (see module doc)."""
    value = sp.Matrix(value)
    scope = _SCOPE.get()
    if scope is None:
        return value
    if name in scope.names:
        raise SpecError(f"intermediate {name!r} is defined twice")
    scope.names.add(name)
    scope.group_starts.append(len(scope.definitions))
    rows, cols = value.shape
    out = sp.zeros(rows, cols)
    for i in range(rows):
        for j in range(cols):
            suffix = f"{i}" if cols == 1 else f"{i}{j}"
            sym = sp.Symbol(f"_{name}{suffix}", real=True)
            scope.definitions.append((sym, sp.sympify(value[i, j])))
            out[i, j] = sym
    return out


def adopt(definitions) -> bool:
    """Add already-named intermediates [(symbol, value), …] — e.g. those of a derive()
    run inside a residual function — to the current derivation, in order. Returns False
    outside a derivation (the caller then substitutes them itself)."""
    scope = _SCOPE.get()
    if scope is None:
        return False
    known = {s for s, _ in scope.definitions}
    scope.group_starts.append(len(scope.definitions))
    for sym, value in definitions:
        if sym in known:
            raise SpecError(f"intermediate {sym.name!r} is defined twice")
        known.add(sym)
        scope.definitions.append((sym, sp.sympify(value)))
    return True


@dataclass
class DerivedKernel:
    spec: KernelSpec
    symbols: dict[str, sp.Matrix]            # input name → symbol matrix
    residual: sp.Matrix                      # (m, 1), may contain intermediate symbols
    jacobians: dict[str, sp.Matrix] = field(default_factory=dict)   # name → (m, n)
    values: dict[str, sp.Matrix] = field(default_factory=dict)      # extra values, any shape
    intermediates: list[tuple[sp.Symbol, sp.Expr]] = field(default_factory=list)
    group_starts: tuple[int, ...] = ()       # where each named quantity's definitions start
    has_group_rules: bool = False            # a let_log tangent (forward-only) is used

    def expand_intermediates(self, expr):
        """Substitute every intermediate by its definition (for numeric evaluation)."""
        for sym, value in reversed(self.intermediates):
            expr = expr.xreplace({sym: value})
        return expr

    def output_expressions(self) -> dict[str, sp.Matrix]:
        """Residual and Jacobians in terms of the inputs only."""
        return {name: self.expand_intermediates(M) for name, M in self.outputs()}

    def outputs(self) -> list[tuple[str, sp.Matrix]]:
        return ([(self.spec.residual_name, self.residual)] + list(self.values.items())
                + list(self.jacobians.items()))


def _validate(spec: KernelSpec) -> None:
    if not _NAME.match(spec.name):
        raise SpecError(f"kernel name {spec.name!r} is not an identifier")
    if spec.tangents not in ("cheapest", "named", "plain"):
        raise SpecError(f"kernel {spec.name}: tangents must be 'cheapest', 'named' or 'plain', "
                        f"got {spec.tangents!r}")
    seen = set()
    for inp in spec.inputs:
        if not _NAME.match(inp.name) or inp.name in seen:
            raise SpecError(f"kernel {spec.name}: input name {inp.name!r} is invalid or repeated")
        if inp.kind not in KINDS:
            raise SpecError(f"kernel {spec.name}: input {inp.name} has unknown kind {inp.kind!r}")
        seen.add(inp.name)
    for out, kind in spec.output_kinds:
        if kind != "quaternion":
            raise SpecError(f"kernel {spec.name}: output {out} has unknown kind {kind!r}")
    for jac in spec.jacobians:
        if len(jac.wrt) != jac.retraction.arity:
            raise SpecError(
                f"kernel {spec.name}: {jac.name} perturbs {len(jac.wrt)} inputs but retraction "
                f"{jac.retraction.name} acts on {jac.retraction.arity}")
        for w in jac.wrt:
            spec.input(w)


_TANGENT_MAPS: dict = {}


def tangent_map(retraction: Retraction, values: Sequence[sp.Matrix]) -> list[sp.Matrix]:
    """∂(x ⊞ δ)/∂δ at δ = 0, one (entries of x_k) × dim matrix per perturbed input."""
    # Cached: a pose retraction is differentiated through Exp's series coefficients,
    # which is slow, and the same (retraction, inputs) recurs across a family's kernels.
    key = (retraction, tuple(sp.ImmutableMatrix(v) for v in values))
    if key not in _TANGENT_MAPS:
        _TANGENT_MAPS[key] = _tangent_map(retraction, values)
    return [sp.Matrix(m) for m in _TANGENT_MAPS[key]]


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


class SampledFunction(sp.Function):
    """A function known only by its value and gradient at the current argument.

    An image sampled by the caller is the example: the kernel receives I(p) and ∇I(p)
    as inputs, and the residual is written as I(p) for the warped pixel p. SymPy then
    differentiates it by the chain rule with ∂I/∂p = ∇I, and after the derivation every
    application is replaced by the value input. Made by :func:`sampled_function`.
    """

    value: sp.Symbol
    gradient: tuple[sp.Symbol, ...]

    def fdiff(self, argindex=1):
        return self.gradient[argindex - 1]


def sampled_function(name: str, value, gradient) -> type[SampledFunction]:
    """f(x_1…x_n) with f = value and ∂f/∂x_k = gradient[k] at the point of evaluation."""
    grad = tuple(sp.sympify(g) for g in gradient)
    return type(name, (SampledFunction,), {"value": sp.sympify(value), "gradient": grad,
                                           "nargs": len(grad)})


def _evaluate_samples(expr):
    return expr.replace(lambda e: isinstance(e, SampledFunction), lambda e: type(e).value)


def evaluate_residual(spec: KernelSpec, symbols: Mapping[str, sp.Matrix]):
    """Run the residual function, collecting its ``let`` intermediates."""
    scope = _Scope()
    token = _SCOPE.set(scope)
    try:
        result = spec.residual(**symbols)
    finally:
        _SCOPE.reset(token)
    values: dict[str, sp.Matrix] = {}
    if isinstance(result, dict):
        names = list(result)
        if not names or names[0] != spec.residual_name:
            raise SpecError(f"kernel {spec.name}: the first value returned must be "
                            f"{spec.residual_name!r}, got {names[:1]}")
        values = {k: sp.Matrix(v) for k, v in result.items()}
        residual = values.pop(spec.residual_name)
    else:
        residual = sp.Matrix(result)
    return residual, scope.definitions, values, tuple(scope.group_starts)


def _tangent(expr_row: sp.Matrix, inputs: Sequence[sp.Symbol], input_tangent: sp.Matrix,
             inter_tangents: Mapping[sp.Symbol, sp.Matrix]) -> sp.Matrix:
    """Tangent (1 × dim) of a scalar expression: ∂/∂inputs·T + Σ ∂/∂y·T_y (chain rule)."""
    (expr,) = expr_row
    out = sp.Matrix(expr_row).jacobian(list(inputs)) * input_tangent
    for y in sorted(expr.free_symbols & set(inter_tangents), key=sp.default_sort_key):
        out += sp.diff(expr, y) * inter_tangents[y]
    return out


def _is_simple(e) -> bool:
    """Cheap enough to repeat inline: a number, a symbol, or a number times a symbol."""
    e = sp.sympify(e)
    if e.is_Atom:
        return True
    coeff, rest = e.as_coeff_Mul()
    return coeff.is_Number and rest.is_Atom


@functools.cache      # the code generator and the audit ask for the same kernels
def derive(spec: KernelSpec, named_tangents: bool = False,
           reverse_from: int | None = None) -> DerivedKernel:
    """Residual and every Jacobian of `spec` (cached: treat the result as read-only).

    named_tangents: also name each intermediate's tangent entries (forward-mode
    differentiation: dy = ∂y/∂x·dx + Σ ∂y/∂z·dz with every dz a symbol). Long chains of
    intermediates (a line through a pose, a projection, a normalisation) then stay
    products of small matrices instead of expanding; short ones fold better without.

    reverse_from: differentiate the intermediates from this index of the definitions on
    (and the residual) in reverse mode instead: the adjoints ∂r_i/∂y are named, from the
    residual back to the cut, and J_i = Σ_y ∂r_i/∂y·T_y over the intermediates y before
    the cut (forward tangents T_y) and the inputs. A residual with few rows and a long
    chain (a photometric error: 1 row through X', π and the image) then costs what a
    hand-written pull-back costs: the gradient row once, then one product per column.

    The code generator tries the strategies and keeps the cheapest; the values are
    identical (py_tests/test_derivation_strategies.py).
    """
    _validate(spec)
    symbols = {inp.name: inp.symbols() for inp in spec.inputs}
    rules: dict = {}                      # Lie-group tangent rules (let_log)
    token = _RULES.set(rules)
    try:
        residual, definitions, values, group_starts = evaluate_residual(spec, symbols)
    finally:
        _RULES.reset(token)
    if residual.shape[1] != 1 and spec.jacobians:
        raise SpecError(f"kernel {spec.name}: a residual with Jacobians must be a column vector, "
                        f"got {residual.shape}")
    derived = DerivedKernel(spec=spec, symbols=symbols, residual=residual, intermediates=definitions,
                            values=values, group_starts=group_starts, has_group_rules=bool(rules))
    cut = len(definitions) if reverse_from is None else reverse_from
    if not 0 <= cut <= len(definitions):
        raise SpecError(f"kernel {spec.name}: reverse_from={reverse_from} is outside 0…{len(definitions)}")
    if reverse_from is not None and any(definitions[k][0] in rules for k in range(cut, len(definitions))):
        raise SpecError(f"kernel {spec.name}: a Lie-group rule intermediate lies after "
                        f"reverse_from={reverse_from} (its tangent is forward-only)")
    # Re-express tangents in terms of the intermediates where they reappear verbatim.
    fold = {}
    for sym, value in definitions:
        if not value.is_Atom:
            fold[sp.expand(value)] = sym
            fold[sp.expand(-value)] = -sym
    needed = _needed(residual, definitions, rules)
    adjoints, monomials = (None, {}) if reverse_from is None else _adjoints(derived, definitions, cut)
    for jac in spec.jacobians:
        values = [symbols[w] for w in jac.wrt]
        maps = tangent_map(jac.retraction, values)
        flat_inputs = [x for v in values for x in v]
        input_tangent = sp.Matrix.vstack(*maps)
        inter_tangents: dict[sp.Symbol, sp.Matrix] = {}
        for sym, value in definitions[:cut]:
            if sym not in needed:
                continue                  # only reachable through a rule: never differentiated
            if sym in rules:
                rule, row = rules[sym]
                inter_tangents[sym] = rule.tangent(jac, symbols, flat_inputs, input_tangent,
                                                   inter_tangents)[row:row + 1, :]
                continue
            T = _tangent(sp.Matrix([value]), flat_inputs, input_tangent, inter_tangents)
            T = T.applyfunc(lambda e: sp.expand(e).xreplace(fold))
            if named_tangents:
                for k in range(T.cols):
                    if not _is_simple(T[0, k]):
                        d = sp.Symbol(f"_d{jac.name}_{sym.name.lstrip('_')}_{k}", real=True)
                        derived.intermediates.append((d, T[0, k]))
                        T[0, k] = d
            inter_tangents[sym] = T
        if adjoints is None:
            rows = [_tangent(sp.Matrix([r]), flat_inputs, input_tangent, inter_tangents)
                    for r in residual]
        else:
            rows = [_pull_back(adj, monomials, flat_inputs, input_tangent, inter_tangents,
                               jac.retraction.dim)
                    for adj in adjoints]
        derived.jacobians[jac.name] = sp.Matrix.vstack(*rows)
    # Sampled functions have served the differentiation; from here on they are values.
    derived.residual = _evaluate_samples(derived.residual)
    derived.values = {k: _evaluate_samples(V) for k, V in derived.values.items()}
    derived.jacobians = {k: _evaluate_samples(J) for k, J in derived.jacobians.items()}
    derived.intermediates = [(s, _evaluate_samples(v)) for s, v in derived.intermediates]
    return derived


def _adjoints(derived: DerivedKernel, definitions, cut: int) -> tuple[list[dict], dict]:
    """Per residual row i: {x: ∂r_i/∂x} for the inputs and the intermediates before the
    cut, by one reverse sweep over the definitions from the cut on. Every adjoint that is
    more than a (scaled) symbol is named (``_de<i>_d<y>``), so each is computed once; the
    second result maps the named adjoints that are monomials to their values (_times)."""
    later = dict(definitions[cut:])
    order = [sym for sym, _ in definitions[cut:]]
    monomials: dict = {}
    out = []
    for i, r in enumerate(derived.residual):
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
            add(later[sym], _name_adjoint(derived, i, sym, a, monomials))
        out.append({z: _name_adjoint(derived, i, z, a, monomials) for z, a in
                    sorted(adj.items(), key=lambda kv: sp.default_sort_key(kv[0])) if a != 0})
    return out, monomials


def _name_adjoint(derived: DerivedKernel, row: int, sym: sp.Symbol, a, monomials: dict):
    if _is_simple(a):
        return a
    d = sp.Symbol(f"_de{row}_d{sym.name.lstrip('_')}", real=True)
    derived.intermediates.append((d, a))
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


def _pull_back(adj: dict, monomials: dict, flat_inputs, input_tangent: sp.Matrix, inter_tangents,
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


def numeric_point_names(spec: KernelSpec) -> Mapping[str, tuple[int, ...]]:
    return {inp.name: inp.shape for inp in spec.inputs}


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


def let_element(name: str, element: GroupElement) -> GroupElement:
    """Name the matrices of a group element (each with ``let``); the word is kept."""
    value = tuple(let(f"{name}_{k}", v) for k, v in zip("Rtxyz", element.value))
    return GroupElement(element.group, value, element.word)


# Tangent rules of the current derivation: symbol → (rule, row). Set by derive().
_RULES: contextvars.ContextVar[dict | None] = contextvars.ContextVar("slamjac_rules", default=None)

# Retractions that are a group multiplication: name → (group, side). Declared here once;
# py_tests/test_se3.py checks each against vee(x⁻¹·dx) of the retraction itself.
GROUP_RETRACTIONS = {"se3_left": ("se3", "left"), "se3_right": ("se3", "right")}


@dataclass
class _LogRule:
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
                from .lie import truncated_in_scale
                self.cache["Jinv"] = truncated_in_scale(group.right_jacobian_inverse, e,
                                                        self.jacobian_order)
        eta = _right_tangent(self.element, jac, symbols, flat_inputs, input_tangent, inter_tangents)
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


def _right_tangent(element: GroupElement, jac: JacobianSpec, symbols, flat_inputs,
                   input_tangent, inter_tangents) -> sp.Matrix:
    """η (group dim × tangent dim) with E(x ⊞ δ) ≈ E·Exp(η·δ) (section comment)."""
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
        d_entries = [[_tangent(sp.Matrix([x]), flat_inputs, input_tangent, inter_tangents)
                      for x in m] for m in value]
        for c in range(jac.retraction.dim):
            d_value = tuple(sp.Matrix(m.rows, m.cols, [row[0, c] for row in d])
                            for m, d in zip(value, d_entries))
            columns.append(group.right_tangent(value, d_value))
        eta_x = sp.Matrix.hstack(*columns)
        w = suffix_inverse + (((letter, 1),) if s < 0 else ())
        eta += s * _matmul(_word_adjoint(group, _reduce_word(w)), eta_x)
    return eta


def let_log(name: str, element: GroupElement, jacobian_order: int | None = None) -> sp.Matrix:
    """e = Log(element), named like ``let``; its tangent comes from the Lie-group rule.

    jacobian_order: None for the exact J_r(e)⁻¹; k for its Taylor polynomial of degree k
    in e (0: I, 1: I + ½·ad_e) — for the approximate kernels users deploy.
    """
    group = element.group
    value = group.log(element.value, lambda n, v: let(f"{name}_{n}", v))
    e = let(name, value)
    rules = _RULES.get()
    if rules is not None and _SCOPE.get() is not None:
        rule = _LogRule(tuple(e), element, jacobian_order)
        for row, sym in enumerate(e):
            rules[sym] = (rule, row)
    return e


def _needed(residual: sp.Matrix, definitions, rules) -> set:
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
