"""Per-car state of a batch of cars on one engine, shared by the Gymnasium and SB3 vector fronts."""

from __future__ import annotations

from typing import Any
from collections.abc import Sequence

import numpy as np
from gymnasium.utils import seeding
from numba import njit

from fs_lap_env.errors import InputError
from fs_lap_env.sim import layout as lay
from fs_lap_env.sim.engine import LapEngine, as_actions, lap_summary
from fs_lap_env.sim.episode import count_ended


@njit(cache=True, error_model="numpy", _nrt=False)
def restarted_outputs(idx, states, rewards, terminated, truncated, info_cols, lap_mask):
    """A next-step autoreset's outputs for the cars ``idx`` just restarted: reward 0, both flags
    False, in ``info_cols`` (``layout.N_INFO``, ≥ cars) the fresh start's position and speed, clock 0
    and reward parts 0, and False in ``lap_mask`` (the ended cars' mask of the lap summaries; may
    be empty), in one pass instead of a NumPy call per array. Returns how many cars' episodes
    ended in this step, the restarted ones no longer counted."""
    for j in range(idx.shape[0]):
        b = idx[j]
        rewards[b] = 0.0
        terminated[b] = False
        truncated[b] = False
        info_cols[lay.INFO_POS, b] = states[b, lay.ST_POS]
        info_cols[lay.INFO_V, b] = states[b, lay.ST_V]
        info_cols[lay.INFO_T, b] = 0.0
        for k in range(lay.N_REWARD):
            info_cols[lay.INFO_R0 + k, b] = 0.0
        if lap_mask.shape[0] > 0:
            lap_mask[b] = False
    return count_ended(terminated, truncated)


class CarBatch:
    """State of n cars on one task, with per-car random generators and the last step's outputs."""

    def __init__(self, engine: LapEngine, n: int):
        if not (isinstance(n, int) and not isinstance(n, bool) and n >= 1):
            raise InputError(f"num_envs must be an integer ≥ 1, got {n!r}")
        self.engine = engine
        self.n = n
        self.states = np.zeros((n, lay.N_STATE))
        engine.attach(self.states)  # the packed layout shifts these rows when it compacts
        self.outs = np.zeros((n, lay.N_OUT))
        self.rewards = np.zeros(n)
        self.obs = np.zeros((n, engine.obs_dim), dtype=np.float32)
        self.rngs = [seeding.np_random(None)[0] for _ in range(n)]
        self.terminated = np.zeros(n, dtype=np.bool_)
        self.truncated = np.zeros(n, dtype=np.bool_)
        self.n_ended = 0

    def seed(self, seed: int | Sequence[int] | None) -> None:
        """Car i gets ``seed + i`` (or ``seed[i]`` for a sequence); None keeps the generators."""
        if seed is None:
            return
        seeds = [seed + i for i in range(self.n)] if isinstance(seed, (int, np.integer)) else list(seed)
        if len(seeds) != self.n:
            raise InputError(f"reset seed: expected {self.n} seeds, got {len(seeds)}")
        self.rngs = [seeding.np_random(int(s))[0] for s in seeds]

    def reset_cars(self, idx: np.ndarray, options: dict | None = None) -> None:
        """Fresh episodes for the cars ``idx``, observed into ``obs`` (one compiled call for all)."""
        self.engine.start_states(self.rngs, idx, self.states, self.obs, options)
        self.outs[idx] = 0.0

    def step(self, actions: Any, fresh: bool = False, info_cols: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
        """Step all cars; (terminated, truncated) arrays (the batch's own buffers); ``n_ended``
        counts the cars whose episode ended.

        ``fresh``: the kernel writes obs, rewards and flags into new arrays, which then become
        the batch's buffers, so a caller can hand them out without copying them.
        ``info_cols`` (``layout.N_INFO``, ≥ n): receives every car's position, speed, clock and
        reward parts.
        """
        if fresh:
            obs, rewards = np.empty_like(self.obs), np.empty_like(self.rewards)
            terminated, truncated = np.empty_like(self.terminated), np.empty_like(self.truncated)
        else:
            obs, rewards, terminated, truncated = self.obs, self.rewards, self.terminated, self.truncated
        # (raises on a NaN action before anything moved)
        self.n_ended = self.engine.step(self.states, as_actions(actions, self.n), self.outs, rewards, obs,
                                        terminated, truncated, info_cols)
        self.obs, self.rewards, self.terminated, self.truncated = obs, rewards, terminated, truncated
        return terminated, truncated

    def lap_info(self, i: int) -> dict[str, Any]:
        """Car i's episode summary (``engine.lap_summary``)."""
        return lap_summary(self.engine, self.states[i], self.outs[i])

    def track_names(self) -> list[str]:
        """The track each car drives on now."""
        return [self.engine.entry_of(row).name for row in self.states]

    def is_success(self, i: int) -> bool:
        """Car i finished its last step without crashing."""
        return bool(self.outs[i, lay.OUT_FINISHED] > 0.5 and self.outs[i, lay.OUT_CRASHED] < 0.5)
