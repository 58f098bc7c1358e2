"""Cascaded PID in the shape of PX4's multicopter controllers.

Sources: the PX4 Autopilot user and developer guide, "Controller Diagrams: Multicopter Control
Architecture" (position P -> velocity PID with acceleration feed-forward -> thrust vector with
tilt and thrust limits -> attitude P -> rate PID -> allocation), and for the attitude step
D. Brescianini, M. Hehn, R. D'Andrea, "Nonlinear quadrocopter attitude control", Technical
Report, ETH Zurich, 2013 (reduced attitude first, yaw with a lower weight), as PX4's
``AttitudeControl`` implements it. Written here from those descriptions, in quadtrack's world
z-up frame, per control period:

    v_sp = K_p (p_d - p) + v_d                      (position P, velocity feed-forward)
    a_sp = K_v (v_sp - v) + K_vi int(v_sp - v) + a_d (velocity PI, acceleration feed-forward)
    F    = m (a_sp + g e3), tilt <= tilt_max (vertical kept, horizontal shortened),
           |F| <= u1_max                            (thrust vector)
    q_sp from b3 = F/|F| and psi_d; e = reduced-then-full attitude error, yaw weighted
    w_sp = K_a e (rate limits)                       (attitude P, Brescianini et al. 2013)
    tau  = J (K_w (w_sp - w) + K_wi int(w_sp - w))   (rate PI, in body axes)
    u1 = |F|,  u2 = tau_x / l,  u3 = tau_y / l,  u4 = tau_z / c_d  (eq. (1) of the paper)

Anti-windup as PX4 does it with the allocator's report: the velocity integral is
back-calculated with the part of ``a_sp`` the tilt and thrust limits removed, and a rate
integral does not grow on a channel whose applied input differs from the command (the actuation
reports both). Departures: no derivative terms (PX4's defaults for the rate D are small and the
engine gives no angular acceleration), no velocity or acceleration setpoint limits beyond the
tilt and thrust limits (the references here are smooth), and the moments are scaled by the
controller's inertia so the gains are rates (PX4 normalises by its mixer instead).

Gains (:class:`PIDGains`), by the stated procedure of ``docs/controllers.md``: pole placement
of each P-P cascade, inner ``K = a + b``, outer ``K = a b / (a + b)`` for the poles ``-a, -b``:
the position loop gets RAS-BSC's Table 2 poles (``-k1, -k2``), the attitude cascade ``-4, -8``
(roll, pitch) and ``-2, -4`` (yaw) rad/s, five and ten times the fastest position pole; each
integrator's pole ten times below the slower pole of its loop (``K_i = 0.1 min(a, b) (a +
b)``); tilt limit 45 deg and yaw weight 0.4 (PX4's defaults ``MPC_TILTMAX_AIR``,
``MC_YAW_WEIGHT``).

Measurements: position, velocity, attitude and body angular velocity; it does not use the ESO.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from quadtrack import _validate as v
from quadtrack._jit import kernel
from quadtrack.control.procedure import ATTITUDE_POLES, POSITION_POLES, integral_gain
from quadtrack.control.setpoints import desired_axes, limit_thrust_vector
from quadtrack.control.spec import IO_ATT, IO_U, ControllerSpec
from quadtrack.errors import InputError
from quadtrack.plant.rigid_body import body_rates_from_euler_rates
from quadtrack.reference.trajectory import REF_A, REF_P, REF_PSI, REF_V
from quadtrack.vehicle.params import V_ARM, V_CD, V_G, V_J, V_MASS

__all__ = ["PIDGains"]

# Packed gains.
P_KP = 0  # position P [1/s] (3)
P_KV = 3  # velocity P [1/s] (3)
P_KVI = 6  # velocity I [1/s^2] (3)
P_KA = 9  # attitude P [1/s] (3)
P_KW = 12  # rate P [1/s] (3)
P_KWI = 15  # rate I [1/s^2] (3)
P_TILT_TAN = 18  # tan(tilt_max)
P_YAW_W = 19  # yaw weight
P_SIZE = 20

# State.
CS_VI = 0  # velocity-error integral (3)
CS_WI = 3  # rate-error integral (3)
CS_SIZE = 6
# Per-period scratch (the command and the desired attitude go to the I/O block ``io``).
A_EV = 0  # velocity error (3)
A_AW = 3  # a_sp removed by the limits, over K_v (3)
A_EW = 6  # rate error (3)
AUX_SIZE = 9


# The closed-loop poles per axis are the stated procedure's (control/procedure.py).


def _outer(a: float, b: float) -> float:
    """Outer P gain of a P-P cascade with closed-loop poles -a, -b: ``a b / (a + b)``."""
    return a * b / (a + b)


def _inner(a: float, b: float) -> float:
    """Inner P gain of that cascade: ``a + b``."""
    return a + b


@dataclass(frozen=True, kw_only=True)
class PIDGains:
    """Gains of the PX4-style cascade (per axis x, y, z or roll, pitch, yaw).

    Parameters
    ----------
    kp : tuple of 3 floats
        Position P [1/s].
    kv, kvi : tuple of 3 floats
        Velocity P [1/s] and I [1/s^2].
    ka : tuple of 3 floats
        Attitude P [1/s].
    kw, kwi : tuple of 3 floats
        Body-rate P [1/s] and I [1/s^2] (moments are ``J`` times them).
    tilt_max_deg : float
        Largest tilt of the thrust vector [deg].
    yaw_weight : float
        Weight of the yaw error after the reduced attitude (0: yaw ignored, 1: full attitude).
    """

    kp: tuple[float, float, float] = tuple(_outer(a, b) for a, b in POSITION_POLES)
    kv: tuple[float, float, float] = tuple(_inner(a, b) for a, b in POSITION_POLES)
    kvi: tuple[float, float, float] = tuple(integral_gain(a, b) for a, b in POSITION_POLES)
    ka: tuple[float, float, float] = tuple(_outer(a, b) for a, b in ATTITUDE_POLES)
    kw: tuple[float, float, float] = tuple(_inner(a, b) for a, b in ATTITUDE_POLES)
    kwi: tuple[float, float, float] = tuple(integral_gain(a, b) for a, b in ATTITUDE_POLES)
    tilt_max_deg: float = 45.0
    yaw_weight: float = 0.4

    def __post_init__(self) -> None:
        for name in ("kp", "kv", "ka", "kw"):
            object.__setattr__(self, name, v.vector(name, getattr(self, name), 3, v.positive))
        for name in ("kvi", "kwi"):
            object.__setattr__(self, name, v.vector(name, getattr(self, name), 3,
                                                    v.nonnegative))
        t = v.positive("tilt_max_deg", self.tilt_max_deg)
        if not t < 90.0:
            raise InputError("tilt_max_deg", t, "must be below 90")
        object.__setattr__(self, "tilt_max_deg", t)
        w = v.nonnegative("yaw_weight", self.yaw_weight)
        if w > 1.0:
            raise InputError("yaw_weight", w, "must be at most 1")
        object.__setattr__(self, "yaw_weight", w)

    def replace(self, **changes) -> PIDGains:
        """Copy with some gains changed (validated again)."""
        return replace(self, **changes)

    def pack(self) -> np.ndarray:
        """Flat float64 array read by the kernels (layout ``P_*``)."""
        return np.array([*self.kp, *self.kv, *self.kvi, *self.ka, *self.kw, *self.kwi,
                         math.tan(math.radians(self.tilt_max_deg)), self.yaw_weight])


@kernel(inline=True)
def _quat_zyx(phi, theta, psi):
    """Quaternion (w, x, y, z) of ZYX Euler angles."""
    cf, sf = math.cos(0.5 * phi), math.sin(0.5 * phi)
    ct, st = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cp, sp = math.cos(0.5 * psi), math.sin(0.5 * psi)
    return (cf * ct * cp + sf * st * sp, sf * ct * cp - cf * st * sp,
            cf * st * cp + sf * ct * sp, cf * ct * sp - sf * st * cp)


@kernel(inline=True)
def _qmul(a0, a1, a2, a3, b0, b1, b2, b3):
    return (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3, a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1, a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


@kernel(inline=True)
def _q_from_two_vectors(u0, u1, u2, w0, w1, w2):
    """Shortest rotation taking unit vector u to unit vector w (as a quaternion)."""
    c0 = u1 * w2 - u2 * w1
    c1 = u2 * w0 - u0 * w2
    c2 = u0 * w1 - u1 * w0
    d = u0 * w0 + u1 * w1 + u2 * w2
    if d < -1.0 + 1e-12:  # opposite: any perpendicular axis (x or y)
        if abs(u0) < 0.9:
            return 0.0, 0.0, -u2, u1  # axis u x e1, normalised below
        return 0.0, u2, 0.0, -u0
    q0 = 1.0 + d
    n = math.sqrt(q0 * q0 + c0 * c0 + c1 * c1 + c2 * c2)
    return q0 / n, c0 / n, c1 / n, c2 / n


@kernel
def pid_compute(y, rates, ref, cs, gp, cvp, umax, io, aux):
    """The commanded ``u1..u4`` into ``io[IO_U:IO_U+4]``, the desired attitude (ZYX) into
    ``io[IO_ATT:IO_ATT+3]`` and the errors the integrals need (``A_*``)."""
    m = cvp[V_MASS]
    g = cvp[V_G]
    # position P, velocity PI with feed-forward
    ax0 = ax1 = ax2 = 0.0
    for i in range(3):
        vsp = gp[P_KP + i] * (ref[REF_P + i] - y[i]) + ref[REF_V + i]
        ev = vsp - rates[i]
        aux[A_EV + i] = ev
        acc = gp[P_KV + i] * ev + gp[P_KVI + i] * cs[CS_VI + i] + ref[REF_A + i]
        if i == 0:
            ax0 = acc
        elif i == 1:
            ax1 = acc
        else:
            ax2 = acc
    # thrust vector F/m = a_sp + g e3, tilt limit (vertical kept), thrust limit
    f0, f1, f2 = ax0, ax1, ax2 + g
    s0, s1, s2, n = limit_thrust_vector(ax0, ax1, ax2, g, gp[P_TILT_TAN], umax[0] / m)
    kv0, kv1, kv2 = gp[P_KV], gp[P_KV + 1], gp[P_KV + 2]
    aux[A_AW] = (f0 - s0) / kv0  # what the limits removed, in velocity-error units
    aux[A_AW + 1] = (f1 - s1) / kv1
    aux[A_AW + 2] = (f2 - s2) / kv2
    if n > 1e-9:
        b0, b1, b2 = s0 / n, s1 / n, s2 / n
    else:
        b0, b1, b2 = 0.0, 0.0, 1.0
    u1 = m * n
    # attitude setpoint from b3 = F/|F| and psi_d (PX4's bodyzToAttitude): R_d = [b1 b2 b3]
    z0, z1, z2, _y0, _y1, y2 = desired_axes(b0, b1, b2, ref[REF_PSI], 0.0, 1.0, 0.0)
    phi_d = math.atan2(y2, b2)
    theta_d = -math.asin(min(1.0, max(-1.0, z2)))
    yaw_d = math.atan2(z1, z0)
    io[IO_ATT] = phi_d
    io[IO_ATT + 1] = theta_d
    io[IO_ATT + 2] = yaw_d
    # attitude P (Brescianini et al. 2013): reduced attitude, then yaw with its weight
    q0, q1, q2, q3 = _quat_zyx(y[3], y[4], y[5])
    d0, d1, d2, d3 = _quat_zyx(phi_d, theta_d, yaw_d)
    # body z-axes of q and q_sp in the world frame
    e0 = 2.0 * (q1 * q3 + q0 * q2)
    e1 = 2.0 * (q2 * q3 - q0 * q1)
    e2 = 1.0 - 2.0 * (q1 * q1 + q2 * q2)
    t0 = 2.0 * (d1 * d3 + d0 * d2)
    t1 = 2.0 * (d2 * d3 - d0 * d1)
    t2 = 1.0 - 2.0 * (d1 * d1 + d2 * d2)
    r0, r1, r2, r3 = _q_from_two_vectors(e0, e1, e2, t0, t1, t2)
    nr = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2 + r3 * r3)
    r0, r1, r2, r3 = r0 / nr, r1 / nr, r2 / nr, r3 / nr
    qr0, qr1, qr2, qr3 = _qmul(r0, r1, r2, r3, q0, q1, q2, q3)  # reduced setpoint
    # q_mix = q_red^-1 q_sp: the yaw left once the z-axes agree; scale it by the weight
    m0, _m1, _m2, m3 = _qmul(qr0, -qr1, -qr2, -qr3, d0, d1, d2, d3)
    if m0 < 0.0:  # canonical form
        m0, m3 = -m0, -m3
    m0 = min(1.0, max(-1.0, m0))
    m3 = min(1.0, max(-1.0, m3))
    w = gp[P_YAW_W]
    ya = w * math.acos(m0)
    yb = w * math.asin(m3)
    sp0, sp1, sp2, sp3 = _qmul(qr0, qr1, qr2, qr3, math.cos(ya), 0.0, 0.0, math.sin(yb))
    # error quaternion in the body frame: q_e = q^-1 q_sp; rate setpoint 2 K_a sign(w) vec
    g0, g1, g2, g3 = _qmul(q0, -q1, -q2, -q3, sp0, sp1, sp2, sp3)
    sgn = 1.0 if g0 >= 0.0 else -1.0
    w0, w1, w2 = body_rates_from_euler_rates(y[3], y[4], rates[3], rates[4], rates[5])
    ws = (2.0 * gp[P_KA] * sgn * g1, 2.0 * gp[P_KA + 1] * sgn * g2,
          2.0 * gp[P_KA + 2] * sgn * g3)
    wm = (w0, w1, w2)
    io[IO_U] = u1
    for i in range(3):
        ew = ws[i] - wm[i]
        aux[A_EW + i] = ew
        tau = cvp[V_J + i] * (gp[P_KW + i] * ew + gp[P_KWI + i] * cs[CS_WI + i])
        io[IO_U + 1 + i] = tau / (cvp[V_CD] if i == 2 else cvp[V_ARM])


@kernel
def pid_commit(u_app, cs, gp, io, aux, dt):
    """Advance the integrals: velocity with back-calculation of what the limits removed, rates
    only on channels whose applied input equals the command (the allocator's report)."""
    for i in range(3):
        cs[CS_VI + i] += dt * (aux[A_EV + i] - aux[A_AW + i])
        if u_app[1 + i] == io[IO_U + 1 + i]:
            cs[CS_WI + i] += dt * aux[A_EW + i]


# Tuning search space (control/space.py): log scale, spanning both the stated procedure's gains
# (a factor of five either way) and PX4's defaults (a factor of three either way) in this
# module's units (PX4 v1.14 parameter reference: MPC_XY_P 0.95, MPC_Z_P 1.0, MPC_XY_VEL_P_ACC
# 1.8, MPC_XY_VEL_I_ACC 0.4, MPC_Z_VEL_P_ACC 4.0, MPC_Z_VEL_I_ACC 2.0, MC_ROLL_P / MC_PITCH_P
# 6.5, MC_YAW_P 2.8). PX4's rate gains act on normalised torque, not comparable: the rate loop
# keeps the procedure's span. The procedure's integrators are ten times below their loop; PX4
# flies ones near it, so the space must reach them.
from quadtrack.control.space import Dim, around, spanning  # noqa: E402

#: PX4's defaults in this module's units, per dim.
PX4_DEFAULTS = {"kp.xy": 0.95, "kp.z": 1.0, "kv.xy": 1.8, "kv.z": 4.0, "kvi.xy": 0.4,
                "kvi.z": 2.0, "ka.rp": 6.5, "ka.yaw": 2.8}


def _dim(name: str, field: str, comp: tuple[int, ...], value: float, unit: str) -> Dim:
    return spanning(around(name, field, comp, value, unit), PX4_DEFAULTS.get(name))


_G = PIDGains()
SEARCH_SPACE: tuple[Dim, ...] = tuple(
    _dim(f"{k}.{axes}", k, comp, getattr(_G, k)[comp[0]], unit)
    for k, unit in (("kp", "1/s"), ("kv", "1/s"), ("kvi", "1/s^2"), ("ka", "1/s"),
                    ("kw", "1/s"), ("kwi", "1/s^2"))
    for axes, comp in ((("xy", (0, 1)), ("z", (2,))) if k in ("kp", "kv", "kvi")
                       else (("rp", (0, 1)), ("yaw", (2,))))
)
#: Kept at PX4's defaults.
SEARCH_FIXED: tuple[str, ...] = ("tilt_max_deg", "yaw_weight")


@kernel(inline=True)
def pid_diagnostics(cs, diag, before_commit):
    """The recorded integrals of the velocity and rate errors (after the commit)."""
    if not before_commit:
        for i in range(3):
            diag[i] = cs[CS_VI + i]
            diag[3 + i] = cs[CS_WI + i]


def hover_loops(gains: PIDGains, scenario, hover) -> dict:
    """The PX4 cascade's loops at hover (:mod:`quadtrack.analysis.margins`): rate ``L_w = (k_w +
    k_wi/s) A D_att / s``; attitude ``L_a = k_a T_w / s`` (the yaw's with ``yaw_weight k_a``);
    velocity ``L_v = (k_v + k_vi/s) T_a D_pos / s`` (x, y: the tilt closes through the attitude
    loop, ``a = g theta``); vertical velocity ``L_vz = (k_v + k_vi / s) A D_pos / s``; position
    ``L_p = k_p T_v / s``."""
    s, A, closed = hover.s, hover.A, hover.closed
    loops: dict = {}
    for ax, i in (("rp", 0), ("yaw", 2)):
        Lw = (gains.kw[i] + gains.kwi[i] / s) * A * hover.d_att / s
        ka = gains.ka[i] * (gains.yaw_weight if i == 2 else 1.0)
        La = ka * closed(Lw) / s
        loops[f"rate.{ax}"], loops[f"att.{ax}"] = Lw, La
        if i == 0:
            Ta = closed(La)
    for ax, i in (("xy", 0), ("z", 2)):
        inner = Ta if i == 0 else A
        Lv = (gains.kv[i] + gains.kvi[i] / s) * inner * (hover.d_hor if i == 0
                                                         else hover.d_ver) / s
        loops[f"vel.{ax}"] = Lv
        loops[f"pos.{ax}"] = gains.kp[i] * closed(Lv) / s
    return loops


SPECS = (ControllerSpec(
    name="PID", summary="PX4-style cascade: position P, velocity PID, attitude P (reduced "
                        "attitude first), rate PID",
    source="PX4 multicopter control architecture; Brescianini, Hehn & D'Andrea, Nonlinear "
           "quadrocopter attitude control, ETH Zurich 2013",
    defaults_source="the stated procedure (control/procedure.py); PX4 v1.14's own defaults "
                    "are PX4_DEFAULTS",
    measurements=("position", "attitude", "velocity", "angular_rate"), uses_estimate=False,
    navigation="ekf",
    gains=PIDGains, state_size=CS_SIZE, aux_size=AUX_SIZE,
    compute="pid_compute(y, rates, ref, cs, gp, cvp, umax, io, aux)",
    commit="pid_commit(u_app, cs, gp, io, aux, dt)",
    diagnose="pid_diagnostics(cs, diag, before_commit)",
    diagnostics=(("vel_int_x", "m"), ("vel_int_y", "m"), ("vel_int_z", "m"),
                 ("rate_int_x", "rad"), ("rate_int_y", "rad"), ("rate_int_z", "rad")),
    search_space=SEARCH_SPACE, search_fixed=SEARCH_FIXED, certificate="hover_margins",
    hover_loops=hover_loops),)
