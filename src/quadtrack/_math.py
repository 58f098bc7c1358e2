"""Small compiled helpers shared by the kernels."""

from __future__ import annotations

import math

from numba import njit

TWO_PI = 2.0 * math.pi


@njit(cache=True, inline="always")
def wrap_angle(a):
    """``a`` wrapped to ``[-pi, pi)``."""
    return a - TWO_PI * math.floor((a + math.pi) / TWO_PI)
