"""PPO training on the batched env: config, evaluation, checkpoints, resume, records.

An agent config is a YAML file in RL Zoo's hyperparameter format (top-level key: the env
id, e.g. ``FSLap-v0``) plus one ``fs_lap_env`` section RL Zoo ignores::

    FSLap-v0:
      n_envs: 32
      n_timesteps: !!float 2e6
      policy: MlpPolicy
      ...                       # any PPO keyword; policy_kwargs as an RL Zoo string
    fs_lap_env:
      env_kwargs: {track: fb2020_endurance, vehicle: ojaswat2020, random_start: true}
      eval_kwargs: {random_start: false}     # overrides for the evaluation lap
      seed: 0
      eval_freq: 50000                       # env steps between evaluation laps
      checkpoint_freq: 100000
      init_model: runs/other/final_model.zip  # optional: start from these policy weights (fine-tuning)

A run folder holds ``checkpoints/``, ``tb/`` (TensorBoard), ``eval.csv`` (every
evaluation lap), ``best_model.zip`` (best clean evaluation lap), ``final_model.zip`` and
``record.json``. ``resume=True`` continues from the newest checkpoint: the step count,
the evaluation history and the best model carry on, nothing is lost.
"""

from __future__ import annotations

import csv
import json
import math
import platform
import re
import shlex
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from fs_lap_env.errors import InputError
from fs_lap_env.report.analysis import finite_json
from fs_lap_env.rl.config import (  # noqa: F401  (the agent config's names, used here and from here)
    ENDURANCE_ENV_ID,
    ENV_ID,
    ENV_IDS,
    OUR_KEYS,
    POLICIES,
    PPO_KEYS,
    PPO_SETTINGS,
    ZOO_KEYS,
    AgentConfig,
    _integer,
    _learning_rate,
    env_setting_names,
    is_endurance,
    load_agent_config,
    parse_policy_kwargs,
    policy_setting_names,
    validate_env_kwargs,
)

