#!/usr/bin/env bash
# Install the generator and regenerate every kernel and the audit into generated/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install.sh
slamjac generate "$@"
