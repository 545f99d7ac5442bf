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
import re
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import sympy as sp

from .retractions import Retraction

KINDS = ("vector", "rotation", "intrinsics", "scalar", "quaternion")
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


class SpecError(ValueError):
    """A kernel or formula definition is malformed (reported as one clear line)."""


@dataclass(frozen=True)
class Input:
    name: str
    kind: str                 # one of KINDS; "quaternion": [w, x, y, z], Eigen::Quaternion in C++
    shape: tuple[int, ...]    # (n,) for vectors, (3, 3) for rotations, (4,) for quaternions
    doc: str

    def symbols(self) -> sp.Matrix:
        if len(self.shape) == 0:          # a scalar: one symbol named like the input
            return sp.Matrix([[sp.Symbol(self.name, real=True)]])
        if len(self.shape) == 1:
            return sp.Matrix(self.shape[0], 1, lambda i, _: sp.Symbol(f"{self.name}{i}", real=True))
        rows, cols = self.shape
        return sp.Matrix(rows, cols, lambda i, j: sp.Symbol(f"{self.name}{i}{j}", real=True))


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
    residual_name: str
    jacobians: tuple[JacobianSpec, ...]
    preconditions: str = ""
    snake_name: str = ""      # Python name; default: snake_case of name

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
    rows, cols = value.shape
    out = sp.zeros(rows, cols)
    for i in range(rows):
        for j in range(cols):
            suffix = f"{i}" if cols == 1 else f"{i}{j}"
            sym = sp.Symbol(f"_{name}{suffix}", real=True)
            scope.definitions.append((sym, sp.sympify(value[i, j])))
            out[i, j] = sym
    return out


@dataclass
class DerivedKernel:
    spec: KernelSpec
    symbols: dict[str, sp.Matrix]            # input name → symbol matrix
    residual: sp.Matrix                      # (m, 1), may contain intermediate symbols
    jacobians: dict[str, sp.Matrix] = field(default_factory=dict)   # name → (m, n)
    intermediates: list[tuple[sp.Symbol, sp.Expr]] = field(default_factory=list)

    def expand_intermediates(self, expr):
        """Substitute every intermediate by its definition (for numeric evaluation)."""
        for sym, value in reversed(self.intermediates):
            expr = expr.xreplace({sym: value})
        return expr

    def output_expressions(self) -> dict[str, sp.Matrix]:
        """Residual and Jacobians in terms of the inputs only."""
        return {name: self.expand_intermediates(M) for name, M in self.outputs()}

    def outputs(self) -> list[tuple[str, sp.Matrix]]:
        return [(self.spec.residual_name, self.residual)] + list(self.jacobians.items())


def _validate(spec: KernelSpec) -> None:
    if not _NAME.match(spec.name):
        raise SpecError(f"kernel name {spec.name!r} is not an identifier")
    seen = set()
    for inp in spec.inputs:
        if not _NAME.match(inp.name) or inp.name in seen:
            raise SpecError(f"kernel {spec.name}: input name {inp.name!r} is invalid or repeated")
        if inp.kind not in KINDS:
            raise SpecError(f"kernel {spec.name}: input {inp.name} has unknown kind {inp.kind!r}")
        seen.add(inp.name)
    for jac in spec.jacobians:
        if len(jac.wrt) != jac.retraction.arity:
            raise SpecError(
                f"kernel {spec.name}: {jac.name} perturbs {len(jac.wrt)} inputs but retraction "
                f"{jac.retraction.name} acts on {jac.retraction.arity}")
        for w in jac.wrt:
            spec.input(w)


def tangent_map(retraction: Retraction, values: Sequence[sp.Matrix]) -> list[sp.Matrix]:
    """∂(x ⊞ δ)/∂δ at δ = 0, one (entries of x_k) × dim matrix per perturbed input."""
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
        residual = sp.Matrix(spec.residual(**symbols))
    finally:
        _SCOPE.reset(token)
    return residual, scope.definitions


def _tangent(expr_row: sp.Matrix, inputs: Sequence[sp.Symbol], input_tangent: sp.Matrix,
             inter_tangents: Mapping[sp.Symbol, sp.Matrix]) -> sp.Matrix:
    """Tangent (1 × dim) of a scalar expression: ∂/∂inputs·T + Σ ∂/∂y·T_y (chain rule)."""
    (expr,) = expr_row
    out = sp.Matrix(expr_row).jacobian(list(inputs)) * input_tangent
    for y in sorted(expr.free_symbols & set(inter_tangents), key=sp.default_sort_key):
        out += sp.diff(expr, y) * inter_tangents[y]
    return out


def derive(spec: KernelSpec) -> DerivedKernel:
    _validate(spec)
    symbols = {inp.name: inp.symbols() for inp in spec.inputs}
    residual, definitions = evaluate_residual(spec, symbols)
    if residual.shape[1] != 1:
        raise SpecError(f"kernel {spec.name}: residual must be a column vector, got {residual.shape}")
    derived = DerivedKernel(spec=spec, symbols=symbols, residual=residual, intermediates=definitions)
    # Re-express tangents in terms of the intermediates where they reappear verbatim.
    fold = {}
    for sym, value in definitions:
        if not value.is_Atom:
            fold[sp.expand(value)] = sym
            fold[sp.expand(-value)] = -sym
    for jac in spec.jacobians:
        values = [symbols[w] for w in jac.wrt]
        maps = tangent_map(jac.retraction, values)
        flat_inputs = [x for v in values for x in v]
        input_tangent = sp.Matrix.vstack(*maps)
        inter_tangents: dict[sp.Symbol, sp.Matrix] = {}
        for sym, value in definitions:
            T = _tangent(sp.Matrix([value]), flat_inputs, input_tangent, inter_tangents)
            inter_tangents[sym] = T.applyfunc(lambda e: sp.expand(e).xreplace(fold))
        rows = [_tangent(sp.Matrix([r]), flat_inputs, input_tangent, inter_tangents)
                for r in residual]
        derived.jacobians[jac.name] = sp.Matrix.vstack(*rows)
    # Sampled functions have served the differentiation; from here on they are values.
    derived.residual = _evaluate_samples(derived.residual)
    derived.jacobians = {k: _evaluate_samples(J) for k, J in derived.jacobians.items()}
    derived.intermediates = [(s, _evaluate_samples(v)) for s, v in derived.intermediates]
    return derived


def numeric_point_names(spec: KernelSpec) -> Mapping[str, tuple[int, ...]]:
    return {inp.name: inp.shape for inp in spec.inputs}
