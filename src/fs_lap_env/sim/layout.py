"""The packed arrays the compiled kernel pieces share: index constants, clip gains, grid look-ups.

The index constants are declared once, in ``sim.schema``, and re-exported here. Every kernel
module (``kernel``, ``episode``, ``observe``, ``controllers``, ``step``) imports from here and from
nothing above it, so they never import each other in a circle.

* A car's state is one row of ``states`` (``N_STATE`` columns ``ST_*``).
* A step's per-car outputs are one row of ``outs`` (``N_OUT`` columns ``OUT_*``), among them
  the named reward parts ``OUT_R_*`` whose sum is the reward.
* The task's scalar settings are the vector ``cfg`` (``N_CFG`` slots ``CF_*``).
* The vehicle is a table ``car_p`` of packed parameters (``models.vehicle.P_*``), one row per car
  (the batched kernels read row b for car b; every row is the same car unless the task randomises
  the vehicle, when a car's row is its episode's variant and its track entry was solved for it).
* ``info_cols`` (``N_INFO`` rows ``INFO_*``, one column per car) is what the kernel writes for a
  vector env's ``info``: position, speed, clock and the reward parts.

To add a state column: declare it in ``schema.STATE`` (its index and ``N_STATE`` follow), set it in
``engine.LapEngine.start_state`` and use it in the kernel piece that owns it.

Many tracks in one kernel call (``sim.packing``): the piece arrays (``piece_s``, ``piece_kappa``,
``piece_cap``, ``piece_grid``) and the QSS grid arrays (``qss_s``, ``qss_t``, ``qss_v``, the
braking envelope) are the concatenation of every track's arrays. Track k's pieces are the
global indices [P0, P1) with ``piece_s[P1]`` = its length (one padding slot after each track,
so ``piece_s[j + 1]`` is always piece j's end), its grid nodes [G0, G1) (``piece_grid``'s first
node is global). Each car's row carries its track's slice and scalars (``ST_TRACK`` … ``ST_TIME_LIMIT``,
copied at reset), so the kernels read per-car length, closed flag, QSS lap and time limit
from the row they already hold instead of ``cfg``; ``ST_PIECE`` is a global piece index. One
track packed alone gives P0 = G0 = 0 and the same numbers as before the packing.
"""

from __future__ import annotations

import math

from numba import njit

from fs_lap_env.sim import schema
from fs_lap_env.sim.schema import (  # (the ones this module's helpers read)
    CF_GAIN,
    ST_CLOSED,
    ST_LENGTH,
    ST_POS,
    ST_QSS_FIRST,
    ST_QSS_LAP,
    ST_START,
    ST_TRAV,
)

# Every index constant and size of ``sim.schema`` (ST_*, OUT_*, INFO_*, CF_*, W_*, OBS_*, N_*,
# REWARD_PARTS, the observation clips), importable from here as from there.
globals().update({name: value for name, value in vars(schema).items()
                  if name.isupper() and not name.startswith("_")})

SLIDE_LOSS = 2.0  # default: a slide ends 2 × the excess below the cap (see kernel.move_substep)


def car_row_width(n: int) -> int:
    """Length of each row of the step's per-car rows (``work``, ``info_cols``) for n cars [entries]:
    n itself below 64 cars, else n rounded up to a multiple of 512 plus 16, so consecutive rows
    start 128 B apart modulo 4 KiB. Rows a multiple of 4 KiB apart (1 024 cars: 8 KiB) give
    element b of every row the same low 12 address bits, and the CPU then holds loads back behind
    unrelated stores ("4K aliasing"): padded, the 1 024-car kernel step measured 4-12 % faster
    (medians of alternating rounds, same runs). The kernels read only the first n entries."""
    if n < 64:
        return n
    return n + (-n) % 512 + 16


@njit(cache=True, inline="always")
def lap_index(states, b, cfg):
    """How many times car ``b`` has crossed the start line (0 in the first lap; always 0 on an
    open track). The QSS tables ``qss_t``/``qss_v`` hold the first lap's profile in their first
    ``len(qss_s)`` values and the later laps' profile after it (see ``engine.LapEngine``)."""
    if states[b, ST_CLOSED] < 0.5:  # the car's own track (packed layout)
        return 0
    x_abs = states[b, ST_START] + states[b, ST_TRAV]
    return int(math.floor((x_abs - states[b, ST_POS]) / states[b, ST_LENGTH] + 0.5))


