"""Gymnasium environments of the FS endurance under an energy budget: a second front end on the FSLap
engine and kernel (``fs_lap_env.sim.endurance``; nothing of the physics is written here).

``FSEnduranceEnv`` (one car), ``FSEnduranceVectorEnv`` (Gymnasium ``VectorEnv``) and
``FSEnduranceSB3VecEnv`` (Stable-Baselines3 ``VecEnv``) are thin adapters over ``EnduranceBatch``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from fs_lap_env.envs._sb3_base import BatchedSB3VecEnv
from fs_lap_env.errors import EpisodeOrderError, InputError
from fs_lap_env.sim import layout as lay
from fs_lap_env.sim.engine import pedal_actions_f32
from fs_lap_env.sim.endurance import EnduranceBatch, EnduranceConfig, EnduranceEngine, RunResult
from fs_lap_env.sim.settings import document_settings, takes_settings



def _action_space(engine: EnduranceEngine) -> spaces.Box:
    n = 2 if engine.config.control == "strategy" else 1
    return spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)


def batch_actions(actions: Any, engine: EnduranceEngine, num_envs: int, who: str) -> np.ndarray:
    """The actions of ``num_envs`` cars as an (n, action size) float array, or one line naming the
    expected shape: strategy control takes exactly (n, 2); pedal control (n, 1) or (n,)."""
    strategy = engine.config.control == "strategy"
    width = 2 if strategy else 1
    try:
        a = np.asarray(actions, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{who} actions: expected numbers of shape ({num_envs}, {width}), "
                         f"got {actions!r}") from None
    allowed = [(num_envs, width)] if strategy else [(num_envs, 1), (num_envs,)]
    if a.shape not in allowed:
        shapes = " or ".join(str(s) for s in allowed)
        what = "a lift point and a throttle cap per car" if strategy else "one pedal value per car"
        raise InputError(f"{who} actions: expected shape {shapes} ({what}, control "
                         f"{engine.config.control!r}), got {a.shape}")
    return a.reshape(num_envs, width)


class FSEnduranceEnv(gym.Env):
    """
    ## Description

    The Formula Student endurance as a strategy problem: about 22 km of laps of one course, a
    driver change at half distance, and a fixed traction energy (fuel or battery). Flat out, the
    car runs dry before the finish; the agent decides where to lift and coast before each
    braking zone (``control="strategy"``) or drives the pedal itself (``control="pedal"``), and
    is measured against the **energy-optimal run** at the same energy
    (``EnduranceEngine.energy_optimal()``: the exact minimum-time profile of
    ``solvers.energy.solve_energy_optimal`` on each stint). The physics is the FSLap kernel on the
    unrolled course; the traction energy is the kernel's docs/model.md §8 column (F = u·m·(a⁺ − a₀) for
    u > 0, times the distance; braking and coasting use none).

    ## Action Space

    * ``control="strategy"``: `Box(-1, 1, (2,), float32)`, one decision per braking zone of the
      flat-out run (and one per stint finish). ``a[0]``: the lift point, as the fraction
      f = (a[0] + 1) / 2 of the way back from the zone's flat-out braking point to where the car
      is now (−1: no lift, brake at the braking point; +1: coast at once). ``a[1]``: the throttle
      cap on the straight before it, u_max = clip(1 + a[1], 0.1, 1) (a[1] ≥ 0: full throttle).
      The reference driver (``sim.controllers.drive_strategy``) executes it: the QSS-following
      pedal capped at u_max up to the lift point, then coasting, braking only where the braking
      envelope demands it, until the zone ends (the corner entry); lift point and zone end are
      hit exactly (the step is shortened there), not rounded to dt, and so are a corner's exit
      (a step held by a cap ends at its piece's boundary) and a braking onset (the pedal is kept
      until the car meets the braking envelope).
    * ``control="pedal"``: `Box(-1, 1, (1,), float32)`, the FSLap pedal, one step of ``dt_s``.

    ## Observation Space

    ``control="strategy"``: `Box(float32)` of 10 (speeds / the car's top speed v_top):

    | Num | Observation | Min | Max |
    |-----|-------------|-----|-----|
    | 0 | energy left / budget | 0 | 1 |
    | 1 | distance left / total distance | 0 | 1 |
    | 2 | time so far / the flat-out run's time | 0 | 3 |
    | 3 | energy left / the flat-out energy of the distance left (< 1: the budget binds) | 0 | 2 |
    | 4 | speed / v_top | 0 | 2 |
    | 5 | distance to the zone's flat-out braking point / 250 m | 0 | 4 |
    | 6 | flat-out speed at that braking point / v_top | 0 | 2 |
    | 7 | speed at the zone's end (the corner cap) / v_top | 0 | 2 |
    | 8 | the segment's flat-out energy / the mean segment's | 0 | 5 |
    | 9 | 1 when the decision is a stint finish (coast to the line), else 0 | 0 | 1 |

    ``control="pedal"``: FSLap's observation (21 numbers, see ``FSLapEnv``) followed by energy
    left / budget, distance left / total and time so far / flat-out time (rows 0–2 above).

    ## Rewards

    ``reward="time"`` (default), in seconds, per step the sum of three parts (``info["rewards"]``):

    | part | value |
    |---|---|
    | progress | ΔT_qss: the flat-out (no change) QSS time for the distance covered |
    | time | −Δt: the scored time the step took (the driver change's stop is not scored) |
    | penalty | −w_over · overspeed [m/s] (pedal); at a DNF −(``dnf_penalty_s`` + the QSS time to go) |
    | pace | Φ(s′) − Φ(s): Φ = p · (energy left − budget × distance left / total), Φ ≡ 0 at both ends |

    (p = ``energy_price_s_per_kj``, default 0: off.)

    The pace part is potential-based shaping: it sums to exactly 0 over every run, so it changes no
    run's return (nor the optimal policy), only when the credit arrives: spending energy faster
    than the budget's pace costs p per kJ at once (p near the optimum's multiplier λ, e.g.
    0.01 s/kJ for fb2020 at 85 %, makes each decision's local trade-off the optimal one).
    Over a finished run the return is ``T_qss − T − w_over Σe``, with T_qss the unrolled run's QSS
    time (no driver change, a constant of the task): it falls one for one with the endurance
    time. The **optimum's return** is ``T_qss − T_opt(E)``, T_opt the energy-optimal run at the
    budget E (on fb2020_endurance with ojaswat2020 at 85 %: 1501.43 − 1512.25 = −10.82 s; the
    env's reference driver executing the optimal lift points gets −10.93 s, its time-step error,
    given 0.1 % energy headroom: it spends the budget to about 1e-4 either side).
    A DNF (running dry, leaving the track, stopping) ends the run there with the penalty
    ``dnf_penalty_s`` (default 0.45 × the flat-out time: the margin to Tmax = 1.45 Tmin of FSAE
    D.12.13.1) plus the QSS time still to go (FSLap's crash rule), so every DNF returns less than
    every finish that scores above the base points.

    ``reward="points"``: 0 per step and, at the end, the FS points (FSAE D.12.13 endurance +
    D.13.5 efficiency, ``fs_lap_env.scoring``; a DNF scores one point per completed lap and no
    efficiency points), with the field set to this car's own: Tmin its flat-out time, CO₂min its
    leanest run on the front, EF_max the best on its front (``EnduranceEngine.field``). The
    optimum's return is ``EnduranceEngine.points_optimal().total_points``, and it bounds every
    run's: the points take the run's time as no faster than the front at the energy it spent
    (``EnduranceEngine.front_time_s``; a run faster than that gains by the time step's error, e.g.
    at dt 0.1 s with one sub-step), and the scores are clipped where the rules clip them (at most
    275 endurance points, 100 efficiency points). ``info["run"]["time_s"]`` is the run's own time.

    ## Starting State

    At rest on the start line (a standing start), the energy budget full.

    ## Episode End

    Termination: the car crosses the finish (the end of the last lap), or a DNF: the traction
    energy passes the budget (it ran dry: the run ends at that point), the car leaves the track
    (pedal control: overspeed beyond ``overspeed_tolerance``), or it stops on track (strategy:
    coasting to a standstill). Truncation: the scored clock passes ``time_limit_factor`` × the
    flat-out time. The final ``info["run"]`` has ``finished``, ``dnf_reason``, ``time_s``,
    ``traction_energy_kj``, ``fuel_l`` or ``battery_kwh``, ``laps_completed`` and the
    reward parts' sums (and the points with ``reward="points"``). ``step`` after the run ended, or
    before the first ``reset``, raises ``fs_lap_env.errors.EpisodeOrderError`` (an ``InputError``
    and Gymnasium's ``ResetNeeded``) and changes nothing: call ``reset()``, as for FSLap.

    **The invariant**: no policy beats the energy-optimal run at the same energy beyond the
    time-step error (``tests/test_endurance.py`` searches strategies and pedal sequences).

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> import fs_lap_env
    >>> env = gym.make("FSEndurance-v0", track="fb2020_endurance", vehicle="ojaswat2020", laps=2,
    ...                energy_fraction=0.85)
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, env.unwrapped.engine.stint_laps
    ((10,), (1, 1))

    ```

    <settings table>

    Bad arguments raise ``InputError`` with one line naming the argument and what it allows.

    ## Vectorized environment

    ``gymnasium.make_vec("FSEndurance-v0", num_envs=n, vectorization_mode="vector_entry_point")``
    gives ``FSEnduranceVectorEnv``; ``FSEnduranceSB3VecEnv`` serves Stable-Baselines3. All step
    every car with the same compiled kernels. Their actions are (n, 2) for strategy control, (n, 1)
    or (n,) for pedal control; another shape is an ``InputError`` naming the expected one.

    ## Version History

    * v0: initial version. Since the release of the points-optimal agent, the strategy driver
      also splits its steps at corner exits and braking onsets: executing the energy-optimal lift
      points costs +0.007 % at dt 0.05 s instead of +0.136 % (the observation, action and reward
      are unchanged; strategy times measured before are up to that much slower).
    """

    __doc__ = document_settings(__doc__, EnduranceConfig)
    metadata = {"render_modes": []}

    @takes_settings(EnduranceConfig)
    def __init__(self, render_mode: str | None = None, **settings: Any):
        if render_mode is not None:
            raise InputError("FSEndurance does not render; plot a run with `fs-lap endurance --plot`")
        self.engine = EnduranceEngine(EnduranceConfig(**settings))
        self._batch = EnduranceBatch(self.engine, 1)
        low, high = self._batch.observation_bounds()
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = _action_space(self.engine)
        self.render_mode = None
        self._trace: dict[str, list[float]] = {}
        self._started = False  # a reset() has begun an episode
        self._needs_reset = True  # no episode running: before the first reset, or after the run ended

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options:
            raise InputError(f"FSEndurance reset options: none are taken (got {sorted(options)})")
        b = self._batch
        b.reset_cars(np.array([0]))
        self._trace = {"s_m": [0.0], "v_m_s": [0.0], "t_s": [0.0], "energy_kj": [0.0], "lift_m": []}
        self._started = True
        self._needs_reset = False
        return b.obs[0].copy(), self._info(done=False)

    def step(self, action):
        if self._needs_reset:
            why = "the run has ended: terminated or truncated" if self._started else "no episode started yet"
            raise EpisodeOrderError(f"FSEndurance step: call reset() first ({why})")
        b = self._batch
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != self.action_space.shape:
            raise InputError(f"FSEndurance action: expected shape {self.action_space.shape}, "
                             f"got {np.shape(action)}")
        b.step(a[None, :])
        st = b.states[0]
        tr = self._trace
        tr["s_m"].append(float(st[lay.ST_TRAV]))
        tr["v_m_s"].append(float(st[lay.ST_V]))
        tr["t_s"].append(float(st[lay.ST_T]))
        tr["energy_kj"].append(float(st[lay.ST_ENERGY]) / 1000.0)
        if b.strategy:
            tr["lift_m"].append(float(b.last_lift_m[0]))
        terminated, truncated = bool(b.terminated[0]), bool(b.truncated[0])
        self._needs_reset = terminated or truncated
        info = self._info(terminated or truncated)
        return b.obs[0].copy(), float(b.rewards[0]), terminated, truncated, info

    def _info(self, done: bool) -> dict[str, Any]:
        b = self._batch
        st = b.states[0]
        e = self.engine
        info: dict[str, Any] = {
            "distance_m": float(st[lay.ST_TRAV]), "v_m_s": float(st[lay.ST_V]), "time_s": float(st[lay.ST_T]),
            "energy_used_kj": float(st[lay.ST_ENERGY]) / 1000.0,
            "energy_left_kj": e.budget_kj - float(st[lay.ST_ENERGY]) / 1000.0,
            "laps_completed": int(st[lay.ST_TRAV] // e.lap_length_m + 1e-9), "stint": int(b.stint[0]) + 1,
            "decision": int(b.decision[0]), "rewards": b.info_parts(0),
        }
        if done:
            info["run"] = b.summary(0)
            info["is_success"] = info["run"]["finished"]
        return info

    # Extras -------------------------------------------------------------
    def trace(self) -> dict[str, np.ndarray]:
        """This episode so far, per step: distance [m], speed, scored time, energy [kJ] (and the
        strategy's lift points [m])."""
        if not self._started:
            raise EpisodeOrderError("FSEndurance trace: call reset() first (no episode started yet)")
        return {k: np.asarray(v) for k, v in self._trace.items()}

    def reference_action(self) -> np.ndarray:
        """Pedal control: the flat-out (QSS-following) pedal; strategy control: no lift, full throttle."""
        if self._batch.strategy:
            return np.array([-1.0, 1.0], dtype=np.float32)
        e = self.engine
        pedal = e.lap.reference_pedals(self._batch.states, envelope_v=e.env_v_on_grid)
        return pedal_actions_f32(pedal, e.lap.action_gain)

    def energy_optimal(self) -> RunResult:
        """The energy-optimal run at this task's budget (the reference)."""
        return self.engine.energy_optimal()


class FSEnduranceVectorEnv(VectorEnv):
    """``num_envs`` endurance runs stepped together (Gymnasium 1.x ``VectorEnv``, next-step autoreset).

    Same keyword arguments as ``FSEnduranceEnv``. ``infos`` carries ``distance_m``, ``time_s``,
    ``energy_used_kj`` for every car and ``run`` (dict of arrays) with mask ``_run`` for the cars
    whose run ended in this step.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    @takes_settings(EnduranceConfig)
    def __init__(self, num_envs: int = 1, render_mode: str | None = None, **settings: Any):
        if render_mode is not None:
            raise InputError("FSEnduranceVectorEnv does not render")
        self.engine = EnduranceEngine(EnduranceConfig(**settings))
        self._batch = EnduranceBatch(self.engine, num_envs)
        self.num_envs = num_envs
        low, high = self._batch.observation_bounds()
        self.single_observation_space = spaces.Box(low, high, dtype=np.float32)
        self.single_action_space = _action_space(self.engine)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.render_mode = None
        self._prev_done: np.ndarray | None = None

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict | None = None):
        super().reset(seed=seed if isinstance(seed, (int, type(None))) else None)
        if options:
            raise InputError(f"FSEndurance reset options: none are taken (got {sorted(options)})")
        self._batch.reset_cars(np.arange(self.num_envs))
        self._prev_done = None
        return self._batch.obs.copy(), self._infos()

    def step(self, actions):
        b = self._batch
        a = batch_actions(actions, self.engine, self.num_envs, "FSEnduranceVectorEnv")  # before any change
        active = np.ones(self.num_envs, dtype=np.bool_)
        if self._prev_done is not None:  # next-step autoreset: these cars ended last step
            b.reset_cars(np.flatnonzero(self._prev_done))
            active = ~self._prev_done
        b.step(a, active)
        obs, rewards = b.obs.copy(), b.rewards.copy()
        terminated, truncated = b.terminated & active, b.truncated & active
        done = terminated | truncated
        info = self._infos()
        if done.any():
            runs = [b.summary(i) for i in np.flatnonzero(done)]
            info["run"] = {k: _fill(self.num_envs, done, [r[k] for r in runs]) for k in runs[0]}
            info["_run"] = done.copy()
        self._prev_done = done if done.any() else None
        return obs, rewards, terminated, truncated, info

    def _infos(self) -> dict[str, Any]:
        st = self._batch.states
        return {"distance_m": st[:, lay.ST_TRAV].copy(), "time_s": st[:, lay.ST_T].copy(),
                "energy_used_kj": st[:, lay.ST_ENERGY] / 1000.0}


class FSEnduranceSB3VecEnv(BatchedSB3VecEnv):
    """Stable-Baselines3 ``VecEnv`` over ``EnduranceBatch``: a finished car is reset within the same
    step; its last observation is in ``infos[i]["terminal_observation"]``, with
    ``TimeLimit.truncated``, ``is_success`` and the ``run`` summary."""

    @takes_settings(EnduranceConfig)
    def __init__(self, num_envs: int = 16, seed: int | None = None, **settings: Any):
        self.engine = EnduranceEngine(EnduranceConfig(**settings))
        self._batch = EnduranceBatch(self.engine, num_envs)
        low, high = self._batch.observation_bounds()
        self.render_mode = None
        super().__init__(num_envs, spaces.Box(low, high, dtype=np.float32), _action_space(self.engine))
        self._seed = seed
        self._actions = None
        self.np_random = seeding.np_random(seed)[0]

    def reset(self):
        self._batch.reset_cars(np.arange(self.num_envs))
        self._reset_infos = [{} for _ in range(self.num_envs)]
        return self._batch.obs.copy()

    def step_wait(self):
        b = self._batch
        b.step(batch_actions(self._actions, self.engine, self.num_envs, "FSEnduranceSB3VecEnv"))
        rewards = b.rewards.astype(np.float32)
        dones = b.terminated | b.truncated
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        if dones.any():
            idx = np.flatnonzero(dones)
            for i in idx:
                run = b.summary(i)
                infos[i] = {"terminal_observation": b.obs[i].copy(), "is_success": run["finished"],
                            "TimeLimit.truncated": bool(b.truncated[i]), "run": run}
            b.reset_cars(idx)
        return b.obs.copy(), rewards, dones.copy(), infos


def _fill(n: int, mask: np.ndarray, values: list) -> np.ndarray:
    first = next((v for v in values if v is not None), 0.0)
    if isinstance(first, bool):
        dtype: Any = bool
    elif isinstance(first, int):
        dtype = np.int64
    elif isinstance(first, str):
        dtype = object
    else:
        dtype = float
    out = np.zeros(n, dtype=dtype)
    out[mask] = [(np.nan if v is None and dtype is float else v) for v in values]
    return out
