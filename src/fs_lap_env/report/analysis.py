"""Evaluation of a driven lap against the QSS optimum: lap time, segments, braking points.

Braking points of an agent (docs/model.md §7): a braking phase is a maximal run of steps with the
pedal below ``brake_threshold`` (default −0.2: the driver is on the brakes with at least a
fifth of full braking, as brake-pressure thresholds do in data analysis; a light lift
below coasting, which PPO policies often trail into a braking zone, is not a braking point —
pass 0 to count it). Each phase
belongs to the QSS braking zone whose end (where the corner's cap is reached) is nearest
the phase's end; a zone's agent braking point is the start of the last phase that belongs
to it (none if the agent did not brake for it). Δ = agent − QSS in metres: positive means the agent
brakes later.
Time lost in a zone is the agent's time minus the QSS time over the stretch from the
earlier of the two braking points to the exit of the corner that ends the zone.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from fs_lap_env.solvers.qss_grid import QSSResult

BRAKE_THRESHOLD = -0.2  # pedal below this is braking, for braking points


@dataclass(frozen=True)
class ZoneComparison:
    """One QSS braking zone, compared with the agent."""

    zone: int
    corner: str
    qss_braking_point_m: float
    agent_braking_point_m: float | None
    delta_m: float | None  # agent − QSS; > 0: the agent brakes later
    qss_before_corner_m: float
    agent_before_corner_m: float | None
    qss_apex_m_s: float
    agent_apex_m_s: float
    qss_v_start_m_s: float
    agent_v_start_m_s: float | None
    time_lost_s: float


@dataclass(frozen=True)
class SegmentComparison:
    name: str
    qss_time_s: float
    agent_time_s: float
    delta_s: float
    qss_min_m_s: float
    agent_min_m_s: float


@dataclass
class LapComparison:
    """Agent lap against the QSS lap."""

    qss_lap_s: float
    agent_lap_s: float
    finished: bool
    overspeed_steps: int
    max_overspeed_m_s: float
    zones: list[ZoneComparison]
    segments: list[SegmentComparison]

    @property
    def ratio(self) -> float:
        return self.agent_lap_s / self.qss_lap_s if self.finished else math.nan

    def to_dict(self) -> dict[str, Any]:
        return {
            "qss_lap_time_s": self.qss_lap_s,
            "agent_lap_time_s": self.agent_lap_s if self.finished else None,
            "ratio_to_qss": self.ratio if self.finished else None,
            "finished": self.finished,
            "overspeed_steps": self.overspeed_steps,
            "max_overspeed_m_s": self.max_overspeed_m_s,
            "braking_zones": [asdict(z) for z in self.zones],
            "segments": [asdict(s) for s in self.segments],
        }

    def write_json(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(finite_json(self.to_dict()), indent=2))

    def write_csv(self, path: str | Path) -> None:
        """Braking-zone rows, then segment rows (with a ``table`` column telling them apart)."""
        path = Path(path)
        zf = list(ZoneComparison.__dataclass_fields__)
        sf = list(SegmentComparison.__dataclass_fields__)
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["table"] + zf)
            for z in self.zones:
                w.writerow(["braking_zone"] + [_cell(getattr(z, f)) for f in zf])
            w.writerow([])
            w.writerow(["table"] + sf)
            for s in self.segments:
                w.writerow(["segment"] + [_cell(getattr(s, f)) for f in sf])


def _cell(x):
    if x is None:
        return ""
    if isinstance(x, float):
        return f"{x:.4f}"
    return x


def finite_json(obj):
    """``obj`` with NaN and ±inf floats replaced by None, so it is valid JSON."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [finite_json(v) for v in obj]
    return obj


def braking_phases(s: np.ndarray, pedal: np.ndarray,
                   threshold: float = BRAKE_THRESHOLD) -> list[tuple[float, float, int]]:
    """(start s, end s, first step index) of each maximal run of pedal < threshold.

    ``s`` has one more entry than ``pedal``: step k moves the car from s[k] to s[k+1].
    """
    braking = np.asarray(pedal) < threshold
    if not braking.any():
        return []
    idx = np.flatnonzero(braking)
    runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    return [(float(s[r[0]]), float(s[r[-1] + 1]), int(r[0])) for r in runs]


