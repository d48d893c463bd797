"""Vehicle model: validated parameters and the longitudinal/lateral envelope.

The envelope is the single source of the physics. The QSS solver, the Gymnasium
environment and the batched environment all call the same compiled scalar
functions below (``accel_max``, ``decel_max``, ``coast_decel``,
``corner_speed_limit``, ``gear_index``) on a packed parameter vector, so the
physics is written exactly once.

Units: SI throughout (m, s, m/s, kg, N, N·m, W). Curvature ``kappa`` is 1/radius
in 1/m (sign ignored: turn direction does not change the point-mass envelope).

Force model (per docs/model.md §2/§3)::

    N(v)      = m g + ½ ρ ClA v²                 normal load incl. downforce  [N]
    F_drag(v) = ½ ρ CdA v²                       aerodynamic drag             [N]
    F_roll(v) = c_rr N(v)                        rolling resistance           [N]
    F_lat     = m_c v² κ                         lateral demand (m_c: corner mass)
    F_grip    = μ N  (or μN·sqrt(1 − (F_lat/μN)²) with the friction ellipse)
    F_eng(v)  = T · G(v) · η / r_w, capped at P η / v          traction     [N]
    a⁺(v, κ)  = (min(F_eng, F_grip if grip-limited) − F_drag − F_roll) / m
    a⁻(v, κ)  = constant (paper) or (F_grip + F_drag + F_roll) / m
    a_coast   = (F_drag + F_roll) / m
"""

from __future__ import annotations

import math
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import yaml
from numba import njit
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from fs_lap_env._resources import data_dir
from fs_lap_env.models.energy_source import CombustionSource, EnergySource
from fs_lap_env.errors import InputError, format_pydantic_error
from fs_lap_env.models._yaml import safe_load as yaml_safe_load

MAX_GEARS = 12

#: The parameters a task may randomise per episode (``FSLap`` ``vehicle_randomisation``), each a
#: relative factor on these fields (the mass also scales the corner mass when one is given).
RANDOMISABLE: dict[str, tuple[str, ...]] = {
    "mass": ("mass_kg", "corner_mass_kg"),
    "cl_a": ("cl_a_m2",),
    "cd_a": ("cd_a_m2",),
    "mu": ("mu",),
    "torque": ("engine_torque_nm",),
}

# Layout of the packed parameter vector shared by every compiled kernel.
P_MASS = 0
P_G = 1
P_MU = 2
P_Q_LIFT = 3  # ½ ρ ClA  [N s²/m²]
P_Q_DRAG = 4  # ½ ρ CdA  [N s²/m²]
P_C_ROLL = 5
P_CORNER_MASS = 6
P_WHEEL_R = 7
P_TORQUE = 8
P_POWER = 9  # inf when uncapped
P_EFF = 10
P_BRAKE_CONST = 11  # > 0: constant braking deceleration; 0: grip-limited braking
P_TRACTION_GRIP = 12  # 1.0: traction capped by tyre grip
P_ELLIPSE = 13  # 1.0: friction ellipse (lateral use reduces longitudinal grip)
P_FLOOR_ZERO = 14  # 1.0: a⁺ never below 0 (the paper's max(0, ·))
P_REV_LIMIT = 15  # 1.0: no drive above the top gear's band (rev limiter)
P_NGEARS = 16
P_RATIO0 = 17  # overall ratios, MAX_GEARS entries
P_BAND0 = P_RATIO0 + MAX_GEARS  # upper speed of each gear's band [m/s]
N_PARAMS = P_BAND0 + MAX_GEARS

PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]


def _between(lo: float, hi: float, lo_open: bool = False):
    """A float in [lo, hi] ((lo, hi] with lo_open): the physical range of a vehicle field."""
    low = {"gt": lo} if lo_open else {"ge": lo}
    return Annotated[float, Field(**low, le=hi, allow_inf_nan=False)]


