"""Compiled physics of cars along a track: accelerations, the sub-step move, overspeed, slide.

Only physics lives here (episode logic is in ``episode``, observations in ``observe``, the
batched step that strings them together in ``step``). Accelerations come from
``vehicle.pedal_accel``, the same envelope the QSS solver integrates.

Per sub-step of length h the acceleration is the midpoint value
a = pedal_accel(pedal, v + ½ h a(v), κ) (second order; κ of the piece at the
sub-step's start), held constant so v and s follow exact constant-acceleration
kinematics; the car stops at v = 0 rather than reversing (``move_substep``).
The overspeed check covers the whole distance of every sub-step
(``path_overspeed``): on each piece the sub-step overlaps, the speed is monotone, so its
maximum is at one end of the overlap, and that is compared with the piece's cap. Beyond
the cap the tyres slide (``slide_speed``), and the excess is reported (beyond the
tolerance, the car has left the track).
The finish line is found inside its sub-step, so lap times are not rounded to dt.
Each sub-step adds its traction energy (docs/model.md §8) to the state column ``ST_ENERGY``
(``add_traction_energy``).
Each car drives its own track of the packed layout (``layout``'s note): its pieces are the
global indices [ST_P0, ST_P1), and its length and closed flag are in its row.
"""

from __future__ import annotations

import math

from numba import njit

from fs_lap_env.models.vehicle import P_MASS, decel_max, pedal_accel, resistance_force
from fs_lap_env.sim.layout import (
    next_piece,
    CF_DT,
    CF_NSUB,
    CF_SLIDE,
    CF_TERMINATE,
    CF_TOL,
    OUT_CRASHED,
    OUT_DS,
    OUT_DT,
    OUT_EXCESS,
    OUT_EXCESS_REL,
    OUT_FINISHED,
    ST_ENERGY,
    ST_CLOSED,
    ST_FINISH,
    ST_FINISH_LIMIT,
    ST_LENGTH,
    ST_P0,
    ST_P1,
    ST_PIECE,
    ST_POS,
    ST_T,
    ST_TRAV,
    ST_V,
)


@njit(cache=True, inline="always")
def begin_step(outs, b):
    """Clear car ``b``'s step outputs that its sub-steps accumulate."""
    outs[b, OUT_EXCESS] = 0.0
    outs[b, OUT_EXCESS_REL] = 0.0
    outs[b, OUT_FINISHED] = 0.0
    outs[b, OUT_CRASHED] = 0.0
    outs[b, OUT_DT] = 0.0
    outs[b, OUT_DS] = 0.0


@njit(cache=True, inline="always")
def moving(outs, b):
    """False once car ``b``'s step has finished or crashed: its later sub-steps do nothing."""
    return outs[b, OUT_FINISHED] < 0.5 and outs[b, OUT_CRASHED] < 0.5


@njit(cache=True, inline="always")
def accel(states, b, pedal, v, piece_kappa, p):
    """Acceleration of car ``b`` at speed ``v`` on its current piece [m/s²]."""
    return pedal_accel(pedal, v, piece_kappa[int(states[b, ST_PIECE])], p)


@njit(cache=True, inline="always")
def midpoint_accel(states, b, pedal, h, a0, piece_kappa, p):
    """Midpoint rule: the acceleration at the half-step speed v + ½ h a0, a0 = a(v)."""
    v = states[b, ST_V]
    v_half = v + 0.5 * a0 * h
    return accel(states, b, pedal, v_half if v_half > 0.0 else 0.0, piece_kappa, p)


