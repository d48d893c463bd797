"""Tests of the batched FSLap environments (issue 3, sections 2 and 4).

``FSLapVectorEnv`` (Gymnasium 1.x ``VectorEnv``, next-step autoreset) and ``FSLapSB3VecEnv``
(Stable-Baselines3 ``VecEnv``) must give exactly the trajectories of ``FSLapEnv`` for the same
seeds and actions, through episode ends; Gymnasium's space checks, its vector wrappers and
SB3's ``SubprocVecEnv`` must work on them without warnings.

Gymnasium 1.4 ships no ``check_env`` for vector envs (``gymnasium.utils.env_checker`` only
checks single envs), so ``test_vector_env_api_checks`` applies Gymnasium's own space checkers
(``check_action_space``, ``check_observation_space``, ``check_space_limit``) to the single and
batched spaces and then runs, batched, what ``check_env`` checks on a single env: reset and step
return types, shapes and dtypes, data in the spaces, seed determinism, step determinism and
that returned arrays are not reused buffers.
"""

from __future__ import annotations

import math
import warnings
from copy import deepcopy

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import (
    check_action_space,
    check_observation_space,
    check_space_limit,
    data_equivalence,
)
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

import fs_lap_env  # noqa: F401  (registers the ids)
from fs_lap_env.envs.lap import FSLapEnv
from fs_lap_env.envs.sb3 import FSLapSB3VecEnv, make_sb3_vec_env
from fs_lap_env.envs.vector import FSLapVectorEnv
from fs_lap_env.errors import InputError
from fs_lap_env.models.track import track_from_segments
from fs_lap_env.sim import layout as lay

N = 4

# a short closed track with straights and corners: laps finish, crashes and slow cars happen
SMALL_TRACK = track_from_segments("small", [
    {"type": "straight", "length_m": 60.0}, {"type": "arc", "radius_m": 12.0, "length_m": 25.0},
    {"type": "straight", "length_m": 40.0}, {"type": "arc", "radius_m": 30.0, "length_m": 40.0},
    {"type": "straight", "length_m": 20.0}, {"type": "arc", "radius_m": 8.0, "length_m": 15.0},
], closed=True)


def make_vec(num_envs=N, **kwargs):
    kwargs.setdefault("track", "skidpad")
    return gym.make_vec("FSLap-v0", num_envs=num_envs, vectorization_mode="vector_entry_point",
                        **kwargs)


class CarPolicy:
    """A deterministic per-car policy: the reference pedal plus a fixed per-car offset and noise.

    Car 0 drives the reference (finishes laps), car 1 pushes +0.4 (crashes in terminate mode),
    car 2 brakes gently (slow: truncated by the time limit), the rest add random noise.
    """

    def __init__(self, n, seed=0):
        self.rng = np.random.default_rng(seed)
        self.n = n

    def offsets(self):
        base = np.array([0.0, 0.4, -0.3] + [0.0] * max(0, self.n - 3))[: self.n]
        noise = self.rng.uniform(-0.5, 0.3, self.n)
        noise[:3] = 0.0
        return base + noise

    def actions(self, ref):
        """ref (n,) reference pedals -> actions (n, 1) float32."""
        a = ref.reshape(self.n) + self.offsets()
        a[2] = -0.3  # car 2: always a gentle brake
        return a.astype(np.float32).reshape(self.n, 1)


def same(a, b) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


# ---------------------------------------------------------------------------
# make_vec and Gymnasium's checks
# ---------------------------------------------------------------------------

def test_make_vec_gives_the_native_vector_env():
    env = make_vec()
    assert isinstance(env, FSLapVectorEnv)
    assert env.num_envs == N
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert env.unwrapped.engine.track.name == "skidpad"
    default = gym.make_vec("FSLap-v0", num_envs=2, vectorization_mode="vector_entry_point")
    assert default.unwrapped.engine.track.name == "fb2020_endurance"
    assert default.single_observation_space == FSLapEnv().observation_space
    default.close()
    env.close()


