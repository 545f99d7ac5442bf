"""Kernel definitions and the generic Jacobian derivation.

An error family declares a :class:`KernelSpec`: typed inputs, a residual written in
terms of them, and the Jacobians to provide, each with the inputs it is taken with
respect to and the retraction that says how a perturbation is applied. Every
Jacobian is then *derived*, never typed in:

    J = d r(x ⊞ δ) / dδ |_{δ=0} = Σ_k ∂r/∂x_k · ∂(x ⊞ δ)_k/∂δ |_{δ=0}

The chain-rule form keeps the expressions as small as r itself; both factors are
computed by SymPy from the residual and the retraction (the pieces, forward and reverse
mode and the Lie-group rule for Log of a product of poses: derive/chain_rule.py).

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
from typing import Callable, Mapping

import sympy as sp

from .chain_rule import (GroupElement, LogRule, forward_tangent, is_simple, needed_intermediates,
                         pull_back, reverse_adjoints, tangent_map)
from .retractions import Retraction
from .spec import SpecError
from .verify.samplers import check_domain

KINDS = ("vector", "rotation", "intrinsics", "scalar", "quaternion", "matrix")
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class Input:
    """One input of a kernel: `name` (an identifier, the residual function's parameter
    name and the generated argument's), `kind` (one of KINDS: "vector", "rotation",
    "intrinsics", "scalar", "quaternion" [w, x, y, z], "matrix"), `shape` ((n,) for a
    vector, (3, 3) for a rotation, (4,) for intrinsics [fx, fy, cx, cy] or a quaternion,
    () for a scalar, (rows, cols) for a matrix) and `doc` (one phrase for the generated
    docs). The residual function receives it as a SymPy Matrix of symbols; a scalar is
    a 1×1 Matrix: write s[0] to use it as a number."""

    name: str
    kind: str                 # one of KINDS; "quaternion": [w, x, y, z], Eigen::Quaternion in C++;
                              # "matrix": any rows×cols matrix (a Jacobian block, a weight)
    shape: tuple[int, ...]    # (n,) for vectors, (3, 3) for rotations, (4,) for quaternions
    doc: str
    domain: object = None     # where `slamjac verify` samples it (derive/verify/samplers.py):
                              # None (the kind's default), "positive", "unit" or (lo, hi)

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
# The weight forms of KernelSpec.linearization (derive/linearization.py)
LINEARIZATION_WEIGHTS = ("none", "scalar", "sqrt_info")


@dataclass(frozen=True)
class JacobianSpec:
    """One Jacobian to generate: `name` (e.g. "J_pose"), the inputs `wrt` perturbed
    together (their names, in tangent order), the Retraction that applies the
    perturbation (its arity must equal len(wrt)) and a `doc` phrase. The result is
    d residual(x ⊞ δ)/dδ at δ = 0, derived by SymPy, never typed in."""

    name: str                 # e.g. "J_pose"
    wrt: tuple[str, ...]      # the inputs perturbed together, in tangent order
    retraction: Retraction
    doc: str


@dataclass(frozen=True)
class KernelSpec:
    """A kernel definition: the residual function over typed inputs and the Jacobians to
    derive. `name` is the CamelCase C++ name (Python: snake_case, or `snake_name`),
    `family` the family it belongs to (its module's FAMILY), `summary` one line,
    `conventions` the signs, orderings and perturbations in a few sentences. `residual`
    takes one keyword per input (a SymPy Matrix each) and returns a Matrix (a column
    vector when there are Jacobians) or {residual_name: Matrix, other value: Matrix, …}.
    `section` and `equations` cite the notes (the project's families); a kernel from
    elsewhere leaves them empty and may give `references` (free text: a paper, a
    document), shown in the generated docs instead. `residual_name` (default "r") names
    the main output. The other fields have defaults (see their comments); `section`,
    `equations` and `residual_name` are keyword-only."""

    name: str                 # CamelCase C++ name; Python uses snake_case of it
    family: str               # module name under derive/errors/
    summary: str              # one line: what it computes
    conventions: str          # perturbations, signs, orderings, in a few sentences
    # notes section, e.g. "3.1", and its equations; "" and () for a kernel not in the notes
    section: str = field(default="", kw_only=True)
    equations: tuple[str, ...] = field(default=(), kw_only=True)
    inputs: tuple[Input, ...]
    residual: Callable[..., sp.Matrix]   # residual(**{input name: symbol matrix})
    residual_name: str = field(default="r", kw_only=True)
                              # a residual function may also return {name: Matrix, …}: the
                              # first entry (named residual_name) is the residual, the
                              # others extra values computed alongside (no Jacobians)
    jacobians: tuple[JacobianSpec, ...]
    references: str = ""      # where the formula comes from, for a kernel not in the notes
                              # (shown in the generated docs in place of the notes citation)
    preconditions: str = ""
    output_docs: tuple[tuple[str, str], ...] = ()   # (output name, what it is) for docs;
                                                   # default: "the residual" / "computed alongside"
    snake_name: str = ""      # Python name; default: snake_case of name
    output_kinds: tuple[tuple[str, str], ...] = ()  # (value output, "quaternion"): a 4-vector
                              # [w, x, y, z] returned as Eigen::Quaternion in C++ (Python: (…, 4))
    tangents: str = "cheapest"  # derivation strategy (derive()'s named_tangents): "named",
                              # "plain", or "cheapest" (the generator tries both); a family
                              # whose kernels are slow to derive fixes the one it measured;
                              # "reverse:<name>": reverse mode from the let() named <name> on
                              # (derive()'s reverse_from; plain and named, the cheaper kept)
    main_role: str = "residual"  # what the main output (residual_name) is: "residual", an
                              # error term, zero when the measurement is met; or "value", the
                              # result of a map (Exp, Log, a warp, a transform, a step).
                              # kernels.json's output "role" (docs/conventions.md)
    domain: tuple = ()        # where the kernel is valid, for `slamjac verify`'s rejection
                              # sampling: SymPy relations over the inputs and the residual's
                              # let() names, as text ("X_cam[2] > 0.1") or a function of
                              # {name: Matrix} returning one (derive/verify/domain.py)
    linearization: tuple[str, ...] = ()   # opt-in fused Gauss-Newton kernels: one
                              # <Name>Linearization… per weight form named here ("none",
                              # "scalar", "sqrt_info"), returning W·e, ½‖W·e‖² and the
                              # blocks of JᵀWᵀWJ and JᵀWᵀW·e (derive/linearization.py,
                              # docs/linearization.md); () (the default): none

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
    """What one run of a residual function collects (evaluate_residual)."""

    def __init__(self) -> None:
        self.definitions: list[tuple[sp.Symbol, sp.Expr]] = []
        self.names: set[str] = set()
        self.group_starts: list[int] = []   # index of each let()'s first definition
        self.rules: dict = {}               # Lie-group tangent rules (let_log): symbol → (rule, row)
        self.named: dict[str, sp.Matrix] = {}   # let() name → its matrix of symbols


# The residual function being run, if any: set by evaluate_residual only, read by let,
# adopt and let_log (a residual function's signature is its inputs, so it cannot be
# handed the scope).
_SCOPE: contextvars.ContextVar[_Scope | None] = contextvars.ContextVar("slamjac_scope", default=None)


def let(name: str, value) -> sp.Matrix:
    """Name an intermediate quantity of a residual (X' = R·X + t, say): inside a derivation,
    a Matrix of symbols of value's shape that stand for it (differentiated by the chain
    rule, computed once by the generated code); outside one, `value` as a Matrix. Each
    name may be used once per residual (SpecError otherwise)."""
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
    scope.named[name] = out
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


class FrozenDict(dict):
    """A dict that refuses to change after it is made (and pickles as one)."""

    def _refuse(self, *args, **kwargs):
        raise TypeError("a derived kernel is immutable")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = _refuse
    __ior__ = _refuse

    def __reduce__(self):
        return FrozenDict, (dict(self),)


def _frozen_matrices(matrices: Mapping[str, sp.MatrixBase]) -> FrozenDict:
    return FrozenDict((name, sp.ImmutableMatrix(M)) for name, M in matrices.items())


@dataclass(frozen=True)
class DerivedKernel:
    """What derive() returns: immutable (its matrices are sp.ImmutableMatrix, its
    mappings FrozenDict, its lists tuples), so the cached result can be shared."""
    spec: KernelSpec
    symbols: Mapping[str, sp.ImmutableMatrix]            # input name → symbol matrix
    residual: sp.ImmutableMatrix                         # (m, 1), may contain intermediate symbols
    jacobians: Mapping[str, sp.ImmutableMatrix] = field(default_factory=FrozenDict)  # name → (m, n)
    values: Mapping[str, sp.ImmutableMatrix] = field(default_factory=FrozenDict)  # extra values
    intermediates: tuple[tuple[sp.Symbol, sp.Expr], ...] = ()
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
    if spec.tangents not in ("cheapest", "named", "plain") and not (
            spec.tangents.startswith("reverse:") and _NAME.match(spec.tangents[len("reverse:"):])):
        raise SpecError(f"kernel {spec.name}: tangents must be 'cheapest', 'named', 'plain' or "
                        f"'reverse:<a let name>', got {spec.tangents!r}")
    seen = set()
    for inp in spec.inputs:
        if not _NAME.match(inp.name) or inp.name in seen:
            raise SpecError(f"kernel {spec.name}: input name {inp.name!r} is invalid or repeated")
        if inp.kind not in KINDS:
            raise SpecError(f"kernel {spec.name}: input {inp.name} has unknown kind {inp.kind!r}")
        try:
            check_domain(inp.kind, inp.shape, inp.domain)
        except ValueError as exc:
            raise SpecError(f"kernel {spec.name}: input {inp.name}: {exc}") from None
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
    if spec.linearization and (not set(spec.linearization) <= set(LINEARIZATION_WEIGHTS)
                               or len(set(spec.linearization)) != len(spec.linearization)):
        raise SpecError(f"kernel {spec.name}: linearization must name distinct weight forms among "
                        f"{', '.join(LINEARIZATION_WEIGHTS)}, got {spec.linearization!r}")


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


def evaluate_residual(spec: KernelSpec, symbols: Mapping[str, sp.Matrix], named: dict | None = None):
    """Run the residual function: (residual, its ``let`` intermediates [(symbol, value), …],
    its extra values {name: Matrix}, where each let() group starts, the Log rules of its
    let_log quantities {symbol: (rule, row)}). A dict `named` receives {let() name: its
    matrix of symbols}."""
    scope = _Scope()
    token = _SCOPE.set(scope)
    try:
        result = spec.residual(**symbols)
    finally:
        _SCOPE.reset(token)
    if named is not None:
        named.update(scope.named)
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
    return residual, scope.definitions, values, tuple(scope.group_starts), scope.rules




@functools.cache      # a pure function of immutable arguments, with an immutable result:
def derive(spec: KernelSpec, named_tangents: bool = False,      # the code generator and the
           reverse_from: int | None = None) -> DerivedKernel:  # audit share the kernels
    """Residual and every Jacobian of `spec`, as an immutable DerivedKernel.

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
    residual, definitions, values, group_starts, rules = evaluate_residual(spec, symbols)
    if residual.shape[1] != 1 and spec.jacobians:
        raise SpecError(f"kernel {spec.name}: a residual with Jacobians must be a column vector, "
                        f"got {residual.shape}")
    intermediates = list(definitions)     # and the named tangents, appended below
    jacobians: dict[str, sp.Matrix] = {}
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
    needed = needed_intermediates(residual, definitions, rules)
    adjoints, monomials = (None, {}) if reverse_from is None else reverse_adjoints(
        residual, definitions, cut, intermediates)
    for jac in spec.jacobians:
        perturbed = [symbols[w] for w in jac.wrt]
        maps = tangent_map(jac.retraction, perturbed)
        flat_inputs = [x for v in perturbed for x in v]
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
            T = forward_tangent(sp.Matrix([value]), flat_inputs, input_tangent, inter_tangents)
            T = T.applyfunc(lambda e: sp.expand(e).xreplace(fold))
            if named_tangents:
                for k in range(T.cols):
                    if not is_simple(T[0, k]):
                        d = sp.Symbol(f"_d{jac.name}_{sym.name.lstrip('_')}_{k}", real=True)
                        intermediates.append((d, T[0, k]))
                        T[0, k] = d
            inter_tangents[sym] = T
        if adjoints is None:
            rows = [forward_tangent(sp.Matrix([r]), flat_inputs, input_tangent, inter_tangents)
                    for r in residual]
        else:
            rows = [pull_back(adj, monomials, flat_inputs, input_tangent, inter_tangents,
                               jac.retraction.dim)
                    for adj in adjoints]
        jacobians[jac.name] = sp.Matrix.vstack(*rows)
    # Sampled functions have served the differentiation; from here on they are values.
    return DerivedKernel(
        spec=spec, symbols=_frozen_matrices(symbols),
        residual=sp.ImmutableMatrix(_evaluate_samples(residual)),
        jacobians=_frozen_matrices({k: _evaluate_samples(J) for k, J in jacobians.items()}),
        values=_frozen_matrices({k: _evaluate_samples(V) for k, V in values.items()}),
        intermediates=tuple((s, _evaluate_samples(v)) for s, v in intermediates),
        group_starts=group_starts, has_group_rules=bool(rules))


# ======================================================================================
# Group-valued intermediates (the Lie-group rule itself: chain_rule.py)
# ======================================================================================
def let_element(name: str, element: GroupElement) -> GroupElement:
    """Name the matrices of a group element (each with ``let``); the word is kept."""
    value = tuple(let(f"{name}_{k}", v) for k, v in zip("Rtxyz", element.value))
    return GroupElement(element.group, value, element.word)


def let_log(name: str, element: GroupElement, jacobian_order: int | None = None) -> sp.Matrix:
    """e = Log(element), named like ``let``; its tangent comes from the Lie-group rule
    (chain_rule.LogRule: J_r(e)⁻¹·η, never differentiated through Log's closed form).

    jacobian_order: None for the exact J_r(e)⁻¹; k for its Taylor polynomial of degree k
    in e (0: I, 1: I + ½·ad_e) — for the approximate kernels users deploy.
    """
    group = element.group
    value = group.log(element.value, lambda n, v: let(f"{name}_{n}", v))
    e = let(name, value)
    scope = _SCOPE.get()
    if scope is not None:
        rule = LogRule(tuple(e), element, jacobian_order)
        for row, sym in enumerate(e):
            scope.rules[sym] = (rule, row)
    return e