@njit(cache=True, inline="always")
def path_overspeed(pos, v, a, ds, i, closed, length, p0, p1, piece_s, piece_cap, excess, excess_rel):
    """Largest speed above the cap over the path [pos, pos + ds] driven at constant acceleration
    ``a`` from speed ``v`` (starting in piece ``i``), folded into the running maxima
    ``excess`` [m/s] and ``excess_rel``; returns the new (excess, excess_rel).

    w(x) = v² + 2 a x is monotone in x, so on each piece the maximum is at one end.
    """
    # (the car's track is the global pieces [p0, p1) of the packed layout)
    w0 = v * v
    x_lo = 0.0
    x_end = ds
    j = i
    offset = 0.0
    if closed and ds > length:
        # The path passes every piece more than once. w is monotone, so each piece's highest
        # speed is on its first pass (a ≤ 0) or its last (a > 0): one lap of the path is enough,
        # and the work stays O(pieces) however long the sub-step.
        if a > 0.0:
            x_lo = ds - length
            x_end = ds
        else:
            x_end = length
        x_abs = pos + x_lo
        offset = math.floor(x_abs / length) * length
        x_in = x_abs - offset
        j = p0
        while j < p1 - 1 and x_in >= piece_s[j + 1]:
            j += 1
    while True:
        end_rel = piece_s[j + 1] + offset - pos
        x_hi = min(end_rel, x_end)
        wmax = max(w0 + 2.0 * a * x_lo, w0 + 2.0 * a * x_hi, 0.0)
        cap = piece_cap[j]
        lim = cap + 1e-9  # below 1 nm/s is rounding, not overspeed
        # sqrt(wmax) > lim is impossible below lim² (1 − 1e-15) (a margin for the roundings),
        # so the square root is taken only near or above the cap.
        if wmax >= lim * lim * (1.0 - 1e-15):
            vmax = math.sqrt(wmax)
            if vmax > lim:
                e = vmax - cap
                if e > excess:
                    excess = e
                if e / cap > excess_rel:
                    excess_rel = e / cap
        if end_rel >= x_end:
            break
        x_lo = end_rel
        j, offset, more = next_piece(j, offset, p0, p1, closed, length)
        if not more:
            break
    return excess, excess_rel


@njit(cache=True, inline="always")
def slide_speed(v, cap, loss):
    """Speed after a slide from ``v`` above ``cap``: ``loss`` × the excess below the cap (≥ 0).

    (A scrub back to the cap would be a free brake; with a loss of 1 × the excess, late
    braking into a slide still paid on the consistent car; 3 × made holding a cap too costly
    to learn there; the default is ``layout.SLIDE_LOSS`` = 2.)
    """
    return max(cap - loss * (v - cap), 0.0)


@njit(cache=True, inline="always")
def slide_time_s(v, cap, loss, ds, decel):
    """Time a slide from ``v`` above ``cap`` costs on top of its sub-step [s].

    The slide takes (1 + loss) × the excess off the speed (to ``loss`` × the excess below the
    cap; below zero the car spins and stops). What of that loss full braking at ``decel`` (the
    car's weakest, at rest) over the sub-step's path ``ds`` could not have taken is paid as the
    time that braking needs to shed it: a slide is never a brake stronger than the brakes.

    Without it a big overspeed was an instant stop (flat out into fb2020's first corner, then the
    reference driver, beat the QSS by 1.2 % on the consistent car), and many small slides on the
    generated 7 km track's 5 m pieces beat it by 0.57 %. Skipping the braking from V to a cap c
    saves at most (V − c)² / (2 a V) < (V − c) / (2 a) against the QSS, a the weakest braking; the
    slide's loss beyond the brakes, (1 + loss) (V − c) − a·ds/V roughly, costs (1 + loss) / a per
    m/s of it.
    """
    loss_v = (1.0 + loss) * (v - cap)
    w = v * v - 2.0 * decel * ds
    brake_v = v - math.sqrt(w) if w > 0.0 else v
    extra = loss_v - brake_v
    return extra / decel if extra > 0.0 else 0.0


