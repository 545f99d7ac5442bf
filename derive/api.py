"""The public authoring API: everything a kernel definition needs, in one place.

Users write ``from slamjac import KernelSpec, Input, JacobianSpec, let, SE3_LEFT, lie``;
the project's own families (derive/errors/) import the same names the same way
(``from .. import …``). The package root (derive/__init__.py) loads this module on first
use of one of these names, so ``slamjac --version`` and ``slamjac list`` import no SymPy.
docs/api.md lists every name with its contract (scripts/api_reference.py writes it from
the docstrings; py_tests/test_api.py keeps the two in step).
"""

from __future__ import annotations

from . import camera, lie
from .chain_rule import GroupElement, group_element
from .hand import HandFormulaSpec
from .kernel import (KINDS, Input, JacobianSpec, KernelSpec, SampledFunction, adopt, derive, let,
                     let_element, let_log, sampled_function)
from .retractions import (LINE_ORTHONORMAL, QUAT_LEFT, QUAT_RIGHT, QUAT_RIGHT_SMALL_ANGLE,
                          QUAT_VECTOR_ADDITIVE, R3_QUAT_RIGHT, R3_QUAT_RIGHT_SMALL_ANGLE, SE3_LEFT,
                          SE3_RIGHT, SO3_LEFT, SO3_RIGHT, Retraction, SO3xR3_LEFT, euclidean,
                          euclidean_stack)
from .series import SeriesFunction, series_function
from .series import derivative as series_derivative
from .spec import SpecError

# The order docs/api.md follows: defining a kernel, naming intermediates, retractions,
# building blocks, auditing hand formulas.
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
