"""The compiled closed loop: the engine owns time.

Per control period ``k`` (``t_k = k dt``, 400 Hz in the paper):

1. sensors: ``y = [X1, X4]`` from the plant state (perfect measurement in the paper model);
2. reference at ``t_k``;
3. controller, first half: commanded ``u`` from ``y``, the ESO estimate and the reference;
4. actuation: ``u_app = sat(u)`` (eqs. (3)-(4));
5. controller, second half: ``zeta1``, ``zeta2`` and the filters advance with ``u_app``;
6. record the row of instant ``t_k``;
7. ESO: advance to ``t_{k+1}`` with ``y`` and ``u_app`` held;
8. plant: ``n_sub`` classical RK4 substeps over ``[t_k, t_{k+1}]``, ``u_app`` held
   (zero-order hold).

The loop stops early, keeping what it recorded, if the plant state leaves its bounds or the
controller produces a non-finite command (which is then never applied).
"""

from __future__ import annotations

import math

import numpy as np

from quadtrack._jit import kernel
from quadtrack.actuation.saturation import saturate_into
from quadtrack.control.backstepping import (
    AUX_SIZE,
    AUX_U,
    AUX_X4BAR,
    CS_DF,
    CS_DU2,
    CS_SIZE,
    CS_ZETA1,
    CS_ZETA2,
    controller_commit,
    controller_compute,
)
from quadtrack.control.options import O_D2_ACCEL, O_ESO_APPLIED
from quadtrack.disturbance.sinusoid import (
    D_ONSET,
    PH_SIZE,
    phasor_anchor,
    phasor_rotation,
    phasor_value_into,
)
from quadtrack.observer.eso import H_SIZE, eso_init_into, eso_step
from quadtrack.plant.paper import X_SIZE, rk4_plant_step
from quadtrack.reference.trajectory import REF_P, REF_PSI, REF_SIZE, reference_into
from quadtrack.sim.layout import (
    C_ATT_DES,
    C_DF,
    C_DU2,
    C_ESO,
    C_REF,
    C_ROTOR,
    C_STATE,
    C_T,
    C_UAPP,
    C_UCMD,
    C_X3,
    C_X6,
    C_ZETA1,
    C_ZETA2,
)
from quadtrack.sim.status import DIVERGED, NONFINITE_COMMAND, OK
from quadtrack.vehicle.mixer import rotor_forces_into
from quadtrack.vehicle.params import V_J, V_MASS

# Bounds beyond which a run is declared diverged (layout of the ``bounds`` argument).
B_POSITION = 0  # max |P| [m]
B_SPEED = 1  # max |P'| [m/s]
B_RATE = 2  # max |Theta'| [rad/s]
B_SIZE = 3


@kernel(inline=True)
def measure_into(x, y, rates):
    """Perfect sensors of the paper model: ``y = [P, Theta]``, ``rates = [P', Theta']``."""
    for i in range(3):
        y[i] = x[i]
        y[3 + i] = x[6 + i]
        rates[i] = x[3 + i]
        rates[3 + i] = x[9 + i]


@kernel(inline=True)
def _out_of_bounds(x, bounds):
    p2 = 0.0
    v2 = 0.0
    w2 = 0.0
    for i in range(3):
        p2 += x[i] * x[i]
        v2 += x[3 + i] * x[3 + i]
        w2 += x[9 + i] * x[9 + i]
    for i in range(X_SIZE):
        if not math.isfinite(x[i]):
            return True
    return (p2 > bounds[B_POSITION] ** 2 or v2 > bounds[B_SPEED] ** 2
            or w2 > bounds[B_RATE] ** 2)


# Layout of the scratch buffer of closed_loop (see Workspace).
_S_Y = 0
_S_RATES = _S_Y + 6
_S_REF = _S_RATES + 6
_S_XH = _S_REF + REF_SIZE
_S_CS = _S_XH + H_SIZE
_S_AUX = _S_CS + CS_SIZE
_S_UAPP = _S_AUX + AUX_SIZE
_S_ZETA = _S_UAPP + 4
_S_D = _S_ZETA + 6
_S_PH = _S_D + 6
_S_ROT = _S_PH + PH_SIZE
SCRATCH_SIZE = _S_ROT + PH_SIZE


class Workspace:
    """Buffers for one closed loop (kernels never allocate); reusable run after run."""

    __slots__ = ("eso", "plant", "scratch")

    def __init__(self) -> None:
        self.scratch = np.zeros(SCRATCH_SIZE)
        self.plant = np.zeros((6, X_SIZE))
        self.eso = np.zeros((5, H_SIZE))

    def args(self):
        """The trailing arguments of :func:`closed_loop`."""
        return self.scratch, self.plant, self.eso


