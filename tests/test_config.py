"""The one config contract (issue 7 §3): ``LapConfig`` is a validated model.

Unknown keys are refused with their name and the allowed ones, types are strict (no bool as a
number, no string numbers), every number has a stated range, the cross-field rules (sub-step
length, laps on an open track, preview bounds) hold before any QSS solve, and every env
constructor takes the same explicit keyword arguments with the same defaults.
"""

from __future__ import annotations

import inspect
import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fs_lap_env.envs.lap import FSLapDiscreteEnv, FSLapEnv
from fs_lap_env.envs.sb3 import FSLapSB3VecEnv
from fs_lap_env.envs.vector import FSLapVectorEnv
from fs_lap_env.errors import InputError
from fs_lap_env.sim.endurance import ALLOWED as ENDURANCE_ALLOWED
from fs_lap_env.sim.endurance import EnduranceConfig
from fs_lap_env.sim.engine import ALLOWED, DEFAULT_DT_S, SUBSTEP_MAX_S, LapConfig, LapEngine, lap_inputs
from fs_lap_env.sim.settings import StrictSettings

ENV_CLASSES = [FSLapEnv, FSLapDiscreteEnv, FSLapVectorEnv, FSLapSB3VecEnv]


def refused(match: str | None = None, **settings):
    with pytest.raises(InputError, match=match) as info:
        LapConfig(**settings)
    message = str(info.value)
    assert "\n" not in message and "Traceback" not in message
    return message


def test_field_names_are_the_allowed_keys():
    names = LapConfig.field_names()
    assert names[:3] == ("track", "vehicle", "dt_s")
    assert set(names) == set(ALLOWED)
    assert LapConfig(**{name: getattr(LapConfig(), name) for name in names}) == LapConfig()


def test_unknown_key_named_with_the_allowed_ones():
    message = refused(overspeeed="penalty")
    assert "'overspeeed' is unknown" in message
    for name in LapConfig.field_names():
        assert name in message


@pytest.mark.parametrize("field, value", [
    ("laps", True), ("substeps", True), ("laps", 2.0), ("substeps", "2"), ("dt_s", "0.05"),
    ("dt_s", True), ("overspeed_weight", "2"), ("random_start", 1), ("observe_lap_fraction", "yes"),
    ("preview_m", "5, 10"), ("preview_m", [5.0, "10"]), ("random_start_speed", (0.5, True)),
    ("track", 3), ("vehicle", None), ("start", "rolling"), ("overspeed", "ignore"),
])
def test_strict_types(field, value):
    message = refused(**{field: value})
    assert f"'{field}'" in message and ALLOWED[field] in message


@pytest.mark.parametrize("field, value", [
    ("dt_s", 0.0), ("dt_s", 1e-4), ("dt_s", 0.21), ("dt_s", 1.0), ("dt_s", math.nan), ("dt_s", math.inf),
    ("substeps", 0), ("substeps", 101), ("laps", 0), ("laps", 101),
    ("time_limit_factor", 1.0), ("time_limit_factor", math.inf), ("time_limit_factor", 100.5),
    ("overspeed_tolerance", -0.1), ("overspeed_tolerance", 0.6), ("overspeed_weight", math.inf),
    ("overspeed_weight", -1.0), ("crash_penalty_s", math.nan), ("stall_fraction", 1.0),
    ("action_gain", 0.5), ("action_gain", 11.0), ("slide_loss", -0.1), ("qss_resolution_m", 1e-9),
    ("qss_resolution_m", 1000.0), ("preview_m", ()), ("preview_m", tuple(range(1, 66))),
])
def test_ranges_stated_in_the_error(field, value):
    message = refused(**{field: value})
    assert message.startswith(f"FSLap argument '{field}'") and ALLOWED[field] in message


@pytest.mark.parametrize("settings_, match", [
    ({"dt_s": 0.2, "substeps": 1}, "sub-step is longer than 0.1 s"),
    ({"preview_m": (5.0, 2.0)}, "preview_m"),
    ({"preview_m": (0.0, 2.0)}, "preview_m"),
    ({"preview_m": (1.0, 1e15)}, "preview_m"),
    ({"preview_m": (1.0, 1000.5)}, "preview_m"),
    ({"random_start_speed": (1.0, 0.5)}, "random_start_speed"),
    ({"random_start_speed": (0.5, 1.6)}, "random_start_speed"),
])
def test_cross_field_rules(settings_, match):
    refused(match=match, **settings_)


