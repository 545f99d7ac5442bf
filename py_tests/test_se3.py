"""SE(3) building blocks (derive/lie.py), the Lie-group chain rule (derive/kernel.py),
and the relative pose kernels at the angles where Log is delicate.

References are independent: py_tests/numeric.py (Exp by matrix exponential, Log by a
quaternion route and a linear solve), plain symbolic differentiation, and finite
differences. Tolerances are in units of ε = 2.2e-16 or say why.
"""

from __future__ import annotations

import functools
import importlib
import json
import math
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from derive import lie, series
from derive.chain_rule import GROUP_RETRACTIONS, group_element, right_tangent
from derive.kernel import JacobianSpec, KernelSpec, Input, derive
from derive.retractions import SE3_LEFT, SE3_RIGHT, Retraction

from . import numeric as N

EPS = N.EPS
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "generated" / "python"))
KERNELS = {k["name"]: k for k in json.loads((ROOT / "generated" / "kernels.json").read_text())}
_xi = lie.vector_symbols("xi", 6)
_R = lie.matrix_symbols("R", 3, 3)
_t = lie.vector_symbols("t", 3)


@functools.cache
def _fn(name):
    exprs = {"jl": lie.se3_left_jacobian, "jr": lie.se3_right_jacobian,
             "jl_inv": lie.se3_left_jacobian_inverse, "jr_inv": lie.se3_right_jacobian_inverse,
             "ad": lie.se3_ad}
    if name == "exp":
        f = series.lambdify(list(_xi), lie.se3_matrix(*lie.se3_exp(_xi)))
    elif name == "log":
        # cse=True: Log's branches repeat large subtrees; printing them once is ~10× faster
        g = sp.lambdify(list(_R) + list(_t), lie.se3_log(_R, _t),
                        modules=[series.numeric_namespace(), "numpy"], cse=True)
        return lambda R, t: np.array(g(*np.ravel(R), *t), dtype=float).reshape(6)
    else:
        f = series.lambdify(list(_xi), exprs[name](_xi))
    return lambda x: np.array(f(*np.asarray(x, dtype=float)), dtype=float)


def _twists(n, seed=3, max_angle=3.0):
    rng = np.random.default_rng(seed)
    w = N.rotation_vectors(rng, n, max_angle)
    return np.concatenate([w, rng.uniform(-2, 2, size=(n, 3))], axis=1)


def _kernel(name):
    meta = KERNELS[name]
    return getattr(importlib.import_module(meta["python_module"]), meta["python_function"])


# --- building blocks ---------------------------------------------------------------------
def test_exp_matches_the_matrix_exponential():
    # Rodrigues + J_l against expm of the twist: O(1) entries, a few ε each (|v| ≤ 3.5).
    for x in _twists(60):
        R, t = N.se3_exp(x)
        T = _fn("exp")(x)
        np.testing.assert_allclose(T[:3, :3], R, rtol=0, atol=64 * EPS)
        np.testing.assert_allclose(T[:3, 3], t, rtol=0, atol=64 * EPS)


def test_log_inverts_exp_on_the_whole_range():
    # Angles 0 … π − 1e-6: Log(Exp(ξ)) = ξ to ≲ 10ε·|ξ| (the near-π branch included).
    rng = np.random.default_rng(4)
    angles = [0.0, 1e-12, 1e-9, 1e-5, 0.44, 0.45, 1.0, 1.6, 2.5, 3.0, math.pi - 1e-3, math.pi - 1e-6]
    for ang in angles:
        for _ in range(4):
            w = N.random_unit_vectors(rng, 1)[0] * ang
            x = np.concatenate([w, rng.uniform(-2, 2, 3)])
            R, t = N.se3_exp(x)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)   # lambdify's Piecewise evaluates both branches
                got = _fn("log")(R, t)
            ref = N.se3_log_via_quaternion(R, t)
            assert np.max(np.abs(got - ref)) <= 32 * EPS * (1 + np.abs(ref).max()), (ang, got, ref)


