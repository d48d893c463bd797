"""The one schema (``sim.schema``): every packed column, reward part and observation feature is
declared once, and the indices, the reward, the observation space, the observation's columns and
the env docstring's table all follow the declarations."""

from __future__ import annotations

import functools
import itertools
import operator
import re

import gymnasium as gym
import numpy as np
import pytest

import fs_lap_env  # noqa: F401  (registers the ids)
from fs_lap_env.envs.lap import FSLapEnv
from fs_lap_env.sim import layout as lay
from fs_lap_env.sim import schema
from fs_lap_env.sim.episode import reward_sum

DECLARATIONS = {
    "state": (schema.STATE, "ST_", schema.N_STATE),
    "output": (schema.OUTPUT, "OUT_", schema.N_OUT),
    "info": (schema.INFO, "INFO_", schema.N_INFO),
    "config": (schema.CONFIG, "CF_", schema.N_CFG),
    "work": (schema.WORK, "W_", schema.N_WORK),
}


@pytest.mark.parametrize("which", sorted(DECLARATIONS))
def test_derived_indices_are_unique_contiguous_module_ints(which):
    columns, prefix, n = DECLARATIONS[which]
    names = [c.name for c in columns]
    assert len(set(names)) == len(names)
    assert all(name.startswith(prefix) for name in names)
    covered = []
    for c in columns:
        first = getattr(schema, c.name)
        assert type(first) is int and getattr(lay, c.name) == first  # (layout re-exports the same int)
        covered.extend(range(first, first + c.width))
    assert covered == list(range(n))  # in declared order, no gap, no overlap
    assert all(c.unit and c.meaning for c in columns)


def test_reward_blocks_have_one_column_per_declared_part():
    names = tuple(p.name for p in schema.REWARD)
    assert schema.REWARD_PARTS == lay.REWARD_PARTS == names and schema.N_REWARD == len(names)
    parts = [getattr(schema, f"OUT_R_{name.upper()}") for name in names]
    assert parts == list(range(schema.OUT_R0, schema.OUT_R0 + schema.N_REWARD))
    widths = {c.name: c.width for c in schema.STATE + schema.INFO}
    assert widths["ST_RET0"] == widths["INFO_R0"] == schema.N_REWARD


def test_reward_sum_folds_the_declared_parts_in_order():
    rng = np.random.default_rng(3)
    outs = rng.normal(size=(5, schema.N_OUT)) * 10.0 ** rng.integers(-8, 3, size=(5, schema.N_OUT))
    outs[4, schema.OUT_R0:] = -0.0
    for b in range(outs.shape[0]):
        expect = functools.reduce(operator.add, outs[b, schema.OUT_R0:schema.OUT_R0 + schema.N_REWARD])
        got = reward_sum(outs, b)
        assert got == expect and np.signbit(got) == np.signbit(expect)


@pytest.mark.parametrize("kwargs", [dict(), dict(overspeed="penalty", progress_reward="distance"),
                                    dict(stall_fraction=0.3)])
def test_env_reward_is_the_sum_of_its_declared_parts(kwargs):
    env = gym.make("FSLap-v0", track="skidpad", random_start=True, **kwargs).unwrapped
    rng = np.random.default_rng(1)
    env.reset(seed=2)
    seen = set()
    for _ in range(400):
        _, r, term, trunc, info = env.step(rng.uniform(-1.0, 1.2, size=1).astype(np.float32))
        assert tuple(info["rewards"]) == schema.REWARD_PARTS
        assert r == functools.reduce(operator.add, info["rewards"].values())
        seen |= {name for name, v in info["rewards"].items() if v != 0.0}
        if term or trunc:
            lap = info["lap"]
            assert [k for k in lap if k.startswith("return_")] == \
                [f"return_{name}_s" for name in schema.REWARD_PARTS]
            env.reset()
    assert {"progress", "time"} <= seen


