"""Scalar functions with a removable singularity at 0, kept opaque in expressions.

Lie-group formulas are full of coefficients such as sin(θ)/θ or (1 − cos θ)/θ² that
are analytic at θ = 0 but whose closed form divides by zero there. Writing them as
opaque functions of one argument x (θ² for SO(3) coefficients) keeps the symbolic
expressions small, lets SymPy differentiate them (the derivative is another such
function, its Taylor coefficients obtained by shifting), and lets the code
generator emit each one once, as a guarded branch: a Taylor polynomial below a
threshold, the closed form above it.
"""

from __future__ import annotations

import functools
from typing import Callable

import sympy as sp

# Relative size of the first dropped Taylor term at the threshold. Smaller than
# double's unit round-off (1.1e-16), so the series branch is exact in double.
SERIES_TOLERANCE = 1e-18
# The same margin below float's unit round-off (2⁻²⁴ against double's 2⁻⁵³): generated C++
# instantiated with float evaluates this shorter series (about half the terms of double's).
FLOAT_SERIES_TOLERANCE = SERIES_TOLERANCE * 2.0 ** 29

_X = sp.Symbol("x", real=True)

_REGISTRY: dict[str, type["SeriesFunction"]] = {}


class SeriesFunction(sp.Function):
    """f(x), analytic at x = 0; subclasses are made by :func:`series_function`.

    Class attributes set by the factory: ``closed_form`` (SymPy expression in ``_X``),
    ``threshold`` (the series branch is used for x < threshold), ``description``, and
    ``_taylor_source`` which computes the exact Taylor coefficients at 0 on first use
    (``taylor()``; SymPy's series expansion is the slow part, so it is lazy).
    """

    nargs = 1
    closed_form: sp.Expr
    _taylor_source: Callable[[], tuple[sp.Rational, ...]]
    threshold: float
    description: str
    derivative_order: int = 0
    base_name: str = ""

    @classmethod
    def eval(cls, arg):
        if arg.is_zero:
            return cls.taylor()[0]
        return None

    @classmethod
    def taylor(cls) -> tuple[sp.Rational, ...]:
        if "_taylor_cache" not in cls.__dict__:
            cls._taylor_cache = cls._taylor_source()
        return cls._taylor_cache

    def fdiff(self, argindex=1):
        return derivative(type(self))(self.args[0])

    # --- numeric helpers shared by the audit, the tests and the code generators ---
    @classmethod
    def series_terms(cls, tolerance: float = SERIES_TOLERANCE) -> int:
        """How many Taylor terms keep the truncation error below `tolerance`."""
        taylor = cls.taylor()
        scale = max(abs(float(c)) * cls.threshold ** k for k, c in enumerate(taylor))
        for n in range(1, len(taylor)):
            tail = max(abs(float(c)) * cls.threshold ** k for k, c in enumerate(taylor) if k >= n)
            if tail < tolerance * scale:
                return n
        raise ValueError(
            f"series function {cls.__name__}: {len(taylor)} Taylor terms do not reach "
            f"{tolerance:g} at threshold {cls.threshold}; lower the threshold"
        )

    @classmethod
    def series_coefficients(cls, tolerance: float = SERIES_TOLERANCE) -> tuple[sp.Rational, ...]:
        return cls.taylor()[: cls.series_terms(tolerance)]

    @classmethod
    def closed_form_of(cls, arg: sp.Expr) -> sp.Expr:
        return cls.closed_form.xreplace({_X: arg})

    @classmethod
    def numpy_impl(cls) -> Callable:
        """Vectorised evaluation with the same branch structure as the generated code."""
        import numpy as np

        closed = sp.lambdify(_X, cls.closed_form, modules="numpy")
        coeffs = [float(c) for c in cls.series_coefficients()]
        thr = cls.threshold

        def impl(x):
            x = np.asarray(x, dtype=float)
            poly = np.zeros_like(x)
            for c in reversed(coeffs):
                poly = poly * x + c
            # Evaluate the closed form only where it is safe; the series covers the rest.
            far = closed(np.maximum(x, thr))
            return np.where(x < thr, poly, far)

        return impl


