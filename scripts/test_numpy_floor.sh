#!/usr/bin/env bash
# The generated Python modules under the oldest NumPy that pyproject.toml admits
# (numpy>=1.24 there): a separate venv, .venv-numpy-floor/ at the repository root
# (git-ignored; SLAMJAC_NUMPY_FLOOR_VENV=DIR puts it elsewhere), holding only
# numpy==1.24.*, pytest and pytest-xdist — no sympy, no slamjac — runs every test marked
# `numpy_only`, one worker per CPU
# (pyproject.toml registers the marker: tests that need nothing but NumPy and
# generated/python). The main venv runs the same tests under the newest NumPy as part of
# `pytest py_tests`. The venv is made once (~10 s) and reused; the tests take ~30 s.
#   PYTHON=python3.11 scripts/test_numpy_floor.sh   (default: python3 on PATH)
# NumPy 1.24 ships wheels for CPython 3.8–3.11 only; on a newer Python this step fails
# with a message saying so rather than testing some other version.
set -euo pipefail
cd "$(dirname "$0")/.."
# the floor is the one `dependencies` in pyproject.toml declares
floor="$(sed -n 's/.*"numpy>=\([0-9]*\.[0-9]*\)".*/\1/p' pyproject.toml)"
[[ -n "$floor" ]] || { echo "test_numpy_floor.sh: no numpy>=X.Y in pyproject.toml" >&2; exit 1; }
venv="${SLAMJAC_NUMPY_FLOOR_VENV:-.venv-numpy-floor}"
python="${PYTHON:-python3}"

if ! "$python" -c 'import sys; sys.exit(sys.version_info[:2] > (3, 11))'; then
  echo "test_numpy_floor.sh: numpy $floor has no wheel for $("$python" -V 2>&1); run it with PYTHON=python3.11 (or older)" >&2
  exit 2
fi
[[ -x "$venv/bin/python" ]] || "$python" -m venv "$venv"
"$venv/bin/python" -c "import numpy, pytest, xdist, sys; sys.exit(not numpy.__version__.startswith('$floor.'))" 2>/dev/null \
  || "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "numpy==$floor.*" "pytest>=7" "pytest-xdist>=3.5"
"$venv/bin/python" -c "import numpy; print('NumPy', numpy.__version__, 'in', '$venv')"

# the marked test files; pytest -m then runs only the marked tests in them
mapfile -t files < <(grep -l -E '^pytestmark = pytest\.mark\.numpy_only|^@pytest\.mark\.numpy_only' py_tests/test_*.py | sort)
(( ${#files[@]} )) || { echo "test_numpy_floor.sh: no test is marked numpy_only" >&2; exit 1; }
# -p no:cacheprovider: no .pytest_cache written by a second interpreter
# -n: one worker per CPU (57 s in one on this kind of 2-core machine)
SLAMJAC_EXPECT_NUMPY="$floor" "$venv/bin/python" -m pytest -q -p no:cacheprovider -n "$(nproc)" \
  -m numpy_only "${files[@]}"