def test_vector_env_reward_is_the_sum_of_its_declared_parts():
    envs = gym.make_vec("FSLap-v0", num_envs=20, vectorization_mode="vector_entry_point", track="skidpad",
                        random_start=True, overspeed="penalty")
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(60):
        _, r, _, _, info = envs.step(rng.uniform(-1.0, 1.0, size=(20, 1)).astype(np.float32))
        assert tuple(info["rewards"]) == schema.REWARD_PARTS
        parts = np.array(list(info["rewards"].values()))
        assert np.array_equal(r, functools.reduce(operator.add, list(parts)))
    envs.close()


def test_endurance_parts_are_declared_once_and_gather_the_lap_parts():
    from fs_lap_env.sim import endurance

    assert endurance.REWARD_PARTS == schema.ENDURANCE_REWARD_PARTS
    gathered = [name for p in schema.ENDURANCE_REWARD for name in p.from_lap]
    assert sorted(gathered) == sorted(schema.REWARD_PARTS)  # every lap part lands in one endurance part
    outs = np.random.default_rng(0).normal(size=(7, schema.N_OUT))
    cols = endurance.lap_reward_parts(outs)
    lead = [p for p in schema.ENDURANCE_REWARD if p.from_lap]
    assert cols.shape == (7, len(lead))
    for k, p in enumerate(lead):
        expect = functools.reduce(operator.add, [outs[:, getattr(schema, f"OUT_R_{n.upper()}")]
                                                 for n in p.from_lap])
        assert np.array_equal(cols[:, k], expect)


SWITCH_SETS = [
    {},
    {"observe_lap_fraction": True},
    {"privileged_qss": True, "throttle_lookahead": True},
    {"observe_lap_fraction": True, "privileged_qss": True, "braking_lookahead": True,
     "throttle_lookahead": True},
    {"observe_vehicle": True, "braking_lookahead": True},
    {name: True for name in schema.OBS_SWITCHES},
]


def _env(switches: dict, preview_m) -> FSLapEnv:
    extra = {"vehicle_randomisation": {"mass": 0.1, "mu": 0.05}} if switches.get("observe_vehicle") else {}
    return FSLapEnv(track="skidpad", preview_m=preview_m, random_start=True, **switches, **extra)


@pytest.mark.parametrize("switches, preview_m", list(zip(SWITCH_SETS, itertools.cycle(
    [(2.5, 10.0, 40.0), (5.0,), tuple(np.geomspace(2.5, 150.0, 16))]))))
def test_observation_space_and_columns_follow_the_feature_table(switches, preview_m):
    env = _env(switches, preview_m)
    n_vehicle = len(env.engine.randomised) if switches.get("observe_vehicle") else 0
    layout = schema.observation_layout(switches, len(preview_m), n_vehicle)
    on = [f for f in schema.OBSERVATION if f.switch is None or switches.get(f.switch)]
    assert list(layout) == [f.name for f in on]  # the table's order, switched-off features left out
    width = sum(w for _, w in layout.values())
    assert env.observation_space.shape == (width,) == (env.engine.obs_dim,)
    assert env.engine.observation_layout() == layout
    by_name = {f.name: f for f in schema.OBSERVATION}
    low, high = env.observation_space.low, env.observation_space.high
    at = 0
    for name, (first, w) in layout.items():
        assert first == at
        assert np.all(low[first:first + w] == np.float32(by_name[name].low))
        assert np.all(high[first:first + w] == np.float32(by_name[name].high))
        at += w
    # the leading features at their constant columns, the opt-in ones where the cfg slots say
    for key, col in schema.OBS_OFFSETS.items():
        assert layout[key[len("OBS_"):].lower()][0] == col
    for f in schema.OBSERVATION[len(schema.OBS_OFFSETS):]:
        slot = env.engine.cfg[getattr(schema, f"CF_OBS_{f.name.upper()}")]
        assert slot == (layout[f.name][0] if f.name in layout else -1)
    # the kernel writes each feature where the table puts it
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        assert env.observation_space.contains(obs)
        st = env._states[0]
        v_top = env.engine.v_scale
        assert obs[schema.OBS_SPEED] == pytest.approx(st[lay.ST_V] / v_top, rel=1e-6)
        if "lap_fraction" in layout:
            assert obs[layout["lap_fraction"][0]] == np.float32(st[lay.ST_POS] / st[lay.ST_LENGTH])
        if "qss_speed" in layout:
            q = env.qss
            expect = np.interp(st[lay.ST_POS], q.s_m, q.v_m_s) / v_top
            assert obs[layout["qss_speed"][0]] == pytest.approx(expect, rel=1e-4)
        if "vehicle_factors" in layout:
            first, w = layout["vehicle_factors"]
            factors = st[lay.ST_VEHICLE0:lay.ST_VEHICLE0 + w].astype(np.float32)
            assert np.array_equal(obs[first:first + w], factors)


