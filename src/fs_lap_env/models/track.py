"""Tracks: ordered constant-curvature pieces along the centre line, with named sections.

A track is stored as pieces of constant curvature: boundaries ``piece_s_m``
(K+1 distances from the start line, m) and signed curvatures ``piece_kappa``
(K values, 1/m, + left). Segment tracks (straights and arcs from a YAML/TOML
file) carry their analytic curvature exactly, one piece per segment; centre-line
tracks (CSV of x, y) are smoothed by a spline and resampled into short pieces.
``sections`` name the parts a person talks about: the paper's S1…C21, or the
straights and corners (T1, T2, …) found in a centre line.
"""

from __future__ import annotations

import csv
import math
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from fs_lap_env._resources import data_dir
from fs_lap_env.errors import InputError, format_pydantic_error
from fs_lap_env.models import cones
from fs_lap_env.models._yaml import safe_load as yaml_safe_load

StartMode = Literal["standing", "flying"]


@dataclass(frozen=True)
class Section:
    """A named part of the track: a straight or a corner.

    Attributes:
        name: label used in tables (S1, C4, T7, …).
        kind: "straight" or "arc".
        s_start_m, s_end_m: distances from the start line [m].
        radius_m: radius for an arc (smallest radius for a centre-line corner), inf for a straight.
        turn: "left", "right" or None (unknown).
    """

    name: str
    kind: Literal["straight", "arc"]
    s_start_m: float
    s_end_m: float
    radius_m: float = math.inf
    turn: Literal["left", "right"] | None = None

    @property
    def length_m(self) -> float:
        return self.s_end_m - self.s_start_m


