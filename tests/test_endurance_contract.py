"""The endurance's contract where a hostile review found it broken: budgets and fronts that solve,
episode order, sweeps and agents of the wrong kind refused up front, action shapes, one flat-out
energy, the pedal's time limit, points bounded as the rules bound them, refusals in the user's
terms, settings that would be ignored refused."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import assert_one_line

from fs_lap_env import scoring
from fs_lap_env.cli.main import main
from fs_lap_env.envs.endurance import FSEnduranceEnv, FSEnduranceSB3VecEnv, FSEnduranceVectorEnv
from fs_lap_env.errors import EpisodeOrderError, InputError
from fs_lap_env.models.track import track_from_segments
from fs_lap_env.sim import layout as lay
from fs_lap_env.solvers.energy import qss_energy_kj, solve_energy_optimal

ENDURANCE_AGENT = "agents/endurance_ojaswat2020"
POINTS_CONFIG = "agents/ppo_endurance_points_ojaswat2020.yml"


def _cli(capsys, argv: list[str]) -> tuple[int, str, str]:
    status = main(argv)
    out, err = capsys.readouterr()
    return status, out, err


def _one_line_exit_2(status: int, err: str, *fragments: str) -> str:
    assert status == 2, err
    line = err.strip()
    assert_one_line(line)
    assert "Traceback" not in err
    for fragment in fragments:
        assert fragment in line, (fragment, line)
    return line


def _drive(env, action, max_steps: int = 100_000):
    """Steps of one action until the run ends: (return, last info, steps)."""
    ret = 0.0
    for k in range(1, max_steps + 1):
        _, r, term, trunc, info = env.step(action)
        ret += r
        if term or trunc:
            return ret, info, k
    raise AssertionError("the run did not end")


# -- budgets and the points front on small circles -------------------------------------------

CIRCLE_5M = track_from_segments("circle_r5", [{"type": "arc", "radius_m": 5.0,
                                               "length_m": 2 * math.pi * 5.0}])


@pytest.mark.slow
@pytest.mark.parametrize("track, laps", [("skidpad", 100), (CIRCLE_5M, 40)], ids=["skidpad", "circle_r5"])
def test_energy_optimal_on_skidpad_uses_the_tasks_budget(track, laps):
    """On a small circle a flying lap flat out is mostly rolling resistance: half a long stint's
    flat-out energy cannot complete it. The points front starts above that floor, so the task's
    own (feasible) budget solves, and a points episode ends with its score, not a refusal."""
    env = FSEnduranceEnv(track=track, laps=laps, reward="points")
    e = env.engine
    opt = env.energy_optimal()
    assert opt.finished and opt.traction_energy_kj <= e.budget_kj * (1 + 1e-9)
    assert opt.time_s >= e.flat_time_s
    best = e.points_optimal()
    assert e.front[0][0] <= best.lap_energy_kj <= e.front[-1][0]
    env.reset(seed=0)
    ret, info, _ = _drive(env, np.array([-1.0, 1.0]))
    assert info["run"]["total_points"] == pytest.approx(ret)


@pytest.mark.slow
def test_fs_lap_endurance_on_skidpad_prints_the_three_rows(capsys):
    status, out, err = _cli(capsys, ["endurance", "--track", "skidpad", "--laps", "100", "--json", "-"])
    assert status == 0, err
    rows = json.loads(out)
    assert [r["strategy"] for r in rows] == ["flat-out", "energy-optimal", "points-optimal"]
    assert all(r["finished"] for r in rows[1:])


# -- episode order -----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def two_laps_env():
    return FSEnduranceEnv(laps=2)


def test_step_before_reset_raises_episode_order_error():
    env = FSEnduranceEnv(laps=2)
    with pytest.raises(EpisodeOrderError, match="reset"):
        env.step(np.array([-1.0, 1.0]))
    with pytest.raises(EpisodeOrderError):
        env.trace()


@pytest.mark.parametrize("fraction, finished", [(0.5, False), (1.2, True)], ids=["dry DNF", "finished"])
def test_step_after_the_run_ended_changes_nothing(fraction, finished):
    env = FSEnduranceEnv(laps=2, energy_fraction=fraction)
    env.reset(seed=0)
    _, info, _ = _drive(env, np.array([-1.0, 1.0]))  # flat out
    assert info["run"]["finished"] is finished
    state = env._batch.states.copy()
    for _ in range(3):
        with pytest.raises(EpisodeOrderError, match="ended"):
            env.step(np.array([-1.0, 1.0]))
    assert np.array_equal(env._batch.states, state)
    env.reset(seed=0)  # and a reset starts a new run
    env.step(np.array([-1.0, 1.0]))


# -- action shapes of the vector fronts -------------------------------------------------------

@pytest.mark.parametrize("front", ["vector", "sb3"])
@pytest.mark.parametrize("shape", [(3, 3), (3,), (6,), (3, 2, 1)])
def test_vector_fronts_refuse_strategy_actions_of_another_shape(front, shape):
    n = 3
    if front == "vector":
        env = FSEnduranceVectorEnv(num_envs=n, laps=2)
        env.reset(seed=0)
        before = env._batch.states.copy()
        with pytest.raises(InputError, match=r"expected shape \(3, 2\)") as exc:
            env.step(np.zeros(shape))
    else:
        env = FSEnduranceSB3VecEnv(num_envs=n, laps=2)
        env.reset()
        before = env._batch.states.copy()
        with pytest.raises(InputError, match=r"expected shape \(3, 2\)") as exc:
            env.step(np.zeros(shape))
    assert_one_line(str(exc.value))
    assert np.array_equal(env._batch.states, before)  # nothing moved


def test_vector_fronts_take_the_right_action_shapes():
    env = FSEnduranceVectorEnv(num_envs=2, laps=2)
    env.reset(seed=0)
    env.step(np.zeros((2, 2)))
    pedal = FSEnduranceVectorEnv(num_envs=2, laps=2, control="pedal")
    pedal.reset(seed=0)
    pedal.step(np.ones((2, 1)))
    pedal.step(np.ones(2))
    with pytest.raises(InputError, match=r"expected shape \(2, 1\) or \(2,\)"):
        pedal.step(np.ones((2, 2)))


# -- one flat-out energy ----------------------------------------------------------------------

@pytest.mark.parametrize("vehicle", ["fs_electric", "ojaswat2020_consistent", "ojaswat2020"])
def test_flat_out_energy_is_the_energy_solvers(vehicle):
    """The engine's flat-out energy is the solver's QSS energy of each stint, so 100 % of flat out
    is exactly the solver's flat-out lap and twice it buys nothing more."""
    env = FSEnduranceEnv(laps=2, vehicle=vehicle, energy_fraction=2.0)
    e = env.engine
    assert e.flat_energy_kj == pytest.approx(sum(qss_energy_kj(q) for q in e.stints), rel=1e-12)
    opt = e.energy_optimal()
    assert opt.traction_energy_kj == pytest.approx(e.flat_energy_kj, rel=1e-12)
    assert opt.time_s == pytest.approx(e.flat_time_s, rel=1e-12)
    one = solve_energy_optimal(e._stint_tracks[1], e.vehicle, e.flat_energy_kj / 2, start="standing",
                               resolution_m=e.config.qss_resolution_m)
    assert not one.energy_binding  # half the run's flat-out energy is one stint's flat out: λ = 0
    assert e.flat_energy_to_j[-1] == pytest.approx(e.flat_energy_kj * 1000.0, rel=1e-12)


