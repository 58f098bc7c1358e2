"""Eq. (1): the map between the four rotor forces ``F1..F4`` and the inputs ``u1..u4``.

    u1 = F1 + F2 + F3 + F4
    u2 = F2 - F4
    u3 = F3 - F1
    u4 = -F1 + F2 - F3 + F4

``u1`` is the total thrust [N]; ``u2, u3, u4`` are force differences [N] that eq. (2) turns into
moments through ``B2 = diag(l, l, c_d)``. The map is invertible; both directions are exact.
"""

from __future__ import annotations

import numpy as np

from quadtrack._jit import kernel

__all__ = ["MIXER", "MIXER_INV", "inputs_from_rotor_forces", "rotor_forces_from_inputs"]

#: ``u = MIXER @ F`` (eq. (1)).
MIXER = np.array(
    [[1.0, 1.0, 1.0, 1.0],
     [0.0, 1.0, 0.0, -1.0],
     [-1.0, 0.0, 1.0, 0.0],
     [-1.0, 1.0, -1.0, 1.0]]
)
#: ``F = MIXER_INV @ u``, the inverse of eq. (1).
MIXER_INV = np.array(
    [[0.25, 0.0, -0.5, -0.25],
     [0.25, 0.5, 0.0, 0.25],
     [0.25, 0.0, 0.5, -0.25],
     [0.25, -0.5, 0.0, 0.25]]
)


def inputs_from_rotor_forces(F: np.ndarray) -> np.ndarray:
    """Eq. (1): ``(u1, u2, u3, u4)`` from rotor forces.

    Parameters
    ----------
    F : array_like, shape (..., 4)
        Rotor forces ``F1..F4`` [N].
    """
    return np.asarray(F, dtype=float) @ MIXER.T


def rotor_forces_from_inputs(u: np.ndarray) -> np.ndarray:
    """Inverse of eq. (1): rotor forces ``F1..F4`` [N].

    Parameters
    ----------
    u : array_like, shape (..., 4)
        Inputs ``u1..u4`` [N].
    """
    return np.asarray(u, dtype=float) @ MIXER_INV.T


@kernel(inline=True)
def rotor_forces_into(u, out, o):
    """Compiled inverse of eq. (1), writing ``F1..F4`` into ``out[o:o+4]``."""
    out[o + 0] = 0.25 * u[0] - 0.5 * u[2] - 0.25 * u[3]
    out[o + 1] = 0.25 * u[0] + 0.5 * u[1] + 0.25 * u[3]
    out[o + 2] = 0.25 * u[0] + 0.5 * u[2] - 0.25 * u[3]
    out[o + 3] = 0.25 * u[0] - 0.5 * u[1] + 0.25 * u[3]


@kernel(inline=True)
def inputs_from_forces(F0, F1, F2, F3):
    """Compiled eq. (1): ``(u1, u2, u3, u4)`` of the rotor forces."""
    return F0 + F1 + F2 + F3, F1 - F3, F2 - F0, -F0 + F1 - F2 + F3
