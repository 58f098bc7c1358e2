"""The backstepping laws: RAS-BSC (eqs. (23)-(46)) and its ablations RA-BSC and BSC.

Source: Xuan-Mung, N.; Hong, S.K. Robust Backstepping Trajectory Tracking Control of a Quadrotor
with Input Saturation via Extended State Observer. Appl. Sci. 2019, 9 (published 29 Nov 2019).

One control period is split in two pure steps so that the applied input can be fed back:

``controller_compute`` (before actuation)
    (23)-(25)  e1 = X1 - P_d,   X2_bar = -k1 e1 + P_d'
    (26)       tau2 X2f' + X2f = X2_bar             (dynamic-surface filter; X2_bar' ~ X2f')
    (33)       F = -f2(X2_hat) - k2 (X2_hat - X2_bar - zeta1) - X3_hat + X2f' + zeta1'
    (35)       u1, phi_d, theta_d from F and psi_d
    (36)-(38)  e4 = X4 - X4_bar,   X5_bar = -k4 (X4_hat - X4_bar) + X4_bar'
    (40)       tau5 X5f' + X5f = X5_bar
    (46)       U2 = B5^-1 [-f5(X5_hat) - k5 (X5_hat - X5_bar - zeta2) - X6_hat + X5f' + zeta2']

``controller_commit`` (after actuation, with the applied input)
    (33)       zeta1' = -k3 zeta1 + dF,    dF  = sat(F)  - F
    (46)       zeta2' = -k6 zeta2 + dU2,   dU2 = sat(U2) - U2
    and the filter states advance by one period (forward Euler).

RA-BSC and BSC are **ablations of this paper's law**, not the cited authors' controllers:
RA-BSC is the same law with ``zeta1 = zeta2 = 0`` (no saturation compensation); BSC has no ESO
terms: it uses the measured velocity and angular rate (as a full-state design assumes) and no
disturbance estimates (``X3_hat = X6_hat = 0``). The paper compares against BSC of Zuo (2010,
IET Control Theory Appl. 4, 2343-2355; ref. [8]) and RA-BSC of Shao, Liu & Wang (2018, Mech.
Syst. Signal Process. 104, 631-647; ref. [34]). Zuo's design is a command-filtered backstepping
with compensating signals for the filter errors; the BSC here has neither the compensation nor
any adaptation, only (25)-(46) without ESO terms. Shao et al. estimate with an ESO but shape the
virtual-control derivatives with a sigmoid tracking differentiator; RA-BSC here uses the ESO (8)
and the first-order filters (26), (40) of this paper. Neither is the cited authors' code.

Each ambiguity of the printed law is an option of :class:`~quadtrack.control.options.PaperOptions`.
"""

from __future__ import annotations

import math

from quadtrack._jit import kernel
from quadtrack._math import wrap_angle
from quadtrack.control.gains import (
    BACKSTEPPING_FIXED,
    BACKSTEPPING_SPACE,
    G_K1,
    G_K2,
    G_K3,
    G_K4,
    G_K5,
    G_K6,
    G_POS_ESTIMATE,
    G_TAU2,
    G_TAU4,
    G_TAU5,
    G_THRUST,
    G_TILT_TAN,
    THRUST_NORM,
    THRUST_VERTICAL,
    BacksteppingGains,
)
from quadtrack.control.options import (
    ATT_RATE_DIFFERENCE,
    ATT_RATE_FILTER,
    ATT_RATE_REFERENCE,
    LOOP_DELAY,
    LOOP_EXCLUDE,
    O_ATAN2,
    O_ATT_RATE,
    O_B1_PRINTED,
    O_DF_THRUST,
    O_DU2_RATE,
    O_FF_REFERENCE,
    O_FILTER_INIT_MEASURED,
    O_LOOP,
)
from quadtrack.control.setpoints import attitude_rates_along_reference, vertical_thrust
from quadtrack.control.spec import IO_ATT, IO_U, ControllerSpec
from quadtrack.observer.eso import H_X1, H_X2, H_X3, H_X4, H_X5, H_X6
from quadtrack.plant.thrust import thrust_direction_into
from quadtrack.reference.trajectory import REF_A, REF_J, REF_P, REF_PSI, REF_PSIDOT, REF_V
from quadtrack.vehicle.params import V_ARM, V_CD, V_G, V_J, V_LAMBDA1, V_LAMBDA2, V_MASS

