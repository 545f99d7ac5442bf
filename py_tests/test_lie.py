"""derive/lie.py and derive/series.py, checked numerically.

The symbolic expressions are evaluated with derive.series.lambdify (the same
series-below-threshold / closed-form-above branches the generated code uses) and
compared with the independent NumPy implementations in py_tests/numeric.py, with
finite differences, and with high-precision (mpmath, 80 digits) references.

Tolerances are in units of ε = 2.2e-16 (double round-off) and each says why.
"""

from __future__ import annotations

import functools
import math
from fractions import Fraction

import mpmath
import numpy as np
import pytest
import sympy as sp

from derive import lie, series

from . import numeric as N

EPS = N.EPS
SEED = 20240611


# --- lambdified building blocks (cached: lambdify takes ~0.1 s each) -------------------
_w = lie.vector_symbols("w", 3)
_R = lie.matrix_symbols("R", 3, 3)


@functools.cache
def _fn(name):
    exprs = {
        "exp": lambda: lie.so3_exp(_w),
        "jl": lambda: lie.so3_left_jacobian(_w),
        "jr": lambda: lie.so3_right_jacobian(_w),
        "jl_inv": lambda: lie.so3_left_jacobian_inverse(_w),
        "jr_inv": lambda: lie.so3_right_jacobian_inverse(_w),
        "hat": lambda: lie.hat(_w),
    }
    if name == "log":
        f = series.lambdify(list(_R), lie.so3_log(_R))
        return lambda R: np.array(f(*np.asarray(R, dtype=float).ravel()), dtype=float).reshape(3)
    f = series.lambdify(list(_w), exprs[name]())
    return lambda w: np.array(f(*np.asarray(w, dtype=float)), dtype=float)


def Exp(w):
    return _fn("exp")(w)


def Log(R):
    return _fn("log")(R)


def rotvecs(n, max_angle=3.0, seed=SEED):
    return N.rotation_vectors(np.random.default_rng(seed), n, max_angle)


# --- Exp / Log / hat / vee -----------------------------------------------------------
def test_exp_matches_independent_rodrigues_and_matrix_exponential():
    # Both sides are a handful of O(1) products and sums: entries agree to a few ε.
    for w in rotvecs(120, 3.1):
        R = Exp(w)
        np.testing.assert_allclose(R, N.so3_exp(w), rtol=0, atol=8 * EPS)
        np.testing.assert_allclose(R, N.expm(N.hat(w)), rtol=0, atol=32 * EPS)


def test_exp_is_a_proper_rotation():
    # RᵀR = I and det R = 1 up to the round-off of forming 3-term dot products (~4ε).
    for w in rotvecs(200, math.pi):
        R = Exp(w)
        np.testing.assert_allclose(R.T @ R, np.eye(3), rtol=0, atol=16 * EPS)
        assert abs(np.linalg.det(R) - 1.0) < 16 * EPS


def test_exp_at_zero_is_exactly_identity():
    assert np.array_equal(Exp(np.zeros(3)), np.eye(3))
    assert lie.so3_exp(sp.zeros(3, 1)) == sp.eye(3)        # exact symbolically too


def _log_tolerance(theta):
    # derive's Log computes θ/sin θ from u = 1 − cos θ = (3 − tr R)/2 and
    # sin θ = √(u(2 − u)). Near π, 2 − u = 1 + cos θ ≈ (π − θ)²/2 carries an absolute
    # round-off of a few ε from the trace, so the relative error of sin θ — and the
    # absolute error of Log, times θ ≈ π — is ≈ 10ε/(π − θ)² (measured: 6.4ε/(π − θ)²,
    # 1.4e-9 at π − 1e-3). Elsewhere the error is relative, a few ε·|w|.
    # Tolerance: 64ε·|w|·(1 + 1/(π − θ)²), ≥ 10× the measured error everywhere.
    return 64 * EPS * theta * (1.0 + 1.0 / (math.pi - theta) ** 2)


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-8, 1e-5, 1e-3, 0.3, 1.0 - 1e-12, 1.0,
                                   1.0 + 1e-9, 2.0, 3.0, math.pi - 1e-2, math.pi - 1e-3])
def test_log_exp_round_trip_at_special_angles(angle):
    rng = np.random.default_rng(SEED)
    for axis in N.random_unit_vectors(rng, 40):
        w = axis * angle
        back = Log(Exp(w))
        assert np.all(np.isfinite(back))
        err = np.abs(back - w).max()
        assert err <= _log_tolerance(angle), (angle, axis, err)


