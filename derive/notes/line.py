"""The notes' hand formulas of §6 (line reprojection error), transcribed as printed.

Symbols are the notes': the world line L_w = [m_w; d_w] (eq 127), the pose R_cw, t
(X_c = R_cw·X_w + t), the camera-frame line L_c = [m_c; d_c] (eq 128), the intrinsics
f_x, f_y, c_x, c_y, the projected line l = [l_1, l_2, l_3] (eq 129), the observed end
points x_s = [x_s, y_s, 1], x_e = [x_e, y_e, 1] (eq 131; their components are named in
eq 145), the orthonormal representation U = [u_1 u_2 u_3], W = [[w_1, −w_2], [w_2, w_1]]
(eqs 133–134) and its SO(2) angle θ (the nomenclature's θ ∈ R). Every reference is
derived by derive/kernel.py from derive/errors/line.py's kernels (the residual, its
intermediates, OrthonormalToPlucker, PluckerToOrthonormal, PluckerTransformSe3Left/Right)
or from lie.py / camera.py; nothing expected is typed in.

Levels. Each of those quantities is a sampled variable, and the samples are consistent
(the line is built from two points in front of the camera; see :func:`sample`). A
formula is compared in the variables it is written in (∂e/∂l in l, x_s, x_e; eq 133 in
U, w_1, w_2; …); the kernels' outputs are written in the same variables by keeping their
named intermediates (_l → l, _L_c → m_c, d_c, _L_w → m_w, d_w). Where a formula mixes
levels, its bindings rewrite the higher level in terms of the lower one, with the
definitions taken from the kernel (:func:`_level_bindings`).

The perturbation of δξ. §6 never says on which side δξ acts; the notes' pose updates
elsewhere are left ones (T ← Exp(δξ)·T, eq 77), so the stated reading is the left one
and the right one (T ← T·Exp(δξ)) is the alternative. δξ = [δω; δv], rotation first.
The line's update is U ← U·Exp(δθ), W ← W·R(δφ) (the text after eq 134; δ_θ = [δθ; δφ]).
"""

from __future__ import annotations

import functools

import numpy as np
import sympy as sp

from .. import camera, lie
from ..errors import line as kernels
from ..chain_rule import tangent_map
from ..kernel import DerivedKernel, JacobianSpec, KernelSpec, derive
from ..retractions import LINE_ORTHONORMAL, SE3_LEFT, Retraction
from . import (Factor, HandFormula, Interpretation, LazyBindings, Misprint, NotesContext, Part, Prose, Reading,
               Step)

FAMILY = "line"
SECTION = "6"

# --- the notes' symbols ------------------------------------------------------------
def _vec(names: str) -> sp.Matrix:
    return sp.Matrix(sp.symbols(names, real=True))


m_w, d_w = _vec("m_wx m_wy m_wz"), _vec("d_wx d_wy d_wz")
m_c, d_c = _vec("m_cx m_cy m_cz"), _vec("d_cx d_cy d_cz")
l = _vec("l_1 l_2 l_3")
f_x, f_y, c_x, c_y = sp.symbols("f_x f_y c_x c_y", real=True)
x_s, y_s, x_e, y_e = sp.symbols("x_s y_s x_e y_e", real=True)
w_1, w_2 = sp.symbols("w_1 w_2", real=True)
# A generic residual, Jacobian [J_θ, J_ξ] and increment [Δδ_θ; Δδ_ξ] for eqs 140 and 142
# (the algebra holds for any), and the printed H, b of eq 142's second line.
e_g = lie.vector_symbols("e_g", 2)
J_g = lie.matrix_symbols("J_g", 2, 10)
d_gen = lie.vector_symbols("dgen", 10)
H_s = lie.matrix_symbols("H", 3, 3)
b_s = lie.vector_symbols("b", 3)
theta = sp.Symbol("theta", real=True)               # the SO(2) angle of W (nomenclature)
U = lie.matrix_symbols("U", 3, 3)                   # the kernels' own U, R, t symbols
R = lie.matrix_symbols("R", 3, 3)
t = lie.vector_symbols("t", 3)
u1, u2, u3 = U[:, 0], U[:, 1], U[:, 2]
X_s = sp.Matrix([x_s, y_s, 1])                      # the homogeneous end points
X_e = sp.Matrix([x_e, y_e, 1])

# Printed symbols that stand for something else.
m_x, m_y, m_z, d_x, d_y, d_z = sp.symbols("m_x m_y m_z d_x d_y d_z", real=True)   # eq 127, 129
x_c, y_c = sp.symbols("x_c y_c", real=True)         # eq 147, defined nowhere
xs_l, xe_l = sp.symbols("x_s·l x_e·l", real=True)   # eq 145 prints "x_s l", "x_e l"

_W = sp.Matrix([[w_1, -w_2], [w_2, w_1]])           # eq 133's "with set"

_L_IN = lie.vector_symbols("L", 6)
_TO_NOTES = {
    **dict(zip(lie.vector_symbols("w", 2), (w_1, w_2))),
    **dict(zip(lie.vector_symbols("intrinsics", 4), (f_x, f_y, c_x, c_y))),
    **dict(zip(lie.vector_symbols("x_s", 2), (x_s, y_s))),
    **dict(zip(lie.vector_symbols("x_e", 2), (x_e, y_e))),
    **dict(zip(_L_IN, list(m_w) + list(d_w))),
}


def _let(name: str, n: int) -> list[sp.Symbol]:
    return [sp.Symbol(f"_{name}{i}", real=True) for i in range(n)]


# Named intermediates of the kernels, kept as the notes' quantities.
_LEVELS = {
    **dict(zip(_let("L_w", 6), list(m_w) + list(d_w))),
    **dict(zip(_let("L_c", 6), list(m_c) + list(d_c))),
    **dict(zip(_let("d_c", 3), d_c)),
    **dict(zip(_let("l", 3), l)),
}


