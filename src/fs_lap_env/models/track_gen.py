"""Procedural Formula Student autocross / endurance layouts from a seed (and, beyond the FS rules, an
"open" kind with long straights for training drivers for faster tracks: see ``RULES``; and a
"circuit" kind of 2–7 km road circuits with continuously varying curvature, built as a centre line:
see :mod:`fs_lap_env.models.track_circuit`).

``generate_track(seed, kind)`` returns a closed :class:`~fs_lap_env.models.track.Track` built from
straights and arcs whose element sizes follow the Formula SAE course specifications
(see ``docs/track-generator.md`` and :data:`RULES`):

1. a start/finish straight from the origin, heading +x;
2. rule elements (straights, constant turns, hairpin switchbacks, slaloms, chicanes,
   decreasing-radius turns) drawn one after another while a steering law keeps the path
   going round a guide circle (the idea of Gymnasium CarRacing's jittered checkpoints);
3. a Dubins arc–straight–arc (or arc–arc–arc) closing section, with a constant-turn radius,
   back to the start pose: the lap closes exactly in position and heading;
4. a check of every rule (straight lengths, radii, lap length) and of self-clearance
   (centre lines at least ``track width + 1 m`` apart wherever the track passes itself);
   a failed draw is redrawn from the same generator, so a seed still gives one track.

Only ``numpy.random.Generator`` draws from the seed (PCG64, platform independent) and scalar
``math`` functions decide the layout, so a seed gives the same segments on every machine.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from fs_lap_env.errors import InputError
from fs_lap_env.models.track import MAX_RADIUS_M, Track, track_from_segments
from fs_lap_env.models.track_circuit import CIRCUIT_RULES, CircuitRules, draw_circuit

Kind = Literal["autocross", "endurance", "open", "circuit"]
#: The layout kinds: the two FS course rule sets, then "open" (not an FS rule set, see RULES), then
#: "circuit" (road circuits built as a centre line, see ``track_circuit``).
#: A kind's index seeds its generator, so new kinds go at the end.
KINDS: tuple[str, ...] = ("autocross", "endurance", "open", "circuit")
FS_KINDS: tuple[str, ...] = ("autocross", "endurance")
#: The kinds drawn as straights and arcs to the course rules in ``RULES`` (segment tracks).
SEGMENT_KINDS: tuple[str, ...] = ("autocross", "endurance", "open")
CIRCUIT_KIND = "circuit"
TWO_PI = 2.0 * math.pi
DEG = math.pi / 180.0


@dataclass(frozen=True)
class CourseRules:
    """Course-design values one kind of layout must respect (lengths in m, speeds in km/h).

    The rule values are FSAE Rules 2024 D.8.x (autocross) / D.12.2 (endurance); the generated
    width, clearance and lap-length band are this generator's choices inside those rules.
    """

    kind: str
    straight_max_m: float  # a straight with a wide turn (or anything but hairpins) at an end
    straight_max_between_hairpins_m: float  # a straight with hairpins at both ends
    constant_turn_diameter_m: tuple[float, float]  # centre-line diameter of a constant turn
    hairpin_min_outside_diameter_m: float  # smallest outside diameter of any turn
    slalom_spacing_m: tuple[float, float]  # cone spacing along the slalom line
    min_track_width_m: float  # rule minimum
    track_width_m: float  # width the generator lays out (>= rule minimum)
    lap_length_m: tuple[float, float]  # accepted lap length band (generator's design band)
    avg_speed_km_h: tuple[float, float]  # the rules' intended average speed (reported, not enforced)
    clearance_gap_m: float = 1.0  # edge-to-edge gap where the track passes itself

    @property
    def clearance_m(self) -> float:
        """Smallest centre-line distance between parts of the track that pass each other [m]."""
        return self.track_width_m + self.clearance_gap_m

    @property
    def min_radius_m(self) -> float:
        """Smallest centre-line radius allowed anywhere: outside diameter >= the hairpin minimum,
        and a hairpin's two legs at least one clearance apart [m]."""
        return max(0.5 * self.hairpin_min_outside_diameter_m - 0.5 * self.track_width_m,
                   0.5 * self.clearance_m + 0.5)


RULES: dict[str, CourseRules] = {
    "autocross": CourseRules(
        kind="autocross", straight_max_m=45.0, straight_max_between_hairpins_m=60.0,
        constant_turn_diameter_m=(23.0, 45.0), hairpin_min_outside_diameter_m=9.0,
        slalom_spacing_m=(7.62, 12.19), min_track_width_m=3.5, track_width_m=4.0,
        lap_length_m=(700.0, 1100.0), avg_speed_km_h=(40.0, 48.0),
    ),
    "endurance": CourseRules(
        kind="endurance", straight_max_m=61.0, straight_max_between_hairpins_m=77.0,
        constant_turn_diameter_m=(30.0, 54.0), hairpin_min_outside_diameter_m=9.0,
        slalom_spacing_m=(9.0, 15.0), min_track_width_m=4.5, track_width_m=5.0,
        lap_length_m=(900.0, 1500.0), avg_speed_km_h=(48.0, 57.0),
    ),
    # Not an FS rule set: the endurance elements with straights up to 450 m and constant turns up
    # to 160 m across, on 1.5-4 km laps, for drivers that must also lap faster tracks than FS
    # courses allow (fb2020_endurance starts with a 410 m straight; generated_7km has a 720 m one
    # and 77 m-radius corners). The consistent car reaches 42-47 m/s on them, against 21-27 m/s on
    # the FS kinds (docs/track-generator.md).
    "open": CourseRules(
        kind="open", straight_max_m=450.0, straight_max_between_hairpins_m=450.0,
        constant_turn_diameter_m=(30.0, 160.0), hairpin_min_outside_diameter_m=9.0,
        slalom_spacing_m=(9.0, 15.0), min_track_width_m=4.5, track_width_m=5.0,
        lap_length_m=(1500.0, 4000.0), avg_speed_km_h=(60.0, 110.0),
    ),
}

