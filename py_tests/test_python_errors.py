"""A call the generated Python cannot evaluate is refused before any arithmetic, with one
ValueError whose one-line message names the kernel, the argument(s) and their shapes —
never NumPy's own broadcast error, which names neither.

Expected messages are written out here from the kernels' argument lists in
generated/kernels.json, not taken from the modules' output.
"""

from __future__ import annotations

import importlib
import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only

GENERATED = Path(__file__).resolve().parents[1] / "generated"
sys.path.insert(0, str(GENERATED / "python"))
from slamjac_kernels import imu, photometric, quaternion, reprojection  # noqa: E402

KERNELS = json.loads((GENERATED / "kernels.json").read_text(encoding="utf-8"))


def refused(fn, *args, **kwargs) -> str:
    """The message of the ValueError fn raises; checks it is one line and stands alone
    (no chained NumPy exception behind it)."""
    with pytest.raises(ValueError) as info:
        fn(*args, **kwargs)
    message = str(info.value)
    assert "\n" not in message, message
    error = info.value
    assert error.__cause__ is None and (error.__context__ is None or error.__suppress_context__), \
        "a traceback would show a chained NumPy error"
    return message


def test_batch_mismatch_names_kernel_arguments_and_shapes():
    # the case: X (5, 3) with p (4, 2), one pose and one intrinsics vector
    message = refused(reprojection.reprojection_error_se3_left,
                      np.eye(3), np.zeros(3), np.ones((5, 3)), np.zeros((4, 2)),
                      np.array([500.0, 500.0, 320.0, 240.0]))
    assert message == (
        "reprojection_error_se3_left: the arguments' batch shapes (leading dimensions) do not "
        "broadcast together: R (3, 3) has batch (), t (3,) has batch (), X (5, 3) has batch (5,), "
        "p (4, 2) has batch (4,), intrinsics (4,) has batch ()")


def test_batch_mismatch_with_a_quaternion_input():
    message = refused(quaternion.quaternion_rotate_point,
                      np.tile([1.0, 0.0, 0.0, 0.0], (5, 1)), np.zeros((4, 3)))
    assert message.startswith("quaternion_rotate_point: ")
    assert message.endswith("q (5, 4) has batch (5,), X (4, 3) has batch (4,)")


def test_batch_mismatch_with_a_scalar_input():
    # rho is a scalar per point: its whole shape is its batch shape
    message = refused(photometric.host_to_target_warp,
                      np.eye(3), np.zeros(3), np.zeros((4, 2)), np.ones(5),
                      np.array([500.0, 500.0, 320.0, 240.0]))
    assert message.startswith("host_to_target_warp: ")
    assert "p1 (4, 2) has batch (4,), rho (5,) has batch (5,)" in message
    # and a scalar next to a quaternion, on a batch of two dimensions
    args = {i["name"]: np.zeros(i["shape"]) for i in next(k for k in KERNELS if k["name"] == "ImuPreintegrationStep")["inputs"]}
    args["gamma"] = np.tile([1.0, 0.0, 0.0, 0.0], (2, 3, 1))
    args["dt"] = np.full((2, 4), 0.005)
    message = refused(imu.imu_preintegration_step, **args)
    assert "gamma (2, 3, 4) has batch (2, 3)" in message
    assert message.endswith("dt (2, 4) has batch (2, 4)")


@pytest.mark.parametrize("meta", [k for k in KERNELS if len(k["inputs"]) > 1], ids=lambda k: k["name"])
def test_every_kernel_names_its_mismatched_arguments(meta):
    fn = getattr(importlib.import_module(meta["python_module"]), meta["python_function"])
    inputs = meta["inputs"]
    # batch (3,) on the first input against (2,) on the last; a middle one (7, 1, 1)
    batches = {inputs[0]["name"]: [3], inputs[-1]["name"]: [2]}
    if len(inputs) > 2:
        batches[inputs[1]["name"]] = [7, 1, 1]
    args = {i["name"]: np.zeros(batches.get(i["name"], []) + i["shape"]) for i in inputs}
    message = refused(fn, *args.values())
    assert message.startswith(f"{meta['python_function']}: the arguments' batch shapes")
    for i in inputs:
        shape = args[i["name"]].shape
        batch = shape[:len(shape) - len(i["shape"])]
        assert f"{i['name']} {shape} has batch {batch}" in message, (i["name"], message)
    # the same call with the first input's batch (1,) broadcasts and evaluates
    args[inputs[0]["name"]] = np.zeros([1] + inputs[0]["shape"])
    with np.errstate(all="ignore"):
        out = fn(*args.values())
    lead = (7, 1, 2) if len(inputs) > 2 else (2,)
    assert out[0].shape[:len(lead)] == lead


def test_wrong_trailing_shape_names_the_argument():
    message = refused(reprojection.reprojection_error_se3_left,
                      np.eye(3), np.zeros(3), np.ones((5, 2)), np.zeros((5, 2)), np.ones(4))
    assert message == "reprojection_error_se3_left: X must have shape (..., 3), got (5, 2)"
    message = refused(quaternion.quaternion_rotate_point, np.ones(3), np.zeros(3))
    assert message == "quaternion_rotate_point: q must have shape (..., 4), got (3,)"


def test_non_numeric_input_names_the_argument():
    ragged = [[0.0, 0.0, 1.0], [0.0, 1.0]]
    message = refused(quaternion.quaternion_rotate_point, [1.0, 0.0, 0.0, 0.0], ragged)
    assert re.match(r"quaternion_rotate_point: X is not an array of numbers \(", message), message
    for bad, dtype in ((np.zeros(3, dtype=complex), "complex128"), (np.array(["1", "2", "3"]), "<U1"),
                       (np.array([1.0, None, 2.0], dtype=object), "object")):
        message = refused(quaternion.quaternion_rotate_point, [1.0, 0.0, 0.0, 0.0], bad)
        assert message == f"quaternion_rotate_point: X must hold real numbers, got dtype {dtype}"
    # integers and booleans are numbers: they evaluate in float64
    X_rot = quaternion.quaternion_rotate_point([1, 0, 0, 0], np.array([True, False, True]))[0]
    assert X_rot.dtype == np.float64 and X_rot.tolist() == [1.0, 0.0, 1.0]
