"""Compiled reference drivers: the QSS-following pedal, by bisection on the env's own physics, and the
strategy driver of the endurance (``drive_strategy``: throttle cap, lift point, coast, reference braking)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fs_lap_env.sim.kernel import advance_car
from fs_lap_env.sim.layout import (
    CF_DT,
    N_OUT,
    N_STATE,
    OUT_CRASHED,
    OUT_EXCESS,
    OUT_FINISHED,
    ST_ENERGY,
    ST_G0,
    ST_G1,
    ST_PIECE,
    ST_POS,
    ST_T,
    ST_TRAV,
    ST_V,
    interp_grid_range,
)


# The reference driver's look-ahead (``brake_recoverable``): full braking from the end of a trial
# step must get through what follows without an overspeed, until the car is this far (relative)
# under the braking envelope, or it stops or finishes; within this much time (4 s of full braking
# stops the car from any FS speed), else the step is not accepted.
LOOKAHEAD_SLACK = 0.05
LOOKAHEAD_S = 4.0


@njit(cache=True)
def brake_recoverable(trial, look_cfg, piece_s, piece_kappa, piece_cap, p, env_s, env_v, g0, g1, out):
    """Whether full braking from the state in ``trial`` (row 0, advanced in place) stays under every
    cap, step by step with the env's own ``advance_car`` and ``look_cfg``'s step.

    The braking envelope ``env_v`` is the exact solution of full braking to every cap; the stepped
    car follows it only up to its time-stepping error, and where the combined grip leaves almost no
    braking (at a corner's cap, before a tighter one: decel ∝ √(cap − v), not Lipschitz) that error
    is large (0.35 m/s into the tighter part of a decreasing-radius turn on generated seed
    1 000 010, consistent car, dt 0.1 s). So a step that ends under the envelope is accepted only if
    the stepped car can still brake through what follows: the look-ahead runs until the car is
    ``LOOKAHEAD_SLACK`` under the envelope (then the envelope's own margin is ample), stops or
    finishes; if none of these happens within ``LOOKAHEAD_S`` it is not proven, so it is refused.
    The work is bounded: at most LOOKAHEAD_S / dt steps (4 000 at the smallest allowed dt).
    """
    n = int(math.ceil(LOOKAHEAD_S / look_cfg[CF_DT]))
    for _ in range(n):
        v = trial[0, ST_V]
        if v <= 0.0:
            return True
        limit = interp_grid_range(trial[0, ST_POS], env_s, env_v, g0, g1, 0)
        if v <= limit * (1.0 - LOOKAHEAD_SLACK):
            return True
        advance_car(trial, 0, -1.0, look_cfg, piece_s, piece_kappa, piece_cap, p, out)
        if out[0, OUT_EXCESS] > 1e-9:
            return False
        if out[0, OUT_FINISHED] > 0.5:
            return True
    return trial[0, ST_V] <= 0.0


@njit(cache=True)
def _step_ok(states, b, ped, cfg, piece_s, piece_kappa, piece_cap, p, env_s, env_v, g0, g1, margin, trial,
             out):
    """One step of ``ped`` from car ``b``'s state (into ``trial``) keeps it under the caps and
    ``margin`` under the envelope at the step's end (a finishing step: under the caps)."""
    trial[0, :] = states[b]
    advance_car(trial, 0, ped, cfg, piece_s, piece_kappa, piece_cap, p, out)
    if out[0, OUT_EXCESS] > 1e-9:
        return False
    if out[0, OUT_FINISHED] > 0.5:
        return True
    limit = interp_grid_range(trial[0, ST_POS], env_s, env_v, g0, g1, 0)
    return trial[0, ST_V] <= limit * (1.0 - margin)


@njit(cache=True)
def _pedal_ok(states, b, ped, cfg, look_cfg, piece_s, piece_kappa, piece_cap, p, env_s, env_v, g0, g1,
              margin, trial, out):
    """``_step_ok``, and full braking from the step's end gets through (``brake_recoverable``)."""
    if not _step_ok(states, b, ped, cfg, piece_s, piece_kappa, piece_cap, p, env_s, env_v, g0, g1, margin,
                    trial, out):
        return False
    if out[0, OUT_FINISHED] > 0.5:
        return True
    return brake_recoverable(trial, look_cfg, piece_s, piece_kappa, piece_cap, p, env_s, env_v, g0, g1, out)


@njit(cache=True)
def capped_reference_pedal(states, b, upper, cfg, look_cfg, piece_s, piece_kappa, piece_cap, p, env_s, env_v,
                           g0, g1, margin, trial, out):
    """The largest pedal in [−1, ``upper``] that keeps car ``b``, over the whole step of cfg[CF_DT],
    under the speed limit ``env_v`` (on ``env_s``, its nodes [g0, g1): the car's own track in a packed
    layout) and the caps, from whose end full braking (steps of ``look_cfg``) still gets through
    (``brake_recoverable``); −1 when none is found.

    Bisection over the pedal on a copy of the state (``trial``, ``out``: (1, N_STATE), (1, N_OUT)
    scratch rows), with the env's own ``advance_car``: first on the one-step test alone (cheap),
    then the look-ahead on that candidate only; where it fails, a search down from it (steps
    growing 4× from 1e-3) and a bisection with the look-ahead between the last refused and the
    first accepted pedal. Only a pedal that passed every test, or −1, is returned (the stepped
    dynamics near a cap are not monotone in the pedal: a bisection alone could return an untested one).
    ``margin`` (relative) keeps the end speed that far under the limit.
    """
    # 1. the largest pedal passing the one-step test (the first trial is ``upper`` itself)
    if _step_ok(states, b, upper, cfg, piece_s, piece_kappa, piece_cap, p, env_s, env_v, g0, g1, margin,
                trial, out):
        cand = upper
    else:
        cand = -1.0
        lo, hi = -1.0, upper
        for _it in range(21):
            ped = 0.5 * (lo + hi)
            if _step_ok(states, b, ped, cfg, piece_s, piece_kappa, piece_cap, p, env_s, env_v, g0, g1, margin,
                        trial, out):
                lo = ped
                cand = ped
            else:
                hi = ped
    # 2. the look-ahead on the candidate
    if _pedal_ok(states, b, cand, cfg, look_cfg, piece_s, piece_kappa, piece_cap, p, env_s, env_v, g0, g1,
                 margin, trial, out):
        return cand
    # 3. down from it until a pedal passes both, then bisect between refused and accepted
    refused = cand
    accepted = -2.0  # none yet
    step = 1e-3
    while refused > -1.0:
        ped = max(refused - step, -1.0)
        if _pedal_ok(states, b, ped, cfg, look_cfg, piece_s, piece_kappa, piece_cap, p, env_s, env_v, g0, g1,
                     margin, trial, out):
            accepted = ped
            break
        refused = ped
        step *= 4.0
    if accepted < -1.0:
        return -1.0
    for _it in range(12):
        ped = 0.5 * (accepted + refused)
        if _pedal_ok(states, b, ped, cfg, look_cfg, piece_s, piece_kappa, piece_cap, p, env_s, env_v, g0, g1,
                     margin, trial, out):
            accepted = ped
        else:
            refused = ped
    return accepted


@njit(cache=True)
def capped_reference_pedals(states, cfg, piece_s, piece_kappa, piece_cap, car_p, env_s, env_v, margin, upper,
                            out_pedals):
    """``reference_pedals`` with the throttle capped at ``upper`` (pedal units, ≤ 1): each car's
    largest recoverable pedal in [−1, ``upper``] (``capped_reference_pedal``), so a cautious driver
    keeps the reference's guarantee (a plain ``min(reference, upper)`` does not: the stepped dynamics
    near a corner's cap are not monotone in the pedal, and 1.4 % overspeeds were found that way)."""
    trial = np.empty((1, N_STATE))
    out = np.empty((1, N_OUT))
    for b in range(states.shape[0]):
        out_pedals[b] = capped_reference_pedal(states, b, upper, cfg, cfg, piece_s, piece_kappa, piece_cap,
                                               car_p[b], env_s, env_v, int(states[b, ST_G0]),
                                               int(states[b, ST_G1]), margin, trial, out)


@njit(cache=True)
def reference_pedals(states, cfg, piece_s, piece_kappa, piece_cap, car_p, env_s, env_v, margin, out_pedals):
    """QSS-following pedal for each car: the largest pedal that keeps the car, over the
    whole step, under the braking envelope ``env_v`` (on ``env_s``; full brake to every cap
    ahead) and the caps, and from whose end full braking still gets through (``brake_recoverable``).

    Bisection over the pedal on copies of the state, with the env's own ``advance_car``;
    ``env_s``/``env_v`` are packed like the QSS grid (each car reads its track's nodes
    [ST_G0, ST_G1)). ``margin`` (relative, e.g. 1e-4) keeps the end speed that far under the envelope, to
    absorb the time-stepping error of braking. ``car_p``: each car's packed vehicle (row b). Writes
    pedals in [−1, 1] into ``out_pedals``.
    """
    capped_reference_pedals(states, cfg, piece_s, piece_kappa, piece_cap, car_p, env_s, env_v, margin, 1.0,
                            out_pedals)


@njit(cache=True)
def _shorten_step(states, b, ped, cfg, cfg_short, piece_s, piece_kappa, piece_cap, p, event_trav, piece,
                  trial, out):
    """Write into ``cfg_short`` the shortest step of ``ped`` from car ``b``'s state that passes the
    travelled distance ``event_trav`` (``piece`` < 0) or leaves piece ``piece`` (bisection on the
    step length to 1e-7 s; a copy of ``cfg`` otherwise)."""
    for k in range(cfg_short.shape[0]):
        cfg_short[k] = cfg[k]
    lo, hi = 0.0, cfg[CF_DT]
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        cfg_short[CF_DT] = mid
        trial[0, :] = states[b]
        advance_car(trial, 0, ped, cfg_short, piece_s, piece_kappa, piece_cap, p, out)
        if piece < 0:
            passed = trial[0, ST_TRAV] > event_trav
        else:
            passed = int(trial[0, ST_PIECE]) != piece
        if passed:
            hi = mid
        else:
            lo = mid
        if hi - lo < 1e-7:
            break
    cfg_short[CF_DT] = hi


@njit(cache=True)
def _split_at_boundary(states, b, ped, up, cfg, cfg_short, piece_s, piece_kappa, piece_cap, p, env_s, env_v,
                       margin, trial, out):
    """(split, pedal): whether car ``b``'s held step of ``ped`` (which would leave its piece) is split
    at the piece's boundary, and the split step's pedal; ``cfg_short`` gets the step that ends there.

    The step length is found for ``ped``, the pedal solved again for that length (it can be lower),
    and the length once more for that pedal; the split counts only if the final pedal passes the
    one-step test and the look-ahead (``_pedal_ok``) on the final length. Otherwise (e.g. the full
    step's pedal is the untested −1 of a car that cannot be proven safe) the full step is kept."""
    g1 = env_s.shape[0]
    piece = int(states[b, ST_PIECE])
    _shorten_step(states, b, ped, cfg, cfg_short, piece_s, piece_kappa, piece_cap, p, 0.0, piece, trial, out)
    ped2 = capped_reference_pedal(states, b, up, cfg_short, cfg, piece_s, piece_kappa, piece_cap, p, env_s,
                                  env_v, 0, g1, margin, trial, out)
    if ped2 < ped:
        _shorten_step(states, b, ped2, cfg, cfg_short, piece_s, piece_kappa, piece_cap, p, 0.0, piece, trial,
                      out)
    if not _pedal_ok(states, b, ped2, cfg_short, cfg, piece_s, piece_kappa, piece_cap, p, env_s, env_v, 0, g1,
                     margin, trial, out):
        return False, ped
    return True, ped2


_ONSET_MIN_S = 1e-4  # a braking onset closer than this to the step's start is not split off


@njit(cache=True)
def _onset_step_s(states, b, up, cfg, cfg_short, piece_s, piece_kappa, piece_cap, p, env_s, env_v, g0, g1,
                  margin, trial, out):
    """The longest step (s, < cfg[CF_DT]) of pedal ``up`` from car ``b``'s state that ends under the
    envelope with a recoverable full braking from its end (``_pedal_ok``), or 0 where none of
    ``_ONSET_MIN_S`` or more is found. Bisection on the step length with the one-step test, then
    the look-ahead on the result, shrinking it (× 0.8, up to 8 times) where refused. Writes
    ``cfg_short`` (a copy of ``cfg`` with the step found, or garbage when 0 is returned)."""
    for k in range(cfg_short.shape[0]):
        cfg_short[k] = cfg[k]
    lo, hi = 0.0, cfg[CF_DT]
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        cfg_short[CF_DT] = mid
        if _step_ok(states, b, up, cfg_short, piece_s, piece_kappa, piece_cap, p, env_s, env_v, g0, g1,
                    margin, trial, out):
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-6:
            break
    tau = lo
    for _ in range(8):
        if tau < _ONSET_MIN_S:
            return 0.0
        cfg_short[CF_DT] = tau
        if _pedal_ok(states, b, up, cfg_short, cfg, piece_s, piece_kappa, piece_cap, p, env_s, env_v, g0, g1,
                     margin, trial, out):
            return tau
        tau *= 0.8
    return 0.0


# Outcomes of ``drive_strategy`` for one car (one decision).
DRIVE_REACHED = 0  # the decision's end distance was reached
DRIVE_FINISHED = 1  # the car crossed its finish distance (ST_FINISH: the line or the driver change)
DRIVE_CRASHED = 2  # overspeed beyond the tolerance (cannot happen with margin > 0; kept for safety)
DRIVE_DRY = 3  # the traction energy passed the limit: the car ran out of fuel or charge
DRIVE_TIMEOUT = 4  # the clock passed the time limit
DRIVE_STALLED = 5  # the car stopped on track while coasting
_EVENT_TOL_M = 1e-3  # an event (lift point, decision end) within 1 mm counts as reached


@njit(cache=True)
def drive_strategy(states, outs, active, lift_s, end_s, upper, cfg, cfg_short, piece_s, piece_kappa,
                   piece_cap, p, env_s, env_v, margin, energy_limit_j, time_limit_s, status, excess_max):
    """The strategy driver: run each active car ``b`` until its travelled distance reaches ``end_s[b]``.

    Before ``lift_s[b]`` (travelled distance, m) the pedal is the reference pedal capped at
    ``upper[b]`` (the throttle cap); from there on it is capped at 0: the car coasts, and brakes
    only where the braking envelope ``env_v`` demands it (the reference driver's braking). A step
    that would pass the lift point or the decision's end is shortened to end there (bisection on
    its length with ``cfg_short``, a writable copy of ``cfg``), so neither is rounded to dt.
    Each car stops early when it crosses its finish (``ST_FINISH``), leaves the track, uses more
    than ``energy_limit_j`` of traction energy, passes ``time_limit_s`` or stalls while coasting;
    ``status[b]`` receives the outcome (``DRIVE_*``), ``excess_max[b]`` the largest overspeed [m/s].
    """
    trial = np.empty((1, N_STATE))
    tout = np.empty((1, N_OUT))
    following = False  # the last step's pedal was bound by the envelope or a cap
    for b in range(states.shape[0]):
        if not active[b]:
            continue
        status[b] = DRIVE_REACHED
        excess_max[b] = 0.0
        following = False
        while True:
            trav = states[b, ST_TRAV]
            if trav >= end_s[b] - _EVENT_TOL_M:
                status[b] = DRIVE_REACHED
                break
            throttle = trav < lift_s[b] - _EVENT_TOL_M
            up = upper[b] if throttle else 0.0
            event = lift_s[b] if throttle else end_s[b]
            c = cfg
            ped = capped_reference_pedal(states, b, up, c, cfg, piece_s, piece_kappa, piece_cap, p, env_s,
                                         env_v, 0, env_s.shape[0], margin, trial, tout)
            trial[0, :] = states[b]
            advance_car(trial, 0, ped, c, piece_s, piece_kappa, piece_cap, p, tout)
            crosses_event = trial[0, ST_TRAV] > event + _EVENT_TOL_M and tout[0, OUT_FINISHED] < 0.5
            bound = ped < up - 1e-9  # the envelope or a cap holds the pedal under the driver's cap
            if crosses_event:
                # the step that would pass the lift point or the decision's end ends there
                _shorten_step(states, b, ped, cfg, cfg_short, piece_s, piece_kappa, piece_cap, p, event, -1,
                              trial, tout)
                c = cfg_short
                ped = capped_reference_pedal(states, b, up, c, cfg, piece_s, piece_kappa, piece_cap, p, env_s,
                                             env_v, 0, env_s.shape[0], margin, trial, tout)
            elif bound and int(trial[0, ST_PIECE]) != int(states[b, ST_PIECE]):
                # a held step that would leave the piece (a corner's exit, the entry after braking)
                # ends at its boundary, so the next step's pedal is that of the next piece. The
                # pedal is solved again for the shorter step and the length again for that pedal
                # (it ends at the boundary, not just before it); the split is taken only if that
                # pedal passes the one-step test and the look-ahead on it, else the full step is kept
                split, split_ped = _split_at_boundary(states, b, ped, up, cfg, cfg_short, piece_s,
                                                      piece_kappa, piece_cap, p, env_s, env_v, margin, trial,
                                                      tout)
                if split:
                    c = cfg_short
                    ped = split_ped
            elif bound and not following:
                # a braking onset: hold ``up`` until the car meets the envelope (a shortened step)
                # instead of a partial pedal for the whole step
                tau = _onset_step_s(states, b, up, cfg, cfg_short, piece_s, piece_kappa, piece_cap, p, env_s,
                                    env_v, 0, env_s.shape[0], margin, trial, tout)
                if tau > 0.0:  # cfg_short holds that step
                    c = cfg_short
                    ped = up
            following = ped < up - 1e-9
            advance_car(states, b, ped, c, piece_s, piece_kappa, piece_cap, p, outs)
            if outs[b, OUT_EXCESS] > excess_max[b]:
                excess_max[b] = outs[b, OUT_EXCESS]
            if outs[b, OUT_CRASHED] > 0.5:
                status[b] = DRIVE_CRASHED
                break
            if states[b, ST_ENERGY] > energy_limit_j:
                status[b] = DRIVE_DRY
                break
            if outs[b, OUT_FINISHED] > 0.5:
                status[b] = DRIVE_FINISHED
                break
            if states[b, ST_T] >= time_limit_s:
                status[b] = DRIVE_TIMEOUT
                break
            if states[b, ST_V] <= 0.0 and ped <= 0.0:
                status[b] = DRIVE_STALLED
                break