# Physical ranges (SI). They keep every car a car the solvers and the step integration can
# handle: no near-zero mass or wheel, no absurd torque, ratio, gravity or shift speed.
Mass = _between(50.0, 5000.0)  # kg: a kart with driver … a heavy road car
Gravity = _between(1.0, 30.0)  # m/s²
AeroArea = _between(0.0, 20.0)  # Cl·A, Cd·A [m²]
Ratio = _between(0.05, 50.0)
ShiftSpeed = _between(0.5, 150.0, lo_open=False)  # m/s; the top-speed search runs to 200 m/s


class VehicleParams(BaseModel):
    """Parameters of the point-mass car. Validated on construction; immutable.

    Every field is SI. ``gear_speed_limits_m_s`` gives each gear's upper speed
    (the paper's bands); when omitted the bands follow from ``redline_rpm``.
    Types are strict (a string or a boolean is never a number) and each number has a
    physical range (the field's bounds below; the error names them).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)

    name: str = "custom"
    description: str = ""
    mass_kg: Mass
    gravity_m_s2: Gravity = 9.81
    mu: _between(0.05, 5.0)
    cl_a_m2: AeroArea = Field(description="lift (downforce) coefficient × area [m²]")
    cd_a_m2: AeroArea = Field(description="drag coefficient × area [m²]")
    air_density_kg_m3: _between(0.1, 3.0) = 1.2
    rolling_coeff: _between(0.0, 0.5) = 0.0
    corner_mass_kg: Mass | None = Field(
        None, description="mass in the m/r term of the corner-speed formula (paper code: 302)"
    )
    wheel_radius_m: _between(0.05, 2.0)
    engine_torque_nm: _between(0.1, 1e5)
    power_cap_w: _between(100.0, 1e7) | None = None
    drivetrain_efficiency: _between(0.05, 1.0) = 1.0
    gear_ratios: list[Ratio] = Field(min_length=1, max_length=MAX_GEARS)
    final_drive_ratio: Ratio = 1.0
    gear_speed_limits_m_s: list[ShiftSpeed] | None = None
    redline_rpm: _between(100.0, 50_000.0) | None = None
    brake_decel_m_s2: _between(0.1, 100.0) | None = Field(
        None, description="constant braking deceleration; None: grip-limited braking"
    )
    traction_grip_limited: bool = True
    friction_ellipse: bool = False
    accel_floor_zero: bool = False
    rev_limited: bool = False
    min_turn_radius_m: _between(0.5, 100.0) = 2.5
    energy: EnergySource | None = Field(
        None, description="energy at the source (models/energy_source.py); None: petrol defaults")
    sources: dict[str, str] = Field(default_factory=dict, description="where each value comes from")

    @model_validator(mode="after")
    def _check_consistency(self) -> "VehicleParams":
        ratios = self.gear_ratios
        if any(b >= a for a, b in zip(ratios, ratios[1:])):
            raise ValueError("gear_ratios must decrease strictly from first to top gear")
        bands = self.gear_speed_limits_m_s
        if bands is not None:
            if len(bands) not in (len(ratios), len(ratios) - 1):
                raise ValueError(
                    "gear_speed_limits_m_s needs one upper speed per gear "
                    "(the top gear's may be omitted)"
                )
            if any(b <= a for a, b in zip(bands, bands[1:])):
                raise ValueError("gear_speed_limits_m_s must increase strictly with gear")
        elif self.redline_rpm is None:
            raise ValueError("give gear_speed_limits_m_s or redline_rpm to define the shift speeds")
        if self.rev_limited and bands is not None and len(bands) < len(ratios):
            raise ValueError("rev_limited needs the top gear's upper speed")
        if self.corner_mass_kg is not None and self.corner_mass_kg > 10 * self.mass_kg:
            raise ValueError("corner_mass_kg is more than ten times mass_kg")
        return self

    # -- derived values -------------------------------------------------
    @property
    def energy_source(self) -> EnergySource:
        """The ``energy:`` section, or petrol combustion defaults when the file has none."""
        return self.energy if self.energy is not None else CombustionSource()

    @property
    def corner_mass(self) -> float:
        """Mass used in the lateral term m v²/r [kg]."""
        return self.corner_mass_kg if self.corner_mass_kg is not None else self.mass_kg

    @property
    def overall_ratios(self) -> np.ndarray:
        """Engine-to-wheel ratio of each gear (gearbox × final drive)."""
        return np.asarray(self.gear_ratios) * self.final_drive_ratio

    @property
    def band_upper_speeds_m_s(self) -> np.ndarray:
        """Upper speed of each gear's band [m/s]; the top gear's is inf unless rev-limited."""
        n = len(self.gear_ratios)
        if self.gear_speed_limits_m_s is not None:
            bands = list(self.gear_speed_limits_m_s)
        else:
            omega = self.redline_rpm * 2.0 * math.pi / 60.0
            bands = list(omega * self.wheel_radius_m / self.overall_ratios)
        if len(bands) < n:
            bands.append(math.inf)
        return np.asarray(bands, dtype=float)

    @property
    def critical_radius_m(self) -> float:
        """Radius above which a corner is flat out: m / (μ Cl ρ A / 2) [m] (docs/model.md §2)."""
        q = 0.5 * self.air_density_kg_m3 * self.cl_a_m2 * self.mu
        return math.inf if q == 0 else self.corner_mass / q

    @cached_property
    def packed(self) -> np.ndarray:
        """The parameter vector read by the compiled kernels (read-only)."""
        p = np.zeros(N_PARAMS)
        p[P_MASS] = self.mass_kg
        p[P_G] = self.gravity_m_s2
        p[P_MU] = self.mu
        p[P_Q_LIFT] = 0.5 * self.air_density_kg_m3 * self.cl_a_m2
        p[P_Q_DRAG] = 0.5 * self.air_density_kg_m3 * self.cd_a_m2
        p[P_C_ROLL] = self.rolling_coeff
        p[P_CORNER_MASS] = self.corner_mass
        p[P_WHEEL_R] = self.wheel_radius_m
        p[P_TORQUE] = self.engine_torque_nm
        p[P_POWER] = self.power_cap_w if self.power_cap_w is not None else math.inf
        p[P_EFF] = self.drivetrain_efficiency
        p[P_BRAKE_CONST] = self.brake_decel_m_s2 or 0.0
        p[P_TRACTION_GRIP] = float(self.traction_grip_limited)
        p[P_ELLIPSE] = float(self.friction_ellipse)
        p[P_FLOOR_ZERO] = float(self.accel_floor_zero)
        p[P_REV_LIMIT] = float(self.rev_limited)
        n = len(self.gear_ratios)
        p[P_NGEARS] = n
        p[P_RATIO0 : P_RATIO0 + n] = self.overall_ratios
        p[P_BAND0 : P_BAND0 + n] = self.band_upper_speeds_m_s
        p.flags.writeable = False
        return p

    def scaled(self, **factors: float) -> "VehicleParams":
        """A copy with fields multiplied by factors, e.g. ``scaled(mass_kg=1.05)``."""
        update = {k: getattr(self, k) * f for k, f in factors.items()}
        return VehicleParams(**{**self.model_dump(), **update})

    def varied(self, factors: dict[str, float]) -> "VehicleParams":
        """A validated copy with the ``RANDOMISABLE`` parameters multiplied by ``factors``, e.g.
        ``varied({"mass": 1.05, "mu": 0.97})`` (unknown names refused)."""
        unknown = sorted(set(factors) - set(RANDOMISABLE))
        if unknown:
            raise InputError(f"vehicle variation: unknown parameter(s) {unknown} (allowed: "
                             f"{', '.join(RANDOMISABLE)})")
        update: dict[str, float] = {}
        for name, f in factors.items():
            for fld in RANDOMISABLE[name]:
                value = getattr(self, fld)
                if value is not None:
                    update[fld] = value * f
        return self.model_copy(update={**update, "name": self.name})

    def model_copy(self, *, update: dict[str, Any] | None = None, deep: bool = False) -> "VehicleParams":
        """A validated copy with ``update`` applied (and a fresh ``packed`` vector)."""
        return VehicleParams(**{**self.model_dump(), **(update or {})})

    # -- vectorised convenience wrappers (NumPy arrays in, arrays out) ---
    def accel_max(self, v: Any, kappa: Any = 0.0) -> np.ndarray:
        """Full-throttle acceleration a⁺(v, κ) [m/s²]."""
        return _vectorise(accel_max, v, kappa, self.packed)

    def decel_max(self, v: Any, kappa: Any = 0.0) -> np.ndarray:
        """Full-brake deceleration a⁻(v, κ), a positive number [m/s²]."""
        return _vectorise(decel_max, v, kappa, self.packed)

    def coast_decel(self, v: Any) -> np.ndarray:
        """Coasting deceleration (drag + rolling), a positive number [m/s²]."""
        return _vectorise(lambda vv, _k, p: coast_decel(vv, p), v, 0.0, self.packed)

    def corner_speed_limit(self, kappa: Any) -> np.ndarray:
        """Corner speed cap v_lim(κ) [m/s]; inf where the corner is flat out."""
        k = np.abs(np.asarray(kappa, dtype=float))
        return np.vectorize(lambda kk: corner_speed_limit(kk, self.packed), otypes=[float])(k)

    def gear(self, v: Any) -> np.ndarray:
        """Gear number (1-based) engaged at speed v [m/s]."""
        return _vectorise(lambda vv, _k, p: gear_index(vv, p) + 1, v, 0.0, self.packed).astype(int)

    def top_speed(self, kappa: float = 0.0) -> float:
        """Speed where full throttle no longer accelerates (capped by v_lim) [m/s]."""
        return float(_top_speed(abs(kappa), self.packed))


def _vectorise(fn, v, kappa, packed):
    v = np.asarray(v, dtype=float)
    k = np.abs(np.asarray(kappa, dtype=float))
    return np.vectorize(lambda vv, kk: fn(vv, kk, packed), otypes=[float])(v, k)


# ---------------------------------------------------------------------------
# Compiled scalar envelope: the single implementation of the physics.
# ---------------------------------------------------------------------------


@njit(cache=True, inline="always")
def gear_index(v: float, p: np.ndarray) -> int:
    """0-based gear engaged at speed v: the first gear whose band reaches v."""
    n = int(p[P_NGEARS])
    for i in range(n - 1):
        if v <= p[P_BAND0 + i]:
            return i
    return n - 1


@njit(cache=True, inline="always")
def normal_force(v: float, p: np.ndarray) -> float:
    """Normal load m g + ½ρClA v² [N]."""
    return p[P_MASS] * p[P_G] + p[P_Q_LIFT] * v * v


@njit(cache=True, inline="always")
def resistance_force(v: float, p: np.ndarray) -> float:
    """Drag plus rolling resistance [N]."""
    return p[P_Q_DRAG] * v * v + p[P_C_ROLL] * normal_force(v, p)


@njit(cache=True, inline="always")
def gear_drive_force(i: int, p: np.ndarray) -> float:
    """Full-throttle force at the wheels in gear ``i`` (0-based) before the power cap [N]:
    T G_i η / r_w."""
    return p[P_TORQUE] * p[P_RATIO0 + i] * p[P_EFF] / p[P_WHEEL_R]


@njit(cache=True, inline="always")
def drive_force_limited(f: float, v: float, rev_limited: bool, v_top: float, power: float) -> float:
    """The gear's force ``f`` [N] at speed v after the rev limiter (no drive above ``v_top``, the top
    gear's band, when ``rev_limited``) and the power cap ``power`` = P η [W]: at most power / v."""
    f = 0.0 if (rev_limited and v > v_top) else f
    # (max(): LLVM may hoist the division above the v > 0 test)
    return power / max(v, 1e-300) if (v > 0.0 and f * v > power) else f