def test_adjoint_conjugates_exp():
    # Exp(Ad_T·ξ) = T·Exp(ξ)·T⁻¹ (eq 117), all by matrix exponentials.
    for x, y in zip(_twists(20, 5), _twists(20, 6)):
        T = N.expm(N.se3_hat(y))
        A = series.lambdify(list(_R) + list(_t), lie.se3_adjoint(_R, _t))(*T[:3, :3].ravel(), *T[:3, 3])
        lhs = N.expm(N.se3_hat(np.asarray(A, dtype=float) @ x))
        np.testing.assert_allclose(lhs, T @ N.expm(N.se3_hat(x)) @ np.linalg.inv(T), atol=1e-12)


def test_small_adjoint_is_the_bracket():
    for x, y in zip(_twists(20, 7), _twists(20, 8)):
        X, Y = N.se3_hat(x), N.se3_hat(y)
        bracket = X @ Y - Y @ X
        got = _fn("ad")(x) @ y
        np.testing.assert_allclose(N.se3_hat(got), bracket, atol=1e-13)


@pytest.mark.parametrize("side", ["left", "right"])
def test_jacobians_against_finite_differences_of_exp(side):
    # Exp(ξ + δ) ≈ Exp(J_l·δ)·Exp(ξ) ≈ Exp(ξ)·Exp(J_r·δ): column k of J is the tangent
    # of the curve, read by a central difference (h = 1e-6: truncation h² ≈ 1e-12,
    # rounding ε/h ≈ 2e-10) of the independent expm-based Exp.
    h = 1e-6
    for x in _twists(25, 9):
        J = _fn("jl" if side == "left" else "jr")(x)
        T0 = N.expm(N.se3_hat(x))
        cols = []
        for k in range(6):
            d = np.zeros(6)
            d[k] = h
            Tp, Tm = N.expm(N.se3_hat(x + d)), N.expm(N.se3_hat(x - d))
            D = (Tp - Tm) / (2 * h)
            M = D @ np.linalg.inv(T0) if side == "left" else np.linalg.inv(T0) @ D
            cols.append(np.concatenate([N.vee(M[:3, :3]), M[:3, 3]]))
        np.testing.assert_allclose(J, np.stack(cols, axis=1), atol=2e-8)
        inv = _fn("jl_inv" if side == "left" else "jr_inv")(x)
        np.testing.assert_allclose(inv @ J, np.eye(6), atol=1e-12)


def test_jacobians_are_finite_at_zero_and_the_series_branch_is_exact():
    for name in ("jl", "jr", "jl_inv", "jr_inv"):
        np.testing.assert_array_equal(_fn(name)(np.zeros(6)), np.eye(6))
    # J_r⁻¹(ξ) = I + ½ad_ξ + (1/12)ad_ξ² + O(|ξ|⁴) (Bernoulli numbers): at |ξ| = 1e-3 the
    # remainder is ~1e-12·|ξ|⁴·/720 — far below round-off.
    x = 1e-3 * _twists(1, 10)[0]
    ad = N.se3_ad(x)
    np.testing.assert_allclose(_fn("jr_inv")(x), np.eye(6) + ad / 2 + ad @ ad / 12, atol=4 * EPS)


# --- the Lie-group chain rule ---------------------------------------------------------------
def _log_spec(name, residual, retraction):
    return KernelSpec(name=name, family="test", summary="", conventions="", section="5", equations=(),
                      inputs=(Input("R", "rotation", (3, 3), ""), Input("t", "vector", (3,), "")),
                      residual=residual, residual_name="xi",
                      jacobians=(JacobianSpec("J", ("R", "t"), retraction, ""),))


