"""``fs-lap sweep``: seeds × a grid as Ray Tune trials of ``train``; resume; the IQM/bootstrap summary.

Fast tests (no Ray): the --seeds / --set grammar, the grid written into configs, the summary maths on
trial folders with known evaluation numbers, the CLI's one-line errors (Ray missing simulated).
Slow tests (local Ray, 2 CPUs): a two-trial sweep with a tiny step count; an interrupted sweep
(SIGINT to a running ``fs-lap sweep`` after a checkpoint) resumed, through Tune's restore and
without Tune's state.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fs_lap_env.cli.main import main
from fs_lap_env.errors import InputError
from fs_lap_env.rl import sweep
from fs_lap_env.rl.benchmark import iqm
from fs_lap_env.rl.training import EVAL_FIELDS, load_agent_config

# Every test here that starts a local Ray runs on one test worker (scripts/test.sh: --dist loadgroup).
pytestmark = pytest.mark.xdist_group("ray")

TINY = """\
FSLap-v0:
  n_envs: 4
  n_timesteps: 2048
  policy: MlpPolicy
  n_steps: 128
  batch_size: 256
  n_epochs: 2
  learning_rate: !!float 6e-4
  policy_kwargs: "dict(net_arch=[16, 16])"
fs_lap_env:
  env_kwargs: {track: skidpad, vehicle: ojaswat2020, random_start: true, overspeed: penalty}
  eval_kwargs: {overspeed: terminate}
  seed: 0
  eval_freq: 512
  checkpoint_freq: 512
