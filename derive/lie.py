"""Symbolic SO(3) building blocks, written once and reused by every error family.

Conventions (the notes'): a rotation vector w ∈ R³ maps to R = Exp(w) = exp([w]×);
tangent vectors of SE(3) put rotation first, ξ = [ω; v]. The left Jacobian J_l
satisfies Exp(w + δ) ≈ Exp(J_l(w)·δ)·Exp(w), the right Jacobian J_r satisfies
Exp(w + δ) ≈ Exp(w)·Exp(J_r(w)·δ), and J_r(w) = J_l(−w).

Every coefficient with a removable singularity at θ = 0 is a SeriesFunction of
θ² = wᵀw (see series.py), so the expressions stay exact and finite at θ = 0.
"""

from __future__ import annotations

import functools

import sympy as sp

from .series import series_function

# The building blocks kernel definitions use (docs/api.md: `from slamjac import lie`).
__all__ = [
    "vector", "hat", "vee", "matrix_symbols", "vector_symbols",
    "so3_exp", "so3_log", "so3_log_stable", "so3_left_jacobian", "so3_right_jacobian",
    "so3_right_jacobian_from_half_angle", "so3_left_jacobian_inverse", "so3_right_jacobian_inverse",
    "quat_multiply", "quat_conjugate", "quat_exp", "quat_small_angle", "quat_rotate",
    "quat_to_rotation",
    "se3_tangent", "se3_hat", "se3_matrix", "se3_compose", "se3_inverse", "se3_exp", "se3_log",
    "se3_adjoint", "se3_ad", "se3_left_jacobian", "se3_right_jacobian", "se3_left_jacobian_inverse",
    "se3_right_jacobian_inverse", "se3_right_tangent", "directional_derivative", "truncated_in_scale",
    "LieGroup", "SE3",
]

# --- scalar coefficients, functions of s = θ² -----------------------------------
# Threshold s < 1 (θ < 1 rad): the Taylor branch is used wherever the closed forms
# lose digits to cancellation (their derivatives divide by high powers of θ).
SO3_SERIES_THRESHOLD = 1.0

SinOverTheta = series_function(
    "so3_sin_over_theta", lambda th: sp.sin(th) / th, SO3_SERIES_THRESHOLD,
    "sin(θ)/θ as a function of θ²", taylor_of_theta=True)
OneMinusCosOverTheta2 = series_function(
    "so3_one_minus_cos_over_theta2", lambda th: (1 - sp.cos(th)) / th**2, SO3_SERIES_THRESHOLD,
    "(1 − cos θ)/θ² as a function of θ²", taylor_of_theta=True)
ThetaMinusSinOverTheta3 = series_function(
    "so3_theta_minus_sin_over_theta3", lambda th: (th - sp.sin(th)) / th**3, SO3_SERIES_THRESHOLD,
    "(θ − sin θ)/θ³ as a function of θ²", taylor_of_theta=True)
# J_l⁻¹ coefficient (1 − (θ/2)·cot(θ/2))/θ²; real singularity at θ = 2π only.
InverseJacobianCoeff = series_function(
    "so3_inv_jacobian_coeff", lambda th: (1 - th / 2 * sp.cot(th / 2)) / th**2,
    SO3_SERIES_THRESHOLD, "(1 − (θ/2)·cot(θ/2))/θ² as a function of θ²", taylor_of_theta=True)
# Log coefficient θ/sin θ as a function of u = 1 − cos θ (what a rotation matrix gives
# through its trace). Removable at u = 0; a real singularity at θ = π (u = 2).
LOG_SERIES_THRESHOLD = 0.1


