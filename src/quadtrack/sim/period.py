"""One control period, written once: the kernels every loop of quadtrack calls in one order.

A period ``k`` (``t_k = k dt``) is, in this order:

``sense``
    the true state into the sensor history; every sensor that is due sampled and held
    (``meas``, ``valid``); for the controllers that read it, the accelerometer's specific force
    and the input the rotors deliver now (``imu``);
``navigate`` (a controller that flies on the navigation filter)
    the filter (:mod:`quadtrack.estimation.ekf`) propagated with the IMU and corrected with
    what the sensors sampled; ``y``, the rates and the specific force are its estimates (the
    ESO, for a controller that has one, is started from its first);
``measured_output`` (the others)
    the controller's ``y = [P, Theta]``: the held measurement, a channel without a valid
    sample replaced by the ESO's prediction for the controllers that fly on it (the ESO is
    started from the first measurement);
``measured_rates`` (the others)
    ``[P', Theta']`` (Euler-angle rates of the measured body rates);
``command``
    the controller's first half: ``u`` from ``y``, the rates, the ESO estimate and the
    reference;
``actuate``
    the plant's actuation: ``u_app = sat(u)`` per channel, or rotor allocation;
``commit``
    the controller's second half: ``zeta1``, ``zeta2`` and the filters advance with ``u_app``;
    its diagnostics are read before and after;
``accumulate`` / ``record``
    the streamed metrics and the recorded row of ``t_k``;
``estimate``
    the ESO advances to ``t_{k+1}`` with ``y`` and the applied (or commanded) input held;
``advance``
    the plant over ``[t_k, t_{k+1}]`` in RK4 substeps, the ground, the new truth (and specific
    force), then the bounds and the crash checks: a status.

:func:`quadtrack.sim.loop.closed_loop` calls them all; :class:`quadtrack.FlightController`
calls ``commit``, ``estimate`` (the previous period's), ``measured_output`` and ``command`` on a
buffer of the same layout; :func:`quadtrack.simulate_python` calls ``sense``,
``measured_rates``, ``actuate``, ``record`` and ``advance`` around a controller written in
Python. The loops agree bit for bit because they run the same code.

The kernels work on :class:`Period`, the named views of one loop's scratch buffer
(:func:`period_views`), and on :class:`Law`, the constant arrays of the controller (its gains,
its model of the vehicle and of the input limits, the options, the ESO's bandwidths). The
constant arrays of the plant and its surroundings come as the loop's ``RunArrays``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from quadtrack._jit import kernel
from quadtrack._math import body_from_world, wrap_angle
from quadtrack.actuation.actuate import actuate_into
from quadtrack.actuation.rotors import AC_KF
from quadtrack.analysis.streaming import acc_update
from quadtrack.control._dispatch import controller_commit, controller_compute, diagnostics_into
from quadtrack.control.options import O_D2_ACCEL, O_ESO_APPLIED
from quadtrack.control.registry import AUX_SIZE, CS_SIZE, IMU_F, IMU_SIZE, IMU_U
from quadtrack.control.spec import IO_ATT, IO_U
from quadtrack.disturbance.sinusoid import PH_SIZE, disturbance_into, phasor_rotation
from quadtrack.estimation.ekf import N_V, NAV_SIZE, nav_output, nav_step
from quadtrack.observer.eso import (
    H_SIZE,
    H_X1,
    H_X2,
    H_X3,
    H_X4,
    H_X5,
    H_X6,
    eso_init_into,
    eso_step,
)
from quadtrack.plant.integrate import STATE_SIZE, plant_advance, specific_force_into
from quadtrack.plant.rigid_body import (
    PC_BOX_MAX,
    PC_BOX_MIN,
    PC_CRASH_COS,
    PC_KF,
    PC_KIND,
    PC_ROTORS,
    PLANT_RIGID,
    RB_Q,
    RB_ROTOR,
    RB_W,
    euler_from_quaternion_into,
    euler_rates_into,
    ground_contact,
)
from quadtrack.reference.trajectory import REF_P, REF_PSI, REF_SIZE
from quadtrack.sensors.model import N_CH, SS_SIZE, T_F, TRUTH_SIZE, sensors_init, sensors_update
from quadtrack.sim.layout import (
    C_ATT_DES,
    C_DIAG,
    C_ESO,
    C_MEAS,
    C_OMEGA,
    C_REF,
    C_ROTOR,
    C_STATE,
    C_T,
    C_TILT,
    C_UAPP,
    C_UCMD,
    C_WIND,
    C_X3,
    C_X6,
    N_DIAG,
)
from quadtrack.sim.status import CRASHED, DIVERGED, OK
from quadtrack.vehicle.mixer import inputs_from_forces, rotor_forces_into
from quadtrack.vehicle.params import V_G, V_J, V_MASS

# Bounds beyond which a run is declared diverged (layout of the ``bounds`` argument).
B_POSITION = 0  # max |P| [m]
B_SPEED = 1  # max |P'| [m/s]
B_RATE = 2  # max |Theta'| [rad/s]
B_SIZE = 3

# Layout of a loop's scratch buffer (the views of Period, in this order).
_S_Y = 0
_S_RATES = _S_Y + 6
_S_REF = _S_RATES + 6
_S_XH = _S_REF + REF_SIZE
_S_CS = _S_XH + H_SIZE
_S_AUX = _S_CS + CS_SIZE
_S_UAPP = _S_AUX + AUX_SIZE
_S_UPLANT = _S_UAPP + 4
_S_FALLOC = _S_UPLANT + 4
_S_DIAG = _S_FALLOC + 4
_S_D = _S_DIAG + N_DIAG
_S_PH = _S_D + 6
_S_ROT = _S_PH + PH_SIZE
_S_TRUTH = _S_ROT + PH_SIZE
_S_MEAS = _S_TRUTH + TRUTH_SIZE
_S_VALID = _S_MEAS + N_CH
_S_SS = _S_VALID + N_CH
_S_WA = _S_SS + SS_SIZE
_S_WB = _S_WA + 3
_S_STATE = _S_WB + 3  # Euler angles and rates of the true state (6)
_S_IMU = _S_STATE + 6
_S_YV = _S_IMU + IMU_SIZE
_S_NAV = _S_YV + 6
SCRATCH_SIZE = _S_NAV + NAV_SIZE


class Period(NamedTuple):
    """Named views of one loop's scratch buffer (``SCRATCH_SIZE``): what a period reads and
    writes. Made by :func:`period_views`."""

    y: np.ndarray  #: measured ``[P, Theta]`` the controller flies on (6)
    rates: np.ndarray  #: measured ``[P', Theta']`` (Euler-angle rates) (6)
    ref: np.ndarray  #: the reference at ``t_k`` (``REF_*``)
    xh: np.ndarray  #: the ESO estimate (``H_*``)
    cs: np.ndarray  #: the controller's state (``CS_SIZE``)
    aux: np.ndarray  #: the I/O block (``spec.IO_*``) and the controller's scratch (``AUX_SIZE``)
    u_app: np.ndarray  #: the applied input ``u1..u4`` (4)
    u_plant: np.ndarray  #: what the plant is driven with: ``u_app`` or rotor-speed commands (4)
    F_alloc: np.ndarray  #: allocated rotor forces (4)
    diag: np.ndarray  #: the controller's recorded diagnostics (``N_DIAG``)
    d: np.ndarray  #: the disturbance at ``t_k`` (6)
    ph: np.ndarray  #: disturbance phasors (``PH_SIZE``)
    rot: np.ndarray  #: their rotation over half a substep (``PH_SIZE``)
    truth: np.ndarray  #: the sensors' truth (``TRUTH_SIZE``)
    meas: np.ndarray  #: the held measurements (``N_CH``)
    valid: np.ndarray  #: 1.0 where a channel was sampled now (``N_CH``)
    ss: np.ndarray  #: the sensors' state (``SS_SIZE``)
    wa: np.ndarray  #: wind at the substep's start (3)
    wb: np.ndarray  #: wind at its end (3)
    state: np.ndarray  #: Euler angles and their rates of the true state (6)
    imu: np.ndarray  #: specific force and delivered input (``IMU_*``)
    yv: np.ndarray  #: 1.0 where ``y`` holds a measurement or an estimate (6)
    nav: np.ndarray  #: the navigation filter's state (``NAV_SIZE``)


class Law(NamedTuple):
    """The constant arrays of the controller a period flies."""

    gains: np.ndarray  #: its packed gains
    model: np.ndarray  #: its nominal vehicle (``V_*``)
    umax: np.ndarray  #: its model of the input limits (4)
    options: np.ndarray  #: PaperOptions (``O_*``)
    eso: np.ndarray  #: the ESO's bandwidths


@kernel(inline=True)
def period_views(scratch):
    """The :class:`Period` views of ``scratch`` (``SCRATCH_SIZE``)."""
    return Period(scratch[_S_Y:_S_Y + 6], scratch[_S_RATES:_S_RATES + 6],
                  scratch[_S_REF:_S_REF + REF_SIZE], scratch[_S_XH:_S_XH + H_SIZE],
                  scratch[_S_CS:_S_CS + CS_SIZE], scratch[_S_AUX:_S_AUX + AUX_SIZE],
                  scratch[_S_UAPP:_S_UAPP + 4], scratch[_S_UPLANT:_S_UPLANT + 4],
                  scratch[_S_FALLOC:_S_FALLOC + 4], scratch[_S_DIAG:_S_DIAG + N_DIAG],
                  scratch[_S_D:_S_D + 6], scratch[_S_PH:_S_PH + PH_SIZE],
                  scratch[_S_ROT:_S_ROT + PH_SIZE], scratch[_S_TRUTH:_S_TRUTH + TRUTH_SIZE],
                  scratch[_S_MEAS:_S_MEAS + N_CH], scratch[_S_VALID:_S_VALID + N_CH],
                  scratch[_S_SS:_S_SS + SS_SIZE], scratch[_S_WA:_S_WA + 3],
                  scratch[_S_WB:_S_WB + 3], scratch[_S_STATE:_S_STATE + 6],
                  scratch[_S_IMU:_S_IMU + IMU_SIZE], scratch[_S_YV:_S_YV + 6],
                  scratch[_S_NAV:_S_NAV + NAV_SIZE])


@kernel(inline=True)
def law_of(run):
    """The :class:`Law` of a loop's ``RunArrays``."""
    return Law(run.gains, run.model, run.umax_model, run.options, run.eso)


