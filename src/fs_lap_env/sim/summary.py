"""Compiled end-of-episode summaries of many cars at once (a vector env's ``info["lap"]``).

``summary_rows`` writes, for every car whose episode ended, the numbers ``engine.lap_summary``
computes for one car, as one row per key (``SUMMARY_KEYS``) of a (keys, cars) array, so the
vector env's ``info["lap"]`` is a handful of views of one array instead of Python per car.
"""

from __future__ import annotations

import math

from numba import njit

from fs_lap_env.sim.layout import (
    OUT_CRASHED,
    OUT_FINISHED,
    OUT_STALLED,
    REWARD_PARTS,
    ST_ENERGY,
    ST_MAX_EXCESS,
    ST_OVER_STEPS,
    ST_RET0,
    ST_START,
    ST_T,
    ST_TRAV,
)

#: The keys of ``engine.lap_summary``, in its order; the first four are flags, ``overspeed_steps``
#: a count, the rest numbers.
SUMMARY_KEYS = ("finished", "crashed", "is_success", "stalled", "lap_time_s", "qss_lap_time_s",
                "ratio_to_qss", "distance_m", "overspeed_steps", "max_overspeed_m_s", "start_s_m",
                "traction_energy_kj", *(f"return_{name}_s" for name in REWARD_PARTS))
N_FLAGS = 4
ROW_OVERSPEED_STEPS = SUMMARY_KEYS.index("overspeed_steps")
N_PARTS = len(REWARD_PARTS)
ROW_RET0 = SUMMARY_KEYS.index(f"return_{REWARD_PARTS[0]}_s")  # the parts' sums: rows [ROW_RET0, + N_PARTS)


@njit(cache=True, error_model="numpy")
def summary_rows(states, outs, ended, qss_total_s, rows):
    """Fill column b of ``rows`` (``SUMMARY_KEYS``, cars), zeroed by the caller, with car b's
    summary for every b with ``ended[b]`` (flags as 1.0; the rules of ``engine.lap_summary``);
    ``qss_total_s[b]``: the QSS time of car b's run [s]."""
    for b in range(states.shape[0]):
        if not ended[b]:
            continue
        crashed = outs[b, OUT_CRASHED] > 0.5
        # a lap that crosses the line and leaves the track in the same step is no finished lap
        finished = outs[b, OUT_FINISHED] > 0.5 and not crashed
        t = states[b, ST_T]
        rows[0, b] = 1.0 if finished else 0.0
        rows[1, b] = 1.0 if crashed else 0.0
        rows[2, b] = 1.0 if finished else 0.0
        rows[3, b] = 1.0 if outs[b, OUT_STALLED] > 0.5 else 0.0
        rows[4, b] = t if finished else math.nan
        rows[5, b] = qss_total_s[b]
        rows[6, b] = t / qss_total_s[b] if finished and states[b, ST_START] == 0.0 else math.nan
        rows[7, b] = states[b, ST_TRAV]
        rows[8, b] = states[b, ST_OVER_STEPS]
        rows[9, b] = states[b, ST_MAX_EXCESS]
        rows[10, b] = states[b, ST_START]
        rows[11, b] = states[b, ST_ENERGY] / 1000.0  # docs/model.md §8 traction energy [kJ]
        for k in range(N_PARTS):
            rows[ROW_RET0 + k, b] = states[b, ST_RET0 + k]
