"""The one declaration of the compiled engine's packed columns, reward parts and observation.

Every index the kernels use is derived here, at import, from ordered declarations:

* ``STATE``: a car's state row (``states[b]``, ``N_STATE`` columns ``ST_*``);
* ``OUTPUT``: a step's per-car outputs (``outs[b]``, ``N_OUT`` columns ``OUT_*``), ending in one
  column ``OUT_R_<PART>`` per reward part (``REWARD``; the reward is their sum, in that order);
* ``INFO``: the rows the kernel writes for a vector env's ``info`` (``N_INFO`` rows ``INFO_*``);
* ``CONFIG``: the task's scalar settings (``cfg``, ``N_CFG`` slots ``CF_*``), among them one slot
  ``CF_OBS_<FEATURE>`` per opt-in observation feature: its first column, or −1 when it is off;
* ``WORK``: the step kernels' per-car scratch rows (``N_WORK`` rows ``W_*``);
* ``OBSERVATION``: the observation's features in order (name, the ``LapConfig`` switch that turns
  it on, width, bounds, meaning): the one source of ``observation_space``
  (``observation_bounds``), of the columns ``sim.observe`` writes (``OBS_*`` for the leading
  fixed features, ``CF_OBS_*`` for the rest) and of ``FSLapEnv``'s observation table
  (``observation_table``);
* ``ENDURANCE_REWARD``: the endurance engine's reward parts, each named with the lap parts it
  gathers.

The indices become plain module-level ints (``ST_POS``, ``OUT_R_CRASH``, ``N_OUT`` …; ``sim.layout``
re-exports them). Numba reads a module global as a compile-time constant, so the kernels index
with constants exactly as with hand-written literals.

Adding a state column, an output, a reward part or an observation feature is one entry here plus
the physics that writes it: every loop and sum over the reward parts runs over
[``OUT_R0``, ``OUT_R0 + N_REWARD``) (``ST_RET0`` and ``INFO_R0`` are blocks of the same width),
and the observation's bounds, offsets and documented table follow the feature list. (Compiled
kernels are recompiled after such an edit: ``fs_lap_env._kernel_cache``.)
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from fs_lap_env.models.vehicle import RANDOMISABLE


@dataclass(frozen=True)
class Column:
    """One named column (or a block of ``width`` columns, named by its first) of a packed array."""

    name: str  # the index constant, e.g. "ST_POS"
    unit: str  # "m", "s", "m/s", "1" (a number or flag) …
    meaning: str
    width: int = 1


@dataclass(frozen=True)
class RewardPart:
    """One named part of the lap reward [s]: a column ``OUT_R_<NAME>`` of the step outputs."""

    name: str
    meaning: str


@dataclass(frozen=True)
class EnduranceRewardPart:
    """One named part of the endurance reward [s]; ``from_lap``: the lap reward parts (``REWARD``)
    whose sum it takes in pedal control (empty: computed by the endurance engine itself)."""

    name: str
    from_lap: tuple[str, ...]
    meaning: str


@dataclass(frozen=True)
class ObsFeature:
    """One feature of the observation, in order.

    ``switch``: the ``LapConfig`` field that turns it on (None: always observed); ``width``: its
    number of values, an int or the name of a variable width (``"preview"``: one per preview
    distance; ``"vehicle"``: one per randomised vehicle parameter); ``low``/``high``: each value's
    bounds; ``meaning``: the row of the documented table.
    """

    name: str
    switch: str | None
    width: int | str
    low: float
    high: float
    meaning: str


def number_columns(columns: Sequence[Column]) -> tuple[dict[str, int], int]:
    """The index of each column (its block's first for a block), in order, and the total width;
    names must be unique."""
    index: dict[str, int] = {}
    at = 0
    for c in columns:
        if c.name in index:
            raise ValueError(f"schema: column {c.name} declared twice")
        if c.width < 1:
            raise ValueError(f"schema: column {c.name} has width {c.width} (allowed: ≥ 1)")
        index[c.name] = at
        at += c.width
    return index, at


# -- observation clips and gains (the kernels and the bounds below share them) -------------------
CAP_CLIP = 1.5  # caps observed up to 1.5 × v_scale (flat-out pieces read 1.5)
NEED_CLIP = 3.0  # braking need observed up to 3 (× full braking)
MARGIN_GAIN = 10.0  # margin to the cap observed as 10 × (v_lim − v) / v_lim, clipped to ±1
SPEED_CLIP = 2.0  # upper bound of the observed speeds / v_top

# -- reward parts ---------------------------------------------------------------------------------
REWARD: tuple[RewardPart, ...] = (
    RewardPart("progress", "QSS time for the distance covered (or distance × QSS lap / L)"),
    RewardPart("time", "− the time the step took"),
    RewardPart("overspeed", "− overspeed weight × excess"),
    RewardPart("crash", "− (crash penalty + the QSS time still to go) when the car left the track or "
               "stalled"),
)
REWARD_PARTS: tuple[str, ...] = tuple(p.name for p in REWARD)  # the names, in order
N_REWARD = len(REWARD)

N_VEHICLE_COLS = len(RANDOMISABLE)  # one state column per models.vehicle.RANDOMISABLE parameter

# -- a car's state row ----------------------------------------------------------------------------
STATE: tuple[Column, ...] = (
    Column("ST_POS", "m", "position on the track (wrapped into [0, L) on a closed track)"),
    Column("ST_TRAV", "m", "distance travelled since the episode start"),
    Column("ST_V", "m/s", "speed"),
    Column("ST_T", "s", "episode time"),
    Column("ST_PIECE", "1", "global index of the piece containing ST_POS"),
    Column("ST_QT", "s", "QSS time to reach the current position from the start line, unwrapped"),
    Column("ST_START", "m", "start position"),
    Column("ST_FINISH", "m", "distance to travel to the finish"),
    Column("ST_OVER_STEPS", "1", "steps of this episode with overspeed"),
    Column("ST_MAX_EXCESS", "m/s", "largest overspeed of this episode"),
    Column("ST_FINISH_LIMIT", "m/s", "fastest speed at the finish from which the lap could go on"),
    Column("ST_RET0", "s", "this episode's sum of each reward part, in REWARD_PARTS order", N_REWARD),
    # the car's track in the packed layout (set at reset from the track's entry, see sim.packing)
    Column("ST_TRACK", "1", "entry index of the car's track in the packed layout"),
    Column("ST_P0", "1", "first global piece index of the car's track"),
    Column("ST_P1", "1", "one past its last piece (piece_s[ST_P1] is the track's length)"),
    Column("ST_G0", "1", "first QSS grid node of the car's track"),
    Column("ST_G1", "1", "one past its last grid node"),
    Column("ST_LENGTH", "m", "track length"),
    Column("ST_CLOSED", "1", "1.0: closed track"),
    Column("ST_QSS_LAP", "s", "QSS time of every lap after the first (flying after a standing first lap)"),
    Column("ST_TIME_LIMIT", "s", "episode clock limit (truncation)"),
    Column("ST_QSS_FIRST", "s", "QSS time of the first lap (the standing lap of a standing run)"),
    Column("ST_PROGRESS_RATE", "s/m", 'progress_reward="distance": QSS time of the run / its distance'),
    Column("ST_ENERGY", "J", "docs/model.md §8: this episode's traction energy at the wheel, Σ F·Δs over the "
           "sub-steps (kernel.add_traction_energy); 0 while braking or coasting"),
    Column("ST_VEHICLE0", "1", "the episode's factor on each randomised vehicle parameter, observed as "
           "(factor − 1) / range in [−1, 1], in RANDOMISABLE order; the first cfg[CF_VEHICLE_OBS] "
           "are observed (observe_vehicle)", N_VEHICLE_COLS),
)

# -- a step's per-car outputs ---------------------------------------------------------------------
OUTPUT: tuple[Column, ...] = (
    Column("OUT_EXCESS", "m/s", "largest speed above the cap over the step's path"),
    Column("OUT_EXCESS_REL", "1", "the same relative to that cap"),
    Column("OUT_FINISHED", "1", "1.0 when the finish distance was reached in this step"),
    Column("OUT_CRASHED", "1", "1.0 when the excess passed the tolerance (terminate mode) or the car "
           "stalled"),
    Column("OUT_DT", "s", "time elapsed in the step (less than dt when finishing)"),
    Column("OUT_DS", "m", "distance covered"),
    Column("OUT_STALLED", "1", "1.0 when the car fell below the stall speed (ends the episode like a crash)"),
    # the reward parts, last and contiguous: [OUT_R0, OUT_R0 + N_REWARD)
    *(Column(f"OUT_R_{p.name.upper()}", "s", p.meaning) for p in REWARD),
)

# -- the kernel-written info rows (one column per car) --------------------------------------------
INFO: tuple[Column, ...] = (
    Column("INFO_POS", "m", "position"),
    Column("INFO_V", "m/s", "speed"),
    Column("INFO_T", "s", "episode clock"),
    Column("INFO_R0", "s", "the step's reward parts, in REWARD_PARTS order", N_REWARD),
)

# -- the observation ------------------------------------------------------------------------------
OBSERVATION: tuple[ObsFeature, ...] = (
    ObsFeature("speed", None, 1, 0.0, SPEED_CLIP, "speed v / v_top"),
    ObsFeature("cap_here", None, 1, 0.0, CAP_CLIP, "corner cap here v_lim / v_top (flat out reads 1.5)"),
    ObsFeature("margin", None, 1, -1.0, 1.0,
               "margin to the cap 10 (v_lim − v) / v_lim, clipped (−0.1: 1 % over the cap)"),
    ObsFeature("braking_need", None, 1, 0.0, NEED_CLIP,
               "braking need: max over caps ahead of (v² − v_lim²) / (2 d a⁻(v)), 1 = brake fully now (†)"),
    ObsFeature("gear", None, 1, 0.0, 1.0, "gear / number of gears"),
    ObsFeature("preview", None, "preview", 0.0, CAP_CLIP,
               "preview: lowest cap in each interval (d_{k−1}, d_k] ahead, d = preview_m"),
    ObsFeature("lap_fraction", "observe_lap_fraction", 1, 0.0, 1.0, "lap fraction s / L"),
    ObsFeature("qss_speed", "privileged_qss", 1, 0.0, SPEED_CLIP,
               "QSS speed here / v_top (privileged; off by default)"),
    ObsFeature("vehicle_factors", "observe_vehicle", "vehicle", -1.0, 1.0,
               "each randomised factor f as (f − 1) / r (``RANDOMISABLE`` order)"),
    ObsFeature("braking_lookahead", "braking_lookahead", 1, 0.0, NEED_CLIP,
               "braking need one step ahead: as 3 with d − v·dt for d"),
    ObsFeature("throttle_lookahead", "throttle_lookahead", 1, 0.0, NEED_CLIP,
               "the same after a full-throttle step (speed v + a⁺·dt)"),
)
OBS_SWITCHES: tuple[str, ...] = tuple(f.switch for f in OBSERVATION if f.switch is not None)


def _leading_offsets(features: Sequence[ObsFeature]) -> tuple[dict[str, int], int]:
    """The constant first column ``OBS_<NAME>`` of each always-observed feature that starts at a
    fixed column (every one up to and including the first of variable width), and ``N_BASE_OBS``:
    how many fixed-width values lead."""
    offsets: dict[str, int] = {}
    at = 0
    n_base = None
    for f in features:
        if f.switch is not None:
            break
        offsets[f"OBS_{f.name.upper()}"] = at
        if not isinstance(f.width, int):
            n_base = at
            break
        at += f.width
    return offsets, at if n_base is None else n_base


OBS_OFFSETS, N_BASE_OBS = _leading_offsets(OBSERVATION)
# the opt-in features after them: their columns depend on the task, so each has a cfg slot
_OBS_SLOTS = tuple(f for f in OBSERVATION[len(OBS_OFFSETS):])
for _f in _OBS_SLOTS:
    if _f.switch is None:
        raise ValueError(f"schema: observation feature {_f.name} follows a variable-width feature "
                         "without a switch (give it a switch, or move it before the variable one)")

# -- the task's scalar settings -------------------------------------------------------------------
CONFIG: tuple[Column, ...] = (
    Column("CF_DT", "s", "control step"),
    Column("CF_NSUB", "1", "sub-steps per control step"),
    Column("CF_TOL", "1", "overspeed tolerance, relative"),
    Column("CF_TERMINATE", "1", "1.0: terminate beyond the tolerance"),
    # (CF_CLOSED, CF_LENGTH, CF_QSS_LAP, CF_QSS_FIRST, CF_PROGRESS_RATE and CF_TIME_LIMIT hold the
    # first track's values; the kernels read each car's own from its row: ST_CLOSED … ST_TIME_LIMIT)
    Column("CF_CLOSED", "1", "1.0: closed track"),
    Column("CF_LENGTH", "m", "track length"),
    Column("CF_QSS_LAP", "s", "QSS time of every lap after the first (flying after a standing first lap)"),
    Column("CF_VSCALE", "m/s", "speed normalisation"),
    Column("CF_W_OVER", "s per m/s", "overspeed penalty weight"),
    Column("CF_CRASH", "s", "penalty for leaving the track"),
    Column("CF_PROGRESS_QSS", "1", "1.0: progress measured in QSS time; 0.0: distance × QSS lap / L"),
    Column("CF_STALL", "1", "stall fraction: v below this × the QSS speed ends the episode (0: off)"),
    Column("CF_GAIN", "1", "pedal = clip(gain × action, −1, 1)"),
    Column("CF_TIME_LIMIT", "s", "episode clock limit (truncation)"),
    Column("CF_SLIDE", "1", "slide loss: a slide ends this × the excess below the cap"),
    Column("CF_QSS_FIRST", "s", "QSS time of the first lap (the standing lap of a standing run)"),
    Column("CF_PROGRESS_RATE", "s/m", 'progress_reward="distance": QSS time of the run / its distance'),
    Column("CF_VEHICLE_OBS", "1", "observed vehicle factors (0 unless observe_vehicle): columns "
           "ST_VEHICLE0 …"),
    Column("CF_EXACT_NEED", "1", "1.0: braking need by the straight's full-braking distance "
           "(exact_braking_need)"),
    *(Column(f"CF_OBS_{f.name.upper()}", "1", f"first observation column of {f.name} ({f.switch}); −1: off")
      for f in _OBS_SLOTS),
)

# -- the step kernels' scratch, shape (N_WORK, cars) ----------------------------------------------
# One contiguous row per quantity, so the lane loops over cars read and write unit-stride rows.
WORK: tuple[Column, ...] = (
    Column("W_A0", "m/s²", "the sub-step's acceleration a(v)"),
    Column("W_A", "m/s²", "its midpoint acceleration a(v + ½ h a(v))"),
    Column("W_PEDAL", "1", "the car's pedal in [−1, 1] (lane path)"),
    Column("W_V", "m/s", "its speed at the sub-step's start (lane path; after the sub-steps, at the "
           "step's end, which the lane observation reads)"),
    Column("W_KAPPA", "1/m", "the curvature of its piece (lane path; the lane observation's too)"),
    Column("W_POS", "m", "its position (lane path)"),
    Column("W_TRAV", "m", "its distance travelled (lane path)"),
    Column("W_REM", "m", "its distance left to the finish (lane path)"),
    Column("W_END", "m", "the end of its piece (lane path)"),
    Column("W_CAP", "m/s", "its piece's cap (lane path; the lane observation's too)"),
    Column("W_PLAIN", "1", "1.0: the sub-step is plain (kernel.plain_substep; lane path)"),
    Column("W_V1", "m/s", "a plain sub-step's end speed (lane path)"),
    Column("W_DS", "m", "its distance (lane path)"),
    Column("W_WORK_J", "J", "its traction energy (lane path)"),
    Column("W_INV_BRAKE", "s²/m", "1 / a⁻(v, κ) at the step's end (lane observation)"),
    Column("W_MARGIN", "1", "the observed margin to the cap (lane observation)"),
    Column("W_GEAR_OBS", "1", "the observed gear (lane observation)"),
)

# -- the endurance engine's reward parts ----------------------------------------------------------
ENDURANCE_REWARD: tuple[EnduranceRewardPart, ...] = (
    EnduranceRewardPart("progress", ("progress",), "QSS time for the distance covered"),
    EnduranceRewardPart("time", ("time",), "− the time the step took"),
    EnduranceRewardPart("penalty", ("overspeed", "crash"),
                        "overspeed and crash parts, and the DNF penalty of a run out of energy"),
    EnduranceRewardPart("pace", (), "energy-pace shaping Φ(s') − Φ(s) (sums to 0 over a run)"),
)
ENDURANCE_REWARD_PARTS: tuple[str, ...] = tuple(p.name for p in ENDURANCE_REWARD)
N_ENDURANCE_REWARD = len(ENDURANCE_REWARD)

# -- the derived indices as module constants ------------------------------------------------------
ST_INDEX, N_STATE = number_columns(STATE)
OUT_INDEX, N_OUT = number_columns(OUTPUT)
INFO_INDEX, N_INFO = number_columns(INFO)
CF_INDEX, N_CFG = number_columns(CONFIG)
W_INDEX, N_WORK = number_columns(WORK)
EN_INDEX = {f"EN_{p.name.upper()}": k for k, p in enumerate(ENDURANCE_REWARD)}
globals().update(ST_INDEX, **OUT_INDEX, **INFO_INDEX, **CF_INDEX, **W_INDEX, **OBS_OFFSETS, **EN_INDEX)
OUT_R0 = OUT_INDEX[f"OUT_R_{REWARD[0].name.upper()}"]  # the first reward part's output column
if OUT_R0 + N_REWARD != N_OUT:
    raise ValueError("schema: the reward parts must be the last, contiguous OUTPUT columns")
# endurance parts gathered from the lap's: for each, the OUT_R_* columns it sums (in order)
ENDURANCE_FROM_LAP_COLUMNS: tuple[tuple[int, ...], ...] = tuple(
    tuple(OUT_R0 + REWARD_PARTS.index(name) for name in p.from_lap) for p in ENDURANCE_REWARD)


# -- the observation for a task -------------------------------------------------------------------
def feature_width(feature: ObsFeature, n_preview: int, n_vehicle: int) -> int:
    """The number of values ``feature`` has for a task with ``n_preview`` preview distances and
    ``n_vehicle`` observed vehicle factors."""
    if isinstance(feature.width, int):
        return feature.width
    widths = {"preview": n_preview, "vehicle": n_vehicle}
    if feature.width not in widths:
        raise ValueError(f"schema: feature {feature.name} has unknown width {feature.width!r}")
    return widths[feature.width]


def observation_layout(switches: Mapping[str, bool], n_preview: int, n_vehicle: int
                       ) -> dict[str, tuple[int, int]]:
    """(first column, width) of each observed feature, in order, for a task whose opt-in switches
    (``LapConfig`` field → on) are ``switches``; features switched off (or of width 0) are left out."""
    layout: dict[str, tuple[int, int]] = {}
    at = 0
    for f in OBSERVATION:
        if f.switch is not None and not switches.get(f.switch, False):
            continue
        w = feature_width(f, n_preview, n_vehicle)
        if w == 0:
            continue
        layout[f.name] = (at, w)
        at += w
    return layout


def observation_bounds(switches: Mapping[str, bool], n_preview: int, n_vehicle: int
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of one car's observation, float32, from the feature table."""
    lay = observation_layout(switches, n_preview, n_vehicle)
    by_name = {f.name: f for f in OBSERVATION}
    low = [by_name[name].low for name, (_, w) in lay.items() for _ in range(w)]
    high = [by_name[name].high for name, (_, w) in lay.items() for _ in range(w)]
    return np.array(low, dtype=np.float32), np.array(high, dtype=np.float32)


def write_observation_slots(cfg: np.ndarray, switches: Mapping[str, bool], n_preview: int,
                            n_vehicle: int) -> int:
    """Each opt-in feature's first column (−1: off) into its ``CF_OBS_*`` slot of ``cfg``; returns
    the observation's width."""
    lay = observation_layout(switches, n_preview, n_vehicle)
    for f in _OBS_SLOTS:
        cfg[CF_INDEX[f"CF_OBS_{f.name.upper()}"]] = lay[f.name][0] if f.name in lay else -1.0
    return sum(w for _, w in lay.values())


def _num(x: float) -> str:
    """A bound as the table writes it (2.0 → "2", −1.0 → "−1")."""
    s = f"{x:g}"
    return s.replace("-", "−")


def observation_size_text() -> str:
    """The observation's size as the env docstring states it, e.g. "`Box(float32)` of 5 +
    len(preview_m) (+1 with ``observe_lap_fraction``, …)", from the feature table."""
    fixed = sum(f.width for f in OBSERVATION if f.switch is None and isinstance(f.width, int))
    terms = [str(fixed)] + [_WIDTH_TERMS[f.width] for f in OBSERVATION
                            if f.switch is None and not isinstance(f.width, int)]
    opts = []
    for f in OBSERVATION:
        if f.switch is not None:
            n = f"+{f.width}" if isinstance(f.width, int) else f"+ {_WIDTH_OPT_TERMS[f.width]}"
            opts.append(f"{n} with ``{f.switch}``")
    text = (f"`Box(float32)` of {' + '.join(terms)} ({', '.join(opts)}); speeds are divided by the "
            "(base) car's top speed v_top:")
    return "\n".join(textwrap.wrap(text, 96, break_on_hyphens=False))


_WIDTH_TERMS = {"preview": "len(preview_m)", "vehicle": "the number of randomised vehicle parameters"}
_WIDTH_OPT_TERMS = {"preview": "len(preview_m)", "vehicle": "one per randomised vehicle parameter"}


def observation_table() -> str:
    """The documented observation table (Markdown), one row per feature, in order: the column
    number of a fixed feature, ``k…`` for a variable-width one, ``opt`` for an opt-in one (its
    switch named)."""
    rows = ["| Num | Observation | Min | Max |", "|-----|-------------|-----|-----|"]
    at: int | None = 0
    for f in OBSERVATION:
        if f.switch is not None:
            num, meaning = "opt", f"{f.meaning} (``{f.switch}``)"
        elif isinstance(f.width, int) and at is not None:
            num, meaning = str(at), f.meaning
            at += f.width
        else:
            num, meaning = f"{at}…" if at is not None else "…", f.meaning
            at = None
        rows.append(f"| {num} | {meaning} | {_num(f.low)} | {_num(f.high)} |")
    return "\n".join(rows)


def columns_table(columns: Sequence[Column]) -> str:
    """A declaration as a Markdown table (index, name, unit, meaning), for the docs."""
    index, _ = number_columns(columns)
    rows = ["| index | name | unit | meaning |", "|---|---|---|---|"]
    for c in columns:
        i = index[c.name]
        span = str(i) if c.width == 1 else f"{i} … {i + c.width - 1}"
        rows.append(f"| {span} | {c.name} | {c.unit} | {c.meaning} |")
    return "\n".join(rows)
