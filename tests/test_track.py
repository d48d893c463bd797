"""Tracks: the paper's table, the FS event tracks, file validation and centre-line import."""

from __future__ import annotations

import math
import string

import numpy as np
import pytest
import yaml
from conftest import arc, assert_one_line, circle_xy, paper_vlim, straight, write
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fs_lap_env.errors import InputError
from fs_lap_env.models.track import (
    Track,
    load_centreline_file,
    load_track,
    read_centreline_csv,
    track_from_centreline,
    track_from_segments,
    track_names,
)
from fs_lap_env.solvers.qss_grid import solve_qss

# The paper's Fig. 9 table: name, actual radius (m, 0 for a straight), actual length (m).
PAPER_TABLE = [
    ("S1", 0, 410.5337), ("C1", 8.59614, 10.73762), ("C2", 52.65325, 51.53907),
    ("C3", 14.38985, 23.55629), ("C4", 10.06912, 12.40322), ("S2", 0, 95.18828),
    ("C5", 18.71436, 10.31461), ("C6", 7.523511, 12.2106), ("C7", 17.57374, 22.56676),
    ("S3", 0, 45.53386), ("C8", 19.99849, 15.73819), ("C9", 34.0031, 21.69808),
    ("S4", 0, 29.03275), ("C10", 53.94116, 39.06409), ("S5", 0, 59.11546),
    ("C11", 23.70737, 16.67107), ("C12", 21.05223, 22.42701), ("C13", 3.032821, 9.661215),
    ("C14", 5.302716, 8.985157), ("C15", 8.154247, 8.014503), ("C16", 19.88141, 23.59784),
    ("C17", 8.28266, 10.11444), ("C18", 5.604865, 8.259999), ("C19", 5.1868, 8.547041),
    ("C20", 12.34656, 11.04355), ("C21", 3.909053, 13.44563),
]

# ---------------------------------------------------------------------------
# Shipped tracks
# ---------------------------------------------------------------------------


def test_shipped_tracks_are_listed():
    assert {"fb2020_endurance", "acceleration", "skidpad"} <= set(track_names())


@pytest.mark.parametrize("name", track_names())
def test_every_shipped_track_loads_and_solves(name, paper_car, consistent_car):
    track = load_track(name)
    assert track.name == name
    assert math.isfinite(track.length_m) and track.length_m > 0
    assert np.all(np.diff(track.piece_s_m) > 0) and np.all(np.isfinite(track.piece_kappa))
    assert track.min_radius_m >= paper_car.min_turn_radius_m
    for car in (paper_car, consistent_car):
        res = solve_qss(track, car, resolution_m=0.5)
        assert res.start == track.default_start
        assert math.isfinite(res.lap_time_s) and res.lap_time_s > 0


def test_fb2020_is_the_papers_table():
    track = load_track("fb2020_endurance")
    assert len(track.sections) == 26
    assert [s.name for s in track.sections] == [row[0] for row in PAPER_TABLE]
    for sec, (name, radius, length) in zip(track.sections, PAPER_TABLE):
        assert sec.kind == ("straight" if name.startswith("S") else "arc"), name
        assert sec.length_m == pytest.approx(length, abs=1e-9), name
        if radius:
            assert sec.radius_m == radius, name
        else:
            assert sec.radius_m == math.inf, name
    assert track.length_m == pytest.approx(1000.0, abs=1e-4)
    assert track.closed and track.default_start == "flying"
    # spot checks as printed
    by_name = {s.name: s for s in track.sections}
    assert by_name["C13"].radius_m == 3.032821
    assert by_name["C21"].radius_m == 3.909053
    assert by_name["S1"].length_m == pytest.approx(410.5337, abs=1e-12)
    assert track.min_radius_m == pytest.approx(3.032821)
    # the table has no turn directions: no top-down geometry is invented
    assert track.geometry() is None


