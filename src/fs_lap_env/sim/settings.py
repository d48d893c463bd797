"""The engines' settings: one strict pydantic base, its one-line errors and the allowed-settings text.

Each engine's config (``sim.engine.LapConfig``, ``sim.endurance.EnduranceConfig``) declares every
setting once, with ``setting(default, meaning, unit=…, ge=…, …)``. From that declaration come

* the validation: strict types (no bool for a number, no number written as text), unknown keys
  refused with the allowed ones, every number's range (``StrictSettings``);
* the text of what a setting allows (``StrictSettings.allowed``), generated from the field's type,
  constraints and unit, plus a ``rule`` for what a field's own constraints cannot say (a
  cross-field rule): the one line an ``InputError`` gives names the field, its value and that text;
* the keyword-only parameters of every env constructor that takes the settings (``takes_settings``),
  so ``help()`` and ``inspect.signature`` show each one with its default, written nowhere else.

A config holds what the user gave, validated; naming a track or a vehicle is resolved (files read,
presets loaded) by the engine.
"""

from __future__ import annotations

import inspect
import types
import typing
from collections.abc import Callable
from typing import Any, ClassVar, Literal, TypeVar, Union

import annotated_types
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from pydantic.fields import FieldInfo

from fs_lap_env.errors import InputError

_Init = TypeVar("_Init", bound=Callable[..., None])


def setting(default: Any, meaning: str, *, unit: str = "", rule: str = "", words: str = "",
            none: str = "", **constraints: Any) -> Any:
    """A settings field: its default, what it means (the docs' and ``help``'s text), its unit and
    pydantic ``constraints`` (``ge``, ``gt``, ``le``, ``lt``, ``min_length``, ``max_length``).

    ``words`` replaces the generated description of the allowed values (for a type with no range to
    state, e.g. a track given as a name, a file or a Track); ``rule`` is appended to it (what the
    field's constraints cannot say: a cross-field rule, an order); ``none`` says what None means.
    """
    extra = {key: value for key, value in (("unit", unit), ("rule", rule), ("words", words), ("none", none))
             if value}
    return Field(default, description=meaning, json_schema_extra=extra or None, **constraints)


def _number_text(x: float) -> str:
    """A bound as the error line writes it: 0.001, 100, 1e6."""
    return f"{x:g}".replace("e+0", "e").replace("e+", "e").replace("e-0", "e-")


def _bounds(info: FieldInfo) -> tuple[tuple[str, float] | None, tuple[str, float] | None, int | None,
                                        int | None]:
    """((op, low) or None, (op, high) or None, min length, max length) of a field's constraints."""
    low = high = None
    min_len = max_len = None
    for m in info.metadata:
        if isinstance(m, annotated_types.Ge):
            low = ("≤", m.ge)
        elif isinstance(m, annotated_types.Gt):
            low = ("<", m.gt)
        elif isinstance(m, annotated_types.Le):
            high = ("≤", m.le)
        elif isinstance(m, annotated_types.Lt):
            high = ("<", m.lt)
        elif isinstance(m, annotated_types.MinLen):
            min_len = m.min_length
        elif isinstance(m, annotated_types.MaxLen):
            max_len = m.max_length
    return low, high, min_len, max_len


def _or(items: list[str]) -> str:
    return items[0] if len(items) == 1 else f"{', '.join(items[:-1])} or {items[-1]}"


def _strip_annotated(tp: Any) -> Any:
    return typing.get_args(tp)[0] if typing.get_origin(tp) is typing.Annotated else tp


def _values_text(name: str, tp: Any, info: FieldInfo, unit: str) -> str:
    """The allowed values of type ``tp`` under the field's constraints, in words."""
    tp = _strip_annotated(tp)
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    low, high, min_len, max_len = _bounds(info)
    unit_text = f" {unit}" if unit else ""
    if tp is bool:
        return "True or False"
    if origin is Literal:
        return _or([repr(a) for a in args])
    if tp is int or tp is float:
        kind = "an integer" if tp is int else "a number"
        if tp is int and low and high and low[0] == high[0] == "≤":
            return f"{kind} {low[1]}…{high[1]} (not a bool){unit_text}"
        if low and high:
            return (f"{kind} {_number_text(low[1])} {low[0]} {name} {high[0]} {_number_text(high[1])}"
                    f"{unit_text}")
        if low:
            return f"{kind} {'≥' if low[0] == '≤' else '>'} {_number_text(low[1])}{unit_text}"
        if high:
            return f"{kind} {high[0]} {_number_text(high[1])}{unit_text}"
        return f"{kind}{unit_text}"
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            count = f"{min_len}…{max_len}" if min_len is not None and max_len is not None else "any number of"
            return f"{count} numbers{unit_text}"
        kinds = {_strip_annotated(a) for a in args}
        noun = "integers" if kinds == {int} else "numbers"
        if len(args) == 2:
            return f"two {noun} (low, high){unit_text}"
        return f"{len(args)} {noun}{unit_text}"
    return getattr(tp, "__name__", str(tp))


