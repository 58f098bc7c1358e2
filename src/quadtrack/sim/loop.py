"""The compiled closed loop: the engine owns time.

Per control period ``k`` (``t_k = k dt``, 400 Hz in the paper):

1. sensors: sample what is due from the true state (perfect in the paper model) and hold it;
2. reference at ``t_k``;
3. controller, first half: commanded ``u`` from the measurement, the ESO estimate and the
   reference (a channel without a valid measurement is replaced by the ESO's prediction); the
   controllers that read the accelerometer (INDI) also get the input the rotors deliver now:
   eq. (1) of ``k_f Omega^2`` (nominal ``k_f``) with rotor states, else the last period's
   applied input;
4. actuation: per-channel ``u_app = sat(u)`` (eqs. (3)-(4)), or rotor allocation within
   ``[0, Fmax]`` with ``u_app`` = eq. (1) of the allocated forces;
5. controller, second half: ``zeta1``, ``zeta2`` and the filters advance with ``u_app``;
6. record the row of instant ``t_k``;
7. ESO: advance to ``t_{k+1}`` with the measurement and ``u_app`` held (only for the
   controllers that fly on it; the ``est_*`` columns of the others keep the initial estimate);
8. plant: ``n_sub`` classical RK4 substeps over ``[t_k, t_{k+1}]`` with its input held
   (zero-order hold): ``u_app``, or the rotor speed commands; then, for the controllers that
   read it, the specific force at ``t_{k+1}`` (the accelerometer's truth; at ``t_0`` the
   vehicle is taken as held at rest, ``R' g e3``).

The loop stops early, keeping what it recorded, if the plant state leaves its bounds, the vehicle
crashes (tilt past ``plant.crash_tilt_deg``, out of its box, into the ground plane faster than
1 m/s; slower, the ground holds it), or the controller produces a non-finite command (which is
then never applied).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from quadtrack._jit import kernel
from quadtrack._math import body_from_world, wrap_angle
from quadtrack.actuation.actuate import actuate_into
from quadtrack.actuation.rotors import AC_KF
from quadtrack.analysis.streaming import acc_reset, acc_update
from quadtrack.control.backstepping import AUX_U, AUX_X4BAR
from quadtrack.control.options import O_D2_ACCEL, O_ESO_APPLIED
from quadtrack.control.registry import (
    AUX_SIZE,
    CS_SIZE,
    IMU_F,
    IMU_SIZE,
    IMU_U,
    controller_commit,
    controller_compute,
    diagnostics_into,
    uses_estimate,
    uses_specific_force,
)
from quadtrack.disturbance.sinusoid import PH_SIZE, disturbance_into, phasor_rotation
from quadtrack.observer.eso import H_SIZE, H_X1, H_X2, H_X4, WORK_ROWS, eso_init_into, eso_step
from quadtrack.plant.integrate import (
    STATE_SIZE,
    plant_advance,
    specific_force_into,
)
from quadtrack.plant.integrate import WORK_ROWS as PLANT_WORK_ROWS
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
from quadtrack.reference.trajectory import REF_P, REF_PSI, REF_SIZE, reference_into
from quadtrack.sensors.model import (
    N_CH,
    SS_SIZE,
    T_F,
    TRUTH_SIZE,
    sensors_init,
    sensors_update,
)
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
from quadtrack.sim.status import (
    CRASH_TEXT,
    CRASHED,
    DIVERGED,
    NONFINITE_COMMAND,
    OK,
    STATUS_TEXT,
)
from quadtrack.vehicle.mixer import inputs_from_forces, rotor_forces_into
from quadtrack.vehicle.params import V_G, V_J, V_MASS

# Bounds beyond which a run is declared diverged (layout of the ``bounds`` argument).
B_POSITION = 0  # max |P| [m]
B_SPEED = 1  # max |P'| [m/s]
B_RATE = 2  # max |Theta'| [rad/s]
B_SIZE = 3

# Layout of the scratch buffer of closed_loop (see Workspace).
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
SCRATCH_SIZE = _S_IMU + IMU_SIZE


class RunArrays(NamedTuple):
    """The constant arrays of one closed loop, built by :func:`quadtrack.sim.engine.pack`.

    Each is a flat float64 array in its owner's packed layout unless said otherwise.
    """

    vehicle: np.ndarray  #: the true plant's vehicle (``V_*``)
    model: np.ndarray  #: the controller's nominal vehicle (``V_*``)
    umax_plant: np.ndarray  #: the plant's input limits (4)
    umax_model: np.ndarray  #: the controller's model of them (4)
    options: np.ndarray  #: PaperOptions (``O_*``)
    disturbance: np.ndarray  #: disturbance (60) (``D_*``)
    reference: np.ndarray  #: trajectory (``R_*`` / ``RP_*``)
    gains: np.ndarray  #: the controller's packed gains
    eso: np.ndarray  #: ESO bandwidths
    bounds: np.ndarray  #: divergence bounds (``B_*``)
    plant: np.ndarray  #: plant configuration (``PC_*``)
    actuation: np.ndarray  #: actuation configuration
    sensors: np.ndarray  #: sensor configuration (``SC_*``)
    faults: np.ndarray  #: sensor faults (rows of ``F_COLS``), 2-D
    noise: np.ndarray  #: standard-normal draws (``n_steps + 1`` x ``N_CH``), 2-D
    wind: np.ndarray  #: wind velocity per instant (rows x 3), 2-D
    metrics: np.ndarray  #: metric settings of the streamed accumulator (``MS_*``)


class Buffers(NamedTuple):
    """Scratch of one closed loop (kernels never allocate); reusable run after run."""

    scratch: np.ndarray  #: ``SCRATCH_SIZE``
    plant: np.ndarray  #: the plant integrator's work rows (``PLANT_WORK_SHAPE``)
    eso: np.ndarray  #: the ESO's work rows (``ESO_WORK_SHAPE``)
    ring: np.ndarray  #: sensor history, ``ring_len`` x ``TRUTH_SIZE``


#: Shapes of the work buffers, declared once.
PLANT_WORK_SHAPE = (PLANT_WORK_ROWS, STATE_SIZE)
ESO_WORK_SHAPE = (WORK_ROWS, H_SIZE)


def buffers(ring_len: int = 1, runs: int | None = None) -> Buffers:
    """Fresh :class:`Buffers` for one run, or stacked for ``runs`` runs (a leading axis).

    Parameters
    ----------
    ring_len : int
        Rows of the sensor history (longest sensor latency in control periods, plus one).
    runs : int, optional
        Stack that many (for the batch engine).
    """
    lead = () if runs is None else (runs,)
    return Buffers(np.zeros((*lead, SCRATCH_SIZE)), np.zeros((*lead, *PLANT_WORK_SHAPE)),
                   np.zeros((*lead, *ESO_WORK_SHAPE)),
                   np.zeros((*lead, max(1, ring_len), TRUTH_SIZE)))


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
def _out_of_bounds(x, truth, state, bounds):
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
def _crashed(x, pc):
    out = tilt_cosine(x, pc) < pc[PC_CRASH_COS]
    for i in range(3):
        if x[i] < pc[PC_BOX_MIN + i] or x[i] > pc[PC_BOX_MAX + i]:
            out = True
    return out


def crash_reason(x: np.ndarray, pc: np.ndarray) -> str:
    """Why a run that stopped as crashed did: ``"tilt"`` (past ``plant.crash_tilt_deg``),
    ``"box"`` (out of its bounding box) or ``"ground"`` (an impact), from its last state."""
    if tilt_cosine(x, pc) < pc[PC_CRASH_COS]:
        return "tilt"
    if any(x[i] < pc[PC_BOX_MIN + i] or x[i] > pc[PC_BOX_MAX + i] for i in range(3)):
        return "box"
    return "ground"


def run_message(status: int, x: np.ndarray, pc: np.ndarray) -> str:
    """The one-line message of a run that ended with ``status`` in state ``x``."""
    if status == CRASHED:
        return CRASH_TEXT[crash_reason(x, pc)]
    return STATUS_TEXT[status]


@kernel
def closed_loop(kind, x, n_steps, dt, n_sub, run, acc, rec, rec_every, buf):
    """Fly one closed loop of controller ``kind`` for ``n_steps`` control periods of ``dt``
    (plus the final instant), the plant in ``n_sub`` RK4 substeps each.

    ``x`` (``STATE_SIZE``) is the initial plant state and is left holding the last state
    reached. ``run`` is a :class:`RunArrays`, ``buf`` a :class:`Buffers`. Metrics of every
    instant are folded into ``acc`` (``ACC_SIZE``; skipped when empty). Rows are written to
    ``rec`` every ``rec_every`` periods. Returns ``(status, rows_written, periods_completed)``.
    """
    vp, cvp, umax_plant, umax_model = run.vehicle, run.model, run.umax_plant, run.umax_model
    opts, dp, rp, gp, ep = run.options, run.disturbance, run.reference, run.gains, run.eso
    bounds, pc, ac, sc, faults = run.bounds, run.plant, run.actuation, run.sensors, run.faults
    noise, wind, ms = run.noise, run.wind, run.metrics
    scratch, work_p, work_e, ring = buf.scratch, buf.plant, buf.eso, buf.ring
    y = scratch[_S_Y:_S_Y + 6]
    rates = scratch[_S_RATES:_S_RATES + 6]
    ref = scratch[_S_REF:_S_REF + REF_SIZE]
    xh = scratch[_S_XH:_S_XH + H_SIZE]
    cs = scratch[_S_CS:_S_CS + CS_SIZE]
    aux = scratch[_S_AUX:_S_AUX + AUX_SIZE]
    u_app = scratch[_S_UAPP:_S_UAPP + 4]
    u_plant = scratch[_S_UPLANT:_S_UPLANT + 4]
    F_alloc = scratch[_S_FALLOC:_S_FALLOC + 4]
    diag = scratch[_S_DIAG:_S_DIAG + N_DIAG]
    d = scratch[_S_D:_S_D + 6]
    ph = scratch[_S_PH:_S_PH + PH_SIZE]
    rot = scratch[_S_ROT:_S_ROT + PH_SIZE]
    truth = scratch[_S_TRUTH:_S_TRUTH + TRUTH_SIZE]
    meas = scratch[_S_MEAS:_S_MEAS + N_CH]
    valid = scratch[_S_VALID:_S_VALID + N_CH]
    ss = scratch[_S_SS:_S_SS + SS_SIZE]
    wa = scratch[_S_WA:_S_WA + 3]
    wb = scratch[_S_WB:_S_WB + 3]
    state = scratch[_S_STATE:_S_STATE + 6]
    imu = scratch[_S_IMU:_S_IMU + IMU_SIZE]
    for i in range(SCRATCH_SIZE):
        scratch[i] = 0.0
    sensors_init(ss)
    streaming = acc.shape[0] > 0
    recording = rec.shape[0] > 0
    if streaming:
        acc_reset(acc)
    ring_len = ring.shape[0]
    eso_applied = opts[O_ESO_APPLIED] != 0
    d2_accel = opts[O_D2_ACCEL] != 0
    rigid = pc[PC_KIND] == PLANT_RIGID
    rotor_states = pc[PC_ROTORS] != 0.0
    m = vp[V_MASS]
    valid_y = valid[0:6]
    est = uses_estimate(kind)
    need_f = uses_specific_force(kind)

    phasor_rotation(dp, 0.5 * dt / n_sub, rot)  # constant over the run
    truth_into(x, pc, truth, state)  # afterwards kept current by the end of every period
    if need_f:
        at_rest_specific_force(truth, vp[V_G])
    status = OK
    n_rec = 0
    k = 0
    for k in range(n_steps + 1):
        t = k * dt
        # 1. sensors
        row_now = k % ring_len
        for i in range(TRUTH_SIZE):
            ring[row_now, i] = truth[i]
        sensors_update(k, t, ring, ring_len, sc, noise, faults, ss, meas, valid)
        for i in range(6):
            y[i] = meas[i]
            rates[i] = meas[6 + i] if i < 3 else 0.0
        if k == 0:
            eso_init_into(y, opts, xh)
        if est:
            for i in range(3):
                if valid[i] == 0.0:
                    y[i] = xh[H_X1 + i]
                if valid[3 + i] == 0.0:
                    y[3 + i] = xh[H_X4 + i]
        if rigid:
            euler_rates_into(y[3], y[4], meas[9], meas[10], meas[11], rates, 3)
        else:
            for i in range(3):
                rates[3 + i] = meas[9 + i]
        if need_f:
            for i in range(3):
                imu[IMU_F + i] = meas[T_F + i]
            delivered_input_into(x, pc, ac, u_app, imu)
        # 2-3. reference, controller
        reference_into(t, rp, ref)
        controller_compute(kind, y, rates, xh, ref, imu, cs, gp, cvp, umax_model, opts, dt,
                           aux)
        u_cmd = aux[AUX_U:AUX_U + 4]
        finite = True
        for i in range(4):
            if not math.isfinite(u_cmd[i]):
                finite = False
        # 4. actuation
        actuate_into(u_cmd, finite, ac, umax_plant, rotor_states, F_alloc, u_app, u_plant)
        if k == 0 and rotor_states:  # motors start spinning at the first command
            for i in range(4):
                x[RB_ROTOR + i] = u_plant[i]
        diagnostics_into(kind, cs, diag, True)
        # 5. controller, second half
        controller_commit(kind, y, u_app, cs, gp, cvp, opts, dt, aux)
        diagnostics_into(kind, cs, diag, False)

        # 6. record
        if streaming:
            hd = wrap_angle(state[2] - ref[REF_PSI]) * (180.0 / math.pi)
            ev2 = -1.0
            if est:
                ev2 = 0.0
                for i in range(3):
                    ev2 += (xh[H_X2 + i] - truth[6 + i]) ** 2
            acc_update(acc, ms, t, truth[0] - ref[REF_P], truth[1] - ref[REF_P + 1],
                       truth[2] - ref[REF_P + 2], hd, u_cmd, u_app,
                       math.acos(min(1.0, max(-1.0, tilt_cosine(x, pc)))), ev2)
        if recording and k % rec_every == 0 and n_rec < rec.shape[0]:
            row = rec[n_rec]
            row[C_T] = t
            for i in range(3):
                row[C_STATE + i] = truth[i]
                row[C_STATE + 3 + i] = truth[6 + i]
                row[C_STATE + 6 + i] = state[i]
                row[C_STATE + 9 + i] = state[3 + i]
                row[C_REF + i] = ref[REF_P + i]
            row[C_REF + 3] = ref[REF_PSI]
            row[C_ATT_DES] = aux[AUX_X4BAR]
            row[C_ATT_DES + 1] = aux[AUX_X4BAR + 1]
            for i in range(H_SIZE):
                row[C_ESO + i] = xh[i]
            for i in range(4):
                row[C_UCMD + i] = u_cmd[i]
                row[C_UAPP + i] = u_app[i]
            for i in range(N_DIAG):
                row[C_DIAG + i] = diag[i]
            disturbance_into(t, dp, d)
            for i in range(3):
                row[C_X3 + i] = d[i] / m
                row[C_X6 + i] = d[3 + i] if d2_accel else d[3 + i] / vp[V_J + i]
            if rotor_states:
                for i in range(4):
                    w = x[RB_ROTOR + i]
                    row[C_ROTOR + i] = pc[PC_KF] * w * w
                    row[C_OMEGA + i] = w
            else:
                rotor_forces_into(u_app, row, C_ROTOR)
                for i in range(4):
                    row[C_OMEGA + i] = 0.0
            for i in range(6):
                row[C_MEAS + i] = meas[i]
            wk = min(k, wind.shape[0] - 1)
            for i in range(3):
                row[C_WIND + i] = wind[wk, i]
            row[C_TILT] = math.acos(min(1.0, max(-1.0, tilt_cosine(x, pc))))
            n_rec += 1

        if not finite:
            status = NONFINITE_COMMAND
            break
        if k == n_steps:
            break
        # 7. observer, 8. plant
        if est:  # the paper's ESO, for the controllers that fly on it
            eso_step(xh, y, valid_y, u_app if eso_applied else u_cmd, cvp, ep, opts, dt, work_e)
        w0 = wind[min(k, wind.shape[0] - 1)]
        w1 = wind[min(k + 1, wind.shape[0] - 1)]
        plant_advance(t, dt, n_sub, x, u_plant, vp, dp, w0, w1, pc, opts, work_p, ph, rot, wa, wb)
        hit_ground = ground_contact(x, pc)  # the ground holds the vehicle, or it crashed
        truth_into(x, pc, truth, state)
        if need_f:
            specific_force_into(t + dt, x, u_plant, vp, dp, w1, pc, opts, work_p, state[0],
                                state[1], state[2], truth, T_F)
        if _out_of_bounds(x, truth, state, bounds):
            status = DIVERGED
            k += 1
            break
        if hit_ground or _crashed(x, pc):
            status = CRASHED
            k += 1
            break
    return status, n_rec, k
