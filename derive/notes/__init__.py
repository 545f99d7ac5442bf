"""The notes' hand formulas, transcribed as printed, one module per error family.

A transcription never fixes the notes: a misprint stays in, and what the formula is
*supposed* to equal is stated separately as a :class:`Reading` whose reference is
derived by our own machinery (derive/kernel.py, lie.py, camera.py). derive/audit.py
compares the two.

Each family module exposes

* ``FAMILY`` (name, as in derive/errors/), ``SECTION`` (the notes' section);
* ``FORMULAS``: a tuple of :class:`HandFormula`, in the notes' order;
* ``CONTEXT``: a :class:`NotesContext` — what the notes' symbols mean in terms of
  sampled variables, and how to sample valid points;
* optionally ``PROSE``: a tuple of :class:`Prose`, the misstatements of the family's text
  outside its numbered equations.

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
import re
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


_LINE_LABEL = re.compile(r"^line (\d+)\b")
LINE_VERDICTS = ("typo", "dimension")       # what a line that cannot be formed can be


@dataclass(frozen=True)
class Step:
    """Another printed line of the same equation (an intermediate of a derivation).

    Every printed line gets its own verdict (see derive/audit/verdict.py): it is compared
    with the readings of its formula like the final line. ``line`` is its index as
    printed, 1-based (0: taken from a label that starts "line N"). A line that cannot be
    formed as printed (a garbled matrix) has ``notes=None`` and says why in ``garbled``;
    its verdict is ``garbled_verdict``. ``fix``, with ``fix_label``, is what a wrong line
    probably meant: it is compared too, and the explanation says whether it holds.

    A line that prints only a block of the formula's quantity (one of several statements
    the formula stacks, one column of a combined matrix) gives it as ``rows``/``cols``
    (half-open (start, stop) ranges): it is compared with that block of each reading. A
    line that only names or renames quantities (``A → B``, ``J_c = ∂e/∂c`` before the
    chain) and so claims nothing to compare has ``notes=None`` and says what it names in
    ``renames``: its verdict is correct, by definition. A definition line that names a
    quantity the derivation also has (``p1 = [u_1 v_1]ᵀ``, the variables of a Jacobian
    block) gives the printed right side as ``notes`` and the derived value of what it names
    as ``names``, with ``renames`` saying what that is: it is judged by identity (exact,
    no sampling, no readings): correct if every entry equals the named one, dimension if
    the shapes differ, else the formula's on_mismatch naming the entries. A line that states only the shapes
    of the chain's factors (``R^{1×2}·R^{2×3}·… = R^{1×6}``) has ``notes=None`` and
    ``factor_shapes=True``: it is dimension if a stated shape (HandFormula.factors, and
    stated_shape for the product) differs from the derived one, else correct.
    """

    label: str                     # which line, as a reader finds it
    notes: MatrixBuilder | None    # that line, as printed, in the notes' symbols
    line: int = 0
    fix: MatrixBuilder | None = None
    fix_label: str = ""
    garbled: str = ""
    garbled_verdict: str = "typo"
    rows: tuple[int, int] | None = None
    cols: tuple[int, int] | None = None
    renames: str = ""
    factor_shapes: bool = False
    names: MatrixBuilder | None = None

    def __post_init__(self):
        if not self.line:
            match = _LINE_LABEL.match(self.label)
            if not match:
                raise TranscriptionError(f"step {self.label!r}: give its printed index (line=N)")
            object.__setattr__(self, "line", int(match.group(1)))
        if self.notes is None and not (self.garbled or self.renames or self.factor_shapes):
            raise TranscriptionError(f"step {self.label!r}: a line without a matrix must say why "
                                     "(garbled=..., renames=... or factor_shapes=True)")
        if self.names is not None and not (self.renames and self.notes is not None and not self.garbled
                                           and not self.factor_shapes and self.fix is None):
            raise TranscriptionError(f"step {self.label!r}: a definition line (names=...) needs the "
                                     "printed right side (notes=...) and what it names (renames=...)")
        if (self.renames or self.factor_shapes) and self.names is None and (self.notes is not None or self.garbled):
            raise TranscriptionError(f"step {self.label!r}: a renaming or shapes line has no matrix "
                                     "and is not garbled")
        for name, block in (("rows", self.rows), ("cols", self.cols)):
            if block is not None and not (len(block) == 2 and all(isinstance(n, int) for n in block)
                                          and 0 <= block[0] < block[1]):
                raise TranscriptionError(f"step {self.label!r}: {name} must be a range (start, stop), "
                                         f"0 <= start < stop, not {block!r}")
        if self.garbled_verdict not in LINE_VERDICTS:
            raise TranscriptionError(f"step {self.label!r}: garbled_verdict must be one of "
                                     f"{LINE_VERDICTS}, not {self.garbled_verdict!r}")
        if (self.fix is None) != (not self.fix_label):
            raise TranscriptionError(f"step {self.label!r}: a fix needs both fix and fix_label")

    @property
    def expression(self) -> str:
        """The line as printed, in words: the label without its leading "line N, "."""
        return re.sub(r"^line \d+( as printed)?,\s*", "", self.label)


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
    """A printed symbol read as something else so that the formula can be evaluated.

    ``reason`` is the evidence for the reading. If the reading contradicts the notes'
    own nomenclature or an earlier definition of the symbol, ``against`` names that
    definition and ``verdict`` ("typo" or "inconsistent") is the verdict of every printed
    line that holds only under the reading: the notes as printed are wrong there, and the
    reading is the suggested fix. Without ``against`` (a symbol the notes never define,
    read in the only way that fits) the reading is a remark only.
    """

    printed: sp.Symbol
    read_as: sp.Expr
    reason: str
    against: str = ""
    verdict: str = ""

    def __post_init__(self):
        if bool(self.against) != bool(self.verdict) or self.verdict not in ("", "typo", "inconsistent"):
            raise TranscriptionError(f"interpretation of {self.printed}: a reading against the notes "
                                     "needs both `against` and a verdict 'typo' or 'inconsistent'")


@dataclass(frozen=True)
class Prose:
    """A misstatement of the notes outside the numbered equations (a sentence of the text,
    a nomenclature entry): reported as a finding of kind `prose`, apart from the
    equations' verdicts. ``key`` names it within its family (its id is
    ``<family>.prose.<key>``); ``says`` quotes (or translates) what the notes write,
    ``explanation`` says why it is wrong (with the evidence), ``fix`` what it should say."""

    key: str
    section: str
    says: str
    explanation: str
    fix: str

    def __post_init__(self):
        if not re.fullmatch(r"[a-z0-9][a-z0-9-]*", self.key):
            raise TranscriptionError(f"prose key {self.key!r}: lowercase letters, digits and '-'")
        if not (self.says and self.explanation and self.fix):
            raise TranscriptionError(f"prose {self.key!r}: say what the notes write, why it is "
                                     "wrong and the fix")


@dataclass(frozen=True)
class Misprint:
    """A printed line that holds only under a reading of what it prints that the notes'
    own definitions contradict, where no symbol substitution (Interpretation) expresses
    the reading: that line's verdict is at least ``verdict``, and ``text`` (what is
    printed, what is meant, the evidence) joins its explanation."""

    line: int                      # the printed index of the line (a Step's or the final)
    verdict: str                   # "typo" or "inconsistent"
    text: str

    def __post_init__(self):
        if self.verdict not in ("typo", "inconsistent"):
            raise TranscriptionError(f"misprint of line {self.line}: verdict must be 'typo' or "
                                     f"'inconsistent', not {self.verdict!r}")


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
    # The printed index (1-based) of the line `notes` transcribes (0: the line after the
    # last step, or 1 without steps), the line in words (default: the printed matrix), and
    # the suggested fix in one short expression or sentence for the errata table ("":
    # made from the entries and readings).
    line: int = 0
    printed_text: str = ""
    fix: str = ""
    misprints: tuple[Misprint, ...] = ()

    def __post_init__(self):
        lines = [s.line for s in self.steps] + [self.final_line]
        if len(set(lines)) != len(lines):
            raise TranscriptionError(f"{self.id}: two transcriptions of one printed line "
                                     f"(lines {sorted(lines)}): merge them (Step.fix)")
        if any(s.factor_shapes for s in self.steps) and not self.factors:
            raise TranscriptionError(f"{self.id}: a line of factor shapes needs the factors "
                                     "(HandFormula.factors)")
        unknown = [m.line for m in self.misprints if m.line not in lines]
        if unknown:
            raise TranscriptionError(f"{self.id}: misprint of line(s) {unknown}, which no step or the "
                                     "final line transcribes")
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
    def final_line(self) -> int:
        """The printed index of the line `notes` transcribes."""
        if self.line:
            return self.line
        return max((s.line for s in self.steps), default=0) + 1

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
    # ~10× more than printing its common subexpressions once; use_imps=False: no walk of
    # the whole tree for SymPy's implemented_function (derive/ defines none: the
    # coefficients' closed forms come through `namespace`).
    return sp.lambdify(args, exprs, modules=[namespace, "numpy"], docstring_limit=0, cse=True,
                       use_imps=False)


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
    "TranscriptionError", "LazyBindings", "Reading", "Step", "Misprint", "Prose", "Factor", "Part", "Interpretation", "HandFormula",
    "NotesContext", "families", "all_formulas", "lambdify_closed_form",
]
