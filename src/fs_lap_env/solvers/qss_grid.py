"""Quasi-steady-state (QSS) lap-time solver: the exact optimum of the 1-D point-mass problem.

The problem: choose v(s) ≥ 0 to minimise ∫ ds / v subject to
``dv²/ds ∈ [−2 a⁻(v, κ), 2 a⁺(v, κ)]`` and ``v ≤ v_lim(κ)``. Its solution is the
largest feasible speed everywhere: the pointwise minimum of the speed cap, the
forward full-throttle pass and the backward full-brake pass. On a grid that
places a node on every piece boundary (curvature is constant between nodes),
each pass integrates w = v² over each interval with a Heun step, split into sub-steps
where its error estimate asks (``STEP_RTOL``), and sums its time along the way; an
interval is timed over its profile min(cap, F, B) (throttle curve F, brake curve B).
Gear shifts make a⁺ discontinuous, so the lap time converges about first order. The
default grid (``resolution_m=None``) splits each piece into cells of at most
min(2.5 m, L/2000), within 1e-4 relative of the converged lap on the shipped tracks;
the CLI and the envs use 0.05 m (see ``docs/qss.md`` for the tables).

A flying lap is periodic, v(0) = v(L): both passes start at the node with the
lowest cap, where any periodic optimum sits at that cap, and run once round
the loop. A track with no binding cap is iterated lap after lap to its fixed point.
The node caps, the periodic start, its top-speed rule and tolerance come from the pass
core shared with the closed-form solver (:mod:`fs_lap_env.solvers.passes`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import numpy as np
from numba import njit, prange

from fs_lap_env._openmp import load_threads
from fs_lap_env.errors import InputError
from fs_lap_env.models.track import Track, load_track
from fs_lap_env.models.vehicle import (
    N_PARAMS,
    VehicleParams,
    accel_max,
    corner_speed_limit,
    decel_max,
    gear_index,
    load_vehicle,
)
from fs_lap_env.solvers.passes import (
    MAX_PERIODIC_LAPS,
    lowest_node,
    node_caps2,
    periodic_converged,
    periodic_start_w2,
    resolve_inputs,
)

DEFAULT_RESOLUTION_M = 0.05  # the grid of the CLI and the envs (docs/model.md; braking points within 1 mm)
AUTO_CELL_M = 2.5  # resolution_m=None: every piece split into equal cells of at most this [m] …
AUTO_MIN_CELLS = 2000  # … and of at most lap length / AUTO_MIN_CELLS
STEP_RTOL = 1e-3  # local error allowed per Heun step, relative to max(v², 1 m²/s²) (see _step)
MIN_RESOLUTION_M = 1e-3
MAX_RESOLUTION_M = 5.0
MAX_GRID_INTERVALS = 10_000_000  # about 0.5 GB of solver arrays


def check_resolution(track: Track, resolution_m) -> float:
    """The grid spacing to use [m]: ``resolution_m``, or for None the automatic rule
    min(AUTO_CELL_M, lap length / AUTO_MIN_CELLS) (each piece then split into equal cells no
    longer than that); InputError when it
    is not a number in [MIN_RESOLUTION_M, MAX_RESOLUTION_M] or gives more than MAX_GRID_INTERVALS."""
    if resolution_m is None:
        return max(MIN_RESOLUTION_M, min(AUTO_CELL_M, track.length_m / AUTO_MIN_CELLS))
    if isinstance(resolution_m, bool) or not isinstance(resolution_m, (int, float, np.floating, np.integer)):
        raise InputError(f"resolution_m must be a number of metres, got {resolution_m!r}")
    r = float(resolution_m)
    if not MIN_RESOLUTION_M <= r <= MAX_RESOLUTION_M:
        raise InputError(
            f"resolution_m: {resolution_m!r} m is outside the allowed {MIN_RESOLUTION_M:g} … "
            f"{MAX_RESOLUTION_M:g} m (grid spacing of the QSS solver)"
        )
    n = math.ceil(track.length_m / r)
    if n > MAX_GRID_INTERVALS:
        raise InputError(
            f"resolution_m: {r:g} m on the {track.length_m:.6g} m of {track.name} gives {n} grid intervals, "
            f"more than {MAX_GRID_INTERVALS}; use at least {track.length_m / MAX_GRID_INTERVALS:.3g} m"
        )
    return r


@njit(cache=True)
def piece_caps(piece_kappa: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Speed cap v_lim of each piece [m/s] (inf where flat out)."""
    out = np.empty(piece_kappa.shape[0])
    for i in range(piece_kappa.shape[0]):
        out[i] = corner_speed_limit(piece_kappa[i], p)
    return out


