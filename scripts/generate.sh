#!/usr/bin/env bash
# Install the generator (into .venv/, see install.sh) and regenerate every kernel and the
# audit into generated/. Arguments go to `slamjac generate`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install.sh
"${SLAMJAC_VENV:-.venv}/bin/slamjac" generate "$@"