def test_vector_env_api_checks():
    env = make_vec(track="skidpad", random_start=True, privileged_qss=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # spaces: Gymnasium's own checkers, single and batched
        for space, kind in [(env.single_observation_space, "observation"),
                            (env.observation_space, "observation")]:
            check_observation_space(space)
            check_space_limit(space, kind)
        for space in (env.single_action_space, env.action_space):
            check_action_space(space)
            check_space_limit(space, "action")
        assert env.observation_space == batch_space(env.single_observation_space, N)
        assert env.action_space == batch_space(env.single_action_space, N)

        # reset: types, dtypes, in-space, info arrays
        obs, info = env.reset(seed=123)
        assert isinstance(obs, np.ndarray) and obs.dtype == np.float32
        assert obs.shape == (N,) + env.single_observation_space.shape
        assert obs in env.observation_space
        assert isinstance(info, dict)
        for k in ("s_m", "v_m_s"):
            assert info[k].shape == (N,)

        # seed determinism (check_reset_seed_determinism, batched)
        obs1 = deepcopy(obs)
        obs2, _ = env.reset()
        obs3, _ = env.reset(seed=123)
        assert data_equivalence(obs1, obs3, exact=True)
        assert not data_equivalence(obs1, obs2)
        obs4, _ = env.reset(seed=124)
        assert not data_equivalence(obs1, obs4)

        # step: types and shapes (env_step_passive_checker, batched)
        env.action_space.seed(0)
        actions = env.action_space.sample()
        assert actions.shape == (N, 1)
        obs, rew, term, trunc, info = env.step(actions)
        assert obs.dtype == np.float32 and obs in env.observation_space
        assert rew.shape == (N,) and np.issubdtype(rew.dtype, np.floating)
        assert term.shape == trunc.shape == (N,)
        assert term.dtype == np.bool_ and trunc.dtype == np.bool_
        for k in ("s_m", "v_m_s", "lap_time_s"):
            assert info[k].shape == (N,)

        # step determinism (check_step_determinism, batched)
        env2 = make_vec(track="skidpad", random_start=True, privileged_qss=True)
        a = env.reset(seed=7)
        b = env2.reset(seed=7)
        assert data_equivalence(a, b, exact=True)
        for _ in range(30):
            act = env.action_space.sample()
            assert data_equivalence(env.step(act), env2.step(act), exact=True)

        # returned data not reused (check_returned_data_not_reused, batched)
        o1, *_ = env.step(env.action_space.sample())
        o1_copy = o1.copy()
        o2, r2, t2, tr2, i2 = env.step(env.action_space.sample())
        assert o1 is not o2
        assert np.array_equal(o1, o1_copy), "the vector env overwrote an observation it returned"
        o3, *_ = env.reset()
        assert o3 is not o2
    env.close()


def test_vector_wrappers_without_warnings():
    from gymnasium.wrappers.vector import (
        ClipAction,
        DictInfoToList,
        NormalizeObservation,
        NormalizeReward,
        RecordEpisodeStatistics,
    )

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = make_vec(track="skidpad", random_start=True)
        env = RecordEpisodeStatistics(NormalizeReward(NormalizeObservation(ClipAction(env))))
        obs, info = env.reset(seed=0)
        episodes = 0
        raw = env.unwrapped
        for _ in range(400):
            act = np.asarray(raw.reference_actions()) * 3.0  # ClipAction clips back into [-1, 1]
            obs, rew, term, trunc, info = env.step(act)
            assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
            if "episode" in info:
                mask = info["_episode"]
                assert np.all(info["episode"]["l"][mask] > 0)
                episodes += int(mask.sum())
        assert episodes >= N  # skidpad laps are ~120 steps: every car finished some
        lst = DictInfoToList(make_vec(track="skidpad"))
        obs, infos = lst.reset(seed=0)
        assert isinstance(infos, list) and len(infos) == N
        obs, rew, term, trunc, infos = lst.step(np.zeros((N, 1), np.float32))
        assert all("s_m" in i for i in infos)


def test_record_episode_statistics_matches_the_episode():
    from gymnasium.wrappers.vector import RecordEpisodeStatistics

    env = RecordEpisodeStatistics(make_vec(track="skidpad", num_envs=2))
    env.reset(seed=0)
    raw = env.unwrapped
    total = np.zeros(2)
    steps = np.zeros(2, dtype=int)
    for _ in range(200):
        obs, rew, term, trunc, info = env.step(raw.reference_actions())
        total += rew
        steps += 1
        if (term | trunc).any():
            assert np.all(term)  # both cars drive the same reference lap
            np.testing.assert_allclose(info["episode"]["r"], total, atol=1e-9)
            np.testing.assert_array_equal(info["episode"]["l"], steps)
            assert np.all(info["lap"]["finished"]) and np.all(info["_lap"])
            break
    else:
        pytest.fail("no lap finished")


# ---------------------------------------------------------------------------
# Identical trajectories: batched vs single
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs", [
    {"track": SMALL_TRACK, "random_start": True},
    {"track": SMALL_TRACK, "random_start": True, "overspeed": "penalty", "time_limit_factor": 1.2,
     "privileged_qss": True, "observe_lap_fraction": True},
    {"track": "acceleration", "random_start": True, "vehicle": "ojaswat2020_consistent"},
    {"track": SMALL_TRACK, "random_start": True, "observe_vehicle": True,
     "vehicle_randomisation": {"mass": 0.15, "cl_a": 0.2, "cd_a": 0.2, "mu": 0.1, "torque": 0.2}},
    {"track": SMALL_TRACK, "random_start": True, "braking_lookahead": True},
    {"track": SMALL_TRACK, "random_start": True, "vehicle": "ojaswat2020_consistent",
     "braking_lookahead": True, "throttle_lookahead": True, "exact_braking_need": True,
     "vehicle_randomisation": {"cl_a": 0.2, "mu": 0.1}},
    # 70 cars: the lane pass and the kernel's padded per-car rows (layout.car_row_width), the info
    # arrays the first 70 entries of those rows
    {"track": SMALL_TRACK, "random_start": True, "num_envs": 70},
], ids=["small", "small-penalty", "acceleration", "small-vehicle-randomised", "small-v1", "small-exact-need",
        "small-70-cars"])