@njit(cache=True, inline="always")
def _heun(w: float, kappa: float, ds: float, p: np.ndarray, braking: bool) -> float:
    """Integrate w = v² over ds at full throttle (or, backwards, full brake)."""
    if w == math.inf:
        # No cap behind the braking envelope (an open finish on a straight): it stays
        # unbounded. Evaluating the envelope at inf gives nan (inf·0 in the ellipse).
        return w
    v = math.sqrt(w)
    k1 = 2.0 * (decel_max(v, kappa, p) if braking else accel_max(v, kappa, p))
    w1 = w + ds * k1
    if w1 < 0.0:
        w1 = 0.0
    v1 = math.sqrt(w1)
    k2 = 2.0 * (decel_max(v1, kappa, p) if braking else accel_max(v1, kappa, p))
    if k1 > 0.0 and k2 < 0.0:
        # The step crosses an equilibrium a⁺ = 0 (with the friction ellipse: the corner cap,
        # where a⁺ falls steeply). The exact w rises monotonically towards it; Heun's
        # average would stall at a spurious fixed point below it, so take the Euler step,
        # which the caller clips to the cap.
        return w1
    out = w + 0.5 * ds * (k1 + k2)
    return out if out > 0.0 else 0.0


MAX_SUBSTEPS = 64  # Heun sub-steps at most within one grid interval


@njit(cache=True, inline="always")
def _linear_time(wa: float, wb: float, d: float) -> float:
    """Time over d [m] with v² linear from wa to wb (constant acceleration) [s]."""
    vs = math.sqrt(wa) + math.sqrt(wb)
    if vs > 0.0:
        return 2.0 * d / vs
    return 0.0 if d == 0.0 else math.inf


@njit(cache=True, inline="always")
def _capped_time(wa: float, wb: float, d: float, cap2: float) -> float:
    """Time over d with v² = min(cap², linear from wa to wb) [s]."""
    if wa <= cap2 and wb <= cap2:
        return _linear_time(wa, wb, d)
    if wa >= cap2 and wb >= cap2:
        return d / math.sqrt(cap2)
    x = d * (cap2 - wa) / (wb - wa)
    if wa < cap2:
        return _linear_time(wa, cap2, x) + (d - x) / math.sqrt(cap2)
    return x / math.sqrt(cap2) + _linear_time(cap2, wb, d - x)


@njit(cache=True, inline="always")
def _step(w: float, kappa: float, ds: float, p: np.ndarray, braking: bool, rtol: float,
          cap2: float) -> tuple[float, float]:
    """One grid interval of a pass: (v² at its other end, time along min(cap², curve) [s]).

    A Heun step, split into sub-steps where its local error estimate (half the difference of
    the Euler and Heun slopes times ds, in v²) exceeds ``rtol · max(v², 1 m²/s²)``: near a
    friction-ellipse cap, at a gear shift, or on a long interval the sub-steps keep the error
    controlled whatever the grid spacing. The time is summed over the sub-steps, each at
    constant acceleration, with the curve held at the cap where it would pass it.
    """
    if w == math.inf:
        return w, (ds / math.sqrt(cap2) if cap2 < math.inf else 0.0)
    v = math.sqrt(w)
    k1 = 2.0 * (decel_max(v, kappa, p) if braking else accel_max(v, kappa, p))
    w1 = w + ds * k1
    if w1 < 0.0:
        w1 = 0.0
    k2 = 2.0 * (decel_max(math.sqrt(w1), kappa, p) if braking else accel_max(math.sqrt(w1), kappa, p))
    tol = rtol * max(w, 1.0)
    est = 0.5 * ds * abs(k2 - k1)
    if est <= tol:
        if k1 > 0.0 and k2 < 0.0:
            out = w1  # crossing the equilibrium a⁺ = 0: the Euler step (see _heun)
        else:
            out = w + 0.5 * ds * (k1 + k2)
            if out < 0.0:
                out = 0.0
        return out, _capped_time(w, out, ds, cap2)
    m = int(math.ceil(math.sqrt(est / tol)))
    if m > MAX_SUBSTEPS:
        m = MAX_SUBSTEPS
    h = ds / m
    t = 0.0
    for _ in range(m):
        wn = _heun(w, kappa, h, p, braking)
        t += _capped_time(w, wn, h, cap2)
        w = wn
    return w, t


