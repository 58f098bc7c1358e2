"""Ready-made trajectories (all with analytic derivatives) and the trajectory table of scenarios."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from quadtrack import _validate as v
from quadtrack._config import build
from quadtrack.errors import InputError
from quadtrack.reference.min_snap import MinSnapTrajectory
from quadtrack.reference.trajectory import SinusoidalTrajectory

__all__ = ["TRAJECTORY_KINDS", "circle", "figure_eight", "helix", "trajectory_from_dict"]


def circle(radius: float = 5.0, period: float = 30.0, center=(0.0, 0.0, 2.0),
           heading: float = 0.0) -> SinusoidalTrajectory:
    """Horizontal circle starting at ``center + (radius, 0, 0)``, counter-clockwise.

    Parameters
    ----------
    radius : float
        [m].
    period : float
        Time per revolution [s].
    center : tuple of 3 floats
        [m].
    heading : float
        Constant ``psi_d`` [rad].
    """
    return helix(radius, period, center, 0.0, heading)


def helix(radius: float = 5.0, period: float = 30.0, center=(0.0, 0.0, 2.0),
          climb_rate: float = 0.1, heading: float = 0.0) -> SinusoidalTrajectory:
    """Circle of ``radius`` climbing at ``climb_rate`` [m/s].

    Parameters
    ----------
    radius, period, center, heading
        As for :func:`circle`.
    climb_rate : float
        Vertical speed [m/s].
    """
    w = 2 * math.pi / v.positive("period", period)
    r = v.positive("radius", radius)
    c = v.vector("center", center, 3)
    return SinusoidalTrajectory(amplitude=(r, r, 0.0), frequency=(w, w, 0.0),
                                phase=(math.pi / 2, 0.0, 0.0), rate=(0.0, 0.0, climb_rate),
                                offset=c, heading=heading)


def figure_eight(size: tuple[float, float] = (6.0, 3.0), period: float = 40.0,
                 center=(0.0, 0.0, 2.0), heading: float = 0.0) -> SinusoidalTrajectory:
    """Lissajous figure-eight ``x = A sin(w t)``, ``y = B sin(2 w t)`` around ``center``.

    Parameters
    ----------
    size : (A, B)
        Half-widths along x and y [m].
    period : float
        Time of one full figure [s].
    center : tuple of 3 floats
        [m].
    heading : float
        Constant ``psi_d`` [rad].
    """
    w = 2 * math.pi / v.positive("period", period)
    a, b = v.vector("size", size, 2, v.positive)
    return SinusoidalTrajectory(amplitude=(a, b, 0.0), frequency=(w, 2 * w, 0.0),
                                phase=(0.0, 0.0, 0.0), rate=(0.0, 0.0, 0.0),
                                offset=v.vector("center", center, 3), heading=heading)


TRAJECTORY_KINDS = ("paper", "sinusoid", "circle", "helix", "figure_eight", "min_snap")


def trajectory_from_dict(data: Mapping[str, Any]):
    """Build a trajectory from a scenario table ``{kind = ..., parameters ...}``.

    Parameters
    ----------
    data : mapping
        ``kind`` is one of ``paper, sinusoid, circle, helix, figure_eight, min_snap``; the other
        keys are the parameters of that kind.
    """
    if not isinstance(data, Mapping):
        raise InputError("trajectory", data, "must be a table")
    data = dict(data)
    kind = data.pop("kind", "sinusoid")
    v.choice("trajectory.kind", kind, TRAJECTORY_KINDS)
    if kind == "paper":
        if data:
            key = next(iter(data))
            raise InputError(f"trajectory.{key}", data[key],
                             "unknown key; the paper trajectory takes no parameters")
        return SinusoidalTrajectory()
    if kind == "sinusoid":
        return build(SinusoidalTrajectory, data, "trajectory")
    if kind == "min_snap":
        return build(MinSnapTrajectory, data, "trajectory")
    fn = {"circle": circle, "helix": helix, "figure_eight": figure_eight}[kind]
    import inspect

    allowed = list(inspect.signature(fn).parameters)
    for key in data:
        if key not in allowed:
            raise InputError(f"trajectory.{key}", data[key],
                             f"unknown key for kind {kind!r}; expected one of "
                             + ", ".join(allowed))
    try:
        return fn(**data)
    except InputError as err:
        raise err.within("trajectory") from None


def trajectory_to_dict(traj) -> dict[str, Any]:
    """The scenario table of ``traj`` (as ``kind = "sinusoid"`` or ``"min_snap"``)."""
    from quadtrack._config import to_dict

    d = to_dict(traj)
    if isinstance(traj, MinSnapTrajectory):
        d["kind"] = "min_snap"
        d["durations"] = list(traj.durations)
    else:
        d["kind"] = "sinusoid"
    return d
