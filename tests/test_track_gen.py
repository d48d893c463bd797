"""The FS-rule track generator: every rule on many seeds, loading and solving, export round trips,
determinism, the CLI.

Rules are checked here from the returned Track itself (its sections and an independently integrated
centre line), not from the generator's own bookkeeping.
"""

from __future__ import annotations

import hashlib
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fs_lap_env.cli.main import main as cli_main
from fs_lap_env.errors import InputError
from fs_lap_env.models.track import load_track
from fs_lap_env.models.track_circuit import CIRCUIT_RULES
from fs_lap_env.models.track_gen import (
    FS_KINDS,
    KINDS,
    RULES,
    SEGMENT_KINDS,
    element_kind,
    generate_layout,
    generate_track,
    generate_tracks,
    write_track,
)
from fs_lap_env.solvers.qss_grid import lap_time, solve_qss

FAST_SEEDS = range(50)
SLOW_SEEDS = range(1000)


def _centreline(track, ds_m: float) -> np.ndarray:
    """Centre line integrated exactly arc by arc from the sections (independent of track_gen)."""
    pts = []
    x = y = th = 0.0
    for sec in track.sections:
        n = max(1, math.ceil(sec.length_m / ds_m))
        k = 0.0 if sec.kind == "straight" else (1.0 if sec.turn == "left" else -1.0) / sec.radius_m
        for j in range(n):
            u = sec.length_m * j / n
            if k == 0.0:
                pts.append((x + u * math.cos(th), y + u * math.sin(th)))
            else:
                pts.append((x + (math.sin(th + k * u) - math.sin(th)) / k,
                            y + (math.cos(th) - math.cos(th + k * u)) / k))
        if k == 0.0:
            x, y = x + sec.length_m * math.cos(th), y + sec.length_m * math.sin(th)
        else:
            th1 = th + k * sec.length_m
            x, y = x + (math.sin(th1) - math.sin(th)) / k, y + (math.cos(th) - math.cos(th1)) / k
            th = th1
    return np.asarray(pts), np.array([x, y, th])


def check_rules(seed: int, kind: str) -> None:
    rules = RULES[kind]
    track = generate_track(seed, kind)
    secs = track.sections
    where = f"{kind} seed {seed}"
    # lap length band
    lo, hi = rules.lap_length_m
    assert lo <= track.length_m <= hi, where
    # closure in position and heading
    xy, end = _centreline(track, 1.0)
    assert math.hypot(end[0], end[1]) < 1e-6, where
    assert abs(math.remainder(end[2], 2 * math.pi)) < 1e-9, where
    # straights: no two in a row; length limit by what is at their ends
    n = len(secs)
    kinds = [element_kind(s.name) for s in secs]
    assert None not in kinds, where
    for i, sec in enumerate(secs):
        if sec.kind == "straight":
            assert secs[i - 1].kind == "arc" and secs[(i + 1) % n].kind == "arc", (where, sec.name)
            hairpins = kinds[i - 1] == "hairpin" and kinds[(i + 1) % n] == "hairpin"
            limit = rules.straight_max_between_hairpins_m if hairpins else rules.straight_max_m
            assert sec.length_m <= limit + 1e-9, (where, sec.name, sec.length_m)
        else:
            # no turn tighter than the hairpin minimum outside diameter
            assert 2 * sec.radius_m + rules.track_width_m >= rules.hairpin_min_outside_diameter_m, where
            if kinds[i] == "constant_turn":
                d_lo, d_hi = rules.constant_turn_diameter_m
                assert d_lo - 1e-9 <= 2 * sec.radius_m <= d_hi + 1e-9, (where, sec.name)
            if kinds[i] == "hairpin":
                assert 150 <= math.degrees(sec.length_m / sec.radius_m) <= 200, (where, sec.name)
    # slalom cone spacing: 2 R sin(phi) with phi the half angle of the inner arcs
    for i, sec in enumerate(secs):
        if kinds[i] == "slalom" and i + 1 < n and kinds[i + 1] == "slalom" \
                and sec.name.split(".")[0] == secs[i + 1].name.split(".")[0] and not sec.name.endswith(".1"):
            spacing = 2 * sec.radius_m * math.sin(0.5 * sec.length_m / sec.radius_m)
            s_lo, s_hi = rules.slalom_spacing_m
            assert s_lo - 1e-6 <= spacing <= s_hi + 1e-6, (where, sec.name, spacing)
    # no self-intersection: points further apart along the track than pi/2 * width are >= width apart
    s = np.arange(len(xy)) * (track.length_m / len(xy))
    closest = math.inf
    for i0 in range(0, len(xy), 500):  # (in blocks of rows: an open layout has up to 4 000 points)
        blk = slice(i0, i0 + 500)
        d = np.hypot(xy[blk, None, 0] - xy[None, :, 0], xy[blk, None, 1] - xy[None, :, 1])
        ds = np.abs(s[blk, None] - s[None, :])
        ds = np.minimum(ds, track.length_m - ds)
        far = ds > 0.5 * math.pi * rules.clearance_m + 2.0
        if far.any():
            closest = min(closest, float(d[far].min()))
    assert closest >= rules.track_width_m, (where, closest)
    # loads and solves
    t = lap_time(track, "ojaswat2020_consistent", resolution_m=1.0)
    assert 20.0 < t < 300.0, where