def allowed_text(name: str, info: FieldInfo) -> str:
    """What the setting ``name`` allows, in words: generated from its type, constraints and unit
    (or its ``words``), with its ``rule``."""
    extra = info.json_schema_extra if isinstance(info.json_schema_extra, dict) else {}
    tp = info.annotation
    args = typing.get_args(tp)
    optional = typing.get_origin(tp) in (Union, types.UnionType) and type(None) in args
    if extra.get("words"):
        text = str(extra["words"])
    else:
        inner = tp
        if optional:
            rest = [a for a in args if a is not type(None)]
            inner = rest[0] if len(rest) == 1 else Union[tuple(rest)]
        text = _values_text(name, inner, info, str(extra.get("unit", "")))
        if optional:
            none = f"None ({extra['none']})" if extra.get("none") else "None"
            literal = typing.get_args(inner) if typing.get_origin(inner) is Literal else None
            text = _or([repr(a) for a in literal] + [none]) if literal else f"{none} or {text}"
    if extra.get("rule"):
        text = f"{text}, {extra['rule']}"
    return text


def shown_type(tp: Any) -> Any:
    """``tp`` without its ``Annotated`` validation metadata, at every depth (for signatures)."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is typing.Annotated:
        return shown_type(args[0])
    if not args or origin is Literal:
        return tp
    inner = tuple(a if a is Ellipsis else shown_type(a) for a in args)
    if origin in (Union, types.UnionType):
        return Union[inner]
    return origin[inner]


def _accepts_tuple(tp: Any) -> bool:
    """True when a field's type is a tuple or a union with one (a list given for it becomes a tuple)."""
    if typing.get_origin(tp) is tuple:
        return True
    return (typing.get_origin(tp) in (Union, types.UnionType)
            and any(_accepts_tuple(a) for a in typing.get_args(tp)))


def _default_text(value: Any) -> str:
    """A default as the settings table shows it: strings quoted, long tuples by their ends."""
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, tuple) and len(value) > 4:
        return f"{value[0]:g} … {value[-1]:g} ({len(value)})"
    return repr(value)


def _plain(value: Any) -> Any:
    return value.item() if isinstance(value, np.generic) else value


