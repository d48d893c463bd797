"""Energy model (docs/model.md §8) and the energy-optimal lap: analytic cases, invariants, bad input."""

from __future__ import annotations

import math
from itertools import pairwise

import numpy as np
import pytest
from conftest import PAPER, assert_one_line
from hypothesis import given, settings
from hypothesis import strategies as st

from fs_lap_env.errors import InputError
from fs_lap_env.models.energy import (
    pedal_trace_energy_j,
    source_energy,
    traction_energy_kj,
    traction_force,
)
from fs_lap_env.models.energy_source import CombustionSource, ElectricSource
from fs_lap_env.models.vehicle import load_vehicle, pedal_accel
from fs_lap_env.solvers.energy import pareto_front, qss_energy_kj, solve_energy_optimal
from fs_lap_env.solvers.qss_grid import solve_qss

CARS = ["ojaswat2020", "ojaswat2020_consistent", "fs_electric"]


def _resistance(v, car):
    """Drag + rolling by hand [N]."""
    q = 0.5 * car.air_density_kg_m3
    weight_n = car.mass_kg * car.gravity_m_s2
    return q * car.cd_a_m2 * v * v + car.rolling_coeff * (weight_n + q * car.cl_a_m2 * v * v)


@pytest.mark.parametrize("name", CARS)
@settings(max_examples=30, deadline=None)
@given(u=st.floats(-1.0, 1.0), v=st.floats(0.5, 30.0), radius=st.floats(10.0, 200.0))
def test_traction_force_is_m_a_plus_resistance_for_positive_pedal(name, u, v, radius):
    car = load_vehicle(name)
    p = car.packed
    f = traction_force(u, v, 1.0 / radius, p)
    if u <= 0:
        assert f == 0.0
        return
    a = pedal_accel(u, v, 1.0 / radius, p)
    assert f == pytest.approx(car.mass_kg * a + _resistance(v, car), rel=1e-9, abs=1e-9)
    assert f >= -1e-9


def test_pedal_trace_energy_of_a_held_speed_is_resistance_times_distance():
    car = load_vehicle("fs_electric")
    v, n, ds = 15.0, 100, 0.5
    p = car.packed
    # the pedal that holds v on a straight: a(u) = 0
    a_full = car.accel_max(v)
    a0 = -_resistance(v, car) / car.mass_kg
    u = -a0 / (a_full - a0)
    assert pedal_accel(u, v, 0.0, p) == pytest.approx(0.0, abs=1e-12)
    e = pedal_trace_energy_j(np.full(n, u), np.full(n, v), np.zeros(n), np.full(n, ds), p)
    assert e == pytest.approx(_resistance(v, car) * n * ds, rel=1e-12)
    s = np.arange(n + 1) * ds
    assert traction_energy_kj(s, np.full(n + 1, v), car) == pytest.approx(e / 1000, rel=1e-12)


def test_profile_energy_is_kinetic_energy_plus_resistance_work_and_braking_is_free():
    car = load_vehicle("ojaswat2020")
    s = np.linspace(0.0, 10.0, 11)
    v_up = np.sqrt(np.linspace(0.0, 100.0, 11))  # constant acceleration 5 m/s²
    w = v_up**2
    by_hand = 0.5 * car.mass_kg * 100.0 + sum(
        _resistance(math.sqrt(0.5 * (w[i] + w[i + 1])), car) for i in range(10))
    assert traction_energy_kj(s, v_up, car) * 1000 == pytest.approx(by_hand, rel=1e-12)
    assert traction_energy_kj(s, v_up[::-1], car) == 0.0  # 5 m/s² braking: more than drag


def test_source_conversions_by_hand():
    petrol = CombustionSource()
    assert petrol.fuel_litres(1e6) == pytest.approx(1e6 / 0.25 / (43.0e6 * 0.745))
    e85 = CombustionSource(fuel="e85", tank_to_wheel_efficiency=0.3)
    assert e85.fuel_litres(1e6) == pytest.approx(1e6 / 0.3 / (29.2e6 * 0.781))
    ev = ElectricSource(drive_efficiency=0.9, regen_efficiency=0.8)
    assert ev.battery_kwh(3.6e6, 0.9e6) == pytest.approx((3.6e6 / 0.9 - 0.8 * 0.9e6) / 3.6e6)


