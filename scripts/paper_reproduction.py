#!/usr/bin/env python
"""Reproduce the Team Ojaswat 2020 paper's lap (Fig. 9: 65.5386 s) and explain the gap to the
project's converged QSS lap, cause by cause.

What it does:

1. Embeds the paper's Fig. 9 table (``PAPER_TABLE``) exactly as printed.
2. Re-implements the paper's MATLAB (``straights``, ``curve_str``, ``curvesinc``, the 3-argument
   ``curves``; ``gearsel``, ``anew``) in Python, on the table's segment sequence, with one switch
   per quirk of that code (``Options``). With every switch off it is the paper's algorithm as far as
   its printed code is unambiguous (``INTERPRETATIONS`` lists every reading this needed); with every
   switch on it is the exact continuum QSS lap of the same model (analytic acceleration, exact
   accel/brake intersections), which must equal the project's converged ``solve_qss``.
3. Measures the gap budget: a cumulative waterfall from the table's 65.5386 s to the project's
   converged laps, the same switches one at a time from the paper's algorithm, and each quirk put
   alone into the exact solution; and a per-segment table (paper vs project, both radius options)
   with the cause of every notable difference.

Run:  .venv/bin/python scripts/paper_reproduction.py          (tables)
      .venv/bin/python scripts/paper_reproduction.py --json   (machine-readable)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass, replace

from scipy.optimize import brentq

# ---------------------------------------------------------------------------
# 1. The paper's Fig. 9 table, as printed
# ---------------------------------------------------------------------------

#: Total of the table's time column as printed ("total time = 65.5386").
PAPER_TOTAL_S = 65.5386

#: (name, actual radius m (0 = straight), actual length m, limiting velo m/s (None for straights),
#:  entering m/s, exit m/s, max m/s (None where blank), acceleration dist m,
#:  deceleration dist m ("starts from end": the x where braking starts), time s)
PAPER_TABLE: list[tuple] = [
    ("S1", 0.0, 410.5337, None, 6.4043, 9.551, 26.15, 398.25, 398.25, 21.0591),
    ("C1", 8.59614, 10.73762, 9.27315, 9.55, 9.55, 9.55, 0.0, 0.0, 1.1242),
    ("C2", 52.65325, 51.53907, 24.2063, 9.55, 12.4455, 15.92, 49.5, 49.5, 3.9956),
    ("C3", 14.38985, 23.55629, 12.0784, 12.4455, 10.3556, 12.4455, 0.0, 22.5, 1.7609),
    ("C4", 10.06912, 12.40322, 10.05325, 10.3556, 10.3556, 10.3556, 0.0, 0.0, 1.1977),
    ("S2", 0.0, 95.18828, None, 10.3556, 14.2692, 19.45, 91.5, 91.5, 6.2625),
    ("C5", 18.71436, 10.31461, 13.84406, 14.2694, 8.9237, 14.2694, 0.0, 7.75, 0.488),
    ("C6", 7.523511, 12.2106, 8.664671, 8.664671, 8.6647, 8.66467, 0.0, 0.0, 1.3683),
    ("C7", 17.57374, 22.56676, 13.39761, 8.6646, 12.412, 12.412, 22.5, 0.0, 2.0787),
    ("S3", 0.0, 45.53386, None, 12.412, 14.7745, 17.0, 45.0, 45.0, 3.0855),
    ("C8", 19.99849, 15.73819, 14.33279, 14.7745, 14.7745, 14.7745, 0.0, 0.0, 1.0652),
    ("C9", 34.0031, 21.69808, 19.0054, 14.7745, 16.7265, 16.7265, 21.5, 0.0, 1.3363),
    ("S4", 0.0, 29.03275, None, 16.7265, 18.913, 18.913, 29.0, 29.0, 1.366),
    ("C10", 53.94116, 39.06409, 24.54093, 18.913, 21.2357, 21.2357, 39.0, 0.0, 1.9432),
    ("S5", 0.0, 59.11546, None, 21.2357, 16.1615, 23.75, 52.75, 52.75, 2.6216),
    ("C11", 23.70737, 16.67107, 15.67399, 16.1615, 15.1788, 15.1788, 0.0, 16.0, 0.9873),
    ("C12", 21.05223, 22.42701, 14.72383, 15.1788, 5.6351, 15.25, 0.0, 18.25, 1.1776),
    ("C13", 3.032821, 9.661215, 5.473243, 5.6351, 5.6351, 5.6351, 0.0, 0.0, 1.7145),
    ("C14", 5.302716, 8.985157, 7.255879, 5.6351, 7.4717, 7.4717, 7.75, 0.0, 1.2155),
    ("C15", 8.154247, 8.014503, 9.027083, 7.4717, 9.2974, 9.2974, 8.0, 0.0, 0.9748),
    ("C16", 19.88141, 23.59784, 14.2888, 9.2974, 9.3718, 12.79, 22.0, 22.0, 2.0931),
    ("C17", 8.28266, 10.11444, 9.099224, 9.3718, 7.6844, 9.4, 0.0, 9.5, 0.9574),
    ("C18", 5.604865, 8.259999, 7.462304, 7.6844, 7.1752, 7.6844, 0.0, 8.25, 1.0288),
    ("C19", 5.1868, 8.547041, 7.175189, 7.1752, 7.1752, 7.1752, 0.0, 0.0, 1.2324),
    ("C20", 12.34656, 11.04355, 11.16157, 7.1752, 6.443, 11.5, 9.25, 9.25, 1.305),
    ("C21", 3.909053, 13.44563, 6.219975, 6.4043, 6.4043, None, 0.0, 0.0, 2.0994),
]
TABLE_KEYS = ("name", "radius_m", "length_m", "limiting_m_s", "entry_m_s", "exit_m_s", "max_m_s",
              "accel_dist_m", "decel_start_m", "time_s")

#: Which of the paper's MATLAB functions produced each row. Read off the table: an arc entered at its
#: own cap whose successor is no tighter -> curve_str; at its cap and braking for a tighter successor
#: -> curves (3 args); entered below its cap -> curvesinc. C2, C16 and C20 (below their cap AND a
#: tighter successor) are reproduced to 1e-4 s by curvesinc running to the end without a 2 % hit,
#: i.e. with no braking for the next corner (see INTERPRETATIONS).
PAPER_FUNCTION = {
    "S1": "straights", "S2": "straights", "S3": "straights", "S4": "straights", "S5": "straights",
    "C1": "curve_str", "C4": "curve_str", "C6": "curve_str", "C8": "curve_str", "C13": "curve_str",
    "C19": "curve_str", "C21": "curve_str",
    "C3": "curves", "C5": "curves", "C11": "curves", "C12": "curves", "C17": "curves", "C18": "curves",
    "C7": "curvesinc", "C9": "curvesinc", "C10": "curvesinc", "C14": "curvesinc", "C15": "curvesinc",
    "C2": "curvesinc", "C16": "curvesinc", "C20": "curvesinc",
}
#: Arcs the paper ran through without braking for the tighter corner that follows.
NO_BRAKE_ARCS = ("C2", "C16", "C20")

INTERPRETATIONS = [
    "straights(): `lex` read as `le-x` and `if v(i)~0` as `if v(i)~=0` (the only readings that run; "
    "they reproduce S1, S2, S3, S5 to 1e-4 s).",
    "MATLAB semantics kept: `for x=1:0.25:le` runs x = 1, 1.25, ... <= le; `for i=1:x` runs "
    "i = 1..floor(x), so the acceleration covers floor(x) metres; v(end) is v(floor(x)+1).",
    "curvesinc(): `V(i+1)=sqrt(...)` followed by `v(i+1)=v(i)` would never accelerate (the capital V is "
    "a different variable) and never match; read as `v(i+1)=sqrt(v(i)^2+2*anew(v(i)))` with the "
    "copy line dropped, which reproduces C7's exit 12.412 and C9, C10, C15 to 1e-4 s.",
    "curvesinc() has no `break`: every x within 2 % of the cap prints a line. The LAST such line is "
    "taken (it gives C14's printed accel dist 7.75 and C15's time); with no hit at all the loop's "
    "last iteration stands (time up to the last x, the remaining le - x not added), as the table's "
    "C2, C7, C9, C10, C16, C20 show.",
    "Entry speeds as the table chains them: straights() gets the previous segment's computed exit "
    "(vi); the curve functions recompute v1 from the previous arc's radius with 302 (so C7 starts at "
    "8.9237, not the printed 8.6646, and C20 at 7.3885, not the printed 7.1752); C10, whose "
    "predecessor is a straight (302/0 = Inf would give v1 = 0 and gearsel's v = 0 else-branch, "
    "1.18), starts at S4's exit 18.913 as printed.",
    "C2, C16, C20 ran as curvesinc() to the end of the arc with no braking for the tighter next "
    "corner: this reproduces their times (3.9956, 2.0931, 1.305) and max speeds (15.92, 12.79) "
    "exactly. The 4-argument curves(le,rp,rc,rn) meant for them cannot have produced the table: it "
    "shares its name with the 3-argument curves(), has the same V typo, indexes v(i) inside the q "
    "loop, never resets time inside the p loop, brakes from v2 (its own cap) not v3, and only "
    "proceeds once the arc's own cap is reached "
    "within 2 %, which never happens on these three arcs.",
    "curves(): when no x meets the 2 % test the function prints nothing. On C18 the x that pass "
    "(8.119-8.216 m; braking needs 0.09 m) fall between the 0.25 m search points 8.0 and 8.25; the "
    "last iteration's time (x = 8.25) is used.",
    "The flying lap starts S1 at C21's cap (6.4043 with 302), as the table does.",
    "gearsel()'s 39.72/39.722 overlap and its else-branch (1.18 at v = 0) change nothing here: the "
    "car never exceeds 27.95 m/s (2nd gear's drag limit) and is never at rest on a flying lap.",
]

# ---------------------------------------------------------------------------
# 2. The paper's model, as coded
# ---------------------------------------------------------------------------

BRAKE = 24.52  # m/s^2, "deceleration=2.5g"
TOL = 0.02  # the 2 % matching criterion
XSTEP = 0.25  # for x=1:0.25:le
MASS = 320.0
T_ENG, R_W = 54.9, 0.2286
GEARS = (2.78, 2.05, 1.68, 1.45, 1.30, 1.18)
BANDS = (23.89, 32.5, 39.722, 46.11, 51.388, math.inf)
C0 = 0.02 * 320 * 9.81  # rolling, static part [N]
C2 = 0.8926 * 1.2 * 1 / 2 + 0.02 * 1.2 * 1.2 / 2  # drag + rolling-downforce, per v^2 [N s^2/m^2]


def gearsel(v: float) -> float:
    """The paper's gearsel(), branch for branch (else-branch: 1.18, also at v = 0)."""
    if 0 < v <= 23.89:
        return 2.78
    if 23.89 < v <= 32.5:
        return 2.05
    if 32.5 < v <= 39.722:
        return 1.68
    if 39.72 < v <= 46.11:
        return 1.45
    if 46.11 < v <= 51.388:
        return 1.3
    return 1.18


