"""Record the batched lane step's outputs as digests, for the bit-for-bit test of later changes.

The lane step (``sim.step.lane_step_range``: 16 or more cars of one fixed vehicle) and the parallel
kernel (from ``step.PARALLEL_MIN_CARS`` = 512 cars) are what ``FSLapVectorEnv`` runs; the older golden
file (``make_parity_golden.py``, 6 cars) takes the per-car path. For each case below this steps a
vector env with random pedals and writes the SHA-256 of each output series (observations, rewards,
flags, every ``info`` array) to ``tests/data/lane_step_golden.json``; ``tests/test_engine.py`` checks
that today's code reproduces every digest. Run it with the code to compare against on the path
(``PYTHONPATH=<that tree>/src``); the file in the repository was written by 2274d53, the code before
the batched step's reorderings of 2026-12-22 (observation options, preview walk, settings read once).

    PYTHONPATH=<tree>/src python scripts/make_lane_golden.py [out.json]
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

from fs_lap_env.envs.vector import FSLapVectorEnv

# (cars, steps, env arguments): every observation option and both overspeed modes on the lane step.
CASES: dict[str, tuple[int, int, dict]] = {
    "fb2020_random": (24, 400, dict(random_start=True)),
    "fb2020_options": (24, 400, dict(random_start=True, braking_lookahead=True, throttle_lookahead=True,
                                     observe_lap_fraction=True, privileged_qss=True)),
    "consistent_penalty_distance": (24, 400, dict(vehicle="ojaswat2020_consistent", random_start=True,
                                                  overspeed="penalty", progress_reward="distance",
                                                  stall_fraction=0.3, exact_braking_need=True,
                                                  action_gain=2.0)),
    "skidpad_laps": (20, 1000, dict(track="skidpad", laps=2, start="standing", observe_lap_fraction=True)),
    "fb2020_parallel": (520, 150, dict(random_start=True, braking_lookahead=True)),
}


def digest(arrays: list[np.ndarray]) -> str:
    """SHA-256 of the arrays' dtypes, shapes and bytes, in order."""
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def record(cars: int, steps: int, kwargs: dict) -> dict[str, str]:
    """The digests of one case's output series."""
    env = FSLapVectorEnv(num_envs=cars, **kwargs)
    rng = np.random.default_rng(5)
    obs, _ = env.reset(seed=21)
    series: dict[str, list[np.ndarray]] = {"obs": [obs]}
    for _ in range(steps):
        actions = rng.uniform(-0.6, 1.0, size=(cars, 1)).astype(np.float32)
        obs, rewards, terminated, truncated, info = env.step(actions)
        rows = {"obs": obs, "rewards": rewards, "terminated": terminated, "truncated": truncated,
                "info.s_m": info["s_m"], "info.v_m_s": info["v_m_s"], "info.lap_time_s": info["lap_time_s"]}
        rows.update({f"info.rewards.{name}": part for name, part in info["rewards"].items()})
        if "lap" in info:
            rows.update({f"info.lap.{key}": np.asarray(value) for key, value in info["lap"].items()})
            rows["info._lap"] = info["_lap"]
        for key, value in rows.items():
            series.setdefault(key, []).append(np.array(value))
    return {key: digest(arrays) for key, arrays in series.items()}


def main(out: str = "tests/data/lane_step_golden.json") -> None:
    data = {name: record(*case) for name, case in CASES.items()}
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    Path(out).write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    print(out, sum(len(v) for v in data.values()), "digests")


if __name__ == "__main__":
    main(*sys.argv[1:])