@njit(cache=True, inline="always")
def move_substep(states, b, h, a0, a, cfg, piece_s, piece_cap, p, outs):
    """Rest of one sub-step of length h of car ``b``, given a0 = a(v) and the midpoint
    acceleration ``a`` (held over the sub-step): move, finish line, overspeed, slide (paid at the
    car ``p``'s full braking at rest).

    The car's state lives in row ``b`` of ``states`` and its step totals in row ``b`` of
    ``outs`` (cleared by ``begin_step``). Rows are indexed, not sliced, so the parallel
    kernel shares no array views.
    """
    closed = states[b, ST_CLOSED] > 0.5  # the car's own track (packed layout)
    length = states[b, ST_LENGTH]
    p0 = int(states[b, ST_P0])
    p1 = int(states[b, ST_P1])
    pos = states[b, ST_POS]
    v = states[b, ST_V]
    i = int(states[b, ST_PIECE])
    if v <= 0.0 and a0 <= 0.0:  # at rest and not pulling away
        states[b, ST_V] = 0.0
        outs[b, OUT_DT] += h
        return
    hh = h  # time in motion (the clock still runs the whole sub-step if the car stops)
    t_used = h
    v1 = v + a * hh
    if v1 < 0.0:
        hh = v / (-a)
        v1 = 0.0
    ds = 0.5 * (v + v1) * hh
    rem = states[b, ST_FINISH] - states[b, ST_TRAV]
    if ds >= rem:
        # The finish line lies inside this sub-step: rem = v τ + ½ a τ².
        if abs(a) < 1e-12:
            tau = rem / v
        else:
            disc = v * v + 2.0 * a * rem
            tau = (-v + math.sqrt(max(disc, 0.0))) / a
        hh = min(max(tau, 0.0), hh)
        t_used = hh
        v1 = max(v + a * hh, 0.0)
        ds = rem
        outs[b, OUT_FINISHED] = 1.0
        # A flying lap ends where the next one begins: crossing the line faster than the
        # braking envelope there (skipping the braking for the corner after the line) is an
        # overspeed like any other.
        lim_f = states[b, ST_FINISH_LIMIT]
        if v1 > lim_f + 1e-9:
            e = v1 - lim_f
            if e > outs[b, OUT_EXCESS]:
                outs[b, OUT_EXCESS] = e
            if e / lim_f > outs[b, OUT_EXCESS_REL]:
                outs[b, OUT_EXCESS_REL] = e / lim_f
    excess, excess_rel = path_overspeed(pos, v, a, ds, i, closed, length, p0, p1, piece_s, piece_cap,
                                        outs[b, OUT_EXCESS], outs[b, OUT_EXCESS_REL])
    outs[b, OUT_EXCESS] = excess
    outs[b, OUT_EXCESS_REL] = excess_rel
    # Move.
    pos += ds
    states[b, ST_TRAV] += ds
    outs[b, OUT_DS] += ds
    outs[b, OUT_DT] += t_used
    v = v1
    if closed:
        if pos >= length:  # (a sub-step can be longer than a lap on a short track)
            pos -= length * math.floor(pos / length)
            if pos >= length:  # rounding
                pos = 0.0
            i = p0
    else:
        if pos > length:
            pos = length
    while i < p1 - 1 and pos >= piece_s[i + 1]:
        i += 1
    if v > piece_cap[i]:  # the tyres slide
        outs[b, OUT_DT] += slide_time_s(v, piece_cap[i], cfg[CF_SLIDE], ds, decel_max(0.0, 0.0, p))
        v = slide_speed(v, piece_cap[i], cfg[CF_SLIDE])
    states[b, ST_POS] = pos
    states[b, ST_V] = v
    states[b, ST_PIECE] = i
    if cfg[CF_TERMINATE] > 0.5 and excess_rel > cfg[CF_TOL]:
        outs[b, OUT_CRASHED] = 1.0


