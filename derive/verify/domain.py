"""A kernel's declared domain as a NumPy test, for rejection sampling (needs SymPy).

A KernelSpec's ``domain`` is a tuple of conditions, each a SymPy relation (or a Boolean
combination of relations: And, Or) over

* the kernel's inputs, by name: a vector input is a column Matrix (``X[2]``), a matrix input
  a Matrix (``R[0, 0]``), a scalar input its symbol (``rho``);
* the residual's named intermediates, the names given to ``let`` (``X_cam[2]``, the depth
  Z' of reprojection's X' = R·X + t), with the shape of the value named.

A condition is written as text, parsed by SymPy with those names bound
(``"X_cam[2] > 0.1"``), or as a function of the {name: Matrix} namespace returning the
relation (``lambda v: v["X_cam"][2] > 0.1``). ``compile_domain`` expands each intermediate
into the inputs and returns one NumPy function that maps the sampled inputs {name: (n, …)}
to a boolean mask (n,): True where every condition holds (and is finite). A condition that
names something else, or is not a relation, raises SpecError naming the kernel and the
condition.
"""

from __future__ import annotations

import warnings

import numpy as np
import sympy as sp
from sympy.parsing.sympy_parser import parse_expr

from ..kernel import KernelSpec, evaluate_residual
from ..spec import SpecError


def _namespace(spec: KernelSpec):
    symbols = {inp.name: inp.symbols() for inp in spec.inputs}
    named: dict[str, sp.Matrix] = {}
    _, definitions, _, _, _ = evaluate_residual(spec, symbols, named)
    space: dict[str, object] = {}
    for inp in spec.inputs:
        M = symbols[inp.name]
        space[inp.name] = M[0, 0] if len(inp.shape) == 0 else M
    for name, M in named.items():
        space.setdefault(name, M[0, 0] if M.shape == (1, 1) else M)
    return symbols, definitions, space


def _condition(spec: KernelSpec, cond, space):
    what = cond if isinstance(cond, str) else getattr(cond, "__name__", repr(cond))
    try:
        if isinstance(cond, str):
            expr = parse_expr(cond, local_dict=dict(space), evaluate=True)
        elif callable(cond):
            expr = cond(dict(space))
        else:
            raise TypeError("a condition is text or a function")
    except SpecError:
        raise
    except Exception as exc:                      # noqa: BLE001 — any parse or call failure
        raise SpecError(f"kernel {spec.name}: domain condition {what!r} is invalid: "
                        f"{type(exc).__name__}: {exc}".splitlines()[0]) from None
    if not isinstance(expr, (sp.core.relational.Relational, sp.logic.boolalg.Boolean)) or expr in (sp.true, sp.false):
        raise SpecError(f"kernel {spec.name}: domain condition {what!r} is not a relation "
                        f"(e.g. 'X_cam[2] > 0.1'), got {expr!r}")
    known = {s for v in space.values() for s in (v.free_symbols if hasattr(v, "free_symbols") else ())}
    unknown = sorted(s.name for s in expr.free_symbols if s not in known)
    if unknown:
        raise SpecError(f"kernel {spec.name}: domain condition {what!r} names unknown {', '.join(unknown)} "
                        f"(inputs and let() names of the residual only)")
    return expr


def _numeric_series():
    """NumPy versions of derive/series.py's functions (sin θ/θ, …): the Taylor polynomial
    below the function's threshold, the closed form above, as the generated code does."""
    from .. import series
    table = {}
    for name, cls in series._REGISTRY.items():
        def f(x, cls=cls):
            coeffs = [float(c) for c in cls.taylor()]
            closed = sp.lambdify(series._X, cls.closed_form, modules="numpy")
            x = np.asarray(x, dtype=float)
            small = x < cls.threshold
            with np.errstate(all="ignore"):
                big = closed(np.where(small, cls.threshold, x))
            return np.where(small, np.polynomial.polynomial.polyval(x, coeffs), big)
        table[name] = f
    return table


def lambdify(args, expr):
    """sympy.lambdify to NumPy, knowing derive/series.py's functions."""
    return sp.lambdify(args, expr, modules=[_numeric_series(), "numpy"])


