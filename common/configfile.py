"""Config objects as data: frozen dataclasses to plain dicts and JSON files, and back.

A process's settings are one frozen dataclass (nested dataclasses, paths, tuples, Literals and
optional values inside), validated in its own ``__post_init__``. :func:`write_config` writes it
as JSON; :func:`read_config` reads it back into an equal object. Reading checks every field's
type (with dacite: unknown or missing fields, a string where a number belongs, a Literal's
choices) and then runs the dataclasses' own validation, so a bad value anywhere in the file is
a :class:`~rampnet.common.errors.ConfigError` naming the file, the field and the value.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import os
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import dacite

from rampnet.common.errors import ConfigError

__all__ = ["config_from_dict", "config_to_dict", "default_of", "read_config", "write_config"]

T = TypeVar("T")


class _Refused:
    """A value a type hook refuses: it fails dacite's type check and shows as itself."""

    def __init__(self, value: Any) -> None:
        self.value = value

    def __repr__(self) -> str:
        return repr(self.value)


def _as_float(value: Any) -> Any:
    # A JSON or hand-written 1 for a float field is 1.0; true or false is no number.
    if isinstance(value, bool):
        return _Refused(value)
    return float(value) if isinstance(value, int) else value


_DACITE = dacite.Config(cast=[Path, tuple, enum.Enum], strict=True, type_hooks={float: _as_float})


def _plain(value: Any) -> Any:
    """What JSON cannot hold as it is: paths as text, enums as their values, numpy scalars."""
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, enum.Enum):
        return value.value
    if hasattr(value, "item"):
        return value.item()
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} {value!r} has no JSON form")


def config_to_dict(config: Any) -> dict[str, Any]:
    """A config dataclass as a JSON-ready dict (nested dataclasses as dicts, tuples as lists)."""
    if not dataclasses.is_dataclass(config) or isinstance(config, type):
        raise TypeError(f"not a dataclass instance: {config!r}")
    result: dict[str, Any] = json.loads(json.dumps(dataclasses.asdict(config), default=_plain))
    return result


def _describe(tp: Any) -> str:
    if typing.get_origin(tp) is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def config_from_dict(cls: type[T], data: Mapping[str, Any], *, what: str | None = None) -> T:
    """Build config dataclass ``cls`` from plain data, checking types and values.

    Parameters
    ----------
    cls : dataclass type
    data : mapping
        As :func:`config_to_dict` gives (fields left out take their defaults).
    what : str, optional
        What the data is, for error messages (default: the class name).

    Raises
    ------
    ConfigError
        Naming the field and its value: unknown or missing field, wrong type, or a value the
        dataclass's own validation refuses.
    """
    where = what or cls.__name__
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected an object of fields, got {type(data).__name__}")
    try:
        return dacite.from_dict(cls, dict(data), config=_DACITE)
    except dacite.UnexpectedDataError as exc:
        raise ConfigError(f"{where}: unknown field(s) {sorted(exc.keys)}") from None
    except dacite.MissingValueError as exc:
        raise ConfigError(f"{where}: field {exc.field_path!r} is missing") from None
    except dacite.WrongTypeError as exc:
        raise ConfigError(f"{where}: field {exc.field_path!r} = {exc.value!r} is not "
                          f"{_describe(exc.field_type)}") from None  # fmt: skip
    except dacite.DaciteError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from exc
    except (TypeError, ValueError) as exc:  # a cast that failed, e.g. tuple(5)
        raise ConfigError(f"{where}: {exc}") from exc


def write_config(path: str | Path, config: Any) -> Path:
    """Write ``config`` (a dataclass) to ``path`` as JSON, atomically; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(config_to_dict(config), indent=1) + "\n", encoding="utf-8")
    os.replace(tmp, path)
    return path


def read_config(path: str | Path, cls: type[T]) -> T:
    """Read a config file written by :func:`write_config` (or by hand) into ``cls``.

    Raises
    ------
    ConfigError
        If the file is missing or not JSON, or a field is unknown, missing or invalid (the
        message names the file, the field and the value).
    """
    what = f"{cls.__name__} file {str(path)!r}"
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{what}: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{what}: not JSON: {exc}") from None
    return config_from_dict(cls, data, what=what)


def default_of(cls: type, name: str) -> Any:
    """The default of field ``name`` of dataclass ``cls`` (e.g. for an argparse default).

    Raises
    ------
    KeyError
        If ``cls`` has no such field or it has no default.
    """
    for f in dataclasses.fields(cls):
        if f.name == name:
            if f.default is not dataclasses.MISSING:
                return f.default
            if f.default_factory is not dataclasses.MISSING:
                return f.default_factory()
            raise KeyError(f"{cls.__name__}.{name} has no default")
    raise KeyError(f"{cls.__name__} has no field {name!r}")