@dataclass(frozen=True, eq=False)
class Track:
    """A race track as constant-curvature pieces plus named sections.

    Attributes:
        name: track id.
        piece_s_m: (K+1,) piece boundaries from 0 to the lap length [m].
        piece_kappa: (K,) signed curvature of each piece [1/m], + is a left turn;
            0 for a straight or where the turn direction is unknown and the arc is drawn left.
        piece_section: (K,) index into ``sections`` for each piece.
        sections: named straights and corners.
        closed: True for a circuit (a lap returns to the start line).
        default_start: "flying" or "standing".
        xy_m: optional (M, 2) centre-line points for a top-down view.
        source: where the data comes from.
    """

    name: str
    piece_s_m: np.ndarray
    piece_kappa: np.ndarray
    piece_section: np.ndarray
    sections: tuple[Section, ...]
    closed: bool = True
    default_start: StartMode = "flying"
    xy_m: np.ndarray | None = None
    source: str = ""
    description: str = ""
    directions_known: bool = True
    origin: str = field(default="", repr=False)

    @property
    def length_m(self) -> float:
        """Lap length along the centre line [m]."""
        return float(self.piece_s_m[-1])

    @property
    def min_radius_m(self) -> float:
        k = float(np.max(np.abs(self.piece_kappa))) if len(self.piece_kappa) else 0.0
        return math.inf if k == 0 else 1.0 / k

    def section_at(self, s_m: float) -> Section:
        """Section containing distance s (wrapped on a closed track)."""
        return self.sections[int(self.piece_section[self.piece_index(s_m)])]

    def piece_index(self, s_m: float) -> int:
        s = s_m % self.length_m if self.closed else min(max(s_m, 0.0), self.length_m)
        i = int(np.searchsorted(self.piece_s_m, s, side="right")) - 1
        return min(max(i, 0), len(self.piece_kappa) - 1)

    def grid(self, ds_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Solver grid: nodes s (every piece boundary exactly), interval κ, interval piece index.

        Each piece of length ℓ is split into ceil(ℓ/ds) equal intervals.
        """
        if not (ds_m > 0 and math.isfinite(ds_m)):
            raise InputError(f"resolution must be a positive number of metres, got {ds_m}")
        lengths = np.diff(self.piece_s_m)
        counts = np.maximum(1, np.ceil(lengths / ds_m - 1e-9).astype(np.int64))
        piece_of_interval = np.repeat(np.arange(len(lengths)), counts)
        first = np.concatenate(([0], np.cumsum(counts)[:-1]))
        frac = (np.arange(counts.sum()) - first[piece_of_interval]) / counts[piece_of_interval]
        starts = self.piece_s_m[piece_of_interval] + frac * lengths[piece_of_interval]
        s = np.append(starts, self.length_m)
        return s, self.piece_kappa[piece_of_interval], piece_of_interval

    def check_vehicle(self, min_turn_radius_m: float, vehicle_name: str = "the vehicle") -> None:
        """Refuse a track whose tightest radius is below the car's physical minimum."""
        k = np.abs(self.piece_kappa)
        if not len(k) or k.max() * min_turn_radius_m <= 1.0:
            return
        i = int(np.argmax(k))
        sec = self.sections[int(self.piece_section[i])]
        raise InputError(
            f"{self.origin or self.name}: section {sec.name} (s = {self.piece_s_m[i]:.1f} m): "
            f"radius {1.0 / k[i]:.3f} m is below {vehicle_name}'s minimum turning radius "
            f"{min_turn_radius_m} m"
        )

    def geometry(self, ds_m: float = 0.5) -> np.ndarray | None:
        """Centre-line points (M, 2) [m]: the given ones, or integrated from curvature.

        Returns None for a segment track whose turn directions are unknown.
        """
        if self.xy_m is not None:
            return self.xy_m
        if not self.directions_known:
            return None
        s, kappa, _ = self.grid(ds_m)
        dsi = np.diff(s)
        heading = np.concatenate(([0.0], np.cumsum(kappa * dsi)))
        mid = heading[:-1] + 0.5 * kappa * dsi
        x = np.concatenate(([0.0], np.cumsum(np.cos(mid) * dsi)))
        y = np.concatenate(([0.0], np.cumsum(np.sin(mid) * dsi)))
        return np.column_stack([x, y])


# ---------------------------------------------------------------------------
# Segment tracks
# ---------------------------------------------------------------------------

MAX_TRACK_LENGTH_M = 100_000.0  # longest segment and longest lap accepted [m] (100 km)
MAX_RADIUS_M = 1e6  # largest arc radius [m]; flatter is a straight
FiniteLength = Field(gt=0, le=MAX_TRACK_LENGTH_M, allow_inf_nan=False)


def _lower(value):
    """Names (type, turn) are read case-insensitively: 'LEFT', 'Arc'."""
    return value.lower() if isinstance(value, str) else value


class SegmentSpec(BaseModel):
    """One row of a segment track file.

    ``radius_m: 0`` on a straight is accepted and means a straight (the convention of many
    lap-time tools); ``type`` and ``turn`` are case-insensitive. Numbers must be numbers
    (no strings, no booleans).
    """

    model_config = ConfigDict(extra="forbid", strict=True)

    name: str | None = None
    type: Literal["straight", "arc"]
    length_m: float = FiniteLength
    radius_m: float | None = Field(None, ge=0, le=MAX_RADIUS_M, allow_inf_nan=False)
    turn: Literal["left", "right"] | None = None

    @field_validator("type", "turn", mode="before")
    @classmethod
    def _case_insensitive(cls, value):
        return _lower(value)

    @model_validator(mode="after")
    def _radius_matches_type(self) -> "SegmentSpec":
        if self.type == "arc" and self.radius_m is None:
            raise ValueError("an arc needs radius_m")
        if self.type == "arc" and self.radius_m == 0:
            raise ValueError("an arc needs radius_m > 0 (radius_m: 0 means a straight: write type: straight)")
        if self.type == "straight":
            if self.radius_m not in (None, 0.0) or self.turn is not None:
                raise ValueError("a straight takes no turn and no radius_m (or radius_m: 0)")
            self.radius_m = None
        return self


class TrackHeader(BaseModel):
    """Top-level keys of a segment track file (besides ``segments``).

    ``start`` defaults from ``closed``: a flying lap on a closed track, a standing start on an
    open run (as the centre-line loader does).
    """

    model_config = ConfigDict(extra="forbid", strict=True)

    name: str
    description: str = ""
    source: str = ""
    closed: bool = True
    start: StartMode | None = None
    segments: list = Field(min_length=1)

    @field_validator("start", mode="before")
    @classmethod
    def _start_case_insensitive(cls, value):
        return _lower(value)


def track_from_segments(
    name: str,
    segments: list[dict] | list[SegmentSpec],
    closed: bool = True,
    default_start: StartMode | None = None,
    source: str = "",
    description: str = "",
    origin: str = "",
) -> Track:
    """Build a track from straights and arcs (dicts as in the file format, or SegmentSpec).

    ``default_start`` None: a flying lap on a closed track, a standing start on an open run (as a
    track file's header); a flying start on an open run is refused (it has no lap to fly into).
    """
    specs: list[SegmentSpec] = []
    where = origin or name
    default_start = _default_start(where, closed, default_start)
    if not isinstance(segments, (list, tuple)) or not segments:
        raise InputError(f"{where}: field 'segments': expected a non-empty list of segments")
    for i, raw in enumerate(segments, start=1):
        if isinstance(raw, SegmentSpec):
            specs.append(raw)
            continue
        if not isinstance(raw, dict):
            raise InputError(f"{where}: segment {i}: expected a mapping, got {raw!r}")
        label = f"segment {i}" + (f" ({raw['name']})" if isinstance(raw.get("name"), str) else "")
        try:
            specs.append(SegmentSpec.model_validate(raw))
        except ValidationError as exc:
            raise InputError(format_pydantic_error(exc, where, label)) from None
    s = [0.0]
    kappa, sections = [], []
    counters = {"straight": 0, "arc": 0}
    directions_known = True
    seen: set[str] = set()
    for i, sp in enumerate(specs):
        counters[sp.type] += 1
        label = sp.name or ("S" if sp.type == "straight" else "C") + str(counters[sp.type])
        if label in seen:
            raise InputError(f"{where}: segment {i + 1}: field 'name': '{label}' is used twice")
        seen.add(label)
        start = s[-1]
        s.append(start + sp.length_m)
        if not (math.isfinite(s[-1]) and s[-1] > start):
            raise InputError(
                f"{where}: segment {i + 1} ({label}): field 'length_m': {sp.length_m} m "
                f"cannot follow {start} m of track (lap length not finite or not increasing)"
            )
        if s[-1] > MAX_TRACK_LENGTH_M:
            raise InputError(
                f"{where}: segment {i + 1} ({label}): field 'length_m': the lap reaches {s[-1]:.6g} m, "
                f"more than the {MAX_TRACK_LENGTH_M:.0f} m (100 km) a track may have"
            )
        if sp.type == "arc" and not math.isfinite(1.0 / sp.radius_m):
            raise InputError(f"{where}: segment {i + 1} ({label}): field 'radius_m': "
                             f"{sp.radius_m} is too small")
        if sp.type == "straight":
            kappa.append(0.0)
            sections.append(Section(label, "straight", start, s[-1]))
        else:
            if sp.turn is None:
                directions_known = False
            sign = -1.0 if sp.turn == "right" else 1.0
            kappa.append(sign / sp.radius_m)
            sections.append(Section(label, "arc", start, s[-1], sp.radius_m, sp.turn))
    return Track(
        name=name,
        piece_s_m=np.asarray(s),
        piece_kappa=np.asarray(kappa),
        piece_section=np.arange(len(specs)),
        sections=tuple(sections),
        closed=closed,
        default_start=default_start,
        source=source,
        description=description,
        directions_known=directions_known,
        origin=origin,
    )


def _default_start(where: str, closed: bool, default_start: StartMode | None) -> StartMode:
    """A track's start mode: the given one, else flying (closed) or standing (open); an open run
    with a flying start is a one-line ``InputError``."""
    if default_start is None:
        return "flying" if closed else "standing"
    if default_start not in ("flying", "standing"):
        raise InputError(f"{where}: default_start {default_start!r} is not allowed ('flying', 'standing' "
                         "or None)")
    if default_start == "flying" and not closed:
        raise InputError(f"{where}: default_start 'flying' needs a closed track (closed=False is an open "
                         "run: it starts standing)")
    return default_start


def _read_mapping(path: Path) -> dict:
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: cannot read as UTF-8 text (binary file?)") from None
    try:
        data = tomllib.loads(text) if path.suffix == ".toml" else yaml_safe_load(text)
    except (yaml.YAMLError, tomllib.TOMLDecodeError) as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        raise InputError(f"{path}: not valid {path.suffix[1:].upper()}{at}") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a mapping with 'name' and 'segments'")
    return data


def load_segment_file(path: Path) -> Track:
    """Load a YAML or TOML segment track (see ``tracks/fb2020_endurance.yaml``)."""
    data = _read_mapping(path)
    data.setdefault("name", path.stem)
    try:
        header = TrackHeader.model_validate(data)
    except ValidationError as exc:
        raise InputError(format_pydantic_error(exc, str(path))) from None
    if header.start == "flying" and not header.closed:
        raise InputError(f"{path}: field 'start': a flying start needs a closed track (closed: false given)")
    return track_from_segments(
        header.name,
        header.segments,
        closed=header.closed,
        default_start=header.start or ("flying" if header.closed else "standing"),
        source=header.source,
        description=header.description,
        origin=str(path),
    )


# ---------------------------------------------------------------------------
# Centre-line tracks
# ---------------------------------------------------------------------------

CSV_COLUMNS = ("x_m", "y_m", "w_tr_right_m", "w_tr_left_m")
CURVATURE_COLUMN = "kappa_radpm"  # optional: curvature of the path to the next point [1/m], + left
ALL_CSV_COLUMNS = (*CSV_COLUMNS, CURVATURE_COLUMN)
MIN_CENTRELINE_POINTS = 6  # the quintic smoothing spline needs more points than its degree
STRAIGHT_CURVATURE = 1.0 / 200.0  # |κ| below this counts as straight when naming sections [1/m]


def read_centreline_table(path: Path) -> dict[str, np.ndarray]:
    """Read a centre-line CSV into its columns (``CSV_COLUMNS``, plus ``kappa_radpm`` if given).

    Without a header the columns are ``x_m, y_m[, w_tr_right_m, w_tr_left_m]`` by position; a
    header (optionally '#'-prefixed, as race-track databases write it) names them, in any order:
    ``x_m`` and ``y_m`` are required, the two widths come together, and ``kappa_radpm`` (signed
    curvature [1/m], + left, of the path from this row's point to the next one: the name of the
    curvature column of TUMFTM's race-line files) makes the track load its curvature exactly
    instead of fitting a smoothing spline (see ``track_from_centreline``).
    """
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read as text ({exc})") from None
    rows: list[list[float]] = []
    columns: list[str] | None = None
    seen_header = False
    for lineno, line in enumerate(lines, start=1):
        text = line.strip()
        if not text:
            continue
        comment = text.startswith("#")
        cells = [c.strip() for c in next(csv.reader([text.lstrip("#")]))]
        if comment or not rows and not seen_header and not _is_number(cells[0]):
            header = [c for c in cells if c]
            # Only one header line; a '#' line is the header only if it names a known
            # column (e.g. "# x_m,y_m,w_tr_right_m,w_tr_left_m"), other comments are ignored.
            is_header = bool(header) and (not comment or any(c in ALL_CSV_COLUMNS for c in header))
            if is_header and not rows and not seen_header:
                seen_header = True
                named = _header_columns(path, lineno, header)
                # The header sets the columns when it names the curvature; otherwise, as always,
                # the first row's count picks x, y or x, y and the two widths.
                columns = named if CURVATURE_COLUMN in named else None
            continue
        if columns is None:
            if len(cells) not in (2, 4):
                raise InputError(
                    f"{path}, row {lineno}: expected 2 or 4 columns ({', '.join(CSV_COLUMNS)}), "
                    f"got {len(cells)}"
                )
            columns = list(CSV_COLUMNS[: len(cells)])
        if len(cells) != len(columns):
            raise InputError(f"{path}, row {lineno}: expected {len(columns)} values, got {len(cells)}")
        values = []
        for col, cell in zip(columns, cells):
            try:
                value = float(cell)
            except ValueError:
                raise InputError(f"{path}, row {lineno}: field '{col}': '{cell}' is not a number") from None
            if not math.isfinite(value):
                raise InputError(f"{path}, row {lineno}: field '{col}': {cell} is not finite")
            if col.startswith("w_") and value < 0:
                raise InputError(f"{path}, row {lineno}: field '{col}': width {value} is negative")
            values.append(value)
        rows.append(values)
    if len(rows) < MIN_CENTRELINE_POINTS:
        raise InputError(
            f"{path}: a centre line needs at least {MIN_CENTRELINE_POINTS} points, got {len(rows)}"
        )
    table = np.asarray(rows)
    out = {col: table[:, j] for j, col in enumerate(columns)}
    step = np.hypot(np.diff(out["x_m"]), np.diff(out["y_m"]))
    if np.any(step == 0):
        i = int(np.argmax(step == 0))
        raise InputError(f"{path}: points {i + 1} and {i + 2} coincide (zero-length step)")
    return out


def _header_columns(path: Path, lineno: int, header: list[str]) -> list[str]:
    unknown = [c for c in header if c not in ALL_CSV_COLUMNS]
    if unknown:
        raise InputError(
            f"{path}, row {lineno}: unknown column '{unknown[0]}' "
            f"(expected {', '.join(ALL_CSV_COLUMNS)})"
        )
    if CURVATURE_COLUMN not in header:
        return header
    twice = [c for c in header if header.count(c) > 1]
    if twice:
        raise InputError(f"{path}, row {lineno}: column '{twice[0]}' is named twice")
    missing = [c for c in CSV_COLUMNS[:2] if c not in header]
    if missing:
        raise InputError(f"{path}, row {lineno}: the header lacks column '{missing[0]}'")
    if ("w_tr_right_m" in header) != ("w_tr_left_m" in header):
        raise InputError(f"{path}, row {lineno}: give both track widths (w_tr_right_m, w_tr_left_m) "
                         "or neither")
    return header


def read_centreline_csv(path: Path) -> np.ndarray:
    """Read ``x_m, y_m[, w_tr_right_m, w_tr_left_m]`` rows (header optional, '#' allowed) as an
    (n, 2) or (n, 4) array in that column order (``read_centreline_table`` also gives curvature)."""
    table = read_centreline_table(path)
    return np.column_stack([table[c] for c in CSV_COLUMNS if c in table])


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def track_from_centreline(
    name: str,
    xy_m: np.ndarray,
    closed: bool = True,
    ds_m: float = 5.0,
    smoothing_m: float = 0.05,
    default_start: StartMode | None = None,
    source: str = "",
    origin: str = "",
    kappa_radpm: np.ndarray | None = None,
) -> Track:
    """Track from centre-line points via a smoothing spline (or their given curvature).

    Args:
        xy_m: (n, 2) points [m] in driving order; a closed track's last point need not repeat the first.
        closed: circuit (periodic spline) or open run. A closed line is one whose ends meet in
            position and heading: see ``check_centreline_shape`` for what is refused.
        ds_m: length of the constant-curvature pieces after resampling [m].
        smoothing_m: RMS distance the spline may stray from the points [m].
        kappa_radpm: optional (n,) signed curvature [1/m] of the path from each point to the next
            (on a closed line the last row's is that of the closing step; on an open run it is
            unused). Given, there is no spline: each step is one piece of that curvature whose
            length is the arc through the two points, so a line sampled exactly from arcs and
            straights (``fs-lap tracks generate --out x.csv``) loads as exactly as its segment file.
    """
    where = origin or name
    xy = np.asarray(xy_m, dtype=float)
    if xy.ndim != 2 or xy.shape[1] < 2 or not np.all(np.isfinite(xy[:, :2])):
        raise InputError(f"{where}: centre line must be an (n, 2) array of finite x, y [m]")
    xy = xy[:, :2]
    kappa_given = None if kappa_radpm is None else np.asarray(kappa_radpm, dtype=float).ravel()
    if kappa_given is not None and (len(kappa_given) != len(xy) or not np.all(np.isfinite(kappa_given))):
        raise InputError(f"{where}: curvature must be one finite value [1/m] per centre-line point")
    if closed and len(xy) > 1 and np.hypot(*(xy[0] - xy[-1])) < 1e-9:
        xy = xy[:-1]
        if kappa_given is not None:
            kappa_given = kappa_given[:-1]
    if len(xy) < MIN_CENTRELINE_POINTS:
        raise InputError(
            f"{where}: a centre line needs at least {MIN_CENTRELINE_POINTS} distinct points, got {len(xy)}"
        )
    if closed:
        xy = np.vstack([xy, xy[:1]])
    chord = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))))
    if np.any(np.diff(chord) <= 0):
        i = int(np.argmax(np.diff(chord) <= 0))
        raise InputError(f"{where}: points {i + 1} and {i + 2} coincide (zero-length step)")
    net_turn_rad = check_centreline_shape(where, xy[:-1] if closed else xy, closed)
    if kappa_given is not None:
        return _track_from_given_curvature(name, xy, kappa_given, closed, default_start, source, origin)
    from scipy.interpolate import splev, splprep

    n = len(xy)
    try:
        tck, _ = splprep(
            [xy[:, 0], xy[:, 1]], u=chord, s=n * smoothing_m**2, per=1 if closed else 0, k=5
        )
    except (ValueError, TypeError) as exc:
        raise InputError(f"{where}: cannot fit a smoothing spline to the centre line ({exc})") from None
    # Arc length by dense quadrature of the spline speed, then resample uniformly in s.
    dense = np.linspace(chord[0], chord[-1], 20 * n + 1)
    dx, dy = splev(dense, tck, der=1)
    speed = np.hypot(dx, dy)
    s_dense = np.concatenate(([0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(dense))))
    length = float(s_dense[-1])
    if not length <= MAX_TRACK_LENGTH_M:
        raise InputError(
            f"{where}: the centre line is {length:.6g} m long, more than the "
            f"{MAX_TRACK_LENGTH_M:.0f} m (100 km) a track may have"
        )
    k = max(1, int(round(length / ds_m)))
    s_nodes = np.linspace(0.0, length, k + 1)
    u_mid = np.interp(0.5 * (s_nodes[1:] + s_nodes[:-1]), s_dense, dense)
    d1x, d1y = splev(u_mid, tck, der=1)
    d2x, d2y = splev(u_mid, tck, der=2)
    kappa = (d1x * d2y - d1y * d2x) / np.power(d1x**2 + d1y**2, 1.5)
    if closed:
        _check_spline_follows_points(where, dense, dx, dy, net_turn_rad)
    px, py = splev(np.interp(s_nodes, s_dense, dense), tck)
    sections, piece_section = _sections_from_curvature(s_nodes, kappa)
    return Track(
        name=name,
        piece_s_m=s_nodes,
        piece_kappa=np.asarray(kappa),
        piece_section=piece_section,
        sections=sections,
        closed=closed,
        default_start=default_start or ("flying" if closed else "standing"),
        xy_m=np.column_stack([px, py]),
        source=source,
        origin=origin,
    )