def test_acceleration_track():
    track = load_track("acceleration")
    assert track.length_m == 75.0
    assert not track.closed and track.default_start == "standing"
    assert [s.kind for s in track.sections] == ["straight"]
    assert track.min_radius_m == math.inf


def test_skidpad_track():
    track = load_track("skidpad")
    r = 15.25 / 2 + 3.0 / 2  # FS rules: inner diameter 15.25 m, 3 m wide
    assert r == 9.125
    assert track.closed and track.default_start == "flying"
    assert len(track.sections) == 1 and track.sections[0].kind == "arc"
    assert track.sections[0].radius_m == 9.125
    assert track.length_m == pytest.approx(2 * math.pi * r, rel=1e-9)
    # turn direction known: the geometry closes on itself into a circle of radius r
    xy = track.geometry(0.05)
    assert np.hypot(*(xy[-1] - xy[0])) < 1e-6
    centre = xy.mean(axis=0)
    np.testing.assert_allclose(np.hypot(*(xy - centre).T), r, rtol=1e-3)


def test_track_lookup_and_grid():
    track = load_track("fb2020_endurance")
    assert track.section_at(0.0).name == "S1"
    assert track.section_at(410.5337 + 1.0).name == "C1"
    assert track.section_at(999.99).name == "C21"
    assert track.section_at(1000.0 + 5.0).name == "S1"  # wraps on a closed track
    s, kappa, piece = track.grid(0.7)
    assert s[0] == 0.0 and s[-1] == track.length_m
    assert np.all(np.diff(s) > 0) and np.all(np.diff(s) <= 0.7 + 1e-9)
    # every piece boundary is a node, and each interval carries its piece's curvature
    assert set(track.piece_s_m).issubset(set(s))
    np.testing.assert_array_equal(kappa, track.piece_kappa[piece])
    with pytest.raises(InputError):
        track.grid(0.0)
    with pytest.raises(InputError):
        track.grid(float("nan"))


def test_segment_defaults_and_turns():
    track = track_from_segments("t", [straight(10), arc(20, 5, turn="right"), arc(30, 5), straight(2)])
    assert [s.name for s in track.sections] == ["S1", "C1", "C2", "S2"]
    np.testing.assert_allclose(track.piece_kappa, [0.0, -1 / 20, 1 / 30, 0.0])
    assert not track.directions_known  # C2 has no turn given
    assert track.length_m == 22.0


def test_toml_and_yaml_give_the_same_track(tmp_path):
    y = write(tmp_path / "t.yaml", "name: t\nclosed: true\nsegments:\n"
              "  - {type: straight, length_m: 100.0}\n  - {type: arc, radius_m: 15.0, length_m: 30.0}\n")
    t = write(tmp_path / "t.toml", 'name = "t"\nclosed = true\n'
              '[[segments]]\ntype = "straight"\nlength_m = 100.0\n'
              '[[segments]]\ntype = "arc"\nradius_m = 15.0\nlength_m = 30.0\n')
    a, b = load_track(y), load_track(t)
    np.testing.assert_array_equal(a.piece_s_m, b.piece_s_m)
    np.testing.assert_array_equal(a.piece_kappa, b.piece_kappa)
    assert load_track(str(y)).length_m == 130.0


# ---------------------------------------------------------------------------
# Segment file validation: one line naming the file, the segment row and the field
# ---------------------------------------------------------------------------

GOOD_ROWS = [straight(50.0), arc(12.0, 20.0)]