# -- the plant's side ---------------------------------------------------------------------------


@kernel(inline=True)
def truth_into(x, pc, truth, state):
    """True ``[P, Theta, P', body rates]`` (12) and ``[Theta, Theta']`` (6) of the plant state."""
    for i in range(3):
        truth[i] = x[i]
        truth[6 + i] = x[3 + i]
    if pc[PC_KIND] == PLANT_RIGID:
        euler_from_quaternion_into(x[RB_Q], x[RB_Q + 1], x[RB_Q + 2], x[RB_Q + 3], truth, 3)
        for i in range(3):
            truth[9 + i] = x[RB_W + i]
        euler_rates_into(truth[3], truth[4], x[RB_W], x[RB_W + 1], x[RB_W + 2], state, 3)
    else:  # the paper's model treats Euler-angle rates as body rates
        for i in range(3):
            truth[3 + i] = x[6 + i]
            truth[9 + i] = x[9 + i]
            state[3 + i] = x[9 + i]
    for i in range(3):
        state[i] = truth[3 + i]


@kernel(inline=True)
def at_rest_specific_force(truth, g):
    """The accelerometer's truth of a vehicle held at rest: ``R' g e3``."""
    truth[T_F], truth[T_F + 1], truth[T_F + 2] = body_from_world(truth[3], truth[4], truth[5],
                                                                  0.0, 0.0, g)


