"""Build frozen settings dataclasses from plain mappings (parsed YAML), strictly.

Unknown keys are rejected, every value is type-checked and converted, and every error names the
dotted path of the field and the value, e.g. ``mpc.w_accel[1] = 'x': expected a number``.
Dataclasses validate their own ranges in ``__post_init__`` by raising :class:`ConfigError`.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

from vinespray.errors import ConfigError

T = TypeVar("T")


def _fail(path: str, value: Any, what: str) -> ConfigError:
    return ConfigError(f"{path} = {value!r}: {what}")


def _convert(tp: Any, value: Any, path: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(arg, value, path)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{path}: no type matches")
    if origin is typing.Literal:
        if value not in args:
            raise _fail(path, value, f"expected one of {', '.join(map(repr, args))}")
        return value
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        try:
            return tp(value)
        except ValueError:
            choices = ", ".join(repr(m.value) for m in tp)
            raise _fail(path, value, f"expected one of {choices}") from None
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return from_mapping(tp, value, path=path)
    if tp is bool:
        if not isinstance(value, bool):
            raise _fail(path, value, "expected true or false")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _fail(path, value, "expected an integer")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            if isinstance(value, str) and value.strip().lower() in ("inf", "+inf", "-inf", ".inf"):
                return float(value.replace(".inf", "inf"))
            raise _fail(path, value, "expected a number")
        out = float(value)
        if math.isnan(out):
            raise _fail(path, value, "NaN is not allowed")
        return out
    if tp is str:
        if not isinstance(value, str):
            raise _fail(path, value, "expected a string")
        return value
    if origin is tuple:
        if isinstance(value, str | bytes) or not isinstance(value, list | tuple):
            raise _fail(path, value, "expected a list")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise _fail(path, value, f"expected a list of {len(args)} values")
        return tuple(
            _convert(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    raise TypeError(f"{path}: unsupported field type {tp!r}")  # a programming error, not input


def from_mapping(cls: type[T], data: Any, *, path: str = "") -> T:
    """Build dataclass ``cls`` from ``data``, rejecting unknown keys and wrong types.

    Missing keys take the dataclass defaults. ``path`` prefixes field names in error messages.
    """
    where = path or cls.__name__
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise _fail(where, data, "expected a mapping of fields")
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = [k for k in data if k not in fields]
    if unknown:
        known = ", ".join(sorted(fields))
        key = unknown[0]
        prefix = f"{path}." if path else ""
        raise ConfigError(f"{prefix}{key}: unknown key (known keys: {known})")
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        sub = f"{path}.{name}" if path else name
        kwargs[name] = _convert(hints[name], value, sub)
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        if path and not str(exc).startswith(path):
            raise ConfigError(f"{path}.{exc}") from None
        raise


def to_mapping(obj: Any) -> Any:
    """The inverse of :func:`from_mapping`: plain dicts, lists and numbers (for YAML output)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_mapping(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.init}
    if isinstance(obj, tuple | list):
        return [to_mapping(v) for v in obj]
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, float) and math.isinf(obj):
        return obj
    return obj


def require(condition: bool, field: str, value: Any, what: str) -> None:
    """Raise :class:`ConfigError` naming ``field`` and ``value`` unless ``condition`` holds."""
    if not condition:
        raise _fail(field, value, what)


SEED_RANGE = "an integer 0 to 2**32 - 1"
"""What a random seed may be (numpy's and MuJoCo's generators take 32 bits)."""


def is_seed(value: Any) -> bool:
    """Whether ``value`` is a random seed: an int (not a bool) in ``[0, 2**32)``."""
    return isinstance(value, int) and not isinstance(value, bool) and 0 <= value < 2**32


def require_seed(field: str, value: Any) -> None:
    """Raise :class:`ConfigError` naming ``field`` unless ``value`` :func:`is_seed`."""
    require(is_seed(value), field, value, f"expected {SEED_RANGE}")
