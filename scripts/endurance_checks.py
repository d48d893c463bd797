"""Endurance checks behind docs/strategy.md §5: the time-step error of executing the energy-optimal
lift points in FSEndurance-v0, and a seeded random search over strategies that must not beat the
energy-optimal run at its own energy. Usage: python scripts/endurance_checks.py [--trials N]"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fs_lap_env.envs.endurance import FSEnduranceEnv
from fs_lap_env.rl.endurance import replay_policy, run_endurance


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=60)
    ap.add_argument("--vehicle", default="ojaswat2020")
    args = ap.parse_args()
    print("time-step error: energy-optimal lift points executed in the env (22 laps, 85 %; the run gets "
          "0.1 % energy headroom: the executed optimum spends its budget to ~1e-4 either side)")
    print("dt_s  env_time_s  optimum_s  gap  env_energy_kj  budget_kj  energy_vs_budget  T_opt(E_env)_s  "
          "gap_at_own_energy  finished  wall_s")
    for dt in (0.05, 0.02, 0.01):
        e = FSEnduranceEnv(vehicle=args.vehicle, energy_fraction=0.85, dt_s=dt).engine
        env = FSEnduranceEnv(vehicle=args.vehicle, energy_kj=e.budget_kj * 1.001, dt_s=dt)
        ref = e.energy_optimal()
        t0 = time.perf_counter()
        run = run_endurance(env, replay_policy(e.energy_optimal_actions()))["run"]
        wall = time.perf_counter() - t0
        t_own = e.energy_optimal(run["traction_energy_kj"]).time_s
        print(f"{dt:.2f}  {run['time_s']:.3f}  {ref.time_s:.3f}  {run['time_s'] / ref.time_s - 1:+.4%}  "
              f"{run['traction_energy_kj']:.1f}  {e.budget_kj:.1f}  "
              f"{run['traction_energy_kj'] / e.budget_kj - 1:+.4%}  {t_own:.3f}  "
              f"{run['time_s'] / t_own - 1:+.4%}  "
              f"{run['finished']}  {wall:.2f}")
    env = FSEnduranceEnv(vehicle=args.vehicle, energy_fraction=0.85)
    e = env.engine
    front = sorted(e.front)
    rng = np.random.default_rng(2026)
    eo = e.energy_optimal_actions()
    rows = []
    for trial in range(args.trials):
        kind = trial % 3
        if kind == 0:
            a = rng.uniform(-1.0, 1.0, size=(e.n_decisions, 2))
        elif kind == 1:
            f = rng.uniform(0.0, 0.4)
            a = np.column_stack([np.full(e.n_decisions, 2 * f - 1), np.ones(e.n_decisions)])
        else:
            a = eo + rng.normal(0.0, 0.05, size=eo.shape)
        run = run_endurance(env, replay_policy(np.clip(a, -1, 1).astype(np.float32)))["run"]
        if run["finished"]:
            # the front interpolated linearly lies above the convex front: an upper bound of T_opt(E)
            t_up = np.interp(run["traction_energy_kj"], [p[0] for p in front], [p[1] for p in front])
            label = ("random", "uniform lift", "optimum + noise")[kind]
            rows.append((run["time_s"] / t_up - 1.0, run, label))
    rows.sort(key=lambda r: r[0])
    print(f"\nrandom strategy search (22 laps, 85 %, seed 2026): {args.trials} trials, {len(rows)} finished "
          "under budget")
    print("kind  time_s  energy_kj  T_opt(E)_s  margin")
    for _, run, kind in rows[:5]:  # the closest ones, against the exact optimum at their energy
        t_opt = e.energy_optimal(run["traction_energy_kj"]).time_s
        print(f"{kind}  {run['time_s']:.3f}  {run['traction_energy_kj']:.1f}  {t_opt:.3f}  "
              f"{run['time_s'] / t_opt - 1:+.4%}")


if __name__ == "__main__":
    main()