@njit(cache=True)
def _passes(cap2_piece, piece, kappa, ds, p, closed, standing, out_w, out_fwd, out_brake,
            out_fwd_end, out_brake_start, out_t_fwd, out_t_brake, rtol):
    """Forward and backward passes: speeds² at nodes into out_w = min(out_fwd, out_brake).

    out_fwd: full throttle from the start, clipped by the caps; out_brake: the braking
    envelope (full brake backwards from the caps), the fastest speed from which every
    cap ahead can still be met. out_fwd_end[i] / out_brake_start[i]: the full-throttle
    curve at the end of interval i and the full-brake curve at its start, before the node
    caps clip them (the two curves the profile inside the interval is made of).
    The node caps, the periodic start, its top-speed rule and tolerance are the pass core's
    (:mod:`fs_lap_env.solvers.passes`).
    """
    n = ds.shape[0]
    node_cap2 = np.empty(n + 1)
    node_caps2(cap2_piece, piece, closed, node_cap2)

    if standing or not closed:
        # Forward from the start (standing: rest), backward from the free finish.
        w = 0.0 if standing else node_cap2[0]
        out_fwd[0] = w
        for i in range(n):
            w, out_t_fwd[i] = _step(w, kappa[i], ds[i], p, False, rtol, cap2_piece[piece[i]])
            out_fwd_end[i] = w
            c = node_cap2[i + 1]
            if w > c:
                w = c
            out_fwd[i + 1] = w
        w = node_cap2[n]
        out_brake[n] = w
        for i in range(n - 1, -1, -1):
            w, out_t_brake[i] = _step(w, kappa[i], ds[i], p, True, rtol, cap2_piece[piece[i]])
            out_brake_start[i] = w
            if w > node_cap2[i]:
                w = node_cap2[i]
            out_brake[i] = w
        for j in range(n + 1):
            out_w[j] = min(out_fwd[j], out_brake[j])
        return

    # Periodic lap: start both passes at the lowest node cap (or the top speed below it).
    k0 = lowest_node(node_cap2, n)
    w0 = periodic_start_w2(node_cap2[k0], kappa[(k0 - 1) % n], kappa[k0 % n], kappa, p)
    for _lap in range(MAX_PERIODIC_LAPS):
        w = w0
        out_fwd[k0] = w
        for m in range(n):
            i = (k0 + m) % n
            w, out_t_fwd[i] = _step(w, kappa[i], ds[i], p, False, rtol, cap2_piece[piece[i]])
            out_fwd_end[i] = w
            c = node_cap2[i + 1]
            if w > c:
                w = c
            out_fwd[(i + 1) % n] = w
        if periodic_converged(w, w0):
            break
        w0 = w
    out_fwd[n] = out_fwd[0]
    w = node_cap2[k0] if math.isfinite(node_cap2[k0]) else out_fwd[k0]
    out_brake[k0] = w
    for m in range(n):
        i = (k0 - 1 - m) % n
        w, out_t_brake[i] = _step(w, kappa[i], ds[i], p, True, rtol, cap2_piece[piece[i]])
        out_brake_start[i] = w
        if w > node_cap2[i]:
            w = node_cap2[i]
        out_brake[i] = w
    out_brake[n] = out_brake[0]
    for j in range(n + 1):
        out_w[j] = min(out_fwd[j], out_brake[j])


