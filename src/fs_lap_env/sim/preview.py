"""Per-track preview tables: the observation's preview minima and braking-need candidates in O(1).

The observation's preview (``observe.observe_car``: the lowest corner cap in each interval
(d[k−1], d[k]] ahead, d = ``preview_m``) depends on the car's position only, and it is constant
between *breakpoints*: the positions where a piece boundary s_j (on this lap or, on a closed track,
one or two laps on) enters an interval, pos = s_j + offset − d[k], or where the car enters a
new piece, pos = s_j. So for each track the breakpoints cut every piece into *segments*, and
each segment stores the preview the walk over the pieces ahead gives at its midpoint (float32,
as observed) and the pieces ahead that can set the braking need.

The braking need max over pieces ahead of (v² − cap²) / (2 d a⁻(v)) (v > cap, 0 < d ≤ d_max)
does depend on the speed, but only the pieces whose cap is lower than every cap between the car
and them (the running minima of the walk, its *candidates*) can hold the maximum: a later piece
with a cap as high as an earlier one's has a larger d and a smaller v² − cap², and both
roundings are monotone, so its value is never larger. With ``exact_braking_need`` the need's factor
(``vehicle.brake_distance_factor``) also falls as the cap rises, but its rounding is monotone only to
a few units in the last place: a skipped piece could out-read a candidate by one ulp only if its
cap and its distance both agreed with the candidate's to ~1e-15 relative (pieces between them
shorter than ~1e-13 m); tested equal on every shipped and generated track. The kernel evaluates the
need over the segment's candidates with the walk's very operations, so the maximum is the walk's
bit for bit.

A look-up (``observe.table_segment``) finds the car's segment in its piece (``ST_PIECE``)
through a few uniform buckets per piece, and takes the table only when the position lies more
than ``EPS_M`` inside the segment: a position within rounding of a breakpoint (the walk's
comparisons there may fall either way) takes the walk instead, as do tracks without a table
(a closed track shorter than half the longest preview distance, whose walk folds the laps).
So the observation is the walk's exactly, everywhere (tested).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from fs_lap_env.sim.layout import CAP_CLIP, fold_cap_into_preview

#: How far inside a segment [m] a position must lie to take the table (the rounding of the walk's
#: s_j + offset − pos is ~1e-12 m on a 10 km track; closer to a breakpoint, the walk decides).
EPS_M = 1e-6
BUCKETS_PER_SEGMENT = 2  # uniform buckets per piece: this × its segments (the walk in a bucket is ~1 step)


@dataclass(eq=False)
class PreviewTable:
    """One track's preview table for one preview and speed scale (indices local to the track).

    ``piece_rows`` (K, 4): first bucket, bucket count (0: no table, take the walk), 1 / bucket width
    [1/m] and last segment of each piece; ``bucket_seg`` (B,): the segment at each bucket's start;
    ``seg`` (S + 1, 3): each segment's start [m], its first candidate and one past its last (row S:
    the track's end, a sentinel); ``seg_obs`` (S, len(preview_m)) float32: the observed preview;
    ``cand`` (C, 2): each candidate's unwrapped start piece_s[j] + offset [m] and its cap [m/s].
    """

    piece_rows: np.ndarray
    bucket_seg: np.ndarray
    seg: np.ndarray
    seg_obs: np.ndarray
    cand: np.ndarray

    @property
    def n_buckets(self) -> int:
        return self.bucket_seg.shape[0]

    @property
    def n_seg_rows(self) -> int:
        return self.seg.shape[0]

    @property
    def n_cand(self) -> int:
        return self.cand.shape[0]


def empty_table(n_pieces: int, n_preview: int, length_m: float) -> PreviewTable:
    """A table that sends every look-up to the walk."""
    return PreviewTable(piece_rows=np.zeros((n_pieces, 4)), bucket_seg=np.zeros(0, dtype=np.int64),
                        seg=np.array([[length_m, 0.0, 0.0]]), seg_obs=np.zeros((0, n_preview), np.float32),
                        cand=np.zeros((0, 2)))


def build_preview_table(piece_s: np.ndarray, piece_cap: np.ndarray, closed: bool, length_m: float,
                        preview_m: np.ndarray, v_scale: float) -> PreviewTable:
    """The preview table of one track (its own piece arrays) for ``preview_m`` and ``v_scale``."""
    piece_s = np.ascontiguousarray(piece_s, dtype=float)
    piece_cap = np.ascontiguousarray(piece_cap, dtype=float)
    preview_m = np.ascontiguousarray(preview_m, dtype=float)
    k = piece_cap.shape[0]
    dmax = float(preview_m[-1])
    if k == 0 or (closed and dmax > 2.0 * length_m):
        return empty_table(k, preview_m.shape[0], length_m)
    shifts = np.concatenate([[0.0], preview_m])
    offsets = [0.0, length_m, length_m + length_m] if closed else [0.0]  # (the walk's offset sums)
    points = np.concatenate([((piece_s + off)[None, :] - shifts[:, None]).ravel() for off in offsets])
    points = np.unique(points[(points > 0.0) & (points < length_m)])
    # each piece's segments: its start, then the breakpoints inside it
    inside = np.searchsorted(points, piece_s, side="right")  # points[inside[i]] is the first > s_i
    starts, pieces = [], []
    for i in range(k):
        lo, hi = piece_s[i], piece_s[i + 1]
        if not hi > lo:
            continue
        first = inside[i]
        last = np.searchsorted(points, hi, side="left")
        starts.append(np.concatenate([[lo], points[first:last]]))
        pieces.append(np.full(last - first + 1, i))
    seg_start = np.concatenate(starts + [[length_m]])
    seg_piece = np.concatenate(pieces).astype(np.int64)
    n_seg = seg_piece.shape[0]
    # (the last segment of a piece ends at the next piece's start, the next row's start)
    seg_end = np.where(np.arange(n_seg) + 1 < n_seg, seg_start[1:], length_m)
    seg_end = np.minimum(seg_end, piece_s[seg_piece + 1])
    mid = 0.5 * (seg_start[:n_seg] + seg_end)
    inv_vs = 1.0 / v_scale
    capc = CAP_CLIP * v_scale
    seg_obs = np.zeros((n_seg, preview_m.shape[0]), dtype=np.float32)
    counts = np.zeros(n_seg, dtype=np.int64)
    _walk_segments(mid, seg_piece, piece_s, piece_cap, closed, length_m, preview_m, inv_vs, capc, seg_obs,
                   np.zeros((0, 2)), np.zeros(n_seg + 1, dtype=np.int64), counts, False)
    first_cand = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    cand = np.zeros((int(first_cand[-1]), 2))
    _walk_segments(mid, seg_piece, piece_s, piece_cap, closed, length_m, preview_m, inv_vs, capc, seg_obs,
                   cand, first_cand, counts, True)
    seg = np.zeros((n_seg + 1, 3))
    seg[:, 0] = seg_start
    seg[:n_seg, 1] = first_cand[:-1]
    seg[:n_seg, 2] = first_cand[1:]
    seg[n_seg, 1:] = first_cand[-1]
    # uniform buckets per piece; each names the segment at its start (a little before it, so a
    # rounded bucket index never starts the forward search past the car)
    piece_rows = np.zeros((k, 4))
    buckets = []
    n_buckets = 0
    seg_of_piece_first = np.searchsorted(seg_piece, np.arange(k), side="left")
    seg_of_piece_end = np.searchsorted(seg_piece, np.arange(k), side="right")
    for i in range(k):
        a, z = int(seg_of_piece_first[i]), int(seg_of_piece_end[i])
        if z <= a:
            continue
        nb = BUCKETS_PER_SEGMENT * (z - a)
        width = (piece_s[i + 1] - piece_s[i]) / nb
        at = piece_s[i] + np.arange(nb) * width - 2.0 * EPS_M
        b_seg = a + np.searchsorted(seg_start[a:z], at, side="right") - 1
        buckets.append(np.maximum(b_seg, a))
        piece_rows[i] = (n_buckets, nb, 1.0 / width, z - 1)
        n_buckets += nb
    bucket_seg = np.concatenate(buckets).astype(np.int64) if buckets else np.zeros(0, dtype=np.int64)
    return PreviewTable(piece_rows=piece_rows, bucket_seg=bucket_seg, seg=seg, seg_obs=seg_obs, cand=cand)


@njit(cache=True)
def _walk_segments(mid, seg_piece, piece_s, piece_cap, closed, length, preview_m, inv_vs, capc, seg_obs,
                   cand, first_cand, counts, fill):
    """``observe.observe_car``'s walk over the pieces ahead at each segment's midpoint: the preview
    minima into ``seg_obs`` and the candidates of the braking need (the pieces ahead, 0 < start ≤
    d_max, whose cap is below every earlier one's) counted into ``counts`` or, with ``fill``, written
    into ``cand`` from ``first_cand``."""
    nprev = preview_m.shape[0]
    dmax = preview_m[nprev - 1]
    p1 = piece_cap.shape[0]
    for q in range(mid.shape[0]):
        pos = mid[q]
        for k in range(nprev):
            seg_obs[q, k] = np.float32(capc * inv_vs)
        j = seg_piece[q]
        offset = 0.0
        k_first = 0
        n = 0
        low = np.inf
        while True:
            start_rel = piece_s[j] + offset - pos
            if start_rel > dmax:
                break
            end_rel = piece_s[j + 1] + offset - pos
            cap = piece_cap[j]
            cap_obs = np.float32(cap * inv_vs)
            k_first = fold_cap_into_preview(preview_m, start_rel, end_rel, cap_obs, k_first, seg_obs, q, 0)
            if start_rel > 0.0 and cap < low:
                low = cap
                if fill:
                    cand[first_cand[q] + n, 0] = piece_s[j] + offset
                    cand[first_cand[q] + n, 1] = cap
                n += 1
            j += 1
            if j >= p1:
                if not closed:
                    break
                j = 0
                offset += length
        counts[q] = n
