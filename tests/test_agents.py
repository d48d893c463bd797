"""Training, shipping, evaluation and comparison: smoke runs and the shipped-policy records."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from fs_lap_env.cli.agents import drive
from fs_lap_env.cli.main import main as cli_main
from fs_lap_env.envs.lap import FSLapEnv
from fs_lap_env.errors import InputError
from fs_lap_env.report.analysis import braking_phases, compare_lap
from fs_lap_env.rl.agents import ConstantSpeedAgent, QSSReferenceAgent, RandomAgent, run_episode
from fs_lap_env.rl.training import load_agent_config, train

ROOT = Path(__file__).resolve().parents[1]
# One-track FSLap specialists: a generalist's evaluation env is a track distribution
# (tests/test_benchmark.py); the endurance agents have their own record check
# (tests/test_endurance_agent.py).
SHIPPED = sorted(p.parent for p in (ROOT / "agents").glob("*/record.json")
                 if json.loads(p.read_text()).get("env_id", "FSLap-v0") != "FSEndurance-v0"
                 and json.loads(p.read_text())["eval_env_kwargs"].get("track") != "generated")
# Targets from the issue: lap ≤ 1.01 × QSS for the paper's car, ≤ 1.02 for the consistent one.
TARGET_RATIO = {"ojaswat2020": 1.01, "ojaswat2020_consistent": 1.02}


def tiny_config(tmp_path: Path, **env) -> Path:
    cfg = {
        "FSLap-v0": {"n_envs": 4, "n_timesteps": 2048, "policy": "MlpPolicy", "n_steps": 64,
                     "batch_size": 128, "n_epochs": 1,
                     "policy_kwargs": "dict(net_arch=dict(pi=[16], vf=[16]))"},
        "fs_lap_env": {"env_kwargs": {"track": "skidpad", "vehicle": "ojaswat2020", **env},
                       "seed": 3, "eval_freq": 1024, "checkpoint_freq": 1024},
    }
    path = tmp_path / "tiny.yml"
    path.write_text(yaml.safe_dump(cfg))
    return path


@pytest.mark.slow
def test_train_save_load_evaluate_and_resume(tmp_path):
    cfg = load_agent_config(tiny_config(tmp_path, random_start=True))
    run = tmp_path / "run"
    rec = train(cfg, run, total_steps=1024, progress_bar=False)
    assert rec["steps"] >= 1024
    assert (run / "final_model.zip").exists() and (run / "record.json").exists()
    assert any((run / "checkpoints").glob("ppo_*_steps.zip"))
    assert any((run / "tb").rglob("events.out.tfevents*"))  # TensorBoard logs
    first_evals = (run / "eval.csv").read_text().splitlines()
    assert len(first_evals) >= 2  # header + at least one evaluation lap
    # Resume: the step count continues from the checkpoint and the history is kept.
    rec2 = train(cfg, run, resume=True, total_steps=2048, progress_bar=False)
    assert rec2["steps"] >= 2048
    evals = (run / "eval.csv").read_text().splitlines()
    assert evals[: len(first_evals)] == first_evals and len(evals) > len(first_evals)
    steps = [float(line.split(",")[0]) for line in evals[1:]]
    assert steps == sorted(steps)
    # Load the saved model and drive an evaluation lap with it.
    _, res, label = drive(str(run / "final_model.zip"), config=str(cfg.path))
    assert res["lap"]["distance_m"] > 0 and label == "final_model"


def test_resume_without_checkpoint_is_a_clear_error(tmp_path):
    cfg = load_agent_config(tiny_config(tmp_path))
    with pytest.raises(InputError, match="no checkpoint"):
        train(cfg, tmp_path / "empty", resume=True, progress_bar=False)


@pytest.mark.parametrize("bad, match", [
    ({"FSLap-v0": {"n_envs": 2, "bogus": 1}}, "unknown key"),
    ({"FSLap-v0": {}, "Other-v0": {}}, "exactly one env-id"),
    ({"FSLap-v0": {"policy_kwargs": "dict(("}}, "policy_kwargs"),
    ({"FSLap-v0": {}, "fs_lap_env": {"nope": 1}}, "unknown key"),
])
def test_bad_agent_config(tmp_path, bad, match):
    path = tmp_path / "bad.yml"
    path.write_text(yaml.safe_dump(bad))
    with pytest.raises(InputError, match=match):
        load_agent_config(path)


def test_compare_one_row_per_braking_zone_and_png(tmp_path, capsys):
    png, js, cs = tmp_path / "cmp.png", tmp_path / "cmp.json", tmp_path / "cmp.csv"
    assert cli_main(["compare", "--agent", "qss-reference", "--plot", str(png), "--json", str(js),
                     "--csv", str(cs)]) == 0
    out = capsys.readouterr().out
    data = json.loads(js.read_text())
    env = FSLapEnv()
    assert len(data["braking_zones"]) == len(env.qss.braking_zones) > 0
    assert len(data["segments"]) == len(env.engine.track.sections)
    assert png.stat().st_size > 10_000
    assert "braking zones" in out and cs.read_text().count("braking_zone") == len(data["braking_zones"])
    # The reference driver brakes at the QSS points up to the time-step granularity (≤ 1.5 m).
    deltas = [z["delta_m"] for z in data["braking_zones"]]
    assert all(d is not None and abs(d) <= 1.5 for d in deltas)
    assert data["finished"] and 1.0 <= data["ratio_to_qss"] < 1.005


def test_baseline_agents_behave():
    env = FSLapEnv(track="skidpad")
    ref = run_episode(env, QSSReferenceAgent(env))["lap"]
    assert ref["finished"] and ref["overspeed_steps"] == 0
    env = FSLapEnv()
    slow = run_episode(env, ConstantSpeedAgent(env))["lap"]
    assert slow["finished"] and slow["overspeed_steps"] == 0 and slow["ratio_to_qss"] > 1.5
    env = FSLapEnv()
    rnd = run_episode(env, RandomAgent(env, seed=0))["lap"]
    assert not (rnd["finished"] and rnd["lap_time_s"] < env.qss.lap_time_s)


def test_braking_phases_and_assignment():
    s = np.arange(11, dtype=float)
    pedal = np.array([1, -1, -1, 0.2, -0.5, 1, 1, -1, 1, 1], dtype=float)
    assert braking_phases(s, pedal, 0.0) == [(1.0, 3.0, 1), (4.0, 5.0, 4), (7.0, 8.0, 7)]
    assert braking_phases(s, pedal) == [(1.0, 3.0, 1), (4.0, 5.0, 4), (7.0, 8.0, 7)]  # −0.2
    assert braking_phases(s, np.where(pedal < 0, -0.1, pedal)) == []  # light lifts only


def test_evaluate_cli_json(capsys):
    assert cli_main(["evaluate", "--agent", "cautious", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["finished"] and out["overspeed_steps"] == 0 and len(out["segments"]) == 26


def test_unknown_agent_is_one_line_error(capsys):
    assert cli_main(["evaluate", "--agent", "no/such/agent"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("fs-lap: error:") and "\n" not in err


@pytest.mark.skipif(not SHIPPED, reason="no shipped agents")
@pytest.mark.parametrize("agent_dir", SHIPPED, ids=[p.name for p in SHIPPED])
def test_shipped_policy_matches_its_record(agent_dir):
    record = json.loads((agent_dir / "record.json").read_text())
    for key in ("config", "seed", "steps", "wall_time_s", "command", "evaluation", "eval_env_kwargs"):
        assert key in record, key
    ev = record["evaluation"]
    env, res, _ = drive(str(agent_dir))
    lap = res["lap"]
    assert lap["finished"] and not lap["crashed"]
    # Torch's CPU kernels round the policy's float32 outputs differently per instruction set, and a
    # closed loop carries that on: on an AMD EPYC the fb2020_ojaswat2020 lap came out 3.0e-5 s
    # faster than its record (written on another CPU) with one overspeed step fewer (49 vs 50), the
    # braking points within 2e-8 m. The record holds to that, not to the last bit.
    assert lap["lap_time_s"] == pytest.approx(ev["lap_time_s"], abs=2e-4)
    assert lap["ratio_to_qss"] == pytest.approx(ev["ratio_to_qss"], abs=3e-6)
    assert abs(lap["overspeed_steps"] - ev["overspeed_steps"]) <= 2
    vehicle = record["eval_env_kwargs"]["vehicle"]
    assert lap["ratio_to_qss"] <= TARGET_RATIO[vehicle]
    # The QSS bound: no agent beats the optimum beyond the measured time-step error.
    assert lap["lap_time_s"] >= env.qss.lap_time_s * (1 - 1e-3)
    cmp = compare_lap(env.qss, res["trace"], True)
    deltas = [z.delta_m for z in cmp.zones if z.delta_m is not None]
    assert len(deltas) == ev["braking_points_found"]
    if ev.get("max_abs_braking_point_delta_m") is not None:
        assert max(abs(d) for d in deltas) == pytest.approx(ev["max_abs_braking_point_delta_m"], abs=1e-3)


@pytest.mark.slow
def test_rl_zoo_trains_the_env(tmp_path):
    pytest.importorskip("rl_zoo3")
    conf = tmp_path / "ppo.yml"
    conf.write_text(yaml.safe_dump({"FSLap-v0": {"n_envs": 2, "n_timesteps": 256, "policy": "MlpPolicy",
                                                 "n_steps": 64, "batch_size": 64, "n_epochs": 1}}))
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "FSLap-v0",
           "--gym-packages", "fs_lap_env", "--conf-file", str(conf), "--env-kwargs", "track:'skidpad'",
           "--eval-freq", "-1", "-f", str(tmp_path / "logs"), "--seed", "0"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tmp_path, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    assert list((tmp_path / "logs" / "ppo").glob("FSLap-v0_*/FSLap-v0.zip"))


def test_learning_curve_png(tmp_path):
    from fs_lap_env.report.render import plot_learning_curve

    p = plot_learning_curve(np.array([1, 2, 3]), np.array([math.nan, 70.0, 69.0]), 68.1, tmp_path / "lc.png")
    assert p.stat().st_size > 5_000


@pytest.mark.slow
def test_make_vec_env_with_subprocesses_by_the_documented_id():
    """SB3's make_vec_env + SubprocVecEnv: the workers import the package through the id's module
    prefix ("fs_lap_env:FSLap-v0"); Gymnasium 1.x has no plugin entry points, so a bare "FSLap-v0"
    cannot work there."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    vec = make_vec_env("fs_lap_env:FSLap-v0", n_envs=2, vec_env_cls=SubprocVecEnv, seed=0,
                       env_kwargs={"track": "skidpad"})
    try:
        obs = vec.reset()
        local = FSLapEnv(track="skidpad")
        local_obs, _ = local.reset(seed=0)
        assert obs.shape == (2, *local.observation_space.shape)
        np.testing.assert_allclose(obs, np.stack([local_obs, local_obs]), rtol=0, atol=1e-6)
        for _ in range(5):
            obs, rewards, _, _ = vec.step(np.ones((2, 1), dtype=np.float32))
            local_obs, local_reward, *_ = local.step(np.ones(1, dtype=np.float32))
            np.testing.assert_allclose(obs, np.stack([local_obs, local_obs]), rtol=0, atol=1e-6)
            np.testing.assert_allclose(rewards, [local_reward, local_reward], rtol=1e-6)
    finally:
        vec.close()