@njit(cache=True, inline="always")
def _cell(f0, f1, b0, b1, cap2, h, t_f, t_b):
    """The profile min(cap², F, B) inside one interval of length h, F and B linear in v².

    F: full throttle from f0 (start) to f1 (end); B: full brake from b0 (start) to b1 (end).
    t_f, t_b: the times the passes summed along min(cap², F) and min(cap², B) over the interval.
    Returns (time [s], x where braking starts (nan: no braking in the interval), v² there).
    """
    if b1 == math.inf:  # no braking envelope (the free finish of an open run)
        return t_f, math.nan, math.nan
    g0 = f0 - b0
    g1 = f1 - b1
    if g0 <= 0.0 and g1 <= 0.0:  # throttle curve below the brake curve throughout
        return t_f, math.nan, math.nan
    if g0 > 0.0 and g1 < 0.0:
        # Brake curve first, then the throttle curve (a car above its top speed, slowing
        # on full throttle faster than it may brake): braking from the start of the interval.
        x = h * g0 / (g0 - g1)
        t = _capped_time(b0, b0 + (b1 - b0) * (x / h), x, cap2)
        t += _capped_time(f0 + (f1 - f0) * (x / h), f1, h - x, cap2)
        if b0 < cap2 * (1.0 - 1e-12):
            return t, 0.0, b0
        return t, math.nan, math.nan
    x = 0.0 if g0 >= 0.0 else h * g0 / (g0 - g1)  # F − B is linear: one crossing
    wx = b0 + (b1 - b0) * (x / h)
    if x > 0.0:
        t = _capped_time(f0, f0 + (f1 - f0) * (x / h), x, cap2) + _capped_time(wx, b1, h - x, cap2)
    else:
        t = t_b  # braking throughout: the time the brake pass summed
    if not b1 < cap2 * (1.0 - 1e-12):
        return t, math.nan, math.nan  # the brake curve never dips below the cap here
    if wx > cap2:  # the cap holds until the brake curve meets it
        x = x + (h - x) * (wx - cap2) / (wx - b1)
        wx = cap2
    return t, x, wx


# The interval-timing functions other solvers share (solvers/energy.py times its laps with these, so a
# budget at or above the flat-out energy reproduces this solver's lap to the bit):
linear_time = _linear_time  # (wa, wb, d) -> time [s] with v² linear from wa to wb over d [m]
capped_time = _capped_time  # (wa, wb, d, cap2) -> time [s] along min(cap², linear v²)
pass_step = _step  # (w, kappa, ds, p, braking, rtol, cap2) -> (v² at the far end, time [s]) of one interval
interval_profile = _cell  # (f0, f1, b0, b1, cap2, h, t_f, t_b) -> (time [s], braking onset [m], v² there)


@njit(cache=True)
def _times(fwd, brake, fwd_end, brake_start, t_fwd, t_brake, cap2_piece, piece, ds, out_t):
    """Cumulative time at nodes [s], each interval timed over its profile min(cap, F, B);
    inf if the car is stuck at rest."""
    t = 0.0
    out_t[0] = 0.0
    for i in range(ds.shape[0]):
        dt, _x, _w = _cell(fwd[i], fwd_end[i], brake_start[i], brake[i + 1], cap2_piece[piece[i]], ds[i],
                           t_fwd[i], t_brake[i])
        t += dt
        out_t[i + 1] = t
    return t


BRAKE_POINT_SUBSTEPS = 64  # sub-steps over which a braking point is refined inside its interval


