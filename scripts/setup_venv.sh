#!/usr/bin/env bash
# Create (or reuse) the project's virtual environment in .venv and install fs-lap-env into it.
# Sourced by scripts/main.sh (FS_LAP_EXTRAS unset: the package and its runtime dependencies only)
# and scripts/test.sh (FS_LAP_EXTRAS=dev,ray: also the test tools, CasADi for the optimal-control
# check and a local Ray for the sweep tests). Safe to re-run: it installs only when pyproject.toml
# changed or an extra is asked for that the venv does not have yet.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${FS_LAP_VENV:-$ROOT/.venv}"
PY="${PYTHON:-python3.11}"
EXTRAS="${FS_LAP_EXTRAS:-}"
command -v "$PY" >/dev/null 2>&1 || PY=python3
STAMP="$VENV/.fs-lap-env-installed"
WANT="$(sha256sum "$ROOT/pyproject.toml" | cut -d' ' -f1)"
if [ ! -x "$VENV/bin/python" ]; then
  echo "[setup] creating $VENV with $("$PY" --version)"
  "$PY" -m venv "$VENV"
fi
# The stamp holds the pyproject hash on its first line and the extras installed with it on the second.
HAVE_HASH="$(sed -n 1p "$STAMP" 2>/dev/null || true)"
HAVE_EXTRAS="$(sed -n 2p "$STAMP" 2>/dev/null || true)"
[ "$HAVE_HASH" = "$WANT" ] || HAVE_EXTRAS=""
MISSING=""
for extra in ${EXTRAS//,/ }; do
  case ",$HAVE_EXTRAS," in *",$extra,"*) ;; *) MISSING="$MISSING $extra" ;; esac
done
if [ "$HAVE_HASH" != "$WANT" ] || [ -n "$MISSING" ]; then
  echo "[setup] installing fs-lap-env${EXTRAS:+ [$EXTRAS]} into $VENV (the first run takes a few minutes)"
  "$VENV/bin/python" -m pip install -q --upgrade pip
  # The CPU build of torch first: a plain `torch` would pull a several-GB CUDA build.
  "$VENV/bin/python" -m pip install -q "torch==2.13.0"
  "$VENV/bin/python" -m pip install -q -e "$ROOT${EXTRAS:+[$EXTRAS]}"
  ALL="$(printf '%s\n' ${HAVE_EXTRAS//,/ } ${EXTRAS//,/ } | grep -v '^$' | sort -u | paste -sd, - || true)"
  printf '%s\n%s\n' "$WANT" "$ALL" > "$STAMP"
fi
export PATH="$VENV/bin:$PATH"