#: Element kinds and the section-name prefix their segments carry.
ELEMENT_PREFIX = {
    "straight": "S", "constant_turn": "T", "hairpin": "H", "slalom": "SL", "chicane": "CH",
    "decreasing_radius": "DR",
}
PREFIX_ELEMENT = {v: k for k, v in ELEMENT_PREFIX.items()}
MAX_ATTEMPTS = 400
CLOSING_MAX_ARC_RAD = 200.0 * DEG
SAMPLE_DS_M = 0.5
COARSE_DS_M = 1.0  # sample spacing of the check made while drawing (the final check uses SAMPLE_DS_M)
ELEMENT_TRIES = 4  # redraws of an element that runs into earlier track before the draw is abandoned


@dataclass(frozen=True)
class Element:
    """One course element: which segments (indices into the segment list) make it up."""

    kind: str
    label: str
    first_segment: int
    n_segments: int
    closing: bool = False


@dataclass(frozen=True)
class GeneratedLayout:
    """A generated track with what the generator knows about it.

    Attributes:
        track: the Track (segments as in a segment file).
        segments: the segment rows (dicts as in a YAML segment file); for the circuit kind its design
            primitives (straight, arc, clothoid: ``length_m``, ``curvature_start_per_m``,
            ``curvature_end_per_m``), which the Track approximates through its centre line.
        elements: course elements in driving order.
        rules: the course rules it was built to (``CircuitRules`` for the circuit kind).
        seed, kind: what generated it.
        attempts: draws needed until every rule held (1 = first draw).
    """

    track: Track
    segments: tuple[dict, ...]
    elements: tuple[Element, ...]
    rules: CourseRules | CircuitRules
    seed: int
    kind: str
    attempts: int
    cones_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)), repr=False)
    #: the circuit kind: the centre-line points [m] the Track was built from (as from a CSV), else None
    centreline_m: np.ndarray | None = field(default=None, repr=False)

    @property
    def track_width_m(self) -> float:
        return self.rules.track_width_m


# ---------------------------------------------------------------------------
# Geometry of straight/arc segment lists (exact, scalar math)
# ---------------------------------------------------------------------------

def _advance(x: float, y: float, th: float, length_m: float, kappa: float) -> tuple[float, float, float]:
    """Pose after a segment of constant curvature ``kappa`` [1/m] and length [m]."""
    if kappa == 0.0:
        return x + length_m * math.cos(th), y + length_m * math.sin(th), th
    th1 = th + kappa * length_m
    return (x + (math.sin(th1) - math.sin(th)) / kappa, y + (math.cos(th) - math.cos(th1)) / kappa, th1)


def _kappa(seg: dict) -> float:
    if seg["type"] == "straight":
        return 0.0
    return (-1.0 if seg["turn"] == "right" else 1.0) / seg["radius_m"]


def segment_poses(segments: Sequence[dict]) -> np.ndarray:
    """(n+1, 3) poses x [m], y [m], heading [rad] at the segment boundaries, from (0, 0, 0)."""
    out = np.empty((len(segments) + 1, 3))
    x = y = th = 0.0
    out[0] = (x, y, th)
    for i, seg in enumerate(segments):
        x, y, th = _advance(x, y, th, seg["length_m"], _kappa(seg))
        out[i + 1] = (x, y, th)
    return out


def sample_centreline(segments: Sequence[dict], ds_m: float = SAMPLE_DS_M) -> tuple[np.ndarray, np.ndarray]:
    """Centre-line points (M, 2) [m] and their distance s [m] from the start, exact on every arc.

    Every segment is split into ceil(length/ds) equal steps; the closing point is not repeated.
    """
    poses = segment_poses(segments)
    lengths = np.array([seg["length_m"] for seg in segments])
    kappas = np.array([_kappa(seg) for seg in segments])
    counts = np.maximum(1, np.ceil(lengths / ds_m).astype(np.int64))
    idx = np.repeat(np.arange(len(segments)), counts)
    first = np.concatenate(([0], np.cumsum(counts)[:-1]))
    u = (np.arange(counts.sum()) - first[idx]) / counts[idx] * lengths[idx]
    x0, y0, th0 = poses[idx, 0], poses[idx, 1], poses[idx, 2]
    k = kappas[idx]
    straight = k == 0.0
    ks = np.where(straight, 1.0, k)
    th1 = th0 + k * u
    x = np.where(straight, x0 + u * np.cos(th0), x0 + (np.sin(th1) - np.sin(th0)) / ks)
    y = np.where(straight, y0 + u * np.sin(th0), y0 + (np.cos(th0) - np.cos(th1)) / ks)
    s_start = np.concatenate(([0.0], np.cumsum(lengths)[:-1]))
    return np.column_stack([x, y]), s_start[idx] + u


