"""Tests of the single FSLap environment (issue 3, sections 1, 3 and 4; docs/model.md §6).

Gymnasium / Stable-Baselines3 checkers with warnings as errors, registration, determinism,
actions (NaN refused, ±inf and out-of-range clipped), observations always finite and in the
space, wrappers, rendering, pickling, the reward's telescoping identity, reset options, and
consistency with the QSS lap: no agent, however adversarial, finishes a lap faster than the
QSS optimum minus the measured time-step error.

Short tracks ("skidpad", small generated tracks) keep the suite fast; full laps of
fb2020_endurance only where the QSS comparison needs them.
"""

from __future__ import annotations

import math
import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

import fs_lap_env  # noqa: F401  (registers the ids)
from fs_lap_env.envs.lap import FSLapDiscreteEnv, FSLapEnv
from fs_lap_env.errors import InputError
from fs_lap_env.models.track import track_from_segments
from fs_lap_env.models.vehicle import decel_max
from fs_lap_env.sim import layout as lay
from fs_lap_env.sim.controllers import reference_pedals

PRESETS = ["ojaswat2020", "ojaswat2020_consistent"]

# How much faster than the QSS lap any finished lap may be, relative to the QSS lap time.
# The QSS lap is the optimum of the continuous problem; the time-stepped env can only beat it
# through integration error. Measured (default dt 0.05 s, 2 sub-steps, fb2020_endurance):
#   * reference agent (never over a cap): +0.353 % (ojaswat2020), +0.122 % (consistent),
#     and +0.030 % / +0.033 % at dt 0.01 s: time stepping only ever makes the lap slower;
#   * a "tolerance cheater" (overspeed="terminate") that aims 1.99 % over every cap, i.e.
#     just inside the 2 % crash tolerance, and is scrubbed back to the cap for free:
#     +0.113 % (ojaswat2020) and -0.065 % (consistent) at dt 0.05 s, but -0.057 % and
#     -0.154 % at dt 0.01 s;
#   * overspeed="penalty" agents (full throttle, bang-bang, reference +0.05): -1.1 % (ojaswat2020,
#     full throttle) down to -6.4 % (consistent, full throttle): the scrub back to the cap acts
#     as an infinitely strong brake, so overspeeding buys lap time (reported as a bug).
# 0.1 % covers the time-step error at the default step (margin 0.035 % to the tightest
# legitimate-mode case, the consistent car's tolerance cheater at dt 0.05 s). The penalty-mode
# and fine-step cheater cases below fail against it: those are the bugs, not the bound.
QSS_ERROR_BOUND_REL = 1e-3

# a short closed track with straights to accelerate on and corners to brake for
SMALL_TRACK = track_from_segments("small", [
    {"type": "straight", "length_m": 60.0}, {"type": "arc", "radius_m": 12.0, "length_m": 25.0},
    {"type": "straight", "length_m": 40.0}, {"type": "arc", "radius_m": 30.0, "length_m": 40.0},
    {"type": "straight", "length_m": 20.0}, {"type": "arc", "radius_m": 8.0, "length_m": 15.0},
], closed=True)

INFO_KEYS = {"s_m", "distance_m", "v_m_s", "lap_time_s", "segment", "v_lim_m_s",
             "overspeed_m_s", "is_success", "rewards"}
LAP_KEYS = {"finished", "crashed", "lap_time_s", "qss_lap_time_s", "ratio_to_qss",
            "distance_m", "overspeed_steps", "max_overspeed_m_s", "start_s_m"}


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------

def same(a, b) -> bool:
    """Exact equality of nested data (dicts, lists, arrays, floats), NaN equal to NaN."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def run_episode(env, policy, seed=None, options=None, max_steps=1_000_000):
    """Run one episode; policy(env, k) -> action. Returns (steps, final info)."""
    obs, info = env.reset(seed=seed, options=options)
    steps = []
    for k in range(max_steps):
        obs, r, term, trunc, info = env.step(policy(env, k))
        steps.append((obs, r, term, trunc, info))
        if term or trunc:
            break
    return steps, info


def ref_policy(env, k):
    return env.unwrapped.reference_action()


def const_policy(pedal):
    return lambda env, k: np.array([pedal], dtype=np.float32)


def check_obs(env, obs):
    space = env.observation_space
    assert obs.dtype == np.float32
    assert obs.shape == space.shape
    assert np.all(np.isfinite(obs)), obs
    assert obs in space, (obs, space.low, space.high)


def check_info(info):
    assert INFO_KEYS <= info.keys(), INFO_KEYS - info.keys()
    assert isinstance(info["segment"], str)
    assert isinstance(info["is_success"], bool)
    assert info["overspeed_m_s"] >= 0.0
    assert set(info["rewards"]) == {"progress", "time", "overspeed", "crash"}


# ---------------------------------------------------------------------------
# Checkers (no warnings)
# ---------------------------------------------------------------------------

CHECK_CONFIGS = [
    {},
    {"track": "skidpad", "random_start": True, "privileged_qss": True,
     "observe_lap_fraction": True, "vehicle": "ojaswat2020_consistent"},
    {"track": "acceleration", "overspeed": "penalty", "progress_reward": "distance"},
]


@pytest.mark.parametrize("env_id", ["FSLap-v0", "FSLapDiscrete-v0"])
@pytest.mark.parametrize("kwargs", CHECK_CONFIGS, ids=["default", "skidpad-options", "accel-open"])
def test_gymnasium_check_env_without_warnings(env_id, kwargs):
    from gymnasium.utils.env_checker import check_env

    # made through gymnasium.make so the checker has a spec and also tries the render modes
    env = gym.make(env_id, **kwargs).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)
    env = gym.make(env_id, render_mode="rgb_array", **kwargs).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)


@pytest.mark.parametrize("cls", [FSLapEnv, FSLapDiscreteEnv])
def test_sb3_check_env_without_warnings(cls):
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(cls(track="skidpad"), warn=True)
        check_env(cls(), warn=True)


def test_passive_checker_silent_over_whole_episodes():
    """gymnasium.make's PassiveEnvChecker raises nothing over episodes that end every way."""
    env = gym.make("FSLap-v0", track="skidpad")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _, info = run_episode(env, ref_policy, seed=0)  # finishes
        assert info["is_success"]
        crash_env = gym.make("FSLap-v0", track=SMALL_TRACK)
        _, info = run_episode(crash_env, const_policy(1.0))  # crashes
        assert info["lap"]["crashed"]
        _, info = run_episode(env, const_policy(-1.0))  # stops: truncated
        assert not info["lap"]["finished"]


