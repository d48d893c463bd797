"""Vehicle model: presets, the envelope against hand formulas, and validation of bad values."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from conftest import (
    CONSISTENT_POWER_W,
    PAPER,
    assert_one_line,
    consistent_accel_straight,
    consistent_bands,
    paper_accel,
    paper_vlim,
    write,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from fs_lap_env._resources import data_dir
from fs_lap_env.errors import InputError
from fs_lap_env.models.vehicle import (
    VehicleParams,
    load_vehicle,
    pedal_accel,
    preset_names,
)

# Speeds that avoid the exact band edges; the edges themselves are tested separately.
SPEEDS = np.concatenate([np.linspace(0.0, 60.0, 241)[1:] + 0.0137, [0.0]])


def paper_fields() -> dict:
    """The ojaswat2020 preset as a plain dict (a valid base to break one field at a time)."""
    return yaml.safe_load((data_dir("presets") / "ojaswat2020.yaml").read_text())


# ---------------------------------------------------------------------------
# Presets
# ---------------------------------------------------------------------------


def test_presets_ship_and_load():
    names = preset_names()
    assert {"ojaswat2020", "ojaswat2020_as_coded", "ojaswat2020_consistent"} <= set(names)
    for name in names:
        car = load_vehicle(name)
        assert isinstance(car, VehicleParams)
        assert car.name == name
        # every preset documents where its values come from
        assert car.sources, name


def test_load_vehicle_passes_params_through(paper_car):
    assert load_vehicle(paper_car) is paper_car


def test_paper_preset_is_the_papers_car(paper_car, as_coded_car):
    p = PAPER
    assert paper_car.mass_kg == p["m"] and paper_car.mu == p["mu"]
    assert paper_car.cl_a_m2 == p["cl_a"] and paper_car.cd_a_m2 == p["cd_a"]
    assert paper_car.air_density_kg_m3 == p["rho"] and paper_car.rolling_coeff == p["c_rr"]
    assert paper_car.engine_torque_nm == p["torque"] and paper_car.wheel_radius_m == p["r_wheel"]
    assert paper_car.brake_decel_m_s2 == p["brake"]
    assert tuple(paper_car.gear_ratios) == p["ratios"]
    assert tuple(paper_car.gear_speed_limits_m_s) == p["bands"]
    assert paper_car.corner_mass == 320.0
    # the as-coded option differs only in the m/r term
    assert as_coded_car.corner_mass == 302.0
    diff = {k for k, v in paper_car.model_dump().items() if as_coded_car.model_dump()[k] != v}
    assert diff <= {"name", "description", "corner_mass_kg", "sources"}


def test_packed_vector_is_read_only(paper_car):
    packed = paper_car.packed
    assert not packed.flags.writeable
    with pytest.raises(ValueError):
        packed[0] = 1.0


def test_params_are_frozen(paper_car):
    with pytest.raises(ValidationError):
        paper_car.mass_kg = 1.0


# ---------------------------------------------------------------------------
# The envelope against the paper's formulas
# ---------------------------------------------------------------------------


def test_paper_accel_matches_hand_formula(paper_car):
    got = paper_car.accel_max(SPEEDS)
    want = np.array([paper_accel(v) for v in SPEEDS])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    # the paper's max(0, ·): never negative, zero above the drag-limited top speed
    assert np.all(got >= 0.0)
    assert paper_car.accel_max(40.0) == 0.0


def test_paper_accel_ignores_curvature(paper_car):
    # no friction ellipse in the paper model: a⁺ does not depend on κ
    np.testing.assert_array_equal(paper_car.accel_max(SPEEDS, 1 / 5.0), paper_car.accel_max(SPEEDS, 0.0))


def test_paper_gears_and_band_edges(paper_car):
    # gearsel(): a band's upper speed still belongs to that gear
    for k, top in enumerate(PAPER["bands"], start=1):
        assert paper_car.gear(top) == k
        assert paper_car.gear(top + 1e-6) == k + 1
    assert paper_car.gear(0.0) == 1
    assert paper_car.gear(80.0) == 6
    gears = paper_car.gear(SPEEDS[:-1])
    assert np.all(np.diff(gears) >= 0)


def test_paper_braking_and_coasting(paper_car):
    v = SPEEDS
    np.testing.assert_array_equal(paper_car.decel_max(v, 0.1), np.full_like(v, PAPER["brake"]))
    p = PAPER
    normal = p["m"] * p["g"] + 0.5 * p["rho"] * p["cl_a"] * v**2
    coast = (0.5 * p["rho"] * p["cd_a"] * v**2 + p["c_rr"] * normal) / p["m"]
    np.testing.assert_allclose(paper_car.coast_decel(v), coast, rtol=1e-13)


def test_paper_top_speed_is_drag_limited(paper_car):
    """docs/model.md §2: the paper's gearbox-only traction leaves the car drag-limited at about 26–28 m/s."""
    vt = paper_car.top_speed()
    # independent: 2nd gear force balance 2.05·T/r = (½ρCdA + 0.02·½ρClA) v² + 0.02 m g
    p = PAPER
    f = 2.05 * p["torque"] / p["r_wheel"]
    q = 0.5 * p["rho"] * p["cd_a"] + p["c_rr"] * 0.5 * p["rho"] * p["cl_a"]
    want = math.sqrt((f - p["c_rr"] * p["m"] * p["g"]) / q)
    assert PAPER["bands"][0] < want < PAPER["bands"][1]
    assert vt == pytest.approx(want, rel=1e-9)


