"""The held-out benchmark: fixed track suites, one deterministic lap per track, and statistics.

A suite is a fixed list of tracks: generated FS-rule layouts from seeds no training or validation
range uses, plus named tracks. ``run_benchmark`` drives an agent (any ``predict``-able model, or
a baseline name) one flying/standing lap per track from the start line, with the agent's own
evaluation settings and only the track replaced, and reports per track: finished, crashed, lap
time, ratio to QSS, overspeed steps and maximum, the worst braking-point Δ; and a summary.

Across training seeds (``across_runs``) the convention of Agarwal et al. (2021, "Deep RL at the
edge of the statistical precipice", the ``rliable`` library): the interquartile mean (IQM) of
all run × track scores, with a 95 % stratified percentile-bootstrap confidence interval
(runs resampled with replacement within each track), implemented here in a few lines
(``iqm``, ``stratified_bootstrap_ci``).

Seed ranges (docs/generalisation.md): training 0…99 999, validation 100 000…199 999 (checkpoint
selection uses 100 000…100 011), held-out benchmark from 1 000 000.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from collections.abc import Callable

import numpy as np

from fs_lap_env.errors import InputError

TRAINING_SEEDS = (0, 100_000)
VALIDATION_SEEDS = (100_000, 200_000)
HELDOUT_FIRST_SEED = 1_000_000
NAMED_TRACKS = ("fb2020_endurance", "skidpad", "acceleration", "generated_7km")


@dataclass(frozen=True)
class SuiteTrack:
    """One track of a suite: a shipped name, or a generated seed and kind."""

    name: str
    seed: int | None = None
    kind: str | None = None

    def load(self):
        from fs_lap_env.models.track import load_track
        from fs_lap_env.models.track_gen import generate_track

        return generate_track(self.seed, self.kind) if self.seed is not None else load_track(self.name)

    @property
    def generated(self) -> bool:
        return self.seed is not None


def _generated(first: int, count: int) -> list[SuiteTrack]:
    """``count`` generated tracks from seed ``first``: even seeds autocross, odd seeds endurance."""
    out = []
    for seed in range(first, first + count):
        kind = "autocross" if seed % 2 == 0 else "endurance"
        out.append(SuiteTrack(f"gen_{kind}_{seed}", seed, kind))
    return out


#: name → (description, tracks). ``heldout-v1`` is the benchmark; never tune on it.
SUITES: dict[str, tuple[str, Callable[[], list[SuiteTrack]]]] = {
    "heldout-v1": ("60 generated tracks, seeds 1 000 000…1 000 059 (30 autocross, 30 endurance), plus "
                   + ", ".join(NAMED_TRACKS),
                   lambda: _generated(HELDOUT_FIRST_SEED, 60) + [SuiteTrack(n) for n in NAMED_TRACKS]),
    "generated-heldout-v1": ("the 60 generated tracks of heldout-v1 only",
                             lambda: _generated(HELDOUT_FIRST_SEED, 60)),
    "validation-v1": ("12 generated validation tracks, seeds 100 000…100 011 (checkpoint selection)",
                      lambda: _generated(VALIDATION_SEEDS[0], 12)),
    "open-heldout-v1": ("20 generated open tracks (kind 'open', not FS rules: straights to 450 m, 40+ m/s), "
                        "seeds 1 000 000…1 000 019: braking from speed, beyond the FS suites",
                        lambda: [SuiteTrack(f"gen_open_{s}", s, "open")
                                 for s in range(HELDOUT_FIRST_SEED, HELDOUT_FIRST_SEED + 20)]),
    "validation-open-v1": ("6 generated open validation tracks, seeds 100 000…100 005 (kind 'open'; "
                           "checkpoint selection with validation-v1: braking from 40+ m/s)",
                           lambda: [SuiteTrack(f"gen_open_{s}", s, "open")
                                    for s in range(VALIDATION_SEEDS[0], VALIDATION_SEEDS[0] + 6)]),
    "smoke": ("3 generated tracks (seeds 1 100 000…1 100 002) and the skidpad: a quick check",
              lambda: _generated(1_100_000, 3) + [SuiteTrack("skidpad")]),
}
DEFAULT_SUITE = "heldout-v1"


def suite_tracks(name: str) -> list[SuiteTrack]:
    """The tracks of suite ``name`` (``SUITES``); an unknown name is a one-line ``InputError``."""
    if name not in SUITES:
        raise InputError(f"benchmark suite '{name}': unknown (allowed: {', '.join(SUITES)})")
    return SUITES[name][1]()


def folder_tracks(folder: str | Path) -> list[SuiteTrack]:
    """Every track file in ``folder`` (not its subfolders), sorted by name: segment files
    (.yaml/.yml/.toml), centre-line CSVs and cone maps (see ``load_track``). A folder that does
    not exist or holds no track file is a one-line ``InputError``."""
    from fs_lap_env.models.track import TRACK_SUFFIXES

    path = Path(folder)
    if not path.is_dir():
        raise InputError(f"{path}: track folder not found" if not path.exists() else f"{path}: not a folder")
    files = sorted(p for p in path.iterdir() if p.is_file() and p.suffix in TRACK_SUFFIXES)
    if not files:
        raise InputError(f"{path}: no track files in the folder (expected {', '.join(TRACK_SUFFIXES)})")
    return [SuiteTrack(str(p)) for p in files]


def track_result(env, result: dict[str, Any]) -> dict[str, Any]:
    """One track's benchmark row from ``run_episode``'s result on ``env`` (an ``FSLapEnv``)."""
    from fs_lap_env.report.analysis import compare_lap

    lap = result["lap"]
    finished = bool(lap["finished"]) and not bool(lap["crashed"])
    cmp = compare_lap(env.qss, result["trace"], lap["finished"], lap["overspeed_steps"],
                      lap["max_overspeed_m_s"])
    deltas = [z.delta_m for z in cmp.zones if z.delta_m is not None]
    return {
        "track": env.track.name,
        "finished": finished,
        "crashed": bool(lap["crashed"]),
        "truncated": bool(lap.get("truncated", False)),
        "lap_time_s": float(lap["lap_time_s"]) if finished else None,
        "qss_lap_time_s": float(lap["qss_lap_time_s"]),
        "ratio_to_qss": float(lap["ratio_to_qss"]) if finished else None,
        "overspeed_steps": int(lap["overspeed_steps"]),
        "max_overspeed_m_s": float(lap["max_overspeed_m_s"]),
        "braking_zones": len(cmp.zones),
        "braking_points_found": len(deltas),
        "max_abs_braking_point_delta_m": max((abs(d) for d in deltas), default=None) if finished else None,
        "distance_m": float(lap["distance_m"]),
    }


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Finish rate and ratio statistics of a benchmark's rows (ratios over the finished tracks)."""
    ratios = np.array([r["ratio_to_qss"] for r in rows if r["finished"]], dtype=float)
    deltas = [r["max_abs_braking_point_delta_m"] for r in rows
              if r["max_abs_braking_point_delta_m"] is not None]

    def stat(f):
        return float(f(ratios)) if len(ratios) else None

    return {
        "tracks": len(rows),
        "finished": int(sum(r["finished"] for r in rows)),
        "crashed": int(sum(r["crashed"] for r in rows)),
        "finish_rate": float(np.mean([r["finished"] for r in rows])) if rows else None,
        "mean_ratio_to_qss": stat(np.mean),
        "median_ratio_to_qss": stat(np.median),
        "worst_ratio_to_qss": stat(np.max),
        "iqm_ratio_to_qss": float(iqm(ratios)) if len(ratios) else None,
        "overspeed_steps": int(sum(r["overspeed_steps"] for r in rows)),
        "max_overspeed_m_s": float(max((r["max_overspeed_m_s"] for r in rows), default=0.0)),
        "worst_abs_braking_point_delta_m": float(max(deltas)) if deltas else None,
    }