def closure_error(segments: Sequence[dict]) -> tuple[float, float]:
    """Distance [m] and heading mismatch [rad, wrapped to (-π, π]] between lap end and start."""
    end = segment_poses(segments)[-1]
    dth = math.remainder(float(end[2]), TWO_PI)
    return math.hypot(float(end[0]), float(end[1])), dth


def clearance_violations(segments: Sequence[dict], clearance_m: float, ds_m: float = SAMPLE_DS_M,
                         limit: int | None = None) -> list[tuple[float, float, float]]:
    """Pairs of centre-line points (s_a [m], s_b [m], distance [m]) closer than ``clearance_m``
    although the track between them (either way round the lap) is longer than π/2 · clearance.

    An arc of radius >= clearance/2 never has such a pair within itself, so every pair found
    is the track passing close to (or crossing) another part of itself. ``limit`` caps how many
    pairs are returned (1 answers "is there any?" quickly).
    """
    from scipy.spatial import cKDTree

    xy, s = sample_centreline(segments, ds_m)
    lap = float(sum(seg["length_m"] for seg in segments))
    pairs = cKDTree(xy).query_pairs(clearance_m, output_type="ndarray")
    if not len(pairs):
        return []
    ds = np.abs(s[pairs[:, 0]] - s[pairs[:, 1]])
    ds = np.minimum(ds, lap - ds)
    bad = pairs[ds > 0.5 * math.pi * clearance_m][:limit]
    if not len(bad):
        return []
    dist = np.hypot(*(xy[bad[:, 0]] - xy[bad[:, 1]]).T)
    return [(float(s[a]), float(s[b]), float(d)) for (a, b), d in zip(bad, dist)]


# ---------------------------------------------------------------------------
# Dubins closing section
# ---------------------------------------------------------------------------

def _mod2pi(a: float) -> float:
    return a % TWO_PI


def _dubins_words(alpha: float, beta: float, d: float) -> list[tuple[str, float, float, float]]:
    """Normalised Dubins paths (word, t, p, q) from (0, 0, α) to (d, 0, β) with unit radius."""
    sa, ca, sb, cb = math.sin(alpha), math.cos(alpha), math.sin(beta), math.cos(beta)
    cab = math.cos(alpha - beta)
    out = []
    p2 = 2 + d * d - 2 * cab + 2 * d * (sa - sb)
    if p2 >= 0:
        tmp = math.atan2(cb - ca, d + sa - sb)
        out.append(("LSL", _mod2pi(-alpha + tmp), math.sqrt(p2), _mod2pi(beta - tmp)))
    p2 = 2 + d * d - 2 * cab + 2 * d * (sb - sa)
    if p2 >= 0:
        tmp = math.atan2(ca - cb, d - sa + sb)
        out.append(("RSR", _mod2pi(alpha - tmp), math.sqrt(p2), _mod2pi(-beta + tmp)))
    p2 = -2 + d * d + 2 * cab + 2 * d * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        tmp = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        out.append(("LSR", _mod2pi(-alpha + tmp), p, _mod2pi(-_mod2pi(beta) + tmp)))
    p2 = -2 + d * d + 2 * cab - 2 * d * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        tmp = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        out.append(("RSL", _mod2pi(alpha - tmp), p, _mod2pi(beta - tmp)))
    c = (6 - d * d + 2 * cab + 2 * d * (sa - sb)) / 8
    if abs(c) <= 1:
        p = _mod2pi(TWO_PI - math.acos(c))
        t = _mod2pi(alpha - math.atan2(ca - cb, d - sa + sb) + p / 2)
        out.append(("RLR", t, p, _mod2pi(alpha - beta - t + p)))
    c = (6 - d * d + 2 * cab + 2 * d * (sb - sa)) / 8
    if abs(c) <= 1:
        p = _mod2pi(TWO_PI - math.acos(c))
        t = _mod2pi(-alpha - math.atan2(ca - cb, d + sa - sb) + p / 2)
        out.append(("LRL", t, p, _mod2pi(_mod2pi(beta) - alpha - t + p)))
    return out


def dubins_paths(start: tuple[float, float, float], goal: tuple[float, float, float], radius_m: float,
                 ) -> list[list[dict]]:
    """Every Dubins path (as segment rows) from ``start`` to ``goal`` pose with turns of ``radius_m``,
    each checked by integrating it (a path that misses the goal by > 1 µm is dropped)."""
    dx, dy = goal[0] - start[0], goal[1] - start[1]
    d = math.hypot(dx, dy) / radius_m
    theta = math.atan2(dy, dx)
    alpha, beta = _mod2pi(start[2] - theta), _mod2pi(goal[2] - theta)
    paths = []
    for word, t, p, q in _dubins_words(alpha, beta, d):
        segs = []
        for letter, amount in zip(word, (t, p, q)):
            if amount * radius_m < 1e-6:
                continue
            if letter == "S":
                segs.append({"type": "straight", "length_m": amount * radius_m})
            else:
                segs.append({"type": "arc", "length_m": amount * radius_m, "radius_m": radius_m,
                             "turn": "left" if letter == "L" else "right"})
        x, y, th = start
        for seg in segs:
            x, y, th = _advance(x, y, th, seg["length_m"], _kappa(seg))
        if math.hypot(x - goal[0], y - goal[1]) < 1e-6 and abs(math.remainder(th - goal[2], TWO_PI)) < 1e-9:
            paths.append(segs)
    return paths


