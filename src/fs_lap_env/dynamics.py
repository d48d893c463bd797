"""Batched, compiled time-stepping of cars along a track: the env's physics.

One kernel, ``step_cars``, advances any number of cars by one control step;
the single env calls it with one car, the vector env with all of them, so the
physics exists once. Accelerations come from ``vehicle.pedal_accel``, the same
envelope the QSS solver integrates.

Per sub-step of length h the acceleration a = pedal_accel(pedal, v, κ) is held
constant (κ of the piece at the sub-step's start), so v and s follow exact
constant-acceleration kinematics; the car stops at v = 0 rather than reversing.
The overspeed check covers the whole distance of every sub-step: on each piece
the sub-step overlaps, the speed is monotone, so its maximum is at one end of
the overlap, and that is compared with the piece's cap. Beyond the cap the
tyres slide: the speed at the sub-step's end is scrubbed back to the cap and
the excess is reported (and, beyond the tolerance, the car has left the track).
The finish line is found inside its sub-step, so lap times are not rounded to dt.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from fs_lap_env.vehicle import decel_max, gear_index, pedal_accel, P_NGEARS

# Car state columns.
ST_POS = 0  # position on the track [m] (wrapped into [0, L) on a closed track)
ST_TRAV = 1  # distance travelled since the episode start [m]
ST_V = 2  # speed [m/s]
ST_T = 3  # episode time [s]
ST_PIECE = 4  # index of the piece containing ST_POS
ST_QT0 = 5  # QSS time of the start position, unwrapped [s]
ST_START = 6  # start position [m]
ST_FINISH = 7  # distance to travel to the finish [m]
N_STATE = 8

# Per-step outputs.
OUT_EXCESS = 0  # largest speed above the cap over the step's path [m/s]
OUT_EXCESS_REL = 1  # the same relative to that cap
OUT_FINISHED = 2  # 1.0 when the finish distance was reached in this step
OUT_CRASHED = 3  # 1.0 when the excess passed the tolerance (terminate mode)
OUT_DT = 4  # time elapsed in the step [s] (less than dt when finishing)
OUT_DQSS = 5  # QSS time for the distance covered in the step [s]
OUT_DS = 6  # distance covered [m]
N_OUT = 7

# Configuration vector.
CF_DT = 0
CF_NSUB = 1
CF_TOL = 2  # overspeed tolerance, relative
CF_TERMINATE = 3  # 1.0: terminate beyond the tolerance
CF_LAPS = 4  # laps per episode
CF_CLOSED = 5
CF_LENGTH = 6
CF_QSS_LAP = 7  # QSS lap time [s]
CF_VSCALE = 8  # speed normalisation [m/s]
CF_W_OVER = 9  # overspeed penalty weight [s per m/s]
CF_CRASH = 10  # penalty for leaving the track [s]
CF_PROGRESS_QSS = 11  # 1.0: progress measured in QSS time; 0.0: distance × QSS lap / L
CF_LAPFRAC = 12  # 1.0: observe lap fraction
CF_PRIV = 13  # 1.0: observe the QSS speed (privileged)
N_CFG = 14

CAP_CLIP = 1.5  # caps observed up to 1.5 × v_scale (flat-out pieces read 1.5)
NEED_CLIP = 3.0  # braking need observed up to 3 (× full braking)
N_BASE_OBS = 5  # v, cap here, margin, braking need, gear


@njit(cache=True, inline="always")
def _qss_time(x_abs, qss_s, qss_t, closed, length, lap):
    """QSS time to reach unwrapped distance x_abs from the start line [s]."""
    if closed:
        laps = math.floor(x_abs / length)
        x = x_abs - laps * length
        base = laps * lap
    else:
        x = min(max(x_abs, 0.0), length)
        base = 0.0
    i = np.searchsorted(qss_s, x) - 1
    if i < 0:
        i = 0
    if i >= qss_s.shape[0] - 1:
        i = qss_s.shape[0] - 2
    f = (x - qss_s[i]) / (qss_s[i + 1] - qss_s[i])
    return base + qss_t[i] + f * (qss_t[i + 1] - qss_t[i])


@njit(cache=True, inline="always")
def _interp_grid(x, grid_s, grid_v):
    i = np.searchsorted(grid_s, x) - 1
    if i < 0:
        i = 0
    if i >= grid_s.shape[0] - 1:
        i = grid_s.shape[0] - 2
    f = (x - grid_s[i]) / (grid_s[i + 1] - grid_s[i])
    return grid_v[i] + f * (grid_v[i + 1] - grid_v[i])


@njit(cache=True)
def advance_car(state, pedal, cfg, piece_s, piece_kappa, piece_cap, p, out):
    """Advance one car (state row, modified in place) by one control step of cfg[CF_DT]."""
    dt = cfg[CF_DT]
    nsub = int(cfg[CF_NSUB])
    h = dt / nsub
    closed = cfg[CF_CLOSED] > 0.5
    length = cfg[CF_LENGTH]
    finish = state[ST_FINISH]
    tol = cfg[CF_TOL]
    npieces = piece_kappa.shape[0]
    pos = state[ST_POS]
    trav = state[ST_TRAV]
    v = state[ST_V]
    i = int(state[ST_PIECE])
    excess = 0.0
    excess_rel = 0.0
    elapsed = 0.0
    finished = 0.0
    crashed = 0.0
    dist = 0.0
    for _k in range(nsub):
        a = pedal_accel(pedal, v, piece_kappa[i], p)
        if v <= 0.0 and a <= 0.0:
            v = 0.0
            elapsed += h
            continue
        hh = h
        v1 = v + a * hh
        if v1 < 0.0:
            hh = v / (-a)
            v1 = 0.0
        ds = 0.5 * (v + v1) * hh
        rem = finish - trav
        if ds >= rem:
            # The finish line lies inside this sub-step: rem = v τ + ½ a τ².
            if abs(a) < 1e-12:
                tau = rem / v
            else:
                disc = v * v + 2.0 * a * rem
                tau = (-v + math.sqrt(max(disc, 0.0))) / a
            hh = min(max(tau, 0.0), hh)
            v1 = max(v + a * hh, 0.0)
            ds = rem
            finished = 1.0
        # Overspeed over the path [pos, pos + ds]: w(x) = v² + 2 a x is monotone in x.
        w0 = v * v
        x_lo = 0.0
        j = i
        offset = 0.0
        while True:
            end_rel = piece_s[j + 1] + offset - pos
            x_hi = min(end_rel, ds)
            vmax = math.sqrt(max(w0 + 2.0 * a * x_lo, w0 + 2.0 * a * x_hi, 0.0))
            cap = piece_cap[j]
            if vmax > cap + 1e-9:  # below 1 nm/s is rounding, not overspeed
                e = vmax - cap
                if e > excess:
                    excess = e
                if e / cap > excess_rel:
                    excess_rel = e / cap
            if end_rel >= ds:
                break
            x_lo = end_rel
            j += 1
            if j >= npieces:
                if not closed:
                    break
                j = 0
                offset += length
        # Move.
        pos += ds
        trav += ds
        dist += ds
        elapsed += hh
        v = v1
        if closed:
            if pos >= length:
                pos -= length
                i = 0
        else:
            if pos > length:
                pos = length
        while i < npieces - 1 and pos >= piece_s[i + 1]:
            i += 1
        if v > piece_cap[i]:
            v = piece_cap[i]  # tyres slide: the excess is scrubbed
        if cfg[CF_TERMINATE] > 0.5 and excess_rel > tol:
            crashed = 1.0
            break
        if finished > 0.5:
            break
    state[ST_POS] = pos
    state[ST_TRAV] = trav
    state[ST_V] = v
    state[ST_T] += elapsed
    state[ST_PIECE] = i
    out[OUT_EXCESS] = excess
    out[OUT_EXCESS_REL] = excess_rel
    out[OUT_FINISHED] = finished
    out[OUT_CRASHED] = crashed
    out[OUT_DT] = elapsed
    out[OUT_DS] = dist


@njit(cache=True)
def observe_car(state, cfg, piece_s, piece_kappa, piece_cap, preview_m, p, qss_s, qss_v, obs):
    """Write one car's observation vector (float32) into ``obs``.

    Layout: [v, cap here, cap − v, braking need, gear, preview caps…, (lap fraction), (QSS v)],
    speeds divided by cfg[CF_VSCALE].
    """
    vs = cfg[CF_VSCALE]
    closed = cfg[CF_CLOSED] > 0.5
    length = cfg[CF_LENGTH]
    npieces = piece_kappa.shape[0]
    pos = state[ST_POS]
    v = state[ST_V]
    i = int(state[ST_PIECE])
    cap_here = piece_cap[i]
    capc = CAP_CLIP * vs
    nprev = preview_m.shape[0]
    dmax = preview_m[nprev - 1]
    mins = np.full(nprev, np.inf)
    need = 0.0
    brake = decel_max(v, piece_kappa[i], p)
    j = i
    offset = 0.0
    while True:
        start_rel = piece_s[j] + offset - pos
        end_rel = piece_s[j + 1] + offset - pos
        if start_rel > dmax:
            break
        cap = piece_cap[j]
        lo = 0.0
        for k in range(nprev):
            hi = preview_m[k]
            if start_rel < hi and end_rel > lo and cap < mins[k]:
                mins[k] = cap
            lo = hi
        if start_rel > 0.0 and v > cap:
            nd = (v * v - cap * cap) / (2.0 * start_rel * brake)
            if nd > need:
                need = nd
        j += 1
        if j >= npieces:
            if not closed:
                break
            j = 0
            offset += length
    obs[0] = v / vs
    obs[1] = min(cap_here, capc) / vs
    obs[2] = (min(cap_here, capc) - v) / vs
    obs[3] = min(need, NEED_CLIP)
    obs[4] = (gear_index(v, p) + 1.0) / p[P_NGEARS]
    for k in range(nprev):
        obs[N_BASE_OBS + k] = min(mins[k], capc) / vs
    m = N_BASE_OBS + nprev
    if cfg[CF_LAPFRAC] > 0.5:
        obs[m] = pos / length
        m += 1
    if cfg[CF_PRIV] > 0.5:
        obs[m] = _interp_grid(pos, qss_s, qss_v) / vs


def _step_cars(states, pedals, cfg, piece_s, piece_kappa, piece_cap, p, qss_s, qss_t, qss_v,
              preview_m, outs, rewards, obs):
    """Advance every car one step; fill outputs, rewards [s] and observations.

    Reward per step (seconds): ΔT_qss − Δt − w_over · excess − crash_penalty · crashed,
    where ΔT_qss is the QSS time for the distance covered (or that distance × T_qss / L).
    """
    closed = cfg[CF_CLOSED] > 0.5
    length = cfg[CF_LENGTH]
    lap = cfg[CF_QSS_LAP]
    for b in prange(states.shape[0]):
        st = states[b]
        out = outs[b]
        x_before = st[ST_START] + st[ST_TRAV]
        advance_car(st, pedals[b], cfg, piece_s, piece_kappa, piece_cap, p, out)
        x_after = st[ST_START] + st[ST_TRAV]
        if cfg[CF_PROGRESS_QSS] > 0.5:
            dq = (_qss_time(x_after, qss_s, qss_t, closed, length, lap)
                  - _qss_time(x_before, qss_s, qss_t, closed, length, lap))
        else:
            dq = out[OUT_DS] * lap / length
        out[OUT_DQSS] = dq
        rewards[b] = dq - out[OUT_DT] - cfg[CF_W_OVER] * out[OUT_EXCESS] - cfg[CF_CRASH] * out[OUT_CRASHED]
        observe_car(st, cfg, piece_s, piece_kappa, piece_cap, preview_m, p, qss_s, qss_v, obs[b])


step_cars = njit(cache=True)(_step_cars)
step_cars_parallel = njit(cache=True, parallel=True)(_step_cars)
PARALLEL_MIN_CARS = 256  # below this the thread start-up costs more than it saves


@njit(cache=True)
def reference_pedals(states, cfg, piece_s, piece_kappa, piece_cap, p, env_s, env_v, out_pedals):
    """QSS-following pedal for each car: the largest pedal that keeps the car, over the
    whole step, under the braking envelope (full brake to every cap ahead) and the caps.

    Bisection over the pedal on copies of the state, with the env's own ``advance_car``.
    """
    trial = np.empty(N_STATE)
    out = np.empty(N_OUT)
    length = cfg[CF_LENGTH]
    for b in range(states.shape[0]):
        best = -1.0
        lo, hi = -1.0, 1.0
        for it in range(22):
            ped = hi if it == 0 else 0.5 * (lo + hi)
            trial[:] = states[b]
            advance_car(trial, ped, cfg, piece_s, piece_kappa, piece_cap, p, out)
            limit = _interp_grid(trial[ST_POS] % length if cfg[CF_CLOSED] > 0.5 else trial[ST_POS],
                                 env_s, env_v)
            ok = out[OUT_EXCESS] <= 1e-9 and trial[ST_V] <= limit + 1e-9
            if it == 0:
                if ok:
                    best = 1.0
                    break
                continue
            if ok:
                lo = ped
                best = ped
            else:
                hi = ped
        out_pedals[b] = best