def run_benchmark(make_driver: Callable[[Any], Any], env_kwargs: dict[str, Any], label: str,
                  suite: str = DEFAULT_SUITE,
                  progress: Callable[[dict[str, Any]], None] | None = None,
                  tracks_dir: str | Path | None = None) -> dict[str, Any]:
    """Drive one lap on every track of ``suite`` (or of the folder ``tracks_dir``: every track
    file in it, see ``folder_tracks``) with ``make_driver(env)`` (anything with SB3's
    ``predict``), in an ``FSLapEnv`` built from ``env_kwargs`` (the agent's evaluation settings)
    with the track replaced; the per-track rows and the summaries (generated tracks, named
    tracks, all). A folder's rows also carry the file (``file``)."""
    from fs_lap_env.envs.lap import FSLapEnv
    from fs_lap_env.rl.agents import run_episode
    from fs_lap_env.sim.engine import LapConfig, lap_inputs

    kwargs = {k: v for k, v in env_kwargs.items() if k not in ("track", "track_seeds", "track_kind")}
    if tracks_dir is not None:
        tracks = folder_tracks(tracks_dir)
        # a file that does not load, or that the agent's settings cannot drive (laps on an open run),
        # stops the run before any lap (loads are cached; no QSS is solved here)
        for st in tracks:
            lap_inputs(LapConfig(track=st.load(), **kwargs))
        suite = f"folder {tracks_dir}"
        description = f"the {len(tracks)} track files in {tracks_dir}"
    else:
        tracks = suite_tracks(suite)
        description = SUITES[suite][0]
    rows = []
    for st in tracks:
        env = FSLapEnv(track=st.load(), **kwargs)
        row = track_result(env, run_episode(env, make_driver(env), seed=0, deterministic=True))
        row["generated"] = st.generated
        if tracks_dir is not None:
            row["file"] = st.name
        rows.append(row)
        env.close()
        if progress is not None:
            progress(row)
    gen = [r for r in rows if r["generated"]]
    named = [r for r in rows if not r["generated"]]
    return {
        "agent": label,
        "suite": suite,
        "suite_description": description,
        "vehicle": str(kwargs.get("vehicle", "ojaswat2020")),
        "env_kwargs": kwargs,
        "tracks": rows,
        "summary": summarise(rows),
        "summary_generated": summarise(gen) if gen else None,
        "summary_named": summarise(named) if named else None,
    }


