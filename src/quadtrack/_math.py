"""Small compiled helpers shared by the kernels."""

from __future__ import annotations

import math

from quadtrack._jit import kernel

TWO_PI = 2.0 * math.pi


@kernel(inline=True)
def wrap_angle(a):
    """``a`` wrapped to ``[-pi, pi)``."""
    return a - TWO_PI * math.floor((a + math.pi) / TWO_PI)