def ppo_arguments(ppo_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The config's PPO keywords as SB3 takes them: ``lin_RATE`` becomes SB3's ``LinearSchedule``
    (RATE at the start, 0 at the end of ``learn``'s total steps: progress_remaining × RATE)."""
    from stable_baselines3.common.utils import LinearSchedule

    args = dict(ppo_kwargs)
    rate = args.get("learning_rate")
    if isinstance(rate, str):
        args["learning_rate"] = LinearSchedule(_learning_rate(rate), 0.0, 1.0)
    return args


#: A generated seed range of at most this many seeds is evaluated track by track (a validation suite).
SUITE_MAX_TRACKS = 64


def evaluation_tracks(env_kwargs: dict[str, Any]) -> list[dict[str, Any]]:
    """The reset options of each evaluation lap: one per track when the eval env's tracks are a
    finite suite (a pool, or ``track="generated"`` with ≤ ``SUITE_MAX_TRACKS`` seeds), else one lap."""
    track = env_kwargs.get("track")
    if isinstance(track, (list, tuple)):
        return [{"track_index": k} for k in range(len(track))]
    if track == "generated":
        lo, hi = env_kwargs.get("track_seeds", (0, 100_000))
        if hi - lo <= SUITE_MAX_TRACKS:
            return [{"track_seed": int(s)} for s in range(int(lo), int(hi))]
    return [{}]


def evaluate_policy_lap(model: Any, env_kwargs: dict[str, Any], env_id: str = ENV_ID) -> dict[str, Any]:
    """Deterministic laps from the start line; the lap summary plus the return.

    On a finite suite of tracks (``evaluation_tracks``) one lap per track, summarised: finished
    and not crashed only if every lap is; lap time, ratio and return are the means over the
    tracks (ratio and lap time NaN unless all finished), overspeed steps the sum, the maximum
    overspeed the maximum; ``laps`` holds each track's summary. An endurance env id runs one
    endurance run instead (``rl.endurance.evaluate_endurance_policy``).
    """
    if is_endurance(env_id):
        from fs_lap_env.rl.endurance import evaluate_endurance_policy

        return evaluate_endurance_policy(model, env_kwargs)
    from fs_lap_env.envs.lap import FSLapEnv
    from fs_lap_env.rl.agents import run_episode

    env = FSLapEnv(**env_kwargs)
    suite = evaluation_tracks(env_kwargs)
    results = [run_episode(env, model, options=opt or None, deterministic=True) for opt in suite]
    env.close()
    if len(results) == 1:
        return results[0]
    laps = [r["lap"] for r in results]
    all_clean = all(lap["finished"] and not lap["crashed"] for lap in laps)
    summary = {
        "finished": all(lap["finished"] for lap in laps),
        "crashed": any(lap["crashed"] for lap in laps),
        "lap_time_s": float(np.mean([lap["lap_time_s"] for lap in laps])) if all_clean else math.nan,
        "ratio_to_qss": float(np.mean([lap["ratio_to_qss"] for lap in laps])) if all_clean else math.nan,
        "return": float(np.mean([lap["return"] for lap in laps])),
        "overspeed_steps": int(sum(lap["overspeed_steps"] for lap in laps)),
        "max_overspeed_m_s": float(max(lap["max_overspeed_m_s"] for lap in laps)),
        "finish_rate": float(np.mean([lap["finished"] and not lap["crashed"] for lap in laps])),
        "laps": laps,
    }
    return {"lap": summary, "trace": None}


def _checkpoints(run_dir: Path) -> list[tuple[int, Path]]:
    found = []
    for p in (run_dir / "checkpoints").glob("ppo_*_steps.zip"):
        m = re.match(r"ppo_(\d+)_steps\.zip$", p.name)
        if m:
            found.append((int(m.group(1)), p))
    return sorted(found)


EVAL_FIELDS = ["steps", "wall_s", "finished", "crashed", "lap_time_s", "ratio_to_qss", "return",
               "overspeed_steps", "max_overspeed_m_s"]


def read_eval_history(path: Path) -> list[dict[str, Any]]:
    """The rows of a run's ``eval.csv`` (``EVAL_FIELDS``, typed); none if the file is missing."""
    return _read_eval_history(path)


def checkpoint_steps(run_dir: str | Path) -> list[int]:
    """The step counts of the run's saved checkpoints (``checkpoints/ppo_*_steps.zip``), ascending."""
    return [steps for steps, _ in _checkpoints(Path(run_dir))]


def _read_eval_history(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    out = []
    for row_number, r in enumerate(rows, start=2):
        try:
            out.append({k: (float(r[k]) if k not in ("finished", "crashed") else r[k] == "True")
                        for k in EVAL_FIELDS})
        except (KeyError, TypeError, ValueError):
            raise InputError(f"{path}, row {row_number}: not an evaluation row "
                             f"(columns {', '.join(EVAL_FIELDS)})") from None
    return out


def train(config: AgentConfig, run_dir: str | Path, resume: bool = False, total_steps: int | None = None,
          progress_bar: bool = True, verbose: int = 0, command: str | None = None,
          on_evaluation: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Train PPO per ``config`` into ``run_dir``; returns the run record (also record.json).

    ``on_evaluation(row)``, if given, is called with every new evaluation row (the ``eval.csv``
    fields) right after it is written: a sweep reports it to Ray Tune from there.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
    from stable_baselines3.common.vec_env import VecMonitor

    from fs_lap_env.envs.sb3 import FSLapSB3VecEnv

    if total_steps is not None and not (_integer(total_steps) and total_steps >= 1):
        raise InputError(f"total steps: must be an integer ≥ 1, got {total_steps!r}")
    torch.set_num_threads(1)
    run_dir = Path(run_dir)
    (run_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
    target = int(config.n_timesteps if total_steps is None else total_steps)
    vec_class: Any = FSLapSB3VecEnv
    if is_endurance(config.env_id):
        from fs_lap_env.envs.endurance import FSEnduranceSB3VecEnv

        vec_class = FSEnduranceSB3VecEnv
    vec = VecMonitor(vec_class(num_envs=config.n_envs, seed=config.seed, **config.env_kwargs))
    eval_path = run_dir / "eval.csv"
    history = _read_eval_history(eval_path) if resume else []
    prior_wall = 0.0
    if resume:
        ckpts = _checkpoints(run_dir)
        if not ckpts:
            raise InputError(f"{run_dir}: no checkpoint to resume from (checkpoints/ppo_*_steps.zip)")
        _, ckpt = ckpts[-1]
        try:
            model = PPO.load(ckpt, env=vec, device="cpu", tensorboard_log=str(run_dir / "tb"))
        except Exception as exc:  # noqa: BLE001 - a corrupt or foreign checkpoint: one line
            raise InputError(f"{ckpt}: cannot resume from this checkpoint "
                             f"({type(exc).__name__}: {exc})") from None
        history = [h for h in history if h["steps"] <= model.num_timesteps]
        rec_path = run_dir / "record.json"
        if rec_path.exists():
            prior_wall = float(json.loads(rec_path.read_text()).get("wall_time_s", 0.0))
        elif history:
            prior_wall = history[-1]["wall_s"]
    else:
        if eval_path.exists():
            eval_path.unlink()
        try:
            model = PPO(config.policy, vec, seed=config.seed, device="cpu", verbose=verbose,
                        tensorboard_log=str(run_dir / "tb"), **ppo_arguments(config.ppo_kwargs))
        except (TypeError, ValueError, AssertionError, KeyError) as exc:  # what validation cannot see
            raise InputError(f"{config.path}: PPO refused the settings "
                             f"({type(exc).__name__}: {exc})") from None
        if config.init_log_std is not None and not config.init_model:
            raise InputError(f"{config.path}: init_log_std needs init_model (or --init-model); a new "
                             "policy takes policy_kwargs.log_std_init")
        if config.init_model:
            try:  # fine-tuning: the policy's weights from another run, this config's PPO settings
                model.set_parameters(config.init_model, exact_match=True, device="cpu")
            except Exception as exc:  # noqa: BLE001 - a foreign model: one line
                raise InputError(f"{config.init_model}: cannot start from this model "
                                 f"({type(exc).__name__}: {exc})") from None
            if config.init_log_std is not None:  # a quieter (or louder) start than the loaded policy's
                with torch.no_grad():
                    model.policy.log_std.fill_(config.init_log_std)
    best_return = max((h["return"] for h in history if h["finished"] and not h["crashed"]), default=-math.inf)
    t_start = time.perf_counter()

    class EvalLap(BaseCallback):
        """Deterministic evaluation lap every eval_freq steps; keeps the best clean one."""

        def __init__(self):
            super().__init__()
            last = history[-1]["steps"] if history else 0
            self.next_eval = (int(last) // config.eval_freq + 1) * config.eval_freq

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_eval:
                self.next_eval += config.eval_freq
                self.evaluate()
            return True

        def evaluate(self) -> None:
            nonlocal best_return
            res = evaluate_policy_lap(self.model, config.eval_env_kwargs, config.env_id)["lap"]
            row = {"steps": self.num_timesteps, "wall_s": prior_wall + time.perf_counter() - t_start,
                   "finished": res["finished"], "crashed": res["crashed"],
                   "lap_time_s": res["lap_time_s"], "ratio_to_qss": res["ratio_to_qss"],
                   "return": res["return"], "overspeed_steps": res["overspeed_steps"],
                   "max_overspeed_m_s": res["max_overspeed_m_s"]}
            history.append(row)
            new = not eval_path.exists()
            with eval_path.open("a", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=EVAL_FIELDS)
                if new:
                    w.writeheader()
                w.writerow(row)
            if on_evaluation is not None:
                on_evaluation(dict(row))
            for k in ("lap_time_s", "ratio_to_qss", "return", "overspeed_steps"):
                if isinstance(row[k], (int, float)) and math.isfinite(row[k]):
                    self.logger.record(f"eval/{k}", row[k])
            self.logger.record("eval/finished", float(row["finished"]))
            if row["finished"] and not row["crashed"] and row["return"] > best_return:
                best_return = row["return"]
                self.model.save(run_dir / "best_model.zip")

    ckpt_every = max(1, config.checkpoint_freq // config.n_envs)
    callbacks = CallbackList([CheckpointCallback(ckpt_every, str(run_dir / "checkpoints"), name_prefix="ppo"),
                              EvalLap()])
    remaining = target - model.num_timesteps
    interrupted = False
    if remaining > 0:
        try:
            model.learn(total_timesteps=remaining, callback=callbacks, progress_bar=progress_bar,
                        reset_num_timesteps=not resume, tb_log_name="PPO")
        except KeyboardInterrupt:
            interrupted = True
        # Nothing lost: a checkpoint at the exact step count, interrupted or not.
        model.save(run_dir / "checkpoints" / f"ppo_{model.num_timesteps}_steps.zip")
    if not interrupted and (not history or history[-1]["steps"] < model.num_timesteps):
        callbacks.callbacks[1].init_callback(model)
        callbacks.callbacks[1].evaluate()
    model.save(run_dir / "final_model.zip")
    wall = prior_wall + time.perf_counter() - t_start
    best = [h for h in history if h["finished"] and not h["crashed"]]
    record = {
        "config": str(config.path),
        "env_id": config.env_id,
        "env_kwargs": config.env_kwargs,
        "eval_env_kwargs": config.eval_env_kwargs,
        "seed": config.seed,
        "init_model": config.init_model,
        "steps": int(model.num_timesteps),
        "wall_time_s": wall,
        "interrupted": interrupted,
        "machine": f"{platform.machine()} {platform.processor() or ''} {_cpu_count()} cores".strip(),
        "python": sys.version.split()[0],
        "command": command or "",
        "best_eval": max(best, key=lambda h: h["return"]) if best else None,
        "evaluations": len(history),
    }
    (run_dir / "record.json").write_text(json.dumps(finite_json(record), indent=2))
    vec.close()
    return record


def _cpu_count() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def plot_run_learning_curve(run_dir: str | Path, out: str | Path, title: str = "") -> Path:
    """PNG of the evaluation lap time against steps, with the QSS lap as a line."""
    from fs_lap_env.report.render import plot_learning_curve

    run_dir = Path(run_dir)
    hist = _read_eval_history(run_dir / "eval.csv")
    if not hist:
        raise InputError(f"{run_dir}: no evaluations in eval.csv")
    rec = json.loads((run_dir / "record.json").read_text()) if (run_dir / "record.json").exists() else {}
    from fs_lap_env.sim.engine import LapConfig, LapEngine

    if is_endurance(rec.get("env_id", ENV_ID)):  # the reference line: the energy-optimal run
        from fs_lap_env.sim.endurance import EnduranceConfig, EnduranceEngine

        engine = EnduranceEngine(EnduranceConfig(**(rec.get("eval_env_kwargs") or {})))
        qss_lap = engine.energy_optimal().time_s
    else:
        qss_lap = LapEngine(LapConfig(**(rec.get("eval_env_kwargs") or {}))).qss.lap_time_s
    steps = np.array([h["steps"] for h in hist])
    lap = np.array([h["lap_time_s"] for h in hist], dtype=float)
    clean = np.array([h["finished"] and not h["crashed"] for h in hist])
    names = ("endurance", "energy-optimal run", "optimum") if is_endurance(rec.get("env_id", ENV_ID)) \
        else ("lap", "QSS optimum", "QSS")
    return plot_learning_curve(steps, lap, qss_lap, out, title=title, clean=clean, names=names)


def shell_command(argv: list[str]) -> str:
    return " ".join(shlex.quote(a) for a in argv)
