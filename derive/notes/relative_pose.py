"""The notes' hand formulas of §5 (relative pose error, pose-graph optimisation),
transcribed as printed.

Symbols are the notes': nodes x_i = [R_i t_i; 0 1], x_j, the measurement z_ij, the
prediction ẑ_ij = x_i⁻¹·x_j, the error e_ij = a (eq 121's substitution), an increment
Δξ = [Δw; Δv], J_r⁻¹ and J_r for the right Jacobian (inverse) of eqs 122–126, Ad (eq
117). Tangent vectors rotation first, ξ = [w; v], as the notes write ξ.

References are derived: the Jacobians by derive/kernel.py from
derive/errors/relative_pose.py's kernels (through its Lie-group rule); the right
tangents of eqs 120, 122 by plain differentiation of matrix entries (vee(E⁻¹·∂E), no
Lie identity); the updates by derive/retractions.py; Ad's defining identity (eq 117)
by conjugating ξ^ directly. J_r and J_r⁻¹ come from derive/lie.py (exact; checked
against finite differences of an independent Exp/Log in py_tests/test_se3.py).

Sampling keeps every check decidable symbolically: rotations are Cayley (Gibbs-vector)
rational functions, R(c) = I + 2([c]× + [c]×²)/(1 + cᵀc), exactly orthogonal as
rational functions, so RᵀR = I needs no simplification; the error e is sampled and
z_ij is bound to x_i⁻¹·x_j·Exp(e)⁻¹ (g2o's form: x_j·Exp(e)·x_i⁻¹), so E = Exp(e)
holds identically and every SeriesFunction has the one argument |w_e|².

Conventions the readings name:
* stated (eqs 111, 116): the left perturbation x ← Exp(Δξ)·x, under which eqs 116–125
  are derived;
* eqs 105–106: the right update x ← x·Exp(Δξ) the text states ("right multiplication …
  is applied");
* block order: ξ = [v; w] (translation first) for eq 126.
"""

from __future__ import annotations

import functools

import numpy as np
import sympy as sp

from .. import lie
from ..errors import relative_pose as kernels
from ..kernel import DerivedKernel, derive
from ..retractions import SE3_LEFT, SE3_RIGHT
from . import HandFormula, LazyBindings, Misprint, NotesContext, Prose, Reading, Step

FAMILY = "relative_pose"
SECTION = "5"

# --- symbols ------------------------------------------------------------------------
R_i, R_j, R_z = (lie.matrix_symbols(n, 3, 3) for n in ("R_i", "R_j", "R_ij"))   # the kernels' inputs
t_i, t_j, t_z = (lie.vector_symbols(n, 3) for n in ("t_i", "t_j", "t_ij"))
c_i, c_j = lie.vector_symbols("c_i", 3), lie.vector_symbols("c_j", 3)          # Cayley vectors
a = lie.vector_symbols("a", 6)                    # e_ij (eq 121: a = e_ij)
dxi = lie.vector_symbols("dxi", 6)                # Δξ
dxi_j = lie.vector_symbols("dxij", 6)             # Δξ_j where both increments appear
J_sym = lie.matrix_symbols("J", 6, 12)            # eq 104's J (any 6×12 matrix)
r_sym = lie.vector_symbols("r", 6)                # eq 104's e
Jr_inv = lie.matrix_symbols("Jrinv", 6, 6)        # the notes' 𝒥_r⁻¹ (of a, or of ξ)
Jr = lie.matrix_symbols("Jr", 6, 6)               # the notes' 𝒥_r
Jl_inv = lie.matrix_symbols("Jlinv", 6, 6)        # §5.2's 𝒥_l⁻¹

X_I, X_J, Z = (R_i, t_i), (R_j, t_j), (R_z, t_z)
_E_SYMBOLS = sp.Matrix([sp.Symbol(f"_e{k}", real=True) for k in range(6)])   # kernels' let("e")


def _inv(x):
    return lie.se3_inverse(x)


def _mul(*xs):
    out = xs[0]
    for x in xs[1:]:
        out = lie.se3_compose(out, x)
    return out


def _matrix(x) -> sp.Matrix:
    return lie.se3_matrix(*x)


def _ad(x) -> sp.Matrix:
    return lie.se3_adjoint(*x)


def _exp(xi):
    return lie.se3_exp(xi)


def _cayley(c) -> sp.Matrix:
    C = lie.hat(c)
    return sp.eye(3) + 2 * (C + C * C) / (1 + c.dot(c))


# --- derivations ----------------------------------------------------------------------
@functools.cache
def _kernel(name: str) -> DerivedKernel:
    return derive(next(k for k in kernels.KERNELS if k.name == name))


def _kernel_E():
    """The kernels' E = z⁻¹·(x_i⁻¹·x_j) (their let("E") intermediate), in the inputs."""
    k = _kernel(_LEFT)
    E_R = sp.Matrix(3, 3, lambda i, j: sp.Symbol(f"_E_R{i}{j}", real=True))
    E_t = sp.Matrix([sp.Symbol(f"_E_t{i}", real=True) for i in range(3)])
    return k.expand_intermediates(E_R), k.expand_intermediates(E_t)


def _jacobians(name: str) -> sp.Matrix:
    """[J_i | J_j] of a kernel, with its error intermediates shown as a."""
    k = _kernel(name)
    M = sp.Matrix.hstack(k.jacobians["J_i"], k.jacobians["J_j"])
    return M.xreplace(dict(zip(_E_SYMBOLS, a)))


def _right_tangent_by_entries(curve, params) -> sp.Matrix:
    """η with E(Δ) ≈ E(0)·Exp(η·Δ), by differentiating E's entries (no Lie identity):
    column k is vee(E(0)⁻¹·∂E/∂Δ_k) at Δ = 0."""
    E = curve(params)
    zero = {p: 0 for p in params}
    E0 = tuple(m.xreplace(zero) for m in E)
    cols = []
    for p in params:
        dE = tuple(m.diff(p).xreplace(zero).applyfunc(lambda e: sp.sympify(e).doit()) for m in E)
        cols.append(lie.se3_right_tangent(E0, dE))
    return sp.Matrix.hstack(*cols)


