"""A full 6-DoF rigid-body quadrotor: quaternion attitude, body rates, gyroscopic and drag terms,
first-order motor dynamics.

State ``x`` (17 entries)::

    x[0:3]   P      position, world frame (z up) [m]
    x[3:6]   P'     velocity, world frame [m/s]
    x[6:10]  q      unit quaternion body -> world, scalar first [w, x, y, z]
    x[10:13] omega  body angular rate [rad/s]
    x[13:17] Omega  rotor speeds [rad/s] (rotor actuation only)

Dynamics::

    m P'  = -G + R(q) e3 T - Lambda1 v_rel - K_q |v_rel| v_rel + d1,   v_rel = P' - wind
    q'    = 1/2 q (x) [0, omega]
    J w'  = tau - [gyroscopic] omega x J omega - [rotor] J_r Omega_r omega x e3 - Lambda2 omega + d2
    Omega' = (Omega_cmd - Omega) / tau_m,     F_i = k_f Omega_i^2

``T`` and ``tau`` come from the rotor forces through eq. (1) and ``B2 = diag(l, l, c_d)``.
Rotors 1 and 3 spin about +z of the body, 2 and 4 about -z (their drag moments make the sign
pattern of ``u4`` in eq. (1)); ``Omega_r = Omega1 - Omega2 + Omega3 - Omega4``. ``d2`` is a body
moment or a body angular acceleration per option ``d2``. The quaternion is renormalised after
every RK4 step.
"""

from __future__ import annotations

import math

import numpy as np

from quadtrack._jit import kernel
from quadtrack.plant.options import O_D2_ACCEL
from quadtrack.vehicle.mixer import rotor_forces_into
from quadtrack.vehicle.params import V_ARM, V_CD, V_G, V_J, V_LAMBDA1, V_LAMBDA2, V_MASS

__all__ = ["euler_from_quaternion_wxyz", "quaternion_wxyz_from_euler"]

RB_P = 0
RB_V = 3
RB_Q = 6
RB_W = 10
RB_ROTOR = 13
RB_SIZE = 17

# Plant configuration (packed float array ``pc``), shared with the paper plant.
PC_KIND = 0  # 0: paper model (2), 1: rigid body
PC_GYRO = 1  # omega x J omega on/off
PC_ROTOR_GYRO = 2  # rotor gyroscopic moment on/off
PC_ROTOR_INERTIA = 3  # J_r [kg m^2]
PC_QDRAG = 4  # quadratic drag coefficients K_q (3) [N s^2/m^2]
PC_CRASH_COS = 7  # crash when cos(tilt) < this (cos 90 deg = 0); -2 disables
PC_BOX_MIN = 8  # bounding box (3)
PC_BOX_MAX = 11  # (3)
PC_ROTORS = 14  # 1 when rotor speeds are states (rotor actuation)
PC_KF = 15  # thrust coefficient k_f [N s^2/rad^2]
PC_TAU_M = 16  # motor time constant [s] (0: instantaneous)
PC_GROUND = 17  # height of the ground plane [m]; -1e300: none
PC_FAULT_ROTOR = 18  # index 0-3 of a rotor that loses thrust; -1: none
PC_FAULT_KEEP = 19  # the fraction of its thrust it keeps
PC_FAULT_T = 20  # from this time on [s]
PC_SIZE = 21
#: Vertical speed [m/s] above which meeting the ground is an impact (the run stops as crashed);
#: slower, the ground holds the vehicle (inelastic contact: it rests, or lands).
IMPACT_SPEED = 1.0

PLANT_PAPER = 0
PLANT_RIGID = 1


@kernel(inline=True)
def quat_rotation_col3(q0, q1, q2, q3):
    """Third column of R(q): the body z-axis in the world frame."""
    return (2.0 * (q1 * q3 + q0 * q2), 2.0 * (q2 * q3 - q0 * q1),
            1.0 - 2.0 * (q1 * q1 + q2 * q2))


