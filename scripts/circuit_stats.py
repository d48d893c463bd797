"""Statistics of the generator's ``circuit`` kind over many seeds, and the same statistics of any folder
of centre-line CSVs (e.g. real circuits you downloaded yourself; none ship with the package), for
docs/track-generator.md:

    PYTHONPATH=src python scripts/circuit_stats.py --seeds 200 [--real DIR] [--json out.json]

Every track goes through the same analysis: the Track the solvers see (a generated circuit is built
from its centre line by the same loader as a CSV), corners and straights as the loader names its
sections (|κ| ≥ 1/200 m⁻¹ a corner, its tightest radius; a straight across the start line counted
once), the QSS flying lap of ``ojaswat2020_consistent`` at 0.5 m.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from fs_lap_env.models.track import Track, load_track
from fs_lap_env.models.track_circuit import circuit_corner_radii_m, circuit_straights_m
from fs_lap_env.models.track_gen import generate_layout
from fs_lap_env.solvers.qss_grid import solve_qss

VEHICLE = "ojaswat2020_consistent"
RADIUS_BINS_M = (0.0, 30.0, 60.0, 100.0, 200.0)  # corner classes by tightest radius
STRAIGHT_BINS_M = (0.0, 100.0, 300.0, 600.0, 1000.0, 1200.0, np.inf)


def track_stats(track: Track, resolution_m: float) -> dict:
    """Per-track figures (lengths in m, speeds in m/s)."""
    res = solve_qss(track, VEHICLE, resolution_m=resolution_m)
    straights = circuit_straights_m(track)
    radii = circuit_corner_radii_m(track)
    dk = np.abs(np.diff(np.append(track.piece_kappa, track.piece_kappa[:1])))
    return {"name": track.name, "length_m": track.length_m, "qss_lap_s": res.lap_time_s,
            "top_speed_m_s": float(res.v_m_s.max()), "mean_speed_m_s": track.length_m / res.lap_time_s,
            "min_radius_m": track.min_radius_m, "corner_radii_m": radii, "straights_m": straights,
            "corners_per_km": 1000.0 * len(radii) / track.length_m,
            "longest_straight_m": max(straights, default=0.0), "max_dkappa_per_piece": float(dk.max())}


def summarise(rows: list[dict]) -> dict:
    """Percentiles (5/50/95, min, max) of the per-track figures and the pooled corner / straight
    distributions."""
    def pct(values) -> dict:
        v = np.asarray(values, dtype=float)
        return {"p5": float(np.percentile(v, 5)), "p50": float(np.percentile(v, 50)),
                "p95": float(np.percentile(v, 95)), "min": float(v.min()), "max": float(v.max())}

    out = {k: pct([r[k] for r in rows]) for k in ("length_m", "qss_lap_s", "top_speed_m_s", "mean_speed_m_s",
                                                  "min_radius_m", "corners_per_km", "longest_straight_m",
                                                  "max_dkappa_per_piece")}
    radii = np.concatenate([r["corner_radii_m"] for r in rows])
    straights = np.concatenate([r["straights_m"] for r in rows])
    out["corner_radius_pooled_m"] = pct(radii)
    out["corner_radius_share"] = {f"{lo:g}-{hi:g}": float(np.mean((radii >= lo) & (radii < hi)))
                                  for lo, hi in zip(RADIUS_BINS_M[:-1], RADIUS_BINS_M[1:])}
    out["straight_pooled_m"] = pct(straights)
    out["straight_share"] = {f"{lo:g}-{hi:g}": float(np.mean((straights >= lo) & (straights < hi)))
                             for lo, hi in zip(STRAIGHT_BINS_M[:-1], STRAIGHT_BINS_M[1:])}
    out["tracks"] = len(rows)
    return out


def print_table(name: str, s: dict) -> None:
    print(f"\n{name} ({s['tracks']} tracks): p5 / p50 / p95 (min-max)")
    for k in ("length_m", "qss_lap_s", "top_speed_m_s", "mean_speed_m_s", "min_radius_m", "corners_per_km",
              "longest_straight_m", "corner_radius_pooled_m", "straight_pooled_m", "max_dkappa_per_piece"):
        v = s[k]
        print(f"  {k:26s} {v['p5']:9.4g} / {v['p50']:9.4g} / {v['p95']:9.4g}  "
              f"({v['min']:.4g}-{v['max']:.4g})")
    shares = (("corner radius shares", "corner_radius_share"), ("straight length shares", "straight_share"))
    for label, key in shares:
        print(f"  {label:24s} " + ", ".join(f"{k} m: {v:.2f}" for k, v in s[key].items()))
    if "generate_ms" in s:
        g = s["generate_ms"]
        print(f"  generate [ms/track]      {g['p5']:.0f} / {g['p50']:.0f} / {g['p95']:.0f}  "
              f"(max {g['max']:.0f}); draws {s['draws']['p50']:.0f} median, {s['draws']['max']:.0f} max")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=200, help="seeds 0 … N-1 of the circuit kind")
    ap.add_argument("--real", type=Path, default=None, help="a folder of centre-line CSVs to compare with")
    ap.add_argument("--resolution", type=float, default=0.5, help="QSS grid [m]")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    generate_layout(0, "circuit")  # imports and first-call costs out of the timing
    solve_qss(generate_layout(0, "circuit").track, VEHICLE, resolution_m=args.resolution)
    rows, gen_ms, draws = [], [], []
    for seed in range(args.seeds):
        t0 = time.perf_counter()
        lay = generate_layout(seed, "circuit")
        gen_ms.append(1e3 * (time.perf_counter() - t0))
        draws.append(lay.attempts)
        rows.append(track_stats(lay.track, args.resolution))
    summary = {"circuit": summarise(rows)}
    summary["circuit"]["generate_ms"] = {"p5": float(np.percentile(gen_ms, 5)),
                                         "p50": float(np.median(gen_ms)),
                                         "p95": float(np.percentile(gen_ms, 95)), "max": float(max(gen_ms))}
    summary["circuit"]["draws"] = {"p50": float(np.median(draws)), "max": float(max(draws))}
    print_table(f"generated circuit, seeds 0-{args.seeds - 1}", summary["circuit"])
    if args.real is not None:
        real_rows = [track_stats(load_track(p), args.resolution) for p in sorted(args.real.glob("*.csv"))]
        summary["real"] = summarise(real_rows)
        keys = ("name", "length_m", "qss_lap_s", "top_speed_m_s", "min_radius_m", "corners_per_km",
                "longest_straight_m")
        summary["real"]["per_track"] = [{k: r[k] for k in keys} for r in real_rows]
        print_table(f"centre lines in {args.real}", summary["real"])
        for r in summary["real"]["per_track"]:
            print(f"  {r['name']:14s} {r['length_m']:7.0f} m  QSS {r['qss_lap_s']:6.1f} s  top "
                  f"{r['top_speed_m_s']:4.1f} m/s  min R {r['min_radius_m']:5.1f} m  "
                  f"{r['corners_per_km']:.1f} corners/km  longest straight {r['longest_straight_m']:.0f} m")
    if args.json:
        args.json.write_text(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
