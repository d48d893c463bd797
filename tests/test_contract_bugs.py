"""The env contract: every bug a hostile test found, reproduced through the public API only.

The envs are reached as a user reaches them: ``gymnasium.make("FSLap-v0", ...)``,
``fs_lap_env.envs.lap.FSLapEnv``, ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``,
reset options and info keys; nothing here reads the engine's internal arrays, so the tests
survive a change of the package's internal layout.

The last part is the invariant all of them broke: no action sequence, argument or start state
gives a lap faster than the QSS lap of the same run (standing/flying, laps) beyond the measured
time-step error, nor an episode return above that error. It is searched for with a small seeded
cross-entropy search over piecewise-constant pedal knots (``scripts/exploit_search.py`` is the
bigger search).
"""

from __future__ import annotations

import math
import subprocess
import sys
import time

import gymnasium as gym
import numpy as np
import pytest

import fs_lap_env  # noqa: F401  (registers the ids)
from fs_lap_env.envs.lap import FSLapEnv
from fs_lap_env.errors import InputError
from fs_lap_env.models.track import track_from_segments

PRESETS = ["ojaswat2020", "ojaswat2020_consistent"]

# Largest relative amount by which a time-stepped lap may beat the QSS lap of the same run: the
# time-step error of the env (midpoint sub-steps) against the QSS (0.05 m grid). Measured by
# scripts/exploit_search.py over the cases of test_no_pedal_search_beats_the_qss: the best lap
# any search found is reported there; 1e-3 is the bound tests/test_env.py already uses.
TIME_STEP_ERROR_REL = 1e-3


def run(env, policy, seed=0, options=None, max_steps=1_000_000):
    """One episode; policy(env, k) -> action. Returns (return, final info, steps)."""
    obs, info = env.reset(seed=seed, options=options)
    ret = 0.0
    k = 0
    for k in range(max_steps):
        obs, r, term, trunc, info = env.step(policy(env, k))
        ret += r
        if term or trunc:
            break
    return ret, info, k + 1


def ref(env, k):
    return env.unwrapped.reference_action()


def const(pedal):
    return lambda env, k: np.array([pedal], dtype=np.float32)


def v_top(obs, info) -> float:
    """The observation's speed scale, read from the observation itself (v / v_top)."""
    return info["v_m_s"] / float(obs[0])


# ---------------------------------------------------------------------------
# 1. Multi-lap standing start: one standing QSS lap, then flying laps
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("track, laps", [("skidpad", 3), ("fb2020_endurance", 2)])
def test_multilap_standing_reference_is_one_standing_lap_then_flying_laps(track, laps):
    standing = FSLapEnv(track=track, start="standing").qss.lap_time_s
    flying = FSLapEnv(track=track, start="flying").qss.lap_time_s
    expected = standing + (laps - 1) * flying
    env = gym.make("FSLap-v0", track=track, start="standing", laps=laps)
    ret, info, _ = run(env, ref)
    lap = info["lap"]
    assert lap["is_success"]
    assert lap["qss_lap_time_s"] == pytest.approx(expected, rel=1e-9)
    # the reference driver cannot beat the optimum of its own run
    assert lap["lap_time_s"] >= expected * (1 - TIME_STEP_ERROR_REL)
    assert ret <= TIME_STEP_ERROR_REL * expected
    assert ret == pytest.approx(expected - lap["lap_time_s"], abs=1e-6)


