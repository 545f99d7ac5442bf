"""Expression printers for the generated C++ and Python.

Both print integer powers as products (x*x*x, never pow) and square roots as sqrt,
and parenthesise those products so they are safe inside quotients. Symbols are
printed through a name table the template builds (inputs → element access).
"""

from __future__ import annotations

import sympy as sp
from sympy.printing.str import StrPrinter


class _Base(StrPrinter):
    func_prefix = ""

    def __init__(self, names: dict[sp.Symbol, str]):
        super().__init__({"order": "none"})
        self.names = names

    def _print_Symbol(self, s):
        return self.names.get(s, s.name)

    def _as_ordered_terms(self, expr, order=None):
        # A sum leads with a term that prints without a minus sign, so it reads b − a, not
        # −a + b: NumPy would evaluate the latter as two array passes (negate, then add).
        terms = list(super()._as_ordered_terms(expr, order=order))
        k = next((i for i, t in enumerate(terms) if not self._print(t).startswith("-")), 0)
        return [terms[k]] + terms[:k] + terms[k + 1:]

    def _print_Pow(self, e, rational=False):
        base, exp = e.args
        b = self.parenthesize(base, 100, strict=False)
        if exp.is_Integer:
            k = int(exp)
            if k == 0:
                return self.number(1)
            prod = "*".join([b] * abs(k))
            if abs(k) > 1:
                prod = f"({prod})"
            return prod if k > 0 else f"{self.number(1)}/{prod}"
        if exp.is_Rational and exp.q == 2:
            k = int(exp.p)
            root = f"{self.func_prefix}sqrt({self._print(base)})"
            parts = [root] + [b] * ((abs(k) - 1) // 2)
            prod = "*".join(parts)
            if len(parts) > 1:
                prod = f"({prod})"
            return prod if k > 0 else f"{self.number(1)}/{prod}"
        raise ValueError(f"printer: non-integer, non-half power {e} is not supported")

    def _print_Function(self, e):
        name = type(e).__name__
        return f"{self.func_prefix}{name}({', '.join(self._print(a) for a in e.args)})"

    def _print_cot(self, e):
        # Neither C++ nor NumPy has cot; 1/tan is finite wherever cot is (and ±inf at 0).
        return f"({self.number(1)}/{self.func_prefix}tan({self._print(e.args[0])}))"

    def _print_Rational(self, e):
        return self.number(e)

    def _print_Integer(self, e):
        return self.number(e)

    def _print_Float(self, e):
        return self.number(e)

    def _print_Half(self, e):
        return self.number(e)

    def _print_One(self, e):
        return self.number(e)

    def _print_NegativeOne(self, e):
        return "-" + self.number(1)

    def _print_Zero(self, e):
        return self.number(0)

    def number(self, value) -> str:
        raise NotImplementedError


class CppPrinter(_Base):
    """Scalar-templated C++: literals as Scalar(...), unqualified math (std:: brought in
    with using-declarations so argument-dependent lookup also finds e.g. Jet overloads)."""

    def _print_And(self, e):
        return " && ".join(f"({self._print(a)})" for a in e.args)

    def number(self, value) -> str:
        value = sp.sympify(value)
        if value.is_Integer:
            return f"Scalar({int(value)})"
        return f"Scalar({float(value)!r})"


class PythonPrinter(_Base):
    """NumPy: functions as np.*; Python float literals (weakly typed, so float32
    inputs stay float32 under NumPy's promotion rules).

    Every function prints under the name it has in each NumPy that pyproject.toml admits
    (numpy>=1.24): arccos, not NumPy 2's alias acos. A function outside NUMPY_NAMES is an
    error, not a guess."""

    func_prefix = "np."
    # SymPy function → NumPy ufunc, each present in NumPy 1.24 (the inverse trigonometric
    # ones under their arc* names: NumPy 2.0 added the acos/atan2/… aliases)
    NUMPY_NAMES = {"sqrt": "sqrt", "sin": "sin", "cos": "cos", "tan": "tan",
                   "asin": "arcsin", "acos": "arccos", "atan": "arctan", "atan2": "arctan2",
                   "exp": "exp", "log": "log"}

    def _print_Function(self, e):
        name = type(e).__name__
        if name not in self.NUMPY_NAMES:
            raise ValueError(f"printer: function {name} has no NumPy counterpart here "
                             f"(known: {', '.join(sorted(self.NUMPY_NAMES))})")
        return f"np.{self.NUMPY_NAMES[name]}({', '.join(self._print(a) for a in e.args)})"

    def _print_And(self, e):
        # elementwise over a batch (Python's `and` is not); & binds tighter than >=
        return " & ".join(f"({self._print(a)})" for a in e.args)

    def number(self, value) -> str:
        value = sp.sympify(value)
        if value.is_Integer:
            return f"{int(value)}.0"
        return repr(float(value))


def horner(coeffs, x: str, number) -> str:
    """c0 + x*(c1 + x*(c2 + …)) as text."""
    text = number(coeffs[-1])
    for c in reversed(coeffs[:-1]):
        text = f"{number(c)} + {x}*({text})"
    return text
