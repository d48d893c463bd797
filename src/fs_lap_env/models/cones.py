"""Cone maps of the FS driverless simulators → a closed centre line and track widths.

Two formats are read (looked up in the simulators' own files and docs):

- **Cone YAML** (AMZ-Driverless/fssim ``tracks_yaml``; the same keys in other FS simulators and
  track editors): ``cones_left`` and ``cones_right`` are lists of ``[x, y]`` [m], each in driving
  order (left = blue, right = yellow); ``cones_orange`` / ``cones_orange_big`` (start area),
  ``starting_pose_front_wing`` (``[x, y, yaw]``) and ``tk_device`` may be present. The start
  line is put next to ``starting_pose_front_wing``, else the big orange cones, else the first
  left cone.
- **Cone CSV** (FS-Driverless/Formula-Student-Driverless-Simulator ``docs/custom-mapping.md``,
  and eufs_sim's track CSVs): rows ``tag,x,y[,direction,x_variance,y_variance,xy_covariance]``
  in no particular order, with an optional header row (``tag,x,y,…``); tags ``blue`` (left
  boundary), ``yellow`` (right boundary), ``orange`` / ``big_orange`` (``orange_big``) for the
  start area; ``car_start`` (eufs) marks where the car stands, ``unknown`` cones are ignored. A
  header may name the columns in another order (``x,y,color``: ``color`` is read as ``tag``).

How the centre line is built (``centreline_from_cones``):

1. Unordered sides are put in driving order by a nearest-neighbour chain per colour that may not
   turn back: it starts at the side's cone nearest the start area (orange cones, else
   ``car_start``, else the first cone listed) heading along the track (blue on the left), and
   steps to the nearest unvisited cone within ``MAX_CONE_GAP_M`` whose direction differs from
   the chain's by less than ``MAX_CHAIN_TURN_DEG``.
2. Each ordered side is an interpolating periodic cubic spline through its cones.
3. Every ``SAMPLE_DS_M`` along the left spline, the nearest point of the right spline gives a
   centre point (their midpoint) and the track width (their distance), half on each side.
4. The centre line is a track like any centre-line CSV (``track_from_centreline``), with pieces of
   ``PIECE_DS_M`` (FS corners are a few metres long) and ``SMOOTHING_M`` of smoothing for the
   hand-placed cones.

Only closed layouts (trackdrive / autocross loops) are built: a map whose sides do not close is
refused, as is a side with cones that the chain cannot reach, and an ordered map whose left (blue)
cones lie on the right of the driving direction.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fs_lap_env.errors import InputError

MAX_CONE_GAP_M = 12.0  # largest distance between consecutive cones of one side [m]
MAX_CHAIN_TURN_DEG = 90.0  # largest turn of the ordering chain from one cone to the next [°]
SAMPLE_DS_M = 0.5  # spacing of the centre points along the left boundary [m]
PIECE_DS_M = 1.0  # constant-curvature piece length of the resulting track [m]
SMOOTHING_M = 0.05  # RMS distance the centre line may stray from the midpoints [m]
MIN_CONES_PER_SIDE = 4
PLACE_TURN_RAD = 0.5  # place_cones: at most this much edge turning between two cones [rad]
LEFT_TAGS = ("blue",)
RIGHT_TAGS = ("yellow",)
START_TAGS = ("orange", "big_orange", "orange_big")
IGNORED_TAGS = ("car_start", "unknown")
YAML_KEYS = ("cones_left", "cones_right")


@dataclass(frozen=True)
class ConeMap:
    """Cones of one map [m]: each side (n, 2) in driving order once ``ordered``; start-area cones."""

    left: np.ndarray
    right: np.ndarray
    start_cones: np.ndarray
    ordered: bool
    start_xy: tuple[float, float] | None = None
    source: str = ""


@dataclass(frozen=True)
class ConeCentreline:
    """A centre line built from a cone map: (n, 2) points [m] in driving order and widths [m]."""

    xy_m: np.ndarray
    w_right_m: np.ndarray
    w_left_m: np.ndarray
    cones: ConeMap


def is_cone_csv(path: Path) -> bool:
    """True when the CSV's first data cell is a cone tag or its header names a tag column."""
    try:
        with path.open(newline="") as fh:
            for row in csv.reader(fh):
                cells = [c.strip().lower() for c in row]
                if not cells or not cells[0] or cells[0].startswith("#"):
                    continue
                if "tag" in cells or "color" in cells or "colour" in cells:
                    return True
                return cells[0] in LEFT_TAGS + RIGHT_TAGS + START_TAGS + IGNORED_TAGS
    except (OSError, UnicodeDecodeError):
        return False
    return False


