"""Where a batched FSLap step spends its time, per stage, in CPU time of the calling thread.

Runs the serial kernel (so the thread's CPU time is all the work, and other processes on a
shared machine disturb it less than wall time), for ``--num-envs`` cars on ``--track``:
the observation by the walk over the pieces ahead and by the preview tables (the step's), the
whole kernel step (physics + episode + observation), the vector env's ``step`` (kernel + Python
wrapper) and, as the same-run baseline, Gymnasium's CartPoleVectorEnv.
Medians of ``--repeats`` rounds.

    python scripts/profile_env_stages.py [--track generated_7km] [--num-envs 1024]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import fs_lap_env  # noqa: F401  (registers FSLap-v0)
import fs_lap_env.sim.engine as engine_module
from fs_lap_env.envs.vector import FSLapVectorEnv
from fs_lap_env.sim.engine import as_actions
from fs_lap_env.sim.observe import observe_cars


def cpu_us(fn, reps: int, repeats: int) -> float:
    fn()
    rounds = []
    for _ in range(repeats):
        t = time.thread_time()
        for _ in range(reps):
            fn()
        rounds.append((time.thread_time() - t) / reps)
    return float(np.median(rounds)) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--track", default="fb2020_endurance")
    ap.add_argument("--num-envs", type=int, default=1024)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--reps", type=int, default=200)
    args = ap.parse_args()
    n = args.num_envs
    engine_module.PARALLEL_MIN_CARS = 10**9  # serial kernel: the thread's CPU time is all the work
    vec = FSLapVectorEnv(num_envs=n, track=args.track, random_start=True)
    vec.reset(seed=0)
    batch, engine = vec._batch, vec.engine
    actions = np.full((n, 1), 0.3, dtype=np.float32)
    flat = as_actions(actions, n)
    cart = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
    cart.reset(seed=0)
    cart_actions = np.ones(n, dtype=np.int64)
    t = engine.layout
    stages = {
        "observation by the walk": lambda: observe_cars(batch.states, engine.cfg, t.piece_s, t.piece_kappa,
                                                        t.piece_cap, engine.preview_m,
                                                        engine.car_table(batch.states), t.qss_s,
                                                        t.qss_v, batch.obs),
        "observation by the tables (the step's)": lambda: engine.observe(batch.states, batch.obs),
        "kernel step (physics + episode + observation)": lambda: engine.step(
            batch.states, flat, batch.outs, batch.rewards, batch.obs, batch.terminated, batch.truncated),
        "FSLapVectorEnv.step (kernel + wrapper)": lambda: vec.step(actions),
        "CartPoleVectorEnv.step (baseline)": lambda: cart.step(cart_actions),
    }
    print(f"{n} cars on {args.track}, CPU µs per step (median of {args.repeats} rounds)")
    for name, fn in stages.items():
        print(f"  {name:<48} {cpu_us(fn, args.reps, args.repeats):8.1f}")


if __name__ == "__main__":
    main()
