"""The paper's plant, eq. (2), and its fixed-step RK4 integration.

    m P''     = -Lambda1 P'     - G + B1(Theta) u1 + d1(t)
    J Theta'' = -Lambda2 Theta' + B2 U2          + d2(t)

State ``x = [P, P', Theta, Theta']`` (12 entries; world frame z-up, ZYX Euler angles). The input is
the *applied* ``u = [u1, u2, u3, u4]``: the plant never clips; actuation does that before it.
Per option ``d2``, ``d2`` enters as a moment (``J^-1 d2``) or as an angular acceleration.
"""

from __future__ import annotations

import numpy as np

from quadtrack._jit import kernel
from quadtrack.control.options import O_B1_PRINTED, O_D2_ACCEL
from quadtrack.disturbance.sinusoid import (
    D_ONSET,
    PH_SIZE,
    phasor_advance,
    phasor_anchor,
    phasor_rotation,
    phasor_value_into,
)
from quadtrack.plant.thrust import thrust_direction_into
from quadtrack.vehicle.params import V_ARM, V_CD, V_G, V_J, V_LAMBDA1, V_LAMBDA2, V_MASS

__all__ = ["paper_plant_derivative", "plant_step"]

X_P = 0
X_V = 3
X_ATT = 6
X_RATE = 9
X_SIZE = 12


@kernel(inline=True)
def paper_plant_deriv_into(x, u, d, vp, opts, out):
    """Compiled eq. (2): ``out = dx/dt`` for state ``x``, applied input ``u``, disturbance ``d``."""
    m = vp[V_MASS]
    thrust_direction_into(x[X_ATT], x[X_ATT + 1], x[X_ATT + 2], opts[O_B1_PRINTED] != 0, out, 0)
    b = (out[0], out[1], out[2])  # B1(Theta), read before out is overwritten
    for i in range(3):
        out[X_P + i] = x[X_V + i]
    for i in range(3):
        out[X_V + i] = (b[i] * u[0] - vp[V_LAMBDA1 + i] * x[X_V + i] + d[i]) / m
    out[X_V + 2] -= vp[V_G]
    d2_accel = opts[O_D2_ACCEL] != 0
    for i in range(3):
        out[X_ATT + i] = x[X_RATE + i]
    for i in range(3):
        J = vp[V_J + i]
        b2 = vp[V_CD] if i == 2 else vp[V_ARM]
        moment = b2 * u[1 + i] - vp[V_LAMBDA2 + i] * x[X_RATE + i]
        moment += J * d[3 + i] if d2_accel else d[3 + i]
        out[X_RATE + i] = moment / J


@kernel(inline=True)
def _axpy(x, h, k, out):
    for i in range(x.shape[0]):
        out[i] = x[i] + h * k[i]


@kernel(inline=True)
def rk4_plant_step(t, h, x, u, vp, dp, rot, ph, opts, work):
    """One classical RK4 step of eq. (2) over ``[t, t+h]``, input held, ``x`` updated in place.

    The disturbance is evaluated at the three RK4 nodes from phasors ``ph`` that hold time ``t``
    on entry and ``t + h`` on exit (``rot`` advances them by ``h/2``). ``work`` is a ``(6, 12)``
    scratch array.
    """
    k1, k2, k3, k4, dbuf, xt = work[0], work[1], work[2], work[3], work[4], work[5]
    d = dbuf[0:6]
    phasor_value_into(t, dp, ph, d)
    paper_plant_deriv_into(x, u, d, vp, opts, k1)
    phasor_advance(rot, ph)
    phasor_value_into(t + 0.5 * h, dp, ph, d)
    _axpy(x, 0.5 * h, k1, xt)
    paper_plant_deriv_into(xt, u, d, vp, opts, k2)
    _axpy(x, 0.5 * h, k2, xt)
    paper_plant_deriv_into(xt, u, d, vp, opts, k3)
    phasor_advance(rot, ph)
    phasor_value_into(t + h, dp, ph, d)
    _axpy(x, h, k3, xt)
    paper_plant_deriv_into(xt, u, d, vp, opts, k4)
    for i in range(12):
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


def paper_plant_derivative(x, u, d, vehicle, options) -> np.ndarray:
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
    """
    out = np.empty(X_SIZE)
    paper_plant_deriv_into(np.asarray(x, float), np.asarray(u, float), np.asarray(d, float),
                           vehicle.pack(), options.pack(), out)
    return out


@kernel
def _plant_advance(t, dt, n_sub, x, u, vp, dp, opts, work, ph, rot):
    h = dt / n_sub
    phasor_rotation(dp, 0.5 * h, rot)
    if t + dt >= dp[D_ONSET]:
        phasor_anchor(t, dp, ph)
    for j in range(n_sub):
        rk4_plant_step(t + j * h, h, x, u, vp, dp, rot, ph, opts, work)


def plant_step(x, u_applied, t: float, dt: float, vehicle, disturbance, options,
               substeps: int = 4) -> np.ndarray:
    """Advance eq. (2) from ``t`` to ``t + dt`` with ``u_applied`` held; returns the new state.

    The same compiled RK4 the engine uses (``substeps`` classical RK4 steps), so a loop closed by
    hand around it reproduces :func:`quadtrack.simulate` exactly.

    Parameters
    ----------
    x : array_like, shape (12,)
        ``[P, P', Theta, Theta']``.
    u_applied : array_like, shape (4,)
        The input the actuators delivered [N]; the plant does not clip it.
    t, dt : float
        Start time and length of the hold interval [s].
    vehicle : VehicleParams
    disturbance : SinusoidalDisturbance
    options : PaperOptions
    substeps : int
    """
    x = np.array(x, dtype=float)
    if x.shape != (X_SIZE,):
        raise ValueError(f"x must have shape (12,), got {x.shape}")
    u = np.asarray(u_applied, dtype=float)
    if u.shape != (4,):
        raise ValueError(f"u_applied must have shape (4,), got {u.shape}")
    _plant_advance(float(t), float(dt), int(substeps), x, u, vehicle.pack(),
                   disturbance.pack(), options.pack(), np.empty((6, X_SIZE)),
                   np.zeros(PH_SIZE), np.empty(PH_SIZE))
    return x