def _left_update(x, d):
    R, t = SE3_LEFT.apply(list(x), d)
    return R, t


def _right_update(x, d):
    R, t = SE3_RIGHT.apply(list(x), d)
    return R, t


def _eq120_reference() -> sp.Matrix:
    """[η_i | η_j] of E = z⁻¹·x_i⁻¹·x_j under x ← Exp(Δξ)·x, from the word rule of
    derive/chain_rule.py (py_tests/test_se3.py checks that rule against differentiating
    E's entries and against finite differences)."""
    from ..chain_rule import group_element, right_tangent
    from ..kernel import JacobianSpec
    x_i, x_j, z = (group_element(lie.SE3, *x) for x in (X_I, X_J, Z))
    E = z.inverse() * (x_i.inverse() * x_j)
    symbols = {"R_i": R_i, "t_i": t_i, "R_j": R_j, "t_j": t_j}
    cols = [right_tangent(E, JacobianSpec(n, w, SE3_LEFT, ""), symbols, [], sp.zeros(0, 6), {})
            for n, w in (("J_i", ("R_i", "t_i")), ("J_j", ("R_j", "t_j")))]
    return sp.Matrix.hstack(*cols)


def _exp_tangent(xi, coefficient) -> sp.Matrix:
    """η of Δ ↦ Exp(xi + coefficient·Δ) relative to Exp(xi), by entries. By the chain
    rule ∂Exp(xi + C·Δ)/∂Δ_k = Σ_j ∂Exp/∂ξ_j(xi)·C_jk: Exp's closed form is
    differentiated six times, never composed with C (which is much slower)."""
    xi = sp.Matrix(xi)
    E0 = _exp(xi)
    partials = [tuple(m.diff(x).applyfunc(lambda e: sp.sympify(e).doit()) for m in E0) for x in xi]
    cols = []
    for k in range(coefficient.shape[1]):
        dE = tuple(sum((partials[j][part] * coefficient[j, k] for j in range(6)),
                       sp.zeros(*E0[part].shape)) for part in range(2))
        cols.append(lie.se3_right_tangent(E0, dE))
    return sp.Matrix.hstack(*cols)


@functools.cache
def _bch_tangent_cached() -> sp.ImmutableMatrix:
    return sp.ImmutableMatrix(_exp_tangent(a, Jr_inv))


def _bch_tangent() -> sp.Matrix:
    """exp([a + J_r⁻¹Δ]×) by its right tangent in Δ (eqs 122 line 1, 123), built once."""
    return sp.Matrix(_bch_tangent_cached())


def _exp_times_exp_tangent(xi) -> sp.Matrix:
    D = lie.vector_symbols("_D", 6)
    return _right_tangent_by_entries(lambda p: _mul(_exp(xi), _exp(sp.Matrix(p))), list(D))


def _normal_equations() -> sp.Matrix:
    """[H | b] of min ½|e + J·Δ|²: the Hessian and the gradient at Δ = 0."""
    D = lie.vector_symbols("_D", 12)
    cost = ((r_sym + J_sym * D).T * (r_sym + J_sym * D))[0] / 2
    H = sp.hessian(cost, list(D))
    b = sp.Matrix([cost.diff(d) for d in D]).xreplace({d: 0 for d in D})
    return H.row_join(b).applyfunc(sp.expand)


def _first_order_jr_inverse(order_v_first: bool) -> sp.Matrix:
    """J_r(a)⁻¹ to first order in a = [w; v]; with order_v_first, the same map written
    for tangent vectors ordered [v; w] (P·M·P, P swapping the two blocks)."""
    M = lie.truncated_in_scale(lie.se3_right_jacobian_inverse, a, 1)
    if order_v_first:
        P = sp.zeros(6, 6)
        for k in range(3):
            P[k, 3 + k] = P[3 + k, k] = 1
        M = P * M * P
    return M


def _raw_parameters() -> list:
    """[R_i, t_i, R_j, t_j]'s entries (R row by row): the entries of x_i, x_j that vary."""
    return list(R_i) + list(t_i) + list(R_j) + list(t_j)


def _top_rows(x) -> sp.Matrix:
    """The 12 entries of a pose [R t; 0 1] that vary: R row by row, then t."""
    R, t = x
    return sp.Matrix(list(R) + list(t))


def _eq108_printed() -> sp.Matrix:
    """∂(z_ij⁻¹ẑ_ij)/∂[R_i, t_i, R_j, t_j] with ẑ_ij = x_i⁻¹·x_j (nomenclature), x = [R t; 0 1]."""
    return _top_rows(_mul(_inv(Z), _mul(_inv(X_I), X_J))).jacobian(_raw_parameters())


def _eq108_reference() -> sp.Matrix:
    """The same derivative of the kernels' own E (their let("E") intermediate)."""
    return _top_rows(_kernel_E()).jacobian(_raw_parameters())


def _eq121_printed() -> sp.Matrix:
    """[exp([a]×)exp([b]×); exp([a]×)exp([c]×)], the arguments of Log, with eq 121's b, c."""
    b = -_ad(_inv(X_J)) * dxi
    c = _ad(_inv(X_J)) * dxi_j
    return sp.Matrix.vstack(_matrix(_mul(_exp(a), _exp(b))), _matrix(_mul(_exp(a), _exp(c))))


def _eq121_reference() -> sp.Matrix:
    """The arguments of Log in e_ij(ξ_i + Δξ_i, ξ_j) and e_ij(ξ_i, ξ_j + Δξ_j) under the left
    perturbation x ← Exp(Δξ)·x (retraction se3_left), E = z_ij⁻¹·x_i⁻¹·x_j."""
    return sp.Matrix.vstack(_matrix(_mul(_inv(Z), _inv(_left_update(X_I, dxi)), X_J)),
                            _matrix(_mul(_inv(Z), _inv(X_I), _left_update(X_J, dxi_j))))