@njit(cache=True, inline="always")
def qss_time_before_lap(n, states, b):
    """QSS time from the start line to the start of lap ``n`` (0-based) of car ``b``'s track [s]."""
    if n <= 0:
        return 0.0
    return states[b, ST_QSS_FIRST] + (n - 1) * states[b, ST_QSS_LAP]


@njit(cache=True, inline="always")
def grid_value_off(pos, piece, values, piece_grid, off):
    """``values`` (on the QSS grid) at position ``pos`` in piece ``piece``, linear between nodes, in
    the table that starts at index ``off`` of ``values``.

    ``piece_grid[j] = (first node, node count, spacing, start)`` of piece j on the QSS
    grid, so the look-up is O(1).
    """
    count = piece_grid[piece, 1]
    x = (pos - piece_grid[piece, 3]) / piece_grid[piece, 2]
    if x < 0.0:
        x = 0.0
    if x > count:
        x = count
    m = int(x)
    if m >= int(count):
        m = int(count) - 1
    n0 = int(piece_grid[piece, 0]) + m + off
    return values[n0] + (x - m) * (values[n0 + 1] - values[n0])


@njit(cache=True, inline="always")
def interp_grid_range(x, grid_s, grid_v, g0, g1, off):
    """``grid_v`` at ``x``, linear between the nodes [g0, g1) of packed grids (one track's grid),
    in the table that starts at index ``off`` of ``grid_v`` (0: the first lap's; ``len(grid_s)``:
    later laps'); inf where a neighbour is inf.

    The binary search finds the first node ≥ x as ``np.searchsorted`` does, so one track packed
    alone (g0 = 0, g1 = len) gives exactly ``np.searchsorted``'s node.
    """
    lo = g0
    hi = g1
    while lo < hi:  # first index in [g0, g1) with grid_s[index] >= x (g1 if none)
        mid = (lo + hi) >> 1
        if grid_s[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    i = lo - 1
    if i < g0:
        i = g0
    if i >= g1 - 1:
        i = g1 - 2
    a, c = grid_v[off + i], grid_v[off + i + 1]
    if math.isinf(a) or math.isinf(c):  # no limit here (inf − inf would give NaN)
        return math.inf
    f = (x - grid_s[i]) / (grid_s[i + 1] - grid_s[i])
    return a + f * (c - a)


@njit(cache=True, inline="always")
def fold_cap_into_preview(preview_m, start_rel, end_rel, cap_obs, k_first, out, row, col0):
    """Fold a piece's observed cap ``cap_obs`` (on [start_rel, end_rel) ahead, m) into the preview
    minima ``out[row, col0 + k]`` of the intervals (d[k−1], d[k]] it meets (d = ``preview_m``,
    d[−1] = −inf); returns the first interval still met.

    The piece meets interval k when d[k] > start_rel and d[k−1] < end_rel. Along a walk start_rel
    grows, so the first interval still met (``k_first``, passed back in) only moves forward, and the
    intervals one piece meets are a contiguous run from it: O(pieces + intervals) per walk, not
    their product. (``observe``'s walk and ``preview``'s table builder both fold with this.)
    """
    nprev = preview_m.shape[0]
    while k_first < nprev and preview_m[k_first] <= start_rel:
        k_first += 1
    k = k_first
    while k < nprev and (k == 0 or preview_m[k - 1] < end_rel):
        cur = out[row, col0 + k]
        out[row, col0 + k] = min(cur, cap_obs)
        k += 1
    return k_first


@njit(cache=True, inline="always")
def next_piece(j, offset, p0, p1, closed, length):
    """The piece after global piece ``j`` along a car's track [p0, p1) and the distance offset [m] of
    the lap it lies on: (j, offset, more), wrapping to p0 one lap on (offset + length) on a closed
    track; ``more`` is False past the last piece of an open track (the walks over the pieces ahead:
    ``kernel.path_overspeed``, ``observe``'s preview walk and lookahead)."""
    j += 1
    if j >= p1:
        if not closed:
            return j, offset, False
        return p0, offset + length, True
    return j, offset, True


@njit(cache=True, inline="always")
def clip_pedal(cfg, action):
    """pedal = clip(gain × action, −1, 1)."""
    return clip_pedal_by(cfg[CF_GAIN], action)


@njit(cache=True, inline="always")
def clip_pedal_by(gain, action):
    """``clip_pedal`` with the gain ``cfg[CF_GAIN]`` read once, before a loop over cars."""
    pedal = gain * action
    return 1.0 if pedal > 1.0 else (-1.0 if pedal < -1.0 else pedal)