class StrictSettings(BaseModel):
    """The strict base of the engines' configs.

    Unknown keys are refused with the allowed ones; types are strict (no bool for a number, no
    string numbers; NumPy scalars are taken as Python numbers, and lists or arrays for a tuple
    field as tuples); every number has its declared range. Any violation raises ``InputError``
    with one line naming each bad field, its value and what it allows (``allowed``), prefixed
    ``"{label} argument"`` (the env's name).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, arbitrary_types_allowed=True)

    #: the env the settings are arguments of, as its error lines name it ("FSLap", "FSEndurance")
    label: ClassVar[str] = "settings"

    def __init__(self, **settings: Any):
        try:
            super().__init__(**settings)
        except ValidationError as exc:
            raise InputError(self.error_line(exc, settings)) from None

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """The allowed keys, in declaration order."""
        return tuple(cls.model_fields)

    @classmethod
    def from_arguments(cls, arguments: dict[str, Any], unknown: dict[str, Any]) -> "StrictSettings":
        """The config of a constructor's explicit arguments (e.g. ``locals()``: its settings are
        picked from them) plus its ``**unknown`` keywords (refused with the allowed names)."""
        return cls(**{name: arguments[name] for name in cls.model_fields if name in arguments}, **unknown)

    @classmethod
    def allowed(cls, name: str) -> str:
        """What the setting ``name`` allows, in words (generated from its declaration)."""
        return allowed_text(name, cls.model_fields[name])

    @classmethod
    def allowed_settings(cls) -> dict[str, str]:
        """Every setting's allowed values in words, in declaration order."""
        return {name: cls.allowed(name) for name in cls.model_fields}

    @classmethod
    def meaning(cls, name: str) -> str:
        """What the setting ``name`` means (its declared description)."""
        return cls.model_fields[name].description or ""

    @classmethod
    def parameters(cls) -> list[inspect.Parameter]:
        """The settings as keyword-only parameters, with their defaults and types (for signatures)."""
        return [inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=field.default,
                                  annotation=shown_type(field.annotation))
                for name, field in cls.model_fields.items()]

    @classmethod
    def settings_table(cls, extra_rows: tuple[tuple[str, str, str], ...] = ()) -> list[str]:
        """The settings as a Markdown table (Argument, Default, Meaning, Allowed), one row per field
        in declaration order, then ``extra_rows`` (name, default, meaning) of a front end's own."""
        rows = ["| Argument | Default | Meaning | Allowed |", "|---|---|---|---|"]
        rows += [f"| {name} | {_default_text(field.default)} | {field.description or ''} | "
                 f"{cls.allowed(name)} |" for name, field in cls.model_fields.items()]
        rows += [f"| {name} | {default} | {meaning} | |" for name, default, meaning in extra_rows]
        return rows

    @classmethod
    def refuse(cls, name: str, value: Any, why: str = "") -> InputError:
        """The one-line error for a bad value of setting ``name`` (``why``: what is wrong, if more
        than the value itself)."""
        what = why or f"{value!r} is not allowed"
        return InputError(f"{cls.label} argument '{name}': {what} (allowed: {cls.allowed(name)})")

    @classmethod
    def error_line(cls, exc: ValidationError, settings: dict[str, Any]) -> str:
        """One line for a ``ValidationError``: each bad field, its value and what it allows."""
        parts = []
        for err in exc.errors():
            loc = err.get("loc", ())
            field = str(loc[0]) if loc else ""
            if err.get("type") == "extra_forbidden":
                parts.append(f"{cls.label} argument '{field}' is unknown "
                             f"(allowed: {', '.join(cls.model_fields)})")
            elif field in cls.model_fields:
                parts.append(f"{cls.label} argument '{field}': {settings.get(field)!r} is not allowed "
                             f"({cls.allowed(field)})")
            else:  # a rule across fields: its own message
                parts.append(str(err.get("msg", "invalid")).removeprefix("Value error, "))
        return "; ".join(dict.fromkeys(parts))

    @model_validator(mode="before")
    @classmethod
    def _plain_python(cls, data: Any) -> Any:
        """NumPy scalars as Python numbers; lists and arrays for the tuple fields as tuples."""
        if not isinstance(data, dict):
            return data
        out = {}
        for key, value in data.items():
            value = _plain(value)
            field = cls.model_fields.get(key)
            if (field is not None and isinstance(value, (list, np.ndarray))
                    and _accepts_tuple(field.annotation)):
                value = tuple(_plain(v) for v in value)
            elif isinstance(value, dict):
                value = {k: _plain(v) for k, v in value.items()}
            out[key] = value
        return out


#: the line of a docstring that ``document_settings`` replaces with the settings table
SETTINGS_TABLE_MARK = "<settings table>"


def document_settings(doc: str | None, config: type[StrictSettings],
                      extra_rows: tuple[tuple[str, str, str], ...] = ()) -> str | None:
    """``doc`` with its ``SETTINGS_TABLE_MARK`` line replaced by ``config.settings_table(extra_rows)``,
    indented as the mark was (``doc`` unchanged without the mark; None under ``python -OO``)."""
    if doc is None:
        return None
    lines = doc.split("\n")
    for k, line in enumerate(lines):
        if line.strip() == SETTINGS_TABLE_MARK:
            indent = line[:len(line) - len(line.lstrip())]
            lines[k:k + 1] = [indent + row for row in config.settings_table(extra_rows)]
            break
    return "\n".join(lines)


def takes_settings(config: type[StrictSettings]) -> Callable[[_Init], _Init]:
    """Decorate an env's ``__init__(self, <its own arguments>, **settings)``: its signature becomes its
    own arguments followed by ``config``'s settings as keyword-only parameters with their defaults
    (what ``help()`` and ``inspect.signature`` show). The settings are declared once, in ``config``;
    ``__init__`` passes ``**settings`` to it, which refuses an unknown name with the allowed ones."""

    def decorate(init: _Init) -> _Init:
        sig = inspect.signature(init)
        own = [p for p in sig.parameters.values() if p.kind is not inspect.Parameter.VAR_KEYWORD]
        init.__signature__ = sig.replace(parameters=[*own, *config.parameters()])  # type: ignore[attr-defined]
        return init

    return decorate