# ---------------------------------------------------------------------------
# Elements
# ---------------------------------------------------------------------------

def _arc(angle_rad: float, radius_m: float) -> dict:
    """An arc turning by signed ``angle_rad`` (+ left) at ``radius_m``."""
    return {"type": "arc", "length_m": abs(angle_rad) * radius_m, "radius_m": radius_m,
            "turn": "left" if angle_rad > 0 else "right"}


def _straight(length_m: float) -> dict:
    return {"type": "straight", "length_m": length_m}


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(lo + (hi - lo) * rng.random())


class _Builder:
    """Draws one candidate layout from the generator."""

    def __init__(self, rng: np.random.Generator, rules: CourseRules):
        self.rng = rng
        self.r = rules
        self.segments: list[dict] = []
        self.elements: list[Element] = []
        self.cones: list[tuple[float, float]] = []
        self.pose = (0.0, 0.0, 0.0)
        self.counts: dict[str, int] = {k: 0 for k in ELEMENT_PREFIX}
        self.length_m = 0.0
        # coarse centre-line samples x [m], y [m], s [m], for the clearance check while drawing
        self.pts = np.zeros((4096, 3))
        self.npts = 1

    def snapshot(self) -> tuple:
        return (len(self.segments), len(self.elements), len(self.cones), self.npts, self.pose,
                self.length_m, dict(self.counts))

    def restore(self, snap: tuple) -> None:
        nseg, nel, ncone, self.npts, self.pose, self.length_m, self.counts = snap
        del self.segments[nseg:], self.elements[nel:], self.cones[ncone:]

    def clear_of_earlier(self, first_new_point: int, clearance_m: float, closed: bool = False) -> bool:
        """True if the points from ``first_new_point`` on keep ``clearance_m`` from every earlier point
        more than π/2 · clearance back along the track (either way round once ``closed``)."""
        new = self.pts[first_new_point:self.npts]
        old = self.pts[:first_new_point]
        if not closed:  # only points far enough back along the track can violate
            old = old[: int(np.searchsorted(old[:, 2], new[-1, 2] - 0.5 * math.pi * clearance_m))]
        if not len(new) or not len(old):
            return True
        lo, hi = new[:, :2].min(axis=0) - clearance_m, new[:, :2].max(axis=0) + clearance_m
        old = old[(old[:, 0] > lo[0]) & (old[:, 0] < hi[0]) & (old[:, 1] > lo[1]) & (old[:, 1] < hi[1])]
        if not len(old):
            return True
        new_s, old_s = new[:, 2], old[:, 2]
        gap = new_s[:, None] - old_s[None, :]
        if closed:
            gap = np.minimum(gap, self.length_m - gap)
        far = gap > 0.5 * math.pi * clearance_m
        d2 = (new[:, None, 0] - old[None, :, 0]) ** 2 + (new[:, None, 1] - old[None, :, 1]) ** 2
        return not bool(np.any(far & (d2 < clearance_m * clearance_m)))

    # --- bookkeeping ---
    def add(self, kind: str, segs: list[dict], closing: bool = False) -> None:
        self.counts[kind] += 1
        prefix = ELEMENT_PREFIX[kind]
        label = f"{prefix}{self.counts[kind]}"
        first = len(self.segments)
        if kind in ("straight", "constant_turn", "hairpin") and len(segs) == 1:
            segs[0]["name"] = label
        else:
            for j, seg in enumerate(segs, start=1):
                seg["name"] = f"{label}.{j}"
        for seg in segs:
            length, k = seg["length_m"], _kappa(seg)
            n = max(1, math.ceil(length / COARSE_DS_M))
            new = [(*_advance(*self.pose, length * j / n, k)[:2], self.length_m + length * j / n)
                   for j in range(1, n + 1)]
            if self.npts + n > len(self.pts):
                self.pts = np.vstack([self.pts, np.zeros((len(self.pts) + n, 3))])
            self.pts[self.npts:self.npts + n] = new
            self.npts += n
            self.pose = _advance(*self.pose, length, k)
            self.length_m += length
        self.segments.extend(segs)
        self.elements.append(Element(kind, label, first, len(segs), closing))

    def last_is_straight(self) -> bool:
        return bool(self.segments) and self.segments[-1]["type"] == "straight"

    # --- rule elements ---
    def turn_radius(self) -> float:
        lo, hi = self.r.constant_turn_diameter_m
        return round(0.5 * _u(self.rng, lo, hi), 3)

    def hairpin_radius(self) -> float:
        od_min = max(self.r.hairpin_min_outside_diameter_m, 2 * self.r.min_radius_m + self.r.track_width_m)
        od = _u(self.rng, od_min, od_min + 6.0)
        return round(0.5 * (od - self.r.track_width_m), 3)

    def straight(self, lo: float, hi: float) -> dict:
        return _straight(round(_u(self.rng, lo, hi), 3))

    def constant_turn(self, angle: float) -> None:
        self.add("constant_turn", [_arc(angle, self.turn_radius())])

    def hairpin_switchback(self, side: float) -> None:
        """Hairpin, straight back, hairpin the other way: the course goes on, shifted to ``side``."""
        a1 = side * _u(self.rng, 170.0, 190.0) * DEG
        self.add("hairpin", [_arc(a1, self.hairpin_radius())])
        self.add("straight", [self.straight(15.0, self.r.straight_max_between_hairpins_m)])
        self.add("hairpin", [_arc(-a1, self.hairpin_radius())])

    def slalom(self) -> None:
        """Cones in a line at equal spacing; the centre line weaves past them with alternating arcs."""
        n = int(self.rng.integers(4, 8))
        spacing = round(_u(self.rng, *self.r.slalom_spacing_m), 3)
        offset = round(_u(self.rng, 1.2, 1.8), 3)  # centre line to cone at each cone [m]
        phi = 2.0 * math.atan(2.0 * offset / spacing)
        radius = spacing / (2.0 * math.sin(phi))
        side = 1.0 if self.rng.random() < 0.5 else -1.0
        segs = [_arc(side * phi, radius)]
        for j in range(n - 1):
            segs.append(_arc((-1) ** (j + 1) * side * 2.0 * phi, radius))
        segs.append(_arc((-1) ** n * side * phi, radius))
        # cones on the line through the inflection points, abreast of each extreme of the weave
        x, y, th = self.pose
        x, y, th = _advance(x, y, th, segs[0]["length_m"], _kappa(segs[0]))
        ax, ay = math.cos(th - side * phi), math.sin(th - side * phi)  # slalom axis direction
        for j in range(n - 1):
            cx, cy = x + (j + 0.5) * spacing * ax, y + (j + 0.5) * spacing * ay
            self.cones.append((cx, cy))
        self.add("slalom", segs)

    def chicane(self) -> None:
        theta = _u(self.rng, 25.0, 50.0) * DEG
        radius = round(max(_u(self.rng, 8.0, 15.0), self.r.min_radius_m), 3)
        side = 1.0 if self.rng.random() < 0.5 else -1.0
        gap = round(_u(self.rng, 2.0, 6.0), 3)
        self.add("chicane", [_arc(side * theta, radius), _straight(gap), _arc(-2 * side * theta, radius),
                             _straight(gap), _arc(side * theta, radius)])

    def decreasing_radius(self, angle: float) -> None:
        n = int(self.rng.integers(2, 4))
        r = 0.5 * self.r.constant_turn_diameter_m[1] * _u(self.rng, 0.8, 1.0)
        shares = np.array([self.rng.random() + 0.5 for _ in range(n)])
        shares = shares / shares.sum()
        segs = []
        for j in range(n):
            segs.append(_arc(angle * float(shares[j]), round(max(r, self.r.min_radius_m + 1.0), 3)))
            r *= _u(self.rng, 0.55, 0.8)
        self.add("decreasing_radius", segs)