@pytest.mark.parametrize("retraction", [SE3_RIGHT], ids=["right"])
def test_log_rule_equals_plain_differentiation(retraction):
    # The rule (J_r⁻¹(e)·η) against SymPy's plain chain rule through Log's closed form,
    # evaluated where the regular branch holds (θ ≤ π/2 … 3.0 through both branches).
    from derive.kernel import let_log
    ruled = derive(_log_spec("Ruled", lambda R, t: let_log("xi", group_element(lie.SE3, R, t)), retraction))
    # Plain: Log's closed form (SO(3) part as derive/lie.py's so3_log, no branch), every
    # entry differentiated by SymPy.
    def plain_log(R, t):
        w = lie.so3_log(R)
        return w.col_join(lie.so3_left_jacobian_inverse(w) * t)
    plain = derive(_log_spec("Plain", plain_log, retraction))
    args = list(ruled.symbols["R"]) + list(ruled.symbols["t"])
    # cse=True: the plain chain rule's expression is large; lambdify shares its subterms.
    modules = [series.numeric_namespace(), "numpy"]
    f_plain = sp.lambdify(args, plain.expand_intermediates(plain.jacobians["J"]), modules=modules, cse=True)
    for x in _twists(12, 11, 3.0)[-6:]:              # generic angles in (0, 3]
        R, t = N.se3_exp(x)
        a = [*R.ravel(), *t]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            np.testing.assert_allclose(_evaluate_in_order(ruled, ruled.jacobians["J"], dict(zip(args, a))),
                                       np.array(f_plain(*a), float), rtol=1e-9, atol=1e-9)


def _evaluate_in_order(derived, M, values):
    """M of a derivation at one point, its intermediates evaluated one by one in their
    order (the kernel's own evaluation order) rather than substituted into one tree."""
    values = dict(values)
    modules = [series.numeric_namespace(), "numpy"]
    for sym, expr in derived.intermediates:
        free = sorted(sp.sympify(expr).free_symbols, key=sp.default_sort_key)
        values[sym] = float(sp.lambdify(free, expr, modules=modules)(*[values[s] for s in free]))
    free = sorted(sp.Matrix(M).free_symbols, key=sp.default_sort_key)
    return np.array(sp.lambdify(free, sp.Matrix(M), modules=modules)(*[values[s] for s in free]), float)


@pytest.mark.parametrize("name, side", sorted(GROUP_RETRACTIONS.items()))
def test_declared_group_retractions_agree_with_the_chain_rule(name, side):
    # kernel.py's fast path (η = δ or Ad_{x⁻¹}δ) against the generic η = vee(x⁻¹·dx) of the
    # retraction itself (a copy under another name takes the generic path).
    from derive.chain_rule import tangent_map
    retraction = {"se3_left": SE3_LEFT, "se3_right": SE3_RIGHT}[name]
    anonymous = Retraction(name="anonymous", dim=6, arity=2, update="", apply=retraction.apply)
    x = group_element(lie.SE3, _R, _t)
    symbols = {"R": _R, "t": _t}
    jac = JacobianSpec("J", ("R", "t"), retraction, "")
    fast = right_tangent(x, jac, symbols, [], sp.zeros(0, 6), {})
    maps = tangent_map(anonymous, [_R, _t])
    flat = list(_R) + list(_t)
    generic = right_tangent(x, JacobianSpec("J", ("R", "t"), anonymous, ""), symbols, flat,
                             sp.Matrix.vstack(*maps), {})
    f = series.lambdify(flat, fast - generic)
    for y in _twists(5, 12):
        R, t = N.se3_exp(y)
        assert np.abs(np.array(f(*R.ravel(), *t), float)).max() < 1e-13