def test_fs_lap_endurance_prints_one_flat_out_energy(capsys):
    status, out, err = _cli(capsys, ["endurance", "--laps", "2", "--budget-fraction", "2", "--json", "-"])
    assert status == 0, err
    flat, opt, _ = json.loads(out)
    assert flat["traction_energy_kj"] == pytest.approx(opt["traction_energy_kj"], rel=1e-12)
    assert flat["time_s"] == pytest.approx(opt["time_s"], rel=1e-12)


# -- the pedal's time limit --------------------------------------------------------------------

def test_pedal_time_limit_is_the_factor_times_the_flat_out_time():
    """Pedal control truncates where strategy control does: time_limit_factor × the flat-out run's
    scored time (both stints from rest), not × the unrolled run's QSS without the change."""
    env = FSEnduranceEnv(laps=2, control="pedal", time_limit_factor=1.2, dt_s=0.1, substeps=1)
    e = env.engine
    assert e.time_limit_s == pytest.approx(1.2 * e.flat_time_s)
    assert e.flat_time_s > e.lap.qss_total_s + 1.0  # the standing restart: the two limits differ
    env.reset(seed=0)
    _, info, steps = _drive(env, np.array([-1.0]))  # stands on the brake at the line
    run = info["run"]
    assert run["dnf_reason"] == "time limit" and not run["finished"]
    assert e.time_limit_s <= run["time_s"] < e.time_limit_s + env.engine.config.dt_s + 1e-9