KIND_BSC = 0  # kinds of the registry (control/registry.py), which names them
KIND_RA_BSC = 1
KIND_RAS_BSC = 2

# Controller state (persistent between periods).
CS_X2F = 0  # filter (26) state (3)
CS_X4F = 3  # desired-attitude derivative filter state (3)
CS_X5F = 6  # filter (40) state (3)
CS_ZETA1 = 9  # auxiliary system of (33) (3)
CS_ZETA2 = 12  # auxiliary system of (46) (3)
CS_DF = 15  # last dF = sat(F) - F (3)
CS_DU2 = 18  # last dU2 = sat(U2) - U2 (3)
CS_X4BAR_PREV = 21  # last desired attitude (3)
CS_STARTED = 24
CS_SIZE = 25

# Per-period outputs of controller_compute, read by controller_commit (the commanded
# [u1, u2, u3, u4] and the desired attitude [phi_d, theta_d, psi_d] go to the I/O block ``io``).
AUX_X2BAR = 0  # virtual velocity (25) (3)
AUX_X2FDOT = 3  # X2f' (26) (3)
AUX_F = 6  # virtual control F (33) (3)
AUX_X4BARDOT = 9  # the desired attitude's derivative estimate (3)
AUX_X5BAR = 12  # virtual angular rate (38) (3)
AUX_X5FDOT = 15  # X5f' (40) (3)
AUX_THRUST_DIR = 18  # commanded thrust direction (F + g e3)/|F + g e3| (3)
AUX_B1_MEASURED = 21  # B1 of the measured attitude, scratch for option delta_f = realized (3)
AUX_WNORM = 24  # |F + g e3| of the commanded thrust vector (after the tilt limit)
AUX_SIZE = 25

_TINY = 1e-12


@kernel(inline=True)
def _solve_thrust_loop(c0, c1, c2, a):
    """Root ``|w|`` of ``w (2 - s(|w|)/|w|) = c`` with ``s(r) = min(r, a)`` (option ``thrust``).

    ``w = F + g e3`` is parallel to ``c``; returns the scale ``|w| / |c|``.
    """
    nc = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
    if nc <= a or nc < _TINY:
        return 1.0
    return 0.5 * (nc + a) / nc


@kernel(inline=True)
def _solve_realized_loop(c0, c1, c2, b0, b1, b2, a):
    """Root ``r = |w|`` of ``2 w = c + b min(r, a)`` (option ``realized``); unique for
    ``|b| < 2``."""
    bb = b0 * b0 + b1 * b1 + b2 * b2
    cb = c0 * b0 + c1 * b1 + c2 * b2
    cc = c0 * c0 + c1 * c1 + c2 * c2
    q = 4.0 - bb
    r = (cb + math.sqrt(max(cb * cb + q * cc, 0.0))) / q
    if r <= a:
        return r
    return a


@kernel(inline=True)
def _cone_scale(w0, w1, w2, a):
    """Tilt limit with vertical priority: keep ``w_z`` (>= 0) and shorten the horizontal part to
    ``|w_h| <= a w_z``. Returns ``(s_h, w_z')``; the limited vector is ``(s_h w0, s_h w1, w_z')``.

    (The Euclidean projection onto the cone would raise ``w_z`` when the demand is mostly
    horizontal, so the vehicle would climb whenever it is asked to move sideways hard.)"""
    if w2 <= 0.0:
        return 0.0, 0.0
    h = math.sqrt(w0 * w0 + w1 * w1)
    r = a * w2
    if h <= r:
        return 1.0, w2
    return r / h, w2


@kernel(inline=True)
def _saturate_thrust_vector(w0, w1, w2, a, r):
    """``ball(cone(w))``: the thrust vector (over m) the tilt limit ``a`` (< 0: none) and the
    thrust limit ``r`` allow."""
    if a >= 0.0:
        s, w2 = _cone_scale(w0, w1, w2, a)
        w0 *= s
        w1 *= s
    n = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    if n > r:
        k = r / n
        return w0 * k, w1 * k, w2 * k
    return w0, w1, w2


