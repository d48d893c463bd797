"""Command line: ``fs-lap qss | tracks | vehicles | energy | endurance | train | evaluate | compare | ship``.

Every bad argument or file, an unwritable output and a closed or full stdout end in one line on
stderr and exit status 2, for every command (one handler, in :func:`main`). Commands register
through :class:`fs_lap_env.cli.common.CommandRegistry`; a new command module is one entry in
``COMMAND_MODULES`` (``sweep``, seeds and grids as Ray Tune trials, is one).
"""

from __future__ import annotations

import argparse
import errno
import importlib
import io
import json
import math
import os
import sys
from collections.abc import Sequence

from fs_lap_env.cli.common import (
    PLOT_SUFFIXES,
    CommandRegistry,
    Parser,
    bounded_float,
    output_file,
    write_output,
)
from fs_lap_env.errors import InputError


def _fmt(x: float, nd: int = 2) -> str:
    return "flat" if x is None or (isinstance(x, float) and math.isinf(x)) else f"{x:.{nd}f}"


def _print_table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(headers)]
    print("  ".join(h.rjust(w) for h, w in zip(headers, widths)))
    print("  ".join("-" * w for w in widths))
    for r in rows:
        print("  ".join(c.rjust(w) for c, w in zip(r, widths)))


def print_qss_report(res) -> None:
    """Lap time, per-segment table and braking points of a QSSResult, as text."""
    print(f"track {res.track.name} ({res.track.length_m:.1f} m, {res.start} lap) · "
          f"vehicle {res.vehicle.name} · resolution {res.resolution_m} m")
    print(f"lap time {res.lap_time_s:.3f} s · v_max {res.v_m_s.max():.2f} m/s · "
          f"v_min {res.v_m_s.min():.2f} m/s\n")
    rows = [[sg.name, sg.kind, _fmt(sg.radius_m), _fmt(sg.length_m), _fmt(sg.v_cap_m_s),
             _fmt(sg.entry_m_s), _fmt(sg.exit_m_s), _fmt(sg.min_m_s), _fmt(sg.max_m_s),
             _fmt(sg.time_s, 3)] for sg in res.segments]
    _print_table(["segment", "type", "radius_m", "length_m", "v_cap_m_s", "entry_m_s", "exit_m_s",
                  "min_m_s", "max_m_s", "time_s"], rows)
    print(f"\nbraking points ({len(res.braking_zones)} zones)")
    rows = [[str(z.index), _fmt(z.s_start_m), z.corner, _fmt(z.before_corner_m), _fmt(z.length_m),
             _fmt(z.v_start_m_s), _fmt(z.v_end_m_s)] for z in res.braking_zones]
    _print_table(["zone", "brake_at_m", "corner", "before_entry_m", "length_m", "v_from_m_s",
                  "v_to_m_s"], rows)


def _cmd_qss(args) -> int:
    from fs_lap_env.solvers.qss_grid import solve_qss

    res = solve_qss(args.track, args.vehicle, start=args.start, resolution_m=args.resolution)
    if args.plot:
        from fs_lap_env.report.render import plot_qss

        with write_output(args.plot) as scratch:
            plot_qss(res, scratch)
    if args.json:
        out = res.to_dict()
        if args.plot:
            out["plot"] = str(args.plot)
        print(json.dumps(out, indent=2))
    else:
        print_qss_report(res)
        if args.plot:
            print(f"\nplot written to {args.plot}")
    return 0


def _cmd_tracks(args) -> int:
    from fs_lap_env.models.track import load_track, track_names

    rows = []
    for name in track_names():
        tr = load_track(name)
        rows.append([name, f"{tr.length_m:.1f}", str(len(tr.sections)), "closed" if tr.closed else "open",
                     tr.default_start, _fmt(tr.min_radius_m), tr.description or tr.source])
    if args.json:
        print(json.dumps([dict(zip(["name", "length_m", "sections", "layout", "start", "min_radius_m",
                                    "description"], r)) for r in rows], indent=2))
    else:
        _print_table(["track", "length_m", "sections", "layout", "start", "min_radius_m", "description"],
                     rows)
    return 0


def _cmd_vehicles(args) -> int:
    from fs_lap_env.models.vehicle import load_vehicle, preset_names

    rows = []
    for name in preset_names():
        v = load_vehicle(name)
        rows.append([name, f"{v.mass_kg:g}", f"{v.top_speed():.1f}", _fmt(v.critical_radius_m, 1),
                     v.description])
    if args.json:
        print(json.dumps([dict(zip(["name", "mass_kg", "top_speed_m_s", "critical_radius_m",
                                    "description"], r)) for r in rows], indent=2))
    else:
        _print_table(["vehicle", "mass_kg", "top_speed_m_s", "R_crit_m", "description"], rows)
    return 0


