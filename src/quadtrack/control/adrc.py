"""Linear active disturbance rejection control (ADRC) in a position / attitude cascade.

Source: Z. Gao, "Scaling and bandwidth-parameterization based controller tuning", Proceedings
of the American Control Conference, 2003, pp. 4989-4996: each channel is treated as
``y'' = b0 u + f`` with ``f`` the lumped unknown dynamics and disturbance, estimated by a linear
extended state observer of bandwidth ``w_o`` and cancelled, and the remaining double integrator
is closed by a PD of bandwidth ``w_c``:

    e = y - z1
    z1' = z2 + 3 w_o e,   z2' = z3 + b0 u + 3 w_o^2 e,   z3' = w_o^3 e       (LESO)
    u = (k_p (r - z1) + k_d (r' - z2) + r'' - z3) / b0,   k_p = w_c^2, k_d = 2 w_c

As a quadrotor cascade (a common arrangement, not Gao's own): three position channels command
the acceleration ``a`` (``b0 = 1``); the thrust vector ``F = m (a + g e3)`` within a 40 deg tilt
and the thrust limit gives the desired roll and pitch (as PX4 and the geometric law derive them
from ``F`` and ``psi_d``) and ``u1 = F_z / b3_z``, ``b3_z`` the vertical part of the measured body
z-axis, so that the vertical force is ``F_z`` whatever the attitude (the tilt-compensated
collective thrust of most quadrotor altitude loops; option ``thrust``, ``"norm"`` gives PX4's
and the geometric law's ``u1 = |F|``); three attitude channels (Euler angles) command
``u2, u3, u4`` with ``b0 = l / J1, l / J2, c_d / J3``. The PD's reference rate ``r'`` of the
attitude channels is the rate of the desired attitude along the reference: ``phi_d``,
``theta_d`` differentiated with ``F' = m P_d'''`` (the reference's jerk, the feedback part of
``F`` held) and ``psi_d'`` the reference's heading rate (option ``attitude_rate``; ``"zero"``
is Gao's setpoint form, ``r' = 0``, which lags every turning demand: 17 cm on a 2 m circle at
0.5 rad/s). The position channels take their references' derivatives from the trajectory.

It measures position and attitude only, like RAS-BSC: every rate comes from its own LESOs.

The LESOs are driven by what nominal rotors deliver: the applied ``u1..u4`` (after actuation)
through ``1 / (tau_m s + 1)``, started at the first applied input; the attitude channels by
``b0 u2..u4``, the position channels by the acceleration the delivered thrust produces along the
measured body axis, ``(u1 / m) R e3 - g e3``; and, optionally, each channel's input is delayed
by the nominal delay of its measurement (``delay_s``, off by default). Both are departures from
Gao 2003, whose LESO is driven by ``u`` itself, after Zhao & Gao's modified ADRC
(S. Zhao, Z. Gao, "Modified active disturbance rejection control for time-delay systems", ISA
Transactions 53(4), 2014, pp. 882-888), which delays the LESO's input like the plant's output so
that the observer sees input and output in step. Why: fed ``u`` itself, the LESO books the
motor's lag and the sensors' delay as disturbance, and its estimate ``z3`` leads the truth; on
the F450 (40 ms motors, a 10 Hz GPS 0.1 s late) that left the roll loop 4.4 deg of phase margin
at hover and 1.6 dB of gain margin, against 22.9 deg and 6.0 dB with the rotors modelled
(``quadtrack margins``). ``tau_m`` and ``delay_s`` are gains, the controller's nominal rotors
and sensors (a 450-size airframe's), not the plant's, so that a slower motor stays a model
error. The delay is off by default because it did not fly better: with the F450's sensor delays
it raises the x, y loop's phase margin from 36.3 to 44.3 deg, but the quick bench scored 1.56
against 1.55 without it, and the paper's rung, whose measurements are not late, got worse
(``docs/controllers.md``).

Departures in the implementation: the delay is approximated by three first-order lags of
``delay / 3`` each (within 1 deg of phase of a third-order Pade approximant of it up to the
position loops' crossover; a ring of past inputs would need a time index the controllers'
kernels do not get), and the lags are integrated by backward Euler, stable for every time
constant; ``tau_m = 0`` and ``delay_s = 0`` are Gao's LESO, bit for bit.

Each LESO is integrated over a control period by forward Euler (``3 w_o dt <= 0.27`` at the
defaults); it starts at the first measurement.

Gains (:class:`ADRCGains`), by the stated procedure of ``docs/controllers.md``: ``k_p = w_c^2``
equals RAS-BSC's position-loop ``k1 k2`` (``w_c = sqrt(k1 k2)``), the attitude cascade has
``w_c = sqrt(a b)`` of the baselines' attitude poles (-4, -8 roll and pitch; -2, -4 yaw), and
the observers have RAS-BSC's ESO bandwidths (``w_o = 5`` position, ``35`` attitude rad/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from quadtrack import _validate as v
from quadtrack._jit import kernel
from quadtrack._math import wrap_angle
from quadtrack.control.procedure import ATTITUDE_POLES, POSITION_POLES
from quadtrack.control.setpoints import (
    attitude_rates_along_reference,
    limit_thrust_vector,
    vertical_thrust,
)
from quadtrack.control.spec import IO_ATT, IO_U, ControllerSpec
from quadtrack.errors import InputError
from quadtrack.plant.thrust import thrust_direction_into
from quadtrack.reference.trajectory import REF_A, REF_J, REF_P, REF_PSI, REF_PSIDOT, REF_V
from quadtrack.vehicle.params import V_ARM, V_CD, V_G, V_J, V_MASS

__all__ = ["ADRCGains"]

# Packed gains.
D_WC = 0  # controller bandwidths: x, y, z, phi, theta, psi [rad/s] (6)
D_WO = 6  # observer bandwidths, same order (6)
D_TILT_TAN = 12
D_TAU = 13  # nominal motor time constant of the LESOs' input model [s]
D_DELAY = 14  # nominal delay of each channel's measurement behind its LESO's input [s] (6)
D_VERTICAL = 20  # 1: u1 = m s_z / b3_z of the measured attitude, 0: u1 = m |s|
D_ATT_RATE = 21  # 1: the attitude references' rates along the reference, 0: zero (Gao's form)
D_SIZE = 22

# State: six LESOs (z1, z2, z3 each); started flag.
CS_Z = 0  # channel c at CS_Z + 3 c (18)
CS_STARTED = 18
CS_UF = 19  # the nominal rotors' delivered u1..u4 (4)
CS_DL = 23  # channel c's delay chain at CS_DL + 3 c (18)
CS_FIRST_INPUT = 41  # 1 until the nominal rotors and the delay chains start at their input
CS_SIZE = 42
# Per-period scratch (the command and the desired attitude go to the I/O block ``io``).
A_Y = 0  # the measured outputs the LESOs are corrected with (6)
A_B3 = 6  # R e3 of the measured attitude (3), from the compute for the commit
A_UM = 12  # what the nominal rotors deliver this period, u1..u4 (4), scratch of the commit
AUX_SIZE = 16


@dataclass(frozen=True, kw_only=True)
class ADRCGains:
    """Bandwidths of the ADRC cascade.

    Parameters
    ----------
    wc : tuple of 6 floats
        Controller bandwidths ``w_c`` of x, y, z, phi, theta, psi [rad/s].
    wo : tuple of 6 floats
        Observer bandwidths ``w_o``, same order [rad/s].
    tilt_max_deg : float
        Largest tilt of the thrust vector [deg]. 40 rather than PX4's 45 (``MPC_TILTMAX_AIR``):
        with ``thrust = "vertical"`` holding the weight at the limit takes ``m g / cos(tilt)``,
        and the F450, 10 % heavier than its controller believes, needs 30.5 N of its 30 at 45
        deg (28.2 N at 40): on ``f450-realistic`` it stays on the ground, tilted, from the start.
    tau_m : float
        Nominal motor time constant of the LESOs' input model [s]: the LESOs are driven by the
        applied input through ``1 / (tau_m s + 1)``, what nominal rotors deliver. 0 drives them
        by the applied input itself (Gao's LESO).
    delay_s : tuple of 6 floats
        Nominal delay of each channel's measurement behind what drives its LESO [s], same order
        as ``wc``: the LESO's input is delayed alike (three first-order lags of ``delay / 3``
        each). 0 (the default) is Gao's LESO. The F450's sensors would give ``(0.143, 0.143,
        0.03, 0.007, 0.007, 0.007)``: latency plus half the sample interval, the GPS's 0.15 s
        less the INS's 0.007 s that the x, y input already has, the barometer's, the INS's.
    thrust : {"norm", "vertical"}
        ``u1`` from the limited thrust vector ``s``: ``m |s|`` (PX4's, the geometric
        controller's), or ``m s_z / b3_z`` with ``b3_z`` the vertical part of the measured body
        z-axis (at least 0.5), so that the vertical force is ``m s_z`` whatever the attitude:
        with ``m |s|`` an attitude lagging a noisy horizontal demand is less tilted than the
        demand, on average, and climbs, an input the z LESO is told of and so does not reject
        (``f450-realistic``: 0.85 m above the reference against 0.006 m with ``"vertical"``).
    attitude_rate : {"zero", "reference"}
        ``r'`` of the attitude channels' PD: zero (Gao's setpoint form) or the desired
        attitude's rate along the reference (module docstring).
    """

    wc: tuple[float, ...] = tuple(math.sqrt(a * b) for a, b in POSITION_POLES + ATTITUDE_POLES)
    wo: tuple[float, ...] = (5.0, 5.0, 5.0, 35.0, 35.0, 35.0)
    tilt_max_deg: float = 40.0
    tau_m: float = 0.04
    delay_s: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    thrust: str = "vertical"
    attitude_rate: str = "reference"

    def __post_init__(self) -> None:
        for name in ("wc", "wo"):
            object.__setattr__(self, name, v.vector(name, getattr(self, name), 6, v.positive))
        t = v.positive("tilt_max_deg", self.tilt_max_deg)
        if not t < 90.0:
            raise InputError("tilt_max_deg", t, "must be below 90")
        object.__setattr__(self, "tilt_max_deg", t)
        object.__setattr__(self, "tau_m", v.nonnegative("tau_m", self.tau_m))
        object.__setattr__(self, "delay_s", v.vector("delay_s", self.delay_s, 6, v.nonnegative))
        v.choice("thrust", self.thrust, ("norm", "vertical"))
        v.choice("attitude_rate", self.attitude_rate, ("zero", "reference"))

    def replace(self, **changes) -> ADRCGains:
        """Copy with some gains changed (validated again)."""
        return replace(self, **changes)

    def pack(self) -> np.ndarray:
        """Flat float64 array read by the kernels (layout ``D_*``)."""
        return np.array([*self.wc, *self.wo, math.tan(math.radians(self.tilt_max_deg)),
                         self.tau_m, *self.delay_s, 1.0 if self.thrust == "vertical" else 0.0,
                         1.0 if self.attitude_rate == "reference" else 0.0])


@kernel
def adrc_compute(y, ref, cs, gp, cvp, umax, io, aux):
    """The commanded ``u1..u4`` into ``io[IO_U:IO_U+4]`` and the desired attitude into
    ``io[IO_ATT:IO_ATT+3]``."""
    m = cvp[V_MASS]
    g = cvp[V_G]
    if cs[CS_STARTED] < 0.5:  # LESOs start at the first measurement, at rest
        for c in range(6):
            cs[CS_Z + 3 * c] = y[c]
            cs[CS_Z + 3 * c + 1] = 0.0
            cs[CS_Z + 3 * c + 2] = 0.0
        cs[CS_FIRST_INPUT] = 1.0
        cs[CS_STARTED] = 1.0
    for c in range(6):
        aux[A_Y + c] = y[c]
    # R e3 of the measured attitude (the thrust direction B1 of eq. (2)), for the vertical
    # thrust here and the position LESOs' input in the commit
    thrust_direction_into(y[3], y[4], y[5], False, aux, A_B3)
    # position channels: commanded acceleration, b0 = 1
    ax = 0.0
    ay = 0.0
    az = 0.0
    for i in range(3):
        wc = gp[D_WC + i]
        z1, z2, z3 = cs[CS_Z + 3 * i], cs[CS_Z + 3 * i + 1], cs[CS_Z + 3 * i + 2]
        a = (wc * wc * (ref[REF_P + i] - z1) + 2.0 * wc * (ref[REF_V + i] - z2) + ref[REF_A + i]
             - z3)
        if i == 0:
            ax = a
        elif i == 1:
            ay = a
        else:
            az = a
    # thrust vector with tilt (vertical kept) and thrust limits
    s0, s1, s2, n = limit_thrust_vector(ax, ay, az, g, gp[D_TILT_TAN], umax[0] / m)
    if gp[D_VERTICAL] != 0.0:
        # the vertical part of the thrust is m s_z whatever the attitude: u1 = m s_z / b3_z
        io[IO_U] = vertical_thrust(m, s2, aux[A_B3 + 2])
    else:
        io[IO_U] = m * n
    # desired roll and pitch from b3 = F/|F| and psi_d (ZYX)
    psi_d = ref[REF_PSI]
    sp, cp = math.sin(psi_d), math.cos(psi_d)
    if n > 1e-9:
        b0, b1, b2 = s0 / n, s1 / n, s2 / n
    else:
        b0, b1, b2 = 0.0, 0.0, 1.0
    phi_d = math.asin(min(1.0, max(-1.0, b0 * sp - b1 * cp)))
    theta_d = math.atan2(b0 * cp + b1 * sp, b2)
    io[IO_ATT] = phi_d
    io[IO_ATT + 1] = theta_d
    io[IO_ATT + 2] = psi_d
    # the attitude references' rates: along the reference (s' = the reference's jerk, the
    # feedback part held), or zero (Gao's setpoint form)
    r0 = r1 = r2 = 0.0
    if gp[D_ATT_RATE] != 0.0:
        r2 = ref[REF_PSIDOT]
        r0, r1 = attitude_rates_along_reference(s0, s1, s2, sp, cp, ref[REF_J], ref[REF_J + 1],
                                                ref[REF_J + 2], r2)
    # attitude channels: b0 = l / J (roll, pitch), c_d / J3 (yaw)
    for j in range(3):
        c = 3 + j
        wc = gp[D_WC + c]
        z1, z2, z3 = cs[CS_Z + 3 * c], cs[CS_Z + 3 * c + 1], cs[CS_Z + 3 * c + 2]
        err = io[IO_ATT + j] - z1
        if j == 2:
            err = wrap_angle(err)
        b0j = (cvp[V_CD] if j == 2 else cvp[V_ARM]) / cvp[V_J + j]
        rdot = r0 if j == 0 else (r1 if j == 1 else r2)
        io[IO_U + 1 + j] = (wc * wc * err + 2.0 * wc * (rdot - z2) - z3) / b0j


@kernel(inline=True)
def _lag(x, u, r):
    """One period of ``1 / (T s + 1)`` by backward Euler, ``r = dt / (T + dt)``: stable for every
    ``T``; a lag started at its input (``x = u``) stays there."""
    return x + r * (u - x)


@kernel
def adrc_commit(u_app, cs, gp, cvp, io, aux, dt):
    """Advance the nominal rotors and the delay chains with what was applied (backward Euler),
    and the six LESOs with what they deliver (forward Euler). Reads what this period's
    ``adrc_compute`` left in ``aux``: the measurement (``A_Y``) and its body z-axis (``A_B3``)."""
    m = cvp[V_MASS]
    g = cvp[V_G]
    # nominal rotors 1 / (tau s + 1); tau = 0: the applied input itself
    first = cs[CS_FIRST_INPUT]
    cs[CS_FIRST_INPUT] = 0.0
    tau = gp[D_TAU]
    for i in range(4):
        ui = u_app[i]
        if tau > 0.0:
            ui = _lag(ui if first > 0.5 else cs[CS_UF + i], ui, dt / (tau + dt))
            cs[CS_UF + i] = ui
        aux[A_UM + i] = ui
    a_app = aux[A_UM] / m
    for c in range(6):
        if c < 3:
            u = a_app * aux[A_B3 + c] - (g if c == 2 else 0.0)
        else:
            j = c - 3
            u = (cvp[V_CD] if j == 2 else cvp[V_ARM]) / cvp[V_J + j] * aux[A_UM + 1 + j]
        # the input delayed like the measurement (Zhao & Gao): three lags of delay / 3
        h = gp[D_DELAY + c] / 3.0
        if h > 0.0:  # off by default: no work in the loop
            for n in range(3):
                o = CS_DL + 3 * c + n
                u = _lag(u if first > 0.5 else cs[o], u, dt / (h + dt))
                cs[o] = u
        wo = gp[D_WO + c]
        o = CS_Z + 3 * c
        e = aux[A_Y + c] - cs[o]
        if c == 5:
            e = wrap_angle(e)
        z1, z2, z3 = cs[o], cs[o + 1], cs[o + 2]
        cs[o] = z1 + dt * (z2 + 3.0 * wo * e)
        cs[o + 1] = z2 + dt * (z3 + u + 3.0 * wo * wo * e)
        cs[o + 2] = z3 + dt * (wo * wo * wo * e)


# Tuning search space (control/space.py), around the stated procedure's bandwidths.
from quadtrack.control.space import Dim, around  # noqa: E402

_G = ADRCGains()
SEARCH_SPACE: tuple[Dim, ...] = tuple(
    around(f"{k}.{axes}", k, comp, getattr(_G, k)[comp[0]], "rad/s")
    for k in ("wc", "wo")
    for axes, comp in (("xy", (0, 1)), ("z", (2,)), ("rp", (3, 4)), ("yaw", (5,)))
)
SEARCH_FIXED: tuple[str, ...] = ("tilt_max_deg", "tau_m", "delay_s", "thrust",
                                 "attitude_rate")  # limits and models


@kernel(inline=True)
def adrc_diagnostics(cs, diag, before_commit):
    """The recorded total-disturbance estimates z3 of the six LESOs (after the commit)."""
    if not before_commit:
        for c in range(6):
            diag[c] = cs[CS_Z + 3 * c + 2]


def hover_loops(gains: ADRCGains, scenario, hover) -> dict:
    """ADRC's loops at hover (:mod:`quadtrack.analysis.margins`): per channel the LESO and PD
    form one controller ``u = C_r(s) r + C_y(s) y`` (Gao 2003, r's derivatives zero for the
    attitude) when the LESO is driven by the command through its nominal rotors ``A_n = 1 /
    (tau_m s + 1)``: with ``K z = K (Z_u A_n C_d u + Z_y y)`` the LESO's feedback, ``C_y = -K
    Z_y / (1 + K Z_u A_n C_d)`` with ``C_d = (d s / 3 + 1)^-3`` the LESO's delay chain of
    ``delay_s`` (1 by default); attitude ``L = -C_y A D_att / s^2`` and z ``L = -C_y A D_pos /
    s^2`` (b0 scaled out). The x, y LESOs are driven by the acceleration the measured attitude
    produces, ``g theta = T_att a_c`` with ``T_att = P C_r / (1 - P C_y)``: broken at ``a_c``,
    ``L = K (Z_u C_d + Z_y D_pos / s^2) T_att``. ADRC's loops read the INS, the GPS position and
    the barometer only (no rates)."""
    ct, s, A = hover.ct, hover.s, hover.A
    d_att, d_hor, d_ver = hover.d_att, hover.d_hor, hover.d_ver
    loops: dict = {}
    Ao = np.array([[0.0, 1, 0], [0, 0, 1], [0, 0, 0]])
    Bo = np.array([[0.0], [1], [0]])
    C = np.array([[1.0, 0, 0]])

    An = 1 / (gains.tau_m * s + 1) if gains.tau_m > 0 else ct.tf(1, 1)

    def chain(d: float):
        """The LESO's input delay: three lags of ``d / 3``, as the kernel has it."""
        return 1 / (d / 3 * s + 1) ** 3 if d > 0 else ct.tf(1, 1)

    def leso(wc: float, wo: float, lag):
        """Gao's LESO + PD with b0 = 1 (the plant is scaled to b0): the LESO's transfer
        functions ``K_zu``, ``K_zy`` from its input and from ``y`` to ``K z``, and the
        controller ``u = C_r r + C_y y`` when the LESO is driven by ``lag u``."""
        Lo = np.array([[3 * wo], [3 * wo**2], [wo**3]])
        K = np.array([[wc**2, 2 * wc, 1.0]])
        Ae = Ao - Lo @ C
        Kzu = ct.ss2tf(ct.ss(Ae, Bo, K, 0))
        Kzy = ct.ss2tf(ct.ss(Ae, Lo, K, 0))
        # u = wc^2 r - K_zu lag u - K_zy y
        Cy = ct.minreal(-Kzy / (1 + Kzu * lag), verbose=False)
        Cr = ct.minreal(wc**2 / (1 + Kzu * lag), verbose=False)
        return Kzu, Kzy, Cr, Cy

    # attitude channels: the LESO is driven by the applied moment through the nominal
    # rotors An and its delay chain, the plant answers through the motor A: broken at the
    # plant input, L = -C_y P
    for ax, c in (("rp", 3), ("yaw", 5)):
        _, _, Cr, Cy = leso(gains.wc[c], gains.wo[c], An * chain(gains.delay_s[c]))
        P = A * d_att / s**2
        loops[f"att.{ax}"] = -Cy * P
        if c == 3:
            Tatt = ct.minreal(P * Cr / (1 - P * Cy), verbose=False)
    # x, y: the LESO is driven by the acceleration the measured attitude produces, g theta
    # = T_att a_c, through its delay chain, and the plant integrates it (the thrust's lag is
    # second order at hover): broken at a_c, L = (K_zu chain + K_zy D / s^2) T_att; z:
    # driven by the applied thrust through An and its chain, the plant answers through A
    Kzu, Kzy, _, _ = leso(gains.wc[0], gains.wo[0], An)
    loops["pos.xy"] = (Kzu * chain(gains.delay_s[0]) + Kzy * d_hor / s**2) * Tatt
    _, _, _, Cy = leso(gains.wc[2], gains.wo[2], An * chain(gains.delay_s[2]))
    loops["pos.z"] = -Cy * A * d_ver / s**2
    return loops


SPECS = (ControllerSpec(
    name="ADRC", summary="linear ADRC (bandwidth-parameterised LESO + PD) in a position / "
                         "attitude cascade",
    source="Gao, Scaling and bandwidth-parameterization based controller tuning, ACC 2003",
    defaults_source="the stated procedure (control/procedure.py); the observers at RAS-BSC's "
                    "ESO bandwidths",
    measurements=("position", "attitude"), uses_estimate=False,
    gains=ADRCGains, state_size=CS_SIZE, aux_size=AUX_SIZE,
    compute="adrc_compute(y, ref, cs, gp, cvp, umax, io, aux)",
    commit="adrc_commit(u_app, cs, gp, cvp, io, aux, dt)",
    diagnose="adrc_diagnostics(cs, diag, before_commit)",
    diagnostics=(("f_x", "m/s^2"), ("f_y", "m/s^2"), ("f_z", "m/s^2"), ("f_phi", "rad/s^2"),
                 ("f_theta", "rad/s^2"), ("f_psi", "rad/s^2")),
    search_space=SEARCH_SPACE, search_fixed=SEARCH_FIXED, certificate="hover_margins",
    hover_loops=hover_loops),)
