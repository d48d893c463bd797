"""``fs-lap tracks generate``: a seeded Formula Student layout written as a track file (and a PNG)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from fs_lap_env.cli.common import CommandRegistry, output_file, write_output


def add_parser(commands: CommandRegistry) -> None:
    """Register ``generate`` under ``fs-lap tracks`` (``fs-lap tracks`` alone keeps listing tracks)."""
    from fs_lap_env.models.track_gen import EXPORT_SUFFIXES, KINDS

    g = commands.subcommands("tracks").add_parser(
        "generate", handler=cmd_generate,
        help="generate a seeded FS-rule autocross/endurance layout (or an open or circuit one, not FS)")
    g.add_argument("--seed", type=_seed, required=True, metavar="N", help="non-negative integer seed")
    g.add_argument("--kind", choices=list(KINDS), default="autocross",
                   help="FS autocross or endurance rules, or open (not FS: straights up to 450 m), or "
                        "circuit (not FS: 2-7 km road circuits, clothoid corners, a centre-line track)")
    g.add_argument("--out", required=True, type=output_file(*EXPORT_SUFFIXES), metavar="FILE",
                   help="track file to write: .yaml/.yml/.toml (segments; a circuit's 5 m pieces) or .csv "
                        "(centre line; a circuit's own points)")
    g.add_argument("--plot", type=output_file(".png"), metavar="PNG",
                   help="write a top-down view of the layout")
    g.add_argument("--json", action="store_true", help="print a machine-readable summary")


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text}")
    return value


def cmd_generate(args) -> int:
    from fs_lap_env.models.track_gen import generate_layout, write_track

    out = Path(args.out)
    layout = generate_layout(args.seed, args.kind)
    with write_output(out) as scratch:
        write_track(layout, scratch)
    if args.plot:
        from fs_lap_env.report.render import plot_track_layout

        with write_output(args.plot) as scratch:
            plot_track_layout(layout, scratch)
    counts: dict[str, int] = {}
    for el in layout.elements:
        counts[el.kind] = counts.get(el.kind, 0) + 1
    summary = {"name": layout.track.name, "seed": layout.seed, "kind": layout.kind,
               "length_m": round(layout.track.length_m, 3), "track_width_m": layout.track_width_m,
               "segments": len(layout.segments), "elements": counts, "min_radius_m":
               round(layout.track.min_radius_m, 3), "out": str(out)}
    if args.plot:
        summary["plot"] = str(args.plot)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{summary['name']}: {summary['length_m']:.1f} m, {summary['segments']} segments, "
              + ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in counts.items()))
        print(f"written to {out}" + (f", plot {args.plot}" if args.plot else ""))
    return 0
