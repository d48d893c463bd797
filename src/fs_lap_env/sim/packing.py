"""Many tracks in one kernel call: prepared tracks (QSS solved once, cached) packed into shared arrays.

A ``TrackEntry`` is one track made ready for the kernels: the Track, its QSS solve for the
vehicle and start mode, and the per-track arrays the kernels read. ``prepare_track`` builds
one and keeps it in a process-wide LRU cache keyed by the track's content, the vehicle's packed
parameters, the start mode and the QSS resolution, so a pool track is solved once per process.

``PackedTracks`` concatenates the entries' arrays (see ``layout``'s note on the packed layout):
entry k owns the global pieces [P0, P1) (``piece_s[P1]`` is its length; one padding slot
follows each track) and the grid nodes [G0, G1); its ``piece_grid`` rows carry global first
nodes. A car's row holds its entry's slice and scalars (``write_track_columns``), so one kernel
call steps cars on different tracks. New entries are appended into spare capacity; when it runs
out, the entries still driven on are compacted into larger arrays and every attached car row is
shifted to its entry's new offsets (``attach`` registers the rows).
"""

from __future__ import annotations

import hashlib
import math
from collections import OrderedDict
from dataclasses import dataclass, field
from collections.abc import Callable

import numpy as np

from fs_lap_env.models.track import Track
from fs_lap_env.models.vehicle import VehicleParams
from fs_lap_env.sim import layout as lay
from fs_lap_env.sim.preview import PreviewTable, build_preview_table, empty_table
from fs_lap_env.solvers.qss_grid import QSSResult, solve_qss

#: Prepared tracks kept per process (each holds its QSS solve: ~1-2 MB at 0.05 m on a 1 km track).
CACHE_SIZE = 64


@dataclass(eq=False)
class TrackEntry:
    """One track ready for the kernels: the Track, its QSS solve and the arrays packed from it."""

    key: tuple
    track: Track
    qss: QSSResult  # the first lap's reference (from the start mode)
    qss_later: QSSResult  # every later lap's (flying; the same object unless a standing multi-lap run)
    piece_s: np.ndarray  # (K+1,) piece boundaries [m]
    piece_kappa: np.ndarray  # (K,) curvature [1/m]
    piece_cap: np.ndarray  # (K,) QSS corner caps [m/s]
    piece_grid: np.ndarray  # (K, 4) first node (local), node count, spacing [m], start [m]
    qss_s: np.ndarray  # grid nodes [m]
    qss_t: np.ndarray  # QSS time [s]: the first lap's table, then the later laps' (2 × nodes)
    qss_v: np.ndarray  # QSS speed [m/s], the same two tables
    brake_env_v: np.ndarray  # braking envelope [m/s] (the lower of the two laps')
    vehicle: VehicleParams | None = None  # the car the QSS was solved for (a variant, when randomised)
    piece_cap_list: list[float] = field(default_factory=list)  # each piece's cap [m/s] (the step's info)
    piece_section_name: list[str] = field(default_factory=list)  # each piece's section name (the same)
    # preview tables (sim.preview), built on first use per (preview distances, speed scale)
    preview_tables: dict[tuple, PreviewTable] = field(default_factory=dict)

    def preview_table(self, preview_m: np.ndarray | None, v_scale: float) -> PreviewTable:
        """The track's preview table for ``preview_m`` [m] and ``v_scale`` [m/s] (None: an empty one)."""
        if preview_m is None:
            return empty_table(self.n_pieces, 1, self.track.length_m)
        key = (tuple(float(d) for d in preview_m), float(v_scale))
        table = self.preview_tables.get(key)
        if table is None:
            table = build_preview_table(self.piece_s, self.piece_cap, self.track.closed, self.track.length_m,
                                        np.asarray(preview_m, dtype=float), v_scale)
            self.preview_tables[key] = table
        return table

    @property
    def n_pieces(self) -> int:
        return len(self.piece_kappa)

    @property
    def n_nodes(self) -> int:
        return len(self.qss_s)

    def qss_total_s(self, laps: int) -> float:
        """QSS time of a run of ``laps`` laps: the first lap, then flying ones [s]."""
        return self.qss.lap_time_s + (laps - 1) * self.qss_later.lap_time_s

    @property
    def name(self) -> str:
        return self.track.name


def piece_grid(qss: QSSResult) -> np.ndarray:
    """(first node, node count, spacing, start) of each piece on the QSS grid, for O(1) look-up."""
    piece = qss.piece_of_interval
    k = len(qss.track.piece_kappa)
    counts = np.bincount(piece, minlength=k).astype(float)
    first = np.concatenate(([0.0], np.cumsum(counts)[:-1]))
    starts = qss.track.piece_s_m[:-1]
    spacing = np.diff(qss.track.piece_s_m) / counts
    return np.ascontiguousarray(np.column_stack([first, counts, spacing, starts]))


