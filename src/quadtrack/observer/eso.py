"""The extended state observer, eq. (8).

It measures position ``X1`` and attitude ``X4`` only and estimates the augmented state of eq. (5)

    X_hat = [X1, X2 = P', X3 = d1/m, X4 = Theta, X5 = Theta', X6 = lumped angular disturbance]

    X1_hat' = X2_hat + 3 w1 (X1 - X1_hat)
    X2_hat' = X3_hat + f2(X2_hat) + F(X4_hat) + 3 w1^2 (X1 - X1_hat)
    X3_hat' = w1^3 (X1 - X1_hat)
    X4_hat' = X5_hat + 3 w2 (X4 - X4_hat)
    X5_hat' = X6_hat + f5(X5_hat) + B5 U2 + 3 w2^2 (X4 - X4_hat)
    X6_hat' = w2^3 (X4 - X4_hat)

with ``f2 = -Lambda1 X2 / m``, ``F = (B1 u1 - G)/m``, ``f5 = -J^-1 Lambda2 X5``, ``B5 = J^-1 B2``.
Each channel's error dynamics has its three poles at ``-w1`` (translation) or ``-w2`` (rotation).
The input ``u`` it is driven with is the applied one by default (option ``eso_input``). The yaw
innovation is wrapped to ``[-pi, pi)``.
"""

from __future__ import annotations

import numpy as np

from quadtrack._jit import kernel
from quadtrack._math import wrap_angle
from quadtrack.plant.options import O_B1_PRINTED
from quadtrack.plant.thrust import thrust_direction_into
from quadtrack.vehicle.params import V_ARM, V_CD, V_G, V_J, V_LAMBDA1, V_LAMBDA2, V_MASS

__all__ = ["eso_derivative", "eso_initial_state"]

# Packed ESO parameters (ESOParams.pack) and the option flags the observer owns (slots of the
# packed options array; control/options.py packs them).
E_OMEGA1 = 0
E_OMEGA2 = 1
E_SIZE = 2
O_ESO_INIT_MEASURED = 5  # 1: X1_hat, X4_hat start at the first measurement
O_ESO_APPLIED = 10  # 1: driven by the applied input, 0: by the commanded one
O_ESO_RK4 = 11  # 1: classical RK4 over a period, 0: forward Euler
OBSERVER_FLAGS = (O_ESO_INIT_MEASURED, O_ESO_APPLIED, O_ESO_RK4)

H_X1 = 0
H_X2 = 3
H_X3 = 6
H_X4 = 9
H_X5 = 12
H_X6 = 15
H_SIZE = 18

#: Names of the 18 estimates, in order.
ESO_NAMES = (
    "est_x", "est_y", "est_z", "est_vx", "est_vy", "est_vz",
    "est_X3_x", "est_X3_y", "est_X3_z",
    "est_phi", "est_theta", "est_psi", "est_phi_dot", "est_theta_dot", "est_psi_dot",
    "est_X6_phi", "est_X6_theta", "est_X6_psi",
)


@kernel(inline=True)
def eso_deriv_into(xh, y, valid, u, vp, ep, opts, out):
    """Compiled right-hand side of eq. (8) into ``out`` (18). Channels with ``valid[i] == 0``
    (no measurement) contribute no innovation: the ESO predicts them."""
    w1 = ep[E_OMEGA1]
    w2 = ep[E_OMEGA2]
    m = vp[V_MASS]
    thrust_direction_into(xh[H_X4], xh[H_X4 + 1], xh[H_X4 + 2], opts[O_B1_PRINTED] != 0, out, 0)
    b = (out[0], out[1], out[2])  # B1(X4_hat), read before out is overwritten
    for i in range(3):
        e = (y[i] - xh[H_X1 + i]) * valid[i]
        b1 = b[i]
        out[H_X1 + i] = xh[H_X2 + i] + 3.0 * w1 * e
        acc = xh[H_X3 + i] - vp[V_LAMBDA1 + i] * xh[H_X2 + i] / m + b1 * u[0] / m
        if i == 2:
            acc -= vp[V_G]
        out[H_X2 + i] = acc + 3.0 * w1 * w1 * e
        out[H_X3 + i] = w1 * w1 * w1 * e
    for i in range(3):
        e = y[3 + i] - xh[H_X4 + i]
        if i == 2:
            e = wrap_angle(e)
        e *= valid[3 + i]
        J = vp[V_J + i]
        b5 = (vp[V_CD] if i == 2 else vp[V_ARM]) / J
        out[H_X4 + i] = xh[H_X5 + i] + 3.0 * w2 * e
        out[H_X5 + i] = (xh[H_X6 + i] - vp[V_LAMBDA2 + i] * xh[H_X5 + i] / J + b5 * u[1 + i]
                         + 3.0 * w2 * w2 * e)
        out[H_X6 + i] = w2 * w2 * w2 * e


