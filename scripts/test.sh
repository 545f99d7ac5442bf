#!/usr/bin/env bash
# Install the test needs and run every test: Python (pytest) and C++ (GoogleTest via ctest).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install.sh --test

echo "== Python tests (pytest)"
python3 -m pytest py_tests -q   # exits non-zero on failure, and 5 if it collected nothing

echo "== C++ tests (CMake + GoogleTest + ctest)"
build_dir="${SLAMJAC_BUILD_DIR:-build}"
cmake -S . -B "$build_dir" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build_dir" -j "$(nproc)"
ctest --test-dir "$build_dir" --output-on-failure --no-tests=error -j "$(nproc)"
