#!/usr/bin/env bash
# Set up the environment if needed, then run the test suite; arguments go to pytest
# (e.g. -m "not slow" for the fast subset). On a machine with more than one core the tests run in
# one pytest-xdist worker per core (FS_LAP_TEST_WORKERS=N sets the count, 0 or 1 runs them in
# this process); tests that share a resource (a local Ray) carry one xdist_group and run on one worker.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
FS_LAP_EXTRAS="dev,ray" source "$ROOT/scripts/setup_venv.sh"
cd "$ROOT"
WORKERS="${FS_LAP_TEST_WORKERS:-$(python -c 'import os; print(os.cpu_count() or 1)')}"
case "$WORKERS" in
  ''|*[!0-9]*) echo "scripts/test.sh: FS_LAP_TEST_WORKERS=$WORKERS is not allowed (a whole number of workers; 0 or 1: in this process, e.g. for --pdb)" >&2; exit 2 ;;
esac
if [ "$WORKERS" -gt 1 ]; then
  exec python -m pytest -q -n "$WORKERS" --dist loadgroup "$@"
fi
exec python -m pytest -q "$@"