@njit(cache=True, inline="always")
def engine_force(v: float, p: np.ndarray) -> float:
    """Tractive force at the wheels on full throttle [N] (no grip cap)."""
    n = int(p[P_NGEARS])
    return drive_force_limited(gear_drive_force(gear_index(v, p), p), v, p[P_REV_LIMIT] > 0.5,
                               p[P_BAND0 + n - 1], p[P_POWER] * p[P_EFF])


@njit(cache=True, inline="always")
def longitudinal_grip(v: float, kappa: float, p: np.ndarray) -> float:
    """Longitudinal tyre force available [N], reduced by lateral use with the ellipse."""
    grip = p[P_MU] * normal_force(v, p)
    if p[P_ELLIPSE] > 0.5:  # (a branch, not a select: without the ellipse the sqrt is not waited for)
        lat = p[P_CORNER_MASS] * v * v * abs(kappa)
        return 0.0 if lat >= grip else math.sqrt(max(grip * grip - lat * lat, 0.0))
    return grip


@njit(cache=True, inline="always")
def _accel_from_force(f: float, v: float, kappa: float, p: np.ndarray, resistance: float) -> float:
    """a⁺ from the engine's force ``f`` [N]: capped by the grip when traction-limited, less the
    resistance, over the mass (floored at 0 with the paper's floor)."""
    g = longitudinal_grip(v, kappa, p)
    f = (g if g < f else f) if p[P_TRACTION_GRIP] > 0.5 else f
    a = (f - resistance) / p[P_MASS]
    return 0.0 if (p[P_FLOOR_ZERO] > 0.5 and a < 0.0) else a


