"""The notes' hand formulas, transcribed as printed, one module per error family.

A transcription never fixes the notes: a misprint stays in, and what the formula is
*supposed* to equal is stated separately as a :class:`Reading` whose reference is
derived by our own machinery (derive/kernel.py, lie.py, camera.py). derive/audit.py
compares the two.

Each family module exposes

* ``FAMILY`` (name, as in derive/errors/), ``SECTION`` (the notes' section);
* ``FORMULAS``: a tuple of :class:`HandFormula`, in the notes' order;
* ``CONTEXT``: a :class:`NotesContext` — what the notes' symbols mean in terms of
  sampled variables, and how to sample valid points.

Symbols. A formula is a SymPy matrix in the notes' own symbols (f, c_x, X', …).
``NotesContext.bindings()`` maps every such symbol to an expression in other symbols,
applied repeatedly until only the *sampled variables* (the keys of
``NotesContext.sample``'s result) remain. A formula, a reading and an interpretation
may override bindings; a symbol left unbound makes the formula unverifiable.
References are written in symbols whose meaning no reading rebinds (for instance
(RX)_x rather than X' when a reading might redefine X').
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from types import ModuleType
from typing import Callable, Mapping

import numpy as np
import sympy as sp

from ..kernel import SpecError


class TranscriptionError(SpecError):
    """A hand formula that cannot be audited as written — a bug of the transcription,
    not a finding about the notes (reported by the CLI as one line, exit 2)."""


MatrixBuilder = Callable[[], sp.Matrix]
Bindings = Mapping[sp.Symbol, sp.Expr]


@dataclass(frozen=True)
class Reading:
    """One meaning of "the quantity the formula claims to equal".

    The first reading of a formula is the one the notes state (their definitions,
    sign and update); the others are alternative conventions the audit tries.
    """

    label: str                     # what is differentiated and how, in a few words
    reference: MatrixBuilder       # the derived value, never typed in
    convention: str = ""           # how it differs from the stated reading ("" for it)
    bindings: Bindings = field(default_factory=dict)   # meaning of the notes' symbols here


@dataclass(frozen=True)
class Step:
    """Another printed line of the same equation (an intermediate of a derivation)."""

    label: str                     # which line, as a reader finds it
    notes: MatrixBuilder           # that line, as printed, in the notes' symbols


@dataclass(frozen=True)
class Factor:
    """A chain-rule factor whose shape the notes state (e.g. "R^{4×4}" in eq 62)."""

    name: str
    stated_shape: tuple[int, int]
    reference: MatrixBuilder       # the derived factor (only its shape is checked)


@dataclass(frozen=True)
class Part:
    """A block or factor of a printed expression that cannot be formed as a whole.

    When ``HandFormula.notes`` raises sympy's ShapeError (eq 128's blocks do not fit,
    eq 148's factors do not multiply), the audit checks each part on its own: its shape
    against the derived part's, and, where they agree, its entries.
    """

    name: str                      # which block or factor, as a reader finds it
    printed: MatrixBuilder         # that part, as printed, in the notes' symbols
    reference: MatrixBuilder       # the derived part (the block or factor it should be)


@dataclass(frozen=True)
class Interpretation:
    """A printed symbol the notes never define, and how the audit reads it."""

    printed: sp.Symbol
    read_as: sp.Expr
    reason: str


@dataclass(frozen=True)
class HandFormula:
    family: str
    equation: str                  # the notes' number, as a string
    section: str
    quantity: str                  # short identifier, e.g. "J_pose"
    notes_name: str                # the notes' name for it, LaTeX
    notes: MatrixBuilder           # the printed result, in the notes' symbols
    claim: Reading                 # what the notes say it equals, in their convention
    stated_shape: tuple[int, int] | None = None   # the printed "∈ R^{m×n}", if any
    alternatives: tuple[Reading, ...] = ()
    factors: tuple[Factor, ...] = ()
    parts: tuple[Part, ...] = ()   # only for a printed expression that cannot be formed
    steps: tuple[Step, ...] = ()
    interpretations: tuple[Interpretation, ...] = ()
    bindings: Bindings = field(default_factory=dict)
    # A mismatch under every reading is a typo, unless the claim is another statement
    # of the notes themselves (a definition): then it is an inconsistency.
    on_mismatch: str = "typo"
    contradicts: str = ""          # that other statement, for on_mismatch="inconsistent"
    remarks: tuple[str, ...] = ()  # transcription notes (garbled text, wording), no verdicts
    index_note: str = ""           # how entries are indexed when the notes print no matrix
    # Symbols the notes print but never define (a matrix only partly printed, say): the
    # formula is then `unverifiable`, saying so. Any other symbol without a meaning is a
    # transcription error.
    undefined: tuple[sp.Symbol, ...] = ()
    # Why the exact symbolic check is not attempted ("" = it is). For identities whose
    # difference is a huge expression in transcendental functions (Log of a product of
    # Exp's, say) the decision procedure takes minutes; the verdict then rests on the
    # numeric check alone, at NUMERIC_ONLY_SAMPLES points, and the finding says so.
    numeric_only: str = ""

    def __post_init__(self):
        if self.on_mismatch not in ("typo", "inconsistent"):
            raise TranscriptionError(f"{self.id}: on_mismatch must be 'typo' or 'inconsistent', "
                                     f"not {self.on_mismatch!r}")
        if self.on_mismatch == "inconsistent" and not self.contradicts:
            raise TranscriptionError(f"{self.id}: say which statement an inconsistency contradicts")
        if self.stated_shape is not None and not (
                len(self.stated_shape) == 2 and all(isinstance(n, int) and n > 0 for n in self.stated_shape)):
            raise TranscriptionError(f"{self.id}: stated_shape must be (rows, cols) of positive "
                                     f"integers, not {self.stated_shape!r}")

    @property
    def id(self) -> str:
        return f"{self.family}.eq{self.equation}"

    @property
    def readings(self) -> tuple[Reading, ...]:
        return (self.claim,) + self.alternatives


class LazyBindings(Mapping):
    """Bindings built on first use (they need a derivation; importing a notes module stays
    cheap): ``LazyBindings(lambda: {symbol: expression, …})``."""

    def __init__(self, build: Callable[[], dict]):
        self._build = build

    @functools.cached_property
    def _value(self) -> dict:
        return self._build()

    def __getitem__(self, key):
        return self._value[key]

    def __iter__(self):
        return iter(self._value)

    def __len__(self):
        return len(self._value)


@dataclass(frozen=True)
class NotesContext:
    bindings: Callable[[], Bindings]                      # notes symbol → expression (lazy:
                                                          # it may need a derivation)
    sample: Callable[[np.random.Generator, int], dict[sp.Symbol, np.ndarray]]
    latex_names: Mapping[sp.Symbol, str] = field(default_factory=dict)


def random_rotation_vectors(rng: np.random.Generator, n: int, low: float, high: float) -> np.ndarray:
    """n rotation vectors with uniformly random axes and angles in [low, high]."""
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    return axis * rng.uniform(low, high, size=(n, 1))


@functools.cache
def numeric_so3_exp() -> Callable:
    """Exp(w) of lie.py as a NumPy function of w0, w1, w2 (closed forms; angles > 0)."""
    from .. import lie
    w = lie.vector_symbols("w", 3)
    return lambdify_closed_form(list(w), lie.so3_exp(w))


def lambdify_closed_form(args, exprs) -> Callable:
    """sympy.lambdify for expressions with SeriesFunction coefficients (derive/series.py).

    Each coefficient is evaluated by its closed form, which is accurate away from its
    removable singularity: the audit samples angles ≥ 0.2 rad, where it checks the
    notes' algebra (the kernels' behaviour near 0 is the generated code's tests' job).
    Unlike series.lambdify this needs no Taylor coefficients, which are slow to derive.
    """
    from ..series import _X, series_functions_in

    namespace = {}
    for app in series_functions_in(list(exprs) if isinstance(exprs, (list, tuple)) else exprs):
        cls = type(app)
        namespace[cls.__name__] = _closed_form_function(cls, _X)
    # docstring_limit=0: printing a large expression into the docstring doubles the cost;
    # cse=True: printing a tree with much sharing (a Log of a product of poses) costs
    # ~10× more than printing its common subexpressions once.
    return sp.lambdify(args, exprs, modules=[namespace, "numpy"], docstring_limit=0, cse=True)


@functools.cache
def _closed_form_function(cls, x) -> Callable:
    """cls's closed form as a NumPy function (compiled once: the audit compiles hundreds of
    matrices with the same few coefficients)."""
    return sp.lambdify(x, cls.closed_form, modules="numpy")


def families() -> dict[str, ModuleType]:
    """{family name: notes module}, in the notes' order."""
    from ..errors import discover
    return discover(__name__, __path__)


def all_formulas() -> tuple[HandFormula, ...]:
    """Every family's formulas, family by family in the notes' order."""
    return tuple(f for module in families().values() for f in module.FORMULAS)


__all__ = [
    "TranscriptionError", "LazyBindings", "Reading", "Step", "Factor", "Part", "Interpretation", "HandFormula",
    "NotesContext", "families", "all_formulas", "lambdify_closed_form",
]