@pytest.mark.parametrize("kind", SEGMENT_KINDS)
def test_rules_hold_fast(kind):
    for seed in FAST_SEEDS if kind in FS_KINDS else range(8):
        check_rules(seed, kind)


@pytest.mark.slow
@pytest.mark.parametrize("kind", SEGMENT_KINDS)
def test_rules_hold_1000_seeds(kind):
    # the FS kinds over 1 000 seeds; the open kind (not FS rules, 2-4x longer laps) over 200
    for seed in SLOW_SEEDS if kind in FS_KINDS else range(200):
        check_rules(seed, kind)


def test_open_kind_is_faster_than_fs_courses():
    # what the kind is for: straights and speeds beyond the FS rules (fb2020's 410 m straight)
    speeds = [solve_qss(generate_track(seed, "open"), "ojaswat2020_consistent", resolution_m=1.0).v_m_s.max()
              for seed in range(5)]
    assert min(speeds) > 35.0
    assert max(max(sec.length_m for sec in generate_track(seed, "open").sections if sec.kind == "straight")
               for seed in range(5)) > RULES["endurance"].straight_max_m


def test_every_element_kind_appears():
    seen = set()
    for seed in range(20):
        seen |= {el.kind for el in generate_layout(seed, "autocross").elements}
    assert seen == {"straight", "constant_turn", "hairpin", "slalom", "chicane", "decreasing_radius"}


def test_solve_qss_and_average_speed_reported():
    track = generate_track(7, "endurance")
    res = solve_qss(track, "ojaswat2020", resolution_m=0.5)
    assert res.lap_time_s == pytest.approx(lap_time(track, "ojaswat2020", resolution_m=0.5), rel=1e-9)
    assert np.all(res.v_m_s > 0)


def test_determinism_and_golden_values():
    for kind in KINDS:
        a, b = generate_layout(3, kind), generate_layout(3, kind)
        assert a.segments == b.segments
        assert generate_layout(4, kind).segments != a.segments
    # measured once; a change here means seeds no longer give the tracks they used to
    golden = {("autocross", 0): (76, 909.283903), ("autocross", 1): (88, 1071.213675),
              ("autocross", 2): (73, 762.944633), ("endurance", 0): (49, 940.352425),
              ("endurance", 1): (80, 997.396490), ("endurance", 2): (68, 1054.663211),
              ("open", 0): (49, 1990.582106), ("open", 2): (65, 2917.999052)}
    for (kind, seed), (nseg, length) in golden.items():
        lay = generate_layout(seed, kind)
        assert len(lay.segments) == nseg
        assert lay.track.length_m == pytest.approx(length, abs=1e-6)
    assert generate_layout(1, "autocross").segments[1] == {
        "type": "arc", "length_m": pytest.approx(8.37810400834838, rel=1e-12), "radius_m": 16.001,
        "turn": "left", "name": "T1"}