@njit(cache=True, inline="always")
def _accel_max_with(v: float, kappa: float, p: np.ndarray, resistance: float) -> float:
    return _accel_from_force(engine_force(v, p), v, kappa, p, resistance)


@njit(cache=True, inline="always")
def _decel_max_with(v: float, kappa: float, p: np.ndarray, resistance: float) -> float:
    if p[P_BRAKE_CONST] > 0.0:
        return p[P_BRAKE_CONST]
    return (longitudinal_grip(v, kappa, p) + resistance) / p[P_MASS]


@njit(cache=True, inline="always")
def accel_max(v: float, kappa: float, p: np.ndarray) -> float:
    """Full-throttle acceleration a⁺(v, κ) [m/s²] (may be < 0 above top speed)."""
    return _accel_max_with(v, kappa, p, resistance_force(v, p))


@njit(cache=True, inline="always")
def decel_max(v: float, kappa: float, p: np.ndarray) -> float:
    """Full-brake deceleration a⁻(v, κ) > 0 [m/s²]."""
    return _decel_max_with(v, kappa, p, resistance_force(v, p))


@njit(cache=True, inline="always")
def straight_brake_coeffs(p: np.ndarray) -> tuple[float, float]:
    """(A, K) of full braking on a straight, a⁻(u, 0) = A + K u² [m/s², 1/m]: grip μ N and
    rolling c_r N with N = m g + ½ρClA u², plus drag ½ρCdA u², over m; a constant brake gives
    (a⁻, 0)."""
    if p[P_BRAKE_CONST] > 0.0:
        return p[P_BRAKE_CONST], 0.0
    c = p[P_MU] + p[P_C_ROLL]
    return c * p[P_G], (c * p[P_Q_LIFT] + p[P_Q_DRAG]) / p[P_MASS]


