"""The batched control step: the compiled kernels that string physics, episode and observation.

``step_cars`` advances any number of cars by one control step in one compiled call (the
single env calls it with one car, the vector envs with all of theirs); ``step_cars_parallel``
spreads the cars over the CPU cores in blocks and gives bit-identical results (tested), and
``step_cars_threaded`` calls it with one block per thread (the engine's parallel kernel).
Each car drives its own track of the packed layout (``layout``'s note; ``sim.packing``).

Numba's on-disk cache of a compiled function is keyed on its own file only, not on the files of the
functions it inlines: these kernels inline ``kernel``, ``episode``, ``observe`` and ``layout``, and
the functions they call compiled on their own (``lane_substeps`` here, ``observe.observe_cars_lane``,
``observe.preview_walk_call``) inline ``models.vehicle`` and ``layout`` too. After changing any of
those, delete the ``__pycache__/*.nbi|*.nbc`` files of this package (touching this file alone leaves
``observe_cars_lane``'s stale copy in place).
"""

from __future__ import annotations

import functools

import numpy as np
from numba import njit, prange
from numba.np.unsafe.ndarray import to_fixed_tuple

from fs_lap_env._openmp import load_threads, num_threads
from fs_lap_env.models.vehicle import N_LANE, pedal_accel_lane
from fs_lap_env.sim.episode import count_ended, end_step, episode_settings
from fs_lap_env.sim.kernel import (
    accel,
    add_traction_energy,
    begin_step,
    midpoint_accel,
    move_substep,
    moving,
    plain_substep,
)
from fs_lap_env.sim.layout import (
    CF_DT,
    CF_GAIN,
    CF_NSUB,
    OUT_DS,
    OUT_DT,
    ST_ENERGY,
    ST_FINISH,
    ST_PIECE,
    ST_POS,
    ST_TRAV,
    ST_V,
    W_A,
    W_A0,
    W_CAP,
    W_DS,
    W_END,
    W_KAPPA,
    W_PEDAL,
    W_PLAIN,
    W_POS,
    W_REM,
    W_TRAV,
    W_V,
    W_V1,
    W_WORK_J,
    clip_pedal,
    clip_pedal_by,
)
from fs_lap_env.sim.observe import observe_car_tabled, observe_cars_lane


# From this many cars on, a fixed car's sub-steps take the lane pass (``lane_substeps``): for one car
# (the single env) its gathering and the vector loop's set-up cost more than they save (the single
# env's step measured 1.47-1.50 × CartPole-v1 with it, 1.96-2.02 without, same runs).
LANE_MIN_CARS = 16


@njit(cache=True, inline="always")
def step_range(b0, b1, states, actions, cfg, piece_s, piece_kappa, piece_cap, car_p, lane_c, qss_s, qss_t,
               qss_v, piece_grid, preview_m, pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand, outs, rewards,
               obs, work, terminated, truncated, info_cols):
    """Step cars b0…b1−1: pedal, sub-steps, reward parts, stall, episode flags, observe.

    ``car_p`` holds one packed vehicle per car (row b: car b's; ``layout``'s note). When every car
    is the same car, ``lane_c`` holds its ``vehicle.lane_constants`` and, from ``LANE_MIN_CARS`` cars
    on, the step is ``lane_step_range``'s (SIMD over the cars, the same numbers); otherwise (``lane_c``
    empty, or fewer cars) it is ``step_range_per_car``'s.
    """
    if lane_c.shape[0] == N_LANE and b1 - b0 >= LANE_MIN_CARS:
        lane_step_range(b0, b1, states, actions, cfg, piece_s, piece_kappa, piece_cap, car_p, lane_c, qss_s,
                        qss_t, qss_v, piece_grid, preview_m, pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand,
                        outs, rewards, obs, work, terminated, truncated, info_cols)
    else:
        step_range_per_car(b0, b1, states, actions, cfg, piece_s, piece_kappa, piece_cap, car_p, lane_c,
                           qss_s, qss_t, qss_v, piece_grid, preview_m, pv_piece, pv_bucket, pv_seg,
                           pv_seg_obs, pv_cand, outs, rewards, obs, work, terminated, truncated, info_cols)