"""
SRC = str(Path(__file__).resolve().parents[1] / "src")


@pytest.fixture
def tiny_config(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.yml"
    path.write_text(TINY)
    return path


# ---------------------------------------------------------------- --seeds and --set

@pytest.mark.parametrize("text, seeds", [("0-4", [0, 1, 2, 3, 4]), ("3", [3]), ("0,2,5", [0, 2, 5]),
                                         ("0-2,10", [0, 1, 2, 10]), (" 7 - 8 ", [7, 8])])
def test_parse_seeds(text, seeds):
    assert sweep.parse_seeds(text) == seeds


@pytest.mark.parametrize("text, says", [("4-2", "backwards"), ("a", "expected seeds"),
                                        ("-1", "expected seeds"),
                                        ("0-1,1", "appears twice"), ("1-", "expected seeds"),
                                        ("4294967296", "larger"), ("0-20000", "more than"), ("", "expected")])
def test_parse_seeds_rejects(text, says):
    with pytest.raises(InputError, match=says):
        sweep.parse_seeds(text)


def test_values_split_outside_brackets_and_parse_like_config_values():
    assert sweep.split_values("[0,100],[5, 9]") == ["[0,100]", "[5, 9]"]
    assert sweep.split_values('"dict(net_arch=[64, 64])",x') == ['"dict(net_arch=[64, 64])"', "x"]
    assert [sweep.parse_value(v) for v in ("3e-4", "8", "true", "null", "[0, 100]", "skidpad", "'8'")] == \
        [3e-4, 8, True, None, [0, 100], "skidpad", "8"]


def test_grid_is_the_product_and_lands_in_the_right_sections(tiny_config, tmp_path):
    axes = ["learning_rate=1e-4,3e-4", "env_kwargs.action_gain=1,2", "eval_freq=1024"]
    manifest = sweep.prepare_sweep(tiny_config, [0, 1], axes, tmp_path / "run")
    assert len(manifest["configurations"]) == 4 and len(manifest["trials"]) == 8
    seen = set()
    for c in manifest["configurations"]:
        cfg = load_agent_config(c["config_file"])
        assert cfg.ppo_kwargs["learning_rate"] == c["overrides"]["learning_rate"]
        assert cfg.env_kwargs["action_gain"] == c["overrides"]["env_kwargs.action_gain"]
        assert cfg.eval_env_kwargs["action_gain"] == cfg.env_kwargs["action_gain"]
        assert cfg.eval_freq == 1024 and cfg.n_envs == 4  # untouched keys keep the base config's values
        seen.add((cfg.ppo_kwargs["learning_rate"], cfg.env_kwargs["action_gain"]))
    assert seen == {(1e-4, 1), (1e-4, 2), (3e-4, 1), (3e-4, 2)}
    assert {t["name"] for t in manifest["trials"]} == {f"config{k}_seed{s}" for k in range(4) for s in (0, 1)}
    with pytest.raises(InputError, match="already holds a sweep"):
        sweep.prepare_sweep(tiny_config, [0], [], tmp_path / "run")


@pytest.mark.parametrize("item, says", [
    ("foo=1", "--set foo: unknown key"), ("learning_rate=2", "field 'learning_rate'"),
    ("learning_rate", "expected key=value"), ("n_envs=8,x", "field 'n_envs'"), ("seed=1,2", "--seeds"),
    ("env_kwargs.bogus=1", "unknown env setting 'bogus'"), ("track=nowhere", "unknown track 'nowhere'"),
    ("n_envs=4,4", "appears twice"), ("n_envs=", "empty value")])
def test_bad_set_is_one_line(tiny_config, tmp_path, item, says):
    with pytest.raises(InputError, match=says) as err:
        sweep.prepare_sweep(tiny_config, [0], [item], tmp_path / "run")
    assert "\n" not in str(err.value) and str(tmp_path) not in str(err.value)
    assert not (tmp_path / "run").exists()  # nothing written for a bad sweep


# ---------------------------------------------------------------- summary maths on known numbers

def _fake_trial(trial_dir: Path, ratios: list[float | None], steps_each: int = 512) -> None:
    """A finished run folder whose evaluations have these ratios (None: did not finish)."""
    trial_dir.mkdir(parents=True)
    rows = []
    for k, r in enumerate(ratios, start=1):
        rows.append({"steps": k * steps_each, "wall_s": float(k), "finished": r is not None, "crashed": False,
                     "lap_time_s": 6.0 * r if r else float("nan"), "ratio_to_qss": r if r else float("nan"),
                     "return": -r if r else -10.0, "overspeed_steps": 0, "max_overspeed_m_s": 0.0})
    with (trial_dir / "eval.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=EVAL_FIELDS)
        w.writeheader()
        w.writerows(rows)
    clean = [r for r in rows if r["finished"]]
    best = max(clean, key=lambda r: r["return"]) if clean else None
    record = {"steps": len(ratios) * steps_each, "interrupted": False, "best_eval": best, "wall_time_s": 1.0}
    (trial_dir / "record.json").write_text(json.dumps(record))


def test_summary_iqm_ci_finish_rate_and_best(tiny_config, tmp_path):
    run = tmp_path / "run"
    sweep.prepare_sweep(tiny_config, [0, 1, 2, 3], ["learning_rate=1e-4,3e-4"], run)
    trials = run / sweep.TRIALS_DIR
    # configuration 0: final ratios 1.0, 1.1, 1.2, 1.3 (the best evaluation is each seed's last)
    for s, r in enumerate([1.0, 1.1, 1.2, 1.3]):
        _fake_trial(trials / f"config0_seed{s}", [1.5, 1.4, 1.35, r])
    # configuration 1: seed 3 never finishes; seed 2's last lap fails after a clean 1.05
    _fake_trial(trials / "config1_seed0", [1.2, 1.02, 1.01, 1.01])
    _fake_trial(trials / "config1_seed1", [1.2, 1.03, 1.03, 1.03])
    _fake_trial(trials / "config1_seed2", [1.2, 1.05, 1.06, None])
    _fake_trial(trials / "config1_seed3", [None, None, None, None])
    summary = sweep.summarise_sweep(run)
    c0, c1 = summary["configurations"]
    assert c0["iqm_best_ratio_to_qss"] == pytest.approx(1.15)  # mean of the middle two of four
    assert c0["iqm_final_ratio_to_qss"] == pytest.approx(1.15)
    lo, hi = c0["ci95_best_ratio_to_qss"]
    assert 1.0 <= lo <= 1.15 <= hi <= 1.3
    assert c0["finish_rate"] == 1.0
    # configuration 1: best per seed 1.01, 1.03, 1.05, 2.0 → IQM (1.03 + 1.05) / 2
    assert c1["iqm_best_ratio_to_qss"] == pytest.approx(1.04)
    # final per seed 1.01, 1.03, 2.0, 2.0 → IQM (1.03 + 2.0) / 2
    assert c1["iqm_final_ratio_to_qss"] == pytest.approx(1.515)
    assert c1["finish_rate"] == 0.5
    assert summary["best"]["index"] == 1 and summary["best"]["best_trial"] == "config1_seed0"
    assert "fs-lap ship --run-dir" in summary["best"]["ship_command"]
    assert summary["best"]["config_file"].endswith("config_1.yml")
    text = "\n".join(sweep.format_summary(summary))
    assert "1.1500" in text and "1.0400" in text and "ship it" in text
    png = sweep.plot_sweep_curves(summary, tmp_path / "curves.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_summary_counts_only_finished_trials(tiny_config, tmp_path):
    run = tmp_path / "run"
    sweep.prepare_sweep(tiny_config, [0, 1, 2], [], run)
    _fake_trial(run / sweep.TRIALS_DIR / "config0_seed0", [1.2, 1.1, 1.1, 1.1])
    _fake_trial(run / sweep.TRIALS_DIR / "config0_seed1", [1.2, 1.3])  # 1024 of 2048 steps: not finished
    c = sweep.summarise_sweep(run)["configurations"][0]
    assert (c["trials"], c["trials_finished"]) == (3, 1)
    assert c["iqm_best_ratio_to_qss"] == pytest.approx(1.1) and c["ci95_best_ratio_to_qss"] == [1.1, 1.1]


def test_score_statistics_known_numbers():
    st = sweep.score_statistics([1.0, 2.0, 3.0, 4.0, 5.0])
    assert st["iqm"] == pytest.approx(3.0) == iqm(np.array([5.0, 1.0, 4.0, 2.0, 3.0]))
    lo, hi = st["ci95"]
    assert 1.0 <= lo < 3.0 < hi <= 5.0
    assert sweep.score_statistics([1.2, 1.2, 1.2])["ci95"] == [1.2, 1.2]
    assert sweep.score_statistics([])["iqm"] is None


def test_summary_with_a_benchmark_suite_ranks_by_it(tiny_config, tmp_path):
    run = tmp_path / "run"
    sweep.prepare_sweep(tiny_config, [0, 1], ["n_epochs=1,2"], run, benchmark_suite="smoke")
    # configuration 0 better on the lap, worse on the suite
    for k, track_ratios in enumerate([[1.1, None], [1.3, 1.3]]):
        for s in (0, 1):
            d = run / sweep.TRIALS_DIR / f"config{k}_seed{s}"
            _fake_trial(d, [1.05 if k == 0 else 1.2] * 4)
            rows = [{"track": f"t{j}", "finished": r is not None, "ratio_to_qss": r}
                    for j, r in enumerate(track_ratios)]
            (d / "benchmark_smoke.json").write_text(json.dumps({
                "agent": d.name, "tracks": rows,
                "summary": {"mean_ratio_to_qss": 1.2, "worst_ratio_to_qss": 1.3}}))
    summary = sweep.summarise_sweep(run)
    b0, b1 = (c["benchmark"] for c in summary["configurations"])
    assert b0["finish_rate"] == 0.5 and b1["finish_rate"] == 1.0
    assert b0["iqm_ratio_to_qss"] == pytest.approx(iqm(np.array([1.1, 2.0, 1.1, 2.0])))
    assert summary["best"]["index"] == 1 and summary["best"]["ranked_by"] == "benchmark IQM"


# ---------------------------------------------------------------- CLI errors (no Ray needed)

def test_cli_bad_seeds_and_set_exit_2(tiny_config, tmp_path, capsys):
    cfg, run = str(tiny_config), str(tmp_path / "r")
    assert main(["sweep", "--config", cfg, "--seeds", "4-2", "--run-dir", run]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--seeds '4-2'" in err
    assert main(["sweep", "--config", cfg, "--set", "lr=1", "--run-dir", run]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--set lr: unknown key" in err
    assert not (tmp_path / "r" / sweep.MANIFEST).exists()


def test_cli_without_ray_says_how_to_install(tiny_config, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    assert main(["sweep", "--config", str(tiny_config), "--seeds", "0-1",
                 "--run-dir", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install -e .[ray]" in err
    assert not (tmp_path / "r" / sweep.MANIFEST).exists()
    # the summary of an existing sweep folder needs no Ray
    run = tmp_path / "done"
    sweep.prepare_sweep(tiny_config, [0], [], run)
    _fake_trial(run / sweep.TRIALS_DIR / "config0_seed0", [1.3, 1.2, 1.1, 1.05])
    assert main(["sweep", "--run-dir", str(run), "--summary-only", "--json", str(tmp_path / "s.json")]) == 0
    out = capsys.readouterr().out
    assert "1.0500" in out
    assert json.loads((tmp_path / "s.json").read_text())["configurations"][0]["iqm_best_ratio_to_qss"] == 1.05
    assert (run / sweep.CURVES_PNG).is_file()


def test_cli_resume_refuses_another_sweep_and_unreachable_cluster(tiny_config, tmp_path, capsys):
    run = tmp_path / "run"
    sweep.prepare_sweep(tiny_config, [0, 1], [], run)
    assert main(["sweep", "--run-dir", str(run), "--resume", "--seeds", "0-4"]) == 2
    assert "--seeds [0, 1, 2, 3, 4] differs from the sweep" in capsys.readouterr().err
    assert main(["sweep", "--run-dir", str(tmp_path / "none"), "--resume"]) == 2
    assert "not a sweep folder" in capsys.readouterr().err
    assert main(["sweep", "--run-dir", str(tmp_path / "r2")]) == 2
    assert "--config is required" in capsys.readouterr().err


def test_cli_refuses_an_address_with_no_cluster(tiny_config, tmp_path, capsys):
    pytest.importorskip("ray")
    assert main(["sweep", "--config", str(tiny_config), "--seeds", "0", "--address", "127.0.0.1:1",
                 "--run-dir", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no Ray cluster answers" in err
    assert not (tmp_path / "r").exists()


# ---------------------------------------------------------------- on local Ray

@pytest.fixture
def local_ray():
    ray = pytest.importorskip("ray")
    pytest.importorskip("ray.tune")
    yield ray
    ray.shutdown()


@pytest.mark.slow
def test_two_trial_sweep_on_local_ray(local_ray, tiny_config, tmp_path, capsys):
    run, ship = tmp_path / "run", tmp_path / "agent"
    status = main(["sweep", "--config", str(tiny_config), "--seeds", "0-1", "--steps", "1024",
                   "--num-cpus", "2", "--run-dir", str(run), "--no-progress", "--ship", str(ship)])
    out = capsys.readouterr().out
    assert status == 0, out
    assert "2/2 trials finished" in out and "IQM_best" in out
    for seed in (0, 1):
        d = run / sweep.TRIALS_DIR / f"config0_seed{seed}"
        ckpts = sorted(int(p.name.split("_")[1]) for p in (d / "checkpoints").glob("ppo_*_steps.zip"))
        assert ckpts == [512, 1024]
        for name in ("eval.csv", "record.json", "final_model.zip", "learning_curve.png", "trial.json"):
            assert (d / name).is_file(), name
        rec = json.loads((d / "record.json").read_text())
        assert rec["seed"] == seed and rec["steps"] == 1024 and "--seed" in rec["command"]
    # two seeds train differently (each trial got its own seed)
    evals = [(run / sweep.TRIALS_DIR / f"config0_seed{s}" / "eval.csv").read_text() for s in (0, 1)]
    assert evals[0] != evals[1]
    summary = json.loads((run / sweep.SUMMARY_JSON).read_text())
    assert summary["configurations"][0]["trials_finished"] == 2
    assert (run / sweep.CURVES_PNG).is_file()
    shipped = json.loads((ship / "record.json").read_text())
    assert (ship / "model.zip").is_file() and shipped["evaluation"]["finished"]
    assert shipped["seed"] == int(summary["best"]["best_trial"][-1])


def _wait_for(predicate, timeout_s: float, what: str) -> None:
    t0 = time.monotonic()
    while not predicate():
        if time.monotonic() - t0 > timeout_s:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.1)


@pytest.mark.slow
@pytest.mark.parametrize("tune_state", ["restored", "lost"])
def test_interrupted_sweep_resumes(local_ray, tiny_config, tmp_path, capsys, tune_state):
    """SIGINT (Ctrl-C) while the second trial trains: the first is kept as it is, the second continues
    from its newest checkpoint, through Tune's restore or (its state lost) from the trial folders."""
    run = tmp_path / "run"
    steps = 12_000
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([sys.executable, "-m", "fs_lap_env.cli.main", "sweep", "--config",
                             str(tiny_config), "--seeds", "0-1", "--steps", str(steps),
                             "--max-concurrent", "1", "--num-cpus", "2", "--run-dir", str(run),
                             "--no-progress"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    trials = run / sweep.TRIALS_DIR

    def one_done_one_checkpointed() -> bool:
        done = [d for d in trials.glob("*") if (d / "record.json").is_file()]
        going = [d for d in trials.glob("*") if not (d / "record.json").is_file()
                 and list((d / "checkpoints").glob("ppo_*_steps.zip"))]
        return bool(done) and bool(going)

    try:
        _wait_for(one_done_one_checkpointed, 300, "a finished trial and a checkpointed one")
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, out
    assert "1/2 trials finished" in out and "--resume continues them" in out
    done = next(d for d in trials.glob("*") if (d / "record.json").is_file())
    cut = next(d for d in trials.glob("*") if not (d / "record.json").is_file())
    done_record = (done / "record.json").read_bytes()
    done_mtime = (done / "record.json").stat().st_mtime_ns
    before = sorted(int(p.name.split("_")[1]) for p in (cut / "checkpoints").glob("ppo_*_steps.zip"))
    assert before and before[-1] < steps
    if tune_state == "lost":
        shutil.rmtree(run / sweep.RAY_DIR)

    status = main(["sweep", "--run-dir", str(run), "--resume", "--num-cpus", "2", "--no-progress"])
    out = capsys.readouterr().out
    assert status == 0, out
    assert "2/2 trials finished" in out
    assert ("Tune experiment restored" in out) == (tune_state == "restored")
    # the finished trial untouched, trained once
    assert (done / "record.json").read_bytes() == done_record
    assert (done / "record.json").stat().st_mtime_ns == done_mtime
    assert len(json.loads((done / "trial.json").read_text())["attempts"]) == 1
    # the interrupted one continued from a checkpoint it had (none of its earlier checkpoints rewritten)
    attempts = json.loads((cut / "trial.json").read_text())["attempts"]
    assert len(attempts) == 2 and attempts[0]["resumed_from_steps"] == 0
    assert attempts[1]["resumed_from_steps"] == before[-1]
    rec = json.loads((cut / "record.json").read_text())
    assert rec["steps"] >= steps and not rec["interrupted"]
    with (cut / "eval.csv").open() as fh:
        eval_steps = [int(float(r["steps"])) for r in csv.DictReader(fh)]
    # the history carried on, no repeats
    assert eval_steps == sorted(set(eval_steps)) and eval_steps[0] == 512
    assert eval_steps[-1] >= steps


# ---------------------------------------------------------------- review: each bug found, reproduced

def test_parse_seeds_ascii_digits_only_and_linear_time():
    """``\\d`` matched any Unicode digit (``٣`` became seed 3); the duplicate check was quadratic
    (2 s for 0-9999)."""
    for text in ("٣", "１２", "0-٣"):
        with pytest.raises(InputError, match="expected seeds"):
            sweep.parse_seeds(text)
    t0 = time.perf_counter()
    assert len(sweep.parse_seeds(f"0-{sweep.MAX_TRIALS - 1}")) == sweep.MAX_TRIALS
    assert time.perf_counter() - t0 < 0.5


@pytest.mark.parametrize("items", [["action_gain=1", "env_kwargs.action_gain=2"],
                                   ["env_kwargs.action_gain=2", "action_gain=1,2"]])
def test_set_one_setting_under_two_spellings_is_refused(tiny_config, tmp_path, items):
    """A bare env setting and its ``env_kwargs.`` spelling are one key: given both, the last won
    silently and the configuration's label named the value that was not trained."""
    with pytest.raises(InputError, match="given twice") as err:
        sweep.prepare_sweep(tiny_config, [0], items, tmp_path / "run")
    assert "\n" not in str(err.value)
    assert not (tmp_path / "run").exists()


def test_cli_resume_refuses_another_benchmark_suite(tiny_config, tmp_path, capsys):
    """``--resume --benchmark SUITE`` on a sweep without it (or with another) was silently ignored."""
    run = tmp_path / "run"
    sweep.prepare_sweep(tiny_config, [0], [], run)
    assert main(["sweep", "--run-dir", str(run), "--resume", "--benchmark", "smoke"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--benchmark smoke differs from the sweep" in err


def test_a_folder_with_other_files_is_not_a_new_sweep(tiny_config, tmp_path):
    """A non-sweep folder holding a stale ``trials/config0_seed0`` (a sweep whose sweep.json was
    removed): the new sweep would have counted the old trial as finished without training it."""
    run = tmp_path / "run"
    sweep.prepare_sweep(tiny_config, [0], [], run)
    _fake_trial(run / sweep.TRIALS_DIR / "config0_seed0", [1.3, 1.2, 1.1, 1.05])
    (run / sweep.MANIFEST).unlink()
    with pytest.raises(InputError, match="not a sweep folder and not empty"):
        sweep.prepare_sweep(tiny_config, [0], ["n_epochs=1"], run)
    (tmp_path / "empty").mkdir()
    assert sweep.prepare_sweep(tiny_config, [0], [], tmp_path / "empty")["seeds"] == [0]


def test_cli_refuses_blank_run_dir_and_address_before_anything_runs(tiny_config, tmp_path, capsys,
                                                                    monkeypatch):
    """``--run-dir ''`` ran a whole sweep in the working folder; ``--address ''`` a local one."""
    monkeypatch.chdir(tmp_path)
    for argv, says in ([["--run-dir", ""], "--run-dir: empty"],
                       [["--run-dir", "r", "--address", " "], "--address: empty"]):
        assert main(["sweep", "--config", str(tiny_config), "--seeds", "0", *argv]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and says in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.yml"]


def test_cli_ship_into_the_sweep_folder_is_refused_up_front(tiny_config, tmp_path, capsys):
    """``--ship RUN_DIR/trials/X`` copied into the trial itself (a raw SameFileError, a stray
    model.zip); and a bad --ship target was found only after the whole sweep had trained."""
    run = tmp_path / "done"
    sweep.prepare_sweep(tiny_config, [0], [], run)
    trial = run / sweep.TRIALS_DIR / "config0_seed0"
    _fake_trial(trial, [1.3, 1.2, 1.1, 1.05])
    before = sorted(p.name for p in trial.iterdir())
    for dest in (trial, run, run / "agents" / "x"):
        assert main(["sweep", "--run-dir", str(run), "--summary-only", "--ship", str(dest)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "inside the sweep folder" in err, err
    assert sorted(p.name for p in trial.iterdir()) == before
    new = tmp_path / "new"
    assert main(["sweep", "--config", str(tiny_config), "--seeds", "0", "--run-dir", str(new),
                 "--ship", str(new / "best")]) == 2
    assert "inside the sweep folder" in capsys.readouterr().err and not new.exists()


def test_cli_summary_json_to_stdout(tiny_config, tmp_path, capsys):
    """``--json -`` (as every other command's --json) was refused as an unknown file type."""
    run = tmp_path / "done"
    sweep.prepare_sweep(tiny_config, [0], [], run)
    _fake_trial(run / sweep.TRIALS_DIR / "config0_seed0", [1.3, 1.2, 1.1, 1.05])
    assert main(["sweep", "--run-dir", str(run), "--summary-only", "--json", "-"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["configurations"][0]["iqm_best_ratio_to_qss"] == 1.05
    assert "IQM_best" in captured.err  # the table still shows, on stderr


def test_a_moved_sweep_folder_uses_its_own_configs(tiny_config, tmp_path):
    """The manifest's absolute config paths pointed at the old folder after a move (or at the
    original after a copy): resume ran the original's configs, the ship line named them."""
    sweep.prepare_sweep(tiny_config, [0], [], tmp_path / "a")
    _fake_trial(tmp_path / "a" / sweep.TRIALS_DIR / "config0_seed0", [1.3, 1.2, 1.1, 1.05])
    shutil.move(tmp_path / "a", tmp_path / "b")
    run = tmp_path / "b"
    specs = sweep.trial_specs(sweep.read_manifest(run), run)
    assert all(Path(s["config_file"]).parent == run.resolve() / sweep.CONFIGS_DIR for s in specs)
    assert str(run.resolve()) in specs[0]["command"]
    summary = sweep.summarise_sweep(run)
    assert summary["configurations"][0]["config_file"].startswith(str(run.resolve()))
    assert f"--config {run.resolve()}" in summary["best"]["ship_command"]


def _zip_checkpoint(path: Path, payload: str) -> None:
    import zipfile

    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("data", payload * 200)


def test_rewind_drops_evaluations_past_the_newest_checkpoint_and_broken_checkpoints(tmp_path):
    """Ray stops a trial without a KeyboardInterrupt, so no checkpoint is saved at the step it
    reached: the evaluations after the newest checkpoint were appended again on resume (eval.csv
    2048, 2560, 3072, 2560, 3072, …), and ``best_model.zip`` could be a model of that lost stretch.
    A checkpoint cut short by the kill made the trial fail on every resume."""
    trial = tmp_path / "t"
    _fake_trial(trial, [1.3, 1.1, 1.2, 1.15, 1.05, 1.07])  # 512 … 3072; best return: 2560 (ratio 1.05)
    for steps in (1024, 2048, 2560):
        _zip_checkpoint(trial / "checkpoints" / f"ppo_{steps}_steps.zip", str(steps))
    cut = trial / "checkpoints" / "ppo_2560_steps.zip"
    cut.write_bytes(cut.read_bytes()[:100])  # killed while saving
    (trial / "best_model.zip").write_bytes(b"model of step 2560")
    (trial / "record.json").unlink()  # an interrupted trial has no record
    assert sweep.rewind_trial(trial) == 2048
    rows = [int(float(r["steps"])) for r in csv.DictReader((trial / "eval.csv").open())]
    assert rows == [512, 1024, 1536, 2048]
    gone = [int(float(r["steps"])) for r in csv.DictReader((trial / "eval_discarded.csv").open())]
    assert gone == [2560, 3072]
    assert (trial / "checkpoints" / "ppo_2560_steps.zip.corrupt").is_file()
    assert sweep.trial_state(trial, 4096) == "checkpointed"
    # the best kept evaluation (1024, ratio 1.1) has its checkpoint: that is the best model now
    kept_best = trial / "checkpoints" / "ppo_1024_steps.zip"
    assert (trial / "best_model.zip").read_bytes() == kept_best.read_bytes()
    assert (trial / "best_model_discarded.zip").read_bytes() == b"model of step 2560"
    assert sweep.rewind_trial(trial) == 2048  # idempotent
    assert [int(float(r["steps"])) for r in csv.DictReader((trial / "eval.csv").open())] == rows
    # every checkpoint broken: the trial starts afresh, the lost attempt's best model set aside
    other = tmp_path / "u"
    _fake_trial(other, [1.3, 1.1])
    (other / "record.json").unlink()
    (other / "checkpoints").mkdir()
    (other / "checkpoints" / "ppo_512_steps.zip").write_bytes(b"PK\x03\x04 cut")
    (other / "best_model.zip").write_bytes(b"old")
    assert sweep.rewind_trial(other) == 0
    assert sweep.trial_state(other, 4096) == "new" and not (other / "best_model.zip").exists()


@pytest.mark.slow
def test_run_trial_after_a_kill_past_its_checkpoint_resumes_without_repeats(tiny_config, tmp_path):
    """A real trial (no Ray) stopped as Ray stops one: evaluations written after its newest checkpoint,
    that checkpoint cut short by the kill. The resume continues from the last whole checkpoint; the
    evaluation history has no repeats and every kept row comes from the lineage that went on."""
    trial_dir = tmp_path / "config0_seed0"
    spec = {"name": "config0_seed0", "config_index": 0, "seed": 0, "config_file": str(tiny_config),
            "trial_dir": str(trial_dir), "steps": 1536, "working_dir": None, "command": "x",
            "benchmark_suite": None}
    sweep.run_trial(spec)
    assert sweep.trial_state(trial_dir, 1536) == "finished"
    # as Ray leaves it: no record, the newest checkpoint cut while it was being written
    (trial_dir / "record.json").unlink()
    cut = trial_dir / "checkpoints" / "ppo_1536_steps.zip"
    cut.write_bytes(cut.read_bytes()[:500])
    before = [int(float(r["steps"])) for r in csv.DictReader((trial_dir / "eval.csv").open())]
    assert before == [512, 1024, 1536]
    final = sweep.run_trial({**spec, "steps": 2048})
    assert final["done"] and sweep.trial_state(trial_dir, 2048) == "finished"
    attempts = json.loads((trial_dir / "trial.json").read_text())["attempts"]
    assert [a["resumed_from_steps"] for a in attempts] == [0, 1024]
    steps = [int(float(r["steps"])) for r in csv.DictReader((trial_dir / "eval.csv").open())]
    assert steps == sorted(set(steps)) and steps[:2] == [512, 1024] and steps[-1] >= 2048
    gone = csv.DictReader((trial_dir / sweep.EVAL_DISCARDED).open())
    assert [int(float(r["steps"])) for r in gone] == [1536]
    assert (trial_dir / "checkpoints" / "ppo_1536_steps.zip.corrupt").is_file()
    assert json.loads((trial_dir / "record.json").read_text())["evaluations"] == len(steps)


def test_cli_one_sweep_per_folder_at_a_time(tiny_config, tmp_path, capsys):
    """A ``--resume`` while the sweep still ran (in another shell, or on the cluster head) trained the
    same trial folders twice at once; now the running sweep holds ``sweep.lock`` and the second is
    refused before Ray starts. The lock goes with the process that held it."""
    run = tmp_path / "run"
    sweep.prepare_sweep(tiny_config, [0], [], run)
    hold = ("import fcntl, os, sys, time\n"
            "fh = open(sys.argv[1], 'a+'); fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)\n"
            "fh.write(f'pid {os.getpid()} on here'); fh.flush(); print('held', flush=True); time.sleep(60)")
    holder = subprocess.Popen([sys.executable, "-c", hold, str(run / sweep.LOCK)], stdout=subprocess.PIPE,
                              text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert main(["sweep", "--run-dir", str(run), "--resume"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "already running in this folder (pid" in err, err
    finally:
        holder.kill()
        holder.wait()
    with sweep.sweep_lock(run):  # free again once its holder is gone (killed: no stale lock)
        pass


def test_a_trial_stopped_during_its_benchmark_resumes_the_benchmark_only(tiny_config, tmp_path, monkeypatch):
    """Trained (record.json written) but stopped during the --benchmark drive: the trial counted as
    finished, so resume never ran the benchmark, and the summary then ranked that configuration by its
    own lap against others' benchmark IQM; a benchmark JSON cut by the kill was a traceback."""
    run = tmp_path / "run"
    sweep.prepare_sweep(tiny_config, [0, 1], [], run, benchmark_suite="smoke")
    for s in (0, 1):
        _fake_trial(run / sweep.TRIALS_DIR / f"config0_seed{s}", [1.3, 1.2, 1.1, 1.05])
    rows = [{"track": "t0", "finished": True, "ratio_to_qss": 1.1}]
    whole = {"agent": "a", "tracks": rows, "summary": {"mean_ratio_to_qss": 1.1, "worst_ratio_to_qss": 1.1}}
    (run / sweep.TRIALS_DIR / "config0_seed0" / "benchmark_smoke.json").write_text(json.dumps(whole))
    (run / sweep.TRIALS_DIR / "config0_seed1" / "benchmark_smoke.json").write_text(json.dumps(whole)[:40])
    spec = {s["name"]: s for s in sweep.trial_specs(sweep.read_manifest(run), run)}["config0_seed1"]
    assert sweep.trial_state(spec["trial_dir"], 2048, "smoke") == "trained"
    c = sweep.summarise_sweep(run)["configurations"][0]  # no traceback; the cut one does not count
    assert (c["trials_finished"], c["benchmark"]["finish_rate_per_seed"]) == (1, [1.0])

    def no_training(*args, **kwargs):
        raise AssertionError("a trained trial was trained again")

    benchmarked = []

    def fake_benchmark(trial_dir, cfg, suite):
        benchmarked.append(Path(trial_dir).name)
        sweep.benchmark_file(trial_dir, suite).write_text(json.dumps(whole))

    monkeypatch.setattr("fs_lap_env.rl.training.train", no_training)
    monkeypatch.setattr(sweep, "benchmark_trial", fake_benchmark)
    sweep.run_trial(spec)
    assert benchmarked == ["config0_seed1"]
    assert sweep.summarise_sweep(run)["configurations"][0]["trials_finished"] == 2