def _theta_over_sin_of_u_taylor(terms: int):
    """Exact Taylor coefficients of θ/sin θ in u = 1 − cos θ, by composition.

    θ² = 4·asin(√(u/2))² = 2·Σ_{n≥1} (2u)ⁿ / (n²·C(2n, n)) (the classical asin² series),
    and θ/sin θ = h(θ²) with h's coefficients from the even series of θ/sin θ. SymPy's
    direct expansion of acos(1 − u)/√(u(2 − u)) gives the same numbers, ~20× slower.
    """
    u, th, s = sp.symbols("u theta s")
    theta2 = sum(2 * sp.Rational(2**n, n * n * sp.binomial(2 * n, n)) * u**n for n in range(1, terms + 1))
    h_series = sp.expand(sp.series(th / sp.sin(th), th, 0, 2 * terms).removeO())
    h = sp.Poly(h_series, th)
    g = sp.Poly(theta2, u)
    result = sp.Poly(0, u)
    power = sp.Poly(1, u)
    for k in range(terms):
        result += power * h.coeff_monomial(th ** (2 * k))
        power = sp.Poly(sum(power.coeff_monomial(u**i) * u**i for i in range(terms)), u) * g
    return tuple(result.coeff_monomial(u**k) for k in range(terms))


ThetaOverSinOfU = series_function(
    "so3_theta_over_sin_of_u", lambda u: sp.acos(1 - u) / sp.sqrt(u * (2 - u)),
    LOG_SERIES_THRESHOLD, "θ/sin θ as a function of u = 1 − cos θ", terms=24,
    taylor=_theta_over_sin_of_u_taylor)


def vector(values) -> sp.Matrix:
    """A column matrix of `values` (any iterable of numbers or expressions)."""
    return sp.Matrix(list(values))