@njit(cache=True, inline="always")
def step_range_per_car(b0, b1, states, actions, cfg, piece_s, piece_kappa, piece_cap, car_p, lane_c, qss_s,
                       qss_t, qss_v, piece_grid, preview_m, pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand,
                       outs, rewards, obs, work, terminated, truncated, info_cols):
    """``step_range`` car by car (each car's own vehicle row; ``lane_c`` is not read).

    Stage by stage over the cars, and each sub-step in passes over them (the accelerations,
    then the move; ``work`` carries the accelerations between them): one car's sub-steps form
    one long dependency chain (divisions in the envelope), and the CPU overlaps the independent
    chains of neighbouring cars only when their code follows closely. Each car computes exactly
    what ``kernel.advance_car`` computes (tested).
    """
    h = cfg[CF_DT] / int(cfg[CF_NSUB])
    for b in range(b0, b1):
        begin_step(outs, b)
    for _k in range(int(cfg[CF_NSUB])):
        for b in range(b0, b1):
            if moving(outs, b):
                work[W_A0, b] = accel(states, b, clip_pedal(cfg, actions[b]), states[b, ST_V], piece_kappa,
                                      car_p[b])
        for b in range(b0, b1):
            if moving(outs, b):
                work[W_A, b] = midpoint_accel(states, b, clip_pedal(cfg, actions[b]), h, work[W_A0, b],
                                              piece_kappa, car_p[b])
        for b in range(b0, b1):
            if moving(outs, b):
                general_substep(states, b, h, work[W_A0, b], work[W_A, b], cfg, piece_s, piece_cap, car_p[b],
                                outs)
    settings = episode_settings(cfg)
    for b in range(b0, b1):
        end_step(b, states, cfg, settings, qss_s, qss_t, qss_v, piece_grid, outs, rewards, terminated,
                 truncated, info_cols)
    for b in range(b0, b1):
        observe_car_tabled(states, b, cfg, piece_s, piece_kappa, piece_cap, preview_m, car_p[b], qss_s, qss_v,
                           pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand, obs)


@njit(cache=True, error_model="numpy", _nrt=False)
def lane_step_range(b0, b1, states, actions, cfg, piece_s, piece_kappa, piece_cap, car_p, lane_c, qss_s,
                    qss_t, qss_v, piece_grid, preview_m, pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand,
                    outs, rewards, obs, work, terminated, truncated, info_cols):
    """``step_range`` for cars b0…b1−1 that are all the one car ``car_p[0]`` (its lane constants
    ``lane_c``): the sub-steps by ``lane_substeps``, the reward parts car by car, the observation by
    ``observe.observe_cars_lane``. (A function of its own, not inlined: the two kernels share one
    compiled copy, and the per-car kernel ``step_cars_per_car`` has no call to it in its code.)"""
    h = cfg[CF_DT] / int(cfg[CF_NSUB])
    for b in range(b0, b1):
        begin_step(outs, b)
    lane_substeps(b0, b1, int(cfg[CF_NSUB]), states, actions, cfg, h, piece_s, piece_kappa, piece_cap,
                  car_p[0], lane_c, outs, work)
    settings = episode_settings(cfg)
    for b in range(b0, b1):
        end_step(b, states, cfg, settings, qss_s, qss_t, qss_v, piece_grid, outs, rewards, terminated,
                 truncated, info_cols)
    observe_cars_lane(b0, b1, states, cfg, piece_s, piece_kappa, piece_cap, preview_m, car_p[0], lane_c,
                      qss_s, qss_v, pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand, obs, work)


@njit(cache=True, inline="always")
def general_substep(states, b, h, a0, a, cfg, piece_s, piece_cap, p, outs):
    """Car ``b``'s sub-step given its accelerations: ``kernel.move_substep`` and its traction energy."""
    v0, trav0 = states[b, ST_V], states[b, ST_TRAV]
    move_substep(states, b, h, a0, a, cfg, piece_s, piece_cap, p, outs)
    # docs/model.md §8 traction energy of the sub-step into ST_ENERGY
    add_traction_energy(states, b, v0, a0, a, h, states[b, ST_TRAV] - trav0, p)


