"""The exact (closed-form) QSS solver: analytic cases, agreement with the grid solver, refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate, optimize

import fs_lap_env as fl
from fs_lap_env.errors import InputError
from fs_lap_env.models.track import track_from_segments
from fs_lap_env.solvers import qss_grid as qss
from fs_lap_env.solvers.qss_closed_form import (
    exact_batch_lap_times,
    exact_lap_time,
    exact_solution,
    supports_exact,
)

PAPER_PRESETS = ("ojaswat2020", "ojaswat2020_as_coded")


@pytest.fixture(scope="module")
def fb2020():
    return fl.load_track("fb2020_endurance")


def variant(base: fl.VehicleParams, **changes) -> fl.VehicleParams:
    """A validated copy with fields replaced (model_copy would keep the cached packed vector)."""
    return fl.VehicleParams(**{**base.model_dump(), **changes})


def v_lim_by_hand(veh: fl.VehicleParams, radius: float) -> float:
    """docs/model.md §2: v_lim = sqrt(μ m g / (m_c / r − μ ½ρClA))."""
    q = 0.5 * veh.air_density_kg_m3 * veh.cl_a_m2
    return math.sqrt(veh.mu * veh.mass_kg * veh.gravity_m_s2 / (veh.corner_mass / radius - veh.mu * q))


def accel_by_hand(veh: fl.VehicleParams, v: float) -> float:
    """docs/model.md §2: a = max(0, (gear(v) T / r − ½ρCdA v² − c_rr (m g + ½ρClA v²)) / m)."""
    bands = veh.band_upper_speeds_m_s
    gear = next(i for i, b in enumerate(bands) if v <= b or i == len(bands) - 1)
    f_trac = veh.overall_ratios[gear] * veh.engine_torque_nm * veh.drivetrain_efficiency / veh.wheel_radius_m
    rho = veh.air_density_kg_m3
    drag = 0.5 * rho * veh.cd_a_m2 * v * v
    roll = veh.rolling_coeff * (veh.mass_kg * veh.gravity_m_s2 + 0.5 * rho * veh.cl_a_m2 * v * v)
    a = (f_trac - drag - roll) / veh.mass_kg
    return max(0.0, a) if veh.accel_floor_zero else a


# ---------------------------------------------------------------------------
# Against the grid solver
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("preset", PAPER_PRESETS)
@pytest.mark.parametrize("start", ["flying", "standing"])
def test_matches_grid_at_fine_resolution(fb2020, preset, start):
    exact = exact_lap_time(fb2020, preset, start)
    grid = qss.lap_time(fb2020, preset, start, resolution_m=0.01)
    assert abs(grid - exact) < 2e-4


@pytest.mark.parametrize("preset", PAPER_PRESETS)
def test_profile_matches_grid(fb2020, preset):
    sol = exact_solution(fb2020, preset)
    grid = qss.solve_qss(fb2020, preset, resolution_m=0.01)
    # Node (piece-boundary) speeds, and the whole profile.
    assert np.max(np.abs(np.interp(sol.s_m, grid.s_m, grid.v_m_s) - sol.v_m_s)) < 1e-6
    assert np.max(np.abs(sol.speed_at(grid.s_m) - grid.v_m_s)) < 5e-4
    assert sol.t_s[-1] == pytest.approx(sol.lap_time_s, rel=1e-14)


@pytest.mark.parametrize("preset", PAPER_PRESETS)
def test_grid_error_shrinks_towards_exact(fb2020, preset, capsys):
    exact = exact_lap_time(fb2020, preset)
    table = [(ds, qss.lap_time(fb2020, preset, resolution_m=ds) - exact)
             for ds in (0.5, 0.2, 0.1, 0.05, 0.02, 0.01, 0.005)]
    with capsys.disabled():
        print(f"\n{preset}: exact flying lap {exact:.6f} s; grid − exact:")
        print(f"{'ds [m]':>8} {'error [s]':>12} {'|err| / |err(0.5 m)|':>22} {'|err(prev)| / |err|':>20}")
        for i, (ds, err) in enumerate(table):
            prev = f"{abs(table[i - 1][1]) / abs(err):20.2f}" if i else " " * 20
            print(f"{ds:8.3f} {err:12.3e} {abs(err) / abs(table[0][1]):22.2e} {prev}")
    errs = np.abs([e for _, e in table])
    # Every resolution is within a first-order bound (the kinks at gear shifts, caps and braking
    # points are met inside intervals), and the error falls by two orders of magnitude or more.
    for (ds, _), e in zip(table, errs):
        assert e <= 7e-3 * ds
    # (each interval is timed over its profile min(cap, F, B), so even 0.5 m is within ~1e-3 s)
    assert errs[0] < 1.5e-3
    assert errs[-1] < 1e-5
    assert errs[-2:].max() < 2e-5


def test_generated_track_matches_grid():
    track = fl.load_track("generated_7km")
    assert len(track.piece_kappa) == 1400
    for preset in PAPER_PRESETS:
        exact = exact_lap_time(track, preset)
        assert abs(qss.lap_time(track, preset, resolution_m=0.05) - exact) < 1e-3
        assert abs(qss.lap_time(track, preset, resolution_m=5.0) - exact) < 1.0


segment = st.one_of(
    st.builds(lambda length: {"type": "straight", "length_m": length}, st.floats(1.0, 300.0)),
    st.builds(lambda r, length: {"type": "arc", "radius_m": r, "length_m": length},
              st.floats(3.0, 800.0), st.floats(1.0, 200.0)),
)


@settings(max_examples=30, deadline=None)
@given(st.lists(segment, min_size=1, max_size=10), st.sampled_from(PAPER_PRESETS),
       st.sampled_from(["flying", "standing"]), st.integers(0, 9))
def test_random_tracks_match_grid(rows, preset, start, shift):
    veh = fl.load_vehicle(preset)
    track = track_from_segments("random", rows)
    sol = exact_solution(track, veh, start)
    grid = qss.lap_time(track, veh, start, resolution_m=0.02)
    # The grid's error comes from kinks met inside intervals: a few per segment.
    assert abs(grid - sol.lap_time_s) < 2e-5 * (1 + len(rows))
    assert sol.lap_time_s >= track.length_m / veh.top_speed() * (1 - 1e-12)
    assert np.all(np.diff(sol.t_s) > 0)
    if start == "flying":
        assert sol.v_m_s[0] == sol.v_m_s[-1]
        k = shift % len(rows)
        rotated = track_from_segments("rotated", rows[k:] + rows[:k])
        assert exact_lap_time(rotated, veh) == pytest.approx(sol.lap_time_s, rel=1e-11)


# ---------------------------------------------------------------------------
# Analytic cases
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("preset", PAPER_PRESETS)
@pytest.mark.parametrize("radius", [3.5, 10.0, 50.0])
def test_circle_at_cap_is_length_over_v_lim(preset, radius):
    veh = fl.load_vehicle(preset)
    length = 2.0 * math.pi * radius
    track = track_from_segments("circle", [{"type": "arc", "radius_m": radius, "length_m": length}])
    assert exact_lap_time(track, veh) == pytest.approx(length / v_lim_by_hand(veh, radius), rel=1e-14)


def test_arc_inside_a_lap_is_driven_at_its_cap():
    veh = fl.load_vehicle("ojaswat2020")
    track = track_from_segments("t", [
        {"type": "straight", "length_m": 120.0},
        {"type": "arc", "radius_m": 12.0, "length_m": 80.0},
        {"type": "straight", "length_m": 60.0},
        {"type": "arc", "radius_m": 8.0, "length_m": 25.13},
    ])
    sol = exact_solution(track, veh)
    v1 = v_lim_by_hand(veh, 12.0)
    assert sol.piece_time_s[1] == pytest.approx(80.0 / v1, rel=1e-13)
    assert sol.piece_time_s[3] == pytest.approx(25.13 / v_lim_by_hand(veh, 8.0), rel=1e-13)
    assert sol.v_m_s[1] == pytest.approx(v1, rel=1e-14) and sol.v_m_s[2] == pytest.approx(v1, rel=1e-14)


def test_no_binding_cap_is_drag_limited_top_speed():
    # Radius above the critical radius m / (μ ½ρClA) ≈ 444 m: flat out all the way round.
    veh = fl.load_vehicle("ojaswat2020")
    assert veh.critical_radius_m < 600.0
    length = 2.0 * math.pi * 600.0
    track = track_from_segments("big", [{"type": "arc", "radius_m": 600.0, "length_m": length}])
    # Second gear's asymptote sqrt(α/β) (first gear's lies above its band).
    m, rho = veh.mass_kg, veh.air_density_kg_m3
    beta = 0.5 * rho * (veh.cd_a_m2 + veh.rolling_coeff * veh.cl_a_m2) / m
    alpha2 = (veh.engine_torque_nm * veh.gear_ratios[1] / veh.wheel_radius_m
              - veh.rolling_coeff * m * veh.gravity_m_s2) / m
    v_top = math.sqrt(alpha2 / beta)
    assert veh.gear_speed_limits_m_s[0] < v_top < veh.gear_speed_limits_m_s[1]
    assert exact_lap_time(track, veh) == pytest.approx(length / v_top, rel=1e-14)
    assert veh.top_speed() == pytest.approx(v_top, rel=1e-9)


def _standing_run_by_quadrature(veh, distance):
    """(time, end speed) of full throttle from rest over distance: ∫ v/a dv = distance, t = ∫ dv/a."""
    bands = [b for b in veh.band_upper_speeds_m_s if math.isfinite(b)]

    def dist(v_end):
        pts = [b for b in bands if b < v_end]
        return integrate.quad(lambda v: v / accel_by_hand(veh, v), 0.0, v_end, points=pts or None,
                              epsabs=0.0, epsrel=1e-12, limit=400)[0]

    v_top = veh.top_speed()
    v_end = optimize.brentq(lambda v: dist(v) - distance, 1e-6, v_top * (1 - 1e-6), xtol=1e-14, rtol=1e-14)
    pts = [b for b in bands if b < v_end]
    t = integrate.quad(lambda v: 1.0 / accel_by_hand(veh, v), 0.0, v_end, points=pts or None,
                       epsabs=0.0, epsrel=1e-12, limit=400)[0]
    return t, v_end


@pytest.mark.parametrize("preset", PAPER_PRESETS)
@pytest.mark.parametrize("distance", [75.0, 400.0])
def test_standing_straight_against_quadrature(preset, distance):
    veh = fl.load_vehicle(preset)
    track = track_from_segments("straight", [{"type": "straight", "length_m": distance}],
                                closed=False, default_start="standing")
    t_quad, v_quad = _standing_run_by_quadrature(veh, distance)
    sol = exact_solution(track, veh)
    assert sol.lap_time_s == pytest.approx(t_quad, rel=1e-9)
    assert sol.v_m_s[-1] == pytest.approx(v_quad, rel=1e-9)
    if distance == 75.0:  # the shipped acceleration event
        assert exact_lap_time("acceleration", veh) == pytest.approx(t_quad, rel=1e-9)
    else:
        assert v_quad > veh.gear_speed_limits_m_s[0]  # the run shifts into second gear


def test_braking_distance_and_point():
    veh = fl.load_vehicle("ojaswat2020")
    track = track_from_segments("brake", [
        {"type": "straight", "length_m": 200.0},
        {"type": "arc", "radius_m": 10.0, "length_m": 30.0},
    ], closed=False, default_start="standing")
    sol = exact_solution(track, veh)
    v2 = v_lim_by_hand(veh, 10.0)
    a = veh.brake_decel_m_s2
    s_b = sol.piece_brake_start_m[0]
    assert 0.0 < s_b < 200.0 and np.isnan(sol.piece_brake_start_m[1])
    v1 = sol.speed_at(s_b)
    # Braking distance (v1² − v2²) / (2a) ends at the corner entry, at the corner's cap.
    assert (v1**2 - v2**2) / (2 * a) == pytest.approx(200.0 - s_b, rel=1e-9)
    assert sol.v_m_s[1] == pytest.approx(v2, rel=1e-14)
    # The braking point is where the standing full-throttle run reaches v1.
    t_acc, v_acc = _standing_run_by_quadrature(veh, s_b)
    assert v_acc == pytest.approx(v1, rel=1e-9)
    assert sol.piece_time_s[0] == pytest.approx(t_acc + (v1 - v2) / a, rel=1e-9)


# ---------------------------------------------------------------------------
# Properties of the solution
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("preset", PAPER_PRESETS)
def test_flying_lap_is_periodic_and_never_above_a_cap(fb2020, preset):
    sol = exact_solution(fb2020, preset)
    assert sol.v_m_s[0] == sol.v_m_s[-1]
    s = np.linspace(0.0, fb2020.length_m, 200_001)
    v = sol.speed_at(s)
    caps = sol.piece_cap_m_s[np.array([fb2020.piece_index(x) for x in s[::100]])]
    assert np.all(v[::100] <= caps * (1 + 1e-14))
    node_caps = np.minimum(sol.piece_cap_m_s, np.roll(sol.piece_cap_m_s, 1))
    assert np.all(sol.v_m_s[:-1] <= node_caps * (1 + 1e-14))
    assert np.all(sol.piece_v_max_m_s <= sol.piece_cap_m_s * (1 + 1e-14))
    # The lowest-cap corner (C13) is taken at its cap.
    k = int(np.argmin(sol.piece_cap_m_s))
    assert sol.piece_v_max_m_s[k] == pytest.approx(sol.piece_cap_m_s[k], rel=1e-14)


def test_batch_matches_single(fb2020):
    base = fl.load_vehicle("ojaswat2020")
    cars = [base, base.scaled(mass_kg=1.07), base.scaled(cl_a_m2=0.93, cd_a_m2=1.05),
            base.scaled(engine_torque_nm=1.09)]
    laps = exact_batch_lap_times(fb2020, np.stack([c.packed for c in cars]))
    for car, lap in zip(cars, laps):
        assert lap == pytest.approx(exact_lap_time(fb2020, car), rel=1e-14)
    assert laps[3] < laps[0] < laps[1]


# ---------------------------------------------------------------------------
# Refusals
# ---------------------------------------------------------------------------


def test_supports_exact():
    assert supports_exact("ojaswat2020") and supports_exact("ojaswat2020_as_coded")
    assert not supports_exact("ojaswat2020_consistent")
    base = fl.load_vehicle("ojaswat2020")
    assert not supports_exact(variant(base, power_cap_w=60e3))
    assert not supports_exact(variant(base, brake_decel_m_s2=None))
    assert supports_exact(base.packed)


def test_non_band_affine_vehicle_is_refused(fb2020):
    with pytest.raises(InputError, match="exact solver needs .*use solve_qss") as info:
        exact_lap_time(fb2020, "ojaswat2020_consistent")
    msg = str(info.value)
    assert "\n" not in msg and "power cap" in msg and "friction ellipse" in msg
    with pytest.raises(InputError, match="use solve_qss"):
        exact_solution(fb2020, "ojaswat2020_consistent")
    with pytest.raises(InputError, match="row 1"):
        exact_batch_lap_times(fb2020, np.stack([fl.load_vehicle(n).packed
                                                for n in ("ojaswat2020", "ojaswat2020_consistent")]))


def test_car_that_cannot_move_is_refused():
    base = fl.load_vehicle("ojaswat2020")
    weak = variant(base, engine_torque_nm=1.0)
    assert math.isinf(exact_lap_time("acceleration", weak))
    with pytest.raises(InputError, match="cannot move"):
        exact_solution("acceleration", weak)


def exact_braking_points(sol) -> np.ndarray:
    """Braking points [m] of an exact solution: where full braking starts, a zone that carries
    on from the piece before (braking to its end) not counted again."""
    at = sol.piece_brake_start_m
    brakes = ~np.isnan(at)
    from_start = brakes & (at == sol.s_m[:-1])
    before = np.roll(brakes, 1)
    if not sol.track.closed or sol.start == "standing":
        before[0] = False
    starts = brakes & ~(from_start & before)
    return np.sort(at[starts])


@settings(max_examples=40, deadline=None)
@given(st.lists(segment, min_size=2, max_size=10), st.sampled_from(["flying", "standing"]))
def test_grid_braking_points_match_the_closed_form(rows, start):
    """Every braking zone of the exact solution is found by the grid solver, zones shorter than one
    grid interval included, and each braking point (interpolated inside its interval) is within
    1 mm of the exact one (paper preset)."""
    track = track_from_segments("random", rows)
    sol = exact_solution(track, "ojaswat2020", start)
    grid = qss.solve_qss(track, "ojaswat2020", start, resolution_m=0.05)
    exact_points = exact_braking_points(sol)
    grid_points = np.array([z.s_start_m for z in grid.braking_zones])
    assert len(grid_points) == len(exact_points), (grid_points, exact_points)
    np.testing.assert_allclose(grid_points, exact_points, atol=1e-3, rtol=0)
    for z in grid.braking_zones:
        assert z.v_start_m_s == pytest.approx(float(sol.speed_at(z.s_start_m)), abs=2e-3)


def test_both_solvers_share_one_pass_core():
    """Issue 7 §4: the closed form imports nothing from the grid solver; both take the inputs, node
    caps, periodic start (top-speed rule) and tolerance from solvers/passes.py."""
    import ast
    import inspect

    from fs_lap_env.solvers import passes, qss_closed_form, qss_grid

    for mod in (qss_closed_form, qss_grid):
        tree = ast.parse(inspect.getsource(mod))
        imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
        assert "fs_lap_env.solvers.passes" in imported
        assert "fs_lap_env.solvers.qss_grid" not in imported or mod is qss_grid
    src = inspect.getsource(qss_closed_form)
    for name in ("node_caps2", "lowest_node", "periodic_start_w2", "periodic_converged", "resolve_inputs"):
        assert name in src and name in inspect.getsource(qss_grid), name
    assert passes.PERIODIC_REL_TOL == 1e-12


@pytest.mark.parametrize("preset", PAPER_PRESETS)
def test_top_speed_rule_is_the_same_in_both_solvers(preset):
    """A flying lap with no binding cap (only gentle arcs, above R_crit): both solvers start the
    periodic pass at the same top speed and agree on the lap."""
    veh = fl.load_vehicle(preset)
    track = track_from_segments("fast", [{"type": "straight", "length_m": 400.0},
                                         {"type": "arc", "radius_m": 5000.0, "length_m": 300.0}])
    exact = exact_lap_time(track, veh, "flying")
    grid = qss.lap_time(track, veh, "flying", resolution_m=0.05)
    assert grid == pytest.approx(exact, rel=1e-9)
    assert exact == pytest.approx(track.length_m / veh.top_speed(), rel=1e-9)