def anew(v: float) -> float:
    """The paper's anew(): (Ftrac - Fdrag - Froll)/320, floored at 0."""
    ftr = gearsel(v) * 54.9 / 0.2286
    fdr = 0.8926 * 1.2 * 1 * v * v / 2
    froll = 0.02 * ((320 * 9.81) + (1.2 * 1.2 * v * v) / 2)
    a = (ftr - fdr - froll) / 320
    return a if a > 0 else 0.0


def corner_cap(radius_m: float, corner_mass: float) -> float:
    """sqrt(3139.2/(m_c/r - 0.72)); inf for a straight or at/above the critical radius."""
    if radius_m <= 0:
        return math.inf
    d = corner_mass / radius_m - 0.72
    return math.sqrt(3139.2 / d) if d > 0 else math.inf


class EulerAccel:
    """The paper's acceleration: v(i+1) = sqrt(v(i)^2 + 2 anew(v(i))) per metre, time += 1/v(i).

    run(v0, d) covers d metres: floor(d) whole steps and, for a fractional d, a last partial Euler
    step (only used when distance coverage is corrected). quad 'trap' uses 2/(v_i + v_i+1) per step.
    """

    def __init__(self, quad: str = "left"):
        self.quad = quad
        self._seq: dict[float, tuple[list, list]] = {}

    def _prefix(self, v0: float, n: int):
        v, t = self._seq.setdefault(v0, ([v0], [0.0]))
        while len(v) <= n:
            vi = v[-1]
            vn = math.sqrt(vi * vi + 2 * anew(vi))
            dt = (1 / vi if vi != 0 else 0.0) if self.quad == "left" else 2 / (vi + vn)
            v.append(vn)
            t.append(t[-1] + dt)
        return v, t

    def run(self, v0: float, d: float) -> tuple[float, float]:
        n = int(math.floor(d + 1e-12))
        v, t = self._prefix(v0, n)
        vn, tn = v[n], t[n]
        f = d - n
        if f > 1e-12:
            w = math.sqrt(vn * vn + 2 * anew(vn) * f)
            tn += f / vn if self.quad == "left" else 2 * f / (vn + w)
            vn = w
        return vn, tn


