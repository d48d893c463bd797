"""Many tracks in one env: packed layout, track distributions, parity with the one-track engine."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fs_lap_env.envs.lap import FSLapEnv
from fs_lap_env.envs.vector import FSLapVectorEnv
from fs_lap_env.errors import InputError
from fs_lap_env.sim import layout as lay

GOLDEN = Path(__file__).parent / "data" / "parity_single_track.npz"


def _record(kwargs: dict) -> dict[str, np.ndarray]:
    """The same recipe as scripts/make_parity_golden.py (which wrote the golden file with the
    engine before the packed layout)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("golden", Path(__file__).parents[1] / "scripts"
                                                  / "make_parity_golden.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.record(kwargs), mod.CASES


@pytest.mark.slow
def test_single_track_trajectories_are_bit_identical_to_the_engine_before_packing():
    golden = np.load(GOLDEN)
    _, cases = _record({"track": "skidpad"})
    for name, kwargs in cases.items():
        got, _ = _record(kwargs)
        for key, arr in got.items():
            np.testing.assert_array_equal(arr, golden[f"{name}/{key}"], err_msg=f"{name}/{key}")


# ---------------------------------------------------------------------------
# Track distributions
# ---------------------------------------------------------------------------

SMALL = [
    {"type": "straight", "length_m": 60.0}, {"type": "arc", "radius_m": 12.0, "length_m": 25.0},
    {"type": "straight", "length_m": 40.0}, {"type": "arc", "radius_m": 30.0, "length_m": 40.0},
    {"type": "straight", "length_m": 20.0}, {"type": "arc", "radius_m": 8.0, "length_m": 15.0},
]


def small_track(name: str, scale: float):
    from fs_lap_env.models.track import track_from_segments

    segs = [{**seg, "length_m": seg["length_m"] * scale} for seg in SMALL]
    return track_from_segments(name, segs, closed=True)


POOL = [small_track("small_a", 1.0), "skidpad", small_track("small_b", 1.6), "acceleration"]


def test_pool_resets_draw_every_track_and_track_index_picks_one():
    env = FSLapEnv(track=POOL, random_start=True)
    names = set()
    for s in range(40):
        _, info = env.reset(seed=s)
        names.add(info["track"])
        assert env.track.name == info["track"] and env.qss.track is env.track
    assert names == {"small_a", "skidpad", "small_b", "acceleration"}
    for k, want in enumerate(["small_a", "skidpad", "small_b", "acceleration"]):
        _, info = env.reset(seed=0, options={"track_index": k})
        assert info["track"] == want and info["qss_lap_time_s"] == env.qss.lap_time_s


def test_generated_resets_are_seeded_and_track_seed_picks_one():
    from fs_lap_env.models.track_gen import generate_track

    a = FSLapEnv(track="generated", track_seeds=(1000, 1005), track_kind="mixed")
    b = FSLapEnv(track="generated", track_seeds=(1000, 1005), track_kind="mixed")
    seq_a = [a.reset(seed=7)[1]["track"]] + [a.reset()[1]["track"] for _ in range(5)]
    seq_b = [b.reset(seed=7)[1]["track"]] + [b.reset()[1]["track"] for _ in range(5)]
    assert seq_a == seq_b and len(set(seq_a)) >= 2
    assert all(int(n.rsplit("_", 1)[1]) in range(1000, 1005) for n in seq_a)
    _, info = a.reset(options={"track_seed": 1003})
    assert info["track"] == "gen_endurance_1003"  # mixed: odd seeds are endurance layouts
    want = generate_track(1003, "endurance")
    np.testing.assert_array_equal(a.track.piece_kappa, want.piece_kappa)


def test_mixed_open_draws_the_kind_by_seed_mod_3():
    from fs_lap_env.models.track_gen import generate_track

    env = FSLapEnv(track="generated", track_seeds=(3000, 3006), track_kind="mixed_open")
    for seed in range(3000, 3006):  # 3000 % 3 == 0: autocross, endurance, open, autocross, ...
        _, info = env.reset(seed=0, options={"track_seed": seed})
        assert info["track"] == f"gen_{('autocross', 'endurance', 'open')[seed % 3]}_{seed}"
    np.testing.assert_array_equal(env.track.piece_kappa, generate_track(3005, "open").piece_kappa)
    with pytest.raises(InputError, match="mixed_open"):
        FSLapEnv(track="generated", track_kind="mixed_opne")


def _run(env, actions):
    out = []
    obs, _ = env.reset(seed=3)
    out.append(obs)
    for a in actions:
        obs, r, te, tr, info = env.step(a)
        out.append(np.append(obs, [r, te, tr]))
        if te or tr:
            out.append(env.reset()[0])
    return np.concatenate(out)


def test_generated_trajectories_are_deterministic_under_seeding():
    acts = np.random.default_rng(0).uniform(-0.3, 1.0, (600, 1)).astype(np.float32)
    kw = dict(track="generated", track_seeds=(50, 60), random_start=True, overspeed="penalty",
              stall_fraction=0.3)
    np.testing.assert_array_equal(_run(FSLapEnv(**kw), acts), _run(FSLapEnv(**kw), acts))


def test_one_track_pool_is_the_one_track_task():
    acts = np.random.default_rng(1).uniform(-0.3, 1.0, (500, 1)).astype(np.float32)
    kw = dict(random_start=True, privileged_qss=True)
    np.testing.assert_array_equal(_run(FSLapEnv(track="skidpad", **kw), acts),
                                  _run(FSLapEnv(track=["skidpad"], **kw), acts))


@pytest.mark.parametrize("kwargs", [
    dict(track=POOL, random_start=True, privileged_qss=True),
    dict(track=POOL, random_start=True, overspeed="penalty", time_limit_factor=1.3),
    dict(track="generated", track_seeds=(300, 306), random_start=True, stall_fraction=0.5),
], ids=["pool", "pool-penalty", "generated"])
def test_vector_env_on_a_distribution_equals_single_envs(kwargs):
    """Car i (seed s + i, its own track draw) follows FSLapEnv reset with seed s + i, through autoresets."""
    n, seed, steps = 6, 40, 500
    vec = FSLapVectorEnv(num_envs=n, **kwargs)
    singles = [FSLapEnv(**kwargs) for _ in range(n)]
    v_obs, _ = vec.reset(seed=seed)
    for i, env in enumerate(singles):
        assert np.array_equal(v_obs[i], env.reset(seed=seed + i)[0])
    assert vec.track_names() == [env.track.name for env in singles]
    rng = np.random.default_rng(5)
    done = np.zeros(n, dtype=bool)
    resets = 0
    for t in range(steps):
        ref = np.array([env.reference_action()[0] for env in singles])
        np.testing.assert_array_equal(vec.reference_actions()[:, 0], ref)
        actions = (ref + rng.normal(0.0, 0.3, n)).astype(np.float32)[:, None]
        v_obs, v_rew, v_term, v_trunc, v_info = vec.step(actions)
        for i, env in enumerate(singles):
            if done[i]:
                o, _ = env.reset()
                assert np.array_equal(v_obs[i], o), (t, i)
                done[i] = False
                resets += 1
                continue
            o, r, te, tr, inf = env.step(actions[i])
            assert np.array_equal(v_obs[i], o) and v_rew[i] == r, (t, i)
            assert bool(v_term[i]) == te and bool(v_trunc[i]) == tr
            if te or tr:
                for k, val in inf["lap"].items():
                    got = v_info["lap"][k][i].item()
                    assert got == val or (got != got and val != val), (k, got, val)
                done[i] = True
        assert vec.track_names() == [env.track.name for env in singles]
    assert resets >= 3


def test_every_car_on_its_own_track_in_one_kernel_call():
    n = 8
    vec = FSLapVectorEnv(num_envs=n, track="generated", track_seeds=(2000, 2008))
    vec.reset(seed=0, options=None)
    # put car i on seed 2000 + i
    b = vec._batch
    for i in range(n):
        b.reset_cars(np.array([i]), {"track_seed": 2000 + i})
    names = vec.track_names()
    assert len(set(names)) == n
    lay_ = vec.engine.layout
    offsets = [tuple(b.states[i, [lay.ST_P0, lay.ST_P1, lay.ST_G0, lay.ST_G1]]) for i in range(n)]
    assert len(set(offsets)) == n  # every car reads its own slice of the packed arrays
    singles = [FSLapEnv(track="generated", track_seeds=(2000, 2008)) for _ in range(n)]
    for i, env in enumerate(singles):
        assert np.array_equal(env.reset(options={"track_seed": 2000 + i})[0], b.obs[i])
    for _ in range(300):
        acts = vec.reference_actions()
        obs, rew, *_ = vec.step(acts)
        for i, env in enumerate(singles):
            o, r, *_ = env.step(acts[i])
            assert np.array_equal(o, obs[i]) and r == rew[i]
    assert lay_.entries[int(b.states[0, lay.ST_TRACK])].name == names[0]


def test_compaction_shifts_the_cars_and_changes_no_trajectory():
    """A layout that runs out of room compacts (cars' global piece and node indices shift) without
    changing any car's trajectory (compared with the single env, which never compacts here)."""
    kw = dict(track="generated", track_seeds=(500, 540), random_start=True, overspeed="penalty",
              time_limit_factor=1.02)
    n = 4
    vec = FSLapVectorEnv(num_envs=n, **kw)
    singles = [FSLapEnv(**kw) for _ in range(n)]
    v_obs, _ = vec.reset(seed=9)
    for i, env in enumerate(singles):
        assert np.array_equal(v_obs[i], env.reset(seed=9 + i)[0])
    start = vec.engine.layout.compactions
    done = np.zeros(n, dtype=bool)
    t = 0
    while vec.engine.layout.compactions < start + 2:
        acts = vec.reference_actions()
        v_obs, v_rew, v_term, v_trunc, _ = vec.step(acts)
        for i, env in enumerate(singles):
            if done[i]:
                assert np.array_equal(v_obs[i], env.reset()[0])
                done[i] = False
                continue
            o, r, te, tr, _ = env.step(acts[i])
            assert np.array_equal(v_obs[i], o) and r == v_rew[i], (t, i)
            done[i] = te or tr
        t += 1
        assert t < 20_000


@pytest.mark.slow
def test_qss_bound_holds_on_generated_tracks_in_the_vector_env():
    """The reference driver, every car on its own generated track, never beats the QSS lap and
    stays within the time-step floor (dt 0.05 s: well under 1 %)."""
    n = 6
    vec = FSLapVectorEnv(num_envs=n, track="generated", track_seeds=(3000, 3006), track_kind="mixed")
    vec.reset(seed=0)
    b = vec._batch
    for i in range(n):
        b.reset_cars(np.array([i]), {"track_seed": 3000 + i})
    ratios = {}
    for _ in range(5000):
        obs, rew, term, trunc, info = vec.step(vec.reference_actions())
        if "_lap" in info:
            for i in np.flatnonzero(info["_lap"]):
                if i not in ratios:
                    assert info["lap"]["finished"][i] and not info["lap"]["crashed"][i]
                    ratios[i] = info["lap"]["ratio_to_qss"][i]
        if len(ratios) == n:
            break
    assert len(ratios) == n
    r = np.array(list(ratios.values()))
    assert np.all(r >= 1.0 - 1e-4) and np.all(r < 1.01), r


def test_prepared_tracks_are_solved_once_per_process():
    from fs_lap_env.sim import packing

    packing.clear_cache()
    FSLapEnv(track=["skidpad", POOL[0]])
    misses = packing.CACHE_STATS["misses"]
    FSLapVectorEnv(num_envs=3, track=["skidpad", POOL[0]])
    FSLapEnv(track=POOL[0])
    assert packing.CACHE_STATS["misses"] == misses == 2 and packing.CACHE_STATS["hits"] >= 3


@pytest.mark.parametrize("settings, match", [
    ({"track": "generated", "track_seeds": (5, 5)}, "track_seeds"),
    ({"track": "generated", "track_seeds": (-1, 5)}, "track_seeds"),
    ({"track": ["skidpad", "generated"]}, "pool member"),
    ({"track": []}, "pool of 0"),
    ({"track": ["skidpad", "no_such_track"]}, "unknown track"),
    ({"track": "generated", "track_kind": "rallycross"}, "track_kind"),
    ({"track": ["skidpad", "acceleration"], "laps": 2}, "open run"),
])
def test_bad_distributions_are_one_line_input_errors(settings, match):
    with pytest.raises(InputError, match=match) as info:
        FSLapEnv(**settings)
    assert "\n" not in str(info.value)


def test_bad_track_options_are_one_line_input_errors():
    env = FSLapEnv(track=["skidpad", "acceleration"])
    for opt, match in (({"track_index": 2}, "outside the pool"),
                       ({"track_seed": 3}, "needs track='generated'"),
                       ({"track_index": True}, "outside the pool")):
        with pytest.raises(InputError, match=match):
            env.reset(options=opt)
    gen = FSLapEnv(track="generated", track_seeds=(0, 3))
    with pytest.raises(InputError, match="track_seed"):
        gen.reset(options={"track_index": 0})
    with pytest.raises(InputError, match="track_seed"):
        gen.reset(options={"track_seed": -4})


@pytest.mark.parametrize("kwargs", [dict(track="generated", track_seeds=(10, 20)), dict(track=POOL)],
                         ids=["generated", "pool"])
def test_checkers_pass_on_distributions(kwargs):
    import warnings

    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    import gymnasium as gym

    import fs_lap_env  # noqa: F401  (registers the ids)

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("FSLap-v0", **kwargs).unwrapped)
        check_env(gym.make("FSLap-v0", render_mode="rgb_array", **kwargs).unwrapped)
        sb3_check_env(FSLapEnv(**kwargs), warn=True)


