"""FSEndurance-v0: the endurance layout, the energy budget, the driver change, the fronts, and the
invariant that no policy beats the energy-optimal run at the same energy beyond the time-step error."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import fs_lap_env  # noqa: F401  (registers the envs)
from fs_lap_env.envs.endurance import FSEnduranceEnv
from fs_lap_env.errors import InputError
from fs_lap_env.models.track import load_track
from fs_lap_env.rl.endurance import replay_policy, run_endurance
from fs_lap_env.sim.endurance import EnduranceConfig, EnduranceEngine, endurance_laps, unrolled_track
from fs_lap_env.solvers.energy import solve_energy_optimal
from fs_lap_env.solvers.qss_grid import solve_qss

# The env's reference driver (bisection on the braking envelope at dt = 0.05 s) is slower than the
# QSS by its time-step error: measured 0.09 % on fb2020 (2 laps, flat out and energy-optimal), 0.12 %
# (5 laps with two standing starts), 0.14 % (22 laps, energy-optimal), so a policy may come at most
# this close to beating the optimum (it never does: the error is a loss).
TIME_STEP_TOL = 1.5e-3


@pytest.fixture(scope="module")
def env2() -> FSEnduranceEnv:
    return FSEnduranceEnv(laps=2, energy_fraction=0.85)


def _run(env: FSEnduranceEnv, actions: np.ndarray) -> dict:
    return run_endurance(env, replay_policy(actions))["run"]


def test_default_laps_are_22_km_over_the_lap_length() -> None:
    assert endurance_laps(1000.0) == 22
    assert endurance_laps(1200.0) == 18  # 18.33 laps: rounded to the nearest whole lap
    assert endurance_laps(880.0) == 25  # 25.0
    assert endurance_laps(1300.0) == 17  # 16.92
    assert EnduranceEngine(EnduranceConfig()).laps == 22


def test_unrolled_track_repeats_the_lap() -> None:
    tr = load_track("fb2020_endurance")
    u = unrolled_track(tr, 3)
    assert not u.closed and u.default_start == "standing"
    assert u.length_m == pytest.approx(3 * tr.length_m)
    assert len(u.piece_kappa) == 3 * len(tr.piece_kappa)
    np.testing.assert_array_equal(u.piece_kappa[: len(tr.piece_kappa)], tr.piece_kappa)
    # a standing lap then a flying lap: the 2-lap run is one standing plus (almost) one flying QSS lap
    two = solve_qss(unrolled_track(tr, 2), "ojaswat2020", start="standing", resolution_m=0.05).lap_time_s
    standing = solve_qss(tr, "ojaswat2020", start="standing", resolution_m=0.05).lap_time_s
    flying = solve_qss(tr, "ojaswat2020", start="flying", resolution_m=0.05).lap_time_s
    assert standing + flying - 0.5 < two < standing + flying + 0.01  # the free finish saves a little


def test_gymnasium_checker_both_controls() -> None:
    from gymnasium.utils.env_checker import check_env

    for control in ("strategy", "pedal"):
        env = gym.make("FSEndurance-v0", laps=2, control=control).unwrapped
        check_env(env, skip_render_check=True)


def test_driver_change_splits_the_run_into_two_standing_stints() -> None:
    e = EnduranceEngine(EnduranceConfig(laps=5, energy_fraction=2.0))
    assert e.stint_laps == (2, 3) and e.change_m == pytest.approx(2 * e.lap_length_m)
    tr = load_track("fb2020_endurance")
    t2 = solve_qss(unrolled_track(tr, 2), e.vehicle, start="standing", resolution_m=0.05).lap_time_s
    t3 = solve_qss(unrolled_track(tr, 3), e.vehicle, start="standing", resolution_m=0.05).lap_time_s
    assert e.flat_time_s == pytest.approx(t2 + t3)
    env = FSEnduranceEnv(laps=5, energy_fraction=2.0)
    full = np.tile([[-1.0, 1.0]], (env.engine.n_decisions, 1))
    run = _run(env, full)
    # the scored time is the two stints' driving time (the stop is not scored), up to the time step
    assert run["finished"] and run["time_s"] == pytest.approx(t2 + t3, rel=TIME_STEP_TOL)
    no_change = FSEnduranceEnv(laps=5, energy_fraction=2.0, driver_change=False)
    run1 = _run(no_change, np.tile([[-1.0, 1.0]], (no_change.engine.n_decisions, 1)))
    t5 = solve_qss(unrolled_track(tr, 5), e.vehicle, start="standing", resolution_m=0.05).lap_time_s
    assert run1["time_s"] == pytest.approx(t5, rel=TIME_STEP_TOL)
    assert run1["time_s"] < run["time_s"]  # the restart from rest costs time


def test_flat_out_runs_dry_and_is_a_dnf(env2: FSEnduranceEnv) -> None:
    e = env2.engine
    run = _run(env2, np.tile([[-1.0, 1.0]], (e.n_decisions, 1)))
    assert not run["finished"] and run["dnf_reason"] == "dry"
    assert run["traction_energy_kj"] > e.budget_kj
    assert run["traction_energy_kj"] < e.budget_kj * 1.01  # it stops within the step that ran dry
    ref = e.flat_out()
    assert not ref.finished and ref.distance_m == pytest.approx(run["distance_m"], rel=0.01)
    q = e.lap.qss
    to_go = q.lap_time_s - float(np.interp(run["distance_m"], q.s_m, q.t_s))
    assert to_go > 0.0
    assert run["return_penalty_s"] == pytest.approx(-(e.dnf_penalty_s + to_go))


@pytest.mark.parametrize("dt_s, tol", [(0.05, 1.5e-4), (0.02, 1e-4)])
def test_energy_optimal_lift_points_executed_in_the_env(dt_s: float, tol: float) -> None:
    """The time-step error of executing the optimum: the env spends the optimum's energy up to its
    integration error and is slower than the optimum at the energy it spent, by < tol.

    The driver splits its steps at braking onsets and piece boundaries, so the executed optimum
    spends its budget to 1e-4 (either side): the run gets 0.1 % headroom, or a hair's overspend
    would end it dry metres before the line."""
    e = FSEnduranceEnv(laps=2, energy_fraction=0.85, dt_s=dt_s).engine
    env = FSEnduranceEnv(laps=2, energy_kj=e.budget_kj * 1.001, dt_s=dt_s)
    run = _run(env, e.energy_optimal_actions())
    assert run["finished"]
    assert run["traction_energy_kj"] == pytest.approx(e.budget_kj, rel=2e-4)
    gap = run["time_s"] / e.energy_optimal(run["traction_energy_kj"]).time_s - 1.0
    assert 0.0 < gap < tol


@pytest.mark.slow
@pytest.mark.parametrize("dt_s, substeps", [(0.1, 1), (0.2, 2)])
def test_coarse_substeps_sell_no_more_than_the_measured_time_step_error(dt_s: float, substeps: int) -> None:
    """With 0.1 s sub-steps the integrator's error in acceleration (the standing starts) is a small
    gain for fs_electric: the executed optimum came up to 0.027 % *faster* than the exact optimum at
    its own energy (docs/strategy.md §5). The bound the docs state for such steps is 0.05 %; at the
    default 0.025 s sub-steps every run measured is slower (the tests above)."""
    rng = np.random.default_rng(3)
    for fraction in (0.85, 1.0):
        e = FSEnduranceEnv(laps=2, energy_fraction=fraction, dt_s=dt_s, substeps=substeps,
                           vehicle="fs_electric").engine
        env = FSEnduranceEnv(laps=2, energy_kj=e.budget_kj * 1.002, dt_s=dt_s, substeps=substeps,
                             vehicle="fs_electric")
        eo = e.energy_optimal_actions()
        for k in range(4):
            acts = eo if k == 0 else np.clip(eo + rng.normal(0.0, 0.05, eo.shape), -1, 1).astype(np.float32)
            run = _run(env, acts)
            if run["finished"]:
                gap = run["time_s"] / env.engine.energy_optimal(run["traction_energy_kj"]).time_s - 1.0
                assert gap > -5e-4, (fraction, k, gap)


@pytest.mark.slow
def test_strategy_driver_splits_only_checked_steps_at_coarse_dt() -> None:
    """A regression the hostile review found: splitting a held step at a piece boundary when its
    pedal is the untested full brake (no pedal passes the look-ahead) took the consistent car into
    a decreasing-radius turn 0.36 m/s over its cap at dt 0.2 s (generated seed 1 000 010): a crash.
    Splits are now taken only when the split pedal passes the one-step test and the look-ahead; the
    run finishes with the overspeed of the unsplit driver's order (6.6e-3 m/s before the splits)."""
    from fs_lap_env.models.track_gen import generate_track

    track = generate_track(1_000_010, "endurance")
    for dt_s, substeps in ((0.2, 2), (0.1, 1)):
        env = FSEnduranceEnv(laps=1, driver_change=False, energy_fraction=1.0, dt_s=dt_s, substeps=substeps,
                             vehicle="ojaswat2020_consistent", track=track)
        env.reset(seed=0)
        worst = 0.0
        while True:
            _, _, terminated, truncated, info = env.step(np.array([-1.0, 1.0], dtype=np.float32))
            worst = max(worst, float(env._batch._excess[0]))
            if terminated or truncated:
                break
        assert info["run"]["dnf_reason"] != "crashed", (dt_s, worst)
        assert worst < 0.03, (dt_s, worst)