CURVATURE_HEADING_TOL_DEG = 2.0  # largest kink the given curvature may leave between two steps [°]


def _track_from_given_curvature(name: str, xy: np.ndarray, kappa: np.ndarray, closed: bool,
                                default_start: StartMode | None, source: str, origin: str) -> Track:
    """One constant-curvature piece per step between consecutive points (``xy`` already closed)."""
    where = origin or name
    steps = np.diff(xy, axis=0)
    chord = np.hypot(steps[:, 0], steps[:, 1])
    k = kappa[: len(chord)]
    half = 0.5 * np.abs(k) * chord
    if np.any(half > 1.0):
        i = int(np.argmax(half > 1.0))
        raise InputError(
            f"{where}: row {i + 1}: field '{CURVATURE_COLUMN}': {k[i]:.6g} 1/m is too tight for the "
            f"{chord[i]:.6g} m step to the next point (an arc of radius {1 / abs(k[i]):.6g} m cannot "
            "join them)"
        )
    safe = np.where(half > 1e-12, np.abs(k), 1.0)
    length = np.where(half > 1e-12, 2.0 * np.arcsin(np.minimum(half, 1.0)) / safe, chord)
    # The tangent at each point, seen from the step before it and the step after it, must agree.
    phi = np.arctan2(steps[:, 1], steps[:, 0])
    end_heading = phi + 0.5 * k * length
    start_heading = phi - 0.5 * k * length
    nxt = np.roll(start_heading, -1) if closed else start_heading[1:]
    kink = np.abs((nxt - (end_heading if closed else end_heading[:-1]) + np.pi) % (2 * np.pi) - np.pi)
    if len(kink) and kink.max() > math.radians(CURVATURE_HEADING_TOL_DEG):
        j = int(np.argmax(kink))
        raise InputError(
            f"{where}: row {(j + 1) % len(chord) + 1}: field '{CURVATURE_COLUMN}': the given curvature "
            f"leaves a {math.degrees(kink[j]):.2f}° kink in the heading at this point (at most "
            f"{CURVATURE_HEADING_TOL_DEG:g}°): it does not match the points"
        )
    s_nodes = np.concatenate(([0.0], np.cumsum(length)))
    if not s_nodes[-1] <= MAX_TRACK_LENGTH_M:
        raise InputError(
            f"{where}: the centre line is {s_nodes[-1]:.6g} m long, more than the "
            f"{MAX_TRACK_LENGTH_M:.0f} m (100 km) a track may have"
        )
    sections, piece_section = _sections_from_curvature(s_nodes, k)
    return Track(
        name=name,
        piece_s_m=s_nodes,
        piece_kappa=np.asarray(k, dtype=float),
        piece_section=piece_section,
        sections=sections,
        closed=closed,
        default_start=default_start or ("flying" if closed else "standing"),
        xy_m=xy.copy(),
        source=source,
        origin=origin,
    )