@pytest.mark.parametrize("settings_, match", [
    ({"track": "acceleration", "laps": 2}, "open run"),
    ({"track": "no_such_track"}, "unknown track"),
    ({"vehicle": "no_such_car"}, "unknown vehicle"),
])
def test_the_config_holds_names_and_the_engine_resolves_them(settings_, match):
    """A config is what the user gave, validated; loading tracks and vehicles (and the rules that
    need them) is the engine's, before any QSS solve, in one line."""
    config = LapConfig(**settings_)
    for name, value in settings_.items():
        assert getattr(config, name) == value
    with pytest.raises(InputError, match=match) as info:
        lap_inputs(config)
    assert "\n" not in str(info.value)
    with pytest.raises(InputError, match=match):
        LapEngine(config)


def test_cross_field_rules_come_before_the_qss_solve(monkeypatch):
    def no_solve(*args, **kwargs):
        raise AssertionError("the QSS was solved for a bad config")

    import fs_lap_env.sim.packing as packing_module  # the QSS solve of every track is there

    packing_module.clear_cache()
    monkeypatch.setattr(packing_module, "solve_qss", no_solve)
    bad_configs = ({"track": "acceleration", "laps": 3}, {"preview_m": (1.0, 1e15)},
                   {"dt_s": 0.2, "substeps": 1}, {"track": ["skidpad", "acceleration"], "laps": 2})
    for bad in bad_configs:
        with pytest.raises(InputError):
            LapEngine(LapConfig(**bad))


def test_several_errors_on_one_line():
    message = refused(dt_s=-1.0, laps=0)
    assert "'dt_s'" in message and "'laps'" in message


def test_numpy_scalars_lists_and_ints_accepted():
    cfg = LapConfig(laps=np.int64(2), dt_s=np.float32(0.05), preview_m=[5, 10.0], action_gain=2,
                    random_start_speed=np.array([0.5, 0.9]), observe_lap_fraction=np.bool_(True))
    assert cfg.laps == 2 and type(cfg.laps) is int
    assert cfg.preview_m == (5.0, 10.0) and cfg.action_gain == 2.0
    assert cfg.random_start_speed == (0.5, 0.9) and cfg.observe_lap_fraction is True


@settings(max_examples=40, deadline=None)
@given(last=st.floats(min_value=1.0, max_value=1e300), points=st.integers(1, 80))
def test_preview_bounded_so_reset_returns(last, points):
    """Any preview is either refused or bounded (≤ 1000 m, ≤ 64 points): reset returns at once."""
    preview = tuple(np.linspace(last / points, last, points))
    try:
        env = FSLapEnv(track="skidpad", preview_m=preview)
    except InputError as exc:
        assert last > 1000.0 or points > 64 or len(set(preview)) < points, exc
        return
    t0 = time.perf_counter()
    obs, _ = env.reset(seed=0)
    env.step([1.0])
    assert time.perf_counter() - t0 < 0.5
    assert obs in env.observation_space


@pytest.mark.parametrize("cls", ENV_CLASSES)
def test_constructors_take_the_config_as_explicit_keywords(cls):
    for params in (inspect.signature(cls.__init__).parameters, inspect.signature(cls).parameters):
        for name, field in LapConfig.model_fields.items():
            assert name in params, (cls.__name__, name)
            assert params[name].kind is inspect.Parameter.KEYWORD_ONLY
            assert params[name].default == field.default, (cls.__name__, name)
        assert not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
    with pytest.raises(InputError, match="'overspeeed' is unknown"):
        cls(overspeeed="penalty")
    with pytest.raises(InputError, match="'laps'"):
        cls(laps=True)


OWN_ARGUMENTS = {FSLapEnv: ["render_mode"], FSLapDiscreteEnv: ["render_mode", "levels"],
                 FSLapVectorEnv: ["num_envs", "render_mode"], FSLapSB3VecEnv: ["num_envs", "seed"]}


@pytest.mark.parametrize("cls", ENV_CLASSES)
def test_help_shows_every_setting_with_its_default_after_the_own_arguments(cls):
    """The settings are declared once (LapConfig); each front end's signature is its own arguments,
    still explicit and first, then every setting with its default, as ``help()`` prints it."""
    import pydoc

    params = list(inspect.signature(cls).parameters.values())
    own = OWN_ARGUMENTS[cls]
    assert [p.name for p in params] == own + list(LapConfig.field_names())
    assert all(p.kind is inspect.Parameter.POSITIONAL_OR_KEYWORD for p in params[:len(own)])
    text = pydoc.render_doc(cls, renderer=pydoc.plaintext)
    for name, field in LapConfig.model_fields.items():
        assert f"{name}: " in text, name
        assert f" = {field.default!r}" in text, name
    assert f"dt_s: float = {DEFAULT_DT_S}" in text and "Annotated" not in text


