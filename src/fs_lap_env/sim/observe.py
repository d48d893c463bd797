"""Compiled observation of a car: speed, cap, margin, braking need, gear, preview, options.

Layout: the features of ``schema.OBSERVATION`` in order, [v, cap here, margin 10 (cap − v)/cap,
braking need, gear, preview caps…, then the opt-in ones], speeds divided by cfg[CF_VSCALE]. The
leading features sit at the constant columns ``OBS_*``; each opt-in one at the column its
``CF_OBS_*`` slot holds (−1: off), written by ``LapEngine`` from the same table.

``observe_car`` walks the pieces ahead (the definition); ``observe_car_tabled`` (the step
kernels') reads the same preview and braking need from the track's preview table
(``sim.preview``) in O(1) per car, and walks only where the table cannot decide.
``observe_cars_lane`` (the step kernels' for 16 or more cars of one fixed vehicle) is
``observe_car_tabled`` with the arithmetic that needs no look-up (1/a⁻, margin, gear) vectorised
over the cars; the same numbers (tested).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from numba.np.unsafe.ndarray import to_fixed_tuple

from fs_lap_env.models.vehicle import (
    N_LANE,
    P_NGEARS,
    accel_max,
    brake_distance_factor,
    decel_max,
    decel_max_lane,
    gear_index,
    gear_index_lane,
    straight_brake_coeffs,
)
from fs_lap_env.sim.layout import (
    next_piece,
    CAP_CLIP,
    CF_DT,
    CF_EXACT_NEED,
    CF_OBS_BRAKING_LOOKAHEAD,
    CF_OBS_LAP_FRACTION,
    CF_OBS_QSS_SPEED,
    CF_OBS_THROTTLE_LOOKAHEAD,
    CF_OBS_VEHICLE_FACTORS,
    CF_VEHICLE_OBS,
    CF_VSCALE,
    MARGIN_GAIN,
    NEED_CLIP,
    OBS_BRAKING_NEED,
    OBS_CAP_HERE,
    OBS_GEAR,
    OBS_MARGIN,
    OBS_PREVIEW,
    OBS_SPEED,
    ST_CLOSED,
    ST_G0,
    ST_G1,
    ST_LENGTH,
    ST_P0,
    ST_P1,
    ST_PIECE,
    ST_POS,
    ST_V,
    ST_VEHICLE0,
    W_CAP,
    W_GEAR_OBS,
    W_INV_BRAKE,
    W_KAPPA,
    W_MARGIN,
    W_V,
    fold_cap_into_preview,
    interp_grid_range,
    lap_index,
)
from fs_lap_env.sim.preview import EPS_M


@njit(cache=True, inline="always")
def observe_car(states, b, cfg, piece_s, piece_kappa, piece_cap, preview_m, p, qss_s, qss_v, obs):
    """Write car ``b``'s observation vector (float32) into row ``b`` of ``obs``, by the walk over
    the pieces ahead (``_preview_walk``)."""
    vs = cfg[CF_VSCALE]
    i = int(states[b, ST_PIECE])
    v = states[b, ST_V]
    inv_brake = 1.0 / decel_max(v, piece_kappa[i], p)
    brake_a0, brake_k = need_coeffs(cfg, p)
    need = _preview_walk(states, b, v, i, inv_brake, brake_a0, brake_k, vs, piece_s, piece_cap, preview_m,
                         obs)
    _observe_rest(states, b, cfg, v, i, need, piece_cap, preview_m, p, qss_s, qss_v, obs)
    if cfg[CF_OBS_BRAKING_LOOKAHEAD] >= 0.0 or cfg[CF_OBS_THROTTLE_LOOKAHEAD] >= 0.0:
        _observe_lookaheads(states, b, cfg, v, i, inv_brake, brake_a0, brake_k, piece_s, piece_kappa,
                            piece_cap, preview_m, p, obs)


@njit(cache=True, inline="always")
def need_coeffs(cfg, p):
    """(A, K) of the car's straight-line full braking a⁻(u, 0) = A + K u² for the braking need
    (``exact_braking_need``); K = 0 leaves the need at a⁻(v) held constant (the default)."""
    if cfg[CF_EXACT_NEED] > 0.5:
        return straight_brake_coeffs(p)
    return 1.0, 0.0


@njit(cache=True, inline="always")
def braking_need(v, cap, d, inv_brake, brake_a0, brake_k):
    """The braking need of a piece of cap ``cap`` at distance ``d`` > 0 ahead for a car at v > cap:
    (v² − cap²) / (2 d a⁻(v, κ here)), × ``brake_distance_factor`` when K > 0
    (``exact_braking_need``: the full-braking distance of a straight with a⁻ rising with speed, so
    1 is the braking envelope of a straight). Meaningful only where d > 0 and v > cap (the callers
    use it only there; elsewhere the factor is 1 or its value is discarded)."""
    nd = (v * v - cap * cap) * inv_brake / (2.0 * d)
    if brake_k > 0.0:
        nd *= brake_distance_factor(v, cap, brake_a0, brake_k)
    return nd


@njit(cache=True, inline="always")
def _observe_lookaheads(states, b, cfg, v, i, inv_brake, brake_a0, brake_k, piece_s, piece_kappa, piece_cap,
                        preview_m, p, obs):
    """The opt-in last values: the braking need one step ahead at the current speed
    (``braking_lookahead``), then after one full-throttle step (``throttle_lookahead``: the speed
    v1 = v + a⁺(v)·dt and the distance ½ (v + v1)·dt a full-throttle step would reach), each by
    ``lookahead_need``."""
    col_brake = int(cfg[CF_OBS_BRAKING_LOOKAHEAD])  # (−1: off; the columns: schema.OBSERVATION)
    col_throttle = int(cfg[CF_OBS_THROTTLE_LOOKAHEAD])
    if col_brake < 0 and col_throttle < 0:
        return
    dt = cfg[CF_DT]
    dmax = preview_m[preview_m.shape[0] - 1]
    if col_brake >= 0:
        obs[b, col_brake] = lookahead_need(states, b, v, i, inv_brake, brake_a0, brake_k, v * dt, piece_s,
                                           piece_cap, dmax)
    if col_throttle >= 0:
        v1 = v + accel_max(v, piece_kappa[i], p) * dt
        if v1 < 0.0:
            v1 = 0.0
        obs[b, col_throttle] = lookahead_need(states, b, v1, i, 1.0 / decel_max(v1, piece_kappa[i], p),
                                              brake_a0, brake_k, 0.5 * (v + v1) * dt, piece_s, piece_cap,
                                              dmax)


@njit(cache=True, inline="always")
def lookahead_need(states, b, v, i, inv_brake, brake_a0, brake_k, look_m, piece_s, piece_cap, dmax):
    """The braking need one control step ahead (``braking_lookahead``): max over the pieces ahead
    (0 < d ≤ ``dmax``) slower than v of (v² − cap²) / (2 (d − ``look_m``) a⁻(v)), ``look_m`` = v·dt
    the distance a step at the current speed covers; ``NEED_CLIP`` when such a piece starts within
    that distance (braking must start now), clipped to it.

    The braking need says how hard to brake if braking began here; a step later is where the
    decision lands. For a corner only a little slower than the car (a braking distance shorter
    than a step) the need stays small until the step that is already too late: this value rises
    to 1 one step before that. At most one lap is walked (a piece's nearest occurrence holds its
    largest need), so the work is bounded whatever the preview.
    """
    closed = states[b, ST_CLOSED] > 0.5  # the car's own track (packed layout)
    length = states[b, ST_LENGTH]
    p0 = int(states[b, ST_P0])
    p1 = int(states[b, ST_P1])
    pos = states[b, ST_POS]
    need = 0.0
    j = i
    offset = 0.0
    for _ in range(p1 - p0 + 1):
        start_rel = piece_s[j] + offset - pos
        if start_rel > dmax:
            break
        cap = piece_cap[j]
        if start_rel > 0.0 and v > cap:
            d = start_rel - look_m
            if d <= 0.0:
                return NEED_CLIP
            nd = braking_need(v, cap, d, inv_brake, brake_a0, brake_k)
            if nd > need:
                need = nd
        j, offset, more = next_piece(j, offset, p0, p1, closed, length)
        if not more:
            break
    return min(need, NEED_CLIP)


@njit(cache=True, inline="always")
def table_segment(pos, i, piece_s, pv_piece, pv_bucket, pv_seg):
    """The preview-table segment (``sim.preview``) holding position ``pos`` of piece ``i``, or −1
    when the walk must decide: no table, ``pos`` outside the piece, or within ``EPS_M`` of a
    breakpoint."""
    nb = pv_piece[i, 1]
    x = (pos - piece_s[i]) * pv_piece[i, 2]
    if not (x >= 0.0 and x < nb):  # (no table: nb = 0)
        return -1
    q = pv_bucket[int(pv_piece[i, 0]) + int(x)]
    last = int(pv_piece[i, 3])
    while q < last and pv_seg[q + 1, 0] <= pos:
        q += 1
    if pos - pv_seg[q, 0] > EPS_M and pv_seg[q + 1, 0] - pos > EPS_M:
        return q
    return -1


@njit(cache=True, inline="always")
def observe_car_tabled(states, b, cfg, piece_s, piece_kappa, piece_cap, preview_m, p, qss_s, qss_v,
                       pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand, obs):
    """``observe_car`` with the preview and the braking need's candidates read from the track's
    preview table (``sim.preview``) in O(1), the same numbers (the walk where the table cannot
    decide)."""
    vs = cfg[CF_VSCALE]
    i = int(states[b, ST_PIECE])
    v = states[b, ST_V]
    inv_brake = 1.0 / decel_max(v, piece_kappa[i], p)
    brake_a0, brake_k = need_coeffs(cfg, p)
    need = _tabled_preview_need(states, b, v, i, inv_brake, brake_a0, brake_k, vs, piece_s, piece_cap,
                                preview_m, pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand, obs)
    _observe_rest(states, b, cfg, v, i, need, piece_cap, preview_m, p, qss_s, qss_v, obs)
    if cfg[CF_OBS_BRAKING_LOOKAHEAD] >= 0.0 or cfg[CF_OBS_THROTTLE_LOOKAHEAD] >= 0.0:
        _observe_lookaheads(states, b, cfg, v, i, inv_brake, brake_a0, brake_k, piece_s, piece_kappa,
                            piece_cap, preview_m, p, obs)


@njit(cache=True, inline="always")
def _tabled_preview_need(states, b, v, i, inv_brake, brake_a0, brake_k, vs, piece_s, piece_cap, preview_m,
                         pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand, obs):
    """The preview minima into ``obs[b]`` and the braking need (returned) from the preview table, or
    by the walk where the table cannot decide."""
    pos = states[b, ST_POS]
    q = table_segment(pos, i, piece_s, pv_piece, pv_bucket, pv_seg)
    if q < 0:
        return preview_walk_call(states, b, v, i, inv_brake, brake_a0, brake_k, vs, piece_s, piece_cap,
                                 preview_m, obs)
    for k in range(preview_m.shape[0]):
        obs[b, OBS_PREVIEW + k] = pv_seg_obs[q, k]
    # the walk's braking need over the pieces that can hold its maximum, by its own operations
    need = 0.0
    for c in range(int(pv_seg[q, 1]), int(pv_seg[q, 2])):
        cap = pv_cand[c, 1]
        start_rel = pv_cand[c, 0] - pos
        nd = braking_need(v, cap, start_rel, inv_brake, brake_a0, brake_k)
        if start_rel > 0.0 and v > cap and nd > need:
            need = nd
    return need


@njit(cache=True, error_model="numpy", _nrt=False)
def observe_cars_lane(b0, b1, states, cfg, piece_s, piece_kappa, piece_cap, preview_m, p, lane_c, qss_s,
                      qss_v, pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand, obs, work):
    """``observe_car_tabled`` of cars b0…b1−1, all the one car ``p`` (lane constants ``lane_c``), with
    the per-car arithmetic that needs no look-up (a⁻'s inverse, the margin, the gear) vectorised
    over the cars in ``work``'s rows (``step.lane_substeps``'s pattern: gather, one loop that
    vectorises, then per car); the same numbers (tested).

    A function of its own, not inlined: the two step kernels share one compiled copy.
    """
    c = to_fixed_tuple(lane_c, N_LANE)
    vs = cfg[CF_VSCALE]
    capc = CAP_CLIP * vs
    for j in range(b1 - b0):
        b = np.uint64(b0 + j)
        i = int(states[b, ST_PIECE])
        work[W_V, b] = states[b, ST_V]
        work[W_KAPPA, b] = piece_kappa[i]
        work[W_CAP, b] = piece_cap[i]
    v_row, kappa_row, cap_row = work[W_V], work[W_KAPPA], work[W_CAP]
    inv_row, margin_row, gear_row = work[W_INV_BRAKE], work[W_MARGIN], work[W_GEAR_OBS]
    for j in range(b1 - b0):
        b = np.uint64(b0 + j)
        v = v_row[b]
        inv_row[b] = 1.0 / decel_max_lane(v, kappa_row[b], c)
        cap_obs = min(cap_row[b], capc)  # (_observe_rest's operations)
        margin = MARGIN_GAIN * (cap_obs - v) / cap_obs if cap_obs > 0.0 else -1.0
        margin_row[b] = min(max(margin, -1.0), 1.0)
        gear_row[b] = (gear_index_lane(v, c) + 1.0) / c[P_NGEARS]
    brake_a0, brake_k = need_coeffs(cfg, p)
    inv_vs = 1.0 / vs
    for j in range(b1 - b0):
        b = np.uint64(b0 + j)
        i = int(states[b, ST_PIECE])
        v = v_row[b]
        inv_brake = inv_row[b]
        need = _tabled_preview_need(states, b, v, i, inv_brake, brake_a0, brake_k, vs, piece_s, piece_cap,
                                    preview_m, pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand, obs)
        obs[b, OBS_SPEED] = v * inv_vs
        obs[b, OBS_CAP_HERE] = min(cap_row[b], capc) * inv_vs
        obs[b, OBS_MARGIN] = margin_row[b]
        obs[b, OBS_BRAKING_NEED] = min(need, NEED_CLIP)
        obs[b, OBS_GEAR] = gear_row[b]
    # The opt-in values in passes of their own, run only when asked for. Tested inside the loop
    # above (``cfg`` loaded again after each car's stores, their code in the loop's body), they cost
    # a 1 024-car observation with every option off ~4 µs from the line and ~5 µs with random starts
    # (scripts/bench_kernel_stages.py, three pairs of processes on a 2-core AMD EPYC Zen 3 host:
    # 30.0-30.7 against 26.0-27.6 µs, and 39.0-42.8 against 34.1-37.3 µs; a later series, with the
    # walk below out of line too: ``preview_walk_call``). They read nothing that loop writes.
    if cfg[CF_OBS_LAP_FRACTION] >= 0.0 or cfg[CF_OBS_QSS_SPEED] >= 0.0 or cfg[CF_OBS_VEHICLE_FACTORS] >= 0.0:
        for j in range(b1 - b0):
            b = np.uint64(b0 + j)
            _observe_options(states, b, cfg, preview_m, qss_s, qss_v, obs)
    if cfg[CF_OBS_BRAKING_LOOKAHEAD] >= 0.0 or cfg[CF_OBS_THROTTLE_LOOKAHEAD] >= 0.0:
        for j in range(b1 - b0):
            b = np.uint64(b0 + j)
            _observe_lookaheads(states, b, cfg, v_row[b], int(states[b, ST_PIECE]), inv_row[b], brake_a0,
                                brake_k, piece_s, piece_kappa, piece_cap, preview_m, p, obs)


@njit(cache=True, error_model="numpy", _nrt=False)
def preview_walk_call(states, b, v, i, inv_brake, brake_a0, brake_k, vs, piece_s, piece_cap, preview_m, obs):
    """``_preview_walk`` as a function of its own, called where the preview table cannot decide (near a
    breakpoint: rarely). Inlined, its loops made the observation's loop over cars bigger and slower:
    with it inlined (and the options already in passes of their own) the 1 024-car lane observation
    measured 26.0-27.6 µs from the line (3 processes), with this call 20.2-22.0 µs (6 processes),
    the code before both 30.0-30.7 and 28.7-29.3 µs in the processes alternating with them
    (scripts/bench_kernel_stages.py, two series on a 2-core AMD EPYC Zen 3 host)."""
    return _preview_walk(states, b, v, i, inv_brake, brake_a0, brake_k, vs, piece_s, piece_cap, preview_m,
                         obs)


@njit(cache=True, inline="always")
def _preview_walk(states, b, v, i, inv_brake, brake_a0, brake_k, vs, piece_s, piece_cap, preview_m, obs):
    """The preview minima into ``obs[b]`` and the braking need (returned), by one walk over the
    pieces ahead merged with the preview intervals (each piece updates only the contiguous run
    of intervals it overlaps)."""
    inv_vs = 1.0 / vs
    closed = states[b, ST_CLOSED] > 0.5  # the car's own track (packed layout)
    length = states[b, ST_LENGTH]
    p0 = int(states[b, ST_P0])
    p1 = int(states[b, ST_P1])
    pos = states[b, ST_POS]
    capc = CAP_CLIP * vs
    nprev = preview_m.shape[0]
    dmax = preview_m[nprev - 1]
    # The preview minima are kept in obs itself, as float32 caps / vs: scaling by 1/vs and
    # rounding to float32 both keep order, so the minimum of the rounded values is the
    # rounded minimum.
    for k in range(nprev):
        obs[b, OBS_PREVIEW + k] = np.float32(capc * inv_vs)
    need = 0.0
    if closed and dmax > 2.0 * length:
        # A preview longer than two laps would walk dmax / L laps (a preview of 1e15 m never
        # returned): the caps repeat every lap, so walk two laps with the intervals shifted.
        return _preview_periodic(pos, v, i, inv_brake, brake_a0, brake_k, length, p0, p1, piece_s, piece_cap,
                                 preview_m, inv_vs, b, obs)
    j = i
    offset = 0.0
    k_first = 0
    while True:
        start_rel = piece_s[j] + offset - pos
        if start_rel > dmax:
            break
        end_rel = piece_s[j + 1] + offset - pos
        cap = piece_cap[j]
        cap_obs = np.float32(cap * inv_vs)
        k_first = fold_cap_into_preview(preview_m, start_rel, end_rel, cap_obs, k_first, obs, b, OBS_PREVIEW)
        # Braking need of a slower piece ahead (computed always, used only then: no branch).
        nd = braking_need(v, cap, start_rel, inv_brake, brake_a0, brake_k)
        if start_rel > 0.0 and v > cap and nd > need:
            need = nd
        j, offset, more = next_piece(j, offset, p0, p1, closed, length)
        if not more:
            break
    return need


@njit(cache=True, inline="always")
def _observe_rest(states, b, cfg, v, i, need, piece_cap, preview_m, p, qss_s, qss_v, obs):
    """The observation but the preview: speed, cap here, margin, braking need, gear, options."""
    vs = cfg[CF_VSCALE]
    inv_vs = 1.0 / vs
    cap_here = piece_cap[i]
    capc = CAP_CLIP * vs
    obs[b, OBS_SPEED] = v * inv_vs
    obs[b, OBS_CAP_HERE] = min(cap_here, capc) * inv_vs
    cap_obs = min(cap_here, capc)
    margin = MARGIN_GAIN * (cap_obs - v) / cap_obs if cap_obs > 0.0 else -1.0
    obs[b, OBS_MARGIN] = min(max(margin, -1.0), 1.0)
    obs[b, OBS_BRAKING_NEED] = min(need, NEED_CLIP)
    obs[b, OBS_GEAR] = (gear_index(v, p) + 1.0) / p[P_NGEARS]
    _observe_options(states, b, cfg, preview_m, qss_s, qss_v, obs)


@njit(cache=True, inline="always")
def _observe_options(states, b, cfg, preview_m, qss_s, qss_v, obs):
    """The opt-in values after the preview: lap fraction, QSS speed (privileged), vehicle factors."""
    vs = cfg[CF_VSCALE]
    pos = states[b, ST_POS]
    length = states[b, ST_LENGTH]
    col = int(cfg[CF_OBS_LAP_FRACTION])  # each feature's first column, −1: off (schema.OBSERVATION)
    if col >= 0:
        obs[b, col] = pos / length
    col = int(cfg[CF_OBS_QSS_SPEED])
    if col >= 0:
        off = 0 if lap_index(states, b, cfg) == 0 else qss_s.shape[0]
        g0, g1 = int(states[b, ST_G0]), int(states[b, ST_G1])  # the car's track's grid
        obs[b, col] = interp_grid_range(pos, qss_s, qss_v, g0, g1, off) / vs
    col = int(cfg[CF_OBS_VEHICLE_FACTORS])
    if col >= 0:  # the episode's vehicle factors (observe_vehicle)
        for k in range(int(cfg[CF_VEHICLE_OBS])):
            obs[b, col + k] = states[b, ST_VEHICLE0 + k]


@njit(cache=True, inline="always")
def _preview_periodic(pos, v, i, inv_brake, brake_a0, brake_k, length, p0, p1, piece_s, piece_cap, preview_m,
                      inv_vs, b, obs):
    """The preview minima and braking need on a closed track for a preview longer than two laps,
    in O(pieces × intervals) whatever the distances: interval (lo, hi] ahead holds every cap
    when hi − lo ≥ L, else the caps of (lo − nL, hi − nL] with n = ⌊lo / L⌋, inside two laps.
    Returns the braking need (the first lap ahead holds every cap at its nearest)."""
    nprev = preview_m.shape[0]  # (the car's track: global pieces [p0, p1))
    need = 0.0
    j = i
    offset = 0.0
    while True:
        start_rel = piece_s[j] + offset - pos
        if start_rel > 2.0 * length:
            break
        end_rel = piece_s[j + 1] + offset - pos
        cap = piece_cap[j]
        cap_obs = np.float32(cap * inv_vs)
        for k in range(nprev):
            hi = preview_m[k]
            lo = preview_m[k - 1] if k > 0 else 0.0
            if hi - lo >= length:
                meets = True
            else:
                shift = math.floor(lo / length) * length
                meets = (hi - shift > start_rel) & ((k == 0) | (lo - shift < end_rel))
            if meets:
                obs[b, OBS_PREVIEW + k] = min(obs[b, OBS_PREVIEW + k], cap_obs)
        if start_rel > 0.0 and start_rel <= length and v > cap:
            nd = braking_need(v, cap, start_rel, inv_brake, brake_a0, brake_k)
            if nd > need:
                need = nd
        j += 1
        if j >= p1:
            j = p0
            offset += length
    return need


@njit(cache=True, error_model="numpy", _nrt=False)
def observe_cars(states, cfg, piece_s, piece_kappa, piece_cap, preview_m, car_p, qss_s, qss_v, obs):
    """Observations of every car (after a reset); ``car_p``: each car's packed vehicle (row b)."""
    for b in range(states.shape[0]):
        observe_car(states, b, cfg, piece_s, piece_kappa, piece_cap, preview_m, car_p[b], qss_s,
                    qss_v, obs)


@njit(cache=True, error_model="numpy", _nrt=False)
def observe_cars_tabled(states, cfg, piece_s, piece_kappa, piece_cap, preview_m, car_p, qss_s, qss_v,
                        pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand, obs):
    """``observe_cars`` through the preview tables (the same observations, as the step kernels)."""
    for b in range(states.shape[0]):
        observe_car_tabled(states, b, cfg, piece_s, piece_kappa, piece_cap, preview_m, car_p[b],
                           qss_s, qss_v, pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand, obs)
