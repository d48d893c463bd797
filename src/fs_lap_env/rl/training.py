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
import dataclasses
import json
import math
import platform
import re
import shlex
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from fs_lap_env.errors import InputError, format_pydantic_error
from fs_lap_env.report.analysis import finite_json

ENV_ID = "FSLap-v0"
ENDURANCE_ENV_ID = "FSEndurance-v0"
#: Env ids a config's section may be named: the continuous FSLap env, or the endurance
#: (``FSEndurance-v0``, its strategy or pedal control; ``fs_lap_env.rl.endurance``).
ENV_IDS = (ENV_ID, f"fs_lap_env:{ENV_ID}", ENDURANCE_ENV_ID, f"fs_lap_env:{ENDURANCE_ENV_ID}")


def is_endurance(env_id: str) -> bool:
    """True for the endurance env's id (with or without the ``fs_lap_env:`` prefix)."""
    return env_id.removeprefix("fs_lap_env:") == ENDURANCE_ENV_ID
#: The only SB3 policy that fits the env's flat observation vector.
POLICIES = ("MlpPolicy",)


def _number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _integer(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _learning_rate(x: Any) -> float | None:
    """The initial rate of a ``learning_rate`` setting (a number, or RL Zoo's ``lin_RATE``: linear
    from RATE to 0 over the run); None when it is neither or out of (0, 1]."""
    if isinstance(x, str) and x.startswith("lin_"):
        try:
            x = float(x[4:])
        except ValueError:
            return None
    return float(x) if _number(x) and 0 < x <= 1 else None


def ppo_arguments(ppo_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The config's PPO keywords as SB3 takes them: ``lin_RATE`` becomes SB3's ``LinearSchedule``
    (RATE at the start, 0 at the end of ``learn``'s total steps: progress_remaining × RATE)."""
    from stable_baselines3.common.utils import LinearSchedule

    args = dict(ppo_kwargs)
    rate = args.get("learning_rate")
    if isinstance(rate, str):
        args["learning_rate"] = LinearSchedule(_learning_rate(rate), 0.0, 1.0)
    return args


# PPO keyword → (test, allowed values in words). Every key is a parameter of SB3's PPO.__init__
# (tested); the ones fs-lap sets itself (env, seed, device, verbose, tensorboard_log) are not here.
PPO_SETTINGS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "learning_rate": (lambda x: _learning_rate(x) is not None,
                      "a number 0 < rate ≤ 1, or lin_RATE (RL Zoo: linear from RATE to 0 over the run)"),
    "n_steps": (lambda x: _integer(x) and 1 <= x <= 10**6, "an integer 1…1e6 (steps per env per update)"),
    "batch_size": (lambda x: _integer(x) and 2 <= x <= 10**7, "an integer ≥ 2"),
    "n_epochs": (lambda x: _integer(x) and 1 <= x <= 1000, "an integer 1…1000"),
    "gamma": (lambda x: _number(x) and 0 < x <= 1, "a number, 0 < γ ≤ 1"),
    "gae_lambda": (lambda x: _number(x) and 0 <= x <= 1, "a number, 0 ≤ λ ≤ 1"),
    "clip_range": (lambda x: _number(x) and 0 < x <= 10, "a number, 0 < clip ≤ 10"),
    "clip_range_vf": (lambda x: x is None or (_number(x) and 0 < x <= 1e6), "null or a number > 0"),
    "normalize_advantage": (lambda x: isinstance(x, bool), "true or false"),
    "ent_coef": (lambda x: _number(x) and 0 <= x <= 10, "a number, 0 ≤ coefficient ≤ 10"),
    "vf_coef": (lambda x: _number(x) and 0 <= x <= 100, "a number, 0 ≤ coefficient ≤ 100"),
    "max_grad_norm": (lambda x: _number(x) and 0 < x <= 1e6, "a number > 0"),
    "use_sde": (lambda x: isinstance(x, bool), "true or false"),
    "sde_sample_freq": (lambda x: _integer(x) and x >= -1, "an integer ≥ −1 (−1: only at rollout start)"),
    "target_kl": (lambda x: x is None or (_number(x) and 0 < x <= 1e3), "null or a number > 0"),
    "stats_window_size": (lambda x: _integer(x) and 1 <= x <= 10**6, "an integer ≥ 1"),
    "policy_kwargs": (lambda x: isinstance(x, (str, dict)) or x is None,
                      "an RL Zoo string such as \"dict(net_arch=[64, 64])\", or a mapping"),
}
PPO_KEYS = set(PPO_SETTINGS)
ZOO_KEYS = {"n_envs", "n_timesteps", "policy"}
OUR_KEYS = ("env_kwargs", "eval_kwargs", "seed", "eval_freq", "checkpoint_freq", "init_model", "init_log_std")


def _type_hint(value: Any) -> str:
    """Why a value has the wrong type, with the usual YAML cause."""
    if isinstance(value, str):
        try:
            float(value)
        except ValueError:
            return f"got {value!r}"
        if re.fullmatch(r"[+-]?\d+[eE][+-]?\d+", value.strip()):
            return (f"got the text {value!r} (YAML reads a number with an exponent and no dot as text: "
                    f"write !!float {value})")
        return f"got the text {value!r} (a number in quotes: drop the quotes)"
    if isinstance(value, bool):
        return f"got {str(value).lower()} (a boolean)"
    return f"got {value!r}"


def _check(where: str, key: str, value: Any, ok: bool, allowed: str) -> None:
    if not ok:
        raise InputError(f"{where}: field '{key}': must be {allowed}, {_type_hint(value)}")


def _config_class_of(env_id: str) -> type:
    """The config class of ``env_id``: the endurance's ``EnduranceConfig`` or FSLap's."""
    if is_endurance(env_id):
        from fs_lap_env.sim.endurance import EnduranceConfig

        return EnduranceConfig
    return _env_config_class()


def _env_config_class() -> type:
    """The env's own config class: its fields are the env settings (one contract with the env)."""
    try:
        from fs_lap_env.sim.engine import LapConfig  # the engine package
    except ImportError:
        from fs_lap_env.envs.lap import LapConfig
    return LapConfig


def env_setting_names(env_id: str = ENV_ID) -> list[str]:
    """Names of the env settings (the fields of the env's config class)."""
    cls = _config_class_of(env_id)
    if hasattr(cls, "model_fields"):  # pydantic model
        return list(cls.model_fields)
    return [f.name for f in dataclasses.fields(cls)]


def _check_dataclass_types(cls: type, kwargs: dict[str, Any], where: str) -> None:
    """Strict types for a dataclass config, judged by each field's default.

    A pydantic config model checks its own types; this serves the dataclass until it is one.
    """
    defaults = {f.name: f.default for f in dataclasses.fields(cls)}
    for key, value in kwargs.items():
        default = defaults.get(key, dataclasses.MISSING)
        if isinstance(default, bool):
            _check(where, key, value, isinstance(value, bool), "true or false")
        elif isinstance(default, int):
            _check(where, key, value, _integer(value), "an integer")
        elif isinstance(default, float):
            _check(where, key, value, _number(value) and math.isfinite(value), "a finite number")
        elif isinstance(default, tuple) and all(_number(d) for d in default):
            _check(where, key, value, isinstance(value, (list, tuple)) and all(_number(v) for v in value),
                   "a list of numbers")
        elif key in ("start", "overspeed", "progress_reward") or isinstance(default, str):
            _check(where, key, value, value is None or isinstance(value, str), "a name")


def validate_env_kwargs(kwargs: Any, where: str, env_id: str = ENV_ID) -> dict[str, Any]:
    """Check env settings with the env's own config class; one-line ``InputError`` if bad.

    Unknown keys are named with the allowed ones; types are strict (no booleans as numbers, no
    numbers written as text); the ranges are the config class's own.
    """
    if kwargs is None:
        return {}
    if not isinstance(kwargs, dict):
        raise InputError(f"{where}: expected a mapping of env settings, {_type_hint(kwargs)}")
    cls = _config_class_of(env_id)
    allowed = env_setting_names(env_id)
    unknown = [str(k) for k in kwargs if k not in allowed]
    if unknown:
        raise InputError(f"{where}: unknown env setting{'s' if len(unknown) > 1 else ''} "
                         f"{', '.join(repr(k) for k in unknown)} (allowed: {', '.join(allowed)})")
    if dataclasses.is_dataclass(cls):
        _check_dataclass_types(cls, kwargs, where)
    try:
        config = cls(**kwargs)
        validated = getattr(config, "validated", None)
        if callable(validated):
            validated()
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - pydantic ValidationError, TypeError, ValueError: one line
        if hasattr(exc, "errors"):
            raise InputError(format_pydantic_error(exc, where)) from None
        raise InputError(f"{where}: {type(exc).__name__}: {exc}") from None
    return dict(kwargs)


@dataclass
class AgentConfig:
    """A parsed agent config file."""

    path: Path
    env_id: str
    n_envs: int
    n_timesteps: int
    policy: str
    ppo_kwargs: dict[str, Any]
    env_kwargs: dict[str, Any]
    eval_kwargs: dict[str, Any]
    seed: int = 0
    eval_freq: int = 50_000
    checkpoint_freq: int = 100_000
    raw: dict[str, Any] = field(default_factory=dict)
    init_model: str | None = None
    init_log_std: float | None = None  # after init_model's weights: the policy's log σ set to this

    @property
    def eval_env_kwargs(self) -> dict[str, Any]:
        if is_endurance(self.env_id):  # the endurance always starts from rest on the line
            return {**self.env_kwargs, **self.eval_kwargs}
        kw = {**self.env_kwargs, "random_start": False}
        kw.update(self.eval_kwargs)
        return kw


def policy_setting_names() -> list[str]:
    """Keywords SB3's MlpPolicy (ActorCriticPolicy) takes in ``policy_kwargs``."""
    import inspect

    from stable_baselines3.common.policies import ActorCriticPolicy

    params = inspect.signature(ActorCriticPolicy.__init__).parameters
    return [n for n in params if n not in ("self", "observation_space", "action_space", "lr_schedule")]


def _check_net_arch(value: Any, where: str) -> None:
    def layers(x: Any) -> bool:
        return isinstance(x, (list, tuple)) and all(_integer(n) and 1 <= n <= 65536 for n in x)

    ok = layers(value) or (isinstance(value, dict) and set(value) <= {"pi", "vf"} and value
                           and all(layers(v) for v in value.values()))
    if not ok:
        raise InputError(f"{where}: field 'policy_kwargs': net_arch must be a list of layer widths "
                         f"or dict(pi=[...], vf=[...]), got {value!r}")


def parse_policy_kwargs(text: str | dict | None, where: str) -> dict[str, Any]:
    """RL Zoo writes policy_kwargs as a Python expression string, e.g. "dict(net_arch=[64, 64])"."""
    if text is None:
        return {}
    if isinstance(text, dict):
        value = dict(text)
    else:
        from torch import nn

        try:
            value = eval(text, {"__builtins__": {}}, {"dict": dict, "nn": nn, "list": list})
        except Exception as exc:  # noqa: BLE001 - any parse error becomes one line
            raise InputError(f"{where}: field 'policy_kwargs': cannot parse {text!r} ({exc})") from None
        if not isinstance(value, dict):
            raise InputError(f"{where}: field 'policy_kwargs': expected dict(...), got {text!r}")
    allowed = policy_setting_names()
    unknown = [str(k) for k in value if k not in allowed]
    if unknown:
        raise InputError(f"{where}: field 'policy_kwargs': unknown key(s) {', '.join(map(repr, unknown))} "
                         f"(allowed: {', '.join(allowed)})")
    if "net_arch" in value:
        _check_net_arch(value["net_arch"], where)
    if "log_std_init" in value:
        x = value["log_std_init"]
        _check(where, "policy_kwargs.log_std_init", x, _number(x) and -20 <= x <= 2, "a number −20…2")
    for key in ("ortho_init", "use_sde", "squash_output", "share_features_extractor", "normalize_images",
                "full_std", "use_expln"):
        if key in value:
            _check(where, f"policy_kwargs.{key}", value[key], isinstance(value[key], bool), "true or false")
    return value


def load_agent_config(path: str | Path, overrides: dict[str, Any] | None = None) -> AgentConfig:
    """Read and validate an agent config; ``overrides`` replace env_kwargs entries.

    Everything is checked here, before any env or model is built: the section names, every PPO
    and RL Zoo key (known, typed, in range), the policy, and the env settings of both the training
    and the evaluation env (with the env's own config class).
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: agent config not found")
    if not path.is_file():
        raise InputError(f"{path}: not a file")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise InputError(f"{path}: not valid YAML{where}") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text file") from None
    if not isinstance(raw, dict):
        raise InputError(f"{path}: expected a mapping with the env id as key")
    env_ids = [k for k in raw if k != "fs_lap_env"]
    if len(env_ids) != 1:
        raise InputError(f"{path}: expected exactly one env-id section (e.g. {ENV_ID}), got {env_ids}")
    env_id = env_ids[0]
    if env_id not in ENV_IDS:
        raise InputError(f"{path}: section {env_id!r}: fs-lap train trains {ENV_ID} "
                         f"(allowed: {', '.join(ENV_IDS)})")
    section = raw[env_id]
    if section is not None and not isinstance(section, dict):
        raise InputError(f"{path}: section {env_id}: expected a mapping of PPO settings, "
                         f"{_type_hint(section)}")
    hp = dict(section or {})
    where = f"{path}: section {env_id}"
    unknown = [str(k) for k in hp if k not in PPO_KEYS | ZOO_KEYS]
    if unknown:
        raise InputError(f"{where}: unknown key(s) {', '.join(map(repr, unknown))} "
                         f"(allowed: {', '.join(sorted(ZOO_KEYS) + list(PPO_SETTINGS))})")
    ours = raw.get("fs_lap_env")
    if ours is not None and not isinstance(ours, dict):
        raise InputError(f"{path}: section fs_lap_env: expected a mapping, got {_type_hint(ours)}")
    ours = dict(ours or {})
    unknown = [str(k) for k in ours if k not in OUR_KEYS]
    if unknown:
        raise InputError(f"{path}: section fs_lap_env: unknown key(s) {', '.join(map(repr, unknown))} "
                         f"(allowed: {', '.join(OUR_KEYS)})")

    n_envs = hp.pop("n_envs", 16)
    _check(where, "n_envs", n_envs, _integer(n_envs) and 1 <= n_envs <= 65536, "an integer 1…65536")
    n_timesteps = hp.pop("n_timesteps", 1_000_000)
    _check(where, "n_timesteps", n_timesteps,
           _number(n_timesteps) and math.isfinite(n_timesteps) and n_timesteps == int(n_timesteps)
           and 1 <= n_timesteps <= 1e12, "a whole number 1…1e12 (e.g. !!float 2e6)")
    policy = hp.pop("policy", "MlpPolicy")
    _check(where, "policy", policy, policy in POLICIES,
           f"one of {', '.join(POLICIES)} (the observation is a flat vector)")
    for key, value in hp.items():
        test, allowed = PPO_SETTINGS[key]
        _check(where, key, value, test(value), allowed)
    hp["policy_kwargs"] = parse_policy_kwargs(hp.get("policy_kwargs"), where)
    n_steps = hp.get("n_steps", 2048)
    batch = hp.get("batch_size", 64)
    if n_steps * n_envs < 2:
        raise InputError(f"{where}: n_steps × n_envs = {n_steps * n_envs}: must be ≥ 2 (one rollout)")
    if batch > n_steps * n_envs:
        raise InputError(f"{where}: field 'batch_size': {batch} is larger than the rollout "
                         f"n_steps × n_envs = {n_steps * n_envs}")

    ours_where = f"{path}: section fs_lap_env"
    seed = ours.get("seed", 0)
    _check(ours_where, "seed", seed, _integer(seed) and 0 <= seed < 2**32, "an integer 0…2³²−1")
    eval_freq = ours.get("eval_freq", 50_000)
    _check(ours_where, "eval_freq", eval_freq, _integer(eval_freq) and eval_freq >= 1,
           "an integer ≥ 1 (env steps)")
    checkpoint_freq = ours.get("checkpoint_freq", 100_000)
    _check(ours_where, "checkpoint_freq", checkpoint_freq, _integer(checkpoint_freq) and checkpoint_freq >= 1,
           "an integer ≥ 1 (env steps)")
    init_model = ours.get("init_model")
    if init_model is not None:
        _check(ours_where, "init_model", init_model,
               isinstance(init_model, str) and init_model.endswith(".zip"),
               "the path of a saved model .zip (relative to the working folder)")
        if not Path(init_model).is_file():
            raise InputError(f"{ours_where}: field 'init_model': {init_model}: no such model file")
    init_log_std = ours.get("init_log_std")
    if init_log_std is not None:
        _check(ours_where, "init_log_std", init_log_std, _number(init_log_std) and -20 <= init_log_std <= 2,
               "a number −20…2 (the policy's log σ after init_model's weights are loaded)")
    env_kwargs = validate_env_kwargs(ours.get("env_kwargs"), f"{ours_where}: env_kwargs", env_id)
    env_kwargs.update(overrides or {})
    eval_kwargs = ours.get("eval_kwargs")
    if eval_kwargs is not None and not isinstance(eval_kwargs, dict):
        raise InputError(f"{ours_where}: eval_kwargs: expected a mapping, got {_type_hint(eval_kwargs)}")
    config = AgentConfig(
        path=path, env_id=env_id, n_envs=n_envs, n_timesteps=int(n_timesteps), policy=policy,
        ppo_kwargs=hp, env_kwargs=env_kwargs, eval_kwargs=dict(eval_kwargs or {}),
        seed=seed, eval_freq=eval_freq, checkpoint_freq=checkpoint_freq, raw=raw, init_model=init_model,
        init_log_std=None if init_log_std is None else float(init_log_std),
    )
    # The evaluation env is the training env with eval_kwargs applied: the same contract.
    validate_env_kwargs(config.eval_env_kwargs, f"{ours_where}: eval_kwargs", env_id)
    return config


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
