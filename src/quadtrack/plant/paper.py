"""The paper's plant, eq. (2).

    m P''     = -Lambda1 (P' - wind) - G + B1(Theta) u1 + d1(t)
    J Theta'' = -Lambda2 Theta'      + B2 U2          + d2(t)

State ``x = [P, P', Theta, Theta']`` (12 entries; world frame z-up, ZYX Euler angles). The input is
the *applied* ``u = [u1, u2, u3, u4]``: the plant never clips; actuation does that before it.
Per option ``d2``, ``d2`` enters as a moment (``J^-1 d2``) or as an angular acceleration. Wind
(zero in the paper) acts through the drag.
"""

from __future__ import annotations

import numpy as np

from quadtrack._jit import kernel
from quadtrack.plant.options import O_B1_PRINTED, O_D2_ACCEL
from quadtrack.plant.thrust import thrust_direction_into
from quadtrack.vehicle.params import V_ARM, V_CD, V_G, V_J, V_LAMBDA1, V_LAMBDA2, V_MASS

__all__ = ["paper_plant_derivative"]

X_P = 0
X_V = 3
X_ATT = 6
X_RATE = 9
X_SIZE = 12


@kernel(inline=True)
def paper_plant_deriv_into(x, u, d, wind, vp, opts, out):
    """Compiled eq. (2): ``out = dx/dt`` for state ``x``, applied input ``u``, disturbance ``d``
    and wind velocity ``wind``."""
    inv_m = 1.0 / vp[V_MASS]  # the parameters' reciprocals: one division each, not per use
    thrust_direction_into(x[X_ATT], x[X_ATT + 1], x[X_ATT + 2], opts[O_B1_PRINTED] != 0, out, 0)
    b = (out[0], out[1], out[2])  # B1(Theta), read before out is overwritten
    for i in range(3):
        out[X_P + i] = x[X_V + i]
    for i in range(3):
        out[X_V + i] = (b[i] * u[0] - vp[V_LAMBDA1 + i] * (x[X_V + i] - wind[i]) + d[i]) * inv_m
    out[X_V + 2] -= vp[V_G]
    d2_accel = opts[O_D2_ACCEL] != 0
    for i in range(3):
        out[X_ATT + i] = x[X_RATE + i]
    for i in range(3):
        J = vp[V_J + i]
        b2 = vp[V_CD] if i == 2 else vp[V_ARM]
        moment = b2 * u[1 + i] - vp[V_LAMBDA2 + i] * x[X_RATE + i]
        moment += J * d[3 + i] if d2_accel else d[3 + i]
        out[X_RATE + i] = moment * (1.0 / J)


def paper_plant_derivative(x, u, d, vehicle, options, wind=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Eq. (2) in plain Python: ``dx/dt`` for state ``x`` (12), applied ``u`` (4), ``d`` (6).

    Parameters
    ----------
    x : array_like, shape (12,)
        ``[P, P', Theta, Theta']`` [m, m/s, rad, rad/s].
    u : array_like, shape (4,)
        Applied ``u1..u4`` [N].
    d : array_like, shape (6,)
        ``[d1, d2]`` at this time.
    vehicle : VehicleParams
    options : PaperOptions
    wind : array_like, shape (3,)
        Wind velocity [m/s].
    """
    out = np.empty(X_SIZE)
    paper_plant_deriv_into(np.asarray(x, float), np.asarray(u, float), np.asarray(d, float),
                           np.asarray(wind, float), vehicle.pack(), options.pack(), out)
    return out