@njit(cache=True, inline="always")
def traction_work(v0, a0, a, h, ds, p):
    """docs/model.md §8: the traction energy [J] of a sub-step of length h from speed ``v0`` that covered
    ``ds`` [m] at the midpoint acceleration ``a`` = pedal_accel(u, v½, κ), v½ = v0 + ½ h a0.

    pedal_accel is linear in u ∈ [0, 1] from coasting a₀ = −R(v½)/m to a⁺, so the powertrain's
    force is F = u·m·(a⁺ − a₀) = m·a + R(v½), and the work is F times ``ds``. Braking and coasting
    (F ≤ 0, up to rounding) give 0.
    """
    v_half = v0 + 0.5 * a0 * h
    if v_half < 0.0:
        v_half = 0.0
    resistance = resistance_force(v_half, p)
    force = p[P_MASS] * a + resistance
    # (coasting rounds to ±1e-16 R)
    return force * ds if (force > 1e-12 * (resistance + abs(p[P_MASS] * a)) and ds > 0.0) else 0.0


@njit(cache=True, inline="always")
def add_traction_energy(states, b, v0, a0, a, h, ds, p):
    """Add ``traction_work`` of car ``b``'s last sub-step to ``states[b, ST_ENERGY]`` [J] (≥ 0, so
    adding 0 leaves it bit for bit)."""
    states[b, ST_ENERGY] += traction_work(v0, a0, a, h, ds, p)


@njit(cache=True, inline="always")
def plain_substep(v, a0, a, h, pos, rem, end, cap, trav, p):
    """``move_substep`` and ``add_traction_energy`` of a sub-step that is plain, by the same
    operations, without a branch or a loop (the batched step's lane loop, ``step.lane_substeps``):
    (plain, v1, ds, work [J]).

    Plain: the car is moving (not at rest with a0 ≤ 0), does not stop (v1 ≥ 0), stays short of the
    finish (ds < ``rem``, the distance left) and inside its piece (pos + ds < ``end``, the piece's
    end), and stays below the piece's cap ``cap`` on the whole path (``path_overspeed``'s test for
    any speed near the cap, and v1 ≤ cap: no slide). Then the sub-step moves the car ds, sets its
    speed to v1, adds h to the clock and ``work`` to the energy, and changes nothing else. Every
    other sub-step is ``move_substep``'s to make (``plain`` False; the other values are then
    meaningless). ``trav`` is the distance travelled before the sub-step (the energy uses the
    distance as ``move_substep`` leaves it, (trav + ds) − trav).
    """
    v1 = v + a * h
    ds = 0.5 * (v + v1) * h
    end_rel = end - pos  # (path_overspeed's piece_s[i + 1] + 0 − pos)
    w0 = v * v
    wmax = max(w0 + 2.0 * a * 0.0, w0 + 2.0 * a * min(end_rel, ds), 0.0)
    lim = cap + 1e-9
    plain = ((v > 0.0) | (a0 > 0.0)) & (v1 >= 0.0) & (ds < rem) & (end_rel >= ds) & (pos + ds < end) \
        & (v1 <= cap) & (wmax < lim * lim * (1.0 - 1e-15))
    return plain, v1, ds, traction_work(v, a0, a, h, (trav + ds) - trav, p)


@njit(cache=True, inline="always")
def advance_car(states, b, pedal, cfg, piece_s, piece_kappa, piece_cap, p, outs):
    """Advance car ``b`` (row of ``states``, modified in place) by one control step of cfg[CF_DT]
    with a fixed ``pedal`` in [−1, 1], clock included.

    Fills ``outs[b]``'s excess, finished, crashed, Δt and Δs. The batched step
    (``step.step_range``) runs the same sub-steps, stage by stage over all cars.
    """
    h = cfg[CF_DT] / int(cfg[CF_NSUB])
    begin_step(outs, b)
    for _k in range(int(cfg[CF_NSUB])):
        if moving(outs, b):
            a0 = accel(states, b, pedal, states[b, ST_V], piece_kappa, p)
            a = midpoint_accel(states, b, pedal, h, a0, piece_kappa, p)
            v0, trav0 = states[b, ST_V], states[b, ST_TRAV]
            move_substep(states, b, h, a0, a, cfg, piece_s, piece_cap, p, outs)
            add_traction_energy(states, b, v0, a0, a, h, states[b, ST_TRAV] - trav0, p)  # docs/model.md §8
    states[b, ST_T] += outs[b, OUT_DT]
