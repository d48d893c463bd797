#!/usr/bin/env bash
# Set up the environment if needed, then run the whole test suite.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
FS_LAP_EXTRAS="dev,ray" source "$ROOT/scripts/setup_venv.sh"
cd "$ROOT"
exec python -m pytest -q "$@"