# -- points bounded as the rules bound them ---------------------------------------------------

def test_endurance_points_are_clipped_at_the_rules_maximum():
    """D.12.13.2: Tmin is the field's fastest time, so no time scores above 275; faster than the
    given Tmin is Tmin."""
    assert scoring.endurance_score(99.0, 100.0) == pytest.approx(275.0)
    assert scoring.endurance_score(100.0, 100.0) == pytest.approx(275.0)
    assert scoring.endurance_score(1e-3, 100.0) == pytest.approx(275.0)
    assert scoring.endurance_score(145.0, 100.0) == pytest.approx(25.0)


@pytest.mark.slow
def test_points_reward_is_bounded_by_the_documented_optimum():
    """At dt 0.1 s with one sub-step the env's time-step error lets a run beat the QSS slightly;
    flat out still scores at most the rules' 275 endurance points, and executing the
    points-optimal lift points returns at most ``points_optimal().total_points``."""
    kw = {"vehicle": "fs_electric", "reward": "points", "dt_s": 0.1, "substeps": 1, "laps": 2}
    flat_env = FSEnduranceEnv(energy_fraction=1.2, **kw)
    flat_env.reset(seed=0)
    ret, info, _ = _drive(flat_env, np.array([-1.0, 1.0]))
    assert info["run"]["finished"]
    assert info["run"]["endurance_points"] <= 275.0
    assert ret <= flat_env.engine.points_optimal().total_points + 1e-9
    best = flat_env.engine.points_optimal()
    # at dt 0.1 s, one sub-step, the executed optimum overspends its budget by 0.15 %: 0.3 % headroom
    env = FSEnduranceEnv(energy_kj=best.lap_energy_kj * 1.003, **kw)
    actions = env.engine.energy_optimal_actions(best.lap_energy_kj)
    env.reset(seed=0)
    ret = 0.0
    for a in actions:
        _, r, term, trunc, info = env.step(a)
        ret += r
        if term or trunc:
            break
    run = info["run"]
    assert run["finished"]
    assert run["time_s"] < env.engine.energy_optimal(run["traction_energy_kj"]).time_s  # the time step's gain
    assert ret <= env.engine.points_optimal().total_points + 1e-9


# -- refusals in the user's terms --------------------------------------------------------------

def test_an_infeasible_budget_is_refused_in_the_users_terms(capsys):
    status, _, err = _cli(capsys, ["endurance", "--laps", "2", "--budget-fraction", "0.01"])
    line = _one_line_exit_2(status, err, "2 laps of fb2020_endurance", "1.00% of flat out")
    assert "x1" not in line and "x2" not in line  # no internal (unrolled) track names
    flat = FSEnduranceEnv(laps=2).engine.flat_energy_kj
    assert f"budget {0.01 * flat:.1f} kJ" in line and f"({flat:.1f} kJ)" in line


