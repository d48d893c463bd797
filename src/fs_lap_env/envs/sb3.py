"""FSLap as a Stable-Baselines3 ``VecEnv``: a thin adapter over the engine's ``CarBatch``."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from fs_lap_env.envs._sb3_base import BatchedSB3VecEnv
from fs_lap_env.sim.batch import CarBatch
from fs_lap_env.sim.engine import LapConfig, LapEngine
from fs_lap_env.sim.settings import takes_settings



def make_sb3_vec_env(num_envs: int = 16, seed: int | None = None, **kwargs: Any) -> "FSLapSB3VecEnv":
    """A Stable-Baselines3 ``VecEnv`` over the batched FSLap (see ``FSLapSB3VecEnv``)."""
    return FSLapSB3VecEnv(num_envs=num_envs, seed=seed, **kwargs)


class FSLapSB3VecEnv(BatchedSB3VecEnv):
    """Stable-Baselines3 ``VecEnv`` stepping all cars with the batched kernel.

    SB3's convention: a finished car is reset within the same step; its last observation
    is in ``infos[i]["terminal_observation"]``, with ``TimeLimit.truncated`` set on
    truncation, ``is_success`` and the ``lap`` summary.
    """

    @takes_settings(LapConfig)
    def __init__(self, num_envs: int = 16, seed: int | None = None, **settings: Any):
        self.engine = LapEngine(LapConfig(**settings))
        self._batch = CarBatch(self.engine, num_envs)
        low, high = self.engine.observation_bounds()
        obs_space = spaces.Box(low, high, dtype=np.float32)
        act_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.render_mode = None
        super().__init__(num_envs, obs_space, act_space)
        self._seed = seed
        self._actions = None

    def reset(self):
        self._batch.seed(self._seed)
        self._seed = None
        options = getattr(self, "_options", None) or [{}] * self.num_envs
        if any(options):  # per-car start options from VecEnv.set_options
            for i, opt in enumerate(options):
                self._batch.reset_cars(np.array([i]), opt or None)
        else:
            self._batch.reset_cars(np.arange(self.num_envs))
        self._reset_infos = [{} for _ in range(self.num_envs)]
        return self._batch.obs.copy()

    def step_wait(self):
        b = self._batch
        terminated, truncated = b.step(self._actions)
        rewards = b.rewards.astype(np.float32)
        dones = terminated | truncated
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        if dones.any():
            idx = np.flatnonzero(dones)
            for i in idx:
                infos[i] = {"terminal_observation": b.obs[i].copy(), "is_success": b.is_success(i),
                            "TimeLimit.truncated": bool(truncated[i]), "lap": b.lap_info(i),
                            "track": b.engine.entry_of(b.states[i]).name}
            b.reset_cars(idx)
        return b.obs.copy(), rewards, dones, infos
