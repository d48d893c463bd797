"""Formula Student endurance and efficiency points (FSAE rules D.12.13 and D.13.5).

Plain functions of numbers: nothing here imports from the package, so the scoring can be used
(and checked against the rule text) on its own. The rule text used is the FSAE Rules' Part D,
read from the 2021 V1 edition (D.12.13 Endurance Scoring, D.13.5 Efficiency Scoring); the 2024
edition keeps the same rule numbers and the points of D.1.1 (Efficiency 100, Endurance 275 =
250 + 25). The constants sit in ``RuleSet`` so another edition or the FSG handbook's can be given.

Endurance (D.12.13)::

    Tmax = 1.45 · Tmin                                                     (D.12.13.1)
    score = 250 · (Tmax/Tyour − 1) / (Tmax/Tmin − 1) + 25   if Tyour < Tmax (D.12.13.2.a)
    score = 25                                               if Tyour ≥ Tmax (D.12.13.2.b)
    score = completed laps (1 point per lap)                 if not finished (D.12.13.3)
    (Tmin is the field's fastest time: a Tyour below a given Tmin scores as Tmin, 275 points)

Efficiency (D.13.5)::

    CO₂ = 2.31 kg/l petrol, 1.65 kg/l E85, 0.65 kg/kWh electric              (D.13.5.1)
    (EV: energy recovered by regenerative braking counts in full)            (D.13.5.2)
    EF = [(Tmin/Laps_Tmin) / (Tyour/Laps_your)] · [(CO₂min/Laps_CO₂min) / (CO₂your/Laps_your)]
                                                                             (D.13.5.4)
    EF_min = EF with CO₂your ≡ 60.06 kg CO₂ / 100 km and Tyour = 1.45 Tmin    (D.13.5.5)
    score = 100 · (EF_min/EF_your − 1) / (EF_min/EF_max − 1)                 (D.13.5.6)

EF_max is the largest efficiency factor in the field. A car at EF ≤ EF_min scores 0 (it is then
outside the rules' efficiency limits); the score is clipped to [0, 100].

The field (the fastest team's time, the lowest CO₂, the best efficiency factor) are inputs; the
defaults of ``points_optimal_budget`` are this car's own: its flat-out time, the CO₂ of its most
economical point on the front, the best efficiency factor on its own front.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from itertools import pairwise


@dataclass(frozen=True)
class RuleSet:
    """Constants of one edition's endurance and efficiency scoring."""

    name: str = "FSAE 2024 (D.12.13, D.13.5)"
    endurance_points: float = 250.0  # D.12.13.2.a
    endurance_base_points: float = 25.0  # D.12.13.2.a/b
    tmax_factor: float = 1.45  # D.12.13.1: Tmax = 145 % of Tmin
    points_per_lap_dnf: float = 1.0  # D.12.13.3
    efficiency_points: float = 100.0  # D.13.5.6
    co2_kg_per_l_petrol: float = 2.31  # D.13.5.1.a
    co2_kg_per_l_e85: float = 1.65  # D.13.5.1.b
    co2_kg_per_kwh: float = 0.65  # D.13.5.1.c
    co2_limit_kg_per_100km: float = 60.06  # D.13.5.5
    efficiency_tmax_factor: float = 1.45  # D.13.5.5


FSAE_2024 = RuleSet()


def co2_kg(*, fuel_l: float | None = None, fuel: str = "petrol", battery_kwh: float | None = None,
           rules: RuleSet = FSAE_2024) -> float:
    """CO₂ mass of the energy used [kg] (D.13.5.1): litres of petrol or E85, or accumulator kWh."""
    if (fuel_l is None) == (battery_kwh is None):
        raise ValueError("give exactly one of fuel_l and battery_kwh")
    if battery_kwh is not None:
        return battery_kwh * rules.co2_kg_per_kwh
    factors = {"petrol": rules.co2_kg_per_l_petrol, "e85": rules.co2_kg_per_l_e85}
    if fuel not in factors:
        raise ValueError(f"fuel must be 'petrol' or 'e85', got {fuel!r}")
    return fuel_l * factors[fuel]