# --- the kernels at the delicate angles, and the approximations -------------------------------
def _inputs(e, seed=13):
    rng = np.random.default_rng(seed)
    xi = N.se3_exp(_twists(20, seed)[-1])          # generic poses (the list starts at angle 0)
    xj = N.se3_exp(_twists(20, seed + 1)[-1])
    z = N.se3_compose(N.se3_compose(N.se3_inverse(xi), xj), N.se3_inverse(N.se3_exp(e)))
    del rng
    return [xi[0], xi[1], xj[0], xj[1], z[0], z[1]]


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-5, 1.0, math.pi - 1e-3, math.pi - 1e-6])
@pytest.mark.parametrize("name", ["RelativePoseErrorSe3Left", "RelativePoseErrorSe3Right"])
def test_delicate_angles_against_finite_differences(name, angle):
    # Central FD with h = 1e-8 under the kernel's own retraction: small enough never to
    # cross π at π − 1e-6; error ≈ ε·|e|/h ≈ 1e-7 (truncation h² negligible); tolerance
    # 1e-6 of max|J| — a sign or term error is ≥ 1e-2 of it.
    rng = np.random.default_rng(int(angle * 1e6) % 1000)
    w = N.random_unit_vectors(rng, 1)[0] * angle
    e = np.concatenate([w, rng.uniform(-2, 2, 3)])
    x = _inputs(e)
    fn = _kernel(name)
    r, J_i, J_j = fn(*x)
    assert np.all(np.isfinite(r)) and np.all(np.isfinite(J_i)) and np.all(np.isfinite(J_j))
    ref = N.se3_log_via_quaternion(*N.se3_compose(N.se3_inverse((x[4], x[5])),
                                                   N.se3_compose(N.se3_inverse((x[0], x[1])), (x[2], x[3]))))
    assert np.abs(r - ref).max() <= 64 * EPS * (math.pi + 10), (r, ref)
    retraction = KERNELS[name]["outputs"][1]["retraction"]
    h = 1e-8
    for J, slots in ((J_i, (0, 1)), (J_j, (2, 3))):
        fd = np.empty((6, 6))
        for k in range(6):
            d = np.zeros(6)
            d[k] = h
            plus, minus = list(x), list(x)
            plus[slots[0]], plus[slots[1]] = N.retract(retraction, [x[slots[0]], x[slots[1]]], d)
            minus[slots[0]], minus[slots[1]] = N.retract(retraction, [x[slots[0]], x[slots[1]]], -d)
            fd[:, k] = (fn(*plus, with_J_i=False, with_J_j=False)[0]
                        - fn(*minus, with_J_i=False, with_J_j=False)[0]) / (2 * h)
        assert np.abs(J - fd).max() <= 1e-6 * np.abs(fd).max(), (angle, np.abs(J - fd).max())


@pytest.mark.parametrize("order, exponent", [(1, 2), (0, 1)])
def test_approximate_jacobians_error_grows_as_stated(order, exponent):
    # J_r⁻¹ = I + ½ad_e + (1/12)ad_e² + O(|e|⁴): dropping from order 1 leaves (1/12)ad_e²·A,
    # from order 0 ½ad_e·A (A = ±Ad_{x_j⁻¹}): the error of J_i, J_j is |e|^exponent times a
    # constant predicted from numeric.py's ad and Ad. Checked: the predicted leading term
    # matches within 2 % at |e| ≈ 3e-3, and the measured growth exponent over a decade.
    exact, approx = _kernel("RelativePoseErrorSe3Left"), _kernel(f"RelativePoseErrorSe3LeftApproximate{order}")
    e0 = np.random.default_rng(21).normal(size=6)
    e0 = e0 / np.linalg.norm(e0)
    errs = []
    for s in (3e-3, 3e-2):
        x = _inputs(s * e0)
        _, Ji, Jj = exact(*x)
        _, Ai, Aj = approx(*x)
        errs.append(np.abs(Aj - Jj).max())
        ad = N.se3_ad(s * e0)
        Adj = N.se3_adjoint(*N.se3_inverse((x[2], x[3])))
        lead = (ad @ ad / 12 if order == 1 else ad / 2) @ Adj
        assert np.abs((Aj - Jj) + lead).max() <= 0.02 * np.abs(lead).max(), s
        np.testing.assert_allclose(Ai, -Aj, atol=1e-13)     # J_i = −J_j for this error
    measured = math.log10(errs[1] / errs[0])
    assert abs(measured - exponent) < 0.05, measured


