"""Parity of the engine's code paths (issue 7 §4).

* The parallel batched kernel gives bit for bit what the serial one gives, on ≥ 512 cars (one
  block per thread, a partial last block; one thread), through crashes, finishes and slides; any
  partition of the cars into lane blocks gives the one-block step.
* ``kernel.advance_car`` (one car, the reference driver's physics) and the staged batched step
  (``step.step_range``: stage by stage over the cars) compute the same physics bit for bit; for a
  fixed car the batched step's lane pass (``step.lane_substeps``, SIMD over the cars) too, also on
  random tracks (a property test), and one car, a few cars or randomised cars take the per-car path.
* The reward is exactly the sum of its named parts, and the single env and the vector env report
  the same parts (``info["rewards"]``) along the same trajectories.
"""

from __future__ import annotations

import os

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fs_lap_env.envs.lap import FSLapEnv
from fs_lap_env.envs.vector import FSLapVectorEnv
from fs_lap_env.models.track import track_from_segments
from fs_lap_env.sim import layout as lay
from fs_lap_env.sim.batch import CarBatch
from fs_lap_env.sim.engine import LapConfig, LapEngine
from fs_lap_env.sim.kernel import advance_car
from fs_lap_env.models.vehicle import N_LANE
from fs_lap_env.sim.step import (LANE_MIN_CARS, PARALLEL_BLOCK, PARALLEL_MIN_CARS, lane_step_range,
                                 parallel_block_cars, step_cars, step_cars_parallel, step_cars_threaded)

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


@pytest.mark.parametrize("overspeed, n, threads, block", [
    ("terminate", 1000, 2, None), ("penalty", 1000, 2, None), ("terminate", 520, 2, None),
    ("terminate", 1000, 1, None), ("penalty", 520, 2, 128)])
def test_parallel_kernel_equals_serial_bit_for_bit(overspeed, n, threads, block):
    """One block per thread (``step_cars_threaded``): 1000 cars on 2 threads are blocks of 512 and
    488 cars (a partial block of the lane pass), 520 cars 272 and 248; on 1 thread one block. Blocks
    of 128 cars (the old fixed size) end in one of 8, shorter than LANE_MIN_CARS (the per-car path)."""
    threads = min(threads, numba.config.NUMBA_NUM_THREADS)
    engine = LapEngine(LapConfig(track="skidpad", overspeed=overspeed, stall_fraction=0.3,
                                 observe_lap_fraction=True, privileged_qss=True))
    assert n >= PARALLEL_MIN_CARS
    if block is not None:
        assert 0 < n % block < LANE_MIN_CARS
    start = random_states(engine, n, seed=1)
    serial, parallel = Buffers(engine, start), Buffers(engine, start)

    def kernel(*args):
        return step_cars_threaded(*args) if block is None else step_cars_parallel(*args, block)

    rng = np.random.default_rng(2)
    ended_total = 0
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        for _ in range(60):
            actions = rng.uniform(-1.5, 1.5, n)
            ended_s = serial.step(step_cars, engine, actions)
            ended_p = parallel.step(kernel, engine, actions)
            assert ended_s == ended_p
            ended_total += ended_s
            for a, b in zip(serial.arrays(), parallel.arrays()):
                np.testing.assert_array_equal(a, b)
    finally:
        numba.set_num_threads(before)
    # the comparison covered episode ends and slides
    assert ended_total > 0
    assert np.any(serial.states[:, lay.ST_OVER_STEPS] > 0)


def test_the_batched_step_reproduces_its_recorded_digests():
    """The vector env's lane step (24 and 20 cars) and parallel kernel (520 cars) give, bit for bit,
    the observations, rewards, flags and every ``info`` array that the code before the batched step's
    reorderings gave (2274d53: options and lookaheads inside the observation's loop, the preview walk
    inlined, settings read per car), recorded as digests by ``scripts/make_lane_golden.py``: every
    observation option, both overspeed modes, distance progress, stall, laps, episode ends."""
    import importlib.util
    import json
    from pathlib import Path

    root = Path(__file__).parents[1]
    spec = importlib.util.spec_from_file_location("lane_golden", root / "scripts" / "make_lane_golden.py")
    recipe = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(recipe)
    golden = json.loads((root / "tests" / "data" / "lane_step_golden.json").read_text())
    assert sorted(golden) == sorted(recipe.CASES)
    for name, case in recipe.CASES.items():
        got = recipe.record(*case)
        assert sorted(got) == sorted(golden[name]), name
        changed = [key for key in got if got[key] != golden[name][key]]
        assert not changed, f"{name}: {changed}"
    # the cases cover episode ends (lap summaries) in every case
    assert all("info.lap.lap_time_s" in golden[name] for name in golden)