@njit(cache=True)
def _brake_starts(fwd, brake, fwd_end, brake_start, t_fwd, t_brake, cap2_piece, piece, ds, kappa, p,
                  out_x, out_w):
    """Per interval: distance from its start where braking begins [m] (nan: none) and v² there.

    Where braking begins inside an interval, the full-throttle curve (from the start node) and
    the full-brake curve (back from the end node) are integrated again over
    BRAKE_POINT_SUBSTEPS Heun sub-steps and the point is where the brake curve first drops
    below min(cap, throttle curve), interpolated within its sub-step: the braking point is
    then as accurate as the node speeds, whatever the grid spacing.
    """
    m = BRAKE_POINT_SUBSTEPS
    wf = np.empty(m + 1)
    wb = np.empty(m + 1)
    for i in range(ds.shape[0]):
        cap2 = cap2_piece[piece[i]]
        _t, x, w = _cell(fwd[i], fwd_end[i], brake_start[i], brake[i + 1], cap2, ds[i], t_fwd[i], t_brake[i])
        if x > 0.0:
            h = ds[i] / m
            wf[0] = fwd[i]
            for j in range(m):
                wf[j + 1] = _heun(wf[j], kappa[i], h, p, False)
            wb[m] = brake[i + 1]
            for j in range(m - 1, -1, -1):
                wb[j] = _heun(wb[j + 1], kappa[i], h, p, True)
            g_prev = min(wf[0], cap2) - wb[0]
            for j in range(1, m + 1):
                g = min(wf[j], cap2) - wb[j]
                if g > 0.0 and g_prev <= 0.0:
                    r = g_prev / (g_prev - g)  # in [0, 1)
                    x = (j - 1 + r) * h
                    w = wb[j - 1] + (wb[j] - wb[j - 1]) * r
                    break
                g_prev = g
        out_x[i] = x
        out_w[i] = w


@njit(cache=True)
def _lap_time_kernel(piece_kappa, piece, kappa, ds, p, closed, standing, rtol):
    cap2 = piece_caps(piece_kappa, p) ** 2
    n = ds.shape[0]
    w = np.empty(n + 1)
    fwd = np.empty(n + 1)
    brake = np.empty(n + 1)
    fwd_end = np.empty(n)
    brake_start = np.empty(n)
    t_fwd = np.empty(n)
    t_brake = np.empty(n)
    t = np.empty(n + 1)
    _passes(cap2, piece, kappa, ds, p, closed, standing, w, fwd, brake, fwd_end, brake_start, t_fwd,
            t_brake, rtol)
    return _times(fwd, brake, fwd_end, brake_start, t_fwd, t_brake, cap2, piece, ds, t)


@njit(cache=True, parallel=True)
def _batch_lap_times(piece_kappa, piece, kappa, ds, packed, closed, standing, rtol):
    out = np.empty(packed.shape[0])
    for b in prange(packed.shape[0]):
        out[b] = _lap_time_kernel(piece_kappa, piece, kappa, ds, packed[b], closed, standing, rtol)
    return out


@dataclass(frozen=True)
class SegmentResult:
    """QSS figures for one named section of the track (speeds m/s, time s)."""

    name: str
    kind: str
    radius_m: float
    length_m: float
    v_cap_m_s: float
    entry_m_s: float
    exit_m_s: float
    min_m_s: float
    max_m_s: float
    time_s: float


@dataclass(frozen=True)
class BrakingZone:
    """A maximal interval of falling QSS speed, ending where the next corner's cap is reached.

    Attributes:
        s_start_m: braking point, distance from the start line [m].
        s_end_m: end of braking [m].
        corner: section whose cap ends the zone.
        before_corner_m: distance from the braking point to that corner's entry [m].
        v_start_m_s, v_end_m_s: speeds at the braking point and at the end [m/s].
    """

    index: int
    s_start_m: float
    s_end_m: float
    corner: str
    corner_entry_m: float
    before_corner_m: float
    v_start_m_s: float
    v_end_m_s: float

    @property
    def length_m(self) -> float:
        return self.s_end_m - self.s_start_m


_ZONE_FIELDS = ("s_start_m", "s_end_m", "corner", "corner_entry_m", "before_corner_m",
                "v_start_m_s", "v_end_m_s")


