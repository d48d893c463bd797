"""Pick a generalist by the fixed selection rule and ship it (docs/generalisation.md).

    PYTHONPATH=src python scripts/select_generalist.py --to agents/generalist_ojaswat2020 \
        --config agents/ppo_generalist_ojaswat2020.yml RUN_DIR [RUN_DIR ...]

Rule (fixed before any held-out result was seen): every checkpoint and final model of every run
(one run per training seed) drives the validation suite ``validation-v1`` (generated seeds
100 000…100 011, disjoint from training 0…99 999 and from the held-out suite ≥ 1 000 000); the
model with the highest validation finish rate wins, ties broken by the lower mean ratio to QSS.
The held-out suite is never used. Writes RUN_DIR/validation.json for each run and ships the
winner: model.zip, record.json (the run's record plus ``selection`` and ``evaluation``: the
validation summary), eval.csv.

``--suites validation-v1,validation-open-v1`` (rule v2, docs/generalisation.md) drives both suites
and ranks by the finish rate and mean ratio over all their tracks together (each suite's results
cached in RUN_DIR: validation.json for validation-v1, validation_<suite>.json for others).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
from pathlib import Path

import torch

from fs_lap_env.errors import InputError
from fs_lap_env.report.analysis import finite_json
from fs_lap_env.rl.benchmark import run_benchmark, suite_tracks


def candidates(run: Path) -> list[tuple[int, Path]]:
    out = []
    for p in (run / "checkpoints").glob("ppo_*_steps.zip"):
        m = re.match(r"ppo_(\d+)_steps\.zip$", p.name)
        if m:
            out.append((int(m.group(1)), p))
    return sorted(out)


def main() -> None:
    from stable_baselines3 import PPO

    ap = argparse.ArgumentParser()
    ap.add_argument("--to", required=True)
    ap.add_argument("--config", required=True)
    ap.add_argument("--min-steps", type=int, default=0, help="skip checkpoints before this step count")
    ap.add_argument("--per-run-to", help="also write each run's own pick as an agent folder here (RUN_NAME/)")
    ap.add_argument("--suites", default="validation-v1",
                    help="comma-separated validation suites, ranked over all their tracks together "
                         "(e.g. validation-v1,validation-open-v1)")
    ap.add_argument("runs", nargs="+")
    args = ap.parse_args()
    args.suites = [s.strip() for s in args.suites.split(",") if s.strip()]
    try:
        n_tracks = [len(suite_tracks(s)) for s in args.suites]
    except InputError as exc:
        ap.error(str(exc))
    torch.set_num_threads(1)
    table = []
    for run in map(Path, args.runs):
        record = json.loads((run / "record.json").read_text())
        kwargs = dict(record["eval_env_kwargs"])
        per_suite = [validate_run(PPO, run, kwargs, suite, args.min_steps) for suite in args.suites]
        for steps in sorted(set.intersection(*(set(rows) for rows in per_suite))):
            rows = [r[steps] for r in per_suite]
            table.append({**combined(rows, n_tracks), "model": rows[0]["model"], "steps": steps,
                          "run": str(run), "record": record})

    def key(r):
        return (r["finish_rate"], -(r["mean_ratio_to_qss"] or 9.0))

    if args.per_run_to:
        for run in map(Path, args.runs):
            mine = [r for r in table if r["run"] == str(run)]
            pick = max(mine, key=key)
            out = Path(args.per_run_to) / run.name
            out.mkdir(parents=True, exist_ok=True)
            shutil.copy(pick["model"], out / "model.zip")
            rec = dict(pick["record"])
            rec["selection"] = {"chosen_model": pick["model"], "chosen_steps": pick["steps"]}
            (out / "record.json").write_text(json.dumps(finite_json(rec), indent=2))
    best = max(table, key=key)
    dest = Path(args.to)
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copy(best["model"], dest / "model.zip")
    run = Path(best["run"])
    for name in ("eval.csv", "learning_curve.png"):
        if (run / name).exists():
            shutil.copy(run / name, dest / name)
    record = dict(best["record"])
    record["config"] = args.config
    suites = " + ".join(args.suites)
    record["selection"] = {
        "rule": f"highest finish rate on {suites} (generated validation seeds from 100000), then lowest mean "
                "ratio to QSS over all their tracks; over every checkpoint of every seed's run; the held-out "
                "suite is never used",
        "chosen_model": best["model"], "chosen_steps": best["steps"], "chosen_run": best["run"],
        "candidates": [{k: r[k] for k in ("run", "steps", "finish_rate", "mean_ratio_to_qss",
                                          "worst_ratio_to_qss")}
                       for r in table],
    }
    record["evaluation"] = {"suite": suites, "finish_rate": best["finish_rate"],
                            "mean_ratio_to_qss": best["mean_ratio_to_qss"],
                            "worst_ratio_to_qss": best["worst_ratio_to_qss"]}
    (dest / "record.json").write_text(json.dumps(finite_json(record), indent=2))
    print("shipped", best["model"], "to", dest)


def validate_run(ppo, run: Path, kwargs: dict, suite: str, min_steps: int) -> dict[int, dict]:
    """Every checkpoint of ``run`` on ``suite`` (cached in the run's validation file): steps → row."""
    cache = run / ("validation.json" if suite == "validation-v1" else f"validation_{suite}.json")
    done = {}
    if cache.exists():  # checkpoints evaluated by an earlier call
        done = {r["steps"]: r for r in json.loads(cache.read_text())}
    rows = {}
    for steps, path in candidates(run):
        if steps < min_steps:
            continue
        if steps in done:
            rows[steps] = done[steps]
            continue
        model = ppo.load(path, device="cpu")
        s = run_benchmark(lambda env, m=model: m, kwargs, str(path), suite=suite)["summary"]
        rows[steps] = {"model": str(path), "steps": steps, "finish_rate": s["finish_rate"],
                       "mean_ratio_to_qss": s["mean_ratio_to_qss"],
                       "worst_ratio_to_qss": s["worst_ratio_to_qss"]}
        print(run.name, suite, steps, s["finish_rate"], s["mean_ratio_to_qss"], s["worst_ratio_to_qss"],
              flush=True)
    cache.write_text(json.dumps(finite_json(sorted({**done, **rows}.values(), key=lambda r: r["steps"])),
                                indent=2))
    return rows


def combined(rows: list[dict], n_tracks: list[int]) -> dict:
    """One model's results on several suites as one: the finish rate and mean ratio over all their
    tracks (exact, from each suite's finish count and mean over its finished laps), the worst ratio."""
    finished = [r["finish_rate"] * n for r, n in zip(rows, n_tracks)]
    total = sum(finished)
    means = [r["mean_ratio_to_qss"] for r in rows]
    mean = sum(f * m for f, m in zip(finished, means) if f > 0) / total if total > 0 else None
    worsts = [r["worst_ratio_to_qss"] for r in rows if r["worst_ratio_to_qss"] is not None]
    return {"finish_rate": total / sum(n_tracks), "mean_ratio_to_qss": mean,
            "worst_ratio_to_qss": max(worsts) if worsts else None}


if __name__ == "__main__":
    main()