def test_electric_preset_follows_the_80_kw_rule_and_has_sources():
    car = load_vehicle("fs_electric")
    src = car.energy_source
    assert src.kind == "electric" and src.accumulator_power_limit_w == 80000.0
    # shaft power cap × chain = wheel power; at the accumulator: / (inverter·motor) ≤ 80 kW
    wheel_power = max(car.accel_max(v) * car.mass_kg * v + _resistance(v, car) * v
                      for v in np.linspace(1, 34, 300))
    assert wheel_power / src.drive_efficiency <= 80000.0 * (1 + 1e-9)
    for field in ["mass_kg", "mu", "cl_a_m2", "cd_a_m2", "engine_torque_nm", "final_drive_ratio",
                  "power_cap_w", "energy.regen_power_limit_w", "energy.drive_efficiency"]:
        assert car.sources.get(field), field
    qss = solve_qss("fb2020_endurance", car)
    out = source_energy(qss.s_m, qss.v_m_s, car)
    assert 0 < out["regen_wheel_kj"] < out["traction_energy_kj"]
    assert out["battery_kwh"] < out["traction_energy_kj"] / 3600 / src.drive_efficiency


@pytest.mark.parametrize("name", CARS)
@pytest.mark.parametrize("track", ["fb2020_endurance", "acceleration", "skidpad"])
def test_budget_at_or_above_the_flat_out_energy_is_the_qss_lap(name, track):
    qss = solve_qss(track, name)
    e = qss_energy_kj(qss)
    for budget in (e, 1.5 * e):
        r = solve_energy_optimal(track, name, budget)
        assert r.lap_time_s == qss.lap_time_s
        np.testing.assert_array_equal(r.v_m_s, qss.v_m_s)
        assert not r.energy_binding


@pytest.mark.parametrize("name", CARS)
def test_energy_meets_the_budget_and_time_falls_with_budget(name):
    qss = solve_qss("fb2020_endurance", name)
    e100 = qss_energy_kj(qss)
    times = []
    for frac in (0.5, 0.6, 0.7, 0.8, 0.9, 0.99):
        r = solve_energy_optimal("fb2020_endurance", name, frac * e100)
        assert r.traction_energy_kj <= frac * e100 * (1 + 1e-12)
        assert r.traction_energy_kj == pytest.approx(frac * e100, rel=1e-6)
        assert np.all(r.v_m_s <= qss.v_m_s + 1e-9)  # never faster than flat out anywhere
        times.append(r.lap_time_s)
    assert all(a > b for a, b in pairwise(times))
    assert times[-1] > qss.lap_time_s


@pytest.mark.parametrize("name", CARS)
@pytest.mark.parametrize("frac", [0.4, 0.75])
def test_every_lift_point_satisfies_the_pontryagin_lift_condition(name, frac):
    car = load_vehicle(name)
    qss = solve_qss("fb2020_endurance", car)
    r = solve_energy_optimal("fb2020_endurance", car, frac * qss_energy_kj(qss))
    lam = r.multiplier_s_per_kj / 1000.0
    interior = [lp for lp in r.lift_points if lp.coast_m > 0.5 and not lp.constrained]
    assert interior
    for lp in interior:
        lhs = 1.0 / lp.v_brake_m_s
        rhs = 1.0 / lp.v_lift_m_s + lam * _resistance(lp.v_lift_m_s, car)
        assert lhs == pytest.approx(rhs, rel=1e-6)
        assert lp.v_lift_m_s <= r.cruise_speed_m_s + 1e-9
        if lp.qss_braking_point_m is not None:
            assert lp.lift_before_braking_m > 0


def test_paper_car_on_the_acceleration_run_lifts_at_budget_over_its_constant_first_gear_force():
    # In first gear the paper's traction is a constant F = 2.78 · 54.9 / 0.2286 N (no grip cap), so
    # full throttle costs F per metre and coasting is free: the lift point is s_L = budget / F.
    f1 = PAPER["ratios"][0] * PAPER["torque"] / PAPER["r_wheel"]
    qss = solve_qss("acceleration", "ojaswat2020")
    assert qss.v_m_s.max() < PAPER["bands"][0]
    for frac in (0.6, 0.8, 0.95):
        budget = frac * qss_energy_kj(qss)
        r = solve_energy_optimal("acceleration", "ojaswat2020", budget)
        (lp,) = r.lift_points
        assert lp.corner == "finish"
        assert lp.lift_m == pytest.approx(budget * 1000 / f1, abs=1e-6)
        assert lp.lift_m == pytest.approx(frac * 75.0, rel=1e-9)