@kernel(inline=True)
def delivered_input_into(x, pc, ac, u_app, imu):
    """The input the rotors deliver now, as the controller reads it, into
    ``imu[IMU_U:IMU_U+4]``: eq. (1) of ``k_f Omega^2`` of the measured rotor speeds with the
    controller's nominal ``k_f`` (a thrust-coefficient error then shows in the accelerometer as
    an external force), else the applied input still held from the last period."""
    if pc[PC_ROTORS] != 0.0:
        kf = ac[AC_KF]
        w0, w1, w2, w3 = x[RB_ROTOR], x[RB_ROTOR + 1], x[RB_ROTOR + 2], x[RB_ROTOR + 3]
        u1, u2, u3, u4 = inputs_from_forces(kf * w0 * w0, kf * w1 * w1, kf * w2 * w2,
                                            kf * w3 * w3)
        imu[IMU_U] = u1
        imu[IMU_U + 1] = u2
        imu[IMU_U + 2] = u3
        imu[IMU_U + 3] = u4
    else:
        for i in range(4):
            imu[IMU_U + i] = u_app[i]


@kernel(inline=True)
def tilt_cosine(x, pc):
    """``cos`` of the angle between the body z-axis and the vertical."""
    if pc[PC_KIND] == PLANT_RIGID:
        return 1.0 - 2.0 * (x[RB_Q + 1] ** 2 + x[RB_Q + 2] ** 2)
    return math.cos(x[6]) * math.cos(x[7])


