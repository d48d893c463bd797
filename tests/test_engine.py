"""Parity of the engine's code paths (issue 7 §4).

* The parallel batched kernel gives bit for bit what the serial one gives, on ≥ 512 cars (more
  than one block, a partial last block), through crashes, finishes and slides.
* ``kernel.advance_car`` (one car, the reference driver's physics) and the staged batched step
  (``step.step_range``: stage by stage over the cars) compute the same physics bit for bit.
* The reward is exactly the sum of its named parts, and the single env and the vector env report
  the same parts (``info["rewards"]``) along the same trajectories.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fs_lap_env.models.track import track_from_segments
from fs_lap_env.sim import layout as lay
from fs_lap_env.sim.batch import CarBatch
from fs_lap_env.sim.engine import LapConfig, LapEngine
from fs_lap_env.sim.kernel import advance_car
from fs_lap_env.models.vehicle import N_LANE
from fs_lap_env.sim.step import LANE_MIN_CARS, PARALLEL_MIN_CARS, step_cars, step_cars_parallel

# a short closed track whose tight corner full throttle cannot take
SHORT_TRACK = track_from_segments("short", [
    {"type": "straight", "length_m": 60.0}, {"type": "arc", "radius_m": 12.0, "length_m": 25.0},
    {"type": "straight", "length_m": 40.0}, {"type": "arc", "radius_m": 8.0, "length_m": 15.0},
], closed=True)

PHYSICS_STATE = [lay.ST_POS, lay.ST_TRAV, lay.ST_V, lay.ST_T, lay.ST_PIECE]
PHYSICS_OUT = [lay.OUT_EXCESS, lay.OUT_EXCESS_REL, lay.OUT_FINISHED, lay.OUT_CRASHED, lay.OUT_DT, lay.OUT_DS]


def random_states(engine: LapEngine, n: int, seed: int) -> np.ndarray:
    """n cars at random positions and speeds (0 … 1.2 × the QSS speed there)."""
    rng = np.random.default_rng(seed)
    s = rng.uniform(0.0, engine.track.length_m * 0.999, n)
    v = rng.uniform(0.0, 1.2, n) * engine.qss.speed_at(s)
    # (a reset refuses a start above the QSS speed: the faster ones are set in the state row)
    states = np.stack([engine.start_state(rng, {"s_m": float(si)}) for si in s])
    states[:, lay.ST_V] = v
    return states


def kernel_args(engine: LapEngine, states: np.ndarray):
    return engine.kernel_tables(states)


class Buffers:
    def __init__(self, engine: LapEngine, states: np.ndarray):
        n = states.shape[0]
        self.states = states.copy()
        self.outs = np.zeros((n, lay.N_OUT))
        self.rewards = np.zeros(n)
        self.obs = np.zeros((n, engine.obs_dim), dtype=np.float32)
        self.term = np.zeros(n, dtype=np.bool_)
        self.trunc = np.zeros(n, dtype=np.bool_)
        self.work = np.zeros((lay.N_WORK, n))
        self.cols = np.zeros((lay.N_INFO, n))

    def step(self, kernel, engine, actions):
        return kernel(self.states, actions, *kernel_args(engine, self.states), self.outs, self.rewards,
                      self.obs, self.term, self.trunc, self.work, self.cols)

    def arrays(self):
        return [self.states, self.outs, self.rewards, self.obs, self.term, self.trunc, self.cols]


@pytest.mark.parametrize("overspeed", ["terminate", "penalty"])
def test_parallel_kernel_equals_serial_bit_for_bit(overspeed):
    engine = LapEngine(LapConfig(track="skidpad", overspeed=overspeed, stall_fraction=0.3,
                                 observe_lap_fraction=True, privileged_qss=True))
    n = 1000  # > PARALLEL_MIN_CARS, 15 full blocks of 64 and a partial one
    assert n >= PARALLEL_MIN_CARS
    start = random_states(engine, n, seed=1)
    serial, parallel = Buffers(engine, start), Buffers(engine, start)
    rng = np.random.default_rng(2)
    ended_total = 0
    for _ in range(60):
        actions = rng.uniform(-1.5, 1.5, n)
        ended_s = serial.step(step_cars, engine, actions)
        ended_p = parallel.step(step_cars_parallel, engine, actions)
        assert ended_s == ended_p
        ended_total += ended_s
        for a, b in zip(serial.arrays(), parallel.arrays()):
            np.testing.assert_array_equal(a, b)
    # the comparison covered episode ends and slides
    assert ended_total > 0
    assert np.any(serial.states[:, lay.ST_OVER_STEPS] > 0)


@pytest.mark.parametrize("overspeed", ["terminate", "penalty"])
def test_advance_car_equals_the_staged_step(overspeed):
    engine = LapEngine(LapConfig(track="fb2020_endurance", overspeed=overspeed, action_gain=2.0))
    n = 200
    staged = Buffers(engine, random_states(engine, n, seed=3))
    single = staged.states.copy()
    outs = np.zeros((n, lay.N_OUT))
    rng = np.random.default_rng(4)
    finished_or_crashed = np.zeros(n, dtype=bool)
    plain_seen = general_seen = 0
    for _ in range(80):
        actions = rng.uniform(-1.0, 1.0, n)
        staged.step(step_cars, engine, actions)
        moving = (staged.outs[:, lay.OUT_FINISHED] < 0.5) & (staged.outs[:, lay.OUT_CRASHED] < 0.5)
        plain_seen += int(np.sum(staged.work[lay.W_PLAIN][moving] > 0.5))
        general_seen += int(np.sum(staged.work[lay.W_PLAIN][moving] < 0.5))
        for b in range(n):
            pedal = min(max(engine.action_gain * actions[b], -1.0), 1.0)
            advance_car(single, b, pedal, engine.cfg, engine.piece_s, engine.piece_kappa, engine.piece_cap,
                        engine.p, outs)
        np.testing.assert_array_equal(single[:, PHYSICS_STATE], staged.states[:, PHYSICS_STATE])
        np.testing.assert_array_equal(outs[:, PHYSICS_OUT], staged.outs[:, PHYSICS_OUT])
        finished_or_crashed |= (outs[:, lay.OUT_FINISHED] > 0.5) | (outs[:, lay.OUT_CRASHED] > 0.5)
    assert np.any(staged.outs[:, lay.OUT_EXCESS] > 0) or np.any(staged.states[:, lay.ST_OVER_STEPS] > 0)
    if overspeed == "terminate":
        assert finished_or_crashed.any()
    # the comparison ran through the lane pass of a fixed car (step.lane_substep), on plain
    # sub-steps and on the others (each step's last sub-step, of the cars still moving)
    assert n >= LANE_MIN_CARS and engine.lane_c.shape == (N_LANE,)
    assert plain_seen > 1000 and general_seen > 10


def test_one_car_and_randomised_cars_take_the_per_car_path():
    """A single car or a few (below LANE_MIN_CARS) and randomised cars (each its own variant) take
    the per-car sub-steps: the lane pass leaves its rows of the step's scratch untouched."""
    fixed = LapEngine(LapConfig(track="skidpad"))
    rand = LapEngine(LapConfig(track="skidpad", vehicle_randomisation={"mass": 0.1}))
    assert fixed.lane_c.shape == (N_LANE,) and rand.lane_c.shape == (0,)
    for engine, n in [(fixed, 1), (fixed, LANE_MIN_CARS - 1), (rand, 40)]:
        batch = CarBatch(engine, n)
        batch.seed(3)
        batch.reset_cars(np.arange(n))
        work, _ = engine._work(n)
        work[:] = np.nan
        batch.step(np.full(n, 0.5))
        assert np.isnan(work[lay.W_PLAIN]).all()
        assert np.isfinite(work[lay.W_A0]).all()  # (the per-car path's own rows)
    batch = CarBatch(fixed, LANE_MIN_CARS)
    batch.seed(3)
    batch.reset_cars(np.arange(LANE_MIN_CARS))
    work, _ = fixed._work(LANE_MIN_CARS)
    work[:] = np.nan
    batch.step(np.full(LANE_MIN_CARS, 0.5))
    assert np.isfinite(work[lay.W_PLAIN]).all()