def test_num_threads_is_numbas_thread_count(monkeypatch):
    """``_openmp.num_threads`` (read by the parallel kernel's caller every step, for its block size)
    is ``numba.get_num_threads()``, after ``numba.set_num_threads`` too; once the layer is loaded it
    reads the count through Numba's own reader, and without that reader it asks
    ``get_num_threads``."""
    from fs_lap_env import _openmp

    import threading

    _openmp.load_threads()
    assert _openmp._read_thread_count is not None  # (this Numba has the reader the fast path uses)
    before = numba.get_num_threads()
    try:
        for count in range(1, numba.config.NUMBA_NUM_THREADS + 1):
            numba.set_num_threads(count)
            assert _openmp.num_threads() == numba.get_num_threads() == count
        # the count is each thread's own (set_num_threads in this thread is not another's)
        numba.set_num_threads(1)
        seen = {}

        def other_thread():
            seen["fresh"] = (_openmp.num_threads(), numba.get_num_threads())
            numba.set_num_threads(1)
            seen["set"] = _openmp.num_threads()

        worker = threading.Thread(target=other_thread)
        worker.start()
        worker.join()
        assert seen["fresh"][0] == seen["fresh"][1] == numba.config.NUMBA_NUM_THREADS
        assert seen["set"] == 1 and _openmp.num_threads() == 1
        # without the reader, or when it reads nothing usable, get_num_threads answers
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        monkeypatch.setattr(_openmp, "_read_thread_count", None)
        assert _openmp.num_threads() == numba.config.NUMBA_NUM_THREADS
        monkeypatch.setattr(_openmp, "_read_thread_count", lambda: 0)
        assert _openmp.num_threads() == numba.config.NUMBA_NUM_THREADS
    finally:
        numba.set_num_threads(before)


def test_the_parallel_kernel_gets_one_block_per_thread(monkeypatch):
    """``step_cars_threaded`` passes ``parallel_block_cars`` of the batch and the current thread count
    (parity holds for any block size, so only this shows which one the engine runs)."""
    import fs_lap_env.sim.step as step_module

    seen = []
    monkeypatch.setattr(step_module, "step_cars_parallel", lambda *args: seen.append(args[-1]) or 0)
    states = np.zeros((1000, lay.N_STATE))
    assert step_cars_threaded(states, *range(24)) == 0
    assert seen == [parallel_block_cars(1000, numba.get_num_threads())]
    # the block sizes the parity test's docstring names, and on a bigger machine
    assert [parallel_block_cars(n, t) for n, t in [(1000, 2), (520, 2), (1000, 1), (1024, 8), (900, 8),
                                                   (1030, 8), (100, 2), (1041, 0)]] == \
        [512, 272, 1008, 128, 128, 144, 128, 1056]


@pytest.mark.parametrize("threads", [1, 2, 3, 4, 8, 16, 64])
def test_parallel_blocks_cover_every_car_once(threads):
    """``parallel_block_cars``: at most one block per thread, each a multiple of 16 cars and at least
    PARALLEL_BLOCK (the last one may be shorter), together exactly the cars 0 … n − 1."""
    for n in [1, 15, 16, 127, 128, 129, 500, 512, 520, 900, 1000, 1024, 1030, 4096, 10_007]:
        size = parallel_block_cars(n, threads)
        assert size % 16 == 0 and size >= PARALLEL_BLOCK
        blocks = [(b0, min(b0 + size, n)) for b0 in range(0, n, size)]
        assert len(blocks) <= threads
        assert blocks[0][0] == 0 and blocks[-1][1] == n
        assert all(lo < hi and hi == nxt for (lo, hi), (nxt, _) in zip(blocks, blocks[1:] + [(n, n)]))


