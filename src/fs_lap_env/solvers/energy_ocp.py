"""The energy-limited minimum-time lap as a CasADi/IPOPT NLP: the check of ``solvers/energy.py``.

Distance domain on a grid of nodes s₀ … s_N (every piece boundary a node), states w = v² at the
nodes, one acceleration a_i and one traction force F_i per interval::

    minimise   Σ 2 ds_i / (√w_i + √w_{i+1})                       lap time [s]
    subject to w_{i+1} − w_i = 2 a_i ds_i                           point-mass dynamics
               m a_i + R(w̄_i) ≤ T G η / r_w,  (m a_i + R) √w̄_i ≤ P η,  m a_i + R ≤ μ N(w̄_i)
               m a_i + R(w̄_i) ≥ −μ N(w̄_i)                           grip-limited braking
               w_i ≤ v_lim(κ)², w_i ≤ v_redline²                      corner caps, rev limiter
               F_i ≥ m a_i + R(w̄_i),  F_i ≥ 0,  Σ F_i ds_i ≤ budget   traction energy (docs/model.md §8)
               w_0 = 0 (standing) or w_0 = w_N (flying)

with w̄_i the interval's mean w. This is the same envelope as ``models/vehicle.py`` for a car with
one gear, grip-capped traction and braking and no friction ellipse (``fs_electric``): the min()
of the envelope becomes separate smooth constraints, so IPOPT sees no kink. Other cars raise.
CasADi is a dev dependency, imported here only.
"""

from __future__ import annotations

import math

import numpy as np

from fs_lap_env.errors import InputError
from fs_lap_env.models.vehicle import VehicleParams
from fs_lap_env.solvers.passes import resolve_inputs
from fs_lap_env.solvers.qss_grid import solve_qss


def solve_energy_ocp(track, vehicle, budget_kj: float, start: str | None = None,
                     resolution_m: float = 0.5, warm_v_m_s: np.ndarray | None = None,
                     warm_s_m: np.ndarray | None = None) -> dict:
    """Minimum lap time with traction energy ≤ budget by IPOPT. Returns lap_time_s, energy, s, v."""
    import casadi as ca

    track, vehicle, start = resolve_inputs(track, vehicle, start)
    _check_supported(vehicle)
    qss = solve_qss(track, vehicle, start=start, resolution_m=resolution_m)
    s = qss.s_m
    ds = np.diff(s)
    n = len(ds)
    cap2 = np.minimum(qss.cap_m_s, 1e4) ** 2
    m, g, mu = vehicle.mass_kg, vehicle.gravity_m_s2, vehicle.mu
    q_l = 0.5 * vehicle.air_density_kg_m3 * vehicle.cl_a_m2
    q_d = 0.5 * vehicle.air_density_kg_m3 * vehicle.cd_a_m2
    c_rr = vehicle.rolling_coeff
    eta = vehicle.drivetrain_efficiency
    f_torque = vehicle.engine_torque_nm * float(vehicle.overall_ratios[0]) * eta / vehicle.wheel_radius_m
    p_wheel = (vehicle.power_cap_w or math.inf) * eta
    v_red = float(vehicle.band_upper_speeds_m_s[0]) if vehicle.rev_limited else math.inf

    w = ca.MX.sym("w", n + 1)
    a = ca.MX.sym("a", n)
    f = ca.MX.sym("F", n)
    wbar = 0.5 * (w[:-1] + w[1:])
    normal = m * g + q_l * wbar
    resist = q_d * wbar + c_rr * normal
    force = m * a + resist
    dsv = ca.DM(ds)
    lap = ca.sum1(2.0 * dsv / (ca.sqrt(w[:-1] + 1e-12) + ca.sqrt(w[1:] + 1e-12)))
    g_list, lbg, ubg = [], [], []

    def add(expr, lo, hi):
        g_list.append(expr)
        size = expr.shape[0]
        lbg.extend([lo] * size)
        ubg.extend([hi] * size)

    add(w[1:] - w[:-1] - 2.0 * a * dsv, 0.0, 0.0)
    add(force - f_torque, -ca.inf, 0.0)
    if math.isfinite(p_wheel):
        add(force * ca.sqrt(wbar + 1e-12) - p_wheel, -ca.inf, 0.0)
    if vehicle.traction_grip_limited:
        add(force - mu * normal, -ca.inf, 0.0)
    add(force + mu * normal, 0.0, ca.inf)
    add(f - force, 0.0, ca.inf)
    add(ca.sum1(f * dsv) / 1000.0, -ca.inf, float(budget_kj))
    lbw = np.zeros(n + 1)
    ubw = np.minimum(cap2, v_red**2 if math.isfinite(v_red) else np.inf)
    if start == "standing":
        ubw[0] = 0.0
    else:
        add(w[0] - w[-1], 0.0, 0.0)
    x = ca.vertcat(w, a, f)
    lbx = np.concatenate([lbw, -np.inf * np.ones(n), np.zeros(n)])
    ubx = np.concatenate([ubw, np.inf * np.ones(n), np.inf * np.ones(n)])
    if warm_v_m_s is not None:
        w0 = np.interp(s, warm_s_m, np.asarray(warm_v_m_s) ** 2)
    else:
        w0 = qss.v_m_s**2
    w0 = np.minimum(w0, ubw)
    a0 = np.diff(w0) / (2 * ds)
    w_mid0 = 0.5 * (w0[:-1] + w0[1:])
    f0 = np.maximum(0.0, m * a0 + q_d * w_mid0 + c_rr * (m * g + q_l * w_mid0))
    nlp = {"x": x, "f": lap, "g": ca.vertcat(*g_list)}
    solver = ca.nlpsol("energy_ocp", "ipopt", nlp, {
        "ipopt.print_level": 0, "print_time": False, "ipopt.tol": 1e-10,
        "ipopt.acceptable_tol": 1e-8, "ipopt.max_iter": 3000, "ipopt.mu_strategy": "adaptive"})
    sol = solver(x0=np.concatenate([w0, a0, f0]), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    stats = solver.stats()
    xs = np.array(sol["x"]).ravel()
    ws = np.maximum(xs[: n + 1], 0.0)
    fs = xs[2 * n + 1:]
    return {"lap_time_s": float(sol["f"]), "traction_energy_kj": float(np.sum(fs * ds)) / 1000.0,
            "s_m": s, "v_m_s": np.sqrt(ws), "status": stats["return_status"],
            "success": bool(stats["success"])}


def _check_supported(vehicle: VehicleParams) -> None:
    bad = []
    if len(vehicle.gear_ratios) != 1:
        bad.append("more than one gear")
    if vehicle.friction_ellipse:
        bad.append("the friction ellipse")
    if vehicle.accel_floor_zero:
        bad.append("the paper's a⁺ floor")
    if vehicle.brake_decel_m_s2 is not None:
        bad.append("constant braking")
    if bad:
        raise InputError(f"energy OCP check supports one-gear grip-limited cars; {vehicle.name} has "
                         + ", ".join(bad))
