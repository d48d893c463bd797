"""The packed arrays the compiled kernel pieces share: index constants, clip gains, grid look-ups.

Every kernel module (``kernel``, ``episode``, ``observe``, ``controllers``, ``step``) imports
from here and from nothing above it, so they never import each other in a circle.

* A car's state is one row of ``states`` (``N_STATE`` columns ``ST_*``).
* A step's per-car outputs are one row of ``outs`` (``N_OUT`` columns ``OUT_*``), among them
  the named reward parts ``OUT_R_*`` whose sum is the reward.
* The task's scalar settings are the vector ``cfg`` (``N_CFG`` slots ``CF_*``).
* The vehicle is a table ``car_p`` of packed parameters (``models.vehicle.P_*``), one row per car
  (the batched kernels read row b for car b; every row is the same car unless the task randomises
  the vehicle, when a car's row is its episode's variant and its track entry was solved for it).
* ``info_cols`` (``N_INFO`` rows ``INFO_*``, one column per car) is what the kernel writes for a
  vector env's ``info``: position, speed, clock and the reward parts.

To add a state column: give it the next ``ST_`` index, raise ``N_STATE``, set it in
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

# Car state columns.
ST_POS = 0  # position on the track [m] (wrapped into [0, L) on a closed track)
ST_TRAV = 1  # distance travelled since the episode start [m]
ST_V = 2  # speed [m/s]
ST_T = 3  # episode time [s]
ST_PIECE = 4  # index of the piece containing ST_POS
ST_QT = 5  # QSS time to reach the current position from the start line, unwrapped [s]
ST_START = 6  # start position [m]
ST_FINISH = 7  # distance to travel to the finish [m]
ST_OVER_STEPS = 8  # steps of this episode with overspeed
ST_MAX_EXCESS = 9  # largest overspeed of this episode [m/s]
ST_FINISH_LIMIT = 10  # fastest speed at the finish from which the lap could go on [m/s]
ST_RET0 = 11  # first of the len(REWARD_PARTS) columns: this episode's sum of each reward part [s]
# The car's track in the packed layout (set at reset from the track's entry, see sim.packing).
ST_TRACK = 15  # entry index of the car's track in the packed layout
ST_P0 = 16  # first global piece index of the car's track
ST_P1 = 17  # one past its last piece (piece_s[ST_P1] is the track's length)
ST_G0 = 18  # first QSS grid node of the car's track
ST_G1 = 19  # one past its last grid node
ST_LENGTH = 20  # track length [m]
ST_CLOSED = 21  # 1.0: closed track
ST_QSS_LAP = 22  # QSS time of every lap after the first [s] (flying after a standing first lap)
ST_TIME_LIMIT = 23  # episode clock limit [s] (truncation)
ST_QSS_FIRST = 24  # QSS time of the first lap [s] (the standing lap of a standing run)
ST_PROGRESS_RATE = 25  # progress_reward="distance": QSS time of the run / its distance [s/m]
# SPEC §8: this episode's traction energy at the wheel [J], Σ F·Δs over the sub-steps
# (``kernel.add_traction_energy``); 0 while braking or coasting.
ST_ENERGY = 26
# Vehicle randomisation (``vehicle_randomisation``): the episode's factor on each randomised
# parameter, observed as (factor − 1) / range in [−1, 1], in ``RANDOMISABLE`` order; the first
# cfg[CF_VEHICLE_OBS] of these columns are the observation's last values (``observe_vehicle``).
ST_VEHICLE0 = 27
N_VEHICLE_COLS = 5  # one per models.vehicle.RANDOMISABLE parameter
N_STATE = ST_VEHICLE0 + N_VEHICLE_COLS

# Per-step outputs.
OUT_EXCESS = 0  # largest speed above the cap over the step's path [m/s]
OUT_EXCESS_REL = 1  # the same relative to that cap
OUT_FINISHED = 2  # 1.0 when the finish distance was reached in this step
OUT_CRASHED = 3  # 1.0 when the excess passed the tolerance (terminate mode) or the car stalled
OUT_DT = 4  # time elapsed in the step [s] (less than dt when finishing)
OUT_DS = 5  # distance covered [m]
OUT_STALLED = 6  # 1.0 when the car fell below the stall speed (ends the episode like a crash)
# The reward parts [s]; the reward is their sum, in this order.
OUT_R_PROGRESS = 7  # QSS time for the distance covered (or distance × QSS lap / L)
OUT_R_TIME = 8  # − the time the step took
OUT_R_OVERSPEED = 9  # − overspeed weight × excess
OUT_R_CRASH = 10  # − crash penalty when the car left the track or stalled
N_OUT = 11
REWARD_PARTS = ("progress", "time", "overspeed", "crash")  # names of OUT_R_PROGRESS … OUT_R_CRASH

# Rows of the kernel-written info columns (one column per car).
INFO_POS = 0  # position [m]
INFO_V = 1  # speed [m/s]
INFO_T = 2  # episode clock [s]
INFO_R0 = 3  # first of the len(REWARD_PARTS) reward-part rows, in REWARD_PARTS order
N_INFO = 3 + len(REWARD_PARTS)

# Scratch of the step kernels, shape (N_WORK, cars): one contiguous row per quantity, so the
# lane loops over cars read and write unit-stride rows (``step``).
W_A0 = 0  # the sub-step's acceleration a(v) [m/s²]
W_A = 1  # its midpoint acceleration a(v + ½ h a(v)) [m/s²]
W_PEDAL = 2  # the car's pedal in [−1, 1] (lane path)
W_V = 3  # its speed at the sub-step's start [m/s] (lane path; after the sub-steps, at the step's end,
# which the lane observation reads)
W_KAPPA = 4  # the curvature of its piece [1/m] (lane path; the lane observation's too)
W_POS = 5  # its position [m] (lane path)
W_TRAV = 6  # its distance travelled [m] (lane path)
W_REM = 7  # its distance left to the finish [m] (lane path)
W_END = 8  # the end of its piece [m] (lane path)
W_CAP = 9  # its piece's cap [m/s] (lane path; the lane observation's too)
W_PLAIN = 10  # 1.0: the sub-step is plain (``kernel.plain_substep``; lane path)
W_V1 = 11  # a plain sub-step's end speed [m/s] (lane path)
W_DS = 12  # its distance [m] (lane path)
W_WORK_J = 13  # its traction energy [J] (lane path)
W_INV_BRAKE = 14  # 1 / a⁻(v, κ) at the step's end [s²/m] (lane observation, ``observe.observe_cars_lane``)
W_MARGIN = 15  # the observed margin to the cap (lane observation)
W_GEAR_OBS = 16  # the observed gear (lane observation)
N_WORK = 17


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

# Configuration vector.
CF_DT = 0  # control step [s]
CF_NSUB = 1  # sub-steps per control step
CF_TOL = 2  # overspeed tolerance, relative
CF_TERMINATE = 3  # 1.0: terminate beyond the tolerance
# (CF_CLOSED, CF_LENGTH, CF_QSS_LAP, CF_QSS_FIRST, CF_PROGRESS_RATE and CF_TIME_LIMIT hold the first
# track's values; the kernels read each car's own from its row: ST_CLOSED, ST_LENGTH, ST_QSS_LAP,
# ST_QSS_FIRST, ST_PROGRESS_RATE, ST_TIME_LIMIT.)
CF_CLOSED = 4  # 1.0: closed track
CF_LENGTH = 5  # track length [m]
CF_QSS_LAP = 6  # QSS time [s] of every lap after the first (flying after a standing first lap)
CF_VSCALE = 7  # speed normalisation [m/s]
CF_W_OVER = 8  # overspeed penalty weight [s per m/s]
CF_CRASH = 9  # penalty for leaving the track [s]
CF_PROGRESS_QSS = 10  # 1.0: progress measured in QSS time; 0.0: distance × QSS lap / L
CF_LAPFRAC = 11  # 1.0: observe lap fraction
CF_PRIV = 12  # 1.0: observe the QSS speed (privileged)
CF_STALL = 13  # stall fraction: v below this × the QSS speed ends the episode (0: off)
CF_GAIN = 14  # pedal = clip(gain × action, −1, 1)
CF_TIME_LIMIT = 15  # episode clock limit [s] (truncation)
CF_SLIDE = 16  # slide loss: a slide ends this × the excess below the cap
CF_QSS_FIRST = 17  # QSS time of the first lap [s] (the standing lap of a standing run)
CF_PROGRESS_RATE = 18  # progress_reward="distance": QSS time of the run / its distance [s/m]
CF_VEHICLE_OBS = 19  # observed vehicle factors (0 unless observe_vehicle): columns ST_VEHICLE0 …
CF_LOOKAHEAD = 20  # 1.0: observe the braking need one control step ahead (braking_lookahead)
CF_THROTTLE_LOOK = 21  # 1.0: observe the need after a full-throttle step (throttle_lookahead; last obs value)
CF_EXACT_NEED = 22  # 1.0: braking need by the straight's full-braking distance (exact_braking_need)
N_CFG = 23

CAP_CLIP = 1.5  # caps observed up to 1.5 × v_scale (flat-out pieces read 1.5)
NEED_CLIP = 3.0  # braking need observed up to 3 (× full braking)
SLIDE_LOSS = 2.0  # default: a slide ends 2 × the excess below the cap (see kernel.move_substep)
MARGIN_GAIN = 10.0  # margin to the cap observed as 10 × (v_lim − v) / v_lim, clipped to ±1
N_BASE_OBS = 5  # v, cap here, margin, braking need, gear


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
