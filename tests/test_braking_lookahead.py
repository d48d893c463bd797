"""``braking_lookahead`` / ``throttle_lookahead``: the braking need one control step ahead, at the current
speed or after a full-throttle step (opt-in observation values)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import fs_lap_env  # noqa: F401  (registers the ids)
from conftest import assert_lockstep, corner_track, observe_at
from fs_lap_env.envs.lap import FSLapEnv
from fs_lap_env.models.vehicle import load_vehicle

CORNER = corner_track()


def test_lookahead_adds_one_last_value_and_keeps_the_dynamics():
    v0 = gym.make("FSLap-v0", track="fb2020_endurance", random_start=True).unwrapped
    v1 = gym.make("FSLap-v0", track="fb2020_endurance", random_start=True, braking_lookahead=True).unwrapped
    assert v1.observation_space.shape[0] == v0.observation_space.shape[0] + 1
    assert v1.engine.config.braking_lookahead and not v0.engine.config.braking_lookahead

    def check(o0, o1):
        assert np.array_equal(o0, o1[:-1])
        assert v1.observation_space.contains(o1)

    assert_lockstep(v0, v1, seed=4, steps=300, check=check)


@pytest.mark.parametrize("d_m", [30.0, 5.0, 1.2, 0.6])
def test_lookahead_is_the_need_with_the_distance_shortened_by_one_step(d_m):
    env = FSLapEnv(track=CORNER, braking_lookahead=True, dt_s=0.05)
    veh = load_vehicle("ojaswat2020")
    cap = float(env.engine.piece_cap[1])
    v = cap * 1.2
    obs = observe_at(env, 100.0 - d_m, v)
    a_brake = float(veh.decel_max(v, 0.0))
    need = (v * v - cap * cap) / (2.0 * d_m * a_brake)
    step = v * 0.05
    expect = 3.0 if d_m <= step else min((v * v - cap * cap) / (2.0 * (d_m - step) * a_brake), 3.0)
    assert obs[3] == pytest.approx(min(need, 3.0), rel=1e-5)
    assert obs[-1] == pytest.approx(expect, rel=1e-5)
    assert obs[-1] >= obs[3]  # a step later the need is never lower


def test_lookahead_is_zero_where_nothing_ahead_is_slower():
    env = FSLapEnv(track="acceleration", braking_lookahead=True)
    obs, _ = env.reset(seed=0)
    assert obs[-1] == 0.0 and obs[3] == 0.0


@pytest.mark.parametrize("d_m, frac", [(30.0, 0.95), (1.0, 0.99), (0.3, 0.995), (0.3, 1.0)])
def test_throttle_lookahead_is_the_need_after_a_full_throttle_step(d_m, frac):
    env = FSLapEnv(track=CORNER, braking_lookahead=True, throttle_lookahead=True, dt_s=0.05)
    veh = load_vehicle("ojaswat2020")
    cap = float(env.engine.piece_cap[1])
    v = cap * frac  # at or under the corner's cap: no braking need at the current speed
    obs = observe_at(env, 100.0 - d_m, v)
    assert obs[3] == 0.0 and obs[-2] == 0.0
    v1 = v + float(veh.accel_max(v, 0.0)) * 0.05
    d1 = d_m - 0.5 * (v + v1) * 0.05
    if v1 <= cap:
        expect = 0.0
    elif d1 <= 0.0:
        expect = 3.0
    else:
        expect = min((v1 * v1 - cap * cap) / (2.0 * d1 * float(veh.decel_max(v1, 0.0))), 3.0)
    assert obs[-1] == pytest.approx(expect, rel=1e-5, abs=1e-7)
    assert env.observation_space.contains(obs)