def test_energy_optimal_reference_is_the_solver_on_each_stint(env2: FSEnduranceEnv) -> None:
    e = env2.engine
    one = solve_energy_optimal(unrolled_track(load_track("fb2020_endurance"), 1), e.vehicle,
                               e.budget_kj / 2, start="standing", resolution_m=0.05)
    ref = e.energy_optimal()
    assert ref.time_s == pytest.approx(2 * one.lap_time_s, rel=1e-12)
    assert ref.traction_energy_kj <= e.budget_kj * (1 + 1e-9)
    assert ref.time_s > e.flat_time_s  # energy binds at 85 %


def _eo_time(env: FSEnduranceEnv, energy_kj: float) -> float:
    return env.engine.energy_optimal(energy_kj).time_s


@pytest.mark.slow
def test_no_strategy_beats_the_energy_optimal_run_random_search(env2: FSEnduranceEnv) -> None:
    """Seeded random search over strategy actions: every finished run is slower than the energy-optimal
    run at its own energy (less the time-step tolerance)."""
    e = env2.engine
    rng = np.random.default_rng(2026)
    eo = e.energy_optimal_actions()
    finished = 0
    worst_margin = math.inf
    for trial in range(120):
        kind = trial % 3
        if kind == 0:  # fully random decisions
            a = rng.uniform(-1.0, 1.0, size=(e.n_decisions, 2))
        elif kind == 1:  # one lift fraction everywhere, full throttle
            f = rng.uniform(0.0, 0.6)
            a = np.column_stack([np.full(e.n_decisions, 2 * f - 1), np.ones(e.n_decisions)])
        else:  # the optimum, perturbed
            a = eo + rng.normal(0.0, 0.05, size=eo.shape)
        run = _run(env2, np.clip(a, -1, 1).astype(np.float32))
        if not run["finished"]:
            continue
        finished += 1
        assert run["traction_energy_kj"] <= e.budget_kj
        margin = run["time_s"] / _eo_time(env2, run["traction_energy_kj"]) - 1.0
        worst_margin = min(worst_margin, margin)
        assert margin > -TIME_STEP_TOL, (trial, run)
    assert finished >= 40
    assert worst_margin > 0.0  # not even within the tolerance: the env's error is a loss


