"""``fs-lap train | evaluate | compare``: the RL side of the command line.

A shipped agent is a folder (e.g. ``agents/fb2020_ojaswat2020``) with ``model.zip``,
``record.json`` (config, seed, steps, wall time, evaluation lap, ratio to QSS, overspeed
events, reproducing command), ``eval.csv`` and ``learning_curve.png``. ``--agent`` takes
such a folder, a model ``.zip`` (with ``--config``), or ``qss-reference`` (the QSS-following
reference driver) / ``cautious`` (constant speed) as baselines.
"""

from __future__ import annotations

import json
import math
import shutil
import sys
from pathlib import Path
from typing import Any

from fs_lap_env.cli.common import (
    PLOT_SUFFIXES,
    CommandRegistry,
    bounded_float,
    json_target,
    output_file,
    output_folder,
    whole_number,
    write_output,
)
from fs_lap_env.errors import InputError
from fs_lap_env.report.analysis import BRAKE_THRESHOLD

BASELINES = ("qss-reference", "cautious", "random")


def add_parser(commands: CommandRegistry) -> None:
    tr = commands.add_parser("train", handler=_cmd_train,
                             help="train PPO on the batched env (checkpoints, eval, resume)")
    tr.add_argument("--config", required=True,
                    help="agent config YAML (RL Zoo format), e.g. agents/ppo_fb2020_ojaswat2020.yml")
    tr.add_argument("--run-dir", required=True, type=output_folder,
                    help="folder for checkpoints, TensorBoard logs, eval.csv")
    tr.add_argument("--steps", type=whole_number(1), default=None,
                    help="total env steps, a whole number ≥ 1 (default: the config's n_timesteps)")
    tr.add_argument("--seed", type=whole_number(0, 2**32 - 1), default=None,
                    help="override the config's seed")
    tr.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in --run-dir")
    tr.add_argument("--init-model", metavar="MODEL.zip",
                    help="start from this model's policy weights (fine-tuning; overrides the config's "
                         "init_model)")
    tr.add_argument("--ship", metavar="DIR", type=output_folder,
                    help="copy the best model and its record into DIR (e.g. agents/NAME)")
    tr.add_argument("--no-progress", action="store_true", help="no progress bar")

    sh = commands.add_parser("ship", handler=_cmd_ship,
                             help="copy a run's best model and its re-evaluated record into agents/NAME")
    sh.add_argument("--run-dir", required=True, help="a finished training run folder")
    sh.add_argument("--config", required=True, help="the agent config it was trained with")
    sh.add_argument("--to", required=True, metavar="DIR", type=output_folder,
                    help="destination, e.g. agents/fb2020_ojaswat2020")

    ev = commands.add_parser("evaluate", handler=_cmd_evaluate,
                             help="one deterministic lap: lap time, ratio to QSS, overspeed, segment times")
    _agent_args(ev)
    ev.add_argument("--json", action="store_true",
                    help="print machine-readable results (exit status as in text mode: 1 if unfinished)")

    cp = commands.add_parser("compare", handler=_cmd_compare,
                             help="agent against the QSS: braking points, apex speeds, time lost, plot")
    _agent_args(cp)
    cp.add_argument("--plot", metavar="FILE.png", type=output_file(*PLOT_SUFFIXES),
                    help="speed against distance, agent and QSS, braking points")
    cp.add_argument("--json", metavar="FILE.json", nargs="?", const="-", type=json_target,
                    help="write JSON (to stdout with no file)")
    cp.add_argument("--csv", metavar="FILE.csv", type=output_file(".csv"), help="write the tables as CSV")
    cp.add_argument("--brake-threshold", type=bounded_float(-1.0, 0.0, low_open=True),
                    default=BRAKE_THRESHOLD,
                    help=f"pedal below this counts as braking, −1 < threshold ≤ 0 "
                         f"(default {BRAKE_THRESHOLD}: "
                         "on the brakes; 0 counts every light lift below coasting)")