def test_multilap_standing_privileged_observation_is_flying_after_the_first_lap():
    """The privileged QSS speed is the standing profile in lap 1 and the flying one after."""
    standing = FSLapEnv(track="skidpad", start="standing").qss
    flying = FSLapEnv(track="skidpad", start="flying").qss
    L = standing.s_m[-1]
    env = FSLapEnv(track="skidpad", start="standing", laps=2, privileged_qss=True)
    obs, info = env.reset(seed=0)
    scale = None
    checked = [0, 0]
    while True:
        obs, r, term, trunc, info = env.step(env.reference_action())
        if term or trunc:
            break
        if scale is None and obs[0] > 0:
            scale = v_top(obs, info)
        lap_index = int(info["distance_m"] // L)
        qss = standing if lap_index == 0 else flying
        # away from the line and from the speed difference at the start, compare the profiles
        s = info["s_m"]
        if 5.0 < s < L - 5.0 and abs(standing.speed_at(s) - flying.speed_at(s)) > 0.1:
            assert obs[-1] * scale == pytest.approx(float(qss.speed_at(info["s_m"])), rel=1e-5)
            checked[lap_index] += 1
    assert checked[0] > 0 and checked[1] > 0


# ---------------------------------------------------------------------------
# 2. Penalty mode: a large overspeed is not an instant brake
# ---------------------------------------------------------------------------

def _throttle_then_reference_lap(env, switch_m):
    obs, info = env.reset(seed=0)
    ret, dist = 0.0, 0.0
    while True:
        a = np.array([1.0], dtype=np.float32) if dist < switch_m else env.unwrapped.reference_action()
        obs, r, term, trunc, info = env.step(a)
        ret += r
        dist = info["distance_m"]
        if term or trunc:
            return ret, info


@pytest.mark.parametrize("weight", [0.0, 2.0])
@pytest.mark.parametrize("vehicle", ["ojaswat2020",
                                     "ojaswat2020_consistent"])
def test_full_throttle_into_the_first_corner_then_reference_does_not_beat_qss(vehicle, weight):
    """fb2020: flat out to (or past) the first braking point, then the reference driver."""
    env = gym.make("FSLap-v0", track="fb2020_endurance", vehicle=vehicle, overspeed="penalty",
                   overspeed_weight=weight)
    qss = env.unwrapped.qss
    q = qss.lap_time_s
    zone = qss.braking_zones[0]  # C1: braking from ~340 m to its entry at ~410 m
    for frac in (0.0, 0.5, 0.8, 0.9, 1.0, 1.07):
        switch_m = zone.s_start_m + frac * (zone.corner_entry_m - zone.s_start_m)
        ret, info = _throttle_then_reference_lap(env, switch_m)
        lap = info["lap"]
        assert ret <= TIME_STEP_ERROR_REL * q, (switch_m, ret, lap)
        if lap["finished"]:
            assert lap["lap_time_s"] >= q * (1 - TIME_STEP_ERROR_REL), (switch_m, lap)


@pytest.mark.parametrize("vehicle", ["ojaswat2020",
                                     "ojaswat2020_consistent"])
def test_a_big_overspeed_is_not_an_instant_stop(vehicle):
    """Far too fast into a slow corner: the slide takes no more speed than braking over the
    same path could, or what it takes beyond that costs time (see the env docstring)."""
    tr = track_from_segments("hairpin", [{"type": "straight", "length_m": 200.0},
                                         {"type": "arc", "radius_m": 6.0, "length_m": 20.0},
                                         {"type": "straight", "length_m": 100.0}], closed=False,
                             default_start="standing")
    env = FSLapEnv(track=tr, vehicle=vehicle, overspeed="penalty", overspeed_weight=0.0)
    q = env.qss.lap_time_s
    ret, info, _ = run(env, const(1.0))
    assert info["lap"]["finished"]
    assert info["lap"]["lap_time_s"] >= q * (1 - TIME_STEP_ERROR_REL)
    assert ret <= TIME_STEP_ERROR_REL * q


# ---------------------------------------------------------------------------
# 3. A start faster than the QSS
# ---------------------------------------------------------------------------

def test_reset_faster_than_the_qss_is_refused():
    env = gym.make("FSLap-v0", track="fb2020_endurance")
    with pytest.raises(InputError, match="v_m_s"):
        env.reset(options={"s_m": 0.0, "v_m_s": 40.0})
    q_speed = float(env.unwrapped.qss.speed_at(300.0))
    with pytest.raises(InputError, match="v_m_s"):
        env.reset(options={"s_m": 300.0, "v_m_s": q_speed * 1.01})
    obs, info = env.reset(options={"s_m": 300.0, "v_m_s": q_speed})  # the QSS speed itself is allowed
    assert info["v_m_s"] == q_speed


def test_standing_start_options_cannot_roll():
    env = gym.make("FSLap-v0", track="acceleration")
    with pytest.raises(InputError, match="v_m_s"):
        env.reset(options={"v_m_s": 5.0})


@pytest.mark.parametrize("track", ["fb2020_endurance", "skidpad"])
def test_random_start_speed_above_one_is_clamped_to_the_qss(track):
    env = gym.make("FSLap-v0", track=track, random_start=True, random_start_speed=(1.2, 1.5))
    qss = env.unwrapped.qss
    for seed in range(20):
        _, info = env.reset(seed=seed)
        assert info["v_m_s"] <= float(qss.speed_at(info["s_m"])) * (1 + 1e-12)
    env = gym.make("FSLap-v0", track=track, random_start_speed=(1.5, 1.5))
    ret, info, _ = run(env, ref, options={"s_m": 0.0})
    assert ret <= TIME_STEP_ERROR_REL * qss.lap_time_s


def test_random_starts_never_give_a_positive_return():
    env = gym.make("FSLap-v0", track="skidpad", random_start=True, random_start_speed=(1.0, 1.5))
    q = env.unwrapped.qss.lap_time_s
    for seed in range(8):
        ret, info, _ = run(env, ref, seed=seed)
        assert ret <= TIME_STEP_ERROR_REL * q, (seed, ret, info["lap"])


# ---------------------------------------------------------------------------
# 4. A sub-step longer than the lap
# ---------------------------------------------------------------------------

def test_substep_longer_than_the_lap_wraps_the_position():
    tiny = track_from_segments("tiny", [{"type": "arc", "radius_m": 5.0, "length_m": 0.5}], closed=True)
    env = gym.make("FSLap-v0", track=tiny, dt_s=0.1, substeps=1, laps=20, observe_lap_fraction=True,
                   overspeed="penalty")
    obs, info = env.reset(seed=0)
    assert info["v_m_s"] * 0.1 > 0.5  # one sub-step covers more than a lap
    space = env.observation_space
    ret, excess = 0.0, 0.0
    while True:
        obs, r, term, trunc, info = env.step(np.array([0.0], dtype=np.float32))
        assert obs in space, obs
        assert 0.0 <= info["s_m"] < 0.5
        ret += r
        excess += info["overspeed_m_s"]
        if term or trunc:
            break
    lap = info["lap"]
    assert lap["finished"] and lap["distance_m"] == pytest.approx(20 * 0.5, abs=1e-9)
    assert ret == pytest.approx(lap["qss_lap_time_s"] - lap["lap_time_s"] - 2.0 * excess, abs=1e-6)


# ---------------------------------------------------------------------------
# 5. A huge preview distance must not hang
# ---------------------------------------------------------------------------

HANG_SCRIPT = """
import time, numpy as np, gymnasium as gym, fs_lap_env
from fs_lap_env.errors import InputError
from fs_lap_env.models.track import track_from_segments
tiny = track_from_segments("tiny", [{"type": "straight", "length_m": 3.0},
                                    {"type": "arc", "radius_m": 5.0, "length_m": 2.0}], closed=True)
for track, preview in (("skidpad", (1.0, 1e15)), ("fb2020_endurance", (1.0, 1e15)), (tiny, (1.0, 1e6)),
                       (tiny, (1e12, 1e15)), ("acceleration", (1.0, 1e15))):
    try:
        env = gym.make("FSLap-v0", track=track, preview_m=preview)
    except InputError as exc:
        print("refused", exc)
        continue
    t0 = time.perf_counter()
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        obs, r, term, trunc, info = env.step(np.array([0.5], dtype=np.float32))
        assert obs in env.observation_space
        if term or trunc:
            obs, _ = env.reset()
    print("ran", time.perf_counter() - t0)
"""


def test_huge_preview_distance_does_not_hang():
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", HANG_SCRIPT], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]
    for line in proc.stdout.splitlines():
        if line.startswith("ran"):
            assert float(line.split()[1]) < 1.0, line
    assert time.perf_counter() - t0 < 60


# ---------------------------------------------------------------------------
# 6. A lap that finishes and crashes in the same step
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("vehicle", PRESETS)
def test_finish_and_crash_in_one_step_has_no_lap_time(vehicle):
    """Full throttle on a 15 m closed track: crossing the line too fast for the corner after it."""
    t15 = track_from_segments("t15", [{"type": "arc", "radius_m": 5.0, "length_m": 3.0},
                                      {"type": "straight", "length_m": 12.0}], closed=True)
    env = gym.make("FSLap-v0", track=t15, vehicle=vehicle)
    ret, info, _ = run(env, const(1.0))
    lap = info["lap"]
    assert lap["crashed"]
    assert not lap["is_success"] and not info["is_success"]
    assert not lap["finished"]
    assert math.isnan(lap["lap_time_s"]) and math.isnan(lap["ratio_to_qss"])


# ---------------------------------------------------------------------------
# 8. A crash is never worth more than finishing slowly
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("track", ["generated_7km", "fb2020_endurance"])
def test_crash_is_worth_less_than_finishing_slowly(track):
    """Crashing at the first corner must return less than a lap at 1.09 × the QSS (return −0.09 T):
    the rule (env docstring): a crash costs the QSS time still to go plus crash_penalty_s, so it
    is worse than finishing the rest at up to twice the QSS time."""
    env = gym.make("FSLap-v0", track=track)
    q = env.unwrapped.qss.lap_time_s
    ret, info, _ = run(env, const(1.0))
    assert info["lap"]["crashed"]
    assert ret < -0.09 * q
    # and the crash part of the reward is what the kernel charged
    assert info["rewards"]["crash"] < -20.0 or info["distance_m"] > 0.99 * info["lap"]["distance_m"]


@pytest.mark.parametrize("fraction", [0.0, 0.3, 0.8])
def test_a_crash_anywhere_is_worse_than_finishing_the_rest_at_twice_the_qss_time(fraction):
    """generated_7km: the reference driver to a fraction of the lap, then flat out until the crash."""
    env = FSLapEnv(track="generated_7km")
    q = env.qss
    L = float(q.s_m[-1])
    obs, info = env.reset(seed=0)
    ret = 0.0
    while True:
        a = env.reference_action() if info["distance_m"] < fraction * L else np.array([1.0], dtype=np.float32)
        obs, r, term, trunc, info = env.step(a)
        ret += r
        if term or trunc:
            break
    assert info["lap"]["crashed"]
    # finishing the rest at twice its QSS time would have returned (return so far) − (QSS time left)
    ret_before = ret - sum(info["rewards"].values())
    left = q.lap_time_s - float(q.time_at(info["s_m"]))
    assert ret < ret_before - left
    assert info["rewards"]["crash"] == pytest.approx(-20.0 - left, abs=0.05)


# ---------------------------------------------------------------------------
# 9. The envs' edges
# ---------------------------------------------------------------------------

def test_step_after_terminated_raises_and_does_not_run_the_clock():
    env = FSLapEnv(track="skidpad")
    run(env, const(1.0))
    with pytest.raises(gym.error.ResetNeeded, match="reset"):
        env.step(np.array([0.0], dtype=np.float32))
    with pytest.raises(InputError, match="reset"):
        env.step(np.array([0.0], dtype=np.float32))
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.0], dtype=np.float32))
    assert info["lap_time_s"] == pytest.approx(0.05)


