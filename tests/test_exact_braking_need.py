"""``exact_braking_need``: every braking need by the full-braking distance of a straight.

The default need (v² − cap²) / (2 d a⁻(v)) holds the deceleration at its value at the current speed.
With downforce and drag a⁻ rises with speed, so a braking run from v takes longer than that says: on
fb2020 the consistent car must already brake fully where the default need reads 0.77. With the flag,
each need is × ``brake_distance_factor``, the ratio of ∫ u / a⁻(u, 0) du (from the cap up to v) to
that distance, so 1 is the braking envelope of a straight. Analytic cases against a quadrature, the
QSS braking envelope, and that nothing else changes.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from conftest import assert_lockstep, corner_track, observe_at
from fs_lap_env.envs.lap import FSLapEnv
from fs_lap_env.envs.vector import FSLapVectorEnv
from fs_lap_env.models.track import track_from_segments
from fs_lap_env.models.vehicle import (
    brake_distance_factor,
    load_vehicle,
    preset_names,
    straight_brake_coeffs,
)
from fs_lap_env.sim import layout as lay
from fs_lap_env.sim.engine import InputError

CORNER = corner_track()
DOWNFORCE_CAR = "ojaswat2020_consistent"


def full_brake_distance_m(vehicle, v: float, v_end: float) -> float:
    """∫_{v_end}^{v} u / a⁻(u, 0) du by quadrature [m]."""
    return quad(lambda u: u / float(vehicle.decel_max(u, 0.0)), v_end, v, epsabs=0.0, epsrel=1e-12)[0]


@pytest.mark.parametrize("name", preset_names())
def test_straight_brake_coeffs_are_the_straight_line_envelope(name):
    vehicle = load_vehicle(name)
    a0, k = straight_brake_coeffs(vehicle.packed)
    u = np.linspace(0.0, 60.0, 61)
    np.testing.assert_allclose(a0 + k * u * u, vehicle.decel_max(u, 0.0), rtol=1e-13)


@pytest.mark.parametrize("v, v_end", [(45.0, 15.0), (30.0, 29.0), (20.0, 1.0), (12.0, 11.9999)])
def test_the_factor_gives_the_integrated_braking_distance(v, v_end):
    vehicle = load_vehicle(DOWNFORCE_CAR)
    a0, k = straight_brake_coeffs(vehicle.packed)
    held = (v * v - v_end * v_end) / (2.0 * float(vehicle.decel_max(v, 0.0)))
    factor = brake_distance_factor(v, v_end, a0, k)
    assert factor > 1.0
    assert factor * held == pytest.approx(full_brake_distance_m(vehicle, v, v_end), rel=1e-9)
    assert brake_distance_factor(v_end, v, a0, k) == 1.0  # not slower: no braking
    assert brake_distance_factor(v, v_end, a0, 0.0) == 1.0  # a constant deceleration


@pytest.mark.parametrize("d_m", [40.0, 8.0, 1.5])
def test_needs_on_a_straight_are_the_full_braking_distance_over_the_distance(d_m):
    vehicle = load_vehicle(DOWNFORCE_CAR)
    env = FSLapEnv(track=CORNER, vehicle=DOWNFORCE_CAR, exact_braking_need=True, braking_lookahead=True,
                   throttle_lookahead=True, dt_s=0.05)
    cap = float(env.engine.piece_cap[1])
    v = 1.15 * cap
    obs = observe_at(env, 100.0 - d_m, v)
    dist = full_brake_distance_m(vehicle, v, cap)
    step = v * 0.05
    assert obs[3] == pytest.approx(min(dist / d_m, 3.0), rel=1e-6)
    assert obs[-2] == pytest.approx(3.0 if d_m <= step else min(dist / (d_m - step), 3.0), rel=1e-6)
    v1 = v + float(vehicle.accel_max(v, 0.0)) * 0.05
    d1 = d_m - 0.5 * (v + v1) * 0.05
    expect = 3.0 if d1 <= 0.0 else min(full_brake_distance_m(vehicle, v1, cap) / d1, 3.0)
    assert obs[-1] == pytest.approx(expect, rel=1e-6)


@pytest.mark.parametrize("vehicle", [DOWNFORCE_CAR, "fs_electric"])
def test_the_need_is_one_on_the_braking_envelope_of_a_straight(vehicle):
    """Positions of fb2020's braking zones on straights, at the QSS speed there (the braking
    envelope): the exact need reads 1 (to the grid's and float32's error); the default need
    reads down to 0.77 there, a too-late signal at speed."""
    envs = {flag: FSLapEnv(track="fb2020_endurance", vehicle=vehicle, exact_braking_need=flag)
            for flag in (False, True)}
    engine = envs[False].engine
    qss = engine.qss
    s, v = qss.s_m, qss.v_m_s
    envelope = engine.brake_env_v[:len(s)]
    piece = np.searchsorted(engine.piece_s, s, side="right") - 1
    straight = engine.piece_kappa[np.clip(piece, 0, len(engine.piece_kappa) - 1)] == 0.0
    braking = np.flatnonzero((np.diff(v, append=v[-1]) < 0.0) & (np.abs(v - envelope) < 1e-9) & straight)
    braking = braking[(s[braking] > 1.0) & (s[braking] < engine.track.length_m - 1.0)]
    assert braking.size > 500
    needs = {flag: np.array([observe_at(env, float(s[k]), float(v[k]))[3] for k in braking[::25]])
             for flag, env in envs.items()}
    np.testing.assert_allclose(needs[True], 1.0, atol=2e-3)
    assert needs[False].min() < 0.8 and np.median(needs[False]) < 0.95
    assert np.all(needs[True] >= needs[False])


def test_the_flag_changes_the_needs_only():
    kwargs = dict(track="fb2020_endurance", vehicle=DOWNFORCE_CAR, random_start=True, braking_lookahead=True,
                  throttle_lookahead=True)
    plain, exact = FSLapEnv(**kwargs), FSLapEnv(**kwargs, exact_braking_need=True)
    assert plain.observation_space == exact.observation_space
    needs = [3, -2, -1]
    others = np.ones(plain.observation_space.shape[0], dtype=bool)
    others[needs] = False
    raised = []

    def check(o0, o1):
        assert np.array_equal(o0[others], o1[others])
        assert np.all(o1[needs] >= o0[needs])
        raised.append(bool(np.any(o1[needs] > o0[needs])))
        assert exact.observation_space.contains(o1)

    assert_lockstep(plain, exact, seed=3, steps=600, check=check)
    assert any(raised)


def test_a_constant_brake_gives_the_default_need_bit_for_bit():
    """The paper's car brakes at a constant deceleration: the factor is 1."""
    plain = FSLapEnv(track="fb2020_endurance", random_start=True, braking_lookahead=True)
    exact = FSLapEnv(track="fb2020_endurance", random_start=True, braking_lookahead=True,
                     exact_braking_need=True)
    assert_lockstep(plain, exact, seed=8, steps=300, action=np.array([1.0], dtype=np.float32),
                    check=lambda o0, o1: np.testing.assert_array_equal(o0, o1))