@njit(cache=True, inline="always")
def brake_distance_factor(v: float, v_end: float, a0: float, k: float) -> float:
    """The full-braking distance on a straight from v down to v_end < v [m/s], ∫ u / (A + K u²) du
    = ln((A + K v²) / (A + K v_end²)) / (2K), over (v² − v_end²) / (2 a⁻(v)), the distance at the
    deceleration a⁻(v) = A + K v² held constant: (1 + x) ln(1 + x) / x with x = K (v² − v_end²) /
    (A + K v_end²) (``straight_brake_coeffs``). ≥ 1 (downforce and drag brake harder at speed, so a
    braking run from v lasts longer than a⁻(v) alone says); 1 when K = 0 or v ≤ v_end."""
    x = k * (v * v - v_end * v_end) / (a0 + k * v_end * v_end)
    if not x > 0.0:
        return 1.0
    return (1.0 + x) * math.log1p(x) / x


@njit(cache=True, inline="always")
def coast_decel(v: float, p: np.ndarray) -> float:
    """Deceleration with the pedal at 0 (drag + rolling; no engine braking) [m/s²]."""
    return resistance_force(v, p) / p[P_MASS]


@njit(cache=True, inline="always")
def pedal_accel(pedal: float, v: float, kappa: float, p: np.ndarray) -> float:
    """Acceleration for a pedal in [−1, 1] [m/s²].

    Linear between the envelope points: +1 → a⁺(v, κ), 0 → −a_coast(v),
    −1 → −a⁻(v, κ). With the paper's floor the coast is never above a⁺.
    """
    resistance = resistance_force(v, p)
    c = -resistance / p[P_MASS]
    if pedal > 0.0:
        return pedal_blend(pedal, c, _accel_max_with(v, kappa, p, resistance), 0.0)
    if pedal == 0.0:
        return c
    return pedal_blend(pedal, c, 0.0, _decel_max_with(v, kappa, p, resistance))