def test_vector_env_equals_single_envs_through_episode_ends(kwargs):
    seed, steps = 100, 450
    kwargs = dict(kwargs)
    n = kwargs.pop("num_envs", N)
    vec = FSLapVectorEnv(num_envs=n, **kwargs)
    singles = [FSLapEnv(**kwargs) for _ in range(n)]
    policy = CarPolicy(n)
    v_obs, v_info = vec.reset(seed=seed)
    s_resets = [env.reset(seed=seed + i) for i, env in enumerate(singles)]
    for i, (o, inf) in enumerate(s_resets):
        assert np.array_equal(v_obs[i], o)
        assert v_info["s_m"][i] == inf["s_m"] and v_info["v_m_s"][i] == inf["v_m_s"]
    done = np.zeros(n, dtype=bool)
    ends = {"finished": 0, "crashed": 0, "truncated": 0, "autoresets": 0}
    for t in range(steps):
        ref = np.array([env.reference_action()[0] for env in singles])
        np.testing.assert_array_equal(vec.reference_actions()[:, 0], ref)
        actions = policy.actions(ref)
        v_obs, v_rew, v_term, v_trunc, v_info = vec.step(actions)
        assert all(v_info[k].shape == (n,) for k in ("s_m", "v_m_s", "lap_time_s"))
        assert v_info["s_m"].base.shape == (lay.N_INFO, lay.car_row_width(n))  # the kernel's padded rows
        assert all(part.shape == (n,) for part in v_info["rewards"].values())
        for i, env in enumerate(singles):
            if done[i]:
                # next-step autoreset: this step only resets car i
                o, inf = env.reset()
                assert np.array_equal(v_obs[i], o), (t, i)
                assert v_rew[i] == 0.0 and not v_term[i] and not v_trunc[i]
                assert v_info["s_m"][i] == inf["s_m"] and v_info["v_m_s"][i] == inf["v_m_s"]
                assert v_info["lap_time_s"][i] == 0.0
                assert all(part[i] == 0.0 for part in v_info["rewards"].values())
                assert "_lap" not in v_info or not v_info["_lap"][i]
                ends["autoresets"] += 1
                done[i] = False
                continue
            o, r, te, tr, inf = env.step(actions[i])
            assert np.array_equal(v_obs[i], o), (t, i)
            assert v_rew[i] == r, (t, i)
            assert bool(v_term[i]) == te and bool(v_trunc[i]) == tr
            for k in ("s_m", "v_m_s", "lap_time_s"):
                assert v_info[k][i] == inf[k], (t, i, k)
            assert {k: part[i] for k, part in v_info["rewards"].items()} == inf["rewards"], (t, i)
            if te or tr:
                assert v_info["_lap"][i]
                assert v_info["lap"].keys() == inf["lap"].keys()
                for k, val in inf["lap"].items():
                    assert same(v_info["lap"][k][i].item(), val), (k, v_info["lap"][k][i], val)
                ends["finished" if inf["lap"]["finished"] else ("crashed" if te else "truncated")] += 1
                done[i] = True
            elif "_lap" in v_info:
                assert not v_info["_lap"][i]
    assert ends["autoresets"] >= 2
    assert ends["finished"] >= 1
    if kwargs.get("overspeed", "terminate") == "terminate" and kwargs["track"] is SMALL_TRACK:
        assert ends["crashed"] >= 1
    if kwargs.get("time_limit_factor"):
        assert ends["truncated"] >= 1