@kernel
def eso_init_into(y, opts, xh):
    """Initial ESO state: zero, or ``X1_hat = X1``, ``X4_hat = X4`` per option ``eso_init``."""
    for i in range(H_SIZE):
        xh[i] = 0.0
    if opts[O_ESO_INIT_MEASURED] != 0:
        for i in range(3):
            xh[H_X1 + i] = y[i]
            xh[H_X4 + i] = y[3 + i]


#: Rows of the ``eso_step`` work array (``WORK_ROWS`` x ``H_SIZE``): k1..k4 and a trial state.
WORK_ROWS = 5


@kernel
def eso_step(xh, y, valid, u, vp, ep, opts, dt, work):
    """Advance the ESO over one control period with ``y`` and ``u`` held (in place).

    ``valid`` (6) flags the measured channels. ``work`` is a ``(WORK_ROWS, H_SIZE)`` scratch
    array. Forward Euler or classical RK4 per option ``eso_integration``.
    """
    k1 = work[0]
    eso_deriv_into(xh, y, valid, u, vp, ep, opts, k1)
    if opts[O_ESO_RK4] == 0:
        for i in range(H_SIZE):
            xh[i] += dt * k1[i]
        return
    k2, k3, k4, xt = work[1], work[2], work[3], work[4]
    for i in range(H_SIZE):
        xt[i] = xh[i] + 0.5 * dt * k1[i]
    eso_deriv_into(xt, y, valid, u, vp, ep, opts, k2)
    for i in range(H_SIZE):
        xt[i] = xh[i] + 0.5 * dt * k2[i]
    eso_deriv_into(xt, y, valid, u, vp, ep, opts, k3)
    for i in range(H_SIZE):
        xt[i] = xh[i] + dt * k3[i]
    eso_deriv_into(xt, y, valid, u, vp, ep, opts, k4)
    for i in range(H_SIZE):
        xh[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


def eso_derivative(x_hat, y, u, vehicle, eso, options) -> np.ndarray:
    """Eq. (8) in plain Python: ``d X_hat / dt``.

    Parameters
    ----------
    x_hat : array_like, shape (18,)
        ESO state.
    y : array_like, shape (6,)
        Measurement ``[X1, X4]``.
    u : array_like, shape (4,)
        Input ``u1..u4`` [N] (applied, by default).
    vehicle : VehicleParams
        The observer's model.
    eso : ESOParams
    options : PaperOptions
    """
    out = np.empty(H_SIZE)
    eso_deriv_into(np.asarray(x_hat, float), np.asarray(y, float), np.ones(6),
                   np.asarray(u, float), vehicle.pack(), eso.pack(), options.pack(), out)
    return out


def eso_initial_state(y0, options) -> np.ndarray:
    """Initial ESO state (18).

    Parameters
    ----------
    y0 : array_like, shape (6,)
        First measurement ``[X1, X4]``.
    options : PaperOptions
        ``eso_init`` decides.
    """
    out = np.empty(H_SIZE)
    eso_init_into(np.asarray(y0, float), options.pack(), out)
    return out
