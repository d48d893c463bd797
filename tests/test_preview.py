"""The preview tables (``sim.preview``) give the walk's observation bit for bit.

The step kernels read the observation's preview and braking need from per-track tables
(``observe.observe_car_tabled``); ``observe.observe_car`` walks the pieces ahead. They must agree
everywhere: at random positions and speeds, exactly on the tables' breakpoints and within rounding
of them (where the walk decides), on closed tracks, an open one, a closed track shorter than the
longest preview distance (the walk wraps twice), one shorter than half of it (no table: the
periodic walk), and in a packed layout of several tracks after compactions. And the random
starts' fast draw (``engine.uniform``) is NumPy's ``Generator.uniform`` bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from fs_lap_env.envs.vector import FSLapVectorEnv
from fs_lap_env.models.track import track_from_segments
from fs_lap_env.sim import layout as lay
from fs_lap_env.sim.engine import LapConfig, LapEngine
from fs_lap_env.sim.observe import observe_car, observe_car_tabled, table_segment
from fs_lap_env.sim.preview import EPS_M

# closed, 140 m: shorter than the 150 m preview, so the walk passes the line twice
SHORT_TRACK = track_from_segments("short", [
    {"type": "straight", "length_m": 60.0}, {"type": "arc", "radius_m": 12.0, "length_m": 25.0},
    {"type": "straight", "length_m": 40.0}, {"type": "arc", "radius_m": 8.0, "length_m": 15.0},
], closed=True)


@njit(error_model="numpy")
def _both(states, cfg, piece_s, piece_kappa, piece_cap, preview_m, p, qss_s, qss_v, pv_piece, pv_bucket,
          pv_seg, pv_seg_obs, pv_cand, walked, tabled, hits):
    for b in range(states.shape[0]):
        observe_car(states, b, cfg, piece_s, piece_kappa, piece_cap, preview_m, p, qss_s, qss_v, walked)
        observe_car_tabled(states, b, cfg, piece_s, piece_kappa, piece_cap, preview_m, p, qss_s, qss_v,
                           pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand, tabled)
        hits[b] = table_segment(states[b, 0], int(states[b, 4]), piece_s, pv_piece, pv_bucket, pv_seg) >= 0


def observe_both(engine: LapEngine, states: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(walked, tabled, whether the table decided) for every car row."""
    n = states.shape[0]
    walked = np.zeros((n, engine.obs_dim), dtype=np.float32)
    tabled = np.full((n, engine.obs_dim), np.nan, dtype=np.float32)
    hits = np.zeros(n, dtype=np.bool_)
    t = engine.layout
    _both(states, engine.cfg, t.piece_s, t.piece_kappa, t.piece_cap, engine.preview_m, engine.p, t.qss_s,
          t.qss_v, t.pv_piece, t.pv_bucket, t.pv_seg, t.pv_seg_obs, t.pv_cand, walked, tabled, hits)
    return walked, tabled, hits


def rows_at(engine: LapEngine, positions: np.ndarray, speeds: np.ndarray, options: dict | None = None
            ) -> np.ndarray:
    rng = np.random.default_rng(0)
    rows = np.stack([engine.start_state(rng, {"s_m": float(s), **(options or {})}) for s in positions])
    rows[:, lay.ST_V] = speeds  # (above the QSS speed too: the braking need then counts)
    return rows


ENGINES: dict[str, LapEngine] = {}


def engine_for(name: str) -> LapEngine:
    """The engine of track ``name`` (``+exact``: the consistent car, whose braking rises with downforce,
    with ``exact_braking_need``)."""
    if name not in ENGINES:
        track, _, exact = name.partition("+")
        track = SHORT_TRACK if track == "short" else track
        car = {"vehicle": "ojaswat2020_consistent", "exact_braking_need": True} if exact else {}
        ENGINES[name] = LapEngine(LapConfig(track=track, observe_lap_fraction=True, privileged_qss=True,
                                            braking_lookahead=True, throttle_lookahead=True, **car))
    return ENGINES[name]


