"""slamjac: symbolic derivation, audit and code generation for SLAM error terms.

The authoring API (KernelSpec, Input, JacobianSpec, let, the retractions, the modules lie
and camera; docs/api.md) is importable from here: ``from slamjac import KernelSpec``. It
is loaded on first use (derive/api.py), so importing the package alone imports no SymPy.
"""

__version__ = "0.1.0"

# derive/api.py's __all__ (py_tests/test_api.py checks they agree)
__all__ = [
    "KernelSpec", "Input", "JacobianSpec", "KINDS", "SpecError",
    "let", "let_element", "let_log", "adopt", "derive", "group_element", "GroupElement",
    "sampled_function", "SampledFunction", "series_function", "SeriesFunction",
    "series_derivative",
    "Retraction", "euclidean", "euclidean_stack", "SO3_LEFT", "SO3_RIGHT", "SO3xR3_LEFT",
    "SE3_LEFT", "SE3_RIGHT", "QUAT_LEFT", "QUAT_RIGHT", "QUAT_RIGHT_SMALL_ANGLE",
    "QUAT_VECTOR_ADDITIVE", "R3_QUAT_RIGHT", "R3_QUAT_RIGHT_SMALL_ANGLE", "LINE_ORTHONORMAL",
    "HandFormulaSpec",
    "lie", "camera",
]


def __getattr__(name):
    if name in __all__:
        from . import api
        value = getattr(api, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
