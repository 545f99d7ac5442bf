"""Symbolic SO(3) building blocks, written once and reused by every error family.

Conventions (the notes'): a rotation vector w ∈ R³ maps to R = Exp(w) = exp([w]×);
tangent vectors of SE(3) put rotation first, ξ = [ω; v]. The left Jacobian J_l
satisfies Exp(w + δ) ≈ Exp(J_l(w)·δ)·Exp(w), the right Jacobian J_r satisfies
Exp(w + δ) ≈ Exp(w)·Exp(J_r(w)·δ), and J_r(w) = J_l(−w).

Every coefficient with a removable singularity at θ = 0 is a SeriesFunction of
θ² = wᵀw (see series.py), so the expressions stay exact and finite at θ = 0.
"""

from __future__ import annotations

import sympy as sp

from .series import series_function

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
    """J_r(w) = J_l(−w)."""
    return so3_left_jacobian(-sp.Matrix(w))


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
