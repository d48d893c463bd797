"""Where and how an agent leaves the track: for every track of a suite, the crash position, the
corner piece (radius, start, cap), the speed and excess, and the agent's last steps (speed, pedal,
braking need and margin as observed after each step).

    PYTHONPATH=src python scripts/crash_report.py agents/generalist_consistent [--suite validation-v1] \
        [--tracks fb2020_endurance generated_7km]
"""

from __future__ import annotations

import argparse

import torch

from fs_lap_env.cli.benchmark import _driver_factory
from fs_lap_env.envs.lap import FSLapEnv
from fs_lap_env.rl.benchmark import suite_tracks
from fs_lap_env.sim import layout as lay


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("agent")
    ap.add_argument("--suite", default="validation-v1")
    ap.add_argument("--last", type=int, default=8, help="steps shown before each crash")
    ap.add_argument("--tracks", nargs="+", help="only these tracks (benchmark names)")
    args = ap.parse_args()
    if args.tracks:
        unknown = set(args.tracks) - {st.name for st in suite_tracks(args.suite)}
        if unknown:
            ap.error(f"--tracks: not in suite {args.suite}: {', '.join(sorted(unknown))}")
    torch.set_num_threads(1)
    make, kwargs, label = _driver_factory(args.agent, None, None)
    kwargs = {k: v for k, v in kwargs.items() if k not in ("track", "track_seeds", "track_kind")}
    for st in suite_tracks(args.suite):
        if args.tracks and st.name not in args.tracks:
            continue
        env = FSLapEnv(track=st.load(), **kwargs)
        model = make(env)
        obs, _ = env.reset(seed=0)
        hist = []
        while True:
            action, _ = model.predict(obs, deterministic=True)
            before = env._states[0].copy()
            obs, _, term, trunc, info = env.step(action)
            # the pedal the car got: clip(gain × action, −1, 1) (the raw action is half of it at gain 2)
            pedal = min(max(env.engine.action_gain * float(action[0]), -1.0), 1.0)
            hist.append((before[lay.ST_POS], before[lay.ST_V], pedal, obs[3], obs[2]))
            if term or trunc:
                break
        lap = info["lap"]
        if lap["finished"]:
            print(f"{st.name}: finished, {lap['ratio_to_qss']:.4f} × QSS")
            continue
        row = env._states[0]
        i = int(row[lay.ST_PIECE]) - int(row[lay.ST_P0])
        kappa = env.track.piece_kappa[i]
        radius = f"{1 / abs(kappa):.1f} m" if kappa else "straight"
        print(f"{st.name}: {'crash' if lap['crashed'] else 'truncated'} at s = {row[lay.ST_POS]:.1f} m of "
              f"{env.track.length_m:.0f}, piece {i} (R {radius}, starts at {env.track.piece_s_m[i]:.1f} m, "
              f"cap {env._entry.piece_cap[i]:.2f} m/s), v {row[lay.ST_V]:.2f} m/s, excess "
              f"{env._outs[0, lay.OUT_EXCESS]:.3f} m/s")
        for s, v, pedal, need, margin in hist[-args.last:]:
            print(f"    s {s:8.1f} m  v {v:6.2f} m/s  pedal {pedal:+.2f}  then need {need:.2f} "
                  f"margin {margin:+.2f}")


if __name__ == "__main__":
    main()
