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
    F    = m_h (a_sp + g e3), tilt <= tilt_max (vertical kept, horizontal shortened), then
           |F| <= u1_max with vertical priority and a horizontal margin (thrust vector)
    q_sp from b3 = F/|F| and psi_d; e = reduced-then-full attitude error, yaw weighted
    w_sp = K_a e (rate limits)                       (attitude P, Brescianini et al. 2013)
    tau  = J (K_w (w_sp - w) + K_wi int(w_sp - w) - K_wd w'_f)   (rate PID, in body axes)
    u1 = |F|,  u2 = tau_x / l,  u3 = tau_y / l,  u4 = tau_z / c_d  (eq. (1) of the paper)

``m_h`` is the hover-thrust estimate over ``g`` (PX4's ``mc_hover_thrust_estimator``, on by
default, ``MPC_USE_HTE``): a one-state Kalman filter of ``beta = 1 / m_h`` on the vertical specific
force ``s_z = beta T_z`` (``T_z`` the vertical part of the thrust the rotors deliver, ``s_z``
the accelerometer's, both as the controller reads them), with PX4's figures rescaled from its
normalised thrust (process noise ``MPC_HTE_HT_NOISE`` 0.0036 over a hover thrust of 0.65,
initial error ``MPC_HTE_HT_ERR_INIT`` 0.1 likewise, acceleration variance 5 m^2/s^4, the
innovation gated at ``MPC_HTE_ACC_GATE`` 3 sigma), estimating only while ``|v_z| < 2`` m/s
and ``|v_xy| < 10`` m/s (``MPC_HTE_VZ_THR``, ``MPC_HTE_VXY_THR``) and kept within half and twice
the model's mass; ``hover_thrust = "model"`` flies the model's mass. The thrust limit is
PX4's ``PositionControl::_accelerationControl``: the vertical demand keeps priority up to
what leaves ``MPC_THR_XY_MARG`` (0.3) of the maximum thrust for the horizontal, which gets the
rest.

Anti-windup as PX4 does it with the allocator's report: the velocity integral is
back-calculated with the part of ``a_sp`` the tilt and thrust limits removed, and a rate
integral does not grow on a channel whose applied input differs from the command (the actuation
reports both). The rate D acts on the measured rate's derivative (a backward difference through
a first-order low-pass at ``IMU_DGYRO_CUTOFF``, 30 Hz), as PX4's rate controller does.
Departures: no velocity D (``MPC_XY_VEL_D_ACC`` 0.2, on the velocity's derivative, is small),
no velocity or acceleration setpoint limits beyond the tilt and thrust limits (the references
here are smooth), and the moments are scaled by the controller's inertia so the gains are
rates (PX4 normalises by its mixer instead). The yaw weight as PX4's ``AttitudeControl``
applies it: the yaw gain is divided by the weight before the weighted error multiplies it, so
that a small yaw error sees ``MC_YAW_P`` and only a large one is deprioritised.

Gains (:class:`PIDGains`): PX4 v1.14's defaults (``PX4_DEFAULTS``): position ``MPC_XY_P`` 0.95,
``MPC_Z_P`` 1.0; velocity ``MPC_XY_VEL_P_ACC`` 1.8, ``MPC_XY_VEL_I_ACC`` 0.4, ``MPC_Z_VEL_P_ACC``
4.0, ``MPC_Z_VEL_I_ACC`` 2.0; attitude ``MC_ROLL_P`` = ``MC_PITCH_P`` 6.5, ``MC_YAW_P`` 2.8,
``MC_YAW_WEIGHT`` 0.4; ``MPC_TILTMAX_AIR`` 45 deg. The rate loop's (``MC_ROLLRATE_P`` 0.15,
``MC_ROLLRATE_I`` 0.2, ``MC_ROLLRATE_D`` 0.003, ``MC_YAWRATE_P`` 0.2, ``MC_YAWRATE_I`` 0.1,
``MC_YAWRATE_D`` 0) act on a torque normalised by the airframe's authority; here they are
scaled by the F450's (rotor-level, ``f_max`` 7.5 N): ``K_w = P l f_max / J_x`` for roll and
pitch, ``P c_d 2 f_max / J_z`` for yaw, likewise ``I`` and ``D``.
:meth:`PIDGains.procedure` is the equal-bandwidth set of ``docs/controllers.md`` (``--gains
procedure``): pole placement of each P-P cascade, inner ``K = a + b``, outer ``K = a b / (a +
b)`` for the poles ``-a, -b``: the position loop RAS-BSC's Table 2 poles (``-k1, -k2``), the
attitude cascade ``-4, -8`` (roll, pitch) and ``-2, -4`` (yaw) rad/s; each integrator's pole ten
times below the slower pole of its loop (``K_i = 0.1 min(a, b) (a + b)``). Its position
stiffness is 5.6 (x, y) and 39 (z) times below PX4's, its velocity integrator 9 and 114 times.

Measurements: position, velocity, attitude and body angular velocity (a navigation filter's, by
default, as PX4 flies on EKF2), and for the hover-thrust estimate the specific force and the
delivered thrust; it does not use the ESO.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from quadtrack import _validate as v
from quadtrack._jit import kernel
from quadtrack._math import quat_from_euler_zyx, quat_mul
from quadtrack.control.procedure import ATTITUDE_POLES, POSITION_POLES, integral_gain
from quadtrack.control.setpoints import desired_axes, limit_thrust_priority
from quadtrack.control.spec import IMU_F, IMU_U, IO_ATT, IO_U, ControllerSpec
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
P_HTE = 20  # 1: the hover-thrust estimator
P_XY_MARG = 21  # horizontal thrust margin, a fraction of the maximum
P_KWD = 22  # rate D [-] (3)
P_DWC = 25  # the rate derivative's low-pass cutoff [rad/s]
P_SIZE = 26

# State.
CS_VI = 0  # velocity-error integral (3)
CS_WI = 3  # rate-error integral (3)
CS_HTE = 6  # the hover-thrust estimator: beta - 1, its variance less the initial one
CS_W = 8  # the last period's measured body rate (3)
CS_DW = 11  # its filtered derivative (3)
CS_HAVE_W = 14
CS_SIZE = 15
# Per-period scratch (the command and the desired attitude go to the I/O block ``io``).
A_EV = 0  # velocity error (3)
A_AW = 3  # a_sp removed by the limits, over K_v (3)
A_EW = 6  # rate error (3)
A_HTE = 9  # the estimator's new state (2)
A_W = 11  # this period's body rate (3) and filtered derivative (3)
AUX_SIZE = 17

# The hover-thrust estimator (PX4 mc_hover_thrust_estimator, rescaled to beta = m / m_h).
HTE_Q = (0.0036 / 0.65) ** 2  # process noise [1/s]
HTE_P0 = (0.1 / 0.65) ** 2  # initial variance
HTE_R = 5.0  # acceleration noise variance [m^2/s^4]
HTE_GATE = 3.0
HTE_VZ = 2.0  # [m/s]
HTE_VXY = 10.0  # [m/s]
HOVER_THRUSTS = ("estimate", "model")

#: PX4 v1.14's rate gains (normalised torque per rad/s) scaled by the F450's authority: roll
#: and pitch l f_max / J_x = 0.225 * 7.5 / 0.0121, yaw c_d 2 f_max / J_z = 0.05 * 15 / 0.0223.
_RP_AUTH = 0.225 * 7.5 / 0.0121
_YAW_AUTH = 0.05 * 15.0 / 0.0223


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
    kw, kwi, kwd : tuple of 3 floats
        Body-rate P [1/s], I [1/s^2] and D [-] (moments are ``J`` times them; D on the
        measured rate's filtered derivative).
    d_cutoff_hz : float
        Cutoff of the rate derivative's first-order low-pass [Hz] (``IMU_DGYRO_CUTOFF``).
    tilt_max_deg : float
        Largest tilt of the thrust vector [deg].
    yaw_weight : float
        Weight of the yaw error after the reduced attitude (0: yaw ignored, 1: full attitude);
        the yaw gain is divided by it, as PX4 does, so a small yaw error sees ``ka[2]``.
    hover_thrust : {"estimate", "model"}
        The mass the thrust is scaled with: the hover-thrust estimator's, or the model's.
    xy_margin : float
        Share of the maximum thrust kept for the horizontal when the vertical demand takes
        priority (``MPC_THR_XY_MARG``), in [0, 1).

    The defaults are PX4 v1.14's (module docstring); :meth:`procedure` is the equal-bandwidth
    set.
    """

    kp: tuple[float, float, float] = (0.95, 0.95, 1.0)
    kv: tuple[float, float, float] = (1.8, 1.8, 4.0)
    kvi: tuple[float, float, float] = (0.4, 0.4, 2.0)
    ka: tuple[float, float, float] = (6.5, 6.5, 2.8)
    kw: tuple[float, float, float] = (0.15 * _RP_AUTH, 0.15 * _RP_AUTH, 0.2 * _YAW_AUTH)
    kwi: tuple[float, float, float] = (0.2 * _RP_AUTH, 0.2 * _RP_AUTH, 0.1 * _YAW_AUTH)
    kwd: tuple[float, float, float] = (0.003 * _RP_AUTH, 0.003 * _RP_AUTH, 0.0)
    d_cutoff_hz: float = 30.0
    tilt_max_deg: float = 45.0
    yaw_weight: float = 0.4
    hover_thrust: str = "estimate"
    xy_margin: float = 0.3

    @classmethod
    def procedure(cls) -> PIDGains:
        """The stated equal-bandwidth procedure's gains (``docs/controllers.md``): RAS-BSC's
        Table 2 position poles, attitude poles -4, -8 (roll, pitch), -2, -4 rad/s (yaw), each
        integrator a decade below its loop."""
        return cls(kp=tuple(_outer(a, b) for a, b in POSITION_POLES),
                   kv=tuple(_inner(a, b) for a, b in POSITION_POLES),
                   kvi=tuple(integral_gain(a, b) for a, b in POSITION_POLES),
                   ka=tuple(_outer(a, b) for a, b in ATTITUDE_POLES),
                   kw=tuple(_inner(a, b) for a, b in ATTITUDE_POLES),
                   kwi=tuple(integral_gain(a, b) for a, b in ATTITUDE_POLES),
                   kwd=(0.0, 0.0, 0.0))

    def __post_init__(self) -> None:
        for name in ("kp", "kv", "ka", "kw"):
            object.__setattr__(self, name, v.vector(name, getattr(self, name), 3, v.positive))
        object.__setattr__(self, "d_cutoff_hz", v.positive("d_cutoff_hz", self.d_cutoff_hz))
        for name in ("kvi", "kwi", "kwd"):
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
        v.choice("hover_thrust", self.hover_thrust, HOVER_THRUSTS)
        mg = v.nonnegative("xy_margin", self.xy_margin)
        if not mg < 1.0:
            raise InputError("xy_margin", mg, "must be below 1")
        object.__setattr__(self, "xy_margin", mg)

    def replace(self, **changes) -> PIDGains:
        """Copy with some gains changed (validated again)."""
        return replace(self, **changes)

    def pack(self) -> np.ndarray:
        """Flat float64 array read by the kernels (layout ``P_*``)."""
        ka = list(self.ka)
        if self.yaw_weight > 1e-4:  # PX4: the yaw gain over the weight that scales its error
            ka[2] /= self.yaw_weight
        return np.array([*self.kp, *self.kv, *self.kvi, *ka, *self.kw, *self.kwi,
                         math.tan(math.radians(self.tilt_max_deg)), self.yaw_weight,
                         1.0 if self.hover_thrust == "estimate" else 0.0, self.xy_margin,
                         *self.kwd, 2.0 * math.pi * self.d_cutoff_hz])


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


@kernel(inline=True)
def hover_thrust_update(q0, q1, q2, q3, rates, imu, cs, m, dt, aux):
    """One step of the hover-thrust estimator into ``aux[A_HTE:A_HTE+2]`` (the commit keeps
    it) at the measured attitude ``q``; returns ``beta`` (the model's mass over the estimated
    one)."""
    beta = 1.0 + cs[CS_HTE]
    p = HTE_P0 + cs[CS_HTE + 1] + HTE_Q * dt
    # the vertical specific force and thrust: the third row of R(q)
    r20 = 2.0 * (q1 * q3 - q0 * q2)
    r21 = 2.0 * (q2 * q3 + q0 * q1)
    r22 = 1.0 - 2.0 * (q1 * q1 + q2 * q2)
    sz = r20 * imu[IMU_F] + r21 * imu[IMU_F + 1] + r22 * imu[IMU_F + 2]
    h = imu[IMU_U] * r22 / m  # T_z / m
    vxy = math.sqrt(rates[0] * rates[0] + rates[1] * rates[1])
    if abs(rates[2]) < HTE_VZ and vxy < HTE_VXY and h > 0.0:
        s = h * h * p + HTE_R
        nu = sz - beta * h
        if nu * nu <= HTE_GATE * HTE_GATE * s:
            k = p * h / s
            beta += k * nu
            p -= k * h * p
    beta = min(2.0, max(0.5, beta))
    aux[A_HTE] = beta - 1.0
    aux[A_HTE + 1] = p - HTE_P0
    return beta


@kernel
def pid_compute(y, rates, ref, imu, cs, gp, cvp, umax, dt, io, aux):
    """The commanded ``u1..u4`` into ``io[IO_U:IO_U+4]``, the desired attitude (ZYX) into
    ``io[IO_ATT:IO_ATT+3]`` and the errors the integrals need (``A_*``)."""
    g = cvp[V_G]
    m = cvp[V_MASS]
    q0, q1, q2, q3 = quat_from_euler_zyx(y[3], y[4], y[5])  # the measured attitude
    if gp[P_HTE] != 0.0:
        m = m / hover_thrust_update(q0, q1, q2, q3, rates, imu, cs, cvp[V_MASS], dt, aux)
    else:
        aux[A_HTE] = cs[CS_HTE]
        aux[A_HTE + 1] = cs[CS_HTE + 1]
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
    s0, s1, s2, n, _cut = limit_thrust_priority(ax0, ax1, ax2, g, gp[P_TILT_TAN], umax[0] / m,
                                                gp[P_XY_MARG])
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
    d0, d1, d2, d3 = quat_from_euler_zyx(phi_d, theta_d, yaw_d)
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
    qr0, qr1, qr2, qr3 = quat_mul(r0, r1, r2, r3, q0, q1, q2, q3)  # reduced setpoint
    # q_mix = q_red^-1 q_sp: the yaw left once the z-axes agree; scale it by the weight
    m0, _m1, _m2, m3 = quat_mul(qr0, -qr1, -qr2, -qr3, d0, d1, d2, d3)
    if m0 < 0.0:  # canonical form
        m0, m3 = -m0, -m3
    m0 = min(1.0, max(-1.0, m0))
    m3 = min(1.0, max(-1.0, m3))
    w = gp[P_YAW_W]
    ya = w * math.acos(m0)
    yb = w * math.asin(m3)
    sp0, sp1, sp2, sp3 = quat_mul(qr0, qr1, qr2, qr3, math.cos(ya), 0.0, 0.0, math.sin(yb))
    # error quaternion in the body frame: q_e = q^-1 q_sp; rate setpoint 2 K_a sign(w) vec
    g0, g1, g2, g3 = quat_mul(q0, -q1, -q2, -q3, sp0, sp1, sp2, sp3)
    sgn = 1.0 if g0 >= 0.0 else -1.0
    w0, w1, w2 = body_rates_from_euler_rates(y[3], y[4], rates[3], rates[4], rates[5])
    ws = (2.0 * gp[P_KA] * sgn * g1, 2.0 * gp[P_KA + 1] * sgn * g2,
          2.0 * gp[P_KA + 2] * sgn * g3)
    wm = (w0, w1, w2)
    # the measured rate's derivative: a backward difference through a first-order low-pass
    wc = gp[P_DWC] * dt
    alpha = wc / (1.0 + wc)
    io[IO_U] = u1
    for i in range(3):
        ew = ws[i] - wm[i]
        aux[A_EW + i] = ew
        aux[A_W + i] = wm[i]
        dw = cs[CS_DW + i]
        if cs[CS_HAVE_W] != 0.0 and dt > 0.0:
            dw += alpha * ((wm[i] - cs[CS_W + i]) / dt - dw)
        aux[A_W + 3 + i] = dw
        tau = cvp[V_J + i] * (gp[P_KW + i] * ew + gp[P_KWI + i] * cs[CS_WI + i]
                              - gp[P_KWD + i] * dw)
        io[IO_U + 1 + i] = tau / (cvp[V_CD] if i == 2 else cvp[V_ARM])


@kernel
def pid_commit(u_app, cs, gp, io, aux, dt):
    """Advance the integrals: velocity with back-calculation of what the limits removed, rates
    only on channels whose applied input equals the command (the allocator's report)."""
    for i in range(3):
        cs[CS_VI + i] += dt * (aux[A_EV + i] - aux[A_AW + i])
        if u_app[1 + i] == io[IO_U + 1 + i]:
            cs[CS_WI + i] += dt * aux[A_EW + i]
    cs[CS_HTE] = aux[A_HTE]
    cs[CS_HTE + 1] = aux[A_HTE + 1]
    for i in range(3):
        cs[CS_W + i] = aux[A_W + i]
        cs[CS_DW + i] = aux[A_W + 3 + i]
    cs[CS_HAVE_W] = 1.0


# Tuning search space (control/space.py): log scale, spanning both the stated procedure's gains
# (a factor of five either way) and PX4's defaults (a factor of three either way) in this
# module's units (PX4 v1.14 parameter reference: MPC_XY_P 0.95, MPC_Z_P 1.0, MPC_XY_VEL_P_ACC
# 1.8, MPC_XY_VEL_I_ACC 0.4, MPC_Z_VEL_P_ACC 4.0, MPC_Z_VEL_I_ACC 2.0, MC_ROLL_P / MC_PITCH_P
# 6.5, MC_YAW_P 2.8; the rate gains scaled by the F450's authority, as the defaults). The
# procedure's integrators are ten times below their loop; PX4 flies ones near it, so the space
# must reach them.
from quadtrack.control.space import Dim, around, spanning  # noqa: E402

#: PX4's defaults in this module's units, per dim.
PX4_DEFAULTS = {"kp.xy": 0.95, "kp.z": 1.0, "kv.xy": 1.8, "kv.z": 4.0, "kvi.xy": 0.4,
                "kvi.z": 2.0, "ka.rp": 6.5, "ka.yaw": 2.8, "kw.rp": 0.15 * _RP_AUTH,
                "kw.yaw": 0.2 * _YAW_AUTH, "kwi.rp": 0.2 * _RP_AUTH, "kwi.yaw": 0.1 * _YAW_AUTH}


def _dim(name: str, field: str, comp: tuple[int, ...], value: float, unit: str) -> Dim:
    return spanning(around(name, field, comp, value, unit), PX4_DEFAULTS.get(name))


_G = PIDGains.procedure()
SEARCH_SPACE: tuple[Dim, ...] = tuple(
    _dim(f"{k}.{axes}", k, comp, getattr(_G, k)[comp[0]], unit)
    for k, unit in (("kp", "1/s"), ("kv", "1/s"), ("kvi", "1/s^2"), ("ka", "1/s"),
                    ("kw", "1/s"), ("kwi", "1/s^2"))
    for axes, comp in ((("xy", (0, 1)), ("z", (2,))) if k in ("kp", "kv", "kvi")
                       else (("rp", (0, 1)), ("yaw", (2,))))
)
#: Kept at PX4's defaults.
SEARCH_FIXED: tuple[str, ...] = ("tilt_max_deg", "yaw_weight", "hover_thrust", "xy_margin",
                                 "kwd", "d_cutoff_hz")


@kernel(inline=True)
def pid_diagnostics(cs, diag, before_commit):
    """The recorded integrals of the velocity and rate errors and the hover-thrust estimate's
    mass over the model's (after the commit)."""
    if not before_commit:
        for i in range(3):
            diag[i] = cs[CS_VI + i]
            diag[3 + i] = cs[CS_WI + i]
        diag[6] = 1.0 / (1.0 + cs[CS_HTE])  # the hover-thrust estimate's mass over the model's


def hover_loops(gains: PIDGains, scenario, hover) -> dict:
    """The PX4 cascade's loops at hover (:mod:`quadtrack.analysis.margins`): rate ``L_w = (k_w +
    k_wi/s + k_wd s w_c / (s + w_c)) A D_att / s``; attitude ``L_a = k_a T_w / s`` (the yaw's too: a
    small yaw error sees ``k_a``, the weight only orders large ones); the hover-thrust estimator is
    slow (its gain ``p h / (h^2 p + R)``, a time constant of minutes at hover) and left out;
    velocity ``L_v = (k_v + k_vi/s) T_a D_pos / s`` (x, y: the tilt closes through the attitude
    loop, ``a = g theta``); vertical velocity ``L_vz = (k_v + k_vi / s) A D_pos / s``; position
    ``L_p = k_p T_v / s``."""
    s, A, closed = hover.s, hover.A, hover.closed
    loops: dict = {}
    for ax, i in (("rp", 0), ("yaw", 2)):
        wc = 2.0 * math.pi * gains.d_cutoff_hz
        Lw = ((gains.kw[i] + gains.kwi[i] / s + gains.kwd[i] * s * wc / (s + wc)) * A
              * hover.d_att / s)
        La = gains.ka[i] * closed(Lw) / s  # the yaw's: PX4 divides its gain by the weight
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
    defaults_source="PX4 v1.14's parameters (PX4_DEFAULTS; the rate loop's scaled by the "
                    "F450's torque authority); the equal-bandwidth procedure is "
                    "PIDGains.procedure() (--gains procedure)",
    measurements=("position", "attitude", "velocity", "angular_rate", "specific_force"),
    uses_estimate=False,
    navigation="ekf",
    gains=PIDGains, state_size=CS_SIZE, aux_size=AUX_SIZE,
    compute="pid_compute(y, rates, ref, imu, cs, gp, cvp, umax, dt, io, aux)",
    commit="pid_commit(u_app, cs, gp, io, aux, dt)",
    diagnose="pid_diagnostics(cs, diag, before_commit)",
    diagnostics=(("vel_int_x", "m"), ("vel_int_y", "m"), ("vel_int_z", "m"),
                 ("rate_int_x", "rad"), ("rate_int_y", "rad"), ("rate_int_z", "rad"),
                 ("mass_ratio", "-")),
    search_space=SEARCH_SPACE, search_fixed=SEARCH_FIXED, certificate="hover_margins",
    hover_loops=hover_loops),)
