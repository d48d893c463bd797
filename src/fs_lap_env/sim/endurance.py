"""The endurance engine: the full ~22 km run under an energy budget, on the FSLap engine and kernel.

The endurance is driven on the **unrolled** course: ``laps`` copies of the lap joined into one open
track (``unrolled_track``), so the first lap is a standing start, every later lap is flying, and the
finish is free (the car may cross the line at any speed: it stops after the line). A ``LapEngine``
on that track steps the cars with the FSLap kernel (the traction energy is its ``ST_ENERGY``
column, docs/model.md §8); this module adds only the endurance's bookkeeping: the energy budget (running
dry ends the run as a DNF), the driver change, the strategy decisions and the points.

**Driver change** (FSAE D.12.12, scored per D.12.13.1: the time of the change is not part of the
endurance time). With ``driver_change=True`` the car stops at the line after ``laps // 2`` laps
(the first stint) and restarts from rest: the clock stops while the drivers change, so the
scored time is the two stints' driving time. The deceleration into and the acceleration out of the
change area are modelled as a line crossing at speed and a standing restart: the second stint's
first lap is a standing lap, and the kinetic energy at the line is lost (braking costs no traction
energy, re-accelerating does).

**The reference.** The flat-out run is the QSS of each stint (standing start, free finish); the
energy-optimal run at a budget E is ``solvers.energy.solve_energy_optimal`` on each stint's
unrolled track with budget E · E_i / E_flat (E_i the stint's flat-out energy): the same λ for equal
stints, hence the exact optimum there (22 laps: 11 + 11); for stints of unequal length the split is
the flat-out energy ratio (documented approximation).

**Strategy decisions.** One per braking zone of the stints' flat-out (QSS) runs, plus one per stint
finish (where the optimum lifts and coasts to the line, a free finish): decision k covers the
distance from the end of zone k − 1 to the end of zone k. ``drive_strategy`` (``sim.controllers``)
executes it: the reference pedal capped at the throttle cap up to the lift point, then coast,
braking only where the stints' braking envelope demands it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from fs_lap_env import scoring
from fs_lap_env.errors import InputError
from fs_lap_env.models.energy import J_PER_KJ
from fs_lap_env.models.track import Section, Track, load_track
from fs_lap_env.models.vehicle import VehicleParams, load_vehicle
from fs_lap_env.sim import layout as lay
from fs_lap_env.sim.controllers import (
    DRIVE_CRASHED,
    DRIVE_DRY,
    DRIVE_FINISHED,
    DRIVE_STALLED,
    DRIVE_TIMEOUT,
    drive_strategy,
)
from fs_lap_env.sim.engine import (DEFAULT_DT_S, DEFAULT_PREVIEW_M, DEFAULT_SUBSTEPS, DT_MAX_S, DT_MIN_S,
                                   LAPS_MAX, SUBSTEP_MAX_S, SUBSTEPS_MAX, TIME_LIMIT_FACTOR_MAX, LapConfig,
                                   LapEngine, as_actions)
from fs_lap_env.sim.schema import (
    EN_PACE,
    EN_PENALTY,
    ENDURANCE_FROM_LAP_COLUMNS,
    ENDURANCE_REWARD_PARTS,
    N_ENDURANCE_REWARD,
)
from fs_lap_env.sim.settings import StrictSettings, setting
from fs_lap_env.solvers.energy import (
    EnergyOptimalResult,
    pareto_front,
    qss_energy_kj,
    qss_interval_energy_j,
    solve_energy_optimal,
)
from fs_lap_env.solvers.qss_grid import QSSResult, solve_qss

#: FSAE D.12.1.1 (2024): "The Endurance is a single heat of approximately 22 km".
ENDURANCE_DISTANCE_M = 22000.0
DEFAULT_DNF_FACTOR = 0.45  # DNF penalty = 0.45 × flat-out time: a DNF pays as much as finishing at Tmax
STRATEGY_OBS_DIM = 10
PEDAL_EXTRA_OBS = 3
LIFT_NORM_M = 250.0  # distance to the braking point observed as d / 250 m (clipped at 4)
THROTTLE_CAP_MIN = 0.1  # lowest throttle cap a strategy action can set
REFERENCE_MARGIN = 1e-4  # the reference driver's braking margin (relative)


def endurance_laps(lap_length_m: float, distance_m: float = ENDURANCE_DISTANCE_M) -> int:
    """Laps of an endurance: the distance over the lap length, rounded to the nearest lap (≥ 1).

    FSAE D.12.1.1 sets "approximately 22 km"; organisers fix a whole number of laps, the one
    closest to that distance (fb2020_endurance, 1000 m: 22 laps).
    """
    return max(1, int(math.floor(distance_m / lap_length_m + 0.5)))


def unrolled_track(track: Track, laps: int) -> Track:
    """``laps`` copies of a closed lap joined into one open track (standing start, free finish).

    Sections of lap k > 1 are named ``NAME.k``; the pieces are the lap's, repeated.
    """
    if not track.closed:
        raise InputError(f"track {track.name}: the endurance needs a closed course (this is an open run)")
    L = track.length_m
    n_sec = len(track.sections)
    s = np.concatenate([track.piece_s_m[:-1] + k * L for k in range(laps)] + [[laps * L]])
    sections = tuple(
        Section(sec.name if k == 0 else f"{sec.name}.{k + 1}", sec.kind, sec.s_start_m + k * L,
                sec.s_end_m + k * L, sec.radius_m, sec.turn)
        for k in range(laps) for sec in track.sections)
    return Track(name=f"{track.name}x{laps}", piece_s_m=s, piece_kappa=np.tile(track.piece_kappa, laps),
                 piece_section=np.concatenate([np.asarray(track.piece_section) + k * n_sec
                                               for k in range(laps)]),
                 sections=sections, closed=False, default_start="standing", source=track.source,
                 description=f"{laps} laps of {track.name}", directions_known=track.directions_known)


_Number = Annotated[float, Field(allow_inf_nan=False)]


class EnduranceConfig(StrictSettings):
    """Everything that defines an FSEndurance task (the env's constructor arguments), validated.

    The energy budget is one of ``energy_kj`` (traction energy at the wheel, docs/model.md §8),
    ``energy_fraction`` (of the flat-out run's), ``fuel_l`` or ``battery_kwh`` (at the source,
    converted through the vehicle's energy source, ``models/energy_source``); none given: 85 % of
    the flat-out energy. Bad values raise ``InputError`` with one line naming the argument (the
    strict base ``sim.settings.StrictSettings``, as ``LapConfig``); ``EnduranceEngine`` loads the
    track and the vehicle and checks what needs them (a closed course, the budget's kind).
    """

    label: ClassVar[str] = "FSEndurance"

    track: str | Path | Track = setting("fb2020_endurance", "a closed course",
                                        words="a shipped closed track name, a track file path or a Track")
    vehicle: str | Path | VehicleParams = setting(
        "ojaswat2020", "the car",
        words="a preset name, a vehicle YAML path or a VehicleParams")
    control: Literal["strategy", "pedal"] = setting(
        "strategy", "'strategy' (a decision per braking zone) or 'pedal'")
    reward: Literal["time", "points"] = setting(
        "time", "'time' (hard energy limit, DNF penalty) or 'points' (FS points at the end)")
    laps: int | None = setting(None, "laps of the run (fb2020: 22)", ge=1, le=LAPS_MAX,
                               none="22 km over the lap length, rounded to the nearest lap")
    driver_change: bool = setting(
        True, "stop at half distance (laps // 2), restart from rest; the stop is not scored")
    energy_kj: _Number | None = setting(None, "the run's traction-energy budget at the wheel",
                                        unit="kJ", gt=0.0)
    energy_fraction: _Number | None = setting(
        None, "budget as a fraction of the flat-out run's energy (none given: 0.85)",
        unit="(× the flat-out run's traction energy)", gt=0.0, le=2.0)
    fuel_l: _Number | None = setting(
        None, "budget as fuel (combustion cars; via the tank-to-wheel efficiency)", unit="litres", gt=0.0)
    battery_kwh: _Number | None = setting(
        None, "budget as accumulator energy (electric; drive efficiency, no regen credit)", unit="kWh",
        gt=0.0)
    dt_s: _Number = setting(DEFAULT_DT_S, "control time step (as FSLap)", unit="s", ge=DT_MIN_S, le=DT_MAX_S,
                            rule=f"with dt_s / substeps ≤ {SUBSTEP_MAX_S} s")
    substeps: int = setting(DEFAULT_SUBSTEPS, "integration sub-steps per control step (as FSLap)", ge=1,
                            le=SUBSTEPS_MAX, rule=f"with dt_s / substeps ≤ {SUBSTEP_MAX_S} s")
    dnf_penalty_s: _Number | None = setting(None, "the DNF penalty", none="0.45 × the flat-out time",
                                            unit="s", ge=0.0, le=1e6)
    energy_price_s_per_kj: _Number = setting(0.0, "p of the energy-pace shaping (0: off)", unit="s/kJ",
                                             ge=0.0, le=10.0)
    overspeed_weight: _Number = setting(2.0, "as FSLap (pedal control)", unit="s per m/s",
                                        ge=0.0, le=1000.0)
    overspeed_tolerance: _Number = setting(0.02, "as FSLap (pedal control)",
                                           unit="(relative)", ge=0.0, le=0.5)
    overspeed: Literal["terminate", "penalty"] = setting("terminate", "as FSLap (pedal control)")
    action_gain: _Number = setting(1.0, "as FSLap (pedal control)", ge=1.0, le=10.0)
    time_limit_factor: _Number = setting(3.0, "truncation at this × the flat-out time",
                                         unit="(× the flat-out time)", gt=1.0, le=TIME_LIMIT_FACTOR_MAX)
    qss_resolution_m: _Number = setting(0.05, "QSS grid spacing", unit="m", ge=0.001, le=10.0)

    @model_validator(mode="after")
    def _rules(self) -> "EnduranceConfig":
        names = ("energy_kj", "energy_fraction", "fuel_l", "battery_kwh")
        given = [n for n in names if getattr(self, n) is not None]
        if len(given) > 1:
            raise ValueError(f"FSEndurance arguments {', '.join(given)}: give at most one energy budget")
        if self.dt_s / self.substeps > SUBSTEP_MAX_S:
            raise ValueError(f"FSEndurance arguments 'dt_s' / 'substeps' = {self.dt_s} / {self.substeps}: "
                             f"the sub-step is longer than {SUBSTEP_MAX_S} s "
                             f"(allowed: {self.allowed('dt_s')})")
        return self


#: What every EnduranceConfig setting allows, in words, as its errors state it (generated from the fields).
ALLOWED = EnduranceConfig.allowed_settings()


def endurance_inputs(config: EnduranceConfig) -> tuple[Track, VehicleParams]:
    """The course and the vehicle of an endurance task, loaded, with the rules that need them checked
    (a closed course; ``fuel_l`` for a combustion car, ``battery_kwh`` for an electric one): one-line
    ``InputError`` otherwise. Nothing is solved."""
    vehicle = load_vehicle(config.vehicle)
    kind = vehicle.energy_source.kind
    if config.fuel_l is not None and kind != "combustion":
        raise InputError(f"FSEndurance argument 'fuel_l': the vehicle is {kind}; "
                         "give battery_kwh or energy_kj")
    if config.battery_kwh is not None and kind != "electric":
        raise InputError(f"FSEndurance argument 'battery_kwh': the vehicle is {kind}; "
                         "give fuel_l or energy_kj")
    track = load_track(config.track)
    if not track.closed:
        raise InputError(f"FSEndurance argument 'track': {config.track!r} is an open run; the endurance "
                         "needs a closed course")
    return track, vehicle


@dataclass(frozen=True)
class RunResult:
    """One endurance run (an env episode or a reference): scored time, energy, source, points."""

    strategy: str
    finished: bool
    time_s: float
    traction_energy_kj: float
    distance_m: float
    laps_completed: int
    dnf_reason: str | None = None
    fuel_l: float | None = None
    battery_kwh: float | None = None
    endurance_points: float | None = None
    efficiency_points: float | None = None
    total_points: float | None = None

    def to_dict(self) -> dict:
        return dict(self.__dict__)


class EnduranceEngine:
    """Static data of one endurance task, its references, and the scoring; shared by the front ends.

    Attributes:
        config: the validated ``EnduranceConfig``.
        laps, stint_laps, change_m, total_m: the run's laps, the laps of each stint, the driver
            change distance (None without a change) and the total distance [m].
        lap: the ``LapEngine`` on the unrolled run (kernel, caps, observations).
        stints: the flat-out QSS of each stint's unrolled track (standing start, free finish).
        flat_time_s, flat_energy_kj: the flat-out run (both stints), its scored time and energy.
        budget_kj: the run's traction-energy budget at the wheel.
        env_s, env_v: the stints' braking envelope on the run's distance (the reference drivers'
            speed limit; the change line needs no braking).
        dec_start, dec_brake, dec_end: per strategy decision, where it starts, the flat-out braking
            point (or the line) and where it ends [m of run distance]; ``dec_line``: a stint finish.
    """

    def __init__(self, config: EnduranceConfig):
        self.config = config
        base, self.vehicle = endurance_inputs(config)
        self.base_track = base
        L = base.length_m
        self.lap_length_m = L
        self.laps = config.laps if config.laps is not None else endurance_laps(L)
        if config.driver_change and self.laps >= 2:
            first = self.laps // 2
            self.stint_laps: tuple[int, ...] = (first, self.laps - first)
            self.change_m: float | None = first * L
        else:
            self.stint_laps = (self.laps,)
            self.change_m = None
        self.total_m = self.laps * L
        self.track = unrolled_track(base, self.laps)
        self.dnf_penalty_s: float = math.nan  # set below, once the flat-out time is known
        res = config.qss_resolution_m
        stint_tracks = {n: unrolled_track(base, n) for n in set(self.stint_laps)}
        stint_qss = {n: solve_qss(t, self.vehicle, start="standing", resolution_m=res)
                     for n, t in stint_tracks.items()}
        self._stint_tracks = stint_tracks
        self.stints: list[QSSResult] = [stint_qss[n] for n in self.stint_laps]
        self.stint_offsets_m = np.cumsum([0.0] + [n * L for n in self.stint_laps])[:-1]
        self.stint_energy_kj = [_profile_energy_kj(q) for q in self.stints]
        self.flat_time_s = float(sum(q.lap_time_s for q in self.stints))
        self.flat_energy_kj = float(sum(self.stint_energy_kj))
        self.flat_energy_j_total = self.flat_energy_kj * J_PER_KJ
        penalty = config.dnf_penalty_s
        if penalty is None:
            penalty = DEFAULT_DNF_FACTOR * self.flat_time_s
        self.dnf_penalty_s = float(penalty)
        self.lap = LapEngine(LapConfig(
            track=self.track, vehicle=self.vehicle, dt_s=config.dt_s, substeps=config.substeps,
            start="standing", laps=1, preview_m=DEFAULT_PREVIEW_M, overspeed=config.overspeed,
            action_gain=config.action_gain,
            overspeed_tolerance=config.overspeed_tolerance, overspeed_weight=config.overspeed_weight,
            crash_penalty_s=min(self.dnf_penalty_s, 1e6), time_limit_factor=config.time_limit_factor,
            qss_resolution_m=res))
        self.time_limit_s = config.time_limit_factor * self.flat_time_s
        self.budget_kj = self._budget_kj()
        self.budget_j = self.budget_kj * J_PER_KJ
        self._build_envelope()
        self._build_decisions()
        self.v_scale = self.lap.v_scale
        self._references: dict[float, RunResult] = {}
        self._reference_profiles: dict[float, list[EnergyOptimalResult]] = {}

    # -- budget and source ------------------------------------------------
    def _budget_kj(self) -> float:
        c = self.config
        src = self.vehicle.energy_source
        if c.energy_kj is not None:
            return float(c.energy_kj)
        if c.fuel_l is not None:
            return float(c.fuel_l / src.fuel_litres(1.0) / J_PER_KJ)
        if c.battery_kwh is not None:
            return float(c.battery_kwh / src.battery_kwh(1.0) / J_PER_KJ)
        fraction = c.energy_fraction if c.energy_fraction is not None else 0.85
        return float(fraction * self.flat_energy_kj)

    def source_of(self, traction_energy_kj: float) -> dict[str, float]:
        """Energy at the source for a traction energy: ``fuel_l`` or ``battery_kwh`` (the env counts
        no regeneration: the battery figure is the drive's draw, an upper bound)."""
        src = self.vehicle.energy_source
        e_j = traction_energy_kj * J_PER_KJ
        if src.kind == "combustion":
            return {"fuel_l": float(src.fuel_litres(e_j))}
        return {"battery_kwh": float(src.battery_kwh(e_j))}

    def co2_kg(self, traction_energy_kj: float) -> float:
        """CO₂ of a run's traction energy (FSAE D.13.5.1 through the vehicle's source)."""
        src = self.vehicle.energy_source
        s = self.source_of(traction_energy_kj)
        if src.kind == "combustion":
            return scoring.co2_kg(fuel_l=s["fuel_l"], fuel=src.fuel)
        return scoring.co2_kg(battery_kwh=s["battery_kwh"])

    # -- reference arrays ---------------------------------------------------
    def _build_envelope(self) -> None:
        parts_s, parts_v, parts_e = [], [], []
        e_offset = 0.0
        for i, (q, off) in enumerate(zip(self.stints, self.stint_offsets_m)):
            s = q.s_m + off
            v = np.where(np.isfinite(q.v_brake_envelope_m_s), q.v_brake_envelope_m_s, np.inf)
            e = e_offset + _cumulative_energy_j(q)
            if i + 1 < len(self.stints):  # the next stint's first node is the change line
                s, v, e = s[:-1], v[:-1], e[:-1]
            parts_s.append(s)
            parts_v.append(v)
            parts_e.append(e)
            e_offset += self.stint_energy_kj[i] * J_PER_KJ
        self.env_s = np.ascontiguousarray(np.concatenate(parts_s))
        self.env_v = np.ascontiguousarray(np.nan_to_num(np.concatenate(parts_v), nan=np.inf))
        self.flat_energy_to_j = np.ascontiguousarray(np.concatenate(parts_e))  # flat-out energy used by s
        # the same envelope on the run's QSS grid (for LapEngine.reference_pedals; 1e6 m/s stands for inf)
        self.env_v_on_grid = np.ascontiguousarray(np.interp(self.lap.qss_s, self.env_s,
                                                            np.minimum(self.env_v, 1e6)))

    def _build_decisions(self) -> None:
        start, brake, end, line, v_brake, v_end = [], [], [], [], [], []
        prev_end = 0.0
        for q, off, n in zip(self.stints, self.stint_offsets_m, self.stint_laps):
            stint_end = off + n * self.lap_length_m
            for bz in q.braking_zones:
                start.append(prev_end)
                brake.append(off + bz.s_start_m)
                end.append(off + bz.s_end_m)
                line.append(False)
                v_brake.append(bz.v_start_m_s)
                v_end.append(bz.v_end_m_s)
                prev_end = off + bz.s_end_m
            if prev_end < stint_end - 1e-6:  # a free finish: lift and coast to the line
                start.append(prev_end)
                brake.append(stint_end)
                end.append(stint_end)
                line.append(True)
                v_brake.append(float(q.v_m_s[-1]))
                v_end.append(float(q.v_m_s[-1]))
                prev_end = stint_end
        self.dec_start = np.asarray(start)
        self.dec_brake = np.asarray(brake)
        self.dec_end = np.asarray(end)
        self.dec_line = np.asarray(line)
        self.dec_v_brake = np.asarray(v_brake)
        self.dec_v_end = np.asarray(v_end)
        e_at = np.interp(self.dec_end, self.env_s, self.flat_energy_to_j)
        e_from = np.interp(self.dec_start, self.env_s, self.flat_energy_to_j)
        self.dec_flat_energy_j = e_at - e_from
        self.n_decisions = len(self.dec_end)

    # -- references -----------------------------------------------------------
    def flat_out(self) -> RunResult:
        """The flat-out run (the QSS of each stint), scored; finished only if it fits the budget."""
        fits = self.flat_energy_kj <= self.budget_kj * (1.0 + 1e-12)
        if fits:
            return self.result("flat-out", True, self.flat_time_s, self.flat_energy_kj, self.total_m)
        # it runs dry where the flat-out run's energy reaches the budget
        s_dry = float(np.interp(self.budget_j, self.flat_energy_to_j, self.env_s))
        t_dry = float(np.interp(s_dry, self.lap.qss.s_m, self.lap.qss.t_s))
        return self.result("flat-out", False, t_dry, self.budget_kj, s_dry, dnf_reason="dry")

    def energy_optimal(self, budget_kj: float | None = None) -> RunResult:
        """The energy-optimal run at ``budget_kj`` (default: this task's budget), scored."""
        b = float(self.budget_kj if budget_kj is None else budget_kj)
        if b not in self._references:
            profiles = self.energy_optimal_profiles(b)
            t = float(sum(r.lap_time_s for r in profiles))
            e = float(sum(r.traction_energy_kj for r in profiles))
            self._references[b] = self.result("energy-optimal", True, t, e, self.total_m)
        return self._references[b]

    def energy_optimal_profiles(self, budget_kj: float | None = None) -> list[EnergyOptimalResult]:
        """Per stint, the energy-optimal solution (budget split by the stints' flat-out energy)."""
        b = float(self.budget_kj if budget_kj is None else budget_kj)
        if b not in self._reference_profiles:
            out: dict[int, EnergyOptimalResult] = {}
            res = []
            for n, e_i in zip(self.stint_laps, self.stint_energy_kj):
                if n not in out:
                    try:
                        out[n] = solve_energy_optimal(self._stint_tracks[n], self.vehicle,
                                                      b * e_i / self.flat_energy_kj, start="standing",
                                                      resolution_m=self.config.qss_resolution_m)
                    except InputError:  # the stint's share refused: say it of the run the user asked for
                        raise InputError(self._refusal(b)) from None
                res.append(out[n])
            self._reference_profiles[b] = res
        return self._reference_profiles[b]

    def _refusal(self, budget_kj: float) -> str:
        """Why a budget cannot complete the run, in the run's terms (laps, track, the budget given)."""
        src = self.source_of(budget_kj)
        given = (f" ({src['fuel_l']:.4g} l)" if self.config.fuel_l is not None else
                 f" ({src['battery_kwh']:.4g} kWh)" if self.config.battery_kwh is not None else "")
        change = " with the driver change" if self.change_m is not None else ""
        return (f"budget {budget_kj:.1f} kJ{given} = {budget_kj / self.flat_energy_kj:.2%} of flat out "
                f"({self.flat_energy_kj:.1f} kJ) is below the least energy that completes the {self.laps} "
                f"laps of {self.base_track.name}{change} with {self.vehicle.name}")

    def energy_optimal_actions(self, budget_kj: float | None = None) -> np.ndarray:
        """The energy-optimal lift points as strategy actions (n_decisions, 2): the lift fraction
        mapped to [−1, 1] and full throttle (cap action 1); see ``strategy_targets``."""
        lift = self.energy_optimal_lift_m(budget_kj)
        span = np.maximum(self.dec_brake - self.dec_start, 1e-9)
        frac = np.clip((self.dec_brake - lift) / span, 0.0, 1.0)
        return np.column_stack([2.0 * frac - 1.0, np.ones(self.n_decisions)]).astype(np.float32)

    def energy_optimal_lift_m(self, budget_kj: float | None = None) -> np.ndarray:
        """Per decision, the energy-optimal lift point [m of run distance] (the braking point when
        the optimum does not lift there)."""
        lift = self.dec_brake.copy()
        for res, off in zip(self.energy_optimal_profiles(budget_kj), self.stint_offsets_m):
            for lp in res.lift_points:
                if lp.coast_m <= 0.0:
                    continue
                s_lift = off + lp.lift_m
                s_end = off + lp.brake_m  # the coast ends at the braking point (or the line)
                # the decision whose segment holds the lift point
                k = int(np.searchsorted(self.dec_end, s_lift + 1e-9, side="left"))
                if k < self.n_decisions and self.dec_start[k] - 1e-6 <= s_lift <= s_end + 1e-6:
                    lift[k] = min(lift[k], s_lift)
                # a coast through a corner below its cap: the decisions it passes lift at once
                through = (self.dec_start > s_lift + 1e-6) & (self.dec_start < s_end - 1e-6)
                lift[through] = self.dec_start[through]
        return lift

    # -- scoring ----------------------------------------------------------------
    @cached_property
    def front(self) -> list[tuple[float, float]]:
        """The run's time–energy front: (traction energy [kJ], time [s]) at 11 budgets from 50 % to
        100 % of flat out, the stints at the same fraction of their own flat-out energy (from higher
        where 50 % cannot complete a stint: ``solvers.energy.pareto_front`` on a small circle)."""
        per_stint = {n: pareto_front(self._stint_tracks[n], self.vehicle, 11, start="standing",
                                     resolution_m=self.config.qss_resolution_m) for n in set(self.stint_laps)}
        pts = []
        for j in range(11):
            e = sum(per_stint[n][j].traction_energy_kj for n in self.stint_laps)
            t = sum(per_stint[n][j].lap_time_s for n in self.stint_laps)
            pts.append((float(e), float(t)))
        return pts

    @cached_property
    def field(self) -> dict[str, float]:
        """The field of the points (defaults of ``scoring``, this car's own): Tmin = the flat-out
        time, CO₂min = the front's leanest run, EF_max = the best efficiency factor on the front,
        EF_min (D.13.5.5) for the run's distance."""
        t_min = self.flat_time_s
        co2_min = min(self.co2_kg(e) for e, _ in self.front)
        efs = [scoring.efficiency_factor(t, self.co2_kg(e), self.laps, t_min_s=t_min, laps_tmin=self.laps,
                                         co2_min_kg=co2_min, laps_co2min=self.laps) for e, t in self.front]
        ef_min = scoring.efficiency_factor_min(t_min_s=t_min, laps_tmin=self.laps, co2_min_kg=co2_min,
                                               laps_co2min=self.laps,
                                               lap_length_km=self.lap_length_m / 1000.0)
        return {"t_min_s": t_min, "co2_min_kg": co2_min, "ef_max": max(efs), "ef_min": ef_min}

    def points(self, time_s: float, traction_energy_kj: float, finished: bool, laps_completed: int
               ) -> tuple[float, float, float]:
        """(endurance, efficiency, total) points of a run (FSAE D.12.13, D.13.5; a DNF scores one
        point per completed lap and no efficiency points)."""
        f = self.field
        if not finished:
            endu = scoring.endurance_score(time_s, f["t_min_s"], finished=False,
                                           laps_completed=laps_completed)
            return endu, 0.0, endu
        endu = scoring.endurance_score(time_s, f["t_min_s"])
        ef = scoring.efficiency_factor(time_s, self.co2_kg(traction_energy_kj), self.laps,
                                       t_min_s=f["t_min_s"], laps_tmin=self.laps, co2_min_kg=f["co2_min_kg"],
                                       laps_co2min=self.laps)
        eff = scoring.efficiency_score(ef, f["ef_min"], f["ef_max"])
        return endu, eff, endu + eff

    def points_optimal(self) -> scoring.BudgetChoice:
        """The budget on the front that maximises endurance + efficiency points, and its score."""
        f = self.field
        return scoring.points_optimal_budget(self.front, self.co2_kg, 1, self.total_m / 1000.0,
                                             t_min_s=f["t_min_s"], co2_min_kg=f["co2_min_kg"],
                                             ef_max=f["ef_max"])

    def front_time_s(self, traction_energy_kj: float) -> float:
        """The front's run time at a traction energy [s]: ``front`` interpolated linearly (the
        front ``points_optimal`` maximises over), its leanest point's time below it and the flat-out
        time above it."""
        return scoring.front_time_s(traction_energy_kj, self.front)

    def result(self, strategy: str, finished: bool, time_s: float, energy_kj: float, distance_m: float,
               dnf_reason: str | None = None, with_points: bool = True, at_front: bool = False) -> RunResult:
        """A run scored. ``at_front``: an env run, whose points take its time as no faster than the
        front at its energy (``front_time_s``; a faster run is the time step's error, not physics),
        so that no run scores above ``points_optimal()``; ``time_s`` stays the run's own."""
        laps_done = self.laps if finished else int(math.floor(distance_m / self.lap_length_m + 1e-9))
        src = self.source_of(energy_kj)
        scored_s = max(time_s, self.front_time_s(energy_kj)) if (at_front and finished and with_points) \
            else time_s
        pts = self.points(scored_s, energy_kj, finished, laps_done) if with_points else (None, None, None)
        return RunResult(strategy, finished, float(time_s), float(energy_kj), float(distance_m), laps_done,
                         dnf_reason, src.get("fuel_l"), src.get("battery_kwh"), *pts)


def _cumulative_energy_j(q: QSSResult) -> np.ndarray:
    """Traction energy the flat-out (QSS) profile has used by each grid node [J] (the energy
    solver's definition, ``solvers.energy.qss_interval_energy_j``)."""
    return np.concatenate(([0.0], np.cumsum(qss_interval_energy_j(q))))


def _profile_energy_kj(q: QSSResult) -> float:
    """The flat-out (QSS) energy of a stint [kJ]: the energy solver's ``qss_energy_kj``, so that a
    budget of 100 % is exactly the energy-optimal solver's flat-out lap."""
    return qss_energy_kj(q)


#: The named reward parts (reward="time", declared in ``schema.ENDURANCE_REWARD``), in seconds; the
#: reward is their sum.
REWARD_PARTS = ENDURANCE_REWARD_PARTS

STATUS_NAMES = {DRIVE_CRASHED: "crashed", DRIVE_DRY: "dry", DRIVE_STALLED: "stalled",
                DRIVE_TIMEOUT: "time limit"}


def lap_reward_parts(outs: np.ndarray) -> np.ndarray:
    """The endurance reward parts a pedal step's lap outputs give, one column per part of
    ``schema.ENDURANCE_REWARD`` that gathers lap parts (the leading ones): each the sum, left to
    right, of its lap parts' ``OUT_R_*`` columns."""
    cols = []
    for lap_cols in ENDURANCE_FROM_LAP_COLUMNS:
        if not lap_cols:
            break
        col = outs[:, lap_cols[0]]
        for c in lap_cols[1:]:
            col = col + outs[:, c]
        cols.append(col)
    return np.column_stack(cols)


class EnduranceBatch:
    """n endurance runs on one ``EnduranceEngine``: the per-car state both control levels share.

    ``step(actions)`` advances every car by one control step (pedal control: one kernel step of
    dt; strategy control: one decision, driven by ``drive_strategy``) and fills ``obs``,
    ``rewards``, ``terminated``, ``truncated``; ``summary(i)`` is car i's run (``RunResult``
    fields plus the reward parts' sums) once its episode ended.
    """

    def __init__(self, engine: EnduranceEngine, n: int):
        if not (isinstance(n, int) and not isinstance(n, bool) and n >= 1):
            raise InputError(f"num_envs must be an integer ≥ 1, got {n!r}")
        self.engine = engine
        self.n = n
        e = engine
        self.strategy = e.config.control == "strategy"
        self.states = np.zeros((n, lay.N_STATE))
        self.outs = np.zeros((n, lay.N_OUT))
        self.lap_obs = np.zeros((n, e.lap.obs_dim), dtype=np.float32)
        self.obs_dim = STRATEGY_OBS_DIM if self.strategy else e.lap.obs_dim + PEDAL_EXTRA_OBS
        self.obs = np.zeros((n, self.obs_dim), dtype=np.float32)
        self.rewards = np.zeros(n)
        self.kernel_rewards = np.zeros(n)
        self.terminated = np.zeros(n, dtype=np.bool_)
        self.truncated = np.zeros(n, dtype=np.bool_)
        self.decision = np.zeros(n, dtype=np.int64)
        self.stint = np.zeros(n, dtype=np.int64)
        self.reason: list[str | None] = [None] * n
        self.returns = np.zeros((n, N_ENDURANCE_REWARD))  # the REWARD_PARTS' sums [s]
        self.parts = np.zeros((n, N_ENDURANCE_REWARD))
        self._phi0 = np.zeros(n)
        self._cfg_short = np.array(e.lap.cfg)  # writable copy for the shortened strategy steps
        self._template_rng = np.random.default_rng(0)  # start_state needs one; a line start draws nothing
        self._status = np.zeros(n, dtype=np.int64)
        self._excess = np.zeros(n)
        self.last_lift_m = np.full(n, math.nan)

    # -- observations -------------------------------------------------------------
    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        if self.strategy:
            low = np.zeros(STRATEGY_OBS_DIM)
            high = np.array([1.0, 1.0, 3.0, 2.0, 2.0, 4.0, 2.0, 2.0, 5.0, 1.0])
        else:
            lo, hi = self.engine.lap.observation_bounds()
            low = np.concatenate([lo, [0.0, 0.0, 0.0]])
            high = np.concatenate([hi, [1.0, 1.0, 3.0]])
        return low.astype(np.float32), high.astype(np.float32)

    def _observe(self, idx: np.ndarray) -> None:
        e = self.engine
        st = self.states[idx]
        used = st[:, lay.ST_ENERGY]
        trav = st[:, lay.ST_TRAV]
        e_left = np.clip(1.0 - used / e.budget_j, 0.0, 1.0)
        d_left = np.clip(1.0 - trav / e.total_m, 0.0, 1.0)
        t_norm = np.clip(st[:, lay.ST_T] / e.flat_time_s, 0.0, 3.0)
        if not self.strategy:
            self.obs[idx, :e.lap.obs_dim] = self.lap_obs[idx]
            self.obs[idx, e.lap.obs_dim] = e_left
            self.obs[idx, e.lap.obs_dim + 1] = d_left
            self.obs[idx, e.lap.obs_dim + 2] = t_norm
            return
        k = np.minimum(self.decision[idx], e.n_decisions - 1)
        flat_left = e.flat_energy_j_total - np.interp(trav, e.env_s, e.flat_energy_to_j)
        ratio = np.where(flat_left > 0, (e.budget_j - used) / np.maximum(flat_left, 1e-9), 2.0)
        o = self.obs
        o[idx, 0] = e_left
        o[idx, 1] = d_left
        o[idx, 2] = t_norm
        o[idx, 3] = np.clip(ratio, 0.0, 2.0)
        o[idx, 4] = np.clip(st[:, lay.ST_V] / e.v_scale, 0.0, 2.0)
        o[idx, 5] = np.clip((e.dec_brake[k] - trav) / LIFT_NORM_M, 0.0, 4.0)
        o[idx, 6] = np.clip(e.dec_v_brake[k] / e.v_scale, 0.0, 2.0)
        o[idx, 7] = np.clip(e.dec_v_end[k] / e.v_scale, 0.0, 2.0)
        mean_seg = e.flat_energy_j_total / e.n_decisions
        o[idx, 8] = np.clip(e.dec_flat_energy_j[k] / mean_seg, 0.0, 5.0)
        o[idx, 9] = e.dec_line[k].astype(np.float32)

    # -- episodes -------------------------------------------------------------------
    def reset_cars(self, idx: np.ndarray) -> None:
        e = self.engine
        idx = np.asarray(idx, dtype=np.int64)
        for i in idx:
            # The lap engine's row at the line (its track columns in the packed layout), at rest.
            st = e.lap.start_state(self._template_rng, {"s_m": 0.0, "v_m_s": 0.0})
            st[lay.ST_FINISH] = e.change_m if e.change_m is not None else e.total_m
            st[lay.ST_FINISH_LIMIT] = math.inf
            # truncation at time_limit_factor × the flat-out run's scored time (both stints, standing
            # restart after the change), the limit strategy control has too; the lap engine's own
            # limit is that factor × the unrolled run's QSS time without the change
            st[lay.ST_TIME_LIMIT] = e.time_limit_s
            self.states[i] = st
            self.reason[i] = None
        self.outs[idx] = 0.0
        self.decision[idx] = 0
        self.stint[idx] = 0
        self.returns[idx] = 0.0
        self.last_lift_m[idx] = math.nan
        if not self.strategy:
            sub = np.ascontiguousarray(self.states[idx])
            obs = np.zeros((len(idx), e.lap.obs_dim), dtype=np.float32)
            e.lap.observe(sub, obs)
            self.lap_obs[idx] = obs
        self._observe(idx)

    def step(self, actions: Any, active: np.ndarray | None = None) -> None:
        """One step of every car, or of the cars where ``active`` is True (the others keep their
        state and get reward 0, e.g. the cars a next-step autoreset has just reset)."""
        act = np.ones(self.n, dtype=np.bool_) if active is None else np.asarray(active, dtype=np.bool_)
        self._phi0 = self.pace_potential_s()
        if self.strategy:
            self._step_strategy(actions, act)
        else:
            self._step_pedal(actions, act)

    def _step_pedal(self, actions: Any, active: np.ndarray) -> None:
        e = self.engine
        idle = np.flatnonzero(~active)
        kept = (self.states[idle].copy(), self.outs[idle].copy(), self.lap_obs[idle].copy())
        e.lap.step(self.states, as_actions(actions, self.n), self.outs, self.kernel_rewards, self.lap_obs,
                   self.terminated, self.truncated)
        self.states[idle], self.outs[idle], self.lap_obs[idle] = kept
        parts = lap_reward_parts(self.outs)
        finished = self.outs[:, lay.OUT_FINISHED] > 0.5
        crashed = self.outs[:, lay.OUT_CRASHED] > 0.5
        dry = self.states[:, lay.ST_ENERGY] > e.budget_j
        status = np.full(self.n, -1)
        status[finished] = DRIVE_FINISHED
        status[crashed] = np.where(self.outs[crashed, lay.OUT_STALLED] > 0.5, DRIVE_STALLED, DRIVE_CRASHED)
        status[dry & ~crashed] = DRIVE_DRY
        status[self.truncated & (status < 0)] = DRIVE_TIMEOUT
        self._finish_step(parts, status, active)

    def _step_strategy(self, actions: Any, active: np.ndarray) -> None:
        e = self.engine
        a = np.asarray(actions, dtype=np.float64).reshape(self.n, 2)
        if np.isnan(a).any():
            raise InputError("FSEndurance action: NaN (allowed: two numbers in [−1, 1]; others are clipped)")
        a = np.clip(a, -1.0, 1.0)
        k = np.minimum(self.decision, e.n_decisions - 1)
        trav0 = self.states[:, lay.ST_TRAV].copy()
        t0 = self.states[:, lay.ST_T].copy()
        frac = 0.5 * (a[:, 0] + 1.0)
        span = np.maximum(e.dec_brake[k] - trav0, 0.0)
        lift = e.dec_brake[k] - frac * span
        upper = np.clip(1.0 + a[:, 1], THROTTLE_CAP_MIN, 1.0)
        self.last_lift_m[active] = lift[active]
        lp = e.lap
        drive_strategy(self.states, self.outs, active, lift, np.ascontiguousarray(e.dec_end[k]), upper,
                       lp.cfg, self._cfg_short, lp.piece_s, lp.piece_kappa, lp.piece_cap, lp.p, e.env_s,
                       e.env_v, REFERENCE_MARGIN, e.budget_j, e.time_limit_s, self._status, self._excess)
        q = lp.qss  # (the open run has one lap: its QSS table is lp.qss itself)
        q_t = np.interp(self.states[:, lay.ST_TRAV], q.s_m, q.t_s) - np.interp(trav0, q.s_m, q.t_s)
        over = -e.config.overspeed_weight * self._excess
        parts = np.column_stack([q_t, -(self.states[:, lay.ST_T] - t0), over])
        status = np.where(self._status == 0, -1, self._status)
        self.decision[active] += 1
        self._finish_step(parts, status, active)

    def pace_potential_s(self) -> np.ndarray:
        """Φ = p · (energy left − budget × distance left / total) [s], p = ``energy_price_s_per_kj``:
        the energy-pace potential (0 at the start; 0 by definition once a run has ended)."""
        e = self.engine
        price = e.config.energy_price_s_per_kj / J_PER_KJ
        used = self.states[:, lay.ST_ENERGY]
        left_frac = 1.0 - self.states[:, lay.ST_TRAV] / e.total_m
        return price * ((e.budget_j - used) - e.budget_j * left_frac)

    def _finish_step(self, parts: np.ndarray, status: np.ndarray, active: np.ndarray) -> None:
        """Driver change, the run's end (finish, DNF, time limit), rewards, observations."""
        e = self.engine
        status[~active] = -1
        parts = np.column_stack([parts, np.zeros((self.n, N_ENDURANCE_REWARD - parts.shape[1]))])
        parts[~active] = 0.0
        term = np.zeros(self.n, dtype=np.bool_)
        trunc = np.zeros(self.n, dtype=np.bool_)
        at_change = (status == DRIVE_FINISHED) & (self.stint == 0) & (e.change_m is not None)
        if at_change.any():
            idx = np.flatnonzero(at_change)
            self.states[idx, lay.ST_V] = 0.0  # the car stops for the driver change; the clock stops too
            self.states[idx, lay.ST_FINISH] = e.total_m
            self.outs[idx, lay.OUT_FINISHED] = 0.0
            self.stint[idx] = 1
            status[idx] = -1
            if not self.strategy:
                sub = np.ascontiguousarray(self.states[idx])
                obs = np.zeros((len(idx), e.lap.obs_dim), dtype=np.float32)
                e.lap.observe(sub, obs)
                self.lap_obs[idx] = obs
        finished = status == DRIVE_FINISHED
        dnf = np.isin(status, (DRIVE_CRASHED, DRIVE_DRY, DRIVE_STALLED))
        timeout = status == DRIVE_TIMEOUT
        term[finished | dnf] = True
        trunc[timeout & ~term] = True
        if self.strategy:  # a strategy run also ends when every decision is spent (cannot happen first)
            spent = (self.decision >= e.n_decisions) & ~term & ~trunc & active
            trunc[spent] = True
        # A DNF pays dnf_penalty_s plus the QSS time still to go (the kernel's crash rule: a DNF is
        # never worth more than finishing); the kernel's crash part already holds it for a crash.
        q = e.lap.qss
        to_go = q.lap_time_s - np.interp(self.states[:, lay.ST_TRAV], q.s_m, q.t_s)
        penalty = np.zeros(self.n)
        charged = (status == DRIVE_DRY) if not self.strategy else dnf
        penalty[charged] = -(e.dnf_penalty_s + to_go[charged])
        parts[:, EN_PENALTY] += penalty
        # potential-based shaping (Ng et al. 1999): Φ(s') − Φ(s), Φ ≡ 0 at the start and at the end,
        # so it sums to 0 over every run and changes no run's return, only where the credit comes
        phi1 = np.where(term | trunc, 0.0, self.pace_potential_s())
        parts[:, EN_PACE] = np.where(active, phi1 - self._phi0, 0.0)
        for i in np.flatnonzero(dnf):
            self.reason[i] = STATUS_NAMES[int(status[i])]
        for i in np.flatnonzero(trunc):
            self.reason[i] = "time limit"
        self.returns += parts
        self.parts = parts
        if e.config.reward == "time":
            self.rewards[:] = parts.sum(axis=1)
        else:
            self.rewards[:] = 0.0
            for i in np.flatnonzero(term | trunc):
                r = self._result(i, with_points=True)
                self.rewards[i] = r.total_points or 0.0
        self.terminated[:] = term
        self.truncated[:] = trunc
        self._observe(np.arange(self.n))

    def _result(self, i: int, with_points: bool) -> RunResult:
        e = self.engine
        st = self.states[i]
        finished = self.reason[i] is None and st[lay.ST_TRAV] >= e.total_m - 1e-6
        return e.result("agent", bool(finished), float(st[lay.ST_T]), float(st[lay.ST_ENERGY]) / J_PER_KJ,
                        float(st[lay.ST_TRAV]), dnf_reason=self.reason[i], with_points=with_points,
                        at_front=True)

    def summary(self, i: int, with_points: bool | None = None) -> dict[str, Any]:
        """Car i's run: ``RunResult`` fields, ``is_success`` and the reward parts' sums [s]."""
        wp = self.engine.config.reward == "points" if with_points is None else with_points
        d = self._result(i, wp).to_dict()
        d.pop("strategy")
        d["is_success"] = d["finished"]
        d["budget_kj"] = self.engine.budget_kj
        for k, name in enumerate(REWARD_PARTS):
            d[f"return_{name}_s"] = float(self.returns[i, k])
        return d

    def info_parts(self, i: int) -> dict[str, float]:
        return {name: float(self.parts[i, k]) for k, name in enumerate(REWARD_PARTS)}
