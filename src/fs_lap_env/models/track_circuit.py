"""The ``circuit`` kind of the track generator: closed road-circuit centre lines of 2–7 km (not FS
rules) with continuously varying curvature, built through the same centre-line path as a user's CSV.

``generate_circuit_layout(seed)`` (reached as ``track_gen.generate_layout(seed, "circuit")``):

1. **Features.** A lap length is drawn in ``CIRCUIT_RULES.design_length_m`` and about 2–3 features
   per km: corners, fast sweepers, hairpins, decreasing-radius corners, chicanes, esses and kinks.
   Every corner is an entry clothoid (curvature 0 → 1/R), an arc, and an exit clothoid (1/R → 0);
   a decreasing-radius corner has a second clothoid and arc at the tighter radius inside. So the
   curvature is continuous everywhere and every feature starts and ends straight.
2. **Turning.** Each feature turns with the lap's direction or against it; the turns of the corners
   that go with it are scaled so that the lap turns through exactly ±360°: the heading closes.
3. **Straights.** A straight follows every feature (the first is the main straight). Their lengths
   are drawn, scaled to the lap length, then corrected by the weighted least-norm change that
   closes the lap in position (two linear equations in the straight lengths, their bounds kept by
   an active set). The lap then closes to rounding error.
4. **Centre line.** The primitives are sampled every ``sample_ds_m`` with scalar ``math`` only
   (clothoids by 3-point Gauss–Legendre per step), the start/finish line placed on the main
   straight at the origin heading +x, and the points go through
   :func:`~fs_lap_env.models.track.track_from_centreline` with its defaults, exactly as a
   centre-line CSV does (smoothing spline → 5 m constant-curvature pieces).
5. **Checks.** Centre lines at least ``clearance_m`` apart wherever the track passes itself (more
   than π/2 · clearance apart along it), the loaded track's lap length in ``lap_length_m``, its
   tightest radius ≥ ``min_radius_m`` and its straights (pieces with |κ| < 1/200 m⁻¹, as the loader
   names sections) ≤ ``straight_max_m``. A failed draw is redrawn from the same generator.

Only ``numpy.random.Generator`` (PCG64) draws and scalar ``math`` decide the layout, so a seed gives
the same centre-line points on every machine.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from fs_lap_env.models.track import Track, track_from_centreline

TWO_PI = 2.0 * math.pi
DEG = math.pi / 180.0
MAX_ATTEMPTS = 400
_GL_NODES = (0.5 - 0.5 * math.sqrt(0.6), 0.5, 0.5 + 0.5 * math.sqrt(0.6))  # Gauss–Legendre on [0, 1]
_GL_WEIGHTS = (5.0 / 18.0, 8.0 / 18.0, 5.0 / 18.0)
MIN_CLOTHOID_M = 15.0  # shortest entry / exit clothoid of a corner (shorter only in a corner too small) [m]


@dataclass(frozen=True)
class CircuitRules:
    """What a generated circuit must respect (lengths in m). Broad ranges from general knowledge of
    road circuits (lap 2–7 km, straights to about 1.2 km, hairpins of 12 m and more), not fitted to
    any circuit."""

    kind: str = "circuit"
    lap_length_m: tuple[float, float] = (2000.0, 7000.0)  # accepted lap length (of the loaded Track)
    design_length_m: tuple[float, float] = (2300.0, 7800.0)  # lap length the draw aims at
    straight_max_m: float = 1200.0  # longest straight (|κ| < 1/200 m⁻¹ in the loaded Track)
    main_straight_m: tuple[float, float] = (350.0, 1100.0)  # drawn length of the start/finish straight
    min_radius_m: float = 12.0  # tightest radius of the loaded Track (its 5 m pieces)
    hairpin_radius_m: tuple[float, float] = (12.5, 28.0)  # drawn hairpin radius (design)
    features_per_km: tuple[float, float] = (2.0, 3.0)
    track_width_m: float = 12.0  # written to CSVs (half each side) and drawn in plots
    clearance_gap_m: float = 3.0  # edge-to-edge gap where the track passes itself
    sample_ds_m: float = 5.0  # spacing of the centre-line points given to the spline

    @property
    def clearance_m(self) -> float:
        """Smallest centre-line distance between parts of the track that pass each other [m]."""
        return self.track_width_m + self.clearance_gap_m


CIRCUIT_RULES = CircuitRules()

#: Feature kinds, the section-name prefix of their primitives, and how often each is drawn.
CIRCUIT_PREFIX = {"straight": "S", "corner": "C", "sweeper": "SW", "hairpin": "H", "decreasing_radius": "DR",
                  "chicane": "CH", "esses": "ES", "kink": "K"}
CIRCUIT_WEIGHTS = {"corner": 3.0, "sweeper": 1.5, "hairpin": 0.9, "decreasing_radius": 0.9, "chicane": 1.0,
                   "esses": 0.7, "kink": 0.8}
#: Kinds whose turn is scaled to close the heading (when they turn with the lap) and their largest turn.
SCALED_MAX_TURN_RAD = {"corner": 150 * DEG, "sweeper": 180 * DEG, "hairpin": 190 * DEG,
                       "decreasing_radius": 190 * DEG}


# ---------------------------------------------------------------------------
# Primitives: (length_m, curvature at start, curvature at end) [m, 1/m, 1/m], + is left
# ---------------------------------------------------------------------------

Primitive = tuple[float, float, float]


def _turn(p: Primitive) -> float:
    """Heading change over a primitive [rad] (curvature linear in s)."""
    return 0.5 * p[0] * (p[1] + p[2])


def _points(p: Primitive, x: float, y: float, th: float, ds_m: float) -> tuple[list, float, float, float]:
    """Points every ~``ds_m`` along primitive ``p`` from pose (x, y, th), its last point at the end, and
    the end pose. Straights and arcs exactly; clothoids by 3-point Gauss–Legendre per step."""
    length, k0, k1 = p
    n = max(1, math.ceil(length / ds_m))
    h = length / n
    dk = (k1 - k0) / length
    out = []
    for j in range(1, n + 1):
        u0 = (j - 1) * h
        if k0 == k1 == 0.0:
            x, y = x + h * math.cos(th), y + h * math.sin(th)
        elif k0 == k1:
            th1 = th + k0 * h
            x, y = x + (math.sin(th1) - math.sin(th)) / k0, y + (math.cos(th) - math.cos(th1)) / k0
            th = th1
            out.append((x, y))
            continue
        else:
            th_start = th
            cx = cy = 0.0
            for node, w in zip(_GL_NODES, _GL_WEIGHTS):
                v = node * h
                a = th_start + k0 * (u0 + v) + 0.5 * dk * (u0 + v) ** 2 - (k0 * u0 + 0.5 * dk * u0 * u0)
                cx += w * math.cos(a)
                cy += w * math.sin(a)
            x, y = x + h * cx, y + h * cy
            u1 = j * h
            th = th_start + k0 * h + 0.5 * dk * (u1 * u1 - u0 * u0)
        out.append((x, y))
    return out, x, y, th


def _corner(turn_rad: float, radius_m: float, f_in: float, f_out: float) -> list[Primitive]:
    """Entry clothoid (a share ``f_in`` of the turn), arc at ``radius_m``, exit clothoid (``f_out``);
    each clothoid at least ``MIN_CLOTHOID_M`` long where the turn allows (at most half the turn)."""
    side = 1.0 if turn_rad > 0 else -1.0
    a = abs(turn_rad)
    k = side / radius_m
    f_min = MIN_CLOTHOID_M / (2.0 * a * radius_m)
    f_in, f_out = min(max(f_in, f_min), 0.5), min(max(f_out, f_min), 0.5)
    prims = [(2.0 * f_in * a * radius_m, 0.0, k)]
    arc = (1.0 - f_in - f_out) * a * radius_m
    if arc > 1e-9:
        prims.append((arc, k, k))
    prims.append((2.0 * f_out * a * radius_m, k, 0.0))
    return prims


def _decreasing(turn_rad: float, r1_m: float, r2_m: float, shares: tuple[float, ...]) -> list[Primitive]:
    """Entry clothoid, arc at r1, clothoid r1 → r2, arc at r2, exit clothoid; ``shares`` of the turn."""
    side = 1.0 if turn_rad > 0 else -1.0
    a = abs(turn_rad)
    k1, k2 = side / r1_m, side / r2_m
    s_in, s_a1, s_t, s_a2, s_out = shares
    return [(2.0 * s_in * a * r1_m, 0.0, k1), (s_a1 * a * r1_m, k1, k1),
            (2.0 * s_t * a / (abs(k1) + abs(k2)), k1, k2), (s_a2 * a * r2_m, k2, k2),
            (2.0 * s_out * a * r2_m, k2, 0.0)]


@dataclass
class _Feature:
    kind: str
    turn_rad: float  # signed net turn
    scaled: bool  # its turn is scaled to close the heading
    params: dict


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(lo + (hi - lo) * rng.random())


def _sign(rng: np.random.Generator) -> float:
    return 1.0 if rng.random() < 0.5 else -1.0


def _draw_feature(rng: np.random.Generator, kind: str, rules: CircuitRules) -> _Feature:
    """A feature with its unsigned turn (the sign is set later) and shape parameters."""
    if kind == "corner":
        return _Feature(kind, _u(rng, 35, 120) * DEG, True, {
            "r": _u(rng, 25.0, 110.0), "f_in": _u(rng, 0.15, 0.4), "f_out": _u(rng, 0.15, 0.4)})
    if kind == "sweeper":
        return _Feature(kind, _u(rng, 25, 150) * DEG, True, {
            "r": _u(rng, 110.0, 450.0), "f_in": _u(rng, 0.2, 0.45), "f_out": _u(rng, 0.2, 0.45)})
    if kind == "hairpin":
        return _Feature(kind, _u(rng, 130, 180) * DEG, True, {
            "r": _u(rng, *rules.hairpin_radius_m), "f_in": _u(rng, 0.1, 0.3), "f_out": _u(rng, 0.1, 0.3)})
    if kind == "decreasing_radius":
        r1 = _u(rng, 50.0, 180.0)
        raw = [_u(rng, 0.5, 1.5) for _ in range(5)]
        total = sum(raw)
        return _Feature(kind, _u(rng, 60, 170) * DEG, True, {
            "r1": r1, "r2": max(r1 * _u(rng, 0.35, 0.65), 14.0), "shares": tuple(v / total for v in raw)})
    if kind == "chicane":
        a1 = _u(rng, 25, 70) * DEG
        a2 = a1 * _u(rng, 0.7, 1.3)
        return _Feature(kind, a1 - a2, False, {
            "turns": (a1, -a2), "radii": (_u(rng, 15.0, 45.0), _u(rng, 15.0, 45.0)),
            "link": _u(rng, 0.0, 30.0), "f": tuple(_u(rng, 0.2, 0.45) for _ in range(4))})
    if kind == "esses":
        n = int(rng.integers(3, 5))
        turns = tuple((-1.0) ** j * _u(rng, 20, 65) * DEG for j in range(n))
        return _Feature(kind, sum(turns), False, {
            "turns": turns, "radii": tuple(_u(rng, 40.0, 200.0) for _ in range(n)),
            "links": tuple(_u(rng, 0.0, 40.0) for _ in range(n - 1)),
            "f": tuple(_u(rng, 0.2, 0.45) for _ in range(2 * n))})
    # kink: a pure clothoid pair at a large radius
    return _Feature(kind, _u(rng, 4, 15) * DEG, False, {"r": _u(rng, 400.0, 1500.0)})


def _feature_primitives(f: _Feature) -> list[tuple[Primitive, int]]:
    """Primitives of a feature with the sub-corner each belongs to (for section names)."""
    p = f.params
    if f.kind in ("corner", "sweeper", "hairpin"):
        return [(q, 0) for q in _corner(f.turn_rad, p["r"], p["f_in"], p["f_out"])]
    if f.kind == "decreasing_radius":
        return [(q, 0) for q in _decreasing(f.turn_rad, p["r1"], p["r2"], p["shares"])]
    if f.kind == "kink":
        return [(q, 0) for q in _corner(f.turn_rad, p["r"], 0.5, 0.5)]
    turns = p["turns"]
    links = (p["link"],) if f.kind == "chicane" else p["links"]
    out: list[tuple[Primitive, int]] = []
    for j, (t, r) in enumerate(zip(turns, p["radii"])):
        out += [(q, j) for q in _corner(t, r, p["f"][2 * j], p["f"][2 * j + 1])]
        if j < len(links) and links[j] > 1e-9:
            out.append(((links[j], 0.0, 0.0), j))
    return out


class _Rejected(Exception):
    pass


@dataclass(frozen=True)
class CircuitDraw:
    """One accepted draw: the primitives in driving order (from the start line), their feature
    elements, and the centre-line points given to the spline."""

    primitives: tuple[dict, ...]
    elements: tuple[tuple[str, str, int, int], ...]  # (kind, label, first primitive, count)
    xy_m: np.ndarray  # (M, 2) centre-line points [m], the closing point not repeated
    track: Track


def _draw(rng: np.random.Generator, rules: CircuitRules, name: str, source: str) -> CircuitDraw:
    """One candidate circuit (raises _Rejected when a check fails)."""
    direction = _sign(rng)  # + anticlockwise lap
    # aimed-at lap length, weighted towards long laps: they are refused more often and close shorter,
    # so that accepted laps spread over the whole band
    lo, hi = rules.design_length_m
    target = lo + (hi - lo) * math.sqrt(rng.random())
    n_features = max(5, round(target / 1000.0 * _u(rng, *rules.features_per_km)))
    kinds = list(CIRCUIT_WEIGHTS)
    cum = np.cumsum([CIRCUIT_WEIGHTS[k] for k in kinds])
    cum = cum / cum[-1]
    feats = [_draw_feature(rng, kinds[int(np.searchsorted(cum, rng.random(), side="right"))], rules)
             for _ in range(n_features)]
    # signs: with the lap's direction with the probability that makes the expected net turn 360°
    total_abs = sum(abs(f.turn_rad) for f in feats if f.scaled)
    p_with = min(1.0, max(0.55, 0.5 + math.pi / max(total_abs, 1e-9)))
    for f in feats:
        if f.kind in ("chicane", "esses"):
            s = _sign(rng)
            f.turn_rad *= s
            f.params["turns"] = tuple(s * t for t in f.params["turns"])
        else:
            f.turn_rad *= direction if rng.random() < p_with else -direction
    with_lap = [f for f in feats if f.scaled and f.turn_rad * direction > 0]
    rest = sum(f.turn_rad for f in feats if f not in with_lap)
    scalable = sum(f.turn_rad for f in with_lap)
    if not with_lap:
        raise _Rejected("no corner turns with the lap")
    c = (direction * TWO_PI - rest) / scalable
    if not 0.6 <= c <= 1.6:
        raise _Rejected("heading closure needs too large a change of the corners")
    for f in with_lap:
        f.turn_rad *= c
        if abs(f.turn_rad) > SCALED_MAX_TURN_RAD[f.kind]:
            raise _Rejected("a corner would turn too far")
    # straight lengths: drawn, scaled to the target, then closed in position
    want = [_u(rng, *rules.main_straight_m)]
    for _ in range(n_features - 1):
        r = rng.random()
        want.append(_u(rng, 0.0, 80.0) if r < 0.35 else _u(rng, 80.0, 350.0) if r < 0.75
                    else _u(rng, 350.0, 900.0))
    feat_prims = [_feature_primitives(f) for f in feats]
    corner_m = sum(q[0] for prims in feat_prims for q, _ in prims)
    others = sum(want[1:])
    scale = (target - corner_m - want[0]) / max(others, 1e-9)
    if not 0.25 <= scale <= 3.0:
        raise _Rejected("corners alone do not fit the lap length")
    want = [want[0]] + [min(w * scale, 0.9 * rules.straight_max_m) for w in want[1:]]
    # the features' primitives, their points from a local start pose (0, 0, 0), their end poses, and
    # the headings of the straights after them
    local, local_pts = [], []
    for prims in feat_prims:
        x = y = th = 0.0
        pts: list = []
        for q, _ in prims:
            new, x, y, th = _points(q, x, y, th, rules.sample_ds_m)
            pts += new
        local.append((x, y, th))
        local_pts.append(np.asarray(pts))
    heading = [0.0]  # straight i comes before feature i (straight 0: main straight, heading 0)
    for (_, _, th) in local[:-1]:
        heading.append(heading[-1] + th)
    end_heading = heading[-1] + local[-1][2]
    if abs(end_heading - direction * TWO_PI) > 1e-9:
        raise _Rejected("heading does not close")
    lengths = _close_position(want, heading, local, direction, rules)
    # the centre line from the start line (on the main straight) round to it
    split = _u(rng, 0.2, 0.8) * lengths[0]
    prims: list[dict] = []
    elements: list[tuple[str, str, int, int]] = []
    counts: dict[str, int] = {}

    def add(kind: str, rows: list[tuple[Primitive, int]]) -> None:
        counts[kind] = counts.get(kind, 0) + 1
        label = f"{CIRCUIT_PREFIX[kind]}{counts[kind]}"
        elements.append((kind, label, len(prims), len(rows)))
        for j, (q, _) in enumerate(rows, start=1):
            shape = "straight" if q[1] == q[2] == 0.0 else "arc" if q[1] == q[2] else "clothoid"
            prims.append({"name": f"{label}.{j}" if len(rows) > 1 else label, "type": shape,
                          "length_m": q[0], "curvature_start_per_m": q[1], "curvature_end_per_m": q[2]})

    add("straight", [((lengths[0] - split, 0.0, 0.0), 0)])
    for i, rows in enumerate(feat_prims):
        add(feats[i].kind, rows)
        nxt = split if i == n_features - 1 else lengths[i + 1]
        if nxt > 1e-9:
            add("straight", [((nxt, 0.0, 0.0), 0)])
    if _longest_straight_run_m(prims) > rules.straight_max_m:
        raise _Rejected("a straight is too long")  # (checked again on the Track: this saves a spline fit)
    xy = _place(lengths, split, heading, local_pts, rules.sample_ds_m)
    if _crosses(xy, rules.clearance_m, rules.sample_ds_m):
        raise _Rejected("the track runs within the clearance of itself")
    track = track_from_centreline(name, xy, closed=True, default_start="flying", source=source)
    lo, hi = rules.lap_length_m
    if not lo <= track.length_m <= hi:
        raise _Rejected("lap length out of band")
    if track.min_radius_m < rules.min_radius_m:
        raise _Rejected("tighter than the minimum radius")
    if max(circuit_straights_m(track), default=0.0) > rules.straight_max_m:
        raise _Rejected("a straight is too long")
    return CircuitDraw(tuple(prims), tuple(elements), xy, track)


def _longest_straight_run_m(prims: list[dict]) -> float:
    """Longest run [m] of the design lap with |κ| < 1/200 m⁻¹ (what the loader will call a straight),
    round the start line too; a clothoid contributes the part of it below that curvature."""
    flat = 1.0 / 200.0
    runs, run = [], 0.0
    for row in prims + prims:  # twice round: a run across the start line is seen whole
        k0, k1, length = abs(row["curvature_start_per_m"]), abs(row["curvature_end_per_m"]), row["length_m"]
        if max(k0, k1) < flat:
            run += length
            continue
        if k0 < flat:  # a clothoid leaving the flat run
            run += length * (flat - k0) / (k1 - k0)
        runs.append(run)
        run = length * (flat - k1) / (k0 - k1) if k1 < flat else 0.0
    runs.append(run)
    return max(runs)


def _close_position(want: list[float], heading: list[float], local: list, direction: float,
                    rules: CircuitRules) -> list[float]:
    """Straight lengths nearest ``want`` (weighted) that close the lap in position, each within its
    bounds (main straight: from half its drawn minimum; others: 0 … 0.95 · straight maximum)."""
    n = len(want)
    ux = [math.cos(h) for h in heading]
    uy = [math.sin(h) for h in heading]
    gx = gy = 0.0  # displacement of the features (each rotated to its entry heading)
    for i, (lx, ly, _) in enumerate(local):
        c, s = math.cos(heading[i]), math.sin(heading[i])  # feature i follows straight i
        gx += c * lx - s * ly
        gy += s * lx + c * ly
    lower = [0.5 * rules.main_straight_m[0]] + [0.0] * (n - 1)
    upper = [0.95 * rules.straight_max_m] * n
    weight = [w + 20.0 for w in want]
    lengths = list(want)
    fixed = [False] * n
    for _ in range(n + 1):
        rx = -gx - sum(lengths[i] * ux[i] for i in range(n))
        ry = -gy - sum(lengths[i] * uy[i] for i in range(n))
        if math.hypot(rx, ry) < 1e-7:
            break
        free = [i for i in range(n) if not fixed[i]]
        a11 = sum(weight[i] * ux[i] * ux[i] for i in free)
        a12 = sum(weight[i] * ux[i] * uy[i] for i in free)
        a22 = sum(weight[i] * uy[i] * uy[i] for i in free)
        det = a11 * a22 - a12 * a12
        if det <= 1e-9 * (a11 + a22) ** 2:
            raise _Rejected("the free straights cannot close the lap")
        lx, ly = (a22 * rx - a12 * ry) / det, (a11 * ry - a12 * rx) / det
        new = list(lengths)
        for i in free:
            new[i] = lengths[i] + weight[i] * (ux[i] * lx + uy[i] * ly)
        bad = [i for i in free if not lower[i] <= new[i] <= upper[i]]
        if not bad:
            lengths = new
            continue
        for i in bad:  # clamp the violators at their bounds and solve again with the rest
            lengths[i] = min(max(new[i], lower[i]), upper[i])
            fixed[i] = True
    else:
        raise _Rejected("the straights cannot close the lap within their bounds")
    return lengths


def _place(lengths: list[float], split_m: float, heading: list[float], local_pts: list[np.ndarray],
           ds_m: float) -> np.ndarray:
    """Centre-line points from the start line (the origin, heading +x, ``split_m`` into the main
    straight) every ~ds_m round the lap, the closing point not repeated; a point closer than ds/4 to
    the one before is left out (the spline needs distinct points)."""
    x, y = 0.0, 0.0
    parts = [np.zeros((1, 2))]
    runs = [lengths[0] - split_m] + [0.0] * (len(local_pts) - 1)
    for i, pts in enumerate(local_pts):
        if i:
            runs[i] = lengths[i]
    for i, pts in enumerate(local_pts):
        c, s = math.cos(heading[i]), math.sin(heading[i])
        run = runs[i]
        if run > 1e-9:
            n = max(1, math.ceil(run / ds_m))
            u = np.arange(1, n + 1) * (run / n)
            parts.append(np.column_stack([x + u * c, y + u * s]))
            x, y = x + run * c, y + run * s
        parts.append(np.column_stack([x + c * pts[:, 0] - s * pts[:, 1], y + s * pts[:, 0] + c * pts[:, 1]]))
        x, y = float(parts[-1][-1, 0]), float(parts[-1][-1, 1])
    if split_m > 1e-9:  # the main straight's first part, back to the start line
        n = max(1, math.ceil(split_m / ds_m))
        u = np.arange(1, n + 1) * (split_m / n)
        parts.append(np.column_stack([x + u, y + 0.0 * u]))
        x = x + split_m
    if math.hypot(x, y) > 1e-6:
        raise _Rejected("the lap does not close")
    xy = np.vstack(parts)
    step = np.hypot(*np.diff(xy, axis=0).T)
    keep = np.ones(len(xy), dtype=bool)
    for j in np.flatnonzero(step < 0.25 * ds_m) + 1:  # rare: points this close come from short primitives
        p = j - 1
        while not keep[p]:
            p -= 1
        keep[j] = math.hypot(xy[j, 0] - xy[p, 0], xy[j, 1] - xy[p, 1]) >= 0.25 * ds_m
    xy = xy[keep]
    while math.hypot(float(xy[-1, 0]), float(xy[-1, 1])) < 0.25 * ds_m:
        xy = xy[:-1]
    return xy


def _crosses(xy: np.ndarray, clearance_m: float, ds_m: float) -> bool:
    """True if two points further apart along the closed line than π/2 · clearance are closer than it."""
    from scipy.spatial import cKDTree

    step = np.hypot(*np.diff(np.vstack([xy, xy[:1]]), axis=0).T)
    s = np.concatenate(([0.0], np.cumsum(step)[:-1]))
    lap = float(step.sum())
    pairs = cKDTree(xy).query_pairs(clearance_m, output_type="ndarray")
    if not len(pairs):
        return False
    gap = np.abs(s[pairs[:, 0]] - s[pairs[:, 1]])
    gap = np.minimum(gap, lap - gap)
    return bool(np.any(gap > 0.5 * math.pi * clearance_m))


def circuit_straights_m(track: Track) -> list[float]:
    """Lengths [m] of a closed track's straights as the centre-line loader names them (|κ| < 1/200
    m⁻¹), a straight across the start line counted once."""
    secs = track.sections
    lengths = [sec.length_m for sec in secs if sec.kind == "straight"]
    if len(secs) > 1 and track.closed and secs[0].kind == "straight" and secs[-1].kind == "straight":
        lengths = [secs[0].length_m + secs[-1].length_m] + lengths[1:-1]
    return lengths


def circuit_corner_radii_m(track: Track) -> list[float]:
    """Tightest radius [m] of each corner (section with |κ| ≥ 1/200 m⁻¹) of a centre-line track."""
    return [sec.radius_m for sec in track.sections if sec.kind == "arc"]


def draw_circuit(seed: int, kind_index: int, rules: CircuitRules = CIRCUIT_RULES) -> tuple[CircuitDraw, int]:
    """The accepted draw for ``seed`` and the number of draws it took."""
    rng = np.random.default_rng([seed, kind_index])
    name = f"gen_circuit_{seed}"
    source = f"fs_lap_env.models.track_gen.generate_track(seed={seed}, kind='circuit')"
    for attempt in range(1, MAX_ATTEMPTS + 1):
        try:
            drawn = _draw(rng, rules, name, source)
        except _Rejected:
            continue
        track = dataclasses.replace(
            drawn.track, description=f"generated circuit layout (not FS rules), seed {seed}")
        return dataclasses.replace(drawn, track=track), attempt
    raise RuntimeError(f"no circuit layout for seed {seed} in {MAX_ATTEMPTS} draws")
