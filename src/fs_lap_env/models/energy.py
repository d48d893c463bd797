"""Traction energy at the wheel (docs/model.md §8), from the one vehicle envelope.

With pedal u ∈ [0, 1] the acceleration is linear between coasting a₀(v) = −(F_drag + F_roll)/m
(u = 0) and full throttle a⁺(v, κ) (u = 1), so the force the powertrain puts on the road is::

    F(u, v, κ) = u · m · (a⁺(v, κ) − a₀(v)) = m · a + F_drag(v) + F_roll(v)   ≥ 0

Braking (u < 0) and coasting use none. Holding a corner's cap takes the u giving a = 0, i.e.
F = F_drag + F_roll. The traction energy of a run is E = ∫ F ds [J] (reported in kJ).

Two equivalent ways to measure it, both here:

* from a pedal trace (what an env executes): ``traction_force`` per step × distance travelled;
* from a speed profile on a grid (what the solvers produce): per interval
  ``max(0, m (w₁ − w₀)/2 + R(w̄) ds)`` with w = v² and R linear in w, i.e. kinetic energy gained
  plus resistance work; exact for constant acceleration, zero on braking intervals.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fs_lap_env.models.vehicle import (
    P_C_ROLL,
    P_G,
    P_MASS,
    P_Q_DRAG,
    P_Q_LIFT,
    VehicleParams,
    accel_max,
    engine_force,
    resistance_force,
)

J_PER_KJ = 1000.0


@njit(cache=True, inline="always")
def resistance_coefficients(p: np.ndarray) -> tuple[float, float]:
    """R(w) = k·w + c₀ with w = v²: k = ½ρCdA + c_rr·½ρClA [N s²/m²], c₀ = c_rr·m·g [N]."""
    return p[P_Q_DRAG] + p[P_C_ROLL] * p[P_Q_LIFT], p[P_C_ROLL] * p[P_MASS] * p[P_G]


@njit(cache=True, inline="always")
def traction_force(pedal: float, v: float, kappa: float, p: np.ndarray) -> float:
    """Traction force at the wheel for a pedal in [−1, 1] [N]: u·m·(a⁺ − a₀) for u > 0, else 0."""
    if pedal <= 0.0:
        return 0.0
    a0 = -resistance_force(v, p) / p[P_MASS]
    return pedal * p[P_MASS] * (accel_max(v, kappa, p) - a0)


@njit(cache=True)
def profile_traction_energy_j(w: np.ndarray, ds: np.ndarray, p: np.ndarray) -> float:
    """Traction energy of a speed profile w = v² at grid nodes, intervals ds [J]."""
    k, c0 = resistance_coefficients(p)
    m = p[P_MASS]
    e = 0.0
    for i in range(ds.shape[0]):
        f = 0.5 * m * (w[i + 1] - w[i]) + (k * 0.5 * (w[i] + w[i + 1]) + c0) * ds[i]
        if f > 0.0:
            e += f
    return e


@njit(cache=True)
def profile_regen_energy_j(w: np.ndarray, ds: np.ndarray, p: np.ndarray, regen_power_w: float,
                           regen_min_speed_m_s: float) -> float:
    """Braking work at the wheel a motor can take back [J].

    Per braking interval the friction-brake force is F_b = −(m a + R) > 0; the motor takes
    min(F_b, F_motor(v̄), P_regen / v̄) while v̄ ≥ the regen cut-off speed.
    """
    k, c0 = resistance_coefficients(p)
    m = p[P_MASS]
    e = 0.0
    for i in range(ds.shape[0]):
        if ds[i] <= 0.0:
            continue
        f = -(0.5 * m * (w[i + 1] - w[i]) / ds[i] + k * 0.5 * (w[i] + w[i + 1]) + c0)
        if f <= 0.0:
            continue
        v = 0.5 * (math.sqrt(w[i]) + math.sqrt(w[i + 1]))
        if v < regen_min_speed_m_s or v <= 0.0:
            continue
        cap = engine_force(v, p)
        cap = min(cap, regen_power_w / v)
        e += min(f, cap) * ds[i]
    return e


@njit(cache=True)
def pedal_trace_energy_j(pedals: np.ndarray, v_m_s: np.ndarray, kappa: np.ndarray,
                         distance_m: np.ndarray, p: np.ndarray) -> float:
    """Traction energy of an executed pedal trace [J]: Σ traction_force(uᵢ, vᵢ, κᵢ) · Δsᵢ.

    ``v_m_s`` and ``kappa`` are the speed and curvature the step's force is evaluated at (e.g. the
    step's midpoint), ``distance_m`` the distance the step covered.
    """
    e = 0.0
    for i in range(pedals.shape[0]):
        e += traction_force(pedals[i], v_m_s[i], kappa[i], p) * distance_m[i]
    return e


def traction_energy_kj(s_m: np.ndarray, v_m_s: np.ndarray, vehicle: VehicleParams) -> float:
    """Traction energy of a speed profile v(s) [kJ] (docs/model.md §8)."""
    w = np.asarray(v_m_s, dtype=float) ** 2
    ds = np.diff(np.asarray(s_m, dtype=float))
    return float(profile_traction_energy_j(w, ds, vehicle.packed)) / J_PER_KJ


def source_energy(s_m: np.ndarray, v_m_s: np.ndarray, vehicle: VehicleParams,
                  traction_energy_j: float | None = None) -> dict:
    """Energy at the source for a speed profile: fuel litres or battery kWh (docs/model.md §8).

    Returns ``traction_energy_kj`` and either ``fuel_l`` (combustion) or ``battery_kwh`` and
    ``regen_wheel_kj`` (electric). ``traction_energy_j``: the traction energy as a solver
    integrated it [J] (its interval profiles); None: from the node profile.
    """
    w = np.asarray(v_m_s, dtype=float) ** 2
    ds = np.diff(np.asarray(s_m, dtype=float))
    e_j = float(profile_traction_energy_j(w, ds, vehicle.packed)) if traction_energy_j is None \
        else float(traction_energy_j)
    src = vehicle.energy_source
    out = {"traction_energy_kj": e_j / J_PER_KJ, "source": src.kind}
    if src.kind == "combustion":
        out["fuel"] = src.fuel
        out["fuel_l"] = src.fuel_litres(e_j)
    else:
        regen = float(profile_regen_energy_j(w, ds, vehicle.packed, src.regen_power_limit_w,
                                             src.regen_min_speed_m_s))
        out["regen_wheel_kj"] = regen / J_PER_KJ
        out["battery_kwh"] = src.battery_kwh(e_j, regen)
    return out