def endurance_score(t_your_s: float, t_min_s: float, *, finished: bool = True, laps_completed: int = 0,
                    rules: RuleSet = FSAE_2024) -> float:
    """Endurance points (D.12.13.2–3) for a corrected time Tyour given the field's Tmin [s].

    Tmin is the field's fastest time, so Tyour ≥ Tmin in the rules: a time below the given Tmin
    is scored as Tmin (the maximum, 275 points), as the rules would once that car set Tmin."""
    if not finished:
        return rules.points_per_lap_dnf * laps_completed
    t_your_s = max(t_your_s, t_min_s)
    t_max = rules.tmax_factor * t_min_s
    if t_your_s >= t_max:
        return rules.endurance_base_points
    return rules.endurance_points * (t_max / t_your_s - 1.0) / (t_max / t_min_s - 1.0) \
        + rules.endurance_base_points


def efficiency_factor(t_your_s: float, co2_your_kg: float, laps_your: float, *, t_min_s: float,
                      laps_tmin: float, co2_min_kg: float, laps_co2min: float) -> float:
    """Efficiency factor (D.13.5.4): time and CO₂ per lap against the field's best."""
    return ((t_min_s / laps_tmin) / (t_your_s / laps_your)) * \
        ((co2_min_kg / laps_co2min) / (co2_your_kg / laps_your))


def efficiency_factor_min(*, t_min_s: float, laps_tmin: float, co2_min_kg: float, laps_co2min: float,
                          lap_length_km: float, rules: RuleSet = FSAE_2024) -> float:
    """EF_min (D.13.5.5): a car at 60.06 kg CO₂/100 km and 1.45 · Tmin."""
    co2_per_lap = rules.co2_limit_kg_per_100km / 100.0 * lap_length_km
    time_per_lap = rules.efficiency_tmax_factor * t_min_s / laps_tmin
    return ((t_min_s / laps_tmin) / time_per_lap) * ((co2_min_kg / laps_co2min) / co2_per_lap)


def efficiency_score(ef_your: float, ef_min: float, ef_max: float, rules: RuleSet = FSAE_2024) -> float:
    """Efficiency points (D.13.5.6), clipped to [0, 100]."""
    if ef_your <= ef_min:
        return 0.0
    if ef_max <= ef_min:
        return 0.0
    score = rules.efficiency_points * (ef_min / ef_your - 1.0) / (ef_min / ef_max - 1.0)
    return min(max(score, 0.0), rules.efficiency_points)


@dataclass(frozen=True)
class BudgetChoice:
    """The points-optimal point of a time–energy front for a whole endurance."""

    lap_energy_kj: float
    lap_time_s: float
    endurance_time_s: float
    co2_kg: float
    endurance_points: float
    efficiency_points: float
    total_points: float


