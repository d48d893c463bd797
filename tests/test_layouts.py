"""Issue 22 §1: real layouts — closed centre lines (figure-eights), curvature CSVs, the generator's CSV
export, cone maps, braking zones over the start line, ``tracks import`` and ``benchmark --tracks``."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml

from conftest import assert_one_line, circle_xy, write
from fs_lap_env.cli.main import main as cli_main
from fs_lap_env.errors import InputError
from fs_lap_env.models import cones
from fs_lap_env.models.track import load_cone_file, load_track, track_from_centreline, track_from_segments
from fs_lap_env.models.track_gen import generate_layout, sample_centreline, write_track
from fs_lap_env.report.analysis import compare_lap
from fs_lap_env.solvers.qss_grid import lap_time, solve_qss

CONSISTENT = "ojaswat2020_consistent"


def lemniscate(n: int = 120, a_m: float = 100.0) -> np.ndarray:
    th = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([a_m * np.sin(th), 0.5 * a_m * np.sin(2 * th)])


# ---------------------------------------------------------------------------
# Closed centre lines
# ---------------------------------------------------------------------------


def test_figure_eight_loads_and_solves(tmp_path):
    xy = lemniscate()
    path = write(tmp_path / "eight.csv", "x_m,y_m\n" + "".join(f"{x:.9f},{y:.9f}\n" for x, y in xy))
    track = load_track(path)
    assert track.closed
    # it turns as far left as right: net turning 0
    assert abs(float(np.sum(track.piece_kappa * np.diff(track.piece_s_m)))) < 1e-2
    steps = np.hypot(*np.diff(np.vstack([xy, xy[:1]]), axis=0).T)
    assert track.length_m == pytest.approx(steps.sum(), rel=2e-3)
    assert math.isfinite(lap_time(track, CONSISTENT, resolution_m=0.5))


def test_closed_line_going_round_twice_is_refused():
    twice = np.vstack([circle_xy(40.0, 60), circle_xy(40.5, 60)])
    with pytest.raises(InputError, match=r"720\.0°.*more than once") as err:
        track_from_centreline("twice", twice)
    assert_one_line(str(err.value))


def test_open_ended_line_called_closed_is_refused(tmp_path):
    th = np.linspace(0.0, 1.5 * np.pi, 60)  # three quarters of a circle
    xy = np.column_stack([50 * np.cos(th), 50 * np.sin(th)])
    path = write(tmp_path / "u.csv", "x_m,y_m\n" + "".join(f"{x},{y}\n" for x, y in xy))
    words = r"u.csv: the ends of the closed centre line are .* apart.*_open.csv"
    with pytest.raises(InputError, match=words) as err:
        load_track(path)
    assert_one_line(str(err.value))
    # the same points as an open run load
    assert not load_track(write(tmp_path / "u_open.csv", path.read_text())).closed


# ---------------------------------------------------------------------------
# Curvature column and the generator's CSV export
# ---------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["autocross", "endurance"])
def test_generated_csv_laps_as_its_yaml(tmp_path, kind):
    for seed in (0, 3, 11, 40):
        lay = generate_layout(seed, kind)
        csv_track = load_track(write_track(lay, tmp_path / f"{kind}{seed}.csv"))
        yaml_track = load_track(write_track(lay, tmp_path / f"{kind}{seed}.yaml"))
        assert csv_track.length_m == pytest.approx(yaml_track.length_m, rel=1e-6)
        assert csv_track.min_radius_m == pytest.approx(yaml_track.min_radius_m, rel=1e-6)
        assert csv_track.min_radius_m >= 2.5  # the consistent car's minimum turning radius
        t_csv = lap_time(csv_track, CONSISTENT, resolution_m=0.25)
        t_yaml = lap_time(yaml_track, CONSISTENT, resolution_m=0.25)
        assert t_csv == pytest.approx(t_yaml, rel=1e-4)


def test_curvature_that_does_not_match_the_points_is_refused(tmp_path):
    xy = circle_xy(20.0, 40)
    text = "x_m,y_m,kappa_radpm\n" + "".join(f"{x},{y},{0.1}\n" for x, y in xy)  # 1/10, not 1/20
    with pytest.raises(InputError, match=r"kappa_radpm.*kink") as err:
        load_track(write(tmp_path / "k.csv", text))
    assert_one_line(str(err.value))
    good = "x_m,y_m,kappa_radpm\n" + "".join(f"{x:.17g},{y:.17g},{1 / 20.0}\n" for x, y in xy)
    track = load_track(write(tmp_path / "good.csv", good))
    np.testing.assert_allclose(track.piece_kappa, 1 / 20.0)
    assert track.length_m == pytest.approx(2 * math.pi * 20.0, rel=1e-12)


# ---------------------------------------------------------------------------
# Cone maps
# ---------------------------------------------------------------------------

OVAL = [{"type": "straight", "length_m": 40.0}, {"type": "arc", "radius_m": 10.0, "length_m": 10 * math.pi,
                                                  "turn": "left"},
        {"type": "straight", "length_m": 40.0}, {"type": "arc", "radius_m": 10.0, "length_m": 10 * math.pi,
                                                  "turn": "left"}]
HALF_WIDTH_M = 1.5
CENTRE_TOL_M = 0.1  # recovered centre line: every point this close to the true one
WIDTH_TOL_M = 0.05  # recovered half widths
TRACK_TOL_M = 0.2  # the smoothed track's centre line (it rounds the curvature jumps of straight-arc joins)


def _cone_files(tmp_path, segments, name, seed=0):
    """A layout's cones as a cones_left/right YAML (in order) and as a shuffled tag,x,y CSV."""
    xy, _ = sample_centreline(segments, 0.05)
    left, right = cones.place_cones(xy, HALF_WIDTH_M, 3.0)
    start = [(-0.5, 2.0), (0.5, 2.0), (-0.5, -2.0), (0.5, -2.0)]
    doc = {"cones_left": left.tolist(), "cones_right": right.tolist(), "cones_orange": [],
           "cones_orange_big": [list(p) for p in start], "starting_pose_front_wing": [0.0, 0.0, 0.0]}
    yml = write(tmp_path / f"{name}.yaml", yaml.safe_dump(doc))
    rows = ([("blue", *p) for p in left] + [("yellow", *p) for p in right]
            + [("big_orange", *p) for p in start])
    order = np.random.default_rng(seed).permutation(len(rows))
    text = "tag,x,y,direction,x_variance,y_variance,xy_covariance\n" + "".join(
        f"{rows[i][0]},{rows[i][1]:.4f},{rows[i][2]:.4f},0.0,0.01,0.01,0.0\n" for i in order)
    return xy, yml, write(tmp_path / f"{name}.csv", text)