def test_log_exp_round_trip_at_random_angles():
    for w in rotvecs(300, math.pi - 1e-3):
        th = float(np.linalg.norm(w))
        assert np.abs(Log(Exp(w)) - w).max() <= _log_tolerance(th), w


def test_log_of_identity_is_exactly_zero():
    assert np.array_equal(Log(np.eye(3)), np.zeros(3))


def test_log_matches_independent_log():
    # numeric.so3_log is accurate to a few ε on the whole range (atan2-based), so the
    # difference is derive's error, bounded as in _log_tolerance.
    for w in rotvecs(200, math.pi - 1e-3, seed=7):
        R = N.so3_exp(w)
        th = float(np.linalg.norm(w))
        assert np.abs(Log(R) - N.so3_log(R)).max() <= _log_tolerance(th) + 16 * EPS


def test_hat_vee_inverse_and_cross_product():
    rng = np.random.default_rng(SEED)
    for _ in range(20):
        w, v = rng.normal(size=3), rng.normal(size=3)
        W = _fn("hat")(w)
        assert np.array_equal(W, -W.T)
        np.testing.assert_allclose(W @ v, np.cross(w, v), rtol=0, atol=8 * EPS)
    # symbolically: vee(hat(w)) = w and hat(vee(W)) = W for skew W, exactly
    assert lie.vee(lie.hat(_w)) == _w
    W = lie.hat(_w)
    assert lie.hat(lie.vee(W)) == W
    with pytest.raises(ValueError):
        lie.hat(sp.Matrix([1, 2]))
    with pytest.raises(ValueError):
        lie.vee(sp.eye(2))


# --- Jacobians -------------------------------------------------------------------------
# Central differences of the group map, f(h) = Log(Exp(w + h·e_k)·Exp(w)ᵀ) and the
# like: truncation error ≈ h²/6·|f'''| with |f'''| = O(1) for |w| ≤ 3, rounding error
# ≈ ε/h. h = 1e-5 balances them at ~1e-10 (measured worst: 2.1e-11 for J_l, 5.3e-11
# for the Log derivative); tolerance 1e-9 leaves ≥ 20× margin while any wrong entry
# (entries are O(1); a wrong sign or coefficient is off by ≳ 1e-3) fails by far.
FD_STEP = 1e-5
FD_TOL = 1e-9


def _central(f, w, h=FD_STEP):
    cols = []
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        cols.append((f(w + e) - f(w - e)) / (2 * h))
    return np.stack(cols, axis=1)


@pytest.fixture(scope="module")
def jac_samples():
    return rotvecs(120, 3.0, seed=11)


def test_left_jacobian_by_finite_differences(jac_samples):
    # Exp(w + δ) ≈ Exp(J_l(w)·δ)·Exp(w)  ⇒  J_l e_k = d/dh Log(Exp(w + h e_k)·Exp(w)ᵀ)
    for w in jac_samples:
        R0t = N.so3_exp(w).T
        fd = _central(lambda x: N.so3_log(N.so3_exp(x) @ R0t), w)
        np.testing.assert_allclose(_fn("jl")(w), fd, rtol=0, atol=FD_TOL)


def test_right_jacobian_by_finite_differences(jac_samples):
    # Exp(w + δ) ≈ Exp(w)·Exp(J_r(w)·δ)  ⇒  J_r e_k = d/dh Log(Exp(w)ᵀ·Exp(w + h e_k))
    for w in jac_samples:
        R0t = N.so3_exp(w).T
        fd = _central(lambda x: N.so3_log(R0t @ N.so3_exp(x)), w)
        np.testing.assert_allclose(_fn("jr")(w), fd, rtol=0, atol=FD_TOL)


def test_jacobians_match_independent_closed_forms(jac_samples):
    for w in list(jac_samples) + [np.zeros(3), np.array([1e-8, 0, 0])]:
        np.testing.assert_allclose(_fn("jl")(w), N.so3_left_jacobian(w), rtol=0, atol=16 * EPS)
        np.testing.assert_allclose(_fn("jr")(w), N.so3_right_jacobian(w), rtol=0, atol=16 * EPS)


def test_inverse_jacobians_are_inverses(jac_samples):
    # The entries of J and J⁻¹ are O(1)–O(10) for θ ≤ 3; a 3-term product rounds to a
    # few ε times that (measured worst 1.5ε): tolerance 32ε.
    for w in list(jac_samples) + [np.zeros(3), np.array([0, 1e-8, 0])]:
        np.testing.assert_allclose(_fn("jl_inv")(w) @ _fn("jl")(w), np.eye(3), rtol=0, atol=32 * EPS)
        np.testing.assert_allclose(_fn("jr_inv")(w) @ _fn("jr")(w), np.eye(3), rtol=0, atol=32 * EPS)
        np.testing.assert_allclose(_fn("jl")(w) @ _fn("jl_inv")(w), np.eye(3), rtol=0, atol=32 * EPS)