def test_any_partition_of_the_cars_gives_the_same_step():
    """The cars are independent: the lane step run over any partition of them into blocks of 16 cars
    or more gives bit for bit the one-block step, through slides. (A shorter block, such as the last
    one of the parallel kernel can be, takes the per-car path: the parity test's 128-car blocks
    cover it.)"""
    engine = LapEngine(LapConfig(track="fb2020_endurance", overspeed="penalty", stall_fraction=0.3))
    n = 300
    start = random_states(engine, n, seed=5)
    whole, parts = Buffers(engine, start), Buffers(engine, start)
    rng = np.random.default_rng(6)
    for _ in range(30):
        actions = rng.uniform(-1.5, 1.5, n)
        whole.step(step_cars, engine, actions)
        cuts = np.sort(rng.choice(np.arange(LANE_MIN_CARS, n - LANE_MIN_CARS), 3, replace=False))
        edges = [0]
        for c in cuts:  # blocks of at least LANE_MIN_CARS cars
            if c - edges[-1] >= LANE_MIN_CARS and n - c >= LANE_MIN_CARS:
                edges.append(int(c))
        edges.append(n)
        tables = kernel_args(engine, parts.states)
        for b0, b1 in zip(edges, edges[1:]):
            lane_step_range(b0, b1, parts.states, actions, *tables, parts.outs, parts.rewards, parts.obs,
                            parts.work, parts.term, parts.trunc, parts.cols)
        for a, b in zip(whole.arrays(), parts.arrays()):
            np.testing.assert_array_equal(a, b)
    assert np.any(whole.states[:, lay.ST_OVER_STEPS] > 0)  # slides were compared too


def advance_each_car_and_compare(engine, actions, single, outs, staged):
    """Advance every car of ``single`` one step by ``kernel.advance_car`` (outputs into ``outs``) and
    assert its physics state, energy and outputs equal the staged step's (``staged``), bit for bit."""
    for b in range(single.shape[0]):
        pedal = min(max(engine.action_gain * actions[b], -1.0), 1.0)
        advance_car(single, b, pedal, engine.cfg, engine.piece_s, engine.piece_kappa, engine.piece_cap,
                    engine.p, outs)
    np.testing.assert_array_equal(single[:, PHYSICS_STATE + [lay.ST_ENERGY]],
                                  staged.states[:, PHYSICS_STATE + [lay.ST_ENERGY]])
    np.testing.assert_array_equal(outs[:, PHYSICS_OUT], staged.outs[:, PHYSICS_OUT])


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
        advance_each_car_and_compare(engine, actions, single, outs, staged)
        finished_or_crashed |= (outs[:, lay.OUT_FINISHED] > 0.5) | (outs[:, lay.OUT_CRASHED] > 0.5)
    assert np.any(staged.outs[:, lay.OUT_EXCESS] > 0) or np.any(staged.states[:, lay.ST_OVER_STEPS] > 0)
    if overspeed == "terminate":
        assert finished_or_crashed.any()
    # the comparison ran through the lane pass of a fixed car (step.lane_substeps), on plain
    # sub-steps and on the others (each step's last sub-step, of the cars still moving)
    assert n >= LANE_MIN_CARS and engine.lane_c.shape == (N_LANE,)
    assert plain_seen > 1000 and general_seen > 10


def test_one_car_and_randomised_cars_take_the_per_car_path():
    """A single car or a few (below LANE_MIN_CARS) and randomised cars (each its own variant) take
    the per-car sub-steps: the lane pass leaves its rows of the step's scratch untouched; from
    LANE_MIN_CARS fixed cars on it fills them."""
    fixed = LapEngine(LapConfig(track="skidpad"))
    rand = LapEngine(LapConfig(track="skidpad", vehicle_randomisation={"mass": 0.1}))
    assert fixed.lane_c.shape == (N_LANE,) and rand.lane_c.shape == (0,)
    for engine, n, lanes in [(fixed, 1, False), (fixed, LANE_MIN_CARS - 1, False), (rand, 40, False),
                             (fixed, LANE_MIN_CARS, True)]:
        batch = CarBatch(engine, n)
        batch.seed(3)
        batch.reset_cars(np.arange(n))
        work, _ = engine._work(n)
        work[:] = np.nan
        batch.step(np.full(n, 0.5))
        if lanes:
            assert np.isfinite(work[lay.W_PLAIN]).all()
        else:
            assert np.isnan(work[lay.W_PLAIN]).all()
            assert np.isfinite(work[lay.W_A0]).all()  # (the per-car path's own rows)


