"""Controller gains and ESO bandwidths (Table 2)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from quadtrack import _validate as v
from quadtrack.errors import InputError

__all__ = ["PAPER_ESO", "PAPER_GAINS", "BacksteppingGains", "ControlSettings", "ESOParams"]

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
G_POS_ESTIMATE = 22  # 1: position feedback of (23)-(25) from the ESO estimate
G_THRUST = 23  # u1 of (35), one of THRUST_*
THRUST_NORM = 0.0  # m |w|
THRUST_PROJECTED = 1.0  # m w . B1(Theta)
THRUST_VERTICAL = 2.0  # m w_z / (B1(Theta) . e3)
G_SIZE = 24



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
    eso : ESOParams, optional
        The ESO bandwidths this controller flies with, where its own table
        (``[controller_gains.RAS-BSC.eso]``) gives them; ``None``: the scenario's ``[eso]``.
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
    eso: ESOParams | None = None

    def __post_init__(self) -> None:
        if self.eso is not None and not isinstance(self.eso, ESOParams):
            raise InputError("eso", self.eso, "must be an [eso] table")
        for name in ("k1", "k2", "k3", "k4", "k5", "k6"):
            object.__setattr__(self, name, _diag(name, getattr(self, name)))
        for name in ("tau2", "tau4", "tau5"):
            object.__setattr__(self, name, v.positive(name, getattr(self, name)))

    def replace(self, **changes) -> BacksteppingGains:
        """Copy with some gains changed (validated again)."""
        return replace(self, **changes)

    def pack(self, control: ControlSettings | None = None) -> np.ndarray:
        """Flat float64 array read by the compiled kernels (layout ``G_*``).

        Parameters
        ----------
        control : ControlSettings, optional
            Extensions of the paper's law (none by default).
        """
        control = control or ControlSettings()
        max_tilt_deg = control.max_tilt_deg
        a = np.empty(G_SIZE)
        for i, name in enumerate(("k1", "k2", "k3", "k4", "k5", "k6")):
            a[3 * i:3 * i + 3] = getattr(self, name)
        a[G_TAU2], a[G_TAU4], a[G_TAU5] = self.tau2, self.tau4, self.tau5
        a[G_TILT_TAN] = -1.0 if max_tilt_deg is None else math.tan(math.radians(max_tilt_deg))
        a[G_POS_ESTIMATE] = 1.0 if control.position_feedback == "estimate" else 0.0
        a[G_THRUST] = {"norm": THRUST_NORM, "projected": THRUST_PROJECTED,
                       "vertical": THRUST_VERTICAL}[control.thrust]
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


@dataclass(frozen=True, kw_only=True)
class ControlSettings:
    """What flight software adds to the paper's law; the defaults are the paper's law.

    Parameters
    ----------
    max_tilt_deg : float or None
        Largest tilt the desired thrust direction of (35) may have (at most 54). A more tilted
        demand keeps its vertical part and loses horizontal magnitude; the difference is counted
        in ``dF`` so that ``zeta1`` sees it. ``None``: unlimited, as in the paper.
    position_feedback : {"measured", "estimate"}
        The position in (23)-(25): the measurement ``X1`` as printed, or the ESO's ``X1_hat``
        (ESO-based controllers only). With a GPS held at 10 Hz the measured position makes the
        dynamic-surface filter (26) differentiate every step of the held signal.
    thrust : {"norm", "projected", "vertical"}
        ``u1`` of (35): ``m |F + g e3|`` as printed; its projection on the body z-axis the
        vehicle has now, ``m (F + g e3) . B1(Theta)``; or the vertical demand over that axis's
        vertical part, ``m (F_z + g) / (B1(Theta) . e3)`` (at least 0.5), so that the vertical
        force is what the law asks for whatever the attitude. While the attitude lags a noisy
        demand, ``"norm"`` is a net climb and ``"projected"`` a net sink (both of second order
        in the lag); the ESO, told the thrust along ``B1(X4_hat)``, books neither as disturbance,
        so the z loop settles off by the bias over ``k1 k2``. ``Theta`` is the ESO's attitude
        (the measured one for BSC).
    """

    max_tilt_deg: float | None = None
    position_feedback: str = "measured"
    thrust: str = "norm"

    def __post_init__(self) -> None:
        if self.max_tilt_deg is not None:
            t = v.positive("max_tilt_deg", self.max_tilt_deg)
            if t > 54.0:
                raise InputError("max_tilt_deg", t, "must be at most 54 (the algebraic loop of "
                                 "(33) is solved by a contraction only up to 54.7 deg)")
            object.__setattr__(self, "max_tilt_deg", t)
        v.choice("position_feedback", self.position_feedback, ("measured", "estimate"))
        v.choice("thrust", self.thrust, ("norm", "projected", "vertical"))


#: Table 2 gains.
PAPER_GAINS = BacksteppingGains()
#: Table 2 bandwidths.
PAPER_ESO = ESOParams()


# Tuning search spaces (control/space.py): x and y (roll and pitch) share a value, z (yaw) has
# its own; a factor of five either way around Table 2, log scale.
from quadtrack.control.space import Dim, around  # noqa: E402

_BG = BacksteppingGains()
#: RAS-BSC's (and its ablations') gains.
BACKSTEPPING_SPACE: tuple[Dim, ...] = tuple(
    d for k in ("k1", "k2", "k3", "k4", "k5", "k6")
    for d in (around(f"{k}.xy", k, (0, 1), getattr(_BG, k)[0], "1/s"),
              around(f"{k}.z", k, (2,), getattr(_BG, k)[2], "1/s"))
) + tuple(around(t, t, None, getattr(_BG, t), "s") for t in ("tau2", "tau4", "tau5"))
#: Kept: a table's own ESO bandwidths (the tuner searches them in ``ESO_SPACE``, beside).
BACKSTEPPING_FIXED: tuple[str, ...] = ("eso",)
#: The ESO's bandwidths (8).
ESO_SPACE: tuple[Dim, ...] = (Dim("omega1", "omega1", None, 1.0, 25.0, True, "rad/s"),
                              Dim("omega2", "omega2", None, 7.0, 175.0, True, "rad/s"))
