"""NumPy-batched FSLap as a Gymnasium ``VectorEnv``: a thin adapter over the engine's ``CarBatch``.

It steps every car with one call of the compiled kernel that the single env uses
(``fs_lap_env.sim.step.step_cars``), so the physics is never written twice. Car i started
with seed ``seed + i`` follows exactly the trajectory of ``FSLapEnv`` reset with that seed
and given the same actions.
"""

from __future__ import annotations

from typing import Any
from collections.abc import Sequence

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from fs_lap_env.errors import EpisodeOrderError, InputError
from fs_lap_env.sim import layout as lay
from fs_lap_env.sim.batch import CarBatch, restarted_outputs
from fs_lap_env.sim.engine import LapConfig, LapEngine, lap_summaries, pedal_actions_f32
from fs_lap_env.sim.settings import takes_settings

_NO_MASK = np.zeros(0, dtype=np.bool_)  # (restarted_outputs: no lap summaries in this step)
# (step unpacks the info rows in this order: schema.INFO)
if (lay.INFO_POS, lay.INFO_V, lay.INFO_T, lay.INFO_R0, lay.N_INFO) != (0, 1, 2, 3, 3 + lay.N_REWARD):
    raise RuntimeError("schema.INFO rows changed: FSLapVectorEnv.step unpacks position, speed, clock, "
                       "then the reward parts")


class FSLapVectorEnv(VectorEnv):
    """``num_envs`` FSLap cars stepped together (Gymnasium 1.x ``VectorEnv``).

    Takes the same keyword arguments as ``FSLapEnv``. Autoreset follows Gymnasium's
    next-step mode: the step after a car's episode ends resets that car and returns its
    first observation, with reward 0 and terminated = truncated = False.
    ``infos`` carries ``s_m``, ``v_m_s``, ``lap_time_s`` (the episode clock) and ``rewards``
    (a dict of the reward parts, one array each, as in ``FSLapEnv``) for every car, and
    ``lap`` (a dict of arrays, as in ``FSLapEnv``'s final info) with mask ``_lap`` for the
    cars whose episode ended in this step.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    @takes_settings(LapConfig)
    def __init__(self, num_envs: int = 1, render_mode: str | None = None, **settings: Any):
        if render_mode is not None:
            raise InputError("FSLapVectorEnv does not render; render a single FSLapEnv instead")
        self.engine = LapEngine(LapConfig(**settings))
        self._batch = CarBatch(self.engine, num_envs)
        self.num_envs = num_envs
        low, high = self.engine.observation_bounds()
        self.single_observation_space = spaces.Box(low, high, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.render_mode = None
        self._prev_done: np.ndarray | None = None  # cars to reset at the next step (None: none)
        self._was_reset = False
        self._cols_width = lay.car_row_width(num_envs)

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict | None = None):
        super().reset(seed=seed if isinstance(seed, (int, type(None))) else None)
        self._batch.seed(seed)
        self._batch.reset_cars(np.arange(self.num_envs), options)
        self._prev_done = None
        self._was_reset = True
        b = self._batch
        info = {"s_m": b.states[:, lay.ST_POS].copy(), "v_m_s": b.states[:, lay.ST_V].copy(),
                "lap_time_s": np.zeros(self.num_envs)}
        return b.obs.copy(), info

    def step(self, actions):
        # The arrays returned are fresh ones the kernel wrote (no copies); the batch keeps
        # them only as its latest outputs and never writes to them again.
        if not self._was_reset:
            raise EpisodeOrderError("FSLapVectorEnv step: call reset() first (no episode started yet)")
        b = self._batch
        n = self.num_envs
        # written by the kernel (layout.INFO_*; rows padded, layout.car_row_width)
        cols = np.empty((lay.N_INFO, self._cols_width))
        terminated, truncated = b.step(actions, fresh=True, info_cols=cols)
        obs, rewards = b.obs, b.rewards
        info: dict[str, Any] = {}
        if b.n_ended:
            ended = terminated | truncated
            info["lap"] = lap_summaries(self.engine, b.states, b.outs, ended)
            info["_lap"] = ended
        # the rows in layout.INFO_* order: position, speed, clock, then the reward parts
        info["s_m"], info["v_m_s"], info["lap_time_s"], *parts = cols[:, :n]
        info["rewards"] = dict(zip(lay.REWARD_PARTS, parts))
        prev_done = self._prev_done
        if prev_done is not None:
            idx = np.flatnonzero(prev_done)
            b.reset_cars(idx)
            n_ended = restarted_outputs(idx, b.states, rewards, terminated, truncated, cols,
                                        info.get("_lap", _NO_MASK))
        else:
            n_ended = b.n_ended
        self._prev_done = (terminated | truncated) if n_ended else None
        return obs, rewards, terminated, truncated, info

    def track_names(self) -> list[str]:
        """The track each car drives on now (its current episode's)."""
        return self._batch.track_names()

    def reference_actions(self, throttle_cap: float = 1.0) -> np.ndarray:
        """QSS-following pedals for every car as actions, shape (num_envs, 1); ``throttle_cap`` as in
        ``FSLapEnv.reference_action``."""
        e = self.engine
        pedal = e.reference_pedals(self._batch.states, throttle_cap=throttle_cap)
        return pedal_actions_f32(pedal, e.action_gain)[:, None]
