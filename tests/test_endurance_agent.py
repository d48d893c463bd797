"""Training, shipping and comparing an FSEndurance strategy agent (tiny runs: the plumbing, not skill)."""

from __future__ import annotations

import json

import pytest
import yaml

from fs_lap_env.cli.main import main

ENV_KWARGS = {"track": "fb2020_endurance", "vehicle": "ojaswat2020", "control": "strategy", "laps": 2,
              "energy_fraction": 0.85, "energy_price_s_per_kj": 0.01}


@pytest.mark.slow
def test_train_ship_and_compare_an_endurance_agent(tmp_path, capsys):
    conf = tmp_path / "agent.yml"
    conf.write_text(yaml.safe_dump({
        "FSEndurance-v0": {"n_envs": 2, "n_timesteps": 96, "policy": "MlpPolicy", "n_steps": 24,
                           "batch_size": 48, "n_epochs": 1},
        "fs_lap_env": {"env_kwargs": ENV_KWARGS, "seed": 0, "eval_freq": 48, "checkpoint_freq": 48},
    }))
    run = tmp_path / "run"
    assert main(["train", "--config", str(conf), "--run-dir", str(run), "--no-progress"]) == 0
    record = json.loads((run / "record.json").read_text())
    assert record["env_id"] == "FSEndurance-v0" and record["steps"] >= 96
    rows = (run / "eval.csv").read_text().splitlines()
    assert rows[0].startswith("steps,") and len(rows) >= 3
    if not (run / "best_model.zip").exists():  # no finished evaluation run in 96 steps: nothing to ship
        assert main(["ship", "--run-dir", str(run), "--to", str(tmp_path / "a"), "--config", str(conf)]) == 2
        return
    dest = tmp_path / "agent"
    assert main(["ship", "--run-dir", str(run), "--to", str(dest), "--config", str(conf)]) == 0
    ev = json.loads((dest / "record.json").read_text())["evaluation"]
    assert {"agent", "energy_optimal", "flat_out", "points_optimal", "time_gap_to_energy_optimal"} <= set(ev)
    assert ev["agent"]["time_s"] >= ev["energy_optimal"]["time_s"] * (1 - 1.5e-3)  # never beats the optimum
    capsys.readouterr()
    assert main(["endurance", "--laps", "2", "--agent", str(dest), "--json", "-"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["strategy"] for r in out][-1] == "agent"
    # an FSLap agent is not an endurance agent: one line, exit 2
    assert main(["endurance", "--laps", "2", "--agent", "agents/fb2020_ojaswat2020"]) == 2


@pytest.mark.slow
@pytest.mark.parametrize("name", ["endurance_ojaswat2020", "endurance_ojaswat2020_85pct"])
def test_shipped_endurance_agent_matches_its_record(name):
    from pathlib import Path

    from fs_lap_env.envs.endurance import FSEnduranceEnv
    from fs_lap_env.rl.endurance import load_endurance_agent, model_policy, run_endurance

    agent = Path(__file__).resolve().parents[1] / "agents" / name
    model, record = load_endurance_agent(agent)
    keys = ("config", "seed", "steps", "wall_time_s", "command", "evaluation", "eval_env_kwargs", "seeds")
    for key in keys:
        assert key in record, key
    ev = record["evaluation"]
    env = FSEnduranceEnv(**record["eval_env_kwargs"])
    run = run_endurance(env, model_policy(model))["run"]
    assert run["finished"] and run["traction_energy_kj"] <= env.engine.budget_kj
    # The record's evaluation ran at budget_fraction × a flat-out energy 0.02 % below the solver's
    # (the one definition the engine now shares, solvers.energy.qss_energy_kj): its budget and the
    # observation's energy ratios differ by that much, so the agent's time is reproduced to 2e-5
    # (measured: 3 ms and 15 ms), and the energy-optimal run at the record's own budget exactly.
    assert env.engine.budget_kj == pytest.approx(ev["budget_kj"], rel=1e-3)
    assert run["time_s"] == pytest.approx(ev["agent"]["time_s"], rel=2e-5)
    at_record = env.engine.energy_optimal(ev["budget_kj"])
    assert at_record.time_s == pytest.approx(ev["energy_optimal"]["time_s"], rel=1e-9)
    ref = env.engine.energy_optimal()
    gap = run["time_s"] / ref.time_s - 1.0
    assert 0.0 < gap < 0.005  # the target: within 0.5 % of the energy-optimal run at the same energy
    assert all(s["finished"] and s["time_gap_to_energy_optimal"] < 0.005 for s in record["seeds"])
    if name == "endurance_ojaswat2020":  # trained at the points-optimal budget: the 1-point target
        budget = env.engine.points_optimal().lap_energy_kj
        assert env.engine.budget_kj == pytest.approx(budget, rel=1e-3)
        assert ev["points_gap_to_points_optimal"] > -1.0
        assert all(s["points_gap_to_points_optimal"] > -1.0 for s in record["seeds"])


@pytest.mark.slow
def test_endurance_cli_runs_an_agent_at_its_own_budget_unless_told(capsys):
    """No budget flag with --agent: the agent's record's budget (the shipped one: 95 % of flat out)."""
    assert main(["endurance", "--laps", "2", "--agent", "agents/endurance_ojaswat2020", "--json", "-"]) == 0
    rows = {r["strategy"]: r for r in json.loads(capsys.readouterr().out)}
    flat = rows["energy-optimal"]["traction_energy_kj"]
    assert main(["endurance", "--laps", "2", "--budget-fraction", "0.95", "--json", "-"]) == 0
    assert json.loads(capsys.readouterr().out)[1]["traction_energy_kj"] == pytest.approx(flat, rel=1e-9)
    assert main(["endurance", "--laps", "2", "--agent", "agents/endurance_ojaswat2020", "--budget-fraction",
                 "0.85", "--json", "-"]) == 0
    told = {r["strategy"]: r for r in json.loads(capsys.readouterr().out)}
    assert told["energy-optimal"]["traction_energy_kj"] < flat * 0.9
