"""Reference trajectories with analytic derivatives.

The paper's Table 2 reference is

    P_d(t) = [20 sin(0.1 t), 10 sin(0.05 t), 0.1 t]  m,     psi_d = 0.

:class:`SinusoidalTrajectory` is the family ``P_d,i(t) = A_i sin(w_i t + p_i) + v_i t + c_i`` with
heading ``psi_d(t) = psi_0 + r t``; it also gives circles, helices and Lissajous figure-eights.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadtrack import _validate as v
from quadtrack._jit import kernel

__all__ = ["PAPER_TRAJECTORY", "ReferenceSample", "SinusoidalTrajectory"]


class ReferenceSample(dict):
    """A trajectory's sample at a time: every derivative the trajectory has (``position``,
    ``velocity``, ``acceleration``, ``jerk``, ``heading``, ...). A controller given one uses
    what its options use and ignores the rest without a word; a mapping built by hand that
    carries what the options ignore gets a warning (:meth:`quadtrack.FlightController.step`)."""

R_KIND = 0  # 0: sinusoidal family, 1: piecewise polynomial (minimum snap)
R_AMP = 1
R_FREQ = 4
R_PHASE = 7
R_RATE = 10
R_OFFSET = 13
R_PSI0 = 16
R_PSIRATE = 17
R_SIZE = 18
# Piecewise polynomial layout: kind, n_seg, psi0, psi_rate, times (n_seg + 1), coefficients
# (n_seg x 3 x 8, ascending powers of the normalised time tau = (t - t_i)/T_i).
RP_NSEG = 1
RP_PSI0 = 2
RP_PSIRATE = 3
RP_TIMES = 4
REF_SINUSOID = 0
REF_PIECEWISE = 1

# Layout of the reference vector handed to the controller each period.
REF_P = 0  # P_d (3)
REF_V = 3  # dP_d/dt (3)
REF_A = 6  # d2P_d/dt2 (3)
REF_PSI = 9
REF_PSIDOT = 10
REF_J = 11  # d3P_d/dt3 (3), the jerk (for the baselines' rate feed-forward)
REF_SIZE = 14


@dataclass(frozen=True, kw_only=True)
class SinusoidalTrajectory:
    """``P_d,i(t) = amplitude_i sin(frequency_i t + phase_i) + rate_i t + offset_i``.

    Parameters
    ----------
    amplitude : tuple of 3 floats
        [m].
    frequency : tuple of 3 floats
        [rad/s].
    phase : tuple of 3 floats
        [rad].
    rate : tuple of 3 floats
        Constant-velocity part [m/s].
    offset : tuple of 3 floats
        [m].
    heading : float
        ``psi_d`` at ``t = 0`` [rad].
    heading_rate : float
        ``d psi_d / dt`` [rad/s].
    """

    amplitude: tuple[float, float, float] = (20.0, 10.0, 0.0)
    frequency: tuple[float, float, float] = (0.1, 0.05, 0.0)
    phase: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rate: tuple[float, float, float] = (0.0, 0.0, 0.1)
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    heading: float = 0.0
    heading_rate: float = 0.0

    def __post_init__(self) -> None:
        for name in ("amplitude", "frequency", "phase", "rate", "offset"):
            object.__setattr__(self, name, v.vector(name, getattr(self, name), 3))
        object.__setattr__(self, "heading", v.real("heading", self.heading))
        object.__setattr__(self, "heading_rate", v.real("heading_rate", self.heading_rate))

    def pack(self) -> np.ndarray:
        """Flat float64 array read by the compiled kernels (layout ``R_*``)."""
        a = np.empty(R_SIZE)
        a[R_KIND] = REF_SINUSOID
        a[R_AMP:R_AMP + 3] = self.amplitude
        a[R_FREQ:R_FREQ + 3] = self.frequency
        a[R_PHASE:R_PHASE + 3] = self.phase
        a[R_RATE:R_RATE + 3] = self.rate
        a[R_OFFSET:R_OFFSET + 3] = self.offset
        a[R_PSI0] = self.heading
        a[R_PSIRATE] = self.heading_rate
        return a

    def __call__(self, t) -> ReferenceSample:
        """Position, velocity, acceleration, jerk [shape (..., 3)] and heading at time(s)
        ``t``."""
        t = np.asarray(t, dtype=float)
        tt = t[..., None]
        A, w = np.array(self.amplitude), np.array(self.frequency)
        p, r, c = np.array(self.phase), np.array(self.rate), np.array(self.offset)
        arg = w * tt + p
        return ReferenceSample({
            "position": A * np.sin(arg) + r * tt + c,
            "velocity": A * w * np.cos(arg) + r,
            "acceleration": -A * w * w * np.sin(arg),
            "jerk": -A * w * w * w * np.cos(arg),
            "heading": self.heading + self.heading_rate * t,
        })


#: Table 2 of the paper.
PAPER_TRAJECTORY = SinusoidalTrajectory()


@kernel(inline=True)
def _piecewise_into(t, rp, out):
    n = int(rp[RP_NSEG])
    times = rp[RP_TIMES:RP_TIMES + n + 1]
    base = RP_TIMES + n + 1
    hold = False
    if t <= times[0]:
        seg = 0
        tau = 0.0
    elif t >= times[n]:
        seg = n - 1
        tau = 1.0
        hold = True
    else:
        seg = 0
        # the last segment that has started (the times never decrease); a loop of fixed
        # length, not a while: the lane engine traces it into straight-line code
        for s in range(1, n):
            if t >= times[s]:
                seg = s
        tau = (t - times[seg]) / (times[seg + 1] - times[seg])
    T = times[seg + 1] - times[seg]
    for i in range(3):
        o = base + (seg * 3 + i) * 8
        p = 0.0
        dp = 0.0
        ddp = 0.0
        dddp = 0.0
        for j in range(7, -1, -1):  # Horner, value and three derivatives in tau
            dddp = dddp * tau + 3.0 * ddp
            ddp = ddp * tau + 2.0 * dp
            dp = dp * tau + p
            p = p * tau + rp[o + j]
        out[REF_P + i] = p
        out[REF_V + i] = 0.0 if hold else dp / T
        out[REF_A + i] = 0.0 if hold else ddp / (T * T)
        out[REF_J + i] = 0.0 if hold else dddp / (T * T * T)
    out[REF_PSI] = rp[RP_PSI0] + rp[RP_PSIRATE] * t
    out[REF_PSIDOT] = rp[RP_PSIRATE]


@kernel
def reference_into(t, rp, out):
    """Compiled reference at ``t`` into ``out`` (layout ``REF_*``)."""
    if rp[R_KIND] == REF_PIECEWISE:
        _piecewise_into(t, rp, out)
        return
    for i in range(3):
        A = rp[R_AMP + i]
        w = rp[R_FREQ + i]
        arg = w * t + rp[R_PHASE + i]
        s = math.sin(arg)
        c = math.cos(arg)
        out[REF_P + i] = A * s + rp[R_RATE + i] * t + rp[R_OFFSET + i]
        out[REF_V + i] = A * w * c + rp[R_RATE + i]
        out[REF_A + i] = -A * w * w * s
        out[REF_J + i] = -A * w * w * w * c
    out[REF_PSI] = rp[R_PSI0] + rp[R_PSIRATE] * t
    out[REF_PSIDOT] = rp[R_PSIRATE]