def _add_core_commands(commands: CommandRegistry) -> None:
    q = commands.add_parser("qss", handler=_cmd_qss,
                            help="solve the QSS lap: lap time, segment table, braking points")
    q.add_argument("--track", default="fb2020_endurance", help="shipped track name or a track file")
    q.add_argument("--vehicle", default="ojaswat2020", help="vehicle preset name or a YAML file")
    q.add_argument("--start", choices=["standing", "flying"], default=None,
                   help="standing (v=0) or flying (periodic) lap; default: the track's")
    # (the solver's MIN_RESOLUTION_M … MAX_RESOLUTION_M, without importing it for --help; tested)
    q.add_argument("--resolution", type=bounded_float(1e-3, 5.0, unit="m"), default=0.05, metavar="M",
                   help="grid spacing in metres, 0.001 … 5 (default 0.05)")
    q.add_argument("--plot", type=output_file(*PLOT_SUFFIXES), metavar="FILE.png",
                   help="write speed against distance to a figure (" + ", ".join(PLOT_SUFFIXES) + ")")
    q.add_argument("--json", action="store_true", help="print machine-readable results")

    t = commands.add_parser("tracks", handler=_cmd_tracks,
                            help="list the shipped tracks; `tracks generate` makes a new one")
    t.add_argument("--json", action="store_true")
    v = commands.add_parser("vehicles", handler=_cmd_vehicles, help="list the vehicle presets")
    v.add_argument("--json", action="store_true")


#: Modules that add commands; each defines ``add_parser(commands: CommandRegistry)``
#: (see ``fs_lap_env.cli.common``). A new command is one entry here.
COMMAND_MODULES: tuple[str, ...] = (
    "fs_lap_env.cli.agents",
    "fs_lap_env.cli.tracks",
    "fs_lap_env.cli.energy",
    "fs_lap_env.cli.endurance",
    "fs_lap_env.cli.benchmark",
    "fs_lap_env.cli.sweep",
)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="fs-lap", description=__doc__.splitlines()[0])
    commands = CommandRegistry(parser.add_subparsers(dest="command", required=True, parser_class=Parser))
    _add_core_commands(commands)
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:  # an optional dependency (the RL extras) is missing
            if (exc.name or "").startswith("fs_lap_env"):
                raise
            continue
        module.add_parser(commands)
    return parser


# ---------------------------------------------------------------- the one error handler

def _say(message: str) -> None:
    """One line on stderr (never raises: stderr may be closed too)."""
    try:
        print(f"fs-lap: {message}".translate(_ONE_LINE), file=sys.stderr, flush=True)
    except (OSError, ValueError, AttributeError):
        pass


_ONE_LINE = {ord("\n"): " ", ord("\r"): " "}
_STDOUT_ERRNOS = {errno.EPIPE, errno.ENOSPC, errno.EIO, errno.EBADF, errno.EDQUOT, errno.EFBIG}


def _detach_stdout() -> None:
    """After a failed write to stdout: point it at /dev/null so the exit flush cannot fail again."""
    try:
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)
    except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
        pass


def _os_error_line(exc: OSError) -> str:
    reason = exc.strerror or str(exc) or type(exc).__name__
    if exc.filename is not None:
        target = f"{exc.filename}" + (f" -> {exc.filename2}" if exc.filename2 else "")
        return f"error: {target}: {reason}"
    return f"error: {reason}"


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``fs-lap``; returns the exit status.

    0 done; 1 the command ran but its result is a failure (an agent that did not finish the lap);
    2 bad input, a file that cannot be written, or stdout closed or full (one line on stderr);
    3 an internal error (a bug: one line; ``FS_LAP_TRACEBACK=1`` shows the traceback); 130 interrupted.
    """
    if sys.stdout is None:  # started with stdout closed (`fs-lap tracks >&-`)
        _say("error: stdout is closed; nothing can be printed")
        return 2
    try:
        args = build_parser().parse_args(argv)
        status = int(args.func(args) or 0)
        sys.stdout.flush()  # a full or closed stdout fails here, not silently at exit
        return status
    except SystemExit as exc:  # argparse: --help (0) or a bad argument (2, message already printed)
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    except InputError as exc:
        _say(f"error: {exc}")
        return 2
    except OSError as exc:
        if exc.filename is None and (isinstance(exc, BrokenPipeError) or exc.errno in _STDOUT_ERRNOS):
            _detach_stdout()
            why = "closed (broken pipe)" if isinstance(exc, BrokenPipeError) else (exc.strerror or str(exc))
            _say(f"error: cannot write to stdout: {why}")
        else:
            _say(_os_error_line(exc))
        return 2
    except MemoryError:
        _say("error: out of memory (a finer resolution or a longer run than this machine holds)")
        return 2
    except KeyboardInterrupt:
        _say("interrupted")
        return 130
    except Exception as exc:
        if os.environ.get("FS_LAP_TRACEBACK"):
            raise
        _say(f"internal error (please report it; FS_LAP_TRACEBACK=1 shows the traceback): "
             f"{type(exc).__name__}: {exc}")
        return 3


if __name__ == "__main__":
    sys.exit(main())