@pytest.mark.parametrize("name", CARS)
def test_skidpad_under_budget_is_cruising_at_the_speed_the_budget_pays_for(name):
    # One flying circle at constant speed v costs R(v) · L: the optimum cruises at that v.
    car = load_vehicle(name)
    qss = solve_qss("skidpad", car)
    L = qss.track.length_m
    for frac in (0.7, 0.9):
        budget_j = frac * qss_energy_kj(qss) * 1000
        q = 0.5 * car.air_density_kg_m3
        k = q * car.cd_a_m2 + car.rolling_coeff * q * car.cl_a_m2
        c0 = car.rolling_coeff * car.mass_kg * car.gravity_m_s2
        v = math.sqrt((budget_j / L - c0) / k)
        r = solve_energy_optimal("skidpad", car, budget_j / 1000)
        assert r.lap_time_s == pytest.approx(L / v, rel=1e-9)
        assert r.cruise_speed_m_s == pytest.approx(v, rel=1e-9)


def test_pareto_front_is_monotone_and_ends_at_the_qss_lap():
    qss = solve_qss("fb2020_endurance", "fs_electric")
    front = pareto_front("fb2020_endurance", "fs_electric", 8)
    assert len(front) == 8
    e = [p.traction_energy_kj for p in front]
    t = [p.lap_time_s for p in front]
    assert all(a < b for a, b in pairwise(e))
    assert all(a > b for a, b in pairwise(t))
    assert t[-1] == qss.lap_time_s
    assert e[-1] == pytest.approx(qss_energy_kj(qss))


@pytest.mark.parametrize("budget", [0.0, -5.0, float("nan"), float("inf"), "abc"])
def test_bad_budget_is_one_line_input_error(budget):
    with pytest.raises(InputError) as exc:
        solve_energy_optimal("fb2020_endurance", "fs_electric", budget)
    assert_one_line(str(exc.value))
    assert "budget" in str(exc.value)


def test_budget_too_small_to_finish_a_standing_run_is_refused():
    with pytest.raises(InputError) as exc:
        solve_energy_optimal("acceleration", "ojaswat2020", 1e-6)
    assert_one_line(str(exc.value))


def test_vehicle_file_with_a_bad_energy_section_is_one_line_error(tmp_path):
    text = (load_vehicle("fs_electric").model_dump_json())
    import json

    data = json.loads(text)
    data["energy"]["drive_efficiency"] = 1.5
    path = tmp_path / "bad.yaml"
    import yaml

    path.write_text(yaml.safe_dump(data, allow_unicode=True))
    with pytest.raises(InputError) as exc:
        load_vehicle(str(path))
    assert_one_line(str(exc.value))
    assert "energy" in str(exc.value)


def test_stint_spends_at_one_price_and_meets_the_budget():
    from fs_lap_env.solvers.energy import solve_energy_optimal_stint

    first = solve_qss("fb2020_endurance", "fs_electric", start="standing")
    fly = solve_qss("fb2020_endurance", "fs_electric", start="flying")
    e_flat = qss_energy_kj(first) + 4 * qss_energy_kj(fly)
    st = solve_energy_optimal_stint("fb2020_endurance", "fs_electric", 0.8 * e_flat, 5)
    assert st.traction_energy_kj == pytest.approx(0.8 * e_flat, rel=1e-6)
    assert st.traction_energy_kj <= 0.8 * e_flat * (1 + 1e-12)
    assert st.first.start == "standing" and st.flying.start == "flying"
    assert st.first.multiplier_s_per_kj == st.flying.multiplier_s_per_kj == st.multiplier_s_per_kj
    # same total energy split any other way is slower: move 2 % of a flying lap's energy to lap 1
    shift = 0.02 * st.flying.traction_energy_kj
    a = solve_energy_optimal("fb2020_endurance", "fs_electric", st.first.traction_energy_kj + 4 * shift,
                             start="standing")
    b = solve_energy_optimal("fb2020_endurance", "fs_electric", st.flying.traction_energy_kj - shift)
    assert a.lap_time_s + 4 * b.lap_time_s > st.time_s
    flat = solve_energy_optimal_stint("fb2020_endurance", "fs_electric", 2 * e_flat, 5)
    assert flat.time_s == pytest.approx(first.lap_time_s + 4 * fly.lap_time_s)