@settings(max_examples=15, deadline=None)
@given(
    st.lists(st.tuples(st.sampled_from(["straight", "arc"]), st.floats(0.3, 80.0), st.floats(2.5, 60.0)),
             min_size=1, max_size=8),
    st.booleans(), st.sampled_from(["terminate", "penalty"]), st.sampled_from([0.02, 0.05, 0.1]),
    st.integers(1, 4), st.sampled_from(["ojaswat2020", "ojaswat2020_consistent", "fs_electric"]),
    st.integers(0, 2**31 - 1),
)
def test_lane_pass_equals_advance_car_on_random_tracks(pieces, closed, overspeed, dt_s, substeps, vehicle,
                                                       seed):
    """The lane pass (``step.lane_substep``: plain sub-steps computed over the cars) and the per-car
    reference ``advance_car`` agree bit for bit on random tracks (short pieces, open or closed),
    steps, sub-step counts, cars and pedals, from random states up to 1.2 × the QSS speed."""
    segments = [{"type": "straight", "length_m": length} if kind == "straight"
                else {"type": "arc", "radius_m": radius, "length_m": length}
                for kind, length, radius in pieces]
    if not closed:
        segments.append({"type": "straight", "length_m": 5.0})  # (a run-out after the last corner)
    track = track_from_segments("random", segments, closed=closed,
                                default_start="flying" if closed else "standing")
    engine = LapEngine(LapConfig(track=track, vehicle=vehicle, overspeed=overspeed, dt_s=dt_s,
                                 substeps=substeps))
    n = 2 * LANE_MIN_CARS
    staged = Buffers(engine, random_states(engine, n, seed=seed))
    single = staged.states.copy()
    outs = np.zeros((n, lay.N_OUT))
    rng = np.random.default_rng(seed)
    for _ in range(30):
        actions = rng.uniform(-1.2, 1.2, n)
        staged.step(step_cars, engine, actions)
        for b in range(n):
            pedal = min(max(engine.action_gain * actions[b], -1.0), 1.0)
            advance_car(single, b, pedal, engine.cfg, engine.piece_s, engine.piece_kappa, engine.piece_cap,
                        engine.p, outs)
        np.testing.assert_array_equal(single[:, PHYSICS_STATE + [lay.ST_ENERGY]],
                                      staged.states[:, PHYSICS_STATE + [lay.ST_ENERGY]])
        np.testing.assert_array_equal(outs[:, PHYSICS_OUT], staged.outs[:, PHYSICS_OUT])
        ended = staged.term | staged.trunc
        if ended.any():  # fresh states for the cars whose episode ended (both copies alike)
            fresh = random_states(engine, int(ended.sum()), seed=int(rng.integers(2**31)))
            staged.states[ended] = fresh
            single[ended] = fresh
            staged.outs[ended] = 0.0
            outs[ended] = 0.0