def test_vector_seed_list_and_per_car_seeds():
    kwargs = {"track": "skidpad", "random_start": True}
    vec = FSLapVectorEnv(num_envs=3, **kwargs)
    obs, info = vec.reset(seed=[5, 50, 500])
    for i, s in enumerate([5, 50, 500]):
        o, inf = FSLapEnv(**kwargs).reset(seed=s)
        assert np.array_equal(obs[i], o) and info["s_m"][i] == inf["s_m"]
    with pytest.raises(InputError):
        vec.reset(seed=[1, 2])
    obs_a, _ = vec.reset(seed=9)
    obs_b, _ = vec.reset(seed=9)
    assert np.array_equal(obs_a, obs_b)
    assert not np.array_equal(obs_a[0], obs_a[1])  # each car its own start


def test_vector_reset_options_apply_to_every_car():
    vec = FSLapVectorEnv(num_envs=3, track="skidpad")
    obs, info = vec.reset(options={"s_m": 12.0, "v_m_s": 4.0})
    np.testing.assert_array_equal(info["s_m"], 12.0)
    np.testing.assert_array_equal(info["v_m_s"], 4.0)
    with pytest.raises(InputError):
        vec.reset(options={"speed": 1.0})


def test_vector_actions_nan_refused_inf_clipped():
    a = FSLapVectorEnv(num_envs=3, track="skidpad", overspeed="penalty")
    b = FSLapVectorEnv(num_envs=3, track="skidpad", overspeed="penalty")
    a.reset(seed=0)
    b.reset(seed=0)
    for _ in range(20):
        sa = a.step(np.array([[np.inf], [-np.inf], [7.0]], dtype=np.float32))
        sb = b.step(np.array([[1.0], [-1.0], [1.0]], dtype=np.float32))
        assert same(sa, sb)
        assert sa[0] in a.observation_space
    before = deepcopy(a._batch.states)
    with pytest.raises(InputError, match="NaN"):
        a.step(np.array([[0.0], [np.nan], [0.0]]))
    np.testing.assert_array_equal(a._batch.states, before)  # nothing moved
    with pytest.raises(InputError):
        a.step(np.zeros((2, 1)))
    assert same(a.step(np.zeros((3, 1))), b.step(np.zeros((3, 1))))
    # a flat (n,) action is accepted too
    assert same(a.step(np.full(3, 0.5)), b.step(np.full((3, 1), 0.5)))


