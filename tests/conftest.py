"""Shared fixtures and independent hand-written physics for the core tests.

The hand formulas here are written from docs/model.md §2/§3 (the paper's numbers), not
from the package, so the tests compare the package against an independent model.
"""

from __future__ import annotations

import math
import os as _os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings as _hsettings

from fs_lap_env.models.track import track_from_segments
from fs_lap_env.models.vehicle import load_vehicle

# --- the paper's car (docs/model.md §2), written out by hand -------------------------
PAPER = dict(
    m=320.0, g=9.81, mu=1.0, cl_a=1.2, cd_a=0.8926, rho=1.2, c_rr=0.02,
    torque=54.9, r_wheel=0.2286, brake=24.52,
    ratios=(2.78, 2.05, 1.68, 1.45, 1.30, 1.18),
    bands=(23.89, 32.5, 39.722, 46.11, 51.388),
)


def paper_gear_ratio(v: float) -> float:
    """Gearbox ratio engaged at v in the paper's gearsel() (band upper speeds inclusive)."""
    for ratio, top in zip(PAPER["ratios"], PAPER["bands"]):
        if v <= top:
            return ratio
    return PAPER["ratios"][-1]


def paper_accel(v: float) -> float:
    """a(v) = max(0, (gear·T/r − ½ρCdA v² − 0.02 (m g + ½ρClA v²)) / m)."""
    p = PAPER
    f_trac = paper_gear_ratio(v) * p["torque"] / p["r_wheel"]
    f_drag = 0.5 * p["rho"] * p["cd_a"] * v * v
    f_roll = p["c_rr"] * (p["m"] * p["g"] + 0.5 * p["rho"] * p["cl_a"] * v * v)
    return max(0.0, (f_trac - f_drag - f_roll) / p["m"])


def paper_vlim(radius_m: float, corner_mass: float = 320.0) -> float:
    """The paper's corner formula sqrt(μ m g / (m_c/r − μ Cl ρ A / 2)); inf past R_crit."""
    p = PAPER
    den = corner_mass / radius_m - p["mu"] * p["cl_a"] * p["rho"] / 2.0
    return math.inf if den <= 0 else math.sqrt(p["mu"] * p["m"] * p["g"] / den)


# --- the consistent preset (docs/model.md §3), straight-line a⁺ by hand ---------------
CONSISTENT_FINAL_DRIVE = 4.30
CONSISTENT_REDLINE_RPM = 12000.0
CONSISTENT_POWER_W = 69000.0


def consistent_bands() -> list[float]:
    omega = CONSISTENT_REDLINE_RPM * 2 * math.pi / 60
    return [omega * PAPER["r_wheel"] / (g * CONSISTENT_FINAL_DRIVE) for g in PAPER["ratios"]]


def consistent_accel_straight(v: float) -> float:
    """Straight-line a⁺ of ojaswat2020_consistent: min(engine, power, grip) − drag − rolling."""
    p = PAPER
    bands = consistent_bands()
    normal = p["m"] * p["g"] + 0.5 * p["rho"] * p["cl_a"] * v * v
    resist = 0.5 * p["rho"] * p["cd_a"] * v * v + p["c_rr"] * normal
    if v > bands[-1]:
        f = 0.0  # rev limiter
    else:
        ratio = next(r for r, top in zip(p["ratios"], bands) if v <= top)
        f = p["torque"] * ratio * CONSISTENT_FINAL_DRIVE / p["r_wheel"]
        if v > 0:
            f = min(f, CONSISTENT_POWER_W / v)
    f = min(f, p["mu"] * normal)
    return (f - resist) / p["m"]


# --- fixtures -----------------------------------------------------------------
@pytest.fixture(scope="session")
def paper_car():
    return load_vehicle("ojaswat2020")


@pytest.fixture(scope="session")
def as_coded_car():
    return load_vehicle("ojaswat2020_as_coded")


@pytest.fixture(scope="session")
def consistent_car():
    return load_vehicle("ojaswat2020_consistent")


