"""Plots: speed against distance with corner caps and braking points; env frames.

Matplotlib is imported lazily with the non-interactive Agg backend, so nothing
here needs a display.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from fs_lap_env.solvers.qss_grid import BrakingZone, QSSResult


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | Path) -> Path:
    """Lay out, write as PNG (creating the folder) and close a figure."""
    plt = _plt()
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def _cap_ceiling(qss: QSSResult) -> float:
    return 1.15 * float(np.max(qss.v_m_s)) + 1.0


def draw_speed_axes(ax, qss: QSSResult, label_corners: bool = True) -> None:
    """Corner caps (clipped at the plot top), QSS speed and section names on ``ax``."""
    top = _cap_ceiling(qss)
    cap = np.minimum(qss.cap_m_s, top)
    ax.fill_between(qss.s_m, cap, top, color="0.88", step=None, lw=0, label="above corner cap")
    ax.plot(qss.s_m, cap, color="0.55", lw=0.8)
    ax.plot(qss.s_m, qss.v_m_s, color="tab:blue", lw=1.4,
            label=f"QSS optimum ({qss.lap_time_s:.3f} s)")
    if label_corners:
        for sec in qss.track.sections:
            if sec.kind == "arc" and sec.length_m > 0.01 * qss.track.length_m:
                ax.text(0.5 * (sec.s_start_m + sec.s_end_m), top * 0.985, sec.name, ha="center",
                        va="top", fontsize=6, color="0.35")
    ax.set_xlim(0, qss.track.length_m)
    ax.set_ylim(0, top)
    ax.set_xlabel("distance from start line s [m]")
    ax.set_ylabel("speed v [m/s]")
    ax.grid(alpha=0.3)


def mark_braking_points(ax, zones: Sequence[BrakingZone], speeds: np.ndarray | None,
                        s_nodes: np.ndarray | None, color: str, label: str, marker: str = "v") -> None:
    """Triangles at braking points (at the speed there when a trace is given)."""
    if not zones:
        return
    s = np.array([z.s_start_m for z in zones])
    v = np.array([z.v_start_m_s for z in zones])
    ax.scatter(s, v, marker=marker, color=color, s=36, zorder=5, label=label, edgecolors="k",
               linewidths=0.4)


def plot_qss(qss: QSSResult, path: str | Path, title: str | None = None) -> Path:
    """Write a PNG of the QSS speed profile with caps and braking points."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(12, 4.5), dpi=120)
    draw_speed_axes(ax, qss)
    mark_braking_points(ax, qss.braking_zones, None, None, "tab:red", "QSS braking point")
    ax.set_title(title or f"{qss.track.name} · {qss.vehicle.name} · {qss.start} lap "
                 f"{qss.lap_time_s:.3f} s")
    ax.legend(loc="upper left", fontsize=8)
    return _save(fig, path)


def plot_comparison(qss: QSSResult, agent_s: np.ndarray, agent_v: np.ndarray,
                    agent_zones: Sequence, path: str | Path, agent_label: str,
                    agent_lap_s: float, title: str | None = None) -> Path:
    """Agent speed against the QSS, caps shaded, both sets of braking points marked."""
    plt = _plt()
    fig, (ax, axd) = plt.subplots(2, 1, figsize=(12, 6.5), dpi=120, sharex=True,
                                  gridspec_kw={"height_ratios": [3, 1]})
    draw_speed_axes(ax, qss)
    ax.plot(agent_s, agent_v, color="tab:orange", lw=1.1, label=f"{agent_label} ({agent_lap_s:.3f} s)")
    mark_braking_points(ax, qss.braking_zones, None, None, "tab:red", "QSS braking point")
    pts = [(z.agent_braking_point_m, z.agent_v_start_m_s) for z in agent_zones
           if getattr(z, "agent_braking_point_m", None) is not None]
    if pts:
        sa, va = np.array(pts).T
        ax.scatter(sa, va, marker="^", color="tab:orange", s=36, zorder=6, edgecolors="k",
                   linewidths=0.4, label="agent braking point")
    ax.set_xlabel("")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(title or f"{qss.track.name} · {qss.vehicle.name}: agent against the QSS optimum")
    # Time delta: agent time minus QSS time at the same distance.
    t_agent = np.interp(qss.s_m, agent_s, _cumulative_time(agent_s, agent_v))
    axd.plot(qss.s_m, t_agent - qss.t_s, color="tab:orange", lw=1.1)
    axd.axhline(0, color="0.5", lw=0.8)
    axd.set_ylabel("Δt agent − QSS [s]")
    axd.set_xlabel("distance from start line s [m]")
    axd.grid(alpha=0.3)
    return _save(fig, path)