def compile_domain(spec: KernelSpec):
    """None when the kernel declares no domain, else mask(inputs) -> bool array (n,)."""
    if not spec.domain:
        return None
    symbols, definitions, space = _namespace(spec)
    exprs = [_condition(spec, c, space) for c in spec.domain]
    expr = sp.And(*exprs)
    for sym, value in reversed(definitions):
        expr = expr.xreplace({sym: value})
    args = [sym for inp in spec.inputs for sym in symbols[inp.name]]
    fn = lambdify(args, expr)

    def mask(inputs) -> np.ndarray:
        flat = []
        n = None
        for inp in spec.inputs:
            x = np.asarray(inputs[inp.name], dtype=float)
            n = x.shape[0]
            flat.extend(x.reshape(n, -1)[:, k] for k in range(max(1, int(np.prod(inp.shape)))))
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out = fn(*flat)
        return np.broadcast_to(np.asarray(out, dtype=bool), (n,)).copy()

    return mask


# --- inputs sampled by the caller (kernel.sampled_function) -------------------------------
# A residual written as I(p) for a function known by its value and gradient inputs (an
# image the caller samples at the warped pixel p) is only consistent when those inputs are
# the value and gradient of one function at the current p. The verifier then plays the
# caller: it samples a fixed smooth test function at p (computed from the other inputs) and
# re-samples it at every finite-difference step, so the check covers ∂I/∂p = ∇I as well.
def _test_function(x: np.ndarray):
    """f(x) = 100 + Σ_k a_k·sin(ω_k·x + φ_k) (x: (n, d)) and its gradient (n, d): smooth on
    the scale of the FD steps, gradients of a few units, different along every axis."""
    n, d = x.shape
    amps = np.array([50.0, 30.0, 20.0])
    rows = np.arange(1, d + 1, dtype=float)
    omegas = np.stack([0.05 * np.cos(rows * (k + 1.3)) + 0.02 * (k + 1) for k in range(3)])   # (3, d)
    phis = np.array([0.1, 1.3, 2.2])
    phase = x @ omegas.T + phis
    value = 100.0 + np.sin(phase) @ amps
    grad = (np.cos(phase) * amps) @ omegas
    return value, grad


def sampled_inputs(spec: KernelSpec):
    """None when the residual samples no function, else derived(inputs) -> inputs with every
    sampled function's value and gradient inputs set from the test function at its argument."""
    from ..kernel import SampledFunction
    symbols = {inp.name: inp.symbols() for inp in spec.inputs}
    residual, definitions, values, _, _ = evaluate_residual(spec, symbols)
    exprs = [residual] + list(values.values())
    apps = set()
    for M in exprs:
        for e in M:
            apps |= {a for a in sp.sympify(e).atoms(sp.Function) if isinstance(a, SampledFunction)}
    if not apps:
        return None
    where = {}
    for inp in spec.inputs:
        for k, sym in enumerate(symbols[inp.name]):
            where[sym] = (inp.name, k)
    args = [sym for inp in spec.inputs for sym in symbols[inp.name]]
    plans = []
    for app in sorted(apps, key=str):
        cls = type(app)
        targets = [cls.value, *cls.gradient]
        if not all(t in where for t in targets):
            raise SpecError(f"kernel {spec.name}: sampled function {cls.__name__}'s value and gradient "
                            f"must be input entries to be verified")
        arg_exprs = []
        for a in app.args:
            for sym, value in reversed(definitions):
                a = a.xreplace({sym: value})
            arg_exprs.append(a)
        plans.append((lambdify(args, arg_exprs), [where[t] for t in targets]))

    def derived(inputs):
        out = {k: np.array(v, dtype=float, copy=True) for k, v in inputs.items()}
        n = next(iter(out.values())).shape[0]
        flat = [out[inp.name].reshape(n, -1)[:, k] for inp in spec.inputs
                for k in range(max(1, int(np.prod(inp.shape))))]
        for fn, targets in plans:
            with np.errstate(all="ignore"):
                x = np.stack([np.broadcast_to(np.asarray(v, dtype=float), (n,)) for v in fn(*flat)], axis=1)
            value, grad = _test_function(x)
            for (name, k), column in zip(targets, [value, *grad.T]):
                view = out[name].reshape(n, -1)
                view[:, k] = column
                out[name] = view.reshape(out[name].shape)
        return out

    return derived
