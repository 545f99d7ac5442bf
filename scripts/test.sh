#!/usr/bin/env bash
# Install the test needs and run every test: Python (pytest; the NumPy-only tests again
# under the oldest NumPy declared, in .venv-numpy-floor/), C++ (GoogleTest via ctest),
# the same C++ tests again under AddressSanitizer + UndefinedBehaviorSanitizer (clang++), and every
# generated header compiled alone with clang++, and all in one unit with g++ and clang++,
# at -Wconversion for float and double.
set -euo pipefail
cd "$(dirname "$0")/.."
# Each stage's wall time, printed as one summary line at the end (and by .ci/run).
stage_names=(); stage_seconds=(); stage_start=$(date +%s)
stage_done() { stage_names+=("$1"); stage_seconds+=($(( $(date +%s) - stage_start ))); stage_start=$(date +%s); }
bash scripts/install.sh --test
stage_done install
# everything below runs in the venv install.sh made (its python3, pytest and slamjac)
venv="${SLAMJAC_VENV:-.venv}"
export VIRTUAL_ENV="$(cd "$venv" && pwd)"
export PATH="$VIRTUAL_ENV/bin:$PATH"
jobs="$(nproc)"
# the ctest bad-input test runs pytest: the same Python that install.sh installed into
python="$VIRTUAL_ENV/bin/python3"

echo "== Python tests (pytest)"
# one worker per CPU, whole files per worker (module fixtures are set up once), after the
# one full generation that several tests share (py_tests/conftest.py); exits non-zero on
# failure, and 5 if it collected nothing; the 25 slowest tests are listed at the end (where
# the suite's time goes, for keeping CI within its limit)
python3 -m pytest py_tests -q -n "$jobs" --dist loadfile --full-generation-first --durations=25
stage_done pytest

echo "== generated Python under the oldest NumPy pyproject.toml admits (tests marked numpy_only)"
PYTHON="$python" bash scripts/test_numpy_floor.sh
stage_done numpy-floor

# -- CMake options of the test builds ------------------------------------------------
# The C++ tests and the Ceres examples are opt-in (a plain configure needs only Eigen):
# ask for both. The ctest test slamjac_consumer_project then checks that plain configure.
cmake_test_options=(-DSLAMJAC_BUILD_TESTS=ON -DSLAMJAC_BUILD_CERES_EXAMPLES=ON)
# -------------------------------------------------------------------------------------

echo "== C++ tests (CMake + GoogleTest + ctest)"
build_dir="${SLAMJAC_BUILD_DIR:-build}"
cmake -S . -B "$build_dir" -DCMAKE_BUILD_TYPE=Release "${cmake_test_options[@]}" -DPython3_EXECUTABLE="$python" >/dev/null
# (cpp_tests/CMakeLists.txt defines the largest compiles first and precompiles the
# standard, Eigen and GoogleTest headers once; ctest starts its two long tests,
# bad_input_cpp and slamjac_consumer_project, first: their COST)
cmake --build "$build_dir" -j "$jobs"
stage_done c++-build
ctest --test-dir "$build_dir" --output-on-failure --no-tests=error -j "$jobs"
stage_done ctest

echo "== C++ tests under -fsanitize=address,undefined (-O0, clang++)"
asan_dir="${SLAMJAC_ASAN_BUILD_DIR:-${build_dir}-asan}"
# The tests only: the Ceres examples are not instrumented (examples/ceres builds them alike
# in both folders), so building and running them again would check nothing new.
# clang++: the tests then also run as compiled by the second compiler the headers promise
# (the build above is g++'s), and it compiles them under ASan at -O0 about twice as fast
# (test_line.cpp: 19 CPU-s against g++'s 41).
cmake -S . -B "$asan_dir" -DCMAKE_BUILD_TYPE=Release -DSLAMJAC_SANITIZE=ON -DCMAKE_CXX_COMPILER=clang++ \
  -DSLAMJAC_BUILD_TESTS=ON -DSLAMJAC_BUILD_CERES_EXAMPLES=OFF -DPython3_EXECUTABLE="$python" >/dev/null
cmake --build "$asan_dir" -j "$jobs"
stage_done sanitizer-build
ASAN_OPTIONS="detect_leaks=1:abort_on_error=1" UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1" \
  ctest --test-dir "$asan_dir" --output-on-failure --no-tests=error -j "$jobs"
stage_done sanitizer-ctest

echo "== generated headers: each alone (clang++), all together (g++, clang++), float and double, -Wall -Wextra -Wpedantic -Wconversion -Werror"
# each header alone with clang++ (self-contained), all of them in one unit with g++ too;
# a header's unit starts from a precompiled header of its own leading #include block, so
# Eigen is parsed once per block, not once per header
python3 scripts/check_generated_cpp.py --cxx clang++ --umbrella-cxx g++ -j "$jobs"
stage_done header-compiles

summary=""
for k in "${!stage_names[@]}"; do summary+="${stage_names[$k]} ${stage_seconds[$k]} s, "; done
echo "== stage times: ${summary%, }"