# --- derivations (cached: the audit asks for each several times) -----------------------
@functools.cache
def _kernel(name: str) -> DerivedKernel:
    return derive(next(k for k in kernels.KERNELS if k.name == name))


def _notes_form(kernel: DerivedKernel, M: sp.Matrix) -> sp.Matrix:
    """M in the notes' symbols: named intermediates kept (_l → l, …), the others expanded."""
    definitions = dict(kernel.intermediates)
    for _ in range(len(definitions) + 1):
        inner = (M.free_symbols & definitions.keys()) - _LEVELS.keys()
        if not inner:
            break
        M = M.xreplace({s: definitions[s] for s in inner})
    return M.xreplace({**_LEVELS, **_TO_NOTES})


def _output(name: str, output: str) -> sp.Matrix:
    return sp.Matrix(_cached_output(name, output))


@functools.cache
def _cached_output(name: str, output: str) -> sp.ImmutableMatrix:
    kernel = _kernel(name)
    return sp.ImmutableMatrix(_notes_form(kernel, dict(kernel.outputs())[output]))


def _residual_kernel() -> DerivedKernel:
    return _kernel("LineReprojectionErrorSe3Left")


def _definition(name: str, n: int) -> sp.Matrix:
    """The line kernel's definition of intermediate _name (n entries), in its own symbols."""
    definitions = dict(_residual_kernel().intermediates)
    return sp.Matrix([definitions[s] for s in _let(name, n)])


def _gradient_of_objective(e, J, delta) -> sp.Matrix:
    """½ ∂/∂Δ ‖e + JΔ‖² as a column: the normal equations are "this = 0"."""
    res = e + J * delta
    return (res.T * res / 2).jacobian(delta).T


def _residual() -> sp.Matrix:
    """e as the kernel computes it, in l, x_s, x_e (eq 131)."""
    return _output("LineReprojectionErrorSe3Left", "e")


def _de_dl() -> sp.Matrix:
    """∂e/∂l: the kernel's residual differentiated in its intermediate l."""
    kernel = _residual_kernel()
    e = _notes_form(kernel, kernel.residual)
    return e.jacobian(list(l))


def _dl_dLc() -> sp.Matrix:
    """∂l/∂L_c: the kernel's definition of l differentiated in its intermediate L_c."""
    return _definition("l", 3).jacobian(_let("L_c", 6)).xreplace(_TO_NOTES)


def _line_intrinsics() -> sp.Matrix:
    """K_L = det(K)·K⁻ᵀ from camera.py's K (eq 130's claim)."""
    K = camera.intrinsics_matrix(sp.Matrix([f_x, f_y, c_x, c_y]))
    return (K.det() * K.inv().T).applyfunc(sp.factor)


def _transform_J_L() -> sp.Matrix:
    return _output("PluckerTransformSe3Left", "J_L")


def _transform_J_pose(side: str) -> sp.Matrix:
    return _output(f"PluckerTransformSe3{side}", "J_pose")


def _orthonormal_J_line() -> sp.Matrix:
    return _output("OrthonormalToPlucker", "J_line")


def _plucker_from_orthonormal() -> sp.Matrix:
    return _output("OrthonormalToPlucker", "L")


def _orthonormal_from_plucker() -> sp.Matrix:
    """diag(U, W) of PluckerToOrthonormal(L_w), W = [[w1, −w2], [w2, w1]] from its w."""
    kernel = _kernel("PluckerToOrthonormal")
    U_out = _notes_form(kernel, kernel.residual)
    w_out = _notes_form(kernel, kernel.values["w"])
    W_out = sp.Matrix([[w_out[0], -w_out[1]], [w_out[1], w_out[0]]])
    return sp.diag(U_out, W_out)


def _line_jacobians(side: str) -> sp.Matrix:
    """[J_θ | J_ξ] = [J_line | J_pose] of LineReprojectionErrorSe3<side> (2×10)."""
    name = f"LineReprojectionErrorSe3{side}"
    return _output(name, "J_line").row_join(_output(name, "J_pose"))


def _joint_retraction() -> Retraction:
    """(U, W, R, t) ⊞ [δθ; δφ; δξ]: the line's update and T ← Exp(δξ)·T together."""
    def apply(xs, d):
        return (LINE_ORTHONORMAL.apply(xs[:2], d[0:4, 0])
                + SE3_LEFT.apply(xs[2:], d[4:10, 0]))
    return Retraction(name="line_orthonormal_se3_left", dim=10, arity=4,
                      update="U ← U·Exp(δθ), W ← W·R(δφ), T ← Exp(δξ)·T", apply=apply)


@functools.cache
def _joint_kernel() -> DerivedKernel:
    spec = kernels.LINE_LEFT_KERNEL
    return derive(KernelSpec(
        name="LineJointJacobian", family=FAMILY, summary="audit reference", conventions="",
        section=SECTION, equations=(), inputs=spec.inputs, residual=spec.residual,
        residual_name="e",
        jacobians=(JacobianSpec("J", ("U", "w", "R", "t"), _joint_retraction(), "∂e/∂𝒳"),)))


def _joint_jacobian() -> sp.Matrix:
    kernel = _joint_kernel()
    return _notes_form(kernel, kernel.jacobians["J"])


def _chain(side: str) -> sp.Matrix:
    """Eq 144 with every factor derived: [∂e/∂l·∂l/∂L_c·∂L_c/∂L_w·∂L_w/∂δθ | ∂e/∂l·∂l/∂L_c·∂L_c/∂δξ]."""
    return sp.Matrix(_cached_chain(side))


@functools.cache
def _cached_chain(side: str) -> sp.ImmutableMatrix:
    front = _de_dl() * _dl_dLc()
    return sp.ImmutableMatrix(
        (front * _transform_J_L() * _orthonormal_J_line()).row_join(front * _transform_J_pose(side)))