def _docstring_rows() -> list[list[str]]:
    doc = FSLapEnv.__doc__
    section = doc[doc.index("## Observation Space"):doc.index("## Rewards")]
    rows = [line.strip() for line in section.splitlines() if line.strip().startswith("|")]
    return [[cell.strip() for cell in row.strip("|").split("|")] for row in rows[2:]]


def test_docstring_table_is_the_feature_table():
    rows = _docstring_rows()
    assert len(rows) == len(schema.OBSERVATION)
    fixed_at = 0
    for (num, meaning, low, high), f in zip(rows, schema.OBSERVATION):
        assert f.meaning in meaning
        assert float(low.replace("−", "-")) == f.low and float(high.replace("−", "-")) == f.high
        if f.switch is not None:
            assert num == "opt" and f"``{f.switch}``" in meaning
        elif isinstance(f.width, int):
            assert num == str(fixed_at) == str(schema.OBS_OFFSETS[f"OBS_{f.name.upper()}"])
            fixed_at += f.width
        else:
            assert num == f"{fixed_at}…"
    size = " ".join(FSLapEnv.__doc__[FSLapEnv.__doc__.index("`Box(float32)` of"):].split("\n\n")[0].split())
    assert size.startswith(f"`Box(float32)` of {schema.N_BASE_OBS} + len(preview_m) (")
    assert all(f"``{name}``" in size for name in schema.OBS_SWITCHES)


@pytest.mark.parametrize("switches", SWITCH_SETS[1:4])
def test_docstring_and_space_agree_for_option_combinations(switches):
    """The documented rows of the features a task switches on, in order and counted by width, give
    its observation_space's bounds."""
    preview_m = (3.0, 12.0)
    env = _env(switches, preview_m)
    rows = _docstring_rows()
    low, high = [], []
    for (num, _, lo, hi), f in zip(rows, schema.OBSERVATION):
        if num == "opt" and not switches.get(f.switch):
            continue
        w = schema.feature_width(f, len(preview_m), 0)
        low += [float(lo.replace("−", "-"))] * w
        high += [float(hi.replace("−", "-"))] * w
    assert np.array_equal(env.observation_space.low, np.array(low, dtype=np.float32))
    assert np.array_equal(env.observation_space.high, np.array(high, dtype=np.float32))


def test_a_new_feature_is_one_declaration(monkeypatch):
    """An opt-in feature appended to the table gets its bounds, its column and its docstring row from
    that one entry (its cfg slot ``CF_OBS_<NAME>`` is derived from the same entry at import)."""
    extra = schema.ObsFeature("grip_left", "observe_grip", 2, -2.0, 4.0, "grip left on each axle")
    monkeypatch.setattr(schema, "OBSERVATION", schema.OBSERVATION + (extra,))
    layout = schema.observation_layout({"observe_grip": True}, 3, 0)
    assert layout["grip_left"] == (schema.N_BASE_OBS + 3, 2)
    low, high = schema.observation_bounds({"observe_grip": True}, 3, 0)
    assert list(low[-2:]) == [-2.0, -2.0] and list(high[-2:]) == [4.0, 4.0]
    assert re.search(r"\| opt \| grip left on each axle \(``observe_grip``\) \| −2 \| 4 \|",
                     schema.observation_table())