# --- the printed formulas ----------------------------------------------------------------
def _eq124_line1() -> sp.Matrix:
    """The coefficients of [Δξ_i; Δξ_j] in a + J_r⁻¹·b + J_r⁻¹·c, with eq 121's b and c."""
    b = -_ad(_inv(X_J)) * dxi
    c = _ad(_inv(X_J)) * dxi_j
    return (a + Jr_inv * b + Jr_inv * c).jacobian(list(dxi) + list(dxi_j))


def _eq126() -> sp.Matrix:
    w, v = a[0:3, 0], a[3:6, 0]
    return sp.eye(6) + (lie.hat(w).row_join(lie.hat(v))).col_join(sp.zeros(3, 3).row_join(lie.hat(w))) / 2


_Z_G2O = _mul(X_J, _exp(a), _inv(X_I))            # E = x_j⁻¹·z·x_i = Exp(a)
c_z = lie.vector_symbols("c_z", 3)
t_zf = lie.vector_symbols("t_zf", 3)
_FREE_Z = {**dict(zip(R_z, _cayley(c_z))), **dict(zip(t_z, t_zf))}   # z not tied to e
_Z_G2O_AT_ZERO = _mul(X_J, _inv(X_I))
_G2O_BINDINGS = {**dict(zip(R_z, _Z_G2O[0])), **dict(zip(t_z, _Z_G2O[1]))}
_LEFT = "RelativePoseErrorSe3Left"
_RIGHT = "RelativePoseErrorSe3Right"
_RIGHT_FORMS = ("Under eqs 105–106's right update x ← x·Exp(Δξ) the same error has J_i = "
                "−J_r⁻¹(e)·Ad_{x_j⁻¹·x_i} and J_j = J_r⁻¹(e) (kernel RelativePoseErrorSe3Right); under "
                "the left perturbation the notes derive with, J_i = −J_r⁻¹(e)·Ad_{x_j⁻¹} and "
                "J_j = J_r⁻¹(e)·Ad_{x_j⁻¹} (eq 125, kernel RelativePoseErrorSe3Left).")
_STATED_LEFT = Reading("x ⊞ Δξ = Exp(Δξ)·x, the left perturbation of eqs 111 and 116 under which eqs "
                       "116–125 are derived (retraction se3_left)",
                       lambda: _matrix(_left_update(X_I, dxi)))