@pytest.mark.parametrize("radius", [3.032821, 3.909053, 8.59614, 52.65325, 100.0, 400.0])
def test_corner_speed_limit_is_the_paper_formula(paper_car, as_coded_car, radius):
    assert paper_car.corner_speed_limit(1 / radius) == pytest.approx(paper_vlim(radius), rel=1e-13)
    assert as_coded_car.corner_speed_limit(1 / radius) == pytest.approx(paper_vlim(radius, 302.0), rel=1e-13)
    # the turn direction (sign of κ) does not matter
    assert paper_car.corner_speed_limit(-1 / radius) == paper_car.corner_speed_limit(1 / radius)


def test_corner_speed_limit_matches_papers_table(paper_car, as_coded_car):
    """Fig. 9: the 'limiting velo' column uses m = 320; the entry/exit speeds use the coded 302."""
    table_320 = {"C1": (8.59614, 9.27315), "C6": (7.523511, 8.664671), "C13": (3.032821, 5.473243),
                 "C21": (3.909053, 6.219975), "C10": (53.94116, 24.54093)}
    for name, (r, v) in table_320.items():
        assert float(paper_car.corner_speed_limit(1 / r)) == pytest.approx(v, abs=2e-5), name
    table_302 = {"C1": (8.59614, 9.55), "C13": (3.032821, 5.6351), "C21": (3.909053, 6.4043),
                 "C4": (10.06912, 10.3556)}
    for name, (r, v) in table_302.items():
        assert float(as_coded_car.corner_speed_limit(1 / r)) == pytest.approx(v, abs=2e-3), name


def test_critical_radius(paper_car):
    r_crit = 320.0 / (1.0 * 1.2 * 1.2 / 2)
    assert paper_car.critical_radius_m == pytest.approx(r_crit, rel=1e-14)
    assert paper_car.corner_speed_limit(0.0) == math.inf
    assert paper_car.corner_speed_limit(1 / (1.001 * r_crit)) == math.inf
    just_inside = float(paper_car.corner_speed_limit(1 / (0.999 * r_crit)))
    assert math.isfinite(just_inside) and just_inside > 100.0
    # the cap falls as the radius shrinks
    caps = paper_car.corner_speed_limit(1 / np.array([400.0, 100.0, 20.0, 5.0, 2.5]))
    assert np.all(np.diff(caps) < 0)


def test_pedal_maps_onto_the_envelope(consistent_car, paper_car):
    for car in (paper_car, consistent_car):
        p = car.packed
        for v in (0.0, 5.0, 17.3, 30.0):
            for kappa in (0.0, 0.05):
                a_plus = float(car.accel_max(v, kappa))
                a_minus = float(car.decel_max(v, kappa))
                coast = float(car.coast_decel(v))
                assert pedal_accel(1.0, v, kappa, p) == pytest.approx(a_plus, abs=1e-12)
                assert pedal_accel(0.0, v, kappa, p) == pytest.approx(-coast, abs=1e-12)
                assert pedal_accel(-1.0, v, kappa, p) == pytest.approx(-a_minus, abs=1e-12)
                # linear in between, and monotone in the pedal
                assert pedal_accel(0.5, v, kappa, p) == pytest.approx(0.5 * (a_plus - coast), abs=1e-12)
                assert pedal_accel(-0.5, v, kappa, p) == pytest.approx(-0.5 * (a_minus + coast), abs=1e-12)


