"""The engine's traction-energy state column (docs/model.md §8) against models/energy and the QSS lap."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import fs_lap_env  # noqa: F401  (registers the envs)
from fs_lap_env.models.energy import pedal_trace_energy_j
from fs_lap_env.models.vehicle import pedal_accel
from fs_lap_env.sim import layout as lay
from fs_lap_env.solvers.energy import qss_energy_kj


@pytest.mark.parametrize("vehicle", ["ojaswat2020", "fs_electric"])
def test_energy_column_equals_pedal_trace_energy(vehicle: str) -> None:
    """One sub-step per step: the column is Σ traction_force(u, v½, κ) · Δs of models/energy."""
    env = gym.make("FSLap-v0", vehicle=vehicle, substeps=1, dt_s=0.02, overspeed="penalty",
                   start="flying").unwrapped
    env.reset(seed=1)
    rng = np.random.default_rng(7)
    e = env.engine
    pedals, v_half, kappa, dist = [], [], [], []
    for _ in range(600):
        st = env._states[0].copy()
        x = rng.random()  # mostly throttle (part and full), some coasting and braking
        u = float(rng.uniform(0.1, 1.0)) if x < 0.6 else (float(rng.uniform(-0.5, 0.0)) if x < 0.8
                                                          else float(rng.choice([-1.0, 0.0, 1.0])))
        k = e.piece_kappa[int(st[lay.ST_PIECE])]
        a0 = pedal_accel(u, st[lay.ST_V], k, e.p)
        _, _, te, tr, _ = env.step(np.array([u], dtype=np.float32))
        pedals.append(np.float32(u))
        v_half.append(max(st[lay.ST_V] + 0.5 * a0 * 0.02, 0.0))
        kappa.append(k)
        dist.append(env._states[0, lay.ST_TRAV] - st[lay.ST_TRAV])
        if te or tr:
            break
    ref = pedal_trace_energy_j(np.array(pedals, dtype=float), np.array(v_half), np.array(kappa),
                               np.array(dist), e.p)
    got = env._states[0, lay.ST_ENERGY]
    assert ref > 1e3  # (kJ of throttle work, not a trace of zeros)
    assert got == pytest.approx(ref, rel=1e-9)


def test_braking_and_coasting_use_no_energy() -> None:
    env = gym.make("FSLap-v0", start="flying").unwrapped
    env.reset(seed=0)
    for u in (0.0, -0.5, -1.0, 0.0):
        env.step(np.array([u], dtype=np.float32))
    assert env._states[0, lay.ST_ENERGY] == 0.0
    env.step(np.array([0.3], dtype=np.float32))
    assert env._states[0, lay.ST_ENERGY] > 0.0


def _reference_lap_energy_kj(vehicle: str, dt_s: float) -> tuple[float, float]:
    env = gym.make("FSLap-v0", vehicle=vehicle, dt_s=dt_s).unwrapped
    env.reset(seed=0)
    done = False
    info: dict = {}
    while not done:
        _, _, te, tr, info = env.step(env.reference_action())
        done = te or tr
    assert info["lap"]["is_success"]
    return info["lap"]["traction_energy_kj"], qss_energy_kj(env.qss)


@pytest.mark.slow
@pytest.mark.parametrize("vehicle", ["ojaswat2020", "fs_electric"])
def test_reference_driver_energy_converges_to_qss_energy(vehicle: str) -> None:
    """The QSS-following driver's lap uses the QSS lap's energy up to its time-step error, which
    falls with dt (its overshoot below a cap at each braking end is re-bought with throttle)."""
    coarse, e_qss = _reference_lap_energy_kj(vehicle, 0.05)
    fine, _ = _reference_lap_energy_kj(vehicle, 0.01)
    assert abs(fine - e_qss) < abs(coarse - e_qss)
    assert abs(fine / e_qss - 1.0) < 0.01
    assert abs(coarse / e_qss - 1.0) < 0.04


def test_lap_summary_reports_traction_energy_kj() -> None:
    env = gym.make("FSLap-v0").unwrapped
    env.reset(seed=0)
    info: dict = {}
    for _ in range(40):
        _, _, _, _, info = env.step(np.array([1.0], dtype=np.float32))
    env2 = gym.make("FSLap-v0").unwrapped
    env2.reset(seed=0)
    vec = gym.make_vec("FSLap-v0", num_envs=2, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)
    for _ in range(40):
        vec.step(np.ones((2, 1), dtype=np.float32))
    # the single and the vector env (the batched kernel) accumulate the same energy
    assert vec.unwrapped._batch.states[0, lay.ST_ENERGY] == pytest.approx(env._states[0, lay.ST_ENERGY],
                                                                          rel=1e-12)
    from fs_lap_env.sim.engine import lap_summary

    summary = lap_summary(env.engine, env._states[0], env._outs[0])
    assert summary["traction_energy_kj"] == pytest.approx(env._states[0, lay.ST_ENERGY] / 1000.0)
    assert summary["traction_energy_kj"] > 0.0
    assert "traction_energy_kj" in info.get("lap", summary)
