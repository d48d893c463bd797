"""Vehicle randomisation (issue 8 §2): a variant of the car per episode, its own QSS reference,
the factors as an opt-in observation; determinism, parity, validation and the no-exploit invariant."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from fs_lap_env.envs.lap import FSLapEnv
from fs_lap_env.envs.sb3 import make_sb3_vec_env
from fs_lap_env.envs.vector import FSLapVectorEnv
from fs_lap_env.errors import InputError
from fs_lap_env.models.track import load_track
from fs_lap_env.models.vehicle import RANDOMISABLE, load_vehicle
from fs_lap_env.sim.engine import LapConfig, lap_inputs
from fs_lap_env.solvers.qss_grid import solve_qss

RANGES = {"mass": 0.15, "cl_a": 0.3, "cd_a": 0.3, "mu": 0.1, "torque": 0.25}


def drive_reference(env: FSLapEnv) -> dict:
    while True:
        _, _, term, trunc, info = env.step(env.reference_action())
        if term or trunc:
            return info["lap"]


def test_each_episode_drives_a_variant_against_its_own_qss():
    env = FSLapEnv(track="skidpad", vehicle="ojaswat2020", vehicle_randomisation=RANGES, observe_vehicle=True)
    base = load_vehicle("ojaswat2020")
    track = load_track("skidpad")
    seen = set()
    for seed in range(4):
        obs, info = env.reset(seed=seed)
        factors = info["vehicle_factors"]
        assert list(factors) == list(RANGES)  # RANDOMISABLE order
        for name, r in RANGES.items():
            assert 1.0 - r <= factors[name] <= 1.0 + r
        # observed as (f − 1) / r, the observation's last values, inside its space
        np.testing.assert_allclose(obs[-len(RANGES):], [(factors[k] - 1.0) / r for k, r in RANGES.items()],
                                   rtol=0, atol=1e-6)
        assert env.observation_space.contains(obs)
        variant = base.varied(factors)
        assert variant.mass_kg == pytest.approx(base.mass_kg * factors["mass"], rel=1e-12)
        assert variant.engine_torque_nm == pytest.approx(base.engine_torque_nm * factors["torque"], rel=1e-12)
        qss = solve_qss(track, variant, start=track.default_start, resolution_m=0.05)
        assert info["qss_lap_time_s"] == pytest.approx(qss.lap_time_s, rel=1e-12)
        seen.add(round(info["qss_lap_time_s"], 6))
        lap = drive_reference(env)
        assert lap["finished"] and not lap["crashed"]
        # the reference driver on the variant: at or above its own optimum, within the time-step error
        assert 1.0 <= lap["ratio_to_qss"] < 1.002
        assert lap["max_overspeed_m_s"] < 1e-6
    assert len(seen) == 4  # different cars, different optima


def test_a_fixed_car_consumes_no_draws_and_its_observation_is_unchanged():
    fixed = FSLapEnv(track="skidpad", random_start=True)
    same = FSLapEnv(track="skidpad", random_start=True, vehicle_randomisation=None)
    for seed in (0, 7):
        a, ia = fixed.reset(seed=seed)
        b, ib = same.reset(seed=seed)
        assert np.array_equal(a, b) and ia["s_m"] == ib["s_m"] and "vehicle_factors" not in ia
    assert fixed.observation_space == same.observation_space
    # without observe_vehicle the observation keeps its size
    hidden = FSLapEnv(track="skidpad", vehicle_randomisation=RANGES)
    assert hidden.observation_space.shape == fixed.observation_space.shape


def test_seeding_is_deterministic_and_trajectories_repeat():
    def run(seed):
        env = FSLapEnv(track="acceleration", vehicle_randomisation=RANGES, observe_vehicle=True,
                       random_start=True)
        obs, info = env.reset(seed=seed)
        rows = [obs]
        rng = np.random.default_rng(seed)
        for _ in range(60):
            obs, r, term, trunc, _ = env.step(rng.uniform(-1, 1, 1).astype(np.float32))
            rows.append(np.append(obs, r))
            if term or trunc:
                obs, _ = env.reset()
                rows.append(obs)
        return info["vehicle_factors"], rows

    f1, r1 = run(3)
    f2, r2 = run(3)
    f3, _ = run(4)
    assert f1 == f2 and f1 != f3
    assert all(np.array_equal(a, b) for a, b in zip(r1, r2))


def test_vector_cars_each_get_their_own_variant_and_match_single_envs():
    kwargs = dict(track="generated", track_seeds=(0, 50), vehicle_randomisation={"mass": 0.2, "mu": 0.1},
                  observe_vehicle=True)
    vec = FSLapVectorEnv(num_envs=3, **kwargs)
    obs, _ = vec.reset(seed=11)
    singles = [FSLapEnv(**kwargs) for _ in range(3)]
    for i, env in enumerate(singles):
        o, info = env.reset(seed=11 + i)
        assert np.array_equal(obs[i], o)
        assert vec.engine.vehicle_factors(vec._batch.states[i]) == info["vehicle_factors"]
    table = vec.engine.car_table(vec._batch.states)
    assert len({table[i, 0] for i in range(3)}) == 3  # three masses
    for _ in range(40):
        ref = np.array([env.reference_action()[0] for env in singles], dtype=np.float32)
        np.testing.assert_array_equal(vec.reference_actions()[:, 0], ref)
        v_obs, v_rew, *_ = vec.step(ref[:, None])
        for i, env in enumerate(singles):
            o, r, *_ = env.step(ref[i:i + 1])
            assert np.array_equal(v_obs[i], o) and v_rew[i] == r


def test_sb3_adapter_and_pickling_keep_the_variants():
    vec = make_sb3_vec_env(num_envs=2, seed=5, track="skidpad", vehicle_randomisation={"torque": 0.3},
                           observe_vehicle=True)
    obs = vec.reset()
    assert obs.shape == (2, 22)
    env = FSLapEnv(track="skidpad", vehicle_randomisation={"torque": 0.3}, observe_vehicle=True)
    env.reset(seed=2)
    for _ in range(5):
        env.step(np.array([0.5], dtype=np.float32))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(20):
        a = env.step(np.array([0.8], dtype=np.float32))
        b = clone.step(np.array([0.8], dtype=np.float32))
        assert np.array_equal(a[0], b[0]) and a[1] == b[1]
    # the clone's vehicle table is its own states' table
    assert clone.engine.car_table(clone._states) is not env.engine.car_table(env._states)


def test_many_resets_keep_the_layout_bounded():
    env = FSLapEnv(track="skidpad", vehicle_randomisation={"mass": 0.2})
    env.reset(seed=0)
    for _ in range(150):
        env.reset()
    layout = env.engine.layout
    assert layout.compactions >= 1  # dead variants are dropped
    live = [e for e in layout.entries if e is not None]
    assert len(live) <= 40
    assert layout.piece_kappa.shape[0] < 200 * (len(load_track("skidpad").piece_kappa) + 1)


@pytest.mark.parametrize("settings, words", [
    ({"vehicle_randomisation": {"weight": 0.1}}, ["vehicle_randomisation", "weight", "mass"]),
    ({"vehicle_randomisation": {"mass": 0.6}}, ["vehicle_randomisation", "mass=0.6", "0.5"]),
    ({"vehicle_randomisation": {"mu": -0.1}}, ["vehicle_randomisation", "mu=-0.1"]),
    ({"vehicle_randomisation": {}}, ["vehicle_randomisation", "empty"]),
    ({"vehicle_randomisation": {"mass": True}}, ["vehicle_randomisation"]),
    ({"vehicle_randomisation": {"mass": "0.1"}}, ["vehicle_randomisation"]),
    ({"observe_vehicle": True}, ["observe_vehicle", "vehicle_randomisation"]),
    ({"vehicle_randomisation": [0.1]}, ["vehicle_randomisation"]),
])
def test_bad_randomisation_settings_get_one_line(settings, words):
    with pytest.raises(InputError) as exc:
        LapConfig(**settings)
    msg = str(exc.value)
    assert "\n" not in msg and "Traceback" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_a_range_that_leaves_the_vehicles_physical_limits_is_refused_before_any_solve(tmp_path):
    base = load_vehicle("ojaswat2020")
    light = base.model_copy(update={"mass_kg": 80.0, "corner_mass_kg": None})
    with pytest.raises(InputError, match="vehicle_randomisation.*physical ranges.*mass_kg"):
        lap_inputs(LapConfig(vehicle=light, vehicle_randomisation={"mass": 0.5}))
    lap_inputs(LapConfig(vehicle=light, vehicle_randomisation={"mass": 0.3}))  # 56 kg: allowed


def test_every_randomisable_parameter_moves_its_fields():
    base = load_vehicle("ojaswat2020")
    for name, fields in RANDOMISABLE.items():
        v = base.varied({name: 1.1})
        for fld in fields:
            if getattr(base, fld) is not None:
                assert getattr(v, fld) == pytest.approx(getattr(base, fld) * 1.1, rel=1e-12), (name, fld)
    with pytest.raises(InputError, match="unknown parameter"):
        base.varied({"wings": 1.1})


@pytest.mark.parametrize("vehicle", ["ojaswat2020", "ojaswat2020_consistent"])
@pytest.mark.parametrize("overspeed", ["terminate", "penalty"])
def test_no_pedal_sequence_beats_the_variants_own_qss(vehicle, overspeed):
    """The invariant per variant: a seeded random search over piecewise-constant pedal knots on
    randomised cars never returns more than the time-step error."""
    env = FSLapEnv(track="skidpad", vehicle=vehicle, overspeed=overspeed, overspeed_weight=0.0,
                   vehicle_randomisation=RANGES)
    rng = np.random.default_rng(0)
    best = -np.inf
    for episode in range(12):
        env.reset(seed=episode)
        knots = rng.uniform(-1.0, 1.0, 12)
        ret, k = 0.0, 0
        while True:
            _, r, term, trunc, info = env.step(np.array([knots[min(k // 40, 11)]], dtype=np.float32))
            ret += r
            k += 1
            if term or trunc:
                break
        best = max(best, ret)
        if info["lap"]["finished"]:
            assert info["lap"]["lap_time_s"] >= info["lap"]["qss_lap_time_s"] * (1 - 1e-4)
    assert best <= 1e-3
