"""Pinhole camera chain of the notes (§3): π_h, then π_k with fx, fy, cx, cy; and the
equidistant (OpenCV fisheye, Kannala-Brandt) model's projection and Newton unprojection,
which the cameras and vio families both build kernels from.

The intrinsics are one 4-vector c = [fx, fy, cx, cy]. Where the notes write a single
f, the audit substitutes fx = fy = f.
"""

from __future__ import annotations

import sympy as sp

from .kernel import let, sampled_function
from .series import derivative as series_derivative
from .series import series_function

# docs/api.md: `from slamjac import camera`
__all__ = ["pi_h", "pi_k", "project", "intrinsics_matrix", "unproject", "project_equidistant",
           "unproject_equidistant"]


def pi_h(X_c) -> sp.Matrix:
    """π_h: camera-frame point [X', Y', Z'] → normalised image point [X'/Z', Y'/Z'].

    The notes write the homogeneous [ũ, ṽ, 1]; the constant 1 carries no information
    and is dropped. Undefined at Z' = 0.
    """
    X_c = sp.Matrix(X_c)
    if X_c.shape != (3, 1):
        raise ValueError(f"pi_h: expected a 3-vector, got shape {X_c.shape}")
    inv_z = 1 / X_c[2]
    return sp.Matrix([X_c[0] * inv_z, X_c[1] * inv_z])


def pi_k(p_tilde, intrinsics) -> sp.Matrix:
    """π_k: normalised [ũ, ṽ] → pixel [fx·ũ + cx, fy·ṽ + cy] (no distortion)."""
    p_tilde = sp.Matrix(p_tilde)
    fx, fy, cx, cy = list(intrinsics)
    return sp.Matrix([fx * p_tilde[0] + cx, fy * p_tilde[1] + cy])


def project(X_c, intrinsics) -> sp.Matrix:
    """π = π_k ∘ π_h: camera-frame point X_c → pixel [u, v] for intrinsics [fx, fy, cx, cy]."""
    return pi_k(pi_h(X_c), intrinsics)


def intrinsics_matrix(intrinsics) -> sp.Matrix:
    """K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]."""
    fx, fy, cx, cy = list(intrinsics)
    return sp.Matrix([[fx, 0, cx], [0, fy, cy], [0, 0, 1]])


def unproject(p, intrinsics) -> sp.Matrix:
    """K⁻¹·[u, v, 1] = [(u − cx)/fx, (v − cy)/fy, 1]: the bearing of pixel p at depth 1."""
    p = sp.Matrix(p)
    fx, fy, cx, cy = list(intrinsics)
    return sp.Matrix([(p[0] - cx) / fx, (p[1] - cy) / fy, 1])


def normalised(X_c, prefix: str = "") -> sp.Matrix:
    """m = [x/z, y/z] of X_c = [x, y, z] as let()s `{prefix}inv_z` (1/z) and `{prefix}m`,
    each m_i differentiated through its own value: ∂m_i/∂x_i = 1/z, ∂m_i/∂z = −m_i/z.

    The chain rule then gives a residual's ∂e/∂z as −(m·∂e/∂[x, y]), the form a careful
    hand writes, instead of (∂e/∂m·[x, y])·(−1/z²) through the tangent of 1/z. For use
    inside a residual (the let()s are named with `prefix`). Defined for z ≠ 0."""
    inv_z = let(f"{prefix}inv_z", sp.Matrix([1 / X_c[2]]))[0]
    out = []
    for i in range(2):
        mi = sp.Symbol(f"_{prefix}m{i}", real=True)
        f = sampled_function(f"cam_normalised_{prefix}{i}", X_c[i] * inv_z, [inv_z, -mi * inv_z])
        out.append(f(X_c[i], X_c[2]))
    return let(f"{prefix}m", sp.Matrix(out))


# --- the equidistant (fisheye) model ------------------------------------------------------
# atan(s)/s as a function of x = s² (s = r, the normalised radius): Σ (−1)^k x^k/(2k + 1).
# Below x = 0.01 (θ < 5.7°) nine terms reach double precision; above it the closed form
# loses nothing (atan(s)/s ≥ 0.99 there and its derivative cancels at most two digits).
AtanOverS = series_function(
    "cam_atan_over_s", lambda x: sp.atan(sp.sqrt(x)) / sp.sqrt(x), 0.01,
    "atan(s)/s as a function of s²", terms=24,
    taylor=lambda n: [sp.Rational((-1) ** k, 2 * k + 1) for k in range(n)])


# tan(s)/s as a function of x = s² (s = θ): Σ_{n≥1} (−1)^(n−1)·2^(2n)·(2^(2n) − 1)·B_2n/(2n)!·x^(n−1)
# (B the Bernoulli numbers; radius of convergence (π/2)²). Below x = 0.01 (θ < 5.7°) the
# series, above it the closed form (tan(s)/s ≥ 1, its derivative cancels at most two digits).
TanOverS = series_function(
    "cam_tan_over_s", lambda x: sp.tan(sp.sqrt(x)) / sp.sqrt(x), 0.01,
    "tan(s)/s as a function of s²", terms=24,
    taylor=lambda n: [(-1) ** (k - 1) * 2 ** (2 * k) * (2 ** (2 * k) - 1) * sp.bernoulli(2 * k)
                      / sp.factorial(2 * k) for k in range(1, n + 1)])


