"""The compiled closed loop: the engine owns time.

The period's steps are the kernels of :mod:`quadtrack.sim.period`, called here in this order.

Per control period ``k`` (``t_k = k dt``, 400 Hz in the paper):

1. sensors: sample what is due from the true state (perfect in the paper model) and hold it;
   for a controller that flies on it, the navigation filter propagates with the IMU and fuses
   what was sampled (:mod:`quadtrack.estimation.ekf`): the controller reads its estimates;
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

from typing import NamedTuple

import numpy as np

from quadtrack._jit import kernel
from quadtrack.analysis.streaming import acc_reset
from quadtrack.control._dispatch import uses_estimate, uses_specific_force
from quadtrack.estimation.ekf import NV_ON, RING_WIDTH
from quadtrack.observer.eso import H_SIZE, WORK_ROWS
from quadtrack.plant.integrate import STATE_SIZE
from quadtrack.plant.integrate import WORK_ROWS as PLANT_WORK_ROWS
from quadtrack.plant.rigid_body import PC_BOX_MAX, PC_BOX_MIN, PC_CRASH_COS, PC_KIND, PLANT_RIGID
from quadtrack.reference.trajectory import reference_into
from quadtrack.sim.period import (
    B_POSITION,
    B_RATE,
    B_SIZE,
    B_SPEED,
    SCRATCH_SIZE,
    accumulate,
    actuate,
    advance,
    command,
    commit,
    estimate,
    law_of,
    measured_output,
    measured_rates,
    navigate,
    period_views,
    record,
    sense,
    start,
    tilt_cosine,
)
from quadtrack.sim.status import CRASH_TEXT, CRASHED, NONFINITE_COMMAND, OK, STATUS_TEXT

__all__ = ["B_POSITION", "B_RATE", "B_SIZE", "B_SPEED", "SCRATCH_SIZE", "Buffers", "RunArrays",
           "buffers", "closed_loop", "crash_reason", "run_message"]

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
    nav: np.ndarray  #: the navigation filter's configuration (``NV_*``)


class Buffers(NamedTuple):
    """Scratch of one closed loop (kernels never allocate); reusable run after run."""

    scratch: np.ndarray  #: ``SCRATCH_SIZE``
    plant: np.ndarray  #: the plant integrator's work rows (``PLANT_WORK_SHAPE``)
    eso: np.ndarray  #: the ESO's work rows (``ESO_WORK_SHAPE``)
    ring: np.ndarray  #: history, ``ring_len`` x ``RING_WIDTH`` (sensors' truth, filter)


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
                   np.zeros((*lead, max(1, ring_len), RING_WIDTH)))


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
    scratch = buf.scratch
    for i in range(SCRATCH_SIZE):
        scratch[i] = 0.0
    per = period_views(scratch)
    law = law_of(run)
    streaming = acc.shape[0] > 0
    recording = rec.shape[0] > 0
    if streaming:
        acc_reset(acc)
    rigid = run.plant[PC_KIND] == PLANT_RIGID
    est = uses_estimate(kind)
    nav_on = run.nav[NV_ON] != 0.0
    need_f = uses_specific_force(kind) or nav_on
    start(x, dt, n_sub, run, per, need_f)
    status = OK
    n_rec = 0
    k = 0
    for k in range(n_steps + 1):
        t = k * dt
        sense(k, t, x, run, per, buf.ring, need_f)  # 1. sensors
        if nav_on:  # the navigation filter
            navigate(k, k == 0, rigid, run, per, buf.ring, dt)
        else:
            measured_output(k == 0, est, per, run.options)
            measured_rates(rigid, per)
        reference_into(t, run.reference, per.ref)  # 2. reference
        finite = command(kind, per, law, dt)  # 3. controller, first half
        actuate(k, x, run, per, finite)  # 4. actuation
        commit(kind, per, law, dt)  # 5. controller, second half
        if streaming:  # 6. record
            accumulate(acc, t, x, run, per, est, nav_on)
        if recording and k % rec_every == 0 and n_rec < rec.shape[0]:
            record(rec[n_rec], k, t, x, run, per, nav_on and not est)
            n_rec += 1
        if not finite:
            status = NONFINITE_COMMAND
            break
        if k == n_steps:
            break
        if est:  # 7. the paper's ESO, for the controllers that fly on it
            estimate(per, law, per.u_app, dt, buf.eso)
        status = advance(k, t, dt, n_sub, x, run, per, buf.plant, need_f)  # 8. plant
        if status != OK:
            k += 1
            break
    return status, n_rec, k
