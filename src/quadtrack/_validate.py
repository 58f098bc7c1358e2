"""Small validators used by the frozen parameter dataclasses.

Each returns the value converted to its canonical type (float, tuple of floats) or raises
:class:`~quadtrack.errors.InputError` naming the field and the value.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from quadtrack.errors import InputError


def real(field: str, value: Any) -> float:
    """A finite real number."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        try:
            import numpy as np

            if isinstance(value, np.generic) and np.isrealobj(value):
                value = float(value)
            else:
                raise TypeError
        except TypeError:
            raise InputError(field, value, "must be a real number") from None
    try:
        value = float(value)
    except OverflowError:  # an integer past 1.8e308
        raise InputError(field, value, "is out of the range of a float (|x| < 1.8e308)"
                         ) from None
    if not math.isfinite(value):
        raise InputError(field, value, "must be finite")
    return value


def positive(field: str, value: Any) -> float:
    """A finite number > 0."""
    v = real(field, value)
    if v <= 0.0:
        raise InputError(field, value, "must be > 0")
    return v


def nonnegative(field: str, value: Any) -> float:
    """A finite number >= 0."""
    v = real(field, value)
    if v < 0.0:
        raise InputError(field, value, "must be >= 0")
    return v


def vector(field: str, value: Any, n: int, check=real) -> tuple[float, ...]:
    """A sequence of ``n`` numbers, each passing ``check``; a scalar is broadcast."""
    if isinstance(value, int | float) and not isinstance(value, bool):
        value = [value] * n
    if isinstance(value, str) or not isinstance(value, Sequence):
        try:
            value = list(value)
        except TypeError:
            raise InputError(field, value, f"must be a list of {n} numbers") from None
    if len(value) != n:
        raise InputError(field, list(value), f"must have {n} entries, got {len(value)}")
    out = []
    for i, v in enumerate(value):
        try:
            out.append(check(field, v))
        except InputError as err:
            raise InputError(f"{field}[{i}]", v, err.reason) from None
    return tuple(out)


def positive_int(field: str, value: Any, limit: int = 2**31 - 1) -> int:
    """An integer >= 1 and at most ``limit`` (every count is bounded before any work)."""
    if isinstance(value, bool) or not isinstance(value, int):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise InputError(field, value, "must be an integer >= 1")
    if value < 1:
        raise InputError(field, value, "must be an integer >= 1")
    if value > limit:
        raise InputError(field, value, f"must be at most {limit}")
    return int(value)


def choice(field: str, value: Any, allowed: Sequence[str]) -> str:
    """One of the ``allowed`` strings."""
    if not isinstance(value, str) or value not in allowed:
        raise InputError(field, value, "must be one of " + ", ".join(repr(a) for a in allowed))
    return value