def _horner(coeffs, x):
    out = sp.Integer(0)
    for c in reversed(coeffs):
        out = out * x + c
    return out


def _value_and_slope(series, closed, closed_slope, x, helper):
    """series(x) with its derivative given: the series function's Taylor polynomial below its
    threshold, `closed` above (a branch), and the slope likewise: the Taylor polynomial of
    its derivative below, `closed_slope` above. `helper` names the sampled function."""
    thr = series.threshold
    value = sp.Piecewise((_horner(series.series_coefficients(), x), x < thr), (closed, True))
    d = series_derivative(series)
    slope = sp.Piecewise((_horner(d.series_coefficients(), x), x < thr), (closed_slope, True))
    return sampled_function(helper, value, [slope])(x)


def _atan_over_s(x, name):
    """atan(√x)/√x, differentiated through its own value g: dg/dx = (1/(1 + x) − g)/(2x).

    The closed form of the derivative reuses g (the let() quantity `name` names) instead
    of calling atan again, as SymPy's derivative of atan(√x)/√x would; below the threshold
    both are AtanOverS's exact Taylor polynomials (_value_and_slope)."""
    g = sp.Symbol(name, real=True)
    return _value_and_slope(AtanOverS, sp.atan(sp.sqrt(x)) / sp.sqrt(x), (1 / (1 + x) - g) / (2 * x),
                            x, "cam_atan_over_s_value")


def _tan_over_s(x, name):
    """tan(√x)/√x, differentiated through its own value g: dg/dx = (1 + x·g² − g)/(2x)
    (sec² = 1 + tan²); as _atan_over_s, with TanOverS."""
    g = sp.Symbol(name, real=True)
    return _value_and_slope(TanOverS, sp.tan(sp.sqrt(x)) / sp.sqrt(x), (1 + x * g**2 - g) / (2 * x),
                            x, "cam_tan_over_s_value")


def _kb_poly(t2, distortion):
    """P(θ²) = 1 + k1·θ² + k2·θ⁴ + k3·θ⁶ + k4·θ⁸ (θ_d = θ·P) and θ_d'(θ) = P + 2θ²·P'."""
    k1, k2, k3, k4 = list(distortion)
    return (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))),
            1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4))))


def _kb_dpoly(t2, distortion):
    """P'(θ²) = dP/dθ² = k1 + 2k2·θ² + 3k3·θ⁴ + 4k4·θ⁶."""
    k1, k2, k3, k4 = list(distortion)
    return k1 + t2 * (2 * k2 + t2 * (3 * k3 + t2 * 4 * k4))


def project_equidistant(X_c, intrinsics, distortion, prefix: str = "") -> sp.Matrix:
    """OpenCV's fisheye (Kannala-Brandt) model: camera-frame point X_c → pixel, for
    intrinsics [fx, fy, cx, cy] and d = [k1, k2, k3, k4].

    a = x/z, b = y/z, r² = a² + b², θ = atan(r), θ_d = θ·(1 + k1·θ² + k2·θ⁴ + k3·θ⁶ +
    k4·θ⁸), pixel = [fx·(θ_d/r)·a + cx, fy·(θ_d/r)·b + cy]. θ/r = atan(r)/r is a series
    function of r² (its Taylor branch below r² = 0.01), so the optical axis is an
    ordinary point. For use inside a residual: its intermediates are let()s named with
    `prefix` (a residual that calls it twice gives each call its own). Defined for z > 0."""
    k1, k2, k3, k4 = list(distortion)
    m = normalised(X_c, prefix)
    r2 = let(f"{prefix}r2", sp.Matrix([m[0]**2 + m[1]**2]))[0]
    g_of_r2 = _atan_over_s(r2, f"_{prefix}theta_over_r0")
    g = let(f"{prefix}theta_over_r", sp.Matrix([g_of_r2]))[0]
    th2 = let(f"{prefix}theta2", sp.Matrix([r2 * g**2]))[0]
    P = _kb_poly(th2, distortion)[0]
    scale = let(f"{prefix}theta_d_over_r", sp.Matrix([g * P]))[0]
    # m_d = s·m (s = θ_d/r), differentiated through its local Jacobian: ∂m_d/∂m =
    # s·I + 2s'·m·mᵀ (s' = ds/dr²) and ∂m_d/∂k_j = m·(θ/r)·θ^(2j), named (let) after m_d so
    # that only the Jacobians compute them. The chain rule then multiplies fx, fy and 1/z
    # onto four entries, as a careful hand does, instead of carrying them through s's
    # derivative. s = g·P(θ²), g = θ/r, θ² = r²·g², and dθ²/dr² = g/(1 + r²) (θ = atan r), so
    # s' = g'·P + g²·P'(θ²)/(1 + r²), g' = dg/dr² (its series below the threshold, like g).
    J = [sp.Symbol(f"_{prefix}dm_d_dm{i}", real=True) for i in range(3)]
    grads = [[J[i], J[i + 1]] + [m[i] * g * th2**j for j in range(1, 5)] for i in range(2)]
    md = let(f"{prefix}m_d", sp.Matrix([sampled_function(
        f"cam_equidistant_distort_{prefix}{i}", scale * m[i], grads[i])(m[0], m[1], k1, k2, k3, k4)
        for i in range(2)]))
    dg = type(g_of_r2).gradient[0]
    dP = _kb_dpoly(th2, distortion)
    ds2 = let(f"{prefix}dscale2", sp.Matrix([2 * (dg * P + g**2 * dP / (1 + r2))]))[0]
    let(f"{prefix}dm_d_dm", sp.Matrix([scale + m[0] * (m[0] * ds2), m[0] * m[1] * ds2,
                                       scale + m[1] * (m[1] * ds2)]))
    return pi_k(md, intrinsics)


