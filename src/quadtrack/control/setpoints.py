"""Shared setpoint kernels of the baselines: the thrust vector within its tilt and thrust limits,
as PX4's position controller applies them (``ControlMath::limitTilt``, then the thrust
magnitude), the desired body axes from a thrust direction and a heading (PX4's
``bodyzToAttitude``, the geometric law's ``R_d``), the collective thrust that holds a vertical
force, and the rates of the desired roll and pitch along the reference."""

from __future__ import annotations

import math

from quadtrack._jit import kernel

__all__: list[str] = []

#: The vertical-force thrust divides by at least cos 60 deg (at most twice the vertical demand).
VERTICAL_MIN_COS = 0.5


@kernel(inline=True)
def limit_tilt(a0, a1, a2, g, tilt_tan):
    """``F/m = a + g e3`` with its tilt at most ``atan(tilt_tan)`` (PX4's
    ``ControlMath::limitTilt``: the vertical part kept, never downward, the horizontal
    shortened); returns ``(s0, s1, s2, |horizontal|, cut)``."""
    s0, s1, s2 = a0, a1, max(a2 + g, 0.0)
    cut = a2 + g < 0.0
    h = math.sqrt(s0 * s0 + s1 * s1)
    lim = tilt_tan * s2
    if h > lim:
        k = lim / h if h > 0.0 else 0.0
        s0 *= k
        s1 *= k
        h = lim
        cut = True
    return s0, s1, s2, h, cut


@kernel(inline=True)
def limit_thrust_vector(a0, a1, a2, g, tilt_tan, tmax):
    """``F/m = a + g e3`` within its tilt (:func:`limit_tilt`) and its norm at most ``tmax``;
    returns ``(s0, s1, s2, |s|)``."""
    s0, s1, s2, _h, _cut = limit_tilt(a0, a1, a2, g, tilt_tan)
    n = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
    if n > tmax:
        k = tmax / n
        s0 *= k
        s1 *= k
        s2 *= k
        n = tmax
    return s0, s1, s2, n


@kernel(inline=True)
def limit_thrust_priority(a0, a1, a2, g, tilt_tan, tmax, margin):
    """``F/m = a + g e3`` with its tilt at most ``atan(tilt_tan)`` (vertical part kept, the
    horizontal shortened, never downward), then within ``tmax`` as PX4's position controller
    limits it (``PositionControl::_accelerationControl``, ``MPC_THR_XY_MARG``): the vertical
    part keeps priority up to what leaves ``min(|horizontal|, margin tmax)`` for the
    horizontal, which then gets what remains; returns ``(s0, s1, s2, |s|, cut)``, ``cut``
    whether a limit shortened it."""
    s0, s1, s2, h, cut = limit_tilt(a0, a1, a2, g, tilt_tan)
    kept = min(h, margin * tmax)
    zmax = math.sqrt(max(tmax * tmax - kept * kept, 0.0))
    if s2 > zmax:
        s2 = zmax
        cut = True
    hmax = math.sqrt(max(tmax * tmax - s2 * s2, 0.0))
    if h > hmax:
        k = hmax / h
        s0 *= k
        s1 *= k
        cut = True
    return s0, s1, s2, math.sqrt(s0 * s0 + s1 * s1 + s2 * s2), cut


@kernel(inline=True)
def desired_axes(b30, b31, b32, psi, f0, f1, f2):
    """Body x and y axes of the desired attitude whose z axis is the unit vector ``b3`` and whose
    heading is ``psi``: ``b2 = b3 x b1_c / |b3 x b1_c|`` with ``b1_c = (cos psi, sin psi, 0)``,
    ``b1 = b2 x b3``; ``f`` (a unit vector) stands in for ``b2`` when ``b3`` is along ``b1_c``.
    Returns ``(b10, b11, b12, b20, b21, b22)``."""
    c1, s1 = math.cos(psi), math.sin(psi)
    a0 = -b32 * s1
    a1 = b32 * c1
    a2 = b30 * s1 - b31 * c1
    na = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    if na < 1e-9:
        a0, a1, a2, na = f0, f1, f2, 1.0
    b20, b21, b22 = a0 / na, a1 / na, a2 / na
    return (b21 * b32 - b22 * b31, b22 * b30 - b20 * b32, b20 * b31 - b21 * b30, b20, b21, b22)



@kernel(inline=True)
def attitude_rates_along_reference(w0, w1, w2, sp, cp, j0, j1, j2, dpsi):
    """Time derivatives of ``phi_d = asin((w0 s - w1 c) / |w|)`` and ``theta_d = atan2(w0 c + w1 s,
    w2)`` (ZYX, ``s, c`` the sine and cosine of ``psi_d``) with ``w' = (j0, j1, j2)`` (the
    reference's jerk: the feedback part of ``w`` held) and ``psi_d' = dpsi``; returns
    ``(phi_d', theta_d')``, zero where the map is singular."""
    dphi = 0.0
    dtheta = 0.0
    nw = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    if nw > 1e-12:
        a = (w0 * sp - w1 * cp) / nw
        dn = (w0 * j0 + w1 * j1 + w2 * j2) / nw
        da = (j0 * sp + w0 * cp * dpsi - j1 * cp + w1 * sp * dpsi - a * dn) / nw
        ca = 1.0 - a * a
        if ca > 1e-12:
            dphi = da / math.sqrt(ca)
    pn = w0 * cp + w1 * sp
    den = pn * pn + w2 * w2
    if den > 1e-12:
        dtheta = ((j0 * cp - w0 * sp * dpsi + j1 * sp + w1 * cp * dpsi) * w2 - pn * j2) / den
    return dphi, dtheta


@kernel(inline=True)
def vertical_thrust(m, fz, b3z):
    """Collective thrust whose vertical part is ``m fz`` along a body z-axis whose vertical
    component is ``b3z``: ``m max(fz, 0) / max(b3z, VERTICAL_MIN_COS)``."""
    return m * max(0.0, fz) / max(b3z, VERTICAL_MIN_COS)