@pytest.mark.parametrize("track, vehicle, options", [
    ("fb2020_endurance", "ojaswat2020", {}),
    ("fb2020_endurance", "ojaswat2020_consistent", {"braking_lookahead": True, "throttle_lookahead": True}),
    ("skidpad", "fs_electric", {"exact_braking_need": True, "substeps": 4}),
    ("acceleration", "ojaswat2020", {"observe_lap_fraction": True, "privileged_qss": True}),
    (SHORT_TRACK, "ojaswat2020_consistent", {"braking_lookahead": True, "exact_braking_need": True,
                                              "observe_lap_fraction": True, "overspeed": "penalty"}),
])
def test_lane_observation_equals_the_per_car_observation(track, vehicle, options):
    """The lane step's observation (``observe.observe_cars_lane``: 1/a⁻, margin and gear over the
    cars) equals the per-car one (``observe_cars_tabled``, the single env's) bit for bit, with every
    observation option, on open and closed tracks, cars braking at constant or grip-limited
    deceleration, over random pedals and random starts with episode ends and restarts."""
    from fs_lap_env.sim.observe import observe_cars_tabled

    engine = LapEngine(LapConfig(track=track, vehicle=vehicle, random_start=True, **options))
    n = LANE_MIN_CARS + 8
    batch = CarBatch(engine, n)
    batch.seed(11)
    batch.reset_cars(np.arange(n))
    rng = np.random.default_rng(4)
    ended_seen = 0
    for _ in range(400):
        batch.step(rng.uniform(-0.5, 1.0, n))
        tables = engine.kernel_tables(batch.states)
        cfg, piece_s, piece_kappa, piece_cap, car_p, _lane_c, qss_s, _qss_t, qss_v = tables[:9]
        preview_m, pv = tables[10], tables[11:]
        ref = np.full_like(batch.obs, np.nan)
        observe_cars_tabled(batch.states, cfg, piece_s, piece_kappa, piece_cap, preview_m, car_p, qss_s,
                            qss_v, *pv, ref)
        assert (batch.obs.view(np.int32) == ref.view(np.int32)).all()
        ended = np.flatnonzero(batch.terminated | batch.truncated)
        ended_seen += ended.size
        if ended.size:
            batch.reset_cars(ended)
    assert engine.lane_c.shape == (N_LANE,) and ended_seen > 0


def test_reward_is_the_sum_of_its_parts_and_vector_reports_the_same_parts():
    kwargs = dict(track=SHORT_TRACK, overspeed="terminate", stall_fraction=0.2)
    n = 3
    vec = FSLapVectorEnv(num_envs=n, **kwargs)
    singles = [FSLapEnv(**kwargs) for _ in range(n)]
    vec.reset(seed=10)
    for i, env in enumerate(singles):
        env.reset(seed=10 + i)
    rng = np.random.default_rng(5)
    seen = {name: False for name in lay.REWARD_PARTS}
    sums = [dict.fromkeys(lay.REWARD_PARTS, 0.0) for _ in range(n)]
    done = np.zeros(n, dtype=bool)
    for _ in range(400):
        # car 0: the reference driver (finishes); car 1: full throttle (leaves the track);
        # car 2: the reference with noise (slides, stalls or finishes)
        actions = np.clip(vec.reference_actions()[:, 0] + rng.normal(0.0, 0.6, n) * [0, 0, 1], -1, 1)
        actions[1] = 1.0
        _, rewards, term, trunc, info = vec.step(actions[:, None].astype(np.float32))
        for i, env in enumerate(singles):
            if done[i]:
                continue
            _, r, t, tr, sinfo = env.step(actions[i:i + 1].astype(np.float32))
            parts = sinfo["rewards"]
            assert list(parts) == list(lay.REWARD_PARTS)
            assert r == parts["progress"] + parts["time"] + parts["overspeed"] + parts["crash"]
            assert rewards[i] == r
            for name in lay.REWARD_PARTS:
                assert info["rewards"][name][i] == parts[name]
                seen[name] |= parts[name] != 0.0
                sums[i][name] += parts[name]
            done[i] = t or tr
            if done[i]:  # the episode's sums of the parts, summed in the kernel, in both lap summaries
                for name in lay.REWARD_PARTS:
                    assert sinfo["lap"][f"return_{name}_s"] == sums[i][name]
                    assert info["lap"][f"return_{name}_s"][i] == sums[i][name]
        if done.all():
            break
    assert done.all()
    assert seen["progress"] and seen["time"] and seen["crash"]