def _agent_args(p) -> None:
    p.add_argument("--agent", default="agents/fb2020_ojaswat2020",
                   help="shipped agent folder, a model .zip, or one of: " + ", ".join(BASELINES))
    p.add_argument("--config", help="agent config YAML for a bare model .zip (env settings)")
    p.add_argument("--track", help="override the track (default: the agent's)")
    p.add_argument("--vehicle", help="override the vehicle (default: the agent's)")


def read_record(path: Path) -> dict[str, Any]:
    """An agent's ``record.json``, checked: valid JSON with a valid ``eval_env_kwargs``."""
    from fs_lap_env.rl.training import validate_env_kwargs

    try:
        record = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text file") from None
    if not isinstance(record, dict):
        raise InputError(f"{path}: expected a JSON object (an agent record)")
    if "eval_env_kwargs" not in record:
        raise InputError(f"{path}: incomplete agent record: no 'eval_env_kwargs' "
                         "(the evaluation env settings)")
    record["eval_env_kwargs"] = validate_env_kwargs(record["eval_env_kwargs"], f"{path}: eval_env_kwargs",
                                                    str(record.get("env_id", "FSLap-v0")))
    return record


def load_model(model_path: Path):
    """An SB3 PPO model from a ``.zip``; a corrupt or foreign file is a one-line ``InputError``."""
    import zipfile

    from stable_baselines3 import PPO

    if not zipfile.is_zipfile(model_path):
        raise InputError(f"{model_path}: not a saved model (not a zip file)")
    try:
        return PPO.load(model_path, device="cpu")
    except Exception as exc:  # noqa: BLE001 - SB3 raises many kinds (KeyError, EOFError, RuntimeError...)
        raise InputError(f"{model_path}: cannot load as an SB3 PPO model "
                         f"({type(exc).__name__}: {exc})") from None


def _refuse_endurance(what: str, env_id: str, kwargs: dict[str, Any], runs_it: str) -> None:
    """An FSEndurance-v0 agent or config given to a command that drives FSLap-v0 laps: one line."""
    from fs_lap_env.rl.training import is_endurance

    if is_endurance(env_id):
        control = kwargs.get("control", "strategy")
        raise InputError(f"{what} is an FSEndurance-v0 agent ({control} control); evaluate, compare and "
                         f"benchmark drive FSLap-v0 laps: {runs_it}")


def load_agent(agent: str, config: str | None, track: str | None, vehicle: str | None):
    """(predict-able agent or None for a baseline name, eval env kwargs, label).

    ``config`` gives the env settings of a bare model ``.zip`` or a baseline; with an agent folder
    (whose record holds its settings) it is refused, as is an FSEndurance-v0 agent or config (these
    commands drive FSLap-v0 laps; ``fs-lap endurance --agent`` runs an endurance agent)."""
    from fs_lap_env.rl.training import load_agent_config

    overrides = {k: v for k, v in (("track", track), ("vehicle", vehicle)) if v}
    if agent in BASELINES:
        kwargs = {"track": "fb2020_endurance", "vehicle": "ojaswat2020"}
        if config:
            cfg = load_agent_config(config)
            _refuse_endurance(f"--config {config}", cfg.env_id, cfg.env_kwargs,
                              "an endurance run is `fs-lap endurance` (with --agent DIR for a shipped agent)")
            kwargs = cfg.eval_env_kwargs
        _override(kwargs, overrides)
        return None, kwargs, agent
    path = Path(agent)
    if path.is_dir():
        rec_path, model_path = path / "record.json", path / "model.zip"
        if not model_path.is_file() or not rec_path.is_file():
            raise InputError(f"{path}: not an agent folder (needs model.zip and record.json)")
        record = read_record(rec_path)
        kwargs = dict(record["eval_env_kwargs"])
        _refuse_endurance(str(path), str(record.get("env_id", "FSLap-v0")), kwargs,
                          f"run it with `fs-lap endurance --agent {path}`")
        if config:
            raise InputError(f"--config {config}: an agent folder brings its own env settings "
                             f"({rec_path}); --config is for a bare model .zip (leave it out; --track "
                             "and --vehicle override the folder's)")
    elif path.suffix == ".zip" and path.is_file():
        if not config:
            raise InputError(f"{path}: a bare model needs --config for its env settings")
        model_path = path
        cfg = load_agent_config(config)
        _refuse_endurance(f"{path} (with --config {config})", cfg.env_id, cfg.env_kwargs,
                          "ship it (fs-lap ship) and run it with `fs-lap endurance --agent DIR`")
        kwargs = cfg.eval_env_kwargs
    else:
        raise InputError(f"agent '{agent}': no such folder or model file (or one of {', '.join(BASELINES)})")
    _override(kwargs, overrides)
    model = load_model(model_path)
    return model, kwargs, path.name if path.is_dir() else path.stem