EQUIDISTANT_NEWTON_ITERATIONS = 6


def unproject_equidistant(p, intrinsics, distortion, prefix: str = ""):
    """(u, newton_residual): the undistorted normalised point u = tan(θ)/θ_d·m of the pixel
    p under project_equidistant's model (the bearing [u; 1]), m = [(u − cx)/fx,
    (v − cy)/fy], θ_d = |m|, θ the solution of θ·P(θ²) = θ_d, P(θ²) = 1 + k1·θ² + … + k4·θ⁸.

    The unknown is s = θ/θ_d, a function of r² = θ_d² only (G(s) = s·P(s²·r²) − 1 = 0), so
    neither the solve nor the Jacobian takes a square root and the principal point r² = 0
    (s = 1) is an ordinary point. s₀ = 1/P(r²) (one fixed-point step), then
    EQUIDISTANT_NEWTON_ITERATIONS (6) Newton steps s ← s − (s·P(θ²) − 1)/θ_d'(θ), θ² = s²·r²,
    unrolled (each iterate a let); u = s·(tan θ/θ)(θ²)·m with tan(θ)/θ a series function.
    The Jacobian is the implicit-function theorem's at the result, never the iterations'
    derivative: G_s = θ_d'(θ), ∂s/∂r² = −s³·P'(θ²)/G_s, ∂s/∂k_j = −s·θ^(2j)/G_s. Returned
    alongside: newton_residual = (θ·P(θ²) − θ_d)² (≈ 1e-32 when converged). Convergence
    range: UnprojectEquidistant's preconditions (derive/errors/cameras.py). For use inside a
    residual, its let()s named with `prefix`, as project_equidistant's."""
    fx, fy, cx, cy = list(intrinsics)
    k1, k2, k3, k4 = list(distortion)
    m = let(f"{prefix}m", sp.Matrix([(p[0] - cx) / fx, (p[1] - cy) / fy]))
    r2 = let(f"{prefix}r2", sp.Matrix([m[0]**2 + m[1]**2]))[0]
    s = let(f"{prefix}s_init", sp.Matrix([1 / _kb_poly(r2, distortion)[0]]))[0]
    for n in range(1, EQUIDISTANT_NEWTON_ITERATIONS + 1):
        t2 = let(f"{prefix}theta2_{n}", sp.Matrix([s**2 * r2]))[0]
        P, G = _kb_poly(t2, distortion)
        s = let(f"{prefix}newton{n}", sp.Matrix([s - (s * P - 1) / G]))[0]

    def sym(name):
        return sp.Symbol(f"_{prefix}{name}", real=True)
    S, T2, IG, DP = sym("s0"), sym("theta2_star0"), sym("inv_G_star0"), sym("dP_star0")
    grad = [-S**3 * DP * IG] + [-S * T2**j * IG for j in range(1, 5)]
    s_star = let(f"{prefix}s", sp.Matrix(
        [sampled_function(f"cam_equidistant_newton{prefix}", s, grad)(r2, k1, k2, k3, k4)]))[0]
    t2 = let(f"{prefix}theta2_star", sp.Matrix([s_star**2 * r2]))[0]
    tan_over = let(f"{prefix}tan_over_theta",
                   sp.Matrix([_tan_over_s(t2, f"_{prefix}tan_over_theta0")]))[0]
    u = let(f"{prefix}u", sp.Matrix([s_star * tan_over * m[0], s_star * tan_over * m[1]]))
    # named after u: only the Jacobians use them
    let(f"{prefix}dP_star", sp.Matrix([_kb_dpoly(t2, distortion)]))
    let(f"{prefix}inv_G_star", sp.Matrix([1 / _kb_poly(t2, distortion)[1]]))
    residual = sp.Matrix([r2 * (s_star * _kb_poly(t2, distortion)[0] - 1)**2])
    return u, residual