# ---------------------------------------------------------------------------
# Statistics across runs (rliable convention)
# ---------------------------------------------------------------------------

def iqm(scores: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50 % of the scores (25 % trimmed from each end,
    fractional end weights as in ``scipy.stats.trim_mean`` applied to continuous quantiles)."""
    x = np.sort(np.asarray(scores, dtype=float).ravel())
    n = len(x)
    if n == 0:
        raise ValueError("iqm of no scores")
    # Weight of each sorted score: its overlap with the middle half of [0, n].
    lo, hi = 0.25 * n, 0.75 * n
    edges = np.arange(n + 1)
    w = np.clip(np.minimum(edges[1:], hi) - np.maximum(edges[:-1], lo), 0.0, None)
    return float(np.dot(w, x) / w.sum())


def stratified_bootstrap_ci(scores: np.ndarray, statistic: Callable[[np.ndarray], float] = iqm,
                            reps: int = 2000, confidence: float = 0.95, seed: int = 0) -> tuple[float, float]:
    """Percentile-bootstrap interval of ``statistic`` over a (runs, tasks) score matrix, resampling
    runs with replacement independently for each task (rliable's stratified bootstrap)."""
    s = np.asarray(scores, dtype=float)
    if s.ndim != 2 or s.shape[0] < 1:
        raise ValueError("scores must be a (runs, tasks) matrix")
    rng = np.random.default_rng(seed)
    runs, tasks = s.shape
    stats = np.empty(reps)
    cols = np.arange(tasks)
    for k in range(reps):
        idx = rng.integers(0, runs, size=(runs, tasks))
        stats[k] = statistic(s[idx, cols])
    a = (1.0 - confidence) / 2.0
    return float(np.quantile(stats, a)), float(np.quantile(stats, 1.0 - a))


def across_runs(results: list[dict[str, Any]], unfinished_ratio: float = 2.0) -> dict[str, Any]:
    """IQM and 95 % bootstrap CI of the ratio to QSS over several runs (e.g. training seeds) of one
    recipe on one suite. An unfinished lap scores ``unfinished_ratio`` (a lap twice the QSS), so a
    crash counts against the run rather than vanishing from the statistics."""
    names = [r["track"] for r in results[0]["tracks"]]
    for res in results[1:]:
        if [r["track"] for r in res["tracks"]] != names:
            raise InputError("benchmark runs to combine must cover the same suite")
    scores = np.array([[r["ratio_to_qss"] if r["finished"] else unfinished_ratio for r in res["tracks"]]
                       for res in results])
    lo, hi = stratified_bootstrap_ci(scores)
    finish = np.array([[r["finished"] for r in res["tracks"]] for res in results], dtype=float)
    per_run_mean = [res["summary"]["mean_ratio_to_qss"] for res in results]
    return {
        "runs": [res["agent"] for res in results],
        "unfinished_ratio": unfinished_ratio,
        "iqm_ratio_to_qss": iqm(scores),
        "iqm_ci95_ratio_to_qss": [lo, hi],
        "mean_finish_rate": float(finish.mean()),
        "finish_rate_per_run": finish.mean(axis=1).tolist(),
        "mean_ratio_to_qss_per_run": per_run_mean,
        "worst_ratio_to_qss_per_run": [res["summary"]["worst_ratio_to_qss"] for res in results],
    }


def format_table(result: dict[str, Any]) -> list[str]:
    """Text table of a benchmark result: one row per track, then the summary."""
    def f(x, nd=4):
        if x is None or (isinstance(x, float) and math.isnan(x)):
            return "—"
        return f"{x:.{nd}f}" if isinstance(x, float) else str(x)

    head = ["track", "finished", "crashed", "lap_s", "qss_s", "ratio", "over_steps", "over_max_m_s",
            "worst_brake_delta_m"]
    rows = [[r["track"], str(r["finished"]), str(r["crashed"]), f(r["lap_time_s"], 3),
             f(r["qss_lap_time_s"], 3),
             f(r["ratio_to_qss"]), str(r["overspeed_steps"]), f(r["max_overspeed_m_s"], 3),
             f(r["max_abs_braking_point_delta_m"], 2)] for r in result["tracks"]]
    widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(head)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(head, widths))]
    lines += ["  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in rows]
    lines.append("")
    for key, title in (("summary_generated", "generated"), ("summary_named", "named"), ("summary", "all")):
        s = result.get(key)
        if s:
            lines.append(f"{title:9s}: finished {s['finished']}/{s['tracks']} "
                         f"(rate {f(s['finish_rate'], 3)}) · "
                         f"ratio mean {f(s['mean_ratio_to_qss'])} median {f(s['median_ratio_to_qss'])} "
                         f"worst {f(s['worst_ratio_to_qss'])} · worst |braking Δ| "
                         f"{f(s['worst_abs_braking_point_delta_m'], 2)} m")
    return lines
