"""``fs-lap benchmark``: an agent (or several training seeds of one recipe) on a fixed held-out suite."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from fs_lap_env.cli.common import CommandRegistry, output_file, write_output
from fs_lap_env.errors import InputError


def add_parser(commands: CommandRegistry) -> None:
    from fs_lap_env.rl.benchmark import DEFAULT_SUITE, SUITES

    b = commands.add_parser(
        "benchmark", handler=cmd_benchmark,
        help="one lap per track of a fixed held-out suite: finish rate, ratio to QSS, braking points")
    b.add_argument("--agent", action="append", required=True, metavar="DIR",
                   help="agent folder, a model .zip (with --config) or qss-reference / cautious / random; "
                        "repeat it for several training seeds of one recipe (adds IQM with a 95 %% "
                        "bootstrap CI)")
    b.add_argument("--suite", default=None, choices=list(SUITES),
                   help=f"track suite (default {DEFAULT_SUITE}: "
                        f"{SUITES[DEFAULT_SUITE][0]})")
    b.add_argument("--tracks", metavar="DIR",
                   help="instead of a suite, every track file in DIR: segment YAML/TOML, centre-line CSV, "
                        "cone maps (one row per track plus a summary)")
    b.add_argument("--config", help="agent config YAML for a bare model .zip (env settings)")
    b.add_argument("--vehicle", help="override the vehicle (default: the agent's; baselines: ojaswat2020)")
    b.add_argument("--json", metavar="FILE.json", type=output_file(".json"),
                   help="write every track's row and the summaries as JSON")
    b.add_argument("--quiet", action="store_true", help="no per-track lines while it runs")


def _driver_factory(agent: str, config: str | None, vehicle: str | None):
    """(make_driver(env), eval env kwargs, label) for an agent folder, model or baseline name."""
    from fs_lap_env.cli.agents import load_agent
    from fs_lap_env.rl.agents import ConstantSpeedAgent, QSSReferenceAgent, RandomAgent

    model, kwargs, label = load_agent(agent, config, None, vehicle)
    if model is None:
        baseline = {"qss-reference": QSSReferenceAgent, "cautious": ConstantSpeedAgent,
                    "random": lambda e: RandomAgent(e, seed=0)}[agent]
        return baseline, kwargs, label

    def make(env):
        if env.observation_space.shape != model.observation_space.shape:
            raise InputError(f"agent {label} expects observations of shape {model.observation_space.shape}, "
                             f"the env gives {env.observation_space.shape} (different preview/options)")
        return model

    return make, kwargs, label


def cmd_benchmark(args) -> int:
    import torch

    from fs_lap_env.report.analysis import finite_json
    from fs_lap_env.rl.benchmark import DEFAULT_SUITE, across_runs, format_table, run_benchmark

    torch.set_num_threads(1)
    results: list[dict[str, Any]] = []
    if args.suite is not None and args.tracks is not None:
        raise InputError(f"--suite {args.suite} and --tracks {args.tracks}: give one of them (a held-out "
                         "suite, or a folder of your own tracks)")
    suite = args.suite if args.suite is not None else DEFAULT_SUITE
    if args.config and all(Path(a).is_dir() for a in args.agent):
        raise InputError(f"--config {args.config}: every --agent is an agent folder with its own env "
                         "settings; --config is for a bare model .zip or a baseline (leave it out)")
    for agent in args.agent:
        # --config gives the settings of the bare models and baselines; a folder brings its own
        config = None if Path(agent).is_dir() else args.config
        make, kwargs, label = _driver_factory(agent, config, args.vehicle)

        def progress(row, label=label):
            if not args.quiet:
                ratio = f"{row['ratio_to_qss']:.4f}" if row["finished"] else "—"
                print(f"  {label} · {row['track']}: finished {row['finished']} ratio {ratio}",
                      file=sys.stderr)

        res = run_benchmark(make, kwargs, label, suite=suite, progress=progress, tracks_dir=args.tracks)
        results.append(res)
        print(f"agent {label} · suite {res['suite']} · vehicle {res['vehicle']}")
        print("\n".join(format_table(res)))
        print()
    out: dict[str, Any] = (results[0] if len(results) == 1
                           else {"suite": results[0]["suite"], "agents": results})
    if len(results) > 1:
        agg = across_runs(results)
        out["across_runs"] = agg
        lo, hi = agg["iqm_ci95_ratio_to_qss"]
        print(f"across {len(results)} runs: IQM ratio to QSS {agg['iqm_ratio_to_qss']:.4f} "
              f"[95 % CI {lo:.4f}, {hi:.4f}] (an unfinished lap scores {agg['unfinished_ratio']}) · "
              f"finish rate {agg['mean_finish_rate']:.3f}")
    if args.json:
        with write_output(args.json) as scratch:
            scratch.write_text(json.dumps(finite_json(out), indent=2))
        print(f"JSON written to {args.json}")
    return 0 if all(r["summary"]["finish_rate"] == 1.0 for r in results) else 1