class ExactAccel:
    """Exact solution of dv/dt = anew(v): closed form per gear, a = alpha - beta v^2."""

    quad = "exact"

    @staticmethod
    def _band(v: float) -> int:
        for k, top in enumerate(BANDS):
            if v <= top:
                return k
        return len(BANDS) - 1

    def run(self, v0: float, d: float) -> tuple[float, float]:
        v, t, left = v0, 0.0, d
        while left > 0:
            k = self._band(v)
            alpha = (GEARS[k] * T_ENG / R_W - C0) / MASS
            beta = C2 / MASS
            if alpha - beta * v * v <= 0:  # at or above this gear's drag limit: a = 0
                return v, t + left / v
            top = BANDS[k]
            g = math.sqrt(beta / alpha)
            h = math.sqrt(alpha * beta)
            edge_reachable = top < math.sqrt(alpha / beta)
            s_edge = (math.log((alpha - beta * v * v) / (alpha - beta * top * top)) / (2 * beta)
                      if edge_reachable else math.inf)
            if left <= s_edge:
                w = math.sqrt((alpha - (alpha - beta * v * v) * math.exp(-2 * beta * left)) / beta)
                return w, t + (math.atanh(w * g) - math.atanh(v * g)) / h
            t += (math.atanh(top * g) - math.atanh(v * g)) / h
            left -= s_edge
            v = math.nextafter(top, math.inf)  # into the next gear's band
        return v, t


# ---------------------------------------------------------------------------
# 3. The re-implementation, one switch per quirk
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Options:
    """Quirks of the paper's code; the defaults are the paper's algorithm (every quirk in).

    corner_mass: mass in the m/r term of the corner cap (paper code 302; the paper and docs/model.md §2: 320).
    brake_for_next: C2, C16, C20 brake for the tighter next corner (paper: they do not).
    curves_brake_time: curves() adds the braking time (v3-v2)/24.52 (paper: (v3-v4)/24.52 ~ 0).
    no_negative_brake: straights() adds no braking time when no braking is needed (paper, on S4:
        (v3-v2)/24.52 < 0).
    continuity: each segment is entered at the speed the previous one ended at (capped at its own
        cap); paper: curve functions restart at the previous arc's cap, not the car's speed.
    exact_cover: each segment's computation covers exactly its length (paper: floor(x) metres of
        acceleration, braking time from v3 over a distance that is not le - x, the remainder le - x
        dropped when no match is found). The matching point x is the paper's; only the distance
        bookkeeping changes: accelerate over exactly x, brake from the braking curve's v4 over le - x.
    exact_match: the acceleration and braking curves are intersected exactly (paper: first x on a
        0.25 m grid with |v3 - v4| < 2 %; implies exact_cover).
    integration: 'euler_left' (paper: 1 m Euler steps in v^2, time += 1/v(i)), 'euler_trap' (same
        speeds, trapezoidal time), or 'exact' (closed-form acceleration).
    """

    corner_mass: float = 302.0
    brake_for_next: bool = False
    curves_brake_time: bool = False
    no_negative_brake: bool = False
    continuity: bool = False
    exact_cover: bool = False
    exact_match: bool = False
    integration: str = "euler_left"


