"""Energy-optimal lap: the minimum lap time with traction energy ≤ a budget (docs/model.md §8).

The problem is the QSS's (docs/model.md §5) with one more constraint: choose v(s) to minimise
T = ∫ ds / v subject to ``dw/ds = 2a``, ``a ∈ [−a⁻(v, κ), a⁺(v, κ)]``, ``v ≤ v_lim(κ)`` and
E = ∫ F ds ≤ budget with the traction force F = max(0, m a + R(v)) (``models/energy.py``),
R = F_drag + F_roll = k w + c₀ linear in w = v².

**Structure from Pontryagin.** With a multiplier λ ≥ 0 [s/J] on energy the Hamiltonian in the
distance domain is ``H = 1/v + λ F + p · 2a`` (p: costate of w). It is piecewise linear in a with
the kink at coasting (a = a₀, F = 0), so the control is one of

* full throttle (λm + 2p < 0), coasting (2p < 0 < λm + 2p), full brake (p > 0);
* a singular arc λm + 2p ≡ 0: then ∂H/∂w = 0 gives ``λ k = 1 / (2 v³)``: cruising at the constant
  speed ``v_c = (2 λ k)^(−1/3)``, the speed minimising the running cost 1/v + λR(v);
* riding a corner cap (state constraint), which is optimal below v_c.

Throttle → coast switches only below v_c, so no arc goes faster than v_c: the throttle side of the
lap is the QSS forward pass clipped at v_c. Before every braking zone the car lifts and coasts.
On a coasting arc neither the running cost nor the dynamics depend on κ, so H is constant along it:
at the lift point (σ = 0) ``H = 1/v_L + λ R(v_L)``, at the brake point (p = 0) ``H = 1/v_B``::

    1 / v_B = 1 / v_L + λ R(v_L)                                   (lift condition)

Coasting is closed form (``w(s) = (w₀ + c₀/k) e^{−2k s/m} − c₀/k``). For one λ a lift point is a
scalar root on the throttle-side profile. A coast may end in its own braking zone or pass a corner
below its cap into a later one; the lifts ending in one zone form an interval (bounded by coasts
that touch a cap), and a dynamic programme over the zones picks per group the lift-condition root
or an interval end that minimises T + λE (prefix sums, closed-form coast time). A free finish
(open track, standing lap without a cap at the line) is a zone whose "brake point" is the line
itself (p(L) = 0). E(λ) falls with λ; λ is found by Illinois regula falsi on ln E(log λ). At λ = 0 the lap
is the
QSS lap; a budget ≥ the QSS energy returns the QSS lap itself.

**Check.** ``tests/test_energy_ocp.py`` solves the same problem as a CasADi/IPOPT NLP in the
distance domain (states w at nodes, the same envelope, the same energy) and compares lap times
(docs/strategy.md gives the table).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import numpy as np
from numba import njit

from fs_lap_env.errors import InputError
from fs_lap_env.models.energy import (
    J_PER_KJ,
    resistance_coefficients,
    source_energy,
)
from fs_lap_env.models.track import Track
from fs_lap_env.models.vehicle import P_MASS, VehicleParams
from fs_lap_env.solvers.passes import resolve_inputs
from fs_lap_env.solvers.qss_grid import (
    STEP_RTOL,
    QSSResult,
    capped_time,
    interval_profile,
    pass_step,
    solve_qss,
)

_INNER_STEPS = 60  # most root-finding steps inside one grid interval
_TOL_M = 1e-9  # root bracket width inside an interval [m]


@njit(cache=True, inline="always")
def _coast_w(w0, dist, k, c0, m):
    """w = v² after coasting ``dist`` metres from w0 (closed form)."""
    if k > 0.0:
        c = c0 / k
        return (w0 + c) * math.exp(-2.0 * k * dist / m) - c
    return w0 - 2.0 * c0 * dist / m


@njit(cache=True, inline="always")
def _interval(s, x, lo, hi):
    """Index i in [lo, hi − 1] with s[i] ≤ x ≤ s[i + 1]."""
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if s[mid] <= x:
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True, inline="always")
def _curve_energy(wa, wb, d, braking, m, k, c0):
    """Traction energy along v² linear from wa to wb over d [m] [J]: kinetic energy gained plus
    resistance work on a throttle curve (docs/model.md §8, exact at constant acceleration), none braking."""
    if braking or d <= 0.0:
        return 0.0
    f = 0.5 * m * (wb - wa) + (k * 0.5 * (wa + wb) + c0) * d
    return f if f > 0.0 else 0.0


@njit(cache=True, inline="always")
def _capped_energy(wa, wb, d, cap2, braking, m, k, c0):
    """Traction energy along v² = min(cap², linear from wa to wb) over d [m] [J]: the energy
    counterpart of ``qss_grid.capped_time`` (holding the cap costs R(cap²) per metre)."""
    if d <= 0.0:
        return 0.0
    if wa <= cap2 and wb <= cap2:
        return _curve_energy(wa, wb, d, braking, m, k, c0)
    hold = k * cap2 + c0
    if wa >= cap2 and wb >= cap2:
        return hold * d
    x = d * (cap2 - wa) / (wb - wa)
    if wa < cap2:
        return _curve_energy(wa, cap2, x, braking, m, k, c0) + hold * (d - x)
    return hold * x + _curve_energy(cap2, wb, d - x, braking, m, k, c0)


@njit(cache=True, inline="always")
def _curve_time(w0, w1, t_stored, cap2_piece, cap2_eff, kappa, h, p, braking):
    """Time along min(cap2_eff, curve) over a whole interval [s], the curve running from w0 to w1
    (throttle: forward from w0; brake: backward from w1). ``t_stored`` is the time the QSS pass
    summed under the piece cap; with a lower cap (the cruise speed) the pass step is taken again
    where the curve crosses it (the QSS's own sub-steps, so the two agree wherever the cap does)."""
    if cap2_eff >= cap2_piece or max(w0, w1) <= cap2_eff:
        return t_stored
    if min(w0, w1) >= cap2_eff:
        return h / math.sqrt(cap2_eff)
    start = w1 if braking else w0
    return pass_step(start, kappa, h, p, braking, STEP_RTOL, cap2_eff)[1]


@njit(cache=True)
def _base_profile(vc2, s, fwd, fwd_end, brake, brake_start, t_fwd, t_brake, cap2, kappa, p,
                  out_dt, out_de, out_onset, wmax, dt0, de0, on0):
    """Per interval the time [s], traction energy [J] and braking onset [m from its start] (nan: none)
    of the profile min(cap, v_c, F, B), F and B the QSS throttle and brake curves: the QSS's own
    interval profile (``qss_grid.interval_profile``) under the lower cap min(cap, v_c).
    Intervals whose curves stay at or below v_c² (``wmax``) copy dt0, de0, on0 (the same at v_c = ∞;
    give wmax = nan to compute every interval)."""
    m = p[P_MASS]
    k, c0 = resistance_coefficients(p)
    for i in range(s.shape[0] - 1):
        if wmax[i] <= vc2:  # the cruise speed does not bind here: the λ = 0 interval (precomputed)
            out_dt[i] = dt0[i]
            out_de[i] = de0[i]
            out_onset[i] = on0[i]
            continue
        h = s[i + 1] - s[i]
        capE = min(cap2[i], vc2)
        f0, f1, b0, b1 = fwd[i], fwd_end[i], brake_start[i], brake[i + 1]
        t_f = _curve_time(f0, f1, t_fwd[i], cap2[i], capE, kappa[i], h, p, False)
        t_b = t_brake[i]
        if b1 != math.inf:
            t_b = _curve_time(b0, b1, t_brake[i], cap2[i], capE, kappa[i], h, p, True)
        dt, x, _w = interval_profile(f0, f1, b0, b1, capE, h, t_f, t_b)
        out_dt[i] = dt
        out_onset[i] = x
        if b1 == math.inf:
            out_de[i] = _capped_energy(f0, f1, h, capE, False, m, k, c0)
            continue
        g0 = f0 - b0
        g1 = f1 - b1
        if g0 <= 0.0 and g1 <= 0.0:
            out_de[i] = _capped_energy(f0, f1, h, capE, False, m, k, c0)
        elif g0 > 0.0 and g1 < 0.0:
            xx = h * g0 / (g0 - g1)
            out_de[i] = (_capped_energy(b0, b0 + (b1 - b0) * (xx / h), xx, capE, True, m, k, c0)
                         + _capped_energy(f0 + (f1 - f0) * (xx / h), f1, h - xx, capE, False, m, k, c0))
        else:
            xx = 0.0 if g0 >= 0.0 else h * g0 / (g0 - g1)
            wx = b0 + (b1 - b0) * (xx / h)
            e = _capped_energy(wx, b1, h - xx, capE, True, m, k, c0)
            if xx > 0.0:
                e += _capped_energy(f0, f0 + (f1 - f0) * (xx / h), xx, capE, False, m, k, c0)
            out_de[i] = e


@njit(cache=True, inline="always")
def _throttle_part(x, i, s, fwd, fwd_end, cap2, vc2, m, k, c0):
    """The throttle side min(cap, v_c, F) at x in interval i: (v² there, time [s] and traction energy [J]
    from the interval's start node), F linear in v² inside the interval as the QSS takes it."""
    h = s[i + 1] - s[i]
    d = x - s[i]
    capE = min(cap2[i], vc2)
    f0 = fwd[i]
    fx = f0 + (fwd_end[i] - f0) * (d / h) if h > 0.0 else f0
    if d <= 0.0:
        return min(capE, f0), 0.0, 0.0
    return min(capE, fx), capped_time(f0, fx, d, capE), _capped_energy(f0, fx, d, capE, False, m, k, c0)


@njit(cache=True, inline="always")
def _brake_w(s, brake, brake_start, i, x):
    """The brake curve B at x in interval i [m²/s²], linear in v² inside the interval as the QSS takes it."""
    b1 = brake[i + 1]
    if b1 == math.inf:
        return math.inf
    h = s[i + 1] - s[i]
    if h <= 0.0:
        return b1
    b0 = brake_start[i]
    return b0 + (b1 - b0) * ((x - s[i]) / h)


@njit(cache=True, inline="always")
def _brake_rest_time(x, i, s, brake, brake_start, cap2, vc2):
    """Time from x to the end of interval i along min(cap, v_c, B) [s]."""
    d = s[i + 1] - x
    if d <= 0.0:
        return 0.0
    return capped_time(_brake_w(s, brake, brake_start, i, x), brake[i + 1], d, min(cap2[i], vc2))


@njit(cache=True)
def _crossing(sL, wL, s, brake, brake_start, ja, e, k, c0, m):
    """First s in [max(sL, s_ja), s_e] where the coast from (sL, wL) meets B (coast ≥ B there).

    Assumes coast ≤ B at the left end and coast ≥ B at s_e.
    """
    lo = ja
    hi = e
    # integer bisection on nodes: f = B − coast, f(lo) ≥ 0 ≥ f(hi)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        x = s[mid]
        if x < sL or brake[mid] - _coast_w(wL, x - sL, k, c0, m) >= 0.0:
            lo = mid
        else:
            hi = mid
    # Illinois regula falsi inside the interval (f smooth there)
    a = max(s[lo], sL)
    b = s[hi]
    fa = _brake_w(s, brake, brake_start, lo, a) - _coast_w(wL, a - sL, k, c0, m)
    fb = _brake_w(s, brake, brake_start, lo, b) - _coast_w(wL, b - sL, k, c0, m)
    side = 0
    x = 0.5 * (a + b)
    for _ in range(_INNER_STEPS):
        if b - a < _TOL_M:
            break
        x = (a * fb - b * fa) / (fb - fa) if fa != fb else 0.5 * (a + b)
        if not (a < x < b):
            x = 0.5 * (a + b)
        f = _brake_w(s, brake, brake_start, lo, x) - _coast_w(wL, x - sL, k, c0, m)
        if f >= 0.0:
            a, fa = x, f
            if side == 1:
                fb *= 0.5
            side = 1
        else:
            b, fb = x, f
            if side == -1:
                fa *= 0.5
            side = -1
        if f == 0.0:
            break
    x = 0.5 * (a + b) if b - a < _TOL_M else x
    return x, _coast_w(wL, x - sL, k, c0, m)


@njit(cache=True, inline="always")
def _coast_time(w0, w1, k, c0, m):
    """Time to coast from w0 down to w1 [s] (closed form)."""
    w1 = max(0.0, w1)
    if k > 0.0 and c0 > 0.0:
        c = c0 / k
        beta = 2.0 * k / m
        return 2.0 / (beta * math.sqrt(c)) * (math.atan(math.sqrt(w0 / c)) - math.atan(math.sqrt(w1 / c)))
    if k > 0.0:
        return 2.0 / (2.0 * k / m) * (1.0 / math.sqrt(max(w1, 1e-300)) - 1.0 / math.sqrt(w0))
    return m * (math.sqrt(w0) - math.sqrt(w1)) / c0


@njit(cache=True)
def _end_state(sL, wL, iL, zc, s, brake, brake_start, z_j, z_e, finish, k, c0, m):
    """Brake point and w there for a coast from (sL, wL) that ends in zone zc."""
    e = z_e[zc]
    if finish:
        return s[e], _coast_w(wL, s[e] - sL, k, c0, m)
    j = z_j[zc]
    ja = j if s[j] >= sL else iL
    return _crossing(sL, wL, s, brake, brake_start, ja, e, k, c0, m)


@njit(cache=True)
def _touch(s, fwd, fwd_end, brake, cap2, vc2, lo, hi_s, e, finish, k, c0, m):
    """Earliest lift in [s_lo, hi_s] whose coast is still ≥ B at node e (≥ 0 at a free finish).

    Returns (lift, found); found is False when even a lift at hi_s passes node e below B.
    """
    n = s.shape[0] - 1
    target = 0.0 if finish else brake[e]

    def g(x, i):
        wl = _throttle_part(x, i, s, fwd, fwd_end, cap2, vc2, m, k, c0)[0]
        return _coast_w(wl, s[e] - x, k, c0, m) - target

    if g(s[lo], min(lo, n - 1)) >= 0.0:
        return s[lo], True
    ih = _interval(s, hi_s, lo, n)
    if g(hi_s, ih) < 0.0:
        return hi_s, False
    a = lo
    b = ih
    while b - a > 1:
        mid = (a + b) // 2
        if g(s[mid], mid) >= 0.0:
            b = mid
        else:
            a = mid
    x0 = s[a]
    x1 = min(s[a + 1], hi_s)
    for _ in range(_INNER_STEPS):
        if x1 - x0 < _TOL_M:
            break
        x = 0.5 * (x0 + x1)
        if g(x, a) >= 0.0:
            x1 = x
        else:
            x0 = x
    return x1, True


@njit(cache=True)
def _class_lift(a_s, b_s, lo, zc, s, fwd, fwd_end, brake, brake_start, cap2, vc2, z_j, z_e, finish, lam,
                k, c0, m):
    """Best lift in [a_s, b_s] among coasts ending in zone zc: the lift-condition root or an end."""
    n = s.shape[0] - 1

    def r(x):
        i = _interval(s, x, lo, n)
        wL = _throttle_part(x, i, s, fwd, fwd_end, cap2, vc2, m, k, c0)[0]
        if wL <= 0.0:
            return -1.0
        vL = math.sqrt(wL)
        vB = 1.0 / (1.0 / vL + lam * (k * wL + c0))
        _, wx = _end_state(x, wL, i, zc, s, brake, brake_start, z_j, z_e, finish, k, c0, m)
        return wx - vB * vB

    if r(a_s) > 0.0:
        return a_s
    if r(b_s) <= 0.0:
        return b_s
    x0 = a_s
    x1 = b_s
    for _ in range(200):
        if x1 - x0 < _TOL_M:
            break
        x = 0.5 * (x0 + x1)
        if r(x) > 0.0:
            x1 = x
        else:
            x0 = x
    return 0.5 * (x0 + x1)


@njit(cache=True)
def _group(sL, lo, zc, s, fwd, fwd_end, brake, brake_start, cap2, vc2, z_j, z_e, finish, k, c0, m):
    """A lift at sL whose coast ends in zone zc: (iL, wL, t_lift, e_lift, xb, wb, ib, t_brake).

    iL, ib: the intervals of the lift and the brake point; t_lift, e_lift: time [s] and traction
    energy [J] from node iL to the lift; t_brake: time [s] from the brake point to node ib + 1.
    """
    n = s.shape[0] - 1
    e = z_e[zc]
    iL = _interval(s, sL, lo, n)
    wL, t_l, e_l = _throttle_part(sL, iL, s, fwd, fwd_end, cap2, vc2, m, k, c0)
    xb, wb = _end_state(sL, wL, iL, zc, s, brake, brake_start, z_j, z_e, finish, k, c0, m)
    ib = _interval(s, xb, iL, max(e, iL + 1))
    t_b = _brake_rest_time(xb, ib, s, brake, brake_start, cap2, vc2)
    return iL, wL, t_l, e_l, xb, wb, ib, t_b


@njit(cache=True)
def _group_cost(sL, lo, zc, s, fwd, fwd_end, brake, brake_start, cap2, vc2, T0, E0, z_j, z_e, finish, lam,
                k, c0, m):
    """T + λE over [s_lo, s_e(zc)] for a lift at sL whose coast ends in zone zc."""
    iL, wL, t_l, e_l, xb, wb, ib, t_b = _group(sL, lo, zc, s, fwd, fwd_end, brake, brake_start, cap2, vc2,
                                               z_j, z_e, finish, k, c0, m)
    e = z_e[zc]
    t = T0[iL] - T0[lo] + t_l + _coast_time(wL, wb, k, c0, m) + t_b + T0[e] - T0[ib + 1]
    en = E0[iL] - E0[lo] + e_l
    return t + lam * en


@njit(cache=True)
def _solve_lambda(lam, s, fwd, brake, fwd_end, brake_start, t_fwd, t_brake, cap2, kappa, wmax, dt0, de0,
                  on0, p, free_end, out_w, out_dt, out_de, z_j, z_e, g_e, g_lo, z_lift, z_brake, z_vl, z_vb,
                  g_bound):
    """Profile for one multiplier λ [s/J]: out_w (w = v² at nodes), out_dt / out_de (time [s] and
    traction energy [J] per interval) and per-group lift data.

    Every interval is timed as the QSS grid solver times it (its profile min(cap, v_c, F, B), the
    pass's sub-stepped curve times, ``qss_grid.interval_profile``); coasts are closed form.
    Zones are runs where the braking envelope holds the speed below the throttle side. A coast may
    end in its own zone or pass a corner below its cap and end in a later one (a group of zones);
    a dynamic programme over the zones picks, per group, the lift-condition root (or a class end)
    that minimises T + λE. Returns (groups, traction energy [J], lap time [s], cruise speed²).
    """
    n = s.shape[0] - 1
    m = p[P_MASS]
    k, c0 = resistance_coefficients(p)
    vc2 = math.inf
    if lam > 0.0 and k > 0.0:
        vc2 = (1.0 / (2.0 * lam * k)) ** (2.0 / 3.0)
    P = np.empty(n + 1)
    for i in range(n + 1):
        P[i] = min(vc2, fwd[i])
        out_w[i] = min(brake[i], P[i])
    onset = np.empty(n)
    _base_profile(vc2, s, fwd, fwd_end, brake, brake_start, t_fwd, t_brake, cap2, kappa, p, out_dt, out_de,
                  onset, wmax, dt0, de0, on0)
    nz = 0
    i = 0
    while i <= n:
        if brake[i] < P[i] * (1.0 - 1e-12) - 1e-12:
            a = i
            while i <= n and brake[i] < P[i] * (1.0 - 1e-12) - 1e-12:
                i += 1
            z_j[nz] = max(a - 1, 0)
            z_e[nz] = min(i, n)
            nz += 1
        else:
            i += 1
    nzt = nz
    if free_end and (nz == 0 or z_e[nz - 1] < n):
        z_j[nz] = n  # the free finish as a zone whose brake point is the line (p(L) = 0)
        z_e[nz] = n
        nzt = nz + 1
    has_finish = nzt > nz
    # Where braking begins in each zone: inside interval z_j (the QSS interval profile's onset).
    z_on = np.empty(nzt)
    for z in range(nzt):
        j = z_j[z]
        x = onset[j] if j < n else math.nan
        z_on[z] = s[j] + x if (j < n and math.isfinite(x) and z_e[z] > j) else s[j]
    ng = 0
    if lam > 0.0 and nzt > 0:
        # base profile prefix sums: time and traction energy
        T0 = np.empty(n + 1)
        E0 = np.empty(n + 1)
        T0[0] = 0.0
        E0[0] = 0.0
        for i in range(n):
            T0[i + 1] = T0[i] + out_dt[i]
            E0[i + 1] = E0[i] + out_de[i]
        best = np.zeros(nzt + 1)
        choice_zc = np.zeros(nzt, dtype=np.int64)
        choice_s = np.zeros(nzt)
        choice_b = np.zeros(nzt)
        for z in range(nzt - 1, -1, -1):
            lo = 0 if z == 0 else z_e[z - 1]
            best[z] = math.inf
            upper = z_on[z]
            if upper <= s[lo] and not (has_finish and z == nzt - 1):
                choice_zc[z] = z
                choice_s[z] = upper
                best[z] = best[z + 1]
                continue
            top = upper
            for zc in range(z, nzt):
                fin = has_finish and zc == nzt - 1
                lower, found = _touch(s, fwd, fwd_end, brake, cap2, vc2, lo, upper, z_e[zc], fin, k, c0, m)
                if not found:
                    continue  # every lift left passes this corner below its cap: a later zone
                lower = min(lower, upper)
                sL = _class_lift(lower, upper, lo, zc, s, fwd, fwd_end, brake, brake_start, cap2, vc2, z_j,
                                 z_e, fin, lam, k, c0, m)
                cost = _group_cost(sL, lo, zc, s, fwd, fwd_end, brake, brake_start, cap2, vc2, T0, E0, z_j,
                                   z_e, fin, lam, k, c0, m)
                # the rest of this group's span beyond z_e[zc] is covered by best[zc + 1]
                total = cost + best[zc + 1] - (T0[z_e[zc]] - T0[lo]) - lam * (E0[z_e[zc]] - E0[lo])
                if total < best[z]:
                    best[z] = total
                    choice_zc[z] = zc
                    choice_s[z] = sL
                    on_end = abs(sL - lower) < 1e-7 or (abs(sL - upper) < 1e-7 and zc > z)
                    choice_b[z] = 1.0 if on_end and sL < top - 1e-7 else 0.0
                if lower <= s[lo] + _TOL_M:
                    break
                upper = lower
        z = 0
        while z < nzt:
            lo = 0 if z == 0 else z_e[z - 1]
            zc = max(choice_zc[z], z)  # (no finite cost: keep the zone's own onset)
            sL = choice_s[z] if choice_zc[z] >= z else z_on[z]
            fin = has_finish and zc == nzt - 1
            e = z_e[zc]
            iL, wL, t_l, e_l, xb, wb, ib, t_b = _group(sL, lo, zc, s, fwd, fwd_end, brake, brake_start, cap2,
                                                       vc2, z_j, z_e, fin, k, c0, m)
            g_lo[ng] = lo
            g_e[ng] = e
            g_bound[ng] = choice_b[z]
            z_lift[ng] = sL
            z_brake[ng] = xb
            z_vl[ng] = math.sqrt(max(wL, 0.0))
            z_vb[ng] = math.sqrt(max(wb, 0.0))
            ng += 1
            if xb > sL:
                for q in range(iL + 1, e + 1):
                    wc = _coast_w(wL, s[q] - sL, k, c0, m)
                    wc = max(wc, 0.0)
                    out_w[q] = min(out_w[q], wc)
                # intervals iL … ib: throttle to the lift, coast, brake from the brake point
                if ib == iL:
                    out_dt[iL] = t_l + _coast_time(wL, wb, k, c0, m) + t_b
                    out_de[iL] = e_l
                else:
                    w_prev = _coast_w(wL, s[iL + 1] - sL, k, c0, m)
                    out_dt[iL] = t_l + _coast_time(wL, w_prev, k, c0, m)
                    out_de[iL] = e_l
                    for q in range(iL + 1, ib):
                        w_next = _coast_w(wL, s[q + 1] - sL, k, c0, m)
                        out_dt[q] = _coast_time(w_prev, w_next, k, c0, m)
                        out_de[q] = 0.0
                        w_prev = w_next
                    out_dt[ib] = _coast_time(w_prev, wb, k, c0, m) + t_b
                    out_de[ib] = 0.0
            z = zc + 1
    else:
        for z in range(nzt):
            j = z_j[z]
            g_lo[ng] = 0 if z == 0 else z_e[z - 1]
            g_e[ng] = z_e[z]
            g_bound[ng] = 0.0
            z_lift[ng] = z_on[z]
            z_brake[ng] = z_on[z]
            z_vl[ng] = math.sqrt(P[j])
            z_vb[ng] = math.sqrt(P[j])
            ng += 1
    e_j = 0.0
    t = 0.0
    for i in range(n):
        e_j += out_de[i]
        t += out_dt[i]
    return ng, e_j, t, vc2


@dataclass(frozen=True)
class LiftPoint:
    """Where the car lifts before one braking zone and how far it coasts (distances from the line, m).

    ``qss_braking_point_m`` is the QSS zone's braking point; ``lift_before_braking_m`` the lift
    point's distance before it (the quantity a driver is told: "lift 40 m before your marker").
    ``coast_m`` = brake − lift; ``brake_m`` = where braking starts (the line for a free finish).
    ``at_previous_zone``: the lift lies where the previous zone's braking ends (the car arrives at
    that corner's cap and coasts on at once); there the state constraint, not the lift condition
    1/v_B = 1/v_L + λR(v_L), fixes the lift. ``coasts_to_cap``: the coast alone brings the car
    down to the corner's cap at the zone's end (no braking), again a state-constraint junction.
    """

    zone: int
    corner: str
    lift_m: float
    brake_m: float
    coast_m: float
    v_lift_m_s: float
    v_brake_m_s: float
    qss_braking_point_m: float | None
    lift_before_braking_m: float | None
    at_previous_zone: bool = False
    coasts_to_cap: bool = False
    constrained: bool = False
    coasts_through: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        d = dict(self.__dict__)
        d["coasts_through"] = list(self.coasts_through)
        return d


class EnergyOptimalResult:
    """An energy-optimal lap: the speed profile, its time and energy, the lift points.

    Attributes:
        s_m, v_m_s, t_s: grid distance [m], speed [m/s], time [s] (the QSS grid).
        lap_time_s, traction_energy_kj, budget_kj: the lap and its energy (≤ budget).
        multiplier_s_per_kj: λ, the lap time one more kJ would buy [s/kJ] (0: energy not binding).
        cruise_speed_m_s: v_c, the singular-arc speed (inf: no cruising).
        lift_points: one LiftPoint per braking zone (plus the finish on a free finish).
        qss: the flat-out QSS lap on the same grid.
    """

    def __init__(self, qss: QSSResult, w: np.ndarray, lam_s_per_j: float, vc2: float,
                 budget_kj: float, lifts: list[LiftPoint], dt_s: np.ndarray | None = None,
                 de_j: np.ndarray | None = None):
        """``dt_s`` / ``de_j``: time [s] and traction energy [J] of each grid interval, as the solver
        integrated them; None: ``w`` is the QSS lap itself, whose times and energy are taken."""
        self.qss = qss
        self.track = qss.track
        self.vehicle = qss.vehicle
        self.start = qss.start
        self.s_m = qss.s_m
        self.v_m_s = np.sqrt(np.maximum(w, 0.0))
        if dt_s is None:
            self.t_s = qss.t_s
            self.traction_energy_kj = qss_energy_kj(qss)
        else:
            self.t_s = np.concatenate(([0.0], np.cumsum(dt_s)))
            self.traction_energy_kj = float(np.sum(de_j)) / J_PER_KJ
        self.lap_time_s = float(self.t_s[-1])
        self.budget_kj = budget_kj
        self.multiplier_s_per_kj = lam_s_per_j * J_PER_KJ
        self.cruise_speed_m_s = math.sqrt(vc2) if math.isfinite(vc2) else math.inf
        self.lift_points = lifts

    @property
    def energy_binding(self) -> bool:
        """True when the budget is below the flat-out lap's energy."""
        return self.multiplier_s_per_kj > 0.0

    @cached_property
    def source(self) -> dict:
        """Energy at the source (fuel litres or battery kWh) of this lap."""
        return source_energy(self.s_m, self.v_m_s, self.vehicle,
                             traction_energy_j=self.traction_energy_kj * J_PER_KJ)

    def to_dict(self) -> dict:
        """Machine-readable results (units in the key names)."""
        return {
            "track": self.track.name, "vehicle": self.vehicle.name, "start": self.start,
            "budget_kj": self.budget_kj,
            "lap_time_s": self.lap_time_s,
            "traction_energy_kj": self.traction_energy_kj,
            "qss_lap_time_s": self.qss.lap_time_s,
            "qss_traction_energy_kj": qss_energy_kj(self.qss),
            "multiplier_s_per_kj": self.multiplier_s_per_kj,
            "cruise_speed_m_s": None if math.isinf(self.cruise_speed_m_s) else self.cruise_speed_m_s,
            "source": self.source,
            "lift_points": [lp.to_dict() for lp in self.lift_points],
        }


def _interval_curves(qss: QSSResult) -> tuple[np.ndarray, ...]:
    """Per node fwd, brake (v², clipped by the node caps); per interval the throttle curve's end,
    the brake curve's start (unclipped), the pass times along them, the piece cap² and curvature."""
    fwd_end, brake_start, t_fwd, t_brake = qss._cell_curves
    brake = qss.v_brake_envelope_m_s**2
    cap2 = qss.piece_caps_m_s[qss.piece_of_interval] ** 2
    return (qss.v_forward_m_s**2, brake, fwd_end, brake_start, t_fwd, t_brake, cap2, qss.kappa)


def qss_interval_energy_j(qss: QSSResult) -> np.ndarray:
    """Traction energy of each grid interval of a QSS lap [J] (``qss_energy_kj``'s terms, read-only).

    Integrated over each interval's profile min(cap, F, B) as the QSS times it (throttle curve up to
    the braking onset, the cap held at R(cap²) per metre, braking free), the λ = 0 end of the
    energy-optimal laps: the one definition of a flat-out lap's energy, which the endurance engine
    (its flat-out run, budgets and observations) uses too."""
    cached = getattr(qss, "_interval_energy_j", None)
    if cached is not None:
        return cached
    fwd, brake, fwd_end, brake_start, t_fwd, t_brake, cap2, kappa = _interval_curves(qss)
    n = len(qss.s_m) - 1
    dt, de, onset = np.empty(n), np.empty(n), np.empty(n)
    every = np.full(n, np.nan)
    _base_profile(math.inf, qss.s_m, fwd, fwd_end, np.where(np.isfinite(brake), brake, np.inf), brake_start,
                  t_fwd, t_brake, cap2, kappa, qss.vehicle.packed, dt, de, onset, every, dt, de, onset)
    de.flags.writeable = False
    qss._interval_energy_j = de
    return de


def qss_energy_kj(qss: QSSResult) -> float:
    """Traction energy of a QSS lap [kJ]: the 100 % budget of that track and car (docs/model.md §8), the sum
    of ``qss_interval_energy_j``."""
    cached = getattr(qss, "_traction_energy_kj", None)
    if cached is not None:
        return cached
    out = float(np.sum(qss_interval_energy_j(qss))) / J_PER_KJ
    qss._traction_energy_kj = out
    return out


class _Problem:
    """Arrays of one track/car/start, rotated for a flying lap to start at the lowest cap."""

    def __init__(self, qss: QSSResult):
        self.qss = qss
        s = qss.s_m
        n = len(s) - 1
        fwd, brake, fwd_end, brake_start, t_fwd, t_brake, cap2, kappa = _interval_curves(qss)
        self.periodic = qss.track.closed and qss.start == "flying"
        self.k0 = 0
        if self.periodic:
            k0 = int(np.argmin(qss.cap_m_s[:-1]))
            self.k0 = k0
            L = qss.track.length_m
            idx = (np.arange(n + 1) + k0) % n
            s_r = np.concatenate((s[k0:n], s[:k0] + L, [s[k0] + L])) - s[k0]
            fwd, brake = fwd[idx], brake[idx]
            fwd[-1] = fwd[0]
            brake[-1] = brake[0]
            ii = idx[:n]
            fwd_end, brake_start, t_fwd, t_brake = fwd_end[ii], brake_start[ii], t_fwd[ii], t_brake[ii]
            cap2, kappa = cap2[ii], kappa[ii]
            s = s_r
        c = np.ascontiguousarray
        self.s = c(s)
        self.fwd = c(fwd)
        self.brake = c(np.where(np.isfinite(brake), brake, np.inf))
        self.curves = (c(fwd_end), c(brake_start), c(t_fwd), c(t_brake), c(cap2), c(kappa))
        # the λ = 0 interval profile, and per interval the highest v² its curves reach (where v_c² is at or
        # above it, the cruise speed leaves the interval as it is)
        b = np.where(np.isfinite(self.brake), self.brake, 0.0)
        bs = np.where(np.isfinite(brake_start), brake_start, 0.0)
        wmax = np.maximum.reduce([self.fwd[:-1], fwd_end, b[:-1], b[1:], bs, self.fwd[1:]])
        wmax = np.where(np.isfinite(brake_start) & np.isfinite(self.brake[1:]), wmax, np.inf)
        dt0, de0, on0 = np.empty(n), np.empty(n), np.empty(n)
        _base_profile(math.inf, self.s, self.fwd, *self.curves[:1], self.brake, *self.curves[1:],
                      qss.vehicle.packed, dt0, de0, on0, np.full(n, np.nan), dt0, de0, on0)
        self.curves = self.curves + (c(wmax), dt0, de0, on0)
        self.free_end = not self.periodic
        self.n = n
        size = n + 2
        self.out_w = np.empty(n + 1)
        self.out_dt = np.empty(n)
        self.out_de = np.empty(n)
        self.z = [np.zeros(size, dtype=np.int64) for _ in range(4)] + [np.zeros(size) for _ in range(5)]
        self.p = qss.vehicle.packed

    def run(self, lam: float) -> tuple[int, float, float, float]:
        return _solve_lambda(lam, self.s, self.fwd, self.brake, *self.curves, self.p, self.free_end,
                             self.out_w, self.out_dt, self.out_de, *self.z)

    def unrotate(self, w_r: np.ndarray) -> np.ndarray:
        if not self.periodic:
            return w_r.copy()
        n = self.n
        out = np.empty(n + 1)
        out[:n] = w_r[(np.arange(n) - self.k0) % n]
        out[n] = out[0]
        return out

    def unrotate_intervals(self, a_r: np.ndarray) -> np.ndarray:
        """Per-interval values back in line order (interval i of the rotated grid is k0 + i)."""
        if not self.periodic:
            return a_r.copy()
        return a_r[(np.arange(self.n) - self.k0) % self.n]

    def to_line(self, s_r: float) -> float:
        if not self.periodic:
            return s_r
        return float((s_r + self.qss.s_m[self.k0]) % self.qss.track.length_m)


def _lifts(prob: _Problem, ng: int) -> list[LiftPoint]:
    qss = prob.qss
    zones = qss.braking_zones
    L = qss.track.length_m
    out = []
    _, _, g_e, g_lo, z_lift, z_brake, z_vl, z_vb, g_bound = prob.z
    for g in range(ng):
        e_line = prob.to_line(float(prob.s[g_e[g]]))
        lift = prob.to_line(float(z_lift[g]))
        passes = tuple(bz.corner for bz in zones if _between(bz.s_end_m, lift, e_line, L, qss.track.closed))
        brake = prob.to_line(float(z_brake[g]))
        coast = float(z_brake[g] - z_lift[g])
        match = [bz for bz in zones if abs(bz.s_end_m - e_line) < 1e-6 or
                 (qss.track.closed and abs(abs(bz.s_end_m - e_line) - L) < 1e-6)]
        is_finish = prob.free_end and g_e[g] == prob.n and not match
        if match:
            bz = match[0]
            corner, qbp = bz.corner, bz.s_start_m
            before = (qbp - lift) % L if qss.track.closed else qbp - lift
        else:
            corner = "finish" if is_finish else qss.track.section_at(min(e_line, L)).name
            qbp, before = None, None
        clamped = coast > 0.0 and abs(float(z_lift[g]) - float(prob.s[g_lo[g]])) < 1e-7
        to_cap = coast > 0.0 and not is_finish and abs(float(z_brake[g]) - float(prob.s[g_e[g]])) < 1e-6
        out.append(LiftPoint(g + 1, corner, lift, brake, coast, float(z_vl[g]), float(z_vb[g]), qbp, before,
                             clamped, to_cap, bool(g_bound[g]) or clamped or to_cap, passes))
    return out


def _between(x: float, a: float, b: float, L: float, closed: bool) -> bool:
    """x strictly inside (a, b) along the lap (wrapping on a closed track), not at b."""
    if closed:
        return 1e-6 < (x - a) % L < (b - a) % L - 1e-6
    return a + 1e-6 < x < b - 1e-6


def _problem(track, vehicle, start, resolution_m) -> _Problem:
    qss = solve_qss(track, vehicle, start=start, resolution_m=resolution_m)
    return _Problem(qss)


def _check_budget(budget_kj: float) -> float:
    try:
        b = float(budget_kj)
    except (TypeError, ValueError):
        raise InputError(f"budget must be a number of kJ, got {budget_kj!r}") from None
    if not (math.isfinite(b) and b > 0):
        raise InputError(f"budget must be a positive finite number of kJ, got {budget_kj}")
    return b


def _search_lambda(energy_j, target_j: float, lam0: float, refuse: str) -> float:
    """λ [s/J] with energy_j(λ) ≤ target_j, as close to it as 1e-9 in ln E (E falls with λ)."""
    # Bracket log λ: f = ln(E / target) > 0 at lo, ≤ 0 at hi.
    x_lo, f_lo = math.log(lam0 * 1e-4), None
    x_hi = math.log(lam0)
    for _ in range(80):
        e_j = energy_j(math.exp(x_hi))
        f_hi = math.log(e_j / target_j) if e_j > 0 else -math.inf
        if f_hi <= 0.0:
            break
        x_lo, f_lo = x_hi, f_hi
        x_hi += math.log(4.0)
    else:
        raise InputError(refuse)
    if f_lo is None:
        f_lo = math.log(energy_j(math.exp(x_lo)) / target_j)
        while f_lo <= 0.0:  # budget just below the flat-out energy: go towards λ = 0
            x_hi, f_hi = x_lo, f_lo
            x_lo -= math.log(100.0)
            f_lo = math.log(energy_j(math.exp(x_lo)) / target_j)
    # Illinois regula falsi on ln E(log λ); the hi side (E ≤ budget) is the answer.
    side = 0
    for _ in range(100):
        if f_hi > -1e-9 or x_hi - x_lo < 1e-12:
            break
        x = x_hi - f_hi * (x_hi - x_lo) / (f_hi - f_lo) if math.isfinite(f_hi) else 0.5 * (x_lo + x_hi)
        if not (x_lo < x < x_hi):
            x = 0.5 * (x_lo + x_hi)
        e_j = energy_j(math.exp(x))
        f = math.log(e_j / target_j) if e_j > 0 else -math.inf
        if f <= 0.0:
            x_hi, f_hi = x, f
            if side == -1:
                f_lo *= 0.5
            side = -1
        else:
            x_lo, f_lo = x, f
            if side == 1:
                f_hi *= 0.5
            side = 1
    return math.exp(x_hi)


def _refusal(budget_kj: float, qss: QSSResult, e_qss: float, why: str = "") -> str:
    return (f"budget {budget_kj:g} kJ is below the least energy that completes {qss.track.name} "
            f"with {qss.vehicle.name} ({why}flat out: {e_qss:.1f} kJ)")


def _result_at(prob: _Problem, lam: float, budget_kj: float) -> EnergyOptimalResult:
    ng, _, t, vc2 = prob.run(lam)
    if not math.isfinite(t):
        raise InputError(_refusal(budget_kj, prob.qss, qss_energy_kj(prob.qss), "the car stops; "))
    return EnergyOptimalResult(prob.qss, prob.unrotate(prob.out_w), lam, vc2, budget_kj, _lifts(prob, ng),
                               prob.unrotate_intervals(prob.out_dt), prob.unrotate_intervals(prob.out_de))


def _solve_on(prob: _Problem, budget_kj: float) -> EnergyOptimalResult:
    qss = prob.qss
    e_qss = qss_energy_kj(qss)
    if budget_kj >= e_qss:
        ng, _, _, _ = prob.run(0.0)
        return EnergyOptimalResult(qss, qss.v_m_s**2, 0.0, math.inf, budget_kj, _lifts(prob, ng))
    lam0 = qss.lap_time_s / (e_qss * J_PER_KJ)
    lam = _search_lambda(lambda x: prob.run(x)[1], budget_kj * J_PER_KJ, lam0,
                         _refusal(budget_kj, qss, e_qss))
    return _result_at(prob, lam, budget_kj)


@dataclass(frozen=True)
class StintResult:
    """An energy-optimal stint: a standing first lap and ``laps − 1`` flying laps at one λ.

    Attributes:
        first, flying: the standing lap and the (repeated) flying lap.
        time_s, traction_energy_kj: the stint's totals; multiplier_s_per_kj: the common λ.
    """

    laps: int
    first: EnergyOptimalResult
    flying: EnergyOptimalResult | None
    time_s: float
    traction_energy_kj: float
    budget_kj: float
    multiplier_s_per_kj: float


def solve_energy_optimal_stint(
    track: Track | str,
    vehicle: VehicleParams | str,
    budget_kj: float,
    laps: int,
    resolution_m: float | None = None,
) -> StintResult:
    """Minimum time of ``laps`` laps (standing first lap, then flying laps) with traction energy
    ≤ ``budget_kj`` for the whole stint [kJ].

    The optimum of a sum under one energy constraint spends at one marginal price: every lap
    uses the same λ, found so that E(first) + (laps − 1)·E(flying) meets the budget. The laps are
    joined at the line as the QSS joins them: the standing lap ends free (under the line's cap),
    each flying lap is periodic. On a track whose line sits at a corner cap (fb2020_endurance)
    the joins agree; elsewhere the stint time is that of these independent laps.
    """
    budget_kj = _check_budget(budget_kj)
    if not (isinstance(laps, (int, np.integer)) and laps >= 1):
        raise InputError(f"laps must be a whole number ≥ 1, got {laps}")
    track, vehicle, _ = resolve_inputs(track, vehicle, "flying" if load_closed(track) else None)
    first = _problem(track, vehicle, "standing", resolution_m)
    flying = _problem(track, vehicle, "flying", resolution_m) if laps > 1 and track.closed else None
    if laps > 1 and flying is None:
        raise InputError(f"track {track.name} is an open run: a stint of several laps needs a closed track")
    probs = [(first, 1.0)] + ([(flying, float(laps - 1))] if flying else [])
    e_flat = sum(wt * qss_energy_kj(pr.qss) for pr, wt in probs)
    if budget_kj >= e_flat:
        lam = 0.0
    else:
        t_flat = sum(wt * pr.qss.lap_time_s for pr, wt in probs)
        lam = _search_lambda(lambda x: sum(wt * pr.run(x)[1] for pr, wt in probs), budget_kj * J_PER_KJ,
                             t_flat / (e_flat * J_PER_KJ), _refusal(budget_kj, first.qss, e_flat))
    results = []
    for pr, _wt in probs:
        if lam == 0.0:
            ng, _, _, _ = pr.run(0.0)
            results.append(EnergyOptimalResult(pr.qss, pr.qss.v_m_s**2, 0.0, math.inf, budget_kj,
                                               _lifts(pr, ng)))
        else:
            results.append(_result_at(pr, lam, budget_kj))
    fl = results[1] if len(results) > 1 else None
    total_t = results[0].lap_time_s + (laps - 1) * (fl.lap_time_s if fl else 0.0)
    total_e = results[0].traction_energy_kj + (laps - 1) * (fl.traction_energy_kj if fl else 0.0)
    return StintResult(int(laps), results[0], fl, total_t, total_e, budget_kj, lam * J_PER_KJ)


def load_closed(track) -> bool:
    from fs_lap_env.models.track import load_track

    return load_track(track).closed


def solve_energy_optimal(
    track: Track | str,
    vehicle: VehicleParams | str,
    budget_kj: float,
    start: Literal["standing", "flying"] | None = None,
    resolution_m: float | None = None,
) -> EnergyOptimalResult:
    """Minimum lap time with traction energy ≤ ``budget_kj`` [kJ] on the QSS envelope and caps.

    Args:
        track, vehicle, start, resolution_m: as for ``solve_qss`` (same grid and default: None, the
            adaptive grid; the CLI passes 0.05 m), so a budget ≥ the flat-out energy is that QSS lap.
        budget_kj: traction energy at the wheel allowed for the lap [kJ]; ≥ the flat-out QSS
            lap's energy gives the QSS lap.

    Raises:
        InputError: a budget that is not a positive number, or below what completes the lap.
    """
    budget_kj = _check_budget(budget_kj)
    track, vehicle, start = resolve_inputs(track, vehicle, start)
    return _solve_on(_problem(track, vehicle, start, resolution_m), budget_kj)


@dataclass(frozen=True)
class ParetoPoint:
    """One point of the time–energy front."""

    budget_fraction: float
    traction_energy_kj: float
    lap_time_s: float
    multiplier_s_per_kj: float

    def to_dict(self) -> dict:
        return {"traction_energy_kj": self.traction_energy_kj, "lap_time_s": self.lap_time_s,
                "budget_fraction": self.budget_fraction, "multiplier_s_per_kj": self.multiplier_s_per_kj}


def pareto_front(
    track: Track | str,
    vehicle: VehicleParams | str,
    n: int = 20,
    start: Literal["standing", "flying"] | None = None,
    resolution_m: float | None = None,
    min_fraction: float = 0.5,
) -> list[ParetoPoint]:
    """The time–energy Pareto front: n energy-optimal laps at budgets evenly spaced from
    ``min_fraction`` to 100 % of the flat-out lap's traction energy (ascending energy).

    No lap completes on less than the rolling-resistance floor E_roll = c₀ · L (approached only
    at a crawl). Where ``min_fraction`` of flat out lies below ``FRONT_FLOOR_MARGIN`` × E_roll (a
    small circle: skidpad, where the flat-out lap is mostly rolling resistance), the front starts
    ``min_fraction`` of the way from E_roll to flat out instead, so that every point solves."""
    if not (isinstance(n, (int, np.integer)) and n >= 2):
        raise InputError(f"pareto_front needs n ≥ 2 points, got {n}")
    if not (0.0 < min_fraction < 1.0):
        raise InputError(f"min_fraction must lie in (0, 1), got {min_fraction}")
    track, vehicle, start = resolve_inputs(track, vehicle, start)
    prob = _problem(track, vehicle, start, resolution_m)
    e_qss = qss_energy_kj(prob.qss)
    out = []
    for f in np.linspace(front_low_fraction(prob.qss, min_fraction), 1.0, int(n)):
        r = _solve_on(prob, float(f) * e_qss)
        out.append(ParetoPoint(float(f), r.traction_energy_kj, r.lap_time_s, r.multiplier_s_per_kj))
    return out


#: ``pareto_front`` starts above the rolling-resistance floor by at least this factor.
FRONT_FLOOR_MARGIN = 1.05


def rolling_floor_kj(qss: QSSResult) -> float:
    """E_roll = c₀ · L [kJ]: the rolling resistance over the lap, a lower bound of the traction
    energy of any lap that completes it (every other term, drag and acceleration, needs more)."""
    _, c0 = resistance_coefficients(qss.vehicle.packed)
    return float(c0 * qss.track.length_m) / J_PER_KJ


def front_low_fraction(qss: QSSResult, min_fraction: float) -> float:
    """The lowest budget of ``pareto_front`` as a fraction of flat out: ``min_fraction``, or, where
    that is below ``FRONT_FLOOR_MARGIN`` × the rolling-resistance floor, ``min_fraction`` of the
    way from that floor to flat out."""
    e_qss = qss_energy_kj(qss)
    e_roll = rolling_floor_kj(qss)
    if min_fraction * e_qss >= FRONT_FLOOR_MARGIN * e_roll:
        return float(min_fraction)
    return float((e_roll + min_fraction * (e_qss - e_roll)) / e_qss)
