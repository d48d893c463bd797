"""``fs-lap endurance``: the full endurance under an energy budget, strategies side by side.

    fs-lap endurance --track T --vehicle V [--fuel-l X | --battery-kwh X | --budget-kj E |
                     --budget-fraction F] [--laps N] [--no-driver-change] [--agent DIR]
                     [--plot F] [--json F]

Rows: flat out (runs dry when the budget binds: a DNF), the energy-optimal run at the budget, the
points-optimal run (the budget on the front that maximises the FS points) and, with ``--agent``, a
shipped strategy agent driving ``FSEndurance-v0`` at the same budget (with no budget flag, the
agent's own: its record's). Columns: endurance time,
traction energy, fuel or kWh, endurance / efficiency / total points (FSAE D.12.13, D.13.5), finished.
``--json F`` (``-``: stdout) writes a list of rows with ``strategy``, ``time_s``,
``traction_energy_kj``, ``endurance_points``, ``efficiency_points``, ``total_points``, ``finished``
(and ``fuel_l`` or ``battery_kwh``, ``laps_completed``, ``dnf_reason``). ``--plot F`` writes one
lap's speed trace with the lift/coast zones to F and the front with the strategies to F_pareto.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from fs_lap_env.cli.common import (
    PLOT_SUFFIXES,
    CommandRegistry,
    bounded_float,
    json_target,
    output_file,
    whole_number,
    write_output,
)
from fs_lap_env.errors import InputError


def add_parser(commands: CommandRegistry) -> None:
    """Register ``fs-lap endurance``."""
    p = commands.add_parser("endurance", handler=run,
                            help="the ~22 km endurance under an energy budget: flat out, energy-optimal, "
                                 "points-optimal and agent strategies with FS points")
    p.add_argument("--track", default="fb2020_endurance", help="closed course: shipped name or a track file")
    p.add_argument("--vehicle", default="ojaswat2020", help="vehicle preset name or a YAML file")
    budget = p.add_mutually_exclusive_group()
    budget.add_argument("--fuel-l", type=bounded_float(0.0, 1e4, low_open=True, unit="l"), metavar="X",
                        help="fuel for the run [l] (combustion cars)")
    budget.add_argument("--battery-kwh", type=bounded_float(0.0, 1e4, low_open=True, unit="kWh"), metavar="X",
                        help="accumulator energy for the run [kWh] (electric cars)")
    budget.add_argument("--budget-kj", type=bounded_float(0.0, 1e8, low_open=True, unit="kJ"), metavar="E",
                        help="traction energy at the wheel for the run [kJ]")
    budget.add_argument("--budget-fraction", type=bounded_float(0.0, 2.0, low_open=True, unit="× flat out"),
                        metavar="F", help="budget as a fraction of the flat-out run's energy (default 0.85; "
                        "with --agent: the agent's own budget)")
    p.add_argument("--laps", type=whole_number(1, 100), default=None, metavar="N",
                   help="laps (default: 22 km over the lap length, rounded)")
    p.add_argument("--no-driver-change", action="store_true", help="no driver-change stop at half distance")
    p.add_argument("--agent", metavar="DIR",
                   help="a shipped FSEndurance agent folder (model.zip, record.json)")
    p.add_argument("--plot", type=output_file(*PLOT_SUFFIXES), metavar="FILE.png",
                   help="one lap's speed trace with the lift/coast zones (and FILE_pareto.png: the front)")
    p.add_argument("--json", metavar="FILE", type=json_target, help="write the rows as JSON ('-': stdout)")


def _env_kwargs(args) -> dict[str, Any]:
    kw: dict[str, Any] = {"track": args.track, "vehicle": args.vehicle,
                          "driver_change": not args.no_driver_change}
    if args.laps is not None:
        kw["laps"] = args.laps
    for flag, key in (("fuel_l", "fuel_l"), ("battery_kwh", "battery_kwh"), ("budget_kj", "energy_kj"),
                      ("budget_fraction", "energy_fraction")):
        value = getattr(args, flag)
        if value is not None:
            kw[key] = value
    return kw


def run(args) -> int:
    from fs_lap_env.sim.endurance import EnduranceConfig, EnduranceEngine

    if args.agent is not None and not Path(args.agent).is_dir():
        raise InputError(f"--agent {args.agent}: no such agent folder")
    kwargs = _env_kwargs(args)
    agent = None
    if args.agent is not None:
        from fs_lap_env.rl.endurance import load_endurance_agent

        agent = load_endurance_agent(args.agent)  # (model, record)
        if not any(k in kwargs for k in BUDGET_KEYS):  # no budget given: the agent's own
            own = agent[1].get("eval_env_kwargs") or {}
            kwargs.update({k: own[k] for k in BUDGET_KEYS if k in own})
    engine = EnduranceEngine(EnduranceConfig(**kwargs))
    rows = [engine.flat_out(), engine.energy_optimal()]
    best = engine.points_optimal()
    rows.append(engine.energy_optimal(best.lap_energy_kj))
    rows[-1] = _renamed(rows[-1], "points-optimal")
    agent_run = None
    if agent is not None:
        agent_run = _agent_row(args.agent, *agent, kwargs)
        rows.append(agent_run["result"])
    out = [_row(r) for r in rows]
    if args.plot:
        _plots(args.plot, engine, rows, agent_run)
    if args.json == "-":
        print(json.dumps(out, indent=2))
        return 0
    if args.json:
        with write_output(args.json) as scratch:
            scratch.write_text(json.dumps(out, indent=2) + "\n")
    _print(engine, rows, best)
    if args.plot:
        p = Path(args.plot)
        print(f"\nplots written to {p} and {p.with_name(p.stem + '_pareto' + p.suffix)}")
    return 0


def _renamed(result, name: str):
    from dataclasses import replace

    return replace(result, strategy=name)


BUDGET_KEYS = ("energy_kj", "energy_fraction", "fuel_l", "battery_kwh")


def _agent_row(agent_dir: str, model: Any, record: dict[str, Any], kwargs: dict[str, Any]) -> dict[str, Any]:
    from fs_lap_env.envs.endurance import FSEnduranceEnv
    from fs_lap_env.rl.endurance import model_policy, run_endurance

    # the agent drives this command's task: its budget (and track, car, laps) replace the record's
    own = {k: v for k, v in (record.get("eval_env_kwargs") or {}).items() if k not in BUDGET_KEYS}
    env_kwargs = {**own, **kwargs}
    env = FSEnduranceEnv(**env_kwargs)
    if env.observation_space.shape != model.observation_space.shape or \
            env.action_space.shape != model.action_space.shape:
        raise InputError(f"{agent_dir}: the agent's spaces do not fit this env (control "
                         f"{env.engine.config.control!r}: observation {env.observation_space.shape})")
    res = run_endurance(env, model_policy(model))
    run = res["run"]
    e = env.engine
    result = e.result("agent", run["finished"], run["time_s"], run["traction_energy_kj"], run["distance_m"],
                      dnf_reason=run["dnf_reason"], at_front=True)
    return {"result": result, "trace": res["trace"], "engine": e}


def _row(r) -> dict[str, Any]:
    d = {"strategy": r.strategy, "time_s": r.time_s, "traction_energy_kj": r.traction_energy_kj,
         "endurance_points": r.endurance_points, "efficiency_points": r.efficiency_points,
         "total_points": r.total_points, "finished": r.finished, "laps_completed": r.laps_completed,
         "dnf_reason": r.dnf_reason, "distance_m": r.distance_m}
    if r.fuel_l is not None:
        d["fuel_l"] = r.fuel_l
    if r.battery_kwh is not None:
        d["battery_kwh"] = r.battery_kwh
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def _print(engine, rows, best) -> None:
    from fs_lap_env.cli.main import _print_table

    e = engine
    src = e.vehicle.energy_source.kind
    unit = "fuel_l" if src == "combustion" else "battery_kwh"
    change = f"driver change after {e.stint_laps[0]} laps" if e.change_m is not None else "no driver change"
    print(f"track {e.base_track.name} · {e.laps} laps ({e.total_m / 1000:.2f} km, {change}) · vehicle "
          f"{e.vehicle.name}")
    at_source = e.source_of(e.budget_kj)
    print(f"budget {e.budget_kj:.1f} kJ at the wheel ({at_source[unit]:.3f} {unit.split('_')[1]}) = "
          f"{e.budget_kj / e.flat_energy_kj:.1%} of flat out ({e.flat_energy_kj:.1f} kJ in "
          f"{e.flat_time_s:.2f} s)")
    f = e.field
    print(f"field (this car's own): Tmin {f['t_min_s']:.2f} s, CO2min {f['co2_min_kg']:.3f} kg, "
          f"EF_max {f['ef_max']:.4f}; points-optimal budget {best.lap_energy_kj:.1f} kJ\n")
    body = []
    for r in rows:
        src_val = r.fuel_l if r.fuel_l is not None else r.battery_kwh
        body.append([r.strategy, f"{r.time_s:.2f}", f"{r.traction_energy_kj:.1f}", f"{src_val:.4f}",
                     f"{r.endurance_points:.2f}", f"{r.efficiency_points:.2f}", f"{r.total_points:.2f}",
                     "yes" if r.finished else f"no ({r.dnf_reason}, {r.laps_completed} laps)"])
    _print_table(["strategy", "time_s", "traction_energy_kj", unit, "endurance_pts", "efficiency_pts",
                  "total_pts", "finished"], body)


def _plots(path: Path, engine, rows, agent_run) -> None:
    from fs_lap_env.report.endurance import plot_endurance_front, plot_endurance_lap

    e = engine
    L = e.lap_length_m
    marks = [(f"{r.strategy} {r.time_s:.1f} s" + ("" if r.finished else " (DNF)"), r.traction_energy_kj,
              r.time_s) for r in rows if r.finished]
    with write_output(path.with_name(path.stem + "_pareto" + path.suffix)) as scratch:
        plot_endurance_front(e.front, scratch, marks=marks, budget_kj=e.budget_kj,
                             title=f"{e.base_track.name} · {e.vehicle.name} · {e.laps} laps")
    # lap 2 of the first stint: a flying lap (lap 1 if the stint has one lap)
    opt = e.energy_optimal_profiles()[0]
    lap = 1 if e.stint_laps[0] >= 2 else 0
    lo, hi = lap * L, (lap + 1) * L
    sel = (opt.s_m >= lo - 1e-9) & (opt.s_m <= hi + 1e-9)
    spans = [(max(lp.lift_m, lo) - lo, min(lp.brake_m, hi) - lo) for lp in opt.lift_points
             if lp.coast_m > 0 and lp.brake_m > lo and lp.lift_m < hi]
    lifts, v_lift = [], []
    if agent_run is not None:
        tr = agent_run["trace"]
        lm = np.asarray(tr.get("lift_m", []), dtype=float)
        ae = agent_run["engine"]
        k = np.arange(len(lm))
        coasting = np.isfinite(lm) & (lm < ae.dec_brake[np.minimum(k, ae.n_decisions - 1)] - 0.05)
        lm = lm[coasting]
        inside = (lm >= lo) & (lm <= hi)
        lifts = list(lm[inside] - lo)
        v_lift = list(np.interp(lm[inside], opt.s_m, opt.v_m_s))
    with write_output(path) as scratch:
        plot_endurance_lap(opt.s_m[sel] - lo, opt.qss.v_m_s[sel], opt.v_m_s[sel], spans, scratch,
                           agent_lifts_m=lifts, agent_v_at_lift=v_lift,
                           title=f"{e.base_track.name} · {e.vehicle.name} · lap {lap + 1} of the endurance · "
                                 f"budget {e.budget_kj / e.flat_energy_kj:.0%}")