def test_sb3_adapter_on_a_pool_equals_the_vector_env():
    from fs_lap_env.envs.sb3 import FSLapSB3VecEnv

    kw = dict(track=POOL, random_start=True)
    sb3 = FSLapSB3VecEnv(num_envs=4, seed=21, **kw)
    vec = FSLapVectorEnv(num_envs=4, **kw)
    o_sb3 = sb3.reset()
    o_vec, _ = vec.reset(seed=21)
    np.testing.assert_array_equal(o_sb3, o_vec)
    seen = set()
    for _ in range(400):
        a = vec.reference_actions()
        sb3.step_async(a)
        o_sb3, r_sb3, d, infos = sb3.step_wait()
        o_vec, r_vec, te, tr, _ = vec.step(a)
        np.testing.assert_array_equal(r_sb3, r_vec.astype(np.float32))
        for i in np.flatnonzero(d):
            seen.add(infos[i]["track"])
            assert infos[i]["lap"]["finished"]
        if d.any():
            break
    assert seen


def test_evaluation_suite_of_a_distribution():
    from fs_lap_env.rl.training import evaluation_tracks

    assert evaluation_tracks({"track": "generated", "track_seeds": [100, 103]}) == [
        {"track_seed": 100}, {"track_seed": 101}, {"track_seed": 102}]
    assert evaluation_tracks({"track": "generated", "track_seeds": [0, 100_000]}) == [{}]
    assert evaluation_tracks({"track": ["skidpad", "acceleration"]}) == [{"track_index": 0},
                                                                         {"track_index": 1}]
    assert evaluation_tracks({"track": "skidpad"}) == [{}]


def test_init_model_must_name_an_existing_model(tmp_path):
    from fs_lap_env.rl.training import load_agent_config

    base = (Path(__file__).parents[1] / "agents" / "ppo_generalist_ojaswat2020.yml").read_text()
    cfg = tmp_path / "a.yml"
    cfg.write_text(base.replace("  seed: 0\n", "  seed: 0\n  init_model: nowhere/model.zip\n"))
    with pytest.raises(InputError, match="init_model.*no such model") as info:
        load_agent_config(cfg)
    assert "\n" not in str(info.value)
    shipped = Path(__file__).parents[1] / "agents" / "ppo_generalist_ojaswat2020.yml"
    assert load_agent_config(shipped).init_model is None