# ---------------------------------------------------------------------------
# The physically consistent preset (docs/model.md §3)
# ---------------------------------------------------------------------------


def test_consistent_bands_follow_from_redline(consistent_car):
    np.testing.assert_allclose(consistent_car.band_upper_speeds_m_s, consistent_bands(), rtol=1e-12)
    # docs/model.md §3: overall ratio ≈ 4.30 × gearbox reproduces the paper's band tops (23.89 … 51.39 m/s)
    np.testing.assert_allclose(consistent_car.band_upper_speeds_m_s[:5], PAPER["bands"], rtol=1e-2)


def test_consistent_straight_accel_matches_hand_formula(consistent_car):
    got = consistent_car.accel_max(SPEEDS)
    want = np.array([consistent_accel_straight(v) for v in SPEEDS])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    # rev limiter: above the top gear's band only resistance acts
    v = consistent_bands()[-1] + 1.0
    coast = float(consistent_car.coast_decel(v))
    assert float(consistent_car.accel_max(v)) == pytest.approx(-coast, rel=1e-12)


def test_consistent_respects_power_and_grip(consistent_car):
    p = PAPER
    v = SPEEDS[SPEEDS > 0]
    normal = p["m"] * p["g"] + 0.5 * p["rho"] * p["cl_a"] * v**2
    drive = (consistent_car.accel_max(v) + consistent_car.coast_decel(v)) * p["m"]
    assert np.all(drive * v <= CONSISTENT_POWER_W + 1e-6)
    assert np.all(drive <= p["mu"] * normal + 1e-9)
    # grip-limited braking: μN plus drag and rolling
    np.testing.assert_allclose(
        consistent_car.decel_max(v), (p["mu"] * normal) / p["m"] + consistent_car.coast_decel(v), rtol=1e-12
    )


@pytest.mark.parametrize("radius", [5.0, 9.125, 20.0, 60.0])
def test_friction_ellipse_cap_is_the_holding_speed(consistent_car, radius):
    """With the ellipse, at v_lim the lateral force and the force to hold speed fill μN exactly."""
    p = PAPER
    kappa = 1 / radius
    v = float(consistent_car.corner_speed_limit(kappa))
    normal = p["m"] * p["g"] + 0.5 * p["rho"] * p["cl_a"] * v * v
    lateral = p["m"] * v * v * kappa
    resist = float(consistent_car.coast_decel(v)) * p["m"]
    assert math.hypot(lateral, resist) == pytest.approx(p["mu"] * normal, rel=1e-9)
    # so full throttle exactly holds speed there (the engine is not the limit in these corners)
    assert abs(float(consistent_car.accel_max(v, kappa))) < 1e-6
    assert float(consistent_car.accel_max(0.99 * v, kappa)) > 0
    assert float(consistent_car.accel_max(1.01 * v, kappa)) < 0
    # the ellipse cap is below the paper's pure-lateral formula (grip is also spent on drag)
    assert v < paper_vlim(radius)


def test_scaled_variant(paper_car):
    heavy = paper_car.scaled(mass_kg=1.1, cl_a_m2=2.0)
    assert heavy.mass_kg == pytest.approx(352.0) and heavy.cl_a_m2 == pytest.approx(2.4)
    assert heavy.packed[0] == pytest.approx(352.0)
    assert paper_car.mass_kg == 320.0  # original untouched
    assert np.all(heavy.accel_max(SPEEDS[:-1]) <= paper_car.accel_max(SPEEDS[:-1]) + 1e-15)
    with pytest.raises(ValidationError):
        paper_car.scaled(mass_kg=-1.0)


# ---------------------------------------------------------------------------
# Validation: every non-physical value is refused, naming the file and the field
# ---------------------------------------------------------------------------

