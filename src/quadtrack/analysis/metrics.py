"""Tracking metrics with explicit, parameterised definitions.

All functions take plain arrays (time ``t`` [s] and a signal sampled at ``t``), so they apply to any
source of data, not only to :class:`~quadtrack.sim.result.SimResult`.

Definitions
-----------
convergence time (Table 3)
    The first time ``t*`` in the window ``[t0, t1]`` after which ``|e(t)| <= band`` for every
    sample up to ``t1``. ``t0`` if the error never leaves the band; ``nan`` if it is outside the
    band at ``t1`` (never converged). Measured from ``t0``.
settling time (the default convergence criterion)
    The convergence time with a band relative to the error itself, as control engineers define
    settling time: ``band = fraction * |e(t0)|`` (2 % by default). An axis whose error grows
    past twice its initial value in the window (such as an axis that starts on the reference)
    uses ``fraction * max |e|`` over the window instead.
peak-to-peak (Table 4)
    ``max e - min e`` over the window.
RMSE, maximum error
    ``sqrt(mean e^2)`` and ``max |e|`` over the window (samples weighted equally; the engine
    samples uniformly).
saturated fraction
    Fraction of the control instants in the window at which the applied input differs from the
    commanded one, per channel.
control effort
    ``integral of u(t)^2 dt`` over the window per channel, with ``u`` held over each sample
    interval (zero-order hold, exact for the engine's piecewise-constant inputs).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "control_effort",
    "convergence_time",
    "max_abs_error",
    "peak_to_peak",
    "rmse",
    "saturated_fraction",
    "settling_band",
    "settling_time",
    "window_mask",
]


def window_mask(t: np.ndarray, window: tuple[float, float] | None) -> np.ndarray:
    """Boolean mask of the samples with ``window[0] <= t <= window[1]`` (all if ``None``)."""
    t = np.asarray(t, dtype=float)
    if window is None:
        return np.ones(t.shape, dtype=bool)
    t0, t1 = window
    return (t >= t0 - 1e-9) & (t <= t1 + 1e-9)


def convergence_time(t, e, band: float, window: tuple[float, float] | None = None) -> float:
    """First time after which ``|e| <= band`` until the end of ``window``, measured from its start.

    Parameters
    ----------
    t, e : array_like
        Time [s] and error samples.
    band : float
        Half-width of the band (same unit as ``e``).
    window : (t0, t1), optional
        Interval considered; the whole record if omitted.

    Returns
    -------
    float
        Seconds from ``t0``; ``0`` if ``e`` never leaves the band, ``nan`` if it is outside the
        band at the last sample of the window.
    """
    if not band > 0:
        raise ValueError(f"band must be > 0, got {band!r}")
    m = window_mask(t, window)
    tw = np.asarray(t, dtype=float)[m]
    ew = np.abs(np.asarray(e, dtype=float)[m])
    if tw.size == 0:
        return math.nan
    return _settled_after(tw, ew, band)


def _settled_after(tw: np.ndarray, ew: np.ndarray, band: float) -> float:
    """Seconds from ``tw[0]`` to the first sample after the last one outside ``|e| <= band``."""
    outside = np.flatnonzero(~(ew <= band))  # nan counts as outside
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == tw.size - 1:
        return math.nan
    return float(tw[last + 1] - tw[0])


def settling_band(e0: float, peak: float, fraction: float) -> float:
    """Band of :func:`settling_time`: ``fraction |e0|``, or ``fraction peak`` if ``peak > 2 |e0|``.

    Parameters
    ----------
    e0 : float
        ``|e|`` at the first sample of the window.
    peak : float
        ``max |e|`` over the window.
    fraction : float
        Relative band, e.g. 0.02.
    """
    scale = abs(e0) if not peak > 2.0 * abs(e0) else peak
    return fraction * scale


def settling_time(t, e, fraction: float = 0.02, window: tuple[float, float] | None = None
                  ) -> float:
    """Settling time: :func:`convergence_time` with the band of :func:`settling_band`.

    Parameters
    ----------
    t, e : array_like
        Time [s] and error samples.
    fraction : float
        Band relative to the initial error (or to the peak, see :func:`settling_band`).
    window : (t0, t1), optional

    Returns
    -------
    float
        Seconds from ``t0``; ``0`` if ``e`` never leaves the band (an error that is zero
        throughout); ``nan`` if it is outside the band at the end of the window.
    """
    if not 0 < fraction < 1:
        raise ValueError(f"fraction must be in (0, 1), got {fraction!r}")
    m = window_mask(t, window)
    ew = np.abs(np.asarray(e, dtype=float)[m])
    if ew.size == 0:
        return math.nan
    band = settling_band(float(ew[0]), float(np.max(ew)), fraction)
    return _settled_after(np.asarray(t, dtype=float)[m], ew, band)


def peak_to_peak(t, e, window: tuple[float, float] | None = None) -> float:
    """``max e - min e`` over ``window``.

    Parameters
    ----------
    t, e : array_like
        Time [s] and error samples.
    window : (t0, t1), optional
    """
    ew = np.asarray(e, dtype=float)[window_mask(t, window)]
    return float(np.max(ew) - np.min(ew)) if ew.size else math.nan


def rmse(t, e, window: tuple[float, float] | None = None) -> float:
    """Root-mean-square of ``e`` over ``window``.

    Parameters
    ----------
    t, e : array_like
        Time [s] and error samples.
    window : (t0, t1), optional
    """
    ew = np.asarray(e, dtype=float)[window_mask(t, window)]
    return float(np.sqrt(np.mean(ew * ew))) if ew.size else math.nan


def max_abs_error(t, e, window: tuple[float, float] | None = None) -> float:
    """``max |e|`` over ``window``.

    Parameters
    ----------
    t, e : array_like
        Time [s] and error samples.
    window : (t0, t1), optional
    """
    ew = np.asarray(e, dtype=float)[window_mask(t, window)]
    return float(np.max(np.abs(ew))) if ew.size else math.nan


def saturated_fraction(t, commanded, applied, window: tuple[float, float] | None = None
                       ) -> np.ndarray:
    """Per channel, the fraction of instants in ``window`` where ``applied != commanded``.

    Parameters
    ----------
    t : array_like, shape (n,)
    commanded, applied : array_like, shape (n, channels)
    window : (t0, t1), optional
    """
    m = window_mask(t, window)
    c = np.asarray(commanded, dtype=float)[m]
    a = np.asarray(applied, dtype=float)[m]
    if c.shape[0] == 0:
        return np.full(c.shape[1:], math.nan)
    return np.mean(c != a, axis=0)


def control_effort(t, u, window: tuple[float, float] | None = None) -> np.ndarray:
    """Per channel, ``integral u^2 dt`` over ``window`` with ``u`` held between samples.

    Parameters
    ----------
    t : array_like, shape (n,)
    u : array_like, shape (n, channels)
    window : (t0, t1), optional
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    m = window_mask(t, window)
    tw, uw = t[m], u[m]
    if tw.size < 2:
        return np.zeros(u.shape[1:])
    dt = np.diff(tw)
    return np.sum(uw[:-1] ** 2 * dt[:, None], axis=0)