@kernel(inline=True)
def rotor_forces_from_state(t, x, pc, u, F):
    """Rotor forces at time ``t``: ``k_f Omega^2`` from the state (rotor actuation) or the
    inverse of eq. (1) applied to the held input ``u`` (per-channel actuation); a damaged rotor
    (``PC_FAULT_*``) keeps only its fraction of that from the fault's time on."""
    if pc[PC_ROTORS] != 0.0:
        kf = pc[PC_KF]
        for i in range(4):
            w = x[RB_ROTOR + i]
            F[i] = kf * w * w
    else:
        rotor_forces_into(u, F, 0)
    j = int(pc[PC_FAULT_ROTOR])
    if j >= 0 and t >= pc[PC_FAULT_T]:
        F[j] *= pc[PC_FAULT_KEEP]


@kernel(inline=True)
def rigid_body_deriv_into(t, x, u, d, wind, vp, pc, opts, F, out):
    """Compiled right-hand side at time ``t``. ``u`` is the held actuator input: rotor speed
    commands (rotor actuation) or the applied ``u1..u4`` (per-channel actuation). ``F`` (4) is
    scratch."""
    inv_m = 1.0 / vp[V_MASS]  # the parameters' reciprocals: one division each, not per use
    rotor_forces_from_state(t, x, pc, u, F)
    T = F[0] + F[1] + F[2] + F[3]
    tau0 = vp[V_ARM] * (F[1] - F[3])
    tau1 = vp[V_ARM] * (F[2] - F[0])
    tau2 = vp[V_CD] * (-F[0] + F[1] - F[2] + F[3])
    q0, q1, q2, q3 = x[RB_Q], x[RB_Q + 1], x[RB_Q + 2], x[RB_Q + 3]
    b0, b1, b2 = quat_rotation_col3(q0, q1, q2, q3)
    b = (b0, b1, b2)
    for i in range(3):
        out[RB_P + i] = x[RB_V + i]
    for i in range(3):
        vr = x[RB_V + i] - wind[i]
        drag = vp[V_LAMBDA1 + i] * vr + pc[PC_QDRAG + i] * abs(vr) * vr
        out[RB_V + i] = (b[i] * T - drag + d[i]) * inv_m
    out[RB_V + 2] -= vp[V_G]
    w0, w1, w2 = x[RB_W], x[RB_W + 1], x[RB_W + 2]
    out[RB_Q] = -0.5 * (q1 * w0 + q2 * w1 + q3 * w2)
    out[RB_Q + 1] = 0.5 * (q0 * w0 + q2 * w2 - q3 * w1)
    out[RB_Q + 2] = 0.5 * (q0 * w1 + q3 * w0 - q1 * w2)
    out[RB_Q + 3] = 0.5 * (q0 * w2 + q1 * w1 - q2 * w0)
    J0, J1, J2 = vp[V_J], vp[V_J + 1], vp[V_J + 2]
    m0 = tau0 - vp[V_LAMBDA2] * w0
    m1 = tau1 - vp[V_LAMBDA2 + 1] * w1
    m2 = tau2 - vp[V_LAMBDA2 + 2] * w2
    if pc[PC_GYRO] != 0.0:
        # - omega x (J omega)
        m0 -= w1 * J2 * w2 - w2 * J1 * w1
        m1 -= w2 * J0 * w0 - w0 * J2 * w2
        m2 -= w0 * J1 * w1 - w1 * J0 * w0
    if pc[PC_ROTOR_GYRO] != 0.0 and pc[PC_ROTORS] != 0.0:
        wr = x[RB_ROTOR] - x[RB_ROTOR + 1] + x[RB_ROTOR + 2] - x[RB_ROTOR + 3]
        h = pc[PC_ROTOR_INERTIA] * wr
        # - omega x (h e3) = -h [w1, -w0, 0]
        m0 -= h * w1
        m1 += h * w0
    if opts[O_D2_ACCEL] != 0:
        m0 += J0 * d[3]
        m1 += J1 * d[4]
        m2 += J2 * d[5]
    else:
        m0 += d[3]
        m1 += d[4]
        m2 += d[5]
    out[RB_W] = m0 * (1.0 / J0)
    out[RB_W + 1] = m1 * (1.0 / J1)
    out[RB_W + 2] = m2 * (1.0 / J2)
    tau_m = pc[PC_TAU_M]
    if pc[PC_ROTORS] != 0.0 and tau_m > 0.0:
        inv_tau = 1.0 / tau_m
        for i in range(4):
            out[RB_ROTOR + i] = (u[i] - x[RB_ROTOR + i]) * inv_tau
    else:  # no rotor states, or speeds that follow their commands at once
        for i in range(4):
            out[RB_ROTOR + i] = 0.0