# --- the Exp kernels ----------------------------------------------------------------------
_EXP_ANGLES = [0.0, 1e-9, 1e-5, 1e-3, 0.999, 1.0, 1.001, 2.0, math.pi - 1e-6, 4.0, 6.0]


def _exp_cases():
    rng = np.random.default_rng(5)
    w = N.random_unit_vectors(rng, len(_EXP_ANGLES)) * np.array(_EXP_ANGLES)[:, None]
    return np.concatenate([w, rng.uniform(-2, 2, size=(len(_EXP_ANGLES), 3))], axis=1)


@pytest.mark.parametrize("dtype, tol", [(np.float64, 16 * EPS), (np.float32, 16 * 1.2e-7)])
def test_exp_kernels_against_independent_references(dtype, tol):
    # R, t against expm of ξ^ (scaling and squaring), J_r, J_l against their power
    # series in ad_ξ; at 0, near the series switch (θ² = 1) and up to |ω| = 6. The
    # entries are O(1 + |v|) ≤ 5: tolerance 16 ulp of that (measured ≤ 4 ulp).
    xi = _exp_cases()
    R, t = _kernel("Se3Exp")(xi.astype(dtype))
    J_r, J_l = _kernel("Se3ExpJacobians")(xi.astype(dtype))
    assert R.dtype == t.dtype == J_r.dtype == dtype
    for s, x in enumerate(xi):
        R_ref, t_ref = N.se3_exp(x)
        assert np.abs(R[s] - R_ref).max() <= tol * 5, (x, R[s] - R_ref)
        assert np.abs(t[s] - t_ref).max() <= tol * 5, (x, t[s] - t_ref)
        assert np.abs(J_r[s] - N.se3_jacobian_by_series(x, "right")).max() <= tol * 5, x
        assert np.abs(J_l[s] - N.se3_jacobian_by_series(x, "left")).max() <= tol * 5, x


def test_exp_jacobians_are_the_derivatives_of_the_exp_kernel():
    # Exp(ξ + hδ) ≈ Exp(ξ)·Exp(h·J_r·δ) ≈ Exp(h·J_l·δ)·Exp(ξ): central differences of the
    # kernel's own Exp, read through numeric.py's Log; h = 1e-6, error ≈ h² + ε/h ≈ 1e-10.
    exp, jac = _kernel("Se3Exp"), _kernel("Se3ExpJacobians")
    h = 1e-6
    for x in _exp_cases():
        if np.linalg.norm(x[:3]) > math.pi - 1e-3:
            continue                        # Log of the neighbours would wrap around π
        J_r, J_l = jac(x)
        T = exp(x)
        for k in range(6):
            d = np.zeros(6)
            d[k] = h
            Tp, Tm = exp(x + d), exp(x - d)
            right = (N.se3_log(*N.se3_compose(N.se3_inverse(T), Tp))
                     - N.se3_log(*N.se3_compose(N.se3_inverse(T), Tm))) / (2 * h)
            left = (N.se3_log(*N.se3_compose(Tp, N.se3_inverse(T)))
                    - N.se3_log(*N.se3_compose(Tm, N.se3_inverse(T)))) / (2 * h)
            assert np.abs(right - J_r[:, k]).max() <= 1e-8, (x, k)
            assert np.abs(left - J_l[:, k]).max() <= 1e-8, (x, k)


def test_exp_and_log_kernels_are_inverse():
    # Log(Exp(ξ)) = ξ for |ω| < π, through both generated kernels, up to π − 1e-6 to a
    # few ulp (measured ≤ 2.1 ε; tolerance 16 ε·(1 + |ξ|)).
    exp, log = _kernel("Se3Exp"), _kernel("Se3Log")
    for x in _exp_cases():
        if np.linalg.norm(x[:3]) >= math.pi:
            continue
        R, t = exp(x)
        back = log(R, t, with_J_right=False, with_J_left=False)[0]
        assert np.abs(back - x).max() <= 16 * EPS * (1 + np.abs(x).max()), x
