"""C++ call ergonomics (issue 18, point 7), the compiler's side.

cpp_tests/test_call_forms.cpp (built and run by ctest) proves that the natural argument
forms compile without naming the scalar and give the plain call's bits. Here:

* the same file compiles warning-free at the generated code's own level (-Wall -Wextra
  -Wpedantic -Wconversion -Werror) with clang++ (and with g++ in the CMake build, which
  adds -Wconversion for it: cpp_tests/CMakeLists.txt): the argument helpers in every
  header add no warning for Maps, blocks, dynamic sizes or expressions;
* a wrong argument is rejected by the kernel's static_assert, whose message names the
  input and what it must be (a wrong size, a mixed scalar type, a float quaternion in a
  double call), not by a page of failed overloads.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
INCLUDE = ROOT / "generated" / "cpp" / "include"
FLAGS = ["-std=c++17", "-fsyntax-only", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Werror"]
COMPILERS = [c for c in ("g++", "clang++") if shutil.which(c)]


def eigen_include() -> str:
    for candidate in ("/usr/include/eigen3", "/usr/local/include/eigen3"):
        if (Path(candidate) / "Eigen" / "Core").exists():
            return candidate
    pytest.skip("Eigen 3 not found")


def compile_source(cxx: str, source: str, tmp_path: Path, name: str = "unit.cpp"):
    path = tmp_path / name
    path.write_text(source, encoding="utf-8")
    return subprocess.run([cxx, *FLAGS, "-I", str(INCLUDE), "-isystem", eigen_include(), str(path)],
                          capture_output=True, text=True, timeout=600)


@pytest.mark.skipif(shutil.which("clang++") is None, reason="no clang++")
@pytest.mark.parametrize("cxx", ["clang++"])
def test_call_forms_compile_at_wconversion(cxx, tmp_path):
    if not Path("/usr/include/gtest/gtest.h").exists():
        pytest.skip("GoogleTest headers not found")
    proc = subprocess.run([cxx, *FLAGS, "-I", str(INCLUDE), "-isystem", eigen_include(),
                           str(ROOT / "cpp_tests" / "test_call_forms.cpp")],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]


PRELUDE = """#include "slamjac/reprojection/reprojection_error_se3_left.h"
#include "slamjac/quaternion/quaternion_rotate_point.h"
void f() {
  const Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  const Eigen::Vector3d t = Eigen::Vector3d::Zero(), X(0.0, 0.0, 1.0);
  const Eigen::Vector2d p = Eigen::Vector2d::Zero();
  const Eigen::Vector4d K(1.0, 1.0, 0.0, 0.0);
  const Eigen::Vector3f Xf(0.0f, 0.0f, 1.0f);
  const Eigen::Quaternionf qf = Eigen::Quaternionf::Identity();
  const Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
  (void)R; (void)t; (void)X; (void)p; (void)K; (void)Xf; (void)qf; (void)M;
"""

BAD_CALLS = {
    # a 2-vector where a 3-vector goes
    "wrong size": ("(void)slamjac::ReprojectionErrorSe3Left(R, p, X, p, K);",
                   "t: expected an Eigen vector of 3 entries of the kernel's Scalar"),
    # the whole 4×4 pose where the 3×3 rotation goes
    "wrong matrix size": ("(void)slamjac::ReprojectionErrorSe3Left(M, t, X, p, K);",
                          "R: expected a 3x3 Eigen matrix of the kernel's Scalar"),
    # a float point in a double call
    "mixed scalar": ("(void)slamjac::ReprojectionErrorSe3Left(R, t, Xf, p, K);",
                     "X: expected an Eigen vector of 3 entries of the kernel's Scalar"),
    # a float quaternion where the scalar is named double
    "quaternion scalar": ("(void)slamjac::QuaternionRotatePoint<double>(qf, X);",
                          "q: expected an Eigen quaternion (Quaternion, Map) of the kernel's Scalar"),
}


@pytest.mark.skipif(not COMPILERS, reason="no C++ compiler")
@pytest.mark.parametrize("cxx", COMPILERS)
@pytest.mark.parametrize("case", sorted(BAD_CALLS))
def test_a_wrong_argument_is_named_by_the_static_assert(cxx, case, tmp_path):
    call, message = BAD_CALLS[case]
    proc = compile_source(cxx, PRELUDE + "  " + call + "\n}\n", tmp_path)
    assert proc.returncode != 0
    errors = [line for line in proc.stderr.splitlines() if "error" in line]
    assert any(message in line for line in errors), proc.stderr[-3000:]
    assert not any("no matching function" in line for line in errors), proc.stderr[-3000:]


@pytest.mark.skipif(not COMPILERS, reason="no C++ compiler")
@pytest.mark.parametrize("cxx", COMPILERS)
def test_the_prelude_itself_compiles(cxx, tmp_path):
    # the bad calls above fail for their argument, not for the code around them
    proc = compile_source(cxx, PRELUDE + "  (void)slamjac::ReprojectionErrorSe3Left(R, t, X, p, K);\n"
                          "  (void)slamjac::QuaternionRotatePoint(qf, Xf);\n}\n", tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