@njit(cache=True, inline="always")
def pedal_blend(pedal: float, coast: float, a_plus: float, a_minus: float) -> float:
    """The pedal's acceleration between the envelope points [m/s²]: ``coast`` (= −a_coast) at 0,
    a⁺ at +1, −a⁻ at −1, linear in between (only the side the pedal is on is read)."""
    if pedal > 0.0:
        return coast + pedal * (a_plus - coast)
    if pedal == 0.0:
        return coast
    return coast + (-pedal) * (-a_minus - coast)


# ---------------------------------------------------------------------------
# Lane form: the same envelope for the batched step's vectorised loops over cars
# ---------------------------------------------------------------------------
# A loop over cars vectorises (SIMD) only if its body has no inner loop with a data-dependent
# exit and reads no parameter from memory it might write. ``lane_constants`` therefore packs a
# car's parameters once: the packed vector's scalars at their own indices (P_MASS … P_NGEARS, so
# ``normal_force``, ``resistance_force``, ``longitudinal_grip`` and ``_accel_from_force`` read them
# unchanged), then every gear's drive force and band, padded to MAX_GEARS; the kernel holds it as
# a tuple (values, not memory), and ``pedal_accel_lane`` picks the gear by a fixed chain of
# selects. It computes exactly what ``pedal_accel`` computes, bit for bit (tested).
assert MAX_GEARS == 12, "_lane_gear_force's select chain is written for 12 gears"
LC_V_TOP = P_NGEARS + 1  # the top gear's band [m/s] (the rev limiter's speed)
LC_FORCE0 = LC_V_TOP + 1  # MAX_GEARS drive forces [N], gear n−1's repeated above the top gear
LC_BAND0 = LC_FORCE0 + MAX_GEARS  # MAX_GEARS − 1 band speeds [m/s], inf from gear n−1 on
N_LANE = LC_BAND0 + MAX_GEARS - 1


@njit(cache=True)
def lane_constants(p: np.ndarray) -> np.ndarray:
    """The lane form's constants of the packed car ``p`` (``N_LANE`` values, read-only)."""
    c = np.empty(N_LANE)
    c[:P_NGEARS + 1] = p[:P_NGEARS + 1]
    n = int(p[P_NGEARS])
    c[LC_V_TOP] = p[P_BAND0 + n - 1]
    for k in range(MAX_GEARS):
        c[LC_FORCE0 + k] = gear_drive_force(min(k, n - 1), p)
    for k in range(MAX_GEARS - 1):
        c[LC_BAND0 + k] = p[P_BAND0 + k] if k < n - 1 else math.inf
    return c