@pytest.mark.parametrize("settings", [
    {"random_start": True},
    {},
    {"start": "flying", "random_start": True},
    {"track": "skidpad", "laps": 3, "random_start": True},
    {"track": "acceleration", "random_start": True, "privileged_qss": True, "observe_lap_fraction": True},
])
def test_batched_start_equals_start_state_bit_for_bit(settings):
    """The compiled batched reset (``start_states``) writes, car for car, the row and observation
    that ``start_state`` + ``observe`` give from the same generator (closed, open, standing,
    flying, multi-lap), and leaves the other cars' rows alone."""
    from gymnasium.utils import seeding

    e = LapEngine(LapConfig(**settings))
    n = 200
    idx = np.arange(0, n, 3)
    states = np.full((n, lay.N_STATE), 7.0)
    obs = np.full((n, e.obs_dim), 7.0, dtype=np.float32)
    e.start_states([seeding.np_random(i)[0] for i in range(n)], idx, states, obs)
    ref_rngs = [seeding.np_random(i)[0] for i in range(n)]
    ref = np.array([e.start_state(ref_rngs[i], None) for i in idx])
    ref_obs = np.zeros((len(idx), e.obs_dim), dtype=np.float32)
    e.observe(ref, ref_obs)
    np.testing.assert_array_equal(states[idx], ref)
    np.testing.assert_array_equal(obs[idx], ref_obs)
    others = np.setdiff1d(np.arange(n), idx)
    assert np.all(states[others] == 7.0) and np.all(obs[others] == 7.0)
    if settings.get("random_start"):
        assert len(np.unique(states[idx, lay.ST_POS])) == len(idx)  # the draws are each car's own


def test_lap_summaries_equal_lap_summary_per_car():
    """The vector env's batched lap summaries hold, for each ended car, exactly ``lap_summary``'s
    values (same keys, types by kind), and zeros for the others."""
    from fs_lap_env.sim.engine import lap_summaries, lap_summary

    vec = FSLapVectorEnv(num_envs=64, random_start=True, overspeed="terminate")
    vec.reset(seed=3)
    b = vec._batch
    rng = np.random.default_rng(0)
    seen = 0
    for _ in range(400):
        vec.step(rng.uniform(-0.2, 1.0, size=(64, 1)).astype(np.float32))
        ended = b.terminated | b.truncated
        if not ended.any():
            continue
        batched = lap_summaries(vec.engine, b.states, b.outs, ended)
        for i in np.flatnonzero(ended):
            one = lap_summary(vec.engine, b.states[i], b.outs[i])
            assert list(one) == list(batched)
            for key, value in one.items():
                got = batched[key][i]
                assert type(value)(got) == value or (value != value and got != got), key
                assert batched[key].dtype == (bool if isinstance(value, bool) else
                                              np.int64 if isinstance(value, int) else float)
        for key in batched:
            assert not np.any(batched[key][~ended])
        seen += int(ended.sum())
    assert seen > 0


def test_kernel_choice_runs_the_faster_kernel_and_measures_again():
    """``KernelChoice`` times the two kernels in alternating runs of ``run_calls`` calls (serial's
    first), then holds the one with the lower median wall time (for ``first_hold_steps`` calls
    after its first decision, ``hold_steps`` after the later ones), and then times both again;
    ``prepare`` runs once, just before the parallel kernel's first call."""
    from fs_lap_env.sim.choice import KernelChoice

    now = [0.0]
    cost = {"serial": 3.0, "parallel": 1.0}
    calls: list[str] = []

    def kernel(name):
        def run(x):
            calls.append(name)
            now[0] += cost[name]
            return x + 1
        return run

    choice = KernelChoice(kernel("serial"), kernel("parallel"), probe_steps=8, hold_steps=10, run_calls=2,
                          first_hold_steps=3, clock=lambda: now[0], prepare=lambda: calls.append("prepare"))
    assert [choice(k) for k in range(8)] == [k + 1 for k in range(8)]
    assert calls == ["serial", "serial", "prepare", "parallel", "parallel", "serial", "serial", "parallel",
                     "parallel"]
    calls.clear()
    for k in range(3):  # the first decision holds for first_hold_steps calls
        choice(k)
    assert calls == ["parallel"] * 3
    for k in range(8):
        choice(k)
    calls.clear()
    for k in range(10):
        choice(k)
    assert calls == ["parallel"] * 10
    cost.update(serial=0.5)  # the machine's load changed: serial is now faster
    for k in range(8):
        choice(k)
    calls.clear()
    for k in range(10):
        choice(k)
    assert calls == ["serial"] * 10
    calls.clear()
    for k in range(4):  # hold_steps over: both are timed again, serial's run first
        choice(k)
    assert calls == ["serial", "serial", "parallel", "parallel"]


