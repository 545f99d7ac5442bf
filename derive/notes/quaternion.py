"""The notes' hand formulas of §8.1 (Jacobian of a unit quaternion), transcribed as printed.

Symbols are the notes': the Hamilton quaternion q = [w, x, y, z] = [w, v] and the point
X̃ = [X, Y, Z]; X̃' = q ⊗ X̃ ⊗ q* (eq 182), X̃ entering as the pure quaternion [0, X̃]
(eq 185). Every reference is derived by derive/kernel.py from
derive/errors/quaternion.py's QuaternionRotatePoint: X' itself, J_q (raw coefficients,
q ← q + δq), J_v (vector part, w held fixed), J_theta_left (q ← Exp(δθ) ⊗ q) and
J_theta_right (q ← q ⊗ Exp(δθ)). Nothing expected is typed in.

Readings at "q ≈ q1" (eq 186) evaluate both sides at q = [1, 0, 0, 0].
"""

from __future__ import annotations

import functools

import numpy as np
import sympy as sp

from .. import lie
from ..errors import quaternion as kernels
from ..kernel import DerivedKernel, derive
from . import HandFormula, NotesContext, Reading, Step

FAMILY = "quaternion"
SECTION = "8.1"

# --- the notes' symbols ------------------------------------------------------------
w, x, y, z = sp.symbols("w x y z", real=True)
X, Y, Z = sp.symbols("X Y Z", real=True)
q = sp.Matrix([w, x, y, z])
v = sp.Matrix([x, y, z])
X_t = sp.Matrix([X, Y, Z])                     # X̃

_TO_NOTES = {**dict(zip(lie.vector_symbols("q", 4), q)), **dict(zip(lie.vector_symbols("X", 3), X_t))}
_IDENTITY = {w: 1, x: 0, y: 0, z: 0}           # q1 = [1, 0, 0, 0] (eq 186)


@functools.cache
def _kernel() -> DerivedKernel:
    return derive(kernels.ROTATE_KERNEL)


def _output(name: str) -> sp.Matrix:
    kernel = _kernel()
    return kernel.expand_intermediates(dict(kernel.outputs())[name]).xreplace(_TO_NOTES)


# --- quaternion algebra as the notes write it ----------------------------------------------
def _pure(a: sp.Matrix) -> sp.Matrix:
    return sp.Matrix([0]).col_join(sp.Matrix(a))


def _vec(p: sp.Matrix) -> sp.Matrix:
    """The vector part of a quaternion (the scalar part of every line below is 0)."""
    return sp.Matrix(p[1:, 0])


def _mul(*factors) -> sp.Matrix:
    out = factors[0]
    for fac in factors[1:]:
        out = lie.quat_multiply(out, fac)
    return out


def _eq183() -> sp.Matrix:
    return w**2 * X_t + 2 * w * v.cross(X_t) + 2 * v.dot(X_t) * v - v.dot(v) * X_t


def _dX_dv_factored() -> sp.Matrix:
    """2(vᵀX̃·I + v·X̃ᵀ − X̃·vᵀ − w[X̃]×), eq 184's last line (and eq 186's first)."""
    return 2 * (v.dot(X_t) * sp.eye(3) + v * X_t.T - X_t * v.T - w * lie.hat(X_t))


def _dX_dw() -> sp.Matrix:
    return 2 * (w * X_t + v.cross(X_t))


def _eq187_explicit() -> sp.Matrix:
    return -2 * sp.Matrix([[0, -Z, Y], [Z, 0, -X], [-Y, X, 0]])


def _strict() -> sp.Matrix:
    """q ⊗ [0; X̃] ⊗ q* (eq 185's strict notation), all four components."""
    return _mul(q, _pure(X_t), lie.quat_conjugate(q))


def _flat(M: sp.Matrix) -> sp.Matrix:
    return sp.Matrix(list(M))          # row by row, as a column


def _eq185_reference() -> sp.Matrix:
    """[0; X̃'] of the rotation kernel, then ∂X̃'/∂w·∂w/∂v (row by row): what the w column adds to
    the Jacobian in v when q stays unit, w = √(1 − vᵀv), ∂w/∂v = −vᵀ/w (J_q's column 0 is ∂X̃'/∂w)."""
    return _pure(_output("X_rot")).col_join(_flat(_output("J_q")[:, 0] * (-v.T / w)))


def _at_identity(label: str, output: str, convention: str = "") -> Reading:
    return Reading(label, lambda: _output(output), convention=convention, bindings=_IDENTITY)