FORMULAS = (
    HandFormula(
        family=FAMILY, equation="97", section="5", quantity="E_ij",
        notes_name=r"\mathbf{z}_{ij}^{-1}\mathbf{x}_i^{-1}\mathbf{x}_j",
        notes=lambda: _matrix(_mul(_inv(Z), _mul(_inv(X_I), X_J))),      # z⁻¹·ẑ
        claim=Reading("E_ij = z_ij⁻¹·ẑ_ij, ẑ_ij = x_i⁻¹·x_j, the group element whose Log the kernels "
                      "return (eq 114)", lambda: _matrix(_kernel_E())),
        remarks=("Eq 97 is the group-valued error (4×4); eqs 113–114 turn it into a 6-vector by Log.",)),
    HandFormula(
        family=FAMILY, equation="99", section="5", quantity="E_term",
        notes_name=r"\mathbf{e}_{ij}^\top\mathbf{e}_{ij}",
        notes=lambda: a.T * a,
        printed_text="arg min Σ_iΣ_j e_ijᵀe_ij",
        claim=Reading("one term ‖e_ij‖² of E (eq 98), e_ij = a (eq 121's a, the sampled error)",
                      lambda: sp.Matrix([[a.dot(a)]])),
        steps=(Step("line 1, x* = arg min E(x)", None, renames="x*, the minimiser of E (eq 98)"),
               Step("line 2, arg min Σ_iΣ_j ‖e_ij‖²", lambda: sp.Matrix([[sum(v**2 for v in a)]]))),
        index_note="Every line is compared by the objective of one term (i, j), a 1×1 matrix."),
    HandFormula(
        family=FAMILY, equation="102", section="5", quantity="e_linearised",
        notes_name=r"\mathbf{e}_{ij}(\mathbf{x}_i + \Delta\mathbf{x}_i, \mathbf{x}_j + \Delta\mathbf{x}_j)",
        notes=lambda: r_sym + J_sym[:, 0:6] * dxi + J_sym[:, 6:12] * dxi_j,
        printed_text="e_ij + ∂e_ij/∂x_i Δx_i + ∂e_ij/∂x_j Δx_j",
        claim=Reading("e + J_ij·[Δx_i; Δx_j], the first-order expansion with J_ij = ∂e_ij/∂[x_i, x_j] "
                      "(eq 107), for any e ∈ R⁶ and J_ij ∈ R^{6×12}",
                      lambda: r_sym + J_sym * dxi.col_join(dxi_j)),
        steps=(Step("line 1, e_ij + J_ij[Δx_i; Δx_j]", lambda: r_sym + J_sym * dxi.col_join(dxi_j)),
               Step("line 2, e_ij + J_iΔx_i + J_jΔx_j with J_ij = [J_i, J_j] (eq 107)",
                    lambda: r_sym + J_sym[:, 0:6] * dxi + J_sym[:, 6:12] * dxi_j)),
        index_note="A generic e, J_ij = [J_i, J_j] and increments at random values; each line is "
                   "the 6-vector it prints."),
    HandFormula(
        family=FAMILY, equation="104", section="5", quantity="normal_equations",
        notes_name=r"[\mathbf{J}^\top\mathbf{J}\,|\,\mathbf{J}^\top\mathbf{e}]",
        notes=lambda: (J_sym.T * J_sym).row_join(J_sym.T * r_sym).applyfunc(sp.expand),
        claim=Reading("[H | b] of min_Δ ½|e + J·Δ|² (Hessian, gradient at Δ = 0), "
                      "for e ∈ R⁶ and J = [J_i, J_j] ∈ R^{6×12}", _normal_equations),
        index_note="Columns 0–11 are H = JᵀJ, column 12 is b = Jᵀe.",
        line=1, steps=(Step("line 2, HΔx* = −b", None, renames="H = JᵀJ (eq 26's, Ω = I) and b = Jᵀe"),),
        misprints=(Misprint(2, "inconsistent",
                            "b is used as the column Jᵀe of line 1 (HΔx* is a column), against eq 26's "
                            "definition b = eᵀΩJ, a 1×n row (b·Δx is a scalar there)"),),
        fix="b = JᵀΩe (the transpose of eq 26's eᵀΩJ), so that HΔx* = −b is a column equation"),
    HandFormula(
        family=FAMILY, equation="105", section="5", quantity="update",
        fix="x ⊕ Δx* = exp([Δξ*]×)·x, the left update of eq 111 under which eqs 116–125 are derived",
        notes_name=r"\mathbf{x}\oplus\Delta\mathbf{x}^*",
        # ⊕ is composition (nomenclature), on the right ("right multiplication … is
        # applied", the sentence before), and Δx* = exp([Δξ*]×) (eq 112).
        notes=lambda: _matrix(_mul(X_I, _exp(dxi))),
        claim=_STATED_LEFT, on_mismatch="inconsistent",
        contradicts="eq 111's update x ← exp([Δξ*]×)·x and eq 116's left perturbation, under which "
                    "eqs 116–125 are derived",
        remarks=("⊕ read as the composition of the nomenclature, multiplied on the right as the "
                 "sentence before says, with Δx* = exp([Δξ*]×) (eq 112).", _RIGHT_FORMS)),
    HandFormula(
        family=FAMILY, equation="106", section="5", quantity="update",
        fix="x·Δx* → exp([Δξ*]×)·x (both lines), the left update of eq 111",
        notes_name=r"\mathbf{x}\exp([\Delta\xi^*]_\times)",
        notes=lambda: _matrix(_mul(X_I, _exp(dxi))),
        claim=_STATED_LEFT, on_mismatch="inconsistent",
        contradicts="eq 111's update x ← exp([Δξ*]×)·x and eq 116's left perturbation, under which "
                    "eqs 116–125 are derived",
        steps=(Step("line 1, x·Δx* with Δx* = exp([Δξ*]×) (eq 112)",
                    lambda: _matrix(_mul(X_I, _exp(dxi)))),),
        remarks=(_RIGHT_FORMS,)),
    HandFormula(
        family=FAMILY, equation="107", section="5.1", quantity="J_ij",
        notes_name=r"[\mathbf{J}_i, \mathbf{J}_j]",
        notes=lambda: sp.Matrix.hstack(J_sym[:, 0:6], J_sym[:, 6:12]),
        printed_text="[J_i, J_j], J_i = ∂e_ij/∂x_i, J_j = ∂e_ij/∂x_j",
        claim=Reading("∂e_ij/∂[x_i, x_j] for the increment [Δx_i; Δx_j] (eq 102's order), any J",
                      lambda: J_sym),
        steps=(Step("line 1, J_ij = ∂e_ij/∂x_ij", None, renames="J_ij, the Jacobian of e_ij in x_ij"),
               Step("line 2, ∂e_ij/∂[x_i, x_j]", None, renames="x_ij as the pair [x_i, x_j]")),
        index_note="Columns 0–5: ∂/∂x_i, 6–11: ∂/∂x_j."),
    HandFormula(
        family=FAMILY, equation="108", section="5.1", quantity="dE_draw",
        notes_name=r"\partial(\mathbf{z}_{ij}^{-1}\hat{\mathbf{z}}_{ij})/\partial[\mathbf{R}_i, \mathbf{t}_i, \mathbf{R}_j, \mathbf{t}_j]",
        notes=_eq108_printed,
        printed_text="∂/∂[R_i, t_i, R_j, t_j] (z_ij⁻¹ẑ_ij)",
        claim=Reading("∂E/∂[R_i, t_i, R_j, t_j] of the kernels' E = z_ij⁻¹·(x_i⁻¹·x_j) (their let(\"E\")), "
                      "the entries of the poses as parameters", _eq108_reference),
        bindings=_FREE_Z,
        steps=(Step("line 1, J_ij = ∂e_ij/∂[x_i, x_j] = ∂/∂[x_i, x_j](z_ij⁻¹ẑ_ij), e_ij = z_ij⁻¹ẑ_ij "
                    "(eq 97), ẑ_ij = x_i⁻¹x_j, the varying entries of x = [R t; 0 1] being R and t",
                    _eq108_printed),),
        index_note=("Rows: the 12 varying entries of E (R row by row, then t); columns: R_i (0–8, row by "
                    "row), t_i (9–11), R_j (12–20), t_j (21–23). x⁻¹ = [Rᵀ −Rᵀt; 0 1]."),
        remarks=("The raw-parameter Jacobian (R over-parametrised by 9 entries) that §5.1.1 then "
                 "replaces by the twist ξ (eq 110).",)),
    HandFormula(
        family=FAMILY, equation="111", section="5.1.1", quantity="update",
        line=5, printed_text='x ← Δx*·x → x ← exp([Δξ*]×)·x, the update',
        steps=(Step("line 1, e_ij(x_i, x_j) → e_ij(ξ_i, ξ_j)", None,
                    renames="the error as a function of the pose parameters ξ (x = exp([ξ]×), eq 109)"),
               Step("line 2, E(x) → E(ξ)", None, renames="the total error E as a function of ξ"),
               Step("line 3, e_ij(x_i, x_j) + J'_iΔx_i + J'_jΔx_j → e_ij(ξ_i, ξ_j) + J_iΔξ_i + J_jΔξ_j",
                    None, renames="the linearised error and its Jacobians J_i, J_j in the increments Δξ"),
               Step("line 4, HΔx* = −b → HΔξ* = −b", None,
                    renames="the normal equations' unknown Δξ* in place of Δx*")),
        notes_name=r"\exp([\Delta\xi^*]_\times)\mathbf{x}",
        notes=lambda: _matrix(_mul(_exp(dxi), X_I)),
        claim=_STATED_LEFT,
        alternatives=(Reading("x·Exp(Δξ), the right update eqs 105–106 state (retraction se3_right)",
                              lambda: _matrix(_right_update(X_I, dxi)), convention="eqs 105–106's update"),),
        remarks=("Only the last line (the update) claims something to compare; lines 1–4 rename the "
                 "variables.",)),
    HandFormula(
        family=FAMILY, equation="114", section="5.1.1", quantity="e",
        numeric_only=("Log of a product of three Cayley-parametrised poses: the difference is a rational function of nine parameters inside SO(3) Log's transcendental coefficients, whose reduction takes minutes"),
        notes_name=r"\mathrm{Log}(\mathbf{z}_{ij}^{-1}\hat{\mathbf{z}}_{ij})",
        notes=lambda: lie.se3_log(*_mul(_inv(Z), _mul(_inv(X_I), X_J))),
        # The residual in the kernel's own intermediates, which the bindings define: the
        # audit evaluates them one at a time (expanding them first is what is slow).
        claim=Reading("the kernels' residual e_ij (RelativePoseErrorSe3Left)",
                      lambda: _kernel(_LEFT).residual, bindings=LazyBindings(lambda: dict(_kernel(_LEFT).intermediates))),
        bindings=_FREE_Z,
        remarks=("ẑ_ij = x_i⁻¹·x_j (nomenclature); Log(·) is SE(3) → R⁶ with ξ = [w; v].",)),
    HandFormula(
        family=FAMILY, equation="115", section="5.1.1", quantity="E_ij",
        notes_name=r"\exp(-[\xi_i]_\times)\exp(-[\xi_j]_\times)\exp([\xi_j]_\times)",
        # Line 3 inside the Log, with exp([ξ_k]×) = x_k (the parameters of eq 109).
        notes=lambda: _matrix(_mul(_inv(X_I), _inv(X_J), X_J)),
        claim=Reading("z_ij⁻¹·x_i⁻¹·x_j, the argument of Log in line 2 and in eq 114",
                      lambda: _matrix(_mul(_inv(Z), _inv(X_I), X_J))),
        bindings=_FREE_Z,
        index_note=("The argument of Log is compared, 4×4; exp([ξ_k]×) is the node x_k. Line 3 "
                    "prints exp(−[ξ_i]×)exp(−[ξ_j]×)exp([ξ_j]×) = x_i⁻¹, where "
                    "z_ij⁻¹·x_i⁻¹·x_j = exp(−[ξ_ij]×)exp(−[ξ_i]×)exp([ξ_j]×) belongs."),
        steps=(Step("line 1, z_ij⁻¹·ẑ_ij with the prediction ẑ_ij = x_i⁻¹·x_j (eq 97)",
                    lambda: _matrix(_mul(_inv(Z), _inv(X_I), X_J))),
               Step("line 2, z_ij⁻¹·x_i⁻¹·x_j", lambda: _matrix(_mul(_inv(Z), _inv(X_I), X_J))),)),
    HandFormula(
        family=FAMILY, equation="116", section="5.1.1", quantity="E_ij",
        notes_name=r"\hat{\mathbf{z}}_{ij}^{-1}\mathbf{x}_i^{-1}\mathbf{x}_j",
        # Inside the Log at Δξ = 0 (the perturbations themselves: eqs 120, 124).
        notes=lambda: _matrix(_mul(_inv(_mul(_inv(X_I), X_J)), _inv(X_I), X_J)),
        claim=Reading("z_ij⁻¹·x_i⁻¹·x_j, the argument of Log in eqs 114–115",
                      lambda: _matrix(_mul(_inv(Z), _inv(X_I), X_J))),
        bindings=_FREE_Z,
        index_note=("The argument of Log at Δξ = 0 is compared, 4×4: it prints ẑ_ij⁻¹ (the "
                    "prediction, x_i⁻¹·x_j) where the measurement's z_ij⁻¹ belongs, which makes it "
                    "ẑ⁻¹ẑ = I. Its increments, x_i⁻¹·exp(−[Δξ_i]×) and exp([Δξ_j]×)·x_j, are the "
                    "left perturbation x ← exp([Δξ]×)·x; their first-order effect is checked in eqs "
                    "120, 124 and 125."),),
    HandFormula(
        family=FAMILY, equation="117", section="5.1.1", quantity="Ad",
        notes_name=r"[\mathrm{Ad}_\mathbf{T}\xi]_\times",
        # First order in ξ of both sides: exp([Ad_T ξ]×) ≈ I + [Ad_T ξ]× and T exp([ξ]×) T⁻¹.
        notes=lambda: lie.se3_hat(_ad(X_I) * dxi),
        claim=Reading("the first-order term of T·exp([ξ]×)·T⁻¹, T·ξ^·T⁻¹ (T = x_i)",
                      lambda: _matrix(X_I) * lie.se3_hat(dxi) * _matrix(_inv(X_I))),
        index_note=("Both sides to first order in ξ (4×4); Ad_T = [[R, 0], [[t]×R, R]] for "
                    "ξ = [w; v] (derive/lie.py), which the notes do not print."),),
    HandFormula(
        family=FAMILY, equation="118", section="5.1.1", quantity="Ad",
        notes_name=r"[\mathrm{Ad}_{\mathbf{T}^{-1}}\xi]_\times",
        notes=lambda: lie.se3_hat(_ad(_inv(X_I)) * dxi),
        claim=Reading("the first-order term of T⁻¹·exp([ξ]×)·T (T = x_i)",
                      lambda: _matrix(_inv(X_I)) * lie.se3_hat(dxi) * _matrix(X_I)),
        index_note="Both sides to first order in ξ (4×4)."),
    HandFormula(
        family=FAMILY, equation="119", section="5.1.1", quantity="Ad",
        notes_name=r"\mathbf{T}[\mathrm{Ad}_{\mathbf{T}^{-1}}\xi]_\times",
        notes=lambda: _matrix(X_I) * lie.se3_hat(_ad(_inv(X_I)) * dxi),
        claim=Reading("the first-order term of exp([ξ]×)·T, ξ^·T (T = x_i)",
                      lambda: lie.se3_hat(dxi) * _matrix(X_I)),
        index_note="Both sides to first order in ξ (4×4)."),
    HandFormula(
        family=FAMILY, equation="120", section="5.1.1", quantity="eta",
        notes_name=r"[-\mathrm{Ad}_{\mathbf{x}_j^{-1}}\,|\,\mathrm{Ad}_{\mathbf{x}_j^{-1}}]",
        # Line 2 of [1] and of [2]: E·exp(∓Ad_{x_j⁻¹}Δξ): the increments on the right.
        notes=lambda: (-_ad(_inv(X_J))).row_join(_ad(_inv(X_J))),
        claim=Reading("the right tangent η of E = z_ij⁻¹·x_i⁻¹·x_j under x ← Exp(Δξ)·x "
                      "(E(Δξ) ≈ E·Exp(η_i·Δξ_i + η_j·Δξ_j)), by derive/chain_rule.py's Lie-group rule",
                      _eq120_reference),
        index_note=("Lines [1] and [2] say E(Δξ) = E·exp([−Ad_{x_j⁻¹}Δξ_i]×) and "
                    "E·exp([Ad_{x_j⁻¹}Δξ_j]×); columns 0–5 are Δξ_i, 6–11 Δξ_j."),
        line=2, printed_text=("the second line of [1], Log(z_ij⁻¹x_i⁻¹x_j·exp(−Ad_{x_j⁻¹}Δξ_i)×), "
                              "compared beside line 4's (columns 6–11)"),
        steps=(Step("line 4, the second line of [2], Log(z_ij⁻¹x_i⁻¹x_j·exp(Ad_{x_j⁻¹}Δξ_j)×)",
                    lambda: _ad(_inv(X_J)), cols=(6, 12)),)
        + tuple(Step(f"line {n}, Log(ẑ_ij⁻¹x_i⁻¹{inc}x_j), the first line of [{k}]", None, garbled=(
            "prints ẑ_ij⁻¹ (the prediction x_i⁻¹·x_j) where the measurement's z_ij⁻¹ belongs, as eq "
            "116 does: at Δξ = 0 its argument is ẑ_ij⁻¹·ẑ_ij = I, not E_ij = z_ij⁻¹x_i⁻¹x_j; its "
            "increment is the left perturbation the next line moves to the right"))
            for n, k, inc in ((1, 1, "exp(−[Δξ_i]×)"), (3, 2, "exp([Δξ_j]×)"))),
        remarks=("The second lines of [1] and [2] print z_ij⁻¹; they are the ones compared.",)),
    HandFormula(
        family=FAMILY, equation="121", section="5.1.1", quantity="exp_products",
        numeric_only=("an identity between Exp(a)·Exp(∓Ad_{x_j⁻¹}Δξ) and z⁻¹x_i⁻¹Exp(∓Δξ)x_j with SE(3) "
                      "Exp's closed form of two different arguments (trigonometric in their norms); "
                      "the reduction takes minutes"),
        notes_name=r"\exp([\mathbf{a}]_\times)\exp([\mathbf{b}]_\times),\ \exp([\mathbf{a}]_\times)\exp([\mathbf{c}]_\times)",
        notes=_eq121_printed,
        line=2, printed_text="Log(exp([a]×)exp([c]×)) … [2] (rows 4–7), compared stacked under line 1",
        claim=Reading("the arguments of Log in e_ij(ξ_i + Δξ_i, ξ_j) and e_ij(ξ_i, ξ_j + Δξ_j) for the "
                      "left perturbation x ← Exp(Δξ)·x of eq 116 (retraction se3_left), exactly",
                      _eq121_reference),
        steps=(Step("line 1, Log(exp([a]×)exp([b]×)) … [1]", lambda: _eq121_printed()[0:4, :],
                    rows=(0, 4)),),
        index_note=("The arguments of Log are compared (two 4×4 poses, stacked), exactly, not to first "
                    "order: exp([a]×) = z_ij⁻¹x_i⁻¹x_j (a = e_ij, sampled; z_ij bound so that it holds), "
                    "b = −Ad_{x_j⁻¹}Δξ_i, c = Ad_{x_j⁻¹}Δξ_j (the bullets after eq 121)."),
        remarks=("Eq 121 substitutes into eq 120's second lines; the bullets' b and c hold exactly, as "
                 "x⁻¹·Exp(Δ)·x = Exp(Ad_{x⁻¹}Δ) (eq 118).",)),
    HandFormula(
        family=FAMILY, equation="122", section="5.1.1", quantity="bch_right",
        numeric_only=("the right tangent of Exp(a + J_r⁻¹(a)·Δξ) involves the derivative of Exp's closed form composed with J_r⁻¹'s; the reduction takes tens of seconds to minutes"),
        notes_name=r"\mathcal{J}_r^{-1},\ \mathcal{J}_r",
        # Line 1: exp(ξ)exp(Δξ) = exp(ξ + J_r⁻¹Δξ): the right tangent of the right side
        # must be Δξ (identity). Line 2: exp(ξ + Δξ) = exp(ξ)exp(J_rΔξ): J_r itself.
        notes=lambda: _bch_tangent().col_join(Jr),
        line=2, printed_text="exp([ξ + Δξ]×) = exp([ξ]×)exp([J_rΔξ]×) (rows 6–11), compared stacked under line 1",
        steps=(Step("line 1, exp([ξ]×)exp([Δξ]×) = exp([ξ + J_r⁻¹Δξ]×)", _bch_tangent, rows=(0, 6)),),
        claim=Reading("line 1: the right tangent of exp(ξ)·exp(Δξ), I; line 2: that of "
                      "exp(ξ + Δξ), both by differentiating entries",
                      lambda: _exp_times_exp_tangent(a).col_join(_exp_tangent(a, sp.eye(6)))),
        index_note=("Rows 0–5: line 1's right side exp([ξ + J_r⁻¹Δξ]×), as its right tangent "
                    "η (exp(ξ + J_r⁻¹Δξ) ≈ exp(ξ)exp(η·Δξ)), against the left side's (the identity); "
                    "rows 6–11: line 2's J_r against the right tangent of exp([ξ + Δξ]×). ξ is "
                    "sampled as a."),
        remarks=("Line 2 prints \\text{Delta}\\xi for Δξ.",)),
    HandFormula(
        family=FAMILY, equation="123", section="5.1.1", quantity="bch_right",
        numeric_only=("the same identity as eq 122's first line, equally slow to reduce"),
        notes_name=r"\mathcal{J}_r^{-1}",
        notes=_bch_tangent,
        claim=Reading("the right tangent of exp([a]×)·exp([b]×) in b, I (by entries)",
                      lambda: _exp_times_exp_tangent(a)),
        line=1, printed_text="Log(exp([a]×)exp([b]×)) = Log(exp([a + J_r⁻¹b]×))",
        steps=(Step("line 2, = a + J_r⁻¹b, [1]", _bch_tangent),
               Step("line 3, Log(exp([a]×)exp([c]×)) = Log(exp([a + J_r⁻¹c]×)), line 1 with c for b",
                    _bch_tangent),
               Step("line 4, = a + J_r⁻¹c, [2]", _bch_tangent)),
        index_note=("exp([a + J_r⁻¹b]×) is compared through its right tangent in b (as eq 122 "
                    "line 1); [1] and [2] are the same statement with b and c.")),
    HandFormula(
        family=FAMILY, equation="124", section="5.1.1", quantity="J",
        line=2,
        notes_name=r"[-\mathcal{J}_r^{-1}\mathrm{Ad}_{\mathbf{x}_j^{-1}}\,|\,\mathcal{J}_r^{-1}\mathrm{Ad}_{\mathbf{x}_j^{-1}}]",
        notes=lambda: (-Jr_inv * _ad(_inv(X_J))).row_join(Jr_inv * _ad(_inv(X_J))),
        claim=Reading("[∂e/∂Δξ_i | ∂e/∂Δξ_j] for x ← Exp(Δξ)·x (RelativePoseErrorSe3Left)",
                      lambda: _jacobians(_LEFT)),
        alternatives=(Reading("[∂e/∂Δξ_i | ∂e/∂Δξ_j] for eqs 105–106's x ← x·Exp(Δξ) "
                              "(RelativePoseErrorSe3Right)", lambda: _jacobians(_RIGHT),
                              convention="eqs 105–106's right update"),),
        index_note="The coefficients of Δξ_i (columns 0–5) and Δξ_j (6–11) in each line.",
        steps=(Step("line 1, a + J_r⁻¹b + J_r⁻¹c with b = −Ad_{x_j⁻¹}Δξ_i, c = Ad_{x_j⁻¹}Δξ_j (eq 121)",
                    _eq124_line1),
               Step("line 3, e_ij + ∂e_ij/∂Δξ_i·Δξ_i + ∂e_ij/∂Δξ_j·Δξ_j: the coefficients are the "
                    "Jacobians themselves", lambda: _jacobians(_LEFT))),
        remarks=(_RIGHT_FORMS,)),
    HandFormula(
        family=FAMILY, equation="125", section="5.1.1", quantity="J",
        notes_name=r"[\partial\mathbf{e}_{ij}/\partial\Delta\xi_i\,|\,\partial\mathbf{e}_{ij}/\partial\Delta\xi_j]",
        notes=lambda: (-Jr_inv * _ad(_inv(X_J))).row_join(Jr_inv * _ad(_inv(X_J))),
        claim=Reading("[∂e/∂Δξ_i | ∂e/∂Δξ_j] for x ← Exp(Δξ)·x (RelativePoseErrorSe3Left)",
                      lambda: _jacobians(_LEFT)),
        alternatives=(Reading("[∂e/∂Δξ_i | ∂e/∂Δξ_j] for eqs 105–106's x ← x·Exp(Δξ) "
                              "(RelativePoseErrorSe3Right)", lambda: _jacobians(_RIGHT),
                              convention="eqs 105–106's right update"),),
        index_note="Both 6×6 Jacobians side by side: ∂e/∂Δξ_i in columns 0–5, ∂e/∂Δξ_j in 6–11.",
        line=2, printed_text="∂e_ij/∂Δξ_j = J_r⁻¹Ad_{x_j⁻¹} ∈ R^{6×6} (columns 6–11), compared beside line 1",
        steps=(Step("line 1, ∂e_ij/∂Δξ_i = −J_r⁻¹Ad_{x_j⁻¹} ∈ R^{6×6}", lambda: -Jr_inv * _ad(_inv(X_J)),
                    cols=(0, 6)),),
        remarks=(_RIGHT_FORMS,)),
    HandFormula(
        family=FAMILY, equation="126", section="5.1.1", quantity="Jr_inv_first_order",
        notes_name=r"\mathbf{I}_6 + \tfrac12[[\mathbf{w}]_\times, [\mathbf{v}]_\times; \mathbf{0}, [\mathbf{w}]_\times]",
        notes=_eq126, stated_shape=(6, 6),
        claim=Reading("J_r(e)⁻¹ to first order in e = [w; v] (I + ½·ad_e)",
                      lambda: _first_order_jr_inverse(False)),
        alternatives=(Reading("J_r(e)⁻¹ to first order for the translation-first order ξ = [v; w]",
                              lambda: _first_order_jr_inverse(True), convention="block order [v; w]"),),
        remarks=("For ξ = [w; v] the first-order term is ½·[[[w]×, 0], [[v]×, [w]×]] (kernel "
                 "RelativePoseErrorSe3LeftApproximate1); its relative error grows like |e|²/12, "
                 "that of J_r⁻¹ ≈ I like |e|/2 (py_tests/test_se3.py).",)),
    HandFormula(
        family=FAMILY, equation="5.2a", section="5.2", quantity="J_g2o",
        numeric_only=("an identity between J_l⁻¹(e)·Ad_{Exp(e)} and J_r⁻¹(e) composed with three Cayley rotations; the reduction takes minutes"),
        notes_name=r"[\mathcal{J}_l^{-1}\mathrm{Ad}_{\mathbf{x}_j^{-1}\mathbf{z}_{ij}}\,|\,-\mathcal{J}_r^{-1}\mathrm{Ad}_{\mathbf{x}_i^{-1}\mathbf{z}_{ij}^{-1}}]",
        notes=lambda: (Jl_inv * _ad(_mul(_inv(X_J), Z))).row_join(-Jr_inv * _ad(_mul(_inv(X_I), _inv(Z)))),
        bindings=_G2O_BINDINGS,
        claim=Reading("[∂e/∂Δξ_i | ∂e/∂Δξ_j] of e = Log(x_j⁻¹·z_ij·x_i) for g2o's x ← Exp(Δξ)·x "
                      "(RelativePoseErrorG2o)", lambda: _jacobians("RelativePoseErrorG2o")),
        index_note=("§5.2's first two bullets (no equation number; '5.2a' here). Ad_{x_j⁻¹} z_ij "
                    "is read as Ad_{x_j⁻¹z_ij}, Ad_{x_i⁻¹} z_ij⁻¹ as Ad_{x_i⁻¹z_ij⁻¹}; columns 0–5 "
                    "∂/∂Δξ_i, 6–11 ∂/∂Δξ_j.")),
    HandFormula(
        family=FAMILY, equation="5.2b", section="5.2", quantity="J_g2o",
        notes_name=r"[\mathrm{Ad}_{\mathbf{x}_j^{-1}\mathbf{z}_{ij}}\,|\,-\mathrm{Ad}_{\mathbf{x}_i^{-1}\mathbf{z}_{ij}^{-1}}]",
        notes=lambda: _ad(_mul(_inv(X_J), Z)).row_join(-_ad(_mul(_inv(X_I), _inv(Z)))),
        # At e = 0: z_ij = x_j·x_i⁻¹, and the derived Jacobians with e = 0 substituted
        # (J_r⁻¹(0) = I exactly, through the series functions' values at 0).
        bindings={**dict(zip(R_z, _Z_G2O_AT_ZERO[0])), **dict(zip(t_z, _Z_G2O_AT_ZERO[1]))},
        claim=Reading("g2o's exact Jacobians at e = 0, where J_l⁻¹ = J_r⁻¹ = I (the approximation "
                      "is exact only there)",
                      lambda: _jacobians("RelativePoseErrorG2o").xreplace({s: 0 for s in a})),
        index_note=("§5.2's last two bullets ('5.2b' here), g2o's implemented J_l⁻¹ ≈ I, "
                    "J_r⁻¹ ≈ I. Compared at e = 0; away from it the error grows like |e|/2."),),
)