def test_init_log_std_resets_the_loaded_policys_noise(tmp_path):
    """``init_log_std`` (fine-tuning): after init_model's weights, the policy's log σ is set to it; a
    new policy (no init_model) refuses it, and a bad value gets one line."""
    import torch
    from stable_baselines3 import PPO

    first = load_agent_config(tiny_config(tmp_path))
    train(first, tmp_path / "a", total_steps=64, progress_bar=False)
    start = tmp_path / "a" / "final_model.zip"
    raw = yaml.safe_load(first.path.read_text())
    raw["fs_lap_env"].update(init_model=str(start), init_log_std=-3.0)
    raw["FSLap-v0"]["learning_rate"] = 1e-12  # (the update barely moves it)
    (tmp_path / "b.yml").write_text(yaml.safe_dump(raw))
    train(load_agent_config(tmp_path / "b.yml"), tmp_path / "b", total_steps=64, progress_bar=False)
    got = PPO.load(tmp_path / "b" / "final_model.zip", device="cpu").policy.log_std.detach()
    assert torch.allclose(got, torch.full_like(got, -3.0), atol=1e-6)
    loaded = PPO.load(start, device="cpu").policy
    for name, w in PPO.load(tmp_path / "b" / "final_model.zip", device="cpu").policy.state_dict().items():
        if name != "log_std":
            assert torch.allclose(w, loaded.state_dict()[name], atol=1e-6), name
    del raw["fs_lap_env"]["init_model"]
    (tmp_path / "c.yml").write_text(yaml.safe_dump(raw))
    with pytest.raises(InputError, match="init_log_std needs init_model"):
        train(load_agent_config(tmp_path / "c.yml"), tmp_path / "c", total_steps=64, progress_bar=False)
    raw["fs_lap_env"]["init_log_std"] = "low"
    (tmp_path / "d.yml").write_text(yaml.safe_dump(raw))
    with pytest.raises(InputError, match="init_log_std") as info:
        load_agent_config(tmp_path / "d.yml")
    assert "\n" not in str(info.value)