@functools.cache
def _dLw_dU_blocks() -> sp.Matrix:
    """C with ∂L_w/∂[u1; u2; u3] = C ⊗ I₃ (L_w = [w1·u1; w2·u2] of OrthonormalToPlucker)."""
    L = _plucker_from_orthonormal()
    J = L.jacobian(list(u1) + list(u2) + list(u3))          # 6×9, U by columns
    C = sp.Matrix(2, 3, lambda i, j: J[3 * i, 3 * j])
    if J != sp.kronecker_product(C, sp.eye(3)):
        raise AssertionError("∂L_w/∂U is no longer a Kronecker product C ⊗ I₃")
    return C


def _dUW_ddelta() -> sp.Matrix:
    """∂(U, w)/∂δ_θ for the update U ← U·Exp(δθ), W ← W·R(δφ): U row-major, then w (11×4)."""
    U_in, w_in = lie.matrix_symbols("U", 3, 3), lie.vector_symbols("w", 2)
    return sp.Matrix.vstack(*tangent_map(LINE_ORTHONORMAL, [U_in, w_in])).xreplace(_TO_NOTES)


def _dLw_dUW() -> sp.Matrix:
    """∂L_w/∂(U, w), U row-major (6×11): with _dUW_ddelta its product is J_line."""
    U_in, w_in = lie.matrix_symbols("U", 3, 3), lie.vector_symbols("w", 2)
    L = kernels.plucker_from_orthonormal(U_in, w_in)
    return L.jacobian(list(U_in) + list(w_in)).xreplace(_TO_NOTES)


def _level_bindings() -> dict:
    """m_c, d_c, l in terms of the level below, as the line kernel defines them."""
    kernel = _residual_kernel()
    definitions = dict(kernel.intermediates)
    out = {}
    for name, n in (("L_c", 6), ("d_c", 3), ("l", 3)):
        for s in _let(name, n):
            out[_LEVELS[s]] = definitions[s].xreplace({**_LEVELS, **_TO_NOTES})
    return out


def _camera_line_bindings() -> dict:
    """m_c, d_c in R, t, m_w, d_w (for formulas mixing the two frames)."""
    bindings = _level_bindings()
    return {s: bindings[s] for s in list(m_c) + list(d_c)}


def _orthonormal_w_bindings() -> dict:
    """w_1, w_2 as PluckerToOrthonormal computes them from m_w, d_w, and θ = atan2(w_2, w_1)."""
    kernel = _kernel("PluckerToOrthonormal")
    w_out = _notes_form(kernel, kernel.values["w"])
    return {w_1: w_out[0], w_2: w_out[1], theta: sp.atan2(w_2, w_1)}


def _crop(builder, rows: slice, cols: slice):
    return lambda: sp.Matrix(builder())[rows, cols]


# --- the printed matrices ----------------------------------------------------------------
def _eq128_blocks() -> dict[str, sp.Matrix]:
    return {"top-left": R, "top-right": t.T * R, "bottom-left": sp.zeros(3, 3), "bottom-right": R}


def _eq128() -> sp.Matrix:
    b = _eq128_blocks()
    return sp.Matrix.vstack(sp.Matrix.hstack(b["top-left"], b["top-right"]),
                            sp.Matrix.hstack(b["bottom-left"], b["bottom-right"]))


def _eq129_K_L() -> sp.Matrix:
    return sp.Matrix([[f_y, 0, 0], [0, f_x, 0], [-f_y * c_x, -f_x * c_y, f_x * f_y]])


def _eq134_U() -> sp.Matrix:
    cross = m_w.cross(d_w)
    return sp.Matrix.hstack(m_w / m_w.norm(), d_w / d_w.norm(), cross / cross.norm())


def _eq134_W_last() -> sp.Matrix:
    nm, nd = m_w.norm(), d_w.norm()
    return sp.Matrix([[nm, nd], [-nd, nm]]) / sp.sqrt(nm**2 + nd**2)


def _eq145() -> sp.Matrix:
    n = sp.sqrt(l[0]**2 + l[1]**2)
    return sp.Matrix([[x_s - l[0] * xs_l / n, y_s - l[1] * xs_l / n, 1],
                      [x_e - l[0] * xe_l / n, y_e - l[1] * xe_l / n, 1]]) / n


def _eq146() -> sp.Matrix:
    return sp.Matrix([[f_y, 0, 0, 0], [f_x, 0, 0, 0], [1, 0, 0, 0]])


def _eq147() -> sp.Matrix:
    return sp.Matrix([[1, 0, -y_c], [0, 1, x_c], [0, 0, 0]])


def _eq148_factors() -> tuple[sp.Matrix, sp.Matrix]:
    Z = sp.zeros(2, 2)
    return (sp.Matrix([[1, 0, 0], [0, 1, 0]]),
            sp.Matrix.vstack(sp.Matrix.hstack(Z, -_W), sp.Matrix.hstack(_W, Z)))


def _eq148() -> sp.Matrix:
    first, second = _eq148_factors()
    return first * second


def _eq149() -> sp.Matrix:
    s, c = sp.sin(theta), sp.cos(theta)
    second = sp.Matrix([[-s, -c, 0], [c, -s, 0], [0, 0, 0], [0, 0, 0], [0, 0, -s], [0, 0, c]])
    return sp.diag(-R, R) * second


# --- readings shared by several formulas -----------------------------------------------
_LEFT = "T ← Exp(δξ)·T, the notes' pose update elsewhere (eq 77)"
_RIGHT = "T ← T·Exp(δξ)"

_TRANSFORM = Reading("∂L_c/∂L_w, the 6×6 line transform (PluckerTransformSe3Left's J_L)", _transform_J_L)