@njit(cache=True, error_model="numpy", _nrt=False)
def lane_substeps(b0, b1, nsub, states, actions, cfg, h, piece_s, piece_kappa, piece_cap, p, lane_c, outs,
                  work):
    """The ``nsub`` sub-steps of cars b0…b1−1, all the one car ``p`` (its lane constants ``lane_c``),
    with the arithmetic vectorised over the cars (SIMD); the same numbers as ``kernel.advance_car``'s
    sub-steps.

    1. Gather each car's pedal, speed, position, distances and its piece's curvature, end and cap
       into unit-stride rows of ``work`` (loads at computed indices, ``piece_kappa[piece]``, keep
       a loop that also stores from vectorising), once per step.
    2. Per sub-step, on those rows only (this loop vectorises): a(v) and the midpoint acceleration
       by ``vehicle.pedal_accel_lane`` (the constants held as a tuple: values, not memory the loop
       might write), and the sub-step itself by ``kernel.plain_substep`` where it is plain.
    3. Per moving car: a plain sub-step's speed, distance and distance left into the rows, its clock
       and energy into ``outs`` and the state; any other (finish, stop, next piece, near the cap,
       slide) by ``kernel.move_substep`` on the car's state row, whose new values are then gathered
       back into the rows.
    4. The rows' position, distance and speed into the state rows, once per step.

    Unsigned car indices: no negative-index wrap-around test per access, which kept LLVM from
    vectorising. Cars that no longer move (finished or crashed in an earlier sub-step) get numbers
    from step 2 too, which nothing reads; their position, distance and speed rows stay as step 3
    gathered them after their last ``move_substep``, so step 4 writes back exactly what it left.
    After the call the rows ``W_V``, ``W_KAPPA`` and ``W_CAP`` hold every car's speed and its
    piece's curvature and cap. (A function of its own, not inlined: the two kernels share one
    compiled copy, and a call per block of cars costs nothing.)
    """
    c = to_fixed_tuple(lane_c, N_LANE)
    gain = cfg[CF_GAIN]  # (read once: the loop's stores would make it load cfg again per car)
    for j in range(b1 - b0):
        b = np.uint64(b0 + j)
        work[W_PEDAL, b] = clip_pedal_by(gain, actions[b])
        gather_car(states, b, piece_s, piece_kappa, piece_cap, work)
    pedal_row, v_row, kappa_row = work[W_PEDAL], work[W_V], work[W_KAPPA]
    a0_row, a_row = work[W_A0], work[W_A]
    pos_row, trav_row, rem_row, end_row, cap_row = work[W_POS], work[W_TRAV], work[W_REM], work[W_END], \
        work[W_CAP]
    plain_row, v1_row, ds_row, work_row = work[W_PLAIN], work[W_V1], work[W_DS], work[W_WORK_J]
    for _k in range(nsub):
        for j in range(b1 - b0):
            b = np.uint64(b0 + j)
            pedal, v, kappa = pedal_row[b], v_row[b], kappa_row[b]
            a0 = pedal_accel_lane(pedal, v, kappa, c)
            v_half = v + 0.5 * a0 * h  # (kernel.midpoint_accel)
            a = pedal_accel_lane(pedal, v_half if v_half > 0.0 else 0.0, kappa, c)
            a0_row[b] = a0
            a_row[b] = a
            plain, v1, ds, work_j = plain_substep(v, a0, a, h, pos_row[b], rem_row[b], end_row[b], cap_row[b],
                                                  trav_row[b], c)
            plain_row[b] = 1.0 if plain else 0.0
            v1_row[b] = v1
            ds_row[b] = ds
            work_row[b] = work_j
        for j in range(b1 - b0):
            b = np.uint64(b0 + j)
            if moving(outs, b):
                if plain_row[b] > 0.5:
                    ds = ds_row[b]
                    pos_row[b] = pos_row[b] + ds
                    trav = trav_row[b] + ds
                    trav_row[b] = trav
                    rem_row[b] = states[b, ST_FINISH] - trav  # (move_substep's rem)
                    outs[b, OUT_DS] += ds
                    outs[b, OUT_DT] += h
                    v_row[b] = v1_row[b]
                    states[b, ST_ENERGY] += work_row[b]
                else:
                    states[b, ST_POS] = pos_row[b]
                    states[b, ST_TRAV] = trav_row[b]
                    states[b, ST_V] = v_row[b]
                    general_substep(states, b, h, a0_row[b], a_row[b], cfg, piece_s, piece_cap, p, outs)
                    gather_car(states, b, piece_s, piece_kappa, piece_cap, work)
    for j in range(b1 - b0):
        b = np.uint64(b0 + j)
        states[b, ST_POS] = pos_row[b]
        states[b, ST_TRAV] = trav_row[b]
        states[b, ST_V] = v_row[b]