BAD_VALUES = [
    ("mass_kg", 0.0),
    ("mass_kg", -320.0),
    ("mass_kg", float("nan")),
    ("mass_kg", float("inf")),
    ("mu", 0.0),
    ("mu", -1.0),
    ("mu", float("nan")),
    ("cl_a_m2", -1.2),
    ("cd_a_m2", -0.1),
    ("cd_a_m2", float("nan")),
    ("wheel_radius_m", 0.0),
    ("engine_torque_nm", -54.9),
    ("air_density_kg_m3", 0.0),
    ("gravity_m_s2", -9.81),
    ("rolling_coeff", -0.02),
    ("drivetrain_efficiency", 1.5),
    ("drivetrain_efficiency", float("nan")),
    ("brake_decel_m_s2", -24.52),
    ("min_turn_radius_m", 0.0),
    ("gear_ratios", []),
    ("gear_ratios", [2.78, -2.05]),
    ("gear_ratios", [2.78, 2.05, 2.05, 1.45, 1.30, 1.18]),  # not strictly decreasing
    ("gear_ratios", [1.18, 1.30, 1.45, 1.68, 2.05, 2.78]),  # increasing
    ("gear_speed_limits_m_s", [23.89, 20.0, 39.722, 46.11, 51.388]),  # not increasing
    ("gear_speed_limits_m_s", [23.89, 32.5]),  # wrong count
    ("gear_speed_limits_m_s", [23.89, 32.5, float("nan"), 46.11, 51.388]),
    ("mass_kg", "heavy"),
]


def _yaml_value(v):
    if isinstance(v, float) and math.isnan(v):
        return ".nan"
    if isinstance(v, float) and math.isinf(v):
        return ".inf" if v > 0 else "-.inf"
    if isinstance(v, list):
        return "[" + ", ".join(_yaml_value(x) for x in v) + "]"
    return repr(v) if isinstance(v, str) else str(v)


def _vehicle_yaml(fields: dict) -> str:
    lines = []
    for k, v in fields.items():
        if k == "sources":
            continue
        if v is None:
            lines.append(f"{k}: null")
        elif isinstance(v, bool):
            lines.append(f"{k}: {str(v).lower()}")
        else:
            lines.append(f"{k}: {_yaml_value(v)}")
    return "\n".join(lines) + "\n"


def test_yaml_round_trip_of_a_good_vehicle(tmp_path, paper_car):
    path = write(tmp_path / "car.yaml", _vehicle_yaml(paper_fields()))
    car = load_vehicle(path)
    np.testing.assert_array_equal(car.packed, paper_car.packed)
    # and by a path string
    assert load_vehicle(str(path)).mass_kg == 320.0


@pytest.mark.parametrize(("field", "value"), BAD_VALUES, ids=[f"{f}={v}" for f, v in BAD_VALUES])
def test_bad_value_is_refused(tmp_path, field, value):
    fields = paper_fields()
    fields[field] = value
    with pytest.raises(ValidationError):
        VehicleParams(**{k: v for k, v in fields.items()})
    path = write(tmp_path / "bad_car.yaml", _vehicle_yaml(fields))
    with pytest.raises(InputError) as err:
        load_vehicle(path)
    msg = str(err.value)
    assert str(path) in msg
    assert field in msg
    assert_one_line(msg)


def test_unknown_key_is_refused(tmp_path):
    fields = paper_fields()
    fields["masss_kg"] = 300.0
    with pytest.raises(ValidationError):
        VehicleParams(**fields)
    path = write(tmp_path / "typo.yaml", _vehicle_yaml(fields))
    with pytest.raises(InputError, match="masss_kg.*unknown key") as err:
        load_vehicle(path)
    assert str(path) in str(err.value)


def test_missing_shift_speeds_is_refused(tmp_path):
    fields = paper_fields()
    del fields["gear_speed_limits_m_s"]
    assert "redline_rpm" not in fields
    with pytest.raises(ValidationError):
        VehicleParams(**fields)
    path = write(tmp_path / "no_bands.yaml", _vehicle_yaml(fields))
    with pytest.raises(InputError) as err:
        load_vehicle(path)
    assert str(path) in str(err.value)
    assert "gear_speed_limits_m_s" in str(err.value) and "redline_rpm" in str(err.value)


@pytest.mark.parametrize("field", ["mass_kg", "mu", "cl_a_m2", "wheel_radius_m", "gear_ratios"])
def test_missing_required_field_is_named(tmp_path, field):
    fields = paper_fields()
    del fields[field]
    path = write(tmp_path / "missing.yaml", _vehicle_yaml(fields))
    with pytest.raises(InputError) as err:
        load_vehicle(path)
    assert str(path) in str(err.value) and field in str(err.value)