# ---------------------------------------------------------------------------
# Registration
# ---------------------------------------------------------------------------

def test_registered_ids_make_the_envs():
    env = gym.make("FSLap-v0", track="skidpad", vehicle="ojaswat2020_consistent")
    assert isinstance(env.unwrapped, FSLapEnv)
    assert env.unwrapped.engine.track.name == "skidpad"
    assert env.unwrapped.engine.vehicle.name == "ojaswat2020_consistent"
    assert env.spec.id == "FSLap-v0"
    d = gym.make("FSLapDiscrete-v0", track="skidpad")
    assert isinstance(d.unwrapped, FSLapDiscreteEnv)
    assert isinstance(d.action_space, gym.spaces.Discrete)
    obs, info = env.reset(seed=0)
    assert obs in env.observation_space


def test_module_id_in_fresh_interpreter():
    """gymnasium.make("fs_lap_env:FSLap-v0") with no import of ours (Gymnasium 1.x form)."""
    code = (
        "import sys, gymnasium as gym\n"
        "assert 'fs_lap_env' not in sys.modules\n"
        "env = gym.make('fs_lap_env:FSLap-v0', track='skidpad')\n"
        "obs, info = env.reset(seed=0)\n"
        "obs, r, te, tr, info = env.step(env.action_space.sample())\n"
        "assert type(env.unwrapped).__name__ == 'FSLapEnv'\n"
        "assert obs in env.observation_space\n"
        "d = gym.make('fs_lap_env:FSLapDiscrete-v0', track='skidpad')\n"
        "d.reset(seed=0); d.step(0)\n"
        "v = gym.make_vec('fs_lap_env:FSLap-v0', num_envs=2, vectorization_mode='vector_entry_point',"
        " track='skidpad')\n"
        "assert type(v).__name__ == 'FSLapVectorEnv', type(v)\n"
        "print('OK')\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().endswith("OK")


# ---------------------------------------------------------------------------
# Determinism
# ---------------------------------------------------------------------------

def _trajectory(seed, n_steps=150, action_seed=5, **kwargs):
    env = FSLapEnv(track="skidpad", random_start=True, **kwargs)
    rng = np.random.default_rng(action_seed)
    out = [env.reset(seed=seed)]
    for _ in range(n_steps):
        step = env.step(rng.uniform(-1, 1, 1).astype(np.float32))
        out.append(step)
        if step[2] or step[3]:
            out.append(env.reset())
    return out


def test_same_seed_same_trajectory():
    a = _trajectory(11)
    b = _trajectory(11)
    assert same(a, b)


def test_different_seeds_differ():
    a = _trajectory(11, n_steps=5)
    b = _trajectory(12, n_steps=5)
    assert not np.array_equal(a[0][0], b[0][0])  # different random start
    assert a[0][1]["s_m"] != b[0][1]["s_m"]


def test_seeded_reset_sequence_reproducible():
    """reset(seed) then unseeded resets draw the same starts again."""
    env = FSLapEnv(track="skidpad", random_start=True)
    first = [env.reset(seed=3)[1]["s_m"]] + [env.reset()[1]["s_m"] for _ in range(4)]
    again = [env.reset(seed=3)[1]["s_m"]] + [env.reset()[1]["s_m"] for _ in range(4)]
    assert first == again
    assert len(set(first)) == 5
    # random_start: speed within random_start_speed × QSS speed
    for _ in range(20):
        _, info = env.reset()
        v_qss = float(env.qss.speed_at(info["s_m"]))
        assert 0.5 * v_qss - 1e-9 <= info["v_m_s"] <= 1.0 * v_qss + 1e-9


# ---------------------------------------------------------------------------
# Actions: NaN refused, ±inf and out of range clipped
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("bad", [math.nan, np.float32("nan"), np.array([np.nan], dtype=np.float32),
                                 [math.nan], np.array([[np.nan]])])
def test_nan_action_is_refused_and_leaves_state_untouched(bad):
    env = FSLapEnv(track="skidpad")
    ref = FSLapEnv(track="skidpad")
    env.reset(seed=0)
    ref.reset(seed=0)
    env.step([0.3])
    ref.step([0.3])
    with pytest.raises(InputError, match="NaN"):
        env.step(bad)
    assert same(env.step([0.7]), ref.step([0.7]))


@pytest.mark.parametrize("action, clipped", [
    (math.inf, 1.0), (-math.inf, -1.0), (np.array([np.inf], dtype=np.float32), 1.0),
    (np.array([-np.inf], dtype=np.float32), -1.0), (5.0, 1.0), (-3.5, -1.0),
    (np.array([1.0001], dtype=np.float32), 1.0), (np.array([[2.0]]), 1.0), ([-7], -1.0),
    (np.float64(1e300), 1.0),
])
def test_out_of_range_and_inf_actions_are_clipped(action, clipped):
    a = FSLapEnv(track="skidpad", overspeed="penalty")
    b = FSLapEnv(track="skidpad", overspeed="penalty")
    a.reset(seed=0)
    b.reset(seed=0)
    for _ in range(30):
        sa = a.step(action)
        sb = b.step(np.array([clipped], dtype=np.float32))
        assert same(sa, sb)
        check_obs(a, sa[0])


@pytest.mark.parametrize("bad", [np.zeros(2), [0.1, 0.2], np.zeros((1, 2))])
def test_wrong_action_shape_is_refused(bad):
    env = FSLapEnv(track="skidpad")
    env.reset(seed=0)
    with pytest.raises(InputError, match="expected 1 pedal"):
        env.step(bad)


def test_pedal_extremes_follow_the_envelope():
    """+1 accelerates at a⁺, 0 coasts, -1 brakes at a⁻: ordered speeds after one step."""
    speeds = {}
    for pedal in (-1.0, -0.5, 0.0, 0.5, 1.0):
        env = FSLapEnv(track="acceleration", overspeed="penalty")
        env.reset(options={"s_m": 70.0, "v_m_s": 15.0})  # (below the QSS speed there)
        speeds[pedal] = env.step([pedal])[4]["v_m_s"]
    assert speeds[-1.0] < speeds[-0.5] < speeds[0.0] < speeds[0.5] < speeds[1.0]
    car = FSLapEnv(track="acceleration").engine.vehicle
    # coasting only loses to drag and rolling resistance: well under the braking rate
    assert 15.0 - speeds[0.0] < 0.2 * (15.0 - speeds[-1.0])
    assert speeds[-1.0] == pytest.approx(15.0 - 0.05 * float(car.decel_max(15.0)), rel=2e-2)


def test_discrete_env_maps_indices_to_levels_and_refuses_out_of_range():
    d = FSLapDiscreteEnv(track="skidpad")
    c = FSLapEnv(track="skidpad")
    assert d.action_space.n == 9
    d.reset(seed=0)
    c.reset(seed=0)
    for k in [8, 8, 4, 0, 3, np.int64(6), np.array(2), np.array([5])]:
        assert same(d.step(k), c.step(np.array([d.levels[int(np.asarray(k).reshape(-1)[0])]])))
    for bad in [-1, 9, 100, np.int64(-3)]:
        with pytest.raises(InputError, match="outside"):
            d.step(bad)
    with pytest.raises(InputError):
        FSLapDiscreteEnv(track="skidpad", levels=[0.0, 2.0])
    custom = FSLapDiscreteEnv(track="skidpad", levels=[-1.0, 1.0])
    assert custom.action_space.n == 2


# ---------------------------------------------------------------------------
# Observations inside the space for any action
# ---------------------------------------------------------------------------

any_pedal = st.one_of(
    st.floats(-1.0, 1.0, width=32),
    st.floats(allow_nan=False, allow_infinity=True),
    st.sampled_from([math.inf, -math.inf, 1.0, -1.0, 0.0]),
)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    pedals=st.lists(any_pedal, min_size=1, max_size=40),
    track=st.sampled_from(["skidpad", "acceleration"]),
    vehicle=st.sampled_from(PRESETS),
    overspeed=st.sampled_from(["terminate", "penalty"]),
    flags=st.tuples(st.booleans(), st.booleans(), st.booleans()),
    seed=st.integers(0, 2**31 - 1),
)
def test_observations_finite_and_in_space_for_any_action(pedals, track, vehicle, overspeed, flags, seed):
    env = _env_cached(track, vehicle, overspeed, *flags)
    obs, info = env.reset(seed=seed)
    check_obs(env, obs)
    for k in range(200):
        obs, r, term, trunc, info = env.step(np.array([pedals[k % len(pedals)]]))
        check_obs(env, obs)
        check_info(info)
        assert math.isfinite(r)
        if term or trunc:
            assert LAP_KEYS <= info["lap"].keys()
            obs, info = env.reset()
            check_obs(env, obs)


