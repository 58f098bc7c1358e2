"""Incremental nonlinear dynamic inversion (INDI) under a flatness-based outer loop.

Sources: E. J. J. Smeur, Q. P. Chu, G. C. H. E. de Croon, "Adaptive incremental nonlinear
dynamic inversion for attitude control of micro air vehicles", Journal of Guidance, Control, and
Dynamics 39(3), 2016, pp. 450-461 (the inner loop), and E. Tal, S. Karaman, "Accurate tracking
of aggressive quadrotor trajectories using incremental nonlinear dynamic inversion and
differential flatness", IEEE Transactions on Control Systems Technology 29(3), 2021, pp.
1203-1218 (the outer loop and the incremental thrust vector). Written here from those papers in
quadtrack's world z-up frame. Per control period, with ``(.)_f`` a signal through one
second-order low-pass filter ``H(s) = w_f^2 / (s^2 + 2 z_f w_f s + w_f^2)`` (the same filter for
every signal that enters an increment, Smeur's synchronisation):

    a_c   = a_d + K_v (v_d - v) + K_p (p_d - p)                 (outer PD + feed-forward)
    f_e   = R (s_f - e3 u1_f / m)                               (external specific force)
    tau_c = a_c + g e3 - f_e                                    (incremental thrust vector,
                                                                 Tal & Karaman eq. (19))
            within a 45 deg tilt (vertical kept) and the thrust limit
    R_d   from b3 = tau_c / |tau_c| and psi_d,   u1 = m tau_c . R e3
    e_R   = 1/2 vee(R_d' R - R' R_d)
    Omega_d = (-b2_d . j_d, b1_d . j_d, psi_d' b3_d,z |tau_c|) / |tau_c|  (flatness: rate of the
                                                                 thrust direction from the jerk)
    w_ref = -K_a e_R + R' R_d Omega_d                           (attitude P + feed-forward)
    nu    = K_w (w_ref - w)                                     (rate P: angular acceleration)
    M     = M_f + J (nu - w'_f)                                 (INDI, Smeur eq. (11))

``s`` is the accelerometer's body specific force, ``w`` the body rate, ``w'_f`` the derivative of
the filtered rate (the filter's second state, no numerical differentiation), and ``u1_f``,
``M_f`` the filtered input the rotors deliver: on a plant with rotor states, ``eq. (1)`` of the
rotor forces ``k_f Omega^2`` from the measured rotor speeds (ESC telemetry, exact, converted
with the controller's nominal ``k_f``, so a thrust-coefficient error shows as an external force
and is cancelled like one); with per-channel actuation, the applied input of the last period
(Smeur's actuator model, here exact). ``u2 = M1 / l``, ``u3 = M2 / l``, ``u4 = M3 / c_d``.
Saturation needs no anti-windup: the increment starts from what was delivered. Without rotor-speed
feedback (``delivered = "model"``) the delivered input is Smeur et al.'s actuator model instead, a
first-order lag of the applied input with the motor's time constant (``actuator_tau``).

Departures from the sources, and why:

- The rate feed-forward takes ``tau_c' = j_d`` (the reference's jerk; the derivatives of the
  feedback terms and of ``f_e`` are dropped) and there is no snap feed-forward of the angular
  acceleration: Tal & Karaman differentiate the flat outputs to the fourth order.
- The attitude error is the geometric ``e_R`` (as in Lee et al.'s SE(3) law) rather than Tal &
  Karaman's tilt-prioritised quaternion error; both are first-order equal.
- No control-effectiveness adaptation (Smeur's adaptive part): the controller's vehicle model
  gives ``J``, ``l``, ``c_d`` and ``m``.
- The filter is integrated by semi-implicit Euler over a control period (``w_f dt = 0.125`` at
  the defaults). On its first period it starts at the measurements with zero derivatives and
  at the thrust ``m s_z`` with zero moments: no external force and no angular acceleration.

Measurements: position, velocity, attitude, body angular rate (the engine hands Euler-angle
rates; ``w`` follows from the ZYX kinematics), specific force (accelerometer) and rotor speeds
where the plant models them. It does not use the ESO.

Gains (:class:`INDIGains`), by the stated procedure of ``docs/controllers.md``: the position PD
places RAS-BSC's Table 2 position poles (``K_p = k1 k2``, ``K_v = k1 + k2``), the attitude
cascade the baselines' poles -4, -8 (roll, pitch) and -2, -4 rad/s (yaw) (``K_w = a + b``,
``K_a = a b / (a + b)``); the filter is Smeur et al.'s (``w_f = 50`` rad/s, ``z_f = 0.55``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from quadtrack import _validate as v
from quadtrack._jit import kernel
from quadtrack._math import rotation_zyx
from quadtrack.control.procedure import ATTITUDE_POLES, POSITION_POLES
from quadtrack.control.setpoints import desired_axes, limit_thrust_vector
from quadtrack.control.spec import IMU_F, IMU_U, IO_ATT, IO_U, ControllerSpec
from quadtrack.errors import InputError
from quadtrack.plant.rigid_body import body_rates_from_euler_rates
from quadtrack.reference.trajectory import REF_A, REF_J, REF_P, REF_PSI, REF_PSIDOT, REF_V
from quadtrack.vehicle.params import V_ARM, V_CD, V_G, V_J, V_MASS

__all__ = ["INDIGains"]

# Packed gains.
G_KP = 0  # position P [1/s^2] (3)
G_KV = 3  # velocity P [1/s] (3)
G_KA = 6  # attitude P [1/s] (3)
G_KW = 9  # rate P [1/s] (3)
G_WF = 12  # filter natural frequency [rad/s]
G_ZF = 13  # filter damping
G_TILT_TAN = 14  # tan(tilt_max)
G_MODEL = 15  # 1: the delivered input from the actuator model, 0: as the engine measures it
G_ATAU = 16  # the actuator model's time constant [s]
G_SIZE = 17


# Filtered channels: body rate (3), specific force (3), delivered input (4).
N_F = 10
F_W = 0
F_S = 3
F_U = 6
# State: filter values and derivatives, started flag, the last estimates (diagnostics).
CS_FX = 0
CS_FD = CS_FX + N_F
CS_STARTED = CS_FD + N_F
CS_FEXT = CS_STARTED + 1  # external specific force estimate f_e, world [m/s^2] (3)
CS_DW = CS_FEXT + 3  # filtered angular acceleration w'_f [rad/s^2] (3)
CS_UM = CS_DW + 3  # the actuator model's delivered input u1..u4 [N] (4)
CS_SIZE = CS_UM + 4
# Per-period scratch (the command and the desired attitude go to the I/O block ``io``): this
# period's filter state.
A_FEXT = 0  # (3)
A_FX = 3  # (N_F)
A_FD = A_FX + N_F  # (N_F)
AUX_SIZE = A_FD + N_F

#: Closed-loop poles [1/s]: the stated procedure's (control/procedure.py).
_POS, _ATT = POSITION_POLES, ATTITUDE_POLES


@dataclass(frozen=True, kw_only=True)
class INDIGains:
    """Gains of the INDI controller (per axis x, y, z or roll, pitch, yaw).

    Parameters
    ----------
    kp : tuple of 3 floats
        Position P [1/s^2] (acceleration per metre).
    kv : tuple of 3 floats
        Velocity P [1/s].
    ka : tuple of 3 floats
        Attitude P [1/s] (rate setpoint per radian).
    kw : tuple of 3 floats
        Rate P [1/s] (angular acceleration per rad/s).
    filter_omega : float
        Natural frequency of the synchronising low-pass filter [rad/s].
    filter_zeta : float
        Its damping ratio.
    delivered : {"rotor_speeds", "model"}
        The delivered input the increments start from: as the engine measures it (the rotor
        speeds where the plant has rotor states, ESC telemetry; else the applied input), or
        Smeur et al.'s actuator model, a first-order lag of the applied input (what their code
        falls back to without rotor-speed feedback).
    actuator_tau : float
        The actuator model's time constant [s] (a 450-size airframe's motor, 40 ms).
    tilt_max_deg : float
        Largest tilt of the thrust vector [deg].
    """

    kp: tuple[float, float, float] = tuple(a * b for a, b in _POS)
    kv: tuple[float, float, float] = tuple(a + b for a, b in _POS)
    ka: tuple[float, float, float] = tuple(a * b / (a + b) for a, b in _ATT)
    kw: tuple[float, float, float] = tuple(a + b for a, b in _ATT)
    filter_omega: float = 50.0
    filter_zeta: float = 0.55
    tilt_max_deg: float = 45.0
    delivered: str = "rotor_speeds"
    actuator_tau: float = 0.04

    def __post_init__(self) -> None:
        v.choice("delivered", self.delivered, ("rotor_speeds", "model"))
        object.__setattr__(self, "actuator_tau", v.nonnegative("actuator_tau",
                                                               self.actuator_tau))
        for name in ("kp", "kv", "ka", "kw"):
            object.__setattr__(self, name, v.vector(name, getattr(self, name), 3, v.positive))
        object.__setattr__(self, "filter_omega", v.positive("filter_omega", self.filter_omega))
        object.__setattr__(self, "filter_zeta", v.positive("filter_zeta", self.filter_zeta))
        t = v.positive("tilt_max_deg", self.tilt_max_deg)
        if not t < 90.0:
            raise InputError("tilt_max_deg", t, "must be below 90")
        object.__setattr__(self, "tilt_max_deg", t)

    def replace(self, **changes) -> INDIGains:
        """Copy with some gains changed (validated again)."""
        return replace(self, **changes)

    def pack(self) -> np.ndarray:
        """Flat float64 array read by the kernels (layout ``G_*``)."""
        return np.array([*self.kp, *self.kv, *self.ka, *self.kw, self.filter_omega,
                         self.filter_zeta, math.tan(math.radians(self.tilt_max_deg)),
                         1.0 if self.delivered == "model" else 0.0, self.actuator_tau])


@kernel(inline=True)
def _filter_channel(c, z, cs, gp, dt, aux):
    """One period of the second-order filter of channel ``c`` towards ``z`` (semi-implicit
    Euler), from ``cs`` into ``aux``."""
    wf = gp[G_WF]
    d = cs[CS_FD + c] + dt * (wf * wf * (z - cs[CS_FX + c]) - 2.0 * gp[G_ZF] * wf * cs[CS_FD + c])
    aux[A_FD + c] = d
    aux[A_FX + c] = cs[CS_FX + c] + dt * d


@kernel
def indi_compute(y, rates, ref, imu, cs, gp, cvp, umax, dt, io, aux):
    """The commanded ``u1..u4`` into ``io[IO_U:IO_U+4]``, the desired attitude (ZYX) into
    ``io[IO_ATT:IO_ATT+3]`` and this period's filter state (``A_*``); ``imu`` has the
    layout ``IMU_*``."""
    m = cvp[V_MASS]
    g = cvp[V_G]
    w0, w1, w2 = body_rates_from_euler_rates(y[3], y[4], rates[3], rates[4], rates[5])
    if cs[CS_STARTED] < 0.5:  # first period: no external force, no angular acceleration
        for c in range(N_F):
            aux[A_FD + c] = 0.0
        aux[A_FX + F_W] = w0
        aux[A_FX + F_W + 1] = w1
        aux[A_FX + F_W + 2] = w2
        for i in range(3):
            aux[A_FX + F_S + i] = imu[IMU_F + i]
        aux[A_FX + F_U] = m * imu[IMU_F + 2]
        for i in range(1, 4):
            aux[A_FX + F_U + i] = 0.0
    else:
        _filter_channel(F_W, w0, cs, gp, dt, aux)
        _filter_channel(F_W + 1, w1, cs, gp, dt, aux)
        _filter_channel(F_W + 2, w2, cs, gp, dt, aux)
        for i in range(3):
            _filter_channel(F_S + i, imu[IMU_F + i], cs, gp, dt, aux)
        for i in range(4):
            u = cs[CS_UM + i] if gp[G_MODEL] != 0.0 else imu[IMU_U + i]
            _filter_channel(F_U + i, u, cs, gp, dt, aux)
    R00, R01, R02, R10, R11, R12, R20, R21, R22 = rotation_zyx(y[3], y[4], y[5])
    # external specific force f_e = R (s_f - e3 u1_f / m), world frame
    e0 = aux[A_FX + F_S]
    e1 = aux[A_FX + F_S + 1]
    e2 = aux[A_FX + F_S + 2] - aux[A_FX + F_U] / m
    fe0 = R00 * e0 + R01 * e1 + R02 * e2
    fe1 = R10 * e0 + R11 * e1 + R12 * e2
    fe2 = R20 * e0 + R21 * e1 + R22 * e2
    aux[A_FEXT] = fe0
    aux[A_FEXT + 1] = fe1
    aux[A_FEXT + 2] = fe2
    # outer PD with acceleration feed-forward, minus the external force: tau_c - g e3
    a0 = (ref[REF_A] + gp[G_KV] * (ref[REF_V] - rates[0])
          + gp[G_KP] * (ref[REF_P] - y[0]) - fe0)
    a1 = (ref[REF_A + 1] + gp[G_KV + 1] * (ref[REF_V + 1] - rates[1])
          + gp[G_KP + 1] * (ref[REF_P + 1] - y[1]) - fe1)
    a2 = (ref[REF_A + 2] + gp[G_KV + 2] * (ref[REF_V + 2] - rates[2])
          + gp[G_KP + 2] * (ref[REF_P + 2] - y[2]) - fe2)
    s0, s1, s2, n = limit_thrust_vector(a0, a1, a2, g, gp[G_TILT_TAN], umax[0] / m)
    if n > 1e-9:
        b30, b31, b32 = s0 / n, s1 / n, s2 / n
    else:
        b30, b31, b32 = 0.0, 0.0, 1.0
    b10, b11, b12, b20, b21, b22 = desired_axes(b30, b31, b32, ref[REF_PSI], R01, R11, R21)
    io[IO_U] = max(0.0, m * (s0 * R02 + s1 * R12 + s2 * R22))
    # E = R_d' R, e_R = 1/2 vee(E - E'); R_d = [b1 b2 b3] (columns)
    E01 = b10 * R01 + b11 * R11 + b12 * R21
    E02 = b10 * R02 + b11 * R12 + b12 * R22
    E10 = b20 * R00 + b21 * R10 + b22 * R20
    E12 = b20 * R02 + b21 * R12 + b22 * R22
    E20 = b30 * R00 + b31 * R10 + b32 * R20
    E21 = b30 * R01 + b31 * R11 + b32 * R21
    E22 = b30 * R02 + b31 * R12 + b32 * R22
    eR0 = 0.5 * (E21 - E12)
    eR1 = 0.5 * (E02 - E20)
    eR2 = 0.5 * (E10 - E01)
    # feed-forward rate from the jerk: b3_d' = (j - (b3.j) b3) / |tau_c|, in the desired frame
    # Omega_d = (-b2.j / |tau_c|, b1.j / |tau_c|, psi_d' b3_z); in body axes E' Omega_d
    o0 = o1 = 0.0
    if n > 1e-9:
        j0, j1, j2 = ref[REF_J], ref[REF_J + 1], ref[REF_J + 2]
        o0 = -(b20 * j0 + b21 * j1 + b22 * j2) / n
        o1 = (b10 * j0 + b11 * j1 + b12 * j2) / n
    o2 = ref[REF_PSIDOT] * b32
    E00 = b10 * R00 + b11 * R10 + b12 * R20
    E11 = b20 * R01 + b21 * R11 + b22 * R21
    nu0 = gp[G_KW] * (-gp[G_KA] * eR0 + E00 * o0 + E10 * o1 + E20 * o2 - w0)
    nu1 = gp[G_KW + 1] * (-gp[G_KA + 1] * eR1 + E01 * o0 + E11 * o1 + E21 * o2 - w1)
    nu2 = gp[G_KW + 2] * (-gp[G_KA + 2] * eR2 + E02 * o0 + E12 * o1 + E22 * o2 - w2)
    # M = M_f + J (nu - w'_f), M_f = (l u2_f, l u3_f, c_d u4_f)
    arm = cvp[V_ARM]
    cd = cvp[V_CD]
    M0 = arm * aux[A_FX + F_U + 1] + cvp[V_J] * (nu0 - aux[A_FD + F_W])
    M1 = arm * aux[A_FX + F_U + 2] + cvp[V_J + 1] * (nu1 - aux[A_FD + F_W + 1])
    M2 = cd * aux[A_FX + F_U + 3] + cvp[V_J + 2] * (nu2 - aux[A_FD + F_W + 2])
    io[IO_U + 1] = M0 / arm
    io[IO_U + 2] = M1 / arm
    io[IO_U + 3] = M2 / cd
    # desired attitude as ZYX angles, for the recorder
    io[IO_ATT] = math.atan2(b22, b32)
    io[IO_ATT + 1] = -math.asin(min(1.0, max(-1.0, b12)))
    io[IO_ATT + 2] = math.atan2(b11, b10)


@kernel
def indi_commit(u_app, cs, gp, dt, aux):
    """Keep this period's filter state, and the estimates the recorder reads; the actuator
    model follows the applied input (from it, at the first period: the motors start at the
    first command)."""
    a = dt / (gp[G_ATAU] + dt) if gp[G_ATAU] + dt > 0.0 else 1.0
    for i in range(4):
        if cs[CS_STARTED] < 0.5:
            cs[CS_UM + i] = u_app[i]
        else:
            cs[CS_UM + i] += a * (u_app[i] - cs[CS_UM + i])
    for c in range(N_F):
        cs[CS_FX + c] = aux[A_FX + c]
        cs[CS_FD + c] = aux[A_FD + c]
    for i in range(3):
        cs[CS_FEXT + i] = aux[A_FEXT + i]
        cs[CS_DW + i] = aux[A_FD + F_W + i]
    cs[CS_STARTED] = 1.0


# Tuning search space (control/space.py), around the stated procedure's gains and Smeur et al.'s
# filter.
from quadtrack.control.space import Dim, around  # noqa: E402

_G = INDIGains()
_DIMS = [around(f"{k}.{axes}", k, comp, getattr(_G, k)[comp[0]], unit)
         for k, unit in (("kp", "1/s^2"), ("kv", "1/s"), ("ka", "1/s"), ("kw", "1/s"))
         for axes, comp in ((("xy", (0, 1)), ("z", (2,))) if k in ("kp", "kv")
                            else (("rp", (0, 1)), ("yaw", (2,))))]
_DIMS.append(Dim("filter_omega", "filter_omega", None, 15.0, 150.0, True, "rad/s"))
SEARCH_SPACE: tuple[Dim, ...] = tuple(_DIMS)
SEARCH_FIXED: tuple[str, ...] = ("filter_zeta", "tilt_max_deg", "delivered", "actuator_tau")


@kernel(inline=True)
def indi_diagnostics(cs, diag, before_commit):
    """The recorded external specific force and filtered angular acceleration (after the
    commit)."""
    if not before_commit:
        for i in range(3):
            diag[i] = cs[CS_FEXT + i]
            diag[3 + i] = cs[CS_DW + i]


def hover_loops(gains: INDIGains, scenario, hover) -> dict:
    """INDI's loops at hover (:mod:`quadtrack.analysis.margins`): with the model exact the
    increment cancels the filtered terms, so the commanded moment is ``J nu``: rate ``L_w = k_w
    A D_att / s``, attitude ``L_a = k_a T_w / s``, position ``L_x = (k_p + k_v s) T_a D_pos /
    s^2`` (z: ``A``). The synchronising filter only enters with a model error, which a hover
    linearisation does not have."""
    s, A, closed = hover.s, hover.A, hover.closed
    loops: dict = {}
    for ax, i in (("rp", 0), ("yaw", 2)):
        Lw = gains.kw[i] * A * hover.d_att / s
        La = gains.ka[i] * closed(Lw) / s
        loops[f"rate.{ax}"], loops[f"att.{ax}"] = Lw, La
        if i == 0:
            Ta = closed(La)
    for ax, i in (("xy", 0), ("z", 2)):
        inner = Ta if i == 0 else A
        loops[f"pos.{ax}"] = ((gains.kp[i] + gains.kv[i] * s) * inner
                              * (hover.d_hor if i == 0 else hover.d_ver) / s**2)
    return loops


SPECS = (ControllerSpec(
    name="INDI", summary="incremental nonlinear dynamic inversion: INDI thrust vector and "
                         "moments from filtered specific force and angular acceleration",
    source="Smeur, Chu & de Croon, Adaptive incremental nonlinear dynamic inversion for "
           "attitude control of micro air vehicles, JGCD 2016; Tal & Karaman, Accurate "
           "tracking of aggressive quadrotor trajectories using INDI and differential "
           "flatness, IEEE TCST 2021",
    defaults_source="the stated procedure (control/procedure.py); the filter: Smeur et al.",
    measurements=("position", "attitude", "velocity", "angular_rate", "specific_force",
                  "rotor_speeds"), uses_estimate=False, navigation="ekf",
    gains=INDIGains, state_size=CS_SIZE, aux_size=AUX_SIZE,
    compute="indi_compute(y, rates, ref, imu, cs, gp, cvp, umax, dt, io, aux)",
    commit="indi_commit(u_app, cs, gp, dt, aux)",
    diagnose="indi_diagnostics(cs, diag, before_commit)",
    diagnostics=(("fext_x", "m/s^2"), ("fext_y", "m/s^2"), ("fext_z", "m/s^2"),
                 ("dw_x", "rad/s^2"), ("dw_y", "rad/s^2"), ("dw_z", "rad/s^2")),
    search_space=SEARCH_SPACE, search_fixed=SEARCH_FIXED, certificate="hover_margins",
    hover_loops=hover_loops),)
