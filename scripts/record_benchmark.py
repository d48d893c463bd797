"""Benchmark a shipped generalist on the held-out suite and write the result into its folder.

    PYTHONPATH=src python scripts/record_benchmark.py agents/generalist_ojaswat2020 [--note TEXT]

Runs ``fs-lap benchmark`` (suite heldout-v1) on the agent folder, writes
``DIR/benchmark_heldout-v1.json`` and adds to ``DIR/record.json`` a ``benchmark`` entry (suite, the
three summaries, the file and the command that reproduces it), the training code commit and an
optional note. ``tests/test_benchmark.py`` re-drives one row of that file against the model.
"""

from __future__ import annotations

import argparse
import json
import subprocess
from pathlib import Path

import torch

from fs_lap_env.cli.benchmark import _driver_factory
from fs_lap_env.report.analysis import finite_json
from fs_lap_env.rl.benchmark import run_benchmark

SUITE = "heldout-v1"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("agent_dir")
    ap.add_argument("--note", default=None)
    ap.add_argument("--commit", default=None, help="training code commit (default: git HEAD)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    agent = Path(args.agent_dir)
    make, kwargs, label = _driver_factory(str(agent), None, None)
    res = run_benchmark(make, kwargs, label, suite=SUITE)
    name = f"benchmark_{SUITE}.json"
    (agent / name).write_text(json.dumps(finite_json(res), indent=2))
    record = json.loads((agent / "record.json").read_text())
    record["benchmark"] = {
        "suite": SUITE, "summary": res["summary"], "summary_generated": res["summary_generated"],
        "summary_named": res["summary_named"], "file": name,
        "command": f"fs-lap benchmark --agent {agent} --json {agent / name}",
    }
    commit = args.commit or subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                           text=True, check=False).stdout.strip()
    record["training_code_commit"] = commit
    if args.note:
        record["note"] = args.note
    else:
        record.pop("note", None)
    (agent / "record.json").write_text(json.dumps(finite_json(record), indent=2))
    g, n = res["summary_generated"], res["summary_named"]
    print(f"{label}: generated {g['finished']}/{g['tracks']} mean {g['mean_ratio_to_qss']} worst "
          f"{g['worst_ratio_to_qss']} · named {n['finished']}/{n['tracks']}")


if __name__ == "__main__":
    main()