def _override(kwargs: dict[str, Any], overrides: dict[str, Any]) -> None:
    """``--track`` / ``--vehicle`` into the env settings; a fixed ``--track`` replaces generated
    tracks, so their ``track_seeds`` / ``track_kind`` go with them."""
    if "track" in overrides:
        kwargs.pop("track_seeds", None)
        kwargs.pop("track_kind", None)
    kwargs.update(overrides)


def drive(agent: str, config: str | None = None, track: str | None = None, vehicle: str | None = None):
    """One deterministic lap: (env, result dict with 'lap' and 'trace', label)."""
    import torch

    from fs_lap_env.envs.lap import FSLapEnv
    from fs_lap_env.rl.agents import ConstantSpeedAgent, QSSReferenceAgent, RandomAgent, run_episode

    torch.set_num_threads(1)
    model, kwargs, label = load_agent(agent, config, track, vehicle)
    env = FSLapEnv(**kwargs)
    if model is None:
        model = {"qss-reference": QSSReferenceAgent, "cautious": ConstantSpeedAgent,
                 "random": lambda e: RandomAgent(e, seed=0)}[agent](env)
    elif env.observation_space.shape != model.observation_space.shape:
        raise InputError(f"agent {label} expects observations of shape {model.observation_space.shape}, "
                         f"the env gives {env.observation_space.shape} (different preview/options)")
    return env, run_episode(env, model, seed=0, deterministic=True), label


def _cmd_evaluate(args) -> int:
    from fs_lap_env.report.analysis import compare_lap

    env, res, label = drive(args.agent, args.config, args.track, args.vehicle)
    lap = res["lap"]
    cmp = compare_lap(env.qss, res["trace"], lap["finished"], lap["overspeed_steps"],
                      lap["max_overspeed_m_s"])
    out = {
        "agent": label, "track": env.track.name, "vehicle": env.engine.vehicle.name,
        "finished": lap["finished"], "crashed": lap["crashed"],
        "lap_time_s": lap["lap_time_s"] if lap["finished"] else None,
        "qss_lap_time_s": lap["qss_lap_time_s"],
        "ratio_to_qss": lap["ratio_to_qss"] if lap["finished"] else None,
        "overspeed_steps": lap["overspeed_steps"], "max_overspeed_m_s": lap["max_overspeed_m_s"],
        "return": lap["return"],
        "segments": [{"name": s.name, "agent_time_s": s.agent_time_s, "qss_time_s": s.qss_time_s,
                      "delta_s": s.delta_s} for s in cmp.segments],
    }
    if args.json:
        from fs_lap_env.report.analysis import finite_json

        print(json.dumps(finite_json(out), indent=2))
        return 0 if lap["finished"] else 1
    status = ("finished" if lap["finished"]
              else "left the track" if lap["crashed"] else "did not finish (time limit)")
    print(f"agent {label} on {out['track']} with {out['vehicle']}: {status}")
    if lap["finished"]:
        print(f"lap time {lap['lap_time_s']:.3f} s · QSS {lap['qss_lap_time_s']:.3f} s · ratio "
              f"{lap['ratio_to_qss']:.4f} · overspeed steps {lap['overspeed_steps']} "
              f"(max {lap['max_overspeed_m_s']:.3f} m/s)")
    print("\n".join(format_segments(cmp)))
    return 0 if lap["finished"] else 1


