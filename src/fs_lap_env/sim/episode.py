"""Compiled episode logic after a car's sub-steps: clock, reward parts, stall, stats, end flags.

The reward is a named set of parts, declared in ``schema.REWARD`` and each written once here into
the step outputs (``OUT_R_*``, names ``REWARD_PARTS``), in seconds:

* ``progress``: the QSS time for the distance covered (``progress_reward="qss_time"``), or that
  distance × T_qss / L (``"distance"``);
* ``time``: − the time the step took;
* ``overspeed``: − ``overspeed_weight`` × the largest excess over the cap on the step's path;
* ``crash``: when the car left the track (or stalled), − (``crash_penalty_s`` + the QSS time
  still to go from where it crashed to the finish). A crash is then never worth more than
  finishing: the return of a crash at QSS progress p after time t is p − t − (T − p) − C, that of
  finishing the rest in time τ is p − t + (T − p) − τ, so the crash is worse than any finish whose
  rest takes up to twice its QSS time plus C (a flat penalty was not: on a 7 km track, a crash
  at the first corner returned more than a lap at 1.09 × the QSS).

The reward is their sum, in that order (``reward_sum``, a loop over the declared parts); the envs
report the same numbers in ``info["rewards"]``, and each episode's sum of each part (state columns
``ST_RET0 …``) in its lap summary.
"""

from __future__ import annotations

import math

from numba import njit

from fs_lap_env.sim.layout import (
    CF_CRASH,
    CF_PROGRESS_QSS,
    CF_STALL,
    CF_W_OVER,
    INFO_POS,
    INFO_R0,
    INFO_T,
    INFO_V,
    OUT_CRASHED,
    OUT_DS,
    OUT_DT,
    OUT_EXCESS,
    OUT_FINISHED,
    OUT_R0,
    OUT_R_CRASH,
    OUT_R_OVERSPEED,
    OUT_R_PROGRESS,
    OUT_R_TIME,
    N_REWARD,
    OUT_STALLED,
    ST_CLOSED,
    ST_FINISH,
    ST_G0,
    ST_G1,
    ST_LENGTH,
    ST_MAX_EXCESS,
    ST_OVER_STEPS,
    ST_PIECE,
    ST_PROGRESS_RATE,
    ST_POS,
    ST_QT,
    ST_RET0,
    ST_START,
    ST_T,
    ST_TIME_LIMIT,
    ST_V,
    grid_value_off,
    interp_grid_range,
    lap_index,
    qss_time_before_lap,
)


@njit(cache=True, inline="always")
def qss_time_here(b, states, cfg, qss_s, qss_t, piece_grid):
    """QSS time from the start line to car ``b``'s position, unwrapped over the laps [s]."""
    n = lap_index(states, b, cfg)
    off = 0 if n == 0 else qss_s.shape[0]
    return qss_time_before_lap(n, states, b) + grid_value_off(states[b, ST_POS], int(states[b, ST_PIECE]),
                                                              qss_t,
                                                        piece_grid, off)


@njit(cache=True, inline="always")
def qss_time_at_finish(b, states, cfg, qss_s, qss_t):
    """QSS time from the start line to car ``b``'s finish, unwrapped over the laps [s]."""
    x_f = states[b, ST_START] + states[b, ST_FINISH]
    g0 = int(states[b, ST_G0])  # the car's own track's grid (packed layout)
    g1 = int(states[b, ST_G1])
    if states[b, ST_CLOSED] < 0.5:
        return interp_grid_range(x_f, qss_s, qss_t, g0, g1, 0)
    length = states[b, ST_LENGTH]
    n = int(math.floor(x_f / length))
    pos = x_f - n * length
    if pos < 0.0:
        pos = 0.0
    return qss_time_before_lap(n, states, b) + interp_grid_range(pos, qss_s, qss_t, g0, g1,
                                                                0 if n == 0 else qss_s.shape[0])


@njit(cache=True, inline="always")
def episode_settings(cfg):
    """The task settings ``end_step`` reads, as values to read once before a loop over cars:
    (progress in QSS time, stall fraction, overspeed weight [s per m/s], crash penalty [s]).

    Read from ``cfg`` inside the loop, each was loaded again for every car (the compiler cannot
    tell that the stores to the cars' rows leave ``cfg`` alone): ~1.5 µs of a 1 024-car step's reward
    parts from the line, ~3 µs with random starts (scripts/bench_kernel_stages.py, three pairs of
    processes on a 2-core AMD EPYC Zen 3 host: 22.3-22.7 against 20.9-21.7 µs, 31.1-35.0 against
    28.2-30.1 µs)."""
    return cfg[CF_PROGRESS_QSS] > 0.5, cfg[CF_STALL], cfg[CF_W_OVER], cfg[CF_CRASH]