class QSSResult:
    """A solved QSS lap: arrays along s and the tables built from them.

    Attributes:
        s_m, v_m_s, t_s: node distance [m], speed [m/s], time [s].
        lap_time_s: total time [s].
    """

    def __init__(self, track: Track, vehicle: VehicleParams, start: str, ds_m: float,
                 s: np.ndarray, piece: np.ndarray, kappa: np.ndarray, w: np.ndarray,
                 w_fwd: np.ndarray, w_brake: np.ndarray, t: np.ndarray, caps: np.ndarray,
                 cell_curves: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]):
        self.track = track
        self.vehicle = vehicle
        self.start = start
        self.resolution_m = ds_m
        self.s_m = s
        self.piece_of_interval = piece
        self.kappa = kappa
        self.v_m_s = np.sqrt(w)
        self.v_forward_m_s = np.sqrt(w_fwd)
        self.v_brake_envelope_m_s = np.sqrt(w_brake)
        self.t_s = t
        self.piece_caps_m_s = caps
        self.lap_time_s = float(t[-1])
        # Per interval: throttle curve v² at its end, brake curve v² at its start (both before the
        # node caps), and the times the passes summed along each (for braking points).
        self._cell_curves = cell_curves

    @cached_property
    def gear(self) -> np.ndarray:
        """Gear (1-based) at each node."""
        p = self.vehicle.packed
        return np.array([gear_index(v, p) + 1 for v in self.v_m_s])

    @cached_property
    def cap_m_s(self) -> np.ndarray:
        """Speed cap at each node [m/s]: the lower of the two adjacent intervals' caps."""
        c = self.piece_caps_m_s[self.piece_of_interval]
        left = np.concatenate(([c[-1] if self.track.closed else c[0]], c))
        right = np.concatenate((c, [c[0] if self.track.closed else c[-1]]))
        return np.minimum(left, right)

    def speed_at(self, s_m: np.ndarray | float) -> np.ndarray:
        """QSS speed at distance s (wrapped on a closed track) [m/s]."""
        return np.interp(self._wrap(s_m), self.s_m, self.v_m_s)

    def time_at(self, s_m: np.ndarray | float) -> np.ndarray:
        """QSS time to reach distance s from the start line [s]."""
        return np.interp(self._wrap(s_m), self.s_m, self.t_s)

    def _wrap(self, s_m):
        s = np.asarray(s_m, dtype=float)
        return np.mod(s, self.track.length_m) if self.track.closed else s

    @cached_property
    def segments(self) -> list[SegmentResult]:
        """Per-section table: entry, exit, min, max speed and time."""
        out = []
        for k, sec in enumerate(self.track.sections):
            i0 = int(np.searchsorted(self.s_m, sec.s_start_m - 1e-9))
            i1 = int(np.searchsorted(self.s_m, sec.s_end_m - 1e-9))
            v = self.v_m_s[i0 : i1 + 1]
            pieces = np.flatnonzero(self.track.piece_section == k)
            cap = float(np.min(self.piece_caps_m_s[pieces]))
            out.append(SegmentResult(
                sec.name, sec.kind, sec.radius_m, sec.length_m, cap,
                float(v[0]), float(v[-1]), float(v.min()), float(v.max()),
                float(self.t_s[i1] - self.t_s[i0]),
            ))
        return out

    @cached_property
    def _brake_start_in_interval(self) -> tuple[np.ndarray, np.ndarray]:
        """Per interval: distance from its start where braking begins [m] (nan: none), v² there."""
        n = len(self.s_m) - 1
        x, w = np.empty(n), np.empty(n)
        _brake_starts(self.v_forward_m_s**2, self.v_brake_envelope_m_s**2, *self._cell_curves,
                      self.piece_caps_m_s**2, self.piece_of_interval, np.diff(self.s_m), self.kappa,
                      self.vehicle.packed, x, w)
        return x, w

    @cached_property
    def braking_zones(self) -> list[BrakingZone]:
        """Braking zones (docs/model.md §7): where the brake curve sets the speed below the throttle curve
        and the cap. Each braking point is found inside its interval (where the full-throttle and
        full-brake curves, linear in v² there, cross), so a zone shorter than one interval is found
        too."""
        x, wx = self._brake_start_in_interval
        n = len(x)
        braking = ~np.isnan(x)
        if not braking.any():
            return []
        closed = self.track.closed
        # Interval i continues the zone of interval i − 1 when both brake and i brakes from its start.
        prev = np.roll(braking, 1)
        if not closed or self.start == "standing":
            prev[0] = False
        cont = braking & prev & (x == 0.0)
        starts = np.flatnonzero(braking & ~cont)
        if not len(starts):  # a closed lap braking everywhere cannot happen (it must reach a cap)
            return []
        zones = []
        L = self.track.length_m
        for i0 in starts:
            i = int(i0)
            while (closed or i + 1 < n) and cont[(i + 1) % n] and (i + 1) % n != i0:
                i = (i + 1) % n
            i_end = i + 1
            s0 = float(self.s_m[i0] + x[i0])
            s1 = float(self.s_m[i_end])
            # The corner whose cap ends the zone is the interval after the end node.
            nxt = i_end % n if closed else min(i_end, n - 1)
            sec = self.track.sections[int(self.track.piece_section[self.piece_of_interval[nxt]])]
            entry = sec.s_start_m
            before = (entry - s0) % L if closed else entry - s0
            zones.append(BrakingZone(len(zones) + 1, s0, s1, sec.name, entry, before,
                                     float(math.sqrt(wx[i0])), float(self.v_m_s[i_end])))
        zones.sort(key=lambda z: z.s_start_m)
        return [BrakingZone(k + 1, *[getattr(z, f) for f in _ZONE_FIELDS]) for k, z in enumerate(zones)]

    def to_dict(self) -> dict:
        """Machine-readable results (units in the key names)."""
        return {
            "track": self.track.name,
            "vehicle": self.vehicle.name,
            "start": self.start,
            "resolution_m": self.resolution_m,
            "lap_length_m": self.track.length_m,
            "lap_time_s": self.lap_time_s,
            "v_max_m_s": float(self.v_m_s.max()),
            "v_min_m_s": float(self.v_m_s.min()),
            "segments": [
                {
                    "name": sg.name, "type": sg.kind,
                    "radius_m": None if math.isinf(sg.radius_m) else sg.radius_m,
                    "length_m": sg.length_m,
                    "v_cap_m_s": None if math.isinf(sg.v_cap_m_s) else sg.v_cap_m_s,
                    "entry_m_s": sg.entry_m_s, "exit_m_s": sg.exit_m_s,
                    "min_m_s": sg.min_m_s, "max_m_s": sg.max_m_s, "time_s": sg.time_s,
                }
                for sg in self.segments
            ],
            "braking_zones": [
                {
                    "index": z.index, "braking_point_m": z.s_start_m, "end_m": z.s_end_m,
                    "corner": z.corner, "corner_entry_m": z.corner_entry_m,
                    "before_corner_m": z.before_corner_m,
                    "v_start_m_s": z.v_start_m_s, "v_end_m_s": z.v_end_m_s,
                }
                for z in self.braking_zones
            ],
        }


