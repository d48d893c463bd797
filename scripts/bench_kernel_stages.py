"""The batched step kernel alone and its stages, wall time per 1 024-car step (µs).

For ``--num-envs`` cars of the default task (fb2020, one fixed car: the lane step), from the line
(constant pedal 0.3, after 30 steps) and with random starts and pedals:

* ``kernel``: ``step_cars``, the serial kernel, as the vector env calls it;
* ``parallel``: ``step_cars_threaded`` (the parallel kernel, one block per thread) in back-to-back
  calls (OpenMP loaded as the package loads it, with its bounded spin unless ``GOMP_SPINCOUNT`` is
  set);
* ``sub-steps``: ``lane_substeps`` (both sub-steps' physics), ``reward parts``: ``end_step`` of
  every car, ``observation``: ``observe_cars_lane``, each called as a function of its own on the
  same states (their sum exceeds ``kernel`` a little: each stage then starts with cold rows).

Each figure is the median over ``--repeats`` rounds of the median of 100 calls; the cars' state is
restored before each call, except in the rows ``… on``, whose 100 calls step the cars on from the
restored state (without restarting the cars whose episodes end, so with random starts their work
shrinks a little). The restore writes the state rows from the main thread's core, which the parallel
kernel's other thread then fetches; in one process the two rows differed little (from the line 94.1
µs restored against 91.1 stepping on, random starts 79.3 against 85.0). Compare two versions of the
code by running this script in alternating processes (``PYTHONPATH=<other tree>/src``).

    python scripts/bench_kernel_stages.py [--repeats 11] [--num-envs 1024]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
from numba import njit

import fs_lap_env  # noqa: F401  (registers FSLap-v0)
from fs_lap_env._openmp import load_threads
from fs_lap_env.sim import layout as lay
from fs_lap_env.sim.episode import end_step, episode_settings
from fs_lap_env.sim.kernel import begin_step
from fs_lap_env.sim.observe import observe_cars_lane
from fs_lap_env.sim.step import lane_substeps, step_cars, step_cars_threaded

_K = dict(error_model="numpy", _nrt=False)


@njit(**_K)
def substeps(states, actions, cfg, piece_s, piece_kappa, piece_cap, car_p, lane_c, qss_s, qss_t, qss_v,
             piece_grid, preview_m, pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand, outs, rewards, obs,
             terminated, truncated, work, info_cols):
    n = states.shape[0]
    for b in range(n):
        begin_step(outs, b)
    lane_substeps(0, n, int(cfg[lay.CF_NSUB]), states, actions, cfg, cfg[lay.CF_DT] / int(cfg[lay.CF_NSUB]),
                  piece_s, piece_kappa, piece_cap, car_p[0], lane_c, outs, work)
    return 0


@njit(**_K)
def reward_parts(states, actions, cfg, piece_s, piece_kappa, piece_cap, car_p, lane_c, qss_s, qss_t, qss_v,
                 piece_grid, preview_m, pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand, outs, rewards, obs,
                 terminated, truncated, work, info_cols):
    settings = episode_settings(cfg)
    for b in range(states.shape[0]):
        end_step(b, states, cfg, settings, qss_s, qss_t, qss_v, piece_grid, outs, rewards, terminated,
                 truncated, info_cols)
    return 0


@njit(**_K)
def observation(states, actions, cfg, piece_s, piece_kappa, piece_cap, car_p, lane_c, qss_s, qss_t, qss_v,
                piece_grid, preview_m, pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand, outs, rewards, obs,
                terminated, truncated, work, info_cols):
    observe_cars_lane(0, states.shape[0], states, cfg, piece_s, piece_kappa, piece_cap, preview_m, car_p[0],
                      lane_c, qss_s, qss_v, pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand, obs, work)
    return 0


def kernel_args(n: int, random_start: bool) -> tuple:
    """The step kernel's arguments for n cars 30 steps into their episodes, and their state."""
    env = gym.make_vec("FSLap-v0", num_envs=n, vectorization_mode="vector_entry_point",
                       random_start=random_start)
    rng = np.random.default_rng(0)
    pedals = rng.uniform(-0.5, 1.0, (n, 1)) if random_start else np.full((n, 1), 0.3)
    actions = pedals.astype(np.float32)
    env.reset(seed=0)
    for _ in range(30):
        env.step(actions)
    vec = env.unwrapped
    batch, engine = vec._batch, vec.engine
    work, cols = engine._work(n)
    args = (batch.states, actions[:, 0].astype(np.float64), *engine.kernel_tables(batch.states), batch.outs,
            batch.rewards, batch.obs, batch.terminated, batch.truncated, work, cols)
    return args, batch.states.copy()


def median_call_us(fn, args: tuple, states0: np.ndarray, restore_each: bool, calls: int = 100) -> float:
    """Median wall time of ``calls`` calls of ``fn(*args)`` [µs], the cars' state (``args[0]``) set to
    ``states0`` before each call (``restore_each``) or once, before the first."""
    args[0][:] = states0
    ts = []
    for _ in range(calls):
        if restore_each:
            args[0][:] = states0
        t0 = time.perf_counter()
        fn(*args)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=11)
    ap.add_argument("--num-envs", type=int, default=1024)
    a = ap.parse_args()
    load_threads()
    stages = {"kernel": step_cars, "parallel": step_cars_threaded, "sub-steps": substeps,
              "reward parts": reward_parts, "observation": observation}
    stepping_on = {"kernel … on": step_cars, "parallel … on": step_cars_threaded}
    print(f"µs per step of {a.num_envs} cars, median of {a.repeats} rounds (median of 100 calls each)")
    print(f"{'':14}{'from the line':>16}{'random starts':>16}")
    cells: dict[str, list[str]] = {name: [] for name in (*stages, *stepping_on)}
    for random_start in (False, True):
        args, states0 = kernel_args(a.num_envs, random_start)
        for fn in stages.values():
            args[0][:] = states0
            fn(*args)
        times: dict[str, list[float]] = {name: [] for name in (*stages, *stepping_on)}
        for _ in range(a.repeats):
            for name, fn in stepping_on.items():
                times[name].append(median_call_us(fn, args, states0, restore_each=False))
            for name, fn in stages.items():
                times[name].append(median_call_us(fn, args, states0, restore_each=True))
        for name in times:
            cells[name].append(f"{np.median(times[name]):.1f}")
    for name, (line, rand) in cells.items():
        print(f"{name:14}{line:>16}{rand:>16}")


if __name__ == "__main__":
    main()
