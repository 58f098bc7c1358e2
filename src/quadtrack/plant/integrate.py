"""Fixed-step classical RK4 for either plant, with the input held over the step.

The disturbance is evaluated at the three RK4 nodes from phasors (exact angle addition) and the
wind is interpolated linearly between the ends of the step. The rigid body's quaternion is
renormalised after each step.

:func:`specific_force_into` is what an accelerometer measures of either plant: the body-frame
specific force ``R' (P'' + g e3)`` at a state with the input held.
"""

from __future__ import annotations

import numpy as np

from quadtrack._jit import kernel
from quadtrack._math import body_from_world
from quadtrack.disturbance.sinusoid import (
    D_ONSET,
    PH_SIZE,
    disturbance_into,
    phasor_advance,
    phasor_anchor,
    phasor_rotation,
    phasor_value_into,
)
from quadtrack.plant.paper import X_SIZE, paper_plant_deriv_into
from quadtrack.plant.rigid_body import (
    PC_GROUND,
    PC_KIND,
    PLANT_RIGID,
    RB_SIZE,
    normalize_quaternion,
    rigid_body_deriv_into,
)
from quadtrack.vehicle.params import V_G

__all__ = ["plant_step", "specific_force"]

#: Size of the state buffer that fits either plant.
STATE_SIZE = RB_SIZE
#: Rows of the integrator's work array (``WORK_ROWS`` x ``STATE_SIZE``): k1..k4, a trial state,
#: and a row for the disturbance (0:6), the mid-step wind (6:9) and the rotor forces (9:13).
WORK_ROWS = 6


@kernel(inline=True)
def plant_deriv_into(t, x, u, d, wind, vp, pc, opts, F, out):
    """Right-hand side at time ``t`` of the plant selected by ``pc[PC_KIND]``."""
    if pc[PC_KIND] == PLANT_RIGID:
        rigid_body_deriv_into(t, x, u, d, wind, vp, pc, opts, F, out)
    else:
        paper_plant_deriv_into(x, u, d, wind, vp, opts, out)


@kernel
def specific_force_into(t, x, u, vp, dp, wind, pc, opts, work, phi, theta, psi, out, o):
    """Body-frame specific force ``R' (P'' + g e3)`` [m/s^2] into ``out[o:o+3]``: ``P''`` is the
    plant's derivative at state ``x`` and time ``t`` with input ``u`` held and wind ``wind``;
    ``R`` is the ZYX rotation of ``(phi, theta, psi)``. On the ground plane, with the thrust too
    small to lift, the ground's normal force holds the vehicle (``P'' = 0``). ``work`` is
    ``(WORK_ROWS, STATE_SIZE)`` scratch."""
    d = work[5, 0:6]
    F = work[5, 9:13]
    der = work[0]
    disturbance_into(t, dp, d)
    plant_deriv_into(t, x, u, d, wind, vp, pc, opts, F, der)
    s0, s1, s2 = der[3], der[4], der[5] + vp[V_G]
    if x[2] <= pc[PC_GROUND] and der[5] < 0.0:
        s0, s1, s2 = 0.0, 0.0, vp[V_G]
    out[o], out[o + 1], out[o + 2] = body_from_world(phi, theta, psi, s0, s1, s2)


@kernel(inline=True)
def rk4_step(t, h, x, u, vp, dp, rot, ph, wa, wb, pc, opts, work):
    """One classical RK4 step over ``[t, t+h]`` (in place). ``ph`` holds the disturbance phasors
    at ``t`` on entry and ``t + h`` on exit; ``wa``, ``wb`` are the wind at the two ends;
    ``work`` is ``(WORK_ROWS, STATE_SIZE)`` scratch."""
    n = RB_SIZE if pc[PC_KIND] == PLANT_RIGID else X_SIZE
    k1, k2, k3, k4, xt = work[0], work[1], work[2], work[3], work[4]
    d = work[5, 0:6]
    wm = work[5, 6:9]
    F = work[5, 9:13]
    for i in range(3):
        wm[i] = 0.5 * (wa[i] + wb[i])
    phasor_value_into(t, dp, ph, d)
    plant_deriv_into(t, x, u, d, wa, vp, pc, opts, F, k1)
    phasor_advance(rot, ph)
    phasor_value_into(t + 0.5 * h, dp, ph, d)
    for i in range(n):
        xt[i] = x[i] + 0.5 * h * k1[i]
    plant_deriv_into(t + 0.5 * h, xt, u, d, wm, vp, pc, opts, F, k2)
    for i in range(n):
        xt[i] = x[i] + 0.5 * h * k2[i]
    plant_deriv_into(t + 0.5 * h, xt, u, d, wm, vp, pc, opts, F, k3)
    phasor_advance(rot, ph)
    phasor_value_into(t + h, dp, ph, d)
    for i in range(n):
        xt[i] = x[i] + h * k3[i]
    plant_deriv_into(t + h, xt, u, d, wb, vp, pc, opts, F, k4)
    for i in range(n):
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    if pc[PC_KIND] == PLANT_RIGID:
        normalize_quaternion(x)