_GRID_CACHE: dict[tuple[int, float], tuple] = {}


def _grid(track: Track, ds_m: float):
    key = (id(track), ds_m)
    hit = _GRID_CACHE.get(key)
    if hit is None or hit[0] is not track:
        s, kappa, piece = track.grid(ds_m)
        hit = (track, s, np.ascontiguousarray(kappa), np.ascontiguousarray(piece), np.diff(s))
        if len(_GRID_CACHE) > 64:
            _GRID_CACHE.clear()
        _GRID_CACHE[key] = hit
    return hit[1:]


def solve_qss(
    track: Track | str,
    vehicle: VehicleParams | str,
    start: Literal["standing", "flying"] | None = None,
    resolution_m: float | None = None,
) -> QSSResult:
    """Solve the QSS lap of ``vehicle`` on ``track``.

    Args:
        track: a Track, a shipped track name or a track file.
        vehicle: VehicleParams, a preset name or a vehicle YAML file.
        start: "standing" (v(0) = 0) or "flying" (periodic); default: the track's.
        resolution_m: grid spacing [m] in [1e-3, 5]; every piece boundary is a node. None
            (default): cells of at most min(2.5 m, lap length / 2000) per piece, with the Heun sub-steps
            of every pass error-controlled (STEP_RTOL), within 1e-4 of the converged lap on the
            shipped tracks (docs/qss.md). The CLI and the envs use DEFAULT_RESOLUTION_M = 0.05 m.
    """
    track, vehicle, start = resolve_inputs(track, vehicle, start)
    resolution_m = check_resolution(track, resolution_m)
    s, kappa, piece, ds = _grid(track, resolution_m)
    p = vehicle.packed
    caps = piece_caps(track.piece_kappa, p)
    cap2 = caps**2
    w, fwd, brake, t = (np.empty(len(s)) for _ in range(4))
    fwd_end, brake_start, t_fwd, t_brake = (np.empty(len(ds)) for _ in range(4))
    _passes(cap2, piece, kappa, ds, p, track.closed, start == "standing", w, fwd, brake, fwd_end,
            brake_start, t_fwd, t_brake, STEP_RTOL)
    lap = _times(fwd, brake, fwd_end, brake_start, t_fwd, t_brake, cap2, piece, ds, t)
    if not math.isfinite(lap):
        raise InputError(f"{vehicle.name} cannot move from rest on {track.name} (no traction at 0 m/s)")
    return QSSResult(track, vehicle, start, resolution_m, s, piece, kappa, w, fwd, brake, t, caps,
                     (fwd_end, brake_start, t_fwd, t_brake))


