"""Per-seed table of FSEndurance strategy agents against the references (docs/strategy.md §6).

    python scripts/endurance_agent_table.py runs/endurance_s0 runs/endurance_s1 ... [--stochastic 10]

For each run folder (or shipped agent folder: ``model.zip``): its best model (``best_model.zip``)
drives the run's evaluation env once deterministically, plus N stochastic runs (finish rate under
budget); printed against the energy-optimal run at the same budget (and at the agent's own energy)
and the points-optimal score.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from fs_lap_env.envs.endurance import FSEnduranceEnv
from fs_lap_env.rl.endurance import endurance_record, run_endurance


GAP_KEYS = ("time_gap_to_energy_optimal", "time_gap_to_energy_optimal_at_own_energy",
            "points_gap_to_energy_optimal", "points_gap_to_points_optimal")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--stochastic", type=int, default=10)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    from stable_baselines3 import PPO

    rows = []
    for run in args.runs:
        rec = json.loads((Path(run) / "record.json").read_text())
        path = Path(run) / "best_model.zip"
        path = path if path.exists() else Path(run) / "model.zip"  # a run folder or a shipped agent
        model = PPO.load(path, device="cpu")
        env = FSEnduranceEnv(**rec["eval_env_kwargs"])
        ev = endurance_record(env, model)
        fin = []
        for k in range(args.stochastic):
            model.set_random_seed(1000 + k)
            res = run_endurance(env, lambda obs: model.predict(obs, deterministic=False)[0])
            fin.append(res["run"]["finished"] and res["run"]["traction_energy_kj"] <= env.engine.budget_kj)
        best = rec.get("best_eval") or {}
        rows.append({"run": run, "seed": rec["seed"], "steps": rec["steps"], "wall_s": rec["wall_time_s"],
                     "best_at_steps": best.get("steps"), "stochastic_finished": f"{sum(fin)}/{len(fin)}",
                     **{k: ev[k] for k in GAP_KEYS},
                     "agent": ev["agent"], "energy_optimal": ev["energy_optimal"],
                     "points_optimal": ev["points_optimal"], "budget_kj": ev["budget_kj"]})
        a, o = ev["agent"], ev["energy_optimal"]
        gap, gap_own = ev["time_gap_to_energy_optimal"], ev["time_gap_to_energy_optimal_at_own_energy"]
        gap_text = "DNF" if gap is None else f"{gap:+.3%}; at own energy {gap_own:+.3%}"
        print(f"{run}: seed {rec['seed']} · {rec['steps']} steps in {rec['wall_time_s']:.0f} s · "
              f"time {a['time_s']:.2f} s vs {o['time_s']:.2f} s ({gap_text}) · energy "
              f"{a['traction_energy_kj']:.1f} / {ev['budget_kj']:.1f} kJ · finished {a['finished']} · points "
              f"{a['total_points']:.2f} vs {o['total_points']:.2f} (optimum at this budget), "
              f"{ev['points_optimal']['total_points']:.2f} (points-optimal) · stochastic runs finished "
              f"{sum(fin)}/{len(fin)}")
    gaps = np.array([g for g in (r["time_gap_to_energy_optimal"] for r in rows) if g is not None])
    if len(gaps):
        print(f"time gap over {len(gaps)} seeds: mean {gaps.mean():+.3%}, min {gaps.min():+.3%}, "
              f"max {gaps.max():+.3%}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