# --- what the symbols mean, and valid sample points --------------------------------------
def _bindings() -> dict:
    Ri, Rj = _cayley(c_i), _cayley(c_j)
    out = {**dict(zip(R_i, Ri)), **dict(zip(R_j, Rj))}
    # z_ij = x_i⁻¹·x_j·Exp(a)⁻¹, so that z⁻¹·x_i⁻¹·x_j = Exp(a) identically.
    Rz, tz = _mul(_inv(X_I), X_J, _inv(_exp(a)))
    out.update(zip(R_z, Rz))
    out.update(zip(t_z, tz))
    out.update(zip(Jr_inv, lie.se3_right_jacobian_inverse(a)))
    out.update(zip(Jr, lie.se3_right_jacobian(a)))
    out.update(zip(Jl_inv, lie.se3_left_jacobian_inverse(a)))
    out.update(zip(_E_SYMBOLS, a))
    return out


def _unit(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def sample(rng: np.random.Generator, n: int) -> dict[sp.Symbol, np.ndarray]:
    """Rotation angles of x_i, x_j in [0.2, 2.5] rad (Cayley vector tan(θ/2)·n), of e in
    [0.2, 3] rad (lambdify_closed_form: away from the series switch at 0), translations
    and v in [−2, 2], a generic J and e for eq 104."""
    values = {}
    for c in (c_i, c_j):
        cv = _unit(rng, n) * np.tan(rng.uniform(0.2, 2.5, size=(n, 1)) / 2)
        values.update({c[k]: cv[:, k] for k in range(3)})
    ew = _unit(rng, n) * rng.uniform(0.2, 3.0, size=(n, 1))
    ev = rng.uniform(-2, 2, size=(n, 3))
    values.update({a[k]: np.concatenate([ew, ev], axis=1)[:, k] for k in range(6)})
    cz = _unit(rng, n) * np.tan(rng.uniform(0.2, 2.5, size=(n, 1)) / 2)
    values.update({c_z[k]: cz[:, k] for k in range(3)})
    for vec in (t_i, t_j, t_zf):
        tv = rng.uniform(-2, 2, size=(n, 3))
        values.update({vec[k]: tv[:, k] for k in range(3)})
    for vec in (dxi, dxi_j, r_sym):
        dv = rng.uniform(-1, 1, size=(n, 6))
        values.update({vec[k]: dv[:, k] for k in range(6)})
    Jv = rng.normal(size=(n, 6, 12))
    values.update({J_sym[i, j]: Jv[:, i, j] for i in range(6) for j in range(12)})
    return values


CONTEXT = NotesContext(
    bindings=functools.cache(_bindings),
    sample=sample,
    latex_names={**{s: f"a_{k}" for k, s in enumerate(a)}},
)

# --- misstatements outside the numbered equations ------------------------------------
PROSE = (
    Prose("argmin-over-the-minimiser", "5",
          "x* = arg min_{x*} E(x) (eqs 99, 100 and 103: every arg min is taken over x*)",
          "arg min ranges over the variable of the objective, x; x* is its result. Written under "
          "arg min, the minimiser is both the bound variable and the value, and E(x) does not depend on "
          "x* at all",
          "x* = arg min_x E(x) (and arg min over x in eqs 100, 103)"),
)
