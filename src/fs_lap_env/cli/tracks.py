"""``fs-lap tracks generate``: a seeded Formula Student layout written as a track file (and a PNG);
``fs-lap tracks import``: a cone map turned into a centre-line CSV or a segment file."""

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

    im = commands.subcommands("tracks").add_parser(
        "import", handler=cmd_import,
        help="build a track (centre line and widths) from a cone map: cones_left/cones_right YAML or "
             "tag,x,y CSV (blue left, yellow right, orange start)")
    im.add_argument("file", metavar="FILE", help="cone map (.yaml/.yml or .csv)")
    im.add_argument("--out", required=True, type=output_file(".csv", ".yaml", ".yml"), metavar="FILE",
                    help="track file to write: .csv (centre line, widths, curvature) or .yaml (segments)")
    im.add_argument("--plot", type=output_file(".png"), metavar="PNG",
                    help="write the cones and the centre line")
    im.add_argument("--json", action="store_true", help="print a machine-readable summary")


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


def cmd_import(args) -> int:
    from fs_lap_env.errors import InputError
    from fs_lap_env.models import cones
    from fs_lap_env.models.track import _read_mapping, load_cone_file
    from fs_lap_env.models.track_gen import write_track

    src = Path(args.file)
    if not src.is_file():
        raise InputError(f"{src}: cone map not found" if not src.exists() else f"{src}: not a file")
    if src.suffix in (".yaml", ".yml"):
        data = _read_mapping(src)
        if not cones.is_cone_mapping(data):
            raise InputError(f"{src}: not a cone map (no 'cones_left' / 'cones_right' lists)")
        line, track = load_cone_file(src, data)
    elif src.suffix == ".csv":
        if not cones.is_cone_csv(src):
            raise InputError(f"{src}: not a cone map (expected rows tag,x,y with tags blue, yellow, orange, "
                             "big_orange)")
        line, track = load_cone_file(src)
    else:
        raise InputError(f"{src}: unknown cone map extension '{src.suffix}' (use .yaml, .yml or .csv)")
    out = Path(args.out)
    with write_output(out) as scratch:
        if out.suffix == ".csv":
            cones.write_centreline_csv(line, track, scratch)
        else:  # the Track's constant-curvature pieces as straights and arcs
            write_track(track, scratch, width_m=float((line.w_left_m + line.w_right_m).mean()))
    if args.plot:
        from fs_lap_env.report.render import plot_cone_map

        with write_output(args.plot) as scratch:
            plot_cone_map(line, track, scratch)
    summary = {"name": track.name, "source": str(src), "length_m": round(track.length_m, 3),
               "left_cones": len(line.cones.left), "right_cones": len(line.cones.right),
               "orange_cones": len(line.cones.start_cones), "min_radius_m": round(track.min_radius_m, 3),
               "track_width_m": [round(float(2 * line.w_left_m.min()), 3),
                                 round(float(2 * line.w_left_m.max()), 3)],
               "out": str(out)}
    if args.plot:
        summary["plot"] = str(args.plot)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        lo, hi = summary["track_width_m"]
        print(f"{summary['name']}: {summary['length_m']:.1f} m from {summary['left_cones']} left and "
              f"{summary['right_cones']} right cones, width {lo:.2f} … {hi:.2f} m, "
              f"min radius {summary['min_radius_m']:.2f} m")
        print(f"written to {out}" + (f", plot {args.plot}" if args.plot else ""))
    return 0