PAPER = Options()
EXACT_302 = Options(302.0, True, True, True, True, True, True, "exact")
EXACT_320 = replace(EXACT_302, corner_mass=320.0)


@dataclass
class SegOut:
    name: str
    function: str
    entry_m_s: float
    exit_m_s: float
    max_m_s: float
    x_m: float | None
    matched: bool
    time_s: float


def _xs(le: float):
    k = 0
    while 1 + XSTEP * k <= le:
        yield 1 + XSTEP * k
        k += 1


def _straights_paper(le, v2, vi, o: Options, acc):
    last = None
    for x in _xs(le):
        v3, t = acc.run(vi, math.floor(x))
        v4 = math.sqrt(v2 * v2 + 2 * BRAKE * (le - x))
        if abs((v3 - v4) / v4) < TOL:  # the paper's test, on the paper's v3 (floor(x) metres)
            if o.exact_cover:  # same x, but accelerate over exactly x and brake over exactly le - x
                v3, t = acc.run(vi, x)
                return t + (v4 - v2) / BRAKE, v2, v3, x, True
            return t + (v3 - v2) / BRAKE, v2, v3, x, True
        last = (x, v3, t)
    x, v3, t = last
    if o.exact_cover:
        v3, t = acc.run(vi, le)
    tb = (v3 - v2) / BRAKE
    if o.no_negative_brake and v3 <= v2:
        tb = 0.0
    return t + tb, v3, v3, x, False


def _curvesinc_paper(le, v1, v2, o: Options, acc):
    hit = None
    last = None
    for x in _xs(le):
        v3, t = acc.run(v1, math.floor(x))
        if abs((v2 - v3) / v2) < TOL:  # the paper's test, on the paper's v3
            if o.exact_cover:
                v3, t = acc.run(v1, x)
            hit = (t + (le - x) / v3, v3, v3, x, True)
        last = (x, v3, t)
    if hit:
        return hit
    x, v3, t = last
    if o.exact_cover:
        v3, t = acc.run(v1, le)
    return t, v3, v3, x, False


def _curves_paper(le, v1, v2, o: Options):
    last = None
    for x in _xs(le):
        t = (x if o.exact_cover else math.floor(x)) / v1
        v4 = math.sqrt(v2 * v2 + 2 * BRAKE * (le - x))
        if o.curves_brake_time:
            t += ((v4 if o.exact_cover else v1) - v2) / BRAKE
        else:
            t += (v1 - v4) / BRAKE
        last = (t, v2, v1, x, abs((v1 - v4) / v4) < TOL)
        if last[4]:
            return last
    return last


def _segment_exact(le, v_in, cap, v_next, acc, drop_brake_time=False, negative_brake_to=None):
    """Exact time over a segment: v(s) = min(cap, acceleration from v_in, braking to v_next at le).

    drop_brake_time: the curves() quirk in its exact limit (braking phase adds (v3-v4)/24.52 = 0).
    negative_brake_to: the straights() quirk in its exact limit (no braking, yet (v_end-v2)/24.52).
    Returns (time, exit speed, max speed, braking start x or None, braked?).
    """
    v_in = min(v_in, cap)
    if v_next is not None:
        vb0 = math.sqrt(v_next ** 2 + 2 * BRAKE * le)
        if v_in > vb0 * (1 + 1e-12):
            raise RuntimeError("braking would have to start before this segment")
    d_cap = 0.0 if v_in >= cap else math.inf
    if math.isfinite(cap) and v_in < cap:
        v_le, _ = acc.run(v_in, le)
        if v_le >= cap:
            d_cap = brentq(lambda d: acc.run(v_in, d)[0] - cap, 0.0, le, xtol=1e-13)
    if v_next is None or v_next >= cap:
        if d_cap >= le:
            v, t = acc.run(v_in, le)
        else:
            v, t = cap, acc.run(v_in, d_cap)[1] + (le - d_cap) / cap
        tb = 0.0
        if negative_brake_to is not None and v < negative_brake_to:
            tb = (v - negative_brake_to) / BRAKE
        return t + tb, v, v, None, False

    def gap(x):  # acceleration (capped) minus braking curve, increasing in x
        va = cap if x >= d_cap else acc.run(v_in, x)[0]
        return va * va - (v_next * v_next + 2 * BRAKE * (le - x))

    if gap(le) <= 0:  # the car never gets fast enough to need braking
        v, t = (acc.run(v_in, le) if d_cap >= le else (cap, acc.run(v_in, d_cap)[1] + (le - d_cap) / cap))
        tb = (v - negative_brake_to) / BRAKE if negative_brake_to is not None else 0.0
        return t + tb, v, v, None, False
    s_brake = le - (cap * cap - v_next * v_next) / (2 * BRAKE) if math.isfinite(cap) else math.inf
    if math.isfinite(cap) and d_cap <= s_brake:  # reaches the cap, holds it, brakes
        t = acc.run(v_in, d_cap)[1] + (s_brake - d_cap) / cap if d_cap > 0 else s_brake / cap
        vmax, xb = cap, s_brake
    else:
        xb = 0.0 if gap(0.0) >= 0 else brentq(gap, 0.0, min(le, d_cap), xtol=1e-13)
        vmax, t = acc.run(v_in, xb)
    tb = 0.0 if drop_brake_time else (vmax - v_next) / BRAKE
    return t + tb, v_next, vmax, xb, True