def track_digest(track: Track) -> str:
    """A content key of a track: its name, closed flag and piece arrays (not the object's identity)."""
    h = hashlib.blake2b(digest_size=16)
    h.update(f"{track.name}|{track.closed}|{track.default_start}".encode())
    h.update(np.ascontiguousarray(track.piece_s_m, dtype=float).tobytes())
    h.update(np.ascontiguousarray(track.piece_kappa, dtype=float).tobytes())
    return h.hexdigest()


def vehicle_digest(vehicle: VehicleParams) -> str:
    """A content key of a vehicle: its packed parameters."""
    return hashlib.blake2b(np.ascontiguousarray(vehicle.packed).tobytes(), digest_size=16).hexdigest()


_CACHE: OrderedDict[tuple, TrackEntry] = OrderedDict()
CACHE_STATS = {"hits": 0, "misses": 0}


def prepare_track(key: tuple, make_track: Callable[[], Track], vehicle: VehicleParams,
                  start: str | None, resolution_m: float, laps: int = 1) -> TrackEntry:
    """The prepared entry of a track (``make_track`` builds it on a cache miss), LRU-cached.

    ``key`` names the track (e.g. ``("generated", seed, kind)`` or a ``track_digest``); the cache
    key adds the vehicle's digest, the start mode (None: the track's), the QSS resolution and
    whether later laps need their own (flying) reference (a standing run of several laps).
    """
    full = (key, vehicle_digest(vehicle), start, float(resolution_m), laps > 1)
    hit = _CACHE.get(full)
    if hit is not None:
        _CACHE.move_to_end(full)
        CACHE_STATS["hits"] += 1
        return hit
    CACHE_STATS["misses"] += 1
    track = make_track()
    mode = start or track.default_start
    qss = solve_qss(track, vehicle, start=mode, resolution_m=resolution_m)
    # every lap after the first is a flying one (a standing run's second lap does not start from rest)
    later = qss
    if track.closed and mode == "standing" and laps > 1:
        later = solve_qss(track, vehicle, start="flying", resolution_m=resolution_m)
    entry = TrackEntry(
        key=full, track=track, qss=qss, qss_later=later,
        piece_s=np.ascontiguousarray(track.piece_s_m, dtype=float),
        piece_kappa=np.ascontiguousarray(track.piece_kappa, dtype=float),
        piece_cap=np.ascontiguousarray(qss.piece_caps_m_s, dtype=float),
        piece_grid=piece_grid(qss),
        qss_s=np.ascontiguousarray(qss.s_m, dtype=float),
        qss_t=np.ascontiguousarray(np.concatenate([qss.t_s, later.t_s]), dtype=float),
        qss_v=np.ascontiguousarray(np.concatenate([qss.v_m_s, later.v_m_s]), dtype=float),
        # a multi-lap run must also brake, before the line, for the corners after it
        brake_env_v=np.ascontiguousarray(np.minimum(qss.v_brake_envelope_m_s, later.v_brake_envelope_m_s),
                                         dtype=float),
        vehicle=vehicle,
        piece_cap_list=np.asarray(qss.piece_caps_m_s, dtype=float).tolist(),
        piece_section_name=[track.sections[k].name for k in np.asarray(track.piece_section).tolist()],
    )
    _CACHE[full] = entry
    while len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)
    return entry


_SIZES = ("piece", "node", "bucket", "seg", "cand")  # the packed storages (PackedTracks)


def clear_cache() -> None:
    """Forget every prepared track (tests, memory)."""
    _CACHE.clear()
    CACHE_STATS.update(hits=0, misses=0)