def test_vector_observations_in_space_for_random_actions():
    vec = FSLapVectorEnv(num_envs=8, track="skidpad", random_start=True,
                         random_start_speed=(0.0, 1.5), privileged_qss=True, observe_lap_fraction=True)
    vec.reset(seed=3)
    rng = np.random.default_rng(1)
    for _ in range(300):
        act = rng.choice([-np.inf, -1.0, 0.0, 1.0, np.inf, 1e9], size=(8, 1)) * rng.random((8, 1))
        obs, rew, term, trunc, info = vec.step(np.nan_to_num(act, nan=0.0))
        assert np.all(np.isfinite(obs)) and obs in vec.observation_space
        assert np.all(np.isfinite(rew))
        assert np.all(info["v_m_s"] >= 0)


# ---------------------------------------------------------------------------
# Stable-Baselines3: the batched adapter and SubprocVecEnv
# ---------------------------------------------------------------------------

def test_sb3_adapter_equals_single_envs():
    kwargs = {"track": "skidpad", "random_start": True}
    seed, n = 20, 3
    vec = make_sb3_vec_env(num_envs=n, seed=seed, **kwargs)
    assert isinstance(vec, FSLapSB3VecEnv)
    singles = [FSLapEnv(**kwargs) for _ in range(n)]
    obs = vec.reset()
    for i, env in enumerate(singles):
        assert np.array_equal(obs[i], env.reset(seed=seed + i)[0])
    policy = CarPolicy(n, seed=3)
    n_done = 0
    for t in range(400):
        ref = np.array([env.reference_action()[0] for env in singles])
        actions = policy.actions(ref)
        obs, rew, dones, infos = vec.step(actions)
        assert rew.dtype == np.float32 and dones.dtype == np.bool_
        for i, env in enumerate(singles):
            o, r, te, tr, inf = env.step(actions[i])
            assert rew[i] == np.float32(r)
            assert bool(dones[i]) == (te or tr)
            if te or tr:
                n_done += 1
                assert np.array_equal(infos[i]["terminal_observation"], o)
                assert infos[i]["TimeLimit.truncated"] == tr
                assert infos[i]["is_success"] == inf["is_success"]
                assert same(infos[i]["lap"], {k: inf["lap"][k] for k in infos[i]["lap"]})
                o, _ = env.reset()  # SB3 resets in the same step
            assert np.array_equal(obs[i], o), (t, i)
    assert n_done >= 3


def test_sb3_adapter_passes_the_vec_env_checks_and_trains():
    pytest.importorskip("torch")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv

    vec = FSLapSB3VecEnv(num_envs=4, seed=0, track="skidpad")
    assert isinstance(vec, VecEnv)
    assert vec.observation_space.shape == FSLapEnv(track="skidpad").observation_space.shape
    assert vec.seed(3) == [3, 4, 5, 6]
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        norm = VecNormalize(vec)
        model = PPO("MlpPolicy", norm, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
        model.learn(total_timesteps=64)
    assert model.num_timesteps >= 64
    obs = norm.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (4, 1)


def test_subproc_vec_env_runs_fslap():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # "spawn": a fresh interpreter per worker, safe whatever threads numba has started here;
    # the "module:id" form imports fs_lap_env (and so registers the ids) in each worker
    vec = make_vec_env("fs_lap_env:FSLap-v0", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv,
                       vec_env_kwargs={"start_method": "spawn"},
                       env_kwargs={"track": "skidpad", "random_start": True})
    try:
        obs = vec.reset()
        assert obs.shape == (2,) + FSLapEnv(track="skidpad").observation_space.shape
        assert not np.array_equal(obs[0], obs[1])  # seeds 0 and 1: different random starts
        single = FSLapEnv(track="skidpad", random_start=True)
        s_obs, _ = single.reset(seed=0)
        np.testing.assert_array_equal(obs[0], s_obs)
        n_done = 0
        for _ in range(300):
            obs, rew, dones, infos = vec.step(np.full((2, 1), 0.2, dtype=np.float32))
            assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
            n_done += int(dones.sum())
            for i in np.flatnonzero(dones):
                assert "terminal_observation" in infos[i] and "lap" in infos[i]
        assert n_done >= 1
        # the worker envs are real FSLapEnv objects
        assert vec.get_attr("spec")[0].id == "FSLap-v0"
    finally:
        vec.close()
