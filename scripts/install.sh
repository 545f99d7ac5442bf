#!/usr/bin/env bash
# Installs what slamjac needs on a fresh Debian machine (as root, or with sudo), into a
# virtual environment this script creates, .venv/ at the repository root (git-ignored;
# SLAMJAC_VENV=DIR puts it elsewhere). Nothing is installed into the machine's own Python.
#   scripts/install.sh          the generator: sympy, jinja2, numpy in the venv
#   scripts/install.sh --test   also pytest, Hypothesis and scipy in the venv, and from
#                               Debian a C++ toolchain (g++ and clang, whose -Wconversion
#                               the generated headers are checked under, and clang's
#                               sanitizer runtime, for the ASan + UBSan build of the
#                               tests), CMake, Eigen 3.4, GoogleTest, Ceres (the worked
#                               solvers of examples/)
# Afterwards: .venv/bin/slamjac, or `source .venv/bin/activate` and then `slamjac`.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${SLAMJAC_VENV:-.venv}"

want=()
command -v python3 >/dev/null 2>&1 || want+=(python3)
# Debian's python3 needs python3-venv for `python3 -m venv` with pip in it
python3 -c "import ensurepip, venv" >/dev/null 2>&1 || want+=(python3-venv)
if [[ "${1:-}" == "--test" ]]; then
  for pkg in cmake g++ clang libclang-rt-dev make libeigen3-dev libgtest-dev libceres-dev; do
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || want+=("$pkg")
  done
fi
if (( ${#want[@]} )); then
  sudo=""; [[ $(id -u) -ne 0 ]] && sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${want[@]}"
fi

[[ -x "$venv/bin/python" ]] || python3 -m venv "$venv"
extras=""
[[ "${1:-}" == "--test" ]] && extras="[test]"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -e ".${extras}"