# (id, bad third segment, words the message must contain)
BAD_SEGMENTS = [
    ("negative length", straight(-5.0), ["length_m"]),
    ("zero length", straight(0.0), ["length_m"]),
    ("nan length", straight(float("nan")), ["length_m"]),
    ("inf length", straight(float("inf")), ["length_m"]),
    ("string length", straight("long"), ["length_m"]),
    ("missing length", {"type": "straight"}, ["length_m"]),
    ("unknown key", {**straight(5.0), "lenght_m": 3.0}, ["lenght_m", "unknown key"]),
    ("arc without radius", {"type": "arc", "length_m": 5.0}, ["radius_m"]),
    ("straight with radius", {**straight(5.0), "radius_m": 10.0}, ["radius_m"]),
    ("negative radius", arc(-10.0, 5.0), ["radius_m"]),
    ("zero radius", arc(0.0, 5.0), ["radius_m"]),
    ("nan radius", arc(float("nan"), 5.0), ["radius_m"]),
    ("bad type", {"type": "spiral", "length_m": 5.0}, ["type"]),
    ("missing type", {"length_m": 5.0}, ["type"]),
    ("bad turn", arc(10.0, 5.0, turn="up"), ["turn"]),
    ("duplicate name", {**straight(5.0), "name": "S1"}, ["name", "S1"]),
]


def _toml_value(v) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, float) and math.isnan(v):
        return "nan"
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return repr(v)


def _yaml_value(v) -> str:
    if isinstance(v, float) and math.isnan(v):
        return ".nan"
    if isinstance(v, float) and math.isinf(v):
        return ".inf" if v > 0 else "-.inf"
    return yaml.safe_dump(v, default_flow_style=True).strip().removesuffix("...").strip()


def segment_file(path, rows, fmt, header="name: bad\nclosed: true\n"):
    if fmt == "yaml":
        body = header + "segments:\n" + "".join(
            "  - {" + ", ".join(f"{k}: {_yaml_value(v)}" for k, v in r.items()) + "}\n" for r in rows
        )
    else:
        body = 'name = "bad"\nclosed = true\n' + "".join(
            "[[segments]]\n" + "".join(f"{k} = {_toml_value(v)}\n" for k, v in r.items()) for r in rows
        )
    return write(path, body)


@pytest.mark.parametrize("fmt", ["yaml", "toml"])
@pytest.mark.parametrize(("bad", "words"), [b[1:] for b in BAD_SEGMENTS], ids=[b[0] for b in BAD_SEGMENTS])
def test_bad_segment_names_file_row_and_field(tmp_path, fmt, bad, words):
    rows = [{**GOOD_ROWS[0], "name": "S1"}, GOOD_ROWS[1], bad]
    path = segment_file(tmp_path / f"bad.{fmt}", rows, fmt)
    with pytest.raises(InputError) as err:
        load_track(path)
    msg = str(err.value)
    assert str(path) in msg
    assert "segment 3" in msg
    for w in words:
        assert w in msg
    assert_one_line(msg)


@pytest.mark.parametrize(
    ("name", "text", "words"),
    [
        ("unknown_top.yaml", "name: t\nlaps: 3\nsegments: [{type: straight, length_m: 5}]\n",
         ["laps", "unknown key"]),
        ("not_mapping.yaml", "- {type: straight, length_m: 5}\n", ["mapping"]),
        ("scalar.yaml", "just text\n", ["mapping"]),
        ("empty.yaml", "", ["mapping"]),
        ("syntax.yaml", "name: t\nsegments: [{type: straight, length_m: 5}\n", ["not valid YAML", "line"]),
        ("tabs.yaml", "name: t\n\tsegments: []\n", ["not valid YAML"]),
        ("syntax.toml", 'name = "t"\nsegments = [\n', ["not valid TOML"]),
        ("no_segments.yaml", "name: t\n", ["segments"]),
        ("empty_segments.yaml", "name: t\nsegments: []\n", ["segments"]),
        ("segments_mapping.yaml", "name: t\nsegments: {a: 1}\n", ["segments"]),
        ("segment_scalar.yaml", "name: t\nsegments: [{type: straight, length_m: 5}, 7]\n",
         ["segment 2", "mapping"]),
        ("bad_start.yaml", "name: t\nstart: sideways\nsegments: [{type: straight, length_m: 5}]\n",
         ["start"]),
        ("bad_closed.yaml", "name: t\nclosed: maybe\nsegments: [{type: straight, length_m: 5}]\n",
         ["closed"]),
        ("int_key.yaml", "name: t\n1: 2\nsegments: [{type: straight, length_m: 5}]\n", ["1"]),
        ("int_key_segment.yaml", "name: t\nsegments: [{type: straight, length_m: 5, 3: 4}]\n",
         ["segment 1", "3"]),
        ("binary.yaml", bytes(range(256)), ["cannot read"]),
        ("binary.toml", b"\xff\xfe\x00name", ["cannot read"]),
        ("overflow.yaml", "name: t\nsegments: [{type: straight, length_m: 1.0e308}, "
         "{type: straight, length_m: 1.0e308}]\n", ["segment 1", "length_m", "less than or equal to 100000"]),
        ("vanishing.yaml", "name: t\nsegments: [{type: straight, length_m: 400}, "
         "{type: straight, length_m: 1.0e-320}]\n", ["segment 2", "length_m"]),
        ("tiny_radius.yaml", "name: t\nsegments: [{type: arc, radius_m: 5.0e-324, length_m: 1}]\n",
         ["segment 1", "radius_m"]),
    ],
)
def test_bad_track_files(tmp_path, name, text, words):
    path = write(tmp_path / name, text)
    with pytest.raises(InputError) as err:
        load_track(path)
    msg = str(err.value)
    assert str(path) in msg
    for w in words:
        assert w in msg
    assert_one_line(msg)


