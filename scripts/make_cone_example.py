"""Write ``tracks/cone_map_example.csv``: a synthetic FS cone map in the ``tag,x,y,…`` CSV format.

The layout is the generator's autocross seed 7 (``fs-lap tracks generate --seed 7``): blue cones
1.5 m left and yellow cones 1.5 m right of its centre line every ~3.5 m, four big orange cones at
the start line, rows shuffled (the format has no order). Nothing is copied from a real map.

    python scripts/make_cone_example.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fs_lap_env.models.cones import place_cones
from fs_lap_env.models.track_gen import generate_layout, sample_centreline

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "tracks" / "cone_map_example.csv"
SEED, HALF_WIDTH_M, SPACING_M = 7, 1.5, 3.5


def main() -> None:
    layout = generate_layout(SEED, "autocross")
    xy, _ = sample_centreline([dict(seg) for seg in layout.segments], 0.1)
    left, right = place_cones(xy, HALF_WIDTH_M, SPACING_M)
    rows = [("blue", x, y) for x, y in left[1:]] + [("yellow", x, y) for x, y in right[1:]]
    rows += [("big_orange", x, y) for x, y in ((-0.5, 2.0), (0.5, 2.0), (-0.5, -2.0), (0.5, -2.0))]
    order = np.random.default_rng(SEED).permutation(len(rows))
    with OUT.open("w") as fh:
        fh.write("tag,x,y,direction,x_variance,y_variance,xy_covariance\n")
        for i in order:
            tag, x, y = rows[i]
            fh.write(f"{tag},{x:.3f},{y:.3f},0.0,0.01,0.01,0.0\n")
    print(f"written {OUT} ({len(rows)} cones)")


if __name__ == "__main__":
    main()
