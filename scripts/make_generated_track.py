"""Generate ``tracks/generated_7km.csv``: a smooth closed 7 km centre line, sampled every 5 m.

The curve is a radial Fourier series ``r(θ) = R0 (1 + Σ_k a_k cos(kθ + φ_k))`` with
random phases and amplitudes ∝ k^-1.5 (modes 2…40, fixed seed), which is a simple closed
curve whenever r > 0. The overall amplitude is chosen (bisection) so that the tightest
radius of curvature is ``--min-radius`` (default 12 m) once the curve is scaled to a
7000 m perimeter. Points are then placed every 5 m of arc length (1400 points), written
in the TUMFTM racetrack-database format with constant 3.0 m half-widths:

    # x_m,y_m,w_tr_right_m,w_tr_left_m

Run:  .venv/bin/python scripts/make_generated_track.py [--check]
``--check`` loads the result with ``fs_lap_env.load_track`` and solves a QSS lap for
every preset.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "tracks" / "generated_7km.csv"


def curve(amp: float, modes: np.ndarray, a: np.ndarray, phase: np.ndarray, n: int = 200_000):
    """Dense points, arc length and curvature of the unit-R0 radial curve with overall amplitude amp."""
    th = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    arg = np.outer(th, modes) + phase
    c, s = np.cos(arg), np.sin(arg)
    r = 1.0 + amp * (c @ a)
    dr = -amp * (s @ (a * modes))
    d2r = -amp * (c @ (a * modes**2))
    kappa = (r**2 + 2 * dr**2 - r * d2r) / (r**2 + dr**2) ** 1.5
    x, y = r * np.cos(th), r * np.sin(th)
    step = np.hypot(np.diff(x, append=x[0]), np.diff(y, append=y[0]))
    return x, y, kappa, step, r


def generate(length_m: float = 7000.0, spacing_m: float = 5.0, min_radius_m: float = 12.0,
             seed: int = 20240607) -> np.ndarray:
    rng = np.random.default_rng(seed)
    modes = np.arange(2, 41, dtype=float)
    a = rng.uniform(0.5, 1.0, modes.size) * modes**-1.5
    phase = rng.uniform(0.0, 2.0 * np.pi, modes.size)

    def min_radius(amp: float) -> float:
        _, _, kappa, step, r = curve(amp, modes, a, phase, 50_000)
        if r.min() <= 0.05:
            return 0.0
        scale = length_m / step.sum()
        return scale / np.abs(kappa).max()

    lo, hi = 0.0, 1.0
    while min_radius(hi) > min_radius_m:
        hi *= 2.0
    for _ in range(60):  # the tightest radius falls as the amplitude grows
        mid = 0.5 * (lo + hi)
        if min_radius(mid) > min_radius_m:
            lo = mid
        else:
            hi = mid
    x, y, kappa, step, r = curve(lo, modes, a, phase)
    scale = length_m / step.sum()
    x, y = x * scale, y * scale
    s = np.concatenate(([0.0], np.cumsum(step * scale)))
    n = int(round(length_m / spacing_m))
    sq = np.arange(n) * (s[-1] / n)
    xc, yc = np.append(x, x[0]), np.append(y, y[0])
    return np.column_stack([np.interp(sq, s, xc), np.interp(sq, s, yc)])


def write(points: np.ndarray, path: Path = OUT, width_m: float = 3.0) -> None:
    lines = ["# x_m,y_m,w_tr_right_m,w_tr_left_m"]
    lines += [f"{x:.4f},{y:.4f},{width_m:.3f},{width_m:.3f}" for x, y in points]
    path.write_text("\n".join(lines) + "\n")


def check() -> None:
    import fs_lap_env as fl

    track = fl.load_track("generated_7km")
    print(f"loaded {track.name}: {track.length_m:.1f} m, {len(track.piece_kappa)} pieces, "
          f"min radius {track.min_radius_m:.1f} m, {len(track.sections)} sections")
    for name in fl.preset_names():
        res = fl.solve_qss(track, name, resolution_m=1.0)
        print(f"  {name:24s} flying lap {res.lap_time_s:8.3f} s  v {res.v_m_s.min():5.2f}…"
              f"{res.v_m_s.max():5.2f} m/s  {len(res.braking_zones)} braking zones")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--length", type=float, default=7000.0, help="perimeter [m]")
    ap.add_argument("--spacing", type=float, default=5.0, help="distance between points [m]")
    ap.add_argument("--min-radius", type=float, default=12.0, help="tightest radius of curvature [m]")
    ap.add_argument("--seed", type=int, default=20240607)
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--check", action="store_true", help="load it and solve a lap for every preset")
    args = ap.parse_args()
    pts = generate(args.length, args.spacing, args.min_radius, args.seed)
    write(pts, args.out)
    step = np.hypot(*np.diff(np.vstack([pts, pts[:1]]), axis=0).T)
    print(f"wrote {args.out} ({len(pts)} points, perimeter {step.sum():.1f} m, "
          f"steps {step.min():.3f}…{step.max():.3f} m)")
    if args.check:
        check()


if __name__ == "__main__":
    main()
