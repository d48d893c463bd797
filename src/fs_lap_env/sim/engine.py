"""The FSLap engine: the task's configuration, its static data, the batched step, the lap summary.

Every front end (``envs.lap``, ``envs.vector``, ``envs.sb3``) is a thin adapter over
``LapEngine``: it owns the car rows (``states``, ``outs``; see ``sim.layout``), calls
``LapEngine.step`` and turns the rows into its API's observations and infos, with
``lap_summary`` for the end of an episode.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal
from collections.abc import Sequence

import numba
import numpy as np
from pydantic import Field, ValidationError, model_validator

from fs_lap_env.errors import InputError, format_pydantic_error
from fs_lap_env.models.track import Track, load_track
from fs_lap_env.models.track_gen import FS_KINDS, SEGMENT_KINDS, KINDS as TRACK_KINDS
from fs_lap_env.models.track_gen import generate_track
from fs_lap_env.models.vehicle import RANDOMISABLE, VehicleParams, lane_constants, load_vehicle
from fs_lap_env.sim import layout as lay
from fs_lap_env.sim import schema
from fs_lap_env._openmp import load_threads
from fs_lap_env.sim.choice import KernelChoice
from fs_lap_env.sim.controllers import capped_reference_pedals
from fs_lap_env.sim.observe import observe_cars_tabled
from fs_lap_env.sim.packing import PackedTracks, TrackEntry, prepare_track, track_digest
from fs_lap_env.sim.reset import start_rows
from fs_lap_env.sim.settings import StrictSettings, setting
from fs_lap_env.sim.step import (LANE_MIN_CARS, PARALLEL_MIN_CARS, step_cars, step_cars_threaded,
                                  step_cars_per_car)
from fs_lap_env.sim.summary import N_FLAGS, ROW_OVERSPEED_STEPS, SUMMARY_KEYS, summary_rows
from fs_lap_env.solvers.qss_grid import QSSResult

GENERATED = "generated"  # track="generated": a new FS-rule track from track_seeds at every reset
_NO_FACTORS = np.zeros(0)  # the vehicle factors of a fixed car
TRACK_SEED_MAX = 2**31  # generated-track seeds are 0 ≤ seed < 2³¹
POOL_MAX = 100_000  # most tracks in a pool

DEFAULT_DT_S = 0.05
DEFAULT_SUBSTEPS = 2
DEFAULT_PREVIEW_M = (2.5, 5.0, 7.5, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0, 60.0, 75.0,
                     90.0, 110.0, 130.0, 150.0)
DT_MIN_S = 0.001  # control step bounds [s]
DT_MAX_S = 0.2
SUBSTEP_MAX_S = 0.1  # longest sub-step dt_s / substeps [s]: the car must not outrun its own physics
SUBSTEPS_MAX = 100
LAPS_MAX = 100
PREVIEW_MAX_M = 1000.0  # farthest preview distance [m] (bounds the work per step)
PREVIEW_MAX_POINTS = 64
TIME_LIMIT_FACTOR_MAX = 100.0
VARIATION_MAX = 0.5  # largest relative range of a randomised vehicle parameter

#: ``track_kind``'s values: a generator kind (``track_gen.KINDS``) or a mix of them (``generated_kind``).
TrackKind = Literal["autocross", "endurance", "open", "circuit", "mixed", "mixed_open", "mixed_all"]
#: ``track_kind="mixed_all"``: the kind of generated seed n is ``MIXED_ALL_KINDS[n % 4]``.
MIXED_ALL_KINDS: tuple[str, ...] = TRACK_KINDS[:4]  # autocross, endurance, open, circuit

_Number = Annotated[float, Field(allow_inf_nan=False)]


class LapConfig(StrictSettings):
    """Everything that defines an FSLap task (the env's constructor arguments), validated.

    A ``StrictSettings`` (``sim.settings``): unknown keys are refused with the allowed ones; types
    are strict (no bool for a number, no string numbers; lists are accepted for the tuple fields);
    every number has a range (``LapConfig.allowed(name)``, the text ``ALLOWED`` collects), and the
    rules across fields (sub-step length, preview order, the pairs' order, pools) are checked, all
    before any QSS solve. Any violation raises ``InputError`` with one line naming each bad field
    and what it allows. ``LapConfig(**settings)`` validates env settings read from a file (e.g. a
    training YAML's ``env_kwargs``). The config holds the names, files or objects the user gave;
    ``LapEngine`` (``lap_inputs``) loads the tracks and the vehicle and checks what needs them (laps
    on an open track, randomisation within the car's physical ranges).
    """

    label: ClassVar[str] = "FSLap"

    track: str | Path | Track | tuple[str | Path | Track, ...] = setting(
        "fb2020_endurance", "the track; a list of them: a pool drawn from at each reset; 'generated': a new "
        "FS-rule track from track_seeds at each reset",
        words="a shipped track name, a track file path, a Track, 'generated' (a new generated track "
              f"each reset) or a list of 1…{POOL_MAX} names / paths / Tracks (a pool)")
    vehicle: str | Path | VehicleParams = setting(
        "ojaswat2020", "the car",
        words="a preset name, a vehicle YAML path or a VehicleParams")
    dt_s: _Number = setting(DEFAULT_DT_S, "control time step", unit="s", ge=DT_MIN_S, le=DT_MAX_S,
                            rule=f"with dt_s / substeps ≤ {SUBSTEP_MAX_S} s")
    substeps: int = setting(DEFAULT_SUBSTEPS, "integration sub-steps per control step", ge=1, le=SUBSTEPS_MAX,
                            rule=f"with dt_s / substeps ≤ {SUBSTEP_MAX_S} s")
    start: Literal["standing", "flying"] | None = setting(
        None, "'flying' (periodic) or 'standing' start", none="the track's default")
    laps: int = setting(1, "laps per episode", ge=1, le=LAPS_MAX, rule="1 on an open track")
    preview_m: tuple[_Number, ...] = setting(
        DEFAULT_PREVIEW_M, "the preview: lowest cap in each interval up to these distances ahead [m]",
        min_length=1, max_length=PREVIEW_MAX_POINTS,
        rule=f"increasing, 0 < d ≤ {PREVIEW_MAX_M:g} m")
    overspeed: Literal["terminate", "penalty"] = setting(
        "terminate", "'terminate': leaving the track beyond the tolerance; 'penalty' only")
    overspeed_tolerance: _Number = setting(0.02, "relative excess over the cap that ends the episode",
                                           unit="(relative)", ge=0.0, le=0.5)
    overspeed_weight: _Number = setting(2.0, "overspeed penalty per m/s of excess, per step",
                                        unit="s per m/s", ge=0.0, le=1000.0)
    crash_penalty_s: _Number = setting(20.0, "penalty for leaving the track", unit="s", ge=0.0, le=1e6)
    progress_reward: Literal["qss_time", "distance"] = setting(
        "qss_time", "the progress part: the QSS time or the distance covered")
    observe_lap_fraction: bool = setting(False, "append the lap fraction s / L")
    privileged_qss: bool = setting(False, "append the QSS speed (privileged)")
    random_start: bool = setting(False, "uniform start position and speed")
    random_start_speed: tuple[_Number, _Number] = setting(
        (0.5, 1.0), "random start speed range × the QSS speed", rule="0 ≤ low ≤ high ≤ 1.5 (× QSS speed)")
    time_limit_factor: _Number = setting(3.0, "truncation at this × the QSS time of the run",
                                         unit="(× QSS lap time)", gt=1.0, le=TIME_LIMIT_FACTOR_MAX)
    stall_fraction: _Number = setting(0.0, "end the episode (as leaving the track) below this × QSS speed",
                                      unit="(× QSS speed; 0 turns it off)", ge=0.0, lt=1.0)
    action_gain: _Number = setting(1.0, "pedal = clip(gain × action, −1, 1)", ge=1.0, le=10.0)
    slide_loss: _Number = setting(
        lay.SLIDE_LOSS, "a slide ends this × the excess below the cap (0: a training aid)",
        unit="(× the excess)", ge=0.0, le=10.0)
    qss_resolution_m: _Number = setting(0.05, "QSS grid spacing", unit="m", ge=0.001, le=10.0)
    track_seeds: tuple[int, int] = setting(
        (0, 100_000), "generated-track seeds [low, high) (training 0…99 999)",
        rule=f"0 ≤ low < high ≤ {TRACK_SEED_MAX}")
    track_kind: TrackKind = setting(
        "autocross", "the generated tracks' layout ('open': not FS, long straights; 'circuit': not FS, "
        "2–7 km road circuits)",
        rule="for generated tracks (mixed: even seeds autocross, odd seeds endurance; mixed_open: seed % 3 "
             "= 0 autocross, 1 endurance, 2 open; mixed_all: seed % 4 = 0 autocross, 1 endurance, 2 open, "
             "3 circuit)")
    vehicle_randomisation: dict[str, _Number] | None = setting(
        None, "{parameter: relative range r} varied per episode",
        words=f"None or a mapping of parameter → relative range r, 0 ≤ r ≤ {VARIATION_MAX} (each episode "
              f"draws a factor in [1 − r, 1 + r]); parameters: {', '.join(RANDOMISABLE)}")
    observe_vehicle: bool = setting(False, "append the episode's vehicle factors",
                                    rule="True needs vehicle_randomisation")
    braking_lookahead: bool = setting(False, "append the braking need one control step ahead")
    throttle_lookahead: bool = setting(False, "append the braking need after one full-throttle step")
    exact_braking_need: bool = setting(
        False, "braking needs by a straight's full-braking distance (a⁻ rises with v)")

    @model_validator(mode="after")
    def _cross_field_rules(self) -> "LapConfig":
        if self.dt_s / self.substeps > SUBSTEP_MAX_S:
            raise ValueError(f"FSLap arguments 'dt_s' / 'substeps' = {self.dt_s} / {self.substeps}: "
                             f"the sub-step is longer than {SUBSTEP_MAX_S} s "
                             f"(allowed: {self.allowed('dt_s')})")
        prev = self.preview_m
        if not (prev[0] > 0.0 and prev[-1] <= PREVIEW_MAX_M and all(b > a for a, b in zip(prev, prev[1:]))):
            raise self.refuse("preview_m", prev)
        lo, hi = self.random_start_speed
        if not (0.0 <= lo <= hi <= 1.5):
            raise self.refuse("random_start_speed", self.random_start_speed)
        lo_seed, hi_seed = self.track_seeds
        if not (0 <= lo_seed < hi_seed <= TRACK_SEED_MAX):
            raise self.refuse("track_seeds", self.track_seeds)
        if self.track != GENERATED:  # the generator's settings on a fixed track or pool would do nothing
            ignored = [name for name in ("track_seeds", "track_kind")
                       if getattr(self, name) != type(self).model_fields[name].default]
            if ignored:
                raise ValueError(f"FSLap argument{'s' if len(ignored) > 1 else ''} "
                                 f"{', '.join(repr(n) for n in ignored)}: only for track='generated' "
                                 "(this track is fixed: leave them out)")
        if isinstance(self.track, tuple):
            if not 1 <= len(self.track) <= POOL_MAX:
                raise self.refuse("track", self.track, f"a pool of {len(self.track)} tracks is not allowed")
            if any(isinstance(t, str) and t == GENERATED for t in self.track):
                raise ValueError("FSLap argument 'track': 'generated' cannot be a pool member "
                                 "(give track='generated' with track_seeds, or a list of tracks)")
        self._check_randomisation()
        return self

    def _check_randomisation(self) -> None:
        ranges = self.vehicle_randomisation
        if self.observe_vehicle and not ranges:
            raise ValueError("FSLap argument 'observe_vehicle': True needs vehicle_randomisation (there is "
                             "nothing to observe on a fixed car)")
        if ranges is None:
            return
        unknown = sorted(set(ranges) - set(RANDOMISABLE))
        bad = [f"{k}={r!r}" for k, r in ranges.items() if k in RANDOMISABLE and not 0.0 <= r <= VARIATION_MAX]
        if unknown or bad or not ranges:
            what = (f"unknown parameter(s) {unknown}" if unknown
                    else f"range {', '.join(bad)}" if bad else "empty")
            raise self.refuse("vehicle_randomisation", ranges, f"{what} is not allowed")

    @property
    def randomised(self) -> tuple[tuple[str, float], ...]:
        """The randomised vehicle parameters and their relative ranges, in ``RANDOMISABLE`` order."""
        ranges = self.vehicle_randomisation or {}
        return tuple((k, float(ranges[k])) for k in RANDOMISABLE if k in ranges)

    @property
    def generated(self) -> bool:
        """True when every reset draws a new generated track (``track="generated"``)."""
        return isinstance(self.track, str) and self.track == GENERATED


#: What every LapConfig setting allows, in words, as its errors state it (generated from the fields).
ALLOWED = LapConfig.allowed_settings()


def lap_inputs(config: LapConfig) -> tuple[list[Track], VehicleParams]:
    """The task's tracks (the pool's, loaded; empty for ``track="generated"``) and its vehicle, with
    the rules that need them checked (laps on an open track; a randomisation range that keeps the
    car within its physical ranges): one-line ``InputError`` otherwise. No QSS is solved."""
    if isinstance(config.track, tuple):
        tracks = [load_track(t) for t in config.track]
    elif config.generated:
        tracks = []  # drawn at each reset
    else:
        tracks = [load_track(config.track)]
    for track in tracks:
        if not track.closed and config.laps != 1:
            raise InputError(f"FSLap argument 'laps': {config.laps} is not allowed (track {track.name} is "
                             "an open run: laps must be 1)")
    vehicle = load_vehicle(config.vehicle)
    ranges = config.vehicle_randomisation
    for sign in (-1.0, 1.0) if ranges else ():  # each field is monotone in its factor: the extremes bound all
        try:
            vehicle.varied({k: 1.0 + sign * r for k, r in ranges.items()})
        except ValidationError as exc:
            side = "+" if sign > 0 else "−"
            raise InputError(f"FSLap argument 'vehicle_randomisation': {ranges!r} takes vehicle "
                             f"{vehicle.name} outside its physical ranges at factors 1 {side} r "
                             f"({format_pydantic_error(exc, vehicle.name)})") from None
    return tracks, vehicle


def generated_kind(seed: int, track_kind: str) -> str:
    """The layout kind of generated seed ``seed``: ``track_kind``, or for ``"mixed"`` autocross on
    even seeds and endurance on odd ones, for ``"mixed_open"`` autocross, endurance and open
    (``track_gen.RULES``) by ``seed % 3``, for ``"mixed_all"`` those and the circuit kind by ``seed % 4``
    (``MIXED_ALL_KINDS``)."""
    if track_kind == "mixed":
        return FS_KINDS[seed % 2]
    if track_kind == "mixed_open":
        return SEGMENT_KINDS[seed % 3]
    if track_kind == "mixed_all":
        return MIXED_ALL_KINDS[seed % len(MIXED_ALL_KINDS)]
    return track_kind


class LapEngine:
    """Static data of one task plus the batched step; shared by every front end.

    The task's tracks are a distribution (``LapConfig.track``): one track, a pool (each reset
    draws one uniformly with the car's generator, or takes ``options["track_index"]``), or
    ``"generated"`` (each reset draws a seed in ``track_seeds`` and generates that FS-rule track,
    or takes ``options["track_seed"]``). Every track is prepared once (QSS solved; LRU-cached per
    process, ``sim.packing.prepare_track``) and packed with the others into shared kernel arrays
    (``self.layout``, a ``PackedTracks``), so one kernel call steps cars on different tracks.

    Arrays passed to the kernels: ``piece_s`` (piece boundaries [m]), ``piece_kappa`` (curvature
    [1/m]), ``piece_cap`` (QSS corner caps [m/s]), the QSS grid ``qss_s``/``qss_t``/``qss_v`` with
    ``piece_grid`` (O(1) look-up of a piece's grid nodes), ``brake_env_v`` (braking envelope on
    ``qss_s``): the layout's current arrays. Also the vehicle's packed ``p`` and ``cfg``
    (``layout.CF_*``). ``track`` and ``qss`` are the first track's (the only one, usually).
    """

    def __init__(self, config: LapConfig):
        self.config = config
        tracks, self.vehicle = lap_inputs(config)
        self.generated = config.generated
        self.preview_m = np.asarray(config.preview_m, dtype=float)
        self.v_scale = float(self.vehicle.top_speed())
        tables = dict(preview_m=self.preview_m, v_scale=self.v_scale)  # the observation's preview tables
        # vehicle randomisation: each episode's car is a variant, its track entry solved for it
        self.randomised = config.randomised
        self.n_vehicle_obs = len(self.randomised) if config.observe_vehicle else 0
        self._car_tables: list[tuple[np.ndarray, np.ndarray]] = []  # (attached states, their car_p)
        if self.generated:
            first = self._generated_entry(config.track_seeds[0])
            self.pool: list[TrackEntry] = []
            self.layout = PackedTracks([first], spare=True, **tables)
            self.layout.permanent.clear()  # generated entries are dropped once no car drives on them
        else:
            self.pool = [self._entry(t) for t in tracks]
            # (randomised: the cars' variant entries come and go beside the pool's)
            self.layout = PackedTracks(self.pool, spare=bool(self.randomised), **tables)
            first = self.pool[0]
        self.track: Track = first.track
        self.start = config.start or self.track.default_start
        # The reference of a run (per track, in its entry): its first lap from the start (standing
        # or flying), every later lap a flying one (a standing run's second lap does not start from
        # rest); the packed qss_t / qss_v hold the first laps' tables, then the later laps'.
        self.qss: QSSResult = first.qss
        self.qss_later: QSSResult = first.qss_later
        self.qss_total_s = self._qss_total(first)
        self.p = self.vehicle.packed
        # the one car's constants for the step's vectorised accelerations; empty when each car
        # has its own variant (``step.step_range``)
        self.lane_c = np.empty(0) if self.randomised else lane_constants(self.p)
        self._work_buf: tuple[np.ndarray, np.ndarray, int] | None = None  # (work, cols, cars)
        self._start_args: tuple | None = None  # a one-track task's start tables (start_states)
        self._qss_total_row: np.ndarray | None = None  # (qss_total_row)
        # serial or parallel kernel for big batches, whichever runs faster (bit-identical results)
        self._kernel_choice = KernelChoice(step_cars, step_cars_threaded, prepare=load_threads)
        self.action_gain = float(config.action_gain)
        self.time_limit_s = self._time_limit(first)
        tr = self.track
        cfg = np.zeros(lay.N_CFG)
        cfg[lay.CF_DT] = config.dt_s
        cfg[lay.CF_NSUB] = config.substeps
        cfg[lay.CF_TOL] = config.overspeed_tolerance
        cfg[lay.CF_TERMINATE] = float(config.overspeed == "terminate")
        cfg[lay.CF_CLOSED] = float(tr.closed)
        cfg[lay.CF_LENGTH] = tr.length_m
        cfg[lay.CF_QSS_LAP] = self.qss_later.lap_time_s
        cfg[lay.CF_QSS_FIRST] = self.qss.lap_time_s
        cfg[lay.CF_PROGRESS_RATE] = self.qss_total_s / (config.laps * tr.length_m)
        cfg[lay.CF_VSCALE] = self.v_scale
        cfg[lay.CF_W_OVER] = config.overspeed_weight
        cfg[lay.CF_CRASH] = config.crash_penalty_s
        cfg[lay.CF_PROGRESS_QSS] = float(config.progress_reward == "qss_time")
        cfg[lay.CF_STALL] = config.stall_fraction
        cfg[lay.CF_GAIN] = config.action_gain
        cfg[lay.CF_TIME_LIMIT] = self.time_limit_s
        cfg[lay.CF_SLIDE] = config.slide_loss
        cfg[lay.CF_VEHICLE_OBS] = self.n_vehicle_obs
        cfg[lay.CF_EXACT_NEED] = float(config.exact_braking_need)
        # the observation's opt-in features at the columns the feature table gives them (schema)
        self.obs_dim = schema.write_observation_slots(cfg, self.observation_switches(), len(self.preview_m),
                                                      self.n_vehicle_obs)
        cfg.flags.writeable = False
        self.cfg = cfg

    # -- the track distribution ---------------------------------------------
    def _entry(self, track: Track, vehicle: VehicleParams | None = None) -> TrackEntry:
        """The prepared entry of ``track`` for ``vehicle`` (default: the task's car)."""
        c = self.config
        return prepare_track(("track", track_digest(track)), lambda: track, vehicle or self.vehicle, c.start,
                             c.qss_resolution_m, c.laps)

    def _generated_entry(self, seed: int, vehicle: VehicleParams | None = None) -> TrackEntry:
        """The prepared entry of generated seed ``seed`` for ``vehicle`` (default: the task's car)."""
        c = self.config
        kind = generated_kind(int(seed), c.track_kind)
        return prepare_track(("generated", int(seed), kind), lambda: generate_track(int(seed), kind),
                             vehicle or self.vehicle, c.start, c.qss_resolution_m, c.laps)

    def _qss_total(self, entry: TrackEntry) -> float:
        """QSS time of a whole run on the entry's track: its first lap, then flying laps [s]."""
        return entry.qss_total_s(self.config.laps)

    def _time_limit(self, entry: TrackEntry) -> float:
        return self.config.time_limit_factor * self._qss_total(entry)

    @property
    def n_tracks(self) -> int | None:
        """Tracks in the distribution (None: generated, one per seed of ``track_seeds``)."""
        return None if self.generated else len(self.pool)

    def attach(self, states: np.ndarray) -> None:
        """Register a front end's car rows (shifted by the packed layout when it compacts) and give
        them a vehicle table (``car_table``)."""
        self.layout.attach(states)
        if not any(st is states for st, _ in self._car_tables):
            self._car_tables.append((states, np.tile(self.p, (states.shape[0], 1))))

    def car_table(self, states: np.ndarray) -> np.ndarray:
        """The packed vehicle of each car row of ``states`` (``layout``'s note on ``car_p``): the
        attached array's own table (kept in step by ``sync_vehicles``), else one built from the rows'
        track entries."""
        for st, table in self._car_tables:
            if st is states:
                return table
        table = np.tile(self.p, (states.shape[0], 1))
        if self.randomised:
            for i, row in enumerate(states):
                table[i] = self.entry_of(row).vehicle.packed
        return table

    def sync_vehicles(self, states: np.ndarray, idx: Sequence[int] | np.ndarray) -> None:
        """After new episodes in rows ``idx`` of an attached ``states``: their vehicle rows follow their
        entries' cars (a no-op for a fixed car)."""
        if not self.randomised:
            return
        table = self.car_table(states)
        for i in idx:
            table[i] = self.entry_of(states[i]).vehicle.packed

    def _pick_entry(self, rng: np.random.Generator, options: dict) -> tuple[int, np.ndarray]:
        """The packed-layout index of a new episode's entry and its vehicle factors' observed values
        (``layout.ST_VEHICLE0`` …; empty without randomisation). Draws from ``rng`` only where there is
        a choice (the track, then each randomised factor), so a one-track task with a fixed car
        consumes the generator as before."""
        c = self.config
        if self.generated:
            if "track_index" in options:
                raise InputError("reset options: track_index needs a track pool; with track='generated' "
                                 "give track_seed")
            if "track_seed" in options:
                seed = options["track_seed"]
                if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
                    raise InputError(f"reset options: track_seed = {seed!r} must be an integer ≥ 0")
            else:
                seed = int(rng.integers(c.track_seeds[0], c.track_seeds[1]))
            vehicle, observed = self.draw_vehicle(rng) if self.randomised else (self.vehicle, _NO_FACTORS)
            return self.layout.add(self._generated_entry(int(seed), vehicle)), observed
        if "track_seed" in options:
            raise InputError("reset options: track_seed needs track='generated'; with a pool give "
                             "track_index")
        if "track_index" in options:
            k = options["track_index"]
            if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= k < len(self.pool):
                raise InputError(f"reset options: track_index = {k!r} is outside the pool "
                                 f"0…{len(self.pool) - 1}")
            k = int(k)
        else:
            k = 0 if len(self.pool) == 1 else int(rng.integers(0, len(self.pool)))
        if not self.randomised:
            return k, _NO_FACTORS
        vehicle, observed = self.draw_vehicle(rng)
        return self.layout.add(self._entry(self.pool[k].track, vehicle)), observed

    def draw_vehicle(self, rng: np.random.Generator) -> tuple[VehicleParams, np.ndarray]:
        """A variant of the car for one episode: each randomised parameter times a factor drawn
        uniformly in [1 − r, 1 + r], in ``RANDOMISABLE`` order; and the factors as observed,
        (factor − 1) / r in [−1, 1] (0 where r = 0)."""
        factors: dict[str, float] = {}
        observed = np.zeros(len(self.randomised))
        for j, (name, r) in enumerate(self.randomised):
            u = uniform(rng, -1.0, 1.0)
            factors[name] = 1.0 + r * u
            observed[j] = u if r > 0.0 else 0.0
        return self.vehicle.varied(factors), observed

    def vehicle_factors(self, state: Sequence[float]) -> dict[str, float]:
        """The factor on each randomised parameter of a car row's episode (empty: a fixed car)."""
        return {name: 1.0 + r * float(state[lay.ST_VEHICLE0 + j])
                for j, (name, r) in enumerate(self.randomised)}

    def entry_of(self, state: Sequence[float]) -> TrackEntry:
        """The prepared track a car row drives on."""
        return self.layout.entries[int(state[lay.ST_TRACK])]

    # -- kernel arrays (the packed layout's current ones) -----------------------
    @property
    def piece_s(self) -> np.ndarray:
        return self.layout.piece_s

    @property
    def piece_kappa(self) -> np.ndarray:
        return self.layout.piece_kappa

    @property
    def piece_cap(self) -> np.ndarray:
        return self.layout.piece_cap

    @property
    def piece_grid(self) -> np.ndarray:
        return self.layout.piece_grid

    @property
    def qss_s(self) -> np.ndarray:
        return self.layout.qss_s

    @property
    def qss_t(self) -> np.ndarray:
        return self.layout.qss_t

    @property
    def qss_v(self) -> np.ndarray:
        return self.layout.qss_v

    @property
    def brake_env_v(self) -> np.ndarray:
        return self.layout.brake_env_v

    # -- spaces ------------------------------------------------------------
    def observation_switches(self) -> dict[str, bool]:
        """The observation's opt-in switches (``schema.OBS_SWITCHES``: ``LapConfig`` field → on)."""
        return {name: bool(getattr(self.config, name)) for name in schema.OBS_SWITCHES}

    def observation_layout(self) -> dict[str, tuple[int, int]]:
        """(first column, width) of each observed feature (``schema.observation_layout``)."""
        return schema.observation_layout(self.observation_switches(), len(self.preview_m), self.n_vehicle_obs)

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) of one car's observation, float32, from the feature table (``schema.OBSERVATION``)."""
        return schema.observation_bounds(self.observation_switches(), len(self.preview_m), self.n_vehicle_obs)

    # -- episode starts -----------------------------------------------------
    def start_state(self, rng: np.random.Generator, options: dict | None) -> np.ndarray:
        """A fresh car state row: its track (drawn from the distribution, or ``options``
        ``track_index`` / ``track_seed``), at the start line (or options / random start)."""
        options = dict(options or {})
        unknown = set(options) - {"s_m", "v_m_s", "track_index", "track_seed"}
        if unknown:
            raise InputError(f"reset options: unknown key(s) {sorted(unknown)}; allowed: s_m, v_m_s, "
                             "track_index (a pool), track_seed (generated)")
        k, observed = self._pick_entry(rng, options)
        entry = self.layout.entries[k]
        track, qss = entry.track, entry.qss
        start = self.config.start or track.default_start
        L = track.length_m
        if "s_m" in options:
            s0 = _option_number(options, "s_m")
            if not (0 <= s0 < L) or not math.isfinite(s0):
                raise InputError(f"reset options: s_m = {s0} is outside the track [0, {L:.3f}) m")
        elif self.config.random_start:
            s0 = uniform(rng, 0.0, L if track.closed else 0.9 * L)
        else:
            s0 = 0.0
        # No start may be faster than the QSS speed there: the reward measures against the
        # optimum from the start line, and a faster start beats it (a lap 15 % under the QSS
        # from v_m_s = 40 on fb2020). An explicit speed above it is refused, a random one clamped.
        v_qss = 0.0 if start == "standing" and s0 == 0.0 else float(qss.speed_at(s0))
        if "v_m_s" in options:
            v0 = _option_number(options, "v_m_s")
            if not (0 <= v0 <= v_qss) or not math.isfinite(v0):
                raise InputError(f"reset options: v_m_s = {v0} is outside [0, {v_qss:.4f}] m/s, the QSS "
                                 f"speed at s_m = {s0:g} m (a faster start would beat the optimum)")
        elif self.config.random_start:
            lo, hi = self.config.random_start_speed
            v0 = min(uniform(rng, lo, hi), 1.0) * v_qss
        else:
            v0 = v_qss
        st = np.zeros(lay.N_STATE)
        self.layout.write_track_columns(st, k, self._time_limit(entry), self.config.laps)
        st[lay.ST_POS] = s0
        st[lay.ST_V] = v0
        st[lay.ST_START] = s0
        st[lay.ST_PIECE] = st[lay.ST_P0] + track.piece_index(s0)
        st[lay.ST_QT] = float(qss.time_at(s0))
        st[lay.ST_FINISH] = self.config.laps * L if track.closed else L - s0
        # the finish of a run whose last lap is a flying one is also the start of the next lap
        flying = track.closed and (start == "flying" or self.config.laps > 1)
        st[lay.ST_FINISH_LIMIT] = float(np.interp(s0, entry.qss_s, entry.brake_env_v)) if flying else math.inf
        st[lay.ST_VEHICLE0:lay.ST_VEHICLE0 + len(observed)] = observed
        return st

    def start_states(self, rngs: Sequence[np.random.Generator], idx: np.ndarray, states: np.ndarray,
                     obs: np.ndarray, options: dict | None = None) -> None:
        """Fresh rows ``states[i]`` for the cars ``i`` in ``idx`` (car i drawing from ``rngs[i]``) and
        their observations into ``obs[i]``: row for row what ``start_state`` gives (tested). On one
        track the look-ups of every car run in one compiled call (``sim.reset``); explicit starts
        (``options``, checked), pools and generated tracks take ``start_state``'s path per car."""
        idx = np.ascontiguousarray(idx, dtype=np.int64)
        if options or self.generated or len(self.pool) != 1 or self.randomised:
            for i in idx:
                states[i] = self.start_state(rngs[i], options)
            self.sync_vehicles(states, idx)
            sub = np.ascontiguousarray(states[idx])
            sub_obs = np.zeros((len(idx), self.obs_dim), dtype=np.float32)
            self.observe(sub, sub_obs)
            obs[idx] = sub_obs
            return
        if self._start_args is None:  # the one track's start tables (a fixed pool never moves)
            self._start_args = self._start_tables()
        tr = self.pool[0].track
        n = len(idx)
        s0 = np.empty(n)
        v_frac = np.empty(n)
        if self.config.random_start:
            s_hi = tr.length_m if tr.closed else 0.9 * tr.length_m
            lo, hi = self.config.random_start_speed
            span = hi - lo
            for j in range(n):  # each car's own generator, in start_state's order (``uniform``)
                draw = rngs[idx[j]].random
                s0[j] = 0.0 + s_hi * draw()
                v_frac[j] = min(lo + span * draw(), 1.0)
        else:
            s0.fill(0.0)
            v_frac.fill(1.0)
        t = self.layout
        start_rows(states, idx, *self._start_args[0], s0, v_frac, *self._start_args[1], self.cfg, t.piece_s,
                   t.piece_kappa, t.piece_cap, self.preview_m, self.p, t.qss_s, t.qss_v, obs)

    def _start_tables(self) -> tuple[tuple, tuple]:
        """``start_rows``'s arguments for the one track of a fixed pool: (template,) and (standing,
        closed, length, laps, flying, its piece boundaries, QSS profile and braking envelope)."""
        entry = self.pool[0]
        tr, qss = entry.track, entry.qss
        start = self.config.start or tr.default_start
        template = np.zeros(lay.N_STATE)  # the track's columns (layout.ST_TRACK …)
        self.layout.write_track_columns(template, 0, self._time_limit(entry), self.config.laps)
        flying = tr.closed and (start == "flying" or self.config.laps > 1)
        return (template,), (start == "standing", tr.closed, tr.length_m, self.config.laps, flying,
                             np.ascontiguousarray(tr.piece_s_m, dtype=float), np.ascontiguousarray(qss.s_m),
                             np.ascontiguousarray(qss.t_s), np.ascontiguousarray(qss.v_m_s), entry.qss_s,
                             entry.brake_env_v)

    # -- kernels ------------------------------------------------------------
    def observe(self, states: np.ndarray, obs: np.ndarray) -> None:
        """Observations of the cars in ``states`` into ``obs`` (after a reset)."""
        t = self.layout
        observe_cars_tabled(states, self.cfg, t.piece_s, t.piece_kappa, t.piece_cap, self.preview_m,
                            self.car_table(states), t.qss_s, t.qss_v, t.pv_piece, t.pv_bucket, t.pv_seg,
                            t.pv_seg_obs, t.pv_cand, obs)

    def step(self, states: np.ndarray, actions: np.ndarray, outs: np.ndarray, rewards: np.ndarray,
             obs: np.ndarray, terminated: np.ndarray, truncated: np.ndarray,
             info_cols: np.ndarray | None = None) -> int:
        """Step every car with raw ``actions`` (n,), pedal = clip(gain × action); NaN refused.

        ``info_cols`` (``layout.N_INFO``, ≥ n), if given, receives in its first n columns every car's
        position, speed, clock and reward parts. Returns how many cars' episodes ended in this step.
        """
        n = states.shape[0]
        work, spare_cols = self._work(n)
        kernel = self._kernel_choice if n >= PARALLEL_MIN_CARS else self._serial_kernel(n)
        cols = spare_cols if info_cols is None else info_cols
        t = self.layout
        ended = kernel(states, actions, self.cfg, t.piece_s, t.piece_kappa, t.piece_cap,
                       self.car_table(states), self.lane_c, t.qss_s, t.qss_t, t.qss_v, t.piece_grid,
                       self.preview_m,
                       t.pv_piece, t.pv_bucket, t.pv_seg, t.pv_seg_obs, t.pv_cand, outs, rewards, obs,
                       terminated, truncated, work, cols)
        if ended < 0:  # −1 − the index of the first NaN action
            raise InputError(f"FSLap action: pedal of car {-1 - ended} is NaN (allowed: a number in "
                             "[−1, 1]; ±inf and out-of-range values are clipped)")
        return ended

    def step_call(self, states: np.ndarray, actions: np.ndarray, outs: np.ndarray, rewards: np.ndarray,
                  obs: np.ndarray, terminated: np.ndarray, truncated: np.ndarray) -> tuple[Any, tuple]:
        """(kernel, arguments) of ``step`` for these buffers, for a front end that steps the same
        buffers many times (the single env): ``kernel(*arguments)`` is ``step`` without its Python
        look-ups, valid until the next reset (a reset may change the task's arrays). The caller
        refuses NaN actions itself (the kernel then returns −1 − the NaN car's index)."""
        n = states.shape[0]
        work, cols = self._work(n)
        args = (states, actions, *self.kernel_tables(states), outs, rewards, obs, terminated, truncated, work,
                cols)
        return self.step_kernel_for(args), args

    def step_kernel_for(self, args: tuple) -> Any:
        """The step kernel ``step_call`` gives for ``args``: below ``PARALLEL_MIN_CARS`` cars the
        compiled serial function itself for these argument types (a call skips the dispatcher's
        typing of 24 arguments, ~1 µs: a sixth of a single env's step); not picklable, so a
        front end that keeps it asks again after unpickling."""
        n = args[0].shape[0]
        if n >= PARALLEL_MIN_CARS:
            return self._kernel_choice
        return self._serial_kernel(n).compile(tuple(numba.typeof(a) for a in args))

    def _serial_kernel(self, n: int) -> Any:
        """The serial step kernel for n cars: ``step_cars`` where the lane step runs (one fixed car,
        ``LANE_MIN_CARS`` or more), else ``step_cars_per_car`` (the same numbers, without the lane
        step's calls in its code: the single env's)."""
        return step_cars if (self.lane_c.shape[0] and n >= LANE_MIN_CARS) else step_cars_per_car

    def kernel_tables(self, states: np.ndarray) -> tuple:
        """The task's arrays the step kernels read for the cars ``states``, in their argument order
        (``cfg`` … ``pv_cand``, with the cars' vehicle table and the lane constants): the layout's
        current ones (a reset may
        replace them)."""
        t = self.layout
        return (self.cfg, t.piece_s, t.piece_kappa, t.piece_cap, self.car_table(states), self.lane_c,
                t.qss_s, t.qss_t, t.qss_v, t.piece_grid, self.preview_m, t.pv_piece, t.pv_bucket, t.pv_seg,
                t.pv_seg_obs, t.pv_cand)

    def qss_total_row(self, n: int) -> np.ndarray:
        """``qss_total_s`` for n cars, one read-only array kept for the next call (a fixed pool's
        lap summaries)."""
        row = self._qss_total_row
        if row is None or row.shape[0] != n:
            row = self._qss_total_row = np.full(n, self.qss_total_s)
            row.flags.writeable = False
        return row

    def _work(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The step kernel's scratch rows for n cars (it allocates nothing) and spare info columns,
        ``layout.car_row_width(n)`` wide."""
        bufs = self._work_buf
        if bufs is not None and bufs[2] == n:
            return bufs[0], bufs[1]
        width = lay.car_row_width(n)
        work, cols = np.empty((lay.N_WORK, width)), np.empty((lay.N_INFO, width))
        self._work_buf = (work, cols, n)
        return work, cols

    def reference_pedals(self, states: np.ndarray, margin: float = 1e-4,
                         envelope_v: np.ndarray | None = None, throttle_cap: float = 1.0) -> np.ndarray:
        """QSS-following pedals in [−1, 1] (see ``controllers.reference_pedals``); ``envelope_v``
        (on ``qss_s``) replaces the braking envelope as the speed limit; ``throttle_cap`` (pedal,
        in [0, 1]) caps the throttle, keeping the braking look-ahead
        (``controllers.capped_reference_pedals``)."""
        if not (0.0 <= throttle_cap <= 1.0):
            raise InputError(f"reference driver: throttle_cap = {throttle_cap!r} is outside [0, 1] (pedal)")
        out = np.empty(states.shape[0])
        env_v = self.brake_env_v if envelope_v is None else envelope_v
        capped_reference_pedals(states, self.cfg, self.piece_s, self.piece_kappa, self.piece_cap,
                                self.car_table(states), self.qss_s, env_v, margin, float(throttle_cap), out)
        return out


def pedal_actions_f32(pedals: np.ndarray, action_gain: float) -> np.ndarray:
    """Pedals [−1, 1] as float32 actions (pedal / gain), each rounded toward −∞, never up.

    The reference driver's pedal is the largest one its checks accept, on the boundary; the
    nearest float32 can lie above it (by up to 6e-8 relative) and then overspeeds by a few 1e-8 m/s
    (found by fresh hypothesis examples). Rounding down keeps the checked guarantee.
    """
    x = np.asarray(pedals, dtype=np.float64) / action_gain
    a = x.astype(np.float32)
    up = a.astype(np.float64) > x
    if up.any():
        a[up] = np.nextafter(a[up], np.float32(-np.inf))
    return a


def lap_summary(engine: LapEngine, state: Sequence[float], out: Sequence[float]) -> dict[str, Any]:
    """The end-of-episode summary of one car (``info["lap"]`` of every front end).

    ``state`` is the car's state row, ``out`` its last step outputs (arrays or lists).
    """
    crashed = bool(out[lay.OUT_CRASHED] > 0.5)
    # a lap that crosses the line and leaves the track in the same step is no finished lap
    finished = bool(out[lay.OUT_FINISHED] > 0.5) and not crashed
    t = float(state[lay.ST_T])
    qss_total = engine.entry_of(state).qss_total_s(engine.config.laps)
    return {
        "finished": finished,
        "crashed": crashed,
        "is_success": finished and not crashed,
        "stalled": bool(out[lay.OUT_STALLED] > 0.5),
        "lap_time_s": t if finished else math.nan,
        "qss_lap_time_s": qss_total,
        "ratio_to_qss": t / qss_total if finished and state[lay.ST_START] == 0.0 else math.nan,
        "distance_m": float(state[lay.ST_TRAV]),
        "overspeed_steps": int(state[lay.ST_OVER_STEPS]),
        "max_overspeed_m_s": float(state[lay.ST_MAX_EXCESS]),
        "start_s_m": float(state[lay.ST_START]),
        "traction_energy_kj": float(state[lay.ST_ENERGY]) / 1000.0,  # docs/model.md §8
        **{f"return_{name}_s": float(state[lay.ST_RET0 + k]) for k, name in enumerate(lay.REWARD_PARTS)},
    }


def lap_summaries(engine: LapEngine, states: np.ndarray, outs: np.ndarray, ended: np.ndarray
                  ) -> dict[str, np.ndarray]:
    """``lap_summary`` of every car at once: one array per key (bool, int64 or float, as the
    values are), the summary where ``ended`` is True and zero (False) elsewhere (a vector env's
    ``info["lap"]``; one compiled pass, ``sim.summary``; numbers equal to ``lap_summary``'s, tested)."""
    rows = np.zeros((len(SUMMARY_KEYS), states.shape[0]))
    if engine.generated or len(engine.pool) != 1 or engine.randomised:  # each car's own entry's reference
        qss_total = np.zeros(states.shape[0])
        for i in np.flatnonzero(ended):
            qss_total[i] = engine.entry_of(states[i]).qss_total_s(engine.config.laps)
    else:
        qss_total = engine.qss_total_row(states.shape[0])
    summary_rows(states, outs, ended, qss_total, rows)
    summary: dict[str, np.ndarray] = dict(zip(SUMMARY_KEYS[:N_FLAGS], rows[:N_FLAGS] > 0.5))
    summary.update(zip(SUMMARY_KEYS[N_FLAGS:], rows[N_FLAGS:]))  # (row views, in the keys' order)
    summary[SUMMARY_KEYS[ROW_OVERSPEED_STEPS]] = rows[ROW_OVERSPEED_STEPS].astype(np.int64)
    return summary


def uniform(rng: np.random.Generator, low: float, high: float) -> float:
    """``rng.uniform(low, high)`` bit for bit, ~5x faster for one number: NumPy draws it as
    low + (high − low) × ``rng.random()`` (``random_uniform``: the same 53-bit double, the same two
    operations; tested)."""
    return low + (high - low) * rng.random()


def _option_number(options: dict, key: str) -> float:
    """A reset option that must be a real number (bool, None, strings, sequences refused)."""
    value = options[key]
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"reset options: {key} = {value!r} is not a number (allowed: a real number in m"
                         f"{'/s' if key == 'v_m_s' else ''})")
    return float(value)


def reward_parts(out: Sequence[float]) -> dict[str, float]:
    """The named reward parts [s] of one car's step outputs (their sum is the reward)."""
    return {name: float(out[lay.OUT_R0 + k]) for k, name in enumerate(lay.REWARD_PARTS)}


def scalar_action(action: Any) -> float:
    """One raw action as a float (the kernel applies gain and clipping); NaN refused."""
    if type(action) is np.ndarray and action.size == 1 and action.dtype.kind in "fiub":
        x = float(action.item())
    elif isinstance(action, (float, int, np.floating, np.integer)):
        x = float(action)
    else:
        x = float(as_actions(action, 1)[0])
    if x != x:
        raise InputError("FSLap action: pedal is NaN (allowed: a number in [−1, 1]; ±inf and "
                         "out-of-range values are clipped)")
    return x


def as_actions(action: Any, n: int) -> np.ndarray:
    """Raw actions as a flat float array of n values (a view where possible)."""
    a = np.asarray(action)
    if a.dtype not in (np.float32, np.float64):
        try:
            a = a.astype(np.float64)
        except (TypeError, ValueError):
            raise InputError(f"FSLap action: expected numbers, got {action!r}") from None
    a = a.reshape(-1)
    if a.shape[0] != n:
        raise InputError(f"FSLap action: expected {n} pedal value(s), got shape {np.shape(action)}")
    return a if a.flags.c_contiguous else np.ascontiguousarray(a)