def _distance_to(points, line):
    d = np.hypot(points[:, None, 0] - line[None, :, 0], points[:, None, 1] - line[None, :, 1])
    return d.min(axis=1)


@pytest.mark.parametrize("segments", [OVAL, pytest.param("autocross", marks=pytest.mark.slow)],
                         ids=["oval", "autocross-7"])
def test_cone_map_recovers_centre_line_and_widths(tmp_path, segments):
    if segments == "autocross":
        segments = [dict(s) for s in generate_layout(7, "autocross").segments]
    truth, yml, csv_path = _cone_files(tmp_path, segments, "map")
    for path in (yml, csv_path):
        data = yaml.safe_load(path.read_text()) if path.suffix == ".yaml" else None
        line, track = load_cone_file(path, data)
        assert _distance_to(line.xy_m, truth).max() < CENTRE_TOL_M
        assert np.abs(line.w_left_m - HALF_WIDTH_M).max() < WIDTH_TOL_M
        assert np.abs(line.w_right_m - HALF_WIDTH_M).max() < WIDTH_TOL_M
        assert _distance_to(track.geometry(), truth).max() < TRACK_TOL_M
        true_length = sum(s["length_m"] for s in segments)
        assert track.length_m == pytest.approx(true_length, rel=5e-3)
        # starts at the start line, heading +x (blue on the left)
        assert np.hypot(*track.geometry()[0]) < 0.5
        assert track.geometry()[3][0] > track.geometry()[0][0]


def test_shuffled_cone_csv_gives_the_same_track(tmp_path):
    _, yml, csv_a = _cone_files(tmp_path, OVAL, "a", seed=1)
    _, _, csv_b = _cone_files(tmp_path, OVAL, "b", seed=2)
    a, b, ordered = load_track(csv_a), load_track(csv_b), load_track(yml)
    np.testing.assert_allclose(a.piece_s_m, b.piece_s_m, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.piece_kappa, b.piece_kappa, rtol=0, atol=1e-9)
    assert a.length_m == pytest.approx(ordered.length_m, rel=1e-4)


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("tag,x,y\nblue,0,1\npurple,1,1\n", ["row 3", "tag", "purple"]),
        ("tag,x,y\nblue,0,one\n", ["row 2", "field 'y'", "not a number"]),
        ("tag,x,y\nblue,0,1\nblue,3,1\nyellow,0,-1\n", ["at least 4 left (blue) cones"]),
    ],
)
def test_bad_cone_csv_is_one_line(tmp_path, text, words):
    path = write(tmp_path / "bad.csv", text)
    with pytest.raises(InputError) as err:
        load_track(path)
    for w in words:
        assert w in str(err.value)
    assert_one_line(str(err.value))