@pytest.mark.parametrize("name", ["fb2020_endurance", "short", "acceleration", "skidpad",
                                  "fb2020_endurance+exact", "short+exact", "skidpad+exact"])
def test_tables_equal_the_walk_at_random_states(name):
    engine = engine_for(name)
    rng = np.random.default_rng(1)
    n = 3000
    length = engine.track.length_m
    pos = rng.uniform(0.0, length * (1.0 if engine.track.closed else 0.999), n)
    v = rng.uniform(0.0, 1.4, n) * engine.v_scale
    walked, tabled, hits = observe_both(engine, rows_at(engine, pos, v))
    np.testing.assert_array_equal(walked, tabled)
    if name.startswith("skidpad"):  # 2 × its length is under the 150 m preview: no table, the walk decides
        assert not hits.any()
    else:
        assert hits.mean() > 0.99


@pytest.mark.parametrize("name", ["fb2020_endurance", "short", "acceleration", "fb2020_endurance+exact"])
def test_tables_equal_the_walk_on_and_around_every_breakpoint(name):
    engine = engine_for(name)
    t = engine.layout
    length = engine.track.length_m
    points = t.pv_seg[:, 0][t.pv_seg[:, 0] < length]
    around = [points, np.nextafter(points, np.inf), np.nextafter(points, -np.inf), points + 0.5 * EPS_M,
              points - 0.5 * EPS_M, points + 2.0 * EPS_M, points - 2.0 * EPS_M]
    pos = np.concatenate(around)
    pos = pos[(pos >= 0.0) & (pos < length)]
    v = np.random.default_rng(2).uniform(0.0, 1.4, pos.shape[0]) * engine.v_scale
    walked, tabled, hits = observe_both(engine, rows_at(engine, pos, v))
    np.testing.assert_array_equal(walked, tabled)
    assert hits.any() and not hits.all()  # both paths were taken


@settings(max_examples=60, deadline=None)
@given(s_frac=st.floats(0.0, 0.999999), v_frac=st.floats(0.0, 1.5),
       which=st.sampled_from(["fb2020_endurance", "short", "short+exact"]))
def test_tables_equal_the_walk_property(s_frac, v_frac, which):
    engine = engine_for(which)
    walked, tabled, _ = observe_both(engine, rows_at(engine, np.array([s_frac * engine.track.length_m]),
                                                      np.array([v_frac * engine.v_scale])))
    np.testing.assert_array_equal(walked, tabled)


def test_tables_follow_the_packed_layout_through_compactions():
    """Cars on many generated tracks (the layout compacts and shifts them): the kernel's tabled
    observation of every car equals the walk's."""
    vec = FSLapVectorEnv(num_envs=8, track="generated", track_seeds=(700, 760), random_start=True,
                         overspeed="penalty", time_limit_factor=1.05)
    vec.reset(seed=0)
    engine, batch = vec.engine, vec._batch
    rng = np.random.default_rng(3)
    start = engine.layout.compactions
    for _ in range(4000):
        obs, *_ = vec.step(rng.uniform(-0.2, 1.0, (8, 1)).astype(np.float32))
        walked, tabled, _ = observe_both(engine, batch.states)
        np.testing.assert_array_equal(walked, tabled)
        np.testing.assert_array_equal(tabled, obs)  # (a car reset in this step: observed by the walk)
        if engine.layout.compactions >= start + 1:
            break
    assert engine.layout.compactions >= start + 1


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), low=st.floats(0.0, 10.0), span=st.floats(0.0, 5000.0))
def test_fast_uniform_draw_is_numpys_bit_for_bit(seed, low, span):
    """``engine.uniform`` (the random starts' draw) gives ``Generator.uniform``'s numbers and
    leaves the generator in the same state."""
    from fs_lap_env.sim.engine import uniform

    a, b = np.random.default_rng(seed), np.random.default_rng(seed)
    for _ in range(5):
        assert uniform(a, low, low + span) == b.uniform(low, low + span)
    assert a.random() == b.random()