def test_unknown_track_and_missing_file(tmp_path):
    with pytest.raises(InputError, match="unknown track 'monza'.*fb2020_endurance"):
        load_track("monza")
    with pytest.raises(InputError, match="not found"):
        load_track(tmp_path / "absent.yaml")
    (tmp_path / "dir.yaml").mkdir()
    with pytest.raises(InputError, match="cannot read"):
        load_track(tmp_path / "dir.yaml")


def test_segment_list_must_be_a_non_empty_list():
    for bad in ([], (), {}, "S1", 5, None):
        with pytest.raises(InputError, match="segments"):
            track_from_segments("t", bad)


def test_line_breaks_in_the_data_keep_the_message_on_one_line(tmp_path):
    for segments in ([{"\n": None}], [straight(5.0, name="a\nb"), straight(5.0, name="a\nb")],
                     [{"type": "arc\r\n", "length_m": 1.0}]):
        with pytest.raises(InputError) as err:
            track_from_segments("t", segments)
        assert_one_line(str(err.value))
    path = write(tmp_path / "key.yaml", 'name: t\nsegments: [{type: straight, length_m: 5, "x\\ny": 1}]\n')
    with pytest.raises(InputError) as err:
        load_track(path)
    assert_one_line(str(err.value))
    assert "segment 1" in str(err.value) and "x\\ny" in str(err.value)


def test_radius_below_the_cars_minimum_is_refused_at_solve(paper_car):
    assert paper_car.min_turn_radius_m == 2.5
    track = track_from_segments("tight", [straight(20.0), arc(2.0, 3.0, name="hairpin")])
    with pytest.raises(InputError) as err:
        solve_qss(track, paper_car)
    msg = str(err.value)
    assert "hairpin" in msg and "2.000" in msg and "2.5" in msg and "radius" in msg
    # exactly at the minimum is allowed
    ok = track_from_segments("ok", [straight(20.0), arc(2.5, 3.0)])
    assert solve_qss(ok, paper_car, resolution_m=0.5).lap_time_s > 0


def test_radius_below_minimum_from_a_file_names_the_file(tmp_path, paper_car):
    path = segment_file(tmp_path / "tight.yaml", [straight(20.0), arc(1.0, 3.0)], "yaml")
    with pytest.raises(InputError) as err:
        solve_qss(path, paper_car)
    assert str(path) in str(err.value) and "C1" in str(err.value)


