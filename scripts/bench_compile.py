"""First-use compile time: how long a user waits for the first step from an empty Numba cache.

Each case runs in a fresh Python process whose Numba cache is an empty temporary folder
(``NUMBA_CACHE_DIR``), as on a fresh install or for a user whose cache is not writable, and times
its stages: ``import fs_lap_env``, ``gym.make`` + ``reset`` and the first ``step``. A second process
on the same (now filled) folder gives the warm figure: what every later session pays.

Cases:
  single   ``gym.make("FSLap-v0")``: its reset and first step (one car);
  vector   ``gym.make_vec("FSLap-v0", num_envs=1024, vectorization_mode="vector_entry_point")``
           in a process that has not stepped a single env: its reset and first step.

    python scripts/bench_compile.py [--cases single,vector] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import gymnasium as gym
import numpy as np
import fs_lap_env  # noqa: F401
t1 = time.perf_counter()
case = sys.argv[1]
if case == "single":
    env = gym.make("FSLap-v0")
    env.reset(seed=0)
    t2 = time.perf_counter()
    env.step(np.array([1.0], dtype=np.float32))
else:
    env = gym.make_vec("FSLap-v0", num_envs=1024, vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    t2 = time.perf_counter()
    env.step(np.ones((1024, 1), dtype=np.float32))
t3 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "make_reset_s": t2 - t1, "first_step_s": t3 - t2,
                  "total_s": t3 - t0}))
"""


def run_case(case: str, cache_dir: str) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", CHILD, case], env=env, capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default="single,vector")
    parser.add_argument("--json", default=None, help="write the figures to this file")
    args = parser.parse_args()
    results = {}
    print(f"{'case':<8} {'cache':<6} {'import s':>9} {'make+reset s':>13} {'first step s':>13} "
          f"{'total s':>8}")
    for case in args.cases.split(","):
        with tempfile.TemporaryDirectory(prefix="fs-lap-numba-") as cache_dir:
            for cache in ("empty", "warm"):
                r = run_case(case, cache_dir)
                results[f"{case}_{cache}"] = r
                print(f"{case:<8} {cache:<6} {r['import_s']:>9.2f} {r['make_reset_s']:>13.2f} "
                      f"{r['first_step_s']:>13.2f} {r['total_s']:>8.2f}", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