def _cumulative_time(s: np.ndarray, v: np.ndarray) -> np.ndarray:
    vs = v[1:] + v[:-1]
    dt = np.where(vs > 0, 2.0 * np.diff(s) / np.maximum(vs, 1e-12), 0.0)
    return np.concatenate(([0.0], np.cumsum(dt)))


def plot_learning_curve(steps: np.ndarray, lap_times: np.ndarray, qss_lap_s: float,
                        path: str | Path, title: str = "", clean: np.ndarray | None = None,
                        names: tuple[str, str, str] = ("lap", "QSS optimum", "QSS")) -> Path:
    """Evaluation lap time against training steps, with the QSS lap as a line (``names``: what is
    timed, the reference's name and its short name; the endurance passes its own)."""
    what, ref_name, ref_short = names
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=120)
    steps = np.asarray(steps)
    lap = np.asarray(lap_times, dtype=float)
    ok = np.isfinite(lap) if clean is None else np.asarray(clean, bool) & np.isfinite(lap)
    ax.plot(steps[ok], lap[ok], "o-", ms=3, color="tab:orange", label=f"evaluation {what} (clean)")
    ax.axhline(qss_lap_s, color="tab:blue", lw=1.2, label=f"{ref_name} {qss_lap_s:.3f} s")
    ax.axhline(1.01 * qss_lap_s, color="tab:blue", lw=0.8, ls="--", label=f"1.01 × {ref_short}")
    ax.set_xlabel("environment steps")
    ax.set_ylabel(f"{what} time [s]")
    low = qss_lap_s * 0.99
    if ok.any():
        hi = min(float(np.nanmax(lap[ok])), 1.3 * qss_lap_s)
        ax.set_ylim(low, max(hi, 1.03 * qss_lap_s))
    if (~ok).any():
        ax.scatter(steps[~ok], np.full((~ok).sum(), low + 0.002 * qss_lap_s), marker="x", color="tab:red",
                   clip_on=False, label=f"no clean {what} (off track / unfinished)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)
    return _save(fig, path)


class EpisodeRenderer:
    """Frames of an episode: speed against distance so far over the QSS reference and caps,
    and a top-down view with the car's position where the track has geometry.

    The figure is built once; each frame only updates artists and re-draws the canvas.
    ``human=True`` shows the frame in a window when a display is available.
    """

    def __init__(self, qss: QSSResult, human: bool = False, size_px: tuple[int, int] = (960, 400)):
        plt = _plt()
        self.qss = qss
        self.human = human
        xy = qss.track.geometry()
        dpi = 100
        ncols = 2 if xy is not None else 1
        self.fig = plt.figure(figsize=(size_px[0] / dpi, size_px[1] / dpi), dpi=dpi)
        gs = self.fig.add_gridspec(1, ncols, width_ratios=[2.2, 1][:ncols])
        self.ax = self.fig.add_subplot(gs[0, 0])
        draw_speed_axes(self.ax, qss, label_corners=False)
        (self.line,) = self.ax.plot([], [], color="tab:orange", lw=1.3, label="car")
        (self.dot,) = self.ax.plot([], [], "o", color="tab:orange", ms=5)
        self.ax.legend(loc="upper left", fontsize=7)
        self.title = self.ax.set_title("", fontsize=9)
        self.car_xy = None
        if xy is not None:
            axt = self.fig.add_subplot(gs[0, 1])
            axt.plot(xy[:, 0], xy[:, 1], color="0.4", lw=1.0)
            axt.set_aspect("equal")
            axt.axis("off")
            self._xy = xy
            self._xy_s = np.linspace(0.0, qss.track.length_m, len(xy))
            (self.car_xy,) = axt.plot([], [], "o", color="tab:orange", ms=6)
        self.fig.tight_layout()
        self._window = None

    def reset(self) -> None:
        self.line.set_data([], [])
        self.dot.set_data([], [])

    def draw(self, s_trace: Sequence[float], v_trace: Sequence[float], s_pos: float) -> np.ndarray | None:
        L = self.qss.track.length_m
        s = np.asarray(s_trace, dtype=float)
        v = np.asarray(v_trace, dtype=float)
        s_wrapped = np.mod(s, L) if self.qss.track.closed else s
        # Break the line where it wraps past the start line.
        if len(s_wrapped) > 1:
            jumps = np.flatnonzero(np.diff(s_wrapped) < 0) + 1
            s_wrapped = np.insert(s_wrapped, jumps, np.nan)
            v = np.insert(v, jumps, np.nan)
        self.line.set_data(s_wrapped, v)
        if len(s):
            self.dot.set_data([s_pos], [v_trace[-1]])
            self.title.set_text(f"s = {s_pos:7.1f} m   v = {v_trace[-1]:5.2f} m/s   "
                                f"QSS {float(self.qss.speed_at(s_pos)):5.2f} m/s")
        if self.car_xy is not None:
            x = np.interp(s_pos, self._xy_s, self._xy[:, 0])
            y = np.interp(s_pos, self._xy_s, self._xy[:, 1])
            self.car_xy.set_data([x], [y])
        self.fig.canvas.draw()
        frame = np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()
        if self.human:
            self._show(frame)
            return None
        return frame

    def _show(self, frame: np.ndarray) -> None:
        import matplotlib
        import matplotlib.pyplot as plt

        if matplotlib.get_backend().lower() == "agg":
            return  # no display: nothing to show, frames are still drawn
        if self._window is None:
            self._window = plt.figure("fs-lap-env")
            self._img = self._window.add_subplot(111).imshow(frame)
            self._window.axes[0].axis("off")
        else:
            self._img.set_data(frame)
        plt.pause(0.001)

    def close(self) -> None:
        plt = _plt()
        plt.close(self.fig)
        if self._window is not None:
            plt.close(self._window)


ELEMENT_COLOURS = {
    "straight": "0.45", "constant_turn": "tab:blue", "hairpin": "tab:red", "slalom": "tab:green",
    "chicane": "tab:purple", "decreasing_radius": "tab:orange",
    # the circuit kind's features
    "corner": "tab:blue", "sweeper": "tab:cyan", "esses": "tab:olive", "kink": "tab:brown",
}


def plot_track_layout(layout, path: str | Path, title: str | None = None) -> Path:
    """Top-down view of a generated layout (``track_gen.GeneratedLayout``): track edges at its width,
    centre line coloured by element, element labels, slalom cones, start line and driving direction
    (a circuit layout: its centre-line points, coloured by feature)."""
    from fs_lap_env.models.track_gen import sample_centreline

    plt = _plt()
    segs = list(layout.segments)
    half = 0.5 * layout.track_width_m
    fig, ax = plt.subplots(figsize=(8, 8), dpi=110)
    if layout.centreline_m is None:
        xy_all, s_all = sample_centreline(segs, 0.5)
    else:  # a centre-line layout (the circuit kind): the points its Track was built from
        xy_all = np.asarray(layout.centreline_m)
        s_all = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(xy_all, axis=0).T))))
    closed = np.vstack([xy_all, xy_all[:1]])
    tangent = np.gradient(closed, axis=0)
    tangent /= np.hypot(*tangent.T)[:, None]
    normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
    for side in (1.0, -1.0):
        edge = closed + side * half * normal
        ax.plot(edge[:, 0], edge[:, 1], color="0.2", lw=0.8)
    ax.fill(closed[:, 0], closed[:, 1], color="none")
    starts = np.concatenate(([0.0], np.cumsum([sg["length_m"] for sg in segs])))
    labelled = set()
    for el in layout.elements:
        a = starts[el.first_segment]
        b = starts[el.first_segment + el.n_segments]
        mask = (s_all >= a) & (s_all <= b)
        pts = xy_all[mask]
        if len(pts) < 2:
            continue
        colour = ELEMENT_COLOURS[el.kind]
        label = el.kind.replace("_", " ") if el.kind not in labelled else None
        labelled.add(el.kind)
        ax.plot(pts[:, 0], pts[:, 1], color=colour, lw=2.2, label=label, solid_capstyle="butt")
        mid = pts[len(pts) // 2]
        j = np.flatnonzero(mask)[len(pts) // 2]
        off = mid + (half + 3.0) * normal[j] * (1 if el.kind != "straight" else -1)
        ax.text(off[0], off[1], el.label, fontsize=6, ha="center", va="center", color=colour)
    if len(layout.cones_m):
        ax.plot(layout.cones_m[:, 0], layout.cones_m[:, 1], "^", color="orange", ms=4, mec="k", mew=0.3,
                label="slalom cones")
    # start line across the track at the origin, arrow in the driving direction
    ax.plot([0, 0], [-half - 1.5, half + 1.5], color="k", lw=3)
    ax.annotate("", xy=(14, 0), xytext=(2, 0), arrowprops={"arrowstyle": "-|>", "color": "k", "lw": 1.5})
    ax.text(0, half + 3, "start/finish", fontsize=7, ha="center")
    ax.set_aspect("equal")
    ax.grid(alpha=0.25)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="best", fontsize=7)
    tr = layout.track
    ax.set_title(title or f"{tr.name}: {tr.length_m:.0f} m, width {layout.track_width_m:g} m, "
                 f"{len(layout.elements)} elements", fontsize=9)
    return _save(fig, path)


def plot_cone_map(line, track, path: str | Path, title: str | None = None) -> Path:
    """Top-down view of a cone map (``models.cones.ConeCentreline``): blue (left), yellow (right) and
    orange cones, the centre line built from them and the start line with the driving direction."""
    plt = _plt()
    cones = line.cones
    fig, ax = plt.subplots(figsize=(8, 8), dpi=110)
    for pts, colour, label in ((cones.left, "tab:blue", "left (blue)"),
                               (cones.right, "gold", "right (yellow)"),
                               (cones.start_cones, "tab:orange", "orange")):
        if len(pts):
            ax.scatter(pts[:, 0], pts[:, 1], s=9, color=colour, edgecolor="0.3", linewidth=0.3,
                       label=label, zorder=3)
    xy = track.geometry()
    ax.plot(xy[:, 0], xy[:, 1], color="0.25", lw=1.0, label="centre line", zorder=2)
    d = xy[min(3, len(xy) - 1)] - xy[0]
    ax.annotate("", xy=xy[0] + 4.0 * d / max(float(np.hypot(*d)), 1e-9), xytext=xy[0],
                arrowprops={"arrowstyle": "->", "color": "tab:red", "lw": 1.5}, zorder=4)
    ax.plot(*xy[0], marker="o", color="tab:red", ms=5, zorder=4, label="start")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or f"{track.name}: {track.length_m:.0f} m, min radius {track.min_radius_m:.2f} m")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)