MAX_POINT_TURN_DEG = 150.0  # largest heading change between consecutive centre-line steps [°]
MAX_CLOSING_GAP_STEPS = 4.0  # a closed line's last-to-first step, in median steps, at most
NET_TURN_TOL_DEG = 1.0  # the net turning must be within this of 0° or ±360° [°]


def check_centreline_shape(where: str, xy: np.ndarray, closed: bool) -> float:
    """Refuse a centre line that is not a track; return its net turning [rad].

    Refused, each with one line naming the point or the numbers:

    - a reversal: the line turns more than MAX_POINT_TURN_DEG between two consecutive steps
      (e.g. a collinear out-and-back, or a closing step that doubles back);
    - a closed line whose ends do not meet: the step from the last point back to the first is
      longer than MAX_CLOSING_GAP_STEPS median steps and than every other step (an open run
      is named ``*_open.csv``);
    - a closed line whose net turning is neither ±360° (a loop driven once round, as every
      circuit without a crossing is) nor 0° (a figure of eight: it crosses itself once, on a
      bridge, and turns as far left as right). Any other value (±720°, …) means the points go
      round more than once, i.e. the line overlaps itself by mistake.
    """
    steps = np.diff(np.vstack([xy, xy[:1]]) if closed else xy, axis=0)
    heading = np.arctan2(steps[:, 1], steps[:, 0])
    turn = np.diff(np.concatenate([heading, heading[:1]]) if closed else heading)
    turn = (turn + np.pi) % (2.0 * np.pi) - np.pi
    turn[np.isclose(np.abs(turn), np.pi, rtol=0, atol=1e-12)] = np.pi  # an exact reversal
    big = np.flatnonzero(np.abs(turn) > math.radians(MAX_POINT_TURN_DEG))
    if len(big):
        j = (int(big[0]) + 1) % len(xy)
        raise InputError(
            f"{where}: point {j + 1} (x = {xy[j, 0]:.6g} m, y = {xy[j, 1]:.6g} m): the centre line "
            f"turns {math.degrees(abs(turn[big[0]])):.1f}° between consecutive steps (a reversal; "
            f"at most {MAX_POINT_TURN_DEG:.0f}° allowed)"
        )
    if not closed:
        return float(turn.sum())
    lengths = np.hypot(steps[:, 0], steps[:, 1])
    gap, others = float(lengths[-1]), lengths[:-1]
    median = float(np.median(others))
    if gap > MAX_CLOSING_GAP_STEPS * median and gap > float(others.max()):
        raise InputError(
            f"{where}: the ends of the closed centre line are {gap:.6g} m apart, more than "
            f"{MAX_CLOSING_GAP_STEPS:g} × the median point spacing ({median:.6g} m): the line is open "
            "(name the file *_open.csv for an open run) or points are missing"
        )
    net = math.degrees(float(turn.sum()))
    if min(abs(net), abs(abs(net) - 360.0)) > NET_TURN_TOL_DEG:
        raise InputError(
            f"{where}: a closed centre line must turn through ±360° net (once round the loop) or 0° "
            f"(a figure of eight crossing itself once), this one turns {net:.1f}°: it goes round "
            "more than once (points repeated or overlapping by mistake?)"
        )
    return math.radians(net)


