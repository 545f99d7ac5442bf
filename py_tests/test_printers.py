"""The expression printers: NumPy names that exist in every NumPy pyproject.toml admits;
and the KernelSpec check of the main output's role that kernels.json reports."""

from __future__ import annotations

import pytest
import sympy as sp

from derive.codegen import body
from derive.codegen.printers import CppPrinter, PythonPrinter

x, y = sp.symbols("x y", real=True)


@pytest.mark.parametrize("expr, numpy, cpp", [
    (sp.acos(x), "np.arccos(x)", "acos(x)"),
    (sp.asin(x), "np.arcsin(x)", "asin(x)"),
    (sp.atan(x), "np.arctan(x)", "atan(x)"),
    (sp.atan2(y, x), "np.arctan2(y, x)", "atan2(y, x)"),
    (sp.cos(x), "np.cos(x)", "cos(x)"),
    (sp.sqrt(x), "np.sqrt(x)", "sqrt(x)"),
    (sp.cot(x), "(1.0/np.tan(x))", "(Scalar(1)/tan(x))"),
])
def test_function_names(expr, numpy, cpp):
    assert PythonPrinter({}).doprint(expr) == numpy
    assert CppPrinter({}).doprint(expr) == cpp


@pytest.mark.parametrize("expr", [sp.sinh(x), sp.Function("f")(x), sp.erf(x)])
def test_a_function_without_a_known_numpy_name_is_an_error(expr):
    with pytest.raises(ValueError, match=rf"function {type(expr).__name__} has no NumPy counterpart"):
        PythonPrinter({}).doprint(expr)


def test_an_inverse_trigonometric_call_is_stored_through_out():
    # the outermost ufunc writes straight into the output, under its NumPy 1 name too
    line = body._store("e[..., 0]", PythonPrinter({}).doprint(sp.atan2(y, x)), "    ")
    assert line == "    np.arctan2(y, x, out=e[..., 0])"


def test_a_kernel_spec_with_an_unknown_main_role_is_refused():
    # kernels.json's roles are residual | value | jacobian; a spec names its main one
    import dataclasses

    from derive.errors import relative_pose
    from derive.kernel import SpecError
    assert relative_pose.SE3_EXP_KERNEL.main_role == "value"
    assert relative_pose.SE3_LEFT_KERNEL.main_role == "residual"
    with pytest.raises(SpecError, match=r"kernel Se3Exp: main_role must be one of residual, value, got 'output'"):
        dataclasses.replace(relative_pose.SE3_EXP_KERNEL, main_role="output")