def _pose_factor(side: str, text: str, convention: str = "") -> Reading:
    return Reading(f"∂L_c/∂δξ for {text} (PluckerTransformSe3{side}'s J_pose)",
                   lambda: _transform_J_pose(side), convention=convention)


def _shape_text(M: sp.Matrix) -> str:
    return f"{M.shape[0]}×{M.shape[1]}"


def _printed_chain_remark() -> str:
    """Why the printed factors of eqs 145–149 cannot be multiplied (from their shapes)."""
    first, second = _eq148_factors()
    return (f"With the printed factors the chain cannot be formed: eq 145 is {_shape_text(_eq145())}, "
            f"eq 146 {_shape_text(_eq146())}, eq 147 {_shape_text(_eq147())}, eq 148 a "
            f"{_shape_text(first)} times a {_shape_text(second)} matrix and eq 149 "
            f"{_shape_text(_eq149())}; eq 144 is therefore evaluated with each factor as it is "
            "defined (derived), and eqs 145–149 are audited one by one.")


# --- the formulas --------------------------------------------------------------------
FORMULAS = (
    HandFormula(
        family=FAMILY, equation="127", section="6", quantity="L",
        notes_name=r"\mathcal{L}",
        notes=lambda: sp.Matrix([m_x, m_y, m_z, d_x, d_y, d_z]),
        bindings=dict(zip((m_x, m_y, m_z, d_x, d_y, d_z), list(m_w) + list(d_w))),
        claim=Reading("[m; d] in the order the line kernels use (L[0:3] the moment, L[3:6] the "
                      "direction: the input of PluckerToOrthonormal / PluckerTransformSe3Left)",
                      lambda: sp.Matrix(_L_IN).xreplace(_TO_NOTES)),
        remarks=("Eq 127 fixes notation; what is checked is the order [m; d], the one every kernel "
                 "of derive/errors/line.py reads.",)),
    HandFormula(
        family=FAMILY, equation="128", section="6.1", quantity="T_cw",
        notes_name=r"\mathcal{T}_{cw}",
        notes=_eq128, stated_shape=(6, 6),
        claim=_TRANSFORM,
        parts=tuple(
            Part(f"the {where} block {text}", lambda where=where: _eq128_blocks()[where],
                 _crop(_transform_J_L, rows, cols))
            for where, text, rows, cols in (
                ("top-left", "R_cw", slice(0, 3), slice(0, 3)),
                ("top-right", "tᵀR_cw", slice(0, 3), slice(3, 6)),
                ("bottom-left", "0", slice(3, 6), slice(0, 3)),
                ("bottom-right", "R_cw", slice(3, 6), slice(3, 6)))),
        remarks=("The stated size ∈ R^{6×6} is the nomenclature's.",
                 "The top-right block tᵀR_cw is a 1×3 row where the 3×3 [t]×R_cw belongs; the text "
                 "after eq 129 writes the hat as n^∧, so tᵀ may be an extraction of t^∧ = [t]× — read "
                 "that way the block would be right.",
                 "The bottom-left 0 is taken as the 3×3 zero block its place forces.")),
    HandFormula(
        family=FAMILY, equation="129", section="6.1", quantity="l",
        notes_name=r"l_c",
        notes=lambda: _eq129_K_L() * sp.Matrix([m_x, m_y, m_z]),
        bindings=dict(zip((m_x, m_y, m_z), m_c)),
        claim=Reading("l = K_L·m_c as the line kernel computes it", lambda: _definition("l", 3)
                      .xreplace({**_LEVELS, **_TO_NOTES})),
        steps=(Step("form 1, the middle term K_L·m_c with camera.py's K_L = det(K)·K⁻ᵀ", line=1, notes=
                    lambda: _line_intrinsics() * m_c),),
        remarks=("The printed components m_x, m_y, m_z are m_c's, as the middle term K_L·m_c says.",)),
    HandFormula(
        family=FAMILY, equation="130", section="6.1", quantity="K_L",
        notes_name=r"\mathcal{K}_L",
        notes=_eq129_K_L, stated_shape=(3, 3),
        claim=Reading("det(K)·K⁻ᵀ for camera.py's K = [[f_x, 0, c_x], [0, f_y, c_y], [0, 0, 1]]",
                      _line_intrinsics),
        remarks=("The K of the text before it is not square (prose finding line.prose.k-before-130); "
                 "the formula is audited with camera.py's K, the intrinsic matrix eq 130's entries "
                 "belong to.",
                 "The text's 𝒫 = [det(N)N⁻ᵀ | n^∧N] for P = K[I | 0] gives [det(K)K⁻ᵀ | 0], so d drops "
                 "out of l, as eq 146's zero block says.")),
    HandFormula(
        family=FAMILY, equation="131", section="6.2", quantity="e",
        notes_name=r"\mathbf{e}_l",
        notes=lambda: sp.Matrix([X_s.dot(l), X_e.dot(l)]) / sp.sqrt(l[0]**2 + l[1]**2),
        claim=Reading("e as LineReprojectionErrorSe3Left computes it from l", _residual),
        remarks=("The end points x_s, x_e are used as the homogeneous [x_s, y_s, 1], [x_e, y_e, 1] "
                 "(the notes do not say; eq 145's entries x_s, y_s, 1 do); x_sᵀl_c is then a scalar.",
                 "Printed as the bracket [d_s, d_e] and stated ∈ R², it is read as the 2-vector.")),
    HandFormula(
        family=FAMILY, equation="133", section="6.3", quantity="m_d",
        notes_name=r"[\mathbf{m}_w \mid \mathbf{d}_w]",
        notes=lambda: U * sp.Matrix([[w_1, 0], [0, w_2], [0, 0]]),
        claim=Reading("[m_w | d_w] = OrthonormalToPlucker(U, W) as a 3×2 matrix",
                      lambda: _plucker_from_orthonormal().reshape(2, 3).T),
        remarks=("It holds for the representative with |L_w| = 1 that (U, W) encodes; the QR of a "
                 "given [m_w | d_w] gives the triangular factor diag(|m_w|, |d_w|) (its (1, 2) entry "
                 "m_wᵀd_w/|m_w| is 0 by the Klein constraint), which eq 134 normalises to (w_1, w_2).",
                 "The sentence says L_w is obtained through QR; it is (U, W) that is obtained.")),
    HandFormula(
        family=FAMILY, equation="134", section="6.3", quantity="U_W",
        notes_name=r"\mathrm{diag}(\mathbf{U}, \mathbf{W})",
        notes=lambda: sp.diag(_eq134_U(), _eq134_W_last()),
        bindings=LazyBindings(_orthonormal_w_bindings),
        claim=Reading("diag(U, W) of PluckerToOrthonormal(L_w), W = [[w_1, −w_2], [w_2, w_1]] as eq 133 "
                      "sets it", _orthonormal_from_plucker),
        line=3, steps=(Step("line 1, U = [u_1 u_2 u_3] = [m_w/|m_w|, d_w/|d_w|, (m_w × d_w)/|m_w × d_w|]",
                            _eq134_U, rows=(0, 3), cols=(0, 3)),
                       Step("W's first form [[w_1, −w_2], [w_2, w_1]] (w_1, w_2 as PluckerToOrthonormal "
                    "computes them)", line=2, notes=lambda: sp.diag(_eq134_U(), _W)),),
        index_note=("U and W are compared as one 5×5 matrix diag(U, W): W's entries are [3,3]–[4,4]; W "
                    "is compared in its last printed form, in |m_w| and |d_w|."),
        remarks=("The last form is Wᵀ = R(−θ): its off-diagonal signs are swapped against the "
                 "equation's own first two forms.",
                 "W's middle form [[cos θ, −sin θ], [sin θ, cos θ]] is the first with w_1 = cos θ, "
                 "w_2 = sin θ, which defines θ.",
                 "The equation names both U and W R(θ), and the update after it writes U ← U·R(θ), "
                 "W ← W·R(θ): the SO(3) rotation of a vector θ and the SO(2) rotation of an angle θ "
                 "share one symbol. As an update (U ← U·Exp(δθ), W ← W·R(δφ)) it is the kernels' "
                 "(LINE_ORTHONORMAL).")),
    HandFormula(
        family=FAMILY, equation="135", section="6.3", quantity="L_w",
        notes_name=r"\mathcal{L}_w",
        notes=lambda: (w_1 * u1.T).row_join(w_2 * u2.T),
        claim=Reading("L_w = OrthonormalToPlucker(U, W), a 6-vector like eq 127's [mᵀ : dᵀ]ᵀ",
                      _plucker_from_orthonormal),
        alternatives=(Reading("L_wᵀ, the transposed 6-vector", lambda: _plucker_from_orthonormal().T,
                              convention="transposed"),),
        remarks=("It agrees with the QR of eq 133 (m_w = w_1·u_1, d_w = w_2·u_2); eq 127 writes the "
                 "outer ᵀ that this print drops.",)),
    HandFormula(
        family=FAMILY, equation="137", section="6.4", quantity="E_term",
        notes_name=r"\mathbf{e}_{l,ij}^\top\mathbf{e}_{l,ij}",
        notes=lambda: _residual().T * _residual(),
        printed_text="arg min Σ_iΣ_j e_{l,ij}ᵀe_{l,ij}",
        claim=Reading("one term ‖e_l‖² of E_l (eq 136), e_l the kernel's residual",
                      lambda: sp.Matrix([[_residual().dot(_residual())]])),
        steps=(Step("line 1, 𝒳* = arg min E_l(𝒳)", None, renames="𝒳*, the minimiser of E_l (eq 136)"),
               Step("line 2, arg min Σ_iΣ_j ‖e_{l,ij}‖²",
                    lambda: sp.Matrix([[sum(v**2 for v in _residual())]]))),
        index_note="Every line is compared by the objective of one term (i, j), a 1×1 matrix."),
    HandFormula(
        family=FAMILY, equation="140", section="6.4", quantity="e_linearised",
        notes_name=r"\mathbf{e}_l(\mathcal{X} + \Delta\mathcal{X})",
        notes=lambda: e_g + J_g[:, 0:4] * d_gen[0:4, 0] + J_g[:, 4:10] * d_gen[4:10, 0],
        printed_text="e_l + ∂e_l/∂δ_θ Δδ_θ + ∂e_l/∂δ_ξ Δδ_ξ",
        claim=Reading("e_l + J·Δ𝒳, the first-order expansion with J = ∂e_l/∂𝒳 = [J_θ, J_ξ] for "
                      "Δ𝒳 = [Δδ_θ; Δδ_ξ] (4 + 6), for any e_l ∈ R² and J ∈ R^{2×10}",
                      lambda: e_g + J_g * d_gen),
        steps=(Step("line 1, e_l(𝒳) + JΔ𝒳", lambda: e_g + J_g * d_gen),
               Step("line 2, e_l(𝒳) + J_θΔδ_θ + J_ξΔδ_ξ",
                    lambda: e_g + J_g[:, 0:4] * d_gen[0:4, 0] + J_g[:, 4:10] * d_gen[4:10, 0])),
        index_note="A generic e_l, J = [J_θ, J_ξ] and increments at random values; each line is the "
                   "2-vector it prints."),
    HandFormula(
        family=FAMILY, equation="142", section="6.4", quantity="normal_equations",
        notes_name=r"\mathbf{H}\Delta\mathcal{X}^* = -\mathbf{b}",
        notes=lambda: H_s * d_gen[0:3, 0] + b_s,
        printed_text="HΔ𝒳* = −b, compared as HΔ𝒳* + b",
        # eq 26's H = JᵀΩJ with Ω = I (eq 137); b as line 1 uses it (see the misprint)
        bindings={**dict(zip(H_s, J_g[:, 0:3].T * J_g[:, 0:3])), **dict(zip(b_s, J_g[:, 0:3].T * e_g))},
        misprints=(Misprint(2, "inconsistent",
                            "b is used as the column Jᵀe of line 1 (HΔ𝒳* is a column), against eq 26's "
                            "definition b = eᵀΩJ, a 1×n row (b·Δx is a scalar there)"),),
        claim=Reading("½∂/∂Δ𝒳 ‖e + JΔ𝒳‖² (eq 141's objective, one term) as a column",
                      lambda: _gradient_of_objective(e_g, J_g[:, 0:3], d_gen[0:3, 0])),
        steps=(Step("line 1, JᵀJΔ𝒳* = −Jᵀe, compared as JᵀJΔ𝒳* + Jᵀe",
                    lambda: J_g[:, 0:3].T * J_g[:, 0:3] * d_gen[0:3, 0] + J_g[:, 0:3].T * e_g),),
        fix="b = JᵀΩe (the transpose of eq 26's eᵀΩJ), so that HΔ𝒳* = −b is a column equation",
        index_note="A generic J (2×3), e and Δ𝒳* at random values (the algebra does not depend "
                   "on the sizes): the normal equations are compared as functions of Δ𝒳*."),
    HandFormula(
        family=FAMILY, equation="143", section="6.4.1", quantity="J",
        notes_name=r"\mathbf{J}",
        notes=lambda: _line_jacobians("Left"),
        claim=Reading("∂e_l/∂𝒳, 𝒳 = [δ_θ, δ_ξ] updated together (U ← U·Exp(δθ), W ← W·R(δφ), "
                      f"{_LEFT})", _joint_jacobian),
        index_note="Columns 0–3 are J_θ (δθ, δφ), columns 4–9 J_ξ (δω, δv).",
        remarks=("J_θ and J_ξ are taken by their definitions, ∂e_l/∂δ_θ and ∂e_l/∂δ_ξ (the kernel's "
                 "J_line and J_pose).",)),
    HandFormula(
        family=FAMILY, equation="144", section="6.4.1", quantity="J",
        notes_name=r"[\mathbf{J}_\theta, \mathbf{J}_\xi]",
        notes=lambda: _chain("Left"),
        bindings=LazyBindings(_camera_line_bindings),
        claim=Reading(f"[J_line | J_pose] of LineReprojectionErrorSe3Left ({_LEFT})",
                      lambda: _line_jacobians("Left")),
        alternatives=(Reading(f"[J_line | J_pose] of LineReprojectionErrorSe3Right ({_RIGHT})",
                              lambda: _line_jacobians("Right"), convention="right perturbation"),),
        factors=(
            Factor("∂e_l/∂l (eq 145)", (2, 3), _de_dl),
            Factor("∂l/∂L_c (eq 146)", (3, 6), _dl_dLc),
            Factor("∂L_c/∂L_w (eq 147)", (3, 3), _transform_J_L),
            Factor("∂L_w/∂δ_θ (eq 148)", (2, 4), _orthonormal_J_line),
            Factor("∂L_c/∂δ_ξ (eq 149)", (6, 1), lambda: _transform_J_pose("Left")),
        ),
        index_note="Columns 0–3 are J_θ (δθ, δφ), columns 4–9 J_ξ (δω, δv).",
        line=2, printed_text="J_ξ = ∂e_l/∂l·∂l/∂L_c·∂L_c/∂δ_ξ (columns 4–9), compared beside line 1's J_θ",
        steps=(Step("line 1, J_θ = ∂e_l/∂l·∂l/∂L_c·∂L_c/∂L_w·∂L_w/∂δ_θ",
                    lambda: _chain("Left")[:, 0:4], cols=(0, 4)),),
        remarks=(_printed_chain_remark(),)),
    HandFormula(
        family=FAMILY, equation="145", section="6.4.1", quantity="de_dl",
        notes_name=r"\partial\mathbf{e}_l/\partial l",
        notes=_eq145, stated_shape=(2, 3),
        claim=Reading("∂e/∂l of the line kernel's residual (eq 131) in its intermediate l", _de_dl),
        interpretations=(
            Interpretation(xs_l, X_s.dot(l), "the printed x_s l (two 3-vectors side by side) can only be "
                                             "the product x_sᵀl"),
            Interpretation(xe_l, X_e.dot(l), "likewise x_e l"),
        ),
        remarks=("∂/∂l_1 of x_sᵀl/√(l_1² + l_2²) is (x_s − l_1·x_sᵀl/(l_1² + l_2²))/√(l_1² + l_2²): the "
                 "print divides by √(l_1² + l_2²) where l_1² + l_2² belongs; with x_sᵀl read as the "
                 "distance d_s = x_sᵀl/√(l_1² + l_2²) of eq 131 the entries would be right. Column 2, "
                 "the 1/√(l_1² + l_2²), is right.",)),
    HandFormula(
        family=FAMILY, equation="146", section="6.4.1", quantity="dl_dLc",
        notes_name=r"\partial l/\partial\mathcal{L}_c",
        notes=_eq146, stated_shape=(3, 6),
        claim=Reading("∂l/∂L_c = [K_L, 0₃ₓ₃] of the line kernel", _dl_dLc),
        alternatives=(Reading("the first four columns of ∂l/∂L_c = [K_L, 0₃ₓ₃]",
                              _crop(_dl_dLc, slice(0, 3), slice(0, 4)),
                              convention="the printed columns against the first four derived ones"),),
        remarks=("The middle form [K_L 0₃ₓ₃] is right; the explicit matrix is not it: column 0 holds "
                 "f_y, f_x, 1 (K_L's diagonal, with 1 for f_x·f_y) and K_L's other entries are missing.",)),
    HandFormula(
        family=FAMILY, equation="147", section="6.4.1", quantity="dLc_dLw",
        notes_name=r"\partial\mathcal{L}_c/\partial\mathcal{L}_w",
        notes=_eq147, stated_shape=(3, 3),
        claim=_TRANSFORM,
        alternatives=(Reading("the top-left 3×3 block ∂m_c/∂m_w = R_cw of ∂L_c/∂L_w",
                              _crop(_transform_J_L, slice(0, 3), slice(0, 3)),
                              convention="the printed 3×3 against the derived top-left block"),),
        interpretations=(
            Interpretation(x_c, t[0], "x_c is defined nowhere; read as t_x, which the middle form "
                                      "−[t]× has at the place x_c is printed (the verdict does not "
                                      "depend on it)"),
            Interpretation(y_c, t[1], "likewise y_c as t_y"),
        ),
        remarks=("The middle form [I₃ₓ₃ −[t]×] is 3×6, and its label J_SE(3)(L_c) names a pose "
                 "Jacobian; ∂L_c/∂L_w is the line transform itself, [[R_cw, [t]×R_cw], [0, R_cw]].",)),
    HandFormula(
        family=FAMILY, equation="148", section="6.4.1", quantity="dLw_ddtheta",
        notes_name=r"\partial\mathcal{L}_w/\partial\delta_{\theta}",
        notes=_eq148, stated_shape=(2, 4),
        claim=Reading("∂L_w/∂δ_θ for U ← U·Exp(δθ), W ← W·R(δφ) (OrthonormalToPlucker's J_line)",
                      _orthonormal_J_line),
        parts=(
            Part("the first factor ∂L_w/∂R read in 3×3 blocks (∂L_w/∂[u_1; u_2; u_3] = C ⊗ I₃)",
                 lambda: _eq148_factors()[0], _dLw_dU_blocks),
            Part("the first factor ∂L_w/∂R as ∂L_w/∂(U, w), U row by row",
                 lambda: _eq148_factors()[0], _dLw_dUW),
            Part("the second factor ∂R/∂δ_θ as ∂(U, w)/∂δ_θ",
                 lambda: _eq148_factors()[1], _dUW_ddelta),
        ),
        index_note="Entries index the part they are listed with.",
        remarks=("W in the second factor is eq 133's [[w_1, −w_2], [w_2, w_1]] and its zero blocks are "
                 "2×2, so the factor is 4×4 and cannot multiply the 2×3 first one.",
                 "Derived: ∂L_w/∂δ_θ = [[0, −w_1·u_3, w_1·u_2, −w_2·u_1], [w_2·u_3, 0, −w_2·u_1, "
                 "w_1·u_2]] — 2×4 in 3-vector blocks, 6×4 in entries.")),
    HandFormula(
        family=FAMILY, equation="149", section="6.4.1", quantity="dLc_ddxi",
        notes_name=r"\partial\mathcal{L}_c/\partial\delta_{\xi}",
        notes=_eq149, stated_shape=(6, 1),
        bindings={theta: sp.atan2(w_2, w_1)},
        claim=_pose_factor("Left", _LEFT),
        alternatives=(
            _pose_factor("Right", _RIGHT, convention="right perturbation"),
            Reading(f"the rotation columns (δω) of ∂L_c/∂δξ for {_LEFT}",
                    _crop(lambda: _transform_J_pose("Left"), slice(0, 6), slice(0, 3)),
                    convention="the printed 6×3 against the derived rotation columns"),
            Reading(f"the rotation columns (δω) of ∂L_c/∂δξ for {_RIGHT}",
                    _crop(lambda: _transform_J_pose("Right"), slice(0, 6), slice(0, 3)),
                    convention="right perturbation; the printed 6×3 against the rotation columns"),
        ),
        remarks=("θ is the SO(2) angle of W (the nomenclature's θ ∈ R, cos θ = w_1, sin θ = w_2), the "
                 "only θ the notes define; a pose Jacobian does not depend on the line's W at all.",
                 "Its label J_SO(3)(L_c) and ∂L_c/∂R·∂R/∂δξ leave out the translation: the derived "
                 "factor is [[−[m_c]×, −[d_c]×], [−[d_c]×, 0]] for the left perturbation.")),
)