def hat(w) -> sp.Matrix:
    """[w]×, the skew-symmetric matrix with [w]×·v = w × v."""
    w = sp.Matrix(w)
    if w.shape != (3, 1):
        raise ValueError(f"hat: expected a 3-vector, got shape {w.shape}")
    return sp.Matrix([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def vee(M) -> sp.Matrix:
    """Inverse of hat for a skew-symmetric 3×3 (reads the lower-triangle entries)."""
    M = sp.Matrix(M)
    if M.shape != (3, 3):
        raise ValueError(f"vee: expected a 3×3 matrix, got shape {M.shape}")
    return sp.Matrix([M[2, 1], M[0, 2], M[1, 0]])


def _theta_squared(w: sp.Matrix) -> sp.Expr:
    return w[0] * w[0] + w[1] * w[1] + w[2] * w[2]


def so3_exp(w) -> sp.Matrix:
    """Rodrigues: Exp(w) = I + (sin θ/θ)[w]× + ((1 − cos θ)/θ²)[w]×², θ = |w|."""
    w = sp.Matrix(w)
    W = hat(w)
    s = _theta_squared(w)
    return sp.eye(3) + SinOverTheta(s) * W + OneMinusCosOverTheta2(s) * W * W


def so3_left_jacobian(w) -> sp.Matrix:
    """J_l(w) = I + ((1 − cos θ)/θ²)[w]× + ((θ − sin θ)/θ³)[w]×²."""
    w = sp.Matrix(w)
    W = hat(w)
    s = _theta_squared(w)
    return sp.eye(3) + OneMinusCosOverTheta2(s) * W + ThetaMinusSinOverTheta3(s) * W * W


def so3_right_jacobian(w) -> sp.Matrix:
    """J_r(w) = J_l(−w): Exp(w + δ) ≈ Exp(w)·Exp(J_r(w)·δ)."""
    return so3_left_jacobian(-sp.Matrix(w))


def so3_right_jacobian_from_half_angle(w) -> sp.Matrix:
    """so3_right_jacobian(w) with (1 − cos θ)/θ² written as 2·(sin(θ/2)/θ)², the
    coefficient quat_exp(w) already computes: for a kernel that needs both, one series
    function fewer."""
    s = _theta_squared(sp.Matrix(w))
    return so3_right_jacobian(w).xreplace({OneMinusCosOverTheta2(s): 2 * HalfAngleSinOverTheta(s)**2})


def so3_left_jacobian_inverse(w) -> sp.Matrix:
    """J_l(w)⁻¹ = I − ½[w]× + ((1 − (θ/2)cot(θ/2))/θ²)[w]×²; singular at θ = 2π."""
    w = sp.Matrix(w)
    W = hat(w)
    s = _theta_squared(w)
    return sp.eye(3) - W / 2 + InverseJacobianCoeff(s) * W * W


def so3_right_jacobian_inverse(w) -> sp.Matrix:
    """J_r(w)⁻¹ = J_l(−w)⁻¹."""
    return so3_left_jacobian_inverse(-sp.Matrix(w))


def so3_log(R) -> sp.Matrix:
    """Log(R) = (θ/sin θ)·vee((R − Rᵀ)/2), θ = acos((tr R − 1)/2).

    Exact and finite at θ = 0. Near θ = π, vee(R − Rᵀ) → 0 while θ/sin θ → ∞, and
    sin θ is taken from the trace: the result loses accuracy there (measured relative
    error ≈ 6·ε/(π − θ)², 1.5e-7 at π − 1e-4 in double) and is undefined at π.
    """
    R = sp.Matrix(R)
    if R.shape != (3, 3):
        raise ValueError(f"so3_log: expected a 3×3 matrix, got shape {R.shape}")
    u = 1 - (R[0, 0] + R[1, 1] + R[2, 2] - 1) / 2
    return ThetaOverSinOfU(u) * vee(R - R.T) / 2


def matrix_symbols(name: str, rows: int, cols: int) -> sp.Matrix:
    """A rows×cols matrix of real symbols name00, name01, … (row-major)."""
    return sp.Matrix(rows, cols, lambda i, j: sp.Symbol(f"{name}{i}{j}", real=True))


def vector_symbols(name: str, n: int) -> sp.Matrix:
    """An n×1 column of real symbols name0, name1, …"""
    return sp.Matrix(n, 1, lambda i, _: sp.Symbol(f"{name}{i}", real=True))


# --- unit quaternions (Hamilton, [w, x, y, z]) --------------------------------------
HalfAngleCos = series_function(
    "quat_half_angle_cos", lambda th: sp.cos(th / 2), SO3_SERIES_THRESHOLD,
    "cos(θ/2) as a function of θ²", taylor_of_theta=True)
HalfAngleSinOverTheta = series_function(
    "quat_half_angle_sin_over_theta", lambda th: sp.sin(th / 2) / th, SO3_SERIES_THRESHOLD,
    "sin(θ/2)/θ as a function of θ²", taylor_of_theta=True)


def quat_multiply(q, r) -> sp.Matrix:
    """Hamilton product q ⊗ r of [w, x, y, z] quaternions."""
    qw, qx, qy, qz = list(q)
    rw, rx, ry, rz = list(r)
    return sp.Matrix([
        qw * rw - qx * rx - qy * ry - qz * rz,
        qw * rx + qx * rw + qy * rz - qz * ry,
        qw * ry - qx * rz + qy * rw + qz * rx,
        qw * rz + qx * ry - qy * rx + qz * rw,
    ])


def quat_conjugate(q) -> sp.Matrix:
    """q* = [w, −x, −y, −z] (the inverse of a unit quaternion)."""
    w, x, y, z = list(q)
    return sp.Matrix([w, -x, -y, -z])


def quat_exp(dtheta) -> sp.Matrix:
    """The unit quaternion of rotation vector δθ: [cos(θ/2), sin(θ/2)/θ·δθ]."""
    d = sp.Matrix(dtheta)
    s = _theta_squared(d)
    return sp.Matrix([HalfAngleCos(s)] + list(HalfAngleSinOverTheta(s) * d))


def quat_small_angle(dtheta) -> sp.Matrix:
    """The notes' first-order δq = [1, δθ/2] (not unit length; same derivative at 0)."""
    d = sp.Matrix(dtheta)
    return sp.Matrix([1] + list(d / 2))


def quat_rotate(q, X) -> sp.Matrix:
    """Vector part of q ⊗ [0; X] ⊗ q* (eq 182): the rotated point for a unit q."""
    p = quat_multiply(quat_multiply(q, sp.Matrix([0] + list(X))), quat_conjugate(q))
    return sp.Matrix(p[1:, 0])


def quat_to_rotation(q) -> sp.Matrix:
    """R(q) for a unit quaternion [w, x, y, z] (the homogeneous form, exact only for |q| = 1)."""
    w, x, y, z = list(q)
    return sp.Matrix([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


# ======================================================================================
# SE(3), tangent ξ = [ω; v] (rotation first, as the notes)
# ======================================================================================
# An element is a pair (R, t) of a 3×3 rotation and a 3-vector: the map x ↦ R·x + t,
# the 4×4 matrix [R t; 0 1]. ξ^ = [[ω]× v; 0 0], Exp(ξ) = exp(ξ^), and with rotation
# first the adjoint and the small adjoint are block lower-triangular:
#
#     Ad_T = [[R, 0], [[t]×R, R]],      ad_ξ = [[ω]×, 0], [[v]×, [ω]×]].
#
# The SE(3) Jacobians need no new closed form. J_l(ξ) = Σ ad_ξⁿ/(n+1)! = f(ad_ξ) is the
# same power series f as the SO(3) J_l(ω) = f([ω]×), and for any power series f
#
#     f([[W, 0], [V, W]]) = [[f(W), 0], [Df(W)[V], f(W)]],
#
# because the lower-left block of [[W, 0], [V, W]]ⁿ is Σ_k W^k V W^(n−1−k), the derivative
# of (W + εV)ⁿ at ε = 0. With W = [ω]×, V = [v]×, W + εV = [ω + εv]×, so the lower-left
# block — the "Q(ρ, θ)" matrix of the literature, with ρ = v — is the directional
# derivative of the SO(3) closed form along v: Q_l = d/dε J_l(ω + εv) at ε = 0. SymPy
# takes that derivative exactly (through the SeriesFunction coefficients, see series.py),
# so J_l, J_r and their inverses are exact and finite at ω = 0. The same identity gives
# J_r (f(−ad)), J_l⁻¹, J_r⁻¹ (x/(eˣ − 1) and its reflection).

def se3_tangent(xi):
    """(ω, v) of a 6-vector ξ = [ω; v]."""
    xi = sp.Matrix(xi)
    if xi.shape != (6, 1):
        raise ValueError(f"se3: expected a 6-vector, got shape {xi.shape}")
    return xi[0:3, 0], xi[3:6, 0]


def se3_hat(xi) -> sp.Matrix:
    """ξ^ = [[ω]× v; 0 0] (4×4)."""
    w, v = se3_tangent(xi)
    return hat(w).row_join(v).col_join(sp.zeros(1, 4))


def se3_matrix(R, t) -> sp.Matrix:
    """The 4×4 homogeneous matrix [R t; 0 1]."""
    return sp.Matrix(R).row_join(sp.Matrix(t)).col_join(sp.Matrix([[0, 0, 0, 1]]))


def se3_compose(a, b):
    """a·b for a = (R_a, t_a), b = (R_b, t_b): (R_a R_b, R_a t_b + t_a)."""
    (Ra, ta), (Rb, tb) = a, b
    return sp.Matrix(Ra) * sp.Matrix(Rb), sp.Matrix(Ra) * sp.Matrix(tb) + sp.Matrix(ta)


def se3_inverse(a):
    """The inverse pose of a = (R, t): (Rᵀ, −Rᵀt)."""
    R, t = sp.Matrix(a[0]), sp.Matrix(a[1])
    return R.T, -(R.T * t)


def se3_exp(xi):
    """Exp(ξ) = (Exp(ω), J_l(ω)·v), the closed form of exp(ξ^)."""
    w, v = se3_tangent(xi)
    return so3_exp(w), so3_left_jacobian(w) * v


def se3_adjoint(R, t) -> sp.Matrix:
    """Ad_T = [[R, 0], [[t]×R, R]]: T·Exp(ξ)·T⁻¹ = Exp(Ad_T·ξ) (the notes' eq 117)."""
    R, t = sp.Matrix(R), sp.Matrix(t)
    return R.row_join(sp.zeros(3, 3)).col_join((hat(t) * R).row_join(R))


def se3_ad(xi) -> sp.Matrix:
    """ad_ξ = [[ω]×, 0], [[v]×, [ω]×]]: ad_ξ·η = vee([ξ^, η^])."""
    w, v = se3_tangent(xi)
    W = hat(w)
    return W.row_join(sp.zeros(3, 3)).col_join(hat(v).row_join(W))


def directional_derivative(F, w, v) -> sp.Matrix:
    """d/dε F(w + ε·v) at ε = 0, for a matrix function F of a 3-vector (exact, by SymPy)."""
    eps = sp.Dummy("eps")
    w, v = sp.Matrix(w), sp.Matrix(v)
    M = sp.Matrix(F(w + eps * v)).diff(eps)
    return M.xreplace({eps: 0}).applyfunc(lambda e: sp.sympify(e).doit())


def _se3_block_function(so3_function, xi) -> sp.Matrix:
    """f(ad_ξ) for the SO(3) matrix function f([ω]×) = so3_function(ω) (module comment)."""
    return sp.Matrix(_se3_block_function_cached(so3_function, sp.ImmutableMatrix(xi)))


@functools.lru_cache(maxsize=64)
def _se3_block_function_cached(so3_function, xi) -> sp.ImmutableMatrix:
    # Cached: kernels of a family ask for the same J_r⁻¹(e) in the same symbols.
    w, v = se3_tangent(xi)
    A = so3_function(w)
    Q = directional_derivative(so3_function, w, v)
    return sp.ImmutableMatrix(A.row_join(sp.zeros(3, 3)).col_join(Q.row_join(A)))


def se3_left_jacobian(xi) -> sp.Matrix:
    """J_l(ξ): Exp(ξ + δ) ≈ Exp(J_l(ξ)·δ)·Exp(ξ); [[J_l(ω), 0], [Q_l(ω, v), J_l(ω)]]."""
    return _se3_block_function(so3_left_jacobian, xi)


def se3_right_jacobian(xi) -> sp.Matrix:
    """J_r(ξ) = J_l(−ξ): Exp(ξ + δ) ≈ Exp(ξ)·Exp(J_r(ξ)·δ)."""
    return _se3_block_function(so3_right_jacobian, xi)


def se3_left_jacobian_inverse(xi) -> sp.Matrix:
    """J_l(ξ)⁻¹: Log(Exp(δ)·Exp(ξ)) ≈ ξ + J_l(ξ)⁻¹·δ. Singular only at |ω| = 2π."""
    return _se3_block_function(so3_left_jacobian_inverse, xi)


def se3_right_jacobian_inverse(xi) -> sp.Matrix:
    """J_r(ξ)⁻¹: Log(Exp(ξ)·Exp(δ)) ≈ ξ + J_r(ξ)⁻¹·δ. Singular only at |ω| = 2π."""
    return _se3_block_function(so3_right_jacobian_inverse, xi)


def truncated_in_scale(F, xi, order: int) -> sp.Matrix:
    """The Taylor polynomial of degree `order` of s ↦ F(s·ξ) at s = 0, evaluated at s = 1
    (e.g. order 1 of J_r(ξ)⁻¹ is I + ½·ad_ξ): the approximations deployed in practice,
    derived from the exact F rather than typed."""
    s = sp.Dummy("s")
    M = sp.Matrix(F(s * sp.Matrix(xi)))
    out = sp.zeros(*M.shape)
    term = M
    for k in range(order + 1):
        out += term.xreplace({s: 0}).applyfunc(lambda e: sp.sympify(e).doit()) / sp.factorial(k)
        term = term.diff(s)
    return out.applyfunc(sp.expand)


def _no_let(name, value):
    return sp.Matrix(value)


def so3_log_stable(R, let=_no_let) -> sp.Matrix:
    """Log(R) for every proper rotation, |ω| ∈ [0, π], accurate on the whole range.

    With c = (tr R − 1)/2 = cos θ and a = vee(R − Rᵀ)/2 = sin θ·n:
    * c ≥ 0 (θ ≤ π/2): ω = (θ/sin θ)·a, the coefficient a SeriesFunction of u = 1 − c
      (θ/sin θ ≤ π/2 here, and acos is well conditioned);
    * c < 0 (θ > π/2): a = sin θ·n is small near π, but B = (R + Rᵀ)/2 − c·I =
      (1 − c)·n nᵀ, and its column b = B·e_k with the largest diagonal B_kk is
      (1 − c)·n_k·n with |n_k| ≥ 1/√3: b/|b| = ±n with a direction error ≈ ε, down to
      θ = π exactly, where a = 0. The sign s = ±1 makes bᵀa ≥ 0 (s·b points along
      sin θ·n, i.e. along n), and θ = atan2(|a|, c) has an absolute error ≈ ε. So
      ω = θ·s·b/|b|.
    At θ = π, ω and −ω are the same rotation. There a = 0 (or rounding noise), and the
    sign chosen is deterministic: s = +1 where bᵀa = 0, i.e. ω = π·n with n_k > 0 for
    the first k of largest B_kk (the largest |n_k|). Where rounding leaves a ≠ 0 at a
    rotation within rounding of π, s follows the sign of that noise: either answer is a
    Log of R to rounding.
    ``let(name, value)`` names the intermediate quantities (kernel.let inside a kernel).
    """
    R = sp.Matrix(R)
    c = let("cos", sp.Matrix([(R[0, 0] + R[1, 1] + R[2, 2] - 1) / 2]))[0]
    a = let("sin_axis", vee(R - R.T) / 2)
    B = (R + R.T) / 2 - c * sp.eye(3)
    # b: the column of B with the largest diagonal entry B_kk = R_kk − c (the first on
    # ties), chosen by comparing R's diagonal
    largest = ((R[0, 0] >= R[1, 1]) & (R[0, 0] >= R[2, 2]), R[1, 1] >= R[2, 2], True)
    b = let("axis_pi", sp.Matrix([sp.Piecewise(*[(B[k, j], largest[j]) for j in range(3)])
                                  for k in range(3)]))
    sign = let("axis_sign", sp.Matrix([sp.Piecewise((-1, b.dot(a) < 0), (1, True))]))[0]
    theta = let("angle", sp.Matrix([sp.atan2(sp.sqrt(a.dot(a)), c)]))[0]
    near_pi = c < 0
    scale = sp.Piecewise((sign * theta / sp.sqrt(b.dot(b)), near_pi), (ThetaOverSinOfU(1 - c), True))
    direction = [sp.Piecewise((b[k], near_pi), (a[k], True)) for k in range(3)]
    return sp.Matrix([scale * d for d in direction])


def se3_log(R, t, let=_no_let) -> sp.Matrix:
    """Log(R, t) = [ω; J_l(ω)⁻¹·t] with ω = so3_log_stable(R), for |ω| ∈ [0, π] (see
    there, also for the sign chosen at θ = π).

    J_l(ω)⁻¹ = I − ½[ω]× + k(θ²)[ω]×², k = (1 − (θ/2)cot(θ/2))/θ², is finite for
    |ω| < 2π (k = 1/π² at |ω| = π), so the translation part is as accurate as ω.
    """
    w = let("w", so3_log_stable(R, let))
    t = sp.Matrix(t)
    W = hat(w)
    Wt = W * t
    v = t - Wt / 2 + InverseJacobianCoeff(_theta_squared(w)) * (W * Wt)
    return w.col_join(v)


def se3_right_tangent(value, d_value) -> sp.Matrix:
    """η with x(δ) ≈ x·Exp(η): vee(x⁻¹·dx) = [vee(Rᵀ dR); Rᵀ dt] for one tangent
    direction (dR 3×3, dt 3-vector): the generic right-trivialisation of a derivative."""
    (R, _), (dR, dt) = value, d_value
    R = sp.Matrix(R)
    return vee(R.T * sp.Matrix(dR)).col_join(R.T * sp.Matrix(dt))


class LieGroup:
    """What the Lie-group rule (derive/chain_rule.py) needs to know about a group."""

    def __init__(self, name, dim, identity, compose, inverse, adjoint, log,
                 right_jacobian_inverse, right_tangent):
        self.name, self.dim, self.identity = name, dim, identity
        self.compose, self.inverse, self.adjoint = compose, inverse, adjoint
        self.log, self.right_jacobian_inverse = log, right_jacobian_inverse
        self.right_tangent = right_tangent

    def __repr__(self):
        return f"LieGroup({self.name})"


# SE(3) as pairs (R, t), tangent ξ = [ω; v]: the group of a pose for group_element and let_log.
SE3 = LieGroup(
    name="se3", dim=6, identity=lambda: (sp.eye(3), sp.zeros(3, 1)),
    compose=se3_compose, inverse=se3_inverse,
    adjoint=lambda x: se3_adjoint(*x), log=lambda x, let=_no_let: se3_log(x[0], x[1], let),
    right_jacobian_inverse=se3_right_jacobian_inverse, right_tangent=se3_right_tangent)