@kernel(inline=True)
def out_of_bounds(x, truth, state, bounds):
    """Whether the plant state is not finite or past the divergence ``bounds`` (``B_*``)."""
    p2 = 0.0
    v2 = 0.0
    w2 = 0.0
    for i in range(3):
        p2 += truth[i] * truth[i]
        v2 += truth[6 + i] * truth[6 + i]
        w2 += state[3 + i] * state[3 + i]
    bad = False
    for i in range(STATE_SIZE):
        if not math.isfinite(x[i]):
            bad = True
    return (bad or p2 > bounds[B_POSITION] ** 2 or v2 > bounds[B_SPEED] ** 2
            or w2 > bounds[B_RATE] ** 2)


@kernel(inline=True)
def crashed(x, pc):
    """Whether the vehicle tilted past ``plant.crash_tilt_deg`` or left its box."""
    out = tilt_cosine(x, pc) < pc[PC_CRASH_COS]
    for i in range(3):
        if x[i] < pc[PC_BOX_MIN + i] or x[i] > pc[PC_BOX_MAX + i]:
            out = True
    return out


@kernel(inline=True)
def start(x, dt, n_sub, run, per, need_f):
    """Before the first period: the sensors' state, the disturbance phasors' rotation (constant
    over the run), the truth of ``x`` (then kept current by :func:`advance`) and, for the
    controllers that read it, the specific force of a vehicle held at rest."""
    sensors_init(per.ss)
    phasor_rotation(run.disturbance, 0.5 * dt / n_sub, per.rot)
    truth_into(x, run.plant, per.truth, per.state)
    if need_f:
        at_rest_specific_force(per.truth, run.vehicle[V_G])


@kernel(inline=True)
def sense(k, t, x, run, per, ring, need_f):
    """1. The truth into the history ``ring`` (row ``k % len``); the sensors that are due
    sampled and held into ``meas`` / ``valid``; with ``need_f``, the accelerometer and the
    delivered input into ``imu``."""
    ring_len = ring.shape[0]
    row_now = k % ring_len
    for i in range(TRUTH_SIZE):
        ring[row_now, i] = per.truth[i]
    sensors_update(k, t, ring, ring_len, run.sensors, run.noise, run.faults, per.ss, per.meas,
                   per.valid)
    if need_f:
        for i in range(3):
            per.imu[IMU_F + i] = per.meas[T_F + i]
        delivered_input_into(x, run.plant, run.actuation, per.u_app, per.imu)


@kernel(inline=True)
def actuate(k, x, run, per, finite):
    """4. The plant's actuation of the command ``aux[IO_U:IO_U+4]``: ``u_app`` and what the
    plant is driven with (a non-finite command is never applied); the motors start spinning at
    the first command."""
    rotor_states = run.plant[PC_ROTORS] != 0.0
    actuate_into(per.aux[IO_U:IO_U + 4], finite, run.actuation, run.umax_plant, rotor_states,
                 per.F_alloc, per.u_app, per.u_plant)
    if k == 0 and rotor_states:
        for i in range(4):
            x[RB_ROTOR + i] = per.u_plant[i]


