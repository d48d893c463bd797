"""The benchmark: suites, rows and summaries, IQM and the stratified bootstrap, the CLI and user tracks."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from fs_lap_env.cli.main import main
from fs_lap_env.errors import InputError
from fs_lap_env.rl import benchmark as bm


def run_cli(capsys, argv):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_heldout_suite_is_fixed_and_disjoint_from_training_and_validation_seeds():
    tracks = bm.suite_tracks("heldout-v1")
    seeds = [t.seed for t in tracks if t.generated]
    assert len(seeds) >= 50 and len(set(seeds)) == len(seeds)
    assert min(seeds) >= bm.HELDOUT_FIRST_SEED > bm.VALIDATION_SEEDS[1] > bm.TRAINING_SEEDS[1]
    assert [t.name for t in tracks if not t.generated] == list(bm.NAMED_TRACKS)
    assert [t.name for t in bm.suite_tracks("heldout-v1")] == [t.name for t in tracks]  # fixed
    with pytest.raises(InputError, match="unknown"):
        bm.suite_tracks("nope")


def test_open_suites_are_open_tracks_from_held_out_and_validation_seeds():
    held_out, validation = bm.suite_tracks("open-heldout-v1"), bm.suite_tracks("validation-open-v1")
    assert len(held_out) == 20 and len(validation) == 6
    assert all(t.generated and t.kind == "open" for t in held_out + validation)
    assert min(t.seed for t in held_out) >= bm.HELDOUT_FIRST_SEED
    assert all(bm.VALIDATION_SEEDS[0] <= t.seed < bm.VALIDATION_SEEDS[1] for t in validation)
    for track in (held_out[0].load(), validation[0].load()):
        assert track.closed and 1500.0 <= track.length_m <= 4000.0


@pytest.mark.parametrize("n", [4, 7, 8, 13, 40])
def test_iqm_is_the_25_percent_trimmed_mean(n):
    x = np.random.default_rng(n).normal(1.0, 0.1, n)
    if n % 4 == 0:
        assert bm.iqm(x) == pytest.approx(stats.trim_mean(x, 0.25), rel=1e-12)
    # ordered, between the quartiles, and robust to one wild score
    assert np.quantile(x, 0.25) - 1e-12 <= bm.iqm(x) <= np.quantile(x, 0.75) + 1e-12
    y = x.copy()
    y[np.argmax(y)] = 1e6
    assert abs(bm.iqm(y) - bm.iqm(x)) < 0.2


def test_iqm_weights_fractional_ends():
    # n = 6: the middle half is [1.5, 4.5] of the sorted ranks: half of x1, x2, x3, half of x4
    assert bm.iqm(np.array([0.0, 1.0, 2.0, 3.0, 4.0, 100.0])) == pytest.approx((0.5 + 2 + 3 + 2) / 3)


def test_stratified_bootstrap_ci_brackets_the_point_estimate_and_shrinks_with_more_runs():
    rng = np.random.default_rng(0)
    few = rng.normal(1.02, 0.01, (3, 20))
    many = rng.normal(1.02, 0.01, (30, 20))
    lo, hi = bm.stratified_bootstrap_ci(few, reps=500)
    assert lo <= bm.iqm(few) <= hi
    lo2, hi2 = bm.stratified_bootstrap_ci(many, reps=500)
    assert hi2 - lo2 < hi - lo
    same = np.full((3, 5), 1.01)
    assert bm.stratified_bootstrap_ci(same, reps=50) == pytest.approx((1.01, 1.01))


def _row(track, finished, ratio, delta=1.0):
    return {"track": track, "finished": finished, "crashed": not finished,
            "ratio_to_qss": ratio if finished else None,
            "overspeed_steps": 0, "max_overspeed_m_s": 0.0,
            "max_abs_braking_point_delta_m": delta if finished else None}


def test_summary_and_across_runs():
    rows = [_row("a", True, 1.01), _row("b", True, 1.03, 2.5), _row("c", False, None)]
    s = bm.summarise(rows)
    assert s["finish_rate"] == pytest.approx(2 / 3) and s["mean_ratio_to_qss"] == pytest.approx(1.02)
    assert s["worst_ratio_to_qss"] == pytest.approx(1.03) and s["worst_abs_braking_point_delta_m"] == 2.5
    runs = [{"agent": f"s{k}", "tracks": rows, "summary": s} for k in range(3)]
    agg = bm.across_runs(runs)
    # 9 scores: 1.01 ×3, 1.03 ×3, 2.0 ×3 (unfinished): the middle half is mostly 1.03
    assert agg["iqm_ratio_to_qss"] == pytest.approx(bm.iqm(np.array([1.01, 1.03, 2.0] * 3)))
    assert agg["mean_finish_rate"] == pytest.approx(2 / 3)


@pytest.mark.slow
def test_benchmark_cli_json_keys_with_units(capsys, tmp_path):
    out = tmp_path / "b.json"
    code, text, _ = run_cli(capsys, ["benchmark", "--agent", "qss-reference", "--suite", "smoke", "--json",
                                     str(out), "--quiet"])
    assert code == 0 and "finished 4/4" in text
    data = json.loads(out.read_text())
    row = data["tracks"][0]
    for key in ("track", "finished", "crashed", "lap_time_s", "qss_lap_time_s", "ratio_to_qss",
                "overspeed_steps",
                "max_overspeed_m_s", "max_abs_braking_point_delta_m"):
        assert key in row
    for key in ("finish_rate", "mean_ratio_to_qss", "median_ratio_to_qss", "worst_ratio_to_qss"):
        assert key in data["summary"]
    assert data["summary"]["finish_rate"] == 1.0
    # the reference driver never beats the QSS and stays within the dt = 0.05 s floor
    assert all(1.0 - 1e-4 <= r["ratio_to_qss"] < 1.01 for r in data["tracks"])


def test_benchmark_cli_refuses_an_unknown_suite_in_one_line(capsys):
    code, _, err = run_cli(capsys, ["benchmark", "--agent", "qss-reference", "--suite", "nope"])
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--suite" in err


@pytest.mark.slow
@pytest.mark.parametrize("suffix", [".yaml", ".csv"])
def test_evaluate_and_compare_take_any_generated_track_file(capsys, tmp_path, suffix):
    path = tmp_path / f"mine{suffix}"
    code, _, _ = run_cli(capsys, ["tracks", "generate", "--seed", "1234567", "--out", str(path)])
    assert code == 0 and path.exists()
    code, text, _ = run_cli(capsys, ["evaluate", "--agent", "qss-reference", "--track", str(path), "--json"])
    data = json.loads(text)
    assert code == 0 and data["finished"] and 1.0 - 1e-4 <= data["ratio_to_qss"] < 1.02
    code, text, _ = run_cli(capsys, ["compare", "--agent", "agents/fb2020_ojaswat2020", "--track", str(path),
                                     "--json"])
    data = json.loads(text)
    assert code == 0 and "zones" in data or "braking_zones" in data


AGENTS_DIR = Path(__file__).parents[1] / "agents"
GENERALISTS = sorted(p.parent for p in AGENTS_DIR.glob("generalist_*/record.json"))


@pytest.mark.parametrize("agent_dir", GENERALISTS, ids=[p.name for p in GENERALISTS])
def test_shipped_generalist_record_and_one_benchmark_row_reproduce(agent_dir):
    """The record names its selection and held-out benchmark; re-driving one benchmark track gives the
    row stored in the agent's benchmark file."""
    from fs_lap_env.cli.benchmark import _driver_factory
    from fs_lap_env.envs.lap import FSLapEnv
    from fs_lap_env.rl.agents import run_episode

    record = json.loads((agent_dir / "record.json").read_text())
    for key in ("config", "seed", "steps", "wall_time_s", "command", "selection", "evaluation", "benchmark"):
        assert key in record, key
    assert record["eval_env_kwargs"]["track"] == "generated"
    lo, hi = record["eval_env_kwargs"]["track_seeds"]
    assert bm.VALIDATION_SEEDS[0] <= lo < hi <= bm.VALIDATION_SEEDS[1]  # selected on validation seeds only
    assert record["env_kwargs"]["track_seeds"] == [0, 100000]  # trained on training seeds only
    bench = json.loads((agent_dir / record["benchmark"]["file"]).read_text())
    assert bench["suite"] == "heldout-v1" and bench["summary"] == record["benchmark"]["summary"]
    row = bench["tracks"][0]
    make, kwargs, _ = _driver_factory(str(agent_dir), None, None)
    kwargs = {k: v for k, v in kwargs.items() if k not in ("track", "track_seeds", "track_kind")}
    env = FSLapEnv(track=bm.suite_tracks("heldout-v1")[0].load(), **kwargs)
    lap = run_episode(env, make(env), seed=0)["lap"]
    assert env.track.name == row["track"]
    assert (lap["finished"] and not lap["crashed"]) == row["finished"]
    assert lap["overspeed_steps"] == row["overspeed_steps"]
    if row["finished"]:
        assert lap["ratio_to_qss"] == pytest.approx(row["ratio_to_qss"], abs=1e-9)