# -- agents and configs of the wrong kind --------------------------------------------------------

@pytest.mark.parametrize("command", ["evaluate", "compare", "benchmark"])
def test_fslap_commands_refuse_an_endurance_agent_in_one_short_line(command, capsys):
    argv = [command, "--agent", ENDURANCE_AGENT] + (["--suite", "smoke"] if command == "benchmark" else [])
    status, _, err = _cli(capsys, argv)
    line = _one_line_exit_2(status, err, "FSEndurance-v0", f"fs-lap endurance --agent {ENDURANCE_AGENT}")
    assert len(line) < 300


def test_evaluate_refuses_a_config_beside_an_agent_folder(capsys):
    status, _, err = _cli(capsys, ["evaluate", "--agent", "agents/fb2020_ojaswat2020", "--config",
                                   "agents/ppo_fb2020_consistent.yml"])
    _one_line_exit_2(status, err, "--config", "bare model .zip")


def test_sweep_refuses_a_benchmark_for_an_endurance_config_before_training(tmp_path, capsys):
    run_dir = tmp_path / "sweep"
    status, _, err = _cli(capsys, ["sweep", "--config", POINTS_CONFIG, "--seeds", "0", "--steps", "2304",
                                   "--num-cpus", "1", "--benchmark", "smoke", "--run-dir", str(run_dir)])
    _one_line_exit_2(status, err, "--benchmark smoke", "FSEndurance-v0")
    assert not run_dir.exists()  # nothing planned, nothing trained


def test_sweep_refuses_an_init_model_of_another_kind_before_training(tmp_path):
    from fs_lap_env.rl.sweep import plan_sweep

    text = open("agents/ppo_fb2020_ojaswat2020.yml").read()
    config = tmp_path / "lap.yml"
    config.write_text(text + "\n# fine-tune from the endurance agent\n")
    with pytest.raises(InputError, match="init_model .* does not fit") as exc:
        plan_sweep(config, [0], [f"init_model={ENDURANCE_AGENT}/model.zip"], tmp_path / "run")
    assert_one_line(str(exc.value))
    assert not (tmp_path / "run").exists()


# -- settings that would be ignored ----------------------------------------------------------------

@pytest.mark.parametrize("setting", [{"track_kind": "endurance"}, {"track_seeds": (0, 10)}])
@pytest.mark.parametrize("track", ["fb2020_endurance", ("fb2020_endurance", "skidpad")],
                         ids=["fixed", "pool"])
def test_generator_settings_with_a_fixed_track_are_refused(setting, track):
    from fs_lap_env.envs.lap import FSLapEnv

    with pytest.raises(InputError, match="only for track='generated'") as exc:
        FSLapEnv(track=track, **setting)
    assert_one_line(str(exc.value))
    FSLapEnv(track="generated", **setting)  # where they mean something they are taken


def test_open_segment_track_defaults_to_a_standing_start():
    from fs_lap_env.solvers.qss_grid import solve_qss

    rows = [{"type": "straight", "length_m": 80.0}, {"type": "arc", "radius_m": 15.0, "length_m": 20.0}]
    run = track_from_segments("run", rows, closed=False)
    assert run.default_start == "standing"
    assert solve_qss(run, "ojaswat2020", resolution_m=0.5).v_m_s[0] == 0.0
    assert track_from_segments("lap", rows).default_start == "flying"
    with pytest.raises(InputError, match="flying.*closed") as exc:
        track_from_segments("run", rows, closed=False, default_start="flying")
    assert_one_line(str(exc.value))


def test_pedal_state_row_carries_the_endurance_time_limit():
    env = FSEnduranceEnv(laps=2, control="pedal")
    env.reset(seed=0)
    assert env._batch.states[0, lay.ST_TIME_LIMIT] == pytest.approx(env.engine.time_limit_s)