def test_rev_limit_needs_top_gear_speed():
    fields = paper_fields()
    fields["rev_limited"] = True
    with pytest.raises(ValidationError, match="rev_limited"):
        VehicleParams(**fields)


@pytest.mark.parametrize(
    ("name", "content", "expect"),
    [
        ("syntax.yaml", "mass_kg: [320\nmu: 1\n", "not valid YAML"),
        ("list.yaml", "- 1\n- 2\n", "mapping"),
        ("scalar.yaml", "320\n", "mapping"),
        ("empty.yaml", "", "mapping"),
        ("intkey.yaml", "1: 2\n", "1"),
        ("binary.yaml", bytes(range(256)), "cannot read"),
    ],
)
def test_bad_vehicle_files(tmp_path, name, content, expect):
    path = write(tmp_path / name, content)
    with pytest.raises(InputError) as err:
        load_vehicle(path)
    assert str(path) in str(err.value) and expect in str(err.value)
    assert_one_line(str(err.value))


def test_vehicle_file_that_is_a_directory(tmp_path):
    (tmp_path / "car.yaml").mkdir()
    with pytest.raises(InputError, match="cannot read"):
        load_vehicle(tmp_path / "car.yaml")


def test_unknown_preset_and_missing_file(tmp_path):
    with pytest.raises(InputError, match="unknown vehicle 'no_such_car'.*ojaswat2020"):
        load_vehicle("no_such_car")
    with pytest.raises(InputError, match="not found"):
        load_vehicle(tmp_path / "absent.yaml")


# ---------------------------------------------------------------------------
# Property: a damaged vehicle file gives a VehicleParams or an InputError, nothing else
# ---------------------------------------------------------------------------

_junk = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6),
    st.lists(st.one_of(st.floats(-5, 60), st.text(max_size=3)), max_size=7),
    st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
)
_fields = sorted(set(paper_fields()) - {"sources"}) + [
    "redline_rpm", "power_cap_w", "corner_mass_kg", "bogus",
]


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    st.dictionaries(st.sampled_from(_fields), _junk, max_size=4),
    st.sets(st.sampled_from(_fields), max_size=2),
)
def test_damaged_vehicle_file_gives_params_or_input_error(tmp_path, changes, dropped):
    data = {k: v for k, v in paper_fields().items() if k not in dropped}
    data.update(changes)
    path = tmp_path / "damaged.yaml"
    path.write_text(yaml.safe_dump(data, allow_unicode=True))
    try:
        car = load_vehicle(path)
    except InputError as err:
        assert str(path) in str(err)
        assert_one_line(str(err))
        return
    assert isinstance(car, VehicleParams)
    v = np.array([0.0, 5.0, 20.0, 40.0])
    assert np.all(np.isfinite(car.accel_max(v))) and np.all(car.decel_max(v) > 0)
    assert np.all(car.corner_speed_limit(1 / np.array([3.0, 30.0])) > 0)


# ---------------------------------------------------------------------------
# Issue 7 §1.7: physical ranges and strict types
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(("field", "value", "words"), [
    ("mass_kg", 1e-6, ["mass_kg", "greater than or equal to 50"]),
    ("mass_kg", 1e9, ["mass_kg", "less than or equal to 5000"]),
    ("mass_kg", "320", ["mass_kg", "valid number"]),
    ("mass_kg", True, ["mass_kg", "valid number"]),
    ("wheel_radius_m", 1e-9, ["wheel_radius_m", "greater than or equal to 0.05"]),
    ("engine_torque_nm", 1e12, ["engine_torque_nm", "less than or equal to 100000"]),
    ("gravity_m_s2", 1e-3, ["gravity_m_s2", "greater than or equal to 1"]),
    ("gear_ratios", [2.0, "1.5"], ["gear_ratios", "valid number"]),
    ("traction_grip_limited", 1, ["traction_grip_limited", "valid boolean"]),
])
def test_vehicle_fields_have_physical_ranges_and_strict_types(tmp_path, field, value, words):
    data = yaml.safe_load((data_dir("presets") / "ojaswat2020_consistent.yaml").read_text())
    data[field] = value
    path = tmp_path / "car.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(InputError) as err:
        load_vehicle(str(path))
    msg = str(err.value)
    assert len(msg.splitlines()) == 1 and str(path) in msg
    for w in words:
        assert w in msg, msg