def test_kernel_choice_medians_ignore_a_slow_first_call_per_run():
    """The first parallel call of each run pays the threads' wake-up; the medians of the runs
    still see the parallel kernel as the faster one. Probe settings that would time the kernels
    unequally often are refused."""
    from fs_lap_env.sim.choice import KernelChoice

    now = [0.0]
    last = [""]

    def kernel(name):
        def run():
            slow_first = name == "parallel" and last[0] != "parallel"
            now[0] += (6.0 if slow_first else 1.0) if name == "parallel" else 2.0
            last[0] = name
        return run

    choice = KernelChoice(kernel("serial"), kernel("parallel"), clock=lambda: now[0])
    for _ in range(16):
        choice()
    assert choice.chosen == 1
    for probe_steps, run_calls in ((4, 4), (12, 4), (16, 0)):
        with pytest.raises(ValueError, match="probe_steps"):
            KernelChoice(kernel("serial"), kernel("parallel"), probe_steps=probe_steps, run_calls=run_calls)


def test_package_import_loads_no_threads_and_leaves_the_environment_as_it_was():
    """Importing the package sets nothing in the environment and loads no threading layer:
    ``multiprocessing``'s start method can still be chosen, and a process forked after the import
    can run the parallel kernels. ``_openmp.load_threads`` (run before the first parallel call)
    loads it with passive waiting and the bounded spin and leaves neither OMP_WAIT_POLICY nor
    GOMP_SPINCOUNT behind; a user's values are kept."""
    import subprocess
    import sys

    code = """
import multiprocessing, os, sys
import fs_lap_env
from fs_lap_env._openmp import load_threads
seen = [os.environ.get("GOMP_SPINCOUNT"), os.environ.get("OMP_WAIT_POLICY")]
multiprocessing.set_start_method("spawn")  # raises if the threading layer was loaded on import
if hasattr(os, "fork"):
    pid = os.fork()
    if pid == 0:  # the child runs a parallel kernel (Numba stops a child forked after OpenMP started)
        cars = [fs_lap_env.load_vehicle(name) for name in ("ojaswat2020", "fs_electric")]
        fs_lap_env.batch_lap_times("skidpad", cars)
        os._exit(0)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0, status
load_threads()
import numba
seen += [os.environ.get("GOMP_SPINCOUNT"), os.environ.get("OMP_WAIT_POLICY"), numba.threading_layer() != ""]
print(*seen)
"""
    env = {k: v for k, v in os.environ.items() if k not in ("GOMP_SPINCOUNT", "OMP_WAIT_POLICY")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["None", "None", "None", "None", "True"]
    user = {**env, "GOMP_SPINCOUNT": "0", "OMP_WAIT_POLICY": "ACTIVE"}
    out = subprocess.run([sys.executable, "-c", code], env=user, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["0", "ACTIVE", "0", "ACTIVE", "True"]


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
    """The lane pass (``step.lane_substeps``: plain sub-steps computed over the cars) and the per-car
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
    plain_seen = 0
    for _ in range(30):
        actions = rng.uniform(-1.2, 1.2, n)
        staged.work[lay.W_PLAIN] = np.nan
        staged.step(step_cars, engine, actions)
        plain_seen += int(np.sum(staged.work[lay.W_PLAIN] > 0.5))
        assert not np.isnan(staged.work[lay.W_PLAIN]).any()  # (the lane pass ran)
        advance_each_car_and_compare(engine, actions, single, outs, staged)
        ended = staged.term | staged.trunc
        if ended.any():  # fresh states for the cars whose episode ended (both copies alike)
            fresh = random_states(engine, int(ended.sum()), seed=int(rng.integers(2**31)))
            staged.states[ended] = fresh
            single[ended] = fresh
            staged.outs[ended] = 0.0
            outs[ended] = 0.0
    assert plain_seen > 0


def test_car_rows_are_padded_off_4k_multiples():
    """The step's per-car rows (work, info columns) hold every car, and from 64 cars on consecutive
    rows start 128 B apart modulo 4 KiB (``layout.car_row_width``); the engine allocates them so."""
    for n in (1, 15, 63, 64, 70, 511, 512, 1000, 1024, 4096, 5000):
        width = lay.car_row_width(n)
        assert width >= n
        if n < 64:
            assert width == n
        else:
            assert (width * 8) % 4096 == 128 and width - n <= 527
    engine = LapEngine(LapConfig(track="skidpad"))
    work, cols = engine._work(1024)
    assert work.shape == (lay.N_WORK, lay.car_row_width(1024)) and cols.shape[1] == work.shape[1]
    assert work.flags.c_contiguous and cols.flags.c_contiguous