def test_both_configs_share_one_strict_base():
    assert issubclass(LapConfig, StrictSettings) and issubclass(EnduranceConfig, StrictSettings)
    for cls, label in ((LapConfig, "FSLap"), (EnduranceConfig, "FSEndurance")):
        with pytest.raises(InputError) as info:
            cls(dt_s=True, bogus=1)
        message = str(info.value)
        assert "\n" not in message
        assert f"{label} argument 'bogus' is unknown (allowed: {', '.join(cls.field_names())})" in message
        assert f"{label} argument 'dt_s': True is not allowed ({cls.allowed('dt_s')})" in message
    # the endurance takes the FSLap engine's step and its limits
    assert EnduranceConfig().dt_s == LapConfig().dt_s == DEFAULT_DT_S
    assert EnduranceConfig.model_fields["dt_s"].metadata == LapConfig.model_fields["dt_s"].metadata
    with pytest.raises(InputError, match=f"sub-step is longer than {SUBSTEP_MAX_S} s"):
        EnduranceConfig(dt_s=0.2, substeps=1)


def _declared_bounds(field) -> list[float]:
    import annotated_types as at

    out = []
    for m in field.metadata:
        for cls, attr in ((at.Ge, "ge"), (at.Gt, "gt"), (at.Le, "le"), (at.Lt, "lt")):
            if isinstance(m, cls):
                out.append(getattr(m, attr))
    return out


@pytest.mark.parametrize("cls, allowed", [(LapConfig, ALLOWED), (EnduranceConfig, ENDURANCE_ALLOWED)])
def test_the_allowed_text_is_generated_from_the_fields(cls, allowed):
    """Every setting's allowed text comes from its declaration: each bound it declares, stated with
    the field's unit, and its values (a Literal's names, True or False)."""
    assert allowed == cls.allowed_settings() and list(allowed) == list(cls.field_names())
    for name, field in cls.model_fields.items():
        text = allowed[name]
        for bound in _declared_bounds(field):
            shown = f"{bound:g}".replace("e+0", "e")
            assert shown in text, (name, bound, text)
        unit = (field.json_schema_extra or {}).get("unit")
        if unit:
            assert unit in text, (name, text)
        if field.annotation is bool:
            assert text.startswith("True or False"), (name, text)
        assert cls.meaning(name), f"{name} has no meaning declared"


def test_a_changed_bound_changes_the_error(monkeypatch):
    """The error states the bound the field declares (no second copy to keep equal)."""
    import pydantic

    class Narrow(StrictSettings):
        label = "Narrow"
        width_m: float = pydantic.Field(1.0, ge=0.5, le=2.5, description="a width",
                                        json_schema_extra={"unit": "m"})

    with pytest.raises(InputError) as info:
        Narrow(width_m=3.0)
    assert str(info.value) == "Narrow argument 'width_m': 3.0 is not allowed (a number 0.5 ≤ width_m ≤ 2.5 m)"


def test_gym_make_passes_settings_through_the_one_declaration():
    import gymnasium as gym

    env = gym.make("FSLap-v0", track="skidpad", dt_s=0.1, braking_lookahead=True)
    assert env.unwrapped.engine.config.dt_s == 0.1 and env.unwrapped.engine.config.braking_lookahead
    with pytest.raises(InputError, match="'overspeeed' is unknown"):
        gym.make("FSLap-v0", track="skidpad", overspeeed="penalty")
    env.close()


def test_the_env_manuals_settings_table_is_the_configs():
    """The docstrings' argument tables are generated from the same declaration (one row a setting,
    its default, meaning and allowed values), so help() cannot drift from the config."""
    from fs_lap_env.envs.endurance import FSEnduranceEnv

    for env_cls, config in ((FSLapEnv, LapConfig), (FSEnduranceEnv, EnduranceConfig)):
        doc = env_cls.__doc__
        assert "<settings table>" not in doc
        table = doc[doc.index("| Argument | Default | Meaning | Allowed |"):].split("\n\n")[0].splitlines()
        for name in config.field_names():
            row = next(line.strip() for line in table if line.strip().startswith(f"| {name} |"))
            assert row.endswith(f"| {config.meaning(name)} | {config.allowed(name)} |"), row
    assert '| render_mode | None | "rgb_array" or "human" | |' in FSLapEnv.__doc__


def test_the_endurance_fronts_show_their_settings_too():
    from fs_lap_env.envs.endurance import FSEnduranceEnv, FSEnduranceSB3VecEnv, FSEnduranceVectorEnv

    own = {FSEnduranceEnv: ["render_mode"], FSEnduranceVectorEnv: ["num_envs", "render_mode"],
           FSEnduranceSB3VecEnv: ["num_envs", "seed"]}
    for cls, names in own.items():
        params = inspect.signature(cls).parameters
        assert list(params) == names + list(EnduranceConfig.field_names()), cls.__name__
        for name, field in EnduranceConfig.model_fields.items():
            assert params[name].kind is inspect.Parameter.KEYWORD_ONLY
            assert params[name].default == field.default
        with pytest.raises(InputError, match="FSEndurance argument 'banana' is unknown"):
            cls(banana=1)