def reimplement(o: Options = PAPER) -> list[SegOut]:
    """The paper's lap, segment by segment, under options ``o``."""
    acc = ExactAccel() if o.integration == "exact" else EulerAccel(
        "trap" if o.integration == "euler_trap" else "left")
    o = replace(o, exact_cover=o.exact_cover or o.exact_match)
    rows = PAPER_TABLE
    n = len(rows)
    caps = [corner_cap(r[1], o.corner_mass) for r in rows]
    out: list[SegOut] = []
    prev_exit = caps[-1]  # flying lap: S1 entered at C21's cap
    for k, row in enumerate(rows):
        name, le = row[0], row[2]
        fn = PAPER_FUNCTION[name]
        cap, nxt = caps[k], caps[(k + 1) % n]
        prev_is_arc = rows[k - 1][1] > 0
        if fn == "straights" or o.continuity or not prev_is_arc:
            v_in = min(prev_exit, cap)
        else:
            v_in = caps[k - 1]  # curve functions: v1 from the previous arc's radius
        if fn in ("curves", "curve_str"):
            v_in = cap
        use = fn
        if name in NO_BRAKE_ARCS and o.brake_for_next:
            use = "straights"  # accelerate, then brake for the next corner
        if o.exact_match:
            if use == "straights":
                res = _segment_exact(le, v_in, cap, nxt, acc,
                                     negative_brake_to=None if o.no_negative_brake else nxt)
            elif use == "curvesinc":
                res = _segment_exact(le, v_in, cap, None, acc)
            elif use == "curves":
                res = _segment_exact(le, v_in, cap, nxt, acc, drop_brake_time=not o.curves_brake_time)
            else:
                res = (le / cap, cap, cap, None, True)
        elif use == "straights":
            res = _straights_paper(le, nxt, v_in, o, acc)
        elif use == "curvesinc":
            res = _curvesinc_paper(le, v_in, cap, o, acc)
        elif use == "curves":
            res = _curves_paper(le, cap, nxt, o)
        else:
            res = (le / cap, cap, cap, None, True)
        t, v_out, vmax, x, matched = res
        out.append(SegOut(name, use, v_in, v_out, vmax, x, matched, t))
        prev_exit = v_out
    return out


def lap(o: Options = PAPER) -> float:
    return sum(s.time_s for s in reimplement(o))


# ---------------------------------------------------------------------------
# 4. The gap budget
# ---------------------------------------------------------------------------

#: Cumulative waterfall: each step switches one more quirk off, in this order.
STEPS: list[tuple[str, str, dict]] = [
    ("braking_ignored", "C2, C16, C20 brake for the tighter next corner (paper runs through)",
     {"brake_for_next": True}),
    ("curves_brake_time", "curves() counts the braking time (paper adds (v3-v4)/24.52 ~ 0)",
     {"curves_brake_time": True}),
    ("negative_brake_time", "no negative braking time on S4 (paper adds (v3-v2)/24.52 < 0)",
     {"no_negative_brake": True}),
    ("entry_speeds", "segments entered at the previous exit speed (paper restarts at caps)",
     {"continuity": True}),
    ("distance_coverage", "each segment covers exactly its length (paper: floor(x), le-x dropped)",
     {"exact_cover": True}),
    ("matching_2pct", "exact accel/brake intersection (paper: 0.25 m search, 2 % tolerance)",
     {"exact_match": True}),
    ("integration_1m", "exact acceleration and time (paper: 1 m Euler, time += 1/v(i))",
     {"integration": "exact"}),
    ("corner_mass_302", "corner caps with m = 320 kg (paper code: 302)", {"corner_mass": 320.0}),
]


def project_results() -> dict:
    """The project's converged QSS laps for both radius options (fs_lap_env.solve_qss)."""
    from fs_lap_env import solve_qss

    out = {}
    for key, preset in (("302", "ojaswat2020_as_coded"), ("320", "ojaswat2020")):
        r = solve_qss("fb2020_endurance", preset)
        out[key] = {"preset": preset, "resolution_m": r.resolution_m, "lap_time_s": r.lap_time_s,
                    "segments": {s.name: asdict(s) for s in r.segments}}
    return out


def check_track_matches_table() -> None:
    """The embedded table and the project's fb2020_endurance track are the same segments."""
    from fs_lap_env import load_track

    secs = load_track("fb2020_endurance").sections
    assert [s.name for s in secs] == [r[0] for r in PAPER_TABLE]
    for s, r in zip(secs, PAPER_TABLE):
        assert abs(s.length_m - r[2]) < 1e-6, s.name
        assert (s.kind == "straight") == (r[1] == 0) and (r[1] == 0 or abs(s.radius_m - r[1]) < 1e-9)


