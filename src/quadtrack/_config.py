"""Build frozen parameter dataclasses from plain mappings (TOML tables, ``--set`` overrides).

Unknown keys are rejected by name, nested dataclass fields are built recursively, and every
validation error is re-raised with the full dotted path of the field.
"""

from __future__ import annotations

import dataclasses
import functools
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

from quadtrack.errors import InputError

T = TypeVar("T")


def build(cls: type[T], data: Mapping[str, Any] | None, path: str = "") -> T:
    """Return ``cls(**data)`` with nested dataclasses built from nested mappings.

    Parameters
    ----------
    cls : type
        A dataclass type whose ``__post_init__`` validates its fields.
    data : mapping or None
        Field values; missing fields take their defaults.
    path : str
        Dotted prefix used in error messages (``"vehicle"`` gives ``vehicle.mass``).
    """
    data = {} if data is None else data
    if not isinstance(data, Mapping):
        raise InputError(path or cls.__name__, data, "must be a table of key = value pairs")
    fields, hints = _schema(cls)
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        where = f"{path}.{key}" if path else str(key)
        if key not in fields:
            raise InputError(where, value, "unknown key; expected one of " + ", ".join(fields))
        hint = hints.get(key)
        sub = _dataclass_of(hint)
        if sub is not None and isinstance(value, Mapping):
            value = build(sub, value, where)
        elif sub is not None and _is_tuple_of(hint) and isinstance(value, list | tuple):
            value = tuple(build(sub, item, f"{where}[{i}]") if isinstance(item, Mapping)
                          else item for i, item in enumerate(value))
        kwargs[key] = value
    try:
        return cls(**kwargs)
    except InputError as err:
        raise err.within(path) if path else err from None


@functools.cache
def _schema(cls: type) -> tuple[dict[str, Any], dict[str, Any]]:
    return ({f.name: f for f in dataclasses.fields(cls) if f.init}, typing.get_type_hints(cls))


def _is_tuple_of(hint: Any) -> bool:
    return typing.get_origin(hint) is tuple


def _dataclass_of(hint: Any) -> type | None:
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return hint
    for arg in typing.get_args(hint):
        if isinstance(arg, type) and dataclasses.is_dataclass(arg):
            return arg
    return None


def to_dict(obj: Any) -> Any:
    """Plain-data (JSON/TOML-friendly) view of a dataclass tree."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [to_dict(v) for v in obj]
    return obj


def set_path(data: dict[str, Any], dotted: str, value: Any) -> None:
    """Set ``data[a][b][c] = value`` for ``dotted == "a.b.c"``, creating tables on the way."""
    keys = dotted.split(".")
    node = data
    for k in keys[:-1]:
        nxt = node.setdefault(k, {})
        if not isinstance(nxt, dict):
            raise InputError(dotted, value, f"{k!r} is not a table")
        node = nxt
    node[keys[-1]] = value