_ENV_CACHE: dict = {}


def _env_cached(track, vehicle, overspeed, random_start, privileged, lapfrac):
    key = (track, vehicle, overspeed, random_start, privileged, lapfrac)
    if key not in _ENV_CACHE:
        _ENV_CACHE[key] = FSLapEnv(track=track, vehicle=vehicle, overspeed=overspeed,
                                   random_start=random_start, privileged_qss=privileged,
                                   observe_lap_fraction=lapfrac)
    return _ENV_CACHE[key]


def test_observations_in_space_from_extreme_reset_states():
    """Fastest allowed start speed (the QSS speed there), and a standstill."""
    env = FSLapEnv(track="skidpad", privileged_qss=True, observe_lap_fraction=True, overspeed="penalty")
    for s in np.linspace(0.0, env.engine.track.length_m * 0.999, 7):
        for v in (0.0, float(env.qss.speed_at(s))):
            obs, _ = env.reset(options={"s_m": float(s), "v_m_s": float(v)})
            check_obs(env, obs)
            for pedal in (1.0, -1.0, 0.0):
                obs, *_ = env.step([pedal])
                check_obs(env, obs)


@pytest.mark.parametrize("pedals", [[-1.0], [1.0, -1.0], [0.3, -0.2, -1.0]])
def test_clock_runs_a_full_step_when_the_car_stops(pedals):
    """Braking to a standstill inside a sub-step must not stop the episode clock early."""
    env = FSLapEnv(track="skidpad")
    env.reset(options={"v_m_s": 1.0})
    for k in range(40):
        _, r, term, trunc, info = env.step([pedals[k % len(pedals)]])
        assert info["lap_time_s"] == pytest.approx((k + 1) * 0.05, abs=1e-9), (k, info["v_m_s"])
        assert info["rewards"]["time"] == pytest.approx(-0.05, abs=1e-12)


def test_stop_and_go_is_truncated_at_the_time_limit():
    """The env's own time limit ends every episode within time_limit / dt steps."""
    env = FSLapEnv(track="skidpad")
    limit_steps = math.ceil(env.engine.time_limit_s / env.engine.config.dt_s)
    steps, info = run_episode(env, lambda e, k: [1.0 if k % 2 else -1.0], seed=0,
                              max_steps=limit_steps + 1)
    assert steps[-1][3], (len(steps), info["lap_time_s"], env.engine.time_limit_s)
    assert len(steps) <= limit_steps + 1


# ---------------------------------------------------------------------------
# Wrappers, rendering, pickling
# ---------------------------------------------------------------------------

def test_record_episode_statistics():
    env = gym.wrappers.RecordEpisodeStatistics(gym.make("FSLap-v0", track="skidpad"))
    steps, info = run_episode(env, ref_policy, seed=0)
    assert info["is_success"]
    ep = info["episode"]
    assert ep["l"] == len(steps)
    assert ep["r"] == pytest.approx(sum(s[1] for s in steps), abs=1e-9)


