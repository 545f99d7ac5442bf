"""A user's hand formulas, audited by the engine that audits the notes' (derive/audit/).

A family file (derive/families.py) may set ``HAND_FORMULAS``: a tuple of
:class:`HandFormulaSpec`, each one hand-written formula (from a paper, a report, code
being replaced) for one output of one of the file's kernels — usually a Jacobian. The
formula is a function written like the residual: it takes the kernel's inputs by name,
each a SymPy Matrix of symbols (a scalar is a 1×1 Matrix: ``d[0]``), and returns a
Matrix of the output's shape.

:func:`notes_module` turns a loaded family into what derive/notes/<family>.py is for a
project family: ``FAMILY``, ``FORMULAS`` (derive.notes.HandFormula, one per
HandFormulaSpec) and ``CONTEXT`` (derive.notes.NotesContext), so that
derive.audit.audit_module judges both with the same comparisons, verdicts and evidence.
Each formula's stated reading (the claim) is its output as derive() derives it; each
kernel named in ``alternatives`` adds a reading (the same output of that kernel: another
perturbation or convention of the same residual), which makes a formula that holds only
there a ``convention``. A finding's id is ``<family>.<kernel>.<output>``; its
``references`` text is cited where the notes' findings cite an equation.

The points: a rotation input is the Cayley map of a sampled vector (rational, exactly
orthogonal, angles in [0.2, 2.5] rad), a quaternion input the inverse stereographic map
of one (rational, exactly unit); every other input is sampled by
derive/verify/samplers.py within its declared domain, and only points inside the domains
of the kernels concerned are kept. A formula's rotation and quaternion entries are bound
to those rational maps (formula bindings), so the exact check knows RᵀR = I and |q| = 1;
except where the formula or a reading has a square root: the radicand would become a
rational function too large to reduce, so there the entries stay free symbols (sampled
with the same values), and the finding says so. A transcription that cannot be judged (unknown kernel
or output, a result of another shape, a symbol that is not an input) is a SpecError of
one line naming the file, the kernel and the field.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Callable

import numpy as np
import sympy as sp

from .spec import SpecError

ANGLES = (0.2, 2.5)          # rotation angles of the points (rad): away from the series
                             # switches at 0 (lambdify_closed_form) and from π
MAX_BATCHES = 50             # rejection sampling: batches drawn before giving up


@dataclass(frozen=True)
class HandFormulaSpec:
    """One hand-written formula of a user's family, for `slamjac audit`: `kernel` names a
    KernelSpec of the file's KERNELS, `output` one of its outputs (a Jacobian such as
    "J_pose", or the residual), `formula` computes it from the kernel's inputs by name
    (SymPy matrices, as the residual function receives them) and returns a Matrix of
    the output's shape. `references` says where it comes from (a paper and equation,
    a document): it is cited in the finding. `alternatives` names other kernels of the
    family with the same inputs and output whose value the formula may equal instead
    (the other perturbation: verdict `convention`). `remarks` are added to the
    finding's explanation."""

    kernel: str
    output: str
    formula: Callable[..., sp.Matrix]
    references: str = ""
    alternatives: tuple[str, ...] = ()
    remarks: tuple[str, ...] = field(default=())


@functools.cache
def _hand_formula_class():
    """derive.notes.HandFormula with a user formula's fields and id (imported late:
    the notes package needs SymPy and the kernels, a family file only the API)."""
    from .notes import HandFormula

    @dataclass(frozen=True)
    class UserFormula(HandFormula):
        kernel: str = ""
        output: str = ""
        references: str = ""
        alternative_kernels: tuple[str, ...] = ()

        @property
        def id(self) -> str:
            return f"{self.family}.{self.kernel}.{self.output}"

    return UserFormula


def _fail(where: str, kernel: str | None, what: str, message: str):
    who = f"kernel {kernel}, " if kernel else ""
    raise SpecError(f"{where}: {who}{what}: {message}")