def points_optimal_budget(
    front: Sequence[tuple[float, float]],
    co2_of_lap_energy_kg: Callable[[float], float],
    laps: int,
    lap_length_km: float,
    *,
    t_min_s: float | None = None,
    co2_min_kg: float | None = None,
    ef_max: float | None = None,
    samples: int = 400,
    rules: RuleSet = FSAE_2024,
) -> BudgetChoice:
    """The lap energy on a Pareto front that maximises endurance + efficiency points.

    Args:
        front: (traction energy per lap [kJ], lap time [s]) points of the energy-optimal front.
        co2_of_lap_energy_kg: CO₂ of one lap's traction energy [kg] (source conversion + D.13.5.1).
        laps: laps of the endurance; every lap is taken at the same point of the front.
        lap_length_km: lap length [km] (for EF_min's 60.06 kg/100 km).
        t_min_s: the field's fastest endurance time; default this car flat out (front's fastest).
        co2_min_kg: the field's lowest CO₂; default this car at the front's least energy.
        ef_max: the field's best efficiency factor; default the best on this car's own front.
        samples: points of the front (linearly interpolated in energy) the search evaluates, besides
            the front's own points.
    """
    pts = sorted((float(e), float(t)) for e, t in front)
    if len(pts) < 2:
        raise ValueError("points_optimal_budget needs a front of at least two points")
    e_lo, e_hi = pts[0][0], pts[-1][0]
    grid = {e_lo + (e_hi - e_lo) * i / (samples - 1) for i in range(samples)}
    energies = sorted(grid | {e for e, _ in pts})
    times = [_interp(e, pts) for e in energies]
    t_total = [laps * t for t in times]
    co2 = [laps * co2_of_lap_energy_kg(e) for e in energies]
    t_min = t_min_s if t_min_s is not None else min(t_total)
    c_min = co2_min_kg if co2_min_kg is not None else min(co2)
    efs = [efficiency_factor(t, c, laps, t_min_s=t_min, laps_tmin=laps, co2_min_kg=c_min, laps_co2min=laps)
           for t, c in zip(t_total, co2)]
    ef_best = ef_max if ef_max is not None else max(efs)
    ef_floor = efficiency_factor_min(t_min_s=t_min, laps_tmin=laps, co2_min_kg=c_min, laps_co2min=laps,
                                     lap_length_km=lap_length_km, rules=rules)
    def choice_at(e: float) -> BudgetChoice:
        t = _interp(e, pts)
        tt, c = laps * t, laps * co2_of_lap_energy_kg(e)
        ef = efficiency_factor(tt, c, laps, t_min_s=t_min, laps_tmin=laps, co2_min_kg=c_min, laps_co2min=laps)
        endu = endurance_score(tt, t_min, rules=rules)
        eff = efficiency_score(ef, ef_floor, ef_best, rules=rules)
        return BudgetChoice(e, t, tt, c, endu, eff, endu + eff)

    best = None
    best_k = 0
    for k, (e, t, tt, c, ef) in enumerate(zip(energies, times, t_total, co2, efs)):
        endu = endurance_score(tt, t_min, rules=rules)
        eff = efficiency_score(ef, ef_floor, ef_best, rules=rules)
        choice = BudgetChoice(e, t, tt, c, endu, eff, endu + eff)
        if best is None or choice.total_points > best.total_points:
            best, best_k = choice, k
    # the best sample's neighbourhood to the float's resolution (golden sections on each side), so that
    # the result is the maximum of the interpolated front, not of its samples: it bounds every point
    for lo, hi in ((energies[max(best_k - 1, 0)], best.lap_energy_kj),
                   (best.lap_energy_kj, energies[min(best_k + 1, len(energies) - 1)])):
        if hi > lo:
            refined = _golden_max(choice_at, lo, hi)
            if refined.total_points > best.total_points:
                best = refined
    return best


def _golden_max(choice_at: Callable[[float], BudgetChoice], lo: float, hi: float,
                iterations: int = 80) -> BudgetChoice:
    """Golden-section search for the largest ``total_points`` on [lo, hi] (the best point seen)."""
    g = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo, hi
    x1, x2 = b - g * (b - a), a + g * (b - a)
    c1, c2 = choice_at(x1), choice_at(x2)
    best = max((choice_at(lo), choice_at(hi), c1, c2), key=lambda c: c.total_points)
    for _ in range(iterations):
        if c1.total_points >= c2.total_points:
            b, x2, c2 = x2, x1, c1
            x1 = b - g * (b - a)
            c1 = choice_at(x1)
        else:
            a, x1, c1 = x1, x2, c2
            x2 = a + g * (b - a)
            c2 = choice_at(x2)
        for c in (c1, c2):
            if c.total_points > best.total_points:
                best = c
    return best


def front_time_s(energy: float, front: Sequence[tuple[float, float]]) -> float:
    """The time of a (energy, time) front at ``energy``: linear between its points, its leanest
    point's time below them, its fastest point's above (what ``points_optimal_budget`` reads)."""
    return _interp(float(energy), sorted((float(e), float(t)) for e, t in front))


def _interp(x: float, pts: list[tuple[float, float]]) -> float:
    for (x0, y0), (x1, y1) in pairwise(pts):
        if x0 <= x <= x1:
            return y0 if x1 == x0 else y0 + (y1 - y0) * (x - x0) / (x1 - x0)
    return pts[0][1] if x < pts[0][0] else pts[-1][1]