def compare_lap(qss: QSSResult, trace: dict[str, np.ndarray], finished: bool, overspeed_steps: int = 0,
                max_overspeed_m_s: float = 0.0, brake_threshold: float = BRAKE_THRESHOLD) -> LapComparison:
    """Compare an agent's lap (``env.trace()`` of an episode from the start line) with the QSS."""
    s = np.asarray(trace["s_m"], dtype=float)
    v = np.asarray(trace["v_m_s"], dtype=float)
    t = np.asarray(trace["t_s"], dtype=float)
    pedal = np.asarray(trace["pedal"], dtype=float)
    L = qss.track.length_m
    covered = float(s[-1]) if len(s) else 0.0

    closed = qss.track.closed

    def agent_time(x):
        return np.interp(x, s, t, right=np.nan)

    def agent_speed_min(a, b):
        m = (s >= a) & (s <= b)
        vals = list(v[m]) + [float(np.interp(a, s, v)), float(np.interp(b, s, v))] if b <= covered else []
        return float(np.min(vals)) if vals else math.nan

    def parts(a, b):
        """[a, b] on the lap as pieces within [0, L]: a window past the line (b > L) wraps round."""
        if not closed or b <= L + 1e-9:
            return [(a, min(b, L) if closed else b)]
        return [(a, L), (0.0, b - L)] if a < L - 1e-9 else [(a - L, b - L)]

    def qss_min(a, b):
        vals = []
        for lo, hi in parts(a, b):
            m = (qss.s_m >= lo - 1e-9) & (qss.s_m <= hi + 1e-9)
            vals += list(qss.v_m_s[m]) + list(np.interp([lo, hi], qss.s_m, qss.v_m_s))
        return float(np.min(vals))

    def window_time(time_at, a, b):
        return float(sum(time_at(hi) - time_at(lo) for lo, hi in parts(a, b)))

    def agent_min(a, b):
        vals = [agent_speed_min(lo, hi) for lo, hi in parts(a, b)]
        return math.nan if any(math.isnan(x) for x in vals) else float(min(vals))

    phases = braking_phases(s, pedal, brake_threshold)
    zones = qss.braking_zones
    sections = {sec.name: sec for sec in qss.track.sections}
    rows: list[ZoneComparison] = []
    # Each braking phase belongs to the zone whose end (the corner's entry) is nearest its end
    # (round the start line on a closed track).
    ends = np.array([z.s_end_m for z in zones])

    def gap(x):
        d = np.abs(ends - x)
        return np.minimum(d, L - d) if closed else d

    owner = [int(np.argmin(gap(ph[1]))) if len(ends) else -1 for ph in phases]
    for k, z in enumerate(zones):
        cands = [ph for ph, o in zip(phases, owner) if o == k]
        sec = sections[z.corner]
        # The corner that ends the zone runs from the zone's end to the section's exit; on a closed
        # lap either may lie past the start line (a zone that ends at s = L, a corner that wraps).
        corner_exit = sec.s_end_m if sec.s_end_m > z.s_end_m + 1e-9 else sec.s_end_m + L
        if cands:
            bp = cands[-1][0]
            v_bp = float(v[cands[-1][2]])
            delta = bp - z.s_start_m
            before = z.corner_entry_m - bp if z.corner_entry_m >= z.s_start_m else z.corner_entry_m + L - bp
        else:
            bp = v_bp = delta = before = None
        start = min(z.s_start_m, bp) if bp is not None else z.s_start_m
        zone_end = z.s_end_m
        if closed and start > zone_end + 1e-9:  # braking before the start line, the corner after it
            zone_end, corner_exit = zone_end + L, corner_exit + L
        qss_t = window_time(lambda x: float(np.interp(x, qss.s_m, qss.t_s)), start, corner_exit)
        lost = window_time(agent_time, start, corner_exit) - qss_t
        qss_apex = qss_min(zone_end, corner_exit)
        rows.append(ZoneComparison(
            zone=z.index, corner=z.corner, qss_braking_point_m=z.s_start_m, agent_braking_point_m=bp,
            delta_m=delta, qss_before_corner_m=z.before_corner_m, agent_before_corner_m=before,
            qss_apex_m_s=qss_apex, agent_apex_m_s=agent_min(zone_end, corner_exit),
            qss_v_start_m_s=z.v_start_m_s, agent_v_start_m_s=v_bp, time_lost_s=lost,
        ))
    segs = []
    for sg, sec in zip(qss.segments, qss.track.sections):
        ta = float(agent_time(sec.s_end_m) - agent_time(sec.s_start_m))
        segs.append(SegmentComparison(sg.name, sg.time_s, ta, ta - sg.time_s, sg.min_m_s,
                                      agent_speed_min(sec.s_start_m, sec.s_end_m)))
    lap = float(t[-1]) if finished else math.nan
    return LapComparison(qss.lap_time_s, lap, finished, overspeed_steps, max_overspeed_m_s, rows, segs)


def format_comparison(cmp: LapComparison) -> str:
    """Text tables: one row per braking zone, then per-segment time deltas."""
    def f(x, nd=2):
        return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{nd}f}"

    lines = []
    if cmp.finished:
        lines.append(f"agent lap {cmp.agent_lap_s:.3f} s · QSS {cmp.qss_lap_s:.3f} s · ratio {cmp.ratio:.4f} "
                     f"(+{(cmp.ratio - 1) * 100:.2f} %) · overspeed steps {cmp.overspeed_steps} "
                     f"(max {cmp.max_overspeed_m_s:.3f} m/s)")
    else:
        lines.append(f"agent did not finish the lap · QSS {cmp.qss_lap_s:.3f} s · overspeed steps "
                     f"{cmp.overspeed_steps}")
    head = ["zone", "corner", "QSS_brake_m", "agent_brake_m", "delta_m", "QSS_apex_m_s",
            "agent_apex_m_s", "time_lost_s"]
    rows = [[str(z.zone), z.corner, f(z.qss_braking_point_m), f(z.agent_braking_point_m), f(z.delta_m),
             f(z.qss_apex_m_s), f(z.agent_apex_m_s), f(z.time_lost_s, 3)] for z in cmp.zones]
    lines.append("")
    lines.append("braking zones (delta > 0: the agent brakes later than the QSS)")
    lines += _table(head, rows)
    head = ["segment", "QSS_time_s", "agent_time_s", "delta_s", "QSS_min_m_s", "agent_min_m_s"]
    rows = [[sg.name, f(sg.qss_time_s, 3), f(sg.agent_time_s, 3), f(sg.delta_s, 3), f(sg.qss_min_m_s),
             f(sg.agent_min_m_s)] for sg in cmp.segments]
    lines.append("")
    lines.append("segments")
    lines += _table(head, rows)
    return "\n".join(lines)


def _table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    widths = [max([len(h)] + [len(r[i]) for r in rows]) for i, h in enumerate(head)]
    out = ["  ".join(h.rjust(w) for h, w in zip(head, widths)), "  ".join("-" * w for w in widths)]
    out += ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in rows]
    return out
