"""Rotor-level actuation: allocation through the inverse of eq. (1), per-rotor limits [0, Fmax],
and a desaturation strategy.

Desaturation ``"rp_thrust_yaw"`` (default) keeps, in this order,

1. roll and pitch: if the spread of the roll/pitch rotor forces exceeds ``Fmax`` they are scaled
   down together (direction of the attitude correction kept);
2. thrust: the collective ``u1/4`` is shifted only as far as needed to fit every rotor into
   ``[0, Fmax]`` around the roll/pitch forces;
3. yaw: the largest fraction (0..1) of the yaw forces that still fits is added.

Roll and pitch come first because they keep a multirotor upright (and steer its thrust); thrust
lost to them is recovered once the vehicle is level; yaw authority is the weakest (``c_d`` is a
twentieth of ``l`` on the F450) and the least urgent - the order PX4's mixer uses without air mode.
``"clip"`` clips every rotor force to ``[0, Fmax]`` independently (for comparison).

The applied ``u1..u4`` reported to the ESO and to ``zeta1``, ``zeta2`` is eq. (1) of the allocated
forces, with every channel the desaturation left whole reported exactly as commanded
(:func:`applied_inputs_into`). Rotor speed commands follow from ``F = k_f Omega^2`` with the
*nominal* ``k_f``.
"""

from __future__ import annotations

import math

import numpy as np

from quadtrack._jit import kernel
from quadtrack.vehicle.mixer import rotor_forces_into

__all__ = ["allocate"]

# Actuation configuration (packed float array ``ac``).
AC_KIND = 0  # 0: per-channel saturation (3)-(4), 1: rotors
AC_FMAX = 1
AC_KF = 2  # nominal thrust coefficient used to command rotor speeds
AC_DESAT = 3  # 0: rp_thrust_yaw, 1: clip
AC_SIZE = 4

ACT_PER_CHANNEL = 0
ACT_ROTORS = 1
DESAT_RP_THRUST_YAW = 0
DESAT_CLIP = 1


@kernel
def allocate_into(u, f_max, mode, F):
    """Rotor forces ``F`` in ``[0, f_max]`` for the commanded ``u`` (see the module docstring).

    Returns True when ``u`` was feasible (then ``F`` is exactly the inverse of eq. (1))."""
    rotor_forces_into(u, F, 0)
    feasible = True
    eps = 1e-12 * max(1.0, f_max)  # rounding of the inverse of eq. (1)
    for i in range(4):
        if F[i] < -eps or F[i] > f_max + eps:
            feasible = False
    if feasible:
        for i in range(4):
            F[i] = min(f_max, max(0.0, F[i]))
        return True
    if mode == DESAT_CLIP:
        for i in range(4):
            F[i] = min(f_max, max(0.0, F[i]))
        return False
    r0, r1, r2, r3 = -0.5 * u[2], 0.5 * u[1], 0.5 * u[2], -0.5 * u[1]
    rmax = max(max(r0, r1), max(r2, r3))
    rmin = min(min(r0, r1), min(r2, r3))
    spread = rmax - rmin
    if spread > f_max:
        s = f_max / spread
        r0, r1, r2, r3 = s * r0, s * r1, s * r2, s * r3
        rmax, rmin = s * rmax, s * rmin
    c = min(max(0.25 * u[0], -rmin), f_max - rmax)
    yw = 0.25 * u[3]
    y0, y1, y2, y3 = -yw, yw, -yw, yw
    sy = 1.0
    base = (c + r0, c + r1, c + r2, c + r3)
    ys = (y0, y1, y2, y3)
    for i in range(4):
        if ys[i] > 0.0:
            sy = min(sy, (f_max - base[i]) / ys[i])
        elif ys[i] < 0.0:
            sy = min(sy, base[i] / -ys[i])
    sy = max(sy, 0.0)
    for i in range(4):
        F[i] = min(f_max, max(0.0, base[i] + sy * ys[i]))
    return False


@kernel(inline=True)
def inputs_from_forces_into(F, u):
    """Eq. (1)."""
    u[0] = F[0] + F[1] + F[2] + F[3]
    u[1] = F[1] - F[3]
    u[2] = F[2] - F[0]
    u[3] = -F[0] + F[1] - F[2] + F[3]


#: A channel of eq. (1) of the allocated forces within ``REPORT_TOL * max(1, f_max)`` of its
#: command was delivered: eq. (1) of forces that realise it gives it back only to within
#: rounding (a few ulps of ``f_max``: four forces summed), 1000 times below this.
REPORT_TOL = 4e-12


@kernel(inline=True)
def applied_inputs_into(u_cmd, F, f_max, u):
    """What rotor forces ``F`` allocated for the command ``u_cmd`` deliver: eq. (1), each
    channel within :data:`REPORT_TOL` of its command reported as the command itself.

    When one channel is cut (say yaw, the first to go), eq. (1) of the forces returns the
    others only to within rounding; reported as they come, a channel that was delivered would
    differ from its command by 1e-15 and count as cut wherever ``applied != commanded``
    decides (the saturated fraction, PID's and SE3's conditional integration), so that
    rounding, not the allocation, would decide, and the lane engine's fused multiply-adds
    would decide otherwise than the scalar engine."""
    inputs_from_forces_into(F, u)
    tol = REPORT_TOL * max(1.0, f_max)
    for i in range(4):
        if abs(u[i] - u_cmd[i]) <= tol:
            u[i] = u_cmd[i]


@kernel(inline=True)
def rotor_speed_commands_into(F, kf, omega):
    for i in range(4):
        omega[i] = math.sqrt(max(F[i], 0.0) / kf)


@kernel
def _allocate(u, f_max, mode, F):
    allocate_into(u, f_max, mode, F)


def allocate(u_cmd, f_max: float, desaturation: str = "rp_thrust_yaw") -> np.ndarray:
    """Rotor forces ``F1..F4`` in ``[0, f_max]`` realising as much of ``u_cmd`` as the limits allow.

    Parameters
    ----------
    u_cmd : array_like, shape (4,)
        Commanded ``u1..u4`` [N].
    f_max : float
        Largest rotor force [N].
    desaturation : {"rp_thrust_yaw", "clip"}
        Priority strategy (module docstring).
    """
    F = np.empty(4)
    mode = {"rp_thrust_yaw": DESAT_RP_THRUST_YAW, "clip": DESAT_CLIP}[desaturation]
    _allocate(np.asarray(u_cmd, dtype=float), float(f_max), mode, F)
    return F