WEIGHTS = {  # relative frequency of the next element
    "straight": 3.0, "constant_turn": 3.0, "hairpin": 1.0, "slalom": 0.8, "chicane": 0.8,
    "decreasing_radius": 1.2,
}


def _draw(rng: np.random.Generator, rules: CourseRules) -> _Builder:
    """One candidate: start straight, elements steered round a guide circle, Dubins closure."""
    b = _Builder(rng, rules)
    direction = 1.0 if rng.random() < 0.5 else -1.0  # + anticlockwise lap
    lo, hi = rules.lap_length_m
    target = _u(rng, lo + 0.15 * (hi - lo), hi - 0.25 * (hi - lo))
    guide_r = target / (TWO_PI * 2.0)
    cx, cy = 0.0, direction * guide_r
    b.add("straight", [b.straight(20.0, rules.straight_max_m)])
    kinds = list(WEIGHTS)
    w = np.array([WEIGHTS[k] for k in kinds])
    cum = np.cumsum(w / w.sum())
    start_angle = math.atan2(0.0 - cy, 0.0 - cx)
    progress = 0.0
    prev_angle = start_angle
    close_within_m = _u(rng, 0.6, 1.0) * rules.straight_max_m + 20.0
    guard = 0
    while guard < 60:
        guard += 1
        x, y, th = b.pose
        ang = math.atan2(y - cy, x - cx)
        progress += direction * math.remainder(ang - prev_angle, TWO_PI)
        prev_angle = ang
        if progress >= 0.97 * TWO_PI:
            break
        ahead = math.cos(math.atan2(-y, -x) - th) > 0.0  # the start line lies ahead
        if progress >= 0.7 * TWO_PI and math.hypot(x, y) < close_within_m and ahead:
            break
        # desired heading: tangent of the guide circle, steered back towards its radius
        rad = math.hypot(x - cx, y - cy)
        # ahead of the length budget: steer to a smaller circle (and a larger one when behind)
        done_m = b.length_m
        budget = (target * max(progress, 0.3) / TWO_PI) / max(done_m, 1.0)
        aim_r = guide_r * max(0.6, min(1.3, budget))
        radial_err = (rad - aim_r) / aim_r
        desired = ang + direction * (0.5 * math.pi + max(-0.6, min(0.6, 1.5 * radial_err)))
        err = math.remainder(desired - th, TWO_PI)
        for _try in range(ELEMENT_TRIES):
            snap = b.snapshot()
            pick = kinds[int(np.searchsorted(cum, rng.random(), side="right"))]
            if pick == "straight" and (b.last_is_straight() or abs(err) > 45 * DEG):
                pick = "constant_turn"
            if pick == "straight":
                b.add("straight", [b.straight(10.0, rules.straight_max_m)])
            elif pick in ("constant_turn", "decreasing_radius"):
                toward = rng.random() < 0.5 + min(abs(err) / (60 * DEG), 1.0) * 0.45
                sign = (1.0 if err >= 0 else -1.0) * (1.0 if toward else -1.0)
                if toward:
                    amount = max(30 * DEG, min(150 * DEG, abs(err) + _u(rng, -20, 40) * DEG))
                else:
                    amount = _u(rng, 25, 60) * DEG
                if pick == "constant_turn":
                    b.constant_turn(sign * amount)
                else:
                    b.decreasing_radius(sign * max(60 * DEG, amount))
            elif pick == "hairpin":
                b.hairpin_switchback(direction if rng.random() < 0.5 else -direction)
            elif pick == "slalom":
                b.slalom()
            else:
                b.chicane()
            if b.clear_of_earlier(snap[3], rules.clearance_m):
                break
            b.restore(snap)
        else:
            raise _Rejected("no element fits without running into the track")
    # closing section: Dubins path at a constant-turn radius back to the start pose
    radii = sorted(b.turn_radius() for _ in range(4))
    candidates = []
    for radius in radii:
        for path in dubins_paths(b.pose, (0.0, 0.0, 0.0), radius):
            if _closing_ok(path, b, rules):
                candidates.append((sum(seg["length_m"] for seg in path), len(candidates), path))
    for _, _, path in sorted(candidates, key=lambda c: (c[0], c[1])):
        snap = b.snapshot()
        for seg in path:
            b.add("straight" if seg["type"] == "straight" else "constant_turn", [dict(seg)], closing=True)
        if b.clear_of_earlier(snap[3], rules.clearance_m, closed=True):
            return b
        b.restore(snap)
    raise _Rejected("no closing section fits the rules")