def _check_spline_follows_points(where: str, u: np.ndarray, dx: np.ndarray, dy: np.ndarray,
                                 net_turn_rad: float) -> None:
    """Refuse a closed spline that folds back: its net turning differs from the points' (a loop
    or a cusp the smoothing put in) or its tangent stops (speed ~0 along the parameter)."""
    speed = np.hypot(dx, dy)
    if float(speed.min()) < 1e-3 * float(np.median(speed)):
        i = int(np.argmin(speed))
        raise InputError(f"{where}: the smoothing spline folds back near {u[i]:.1f} m along the "
                         "points (a cusp): the points double back on themselves")
    heading = np.unwrap(np.arctan2(dy, dx))
    spline_net = float(heading[-1] - heading[0])
    if abs(spline_net - net_turn_rad) > math.pi:
        raise InputError(
            f"{where}: the smoothing spline turns {math.degrees(spline_net):.0f}° net where the points "
            f"turn {math.degrees(net_turn_rad):.0f}°: it folds back (a loop between points): the "
            "points double back on themselves or are too sparse for the corners"
        )


def _sections_from_curvature(s: np.ndarray, kappa: np.ndarray) -> tuple[tuple[Section, ...], np.ndarray]:
    """Group pieces into straights (S1, S2, …) and corners (T1, T2, …)."""
    is_corner = np.abs(kappa) >= STRAIGHT_CURVATURE
    sections: list[Section] = []
    piece_section = np.empty(len(kappa), dtype=np.int64)
    start = 0
    n_s = n_t = 0
    for i in range(1, len(kappa) + 1):
        if i < len(kappa) and is_corner[i] == is_corner[start]:
            continue
        if is_corner[start]:
            n_t += 1
            kk = kappa[start:i]
            j = int(np.argmax(np.abs(kk)))
            sections.append(
                Section(f"T{n_t}", "arc", float(s[start]), float(s[i]), float(1.0 / abs(kk[j])),
                        "left" if kk[j] > 0 else "right")
            )
        else:
            n_s += 1
            sections.append(Section(f"S{n_s}", "straight", float(s[start]), float(s[i])))
        piece_section[start:i] = len(sections) - 1
        start = i
    return tuple(sections), piece_section


