"""Agent configs: the env ids, the check of env settings and of a training config file.

An agent config is a YAML file in RL Zoo's hyperparameter format (``fs_lap_env.rl.training``
describes it). Everything in it is checked here (``load_agent_config``), before any env or model
is built: the section names, every PPO and RL Zoo key (known, typed, in range), the policy, and
the env settings of both the training and the evaluation env, with the env's own config class
(``sim.engine.LapConfig``, ``sim.endurance.EnduranceConfig``). Training, evaluation and the
endurance agents (``rl.training``, ``rl.endurance``) build on this module.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from fs_lap_env.errors import InputError, format_pydantic_error
from fs_lap_env.sim.endurance import EnduranceConfig, endurance_inputs
from fs_lap_env.sim.engine import LapConfig, lap_inputs
from fs_lap_env.sim.settings import StrictSettings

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


def _config_class_of(env_id: str) -> type[StrictSettings]:
    """The config class of ``env_id``: the endurance's ``EnduranceConfig`` or FSLap's ``LapConfig``."""
    return EnduranceConfig if is_endurance(env_id) else LapConfig


def env_setting_names(env_id: str = ENV_ID) -> list[str]:
    """Names of the env settings (the fields of the env's config class)."""
    return list(_config_class_of(env_id).model_fields)


def _check_inputs(config: StrictSettings) -> None:
    """Load what the settings name (tracks, vehicle: no solve) and check the rules that need them,
    as the env's engine does first (``sim.engine.lap_inputs``, ``sim.endurance.endurance_inputs``)."""
    if isinstance(config, LapConfig):
        lap_inputs(config)
    elif isinstance(config, EnduranceConfig):
        endurance_inputs(config)


def validate_env_kwargs(kwargs: Any, where: str, env_id: str = ENV_ID) -> dict[str, Any]:
    """Check env settings with the env's own config class; one-line ``InputError`` if bad.

    Unknown keys are named with the allowed ones; types are strict (no booleans as numbers, no
    numbers written as text); the ranges are the config class's own; the tracks and the vehicle
    named are loaded and the rules that need them checked (nothing is solved).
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
    try:
        _check_inputs(cls(**kwargs))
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