def _closing_ok(path: list[dict], b: _Builder, rules: CourseRules) -> bool:
    if not path or path[-1]["type"] == "straight" or (b.last_is_straight() and path[0]["type"] == "straight"):
        return False  # the start straight follows; no two straights meet
    for seg in path:
        if seg["type"] == "straight" and seg["length_m"] > rules.straight_max_m:
            return False
        if seg["type"] == "arc" and seg["length_m"] / seg["radius_m"] > CLOSING_MAX_ARC_RAD:
            return False
    return True


class _Rejected(Exception):
    pass


def rule_violations(segments: Sequence[dict], rules: CourseRules) -> list[str]:
    """Every course rule a segment list breaks, one line each (empty: it follows them all).

    Element kinds are read from the section-name prefixes (S, T, H, SL, CH, DR).
    """
    out = []
    n = len(segments)
    lap = sum(seg["length_m"] for seg in segments)
    lo, hi = rules.lap_length_m
    if not lo <= lap <= hi:
        out.append(f"lap length {lap:.1f} m outside {lo:g}-{hi:g} m")
    dist, dth = closure_error(segments)
    if dist > 1e-6 or abs(dth) > 1e-9:
        out.append(f"lap does not close: {dist:.3g} m, {dth:.3g} rad")
    d_lo, d_hi = rules.constant_turn_diameter_m
    for i, seg in enumerate(segments):
        name = seg.get("name", f"#{i + 1}")
        kind = element_kind(name)
        if seg["type"] == "straight":
            if segments[(i + 1) % n]["type"] == "straight" or segments[i - 1]["type"] == "straight":
                out.append(f"{name}: two straights meet")
            both_hairpins = (element_kind(segments[i - 1].get("name", "")) == "hairpin"
                             and element_kind(segments[(i + 1) % n].get("name", "")) == "hairpin")
            limit = rules.straight_max_between_hairpins_m if both_hairpins else rules.straight_max_m
            if seg["length_m"] > limit + 1e-9:
                out.append(f"{name}: straight {seg['length_m']:.2f} m longer than {limit:g} m")
            continue
        r = seg["radius_m"]
        if (2 * r + rules.track_width_m < rules.hairpin_min_outside_diameter_m - 1e-9
                or r < rules.min_radius_m - 1e-9):
            out.append(f"{name}: radius {r:.2f} m below the hairpin minimum")
        if kind == "constant_turn" and not d_lo - 1e-9 <= 2 * r <= d_hi + 1e-9:
            out.append(f"{name}: constant-turn diameter {2 * r:.2f} m outside {d_lo:g}-{d_hi:g} m")
    return out


