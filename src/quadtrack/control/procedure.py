"""The stated procedure that sets the baselines' hand gains (``docs/controllers.md``).

A comparison is fair only at equal effort: every baseline's position loop gets the closed-loop
poles of RAS-BSC's Table 2 position loop (``-k1, -k2``), its attitude loop poles five and ten
times the fastest position pole (yaw half that), the usual time-scale separation of a cascade,
and an integrator, where it has one, a pole ten times below the slower pole of its loop. Each
controller module turns these poles into its own gains; the tuning spaces are centred on them.
"""

from __future__ import annotations

__all__ = ["ATTITUDE_POLES", "POSITION_POLES", "integral_gain"]

#: ``(a, b)`` of the closed-loop poles ``-a, -b`` [1/s] per world axis x, y, z: RAS-BSC's Table 2
#: position loop, ``k1`` and ``k2``.
POSITION_POLES: tuple[tuple[float, float], ...] = ((0.8, 0.38), (0.8, 0.38), (0.27, 0.38))
#: ``(a, b)`` per body axis roll, pitch, yaw [1/s]: 5 and 10 times ``k1`` = 0.8 (yaw half).
#: With RAS-BSC's own attitude poles (-2, -1) a cascade barely separates from its position
#: loop: a 1 m step overshoots 16 % (PID) and SE3 lags the circle by 20 cm.
ATTITUDE_POLES: tuple[tuple[float, float], ...] = ((4.0, 8.0), (4.0, 8.0), (2.0, 4.0))


def integral_gain(a: float, b: float) -> float:
    """The I gain on a loop of poles ``-a, -b`` (on its inner rate, or on Goodarzi et al.'s
    integrand for SE3) putting the integrator's pole ten times below the slower one:
    ``0.1 min(a, b) (a + b)``."""
    return 0.1 * min(a, b) * (a + b)
