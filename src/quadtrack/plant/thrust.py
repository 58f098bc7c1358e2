"""The thrust direction ``B1(Theta)`` of eq. (2), in its printed and its standard form.

Standard (ZYX Euler angles, body z-axis in the z-up world frame)::

    B1 = [c(phi)s(theta)c(psi) + s(phi)s(psi),
          c(phi)s(theta)s(psi) - s(phi)c(psi),
          c(phi)c(theta)]

The paper prints the second entry as ``s(phi)s(theta)c(psi) - c(phi)s(psi)``, which is not a unit
vector and is not what eq. (35) inverts; option ``b1`` chooses.
"""

from __future__ import annotations

import math

import numpy as np

from quadtrack._jit import kernel

__all__ = ["thrust_direction"]


@kernel(inline=True)
def thrust_direction_into(phi, theta, psi, printed, out, o):
    """Compiled ``B1(phi, theta, psi)`` into ``out[o:o+3]``."""
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    sp, cp = math.sin(psi), math.cos(psi)
    out[o] = cf * st * cp + sf * sp
    if printed:
        out[o + 1] = sf * st * cp - cf * sp
    else:
        out[o + 1] = cf * st * sp - sf * cp
    out[o + 2] = cf * ct


def thrust_direction(attitude, form: str = "standard") -> np.ndarray:
    """The thrust direction ``B1``.

    Parameters
    ----------
    attitude : array_like, shape (..., 3)
        ``(phi, theta, psi)`` [rad].
    form : {"standard", "printed"}
        The unit vector eq. (35) inverts, or the paper's printed second component.
    """
    a = np.asarray(attitude, dtype=float)
    f, t, p = a[..., 0], a[..., 1], a[..., 2]
    second = (np.sin(f) * np.sin(t) * np.cos(p) - np.cos(f) * np.sin(p) if form == "printed"
              else np.cos(f) * np.sin(t) * np.sin(p) - np.sin(f) * np.cos(p))
    return np.stack([np.cos(f) * np.sin(t) * np.cos(p) + np.sin(f) * np.sin(p), second,
                     np.cos(f) * np.cos(t)], axis=-1)
