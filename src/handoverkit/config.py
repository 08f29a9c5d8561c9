"""Configuration files: TOML into the same frozen dataclasses the API uses.

A scenario is configured by :class:`handoverkit.scenario.ScenarioConfig`;
every field (nested dataclasses included) can be overridden from a TOML file
whose tables mirror the dataclass fields::

    seed = 3
    object = "hammer"

    [sensors.ft]
    noise_std = [0.1, 0.1, 0.1, 0.004, 0.004, 0.004]

Unknown keys are errors that list the valid ones, so a typo never silently
does nothing.
"""

from __future__ import annotations

import dataclasses
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

from handoverkit.errors import ConfigError, FileFormatError, MissingFileError

T = TypeVar("T")


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file into a dict with clear errors for missing or bad files."""
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"config file {str(path)!r} does not exist")
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise FileFormatError(f"config file {str(path)!r} is not valid TOML: {exc}") from None


def _is_dataclass_type(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def _convert(value: Any, tp: Any, where: str) -> Any:
    """Convert a TOML value to the field type where that is unambiguous."""
    origin = typing.get_origin(tp)
    if _is_dataclass_type(tp) and isinstance(value, dict):
        return replace_from_dict(tp(), value, where)
    if origin in (typing.Union, types.UnionType):
        for arg in typing.get_args(tp):
            if _is_dataclass_type(arg) and isinstance(value, dict):
                return replace_from_dict(arg(), value, where)
        if isinstance(value, list):
            return tuple(value)
        return value
    if origin is tuple or tp is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected an array, got {value!r}")
        return tuple(value)
    if tp is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if tp in (int, float, str, bool) and not isinstance(value, tp):
        raise ConfigError(f"{where}: expected {tp.__name__}, got {value!r}")
    return value


def replace_from_dict(obj: T, overrides: dict[str, Any], where: str = "config") -> T:
    """Return a copy of the dataclass ``obj`` with ``overrides`` applied (recursively).

    Raises:
        ConfigError: for an unknown key (the message lists the valid keys) or a
            value of the wrong kind; the dataclass's own validation runs too.
    """
    if not dataclasses.is_dataclass(obj) or isinstance(obj, type):
        raise ConfigError(f"{where}: expected a dataclass instance to override")
    fields = {f.name: f for f in dataclasses.fields(obj) if f.init}
    hints = typing.get_type_hints(type(obj))
    changes: dict[str, Any] = {}
    for key, value in overrides.items():
        name = key.replace("-", "_")
        if name not in fields:
            raise ConfigError(f"{where}: unknown key {key!r}; valid keys are {sorted(fields)}")
        current = getattr(obj, name)
        sub_where = f"{where}.{key}"
        if dataclasses.is_dataclass(current) and isinstance(value, dict):
            changes[name] = replace_from_dict(current, value, sub_where)
        elif isinstance(current, dict) and isinstance(value, dict):
            merged = dict(current)
            merged.update(value)
            changes[name] = merged
        else:
            changes[name] = _convert(value, hints.get(name, Any), sub_where)
    try:
        return dataclasses.replace(obj, **changes)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{where}: {exc}") from None


def to_dict(obj: Any) -> Any:
    """A dataclass (nested) as plain TOML/JSON-friendly values."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {str(k): to_dict(v) for k, v in obj.items()}
    if hasattr(obj, "tolist"):
        return obj.tolist()
    return obj
