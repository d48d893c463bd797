#!/usr/bin/env bash
# The main job: the QSS lap of the paper's car on fb2020_endurance, then the shipped PPO
# agent against it, braking point by braking point. Outputs land in out/.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$ROOT/scripts/setup_venv.sh"
cd "$ROOT"
mkdir -p out
TRACK="${TRACK:-fb2020_endurance}"
AGENT="${AGENT:-agents/fb2020_ojaswat2020}"
VEHICLE="$(python -c "import json,sys; print(json.load(open(sys.argv[1]))['eval_env_kwargs']['vehicle'])" "$AGENT/record.json")"
echo "== QSS lap: $TRACK, $VEHICLE =="
fs-lap qss --track "$TRACK" --vehicle "$VEHICLE" --plot out/qss.png
echo
echo "== Agent against the QSS: $AGENT =="
fs-lap compare --agent "$AGENT" --track "$TRACK" --plot out/compare.png --json out/compare.json --csv out/compare.csv