@kernel(inline=True)
def advance(k, t, dt, n_sub, x, run, per, work, need_f):
    """8. The plant over ``[t, t + dt]`` (``t = k dt``) in ``n_sub`` RK4 substeps with its
    input held, the ground, the new truth (and, with ``need_f``, the specific force at
    ``t + dt``); returns ``DIVERGED`` (past the bounds), ``CRASHED`` or ``OK``."""
    wind = run.wind
    w0 = wind[min(k, wind.shape[0] - 1)]
    w1 = wind[min(k + 1, wind.shape[0] - 1)]
    pc = run.plant
    plant_advance(t, dt, n_sub, x, per.u_plant, run.vehicle, run.disturbance, w0, w1, pc,
                  run.options, work, per.ph, per.rot, per.wa, per.wb)
    hit_ground = ground_contact(x, pc)  # the ground holds the vehicle, or it crashed
    truth_into(x, pc, per.truth, per.state)
    if need_f:
        specific_force_into(t + dt, x, per.u_plant, run.vehicle, run.disturbance, w1, pc,
                            run.options, work, per.state[0], per.state[1], per.state[2],
                            per.truth, T_F)
    status = OK
    if hit_ground or crashed(x, pc):
        status = CRASHED
    if out_of_bounds(x, per.truth, per.state, run.bounds):
        status = DIVERGED
    return status



# -- the controller's side ----------------------------------------------------------------------


@kernel(inline=True)
def measured_output(init, est, per, opts):
    """2. ``y = [P, Theta]`` from the held measurement; with ``init``, the ESO started from it
    (``options.eso_init``); with ``est`` (a controller that flies on the ESO), a channel without
    a valid sample replaced by the ESO's prediction."""
    y, xh, valid = per.y, per.xh, per.valid
    for i in range(6):
        y[i] = per.meas[i]
        per.yv[i] = valid[i]
    if init:
        eso_init_into(y, opts, xh)
    if est:
        for i in range(3):
            if valid[i] == 0.0:
                y[i] = xh[H_X1 + i]
            if valid[3 + i] == 0.0:
                y[3 + i] = xh[H_X4 + i]


@kernel(inline=True)
def navigate(k, init, rigid, run, per, ring, dt):
    """2. The navigation filter at instant ``k`` (``run.nav``; its history in the columns of
    ``ring`` after the sensors' truth): ``y``, the rates and ``imu``'s specific force are its
    estimates, all valid; with ``init``, the ESO started from them."""
    nav_step(k, per.nav, per.meas, per.ss, run.sensors, run.nav, ring, run.model[V_G], dt)
    nav_output(per.nav, per.meas, rigid, per.y, per.rates, per.imu[IMU_F:IMU_F + 3])
    for i in range(6):
        per.yv[i] = 1.0
    if init:
        eso_init_into(per.y, run.options, per.xh)


@kernel(inline=True)
def measured_rates(rigid, per):
    """``[P', Theta']``: the measured velocity and the Euler-angle rates of the measured body
    rates at the attitude ``y`` flies on (the paper's model measures Euler-angle rates)."""
    meas, rates = per.meas, per.rates
    for i in range(3):
        rates[i] = meas[6 + i]
    if rigid:
        euler_rates_into(per.y[3], per.y[4], meas[9], meas[10], meas[11], rates, 3)
    else:
        for i in range(3):
            rates[3 + i] = meas[9 + i]


@kernel(inline=True)
def command(kind, per, law, dt):
    """3. The first half of controller ``kind``'s period: the commanded input into
    ``aux[IO_U:IO_U+4]``; returns whether it is finite."""
    controller_compute(kind, per.y, per.rates, per.xh, per.ref, per.imu, per.cs, law.gains,
                       law.model, law.umax, law.options, dt, per.aux)
    finite = True
    for i in range(4):
        if not math.isfinite(per.aux[IO_U + i]):
            finite = False
    return finite


@kernel(inline=True)
def commit(kind, per, law, dt):
    """5. The second half: the controller's state advances with ``u_app``; its diagnostics
    are read before (signals of the period's start, e.g. zeta) and after (e.g. the deficits)."""
    diagnostics_into(kind, per.cs, per.diag, True)
    controller_commit(kind, per.y, per.u_app, per.cs, law.gains, law.model, law.options, dt,
                      per.aux)
    diagnostics_into(kind, per.cs, per.diag, False)


