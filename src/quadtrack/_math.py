"""Small compiled helpers shared by the kernels."""

from __future__ import annotations

import math

from quadtrack._jit import kernel

TWO_PI = 2.0 * math.pi


@kernel(inline=True)
def wrap_angle(a):
    """``a`` wrapped to ``[-pi, pi)``."""
    return a - TWO_PI * math.floor((a + math.pi) / TWO_PI)


@kernel(inline=True)
def rotation_zyx(phi, theta, psi):
    """Body-to-world rotation ``R = Rz(psi) Ry(theta) Rx(phi)`` of ZYX Euler angles, row-major
    as nine values ``(R00, R01, R02, R10, ..., R22)``."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp,
            ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp,
            -st, sf * ct, cf * ct)


@kernel(inline=True)
def body_from_world(phi, theta, psi, v0, v1, v2):
    """``R' v`` for the ZYX rotation ``R`` of ``(phi, theta, psi)``: a world vector in body
    axes."""
    R00, R01, R02, R10, R11, R12, R20, R21, R22 = rotation_zyx(phi, theta, psi)
    return (R00 * v0 + R10 * v1 + R20 * v2, R01 * v0 + R11 * v1 + R21 * v2,
            R02 * v0 + R12 * v1 + R22 * v2)


@kernel(inline=True)
def quat_from_euler_zyx(phi, theta, psi):
    """The quaternion ``(w, x, y, z)`` of the ZYX rotation ``(phi, theta, psi)``."""
    cf, sf = math.cos(0.5 * phi), math.sin(0.5 * phi)
    ct, st = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cp, sp = math.cos(0.5 * psi), math.sin(0.5 * psi)
    return (cf * ct * cp + sf * st * sp, sf * ct * cp - cf * st * sp,
            cf * st * cp + sf * ct * sp, cf * ct * sp - sf * st * cp)


@kernel(inline=True)
def quat_mul(a0, a1, a2, a3, b0, b1, b2, b3):
    """The Hamilton product ``a (x) b`` of two quaternions ``(w, x, y, z)``."""
    return (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3, a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1, a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)
