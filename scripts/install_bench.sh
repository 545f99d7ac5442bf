#!/usr/bin/env bash
# Installs what bench/run.py needs on top of scripts/install.sh (not needed for CI):
#   Debian: g++, valgrind (callgrind), binutils (objdump), time, Eigen 3, Google Benchmark,
#           Ceres (AutoDiffCostFunction, the autodiff comparison)
#   bench/.venv (git-ignored): SymForce 0.12.0 and matplotlib, in a separate venv because
#           SymForce pins its own SymPy, which must never replace the generator's.
set -euo pipefail
cd "$(dirname "$0")/.."

want=()
for pkg in g++ valgrind binutils time libeigen3-dev libbenchmark-dev libceres-dev; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || want+=("$pkg")
done
if (( ${#want[@]} )); then
  sudo=""; [[ $(id -u) -ne 0 ]] && sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${want[@]}"
fi

venv=bench/.venv
[[ -x "$venv/bin/python" ]] || python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
  "symforce==0.12.0" "matplotlib>=3.6" "numpy"
"$venv/bin/python" -c "import symforce, sympy, matplotlib; print('bench venv: symforce', symforce.__version__, 'sympy', sympy.__version__, 'matplotlib', matplotlib.__version__)"