def is_cone_mapping(data: object) -> bool:
    """True for a parsed YAML mapping with ``cones_left`` / ``cones_right``."""
    return isinstance(data, dict) and any(k in data for k in YAML_KEYS)


def read_cone_csv(path: Path) -> ConeMap:
    """Read a ``tag,x,y,…`` cone CSV (order of rows does not matter)."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read as text ({exc})") from None
    tag_col, x_col, y_col = 0, 1, 2
    cones: dict[str, list[tuple[float, float]]] = {"left": [], "right": [], "start": [], "car": []}
    seen_row = False
    for lineno, row in enumerate(csv.reader(text.splitlines()), start=1):
        cells = [c.strip() for c in row]
        if not cells or not any(cells) or cells[0].startswith("#"):
            continue
        low = [c.lower() for c in cells]
        if not seen_row and ("x" in low and "y" in low):
            tag_name = next((n for n in ("tag", "color", "colour") if n in low), None)
            if tag_name is None:
                raise InputError(f"{path}, row {lineno}: the header names no 'tag' column")
            tag_col, x_col, y_col = low.index(tag_name), low.index("x"), low.index("y")
            seen_row = True
            continue
        seen_row = True
        if len(cells) <= max(tag_col, x_col, y_col):
            raise InputError(f"{path}, row {lineno}: expected tag, x, y, got {len(cells)} values")
        tag = low[tag_col]
        xy = []
        for name, col in (("x", x_col), ("y", y_col)):
            try:
                value = float(cells[col])
            except ValueError:
                raise InputError(
                    f"{path}, row {lineno}: field '{name}': '{cells[col]}' is not a number") from None
            if not math.isfinite(value):
                raise InputError(f"{path}, row {lineno}: field '{name}': {cells[col]} is not finite")
            xy.append(value)
        if tag in LEFT_TAGS:
            cones["left"].append((xy[0], xy[1]))
        elif tag in RIGHT_TAGS:
            cones["right"].append((xy[0], xy[1]))
        elif tag in START_TAGS:
            cones["start"].append((xy[0], xy[1]))
        elif tag == "car_start":
            cones["car"].append((xy[0], xy[1]))
        elif tag not in IGNORED_TAGS:
            allowed = ", ".join(LEFT_TAGS + RIGHT_TAGS + START_TAGS + IGNORED_TAGS)
            raise InputError(f"{path}, row {lineno}: field 'tag': unknown cone tag '{cells[tag_col]}' "
                             f"(allowed: {allowed})")
    start = tuple(cones["car"][0]) if cones["car"] else None
    return ConeMap(_array(cones["left"]), _array(cones["right"]), _array(cones["start"]), ordered=False,
                   start_xy=start, source=f"cone map {path.name}")


def cone_map_from_mapping(data: dict, where: str) -> ConeMap:
    """A cone map from a parsed ``cones_left`` / ``cones_right`` YAML mapping (sides in order)."""
    sides = {}
    for key in ("cones_left", "cones_right", "cones_orange", "cones_orange_big"):
        raw = data.get(key, [])
        if raw is None:
            raw = []
        if not isinstance(raw, list):
            raise InputError(f"{where}: field '{key}': expected a list of [x, y] cones")
        pts = []
        for i, cone in enumerate(raw, start=1):
            if (not isinstance(cone, (list, tuple)) or len(cone) < 2
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in cone[:2])
                    or not all(math.isfinite(float(v)) for v in cone[:2])):
                raise InputError(f"{where}: field '{key}', cone {i}: expected [x, y] finite numbers [m], "
                                 f"got {cone!r}")
            pts.append((float(cone[0]), float(cone[1])))
        sides[key] = _array(pts)
    start = None
    pose_key = "starting_pose_front_wing" if "starting_pose_front_wing" in data else "starting_pose"
    pose = data.get(pose_key)
    if pose is not None:
        if (not isinstance(pose, (list, tuple)) or len(pose) < 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in pose[:2])
                or not all(math.isfinite(float(v)) for v in pose[:2])):
            raise InputError(f"{where}: field '{pose_key}': expected [x, y(, heading)] finite numbers [m], "
                             f"got {pose!r}")
        start = (float(pose[0]), float(pose[1]))
    return ConeMap(sides["cones_left"], sides["cones_right"],
                   np.vstack([sides["cones_orange"], sides["cones_orange_big"]]), ordered=True,
                   start_xy=start, source="cone map")


def _array(pts) -> np.ndarray:
    return np.asarray(pts, dtype=float).reshape(-1, 2)


def _start_reference(cones: ConeMap) -> np.ndarray | None:
    if cones.start_xy is not None:
        return np.asarray(cones.start_xy)
    if len(cones.start_cones):
        return cones.start_cones.mean(axis=0)
    return None


def order_side(pts: np.ndarray, first: int, heading: np.ndarray, where: str, side: str) -> np.ndarray:
    """Indices of ``pts`` in driving order: a nearest-neighbour chain from ``first`` that starts
    along ``heading`` and never turns more than MAX_CHAIN_TURN_DEG from one cone to the next."""
    n = len(pts)
    order = [first]
    visited = np.zeros(n, dtype=bool)
    visited[first] = True
    direction = heading / np.linalg.norm(heading)
    cos_max = math.cos(math.radians(MAX_CHAIN_TURN_DEG))
    while len(order) < n:
        here = pts[order[-1]]
        d = pts - here
        dist = np.hypot(d[:, 0], d[:, 1])
        with np.errstate(invalid="ignore", divide="ignore"):
            cos = (d @ direction) / dist
        ok = ~visited & (dist <= MAX_CONE_GAP_M) & (cos >= cos_max)
        if not ok.any():
            break
        # nearest, with a mild preference for going straight on
        score = np.where(ok, dist * (2.0 - cos), np.inf)
        nxt = int(np.argmin(score))
        visited[nxt] = True
        direction = d[nxt] / dist[nxt]
        order.append(nxt)
    if len(order) < n:
        left_out = pts[~visited][0]
        raise InputError(
            f"{where}: {n - len(order)} of the {n} {side} cones cannot be put in order (the first at "
            f"x = {left_out[0]:.6g} m, y = {left_out[1]:.6g} m): no cone of that side within "
            f"{MAX_CONE_GAP_M:g} m ahead of the chain; check the tags or the gaps"
        )
    return np.asarray(order)


def _ordered_sides(cones: ConeMap, where: str) -> tuple[np.ndarray, np.ndarray]:
    left, right = cones.left, cones.right
    for name, pts in (("left (blue)", left), ("right (yellow)", right)):
        if len(pts) < MIN_CONES_PER_SIDE:
            raise InputError(f"{where}: a cone map needs at least {MIN_CONES_PER_SIDE} {name} cones, "
                             f"got {len(pts)}")
    if cones.ordered:
        return left, right
    ref = _start_reference(cones)
    i_left = 0 if ref is None else int(np.argmin(np.hypot(*(left - ref).T)))
    i_right = int(np.argmin(np.hypot(*(right - left[i_left]).T)))
    across = left[i_left] - right[i_right]  # right → left points to the driver's left
    heading = np.array([across[1], -across[0]])
    if not np.any(heading):
        raise InputError(f"{where}: a blue and a yellow cone lie at the same point "
                         f"(x = {left[i_left][0]:.6g} m, y = {left[i_left][1]:.6g} m)")
    return (left[order_side(left, i_left, heading, where, "left (blue)")],
            right[order_side(right, i_right, heading, where, "right (yellow)")])


def _side_spline(pts: np.ndarray, where: str, side: str, ds_m: float) -> np.ndarray:
    """Dense points (every ~ds_m) of the closed interpolating cubic spline through a side's cones."""
    from scipy.interpolate import splev, splprep

    closed = np.vstack([pts, pts[:1]])
    step = np.hypot(*np.diff(closed, axis=0).T)
    if np.any(step == 0):
        i = int(np.argmax(step == 0))
        raise InputError(f"{where}: two {side} cones coincide (x = {pts[i][0]:.6g} m, y = {pts[i][1]:.6g} m)")
    gap = float(step[-1])
    if gap > MAX_CONE_GAP_M:
        raise InputError(
            f"{where}: the {side} cones do not close the loop: the last is {gap:.6g} m from the first "
            f"(at most {MAX_CONE_GAP_M:g} m); only closed layouts are built from cone maps"
        )
    u = np.concatenate(([0.0], np.cumsum(step)))
    tck, _ = splprep([closed[:, 0], closed[:, 1]], u=u, s=0.0, per=1, k=3)
    dense = np.linspace(0.0, u[-1], max(8, int(math.ceil(u[-1] / ds_m))) + 1)[:-1]
    x, y = splev(dense, tck)
    return np.column_stack([x, y])