@njit(cache=True, inline="always")
def _lane_gear_force(v: float, c) -> float:
    """``gear_drive_force(gear_index(v))`` by selects: the lowest gear whose band reaches v (bands
    rise strictly; the padding's inf bands pick gear n−1's force, as does a NaN speed)."""
    f = c[LC_FORCE0 + 11]
    f = c[LC_FORCE0 + 10] if v <= c[LC_BAND0 + 10] else f
    f = c[LC_FORCE0 + 9] if v <= c[LC_BAND0 + 9] else f
    f = c[LC_FORCE0 + 8] if v <= c[LC_BAND0 + 8] else f
    f = c[LC_FORCE0 + 7] if v <= c[LC_BAND0 + 7] else f
    f = c[LC_FORCE0 + 6] if v <= c[LC_BAND0 + 6] else f
    f = c[LC_FORCE0 + 5] if v <= c[LC_BAND0 + 5] else f
    f = c[LC_FORCE0 + 4] if v <= c[LC_BAND0 + 4] else f
    f = c[LC_FORCE0 + 3] if v <= c[LC_BAND0 + 3] else f
    f = c[LC_FORCE0 + 2] if v <= c[LC_BAND0 + 2] else f
    f = c[LC_FORCE0 + 1] if v <= c[LC_BAND0 + 1] else f
    return c[LC_FORCE0] if v <= c[LC_BAND0] else f


@njit(cache=True, inline="always")
def pedal_accel_lane(pedal: float, v: float, kappa: float, c) -> float:
    """``pedal_accel`` on the lane constants ``c`` (``lane_constants`` as a tuple): no branch and no
    loop. a⁺ = (F − R) / m and a⁻ = (grip + R) / m (``_accel_from_force``, ``_decel_max_with``) are
    one division of the numerator the pedal's side needs, the same division either way (so the
    same numbers, with three divisions instead of four: the lane loop is division-bound)."""
    resistance = resistance_force(v, c)
    coast = -resistance / c[P_MASS]
    f = drive_force_limited(_lane_gear_force(v, c), v, c[P_REV_LIMIT] > 0.5, c[LC_V_TOP],
                            c[P_POWER] * c[P_EFF])
    grip = longitudinal_grip(v, kappa, c)
    f = (grip if grip < f else f) if c[P_TRACTION_GRIP] > 0.5 else f
    x = ((f - resistance) if pedal > 0.0 else (grip + resistance)) / c[P_MASS]
    a_plus = 0.0 if (c[P_FLOOR_ZERO] > 0.5 and x < 0.0) else x
    a_minus = c[P_BRAKE_CONST] if c[P_BRAKE_CONST] > 0.0 else x
    return pedal_blend(pedal, coast, a_plus, a_minus)


@njit(cache=True, inline="always")
def decel_max_lane(v: float, kappa: float, c) -> float:
    """``decel_max`` on the lane constants ``c`` (the same operations)."""
    return _decel_max_with(v, kappa, c, resistance_force(v, c))


@njit(cache=True, inline="always")
def gear_index_lane(v: float, c) -> float:
    """``gear_index`` by selects on the lane constants ``c``, as a float: the lowest gear whose band
    reaches v (the padding's inf bands, and a NaN speed, give gear n−1)."""
    g = 11.0
    g = 10.0 if v <= c[LC_BAND0 + 10] else g
    g = 9.0 if v <= c[LC_BAND0 + 9] else g
    g = 8.0 if v <= c[LC_BAND0 + 8] else g
    g = 7.0 if v <= c[LC_BAND0 + 7] else g
    g = 6.0 if v <= c[LC_BAND0 + 6] else g
    g = 5.0 if v <= c[LC_BAND0 + 5] else g
    g = 4.0 if v <= c[LC_BAND0 + 4] else g
    g = 3.0 if v <= c[LC_BAND0 + 3] else g
    g = 2.0 if v <= c[LC_BAND0 + 2] else g
    g = 1.0 if v <= c[LC_BAND0 + 1] else g
    g = 0.0 if v <= c[LC_BAND0] else g
    n1 = c[P_NGEARS] - 1.0
    return n1 if g > n1 else g