def element_kind(section_name: str) -> str | None:
    """Element kind from a generated section name (``SL2.3`` → "slalom", ``T4`` → "constant_turn")."""
    head = section_name.split(".")[0].rstrip("0123456789")
    return PREFIX_ELEMENT.get(head)


def _check_seed(seed: int, kind: str) -> tuple[int, CourseRules]:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"track seed must be a non-negative integer, got {seed!r}")
    if not isinstance(kind, str) or kind not in KINDS:
        raise InputError(f"track kind must be one of {', '.join(KINDS)}, got '{kind}'")
    return int(seed), RULES.get(kind)


def generate_layout(seed: int, kind: Kind = "autocross") -> GeneratedLayout:
    """The layout for ``seed`` (and ``kind``), with its elements and rules (see module docstring;
    the circuit kind: :mod:`fs_lap_env.models.track_circuit`)."""
    seed, rules = _check_seed(seed, kind)
    if kind == CIRCUIT_KIND:
        return _circuit_layout(seed)
    rng = np.random.default_rng([seed, KINDS.index(kind)])
    for attempt in range(1, MAX_ATTEMPTS + 1):
        try:
            b = _draw(rng, rules)
        except _Rejected:
            continue
        if rule_violations(b.segments, rules) or clearance_violations(b.segments, rules.clearance_m, limit=1):
            continue
        name = f"gen_{kind}_{seed}"
        track = track_from_segments(
            name, b.segments, closed=True, default_start="flying",
            source=f"fs_lap_env.models.track_gen.generate_track(seed={seed}, kind='{kind}')",
            description=(f"generated FS {kind} layout, seed {seed}" if kind in FS_KINDS
                         else f"generated {kind} layout (not FS rules), seed {seed}"),
        )
        return GeneratedLayout(track, tuple(b.segments), tuple(b.elements), rules, seed, kind, attempt,
                               np.asarray(b.cones).reshape(-1, 2))
    raise RuntimeError(f"no rule-abiding {kind} layout for seed {seed} in {MAX_ATTEMPTS} draws")


def _circuit_layout(seed: int) -> GeneratedLayout:
    """The circuit kind's layout: its Track comes from a centre line, as a user's CSV does."""
    drawn, attempts = draw_circuit(seed, KINDS.index(CIRCUIT_KIND))
    elements = tuple(Element(kind, label, first, n) for kind, label, first, n in drawn.elements)
    return GeneratedLayout(drawn.track, drawn.primitives, elements, CIRCUIT_RULES, seed, CIRCUIT_KIND,
                           attempts, centreline_m=drawn.xy_m)


def generate_track(seed: int, kind: Kind = "autocross") -> Track:
    """A closed :class:`Track` from ``seed`` (FS rules for the FS kinds; ``"open"``: see ``RULES``;
    ``"circuit"``: a centre-line track, see ``track_circuit``): the same track on every machine."""
    return generate_layout(seed, kind).track


def generate_tracks(seeds: Iterable[int], kind: Kind = "autocross") -> list[Track]:
    """Tracks for many seeds (e.g. a training pool ``range(0, 1000)``), in the order given."""
    return [generate_layout(int(s), kind).track for s in seeds]


# ---------------------------------------------------------------------------
# Export
# ---------------------------------------------------------------------------

EXPORT_SUFFIXES = (".yaml", ".yml", ".toml", ".csv")


def _segment_rows(layout: GeneratedLayout | Track) -> tuple[Track, list[dict]]:
    if isinstance(layout, GeneratedLayout):
        return layout.track, [dict(seg) for seg in layout.segments]
    track = layout
    rows = []
    for sec in track.sections:
        row = {"name": sec.name, "type": sec.kind, "length_m": float(sec.length_m)}
        if sec.kind == "arc":
            row.update(radius_m=float(sec.radius_m), turn=sec.turn)
        rows.append(row)
    return track, rows