# ---------------------------------------------------------------------------
# Property: garbage in gives a Track or an InputError, never anything else
# ---------------------------------------------------------------------------

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6), st.integers(),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
    st.sampled_from(["straight", "arc", "left", "right", "S1", "C1", ""]),
)
garbage = st.recursive(
    scalars,
    lambda kids: st.one_of(
        st.lists(kids, max_size=4),
        st.dictionaries(st.one_of(st.text(max_size=6), st.integers(0, 3)), kids, max_size=4),
    ),
    max_leaves=12,
)
# near-valid segments: the real keys with any values, sometimes an extra key
seg_keys = st.sampled_from(["type", "length_m", "radius_m", "turn", "name", "type", "length_m", "radius"])
near_segment = st.dictionaries(seg_keys, st.one_of(scalars, st.floats(0.001, 500)), max_size=5)
near_segments = st.lists(st.one_of(near_segment, garbage), max_size=5)


def _check_valid(track):
    assert isinstance(track, Track)
    assert math.isfinite(track.length_m) and track.length_m > 0
    assert np.all(np.diff(track.piece_s_m) > 0)
    assert np.all(np.isfinite(track.piece_kappa))
    assert len(track.sections) == len(track.piece_kappa)


@settings(max_examples=50, deadline=None)
@given(st.one_of(garbage, near_segments))
def test_garbage_segments_give_track_or_input_error(segments):
    try:
        track = track_from_segments("garbage", segments)
    except InputError as err:
        assert_one_line(str(err))
        return
    _check_valid(track)


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    st.one_of(
        garbage,
        st.fixed_dictionaries({"name": st.one_of(st.text(max_size=5), scalars), "segments": near_segments}),
        st.fixed_dictionaries({"segments": near_segments}, optional={"closed": scalars, "start": scalars,
                                                                    "extra": scalars}),
    )
)
def test_garbage_yaml_file_gives_track_or_input_error(tmp_path, data):
    path = tmp_path / "garbage.yaml"
    path.write_text(yaml.safe_dump(data))
    try:
        track = load_track(path)
    except InputError as err:
        assert str(path) in str(err)
        assert_one_line(str(err))
        return
    _check_valid(track)


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.text(alphabet=string.printable + "{}[]:-#\t", max_size=80), st.sampled_from(["yaml", "toml"]))
def test_garbage_text_file_gives_track_or_input_error(tmp_path, text, fmt):
    path = tmp_path / f"garbage.{fmt}"
    path.write_text(text)
    try:
        track = load_track(path)
    except InputError as err:
        assert str(path) in str(err)
        assert_one_line(str(err))
        return
    _check_valid(track)


# ---------------------------------------------------------------------------
# Centre-line CSV: validation
# ---------------------------------------------------------------------------

HEX = "x_m,y_m\n0,0\n10,0\n15,8\n10,16\n0,16\n-5,8\n"  # six good points


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("x_m,y_m\n0,0\n10,0\n15,abc\n10,16\n0,16\n-5,8\n", ["row 4", "y_m", "abc", "not a number"]),
        ("x_m,y_m\nabc,0\n10,0\n15,8\n10,16\n0,16\n-5,8\n", ["row 2", "x_m", "abc", "not a number"]),
        ("x_m,y_m\n0,0\n10,0\n15,8,3\n10,16\n0,16\n-5,8\n", ["row 4", "expected 2 values, got 3"]),
        ("x_m,y_m\n0,0,1\n10,0,1\n", ["row 2", "2 or 4 columns", "got 3"]),
        ("0\n1\n2\n3\n4\n5\n", ["row 1", "2 or 4 columns", "got 1"]),
        ("x_m,y_m\n0,0\nnan,0\n15,8\n10,16\n0,16\n-5,8\n", ["row 3", "x_m", "not finite"]),
        ("x_m,y_m\n0,0\n10,inf\n15,8\n10,16\n0,16\n-5,8\n", ["row 3", "y_m", "not finite"]),
        ("x_m,y_m\n0,0\n10,0\n15,8\n", ["at least 6 points", "got 3"]),
        ("x_m,y_m\n0,0\n10,0\n15,8\n10,16\n", ["at least 6 points", "got 4"]),
        ("x_m,y_m\n", ["at least 6 points", "got 0"]),
        ("", ["at least 6 points"]),
        ("x_m,y_m\n0,0\n10,0\n10,0\n10,16\n0,16\n-5,8\n", ["points 2 and 3 coincide"]),
        ("x_m,y_m,w_tr_right_m,w_tr_left_m\n0,0,1,1\n10,0,1,-1\n15,8,1,1\n10,16,1,1\n0,16,1,1\n-5,8,1,1\n",
         ["row 3", "w_tr_left_m", "negative"]),
        ("x_m,y_m,width\n0,0,1\n", ["row 1", "unknown column 'width'"]),
        ("# x_m,y_m,z_m\n0,0\n", ["row 1", "unknown column 'z_m'"]),
        ("x_m,y_m\n0,0\n10,0\n15,8\n10,16\n0,16\n-5,8\n3\n", ["row 8", "expected 2 values, got 1"]),
    ],
)
def test_bad_csv_names_file_row_and_field(tmp_path, text, words):
    path = write(tmp_path / "bad.csv", text)
    with pytest.raises(InputError) as err:
        load_track(path)
    msg = str(err.value)
    assert str(path) in msg
    for w in words:
        assert w in msg
    assert_one_line(msg)