@pytest.mark.slow
def test_no_pedal_sequence_beats_the_energy_optimal_run_random_search() -> None:
    """Seeded random pedal sequences (the flat-out pedal with random lifts, caps and noise) on a
    2-lap endurance: every finished run is slower than the energy-optimal run at its own energy."""
    env = FSEnduranceEnv(laps=2, energy_fraction=0.9, control="pedal")
    rng = np.random.default_rng(11)
    finished = 0
    for _trial in range(12):
        obs, _ = env.reset(seed=0)
        cap = rng.uniform(0.6, 1.0)
        lift_p = rng.uniform(0.0, 0.3)
        noise = rng.uniform(0.0, 0.3)
        coast = 0
        while True:
            ref = float(env.reference_action()[0])
            if coast == 0 and rng.random() < lift_p * 0.05:
                coast = int(rng.integers(5, 40))
            u = min(ref, 0.0) if coast > 0 else min(ref, cap) - noise * rng.random()
            coast = max(coast - 1, 0)
            obs, r, te, tr, info = env.step(np.array([u], dtype=np.float32))
            if te or tr:
                break
        run = info["run"]
        if not run["finished"]:
            continue
        finished += 1
        assert run["traction_energy_kj"] <= env.engine.budget_kj
        assert run["time_s"] > _eo_time(env, run["traction_energy_kj"]) * (1 - TIME_STEP_TOL), run
    assert finished >= 4


