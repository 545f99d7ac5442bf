#!/usr/bin/env bash
# Installs what slamjac needs on a fresh Debian machine (as root, or with sudo).
#   scripts/install.sh          the generator: Python 3 with sympy, jinja2, numpy
#   scripts/install.sh --test   also pytest, Hypothesis and scipy, a C++ toolchain (g++ and
#                               clang, whose -Wconversion the generated headers are checked
#                               under), CMake, Eigen 3.4, GoogleTest, Ceres (the worked
#                               solvers of examples/)
set -euo pipefail
cd "$(dirname "$0")/.."

want=()
python3 -m pip --version >/dev/null 2>&1 || want+=(python3 python3-pip)
if [[ "${1:-}" == "--test" ]]; then
  for pkg in cmake g++ clang make libeigen3-dev libgtest-dev libceres-dev; do
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || want+=("$pkg")
  done
fi
if (( ${#want[@]} )); then
  sudo=""; [[ $(id -u) -ne 0 ]] && sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${want[@]}"
fi

extras=""
[[ "${1:-}" == "--test" ]] && extras="[test]"
python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore -e ".${extras}"
