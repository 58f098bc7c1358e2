"""Build frozen parameter dataclasses from plain mappings (TOML tables, ``--set`` overrides).

Unknown keys are rejected by name, nested dataclass fields are built recursively, and every
validation error is re-raised with the full dotted path of the field.
"""

from __future__ import annotations

import dataclasses
import functools
import json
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
        name = fields[key].name
        hint = hints.get(name)
        sub = _dataclass_of(hint)
        if sub is not None and _is_tuple_of(hint):
            if not isinstance(value, list | tuple):
                raise InputError(where, value, f"must be a list of [[{where}]] tables")
            value = tuple(item if isinstance(item, sub) else build(sub, item, f"{where}[{i}]")
                          for i, item in enumerate(value))
        elif sub is not None and isinstance(value, Mapping):
            value = build(sub, value, where)
        elif sub is not None and not _admits_plain(hint, value):
            raise InputError(where, value, f"must be a [{where}] table")
        kwargs[name] = value
    missing = [n for n, f in fields.items() if f.name not in kwargs
               and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    if missing:
        where = f"{path}.{missing[0]}" if path else missing[0]
        raise InputError(where, None, "is required")
    try:
        return cls(**kwargs)
    except InputError as err:
        raise err.within(path) if path else err from None
    except (TypeError, ValueError, AttributeError, IndexError, KeyError) as err:
        # a validator that did not say which value it rejected: name the table at least
        raise InputError(path or cls.__name__, dict(data), f"invalid ({err})") from None


def _admits_plain(hint: Any, value: Any) -> bool:
    """Whether a field typed ``hint`` (a dataclass, maybe in a union) accepts ``value`` as is:
    an instance of the dataclass, or a value of another member of the union (``None``, ...)."""
    args = typing.get_args(hint) or (hint,)
    for a in args:
        if a is type(None) and value is None:
            return True
        if isinstance(a, type) and isinstance(value, a):
            return True
    return False


@functools.cache
def _schema(cls: type) -> tuple[dict[str, Any], dict[str, Any]]:
    """The fields of ``cls`` by the key a table spells them with (``metadata["key"]``, e.g. a
    controller's name ``RAS-BSC`` for the field ``RAS_BSC``; else the field's name), and its
    type hints."""
    return ({key_of(f): f for f in dataclasses.fields(cls) if f.init},
            typing.get_type_hints(cls))


def key_of(f: dataclasses.Field) -> str:
    """The key a table spells field ``f`` with."""
    return f.metadata.get("key", f.name)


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
        return {key_of(f): to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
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


def toml_value(v: Any) -> str:
    """``v`` (bool, number, string or list of them) as a TOML value."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string is a JSON string
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def toml_table(d: dict, prefix: str, out: list[str]) -> None:
    """Append the TOML lines of table ``d`` (named ``prefix``) to ``out``."""
    scalars = {k: v for k, v in d.items() if not isinstance(v, dict)
               and not (isinstance(v, list) and v and all(isinstance(x, dict) for x in v))}
    for k, v in scalars.items():
        out.append(f"{k} = {toml_value(v)}")
    for k, v in d.items():
        if isinstance(v, dict):
            if not v or any(not isinstance(x, dict) for x in v.values()):
                out += ["", f"[{prefix}{k}]"]  # (a table of tables alone needs no header)
            toml_table(v, f"{prefix}{k}.", out)
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for item in v:
                out += ["", f"[[{prefix}{k}]]"]
                toml_table(item, f"{prefix}{k}.", out)