def violations(segs: list[SegOut], corner_mass: float = 302.0) -> list[dict]:
    """Where the paper's car breaks its own model: over a cap, no braking, speed jumps."""
    caps = [corner_cap(r[1], corner_mass) for r in PAPER_TABLE]
    n = len(segs)
    out = []
    for k, s in enumerate(segs):
        cap, nxt = caps[k], caps[(k + 1) % n]
        prev = segs[k - 1]
        if s.max_m_s > cap * (1 + 1e-9):
            out.append({"segment": s.name, "kind": "over_cap", "speed_m_s": s.max_m_s, "cap_m_s": cap,
                        "excess_pct": 100 * (s.max_m_s / cap - 1)})
        if s.exit_m_s > nxt * (1 + 1e-9):
            out.append({"segment": s.name, "kind": "no_braking", "speed_m_s": s.exit_m_s,
                        "next": segs[(k + 1) % n].name, "cap_m_s": nxt,
                        "brake_distance_needed_m": (s.exit_m_s ** 2 - nxt ** 2) / (2 * BRAKE)})
        if abs(s.entry_m_s - min(prev.exit_m_s, cap)) > 1e-6:
            out.append({"segment": s.name, "kind": "speed_jump", "from_m_s": prev.exit_m_s,
                        "to_m_s": s.entry_m_s})
    return out


def table_speed_mismatches(segs: list[SegOut], tol: float = 0.005) -> list[dict]:
    """Entry/exit speeds printed in the table that differ from what its algorithm computes."""
    out = []
    for s, r in zip(segs, PAPER_TABLE):
        for key, printed, computed in (("entry", r[4], s.entry_m_s), ("exit", r[5], s.exit_m_s)):
            if abs(printed - computed) > tol:
                c320 = [corner_cap(q[1], 320.0) for q in PAPER_TABLE if q[1] > 0]
                out.append({"segment": s.name, "what": key, "printed_m_s": printed, "computed_m_s": computed,
                            "printed_is_a_320_cap": any(abs(printed - c) < 5e-4 for c in c320)})
    return out


def model_facts() -> dict:
    """Figures of the paper's model behind the inconsistencies the docs list (docs/model.md §2)."""
    beta = C2 / MASS
    tops = [math.sqrt((g * T_ENG / R_W - C0) / MASS / beta) for g in GEARS]
    top = next(t for t, hi in zip(tops, BANDS) if t <= hi)
    def grip_brake(v):  # mu N + drag + rolling, N with downforce: what mu = 1 tyres could brake
        normal = MASS * 9.81 + 0.72 * v * v
        return (1.0 * normal + 0.8926 * 1.2 / 2 * v * v + 0.02 * normal) / MASS
    r = [100 * (corner_cap(q[1], 302.0) / corner_cap(q[1], 320.0) - 1) for q in PAPER_TABLE if q[1] > 0]
    return {
        "drag_limited_top_speed_m_s": top,
        "first_gear_traction_n": GEARS[0] * T_ENG / R_W,
        "static_grip_n": 1.0 * MASS * 9.81,
        "overall_ratio_first_gear_from_bands": (12000 * 2 * math.pi / 60) * R_W / 23.89,
        "grip_limited_braking_m_s2_at_10_and_26": [grip_brake(10.0), grip_brake(26.0)],
        "paper_braking_m_s2": BRAKE,
        "critical_radius_m_320_302": [320 / 0.72, 302 / 0.72],
        "arc_caps_302_over_320_pct": [min(r), max(r)],
        "anew_at_0_else_branch_m_s2": anew(0.0),
        "anew_just_above_0_m_s2": anew(1e-9),
    }