# --- valid sample points ------------------------------------------------------------------
def _rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    """n proper rotations, angles in [0.2, 3] rad (Rodrigues)."""
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = rng.uniform(0.2, 3.0, size=(n, 1, 1))
    K = np.zeros((n, 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    K = K - np.transpose(K, (0, 2, 1))
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def sample(rng: np.random.Generator, n: int) -> dict[sp.Symbol, np.ndarray]:
    """n consistent points of every level, from a segment in front of the camera.

    Two camera-frame points P, Q with depth in [2, 6] and a random pose (R, t) give the
    world points Rᵀ(P − t), Rᵀ(Q − t); each frame's line is [p × (q − p); q − p] of its
    own two points (no transform formula is used), both scaled by the one factor that
    makes |L_w| = 1, the representative (U, W) encodes. (U, W) is then the frame
    [m/|m|, d/|d|, m×d/|m×d|] and (|m|, |d|); l = det(K)·K⁻ᵀ·m_c numerically, f_x ≠ f_y,
    and the observed end points are P, Q projected with a few pixels of noise.
    """
    Rn = _rotations(rng, n)
    tn = rng.normal(scale=1.5, size=(n, 3))
    P = np.stack([rng.uniform(-1.5, 1.5, n), rng.uniform(-1, 1, n), rng.uniform(2, 6, n)], axis=1)
    Q = np.stack([rng.uniform(-1.5, 1.5, n), rng.uniform(-1, 1, n), rng.uniform(2, 6, n)], axis=1)
    Pw = np.einsum("nji,nj->ni", Rn, P - tn)
    Qw = np.einsum("nji,nj->ni", Rn, Q - tn)
    mw, dw = np.cross(Pw, Qw - Pw), Qw - Pw
    mc, dc = np.cross(P, Q - P), Q - P
    scale = np.sqrt(np.sum(mw**2, axis=1) + np.sum(dw**2, axis=1))[:, None]
    mw, dw, mc, dc = mw / scale, dw / scale, mc / scale, dc / scale
    nm, nd = np.linalg.norm(mw, axis=1), np.linalg.norm(dw, axis=1)
    cross = np.cross(mw, dw)
    Un = np.stack([mw / nm[:, None], dw / nd[:, None],
                   cross / np.linalg.norm(cross, axis=1)[:, None]], axis=2)
    fx, cx, cy = rng.uniform(400, 800, n), rng.uniform(300, 340, n), rng.uniform(220, 260, n)
    fy = fx * rng.uniform(0.8, 1.25, n)
    Kn = np.zeros((n, 3, 3))
    Kn[:, 0, 0], Kn[:, 1, 1], Kn[:, 0, 2], Kn[:, 1, 2], Kn[:, 2, 2] = fx, fy, cx, cy, 1.0
    K_L = np.linalg.det(Kn)[:, None, None] * np.transpose(np.linalg.inv(Kn), (0, 2, 1))
    ln = np.einsum("nij,nj->ni", K_L, mc)

    def pixels(X):
        p = np.einsum("nij,nj->ni", Kn, X)
        return p[:, :2] / p[:, 2:] + rng.normal(scale=2.0, size=(n, 2))

    xs, xe = pixels(P), pixels(Q)
    values = {f_x: fx, f_y: fy, c_x: cx, c_y: cy, w_1: nm, w_2: nd,
              x_s: xs[:, 0], y_s: xs[:, 1], x_e: xe[:, 0], y_e: xe[:, 1]}
    for i in range(3):
        values.update({m_w[i]: mw[:, i], d_w[i]: dw[:, i], m_c[i]: mc[:, i], d_c[i]: dc[:, i],
                       l[i]: ln[:, i], t[i]: tn[:, i]})
        for j in range(3):
            values[U[i, j]] = Un[:, i, j]
            values[R[i, j]] = Rn[:, i, j]
    # Drawn last, so that adding them changed no earlier draw (eqs 140, 142).
    for symbol in list(e_g) + list(J_g) + list(d_gen):
        values[symbol] = rng.normal(size=n)
    return values


CONTEXT = NotesContext(
    bindings=lambda: {},
    sample=sample,
    latex_names={
        **{s: rf"m_{{w,{a}}}" for s, a in zip(m_w, "xyz")},
        **{s: rf"d_{{w,{a}}}" for s, a in zip(d_w, "xyz")},
        **{s: rf"m_{{c,{a}}}" for s, a in zip(m_c, "xyz")},
        **{s: rf"d_{{c,{a}}}" for s, a in zip(d_c, "xyz")},
        **{s: f"l_{i + 1}" for i, s in enumerate(l)},
        f_x: "f_x", f_y: "f_y", c_x: "c_x", c_y: "c_y", x_s: "x_s", y_s: "y_s", x_e: "x_e",
        y_e: "y_e", w_1: "w_1", w_2: "w_2", theta: r"\theta", x_c: "x_c", y_c: "y_c",
        xs_l: r"\mathbf{x}_s l", xe_l: r"\mathbf{x}_e l",
    },
)

# --- misstatements outside the numbered equations ------------------------------------
PROSE = (
    Prose("plucker-dof", "6",
          "This line representation has scale ambiguity (up to scale), so it has 5 degrees of "
          "freedom (and §6.3: the Klein quadric constraint mᵀd = 0 \"implies 5 degrees of "
          "freedom\")",
          "a line in space has 4 degrees of freedom: the 6 Plücker coordinates less 1 for the scale "
          "and 1 for the Klein constraint mᵀd = 0 (§6.3 itself calls 4 the minimum, and the "
          "orthonormal update (U, W) ← (U·Exp(δθ), W·R(δφ)) has 3 + 1)",
          "up to scale, [m; d] has 5 parameters; with mᵀd = 0 a line has 4 degrees of freedom"),
    Prose("k-before-130", "6.1",
          "when K = [[f_x, c_x], [f_y, c_y], [1]], the following equation is derived",
          "as printed K is not square (rows of 2, 2 and 1 entries) and has no inverse; eq 130's "
          "det(K)·K⁻ᵀ needs the intrinsic matrix of the nomenclature (the zeros are missing)",
          "K = [[f_x, 0, c_x], [0, f_y, c_y], [0, 0, 1]]"),
    Prose("qr-yields", "6.3",
          "When a line L_w = [m_wᵀ : d_wᵀ]ᵀ in the world is given, L_w can be obtained through QR "
          "decomposition as follows",
          "L_w is what is given; the QR decomposition of [m_w | d_w] (eq 133) yields its "
          "orthonormal representation (U, W)",
          "(U, W) can be obtained from L_w through QR decomposition"),
    Prose("argmin-over-the-minimiser", "6.4",
          "𝒳* = arg min_{𝒳*} E_l(𝒳) (eqs 137, 138 and 141: every arg min is taken over 𝒳*)",
          "arg min ranges over the variable of the objective, 𝒳; 𝒳* is its result. Written under "
          "arg min, the minimiser is both the bound variable and the value, and E_l(𝒳) does not depend on "
          "𝒳* at all",
          "𝒳* = arg min_𝒳 E_l(𝒳) (and arg min over 𝒳 in eqs 138, 141)"),
)