def test_right_jacobian_is_left_jacobian_of_minus_w(jac_samples):
    for w in jac_samples:
        assert np.array_equal(_fn("jr")(w), _fn("jl")(-w))
        assert np.array_equal(_fn("jr_inv")(w), _fn("jl_inv")(-w))
    # and the Jacobians at zero are exactly the identity
    for name in ("jl", "jr", "jl_inv", "jr_inv"):
        assert np.array_equal(_fn(name)(np.zeros(3)), np.eye(3))


def test_derivative_of_log_is_inverse_right_jacobian(jac_samples):
    # Log(Exp(w)·Exp(δ)) ≈ w + J_r(w)⁻¹·δ. Same step/tolerance argument as above.
    for w in jac_samples:
        R0 = N.so3_exp(w)
        fd = _central(lambda d: N.so3_log(R0 @ N.so3_exp(d)), np.zeros(3))
        np.testing.assert_allclose(_fn("jr_inv")(w), fd, rtol=0, atol=FD_TOL)
        # and with derive's own Log (away from π, where its error is < 1e-12)
        fd2 = _central(lambda d: Log(R0 @ N.so3_exp(d)), np.zeros(3))
        np.testing.assert_allclose(_fn("jr_inv")(w), fd2, rtol=0, atol=FD_TOL)


def test_derivative_of_log_left(jac_samples):
    # Log(Exp(δ)·Exp(w)) ≈ w + J_l(w)⁻¹·δ
    for w in jac_samples[::4]:
        R0 = N.so3_exp(w)
        fd = _central(lambda d: N.so3_log(N.so3_exp(d) @ R0), np.zeros(3))
        np.testing.assert_allclose(_fn("jl_inv")(w), fd, rtol=0, atol=FD_TOL)


# --- SeriesFunction: Taylor branch vs closed form -------------------------------------
MP_DIGITS = 80   # enough to absorb the cancellation of the closed forms at x = 1e-12


def _sqrt_form(g):
    return lambda x: g(mpmath.sqrt(x))


# The closed forms written again, independently of derive/, for mpmath.
REFERENCES = {
    "so3_sin_over_theta": _sqrt_form(lambda s: mpmath.sin(s) / s),
    "so3_one_minus_cos_over_theta2": _sqrt_form(lambda s: (1 - mpmath.cos(s)) / s**2),
    "so3_theta_minus_sin_over_theta3": _sqrt_form(lambda s: (s - mpmath.sin(s)) / s**3),
    "so3_inv_jacobian_coeff": _sqrt_form(lambda s: (1 - s / 2 * mpmath.cot(s / 2)) / s**2),
    "so3_theta_over_sin_of_u": lambda u: mpmath.acos(1 - u) / mpmath.sqrt(u * (2 - u)),
    "quat_half_angle_cos": _sqrt_form(lambda s: mpmath.cos(s / 2)),
    "quat_half_angle_sin_over_theta": _sqrt_form(lambda s: mpmath.sin(s / 2) / s),
}
# Largest argument tested: θ = 3 (x = θ² = 9) for the θ² functions; u = 1.99 (θ ≈ 3.0)
# for the Log coefficient, whose real singularity is u = 2 (θ = π).
TOP = {"so3_theta_over_sin_of_u": 1.99}

# Relative tolerance by derivative order. Series branch: truncation < 1e-18 by
# construction plus Horner round-off, a few ε. Closed-form branch just above the
# threshold: the k-th derivative's closed form cancels terms ~θ^-(2k+2); measured
# worst cases 1.2e-15 (k = 0), 2.8e-14 (k = 1), 9.5e-13 (k = 2, inv_jacobian_coeff),
# so 64ε, 512ε and 16384ε (1.4e-14, 1.1e-13, 3.6e-12) leave ≥ 4× margin.
ORDER_RTOL = {0: 64 * EPS, 1: 512 * EPS, 2: 16384 * EPS}


def _series_classes():
    """{base name: class} of every SeriesFunction derive/lie.py defines."""
    return {v.base_name: v for v in vars(lie).values()
            if isinstance(v, type) and issubclass(v, series.SeriesFunction)}


def _series_class(name, order):
    """The series function `name` of derive/lie.py, differentiated `order` times."""
    cls = _series_classes()[name]
    for _ in range(order):
        cls = series.derivative(cls)
    return cls


