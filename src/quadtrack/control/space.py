"""Tuning search spaces, declared by each controller next to its gains.

A :class:`Dim` is one tuned quantity: a field of the gains dataclass, the components it sets
together (x and y share one value, roll and pitch another, as the vehicle is symmetric), its
bounds and whether it is searched on a log scale. Each controller module declares its
``SEARCH_SPACE`` (a tuple of dims); :func:`apply` turns a point of the space into gains (validated
by the gains' own checks) and :func:`point_of` reads the point of given gains.

The bounds of the shipped spaces span a factor of five either way around the stated procedure's
gains (``docs/controllers.md``; Table 2 for RAS-BSC), on a log scale, so that every controller
gets the same relative room; a source's own gains of another bandwidth can lie outside (Lee et
al.'s SE(3) position loop is five times faster than Table 2's). The ESO's bandwidths span 1-25
and 7-175 rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from typing import Any

from quadtrack.errors import InputError

__all__ = ["Dim", "apply", "around", "point_of", "spanning"]


@dataclass(frozen=True)
class Dim:
    """One tuned quantity.

    Attributes
    ----------
    name : str
        As a tuner reports it, e.g. ``"k1.xy"``.
    field : str
        The gains dataclass field it sets.
    components : tuple of int or None
        The components of a vector field set to the same value; ``None`` for a scalar field.
    low, high : float
        Bounds.
    log : bool
        Search on a log scale.
    unit : str
    """

    name: str
    field: str
    components: tuple[int, ...] | None
    low: float
    high: float
    log: bool = True
    unit: str = ""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low < self.high):
            raise ValueError(f"{self.name}: bounds must be finite with low < high")
        if self.log and self.low <= 0:
            raise ValueError(f"{self.name}: a log-scale dimension needs low > 0")


def around(name: str, field: str, components: tuple[int, ...] | None, value: float,
           unit: str = "", factor: float = 5.0) -> Dim:
    """A log-scale dimension from ``value / factor`` to ``value * factor``."""
    return Dim(name, field, components, value / factor, value * factor, True, unit)


def spanning(d: Dim, value: float | None, factor: float = 3.0) -> Dim:
    """``d`` widened (on a log scale) to also span ``value / factor`` to ``value * factor``
    (e.g. PX4's default of the same gain); ``d`` itself where ``value`` is None."""
    if value is None:
        return d
    return Dim(d.name, d.field, d.components, min(d.low, value / factor),
               max(d.high, value * factor), True, d.unit)


def point_of(gains: Any, space: Sequence[Dim]) -> dict[str, float]:
    """The point of ``gains`` in ``space`` (each dim's first component)."""
    out = {}
    for d in space:
        v = getattr(gains, d.field)
        out[d.name] = float(v if d.components is None else v[d.components[0]])
    return out


def apply(gains: Any, space: Sequence[Dim], point: dict[str, float]) -> Any:
    """``gains`` with the values of ``point`` (a mapping from dim name to value) set; dims not
    in ``point`` keep their value. Values outside a dim's bounds are refused."""
    changes: dict[str, Any] = {}
    by_name = {d.name: d for d in space}
    for name, value in point.items():
        d = by_name.get(name)
        if d is None:
            raise InputError("point", name, "is not a dimension of this space: "
                             + ", ".join(by_name))
        if not d.low <= value <= d.high:
            raise InputError(name, value, f"is outside [{d.low:g}, {d.high:g}]")
        if d.components is None:
            changes[d.field] = float(value)
        else:
            vec = list(changes.get(d.field, getattr(gains, d.field)))
            for i in d.components:
                vec[i] = float(value)
            changes[d.field] = tuple(vec)
    return replace(gains, **changes)


def uncovered(gains_cls: type, space: Sequence[Dim], fixed: Sequence[str]) -> list[str]:
    """Fields of ``gains_cls`` (and their components) neither searched nor declared fixed."""
    covered: dict[str, set[int]] = {}
    for d in space:
        covered.setdefault(d.field, set()).update(d.components or (-1,))
    missing = []
    for f in fields(gains_cls):
        if f.name in fixed:
            continue
        if f.name not in covered:
            missing.append(f.name)
            continue
        default = getattr(gains_cls(), f.name)
        if isinstance(default, tuple):
            missing += [f"{f.name}[{i}]" for i in range(len(default))
                        if i not in covered[f.name]]
    return missing
