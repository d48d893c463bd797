"""FSLap as a Stable-Baselines3 ``VecEnv``: a thin adapter over the engine's ``CarBatch``."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal
from collections.abc import Sequence

import numpy as np
from gymnasium import spaces

from fs_lap_env.envs._sb3_base import BatchedSB3VecEnv
from fs_lap_env.models.track import Track
from fs_lap_env.models.vehicle import VehicleParams
from fs_lap_env.sim.batch import CarBatch
from fs_lap_env.sim.engine import (DEFAULT_DT_S, DEFAULT_PREVIEW_M, DEFAULT_SUBSTEPS, LapConfig, LapEngine,
                                  TrackKind)
from fs_lap_env.sim.layout import SLIDE_LOSS



def make_sb3_vec_env(num_envs: int = 16, seed: int | None = None, **kwargs: Any) -> "FSLapSB3VecEnv":
    """A Stable-Baselines3 ``VecEnv`` over the batched FSLap (see ``FSLapSB3VecEnv``)."""
    return FSLapSB3VecEnv(num_envs=num_envs, seed=seed, **kwargs)


class FSLapSB3VecEnv(BatchedSB3VecEnv):
    """Stable-Baselines3 ``VecEnv`` stepping all cars with the batched kernel.

    SB3's convention: a finished car is reset within the same step; its last observation
    is in ``infos[i]["terminal_observation"]``, with ``TimeLimit.truncated`` set on
    truncation, ``is_success`` and the ``lap`` summary.
    """

    def __init__(self, num_envs: int = 16, seed: int | None = None, *,
            track: str | Path | Track | Sequence[str | Path | Track] = "fb2020_endurance",
            track_seeds: tuple[int, int] = (0, 100_000),
            track_kind: TrackKind = "autocross",
            vehicle: str | Path | VehicleParams = "ojaswat2020",
            dt_s: float = DEFAULT_DT_S,
            substeps: int = DEFAULT_SUBSTEPS,
            start: Literal["standing", "flying"] | None = None,
            laps: int = 1,
            preview_m: Sequence[float] = DEFAULT_PREVIEW_M,
            overspeed: Literal["terminate", "penalty"] = "terminate",
            overspeed_tolerance: float = 0.02,
            overspeed_weight: float = 2.0,
            crash_penalty_s: float = 20.0,
            progress_reward: Literal["qss_time", "distance"] = "qss_time",
            observe_lap_fraction: bool = False,
            privileged_qss: bool = False,
            random_start: bool = False,
            random_start_speed: tuple[float, float] = (0.5, 1.0),
            time_limit_factor: float = 3.0,
            stall_fraction: float = 0.0,
            action_gain: float = 1.0,
            slide_loss: float = SLIDE_LOSS,
            qss_resolution_m: float = 0.05,
            vehicle_randomisation: dict[str, float] | None = None,
            observe_vehicle: bool = False,
            braking_lookahead: bool = False,
            throttle_lookahead: bool = False,
            exact_braking_need: bool = False,
            **unknown: Any
            ):
        self.engine = LapEngine(LapConfig.from_arguments(locals(), unknown))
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