@kernel
def plant_advance(t, dt, n_sub, x, u, vp, dp, wind0, wind1, pc, opts, work, ph, rot, wa, wb):
    """Advance the plant over one held control period ``[t, t + dt]`` in ``n_sub`` RK4 steps;
    ``wind0``, ``wind1`` are the wind at its ends; ``rot`` must hold
    ``phasor_rotation(dp, dt / (2 n_sub))`` (computed once per run); ``wa``, ``wb`` (3) are
    scratch."""
    h = dt / n_sub
    phasor_anchor(t, dp, ph, t + dt >= dp[D_ONSET])
    for j in range(n_sub):
        fa = j / n_sub
        fb = (j + 1) / n_sub
        for i in range(3):
            wa[i] = wind0[i] + fa * (wind1[i] - wind0[i])
            wb[i] = wind0[i] + fb * (wind1[i] - wind0[i])
        rk4_step(t + j * h, h, x, u, vp, dp, rot, ph, wa, wb, pc, opts, work)


@kernel
def _plant_advance(t, dt, n_sub, x, u, vp, dp, wind0, wind1, pc, opts, work, ph, rot, wa, wb):
    phasor_rotation(dp, 0.5 * dt / n_sub, rot)
    plant_advance(t, dt, n_sub, x, u, vp, dp, wind0, wind1, pc, opts, work, ph, rot, wa, wb)


def plant_step(x, u_applied, t: float, dt: float, vehicle, disturbance, options,
               substeps: int = 4, plant=None, wind=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Advance the plant from ``t`` to ``t + dt`` with ``u_applied`` held; returns the new state.

    The same compiled RK4 the engine uses (``substeps`` classical RK4 steps), so a loop closed by
    hand around it reproduces :func:`quadtrack.simulate` exactly.

    Parameters
    ----------
    x : array_like
        ``[P, P', Theta, Theta']`` (12) for the paper plant, ``[P, P', q, omega, Omega]`` (17)
        for the rigid body.
    u_applied : array_like, shape (4,)
        The input the actuators delivered [N] (per-channel actuation); the plant does not clip
        it.
    t, dt : float
        Start time and length of the hold interval [s].
    vehicle : VehicleParams
        The true plant's parameters.
    disturbance : SinusoidalDisturbance
    options : PaperOptions
    substeps : int
    plant : PlantSettings, optional
        Which plant (default: the paper's model (2)).
    wind : array_like, shape (3,)
        Constant wind over the step [m/s].
    """
    from quadtrack.scenario.realism import ActuationSettings, MismatchSettings, PlantSettings

    plant = plant or PlantSettings()
    n = RB_SIZE if plant.model == "rigid_body" else X_SIZE
    x = np.array(x, dtype=float)
    if x.shape != (n,):
        raise ValueError(f"x must have shape ({n},), got {x.shape}")
    u = np.asarray(u_applied, dtype=float)
    if u.shape != (4,):
        raise ValueError(f"u_applied must have shape (4,), got {u.shape}")
    pc = plant.pack(ActuationSettings(), MismatchSettings())
    xs = np.zeros(STATE_SIZE)
    xs[:n] = x
    w = np.asarray(wind, dtype=float)
    _plant_advance(float(t), float(dt), int(substeps), xs, u, vehicle.pack(), disturbance.pack(),
                   w, w, pc, options.pack(), np.zeros((WORK_ROWS, STATE_SIZE)), np.zeros(PH_SIZE),
                   np.zeros(PH_SIZE), np.zeros(3), np.zeros(3))
    return xs[:n]


@kernel
def _specific_force(t, x, u, vp, dp, wind, pc, opts, work, phi, theta, psi, out):
    specific_force_into(t, x, u, vp, dp, wind, pc, opts, work, phi, theta, psi, out, 0)


def specific_force(x, u_applied, t: float, vehicle, disturbance, options, plant=None,
                   wind=(0.0, 0.0, 0.0)) -> np.ndarray:
    """What an accelerometer measures at state ``x``: the body-frame specific force
    ``R' (P'' + g e3)`` [m/s^2] with ``u_applied`` held (the engine's accelerometer truth).

    Parameters
    ----------
    x : array_like
        The plant state, as for :func:`plant_step`.
    u_applied : array_like, shape (4,)
        The input held on the plant [N] (rotor speed commands on a plant with rotor states).
    t : float
        Time of the state [s] (for the disturbance).
    vehicle : VehicleParams
    disturbance : SinusoidalDisturbance
    options : PaperOptions
    plant : PlantSettings, optional
        Which plant (default: the paper's model (2)); its ground plane carries a vehicle
        resting on it.
    wind : array_like, shape (3,)
        Wind velocity [m/s].
    """
    from quadtrack.plant.rigid_body import euler_from_quaternion_wxyz
    from quadtrack.scenario.realism import ActuationSettings, MismatchSettings, PlantSettings

    plant = plant or PlantSettings()
    rigid = plant.model == "rigid_body"
    n = RB_SIZE if rigid else X_SIZE
    xs = np.zeros(STATE_SIZE)
    xs[:n] = np.asarray(x, dtype=float).reshape(n)
    att = euler_from_quaternion_wxyz(xs[6:10]) if rigid else xs[6:9]
    out = np.zeros(3)
    pc = plant.pack(ActuationSettings(), MismatchSettings())
    _specific_force(float(t), xs, np.asarray(u_applied, dtype=float).reshape(4), vehicle.pack(),
                    disturbance.pack(), np.asarray(wind, dtype=float), pc, options.pack(),
                    np.zeros((WORK_ROWS, STATE_SIZE)), float(att[0]), float(att[1]),
                    float(att[2]), out)
    return out
