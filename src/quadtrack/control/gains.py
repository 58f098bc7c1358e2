"""Controller gains and ESO bandwidths (Table 2)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from quadtrack import _validate as v

__all__ = ["PAPER_ESO", "PAPER_GAINS", "BacksteppingGains", "ESOParams"]

G_K1 = 0
G_K2 = 3
G_K3 = 6
G_K4 = 9
G_K5 = 12
G_K6 = 15
G_TAU2 = 18
G_TAU4 = 19
G_TAU5 = 20
G_TILT_TAN = 21  # tan(max tilt) of the desired thrust direction, < 0: unlimited
G_SIZE = 22

E_OMEGA1 = 0
E_OMEGA2 = 1
E_SIZE = 2


def _diag(name: str, value) -> tuple[float, float, float]:
    return v.vector(name, value, 3, v.positive)


@dataclass(frozen=True, kw_only=True)
class BacksteppingGains:
    """Gains of the backstepping law (23)-(46); each ``k`` is the diagonal of a 3x3 gain.

    Parameters
    ----------
    k1 : tuple of 3 floats
        Position gain of (25) [1/s], per ``x, y, z``.
    k2 : tuple of 3 floats
        Velocity gain of (33) [1/s].
    k3 : tuple of 3 floats
        Decay rate of the auxiliary system ``zeta1`` in (33) [1/s].
    k4 : tuple of 3 floats
        Attitude gain of (38) [1/s], per ``phi, theta, psi``.
    k5 : tuple of 3 floats
        Angular-rate gain of (46) [1/s].
    k6 : tuple of 3 floats
        Decay rate of the auxiliary system ``zeta2`` in (46) [1/s].
    tau2, tau5 : float
        Time constants of the dynamic-surface filters (26) and (40) [s].
    tau4 : float
        Time constant of the filter giving the desired-attitude derivative in (38) when
        ``attitude_rate = "filter"`` [s] (the paper does not give one; ``tau2`` is reused).
    """

    k1: tuple[float, float, float] = (0.8, 0.8, 0.27)
    k2: tuple[float, float, float] = (0.38, 0.38, 0.38)
    k3: tuple[float, float, float] = (1.05, 1.05, 1.75)
    k4: tuple[float, float, float] = (2.0, 2.0, 0.8)
    k5: tuple[float, float, float] = (1.0, 1.0, 0.8)
    k6: tuple[float, float, float] = (4.0, 4.0, 5.0)
    tau2: float = 0.01
    tau4: float = 0.01
    tau5: float = 0.01

    def __post_init__(self) -> None:
        for name in ("k1", "k2", "k3", "k4", "k5", "k6"):
            object.__setattr__(self, name, _diag(name, getattr(self, name)))
        for name in ("tau2", "tau4", "tau5"):
            object.__setattr__(self, name, v.positive(name, getattr(self, name)))

    def replace(self, **changes) -> BacksteppingGains:
        """Copy with some gains changed (validated again)."""
        return replace(self, **changes)

    def pack(self, max_tilt_deg: float | None = None) -> np.ndarray:
        """Flat float64 array read by the compiled kernels (layout ``G_*``).

        Parameters
        ----------
        max_tilt_deg : float, optional
            Tilt limit of the desired thrust direction (``ControlLimits``); none by default.
        """
        a = np.empty(G_SIZE)
        for i, name in enumerate(("k1", "k2", "k3", "k4", "k5", "k6")):
            a[3 * i:3 * i + 3] = getattr(self, name)
        a[G_TAU2], a[G_TAU4], a[G_TAU5] = self.tau2, self.tau4, self.tau5
        a[G_TILT_TAN] = -1.0 if max_tilt_deg is None else math.tan(math.radians(max_tilt_deg))
        return a


@dataclass(frozen=True, kw_only=True)
class ESOParams:
    """Bandwidths of the extended state observer (8).

    Parameters
    ----------
    omega1 : float
        Bandwidth of the translational ESO [rad/s]; its poles are all at ``-omega1``.
    omega2 : float
        Bandwidth of the rotational ESO [rad/s].
    """

    omega1: float = 5.0
    omega2: float = 35.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "omega1", v.positive("omega1", self.omega1))
        object.__setattr__(self, "omega2", v.positive("omega2", self.omega2))

    def pack(self) -> np.ndarray:
        """Flat float64 array ``[omega1, omega2]``."""
        return np.array([self.omega1, self.omega2])


#: Table 2 gains.
PAPER_GAINS = BacksteppingGains()
#: Table 2 bandwidths.
PAPER_ESO = ESOParams()
