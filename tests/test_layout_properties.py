"""Issue 22 §1: every command that takes ``--track`` works on every track that solves — hypothesis
draws smooth closed centre lines (figure-eights, tight hairpins, long straights, the start line
anywhere, so braking zones run over it) and drives each baseline through ``fs-lap evaluate``,
``compare`` and ``benchmark --tracks`` in-process."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, reject, settings
from hypothesis import strategies as st

from conftest import write
from fs_lap_env.cli.main import main as cli_main
from fs_lap_env.errors import InputError
from fs_lap_env.models.track import load_track
from fs_lap_env.solvers.qss_grid import solve_qss

BASELINES = ("qss-reference", "cautious", "random")
POINT_SPACING_M = 2.0


def _resample(xy: np.ndarray) -> np.ndarray:
    """Points every ~POINT_SPACING_M along a densely drawn closed curve."""
    ring = np.vstack([xy, xy[:1]])
    arc = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(ring, axis=0).T))))
    at = np.linspace(0.0, arc[-1], max(12, int(arc[-1] / POINT_SPACING_M)), endpoint=False)
    return np.column_stack([np.interp(at, arc, ring[:, 0]), np.interp(at, arc, ring[:, 1])])


def stadium(radius_m: float, straight_m: float) -> np.ndarray:
    """Two straights joined by half circles: a hairpin at each end (smoothed by the loader)."""
    n_arc = max(40, int(math.pi * radius_m / 0.2))
    th = np.linspace(-0.5 * math.pi, 0.5 * math.pi, n_arc, endpoint=False)
    right = np.column_stack([straight_m / 2 + radius_m * np.cos(th), radius_m * np.sin(th)])
    left = np.column_stack([-straight_m / 2 - radius_m * np.cos(th), -radius_m * np.sin(th)])
    n_st = max(2, int(straight_m / 0.2))
    top = np.column_stack([np.linspace(straight_m / 2, -straight_m / 2, n_st, endpoint=False),
                           np.full(n_st, radius_m)])
    bottom = np.column_stack([np.linspace(-straight_m / 2, straight_m / 2, n_st, endpoint=False),
                              np.full(n_st, -radius_m)])
    return np.vstack([bottom, right, top, left])


def figure_eight(half_length_m: float, aspect: float) -> np.ndarray:
    th = np.linspace(0.0, 2 * math.pi, 2000, endpoint=False)
    return np.column_stack([half_length_m * np.sin(th), aspect * half_length_m * np.sin(2 * th)])


def wobbly_loop(radius_m: float, amplitudes: list[float], phase: float) -> np.ndarray:
    th = np.linspace(0.0, 2 * math.pi, 2000, endpoint=False)
    r = radius_m * (1.0 + sum(a * np.cos((k + 2) * th + phase * (k + 1)) for k, a in enumerate(amplitudes)))
    return np.column_stack([r * np.cos(th), r * np.sin(th)])


shapes = st.one_of(
    st.builds(stadium, st.floats(4.0, 25.0), st.floats(0.0, 250.0)),
    st.builds(figure_eight, st.floats(40.0, 110.0), st.floats(0.35, 0.7)),
    st.builds(wobbly_loop, st.floats(40.0, 90.0), st.lists(st.floats(-0.08, 0.08), min_size=1, max_size=3),
              st.floats(0.0, 2 * math.pi)),
)


@pytest.mark.slow
@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                 HealthCheck.filter_too_much])
@given(shape=shapes, start_fraction=st.floats(0.0, 1.0), reverse=st.booleans())
def test_every_command_runs_every_baseline_on_random_closed_centre_lines(tmp_path_factory, capsys, shape,
                                                                         start_fraction, reverse):
    xy = _resample(shape)
    xy = np.roll(xy, -int(start_fraction * len(xy)), axis=0)
    if reverse:
        xy = xy[::-1]
    folder = tmp_path_factory.mktemp("tracks")
    path = write(folder / "line.csv", "x_m,y_m\n" + "".join(f"{x:.6f},{y:.6f}\n" for x, y in xy))
    try:
        track = load_track(path)
        solve_qss(track, "ojaswat2020", resolution_m=0.5)
    except InputError:
        reject()  # a track that does not solve (e.g. tighter than the car turns) is not in scope
    capsys.readouterr()
    for agent in BASELINES:
        status = cli_main(["evaluate", "--agent", agent, "--track", str(path), "--json"])
        out = capsys.readouterr()
        assert status in (0, 1), out.err
        record = json.loads(out.out)
        assert isinstance(record, dict)
        cmp_json = folder / f"cmp_{agent}.json"
        status = cli_main(["compare", "--agent", agent, "--track", str(path), "--json", str(cmp_json)])
        out = capsys.readouterr()
        assert status in (0, 1), out.err
        cmp = json.loads(cmp_json.read_text())
        assert cmp["qss_lap_time_s"] > 0
        for zone in cmp["braking_zones"]:
            assert zone["qss_apex_m_s"] is not None and zone["qss_apex_m_s"] > 0
        bench_json = folder / f"bench_{agent}.json"
        status = cli_main(["benchmark", "--agent", agent, "--tracks", str(folder), "--json", str(bench_json),
                           "--quiet"])
        out = capsys.readouterr()
        assert status in (0, 1), out.err
        rows = json.loads(bench_json.read_text())["tracks"]
        assert [r["track"] for r in rows] == ["line"]
        if agent == "qss-reference":
            assert rows[0]["finished"] and rows[0]["ratio_to_qss"] >= 1.0 - 1e-9