def test_step_before_reset_raises_a_clear_error():
    env = FSLapEnv(track="skidpad")
    with pytest.raises(InputError, match="reset"):
        env.step(np.array([0.0], dtype=np.float32))
    with pytest.raises(InputError, match="reset"):  # the trace of no episode: refused, not made up
        env.trace()
    venv = gym.make_vec("FSLap-v0", num_envs=2, vectorization_mode="vector_entry_point", track="skidpad")
    with pytest.raises(InputError, match="reset"):
        venv.step(np.zeros((2, 1), dtype=np.float32))


@pytest.mark.parametrize("action", ["3", None, {"a": 1}, 1 + 2j, 2 ** 70, -2 ** 70, True, np.array(["x"]),
                                     object(), 2.5, [1, 2]])
def test_discrete_bad_actions_give_input_error(action):
    env = gym.make("FSLapDiscrete-v0", track="skidpad").unwrapped
    env.reset(seed=0)
    with pytest.raises(InputError, match="FSLapDiscrete action"):
        env.step(action)


@pytest.mark.parametrize("action", [0, 8, np.int64(4), np.array(3), np.array([2]), 4.0])
def test_discrete_good_actions_still_work(action):
    env = gym.make("FSLapDiscrete-v0", track="skidpad").unwrapped
    env.reset(seed=0)
    obs, r, *_ = env.step(action)
    assert obs in env.observation_space