@pytest.fixture(scope="session", params=["ojaswat2020", "ojaswat2020_as_coded", "ojaswat2020_consistent"])
def any_car(request):
    return load_vehicle(request.param)


def write(path: Path, text: str | bytes) -> Path:
    """Write a test input file and return its path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


def straight(length_m: float, **kw) -> dict:
    return {"type": "straight", "length_m": length_m, **kw}


def arc(radius_m: float, length_m: float, **kw) -> dict:
    return {"type": "arc", "radius_m": radius_m, "length_m": length_m, **kw}


def open_straight(length_m: float):
    return track_from_segments("straight", [straight(length_m)], closed=False, default_start="standing")


def circle_xy(radius_m: float, n: int) -> np.ndarray:
    th = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([radius_m * np.cos(th), radius_m * np.sin(th)])


def corner_track():
    """100 m straight into a 20 m-radius arc, then 60 m on: one corner to brake for (open, standing)."""
    return track_from_segments("corner", [straight(100.0), arc(20.0, 30.0), straight(60.0)], closed=False,
                               default_start="standing")


def observe_at(env, s_m: float, v_m_s: float) -> np.ndarray:
    """A single env's observation at position ``s_m`` and speed ``v_m_s`` (a copy). A reset refuses
    speeds above the QSS's, so the reset starts at rest and the state row then holds ``v_m_s``."""
    from fs_lap_env.sim import layout as lay

    env.reset(options={"s_m": s_m, "v_m_s": 0.0})
    env._states[0, lay.ST_V] = v_m_s
    env.engine.observe(env._states, env._obs)
    return env._obs[0].copy()


def assert_lockstep(env_a, env_b, seed: int, steps: int, check, action=None) -> None:
    """Drive two single envs with the same actions (uniform random pedals from ``seed``, or the fixed
    ``action``) for ``steps`` steps, resetting both when an episode ends: every step's reward and
    episode flags are equal, and ``check(obs_a, obs_b)`` holds on every observation pair."""
    o_a, _ = env_a.reset(seed=seed)
    o_b, _ = env_b.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        check(o_a, o_b)
        a = rng.uniform(-1.0, 1.0, 1).astype(np.float32) if action is None else action
        o_a, r_a, t_a, tr_a, _ = env_a.step(a)
        o_b, r_b, t_b, tr_b, _ = env_b.step(a)
        assert r_a == r_b and t_a == t_b and tr_a == tr_b
        if t_a or tr_a:
            o_a, _ = env_a.reset()
            o_b, _ = env_b.reset()


def assert_one_line(message: str) -> None:
    """An InputError message is exactly one line (also for line breaks that came from the data)."""
    assert message and len(message.splitlines()) == 1, repr(message)


# CI runs the same hypothesis examples every time (derandomised), so a green run stays green;
# local runs keep exploring new examples. A derandomised run never sees a new example, and that
# hid a bug (issue 7 §1 bug 6, found only by a fresh random example), so CI also runs the property
# tests once more with fresh examples, bounded in count and time per example:
#     HYPOTHESIS_PROFILE=fresh pytest -m property -p no:cacheprovider
# HYPOTHESIS_PROFILE selects any profile below (it wins over CI).
_hsettings.register_profile("ci", derandomize=True, print_blob=True)
_hsettings.register_profile("fresh", derandomize=False, max_examples=60, deadline=30_000, print_blob=True,
                            database=None)
if _os.environ.get("HYPOTHESIS_PROFILE"):
    _hsettings.load_profile(_os.environ["HYPOTHESIS_PROFILE"])
elif _os.environ.get("CI"):
    _hsettings.load_profile("ci")


def pytest_collection_modifyitems(config, items):
    """Every hypothesis test carries the ``property`` marker (``pytest -m property`` selects them)."""
    for item in items:
        if getattr(getattr(item, "obj", None), "is_hypothesis_test", False):
            item.add_marker(pytest.mark.property)