def format_segments(cmp) -> list[str]:
    from fs_lap_env.report.analysis import _table

    def f(x, nd=3):
        return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{nd}f}"

    rows = [[s.name, f(s.qss_time_s), f(s.agent_time_s), f(s.delta_s)] for s in cmp.segments]
    return [""] + _table(["segment", "QSS_time_s", "agent_time_s", "delta_s"], rows)


def _cmd_compare(args) -> int:
    from fs_lap_env.report.analysis import compare_lap, format_comparison
    from fs_lap_env.report.render import plot_comparison

    env, res, label = drive(args.agent, args.config, args.track, args.vehicle)
    lap = res["lap"]
    cmp = compare_lap(env.qss, res["trace"], lap["finished"], lap["overspeed_steps"],
                      lap["max_overspeed_m_s"], brake_threshold=args.brake_threshold)
    if args.json == "-":
        from fs_lap_env.report.analysis import finite_json

        print(json.dumps(finite_json(cmp.to_dict()), indent=2))
    else:
        print(f"agent {label} · track {env.track.name} · vehicle {env.engine.vehicle.name}")
        print(format_comparison(cmp))
    if args.json and args.json != "-":
        with write_output(args.json) as scratch:
            cmp.write_json(scratch)
    if args.csv:
        with write_output(args.csv) as scratch:
            cmp.write_csv(scratch)
    if args.plot:
        tr = res["trace"]
        with write_output(args.plot) as scratch:
            plot_comparison(env.qss, tr["s_m"], tr["v_m_s"], cmp.zones, scratch, label,
                            cmp.agent_lap_s if cmp.finished else float("nan"))
        if args.json != "-":
            print(f"\nplot written to {args.plot}")
    return 0


def _cmd_train(args) -> int:
    from fs_lap_env.rl.training import load_agent_config, plot_run_learning_curve, shell_command, train

    cfg = load_agent_config(args.config)
    if args.seed is not None:
        cfg.seed = args.seed
    if args.init_model is not None:
        if not (args.init_model.endswith(".zip") and Path(args.init_model).is_file()):
            raise InputError(f"--init-model {args.init_model}: no such model .zip")
        cfg.init_model = args.init_model
    command = shell_command(["fs-lap"] + sys.argv[1:]) if sys.argv and "fs-lap" in sys.argv[0] else None
    record = train(cfg, args.run_dir, resume=args.resume, total_steps=args.steps,
                   progress_bar=not args.no_progress,
                   command=command or shell_command(["fs-lap", "train"] + _argv(args)))
    best = record.get("best_eval")
    print(f"trained {record['steps']} steps in {record['wall_time_s']:.0f} s · run folder {args.run_dir}")
    if best:
        print(f"best clean evaluation lap {best['lap_time_s']:.3f} s (ratio {best['ratio_to_qss']:.4f}) "
              f"at {int(best['steps'])} steps")
    else:
        print("no clean evaluation lap yet")
    run = Path(args.run_dir)
    plot_run_learning_curve(run, run / "learning_curve.png", title=f"PPO · {cfg.path.stem}")
    if args.ship:
        ship_agent(run, Path(args.ship), cfg.path)
        print(f"shipped to {args.ship}")
    return 0