def centreline_from_cones(cones: ConeMap, where: str) -> ConeCentreline:
    """Centre points (midpoints across the track, every SAMPLE_DS_M) and the widths, start first."""
    left, right = _ordered_sides(cones, where)
    lp = _side_spline(left, where, "left (blue)", SAMPLE_DS_M)
    rp = _side_spline(right, where, "right (yellow)", 0.2 * SAMPLE_DS_M)
    # nearest right-boundary point to each left-boundary point, in blocks to bound memory
    nearest = np.empty(len(lp), dtype=np.int64)
    for a in range(0, len(lp), 512):
        blk = lp[a:a + 512]
        d2 = (blk[:, None, 0] - rp[None, :, 0]) ** 2 + (blk[:, None, 1] - rp[None, :, 1]) ** 2
        nearest[a:a + 512] = np.argmin(d2, axis=1)
    # refine onto the two polyline steps either side of the nearest point (no quantisation)
    foot = rp[nearest].copy()
    best = np.hypot(*(lp - foot).T)
    for other in (np.roll(np.arange(len(rp)), 1)[nearest], (nearest + 1) % len(rp)):
        a, b = rp[nearest], rp[other]
        ab = b - a
        t = np.clip(np.einsum("ij,ij->i", lp - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
        cand = a + t[:, None] * ab
        dist = np.hypot(*(lp - cand).T)
        better = dist < best
        foot[better], best[better] = cand[better], dist[better]
    width = best
    mid = 0.5 * (lp + foot)
    # the left cones must lie to the left of the direction the left side runs in
    tangent = np.roll(mid, -1, axis=0) - np.roll(mid, 1, axis=0)
    on_left = tangent[:, 0] * (lp - mid)[:, 1] - tangent[:, 1] * (lp - mid)[:, 0] > 0
    if on_left.mean() < 0.5:
        raise InputError(f"{where}: the left (blue) cones lie on the right of the driving direction their "
                         "order gives (left and right swapped, or a side listed backwards?)")
    ref = _start_reference(cones)
    if ref is not None:
        k = int(np.argmin(np.hypot(*(mid - ref).T)))
        mid, width = np.roll(mid, -k, axis=0), np.roll(width, -k)
    # drop centre points that do not move on (several left points mapped onto one spot)
    # and thin out centre points closer than half a sample (also across the seam at the start)
    keep = np.ones(len(mid), dtype=bool)
    last = 0
    for i in range(1, len(mid)):
        if np.hypot(*(mid[i] - mid[last])) >= 0.5 * SAMPLE_DS_M and (
                np.hypot(*(mid[i] - mid[0])) >= 0.5 * SAMPLE_DS_M):
            last = i
        else:
            keep[i] = False
    mid, width = mid[keep], width[keep]
    return ConeCentreline(mid, 0.5 * width, 0.5 * width, cones)


def place_cones(xy_m: np.ndarray, half_width_m: float, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Left and right cones (each (m, 2) [m], in driving order) every ~``spacing_m`` along the
    edges ``half_width_m`` either side of a closed, densely sampled centre line ``xy_m`` (for
    building synthetic cone maps of a known layout)."""
    xy = np.asarray(xy_m, dtype=float)
    ring = np.vstack([xy[-1:], xy, xy[:1]])
    tangent = ring[2:] - ring[:-2]
    tangent /= np.hypot(tangent[:, 0], tangent[:, 1])[:, None]
    normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
    out = []
    for sign in (1.0, -1.0):
        edge = xy + sign * half_width_m * normal
        steps = np.diff(np.vstack([edge, edge[:1]]), axis=0)
        heading = np.unwrap(np.arctan2(steps[:, 1], steps[:, 0]))
        turn = np.abs(np.diff(np.concatenate([heading, heading[:1] + (heading[-1] - heading[0])])))
        # one cone per spacing_m of edge or per PLACE_TURN_RAD of its turning, whichever comes first
        cost = np.hypot(steps[:, 0], steps[:, 1]) / spacing_m + turn / PLACE_TURN_RAD
        q = np.concatenate(([0.0], np.cumsum(cost)))
        count = max(MIN_CONES_PER_SIDE, int(round(q[-1])))
        at = np.linspace(0.0, q[-1], count, endpoint=False)
        out.append(np.column_stack([np.interp(at, q[:-1], edge[:, 0]), np.interp(at, q[:-1], edge[:, 1])]))
    return out[0], out[1]


def write_centreline_csv(line: ConeCentreline, track, path: Path) -> Path:
    """Write ``track`` (built from ``line``) as a centre-line CSV that loads back to the same pieces:
    ``x_m, y_m, w_tr_right_m, w_tr_left_m, kappa_radpm``, one row per piece boundary, widths [m] of
    the nearest centre point of the cone map."""
    xy = track.geometry()[:-1]
    d2 = (xy[:, None, 0] - line.xy_m[None, :, 0]) ** 2 + (xy[:, None, 1] - line.xy_m[None, :, 1]) ** 2
    nearest = np.argmin(d2, axis=1)
    with Path(path).open("w") as fh:
        fh.write("x_m,y_m,w_tr_right_m,w_tr_left_m,kappa_radpm\n")
        for (x, y), i, k in zip(xy, nearest, track.piece_kappa):
            fh.write(f"{x:.6f},{y:.6f},{line.w_right_m[i]:.4f},{line.w_left_m[i]:.4f},{float(k)!r}\n")
    return Path(path)