@njit(cache=True, inline="always")
def gather_car(states, b, piece_s, piece_kappa, piece_cap, work):
    """Car ``b``'s speed, position, distances and its piece's curvature, end and cap into column b of
    ``work``'s rows (``lane_substeps``)."""
    i = int(states[b, ST_PIECE])
    work[W_V, b] = states[b, ST_V]
    work[W_KAPPA, b] = piece_kappa[i]
    work[W_POS, b] = states[b, ST_POS]
    work[W_TRAV, b] = states[b, ST_TRAV]
    work[W_REM, b] = states[b, ST_FINISH] - states[b, ST_TRAV]  # (move_substep's rem)
    work[W_END, b] = piece_s[i + 1]
    work[W_CAP, b] = piece_cap[i]


# The step kernels run without Numba's reference counting (NRT): every array argument of
# the inlined per-car functions is an alias that NRT would incref and decref per car
# (atomic calls that cost ~3x the physics), and unboxing 18 arrays is cheaper without it.
# They allocate nothing (the work rows come from the caller). NumPy's error model
# (no zero-division checks) is the one the parallel loop body always uses, so the serial
# and parallel kernels share one semantics.
_KERNEL = dict(cache=True, error_model="numpy", _nrt=False)


@njit(**_KERNEL)
def first_nan(actions):
    """Index of the first NaN action, or −1."""
    for b in range(actions.shape[0]):
        if actions[b] != actions[b]:
            return b
    return -1


@njit(**_KERNEL)
def step_cars(states, actions, cfg, piece_s, piece_kappa, piece_cap, car_p, lane_c, qss_s, qss_t,
              qss_v, piece_grid, preview_m, pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand, outs, rewards,
              obs, terminated, truncated, work, info_cols):
    """Advance every car one step; fill outputs (reward parts included), rewards [s], episode
    flags and observations.

    ``actions`` are raw actions: pedal = clip(gain × action, −1, 1) (so ±inf clip to ±1).
    ``work`` is a scratch array of shape (N_WORK, ≥ cars); ``info_cols`` (N_INFO, ≥ cars) receives
    every car's position, speed, clock and reward parts in its first ``cars`` columns (the engine
    pads both, ``layout.car_row_width``) (written by the thread that stepped
    the car, so a caller need not read the rows that another core wrote).
    Returns the number of cars whose episode ended (terminated or truncated), or −1 − i when
    action i is the first NaN one, in which case nothing moved.
    """
    bad = first_nan(actions)
    if bad >= 0:
        return -1 - bad
    step_range(0, states.shape[0], states, actions, cfg, piece_s, piece_kappa, piece_cap, car_p, lane_c,
               qss_s, qss_t, qss_v, piece_grid, preview_m, pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand,
               outs, rewards, obs, work, terminated, truncated, info_cols)
    return count_ended(terminated, truncated)


@njit(**_KERNEL)
def step_cars_per_car(states, actions, cfg, piece_s, piece_kappa, piece_cap, car_p, lane_c, qss_s, qss_t,
                      qss_v, piece_grid, preview_m, pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand, outs,
                      rewards, obs, terminated, truncated, work, info_cols):
    """``step_cars`` for a batch that takes the per-car path anyway (fewer than ``LANE_MIN_CARS`` cars,
    or randomised cars): the same numbers, with no call to the lane step in its code. (With those
    calls in its code the one-car step measured 802 ns against 685 ns without, same process.)"""
    bad = first_nan(actions)
    if bad >= 0:
        return -1 - bad
    step_range_per_car(0, states.shape[0], states, actions, cfg, piece_s, piece_kappa, piece_cap, car_p,
                       lane_c, qss_s, qss_t, qss_v, piece_grid, preview_m, pv_piece, pv_bucket, pv_seg,
                       pv_seg_obs, pv_cand, outs, rewards, obs, work, terminated, truncated, info_cols)
    return count_ended(terminated, truncated)