def _cmd_ship(args) -> int:
    record = ship_agent(Path(args.run_dir), Path(args.to), Path(args.config))
    ev = record["evaluation"]
    if "agent" in ev:  # an endurance strategy agent (fs_lap_env.rl.endurance)
        a, gap = ev["agent"], ev["time_gap_to_energy_optimal"]
        print(f"shipped {args.run_dir} to {args.to}: endurance {a['time_s']:.2f} s, "
              f"{a['traction_energy_kj']:.1f} kJ of {ev['budget_kj']:.1f} kJ, finished {a['finished']}, "
              f"time vs energy-optimal {'—' if gap is None else f'{gap:+.3%}'}, "
              f"{a['total_points']:.2f} points")
        return 0
    print(f"shipped {args.run_dir} to {args.to}: lap {ev['lap_time_s']:.3f} s, "
          f"ratio {ev['ratio_to_qss']:.4f}, "
          f"overspeed steps {ev['overspeed_steps']}, max |braking point delta| "
          f"{ev['max_abs_braking_point_delta_m']} m")
    return 0


def _argv(args) -> list[str]:
    out = ["--config", args.config, "--run-dir", str(args.run_dir)]
    if args.steps is not None:
        out += ["--steps", str(args.steps)]
    if args.seed is not None:
        out += ["--seed", str(args.seed)]
    if getattr(args, "init_model", None):
        out += ["--init-model", str(args.init_model)]
    if args.ship:
        out += ["--ship", str(args.ship)]
    return out


def ship_agent(run_dir: Path, dest: Path, config_path: Path) -> dict[str, Any]:
    """Copy the run's best model into ``dest`` with its re-evaluated record."""
    from fs_lap_env.rl.training import is_endurance

    rec_path = run_dir / "record.json"
    try:
        env_id = str(json.loads(rec_path.read_text()).get("env_id", "")) if rec_path.is_file() else ""
    except (ValueError, UnicodeDecodeError, AttributeError):
        env_id = ""  # read_record below names what is wrong
    if is_endurance(env_id):
        from fs_lap_env.rl.endurance import ship_endurance_agent

        return ship_endurance_agent(run_dir, dest, config_path)

    if not run_dir.is_dir():
        raise InputError(f"{run_dir}: no such run folder")
    src = run_dir / "best_model.zip"
    if not src.exists():
        raise InputError(f"{run_dir}: no best_model.zip (no clean evaluation lap) to ship")
    if not (run_dir / "record.json").is_file():
        raise InputError(f"{run_dir}: no record.json (the run did not finish)")
    record = read_record(run_dir / "record.json")
    load_model(src)  # a corrupt model is refused before anything is copied
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copy(src, dest / "model.zip")
    for name in ("eval.csv", "learning_curve.png"):
        if (run_dir / name).exists():
            shutil.copy(run_dir / name, dest / name)
    record["config"] = str(config_path)
    (dest / "record.json").write_text(json.dumps(record, indent=2))
    record["evaluation"] = evaluate_shipped(dest)
    (dest / "record.json").write_text(json.dumps(record, indent=2))
    return record


def evaluate_shipped(agent_dir: Path) -> dict[str, Any]:
    """The standard evaluation lap of a shipped agent (its record's ``eval_env_kwargs``), in the
    record's ``evaluation`` format: lap, ratio to the QSS, overspeed, braking-point deltas."""
    from fs_lap_env.report.analysis import compare_lap

    env, res, _ = drive(str(agent_dir))
    lap = res["lap"]
    cmp = compare_lap(env.qss, res["trace"], lap["finished"], lap["overspeed_steps"],
                      lap["max_overspeed_m_s"])
    deltas = [z.delta_m for z in cmp.zones if z.delta_m is not None]
    return {
        "finished": lap["finished"], "crashed": lap["crashed"],
        "lap_time_s": lap["lap_time_s"], "qss_lap_time_s": lap["qss_lap_time_s"],
        "ratio_to_qss": lap["ratio_to_qss"], "overspeed_steps": lap["overspeed_steps"],
        "max_overspeed_m_s": lap["max_overspeed_m_s"], "return": lap["return"],
        "braking_zones": len(cmp.zones), "braking_points_found": len(deltas),
        "max_abs_braking_point_delta_m": max((abs(d) for d in deltas), default=None),
        "brake_threshold": BRAKE_THRESHOLD,
        "braking_point_delta_m": {z.corner: z.delta_m for z in cmp.zones},
    }