def test_open_cone_map_is_refused(tmp_path):
    doc = {"cones_left": [[x, 1.5] for x in range(0, 80, 4)],
           "cones_right": [[x, -1.5] for x in range(0, 80, 4)]}
    with pytest.raises(InputError, match="do not close the loop") as err:
        load_track(write(tmp_path / "accel.yaml", yaml.safe_dump(doc)))
    assert_one_line(str(err.value))


def test_shipped_cone_map_example_loads():
    track = load_track("cone_map_example")
    assert track.closed and 900 < track.length_m < 1000
    assert track.min_radius_m >= 2.5


@pytest.mark.slow
def test_tracks_import_writes_csv_and_yaml_that_load_the_same(tmp_path, capsys):
    _, _, csv_path = _cone_files(tmp_path, OVAL, "oval")
    direct = load_track(csv_path)
    for out in (tmp_path / "o.csv", tmp_path / "o.yaml"):
        png = tmp_path / f"{out.stem}{out.suffix[1:]}.png"
        argv = ["tracks", "import", str(csv_path), "--out", str(out), "--plot", str(png), "--json"]
        assert cli_main(argv) == 0
        summary = json.loads(capsys.readouterr().out)
        assert summary["left_cones"] > 0 and png.stat().st_size > 0
        back = load_track(out)
        assert back.length_m == pytest.approx(direct.length_m, rel=1e-5)
        assert lap_time(back, CONSISTENT, resolution_m=0.5) == pytest.approx(
            lap_time(direct, CONSISTENT, resolution_m=0.5), rel=1e-4)
    status = cli_main(["tracks", "import", str(tmp_path / "o.csv"), "--out", str(tmp_path / "x.csv")])
    assert status == 2
    assert "not a cone map" in capsys.readouterr().err


# ---------------------------------------------------------------------------
# Braking zone at the start line (report/analysis.py compare_lap)
# ---------------------------------------------------------------------------


def test_compare_lap_with_a_braking_zone_ending_at_the_start_line():
    segs = [dict(s) for s in generate_layout(1, "autocross").segments]
    k = next(i for i, s in enumerate(segs) if s["type"] == "arc" and s["radius_m"] < 5)
    track = track_from_segments("rotated", segs[k:] + segs[:k])  # the lap starts at a hairpin's entry
    qss = solve_qss(track, CONSISTENT, resolution_m=0.05)
    last = qss.braking_zones[-1]
    assert last.s_end_m == pytest.approx(track.length_m)  # braking ends at the line, the corner after it
    trace = {"s_m": qss.s_m, "v_m_s": qss.v_m_s, "t_s": qss.t_s, "pedal": np.zeros(len(qss.s_m) - 1)}
    cmp = compare_lap(qss, trace, True)
    row = cmp.zones[-1]
    first = track.sections[0]
    window = qss.s_m <= first.s_end_m + 1e-9
    assert row.qss_apex_m_s == pytest.approx(float(qss.v_m_s[window].min()))
    # the QSS's own trace compared with itself: the same apex, no time lost in any zone
    assert row.agent_apex_m_s == pytest.approx(row.qss_apex_m_s, abs=1e-9)
    assert all(abs(z.time_lost_s) < 1e-9 for z in cmp.zones)


# ---------------------------------------------------------------------------
# fs-lap benchmark --tracks DIR
# ---------------------------------------------------------------------------