@kernel(inline=True)
def estimate(per, law, u_applied, dt, work):
    """7. The ESO to ``t + dt`` with ``y``, its validity and the input held: ``u_applied``, or
    the command with ``options.eso_input = "commanded"``."""
    u = u_applied if law.options[O_ESO_APPLIED] != 0 else per.aux[IO_U:IO_U + 4]
    eso_step(per.xh, per.y, per.yv, u, law.model, law.eso, law.options, dt, work)


# -- what a period leaves ----------------------------------------------------------------------


@kernel(inline=True)
def accumulate(acc, t, x, run, per, est, nav_on):
    """6. The streamed metrics of instant ``t`` into ``acc``; the velocity estimate's error is
    the ESO's, else the navigation filter's."""
    hd = wrap_angle(per.state[2] - per.ref[REF_PSI]) * (180.0 / math.pi)
    truth, ref = per.truth, per.ref
    ev2 = -1.0
    if est:
        ev2 = 0.0
        for i in range(3):
            ev2 += (per.xh[H_X2 + i] - truth[6 + i]) ** 2
    elif nav_on:
        ev2 = 0.0
        for i in range(3):
            ev2 += (per.nav[N_V + i] - truth[6 + i]) ** 2
    acc_update(acc, run.metrics, t, truth[0] - ref[REF_P], truth[1] - ref[REF_P + 1],
               truth[2] - ref[REF_P + 2], hd, per.aux[IO_U:IO_U + 4], per.u_app,
               math.acos(min(1.0, max(-1.0, tilt_cosine(x, run.plant)))), ev2)


@kernel(inline=True)
def record(row, k, t, x, run, per, nav_shown):
    """6. The recorded row (``sim.layout``) of instant ``t = k dt``; with ``nav_shown`` (a
    controller that flies on the navigation filter and has no ESO) the estimate columns hold
    the filter's position, velocity, attitude and rates in the ESO's places (``x1, x2, x4,
    x5``; the disturbance estimates ``x3, x6`` zero)."""
    truth, state, ref, aux, pc = per.truth, per.state, per.ref, per.aux, run.plant
    vp = run.vehicle
    row[C_T] = t
    for i in range(3):
        row[C_STATE + i] = truth[i]
        row[C_STATE + 3 + i] = truth[6 + i]
        row[C_STATE + 6 + i] = state[i]
        row[C_STATE + 9 + i] = state[3 + i]
        row[C_REF + i] = ref[REF_P + i]
    row[C_REF + 3] = ref[REF_PSI]
    row[C_ATT_DES] = aux[IO_ATT]
    row[C_ATT_DES + 1] = aux[IO_ATT + 1]
    for i in range(H_SIZE):
        row[C_ESO + i] = per.xh[i]
    if nav_shown:
        for i in range(3):
            row[C_ESO + H_X1 + i] = per.y[i]
            row[C_ESO + H_X2 + i] = per.rates[i]
            row[C_ESO + H_X3 + i] = 0.0
            row[C_ESO + H_X4 + i] = per.y[3 + i]
            row[C_ESO + H_X5 + i] = per.rates[3 + i]
            row[C_ESO + H_X6 + i] = 0.0
    for i in range(4):
        row[C_UCMD + i] = aux[IO_U + i]
        row[C_UAPP + i] = per.u_app[i]
    for i in range(N_DIAG):
        row[C_DIAG + i] = per.diag[i]
    d = per.d
    disturbance_into(t, run.disturbance, d)
    m = vp[V_MASS]
    d2_accel = run.options[O_D2_ACCEL] != 0
    for i in range(3):
        row[C_X3 + i] = d[i] / m
        row[C_X6 + i] = d[3 + i] if d2_accel else d[3 + i] / vp[V_J + i]
    if pc[PC_ROTORS] != 0.0:
        for i in range(4):
            w = x[RB_ROTOR + i]
            row[C_ROTOR + i] = pc[PC_KF] * w * w
            row[C_OMEGA + i] = w
    else:
        rotor_forces_into(per.u_app, row, C_ROTOR)
        for i in range(4):
            row[C_OMEGA + i] = 0.0
    for i in range(6):
        row[C_MEAS + i] = per.meas[i]
    wind = run.wind
    wk = min(k, wind.shape[0] - 1)
    for i in range(3):
        row[C_WIND + i] = wind[wk, i]
    row[C_TILT] = math.acos(min(1.0, max(-1.0, tilt_cosine(x, pc))))