@kernel
def controller_compute(kind, y, rates, xh, ref, cs, gp, cvp, umax, opts, dt, io, aux):
    """First half of a control period: the commanded input, written to ``io[IO_U:IO_U+4]``.

    Parameters
    ----------
    kind : int
        ``KIND_BSC``, ``KIND_RA_BSC`` or ``KIND_RAS_BSC``.
    y : float64[6]
        Measured ``[X1, X4]`` (position, attitude).
    rates : float64[6]
        Measured ``[X2, X5]`` (velocity, Euler-angle rates); read by BSC only.
    xh : float64[18]
        ESO estimate at this instant; ignored by BSC.
    ref : float64[REF_SIZE]
        Reference at this instant.
    cs : float64[CS_SIZE]
        Controller state (read only here).
    gp, cvp, umax, opts
        Packed gains, the controller's vehicle model, its model of the input limits, options.
    dt : float
        Control period [s].
    io : float64[IO_SIZE]
        Output: the command and the desired attitude (the registry's I/O block).
    aux : float64[AUX_SIZE]
        Output: the rest of this period's results, for the commit.
    """
    m = cvp[V_MASS]
    g = cvp[V_G]
    started = cs[CS_STARTED] > 0.5
    init_measured = opts[O_FILTER_INIT_MEASURED] != 0
    ras = kind == KIND_RAS_BSC
    bsc = kind == KIND_BSC

    # (23)-(26): virtual velocity and its filtered derivative. With feedforward = "reference"
    # the derivative is taken analytically instead, X2_bar' = -k1 (X2_hat - P_d') + P_d''.
    pos_est = gp[G_POS_ESTIMATE] != 0.0 and not bsc
    ff_ref = opts[O_FF_REFERENCE] != 0
    for i in range(3):
        pos = xh[H_X1 + i] if pos_est else y[i]
        x2bar = -gp[G_K1 + i] * (pos - ref[REF_P + i]) + ref[REF_V + i]
        aux[AUX_X2BAR + i] = x2bar
        if ff_ref:
            vel = rates[i] if bsc else xh[H_X2 + i]
            aux[AUX_X2FDOT + i] = -gp[G_K1 + i] * (vel - ref[REF_V + i]) + ref[REF_A + i]
        else:
            x2f = cs[CS_X2F + i]
            if not started:
                x2f = x2bar if init_measured else 0.0
            aux[AUX_X2FDOT + i] = (x2bar - x2f) / gp[G_TAU2]

    # (33) without zeta1': R = -f2(v) - k2 (v - X2_bar - zeta1) - X3_hat + X2f' - k3 zeta1.
    R0 = 0.0
    R1 = 0.0
    R2 = 0.0
    for i in range(3):
        v = rates[i] if bsc else xh[H_X2 + i]
        dist = 0.0 if bsc else xh[H_X3 + i]
        z1 = cs[CS_ZETA1 + i] if ras else 0.0
        r = (cvp[V_LAMBDA1 + i] * v / m - gp[G_K2 + i] * (v - aux[AUX_X2BAR + i] - z1) - dist
             + aux[AUX_X2FDOT + i] - (gp[G_K3 + i] * z1 if ras else 0.0))
        if i == 0:
            R0 = r
        elif i == 1:
            R1 = r
        else:
            R2 = r

    # F = R + dF (RAS-BSC), with the algebraic loop of (33) solved or delayed; "exclude" keeps
    # F = R (zeta1' taken as -k3 zeta1), the reading under which (48) holds exactly.
    tilt = gp[G_TILT_TAN]
    loop = opts[O_LOOP]
    w0 = R0
    w1 = R1
    w2 = R2 + g  # w = F + g e3
    if ras and loop != LOOP_EXCLUDE:
        if loop == LOOP_DELAY:
            w0 += cs[CS_DF]
            w1 += cs[CS_DF + 1]
            w2 += cs[CS_DF + 2]
        elif opts[O_DF_THRUST] != 0 and tilt >= 0.0:
            # 2 w - S(w) = c with S = ball(tilt(.)) Lipschitz <= sqrt(2 + tan^2) < 2 for tilt
            # limits below 54.7 deg: w = (c + S(w)) / 2 is a contraction.
            c0, c1, c2 = w0, w1, w2
            for _ in range(60):
                s0, s1, s2 = _saturate_thrust_vector(w0, w1, w2, tilt, umax[0] / m)
                n0, n1, n2 = 0.5 * (c0 + s0), 0.5 * (c1 + s1), 0.5 * (c2 + s2)
                done = abs(n0 - w0) + abs(n1 - w1) + abs(n2 - w2) < 1e-13 * (1.0 + abs(c2))
                w0, w1, w2 = n0, n1, n2
                if done:
                    break
        elif opts[O_DF_THRUST] != 0:
            s = _solve_thrust_loop(w0, w1, w2, umax[0] / m)
            w0 *= s
            w1 *= s
            w2 *= s
        else:
            thrust_direction_into(y[3], y[4], y[5], opts[O_B1_PRINTED] != 0, aux, AUX_B1_MEASURED)
            b0 = aux[AUX_B1_MEASURED]
            b1 = aux[AUX_B1_MEASURED + 1]
            b2 = aux[AUX_B1_MEASURED + 2]
            r = _solve_realized_loop(w0, w1, w2, b0, b1, b2, umax[0] / m)
            w0 = 0.5 * (w0 + b0 * r)
            w1 = 0.5 * (w1 + b1 * r)
            w2 = 0.5 * (w2 + b2 * r)
    aux[AUX_F] = w0
    aux[AUX_F + 1] = w1
    aux[AUX_F + 2] = w2 - g
    if tilt >= 0.0:  # the commanded thrust direction respects the tilt limit
        s, w2 = _cone_scale(w0, w1, w2, tilt)
        w0 *= s
        w1 *= s

    # (35): thrust and desired roll / pitch.
    nw = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    aux[AUX_WNORM] = nw
    u1 = m * nw
    if gp[G_THRUST] != THRUST_NORM:
        # thrust along the body z-axis the vehicle has now: u1 = m w . B1(Theta)
        att0 = y[3] if bsc else xh[H_X4]
        att1 = y[4] if bsc else xh[H_X4 + 1]
        att2 = y[5] if bsc else xh[H_X4 + 2]
        thrust_direction_into(att0, att1, att2, opts[O_B1_PRINTED] != 0, aux, AUX_B1_MEASURED)
        if gp[G_THRUST] == THRUST_VERTICAL:
            # the vertical part of the thrust is m w_z: u1 = m w_z / (B1(Theta) . e3)
            u1 = vertical_thrust(m, w2, aux[AUX_B1_MEASURED + 2])
        else:
            u1 = m * max(0.0, w0 * aux[AUX_B1_MEASURED] + w1 * aux[AUX_B1_MEASURED + 1]
                         + w2 * aux[AUX_B1_MEASURED + 2])
    psi_d = ref[REF_PSI]
    sp = math.sin(psi_d)
    cp = math.cos(psi_d)
    if nw > _TINY:
        arg = (w0 * sp - w1 * cp) / nw
        phi_d = math.asin(min(1.0, max(-1.0, arg)))
        aux[AUX_THRUST_DIR] = w0 / nw
        aux[AUX_THRUST_DIR + 1] = w1 / nw
        aux[AUX_THRUST_DIR + 2] = w2 / nw
    else:
        phi_d = 0.0
        aux[AUX_THRUST_DIR] = 0.0
        aux[AUX_THRUST_DIR + 1] = 0.0
        aux[AUX_THRUST_DIR + 2] = 1.0
    num = w0 * cp + w1 * sp
    if opts[O_ATAN2] != 0:
        theta_d = math.atan2(num, w2)
    elif abs(w2) > _TINY:
        theta_d = math.atan(num / w2)
    else:
        theta_d = math.copysign(0.5 * math.pi, num)
    io[IO_ATT] = phi_d
    io[IO_ATT + 1] = theta_d
    io[IO_ATT + 2] = psi_d

    # Derivative of the desired attitude for (38); psi_d' from the reference with
    # feedforward = "reference".
    mode = opts[O_ATT_RATE]
    if mode == ATT_RATE_REFERENCE:
        # (35) differentiated along the reference, F' = P_d''' (the feedback part held)
        dpsi = ref[REF_PSIDOT]
        dphi, dtheta = attitude_rates_along_reference(
            w0, w1, w2, sp, cp, ref[REF_J], ref[REF_J + 1], ref[REF_J + 2], dpsi)
        aux[AUX_X4BARDOT] = dphi
        aux[AUX_X4BARDOT + 1] = dtheta
        aux[AUX_X4BARDOT + 2] = dpsi
    else:
        for i in range(3):
            xb = io[IO_ATT + i]
            if i == 2 and ff_ref:
                aux[AUX_X4BARDOT + i] = ref[REF_PSIDOT]
            elif mode == ATT_RATE_FILTER:
                xf = cs[CS_X4F + i]
                if not started:
                    xf = xb if init_measured else 0.0
                diff = xb - xf
                aux[AUX_X4BARDOT + i] = (wrap_angle(diff) if i == 2 else diff) / gp[G_TAU4]
            elif mode == ATT_RATE_DIFFERENCE:
                prev = cs[CS_X4BAR_PREV + i]
                if not started:
                    prev = xb if init_measured else 0.0
                diff = xb - prev
                aux[AUX_X4BARDOT + i] = (wrap_angle(diff) if i == 2 else diff) / dt
            else:
                aux[AUX_X4BARDOT + i] = 0.0

    # (36)-(40): virtual angular rate and its filtered derivative.
    for i in range(3):
        att = y[3 + i] if bsc else xh[H_X4 + i]
        e4 = att - io[IO_ATT + i]
        if i == 2:
            e4 = wrap_angle(e4)
        x5bar = -gp[G_K4 + i] * e4 + aux[AUX_X4BARDOT + i]
        aux[AUX_X5BAR + i] = x5bar
        x5f = cs[CS_X5F + i]
        if not started:
            x5f = x5bar if init_measured else 0.0
        aux[AUX_X5FDOT + i] = (x5bar - x5f) / gp[G_TAU5]

    # (46): U2, with the algebraic loop through zeta2' solved or delayed.
    du2_rate = opts[O_DU2_RATE] != 0
    io[IO_U] = u1
    for i in range(3):
        J = cvp[V_J + i]
        b5 = (cvp[V_CD] if i == 2 else cvp[V_ARM]) / J
        w = rates[3 + i] if bsc else xh[H_X5 + i]
        dist = 0.0 if bsc else xh[H_X6 + i]
        z2 = cs[CS_ZETA2 + i] if ras else 0.0
        q = (cvp[V_LAMBDA2 + i] * w / J - gp[G_K5 + i] * (w - aux[AUX_X5BAR + i] - z2) - dist
             + aux[AUX_X5FDOT + i] - (gp[G_K6 + i] * z2 if ras else 0.0))
        if ras and loop != LOOP_EXCLUDE:
            kappa = b5 if du2_rate else 1.0
            if loop == LOOP_DELAY:
                u = (q + kappa * cs[CS_DU2 + i]) / b5
            elif abs(q) <= b5 * umax[1 + i]:
                u = q / b5
            else:
                u = (q + kappa * math.copysign(umax[1 + i], q)) / (b5 + kappa)
        else:
            u = q / b5
        io[IO_U + 1 + i] = u