def test_unreadable_csv(tmp_path):
    path = write(tmp_path / "binary.csv", bytes(range(256)) * 4)
    with pytest.raises(InputError, match="cannot read") as err:
        load_track(path)
    assert str(path) in str(err.value)
    (tmp_path / "folder.csv").mkdir()
    with pytest.raises(InputError, match="cannot read"):
        load_track(tmp_path / "folder.csv")


def test_csv_comments_and_database_header(tmp_path):
    plain = load_track(write(tmp_path / "plain.csv", HEX))
    # a free comment line is ignored; a '#'-prefixed header (race-track databases) is read as a header
    commented = load_track(write(tmp_path / "commented.csv", "# my test track, by hand\n" + HEX))
    db = load_track(write(tmp_path / "db.csv", "# x_m,y_m,w_tr_right_m,w_tr_left_m\n"
                          + "".join(f"{line},1.5,1.5\n" for line in HEX.splitlines()[1:])))
    headerless = load_track(write(tmp_path / "headerless.csv", "\n".join(HEX.splitlines()[1:]) + "\n"))
    for t in (commented, db, headerless):
        np.testing.assert_allclose(t.piece_kappa, plain.piece_kappa, rtol=1e-12, atol=1e-15)
        assert t.length_m == pytest.approx(plain.length_m, rel=1e-12)
    pts = read_centreline_csv(tmp_path / "db.csv")
    assert pts.shape == (6, 4) and np.all(pts[:, 2:] == 1.5)


def test_open_csv_by_name(tmp_path):
    rows = "x_m,y_m\n" + "".join(f"{x},{0.01 * x * x}\n" for x in range(0, 60, 5))
    track = load_track(write(tmp_path / "run_open.csv", rows))
    assert not track.closed and track.default_start == "standing"
    assert track.length_m == pytest.approx(
        sum(math.hypot(5, 0.01 * ((x + 5) ** 2 - x**2)) for x in range(0, 55, 5)), rel=2e-3
    )