def load_centreline_file(path: Path, ds_m: float = 5.0, smoothing_m: float = 0.05) -> Track:
    """Load a centre-line CSV; a file whose name ends in ``_open.csv`` is an open run. A file
    with a ``kappa_radpm`` column loads that curvature exactly (no spline)."""
    table = read_centreline_table(path)
    closed = not path.stem.endswith("_open")
    return track_from_centreline(
        path.stem, np.column_stack([table["x_m"], table["y_m"]]), closed=closed, ds_m=ds_m,
        smoothing_m=smoothing_m, source=f"centre line {path.name}", origin=str(path),
        kappa_radpm=table.get(CURVATURE_COLUMN),
    )


# ---------------------------------------------------------------------------
# Registry of shipped tracks
# ---------------------------------------------------------------------------

TRACK_SUFFIXES = (".yaml", ".yml", ".toml", ".csv")


def track_names() -> list[str]:
    """Names of the shipped tracks."""
    return sorted(p.stem for p in data_dir("tracks").iterdir() if p.suffix in TRACK_SUFFIXES)


def load_track(name_or_path: str | Path | Track) -> Track:
    """A shipped track by name, a file path (.yaml/.yml/.toml/.csv), or a Track passed through.

    A file is a segment track (YAML/TOML with ``segments``), a centre-line CSV (``x_m, y_m, …``)
    or a cone map (YAML with ``cones_left`` / ``cones_right``, or a ``tag,x,y,…`` CSV: see
    :mod:`fs_lap_env.models.cones`), told apart by content."""
    if isinstance(name_or_path, Track):
        return name_or_path
    text = str(name_or_path)
    path = Path(text)
    if path.suffix not in TRACK_SUFFIXES:
        matches = [data_dir("tracks") / f"{text}{suf}" for suf in TRACK_SUFFIXES]
        found = [m for m in matches if m.exists()]
        if not found:
            raise InputError(
                f"unknown track '{text}': shipped tracks are {', '.join(track_names())}, "
                "or give a .yaml, .toml or .csv file"
            )
        path = found[0]
    if not path.exists():
        raise InputError(f"{path}: track file not found")
    if path.is_dir():
        raise InputError(f"{path}: cannot read: is a folder, not a track file")
    return _load_track_file(str(path.resolve()), path.stat().st_mtime_ns, str(path))


