"""Geometric tracking control on SE(3) (Lee, Leok & McClamroch, CDC 2010).

Source: T. Lee, M. Leok, N. H. McClamroch, "Geometric tracking control of a quadrotor UAV on
SE(3)", 49th IEEE Conference on Decision and Control, 2010, pp. 5420-5425. Written here in the
world z-up frame of quadtrack (the paper's e3 points down; every sign below is the z-up one):

    e_x = x - x_d,   e_v = v - v_d                                       (position errors)
    F_d = -k_x e_x - k_v e_v + m g e3 + m a_d                             (desired force)
    b3_d = F_d / |F_d|,  b1_c = (cos psi_d, sin psi_d, 0)
    b2_d = b3_d x b1_c / |b3_d x b1_c|,  R_d = [b2_d x b3_d, b2_d, b3_d]  (desired attitude)
    f = F_d . R e3                                                        (thrust along b3)
    e_R = 1/2 vee(R_d' R - R' R_d),   e_W = W - R' R_d W_d
    M = -k_R e_R - k_W e_W + W x J W - J (hat(W) R' R_d W_d - R' R_d Wdot_d)

The inputs of eq. (1) follow from ``f`` and ``M = B2 (u2, u3, u4)``: ``u1 = f``,
``u2 = M1 / l``, ``u3 = M2 / l``, ``u4 = M3 / c_d``.

Integral action (F. Goodarzi, D. Lee, T. Lee, "Geometric nonlinear PID control of a quadrotor
UAV on SE(3)", European Control Conference 2013, pp. 3845-3850): Lee et al.'s law has none, so a
constant force or moment it does not model (a heavier vehicle, a steady wind, a weaker rotor)
leaves a steady error of that force over ``k_x``. Goodarzi et al. add bounded integral terms::

    F_d = ... - k_i sat(e_i),   e_i = int (e_v + c_1 e_x) dt         (position integral)
    M   = ... - k_I sat(e_I),   e_I = int (e_W + c_2 e_R) dt         (attitude integral)

bounded so that ``|k_i e_i| <= i_max`` and ``|k_I e_I| <= I_max`` per axis. Departures:
Goodarzi et al. leave ``c_1``, ``c_2`` free (small, for their proof); here ``c_1 = k_x / k_v``
and ``c_2 = k_R / k_W``, the PD's own corners, so that the integrand is the PD's feedback over
``k_v`` (``k_W``): it stays near zero along the loop's own exponential transient (a 1 m step
winds nothing up), and at hover the position integral is PX4's velocity-loop integral (its
``MPC_*_VEL_I_ACC`` is ``k_i``, its ``MPC_*_P`` is ``c_1``). The integrals do not grow while the
actuation delivers less than the command (the thrust for ``e_i``, each moment for its ``e_I``:
conditional integration on the actuation's report, as PID's rate integral).

Departures from the source, and why:

- ``W_d`` (the desired angular velocity): the paper differentiates ``R_d``, whose ``b3_d = F_d
  / |F_d|`` moves with ``F_d' = m (-k_x e_v - k_v e_a + j_d)``: the feedback part needs the
  measured acceleration. The default (``attitude_rate = "difference"``) differentiates ``R_d``
  numerically, ``hat(W_d) = R_d'(R_d - R_d,prev)/dt`` (its skew part), with ``Wdot_d = 0``: on
  the navigation filter's estimate (the state estimate Lee et al. assume) this is smooth. On
  the raw sensors a 400 Hz velocity would carry its noise into ``W_d``. ``attitude_rate =
  "reference"`` keeps the reference's part only (as Mellinger & Kumar, ICRA 2011, eq. (7)):
  ``b3_d' = (F' - (F'.b3_d) b3_d) / |F_d|`` with ``F' = m j_d``, ``W_d = (-b3_d'.b2_d,
  b3_d'.b1_d, psi_d' b3_d.e3)`` in the desired body axes and ``Wdot_d`` its backward
  difference (a function of the reference alone, no sensor noise; the paper's needs the snap).
  Measured, it loses the lead the feedback part gives the attitude loop: on ``f450-realistic``
  the position loop drifts into a slow x oscillation and loses track (4.6 m stage-2 RMSE
  against 0.07 m).
- The first period has no previous ``W_d`` (``R_d``): ``Wdot_d = 0`` (``W_d = 0``) there.
- Thrust is never negative (``u1 = max(f, 0)``), as rotors cannot pull. ``thrust =
  "vertical"`` (an option; Lee et al. project ``F_d`` on ``b3``, the default ``"projected"``)
  holds the vertical force instead: ``u1 = F_d,z / b3_z``, as RAS-BSC and ADRC fly.

Measurements: position, velocity, attitude and body angular velocity (the engine hands it the
measured velocity and Euler-angle rates; ``W`` is computed from them with the ZYX kinematics). It
does not use the ESO.

Gains (:class:`SE3Gains`): Lee et al.'s structure at the stiffness of the vehicle's flight
stack, by a stated rule. Their own gains, normalised by their 4.34 kg vehicle's mass and inertia
(:meth:`SE3Gains.lee2010`), put a position loop of 4 rad/s over an attitude loop whose slow pole
is at -3.9 rad/s on the F450: it crashes on ``f450-realistic`` and on the paper's study. At hover
the law's position PD is PX4's position-velocity cascade (``k_x = K_p K_v``, ``k_v = K_v``, and
Goodarzi et al.'s integral ``k_i = K_vi``), so the default position loop is PX4 v1.14's
defaults in that form: ``k_x = (1.71, 1.71, 4.0)``, ``k_v = (1.8, 1.8, 4.0)``, ``k_i = (0.4,
0.4, 2.0)``. PX4's attitude cascade in the same form (``k_R = K_a K_w`` = 136, ``k_W = K_w`` =
20.9) has a 29 deg phase margin at hover with the F450's 40 ms motors (PX4 damps it with the
rate D, for which Lee's PD has no place), below the certificate's 45 deg: the attitude keeps
the procedure's poles, -4, -8 rad/s (roll, pitch) and -2, -4 (yaw) (``k_R/J = a b``, ``k_W/J =
a + b``: 49 and 62 deg). No attitude integral, as Lee et al. The thrust vector is limited as
PID's (tilt 45 deg, vertical priority with a 0.3 horizontal margin).
:meth:`SE3Gains.procedure` is the equal-bandwidth set of ``docs/controllers.md`` (``--gains
procedure``): the linearised translational error dynamics ``e'' = -k_x/m e - k_v/m e'`` get the
closed-loop poles of RAS-BSC's position loop under Table 2 (``-k1``, ``-k2``): ``k_x/m = k1
k2``, ``k_v/m = k1 + k2``; the attitude loop gets poles ``-4, -8`` (roll, pitch) and ``-2, -4``
(yaw) rad/s: ``k_R/J = a b``, ``k_W/J = a + b``; no integrals. A tuning searches both integrals
from zero (``SEARCH_SPACE``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from quadtrack import _validate as v
from quadtrack._jit import kernel
from quadtrack._math import rotation_zyx
from quadtrack.control.procedure import ATTITUDE_POLES, POSITION_POLES, integral_gain
from quadtrack.control.setpoints import desired_axes, limit_thrust_priority, vertical_thrust
from quadtrack.control.spec import IO_ATT, IO_U, ControllerSpec
from quadtrack.errors import InputError
from quadtrack.plant.rigid_body import body_rates_from_euler_rates
from quadtrack.reference.trajectory import REF_A, REF_J, REF_P, REF_PSI, REF_PSIDOT, REF_V
from quadtrack.vehicle.params import V_ARM, V_CD, V_G, V_J, V_MASS

__all__ = ["SE3Gains"]

# Packed gains.
S_KX = 0  # k_x / m per axis [1/s^2] (3)
S_KV = 3  # k_v / m per axis [1/s] (3)
S_KR = 6  # k_R / J per axis [1/s^2] (3)
S_KW = 9  # k_W / J per axis [1/s] (3)
S_KI = 12  # k_i per axis [1/s^2] (3)
S_KIR = 15  # k_I per axis [1/s^2] (3)
S_C1 = 18  # c_1 = k_x / k_v per axis [1/s] (3)
S_C2 = 21  # c_2 = k_R / k_W per axis [1/s] (3)
S_EIMAX = 24  # bound of |e_i|, i_max / k_i (0 where k_i = 0) [m] (3)
S_EIRMAX = 27  # bound of |e_I|, I_max / k_I (0 where k_I = 0) [rad] (3)
S_WMODE = 30  # W_d: 0 from the reference's jerk, 1 the backward difference of R_d
S_THRUST = 31  # 0: F_d . R e3 (Lee et al.), 1: the vertical force F_d,z / b3_z
S_TILT_TAN = 32  # tan of the largest tilt of F_d (< 0: none)
S_XY_MARG = 33  # horizontal thrust margin, a fraction of the maximum
S_SIZE = 34

# Controller state: the previous desired attitude (row-major 3x3) and whether there is one.
CS_RD_PREV = 0
CS_HAVE_RD = 9
CS_EI = 10  # position integral e_i [m] (3)
CS_EIR = 13  # attitude integral e_I [rad] (3)
CS_WD = 16  # the previous period's W_d (3)
CS_HAVE_WD = 19
CS_SIZE = 20
# Per-period scratch (the command and the desired attitude go to the I/O block ``io``).
A_R = 0  # measured attitude, row-major (9)
A_RD = 9  # desired attitude R_d (9)
A_E = 18  # R_d' R (9)
A_EX = 27  # the position integrand e_v + c_1 e_x (3)
A_ER = 30  # the attitude integrand e_W + c_2 e_R (3)
A_WD = 33  # this period's W_d (3)
A_CUT = 36  # 1: the tilt or thrust limit shortened F_d
AUX_SIZE = 37


ATTITUDE_RATES = ("reference", "difference")
THRUSTS = ("projected", "vertical")


def _diag(name, value):
    return v.vector(name, value, 3, v.positive)


@dataclass(frozen=True, kw_only=True)
class SE3Gains:
    """Gains of the geometric controller, normalised by the controller's mass and inertia.

    Parameters
    ----------
    kx : tuple of 3 floats
        ``k_x / m`` per world axis [1/s^2].
    kv : tuple of 3 floats
        ``k_v / m`` per world axis [1/s].
    kR : tuple of 3 floats
        ``k_R / J_i`` per body axis [1/s^2].
    kW : tuple of 3 floats
        ``k_W / J_i`` per body axis [1/s].
    ki : tuple of 3 floats
        Gain of the position integral ``e_i = int (e_v + c_1 e_x)`` per world axis [1/s^2]
        (Goodarzi et al. 2013, ``c_1 = k_x / k_v``); 0 switches it off (Lee et al.'s law).
    kI : tuple of 3 floats
        Gain of the attitude integral ``e_I = int (e_W + c_2 e_R)`` per body axis [1/s^2]
        (``c_2 = k_R / k_W``); 0 switches it off.
    i_max : tuple of 3 floats
        Bound of the position integral's term ``|k_i e_i|`` per world axis [m/s^2].
    I_max : tuple of 3 floats
        Bound of the attitude integral's term ``|k_I e_I|`` per body axis [rad/s^2].
    attitude_rate : {"reference", "difference"}
        ``W_d`` and ``Wdot_d`` from the reference's jerk, or the backward difference of
        ``R_d`` (module docstring).
    thrust : {"projected", "vertical"}
        ``u1 = F_d . R e3`` (Lee et al.) or the thrust that holds the vertical force.
    tilt_max_deg : float
        Largest tilt of ``F_d`` [deg] (its vertical part kept, the horizontal shortened, as
        PX4's ``MPC_TILTMAX_AIR``), then ``|F_d|`` within the thrust limit with the vertical
        demand first, keeping ``xy_margin`` of the maximum for the horizontal (PX4's
        ``MPC_THR_XY_MARG``, :func:`~quadtrack.control.setpoints.limit_thrust_priority`); 90:
        neither (Lee et al.'s law has no limits).
    xy_margin : float
        The horizontal margin, in [0, 1).

    The defaults are PX4 v1.14's position stiffness in this law's form with the procedure's
    attitude poles (module docstring);
    :meth:`procedure` places the position poles of RAS-BSC's Table 2 (``kx = k1 k2``, ``kv =
    k1 + k2``) and attitude poles at -4, -8 (roll, pitch), -2, -4 rad/s (yaw), with the
    integrals off. The bounds: 3 m/s^2
    horizontally (the drag of a 10 m/s wind on the F450 is 2), 5 m/s^2 vertically (a vehicle
    half again as heavy as its model); 30 rad/s^2 in roll and pitch and 5 in yaw (a rotor of
    the F450 losing 30 % of its hover thrust needs 27 and 3.3).
    """

    kx: tuple[float, float, float] = (0.95 * 1.8, 0.95 * 1.8, 1.0 * 4.0)
    kv: tuple[float, float, float] = (1.8, 1.8, 4.0)
    kR: tuple[float, float, float] = tuple(a * b for a, b in ATTITUDE_POLES)
    kW: tuple[float, float, float] = tuple(a + b for a, b in ATTITUDE_POLES)
    ki: tuple[float, float, float] = (0.4, 0.4, 2.0)
    kI: tuple[float, float, float] = (0.0, 0.0, 0.0)
    i_max: tuple[float, float, float] = (3.0, 3.0, 5.0)
    I_max: tuple[float, float, float] = (30.0, 30.0, 5.0)
    attitude_rate: str = "difference"
    thrust: str = "projected"
    tilt_max_deg: float = 45.0
    xy_margin: float = 0.3

    @classmethod
    def procedure(cls) -> SE3Gains:
        """The stated equal-bandwidth procedure's gains (module docstring), no integrals."""
        return cls(kx=tuple(a * b for a, b in POSITION_POLES),
                   kv=tuple(a + b for a, b in POSITION_POLES),
                   kR=tuple(a * b for a, b in ATTITUDE_POLES),
                   kW=tuple(a + b for a, b in ATTITUDE_POLES), ki=(0.0,) * 3)

    @classmethod
    def lee2010_structure(cls) -> SE3Gains:
        """Lee et al.'s law as printed: the defaults' gains without the position integral and
        the limits."""
        return cls(ki=(0.0,) * 3, tilt_max_deg=90.0)

    def __post_init__(self) -> None:
        v.choice("attitude_rate", self.attitude_rate, ATTITUDE_RATES)
        v.choice("thrust", self.thrust, THRUSTS)
        t = v.positive("tilt_max_deg", self.tilt_max_deg)
        if t > 90.0:
            raise InputError("tilt_max_deg", t, "must be at most 90")
        object.__setattr__(self, "tilt_max_deg", t)
        mg = v.nonnegative("xy_margin", self.xy_margin)
        if not mg < 1.0:
            raise InputError("xy_margin", mg, "must be below 1")
        object.__setattr__(self, "xy_margin", mg)
        for name in ("kx", "kv", "kR", "kW", "i_max", "I_max"):
            object.__setattr__(self, name, _diag(name, getattr(self, name)))
        for name in ("ki", "kI"):
            object.__setattr__(self, name, v.vector(name, getattr(self, name), 3,
                                                    v.nonnegative))

    @classmethod
    def lee2010(cls) -> SE3Gains:
        """The gains of Lee, Leok & McClamroch's simulation (their Section V: ``k_x = 16 m``,
        ``k_v = 5.6 m``, ``k_R = 8.81``, ``k_W = 2.54`` with ``m = 4.34 kg``, ``J = diag(0.0820,
        0.0845, 0.1377) kg m^2``), normalised by their mass and inertia: a position loop about
        five times, an attitude loop about ten times faster than RAS-BSC's Table 2. No
        integrals, as in their law."""
        J = (0.0820, 0.0845, 0.1377)
        return cls(kx=(16.0,) * 3, kv=(5.6,) * 3, kR=tuple(8.81 / j for j in J),
                   kW=tuple(2.54 / j for j in J), ki=(0.0,) * 3, kI=(0.0,) * 3)

    def replace(self, **changes) -> SE3Gains:
        """Copy with some gains changed (validated again)."""
        return replace(self, **changes)

    def pack(self) -> np.ndarray:
        """Flat float64 array read by the kernels (layout ``S_*``), with what the integrals
        derive from the gains (``c_1``, ``c_2`` and the integrals' own bounds)."""
        def bound(term, k):
            return [t / g if g > 0.0 else 0.0 for t, g in zip(term, k, strict=True)]

        return np.array([*self.kx, *self.kv, *self.kR, *self.kW, *self.ki, *self.kI,
                         *(x / v for x, v in zip(self.kx, self.kv, strict=True)),
                         *(r / w for r, w in zip(self.kR, self.kW, strict=True)),
                         *bound(self.i_max, self.ki), *bound(self.I_max, self.kI),
                         float(ATTITUDE_RATES.index(self.attitude_rate)),
                         float(THRUSTS.index(self.thrust)),
                         math.tan(math.radians(self.tilt_max_deg))
                         if self.tilt_max_deg < 90.0 else -1.0, self.xy_margin])


@kernel(inline=True)
def _rot_zyx(phi, theta, psi, R):
    """Body-to-world rotation of ZYX Euler angles into ``R`` (row-major, 9)."""
    R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8] = rotation_zyx(phi, theta, psi)


@kernel
def se3_compute(y, rates, ref, cs, gp, cvp, umax, dt, io, aux):
    """The commanded ``u1..u4`` into ``io[IO_U:IO_U+4]`` and the desired attitude (ZYX) into
    ``io[IO_ATT:IO_ATT+3]`` (layout ``A_*`` for the rest)."""
    m = cvp[V_MASS]
    g = cvp[V_G]
    R = aux[A_R:A_R + 9]
    Rd = aux[A_RD:A_RD + 9]
    _rot_zyx(y[3], y[4], y[5], R)
    w0, w1, w2 = body_rates_from_euler_rates(y[3], y[4], rates[3], rates[4], rates[5])
    # desired force F_d = m (-kx e_x - kv e_v - ki e_i + g e3 + a_d); the integrand of e_i is
    # e_v + c1 e_x with c1 = kx / kv (Goodarzi et al.)
    for i in range(3):
        aux[A_EX + i] = (rates[i] - ref[REF_V + i]) + gp[S_C1 + i] * (y[i] - ref[REF_P + i])
    F0 = m * (-gp[S_KX] * (y[0] - ref[REF_P]) - gp[S_KV] * (rates[0] - ref[REF_V])
              - gp[S_KI] * cs[CS_EI] + ref[REF_A])
    F1 = m * (-gp[S_KX + 1] * (y[1] - ref[REF_P + 1])
              - gp[S_KV + 1] * (rates[1] - ref[REF_V + 1]) - gp[S_KI + 1] * cs[CS_EI + 1]
              + ref[REF_A + 1])
    F2 = m * (-gp[S_KX + 2] * (y[2] - ref[REF_P + 2])
              - gp[S_KV + 2] * (rates[2] - ref[REF_V + 2]) - gp[S_KI + 2] * cs[CS_EI + 2]
              + g + ref[REF_A + 2])
    aux[A_CUT] = 0.0
    if gp[S_TILT_TAN] >= 0.0:  # the tilt and thrust limits (vertical kept)
        s0, s1, s2, _n, cut = limit_thrust_priority(F0 / m, F1 / m, F2 / m - g, g,
                                                    gp[S_TILT_TAN], umax[0] / m, gp[S_XY_MARG])
        if cut:
            aux[A_CUT] = 1.0
            F0, F1, F2 = m * s0, m * s1, m * s2
    nF = math.sqrt(F0 * F0 + F1 * F1 + F2 * F2)
    if nF > 1e-9:
        b30, b31, b32 = F0 / nF, F1 / nF, F2 / nF
    else:
        b30, b31, b32 = 0.0, 0.0, 1.0
    # b2_d = b3_d x b1_c (normalised), b1_d = b2_d x b3_d; along b1_c keep the measured b2
    b10, b11, b12, b20, b21, b22 = desired_axes(b30, b31, b32, ref[REF_PSI], R[1], R[4], R[7])
    Rd[0], Rd[1], Rd[2] = b10, b20, b30
    Rd[3], Rd[4], Rd[5] = b11, b21, b31
    Rd[6], Rd[7], Rd[8] = b12, b22, b32
    if gp[S_THRUST] == 0.0:
        f = max(0.0, F0 * R[2] + F1 * R[5] + F2 * R[8])  # F_d . R e3
    else:  # the vertical force F_d,z along b3
        f = vertical_thrust(1.0, F2, R[8])
    wd0 = wd1 = wd2 = 0.0
    dd0 = dd1 = dd2 = 0.0  # Wdot_d
    if gp[S_WMODE] == 0.0:
        # W_d from the reference's jerk: b3_d' = (F' - (F'.b3_d) b3_d) / |F_d|, F' = m j_d
        if nF > 1e-9:
            j0, j1, j2 = m * ref[REF_J], m * ref[REF_J + 1], m * ref[REF_J + 2]
            jb = j0 * b30 + j1 * b31 + j2 * b32
            h0 = (j0 - jb * b30) / nF
            h1 = (j1 - jb * b31) / nF
            h2 = (j2 - jb * b32) / nF
            wd0 = -(h0 * b20 + h1 * b21 + h2 * b22)
            wd1 = h0 * b10 + h1 * b11 + h2 * b12
            wd2 = ref[REF_PSIDOT] * b32
        if cs[CS_HAVE_WD] > 0.5 and dt > 0.0:
            dd0 = (wd0 - cs[CS_WD]) / dt
            dd1 = (wd1 - cs[CS_WD + 1]) / dt
            dd2 = (wd2 - cs[CS_WD + 2]) / dt
    elif cs[CS_HAVE_RD] > 0.5 and dt > 0.0:
        # W_d from the backward difference of R_d (skew part of R_d' dR_d/dt)
        # hat(W_d) ~ R_d' (R_d - R_prev) / dt ; vee of its skew part
        P = cs[CS_RD_PREV:CS_RD_PREV + 9]
        s21 = s02 = s10 = 0.0
        s12 = s20 = s01 = 0.0
        for k in range(3):
            dk0 = Rd[3 * k] - P[3 * k]
            dk1 = Rd[3 * k + 1] - P[3 * k + 1]
            dk2 = Rd[3 * k + 2] - P[3 * k + 2]
            s21 += Rd[3 * k + 2] * dk1
            s12 += Rd[3 * k + 1] * dk2
            s02 += Rd[3 * k] * dk2
            s20 += Rd[3 * k + 2] * dk0
            s10 += Rd[3 * k + 1] * dk0
            s01 += Rd[3 * k] * dk1
        wd0 = 0.5 * (s21 - s12) / dt
        wd1 = 0.5 * (s02 - s20) / dt
        wd2 = 0.5 * (s10 - s01) / dt
    # E = R_d' R ; e_R = 1/2 vee(E - E')
    E = aux[A_E:A_E + 9]
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += Rd[3 * k + i] * R[3 * k + j]
            E[3 * i + j] = acc
    eR0 = 0.5 * (E[7] - E[5])
    eR1 = 0.5 * (E[2] - E[6])
    eR2 = 0.5 * (E[3] - E[1])
    aux[A_WD] = wd0
    aux[A_WD + 1] = wd1
    aux[A_WD + 2] = wd2
    # R' R_d W_d = E' W_d, R' R_d Wdot_d = E' Wdot_d
    q0 = E[0] * wd0 + E[3] * wd1 + E[6] * wd2
    q1 = E[1] * wd0 + E[4] * wd1 + E[7] * wd2
    q2 = E[2] * wd0 + E[5] * wd1 + E[8] * wd2
    r0 = E[0] * dd0 + E[3] * dd1 + E[6] * dd2
    r1 = E[1] * dd0 + E[4] * dd1 + E[7] * dd2
    r2 = E[2] * dd0 + E[5] * dd1 + E[8] * dd2
    eW0, eW1, eW2 = w0 - q0, w1 - q1, w2 - q2
    # the integrand of e_I: e_W + c2 e_R with c2 = kR / kW
    aux[A_ER] = eW0 + gp[S_C2] * eR0
    aux[A_ER + 1] = eW1 + gp[S_C2 + 1] * eR1
    aux[A_ER + 2] = eW2 + gp[S_C2 + 2] * eR2
    J0, J1, J2 = cvp[V_J], cvp[V_J + 1], cvp[V_J + 2]
    # M = -kR eR - kW eW - kI e_I + W x J W - J (W x q - r)      (q = R'R_d W_d, r = its rate)
    M0 = (J0 * (-gp[S_KR] * eR0 - gp[S_KW] * eW0 - gp[S_KIR] * cs[CS_EIR])
          + (w1 * J2 * w2 - w2 * J1 * w1) - J0 * (w1 * q2 - w2 * q1 - r0))
    M1 = (J1 * (-gp[S_KR + 1] * eR1 - gp[S_KW + 1] * eW1 - gp[S_KIR + 1] * cs[CS_EIR + 1])
          + (w2 * J0 * w0 - w0 * J2 * w2) - J1 * (w2 * q0 - w0 * q2 - r1))
    M2 = (J2 * (-gp[S_KR + 2] * eR2 - gp[S_KW + 2] * eW2 - gp[S_KIR + 2] * cs[CS_EIR + 2])
          + (w0 * J1 * w1 - w1 * J0 * w0) - J2 * (w0 * q1 - w1 * q0 - r2))
    io[IO_U] = f
    io[IO_U + 1] = M0 / cvp[V_ARM]
    io[IO_U + 2] = M1 / cvp[V_ARM]
    io[IO_U + 3] = M2 / cvp[V_CD]
    # desired attitude as ZYX angles, for the recorder
    io[IO_ATT] = math.atan2(Rd[7], Rd[8])
    io[IO_ATT + 1] = -math.asin(min(1.0, max(-1.0, Rd[6])))
    io[IO_ATT + 2] = math.atan2(Rd[3], Rd[0])


@kernel
def se3_commit(u_app, cs, gp, io, aux, dt):
    """Keep this period's desired attitude for the next period's ``W_d``; advance the
    integrals, the position's while the thrust is delivered as commanded and the limits left
    ``F_d`` whole, each attitude axis's while its moment is, within their bounds."""
    Rd = aux[A_RD:A_RD + 9]
    for i in range(9):
        cs[CS_RD_PREV + i] = Rd[i]
    cs[CS_HAVE_RD] = 1.0
    for i in range(3):
        cs[CS_WD + i] = aux[A_WD + i]
    cs[CS_HAVE_WD] = 1.0
    thrust_ok = u_app[0] == io[IO_U] and aux[A_CUT] == 0.0
    for i in range(3):
        if thrust_ok:
            b = gp[S_EIMAX + i]  # |k_i e_i| <= i_max; 0 where the integral is off
            cs[CS_EI + i] = min(b, max(-b, cs[CS_EI + i] + dt * aux[A_EX + i]))
        if u_app[1 + i] == io[IO_U + 1 + i]:
            b = gp[S_EIRMAX + i]
            cs[CS_EIR + i] = min(b, max(-b, cs[CS_EIR + i] + dt * aux[A_ER + i]))


# Tuning search space (control/space.py), around the stated procedure's gains; Lee et al.'s own
# roll and pitch gains (SE3Gains.lee2010()) lie inside; their position gains (a loop five times
# faster than RAS-BSC's) and their yaw stiffness lie outside. The position loop also spans
# PX4's default cascade (a factor of three either way), as PID's space does: at hover its
# position P K_p and velocity PI (K_v, K_vi) are this module's PD and integral with k_x = K_p
# K_v, k_v = K_v, k_i = K_vi (module docstring; PX4 v1.14: MPC_XY_P 0.95, MPC_XY_VEL_P_ACC
# 1.8, MPC_XY_VEL_I_ACC 0.4, MPC_Z_P 1.0, MPC_Z_VEL_P_ACC 4.0, MPC_Z_VEL_I_ACC 2.0). The
# procedure's loops are slower than PX4's and its integrators ten times below them; a tuning
# must be able to reach what flight code flies. The integrals are searched on a linear scale
# from zero (off, the default) to the larger of PX4's three times and PID's rule five times.
from quadtrack.control.space import Dim, around, spanning  # noqa: E402

#: PX4's default position loop in this module's units, per dim.
PX4_DEFAULTS = {"kx.xy": 0.95 * 1.8, "kx.z": 1.0 * 4.0, "kv.xy": 1.8, "kv.z": 4.0,
                "ki.xy": 0.4, "ki.z": 2.0}


#: The procedure's rule for the integrals of each loop's poles, per dim (the search's span).
_RULE = {"ki.xy": integral_gain(*POSITION_POLES[0]), "ki.z": integral_gain(*POSITION_POLES[2]),
         "kI.rp": integral_gain(*ATTITUDE_POLES[0]), "kI.yaw": integral_gain(*ATTITUDE_POLES[2])}


def _dim(name: str, field: str, comp: tuple[int, ...], value: float, unit: str) -> Dim:
    if name in _RULE:
        return Dim(name, field, comp, 0.0, max(5.0 * _RULE[name],
                                              3.0 * PX4_DEFAULTS.get(name, 0.0)), False, unit)
    return spanning(around(name, field, comp, value, unit), PX4_DEFAULTS.get(name))


_G = SE3Gains.procedure()
SEARCH_SPACE: tuple[Dim, ...] = tuple(
    _dim(f"{k}.{axes}", k, comp, getattr(_G, k)[comp[0]], unit)
    for k, unit in (("kx", "1/s^2"), ("kv", "1/s"), ("ki", "1/s^2"), ("kR", "1/s^2"),
                    ("kW", "1/s"), ("kI", "1/s^2"))
    for axes, comp in ((("xy", (0, 1)), ("z", (2,))) if k in ("kx", "kv", "ki")
                       else (("rp", (0, 1)), ("yaw", (2,))))
)
#: The integrals' bounds are kept.
SEARCH_FIXED: tuple[str, ...] = ("i_max", "I_max", "attitude_rate", "thrust", "tilt_max_deg",
                                 "xy_margin")


@kernel(inline=True)
def se3_diagnostics(cs, diag, before_commit):
    """The recorded integrals e_i, e_I (after the commit)."""
    if not before_commit:
        for i in range(3):
            diag[i] = cs[CS_EI + i]
            diag[3 + i] = cs[CS_EIR + i]


def hover_loops(gains: SE3Gains, scenario, hover) -> dict:
    """SE3's loops at hover (:mod:`quadtrack.analysis.margins`): attitude ``L_R = (k_R + k_W s)
    (1 + k_I / (k_W s)) A D_att / s^2``; position ``L_x = (k_x + k_v s) (1 + k_i / (k_v s))
    T_R D_pos / s^2`` (z: ``A`` for ``T_R``): the integrals of Goodarzi et al.'s form, their
    bounds and conditional integration inactive at hover."""
    s, A, closed = hover.s, hover.A, hover.closed
    loops: dict = {}
    for ax, i in (("rp", 0), ("yaw", 2)):
        LR = ((gains.kR[i] + gains.kW[i] * s) * (1 + gains.kI[i] / (gains.kW[i] * s))
              * A * hover.d_att / s**2)
        loops[f"att.{ax}"] = LR
        if i == 0:
            TR = closed(LR)
    for ax, i in (("xy", 0), ("z", 2)):
        inner = TR if i == 0 else A
        loops[f"pos.{ax}"] = ((gains.kx[i] + gains.kv[i] * s)
                              * (1 + gains.ki[i] / (gains.kv[i] * s)) * inner
                              * (hover.d_hor if i == 0 else hover.d_ver) / s**2)
    return loops


SPECS = (ControllerSpec(
    name="SE3", summary="geometric tracking control on SE(3)",
    source="Lee, Leok & McClamroch, Geometric tracking control of a quadrotor UAV on SE(3), IEEE "
           "CDC 2010; its integrals (off by default): Goodarzi, Lee & Lee, Geometric nonlinear "
           "PID control of a quadrotor UAV on SE(3), ECC 2013",
    defaults_source="the stated procedure (control/procedure.py): RAS-BSC's Table 2 position "
                    "poles, attitude poles 5 and 10 times faster",
    measurements=("position", "attitude", "velocity", "angular_rate"), uses_estimate=False,
    navigation="ekf",
    gains=SE3Gains, state_size=CS_SIZE, aux_size=AUX_SIZE,
    compute="se3_compute(y, rates, ref, cs, gp, cvp, umax, dt, io, aux)",
    commit="se3_commit(u_app, cs, gp, io, aux, dt)",
    diagnose="se3_diagnostics(cs, diag, before_commit)",
    diagnostics=(("int_x", "m"), ("int_y", "m"), ("int_z", "m"), ("int_R_x", "rad"),
                 ("int_R_y", "rad"), ("int_R_z", "rad")),
    search_space=SEARCH_SPACE, search_fixed=SEARCH_FIXED, certificate="hover_margins",
    hover_loops=hover_loops),)