@kernel
def controller_commit(kind, y, u_app, cs, gp, cvp, opts, dt, io, aux):
    """Second half of a control period: update ``cs`` in place with the *applied* input.

    Computes ``dF`` and ``dU2`` from ``u_app`` (kept in ``cs`` for all controllers, used by
    RAS-BSC only), advances ``zeta1``, ``zeta2`` and the filter states by ``dt``.
    """
    m = cvp[V_MASS]
    g = cvp[V_G]
    ras = kind == KIND_RAS_BSC
    if opts[O_DF_THRUST] != 0:
        # dF = (sat(u1) - u1)/m b + (w_cmd - w): the thrust lost to saturation along the
        # commanded direction b, plus what the tilt limit removed (zero without one).
        a = (u_app[0] - io[IO_U]) / m + aux[AUX_WNORM]
        for i in range(3):
            cs[CS_DF + i] = a * aux[AUX_THRUST_DIR + i] - aux[AUX_F + i]
        cs[CS_DF + 2] -= g
    else:
        # sat(F) = (B1(X4) sat(u1) - G) / m with the measured attitude.
        thrust_direction_into(y[3], y[4], y[5], opts[O_B1_PRINTED] != 0, aux, AUX_B1_MEASURED)
        for i in range(3):
            cs[CS_DF + i] = aux[AUX_B1_MEASURED + i] * u_app[0] / m - aux[AUX_F + i]
        cs[CS_DF + 2] -= g
    for i in range(3):
        cs[CS_DU2 + i] = u_app[1 + i] - io[IO_U + 1 + i]

    if ras:
        du2_rate = opts[O_DU2_RATE] != 0
        for i in range(3):
            cs[CS_ZETA1 + i] += dt * (-gp[G_K3 + i] * cs[CS_ZETA1 + i] + cs[CS_DF + i])
            kappa = 1.0
            if du2_rate:
                kappa = (cvp[V_CD] if i == 2 else cvp[V_ARM]) / cvp[V_J + i]
            cs[CS_ZETA2 + i] += dt * (-gp[G_K6 + i] * cs[CS_ZETA2 + i] + kappa * cs[CS_DU2 + i])

    started = cs[CS_STARTED] > 0.5
    init_measured = opts[O_FILTER_INIT_MEASURED] != 0
    for i in range(3):
        if not started:
            # The filters' first value, as controller_compute assumed it.
            xb2 = aux[AUX_X2BAR + i] if init_measured else 0.0
            xb4 = io[IO_ATT + i] if init_measured else 0.0
            xb5 = aux[AUX_X5BAR + i] if init_measured else 0.0
            cs[CS_X2F + i] = xb2
            cs[CS_X4F + i] = xb4
            cs[CS_X5F + i] = xb5
        cs[CS_X2F + i] += dt * aux[AUX_X2FDOT + i]
        cs[CS_X5F + i] += dt * aux[AUX_X5FDOT + i]
        if opts[O_ATT_RATE] == ATT_RATE_FILTER:
            cs[CS_X4F + i] += dt * aux[AUX_X4BARDOT + i]
        cs[CS_X4BAR_PREV + i] = io[IO_ATT + i]
    cs[CS_STARTED] = 1.0