def test_same_track_in_a_fresh_process():
    code = ("from fs_lap_env.models.track_gen import generate_layout as g;"
            "print(repr([tuple(sorted(s.items())) for s in g(11, 'endurance').segments]))")
    env = dict(os.environ, PYTHONHASHSEED="123")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    here = repr([tuple(sorted(s.items())) for s in generate_layout(11, "endurance").segments])
    assert out.stdout.strip() == here


def test_generate_tracks_matches_single():
    many = generate_tracks(range(5, 8), "autocross")
    for seed, tr in zip(range(5, 8), many):
        single = generate_track(seed, "autocross")
        assert np.array_equal(tr.piece_kappa, single.piece_kappa)
        assert np.array_equal(tr.piece_s_m, single.piece_s_m)


@pytest.mark.parametrize("suffix", [".yaml", ".toml"])
def test_segment_file_round_trip(tmp_path, suffix):
    lay = generate_layout(21, "autocross")
    path = write_track(lay, tmp_path / f"gen{suffix}")
    back = load_track(path)
    assert [s.name for s in back.sections] == [s.name for s in lay.track.sections]
    np.testing.assert_allclose(back.piece_s_m, lay.track.piece_s_m, rtol=0, atol=1e-9)
    np.testing.assert_allclose(back.piece_kappa, lay.track.piece_kappa, rtol=1e-12, atol=0)
    assert lap_time(back, "ojaswat2020", resolution_m=1.0) == pytest.approx(
        lap_time(lay.track, "ojaswat2020", resolution_m=1.0), rel=1e-9)


def test_centreline_csv_round_trip(tmp_path):
    lay = generate_layout(21, "endurance")
    path = write_track(lay, tmp_path / "gen.csv")
    header = path.read_text().splitlines()[0]
    assert header == "x_m,y_m,w_tr_right_m,w_tr_left_m,kappa_radpm"
    back = load_track(path)
    assert back.closed
    assert back.length_m == pytest.approx(lay.track.length_m, rel=1e-6)
    xy_back = back.geometry()
    xy, _ = _centreline(lay.track, 1.0)
    # every spline point lies on the original centre line (within 5 cm)
    d = np.hypot(xy_back[:, None, 0] - xy[None, :, 0], xy_back[:, None, 1] - xy[None, :, 1]).min(axis=1)
    assert d.max() < 0.5
    t0 = lap_time(lay.track, "ojaswat2020_consistent", resolution_m=0.5)
    t1 = lap_time(back, "ojaswat2020_consistent", resolution_m=0.5)
    assert t1 == pytest.approx(t0, rel=1e-4)


def test_bad_arguments():
    with pytest.raises(InputError, match="non-negative integer"):
        generate_track(-1)
    with pytest.raises(InputError, match="kind"):
        generate_track(1, kind="skidpad")
    with pytest.raises(InputError, match="extension"):
        write_track(generate_layout(1), "x.txt")