@lru_cache(maxsize=32)
def _load_track_file(resolved: str, mtime_ns: int, shown: str) -> Track:
    """Parse a track file (cached by path and modification time)."""
    path = Path(shown)
    if path.suffix == ".csv":
        if cones.is_cone_csv(path):
            return load_cone_file(path)[1]
        return load_centreline_file(path)
    data = _read_mapping(path)
    if cones.is_cone_mapping(data):
        return load_cone_file(path, data)[1]
    return load_segment_file(path)


def load_cone_file(path: Path, data: dict | None = None) -> tuple[cones.ConeCentreline, Track]:
    """(centre line with widths, Track) from a cone CSV, or a cone YAML whose parsed mapping is ``data``
    (the cone logic is :mod:`fs_lap_env.models.cones`; the Track is built here, as any centre line)."""
    cone_map = cones.cone_map_from_mapping(data, str(path)) if data is not None else cones.read_cone_csv(path)
    cone_map = cones.ConeMap(cone_map.left, cone_map.right, cone_map.start_cones, cone_map.ordered,
                             cone_map.start_xy, f"cone map {path.name}")
    line = cones.centreline_from_cones(cone_map, str(path))
    track = track_from_centreline(path.stem, line.xy_m, closed=True, ds_m=cones.PIECE_DS_M,
                                  smoothing_m=cones.SMOOTHING_M, source=cone_map.source, origin=str(path))
    return line, track
