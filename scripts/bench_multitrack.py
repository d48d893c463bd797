"""Reset cost against step cost on track distributions (one track, a pool, a new generated track
per reset). Medians of alternating rounds, all cases measured in the same run.

    PYTHONPATH=src python scripts/bench_multitrack.py [--rounds 5] [--cars 32]

Prints: the vector step per car for one track vs a pool of distinct tracks (every car on its own);
the cost of one car's reset (pool draw; generated with a cache hit; generated with a cache miss,
i.e. generate + QSS solve + pack); and the amortised cost per step of an SB3 rollout whose cars
reset on new generated tracks, against the same rollout on one track; and, with vehicle
randomisation (a new car variant per reset: its QSS on the track + pack), the reset and the step.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from fs_lap_env.envs.sb3 import FSLapSB3VecEnv
from fs_lap_env.envs.vector import FSLapVectorEnv
from fs_lap_env.models.track_gen import generate_tracks
from fs_lap_env.sim import packing


RANGES = {"mass": 0.1, "cl_a": 0.2, "cd_a": 0.2, "mu": 0.1, "torque": 0.2}


def step_time_per_car_us(vec: FSLapVectorEnv, steps: int, pedal: float = 0.3) -> float:
    acts = np.full((vec.num_envs, 1), pedal, np.float32)
    t = time.perf_counter()
    for _ in range(steps):
        vec.step(acts)
    return (time.perf_counter() - t) / steps / vec.num_envs * 1e6


def reset_time_ms(vec: FSLapVectorEnv, options: list[dict]) -> float:
    b = vec._batch
    t = time.perf_counter()
    for k, opt in enumerate(options):
        b.reset_cars(np.array([k % vec.num_envs]), opt)
    return (time.perf_counter() - t) / len(options) * 1e3


def rollout_us_per_step(env: FSLapSB3VecEnv, steps: int) -> tuple[float, int]:
    rng = np.random.default_rng(0)
    env.reset()
    t = time.perf_counter()
    episodes = 0
    for _ in range(steps):
        env.step_async(rng.uniform(-0.2, 1.0, (env.num_envs, 1)).astype(np.float32))
        _, _, dones, _ = env.step_wait()
        episodes += int(dones.sum())
    return (time.perf_counter() - t) / steps / env.num_envs * 1e6, episodes


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--cars", type=int, default=32)
    args = ap.parse_args()
    n = args.cars
    pool = generate_tracks(range(1_900_000, 1_900_000 + n), "autocross")
    one = FSLapVectorEnv(num_envs=n, track=pool[0])
    many = FSLapVectorEnv(num_envs=n, track=pool)
    one.reset(seed=0)
    many.reset(seed=0)
    for i in range(n):  # every car on its own track
        many._batch.reset_cars(np.array([i]), {"track_index": i})
    varied = FSLapVectorEnv(num_envs=n, track=pool[0], vehicle_randomisation=RANGES, observe_vehicle=True)
    varied.reset(seed=0)
    gen = FSLapVectorEnv(num_envs=n, track="generated", track_seeds=(1_800_000, 1_900_000))
    gen.reset(seed=0)
    sb3_one = FSLapSB3VecEnv(num_envs=n, seed=0, track=pool[0], random_start=True, stall_fraction=0.3)
    sb3_gen = FSLapSB3VecEnv(num_envs=n, seed=0, track="generated", track_seeds=(1_700_000, 1_800_000),
                             random_start=True, stall_fraction=0.3)
    step_time_per_car_us(one, 50), step_time_per_car_us(many, 50), step_time_per_car_us(varied, 50)
    res: dict[str, list[float]] = {k: [] for k in ("step_one", "step_pool", "reset_pool", "reset_hit",
                                                   "reset_miss", "roll_one", "roll_gen", "step_vehicle",
                                                   "step_one_coast", "reset_vehicle")}
    episodes = {"roll_one": 0, "roll_gen": 0}
    next_seed = 1_600_000
    for _ in range(args.rounds):
        res["step_one"].append(step_time_per_car_us(one, 400))
        res["step_pool"].append(step_time_per_car_us(many, 400))
        # coasting (pedal 0): no episode ends, so no reset, in either
        res["step_vehicle"].append(step_time_per_car_us(varied, 400, pedal=0.0))
        res["step_one_coast"].append(step_time_per_car_us(one, 400, pedal=0.0))
        res["reset_vehicle"].append(reset_time_ms(varied, [{}] * 8))
        res["reset_pool"].append(reset_time_ms(many, [{"track_index": k % n} for k in range(64)]))
        seeds = list(range(next_seed, next_seed + 8))
        next_seed += 8
        res["reset_miss"].append(reset_time_ms(gen, [{"track_seed": s} for s in seeds]))
        res["reset_hit"].append(reset_time_ms(gen, [{"track_seed": s} for s in seeds]))
        for key, env in (("roll_one", sb3_one), ("roll_gen", sb3_gen)):
            us, eps = rollout_us_per_step(env, 600)
            res[key].append(us)
            episodes[key] += eps
    med = {k: statistics.median(v) for k, v in res.items()}
    print(f"{n} cars, {args.rounds} alternating rounds (medians); machine load is whatever it was")
    print(f"vector step per car: one track {med['step_one']:.3f} µs · {n} tracks (each car its own) "
          f"{med['step_pool']:.3f} µs ({med['step_pool'] / med['step_one']:.2f}×)")
    print(f"one car's reset: pool draw {med['reset_pool'] * 1e3:.1f} µs · generated, cache hit "
          f"{med['reset_hit'] * 1e3:.1f} µs · generated, cache miss (generate + QSS + pack) "
          f"{med['reset_miss']:.1f} ms")
    print(f"SB3 rollout, random pedal, per car-step: one track {med['roll_one']:.2f} µs "
          f"({episodes['roll_one']} episodes) · a new generated track per reset {med['roll_gen']:.2f} µs "
          f"({episodes['roll_gen']} episodes, {med['roll_gen'] / med['roll_one']:.2f}×)")
    print(f"vehicle randomisation ({', '.join(RANGES)}): step per car (coasting, no resets) "
          f"{med['step_vehicle']:.3f} µs against {med['step_one_coast']:.3f} µs for the fixed car on one "
          f"track "
          f"({med['step_vehicle'] / med['step_one_coast']:.2f}×) · one car's reset "
          f"(variant + its QSS + pack) "
          f"{med['reset_vehicle']:.2f} ms")
    print(f"layout compactions in the generated rollout: {sb3_gen.engine.layout.compactions}; "
          f"cache {packing.CACHE_STATS}")


if __name__ == "__main__":
    main()