_J_THETA_AT_Q1 = (
    _at_identity("∂X̃'/∂δθ for q ← q ⊗ Exp(δθ) (local) at q = q1", "J_theta_right",
                 convention="rotation-vector perturbation, local"),
    _at_identity("∂X̃'/∂δθ for q ← Exp(δθ) ⊗ q (global) at q = q1", "J_theta_left",
                 convention="rotation-vector perturbation, global"),
)

# --- the formulas --------------------------------------------------------------------
FORMULAS = (
    HandFormula(
        family=FAMILY, equation="183", section="8.1", quantity="X_rot",
        notes_name=r"\tilde{\mathbf{X}}'",
        notes=_eq183,
        claim=Reading("X̃' = q ⊗ X̃ ⊗ q* (vector part) of the rotation kernel", lambda: _output("X_rot")),
        steps=(
            Step("line 1, q ⊗ X̃ ⊗ q*", lambda: _vec(_mul(q, _pure(X_t), lie.quat_conjugate(q)))),
            Step("line 2, (w + v) ⊗ X̃ ⊗ (w − v)", lambda: _vec(_mul(q, _pure(X_t), lie.quat_conjugate(q)))),
            Step("line 3, w²X̃ + w(v ⊗ X̃ − X̃ ⊗ v) − v ⊗ X̃ ⊗ v",
                 lambda: w**2 * X_t + w * _vec(_mul(_pure(v), _pure(X_t)) - _mul(_pure(X_t), _pure(v)))
                 - _vec(_mul(_pure(v), _pure(X_t), _pure(v)))),
            Step("line 4, w²X̃ + 2w(v × X̃) − [(−vᵀX̃ + v × X̃) ⊗ v]",
                 lambda: w**2 * X_t + 2 * w * v.cross(X_t)
                 - _vec(_mul(sp.Matrix([-v.dot(X_t)]).col_join(v.cross(X_t)), _pure(v)))),
            Step("line 5, w²X̃ + 2w(v × X̃) − [(−vᵀX̃)v + (v × X̃) ⊗ v]",
                 lambda: w**2 * X_t + 2 * w * v.cross(X_t)
                 - (-v.dot(X_t) * v + _vec(_mul(_pure(v.cross(X_t)), _pure(v))))),
            Step("line 6, w²X̃ + 2w(v × X̃) − [(−vᵀX̃)v − (v × X̃)ᵀv + (v × X̃) × v]", None,
                 garbled="cannot be formed as printed: it adds the scalar (v × X̃)ᵀv, the scalar part "
                         "of (v × X̃) ⊗ v, to 3-vectors (the scalar is identically 0)",
                 garbled_verdict="dimension", fix_label="the scalar (v × X̃)ᵀv dropped",
                 fix=lambda: w**2 * X_t + 2 * w * v.cross(X_t)
                 - (-v.dot(X_t) * v + v.cross(X_t).cross(v))),
            Step("line 7, w²X̃ + 2w(v × X̃) − [(−vᵀX̃)v + (vᵀv)X̃ − (vᵀX̃)v]",
                 lambda: w**2 * X_t + 2 * w * v.cross(X_t)
                 - (-v.dot(X_t) * v + v.dot(v) * X_t - v.dot(X_t) * v)),
        ),
        remarks=("The last line is the one compared; the quaternion products of lines 2–5 are "
                 "evaluated with lie.quat_multiply on pure quaternions and their vector parts kept.",)),
    HandFormula(
        family=FAMILY, equation="184", section="8.1", quantity="J_q",
        notes_name=r"\partial\tilde{\mathbf{X}}'/\partial\mathbf{q}",
        notes=lambda: _dX_dw().row_join(_dX_dv_factored()),
        claim=Reading("∂X̃'/∂[w, x, y, z] for the raw coefficients, q ← q + δq", lambda: _output("J_q")),
        steps=(Step("line 1, ∂X̃'/∂w = 2(wX̃ + v × X̃)", _dX_dw, cols=(0, 1)),
               Step("line 2 of ∂X̃'/∂v, −2w[X̃]× + 2(vᵀX̃·I + vX̃ᵀ) − 2X̃vᵀ",
                    lambda: _dX_dw().row_join(-2 * w * lie.hat(X_t) + 2 * (v.dot(X_t) * sp.eye(3) + v * X_t.T)
                                              - 2 * X_t * v.T)),),
        index_note=("The two printed parts are compared as one 3×4 matrix: column 0 is ∂X̃'/∂w, "
                    "columns 1–3 are ∂X̃'/∂v."),
        remarks=("Both parts hold for any q, unit or not; the text after the equation keeps only "
                 "∂X̃'/∂v (w held fixed).",)),
    HandFormula(
        family=FAMILY, equation="185", section="8.1", quantity="w_column",
        notes_name=r"[0; \tilde{\mathbf{X}}'],\ \partial\tilde{\mathbf{X}}'/\partial w",
        # Line 2, a sentence: "∂X̃'/∂w is going to be useless", i.e. dropping it loses nothing:
        # its contribution to the Jacobian is printed as zero (rows 4–12).
        notes=lambda: _strict().col_join(sp.zeros(9, 1)),
        line=2, printed_text="Then, ∂X̃'/∂w is going to be useless: what it adds is taken as 0 (rows 4–12)",
        claim=Reading("[0; X̃'] of the rotation kernel, then what the w column adds for a unit q, "
                      "∂X̃'/∂w·∂w/∂v = −∂X̃'/∂w·vᵀ/w (row by row), at the rotation q, as the line states "
                      "no condition", _eq185_reference),
        alternatives=(Reading("the same at q = q1 = [1, 0, 0, 0], the condition eq 186 introduces next "
                              "(there ∂w/∂v = 0)", _eq185_reference, bindings=_IDENTITY,
                              convention="linearised at q = q1, the condition of eq 186"),),
        steps=(Step("line 1, X̃' = q ⊗ X̃ ⊗ q* → [0; X̃'] = q ⊗ [0; X̃] ⊗ q*, strict notation", _strict,
                    rows=(0, 4)),),
        index_note=("Rows 0–3: the strict notation's quaternion [0; X̃'] (scalar part first); rows 4–12: "
                    "the 3×3 ∂X̃'/∂w·∂w/∂v row by row, which the sentence of line 2 says is of no use."),
        remarks=("The reason the text gives, X̃ entering as a pure quaternion, makes the scalar part of "
                 "q ⊗ [0; X̃] ⊗ q* zero; it says nothing about ∂X̃'/∂w = 2(wX̃ + v × X̃) (eq 184), which is "
                 "non-zero. Dropping it is harmless only where ∂w/∂v = −v/w vanishes, at q = q1.",)),
    HandFormula(
        family=FAMILY, equation="186", section="8.1", quantity="J_v",
        notes_name=r"\partial\tilde{\mathbf{X}}'/\partial\mathbf{v}|_{\mathbf{q}\approx\mathbf{q}_1}",
        notes=lambda: -2 * lie.hat(X_t),
        claim=_at_identity("∂X̃'/∂v (w held fixed) at q = q1 = [1, 0, 0, 0]", "J_v"),
        alternatives=_J_THETA_AT_Q1,
        steps=(Step("line 1, 2(vᵀX̃·I + vX̃ᵀ − X̃vᵀ − w[X̃]×) at q1", _dX_dv_factored),),
        remarks=("At q1, w is stationary on the unit sphere (∂w/∂v = −v/w = 0), so holding w fixed "
                 "costs nothing there; a rotation-vector update moves v by δθ/2 "
                 "(Exp(δθ) = [1, δθ/2] + O(|δθ|²)), hence the factor 2 against J_theta.",)),
    HandFormula(
        family=FAMILY, equation="187", section="8.1", quantity="J_v",
        notes_name=r"\partial\tilde{\mathbf{X}}'/\partial\mathbf{q}",
        notes=_eq187_explicit, stated_shape=(3, 3),
        claim=Reading("∂X̃'/∂v (w held fixed, the part eq 184's text keeps) at the rotation q, "
                      "as the box states no condition", lambda: _output("J_v")),
        alternatives=(
            _at_identity("∂X̃'/∂v (w held fixed) at q = q1 = [1, 0, 0, 0], eq 186's condition",
                         "J_v", convention="linearised at q = q1, the condition of eq 186 the box drops"),
        ) + _J_THETA_AT_Q1,
        steps=(Step("−2[X̃]×, the box's first form", line=1, notes=lambda: -2 * lie.hat(X_t)),),
        remarks=("The box names the result ∂X̃'/∂q; it is eq 186's ∂X̃'/∂v at q ≈ q1.",)),
)


# --- valid sample points ---------------------------------------------------------------
def sample(rng: np.random.Generator, n: int) -> dict[sp.Symbol, np.ndarray]:
    """n valid points: unit quaternions (uniform on S³) and points X̃ ~ N(0, 2²)."""
    qn = rng.normal(size=(n, 4))
    qn /= np.linalg.norm(qn, axis=1, keepdims=True)
    Xn = rng.normal(scale=2.0, size=(n, 3))
    values = {s: qn[:, k] for k, s in enumerate(q)}
    values.update({s: Xn[:, k] for k, s in enumerate(X_t)})
    return values


CONTEXT = NotesContext(bindings=lambda: {}, sample=sample)
