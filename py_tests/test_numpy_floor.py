"""The generated Python needs nothing beyond the NumPy that pyproject.toml admits
(numpy>=1.24): every np.* name the modules reference exists in the NumPy running the test,
and none is a name NumPy 2 added. scripts/test_numpy_floor.sh runs this file (and every
other test marked numpy_only) under NumPy 1.24; `pytest py_tests` runs it under the newest.
"""

from __future__ import annotations

import ast
import os
import re
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only

REPO = Path(__file__).resolve().parents[1]
MODULES = sorted((REPO / "generated" / "python" / "slamjac_kernels").glob("*.py"))

# Names that first appeared in NumPy 2.0 or 2.1 (its release notes: the array-API aliases
# of existing functions and the new array-API functions). The NumPy 1.24 spelling of each
# alias is on the right; None: no 1.x function of that name.
NUMPY2_ONLY = {
    "acos": "arccos", "acosh": "arccosh", "asin": "arcsin", "asinh": "arcsinh",
    "atan": "arctan", "atanh": "arctanh", "atan2": "arctan2",
    "bitwise_left_shift": "left_shift", "bitwise_right_shift": "right_shift",
    "bitwise_invert": "invert", "concat": "concatenate", "permute_dims": "transpose",
    "pow": "power", "astype": None, "isdtype": None, "matrix_transpose": None, "vecdot": None,
    "unique_all": None, "unique_counts": None, "unique_inverse": None, "unique_values": None,
    "cumulative_sum": None, "cumulative_prod": None, "unstack": None,
}
MINIMUM = (1, 24)


def np_references(path: Path) -> set[str]:
    """Every dotted name under `np.` the module's code reads (np.errstate, np.add, …)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Attribute):
            parts = []
            while isinstance(node, ast.Attribute):
                parts.append(node.attr)
                node = node.value
            if isinstance(node, ast.Name) and node.id == "np":
                names.add(".".join(reversed(parts)))
    return names


def test_generated_modules_are_found():
    assert {p.name for p in MODULES} >= {"__init__.py", "relative_pose.py", "imu_propagation.py"}
    assert "arctan2" in np_references(REPO / "generated" / "python" / "slamjac_kernels" / "relative_pose.py")


def test_running_numpy_is_one_pyproject_admits():
    declared = re.search(r'"numpy>=(\d+)\.(\d+)"', (REPO / "pyproject.toml").read_text(encoding="utf-8"))
    assert declared and tuple(map(int, declared.groups())) == MINIMUM, "update MINIMUM and the floor venv"
    version = tuple(int(v) for v in np.__version__.split(".")[:2])
    assert version >= MINIMUM
    # the floor run (scripts/test_numpy_floor.sh) says which version it installed
    expected = os.environ.get("SLAMJAC_EXPECT_NUMPY")
    if expected:
        assert np.__version__.startswith(expected + "."), (np.__version__, expected)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: p.name)
def test_every_numpy_name_exists_here_and_in_numpy_1(path):
    for name in sorted(np_references(path)):
        head = name.split(".")[0]
        assert head not in NUMPY2_ONLY, f"{path.name}: np.{name} is NumPy ≥ 2 only (NumPy 1: {NUMPY2_ONLY[head]})"
        obj = np
        for part in name.split("."):
            assert hasattr(obj, part), f"{path.name}: np.{name} does not exist in NumPy {np.__version__}"
            obj = getattr(obj, part)


def test_the_check_sees_a_numpy2_alias(tmp_path):
    # the checks above on a module that uses np.acos: refused by name whatever NumPy runs
    module = tmp_path / "m.py"
    module.write_text("import numpy as np\n\ndef f(x):\n    return np.acos(np.clip(x, -1.0, 1.0))\n")
    assert np_references(module) == {"acos", "clip"}
    with pytest.raises(AssertionError, match="np.acos is NumPy ≥ 2 only"):
        test_every_numpy_name_exists_here_and_in_numpy_1(module)
