"""Lumped disturbances ``d1(t)``, ``d2(t)`` as sums of a constant and a sinusoid per axis.

The paper's eq. (60), switched on at ``t = 50 s`` (the start of its second flight stage):

    d1(t) = 0.1  [sin(0.1 t),       sin(0.1 t + 0.3),  sin(0.1 t - 0.1)]^T      (force, N)
    d2(t) = 0.15 [sin(0.3 t + 0.2), sin(0.3 t - 0.25), sin(0.3 t)]^T

``d1`` is a force in the world frame. Whether ``d2`` is a moment [N m] (as eq. (2) reads) or an
angular acceleration [rad/s^2] is the option ``d2`` of
:class:`~quadtrack.control.options.PaperOptions`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadtrack import _validate as v
from quadtrack._jit import kernel

__all__ = ["NO_DISTURBANCE", "PAPER_DISTURBANCE", "SinusoidalDisturbance"]

D_ONSET = 0
D_AMP = 1  # 6 entries (d1 xyz, d2 phi theta psi), then the same blocks below
D_FREQ = 7
D_PHASE = 13
D_OFFSET = 19
D_SIZE = 25


@dataclass(frozen=True, kw_only=True)
class SinusoidalDisturbance:
    """``d(t) = offset + amplitude * sin(frequency * t + phase)`` for ``t >= onset``, else 0.

    Parameters
    ----------
    onset : float
        Switch-on time [s]; before it both disturbances are zero.
    d1_amplitude, d1_frequency, d1_phase, d1_offset : tuple of 3 floats
        Force disturbance on ``x, y, z`` [N], [rad/s], [rad], [N].
    d2_amplitude, d2_frequency, d2_phase, d2_offset : tuple of 3 floats
        Attitude disturbance on ``phi, theta, psi`` (units: see the module note).
    """

    onset: float = 50.0
    d1_amplitude: tuple[float, float, float] = (0.1, 0.1, 0.1)
    d1_frequency: tuple[float, float, float] = (0.1, 0.1, 0.1)
    d1_phase: tuple[float, float, float] = (0.0, 0.3, -0.1)
    d1_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    d2_amplitude: tuple[float, float, float] = (0.15, 0.15, 0.15)
    d2_frequency: tuple[float, float, float] = (0.3, 0.3, 0.3)
    d2_phase: tuple[float, float, float] = (0.2, -0.25, 0.0)
    d2_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "onset", v.real("onset", self.onset))
        for name in ("d1_amplitude", "d1_frequency", "d1_phase", "d1_offset",
                     "d2_amplitude", "d2_frequency", "d2_phase", "d2_offset"):
            object.__setattr__(self, name, v.vector(name, getattr(self, name), 3))

    def pack(self) -> np.ndarray:
        """Flat float64 array read by the compiled kernels (layout ``D_*``)."""
        a = np.empty(D_SIZE)
        a[D_ONSET] = self.onset
        a[D_AMP:D_AMP + 6] = self.d1_amplitude + self.d2_amplitude
        a[D_FREQ:D_FREQ + 6] = self.d1_frequency + self.d2_frequency
        a[D_PHASE:D_PHASE + 6] = self.d1_phase + self.d2_phase
        a[D_OFFSET:D_OFFSET + 6] = self.d1_offset + self.d2_offset
        return a

    def __call__(self, t) -> np.ndarray:
        """``[d1, d2]`` at time(s) ``t``, shape ``(..., 6)``."""
        t = np.asarray(t, dtype=float)[..., None]
        amp = np.array(self.d1_amplitude + self.d2_amplitude)
        w = np.array(self.d1_frequency + self.d2_frequency)
        p = np.array(self.d1_phase + self.d2_phase)
        o = np.array(self.d1_offset + self.d2_offset)
        d = o + amp * np.sin(w * t + p)
        return np.where(t >= self.onset, d, 0.0)


#: Eq. (60), on from t = 50 s.
PAPER_DISTURBANCE = SinusoidalDisturbance()
#: No disturbance at all.
NO_DISTURBANCE = SinusoidalDisturbance(
    onset=0.0,
    d1_amplitude=(0.0, 0.0, 0.0),
    d2_amplitude=(0.0, 0.0, 0.0),
)


# Phasor state of the six sinusoids: sin and cos of (frequency t + phase).
PH_SIN = 0
PH_COS = 6
PH_SIZE = 12


@kernel(inline=True)
def phasor_anchor(t, dp, ph, on):
    """Set the phasors to their exact values at time ``t`` where ``on``, else to zero (a
    period wholly before the onset reads none of them). Written either way, the phasors are
    the period's scratch, not state carried to the next one."""
    for i in range(6):
        a = dp[D_FREQ + i] * t + dp[D_PHASE + i]
        ph[PH_SIN + i] = math.sin(a) if on else 0.0
        ph[PH_COS + i] = math.cos(a) if on else 0.0


@kernel(inline=True)
def phasor_rotation(dp, delta, rot):
    """Rotation that advances every phasor by ``delta`` seconds (``rot`` has ``PH_SIZE``)."""
    for i in range(6):
        a = dp[D_FREQ + i] * delta
        rot[PH_SIN + i] = math.sin(a)
        rot[PH_COS + i] = math.cos(a)


@kernel(inline=True)
def phasor_advance(rot, ph):
    """Advance the phasors by the rotation's time step (angle addition; exact up to rounding)."""
    for i in range(6):
        s = ph[PH_SIN + i]
        c = ph[PH_COS + i]
        ph[PH_SIN + i] = s * rot[PH_COS + i] + c * rot[PH_SIN + i]
        ph[PH_COS + i] = c * rot[PH_COS + i] - s * rot[PH_SIN + i]


@kernel(inline=True)
def phasor_value_into(t, dp, ph, out):
    """``[d1, d2](t)`` into ``out[0:6]`` from phasors that hold time ``t``."""
    if t < dp[D_ONSET]:
        for i in range(6):
            out[i] = 0.0
        return
    for i in range(6):
        out[i] = dp[D_OFFSET + i] + dp[D_AMP + i] * ph[PH_SIN + i]


@kernel
def disturbance_into(t, dp, out):
    """Compiled ``[d1, d2](t)`` into ``out[0:6]``."""
    if t < dp[D_ONSET]:
        for i in range(6):
            out[i] = 0.0
        return
    for i in range(6):
        out[i] = dp[D_OFFSET + i] + dp[D_AMP + i] * math.sin(dp[D_FREQ + i] * t + dp[D_PHASE + i])
