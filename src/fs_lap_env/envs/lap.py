"""Gymnasium environment: drive one lap of a track with one pedal, against the QSS optimum.

A thin adapter over ``fs_lap_env.sim.engine.LapEngine`` (one car).
"""

from __future__ import annotations

import math
from typing import Any
from collections.abc import Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from fs_lap_env.errors import EpisodeOrderError, InputError
from fs_lap_env.sim import layout as lay
from fs_lap_env.sim import schema
from fs_lap_env.sim.engine import LapConfig, LapEngine, lap_summary, pedal_actions_f32, scalar_action
from fs_lap_env.sim.settings import document_settings, takes_settings
from fs_lap_env.solvers.qss_grid import QSSResult


# the state and output columns the step reads (module constants: faster than attribute look-ups)
_ST_START, _ST_TRAV, _ST_V, _ST_T, _ST_POS = lay.ST_START, lay.ST_TRAV, lay.ST_V, lay.ST_T, lay.ST_POS
_ST_PIECE, _ST_P0 = lay.ST_PIECE, lay.ST_P0
_FLOAT_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))
_ST_HEAD = max(_ST_START, _ST_TRAV, _ST_V, _ST_T, _ST_POS, _ST_PIECE) + 1  # the step reads columns < this
_OUT_EXCESS, _OUT_FINISHED, _OUT_CRASHED = lay.OUT_EXCESS, lay.OUT_FINISHED, lay.OUT_CRASHED
_OUT_R0 = lay.OUT_R0
_PART_NAMES = lay.REWARD_PARTS
_OUT_R1 = lay.OUT_R0 + lay.N_REWARD  # the reward parts are the outputs [_OUT_R0, _OUT_R1)