def _reference(name, order, x):
    """The order-th derivative of REFERENCES[name] at x, in 80 digits, as a float."""
    with mpmath.workdps(MP_DIGITS):
        xm = mpmath.mpf(x)
        ref = REFERENCES[name](xm) if order == 0 else mpmath.diff(REFERENCES[name], xm, order)
        return float(mpmath.re(ref))


def test_every_lie_series_function_has_a_reference():
    # A new coefficient in lie.py needs an independent reference here.
    assert set(_series_classes()) == set(REFERENCES)
    assert all(c.derivative_order == 0 for c in _series_classes().values())


def _points(cls, name):
    thr = cls.threshold
    top = TOP.get(name, 9.0)
    return [1e-12, 1e-6, 1e-3, 0.1 * thr, 0.5 * thr, 0.9 * thr, thr * (1 - 1e-12), thr,
            thr * (1 + 1e-9), 1.5 * thr, 2 * thr, 0.5 * (2 * thr + top), top]


@pytest.mark.parametrize("order", [0, 1, 2])
@pytest.mark.parametrize("name", sorted(REFERENCES))
def test_series_function_matches_closed_form_on_both_sides(name, order):
    cls = _series_class(name, order)
    impl = cls.numpy_impl()
    for x in _points(cls, name):
        ref = _reference(name, order, x)
        got = float(impl(x))
        rel = abs(got - ref) / abs(ref)
        assert rel <= ORDER_RTOL[order], (name, order, x, got, ref, rel)
    # vectorised evaluation gives the same numbers as scalar evaluation
    xs = np.array(_points(cls, name))
    assert np.array_equal(impl(xs), np.array([float(impl(x)) for x in xs]))


@pytest.mark.parametrize("order", [0, 1, 2])
@pytest.mark.parametrize("name", sorted(REFERENCES))
def test_series_function_is_continuous_at_threshold(name, order):
    cls = _series_class(name, order)
    impl = cls.numpy_impl()
    thr = cls.threshold
    below = float(impl(np.nextafter(thr, 0.0)))     # last point of the series branch
    at = float(impl(thr))                            # first point of the closed form
    assert abs(below - at) <= 2 * ORDER_RTOL[order] * abs(at), (below, at)


@pytest.mark.parametrize("name", sorted(REFERENCES))
def test_series_function_value_at_zero(name):
    cls = _series_classes()[name]
    x = sp.Symbol("x")
    assert cls(sp.Integer(0)) == cls.taylor()[0]           # exact, via eval
    assert isinstance(cls(x), series.SeriesFunction)        # stays opaque
    assert float(cls.numpy_impl()(0.0)) == float(cls.taylor()[0])
    d = series.derivative(cls)
    assert float(d.numpy_impl()(0.0)) == float(cls.taylor()[1])


def _fact(n):
    return Fraction(math.factorial(n))


# Exact Taylor coefficients in x = θ², written from the textbook series.
EXACT_TAYLOR = {
    "so3_sin_over_theta": lambda k: Fraction((-1) ** k) / _fact(2 * k + 1),
    "so3_one_minus_cos_over_theta2": lambda k: Fraction((-1) ** k) / _fact(2 * k + 2),
    "so3_theta_minus_sin_over_theta3": lambda k: Fraction((-1) ** k) / _fact(2 * k + 3),
    # (θ/2)cot(θ/2) = Σ (−1)ⁿ B₂ₙ θ²ⁿ/(2n)!  ⇒  coefficient of xᵏ = (−1)ᵏ B₂ₖ₊₂/(2k + 2)!
    "so3_inv_jacobian_coeff": lambda k: Fraction((-1) ** k) * Fraction(str(sp.bernoulli(2 * k + 2))) / _fact(2 * k + 2),
}


def _series_mul(a, b, n):
    return [sum(a[i] * b[k - i] for i in range(k + 1)) for k in range(n)]


def _theta_over_sin_in_u(n):
    """Coefficients of θ/sin θ in u = 1 − cos θ, by an independent route: write both
    sides as power series in s = θ² and solve Σ c_k u(s)ᵏ = θ/sin θ (s) term by term
    (u(s) has no constant term, so the system is triangular)."""
    sin_over = [Fraction((-1) ** k) / _fact(2 * k + 1) for k in range(n)]
    inv = [Fraction(0)] * n                        # θ/sin θ = 1/(sin θ/θ)
    inv[0] = Fraction(1)
    for k in range(1, n):
        inv[k] = -sum(sin_over[i] * inv[k - i] for i in range(1, k + 1))
    u = [Fraction(0)] + [Fraction((-1) ** (k + 1)) / _fact(2 * k) for k in range(1, n)]
    coeffs, power, acc = [], [Fraction(1)] + [Fraction(0)] * (n - 1), [Fraction(0)] * n
    for k in range(n):
        # u(s)ᵏ starts at sᵏ with coefficient (1/2)ᵏ
        c = (inv[k] - acc[k]) / power[k]
        coeffs.append(c)
        acc = [acc[i] + c * power[i] for i in range(n)]
        power = _series_mul(power, u, n)
    return coeffs