def test_vector_env_matches_the_single_env() -> None:
    single = FSEnduranceEnv(laps=2, energy_fraction=0.85)
    rng = np.random.default_rng(3)
    acts = rng.uniform(-1, 0.2, size=(single.engine.n_decisions, 2)).astype(np.float32)
    acts[:, 1] = 1.0
    run = _run(single, acts)
    vec = gym.make_vec("FSEndurance-v0", num_envs=2, vectorization_mode="vector_entry_point", laps=2,
                       energy_fraction=0.85)
    vec.reset(seed=0)
    for k in range(single.engine.n_decisions):
        _, _, te, tr, info = vec.step(np.stack([acts[k], acts[k]]))
        if "_run" in info:
            break
    assert info["_run"].all()
    assert info["run"]["time_s"][0] == pytest.approx(run["time_s"], rel=1e-12)
    assert info["run"]["traction_energy_kj"][1] == pytest.approx(run["traction_energy_kj"], rel=1e-12)


def test_points_reward_is_the_fs_score_at_the_end() -> None:
    env = FSEnduranceEnv(laps=2, energy_fraction=0.85, reward="points")
    e = env.engine
    # the optimum's lift points at 0.1 % under the budget: the executed optimum spends its budget to
    # 1e-4 either side (see test_energy_optimal_lift_points_executed_in_the_env)
    res = run_endurance(env, replay_policy(e.energy_optimal_actions(e.budget_kj * 0.999)))
    run = res["run"]
    assert run["finished"]
    endu, eff, total = e.points(run["time_s"], run["traction_energy_kj"], True, 2)
    assert res["run"]["return"] == pytest.approx(total)
    assert run["total_points"] == pytest.approx(total)
    ref = e.energy_optimal()
    assert total <= ref.total_points + 0.5  # slower at (about) the same energy
    best = e.points_optimal()
    assert best.total_points >= ref.total_points - 1e-6
    dnf = run_endurance(env, replay_policy(np.tile([[-1.0, 1.0]], (e.n_decisions, 1))))["run"]
    assert not dnf["finished"] and dnf["total_points"] == dnf["laps_completed"]  # D.12.13.3


def test_budget_as_fuel_or_battery_converts_through_the_source() -> None:
    e = EnduranceEngine(EnduranceConfig(laps=2, fuel_l=0.1))
    assert e.source_of(e.budget_kj)["fuel_l"] == pytest.approx(0.1)
    ev = EnduranceEngine(EnduranceConfig(laps=2, vehicle="fs_electric", battery_kwh=0.5))
    assert ev.source_of(ev.budget_kj)["battery_kwh"] == pytest.approx(0.5)
    k = EnduranceEngine(EnduranceConfig(laps=2, energy_kj=900.0))
    assert k.budget_kj == 900.0