def write_track(layout: GeneratedLayout | Track, path: str | Path, ds_m: float = 1.0,
                width_m: float | None = None) -> Path:
    """Write a segment file (.yaml/.yml/.toml) or a centre-line CSV (.csv) that ``load_track`` reads.

    ``width_m``: the track width [m] written for a Track (a generated layout has its own; default 4 m).

    The CSV has ``x_m, y_m, w_tr_right_m, w_tr_left_m, kappa_radpm`` every ~``ds_m`` metres (half
    the track width each side; the points exactly on the arcs, 1 µm rounding; the curvature of the
    step to the next point), so it loads with the segments' curvature and lap length, not through
    the smoothing spline a bare ``x_m, y_m`` line needs; segment files keep the exact segments
    (floats written in full precision).
    """
    path = Path(path)
    if path.suffix not in EXPORT_SUFFIXES:
        raise InputError(f"{path}: unknown track file extension '{path.suffix}' "
                         f"(use {', '.join(EXPORT_SUFFIXES)})")
    if isinstance(layout, GeneratedLayout) and layout.centreline_m is not None:
        return _write_centreline_track(layout.track, layout.centreline_m, layout.track_width_m, path,
                                       f"generated {layout.kind} layout")
    if isinstance(layout, Track) and layout.xy_m is not None:  # a centre-line Track (e.g. a circuit)
        # its piece boundaries with each piece's curvature: the file loads to the same pieces (the
        # loader's curvature path), not to a new smoothing spline through the boundaries
        points = layout.xy_m[:-1] if layout.closed else layout.xy_m
        kappa = np.asarray(layout.piece_kappa, dtype=float)
        if len(kappa) < len(points):  # an open line: no piece after its last point
            kappa = np.concatenate([kappa, [0.0]])
        return _write_centreline_track(layout, points, 4.0 if width_m is None else width_m, path,
                                       "centre-line track", kappa_radpm=kappa)
    track, rows = _segment_rows(layout)
    own = isinstance(layout, GeneratedLayout)
    width = layout.track_width_m if own else 4.0 if width_m is None else width_m
    path.parent.mkdir(parents=True, exist_ok=True)
    header = {"name": track.name, "description": track.description, "source": track.source,
              "closed": track.closed, "start": track.default_start}
    segs = [{k: row[k] for k in ("name", "type", "length_m", "radius_m", "turn") if k in row} for row in rows]
    if path.suffix in (".yaml", ".yml"):
        import yaml

        text = f"# generated layout; track width {width:g} m\n"
        text += yaml.safe_dump(header, sort_keys=False)
        text += "segments:\n" + "".join(
            "  - {" + ", ".join(f"{k}: {_yaml_scalar(v)}" for k, v in seg.items()) + "}\n" for seg in segs)
        path.write_text(text)
    elif path.suffix == ".toml":
        lines = [f"# generated layout; track width {width:g} m"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in header.items()]
        for seg in segs:
            lines.append("\n[[segments]]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in seg.items()]
        path.write_text("\n".join(lines) + "\n")
    else:
        xy, s = sample_centreline(rows, ds_m)
        # The curvature of each step to the next point: every point lies on its segment and the
        # steps never straddle a segment boundary, so the loader rebuilds the segments exactly.
        seg_start = np.concatenate(([0.0], np.cumsum([row["length_m"] for row in rows])[:-1]))
        seg_of_point = np.searchsorted(seg_start, s, side="right") - 1
        kappa = np.array([_kappa(row) for row in rows])[seg_of_point]
        half = 0.5 * width
        with path.open("w") as fh:
            fh.write("x_m,y_m,w_tr_right_m,w_tr_left_m,kappa_radpm\n")
            for (x, y), k in zip(xy, kappa):
                fh.write(f"{x:.6f},{y:.6f},{half:g},{half:g},{float(k)!r}\n")
    return path


def _write_centreline_track(track: Track, points_m: np.ndarray, width_m: float, path: Path,
                            what: str, kappa_radpm: np.ndarray | None = None) -> Path:
    """A centre-line track (the circuit kind, or any Track from a centre line): .csv gets ``points_m``
    (a circuit layout: the very points its Track was built from, in full precision, so loading the file
    gives the same Track; with ``kappa_radpm``, the curvature of each step to the next point as the
    ``kappa_radpm`` column, so it loads to those pieces), a segment file the Track's constant-curvature
    pieces as straights and arcs (the same pieces, so the same QSS lap)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    half = 0.5 * width_m
    if path.suffix == ".csv":
        with path.open("w") as fh:
            if kappa_radpm is None:
                fh.write("x_m,y_m,w_tr_right_m,w_tr_left_m\n")
                for x, y in points_m:
                    fh.write(f"{float(x)!r},{float(y)!r},{half:g},{half:g}\n")
            else:
                fh.write("x_m,y_m,w_tr_right_m,w_tr_left_m,kappa_radpm\n")
                for (x, y), k in zip(points_m, kappa_radpm):
                    fh.write(f"{float(x)!r},{float(y)!r},{half:g},{half:g},{float(k)!r}\n")
        return path
    lengths = np.diff(track.piece_s_m)
    segs = []
    for i, (length, kappa) in enumerate(zip(lengths, track.piece_kappa), start=1):
        seg = {"name": f"P{i}", "type": "straight", "length_m": float(length)}
        if abs(kappa) * MAX_RADIUS_M > 1.0:
            seg.update(type="arc", radius_m=float(1.0 / abs(kappa)), turn="left" if kappa > 0 else "right")
        segs.append(seg)
    header = {"name": track.name, "description": track.description, "source": track.source,
              "closed": track.closed, "start": track.default_start}
    comment = (f"# {what}; track width {width_m:g} m; its centre line as {len(segs)} constant-curvature "
               "pieces")
    if path.suffix in (".yaml", ".yml"):
        import yaml

        text = comment + "\n" + yaml.safe_dump(header, sort_keys=False) + "segments:\n" + "".join(
            "  - {" + ", ".join(f"{k}: {_yaml_scalar(v)}" for k, v in seg.items()) + "}\n" for seg in segs)
        path.write_text(text)
    else:
        lines = [comment] + [f"{k} = {_toml_value(v)}" for k, v in header.items()]
        for seg in segs:
            lines.append("\n[[segments]]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in seg.items()]
        path.write_text("\n".join(lines) + "\n")
    return path


def _yaml_scalar(v) -> str:
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return '"' + str(v).replace("\\", "\\\\").replace('"', '\\"') + '"'