@kernel(inline=True)
def normalize_quaternion(x):
    n = math.sqrt(x[RB_Q] ** 2 + x[RB_Q + 1] ** 2 + x[RB_Q + 2] ** 2 + x[RB_Q + 3] ** 2)
    for i in range(4):
        x[RB_Q + i] /= n


@kernel(inline=True)
def euler_from_quaternion_into(q0, q1, q2, q3, out, o):
    """ZYX Euler angles ``(phi, theta, psi)`` of the rotation ``q`` into ``out[o:o+3]``."""
    r31 = 2.0 * (q1 * q3 - q0 * q2)
    r32 = 2.0 * (q2 * q3 + q0 * q1)
    r33 = 1.0 - 2.0 * (q1 * q1 + q2 * q2)
    r21 = 2.0 * (q1 * q2 + q0 * q3)
    r11 = 1.0 - 2.0 * (q2 * q2 + q3 * q3)
    out[o] = math.atan2(r32, r33)
    out[o + 1] = -math.asin(min(1.0, max(-1.0, r31)))
    out[o + 2] = math.atan2(r21, r11)


@kernel(inline=True)
def euler_rates_into(phi, theta, w0, w1, w2, out, o):
    """``Theta' = W(Theta) omega`` (ZYX) into ``out[o:o+3]``."""
    sf, cf = math.sin(phi), math.cos(phi)
    ct = math.cos(theta)
    ct = ct if abs(ct) > 1e-9 else 1e-9
    tt = math.sin(theta) / ct
    out[o] = w0 + sf * tt * w1 + cf * tt * w2
    out[o + 1] = cf * w1 - sf * w2
    out[o + 2] = (sf * w1 + cf * w2) / ct


@kernel(inline=True)
def body_rates_from_euler_rates(phi, theta, dphi, dtheta, dpsi):
    """``omega = W(Theta)^-1 Theta'`` (ZYX): body rates of Euler-angle rates (the inverse of
    :func:`euler_rates_into`)."""
    w0 = dphi - math.sin(theta) * dpsi
    w1 = math.cos(phi) * dtheta + math.sin(phi) * math.cos(theta) * dpsi
    w2 = -math.sin(phi) * dtheta + math.cos(phi) * math.cos(theta) * dpsi
    return w0, w1, w2


def quaternion_wxyz_from_euler(phi: float, theta: float, psi: float) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` of the ZYX Euler angles (radians).

    Parameters
    ----------
    phi, theta, psi : float
        Roll, pitch, yaw [rad].
    """
    cf, sf = math.cos(phi / 2), math.sin(phi / 2)
    ct, st = math.cos(theta / 2), math.sin(theta / 2)
    cp, sp = math.cos(psi / 2), math.sin(psi / 2)
    return np.array([cf * ct * cp + sf * st * sp, sf * ct * cp - cf * st * sp,
                     cf * st * cp + sf * ct * sp, cf * ct * sp - sf * st * cp])


def euler_from_quaternion_wxyz(q) -> np.ndarray:
    """ZYX Euler angles ``(phi, theta, psi)`` [rad] of unit quaternion(s) ``[..., 4]``.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        ``[w, x, y, z]``.
    """
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    phi = np.arctan2(2 * (y * z + w * x), 1 - 2 * (x * x + y * y))
    theta = -np.arcsin(np.clip(2 * (x * z - w * y), -1, 1))
    psi = np.arctan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))
    return np.stack([phi, theta, psi], axis=-1)


@kernel(inline=True)
def ground_contact(x, pc):
    """Inelastic contact with the ground plane ``z = pc[PC_GROUND]`` after a plant step (same
    state layout ``[P, P', ...]`` for both plants). Below the plane: an impact faster than
    :data:`IMPACT_SPEED` returns True (crashed); otherwise the vehicle is put back on the plane
    with no downward or horizontal velocity (it rests until its thrust lifts it)."""
    g = pc[PC_GROUND]
    if x[2] >= g:
        return False
    if x[5] < -IMPACT_SPEED:
        return True
    x[2] = g
    x[3] = 0.0
    x[4] = 0.0
    if x[5] < 0.0:
        x[5] = 0.0
    return False