def test_centreline_array_validation():
    with pytest.raises(InputError, match="at least 6"):
        track_from_centreline("few", circle_xy(10.0, 5))
    bad = circle_xy(10.0, 20)
    bad[3] = np.nan
    with pytest.raises(InputError, match="finite"):
        track_from_centreline("nan", bad)
    dup = circle_xy(10.0, 20)
    dup[5] = dup[4]
    with pytest.raises(InputError, match="coincide"):
        track_from_centreline("dup", dup)
    with pytest.raises(InputError):
        track_from_centreline("shape", np.zeros(12))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    st.lists(
        st.lists(st.one_of(st.floats(-100, 100), st.sampled_from([math.nan, math.inf, 0.0])),
                 min_size=1, max_size=4),
        max_size=14,
    ),
    st.booleans(),
)
def test_garbage_csv_gives_track_or_input_error(tmp_path, rows, header):
    text = ("x_m,y_m\n" if header else "") + "".join(",".join(repr(v) for v in r) + "\n" for r in rows)
    path = write(tmp_path / "garbage.csv", text)
    try:
        track = load_track(path)
    except InputError as err:
        assert str(path) in str(err)
        assert_one_line(str(err))
        return
    assert isinstance(track, Track)
    assert track.length_m > 0 and np.all(np.diff(track.piece_s_m) > 0)


# ---------------------------------------------------------------------------
# Centre-line CSV: a sampled circle is a circle
# ---------------------------------------------------------------------------


def _circle_csv(tmp_path, radius_m, n):
    xy = circle_xy(radius_m, n)
    return write(tmp_path / "circle.csv", "x_m,y_m\n" + "".join(f"{x:.12f},{y:.12f}\n" for x, y in xy))


@pytest.mark.parametrize(("radius", "n"), [(20.0, 120), (50.0, 300)])
def test_circle_csv_length_and_curvature(tmp_path, radius, n):
    path = _circle_csv(tmp_path, radius, n)
    track = load_track(path)
    assert track.closed
    assert track.length_m == pytest.approx(2 * math.pi * radius, rel=1e-3)
    # the mean curvature (total turning 2π over the lap) is 1/R
    mean_kappa = np.sum(track.piece_kappa * np.diff(track.piece_s_m)) / track.length_m
    assert mean_kappa == pytest.approx(1 / radius, rel=1e-3)
    # the default 5 cm smoothing lets the spline wobble: a few % at R = 20 m (see report)
    assert np.all(np.abs(track.piece_kappa * radius - 1) < 0.05)
    # fitted without smoothing, the curvature is 1/R everywhere
    exact = load_centreline_file(path, smoothing_m=0.0)
    np.testing.assert_allclose(exact.piece_kappa, 1 / radius, rtol=1e-3)
    assert exact.length_m == pytest.approx(2 * math.pi * radius, rel=1e-6)
    assert [s.kind for s in exact.sections] == ["arc"]


@pytest.mark.parametrize(("radius", "n"), [(20.0, 120), (50.0, 300)])
def test_circle_csv_flying_lap(tmp_path, paper_car, radius, n):
    path = _circle_csv(tmp_path, radius, n)
    want = 2 * math.pi * radius / paper_vlim(radius)
    lap = solve_qss(load_track(path), paper_car, start="flying", resolution_m=0.5).lap_time_s
    assert lap == pytest.approx(want, rel=1e-3)
    exact = solve_qss(load_centreline_file(path, smoothing_m=0.0), paper_car, resolution_m=0.5).lap_time_s
    assert exact == pytest.approx(want, rel=1e-4)


# ---------------------------------------------------------------------------
# Issue 7 §1.10 and §1.7: segment-file conventions and bounds
# ---------------------------------------------------------------------------


def test_open_segment_file_defaults_to_a_standing_start(tmp_path, paper_car):
    path = write(tmp_path / "open.yaml", "name: run\nclosed: false\n"
                 "segments: [{type: straight, length_m: 75.0}]\n")
    track = load_track(path)
    assert not track.closed and track.default_start == "standing"
    res = solve_qss(track, paper_car)  # no start given: the standing run of the file
    assert res.start == "standing" and res.v_m_s[0] == 0.0
    flying = write(tmp_path / "open_flying.yaml", "name: run\nclosed: false\nstart: flying\n"
                   "segments: [{type: straight, length_m: 75.0}]\n")
    with pytest.raises(InputError, match="flying start needs a closed track") as err:
        load_track(flying)
    assert_one_line(str(err.value))


