"""Statistics over seeds: bootstrap confidence intervals, CVaR, and failure-rate intervals.

- :func:`bootstrap_ci`: the percentile bootstrap (Efron & Tibshirani, *An Introduction to the
  Bootstrap*, 1993, ch. 13) of a statistic over resamples with replacement, from a seeded
  generator (the same data give the same interval);
- :func:`cvar`: the conditional value at risk of the worst ``alpha`` fraction, the mean of the
  ``ceil(alpha n)`` largest values (Rockafellar & Uryasev 2000; safe-control-gym reports it);
- :func:`wilson`: the Wilson score interval of a proportion (a failure rate), which stays inside
  [0, 1] and is not degenerate at 0 or n failures (Wilson 1927).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

__all__ = ["bootstrap_ci", "cvar", "wilson"]


def bootstrap_ci(values, stat: Callable[[np.ndarray], float] = np.mean, *, level: float = 0.95,
                 n_boot: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    """``(estimate, low, high)``: ``stat`` of ``values`` and its percentile-bootstrap interval.

    Parameters
    ----------
    values : array_like
        Finite samples (nan are dropped); fewer than two give ``(estimate, nan, nan)``.
    stat : callable
        Reduces a 1-D sample to a number (default: the mean).
    level : float
        Coverage of the interval.
    n_boot : int
        Resamples.
    seed : int
        Seed of the resampling generator.
    """
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan, math.nan, math.nan
    est = float(stat(x))
    if x.size < 2:
        return est, math.nan, math.nan
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, x.size, size=(n_boot, x.size))
    if stat is np.mean:
        boots = x[idx].mean(axis=1)
    else:
        boots = np.array([stat(x[i]) for i in idx])
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(boots, [a, 1.0 - a])
    return est, float(lo), float(hi)


def cvar(values, alpha: float = 0.1) -> float:
    """Mean of the worst (largest) ``ceil(alpha n)`` finite values; nan if there are none."""
    x = np.sort(np.asarray(values, dtype=float))
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan
    k = max(1, math.ceil(alpha * x.size))
    return float(x[-k:].mean())


def geomean(values) -> float:
    """Geometric mean of the finite, positive values; nan if there are none."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x) & (x > 0)]
    return float(np.exp(np.log(x).mean())) if x.size else math.nan


def wilson(k: int, n: int, level: float = 0.95) -> tuple[float, float, float]:
    """``(k / n, low, high)``: a proportion and its Wilson score interval."""
    if n <= 0:
        return math.nan, math.nan, math.nan
    from scipy.stats import norm

    z = float(norm.ppf(0.5 + level / 2.0))
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return p, max(0.0, centre - half), min(1.0, centre + half)