@kernel(inline=True)
def diagnostics_into(cs, diag, before_commit):
    """The recorded internals (``_DIAG``): zeta1, zeta2 of the period's start (before the
    commit) and the deficits dF, dU2 the commit computed (after it)."""
    if before_commit:
        for i in range(3):
            diag[6 + i] = cs[CS_ZETA1 + i]
            diag[9 + i] = cs[CS_ZETA2 + i]
    else:
        for i in range(3):
            diag[i] = cs[CS_DF + i]
            diag[3 + i] = cs[CS_DU2 + i]


# -- what the registry reads --------------------------------------------------------------------

#: RAS-BSC's recorded internals: the saturation deficits and the auxiliary systems of (33), (46).
_DIAG = (("dF_x", "m/s^2"), ("dF_y", "m/s^2"), ("dF_z", "m/s^2"), ("dU2_u2", "N"),
         ("dU2_u3", "N"), ("dU2_u4", "N"), ("zeta1_x", "m/s"), ("zeta1_y", "m/s"),
         ("zeta1_z", "m/s"), ("zeta2_phi", "rad/s"), ("zeta2_theta", "rad/s"),
         ("zeta2_psi", "rad/s"))
_PAPER = ("Xuan-Mung & Hong, Robust Backstepping Trajectory Tracking Control of a Quadrotor with "
          "Input Saturation via Extended State Observer, Appl. Sci. 9 (2019)")