@kernel
def closed_loop(kind, x, n_steps, dt, n_sub, vp, cvp, umax_plant, umax_model, opts, dp, rp, gp,
                ep, bounds, rec, rec_every, scratch, work_p, work_e):
    """Fly one closed loop for ``n_steps`` control periods (plus the final instant).

    ``x`` (12) is the initial plant state and is left holding the last state reached. Rows are
    written to ``rec`` every ``rec_every`` periods. ``scratch``, ``work_p``, ``work_e`` are the
    buffers of a :class:`Workspace`. Returns ``(status, rows_written, periods_completed)``.
    """
    y = scratch[_S_Y:_S_Y + 6]
    rates = scratch[_S_RATES:_S_RATES + 6]
    ref = scratch[_S_REF:_S_REF + REF_SIZE]
    xh = scratch[_S_XH:_S_XH + H_SIZE]
    cs = scratch[_S_CS:_S_CS + CS_SIZE]
    aux = scratch[_S_AUX:_S_AUX + AUX_SIZE]
    u_app = scratch[_S_UAPP:_S_UAPP + 4]
    zeta = scratch[_S_ZETA:_S_ZETA + 6]
    d = scratch[_S_D:_S_D + 6]
    ph = scratch[_S_PH:_S_PH + PH_SIZE]
    rot = scratch[_S_ROT:_S_ROT + PH_SIZE]
    for i in range(SCRATCH_SIZE):
        scratch[i] = 0.0
    h = dt / n_sub
    phasor_rotation(dp, 0.5 * h, rot)
    eso_applied = opts[O_ESO_APPLIED] != 0
    d2_accel = opts[O_D2_ACCEL] != 0
    m = vp[V_MASS]

    measure_into(x, y, rates)
    eso_init_into(y, opts, xh)
    status = OK
    n_rec = 0
    k = 0
    for k in range(n_steps + 1):
        t = k * dt
        if t + dt >= dp[D_ONSET]:
            phasor_anchor(t, dp, ph)
        measure_into(x, y, rates)
        reference_into(t, rp, ref)
        controller_compute(kind, y, rates, xh, ref, cs, gp, cvp, umax_model, opts, dt, aux)
        u_cmd = aux[AUX_U:AUX_U + 4]
        finite = True
        for i in range(4):
            if not math.isfinite(u_cmd[i]):
                finite = False
        if finite:
            saturate_into(u_cmd, umax_plant, u_app)
        else:
            for i in range(4):
                u_app[i] = 0.0
        for i in range(3):
            zeta[i] = cs[CS_ZETA1 + i]
            zeta[3 + i] = cs[CS_ZETA2 + i]
        controller_commit(kind, y, u_app, cs, gp, cvp, opts, dt, aux)

        if k % rec_every == 0 and n_rec < rec.shape[0]:
            row = rec[n_rec]
            row[C_T] = t
            for i in range(X_SIZE):
                row[C_STATE + i] = x[i]
            for i in range(3):
                row[C_REF + i] = ref[REF_P + i]
            row[C_REF + 3] = ref[REF_PSI]
            row[C_ATT_DES] = aux[AUX_X4BAR]
            row[C_ATT_DES + 1] = aux[AUX_X4BAR + 1]
            for i in range(H_SIZE):
                row[C_ESO + i] = xh[i]
            for i in range(4):
                row[C_UCMD + i] = u_cmd[i]
                row[C_UAPP + i] = u_app[i]
            for i in range(3):
                row[C_DF + i] = cs[CS_DF + i]
                row[C_DU2 + i] = cs[CS_DU2 + i]
                row[C_ZETA1 + i] = zeta[i]
                row[C_ZETA2 + i] = zeta[3 + i]
            phasor_value_into(t, dp, ph, d)
            for i in range(3):
                row[C_X3 + i] = d[i] / m
                row[C_X6 + i] = d[3 + i] if d2_accel else d[3 + i] / vp[V_J + i]
            rotor_forces_into(u_app, row, C_ROTOR)
            n_rec += 1

        if not finite:
            status = NONFINITE_COMMAND
            break
        if k == n_steps:
            break
        eso_step(xh, y, u_app if eso_applied else u_cmd, cvp, ep, opts, dt, work_e)
        for j in range(n_sub):
            rk4_plant_step(t + j * h, h, x, u_app, vp, dp, rot, ph, opts, work_p)
        if _out_of_bounds(x, bounds):
            status = DIVERGED
            k += 1
            break
    return status, n_rec, k