def lap_time(track: Track | str, vehicle: VehicleParams | str,
             start: str | None = None, resolution_m: float | None = None) -> float:
    """QSS lap time only [s]: the compiled kernel, no tables built (resolution as solve_qss)."""
    track, vehicle, start = resolve_inputs(track, vehicle, start)
    s, kappa, piece, ds = _grid(track, check_resolution(track, resolution_m))
    return float(_lap_time_kernel(track.piece_kappa, piece, kappa, ds, vehicle.packed,
                                  track.closed, start == "standing", STEP_RTOL))


def batch_lap_times(track: Track | str, vehicles: list[VehicleParams] | np.ndarray,
                    start: str | None = None, resolution_m: float = 0.5,
                    base: VehicleParams | str | None = None) -> np.ndarray:
    """Lap times [s] of many vehicle variants, in parallel over the CPU cores.

    ``vehicles`` is a list of VehicleParams or an (n, N_PARAMS) array of packed vectors;
    with packed vectors, ``base`` (the vehicle they were derived from) supplies the
    minimum turning radius the track is checked against.
    """
    track = load_track(track)
    if isinstance(vehicles, np.ndarray):
        if vehicles.ndim != 2 or vehicles.shape[1] != N_PARAMS:
            raise InputError(f"packed vehicles must have shape (n, {N_PARAMS}), got {vehicles.shape}")
        packed = np.ascontiguousarray(vehicles, dtype=float)
        if base is None:
            raise InputError("batch_lap_times with packed vectors needs base= (the vehicle they vary)")
        check = load_vehicle(base)
    else:
        if not vehicles:
            raise InputError("batch_lap_times needs at least one vehicle")
        packed = np.stack([v.packed for v in vehicles])
        check = max(vehicles, key=lambda v: v.min_turn_radius_m)
    track, _, start = resolve_inputs(track, check, start)
    s, kappa, piece, ds = _grid(track, check_resolution(track, resolution_m))
    load_threads()
    return _batch_lap_times(track.piece_kappa, piece, kappa, ds, packed, track.closed,
                            start == "standing", STEP_RTOL)