def _describe(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _shape(s) -> str:
    return "×".join(map(str, s))


def _signature(spec) -> tuple:
    return tuple((i.name, i.kind, tuple(i.shape)) for i in spec.inputs)


def _reading(derived, output: str, convention: str = ""):
    from .notes import Reading
    spec = derived.spec
    label = f"the derived {output} of {spec.name}"
    jac = next((j for j in spec.jacobians if j.name == output), None)
    if jac is not None:
        label += f" ({', '.join(jac.wrt)} by {jac.retraction.name})"
    matrix = sp.ImmutableMatrix(derived.expand_intermediates(sp.Matrix(dict(derived.outputs())[output])))
    return Reading(label, lambda: sp.Matrix(matrix), convention=convention), matrix


def _has_square_roots(*matrices) -> bool:
    return any(p.exp.is_Rational and p.exp.q == 2
               for M in matrices for e in M for p in sp.sympify(e).atoms(sp.Pow))


def _parametrised(spec) -> dict:
    """{symbol: rational expression} of the kernel's rotation (Cayley) and quaternion
    (inverse stereographic) inputs in their sampled parameters."""
    out = {}
    for inp in spec.inputs:
        if inp.kind in PARAMETRISED:
            form = PARAMETRISED[inp.kind]([_parameter(inp.name, k) for k in range(3)])
            out.update(zip(inp.symbols(), form))
    return out


def _printed(spec, derived, hand: HandFormulaSpec, where: str, what: str) -> sp.Matrix:
    """The hand formula's matrix in the kernel's input symbols, checked."""
    try:
        value = hand.formula(**{name: sp.Matrix(M) for name, M in derived.symbols.items()})
        printed = sp.Matrix(value)
    except SpecError as exc:
        _fail(where, spec.name, what, str(exc))
    except Exception as exc:                       # the user's code: one line
        _fail(where, spec.name, what, f"raised {_describe(exc)} while building it (it takes the "
                                      f"kernel's inputs by name, SymPy matrices: a scalar s is s[0])")
    want = dict(derived.outputs())[hand.output].shape
    if printed.shape != want:
        _fail(where, spec.name, what, f"is {_shape(printed.shape)}, but {hand.output} is "
                                      f"{_shape(want)}")
    inputs = {s for M in derived.symbols.values() for s in M}
    stray = sorted((s.name for s in printed.free_symbols - inputs), key=str)
    if stray:
        _fail(where, spec.name, what, f"symbol(s) {', '.join(stray)} are not inputs of the kernel "
                                      f"(write it in the inputs it receives: "
                                      f"{', '.join(derived.symbols)})")
    bad = next((b for b in (sp.zoo, sp.nan, sp.oo, -sp.oo) if any(sp.sympify(e).has(b) for e in printed)), None)
    if bad is not None:
        _fail(where, spec.name, what, f"is not finite symbolically ({bad} in an entry)")
    return printed


def formulas(module, where: str) -> tuple:
    """The family's HAND_FORMULAS as derive.notes.HandFormula objects, checked (the
    module doc); () when it sets none."""
    from .kernel import derive
    hands = getattr(module, "HAND_FORMULAS", ())
    if not isinstance(hands, (tuple, list)):
        _fail(where, None, "HAND_FORMULAS", f"must be a tuple of HandFormulaSpec, got "
                                            f"{type(hands).__name__}")
    kernels = {k.name: k for k in module.KERNELS}
    UserFormula = _hand_formula_class()
    out, seen = [], set()
    for k, hand in enumerate(hands):
        if not isinstance(hand, HandFormulaSpec):
            _fail(where, None, f"HAND_FORMULAS[{k}]", f"is a {type(hand).__name__}, not a HandFormulaSpec")
        if not isinstance(hand.kernel, str) or hand.kernel not in kernels:
            _fail(where, str(hand.kernel), f"HAND_FORMULAS[{k}].kernel", f"{hand.kernel!r} is not a "
                  f"kernel of the family ({', '.join(kernels)})")
        spec = kernels[hand.kernel]
        derived = derive(spec)
        outputs = dict(derived.outputs())
        what = f"hand formula {hand.output}"
        if not isinstance(hand.output, str) or hand.output not in outputs:
            _fail(where, spec.name, f"HAND_FORMULAS[{k}].output", f"{hand.output!r} is not an output of "
                                                                 f"the kernel ({', '.join(outputs)})")
        if (hand.kernel, hand.output) in seen:
            _fail(where, spec.name, what, "is given twice")
        seen.add((hand.kernel, hand.output))
        for name, kind in (("references", str), ("alternatives", tuple), ("remarks", tuple)):
            if not isinstance(getattr(hand, name), kind):
                _fail(where, spec.name, f"{what} {name}", f"must be a {kind.__name__}, got "
                                                          f"{type(getattr(hand, name)).__name__}")
        if not all(isinstance(r, str) for r in hand.remarks):
            _fail(where, spec.name, f"{what} remarks", "must be a tuple of text")
        printed = _printed(spec, derived, hand, where, what)
        alternatives = []
        for alt in hand.alternatives:
            other = kernels.get(alt) if isinstance(alt, str) else None
            if other is None or other is spec:
                _fail(where, spec.name, f"{what} alternatives", f"{alt!r} is not another kernel of the family")
            other_derived = derive(other)
            if (_signature(other) != _signature(spec) or hand.output not in dict(other_derived.outputs())
                    or dict(other_derived.outputs())[hand.output].shape != printed.shape):
                _fail(where, spec.name, f"{what} alternatives", f"kernel {alt} has other inputs, or no "
                                                                f"{hand.output} of the same shape")
            retraction = next((j.retraction.name for j in other.jacobians if j.name == hand.output), "")
            alternatives.append(_reading(other_derived, hand.output,
                                         convention=f"kernel {alt}" + (f", {retraction}" if retraction else "")))
        claim = _reading(derived, hand.output)
        references = hand.references.strip()
        remarks = [f"Reference: {references}."] if references else []
        # Rotations and quaternions are exact only through their rational parametrisation;
        # under a square root that makes the radicands rational functions the exact check
        # cannot reduce in reasonable time, so there their entries stay free symbols.
        bindings = _parametrised(spec)
        if bindings and _has_square_roots(printed, claim[1], *(m for _, m in alternatives)):
            bindings = {}
            free = [i for i in spec.inputs if i.kind in PARAMETRISED]
            remarks.append(f"With square roots, the exact check takes the entries of "
                           f"{', '.join(i.name for i in free)} as free symbols (it does not use "
                           + " or ".join(sorted({"RᵀR = I" if i.kind == "rotation" else "|q| = 1"
                                                 for i in free})) + ").")
        out.append(UserFormula(
            family=module.FAMILY, equation="", section="", quantity=hand.output,
            notes_name=f"{spec.name}.{hand.output}", notes=lambda M=printed: M,
            claim=claim[0], alternatives=tuple(r for r, _ in alternatives), bindings=bindings,
            remarks=tuple(remarks) + tuple(hand.remarks),
            kernel=spec.name, output=hand.output, references=references,
            alternative_kernels=tuple(hand.alternatives)))
    return tuple(out)


# --- the points -----------------------------------------------------------------------------
def _parameter(name: str, k: int) -> sp.Symbol:
    # a double underscore: never an input's symbol (a letter first) nor a let() one (one _)
    return sp.Symbol(f"__{name}_param{k}", real=True)


def _cayley(c) -> sp.Matrix:
    C = sp.Matrix([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
    return sp.eye(3) + 2 * (C + C * C) / (1 + sum(x * x for x in c))


def _stereographic(s) -> sp.Matrix:
    n = sum(x * x for x in s)
    return sp.Matrix([1 - n, *(2 * x for x in s)]) / (1 + n)


PARAMETRISED = {"rotation": _cayley, "quaternion": _stereographic}


def _numeric(fn, values: np.ndarray) -> np.ndarray:
    """fn (of a list of 3 SymPy-free floats) row by row: (n, 3) → (n, …)."""
    return np.stack([np.array(fn([float(v) for v in row]), dtype=float).reshape(-1) for row in values])


def context(module, hand_formulas, where: str):
    """The NotesContext of a family's hand formulas (the module doc): bindings of the
    rotations and quaternions, and points inside the kernels' domains."""
    from .notes import NotesContext
    from .verify.domain import compile_domain
    from .verify.samplers import sample_input
    names = {f.kernel for f in hand_formulas} | {k for f in hand_formulas for k in f.alternative_kernels}
    specs = [k for k in module.KERNELS if k.name in names]
    inputs: dict[str, object] = {}
    for spec in specs:
        for inp in spec.inputs:
            seen = inputs.setdefault(inp.name, inp)
            if (seen.kind, tuple(seen.shape)) != (inp.kind, tuple(inp.shape)):
                _fail(where, spec.name, f"input {inp.name}", f"is a {inp.kind} {_shape(inp.shape)} here "
                      f"but a {seen.kind} {_shape(seen.shape)} in another kernel with hand formulas: "
                      "give them different names to audit them together")
    params = {inp.name: [_parameter(inp.name, k) for k in range(3)]
              for inp in inputs.values() if inp.kind in PARAMETRISED}
    masks = [m for m in (compile_domain(s) for s in specs) if m is not None]
    to_matrix = {name: sp.lambdify(p, list(PARAMETRISED[inputs[name].kind](p)), "math")
                 for name, p in params.items()}

    def draw(rng: np.random.Generator, n: int):
        points, values = {}, {}
        for inp in inputs.values():
            if inp.name in params:
                axis = rng.normal(size=(n, 3))
                axis /= np.linalg.norm(axis, axis=1, keepdims=True)
                angle = rng.uniform(*ANGLES, size=(n, 1))
                # Cayley: |c| = tan(θ/2); stereographic: |s| = tan(θ/4) for q = [cos θ/2, sin θ/2·axis]
                p = axis * np.tan(angle / (2 if inp.kind == "rotation" else 4))
                points.update({s: p[:, k] for k, s in enumerate(params[inp.name])})
                x = _numeric(lambda row, f=to_matrix[inp.name]: f(*row), p).reshape(n, *inp.shape)
            else:
                x = sample_input(inp.kind, inp.shape, n, rng, inp.domain)
            values[inp.name] = x       # the entries are sampled too (a formula may not bind them)
            flat = x.reshape(n, -1)
            points.update({s: flat[:, k] for k, s in enumerate(inp.symbols())})
        return points, values

    def sample(rng: np.random.Generator, n: int):
        kept, have = [], 0
        for _ in range(MAX_BATCHES):
            points, values = draw(rng, max(n, 8))
            ok = np.ones(max(n, 8), dtype=bool)
            for mask in masks:
                ok &= mask({name: values[name] for name in values})
            if ok.any():
                kept.append({s: v[ok] for s, v in points.items()})
                have += int(ok.sum())
            if have >= n:
                return {s: np.concatenate([b[s] for b in kept])[:n] for s in kept[0]}
        _fail(where, None, "HAND_FORMULAS", f"only {have} sample points met the domains of the "
                                            f"kernels {', '.join(s.name for s in specs)}")

    return NotesContext(bindings=dict, sample=sample)


def notes_module(module, where: str):
    """A loaded family file as a notes module (FAMILY, FORMULAS, CONTEXT, PROSE) for
    derive.audit.audit_module, or None when it sets no HAND_FORMULAS."""
    built = formulas(module, where)
    if not built:
        return None
    return SimpleNamespace(FAMILY=module.FAMILY, FORMULAS=built, CONTEXT=context(module, built, where),
                           PROSE=())


__all__ = ["HandFormulaSpec", "formulas", "context", "notes_module"]