def test_exact_taylor_coefficients():
    for name, coef in EXACT_TAYLOR.items():
        got = _series_classes()[name].taylor()
        assert len(got) >= 16
        for k, c in enumerate(got):
            assert Fraction(str(c)) == coef(k), (name, k, c, coef(k))
    got = _series_classes()["so3_theta_over_sin_of_u"].taylor()
    want = _theta_over_sin_in_u(len(got))
    assert [Fraction(str(c)) for c in got] == want


def test_derivative_taylor_coefficients_are_shifted_exactly():
    for name in REFERENCES:
        cls = _series_classes()[name]
        d1, d2 = series.derivative(cls), series.derivative(series.derivative(cls))
        t, t1, t2 = cls.taylor(), d1.taylor(), d2.taylor()
        assert list(t1) == [k * t[k] for k in range(1, len(t))]
        assert list(t2) == [k * (k - 1) * t[k] for k in range(2, len(t))]
        assert d1.threshold == cls.threshold
        # SymPy's chain rule goes through the series function's derivative
        x = sp.Symbol("x")
        assert sp.diff(cls(x**2), x) == 2 * x * d1(x**2)


def test_series_branch_truncation_is_below_round_off():
    # The series branch keeps enough terms that the first omitted one, at the
    # threshold, is < 1e-18 of the function's scale (series.SERIES_TOLERANCE).
    for name in REFERENCES:
        for order in range(3):
            cls = _series_class(name, order)
            n = cls.series_terms()
            t = cls.taylor()
            assert n < len(t)
            scale = max(abs(float(c)) * cls.threshold ** k for k, c in enumerate(t))
            assert abs(float(t[n])) * cls.threshold ** n < 1e-18 * scale


# Float: generated C++ instantiated with float evaluates the shorter series of
# series.FLOAT_SERIES_TOLERANCE (render.py picks it with std::is_same<Scalar, float>).
EPS_FLOAT = 2.0 ** -23


def test_float_series_truncation_is_below_float_round_off():
    # The same margin as double's: the first omitted term, at the threshold, is below
    # FLOAT_SERIES_TOLERANCE (5.4e-10, ~110× under float's unit round-off 6e-8).
    assert series.FLOAT_SERIES_TOLERANCE < 2.0 ** -24 / 100
    for name in REFERENCES:
        for order in range(3):
            cls = _series_class(name, order)
            n = cls.series_terms(series.FLOAT_SERIES_TOLERANCE)
            t = cls.taylor()
            assert n <= cls.series_terms()
            scale = max(abs(float(c)) * cls.threshold ** k for k, c in enumerate(t))
            assert abs(float(t[n])) * cls.threshold ** n < series.FLOAT_SERIES_TOLERANCE * scale


@pytest.mark.parametrize("order", [0, 1, 2])
@pytest.mark.parametrize("name", sorted(REFERENCES))
def test_float_series_in_float_arithmetic_matches_reference(name, order):
    # The float series, evaluated by Horner in float32 as the C++ does, against the 80-digit
    # reference at arguments below the threshold. Truncation is < 5.4e-10 (test above), so
    # what is left is Horner's round-off and the rounding of the coefficients: the worst
    # measured is 0.97 float ε (ε = 2⁻²³), so 4 ε. Two terms fewer measure 207 ε (fails).
    cls = _series_class(name, order)
    coeffs = [np.float32(float(c)) for c in cls.series_coefficients(series.FLOAT_SERIES_TOLERANCE)]
    thr = cls.threshold
    for x in [1e-6, 1e-3, 0.1 * thr, 0.5 * thr, 0.9 * thr, thr * (1 - 1e-6)]:
        xf = np.float32(x)
        got = np.float32(0.0)
        for c in reversed(coeffs):
            got = np.float32(got * xf + c)
        ref = _reference(name, order, float(xf))
        rel = abs(float(got) - ref) / abs(ref)
        assert rel <= 4 * EPS_FLOAT, (name, order, x, float(got), ref, rel / EPS_FLOAT)