def _pack(gains: BacksteppingGains, control):
    return gains.pack(control)


def _spec(name: str, variant: int, summary: str, source: str, measurements, est: bool,
          certificate) -> ControllerSpec:
    return ControllerSpec(
        name=name, summary=summary, source=source,
        defaults_source="Table 2 of Xuan-Mung & Hong (2019) (gains and ESO bandwidths)",
        measurements=measurements, uses_estimate=est, gains=BacksteppingGains,
        state_size=CS_SIZE, aux_size=AUX_SIZE,
        compute=f"controller_compute({variant}, y, rates, xh, ref, cs, gp, cvp, umax, opts, dt, "
                "io, aux)",
        commit=f"controller_commit({variant}, y, u_app, cs, gp, cvp, opts, dt, io, aux)",
        diagnose="diagnostics_into(cs, diag, before_commit)", diagnostics=_DIAG,
        search_space=BACKSTEPPING_SPACE, search_fixed=BACKSTEPPING_FIXED,
        certificate=certificate, paper_tables=True, pack=_pack)


#: The three controllers of this module, in the registry's order.
SPECS = (
    _spec("BSC", KIND_BSC, "ablation of RAS-BSC: backstepping (25)-(46) without ESO terms",
          f"{_PAPER}; the paper's BSC is Zuo (2010), not modelled",
          ("position", "attitude", "velocity", "angular_rate"), False, None),
    _spec("RA-BSC", KIND_RA_BSC,
          "ablation of RAS-BSC: ESO-based backstepping without zeta1, zeta2",
          f"{_PAPER}; the paper's RA-BSC is Shao, Liu & Wang (2018), not modelled",
          ("position", "attitude"), True, "lyapunov"),
    _spec("RAS-BSC", KIND_RAS_BSC,
          "ESO-based backstepping with input-saturation compensation (23)-(46)", _PAPER,
          ("position", "attitude"), True, "lyapunov"),
)
