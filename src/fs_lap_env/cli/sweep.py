"""``fs-lap sweep``: seeds and hyperparameter grids as Ray Tune trials (``fs_lap_env.rl.sweep``).

    fs-lap sweep --config agents/ppo_fb2020_ojaswat2020.yml --seeds 0-4 \\
        --set learning_rate=3e-4,6e-4 --run-dir runs/sweep_lr          # local Ray, all cores
    fs-lap sweep --config ... --seeds 0-4 --run-dir /shared/runs/x --address auto   # a Ray cluster
    fs-lap sweep --run-dir runs/sweep_lr --resume                      # after an interruption
    fs-lap sweep --run-dir runs/sweep_lr --summary-only --json s.json  # the summary again (no Ray)

Ray is an optional extra; without it ``sweep`` says ``pip install -e .[ray]`` in one line and
exits 2 (``--summary-only`` works without it).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from pathlib import Path

from fs_lap_env.cli.common import (
    PLOT_SUFFIXES,
    CommandRegistry,
    json_target,
    output_file,
    output_folder,
    whole_number,
    write_output,
)
from fs_lap_env.errors import InputError


def _run_folder(text: str) -> Path:
    """``--run-dir``: a folder to write; an empty name (which would be the working folder) is refused."""
    if not text.strip():
        raise argparse.ArgumentTypeError("empty (name the sweep folder, e.g. runs/sweep_lr)")
    return output_folder(text)


def add_parser(commands: CommandRegistry) -> None:
    p = commands.add_parser("sweep", handler=cmd_sweep,
                            help="seeds × a grid of settings as Ray Tune trials (local or a Ray cluster), "
                                 "with an IQM/bootstrap summary")
    p.add_argument("--config", help="agent config YAML (as for fs-lap train); required unless --resume "
                                    "or --summary-only")
    p.add_argument("--seeds", default=None, metavar="SEEDS",
                   help="training seeds: 0-4, 0,2,5 or 0-2,10 (default 0-4); one trial per seed and "
                        "configuration")
    p.add_argument("--set", action="append", default=[], metavar="KEY=V1,V2",
                   help="a grid axis: a config key and its values, e.g. learning_rate=3e-4,6e-4, "
                        "n_envs=16,32, env_kwargs.action_gain=1,2 (repeatable: the grid is the product)")
    p.add_argument("--run-dir", required=True, type=_run_folder,
                   help="sweep folder: configs/, trials/<config>_<seed>/ (ordinary run folders), "
                        "sweep.json, summary; on a cluster a folder every node sees")
    p.add_argument("--address", metavar="auto|HOST:PORT",
                   help="join a running Ray cluster (auto: the one `ray start` runs here); "
                        "default: a local Ray on this machine")
    p.add_argument("--resume", action="store_true",
                   help="continue the sweep in --run-dir: finished trials are kept, the others continue "
                        "from their newest checkpoint")
    p.add_argument("--steps", type=whole_number(1), default=None,
                   help="env steps per trial (default: the config's n_timesteps)")
    p.add_argument("--max-concurrent", type=whole_number(1, 100_000), default=None, metavar="N",
                   help="at most N trials at once (default: as many as the Ray CPUs: one per core)")
    p.add_argument("--num-cpus", type=whole_number(1, 100_000), default=None, metavar="N",
                   help="CPUs of the local Ray (default: all cores); ignored with --address")
    p.add_argument("--benchmark", metavar="SUITE", default=None,
                   help="after training, drive each trial's best model on this fs-lap benchmark suite "
                        "(e.g. validation-v1); the summary then gives the suite's IQM and finish rate")
    p.add_argument("--json", metavar="FILE.json", type=json_target,
                   help="also write the summary JSON here ('-': stdout, the table then on stderr; it is "
                        "always in RUN_DIR/summary.json)")
    p.add_argument("--plot", metavar="FILE.png", type=output_file(*PLOT_SUFFIXES),
                   help="learning curves with their spread (default RUN_DIR/learning_curves.png)")
    p.add_argument("--ship", metavar="DIR", type=output_folder,
                   help="ship the best configuration's best seed into DIR (as fs-lap ship)")
    p.add_argument("--summary-only", action="store_true",
                   help="run nothing: summarise the trials already in --run-dir (no Ray needed)")
    p.add_argument("--no-progress", action="store_true", help="no Ray Tune progress tables")


def cmd_sweep(args) -> int:
    if args.json != "-":
        return _sweep(args, json_stream=None)
    # --json -: the summary JSON alone on stdout; everything else (ours and Ray Tune's) on stderr
    json_stream = sys.stdout
    with contextlib.redirect_stdout(sys.stderr):
        return _sweep(args, json_stream=json_stream)


def _sweep(args, json_stream) -> int:
    with contextlib.ExitStack() as held:
        return _run(args, json_stream, held)


def _run(args, json_stream, held: contextlib.ExitStack) -> int:
    from fs_lap_env.rl import sweep

    run_dir = Path(args.run_dir)
    if args.address is not None and not args.address.strip():
        raise InputError("--address: empty (auto, HOST:PORT, or leave it out for a local Ray)")
    if args.ship and _inside(Path(args.ship), run_dir):
        raise InputError(f"--ship {args.ship}: inside the sweep folder {run_dir}; ship to a folder outside "
                         "it (e.g. agents/NAME)")
    seeds = sweep.parse_seeds(args.seeds) if args.seeds is not None else None
    if args.summary_only:
        sweep.read_manifest(run_dir)
        return _summarise(args, run_dir, errors={}, json_stream=json_stream)
    if args.resume:
        manifest = sweep.read_manifest(run_dir)
        sweep.check_resume_matches(manifest, args.config, seeds, args.set, args.steps, run_dir,
                                   benchmark_suite=args.benchmark)
        sweep.check_manifest_kinds(manifest, run_dir)  # before Ray starts or any trial continues
        held.enter_context(sweep.sweep_lock(run_dir))  # one fs-lap sweep per folder at a time
        ray_init_s = sweep.start_ray(args.address, args.num_cpus)
    else:
        if not args.config:
            raise InputError("--config is required (the agent config to sweep), unless --resume or "
                             "--summary-only")
        sweep.require_ray()  # before any file is written
        plan = sweep.plan_sweep(args.config, seeds if seeds is not None else sweep.parse_seeds("0-4"),
                                args.set, run_dir, steps=args.steps, benchmark_suite=args.benchmark)
        ray_init_s = sweep.start_ray(args.address, args.num_cpus)  # a cluster that is not there: no files
        manifest = sweep.write_sweep(plan)
        held.enter_context(sweep.sweep_lock(run_dir))
    n = len(manifest["trials"])
    print(f"sweep: {len(manifest['configurations'])} configuration(s) × {len(manifest['seeds'])} seed(s) = "
          f"{n} trial(s) · {'Ray cluster at ' + args.address if args.address else 'local Ray'} · "
          f"{'resuming ' if args.resume else ''}run folder {run_dir}", flush=True)
    result = sweep.run_sweep(run_dir, address=args.address, num_cpus=args.num_cpus,
                             max_concurrent=args.max_concurrent, resume=args.resume,
                             verbose=0 if args.no_progress else 1)
    finished = sum(state == "finished" for state in result["trials"].values())
    print(f"\n{finished}/{n} trials finished in {result['wall_s']:.0f} s "
          f"(Ray start-up {ray_init_s:.1f} s"
          f"{', Tune experiment restored' if result['restored'] else ''})")
    for name, message in result["errors"].items():
        print(f"trial {name} failed: {message}")
    status = _summarise(args, run_dir, errors=result["errors"], json_stream=json_stream)
    if finished < n:
        unfinished = [k for k, v in result["trials"].items() if v != "finished"]
        print(f"unfinished: {', '.join(unfinished)} — "
              f"fs-lap sweep --run-dir {run_dir} --resume continues them")
        return 1
    return status


def _inside(path: Path, folder: Path) -> bool:
    """``path`` is ``folder`` or below it (both resolved)."""
    path, folder = path.resolve(), folder.resolve()
    return path == folder or folder in path.parents


def _summarise(args, run_dir: Path, errors: dict[str, str], json_stream=None) -> int:
    from fs_lap_env.cli.agents import ship_agent
    from fs_lap_env.report.analysis import finite_json
    from fs_lap_env.rl import sweep

    summary = sweep.summarise_sweep(run_dir)
    summary["errors"] = errors
    text = json.dumps(finite_json(summary), indent=2)
    (run_dir / sweep.SUMMARY_JSON).write_text(text)
    print()
    print("\n".join(sweep.format_summary(summary)))
    if json_stream is not None:
        print(text, file=json_stream, flush=True)
    elif args.json:
        with write_output(args.json) as scratch:
            scratch.write_text(text)
        print(f"summary JSON written to {args.json}")
    plot = Path(args.plot) if args.plot else run_dir / sweep.CURVES_PNG
    with write_output(plot) as scratch:
        sweep.plot_sweep_curves(summary, scratch)
    print(f"learning curves written to {plot}")
    if args.ship:
        best = summary["best"]
        if best is None:
            raise InputError(f"{run_dir}: no finished trial to ship")
        ship_agent(Path(best["best_trial_dir"]), Path(args.ship), Path(best["config_file"]))
        print(f"shipped {best['best_trial']} to {args.ship}")
    return 0 if summary["best"] is not None else 1