def test_the_flag_is_a_strict_bool():
    with pytest.raises(InputError, match="exact_braking_need"):
        FSLapEnv(track="skidpad", exact_braking_need="yes")


def test_the_periodic_walk_applies_the_factor():
    """A closed 60 m loop under the 150 m preview (more than two laps: the periodic walk, no table):
    the need is the full-braking distance to the corner's nearest occurrence over its distance."""
    loop = track_from_segments("loop", [
        {"type": "straight", "length_m": 40.0}, {"type": "arc", "radius_m": 10.0, "length_m": 20.0},
    ], closed=True)
    vehicle = load_vehicle(DOWNFORCE_CAR)
    env = FSLapEnv(track=loop, vehicle=DOWNFORCE_CAR, exact_braking_need=True, start="flying")
    assert env.engine.preview_m[-1] > 2.0 * loop.length_m
    cap = float(env.engine.piece_cap[1])
    for d_m in (25.0, 6.0):
        v = 1.2 * cap
        obs = observe_at(env, 40.0 - d_m, v)
        assert obs[3] == pytest.approx(min(full_brake_distance_m(vehicle, v, cap) / d_m, 3.0), rel=1e-6)


def test_each_car_reads_its_own_variant():
    """With vehicle randomisation the factor uses each episode's own car (A and K of the variant):
    car by car in the vector env, against a quadrature with ``VehicleParams.varied``."""
    ranges = {"cl_a": 0.4, "mu": 0.2, "mass": 0.2}
    vec = FSLapVectorEnv(num_envs=4, track=CORNER, vehicle=DOWNFORCE_CAR, exact_braking_need=True,
                         vehicle_randomisation=ranges)
    vec.reset(seed=5, options={"s_m": 70.0, "v_m_s": 0.0})
    states = vec._batch.states
    base = load_vehicle(DOWNFORCE_CAR)
    seen = set()
    for b in range(4):
        factors = vec.engine.vehicle_factors(states[b])
        variant = base.varied(factors)
        entry = vec.engine.entry_of(states[b])
        cap = float(entry.piece_cap[1])
        v = 1.1 * cap
        states[b, lay.ST_V] = v
        obs = np.zeros((4, vec.engine.obs_dim), dtype=np.float32)
        vec.engine.observe(states, obs)
        expect = min(full_brake_distance_m(variant, v, cap) / 30.0, 3.0)
        assert obs[b, 3] == pytest.approx(expect, rel=1e-6)
        seen.add(round(float(obs[b, 3]), 6))
    assert len(seen) == 4  # four variants, four needs
