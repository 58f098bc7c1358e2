"""Shared setpoint kernels of the cascaded baselines (PID, ADRC): the thrust vector within its
tilt and thrust limits, as PX4's position controller applies them (``ControlMath::limitTilt``,
then the thrust magnitude)."""

from __future__ import annotations

import math

from quadtrack._jit import kernel

__all__: list[str] = []


@kernel(inline=True)
def limit_thrust_vector(a0, a1, a2, g, tilt_tan, tmax):
    """``F/m = a + g e3`` with its tilt at most ``atan(tilt_tan)`` (vertical part kept, the
    horizontal shortened, never downward) and its norm at most ``tmax``; returns
    ``(s0, s1, s2, |s|)``."""
    s0, s1, s2 = a0, a1, max(a2 + g, 0.0)
    h = math.sqrt(s0 * s0 + s1 * s1)
    lim = tilt_tan * s2
    if h > lim:
        k = lim / h if h > 0.0 else 0.0
        s0 *= k
        s1 *= k
    n = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
    if n > tmax:
        k = tmax / n
        s0 *= k
        s1 *= k
        s2 *= k
        n = tmax
    return s0, s1, s2, n