@pytest.mark.parametrize("kwargs, words", [
    ({"energy_kj": 900.0, "fuel_l": 1.0}, "at most one energy budget"),
    ({"battery_kwh": 1.0}, "battery_kwh"),
    ({"vehicle": "fs_electric", "fuel_l": 1.0}, "fuel_l"),
    ({"energy_kj": -5.0}, "energy_kj"),
    ({"control": "wheel"}, "control"),
    ({"laps": 0}, "laps"),
    ({"track": "acceleration"}, "closed"),
    ({"banana": 1}, "unknown"),
])
def test_bad_arguments_are_one_line(kwargs: dict, words: str) -> None:
    with pytest.raises(InputError) as err:
        FSEnduranceEnv(**kwargs)
    msg = str(err.value)
    assert "\n" not in msg and words in msg


def test_strategy_action_nan_is_refused(env2: FSEnduranceEnv) -> None:
    env2.reset(seed=0)
    with pytest.raises(InputError):
        env2.step(np.array([np.nan, 0.0], dtype=np.float32))


def test_pace_shaping_changes_no_return() -> None:
    """The energy-pace part is potential-based: every run's return is the same with and without it."""
    rng = np.random.default_rng(5)
    plain = FSEnduranceEnv(laps=2, energy_fraction=0.85)
    shaped = FSEnduranceEnv(laps=2, energy_fraction=0.85, energy_price_s_per_kj=0.05)
    for acts in (plain.engine.energy_optimal_actions(), np.tile([[-1.0, 1.0]], (plain.engine.n_decisions, 1)),
                 rng.uniform(-1, 1, size=(plain.engine.n_decisions, 2)).astype(np.float32)):
        a = run_endurance(plain, replay_policy(acts))["run"]
        b = run_endurance(shaped, replay_policy(acts))["run"]
        assert b["return"] == pytest.approx(a["return"], abs=1e-9)
        assert b["return_pace_s"] == pytest.approx(0.0, abs=1e-9)
    # ... while spending energy faster than the budget's pace is charged at once
    shaped.reset(seed=0)
    _, _, _, _, info = shaped.step(np.array([-1.0, 1.0], dtype=np.float32))
    assert info["rewards"]["pace"] < 0.0


def test_pedal_vector_env_matches_the_single_env() -> None:
    single = FSEnduranceEnv(laps=2, control="pedal")
    single.reset(seed=0)
    vec = gym.make_vec("FSEndurance-v0", num_envs=3, vectorization_mode="vector_entry_point", laps=2,
                       control="pedal")
    vec.reset(seed=0)
    rng = np.random.default_rng(9)
    for _ in range(300):
        u = np.float32(rng.uniform(-0.2, 1.0))
        _, r1, _, _, info1 = single.step(np.array([u]))
        _, r, _, _, info = vec.step(np.full((3, 1), u, dtype=np.float32))
        assert r[2] == pytest.approx(r1, rel=1e-12, abs=1e-12)
    assert info["energy_used_kj"][1] == pytest.approx(info1["energy_used_kj"], rel=1e-12)
    assert info["distance_m"][0] == pytest.approx(info1["distance_m"], rel=1e-12)


def test_unrolled_stint_optimum_equals_the_stint_solver() -> None:
    """Two constructions of a stint's optimum agree: the unrolled open track (this env) and
    ``solve_energy_optimal_stint`` (standing lap + flying laps at one price; fb2020's line sits at
    a corner cap, so the joins agree)."""
    from fs_lap_env.solvers.energy import solve_energy_optimal_stint

    e = EnduranceEngine(EnduranceConfig(laps=4, energy_fraction=0.85))
    assert e.stint_laps == (2, 2)
    stint = solve_energy_optimal_stint("fb2020_endurance", e.vehicle, e.budget_kj / 2, 2, resolution_m=0.05)
    assert e.energy_optimal().time_s / 2 == pytest.approx(stint.time_s, rel=1e-9)