def test_radius_zero_is_a_straight_and_names_are_case_insensitive(paper_car):
    rows = [{"type": "Straight", "length_m": 100.0, "radius_m": 0},
            {"type": "ARC", "radius_m": 12.0, "length_m": 20.0, "turn": "LEFT"},
            {"type": "arc", "radius_m": 12.0, "length_m": 20.0, "turn": "Right"}]
    track = track_from_segments("t", rows)
    same = track_from_segments("t", [straight(100.0), arc(12.0, 20.0, turn="left"),
                                     arc(12.0, 20.0, turn="right")])
    np.testing.assert_array_equal(track.piece_kappa, same.piece_kappa)
    assert track.sections[0].kind == "straight" and math.isinf(track.sections[0].radius_m)
    assert [s.turn for s in track.sections[1:]] == ["left", "right"]
    assert solve_qss(track, paper_car).lap_time_s == solve_qss(same, paper_car).lap_time_s
    with pytest.raises(InputError, match="radius_m: 0 means a straight") as err:
        track_from_segments("t", [{"type": "arc", "radius_m": 0, "length_m": 5.0}])
    assert_one_line(str(err.value))


@pytest.mark.parametrize(("row", "words"), [
    ({"type": "straight", "length_m": True}, ["segment 1", "length_m", "valid number"]),
    ({"type": "straight", "length_m": "10"}, ["segment 1", "length_m", "valid number"]),
    ({"type": "arc", "radius_m": "12", "length_m": 5.0}, ["segment 1", "radius_m", "valid number"]),
    ({"type": "straight", "length_m": 1e300}, ["segment 1", "length_m", "less than or equal to 100000"]),
    ({"type": "arc", "radius_m": 1e9, "length_m": 5.0}, ["radius_m", "less than or equal to 1000000"]),
])
def test_segment_rows_are_strictly_typed_and_bounded(row, words):
    with pytest.raises(InputError) as err:
        track_from_segments("t", [row])
    msg = str(err.value)
    assert_one_line(msg)
    for w in words:
        assert w in msg, msg


def test_lap_longer_than_100_km_is_refused():
    rows = [straight(60_000.0), straight(60_000.0)]
    with pytest.raises(InputError, match=r"segment 2 .*100 km") as err:
        track_from_segments("long", rows)
    assert_one_line(str(err.value))


def test_yaml_exponent_numbers_are_numbers_and_quoted_numbers_are_not(tmp_path):
    track = load_track(write(tmp_path / "e.yaml", "name: t\nsegments: [{type: straight, length_m: 1e2}]\n"))
    assert track.length_m == 100.0
    with pytest.raises(InputError, match="length_m") as err:
        load_track(write(tmp_path / "q.yaml", "name: t\nsegments: [{type: straight, length_m: \"100\"}]\n"))
    assert_one_line(str(err.value))


def test_collinear_closed_centre_line_with_reversals_is_refused(tmp_path):
    out_and_back = [(float(x), 0.0) for x in range(0, 50, 5)] + [(float(x), 0.0) for x in range(40, 0, -5)]
    path = write(tmp_path / "line.csv", "x_m,y_m\n" + "".join(f"{x},{y}\n" for x, y in out_and_back))
    with pytest.raises(InputError, match=r"line.csv: point \d+ .*turns 180.0° .*reversal") as err:
        load_track(path)
    assert_one_line(str(err.value))


def test_closed_centre_line_must_turn_once_round():
    # a figure of eight (lemniscate) turns 0° net: it loads (tests/test_layouts.py); twice round does not
    twice = np.vstack([circle_xy(40.0, 60), circle_xy(40.5, 60)])
    with pytest.raises(InputError, match="±360° net") as err:
        track_from_centreline("twice", twice)
    assert_one_line(str(err.value))
    # a circle driven either way round is fine
    for xy in (circle_xy(40.0, 60), circle_xy(40.0, 60)[::-1]):
        assert track_from_centreline("c", xy).length_m == pytest.approx(2 * np.pi * 40.0, rel=1e-3)