def _taylor_from_closed_form(expr: sp.Expr, terms: int) -> tuple[sp.Rational, ...]:
    series = sp.series(expr, _X, 0, terms).removeO()
    poly = sp.Poly(sp.expand(series), _X)
    coeffs = [sp.Rational(poly.coeff_monomial(_X**k)) for k in range(terms)]
    return tuple(coeffs)


def series_function(
    name: str,
    closed_form: Callable[[sp.Expr], sp.Expr],
    threshold: float,
    description: str,
    terms: int = 24,
    taylor_of_theta: bool = False,
    taylor: Callable[[int], tuple[sp.Rational, ...]] | None = None,
) -> type[SeriesFunction]:
    """Declare f(x) by its closed form; its Taylor coefficients are derived by SymPy.

    ``taylor_of_theta``: the closed form is written in θ with x = θ² (an even function
    of θ); the series is then taken in θ, which SymPy does faster and exactly.
    ``taylor``: an exact coefficient source (terms → coefficients) where SymPy's own
    expansion would be slow; it must agree with the closed form (tests check it).
    """
    if name in _REGISTRY:
        return _REGISTRY[name]
    custom = taylor
    if custom is not None:
        closed = closed_form(_X)

        def taylor():
            return tuple(sp.Rational(c) for c in custom(terms))
    elif taylor_of_theta:
        theta = sp.Symbol("theta", positive=True)
        expr_theta = closed_form(theta)
        closed = expr_theta.xreplace({theta: sp.sqrt(_X)})

        def taylor():
            series = sp.expand(sp.series(expr_theta, theta, 0, 2 * terms).removeO())
            poly = sp.Poly(series, theta)
            return tuple(sp.Rational(poly.coeff_monomial(theta ** (2 * k))) for k in range(terms))
    else:
        closed = closed_form(_X)

        def taylor():
            return _taylor_from_closed_form(closed, terms)
    cls = type(
        name,
        (SeriesFunction,),
        {
            "closed_form": closed,
            "_taylor_source": staticmethod(taylor),
            "threshold": threshold,
            "description": description,
            "base_name": name,
            "derivative_order": 0,
        },
    )
    _REGISTRY[name] = cls
    return cls


@functools.cache
def derivative(cls: type[SeriesFunction]) -> type[SeriesFunction]:
    """df/dx of the series function `cls`, as another SeriesFunction (public as
    ``series_derivative``): its Taylor coefficients are cls's, shifted exactly, its closed
    form SymPy's derivative of cls's, its threshold cls's. For a residual that needs the
    derivative of a series function as a value of its own (derive/errors/cameras.py)."""
    name = f"{cls.base_name}_d{cls.derivative_order + 1}"
    if name in _REGISTRY:
        return _REGISTRY[name]
    def taylor():
        return tuple(sp.Rational(k) * c for k, c in enumerate(cls.taylor()))[1:]

    new = type(
        name,
        (SeriesFunction,),
        {
            "closed_form": sp.diff(cls.closed_form, _X),
            "_taylor_source": staticmethod(taylor),
            "threshold": cls.threshold,
            "description": f"d/dx of {cls.__name__}: {cls.description}",
            "base_name": cls.base_name,
            "derivative_order": cls.derivative_order + 1,
        },
    )
    _REGISTRY[name] = new
    return new


def series_functions_in(expr) -> list[sp.Expr]:
    """Every application f(arg) of a SeriesFunction inside expr, in a stable order."""
    found = set()
    exprs = expr if isinstance(expr, (list, tuple)) else [expr]
    for e in exprs:
        e = sp.sympify(e)
        found |= {a for a in e.atoms(sp.Function) if isinstance(a, SeriesFunction)}
    return sorted(found, key=sp.default_sort_key)


def numeric_namespace() -> dict[str, Callable]:
    """lambdify module mapping: every registered SeriesFunction's NumPy implementation."""
    return {name: cls.numpy_impl() for name, cls in sorted(_REGISTRY.items())}


def lambdify(args, expr):
    """sympy.lambdify that understands SeriesFunction applications."""
    return sp.lambdify(args, expr, modules=[numeric_namespace(), "numpy"])


__all__ = [
    "SeriesFunction",
    "series_function",
    "derivative",
    "series_functions_in",
    "numeric_namespace",
    "lambdify",
]