@njit(cache=True)
def corner_speed_limit(kappa: float, p: np.ndarray) -> float:
    """Corner speed cap v_lim(κ) [m/s]; inf where the corner is flat out.

    Without the ellipse (paper): m_c v² κ = μ (m g + ½ρClA v²), i.e.
    v = sqrt(μ m g / (m_c κ − μ ½ρClA)). With the ellipse the cap is the speed
    the car can hold: lateral demand plus the drag and rolling force needed to
    hold speed fill the friction circle μ N.
    """
    k = abs(kappa)
    if k == 0.0:
        return math.inf
    m, g, mu, q = p[P_MASS], p[P_G], p[P_MU], p[P_Q_LIFT]
    mc = p[P_CORNER_MASS]
    if p[P_ELLIPSE] < 0.5:
        den = mc * k - mu * q
        if den <= 0.0:
            return math.inf
        return math.sqrt(mu * m * g / den)
    a1 = p[P_Q_DRAG] + p[P_C_ROLL] * q
    b1 = p[P_C_ROLL] * m * g
    qa = mc * mc * k * k + a1 * a1 - mu * mu * q * q
    qb = 2.0 * (a1 * b1 - mu * mu * q * m * g)
    qc = b1 * b1 - mu * mu * m * m * g * g
    if qa <= 0.0:
        return math.inf
    disc = qb * qb - 4.0 * qa * qc
    w = (-qb + math.sqrt(disc)) / (2.0 * qa)
    return math.sqrt(w)


@njit(cache=True)
def _top_speed(kappa: float, p: np.ndarray) -> float:
    cap = corner_speed_limit(kappa, p)
    lo, hi = 0.0, 200.0
    if cap < hi:
        hi = cap
    if accel_max(hi, kappa, p) > 0.0:
        return hi
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if accel_max(mid, kappa, p) > 0.0:
            lo = mid
        else:
            hi = mid
    return lo


# ---------------------------------------------------------------------------
# Presets and files
# ---------------------------------------------------------------------------


def preset_names() -> list[str]:
    """Names of the shipped vehicle presets."""
    return sorted(p.stem for p in data_dir("presets").glob("*.yaml"))


def load_vehicle(name_or_path: str | Path | VehicleParams) -> VehicleParams:
    """A preset by name, a YAML file path, or a VehicleParams passed through."""
    if isinstance(name_or_path, VehicleParams):
        return name_or_path
    text = str(name_or_path)
    path = Path(text)
    if not (text.endswith((".yaml", ".yml")) or path.exists()):
        path = data_dir("presets") / f"{text}.yaml"
        if not path.exists():
            raise InputError(
                f"unknown vehicle '{text}': presets are {', '.join(preset_names())}, "
                "or give a .yaml file"
            )
    if not path.exists():
        raise InputError(f"{path}: vehicle file not found")
    return _load_vehicle_file(str(path.resolve()), path.stat().st_mtime_ns, str(path))


@lru_cache(maxsize=64)
def _load_vehicle_file(resolved: str, mtime_ns: int, shown: str) -> VehicleParams:
    """Parse and validate a vehicle file (cached by path and modification time; immutable)."""
    path = Path(shown)
    try:
        data = yaml_safe_load(Path(resolved).read_text())
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: cannot read as UTF-8 text (binary file?)") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f"line {mark.line + 1}" if mark else None
        raise InputError(f"{path}: not valid YAML" + (f" ({line})" if line else "")) from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a mapping of vehicle fields")
    data.setdefault("name", path.stem)
    try:
        return VehicleParams.model_validate(data)
    except ValidationError as exc:
        raise InputError(format_pydantic_error(exc, str(path))) from None