# Below this the threads' start-up (~15 µs with passive OpenMP waiting) costs more than they
# save (measured on 2 cores: the cross-over is at 400-500 cars; more cores move it down).
PARALLEL_MIN_CARS = 512
# The fewest cars per block of the parallel kernel. Each block's lane passes have a set-up cost
# (the serial kernel run in blocks of 128 cars measured 124.9 µs per 1 024-car step, in one block
# 113.1 µs, same process), so each thread takes one contiguous block (``parallel_block_cars``), but
# none smaller than this.
PARALLEL_BLOCK = 128


@functools.lru_cache(maxsize=256)
def parallel_block_cars(n: int, threads: int) -> int:
    """Cars per block of the parallel kernel for ``n`` cars on ``threads`` threads: one block per
    thread, n / threads rounded up to a multiple of 16 cars (a block then starts 128 B into each
    work row, counted from the row's start), and at least ``PARALLEL_BLOCK``.

    Numba's OpenMP loop hands each thread a contiguous run of blocks anyway, so more, smaller blocks
    only add each block's set-up: on 2 cores, 1 024 cars from the line, the vector env step measured
    75.8 µs in two blocks of 512 cars against 81.1 µs in eight of 128 (medians of 11 alternating
    rounds, same process; CartPoleVectorEnv 132.0 µs). The cars are independent, so any partition
    gives the same numbers (tested). (Cached: uncached, the call measured 0.44 µs with ``timeit`` on
    a 2-core Zen 3 host, ~0.6 % of a parallel 1 024-car step there; callers pass ints.)"""
    threads = max(threads, 1)
    per_thread = (n + threads - 1) // threads
    per_thread = (per_thread + 15) // 16 * 16
    return max(per_thread, PARALLEL_BLOCK)


@njit(parallel=True, **_KERNEL)
def step_cars_parallel(states, actions, cfg, piece_s, piece_kappa, piece_cap, car_p, lane_c, qss_s, qss_t,
                       qss_v, piece_grid, preview_m, pv_piece, pv_bucket, pv_seg, pv_seg_obs, pv_cand, outs,
                       rewards, obs, terminated, truncated, work, info_cols, block_cars):
    """``step_cars`` with the cars spread over the CPU cores, in blocks of ``block_cars`` cars (any
    size ≥ 1 gives the same numbers; ``step_cars_threaded`` passes ``parallel_block_cars``'s).
    (The block size is an argument: ``numba.get_num_threads()`` in the kernel would keep it out of
    Numba's on-disk cache.)"""
    bad = first_nan(actions)
    if bad >= 0:
        return -1 - bad
    n = states.shape[0]
    size = max(block_cars, 1)
    for blk in prange((n + size - 1) // size):
        b0 = blk * size
        step_range(b0, min(b0 + size, n), states, actions, cfg, piece_s, piece_kappa, piece_cap,
                   car_p, lane_c, qss_s, qss_t, qss_v, piece_grid, preview_m, pv_piece, pv_bucket, pv_seg,
                   pv_seg_obs, pv_cand, outs, rewards, obs, work, terminated, truncated, info_cols)
    return count_ended(terminated, truncated)


def step_cars_threaded(*args) -> int:
    """``step_cars_parallel`` on ``step_cars``'s arguments, one block per thread of
    ``numba.get_num_threads()`` (``parallel_block_cars``): the parallel kernel that
    ``sim.choice.KernelChoice`` weighs against ``step_cars``. Loads the threading layer the package's
    way first (``_openmp.load_threads``, a no-op after the first call): an engine unpickled in a new
    process has no ``KernelChoice`` hook left to do it. The thread count is ``_openmp.num_threads``'s
    (``get_num_threads`` without its locks: ~1.5 µs less a step here)."""
    load_threads()
    return step_cars_parallel(*args, parallel_block_cars(args[0].shape[0], num_threads()))
