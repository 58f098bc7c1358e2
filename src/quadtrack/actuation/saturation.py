"""Per-channel input saturation, eqs. (3)-(4): the commanded input becomes the applied one.

Actuation is the only place where inputs are clipped. It reports both the commanded and the applied
input; the observer and the auxiliary systems ``zeta1``, ``zeta2`` are fed the applied one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadtrack._jit import kernel
from quadtrack.vehicle.params import VehicleParams

__all__ = ["Actuation", "input_limits", "rotor_input_box", "saturate"]


def input_limits(vehicle: VehicleParams, options) -> np.ndarray:
    """Limits on ``u1..u4`` [N] implied by Table 1's ``u_max`` and option ``u_max_units``.

    Parameters
    ----------
    vehicle : VehicleParams
    options : PaperOptions

    Notes
    -----
    ``"input"``: ``|u_i| <= u_max_i`` as eq. (4) says. ``"moment"``: Table 1's N·m bound the
    moments, so ``|u2|, |u3| <= u_max / l`` and ``|u4| <= u_max4 / c_d``.
    """
    lim = np.array(vehicle.u_max, dtype=float)
    if options.u_max_units == "moment":
        lim[1:] = lim[1:] / vehicle.B2
    return lim


def rotor_input_box(f_max: float) -> np.ndarray:
    """Per-channel box of ``u1..u4`` that rotor forces in ``[0, f_max]`` allow.

    ``u1 <= 4 f_max``, ``|u2|, |u3| <= f_max``, ``|u4| <= 2 f_max``. With rotor-level actuation
    this is the controller's model of the input limits (it solves the algebraic loops of (33)
    and (46) with it); what is actually feasible is decided by the allocation.

    Parameters
    ----------
    f_max : float
        Largest rotor force [N].
    """
    return np.array([4 * f_max, f_max, f_max, 2 * f_max])


@kernel(inline=True)
def saturate_into(u_cmd, limits, u_app):
    """Compiled eq. (4), ``u_app = sat(u_cmd)`` channel by channel; returns the saturated mask
    as a 4-bit integer (bit ``i`` set when channel ``i`` clipped)."""
    mask = 0
    for i in range(4):
        lim = limits[i]
        c = u_cmd[i]
        if c > lim:
            u_app[i] = lim
            mask |= 1 << i
        elif c < -lim:
            u_app[i] = -lim
            mask |= 1 << i
        else:
            u_app[i] = c
    return mask


@dataclass(frozen=True)
class Actuation:
    """What actuation did in one period.

    Parameters
    ----------
    commanded : ndarray
        Input asked for [N].
    applied : ndarray
        Input delivered [N].
    """

    commanded: np.ndarray
    applied: np.ndarray

    @property
    def saturated(self) -> np.ndarray:
        """Boolean mask of the channels that were clipped."""
        return self.applied != self.commanded

    @property
    def deficit(self) -> np.ndarray:
        """``sat(u) - u`` per channel."""
        return self.applied - self.commanded


def saturate(u_cmd, limits) -> Actuation:
    """Eqs. (3)-(4) for one command (or a batch).

    Parameters
    ----------
    u_cmd : array_like, shape (..., 4)
        Commanded ``u1..u4`` [N].
    limits : array_like, shape (4,)
        ``u_i^max`` [N] (see :func:`input_limits`).
    """
    u_cmd = np.asarray(u_cmd, dtype=float)
    lim = np.asarray(limits, dtype=float)
    return Actuation(commanded=u_cmd, applied=np.clip(u_cmd, -lim, lim))