def compute(with_project: bool = True) -> dict:
    names = [r[0] for r in PAPER_TABLE]
    paper_t = {r[0]: r[-1] for r in PAPER_TABLE}
    states = [("paper_algorithm", PAPER)]
    o = PAPER
    for key, _, change in STEPS:
        o = replace(o, **change)
        states.append((key, o))
    seg_times = {}
    seg_rows = {}
    for key, opt in states:
        segs = reimplement(opt)
        seg_times[key] = {s.name: s.time_s for s in segs}
        seg_rows[key] = segs
    laps = {k: sum(v.values()) for k, v in seg_times.items()}

    waterfall = [{"step": "paper_table", "what": "Fig. 9 table as printed", "lap_s": PAPER_TOTAL_S,
                  "delta_s": None},
                 {"step": "table_vs_algorithm",
                  "what": "the paper's own algorithm (this re-implementation) vs its table",
                  "lap_s": laps["paper_algorithm"], "delta_s": laps["paper_algorithm"] - PAPER_TOTAL_S}]
    prev = "paper_algorithm"
    for key, what, _ in STEPS:
        waterfall.append({"step": key, "what": what, "lap_s": laps[key], "delta_s": laps[key] - laps[prev]})
        prev = key

    # One at a time from the paper's algorithm, and each quirk alone in the exact solution.
    base = laps["paper_algorithm"]
    exact = {"302": lap(EXACT_302), "320": lap(EXACT_320)}
    alone_inverse = {
        "braking_ignored": {"brake_for_next": False},
        "curves_brake_time": {"curves_brake_time": False},
        "negative_brake_time": {"no_negative_brake": False},
        "entry_speeds": {"continuity": False},
        "distance_coverage": {"exact_cover": False, "exact_match": False},
        "matching_2pct": {"exact_match": False},
        "integration_1m": {"integration": "euler_left"},
        "corner_mass_302": {"corner_mass": 302.0},
    }
    one_at_a_time = []
    for key, what, change in STEPS:
        fixed_alone = lap(replace(PAPER, **change)) - base
        if key == "matching_2pct":  # exact matching needs exact coverage: report it on top of that
            fixed_alone = lap(replace(PAPER, **change)) - lap(replace(PAPER, exact_cover=True))
        inject = lap(replace(EXACT_320, **alone_inverse[key])) - exact["320"]
        one_at_a_time.append({"cause": key, "what": what, "fix_alone_in_paper_algorithm_s": fixed_alone,
                              "quirk_alone_in_exact_320_s": -inject})
    quadrature_only = lap(replace(PAPER, integration="euler_trap")) - base

    # Per-segment attribution: table residual, then each waterfall step.
    per_seg = []
    for nm in names:
        row = {"name": nm, "paper_s": paper_t[nm], "algorithm_s": seg_times["paper_algorithm"][nm],
               "causes_s": {"table_vs_algorithm": seg_times["paper_algorithm"][nm] - paper_t[nm]}}
        prev = "paper_algorithm"
        for key, _, _ in STEPS:
            row["causes_s"][key] = seg_times[key][nm] - seg_times[prev][nm]
            prev = key
        row["exact_302_s"] = seg_times["integration_1m"][nm]
        row["exact_320_s"] = seg_times["corner_mass_302"][nm]
        per_seg.append(row)
    paper_alg = {s.name: asdict(s) for s in seg_rows["paper_algorithm"]}

    result = {
        "model_facts": model_facts(),
        "paper_car_violations": violations(seg_rows["paper_algorithm"]),
        "table_vs_algorithm_speeds": table_speed_mismatches(seg_rows["paper_algorithm"]),
        "paper_table": [dict(zip(TABLE_KEYS, r)) for r in PAPER_TABLE],
        "paper_table_total_s": sum(r[-1] for r in PAPER_TABLE),
        "paper_algorithm_lap_s": base,
        "paper_algorithm_segments": paper_alg,
        "exact_reimplementation_lap_s": exact,
        "waterfall": waterfall,
        "one_at_a_time": one_at_a_time,
        "time_quadrature_only_s": quadrature_only,
        "per_segment": per_seg,
        "interpretations": INTERPRETATIONS,
    }
    if with_project:
        check_track_matches_table()
        proj = project_results()
        result["project"] = {k: {"preset": v["preset"], "resolution_m": v["resolution_m"],
                                 "lap_time_s": v["lap_time_s"]} for k, v in proj.items()}
        result["project_minus_exact_reimplementation_s"] = {
            k: proj[k]["lap_time_s"] - exact[k] for k in ("302", "320")}
        for row in per_seg:
            row["project_302_s"] = proj["302"]["segments"][row["name"]]["time_s"]
            row["project_320_s"] = proj["320"]["segments"][row["name"]]["time_s"]
        result["max_segment_project_minus_exact_s"] = {
            k: max(abs(r[f"project_{k}_s"] - r[f"exact_{k}_s"]) for r in per_seg) for k in ("302", "320")}
    return result


LABELS = {
    "table_vs_algorithm": "table≠code",
    "braking_ignored": "no braking",
    "curves_brake_time": "brake time",
    "negative_brake_time": "neg. brake t",
    "entry_speeds": "entry speed",
    "distance_coverage": "coverage",
    "matching_2pct": "2 % match",
    "integration_1m": "1 m Euler",
    "corner_mass_302": "302→320",
}


def _cause_text(causes: dict, threshold: float = 0.005, keys=None) -> str:
    items = [(k, v) for k, v in causes.items() if (keys is None or k in keys) and abs(v) >= threshold]
    items.sort(key=lambda kv: -abs(kv[1]))
    return "; ".join(f"{LABELS[k]} {v:+.3f}" for k, v in items) or "-"