@njit(cache=True, inline="always")
def progress_s(b, states, cfg, qss_progress, qss_s, qss_t, piece_grid, outs):
    """The progress reward part of car ``b``'s step [s] (updates its QSS-time state):
    ``qss_progress`` (``episode_settings``) selects the QSS time, else distance × rate."""
    if qss_progress:
        qt = qss_time_here(b, states, cfg, qss_s, qss_t, piece_grid)
        dq = qt - states[b, ST_QT]
        states[b, ST_QT] = qt
        return dq
    return outs[b, OUT_DS] * states[b, ST_PROGRESS_RATE]


@njit(cache=True, inline="always")
def end_step(b, states, cfg, settings, qss_s, qss_t, qss_v, piece_grid, outs, rewards, terminated, truncated,
             info_cols):
    """After car ``b``'s sub-steps: clock, reward parts and reward, stall, episode stats and flags;
    position, speed, clock and reward parts into column ``b`` of ``info_cols``. ``settings`` is
    ``episode_settings(cfg)``, read once for the whole loop over cars."""
    qss_progress, stall, w_over, crash_s = settings
    states[b, ST_T] += outs[b, OUT_DT]
    outs[b, OUT_R_PROGRESS] = progress_s(b, states, cfg, qss_progress, qss_s, qss_t, piece_grid, outs)
    outs[b, OUT_STALLED] = 0.0
    if stall > 0.0 and outs[b, OUT_CRASHED] < 0.5 and outs[b, OUT_FINISHED] < 0.5:
        off = 0 if lap_index(states, b, cfg) == 0 else qss_s.shape[0]
        v_ref = grid_value_off(states[b, ST_POS], int(states[b, ST_PIECE]), qss_v, piece_grid, off)
        if states[b, ST_V] < stall * v_ref:
            outs[b, OUT_STALLED] = 1.0
            outs[b, OUT_CRASHED] = 1.0
    excess = outs[b, OUT_EXCESS]
    if excess > 0.0:
        states[b, ST_OVER_STEPS] += 1.0
        if excess > states[b, ST_MAX_EXCESS]:
            states[b, ST_MAX_EXCESS] = excess
    outs[b, OUT_R_TIME] = -outs[b, OUT_DT]
    outs[b, OUT_R_OVERSPEED] = 0.0 - w_over * excess  # (0.0 −: no −0.0 in the info)
    if outs[b, OUT_CRASHED] > 0.5:
        # the QSS time still to go is lost too (see the module docstring)
        left = qss_time_at_finish(b, states, cfg, qss_s, qss_t) \
            - qss_time_here(b, states, cfg, qss_s, qss_t, piece_grid)
        outs[b, OUT_R_CRASH] = 0.0 - crash_s - max(left, 0.0)
    else:
        outs[b, OUT_R_CRASH] = 0.0
    rewards[b] = reward_sum(outs, b)
    term = outs[b, OUT_FINISHED] > 0.5 or outs[b, OUT_CRASHED] > 0.5
    terminated[b] = term
    truncated[b] = (not term) and states[b, ST_T] >= states[b, ST_TIME_LIMIT]
    info_cols[INFO_POS, b] = states[b, ST_POS]
    info_cols[INFO_V, b] = states[b, ST_V]
    info_cols[INFO_T, b] = states[b, ST_T]
    for k in range(N_REWARD):
        states[b, ST_RET0 + k] += outs[b, OUT_R0 + k]
        info_cols[INFO_R0 + k, b] = outs[b, OUT_R0 + k]


@njit(cache=True, inline="always")
def reward_sum(outs, b):
    """Car ``b``'s reward: the sum of its reward parts [s], left to right in the declared order
    (``schema.REWARD``: ((progress + time) + overspeed) + crash), starting from the first part
    itself (0.0 + a part would turn a −0.0 into 0.0)."""
    r = outs[b, OUT_R0]
    for k in range(1, N_REWARD):
        r += outs[b, OUT_R0 + k]
    return r


@njit(cache=True, inline="always")
def count_ended(terminated, truncated):
    """How many cars' episodes ended (terminated or truncated)."""
    ended = 0
    for b in range(terminated.shape[0]):
        if terminated[b] or truncated[b]:
            ended += 1
    return ended