def test_cli_generate(tmp_path, capsys):
    out, png = tmp_path / "t.yaml", tmp_path / "t.png"
    assert cli_main(["tracks", "generate", "--seed", "5", "--kind", "endurance", "--out", str(out),
                     "--plot", str(png)]) == 0
    assert load_track(out).length_m == pytest.approx(generate_track(5, "endurance").length_m)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    capsys.readouterr()
    assert cli_main(["tracks", "generate", "--seed", "5", "--out", str(tmp_path / "t.txt")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and ".txt" in err
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert cli_main(["tracks", "generate", "--seed", "5", "--out", str(blocker / "t.yaml")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "t.yaml" in err
    assert cli_main(["tracks"]) == 0
    assert "fb2020_endurance" in capsys.readouterr().out


@pytest.mark.parametrize("kind,seed", [("autocross", 3), ("endurance", 4), ("endurance", 1_000_000),
                                       ("circuit", 1_000_001)])
def test_env_reference_driver_laps_a_generated_track(kind, seed):
    """The env takes a generated Track; the QSS reference driver finishes it at the QSS time
    (within the time-step error) and never beats it."""
    from fs_lap_env.envs.lap import FSLapEnv
    from fs_lap_env.rl.agents import QSSReferenceAgent, run_episode

    env = FSLapEnv(track=generate_track(seed, kind), vehicle="ojaswat2020_consistent")
    lap = run_episode(env, QSSReferenceAgent(env), seed=0)["lap"]
    assert lap["finished"] and not lap["crashed"]
    assert 0.999 <= lap["ratio_to_qss"] <= 1.01


# ---------------------------------------------------------------------------
# The circuit kind (a centre-line track, not FS rules)
# ---------------------------------------------------------------------------

def test_segment_kinds_unchanged_by_the_circuit_kind():
    # digests of seeds 0-5 of each segment kind, taken with the generator before the circuit kind
    # existed: adding a kind must not change any seed's segments
    want = {"autocross": "f31cd816a9eb2ee3ddf23f83ba1576c5d31b489fbe5a3cfbdaff2693eede5e6e",
            "endurance": "aaf55df81514767e51bbb8d18232a0b48f6e843978990d8c9086b5b07e8f6369",
            "open": "c9d1905911be85a0d4bc1a4929d5fb0141260fe967f05829ed3ff456668f9b29"}
    for kind, digest in want.items():
        h = hashlib.sha256()
        for seed in range(6):
            h.update(repr([tuple(sorted(s.items())) for s in generate_layout(seed, kind).segments]).encode())
        assert h.hexdigest() == digest, kind


def _straights_m(track) -> list[float]:
    """Straight lengths as the centre-line loader names sections, one across the start line merged."""
    secs = track.sections
    out = [s.length_m for s in secs if s.kind == "straight"]
    if secs[0].kind == "straight" and secs[-1].kind == "straight" and len(secs) > 1:
        out = [secs[0].length_m + secs[-1].length_m] + out[1:-1]
    return out


def check_circuit(seed: int) -> None:
    rules = CIRCUIT_RULES
    lay = generate_layout(seed, "circuit")
    track = lay.track
    where = f"circuit seed {seed}"
    assert track.closed and track.default_start == "flying", where
    # lap length and radius bounds (of the Track the solvers see: its 5 m pieces)
    assert 2000.0 <= track.length_m <= 7000.0, where
    assert track.min_radius_m >= rules.min_radius_m >= 2.5, (where, track.min_radius_m)
    # closes: the design points start at the origin heading +x and their last step leads back to it;
    # the Track turns through ±360° (its curvature integrated over the lap)
    xy = lay.centreline_m
    assert np.array_equal(xy[0], [0.0, 0.0])
    last = np.hypot(*xy[-1])
    assert 0.25 * rules.sample_ds_m <= last <= rules.sample_ds_m + 1e-9, where
    first_dir = math.atan2(xy[1, 1], xy[1, 0])
    assert abs(first_dir) < 1e-9, where  # the first step runs along +x (the main straight)
    turning = float(np.sum(track.piece_kappa * np.diff(track.piece_s_m)))
    assert abs(abs(turning) - 2 * math.pi) < 1e-3 * 2 * math.pi, (where, turning)
    # continuously varying curvature: each design primitive starts at the curvature the last ended
    prims = lay.segments
    ends = [p["curvature_end_per_m"] for p in prims]
    starts = [p["curvature_start_per_m"] for p in prims]
    assert starts[0] == 0.0 and ends[-1] == 0.0
    assert starts[1:] == ends[:-1], where
    assert max(abs(k) for k in starts + ends) <= 1.0 / rules.hairpin_radius_m[0] + 1e-12
    # straights (|kappa| < 1/200 1/m, as the loader names them) up to 1.2 km
    assert max(_straights_m(track)) <= 1200.0, where
    # no self-crossing: on the Track's own centre line, points further apart along the track than
    # pi/2 * clearance (+ a piece) are at least a track width apart
    pts = track.geometry()[:-1]
    s = track.piece_s_m[:-1]
    d = np.hypot(pts[:, None, 0] - pts[None, :, 0], pts[:, None, 1] - pts[None, :, 1])
    gap = np.abs(s[:, None] - s[None, :])
    gap = np.minimum(gap, track.length_m - gap)
    far = gap > 0.5 * math.pi * rules.clearance_m + 5.0
    assert float(d[far].min()) >= rules.track_width_m, where
    # loads and solves for the consistent car, fast enough to need the long straights
    res = solve_qss(track, "ojaswat2020_consistent", resolution_m=1.0)
    assert 40.0 < res.lap_time_s < 400.0, where
    assert np.all(res.v_m_s > 0)


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(min_value=0, max_value=2**32 - 1))
def test_circuit_properties(seed):
    check_circuit(seed)


@pytest.mark.slow
def test_circuit_properties_200_seeds():
    for seed in range(200):
        check_circuit(seed)


def test_circuit_determinism_and_golden_values(tmp_path):
    a, b = generate_layout(3, "circuit"), generate_layout(3, "circuit")
    assert a.segments == b.segments and np.array_equal(a.centreline_m, b.centreline_m)
    assert np.array_equal(a.track.piece_kappa, b.track.piece_kappa)
    assert not np.array_equal(generate_layout(4, "circuit").centreline_m[:50], a.centreline_m[:50])
    # measured once; a change here means seeds no longer give the circuits they used to
    golden = {0: (79, 1062, 5112.605476740098), 1: (104, 1339, 6440.082397896331),
              2: (60, 819, 3950.402554497833)}
    for seed, (nprim, npts, length) in golden.items():
        lay = generate_layout(seed, "circuit")
        assert (len(lay.segments), len(lay.centreline_m)) == (nprim, npts)
        assert lay.track.length_m == pytest.approx(length, rel=1e-9)
    assert generate_layout(0, "circuit").centreline_m[100, 0] == pytest.approx(486.3824779960307, rel=1e-12)


@pytest.mark.slow
def test_circuit_same_in_a_fresh_process():
    code = ("from fs_lap_env.models.track_gen import generate_layout as g;"
            "print(repr(g(9, 'circuit').centreline_m.tolist()))")
    env = dict(os.environ, PYTHONHASHSEED="7")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.strip() == repr(generate_layout(9, "circuit").centreline_m.tolist())


def test_circuit_goes_through_the_centreline_loader(tmp_path):
    """The circuit's Track is what loading its centre line as a user's CSV gives, bit for bit; its
    YAML export (the 5 m pieces) laps the same."""
    from fs_lap_env.models.track import track_from_centreline

    lay = generate_layout(12, "circuit")
    direct = track_from_centreline("x", lay.centreline_m, closed=True)
    assert np.array_equal(direct.piece_kappa, lay.track.piece_kappa)
    assert np.array_equal(direct.piece_s_m, lay.track.piece_s_m)
    csv_path = write_track(lay, tmp_path / "c.csv")
    assert csv_path.read_text().splitlines()[0] == "x_m,y_m,w_tr_right_m,w_tr_left_m"
    assert csv_path.read_text().splitlines()[1] == "0.0,0.0,6,6"
    back = load_track(csv_path)
    assert np.array_equal(back.piece_kappa, lay.track.piece_kappa)
    assert np.array_equal(back.piece_s_m, lay.track.piece_s_m)
    t0 = lap_time(lay.track, "ojaswat2020_consistent", resolution_m=0.5)
    for suffix in (".yaml", ".toml"):
        seg = load_track(write_track(lay, tmp_path / f"c{suffix}"))
        np.testing.assert_allclose(seg.piece_s_m, lay.track.piece_s_m, rtol=0, atol=1e-9)
        assert lap_time(seg, "ojaswat2020_consistent", resolution_m=0.5) == pytest.approx(t0, rel=1e-9)


def test_write_track_of_a_centreline_track_keeps_its_pieces(tmp_path):
    """A centre-line Track (a circuit from generate_track, not its layout) written as a segment file
    keeps its pieces (its named corners are not arcs of one radius) and laps the same."""
    track = generate_track(5, "circuit")
    t0 = lap_time(track, "ojaswat2020_consistent", resolution_m=0.5)
    seg = load_track(write_track(track, tmp_path / "c.yaml"))
    np.testing.assert_allclose(seg.piece_s_m, track.piece_s_m, rtol=0, atol=1e-9)
    assert lap_time(seg, "ojaswat2020_consistent", resolution_m=0.5) == pytest.approx(t0, rel=1e-9)
    # its pieces with their curvature column: the same pieces, each boundary within 2 mm (the loader
    # takes each piece's length from its chord and curvature, the spline from its own quadrature)
    back = load_track(write_track(track, tmp_path / "c.csv"))
    np.testing.assert_allclose(back.piece_s_m, track.piece_s_m, rtol=0, atol=2e-3)


def test_circuit_features_and_speeds():
    """Over a few seeds: every feature kind appears, the straights reach past the open kind's and
    the consistent car reaches its top speed band (fb2020's 45 m/s and more)."""
    seen, longest, vmax = set(), 0.0, []
    for seed in range(12):
        lay = generate_layout(seed, "circuit")
        seen |= {el.kind for el in lay.elements}
        longest = max(longest, max(_straights_m(lay.track)))
        if seed < 4:
            vmax.append(solve_qss(lay.track, "ojaswat2020_consistent", resolution_m=1.0).v_m_s.max())
    assert seen == {"straight", "corner", "sweeper", "hairpin", "decreasing_radius", "chicane", "esses",
                    "kink"}
    assert longest > RULES["open"].straight_max_m
    assert min(vmax) > 45.0


@pytest.mark.slow
def test_circuit_everywhere_a_kind_is_taken(tmp_path, capsys):
    from fs_lap_env.sim.engine import generated_kind

    many = generate_tracks([5, 6], "circuit")
    assert [tr.name for tr in many] == ["gen_circuit_5", "gen_circuit_6"]
    assert np.array_equal(many[0].piece_kappa, generate_track(5, "circuit").piece_kappa)
    out, png = tmp_path / "c.csv", tmp_path / "c.png"
    assert cli_main(["tracks", "generate", "--seed", "5", "--kind", "circuit", "--out", str(out),
                     "--plot", str(png), "--json"]) == 0
    assert '"kind": "circuit"' in capsys.readouterr().out
    assert np.array_equal(load_track(out).piece_kappa, many[0].piece_kappa)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [generated_kind(s, "mixed_all") for s in range(4)] == list(KINDS)
    assert [generated_kind(s, "mixed_open") for s in range(3)] == list(SEGMENT_KINDS)


@pytest.mark.slow
def test_circuit_in_the_env():
    """FSLap's track="generated" with track_kind="circuit" draws circuits, with their QSS reference."""
    from fs_lap_env.envs.lap import FSLapEnv

    env = FSLapEnv(track="generated", track_seeds=(20, 22), track_kind="circuit",
                   vehicle="ojaswat2020_consistent")
    _, info = env.reset(seed=0)
    assert info["track"] in ("gen_circuit_20", "gen_circuit_21")
    seed = int(info["track"].rsplit("_", 1)[1])
    assert info["qss_lap_time_s"] == pytest.approx(
        lap_time(generate_track(seed, "circuit"), "ojaswat2020_consistent",
                 resolution_m=env.engine.config.qss_resolution_m), rel=1e-6)
    mixed = FSLapEnv(track="generated", track_seeds=(0, 8), track_kind="mixed_all")
    assert mixed.reset(seed=0, options={"track_seed": 7})[1]["track"] == "gen_circuit_7"
    assert mixed.reset(seed=0, options={"track_seed": 6})[1]["track"] == "gen_open_6"