def print_report(res: dict) -> None:
    p = res.get("project")
    print("Paper reproduction: Team Ojaswat 2020 on fb2020_endurance (Fig. 9)\n")
    print(f"  paper table total (sum of its time column)  {res['paper_table_total_s']:9.4f} s")
    print(f"  paper's algorithm, re-implemented           {res['paper_algorithm_lap_s']:9.4f} s")
    print(f"  exact re-implementation, 302 / 320          {res['exact_reimplementation_lap_s']['302']:9.4f}"
          f" / {res['exact_reimplementation_lap_s']['320']:.4f} s")
    if p:
        print(f"  project solve_qss ({p['302']['resolution_m']} m), 302 / 320       "
              f"{p['302']['lap_time_s']:9.4f} / {p['320']['lap_time_s']:.4f} s")
        d = res["project_minus_exact_reimplementation_s"]
        print(f"  project - exact re-implementation           {d['302']:+.2e} / {d['320']:+.2e} s"
              f"  (segments: max |diff| {res['max_segment_project_minus_exact_s']['302']:.1e} s)")
    print("\nPer segment [s]: paper table, paper's algorithm (re-implemented), project converged "
          "(302 as coded, 320), differences to the paper,\nthe 302->320 share of Δ320, and the causes of "
          "Δ302 (|share| >= 0.005 s, from the cumulative gap budget below)")
    hdr = (f"{'seg':4s} {'paper':>7s} {'algo':>7s} {'proj302':>8s} {'proj320':>8s} "
           f"{'Δ302':>7s} {'Δ320':>7s} "
           f"{'302→320':>8s}  causes of Δ302")
    print(hdr)
    keys302 = [k for k in LABELS if k != "corner_mass_302"]
    for r in res["per_segment"]:
        pr3 = r.get("project_302_s", r["exact_302_s"])
        pr2 = r.get("project_320_s", r["exact_320_s"])
        print(f"{r['name']:4s} {r['paper_s']:7.4f} {r['algorithm_s']:7.4f} {pr3:8.4f} {pr2:8.4f} "
              f"{pr3 - r['paper_s']:+7.4f} {pr2 - r['paper_s']:+7.4f} "
              f"{r['causes_s']['corner_mass_302']:+8.4f}  "
              f"{_cause_text(r['causes_s'], keys=keys302)}")
    tot3 = p["302"]["lap_time_s"] if p else res["exact_reimplementation_lap_s"]["302"]
    tot2 = p["320"]["lap_time_s"] if p else res["exact_reimplementation_lap_s"]["320"]
    print(f"{'lap':4s} {res['paper_table_total_s']:7.4f} {res['paper_algorithm_lap_s']:7.4f} {tot3:8.4f} "
          f"{tot2:8.4f} {tot3 - res['paper_table_total_s']:+7.4f} {tot2 - res['paper_table_total_s']:+7.4f} "
          f"{res['waterfall'][-1]['delta_s']:+8.4f}")
    print("\nGap budget, cumulative (each step removes one more quirk of the paper's code):")
    for w in res["waterfall"]:
        d = "" if w["delta_s"] is None else f"{w['delta_s']:+8.4f}"
        print(f"  {w['step']:22s} {d:>8s}  -> {w['lap_s']:8.4f} s   {w['what']}")
    print("\nEach cause alone [s]: fixed alone in the paper's algorithm | left alone in the exact 320 lap")
    for c in res["one_at_a_time"]:
        print(f"  {c['cause']:22s} {c['fix_alone_in_paper_algorithm_s']:+8.4f} | "
              f"{c['quirk_alone_in_exact_320_s']:+8.4f}")
    print(f"  (time quadrature alone, trapezoid instead of 1/v(i): {res['time_quadrature_only_s']:+.4f} s)")
    print("\nWhere the paper's car breaks its own model (its algorithm, 302 caps):")
    for v in res["paper_car_violations"]:
        if v["kind"] == "over_cap":
            print(f"  {v['segment']:4s} over its cap: {v['speed_m_s']:.4f} > {v['cap_m_s']:.4f} m/s "
                  f"(+{v['excess_pct']:.2f} %)")
        elif v["kind"] == "no_braking":
            print(f"  {v['segment']:4s} no braking: leaves at {v['speed_m_s']:.4f} m/s into {v['next']} "
                  f"(cap {v['cap_m_s']:.4f}; {v['brake_distance_needed_m']:.2f} m of 2.5 g braking needed)")
        else:
            print(f"  {v['segment']:4s} speed jump at entry: {v['from_m_s']:.4f} -> {v['to_m_s']:.4f} m/s")
    print("\nSpeeds printed in the table that its algorithm does not give (|diff| > 0.005 m/s):")
    for v in res["table_vs_algorithm_speeds"]:
        tag = "  (a 320 kg cap)" if v["printed_is_a_320_cap"] else ""
        print(f"  {v['segment']:4s} {v['what']:5s} printed {v['printed_m_s']:.4f}, computed "
              f"{v['computed_m_s']:.4f}{tag}")
    mf = res["model_facts"]
    print("\nModel facts: drag-limited top speed %.2f m/s; 1st-gear traction %.0f N vs grip %.0f N; "
          "band-implied overall 1st ratio %.2f (code 2.78); grip-limited braking %.1f-%.1f m/s² vs %.2f; "
          "R_crit %.0f / %.0f m; 302 caps %.2f-%.2f %% above 320 caps; anew(0) = %.3f (else-branch 1.18) "
          "vs %.3f just above 0" % (
              mf["drag_limited_top_speed_m_s"], mf["first_gear_traction_n"], mf["static_grip_n"],
              mf["overall_ratio_first_gear_from_bands"], *mf["grip_limited_braking_m_s2_at_10_and_26"],
              mf["paper_braking_m_s2"], *mf["critical_radius_m_320_302"], *mf["arc_caps_302_over_320_pct"],
              mf["anew_at_0_else_branch_m_s2"],
              mf["anew_just_above_0_m_s2"]))
    print("\nInterpretations of the printed MATLAB:")
    for i, t in enumerate(res["interpretations"], 1):
        print(f"  {i}. {t}")


def _finite(x):
    """JSON-safe copy: inf/nan become None."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print machine-readable results")
    ap.add_argument("--no-project", action="store_true", help="skip the project's solve_qss")
    a = ap.parse_args(argv)
    res = compute(with_project=not a.no_project)
    if a.json:
        print(json.dumps(_finite(res), indent=2, allow_nan=False))
    else:
        print_report(res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
