"""Endurance agents: the deterministic evaluation run, the record of a shipped strategy agent, and the
reference strategies (flat out, energy-optimal) on the same env, for ``fs-lap train``/``ship`` and
``fs-lap endurance``."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from fs_lap_env.envs.endurance import FSEnduranceEnv
from fs_lap_env.errors import InputError
from fs_lap_env.rl.config import ENDURANCE_ENV_ID, is_endurance, validate_env_kwargs


def run_endurance(env: FSEnduranceEnv, policy: Any) -> dict[str, Any]:
    """Drive one run; ``policy(obs) -> action``. Returns the final ``info['run']`` plus the return,
    the trace and the strategy actions taken."""
    obs, _ = env.reset(seed=0)
    total = 0.0
    actions = []
    while True:
        action = np.asarray(policy(obs), dtype=np.float32).reshape(env.action_space.shape)
        actions.append(action)
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        if terminated or truncated:
            break
    run = dict(info["run"])
    run["return"] = total
    run["truncated"] = bool(truncated)
    return {"run": run, "trace": env.trace(), "actions": np.asarray(actions)}


def model_policy(model: Any):
    """A deterministic SB3 policy as ``policy(obs) -> action``."""
    return lambda obs: model.predict(obs, deterministic=True)[0]


def replay_policy(actions: np.ndarray):
    """A fixed action sequence as a policy (the energy-optimal lift points, a search's candidate)."""
    state = {"k": 0}

    def policy(_obs):
        k = min(state["k"], len(actions) - 1)
        state["k"] += 1
        return actions[k]

    return policy


def evaluate_endurance_policy(model: Any, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """One deterministic endurance run, summarised with the keys of the FSLap evaluation lap
    (``lap_time_s`` is the endurance time, ``ratio_to_qss`` its ratio to the energy-optimal run at
    the same budget, ``crashed`` a DNF) plus the run itself."""
    env = FSEnduranceEnv(**env_kwargs)
    res = run_endurance(env, model_policy(model))
    run = res["run"]
    ref = env.engine.energy_optimal()
    lap = {
        "finished": run["finished"], "crashed": run["dnf_reason"] is not None,
        "lap_time_s": run["time_s"] if run["finished"] else math.nan,
        "qss_lap_time_s": ref.time_s,
        "ratio_to_qss": run["time_s"] / ref.time_s if run["finished"] else math.nan,
        "return": run["return"], "overspeed_steps": 0, "max_overspeed_m_s": 0.0,
    }
    return {"lap": lap, "run": run, "trace": res["trace"]}


def endurance_record(env: FSEnduranceEnv, model: Any) -> dict[str, Any]:
    """The shipped record's evaluation: the agent's run against the flat-out and energy-optimal runs
    at the same budget, with the points and the points-optimal score."""
    res = run_endurance(env, model_policy(model))
    run = res["run"]
    e = env.engine
    agent = e.result("agent", run["finished"], run["time_s"], run["traction_energy_kj"], run["distance_m"],
                     dnf_reason=run["dnf_reason"], at_front=True)
    ref = e.energy_optimal()
    ref_at_own = e.energy_optimal(min(run["traction_energy_kj"], e.budget_kj)) if run["finished"] else None
    best = e.points_optimal()
    return {
        "budget_kj": e.budget_kj, "budget_fraction": e.budget_kj / e.flat_energy_kj,
        "laps": e.laps, "stint_laps": list(e.stint_laps),
        "agent": agent.to_dict(), "energy_optimal": ref.to_dict(), "flat_out": e.flat_out().to_dict(),
        "time_gap_to_energy_optimal": (agent.time_s / ref.time_s - 1.0) if agent.finished else None,
        "time_gap_to_energy_optimal_at_own_energy": (agent.time_s / ref_at_own.time_s - 1.0)
        if ref_at_own is not None else None,
        "points_gap_to_energy_optimal": (agent.total_points - ref.total_points),
        "points_optimal": {"traction_energy_kj": best.lap_energy_kj, "time_s": best.lap_time_s,
                           "total_points": best.total_points, "endurance_points": best.endurance_points,
                           "efficiency_points": best.efficiency_points},
        "points_gap_to_points_optimal": agent.total_points - best.total_points,
        "return": run["return"],
    }


def ship_endurance_agent(run_dir: Path, dest: Path, config_path: Path) -> dict[str, Any]:
    """Copy an endurance run's best model into ``dest`` with its re-evaluated record."""
    if not run_dir.is_dir():
        raise InputError(f"{run_dir}: no such run folder")
    src = run_dir / "best_model.zip"
    if not src.exists():
        raise InputError(f"{run_dir}: no best_model.zip (no finished evaluation run) to ship")
    record = read_record_file(run_dir / "record.json")
    from stable_baselines3 import PPO

    try:
        model = PPO.load(src, device="cpu")
    except Exception as exc:  # noqa: BLE001 - a corrupt model: one line
        raise InputError(f"{src}: cannot load the model ({type(exc).__name__}: {exc})") from None
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copy(src, dest / "model.zip")
    for name in ("eval.csv", "learning_curve.png"):
        if (run_dir / name).exists():
            shutil.copy(run_dir / name, dest / name)
    record["config"] = str(config_path)
    env = FSEnduranceEnv(**(record.get("eval_env_kwargs") or {}))
    record["evaluation"] = endurance_record(env, model)
    (dest / "record.json").write_text(json.dumps(_finite(record), indent=2))
    return record


def load_endurance_agent(agent_dir: str | Path) -> tuple[Any, dict[str, Any]]:
    """A shipped endurance agent: (model, record); one-line ``InputError`` when it is not one."""
    d = Path(agent_dir)
    if not (d / "model.zip").is_file() or not (d / "record.json").is_file():
        raise InputError(f"{d}: not an agent folder (needs model.zip and record.json)")
    record = read_record_file(d / "record.json")
    if not is_endurance(str(record.get("env_id", ""))):
        raise InputError(f"{d}: the agent was trained on {record.get('env_id')!r}, not FSEndurance-v0")
    from stable_baselines3 import PPO

    try:
        model = PPO.load(d / "model.zip", device="cpu")
    except Exception as exc:  # noqa: BLE001
        raise InputError(f"{d / 'model.zip'}: cannot load the model ({type(exc).__name__}: {exc})") from None
    return model, record


def read_record_file(path: Path) -> dict[str, Any]:
    """An endurance agent's ``record.json``, checked: JSON with valid ``eval_env_kwargs``."""
    if not path.is_file():
        raise InputError(f"{path}: no record.json (the run did not finish)")
    try:
        record = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise InputError(f"{path}: not a valid JSON record") from None
    if not isinstance(record, dict) or "eval_env_kwargs" not in record:
        raise InputError(f"{path}: incomplete agent record: no 'eval_env_kwargs'")
    env_id = str(record.get("env_id", ENDURANCE_ENV_ID))
    record["eval_env_kwargs"] = validate_env_kwargs(record["eval_env_kwargs"], f"{path}: eval_env_kwargs",
                                                    env_id)
    return record


def _finite(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x