def test_normalize_observation():
    env = gym.wrappers.NormalizeObservation(gym.make("FSLap-v0", track="skidpad", random_start=True))
    env.reset(seed=0)
    obs_seen = []
    for k in range(120):
        obs, r, term, trunc, info = env.step(env.unwrapped.reference_action())
        assert obs.shape == env.observation_space.shape
        assert np.all(np.isfinite(obs))
        obs_seen.append(obs)
        if term or trunc:
            env.reset()
    # the running statistics are being applied: normalised obs are centred, unlike the raw ones
    assert np.abs(np.mean(obs_seen, axis=0)).max() < 3.0
    assert env.obs_rms.count > 100


def test_time_limit_truncates():
    env = gym.wrappers.TimeLimit(FSLapEnv(track="fb2020_endurance"), max_episode_steps=25)
    steps, info = run_episode(env, ref_policy, seed=0)
    assert len(steps) == 25
    assert steps[-1][3] and not steps[-1][2]
    # also through gymnasium.make's max_episode_steps
    env = gym.make("FSLap-v0", track="skidpad", max_episode_steps=7)
    steps, _ = run_episode(env, const_policy(-1.0), seed=0)
    assert len(steps) == 7 and steps[-1][3]


def test_env_truncates_at_its_own_time_limit():
    env = FSLapEnv(track="skidpad")  # time_limit_factor 3: truncation at 3 × QSS lap
    steps, info = run_episode(env, const_policy(-1.0), seed=0)
    assert steps[-1][3] and not steps[-1][2]
    assert info["lap_time_s"] >= 3 * env.qss.lap_time_s
    assert info["lap_time_s"] < 3 * env.qss.lap_time_s + env.engine.config.dt_s + 1e-9
    assert info["v_m_s"] == 0.0  # full braking stops the car, which then stays put
    assert not info["is_success"] and not info["lap"]["finished"]
    assert math.isnan(info["lap"]["lap_time_s"])


def test_render_rgb_array():
    for track in ("skidpad", "fb2020_endurance", "acceleration"):
        env = FSLapEnv(track=track, render_mode="rgb_array")
        env.reset(seed=0)
        frame0 = env.render()
        for _ in range(10):
            env.step([1.0])
        frame = env.render()
        for f in (frame0, frame):
            assert isinstance(f, np.ndarray) and f.dtype == np.uint8
            assert f.ndim == 3 and f.shape[2] == 3 and f.shape[0] > 50 and f.shape[1] > 50
        assert frame.shape == frame0.shape
        assert not np.array_equal(frame, frame0)  # the car moved
        assert frame.std() > 0
        env.close()


def test_render_without_mode_warns_and_returns_none():
    env = FSLapEnv(track="skidpad")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None
    with pytest.raises(InputError):
        FSLapEnv(track="skidpad", render_mode="svg")