@pytest.mark.parametrize("options", [{"s_m": None}, {"v_m_s": None}, {"s_m": "10"}, {"v_m_s": [1.0]},
                                     {"s_m": True}, {"s_m": 1 + 0j}])
def test_reset_options_of_the_wrong_type_give_input_error(options):
    env = gym.make("FSLap-v0", track="skidpad")
    with pytest.raises(InputError, match="reset options"):
        env.reset(options=options)


# ---------------------------------------------------------------------------
# The invariant: a seeded pedal-knot search never beats the QSS of the same run
# ---------------------------------------------------------------------------

def _load_search():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "exploit_search.py"
    spec = importlib.util.spec_from_file_location("exploit_search", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["exploit_search"] = mod
    spec.loader.exec_module(mod)
    return mod


es = _load_search()
SEARCH_TRACKS = ["fb2020_endurance", "skidpad", "acceleration", es.small_random_track(7)]
SEARCH_CASES = es.cases(SEARCH_TRACKS)


SEARCH_PARAMS = [pytest.param(c, id=c.label()) for c in SEARCH_CASES]


@pytest.mark.slow
@pytest.mark.parametrize("case", SEARCH_PARAMS)
def test_no_pedal_search_beats_the_qss(case):
    small = case.track == "fb2020_endurance"
    res = es.search(case, knots=8, population=12 if small else 16, generations=3 if small else 4, seed=0)
    assert res.episodes > 0
    assert res.best_gain_rel <= TIME_STEP_ERROR_REL, (case.label(), res)
    assert res.best_return_rel <= TIME_STEP_ERROR_REL, (case.label(), res)