class FSLapEnv(gym.Env):
    """
    ## Description

    A Formula Student car drives one lap of a race track as a longitudinal point mass:
    the agent works one pedal (throttle and brake) and must learn where to brake, how
    hard, and where to get back on the throttle. The car's envelope (full throttle, full
    brake, coasting, corner speed caps) is the same vehicle model the quasi-steady-state
    (QSS) solver uses, so the QSS lap is the optimum an agent can approach but not beat
    (up to the time-step error measured in ``docs/environment.md``).

    ## Action Space

    `Box(-1, 1, (1,), float32)`: the pedal. +1 is full throttle (the envelope's a⁺(v, κ)),
    0 coasts (drag and rolling resistance), −1 is full braking (a⁻(v, κ)); values between
    interpolate linearly. Out-of-range and ±inf values are clipped to [−1, 1]; NaN is refused
    with an ``InputError``. ``FSLapDiscrete-v0`` offers a `Discrete(n)` set of pedal levels.

    ## Observation Space

    {observation_table}

    (†) With ``exact_braking_need`` each need is × ``brake_distance_factor``: the full-braking distance
    of a straight from v to v_lim, ∫ u / a⁻(u, 0) du, over (v² − v_lim²) / (2 a⁻(v, 0)).

    The preview takes the minimum over each interval, so a short corner cannot fall between
    two preview points. Nothing is track-specific by default, so a policy can be tried on a
    track it has not seen.

    ## Rewards

    In seconds, per step, the sum of four named parts computed once in the kernel
    (``fs_lap_env.sim.episode``) and reported as they are in ``info["rewards"]``:

    | part | value |
    |---|---|
    | progress | ΔT_qss, the QSS time for the distance covered (``"distance"``: Δs · T_qss / L) |
    | time | −Δt: the time the step took |
    | overspeed | −w_over · e: e the largest speed above the corner cap anywhere on the step's path [m/s] |
    | crash | −(C + the QSS time still to go to the finish) when the car left the track (or stalled), else 0 |

    ``r = progress + time + overspeed + crash`` (exactly, in that order). Both progress terms
    telescope, so over a clean lap the return is exactly ``T_qss − T_lap − w_over · Σe``: it
    falls one for one as the lap time rises, and the best return, 0, is the QSS lap. The
    QSS-time form pays each step for the time it lost or gained against the optimum there,
    which makes credit assignment local. The final ``info["lap"]`` carries each part's sum over
    the episode (``return_progress_s``, ``return_time_s``, ``return_overspeed_s``,
    ``return_crash_s``); the vector envs report the same. A crash is never worth more than
    finishing: it costs
    C (``crash_penalty_s``) plus the QSS time from where it happened to the finish, so it returns
    less than finishing the rest of the run in anything up to twice its QSS time plus C.

    The reference of a run (``info["lap"]["qss_lap_time_s"]``, the progress part, the privileged
    observation) is the QSS optimum of the same run: its first lap from the start (standing or
    flying), every later lap a flying one.

    ## Starting State

    At the start line: at the QSS speed there on a flying lap (periodic optimum), at rest
    on a standing start. ``reset(options={"s_m": …, "v_m_s": …})`` starts elsewhere (for
    curricula); with ``random_start=True`` each episode starts at a uniform position, at a
    speed drawn from ``random_start_speed`` × the QSS speed there. No start is faster than the
    QSS speed at its position (at rest at the line of a standing start): a faster one would beat
    the optimum the reward measures against, so ``v_m_s`` above it is refused with an
    ``InputError`` and a random speed above it (``random_start_speed`` > 1) is clamped to it.
    Options must be real numbers (``None``, strings and bools are refused).

    ## Track distributions

    With a pool or ``track="generated"`` every reset first draws the episode's track with the
    env's generator (``options={"track_index": k}`` or ``{"track_seed": n}`` picks one); the
    reset info names it (``info["track"]``) and ``env.qss`` / ``env.track`` are that track's.
    Every track's QSS is solved once per process (LRU cache) and the vector envs step cars on
    different tracks in one kernel call (``fs_lap_env.sim.packing``). The observation is the same
    on every track (nothing in it names the track). One track given as itself or as a pool of one
    gives the same trajectories as before distributions existed (tested bit for bit).

    ## Vehicle randomisation

    ``vehicle_randomisation={"mass": 0.1, "mu": 0.05, ...}`` varies the car per episode: each reset
    draws (after the track) a factor f uniformly in [1 − r, 1 + r] for each named parameter
    (``mass`` (with the corner mass), ``cl_a``, ``cd_a``, ``mu``, ``torque``; 0 ≤ r ≤ 0.5) and the
    episode's car is the vehicle with those fields scaled. The episode's reference is that car's
    own QSS on that track (solved once per (track, car) and cached), so the reward, the caps and the
    invariant (no lap beats the QSS) hold per variant. ``observe_vehicle=True`` appends the factors to
    the observation; the reset info gives them as ``info["vehicle_factors"]``. Without it the agent
    must drive every variant from what it sees (speed, caps, braking need).

    ## Episode End

    Termination: the car completes ``laps`` laps (the finish is found inside its sub-step,
    so lap times are not rounded to dt; on a flying lap, crossing the line faster than the
    braking envelope there — not braking for the corner after the line — counts as overspeed), or
    (``overspeed="terminate"``) its speed passes
    the cap by more than ``overspeed_tolerance`` anywhere on a step's path: it leaves the
    track. Below the tolerance (or always, with ``overspeed="penalty"``) the tyres slide:
    the excess is penalised and the speed drops ``slide_loss`` (2) times as far below the cap as
    it went above it (below zero: the car spins and stops). The part of that speed loss that full
    braking over the sub-step's path could not have taken costs the time full braking (at rest)
    needs to shed it, added to the clock: a slide is never a brake stronger than the brakes, a
    large overspeed is no instant stop, and overspeed never buys time (no lap beats the QSS beyond
    the time-step error, searched by ``scripts/exploit_search.py``).
    A lap that crosses the line and leaves the track in the same step is a crash: no lap time,
    no success.
    With ``stall_fraction`` > 0 a car slower than that fraction of the QSS speed has stalled,
    which ends the episode with the crash penalty: a training aid that removes the refuge of
    stopping before a corner (off by default).
    Truncation: the lap clock passes ``time_limit_factor`` × the QSS time of the run.
    ``step`` after the episode ended, or before the first ``reset``, raises
    ``fs_lap_env.errors.EpisodeOrderError`` (an ``InputError`` and Gymnasium's ``ResetNeeded``)
    and changes nothing: call ``reset()``. ``FSLapDiscrete-v0`` refuses any action that is not an
    integer index (str, None, dict, complex, bool, out of range) with an ``InputError``.

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> import fs_lap_env
    >>> env = gym.make("FSLap-v0", track="fb2020_endurance", vehicle="ojaswat2020")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape
    (21,)
    >>> round(info["qss_lap_time_s"], 2)
    68.11

    ```

    <settings table>

    The arguments are ``fs_lap_env.sim.engine.LapConfig``'s fields, validated before any QSS
    solve: an unknown name, a wrong type (a bool or a string for a number) or a value out of
    range raises ``InputError`` with one line naming the argument and what it allows.

    ## Vectorized environment

    ``gymnasium.make_vec("FSLap-v0", num_envs=n, vectorization_mode="vector_entry_point")``
    gives ``FSLapVectorEnv``: one compiled call steps all cars (the same kernel as here).
    ``fs_lap_env.envs.sb3.FSLapSB3VecEnv`` serves it to Stable-Baselines3 directly.

    ## Version History

    * v0: initial version; track distributions (pools, ``track="generated"``) added without
      changing the observation or any one-track trajectory; vehicle randomisation
      (``vehicle_randomisation``, opt-in ``observe_vehicle``) added without changing either.
      ``braking_lookahead`` (opt-in, like ``privileged_qss``: the default observation is unchanged,
      so the id stays v0) appends the braking need one control step ahead (the need with the
      distance to each slower piece shortened by v·dt; 3 when one starts within that step). The
      braking need alone stays small until too late for a corner only a little slower than the car
      (a braking distance under one step), where generalists overshot caps by 2–4 %; this tells the
      policy one step early. ``throttle_lookahead`` (opt-in) appends the same need after one
      full-throttle step (where flooring it now would leave the car). Dynamics and reward unchanged.
      ``exact_braking_need`` (opt-in; shape unchanged) multiplies every braking need (index 3 and
      the lookaheads) by the ratio of the full-braking distance from v to the cap on a straight,
      ∫ u / a⁻(u, 0) du, to (v² − cap²) / (2 a⁻(v, 0)): a car with downforce brakes harder at speed,
      so a⁻(v) held constant under-reads the distance (on fb2020, 0.76 where the consistent car
      must already brake fully) and 1 is then the braking envelope of a straight.
    """

    __doc__ = document_settings(__doc__, LapConfig, (("render_mode", "None", '"rgb_array" or "human"'),))
    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 20}

    @takes_settings(LapConfig)
    def __init__(self, render_mode: str | None = None, **settings: Any):
        self.engine = LapEngine(LapConfig(**settings))
        e = self.engine
        low, high = e.observation_bounds()
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InputError(f"render_mode {render_mode!r}: allowed {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / e.config.dt_s))}
        self._states = np.zeros((1, lay.N_STATE))
        e.attach(self._states)  # the packed layout shifts this row when it compacts
        self._entry = e.entry_of(self._states[0]) if e.layout.entries[0] is not None else None
        self._outs = np.zeros((1, lay.N_OUT))
        self._rewards = np.zeros(1)
        self._action = np.zeros(1)
        self._term = np.zeros(1, dtype=np.bool_)
        self._trunc = np.zeros(1, dtype=np.bool_)
        self._obs = np.zeros((1, e.obs_dim), dtype=np.float32)
        # Views the step reads through (the buffers above live as long as the env): the state
        # columns the step's info needs (ST_POS … ST_START), the outputs, the observation.
        self._state_head = self._states[0, :_ST_HEAD]
        self._out_row = self._outs[0]
        self._obs_row = self._obs[0]
        self._piece0 = 0  # the episode's first global piece index (ST_P0, fixed until the next reset)
        self._started = False  # an episode has been started (by reset)
        self._needs_reset = True  # before the first reset and after an episode ended
        self._renderer = None
        self._kernel, self._kernel_args = None, ()  # the step kernel and its arguments (set by reset)
        self._gain = e.action_gain
        # this episode's steps, one (distance from the start [m], speed [m/s], clock [s], raw action)
        # per step (``trace`` turns them into arrays), after the start's (distance, speed)
        self._start_sv: tuple[float, float] = (0.0, 0.0)
        self._trace: list[tuple[float, float, float, float]] = []

    # Gymnasium API ------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        e = self.engine
        self._states[0] = e.start_state(self.np_random, options)
        e.sync_vehicles(self._states, (0,))
        self._entry = e.entry_of(self._states[0])
        self._piece0 = int(self._states[0, _ST_P0])
        e.observe(self._states, self._obs)
        self._start_sv = (float(self._states[0, lay.ST_START]), float(self._states[0, lay.ST_V]))
        self._trace = []
        self._started = True
        if self._renderer is not None and self._renderer.qss is not self._entry.qss:  # a new track
            self._renderer.close()
            self._renderer = None
        if self._renderer is not None:
            self._renderer.reset()
        info = self._info(self._states[0].tolist(), self._outs[0].tolist(), done=False)
        info["qss_lap_time_s"] = self._entry.qss.lap_time_s
        info["track"] = self._entry.name
        if e.randomised:
            info["vehicle_factors"] = e.vehicle_factors(self._states[0])
        self._needs_reset = False
        self._kernel, self._kernel_args = e.step_call(self._states, self._action, self._outs, self._rewards,
                                                      self._obs, self._term, self._trunc)
        return self._obs[0].copy(), info

    def step(self, action):
        if self._needs_reset:
            raise EpisodeOrderError(
                "FSLap step: call reset() first (" + ("the episode has ended: terminated or truncated"
                                                      if self._started else "no episode started yet") + ")")
        if type(action) is np.ndarray and action.shape == (1,) and action.dtype in _FLOAT_DTYPES:
            x = action.item()  # the policy's usual action: read directly (the kernel refuses NaN)
        else:
            x = scalar_action(action)  # (refuses NaN)
        self._action[0] = x
        if self._kernel(*self._kernel_args) < 0:  # e.step on this env's buffers, without its look-ups
            scalar_action(action)  # a NaN pedal: nothing moved; raise the error scalar_action gives
        st = self._state_head.tolist()  # (Python floats: cheaper to read than numpy scalars)
        out = self._out_row.tolist()
        self._trace.append((st[_ST_START] + st[_ST_TRAV], st[_ST_V], st[_ST_T], x))
        terminated = self._term.item()
        truncated = self._trunc.item()
        done = terminated or truncated
        info = self._info(st, out, done)
        self._needs_reset = done
        if self.render_mode == "human":
            self.render()
        return self._obs_row.copy(), self._rewards.item(), terminated, truncated, info

    def _info(self, st: list, out: list, done: bool) -> dict[str, Any]:
        """The step's info from ``st`` (the state row's first ``_ST_HEAD`` columns) and ``out``
        (its outputs row), as Python values."""
        entry = self._entry
        piece = int(st[_ST_PIECE]) - self._piece0  # within the car's own track
        info: dict[str, Any] = {
            "s_m": st[_ST_POS],
            "distance_m": st[_ST_TRAV],
            "v_m_s": st[_ST_V],
            "lap_time_s": st[_ST_T],
            "segment": entry.piece_section_name[piece],
            "v_lim_m_s": entry.piece_cap_list[piece],
            "overspeed_m_s": out[_OUT_EXCESS],
            "is_success": out[_OUT_FINISHED] > 0.5 and not out[_OUT_CRASHED] > 0.5,
            # the named reward parts (engine.reward_parts), in the declared order (schema.REWARD)
            "rewards": dict(zip(_PART_NAMES, out[_OUT_R0:_OUT_R1])),
            "track": entry.name,
        }
        if done:
            info["lap"] = lap_summary(self.engine, self._states[0].tolist(), out)
        return info

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_kernel"] = None  # the compiled entry point does not pickle (engine.step_kernel_for)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        # pickling copied the views: make them views of the unpickled buffers again
        self._state_head = self._states[0, :_ST_HEAD]
        self._out_row, self._obs_row = self._outs[0], self._obs[0]
        if self._kernel_args:
            self._kernel = self.engine.step_kernel_for(self._kernel_args)

    # Extras -------------------------------------------------------------
    @property
    def qss(self) -> QSSResult:
        """The QSS optimum of the current episode's track (before the first reset: the first track's)."""
        return self._entry.qss if self._entry is not None else self.engine.qss

    @property
    def track(self):
        """The current episode's track (before the first reset: the first track)."""
        return self._entry.track if self._entry is not None else self.engine.track

    def reference_action(self, throttle_cap: float = 1.0) -> np.ndarray:
        """The QSS-following pedal for the current state (see ``agents.QSSReferenceAgent``), as an
        action; ``throttle_cap`` (pedal, in [0, 1]) makes it a cautious driver that still brakes in
        time (never ``min(reference, cap)``: see ``sim.controllers.capped_reference_pedals``)."""
        pedal = self.engine.reference_pedals(self._states, throttle_cap=throttle_cap)
        return pedal_actions_f32(pedal, self.engine.action_gain)

    def trace(self) -> dict[str, np.ndarray]:
        """This episode so far: distance [m] (unwrapped from the start), speed, time, pedal."""
        if not self._started:
            raise EpisodeOrderError("FSLap trace: call reset() first (no episode started yet)")
        steps = np.asarray(self._trace, dtype=float).reshape(-1, 4)
        s0, v0 = self._start_sv
        return {"s_m": np.concatenate([[s0], steps[:, 0]]), "v_m_s": np.concatenate([[v0], steps[:, 1]]),
                "t_s": np.concatenate([[0.0], steps[:, 2]]),
                "pedal": np.clip(self._gain * steps[:, 3], -1.0, 1.0)}

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._renderer is None:
            from fs_lap_env.report.render import EpisodeRenderer

            self._renderer = EpisodeRenderer(self.qss, human=self.render_mode == "human")
        tr = self.trace()
        return self._renderer.draw(tr["s_m"], tr["v_m_s"], float(self._states[0, lay.ST_POS]))

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _with_observation_table(doc: str | None) -> str | None:
    """``doc`` with its ``{observation_table}`` line replaced by the observation's size and table,
    generated from the feature table (``schema.OBSERVATION``), indented as the line was."""
    if doc is None:  # (python -OO)
        return None
    marker = "{observation_table}"
    lines = doc.split("\n")
    for k, line in enumerate(lines):
        if line.strip() == marker:
            indent = line[:len(line) - len(line.lstrip())]
            text = schema.observation_size_text() + "\n\n" + schema.observation_table()
            lines[k:k + 1] = [indent + t if t else t for t in text.split("\n")]
            return "\n".join(lines)
    raise RuntimeError("FSLapEnv docstring: no {observation_table} line")


FSLapEnv.__doc__ = _with_observation_table(FSLapEnv.__doc__)


class FSLapDiscreteEnv(FSLapEnv):
    """FSLap with a `Discrete(n)` action: index k selects pedal ``levels[k]``.

    Arguments as ``FSLapEnv`` plus ``levels`` (default 9 levels from −1 to 1).
    """

    @takes_settings(LapConfig)
    def __init__(self, render_mode: str | None = None,
                 levels: Sequence[float] = tuple(np.linspace(-1.0, 1.0, 9)), **settings: Any):
        super().__init__(render_mode=render_mode, **settings)
        lv = np.asarray(levels, dtype=float)
        if lv.ndim != 1 or len(lv) < 2 or np.any(np.abs(lv) > 1) or not np.all(np.isfinite(lv)):
            raise InputError(f"FSLapDiscrete argument 'levels': {levels!r} must be ≥ 2 pedals in [−1, 1]")
        self.levels = lv
        self.action_space = spaces.Discrete(len(lv))

    def step(self, action):
        return super().step(self.levels[_discrete_index(action, len(self.levels))] / self.engine.action_gain)


def _discrete_index(action: Any, n: int) -> int:
    """A discrete action as an index in 0…n−1: an integer (or an integral float, or a one-element
    integer/float array or list); anything else (str, None, dict, complex, bool, …) is refused."""
    a = action
    if isinstance(a, (list, tuple)):
        try:
            a = np.asarray(a)
        except (TypeError, ValueError):
            a = None
    if isinstance(a, np.ndarray):
        a = a.reshape(-1)[0] if a.size == 1 and a.dtype.kind in "iuf" else None
    if isinstance(a, (bool, np.bool_)) or not isinstance(a, (int, float, np.integer, np.floating)) \
            or (isinstance(a, (float, np.floating)) and not (math.isfinite(a) and a == math.floor(a))):
        raise InputError(f"FSLapDiscrete action: {action!r} is not one integer in 0…{n - 1}")
    if not 0 <= a < n:
        raise InputError(f"FSLapDiscrete action: {action!r} is outside 0…{n - 1}")
    return int(a)