class PackedTracks:
    """Entries packed into shared kernel arrays, with spare capacity for entries added later.

    Arrays (read by the kernels; replaced, not resized in place, when the layout grows):
    ``piece_s``, ``piece_kappa``, ``piece_cap``, ``piece_grid`` over global pieces;
    ``qss_s``, ``brake_env_v`` over global grid nodes; ``qss_t`` and ``qss_v`` twice as long: the
    first laps' tables over the global nodes, then the later laps' at offset ``len(qss_s)`` (the
    kernels' ``layout.lap_index`` convention). The preview tables (``sim.preview``, for
    ``preview_m`` and ``v_scale``; empty ones, which send the observation to its walk, without
    them): ``pv_piece`` over global pieces (global bucket and segment indices), ``pv_bucket``,
    ``pv_seg`` (global candidate indices; one sentinel row after each track), ``pv_seg_obs`` and
    ``pv_cand``.
    """

    def __init__(self, entries: list[TrackEntry], spare: bool = False, preview_m: np.ndarray | None = None,
                 v_scale: float = 1.0):
        self.entries: list[TrackEntry | None] = []
        self.offsets: list[tuple[int, int, int, int]] = []  # (P0, P1, G0, G1) per entry index
        self.permanent: set[int] = set()  # entries never dropped (a fixed pool)
        self.preview_m = None if preview_m is None else np.asarray(preview_m, dtype=float)
        self.v_scale = float(v_scale)
        # Attached car-state arrays, shifted on compaction. Strong references: the front end that owns
        # them owns this layout too, and pickling keeps the shared arrays shared.
        self._rows: list[np.ndarray] = []
        self._end = dict.fromkeys(_SIZES, 0)  # first free slot of each storage
        self.compactions = 0
        need = self._sizes(entries)
        self._allocate({key: 2 * n if spare else n for key, n in need.items()})
        for e in entries:
            self.permanent.add(self._append(e))

    # -- storage -----------------------------------------------------------
    def _table(self, e: TrackEntry) -> PreviewTable:
        return e.preview_table(self.preview_m, self.v_scale)

    def _size(self, e: TrackEntry) -> dict[str, int]:
        """Slots entry ``e`` takes in each storage."""
        t = self._table(e)
        return {"piece": e.n_pieces + 1, "node": e.n_nodes, "bucket": t.n_buckets, "seg": t.n_seg_rows,
                "cand": t.n_cand}

    def _sizes(self, entries: list[TrackEntry]) -> dict[str, int]:
        total = dict.fromkeys(_SIZES, 0)
        for e in entries:
            for key, n in self._size(e).items():
                total[key] += n
        return total

    def _capacity(self) -> dict[str, int]:
        return {"piece": self.piece_kappa.shape[0], "node": self.qss_s.shape[0],
                "bucket": self.pv_bucket.shape[0], "seg": self.pv_seg.shape[0], "cand": self.pv_cand.shape[0]}

    def _allocate(self, capacity: dict[str, int]) -> None:
        piece_capacity, node_capacity = capacity["piece"], capacity["node"]
        self.piece_s = np.zeros(piece_capacity + 1)
        self.piece_kappa = np.zeros(piece_capacity)
        self.piece_cap = np.full(piece_capacity, math.inf)
        self.piece_grid = np.zeros((piece_capacity, 4))
        self.piece_grid[:, 1] = 1.0
        self.piece_grid[:, 2] = 1.0
        self.qss_s = np.zeros(node_capacity)
        self.qss_t = np.zeros(2 * node_capacity)
        self.qss_v = np.zeros(2 * node_capacity)
        self.brake_env_v = np.zeros(node_capacity)
        n_preview = 1 if self.preview_m is None else self.preview_m.shape[0]
        self.pv_piece = np.zeros((piece_capacity, 4))  # (bucket count 0: no table)
        self.pv_bucket = np.zeros(capacity["bucket"], dtype=np.int64)
        self.pv_seg = np.zeros((capacity["seg"], 3))
        self.pv_seg_obs = np.zeros((capacity["seg"], n_preview), dtype=np.float32)
        self.pv_cand = np.zeros((capacity["cand"], 2))

    def _fits(self, e: TrackEntry) -> bool:
        cap = self._capacity()
        size = self._size(e)
        return all(self._end[key] + size[key] <= cap[key] for key in _SIZES)

    def _write(self, e: TrackEntry) -> tuple[int, int, int, int]:
        """Write entry ``e`` at the first free slots; its (P0, P1, G0, G1)."""
        p0, g0 = self._end["piece"], self._end["node"]
        k, m = e.n_pieces, e.n_nodes
        p1, g1 = p0 + k, g0 + m
        self.piece_s[p0:p1 + 1] = e.piece_s
        self.piece_kappa[p0:p1] = e.piece_kappa
        self.piece_kappa[p1] = 0.0  # padding slot: piece_s[p1] is the track's end
        self.piece_cap[p0:p1] = e.piece_cap
        self.piece_cap[p1] = math.inf
        self.piece_grid[p0:p1] = e.piece_grid
        self.piece_grid[p0:p1, 0] += g0
        self.qss_s[g0:g1] = e.qss_s
        cap = self.qss_s.shape[0]  # the later laps' tables start there
        self.qss_t[g0:g1] = e.qss_t[:m]
        self.qss_v[g0:g1] = e.qss_v[:m]
        self.qss_t[cap + g0:cap + g1] = e.qss_t[m:]
        self.qss_v[cap + g0:cap + g1] = e.qss_v[m:]
        self.brake_env_v[g0:g1] = e.brake_env_v
        t = self._table(e)
        b0, q0, c0 = self._end["bucket"], self._end["seg"], self._end["cand"]
        b1, q1, c1 = b0 + t.n_buckets, q0 + t.n_seg_rows, c0 + t.n_cand
        self.pv_piece[p0:p1] = t.piece_rows
        self.pv_piece[p0:p1, 0] += b0
        self.pv_piece[p0:p1, 3] += q0
        self.pv_piece[p1] = 0.0
        self.pv_bucket[b0:b1] = t.bucket_seg + q0
        self.pv_seg[q0:q1] = t.seg
        self.pv_seg[q0:q1, 1:] += c0
        self.pv_seg_obs[q0:q0 + t.seg_obs.shape[0]] = t.seg_obs
        self.pv_cand[c0:c1] = t.cand
        self._end.update(piece=p1 + 1, node=g1, bucket=b1, seg=q1, cand=c1)
        return p0, p1, g0, g1

    def _append(self, e: TrackEntry) -> int:
        off = self._write(e)
        self.entries.append(e)
        self.offsets.append(off)
        return len(self.entries) - 1

    # -- cars --------------------------------------------------------------
    def attach(self, states: np.ndarray) -> None:
        """Register a car-state array whose rows this layout must shift when it compacts."""
        if not any(r is states for r in self._rows):
            self._rows.append(states)

    def _live(self) -> set[int]:
        live = set(self.permanent)
        for states in self._rows:
            if states.shape[0]:
                live.update(int(k) for k in np.unique(states[:, lay.ST_TRACK]))
        return {k for k in live if 0 <= k < len(self.entries) and self.entries[k] is not None}

    def add(self, e: TrackEntry) -> int:
        """The entry index of ``e``: its index if it is packed already, else appended (after a
        compaction if the layout is full)."""
        for k in range(len(self.entries) - 1, -1, -1):
            if self.entries[k] is e:
                return k
        if not self._fits(e):
            self._compact(extra=e)
        return self._append(e)

    def _compact(self, extra: TrackEntry) -> None:
        """Keep the entries cars still drive on, in larger arrays; shift the attached car rows."""
        live = sorted(self._live())
        need = self._sizes([self.entries[k] for k in live] + [extra])
        old_offsets = list(self.offsets)
        cap = self._capacity()
        self._allocate({key: max(2 * need[key], cap[key]) for key in _SIZES})
        self._end = dict.fromkeys(_SIZES, 0)
        keep = [None] * len(self.entries)
        for k in live:
            e = self.entries[k]
            keep[k] = e
            self.offsets[k] = self._write(e)
        for k, e in enumerate(self.entries):
            if keep[k] is None:
                self.entries[k] = None  # dropped: its index is never reused by a live car
        for states in self._rows:
            for row in states:
                k = int(row[lay.ST_TRACK])
                if 0 <= k < len(self.entries) and self.entries[k] is not None:
                    dp = self.offsets[k][0] - old_offsets[k][0]
                    dg = self.offsets[k][2] - old_offsets[k][2]
                    row[lay.ST_PIECE] += dp
                    row[lay.ST_P0] += dp
                    row[lay.ST_P1] += dp
                    row[lay.ST_G0] += dg
                    row[lay.ST_G1] += dg
        self.compactions += 1

    def write_track_columns(self, row: np.ndarray, k: int, time_limit_s: float, laps: int = 1) -> None:
        """Entry k's slice and scalars into a car row (``layout.ST_TRACK`` … ``ST_PROGRESS_RATE``)
        for a run of ``laps`` laps."""
        e = self.entries[k]
        p0, p1, g0, g1 = self.offsets[k]
        row[lay.ST_TRACK] = k
        row[lay.ST_P0] = p0
        row[lay.ST_P1] = p1
        row[lay.ST_G0] = g0
        row[lay.ST_G1] = g1
        row[lay.ST_LENGTH] = e.track.length_m
        row[lay.ST_CLOSED] = float(e.track.closed)
        row[lay.ST_QSS_LAP] = e.qss_later.lap_time_s
        row[lay.ST_QSS_FIRST] = e.qss.lap_time_s
        row[lay.ST_TIME_LIMIT] = time_limit_s
        row[lay.ST_PROGRESS_RATE] = e.qss_total_s(laps) / (laps * e.track.length_m)

    def entry_of(self, row) -> TrackEntry:
        """The entry a car row drives on."""
        return self.entries[int(row[lay.ST_TRACK])]

    def local_piece(self, row) -> int:
        """The car's piece index within its own track."""
        return int(row[lay.ST_PIECE]) - int(row[lay.ST_P0])