@pytest.mark.slow
def test_benchmark_over_a_folder_of_user_tracks(tmp_path, capsys):
    folder = tmp_path / "mine"
    _cone_files(folder, OVAL, "cone_oval")
    (folder / "cone_oval.yaml").unlink()
    xy = lemniscate(100, 60.0)
    write(folder / "eight.csv", "x_m,y_m\n" + "".join(f"{x:.9f},{y:.9f}\n" for x, y in xy))
    write(folder / "notes.txt", "not a track")
    out = tmp_path / "b.json"
    status = cli_main(["benchmark", "--agent", "qss-reference", "--tracks", str(folder), "--json", str(out),
                       "--quiet"])
    text = capsys.readouterr().out
    assert status == 0
    res = json.loads(out.read_text())
    assert [r["track"] for r in res["tracks"]] == ["cone_oval", "eight"]
    assert all(r["finished"] and r["file"].startswith(str(folder)) for r in res["tracks"])
    assert res["summary"]["tracks"] == 2 and res["summary"]["finish_rate"] == 1.0
    assert "cone_oval" in text and "eight" in text and "all" in text
    assert cli_main(["benchmark", "--agent", "qss-reference", "--tracks", str(tmp_path / "none")]) == 2
    assert "track folder not found" in capsys.readouterr().err
    write(folder / "broken.csv", "x_m,y_m\n0,0\n1,1\n")
    assert cli_main(["benchmark", "--agent", "qss-reference", "--tracks", str(folder), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "broken.csv" in err and "at least 6 points" in err and len(err.strip().splitlines()) == 1


def test_pentagram_goes_round_twice_and_is_refused():
    # a five-pointed star drawn in one stroke: every corner turns 144° (not a reversal), 720° net
    th = np.arange(5) * 4 * math.pi / 5
    corners = np.column_stack([50 * np.cos(th), 50 * np.sin(th)])
    pts = np.vstack([np.linspace(corners[i], corners[(i + 1) % 5], 8, endpoint=False) for i in range(5)])
    with pytest.raises(InputError, match=r"turns 720\.0°") as err:
        track_from_centreline("star", pts)
    assert_one_line(str(err.value))


def test_cone_yaml_with_sides_swapped_is_refused(tmp_path):
    _, yml, _ = _cone_files(tmp_path, OVAL, "oval")
    doc = yaml.safe_load(yml.read_text())
    doc["cones_left"], doc["cones_right"] = doc["cones_right"], doc["cones_left"]
    with pytest.raises(InputError, match=r"swapped.yaml: the left \(blue\) cones lie on the right") as err:
        load_track(write(tmp_path / "swapped.yaml", yaml.safe_dump(doc)))
    assert_one_line(str(err.value))


def test_a_spline_loaded_track_written_as_csv_loads_back_to_the_same_pieces(tmp_path):
    """``write_track`` of a Track built from a bare centre line (here the shipped cone map, loaded
    through the smoothing spline) writes its piece boundaries with each piece's curvature: the file
    loads to the same pieces (same count, tightest radius, length and lap), not to a new spline."""
    from fs_lap_env.solvers.qss_grid import lap_time

    track = load_track("cone_map_example")
    again = load_track(str(write_track(track, tmp_path / "again.csv")))
    assert len(again.piece_kappa) == len(track.piece_kappa)
    assert np.abs(again.piece_kappa).max() == pytest.approx(np.abs(track.piece_kappa).max(), rel=1e-6)
    assert again.piece_s_m[-1] == pytest.approx(track.piece_s_m[-1], rel=1e-5)
    car = "ojaswat2020_consistent"
    assert lap_time(again, car) == pytest.approx(lap_time(track, car), rel=1e-5)


def test_benchmark_refuses_a_suite_beside_a_tracks_folder(tmp_path, capsys):
    """``--suite`` and ``--tracks`` choose the tracks two ways: both at once is one line and exit 2,
    before any lap is driven (the suite was silently ignored)."""
    assert cli_main(["benchmark", "--agent", "qss-reference", "--suite", "smoke", "--tracks",
                     str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert_one_line(err.strip())
    assert "--suite smoke" in err and "--tracks" in err


@pytest.mark.parametrize("pose", [[float("nan"), 0.0, 0.0], [True, 0.0], ["0", 0.0], 5.0])
def test_cone_yaml_with_a_bad_starting_pose_is_refused(tmp_path, pose):
    """A starting pose that is not finite numbers is refused in one line, naming the field (a NaN
    pose silently moved the start to the first centre point)."""
    _, yml, _ = _cone_files(tmp_path, OVAL, "oval")
    doc = yaml.safe_load(yml.read_text())
    doc["starting_pose_front_wing"] = pose
    with pytest.raises(InputError, match="starting_pose_front_wing") as err:
        load_track(write(tmp_path / "bad_pose.yaml", yaml.safe_dump(doc)))
    assert_one_line(str(err.value))


def test_benchmark_folder_checks_every_file_against_the_settings_before_any_lap(tmp_path):
    """A folder whose second file is an open run, benchmarked with two-lap settings, is refused before
    the first file's lap is driven (the refusal came only when the benchmark reached that file)."""
    from fs_lap_env.rl.agents import QSSReferenceAgent
    from fs_lap_env.rl.benchmark import run_benchmark

    folder = tmp_path / "mine"
    xy = lemniscate(100, 60.0)
    write(folder / "a_eight.csv", "x_m,y_m\n" + "".join(f"{x:.9f},{y:.9f}\n" for x, y in xy))
    write(folder / "b_straight_open.csv", "x_m,y_m\n" + "".join(f"{5.0 * i:.3f},0\n" for i in range(40)))
    driven = []
    with pytest.raises(InputError, match="laps") as err:
        run_benchmark(QSSReferenceAgent, {"laps": 2}, "qss-reference", progress=driven.append,
                      tracks_dir=folder)
    assert_one_line(str(err.value))
    assert driven == []