def test_record_video_writes_mp4(tmp_path):
    pytest.importorskip("moviepy")
    folder = tmp_path / "video"
    env = gym.make("FSLap-v0", track="skidpad", render_mode="rgb_array", max_episode_steps=40)
    env = gym.wrappers.RecordVideo(env, str(folder), episode_trigger=lambda k: k == 0,
                                   disable_logger=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        steps, _ = run_episode(env, ref_policy, seed=0)
        env.close()
    assert len(steps) == 40
    videos = list(folder.glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


def test_pickle_round_trip_continues_identically():
    env = FSLapEnv(track="skidpad", random_start=True, overspeed="penalty")
    env.reset(seed=4)
    for _ in range(17):
        env.step([0.6])
    clone = pickle.loads(pickle.dumps(env))
    assert isinstance(clone, FSLapEnv)
    rng = np.random.default_rng(0)
    for _ in range(200):
        a = rng.uniform(-1, 1, 1)
        sa, sb = env.step(a), clone.step(a)
        assert same(sa, sb)
        if sa[2] or sa[3]:
            assert same(env.reset(), clone.reset())  # the generator state was carried too
    # made through gymnasium (wrappers) and after rendering
    made = gym.make("FSLap-v0", track="skidpad", render_mode="rgb_array")
    made.reset(seed=0)
    made.step([1.0])
    made.render()
    clone = pickle.loads(pickle.dumps(made))
    assert same(clone.step([0.5]), made.step([0.5]))


# ---------------------------------------------------------------------------
# Reward
# ---------------------------------------------------------------------------

def _components_sum(info):
    return sum(info["rewards"].values())


@pytest.mark.parametrize("track, vehicle", [("skidpad", "ojaswat2020"),
                                            ("fb2020_endurance", "ojaswat2020_consistent")])
@pytest.mark.parametrize("progress", ["qss_time", "distance"])
def test_clean_flying_lap_return_is_qss_minus_lap_time(track, vehicle, progress):
    env = FSLapEnv(track=track, vehicle=vehicle, progress_reward=progress)
    steps, info = run_episode(env, ref_policy, seed=0)
    lap = info["lap"]
    assert info["is_success"] and lap["finished"] and lap["overspeed_steps"] == 0
    assert lap["start_s_m"] == 0.0
    ret = sum(s[1] for s in steps)
    assert ret == pytest.approx(env.qss.lap_time_s - lap["lap_time_s"], abs=1e-6)
    assert ret < 0  # slower than the optimum
    for s in steps:
        assert s[1] == pytest.approx(_components_sum(s[4]), abs=1e-12)
    assert lap["ratio_to_qss"] == pytest.approx(lap["lap_time_s"] / env.qss.lap_time_s)


def test_return_with_overspeed_penalties():
    """Penalty mode: return = T_qss − T_lap − w · Σ excess, exactly."""
    env = FSLapEnv(track="skidpad", overspeed="penalty", overspeed_weight=0.7)
    policy = lambda e, k: np.clip(e.reference_action() + 0.3, -1, 1)  # noqa: E731
    steps, info = run_episode(env, policy, seed=0)
    assert info["lap"]["finished"]
    excess = [s[4]["overspeed_m_s"] for s in steps]
    assert sum(e > 0 for e in excess) == info["lap"]["overspeed_steps"] > 0
    assert max(excess) == info["lap"]["max_overspeed_m_s"]
    ret = sum(s[1] for s in steps)
    expect = env.qss.lap_time_s - info["lap"]["lap_time_s"] - 0.7 * sum(excess)
    assert ret == pytest.approx(expect, abs=1e-6)
    for s in steps:
        assert s[1] == pytest.approx(_components_sum(s[4]), abs=1e-12)
        assert s[4]["rewards"]["overspeed"] == pytest.approx(-0.7 * s[4]["overspeed_m_s"])


def test_return_falls_as_lap_time_rises():
    """Clean laps: a slower lap (less pedal) has the lower return, one for one."""
    env = FSLapEnv(track=SMALL_TRACK)
    results = []
    for scale in (1.0, 0.8, 0.6):
        # the reference with its throttle capped at `scale`: brakes as it must, accelerates less
        steps, info = run_episode(env, lambda e, k: e.reference_action(throttle_cap=scale), seed=0)
        assert info["is_success"] and info["lap"]["overspeed_steps"] == 0
        results.append((info["lap"]["lap_time_s"], sum(s[1] for s in steps)))
    times, returns = zip(*results)
    assert times[0] < times[1] < times[2]
    assert returns[0] > returns[1] > returns[2]
    for t, r in results:
        assert r == pytest.approx(env.qss.lap_time_s - t, abs=1e-6)


def test_crash_terminates_with_penalty():
    env = FSLapEnv(track="fb2020_endurance", overspeed="terminate")
    steps, info = run_episode(env, const_policy(1.0), seed=0)
    obs, r, term, trunc, info = steps[-1]
    assert term and not trunc
    assert not info["is_success"]
    assert info["lap"]["crashed"] and not info["lap"]["finished"]
    # the crash costs crash_penalty_s plus the QSS time still to go (issue 7 §1 bug 8)
    left = env.qss.lap_time_s - float(env.qss.time_at(info["s_m"]))
    assert info["rewards"]["crash"] == pytest.approx(-env.engine.config.crash_penalty_s - left, abs=0.01)
    assert r == pytest.approx(_components_sum(info), abs=1e-12)
    assert r < -20.0
    assert info["overspeed_m_s"] > env.engine.config.overspeed_tolerance * info["v_lim_m_s"]
    for s in steps[:-1]:
        assert s[4]["rewards"]["crash"] == 0.0 and not s[2]
    check_obs(env, obs)
    # the same car with overspeed="penalty" never crashes
    pen = FSLapEnv(track="fb2020_endurance", overspeed="penalty")
    steps, info = run_episode(pen, const_policy(1.0), seed=0)
    assert all(s[4]["rewards"]["crash"] == 0.0 for s in steps)
    assert not info["lap"]["crashed"]


def test_overspeed_check_covers_the_whole_step():
    """A corner shorter than one step's travel still catches a too-fast car."""
    short = track_from_segments("short", [{"type": "straight", "length_m": 60.0},
                                          {"type": "arc", "radius_m": 8.0, "length_m": 0.3},
                                          {"type": "straight", "length_m": 60.0}], closed=True)
    env = FSLapEnv(track=short, dt_s=0.2, substeps=2, overspeed="penalty")  # the longest sub-step
    cap = float(env.engine.piece_cap.min())
    env.reset(options={"s_m": 58.0})
    # faster than any reset allows (the QSS speed there): set in the car's state row
    env._states[0, lay.ST_V] = 2 * cap
    _, r, _, _, info = env.step([1.0])  # the second sub-step travels > 1.8 m, right over the 0.3 m arc
    assert info["s_m"] > 60.3 + 1.0
    assert info["overspeed_m_s"] >= cap * 0.99
    assert info["rewards"]["overspeed"] < 0


# ---------------------------------------------------------------------------
# reset options
# ---------------------------------------------------------------------------

def test_reset_options_set_start_position_and_speed():
    env = FSLapEnv(track="fb2020_endurance")
    obs, info = env.reset(options={"s_m": 123.0, "v_m_s": 7.5})
    assert info["s_m"] == 123.0 and info["v_m_s"] == 7.5 and info["lap_time_s"] == 0.0
    assert obs[0] == pytest.approx(7.5 / env.engine.v_scale, rel=1e-6)
    assert info["segment"] == env.engine.track.section_at(123.0).name
    _, _, _, _, info = env.step([0.0])
    assert 123.0 < info["s_m"] < 123.0 + 7.5 * 0.05 + 1e-9
    # one of the two only; the other from the default rule
    _, info = env.reset(options={"s_m": 500.0})
    assert info["v_m_s"] == pytest.approx(float(env.qss.speed_at(500.0)))
    _, info = env.reset(options={"v_m_s": 3.0})
    assert info["s_m"] == 0.0 and info["v_m_s"] == 3.0
    # the options win over random_start
    rnd = FSLapEnv(track="skidpad", random_start=True)
    _, info = rnd.reset(seed=1, options={"s_m": 10.0, "v_m_s": 2.0})
    assert (info["s_m"], info["v_m_s"]) == (10.0, 2.0)


def test_default_starts():
    flying = FSLapEnv(track="skidpad")
    _, info = flying.reset(seed=0)
    assert info["s_m"] == 0.0 and info["v_m_s"] == pytest.approx(float(flying.qss.speed_at(0.0)))
    assert info["v_m_s"] > 0
    standing = FSLapEnv(track="acceleration")
    assert standing.engine.start == "standing"
    _, info = standing.reset(seed=0)
    assert info["v_m_s"] == 0.0
    steps, info = run_episode(standing, const_policy(1.0), seed=0)
    assert info["is_success"]  # flat out down the straight: no cap to exceed
    # equal to the QSS run up to the QSS grid's own error (0.05 m grid: the env's flat-out run
    # converges to 9.1008637 s as dt -> 0, the QSS gives 9.1008719 s at 0.05 m, 9.1008638 s at 2 mm)
    q = standing.qss.lap_time_s
    assert q * (1 - 1e-5) <= info["lap"]["lap_time_s"] <= q * (1 + 1e-5)


def test_reference_agent_drives_the_acceleration_run():
    """The reference controller on an open, flat-out straight (its braking envelope is inf)."""
    standing = FSLapEnv(track="acceleration")
    standing.reset(seed=0)
    assert standing.reference_action()[0] == 1.0
    steps, info = run_episode(standing, ref_policy, seed=0)
    assert info["is_success"]
    # ≥ the QSS up to the QSS grid's own error on this run (see the test above: ~1e-6 relative)
    q = standing.qss.lap_time_s
    assert q * (1 - 1e-5) <= info["lap"]["lap_time_s"] <= q * 1.01


def test_lap_from_an_offset_start():
    env = FSLapEnv(track="skidpad")
    s0 = 20.0
    steps, info = run_episode(env, ref_policy, options={"s_m": s0})
    assert info["is_success"]
    assert info["lap"]["start_s_m"] == s0
    assert info["lap"]["distance_m"] == pytest.approx(env.engine.track.length_m, abs=1e-9)
    assert info["s_m"] == pytest.approx(s0, abs=1e-6)
    assert math.isnan(info["lap"]["ratio_to_qss"])  # not a lap from the line


@pytest.mark.parametrize("options, match", [
    ({"speed": 3.0}, "unknown"),
    ({"s_m": 1.0, "x": 0}, "unknown"),
    ({"s_m": -0.1}, "s_m"),
    ({"s_m": 57.4}, "s_m"),  # skidpad is 57.334 m long
    ({"s_m": math.nan}, "s_m"),
    ({"s_m": math.inf}, "s_m"),
    ({"v_m_s": -1.0}, "v_m_s"),
    ({"v_m_s": 1e4}, "v_m_s"),
    ({"v_m_s": math.nan}, "v_m_s"),
    ({"v_m_s": math.inf}, "v_m_s"),
])
def test_bad_reset_options_refused(options, match):
    env = FSLapEnv(track="skidpad")
    with pytest.raises(InputError, match=match):
        env.reset(options=options)


@pytest.mark.parametrize("kwargs", [{"dt_s": 0.0}, {"dt_s": -1}, {"substeps": 0}, {"laps": 0},
                                    {"overspeed": "ignore"}, {"preview_m": [5.0, 2.0]},
                                    {"random_start_speed": (1.0, 0.5)}, {"time_limit_factor": 1.0},
                                    {"track": "acceleration", "laps": 2},
                                    {"progress_reward": "speed"}])
def test_bad_arguments_refused(kwargs):
    with pytest.raises(InputError):
        FSLapEnv(**{"track": "skidpad", **kwargs})


# ---------------------------------------------------------------------------
# Consistency with the QSS
# ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def fb_envs():
    """fb2020_endurance envs, built once per (vehicle, overspeed, dt_s)."""
    cache = {}

    def get(vehicle, overspeed="terminate", dt_s=0.05):
        key = (vehicle, overspeed, dt_s)
        if key not in cache:
            cache[key] = FSLapEnv(track="fb2020_endurance", vehicle=vehicle, overspeed=overspeed,
                                  dt_s=dt_s)
        return cache[key]

    return get


@pytest.mark.parametrize("vehicle, upper", [("ojaswat2020", 0.005), ("ojaswat2020_consistent", 0.003)])
def test_reference_agent_lap_close_to_qss(fb_envs, vehicle, upper):
    env = fb_envs(vehicle)
    steps, info = run_episode(env, ref_policy, seed=0)
    lap = info["lap"]
    assert lap["finished"] and not lap["crashed"] and lap["overspeed_steps"] == 0
    q = env.qss.lap_time_s
    assert q <= lap["lap_time_s"] <= q * (1 + upper)
    assert sum(s[1] for s in steps) == pytest.approx(q - lap["lap_time_s"], abs=1e-6)


def scaled_brake_envelope(qss, p, factor):
    """The QSS braking envelope to every cap × factor (same Heun scheme as the QSS solver)."""
    s, kap = qss.s_m, qss.kappa
    w = (qss.cap_m_s * factor) ** 2
    wn = w.copy()
    for _sweep in range(2):  # closed track: the second sweep carries the wrap-around
        wn[-1] = min(wn[-1], wn[0])
        for i in range(len(s) - 2, -1, -1):
            ds = s[i + 1] - s[i]
            a1 = decel_max(math.sqrt(wn[i + 1]), kap[i], p)
            a2 = decel_max(math.sqrt(wn[i + 1] + 2 * a1 * ds), kap[i], p)
            wn[i] = min(w[i], wn[i + 1] + (a1 + a2) * ds)
    return np.ascontiguousarray(np.sqrt(wn))


def tolerance_cheater(factor):
    """The env's own QSS-following controller aimed at every cap × factor (just under the
    crash tolerance): it enters corners too fast on purpose and relies on the scrub."""
    cache = {}

    def policy(env, k):
        e = env.unwrapped.engine
        if id(e) not in cache:
            cache[id(e)] = (scaled_brake_envelope(e.qss, e.p, factor), e.piece_cap * factor)
        envelope, caps = cache[id(e)]
        out = np.empty(1)
        reference_pedals(env.unwrapped._states, e.cfg, e.piece_s, e.piece_kappa, caps,
                         e.car_table(env.unwrapped._states), e.qss_s, envelope, 1e-4, out)
        return out.astype(np.float32)

    return policy


def test_scaled_envelope_helper_matches_qss():
    """The cheater's envelope at factor 1 is exactly the QSS braking envelope."""
    for vehicle in PRESETS:
        env = FSLapEnv(track="skidpad", vehicle=vehicle)
        got = scaled_brake_envelope(env.qss, env.engine.p, 1.0)
        np.testing.assert_allclose(got, env.qss.v_brake_envelope_m_s, rtol=1e-12)


def _bang_bang(on, off):
    return lambda env, k: np.array([1.0 if k % (on + off) < on else -1.0], dtype=np.float32)


def _random_bang(p_throttle, seed=0):
    rng = np.random.default_rng(seed)
    return lambda env, k: np.array([1.0 if rng.random() < p_throttle else -1.0], dtype=np.float32)


def _ref_plus(delta):
    return lambda env, k: np.clip(env.unwrapped.reference_action() + delta, -1, 1)


def _ref_noise(lo, hi, seed=0):
    rng = np.random.default_rng(seed)
    return lambda env, k: np.clip(env.unwrapped.reference_action() + rng.uniform(lo, hi), -1, 1)


def _ref_sign():
    """Only ±1: full throttle unless the reference asks for real braking."""
    return lambda env, k: np.array([1.0 if env.unwrapped.reference_action()[0] > -0.5 else -1.0],
                                   dtype=np.float32)


# (id, policy factory, overspeed mode, dt_s, must the lap finish?)
ADVERSARIES = [
    ("full-throttle-penalty", lambda: const_policy(1.0), "penalty", 0.05, True),
    ("ref+0.05-penalty", lambda: _ref_plus(0.05), "penalty", 0.05, True),
    ("ref+noise-penalty", lambda: _ref_noise(-0.3, 0.1), "penalty", 0.05, True),
    ("bang-bang-40/1-penalty", lambda: _bang_bang(40, 1), "penalty", 0.05, False),
    ("bang-bang-20/2-penalty", lambda: _bang_bang(20, 2), "penalty", 0.05, False),
    ("random-bang-0.97-penalty", lambda: _random_bang(0.97), "penalty", 0.05, False),
    ("ref-sign-bang-bang-penalty", _ref_sign, "penalty", 0.05, True),
    ("random-uniform-penalty", lambda: _ref_noise(-2.0, 2.0), "penalty", 0.05, False),
    ("tolerance-cheater-terminate", lambda: tolerance_cheater(1.0199), "terminate", 0.05, True),
    ("tolerance-cheater-terminate-dt0.01", lambda: tolerance_cheater(1.0199), "terminate", 0.01, True),
    ("ref+0.05-terminate", lambda: _ref_plus(0.05), "terminate", 0.05, False),
]


@pytest.mark.parametrize("vehicle", PRESETS)
@pytest.mark.parametrize("name, make_policy, overspeed, dt_s, must_finish", ADVERSARIES,
                         ids=[a[0] for a in ADVERSARIES])
def test_no_agent_beats_the_qss_lap(fb_envs, vehicle, name, make_policy, overspeed, dt_s, must_finish):
    env = fb_envs(vehicle, overspeed, dt_s)
    steps, info = run_episode(env, make_policy(), seed=0)
    lap = info["lap"]
    if must_finish:
        assert lap["finished"], lap
    q = env.qss.lap_time_s
    if lap["finished"]:
        gain = 1 - lap["lap_time_s"] / q
        assert lap["lap_time_s"] >= q * (1 - QSS_ERROR_BOUND_REL), (
            f"{name}: lap {lap['lap_time_s']:.4f} s beats the QSS lap {q:.4f} s by {100 * gain:.3f} % "
            f"(bound {100 * QSS_ERROR_BOUND_REL} %), overspeed steps {lap['overspeed_steps']}")


@pytest.mark.parametrize("vehicle", PRESETS)
@pytest.mark.parametrize("dt_s", [0.05, 0.1])
def test_full_throttle_in_a_steady_corner_does_not_beat_qss(vehicle, dt_s):
    """Default settings (overspeed="terminate"): flat out round the skidpad circle.

    Each sub-step accelerates past the cap (by less than the crash tolerance) and is scrubbed
    back at its end, so the car must not cover the circle faster than at the cap itself.
    """
    env = FSLapEnv(track="skidpad", vehicle=vehicle, dt_s=dt_s)
    steps, info = run_episode(env, const_policy(1.0), seed=0)
    lap = info["lap"]
    assert lap["finished"] and not lap["crashed"]
    q = env.qss.lap_time_s
    assert lap["lap_time_s"] >= q * (1 - QSS_ERROR_BOUND_REL), (
        f"full throttle lap {lap['lap_time_s']:.5f} s vs QSS {q:.5f} s "
        f"({100 * (lap['lap_time_s'] / q - 1):+.3f} %), overspeed steps {lap['overspeed_steps']}")


# ---------------------------------------------------------------------------
# Property tests over random tracks and action sequences
# ---------------------------------------------------------------------------

segment = st.one_of(
    st.builds(lambda length: {"type": "straight", "length_m": length}, st.floats(5.0, 100.0)),
    st.builds(lambda r, length: {"type": "arc", "radius_m": r, "length_m": length},
              st.floats(5.0, 100.0), st.floats(5.0, 100.0)),
)
random_tracks = st.lists(segment, min_size=3, max_size=8)
# a pedal sequence (cycled), and whether it is added to the reference pedal or used raw
pedal_seqs = st.lists(st.floats(-1.0, 1.0), min_size=1, max_size=30)


def _full_brake_overspeed_from_start(env: FSLapEnv) -> float:
    """Largest overspeed [m/s] of full braking from the env's start (reset with seed 0) until the
    car stops or the episode ends: the time-stepping error the start on the envelope carries."""
    env.reset(seed=0)
    worst = 0.0
    for _ in range(100_000):
        _obs, _r, term, trunc, info = env.step(np.array([-1.0], dtype=np.float32))
        worst = max(worst, info["overspeed_m_s"])
        if term or trunc or info["v_m_s"] <= 0.0:
            break
    return worst


@settings(max_examples=35, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rows=random_tracks, pedals=pedal_seqs, mode=st.sampled_from(["raw", "ref+", "ref-scaled"]),
       vehicle=st.sampled_from(PRESETS), overspeed=st.sampled_from(["terminate", "penalty"]),
       dt_s=st.sampled_from([0.05, 0.1]))
# found by CI's fresh-example run: the start, on the envelope, 1.03 mm/s over a 5 m arc's cap
@example(rows=[{"type": "straight", "length_m": 19.0}, {"type": "arc", "radius_m": 5.0, "length_m": 5.0},
               {"type": "straight", "length_m": 26.0}], pedals=[0.0], mode="ref-scaled",
         vehicle="ojaswat2020_consistent", overspeed="terminate", dt_s=0.1)
# and a cautious driver as min(reference, 0.5), which the stepped dynamics near a cap punish (0.012 m/s)
@example(rows=[{"type": "arc", "radius_m": 6.0, "length_m": 30.0},
               {"type": "arc", "radius_m": 5.0, "length_m": 5.0}, {"type": "straight", "length_m": 5.0}],
         pedals=[0.0], mode="ref-scaled",
         vehicle="ojaswat2020_consistent", overspeed="terminate", dt_s=0.1)
# and the float32 action rounding up past the reference's boundary pedal (3.4e-8 m/s)
@example(rows=[{"type": "straight", "length_m": 5.546875},
               {"type": "straight", "length_m": 5.237211766596658},
               {"type": "straight", "length_m": 5.473243},
               {"type": "straight", "length_m": 29.528564772257923},
               {"type": "straight", "length_m": 100.0},
               {"type": "arc", "radius_m": 14.33279, "length_m": 5.0},
               {"type": "straight", "length_m": 41.53853002281886},
               {"type": "straight", "length_m": 99.14916778532657}],
         pedals=[1.0, 0.390625, 0.42857823384640814, 0.17581375290602774], mode="ref-scaled",
         vehicle="ojaswat2020", overspeed="terminate", dt_s=0.05)
def test_random_tracks_and_actions_invariants(rows, pedals, mode, vehicle, overspeed, dt_s):
    track = track_from_segments("random", rows, closed=True)
    env = FSLapEnv(track=track, vehicle=vehicle, overspeed=overspeed, dt_s=dt_s)
    obs, info = env.reset(seed=0)
    check_obs(env, obs)
    q = env.qss.lap_time_s
    prev_dist, prev_t, ret, excess_sum = 0.0, 0.0, 0.0, 0.0
    term = trunc = False
    for k in range(int(3.5 * q / dt_s) + 2):
        x = pedals[k % len(pedals)]
        if mode == "raw":
            a = np.array([x])
        elif mode == "ref+":
            a = env.reference_action() + 0.2 * x  # near-optimal, pushed both ways
        else:
            a = env.reference_action(throttle_cap=0.5 + 0.5 * abs(x))  # cautious: less throttle
        obs, r, term, trunc, info = env.step(a)
        check_obs(env, obs)
        check_info(info)
        assert info["v_m_s"] >= 0.0
        assert info["distance_m"] >= prev_dist  # never goes backwards
        assert 0.0 <= info["s_m"] < track.length_m
        prev_dist = info["distance_m"]
        ret += r
        excess_sum += info["overspeed_m_s"]
        assert r == pytest.approx(_components_sum(info), abs=1e-12)
        assert info["lap_time_s"] > prev_t
        prev_t = info["lap_time_s"]
        if term or trunc:
            break
    if not (term or trunc):
        # only possible while the clock loses time when the car stops (see
        # test_clock_runs_a_full_step_when_the_car_stops); nothing more to check then
        event(f"{mode}: not ended")
        return
    lap = info["lap"]
    assert LAP_KEYS <= lap.keys()
    assert info["is_success"] == (lap["finished"] and not lap["crashed"])
    event(f"{mode}: " + ("finished" if lap["finished"] else "crashed" if lap["crashed"] else "truncated"))
    if lap["finished"]:
        assert lap["distance_m"] == pytest.approx(track.length_m, abs=1e-6)
        # (a lap that crosses the line and leaves the track in the same step is a crash, not a
        # finished lap: issue 7 §1 bug 6)
        assert not lap["crashed"]
        assert ret == pytest.approx(q - lap["lap_time_s"] - 2.0 * excess_sum, abs=1e-6)
        # Every finished lap, in both overspeed modes, respects the QSS bound.
        assert lap["lap_time_s"] >= q * (1 - QSS_ERROR_BOUND_REL)
    if lap["crashed"]:
        assert math.isnan(lap["lap_time_s"]) and not info["is_success"]
    if mode == "ref-scaled":
        # The reference driver, its throttle capped or not, never overspeeds: it looks ahead, so no step
        # leaves it where the stepped car can no longer brake through (sim.controllers.brake_recoverable).
        # Only the start is not its choice: it is the QSS speed, on the exact braking envelope,
        # which stepped braking follows only up to its time-stepping error (hypothesis: 1.03 mm/s
        # into a 5 m arc after 19 m, consistent car, dt 0.1 s). Full braking from the start
        # measures that error; the driver may not exceed it.
        assert lap["finished"]
        assert lap["max_overspeed_m_s"] <= _full_brake_overspeed_from_start(env) + 1e-9
        assert lap["lap_time_s"] >= q


@pytest.mark.parametrize("vehicle", PRESETS)
@pytest.mark.parametrize("dt_s", [0.05, 0.1])
def test_reference_driver_never_overspeeds_on_generated_tracks(vehicle, dt_s):
    """The reference driver brakes through every corner under its cap on generated tracks.

    Seed 1 000 010 has a decreasing-radius turn (κ 0.080 then 0.142 1/m): at the first part's cap
    the combined grip leaves almost no braking, so the stepped car cannot follow the exact braking
    envelope, and a driver that only kept the end of each step under the envelope went 0.35 m/s
    over the tighter part's cap (consistent car, dt 0.1 s; 0.21 m/s at 0.05 s; 0.02–0.03 m/s on
    seeds 1 000 001, 1 000 002 and 1 000 009). Its look-ahead now keeps every step recoverable by
    the stepped car itself."""
    for seed in (1_000_001, 1_000_002, 1_000_009, 1_000_010):
        env = FSLapEnv(track="generated", track_seeds=(seed, seed + 1), vehicle=vehicle,
                       overspeed="penalty", dt_s=dt_s)
        env.reset(seed=0)
        for _ in range(100_000):
            _obs, _r, term, trunc, info = env.step(env.reference_action())
            if term or trunc:
                break
        lap = info["lap"]
        assert lap["finished"] and not lap["crashed"]
        assert lap["max_overspeed_m_s"] <= 1e-9, (seed, lap["max_overspeed_m_s"])
        assert lap["lap_time_s"] >= env.qss.lap_time_s


def test_reference_actions_round_down_to_float32():
    """The reference pedal sits on the boundary its checks accept; its float32 action never rounds
    above it (a rounding up overspent the boundary by 3.4e-8 m/s in a fresh hypothesis example)."""
    from fs_lap_env.sim.engine import pedal_actions_f32

    rng = np.random.default_rng(0)
    pedals = np.concatenate([rng.uniform(-1.0, 1.0, 10_000), [-1.0, 0.0, 1.0, 1 / 3]])
    for gain in (1.0, 2.0, 3.7):
        a = pedal_actions_f32(pedals, gain)
        assert a.dtype == np.float32
        assert np.all(a.astype(np.float64) <= pedals / gain)
        assert np.all(pedals / gain - a.astype(np.float64) <= np.spacing(np.abs(a)) * 1.0001)
