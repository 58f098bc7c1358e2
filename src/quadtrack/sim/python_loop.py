"""Fly a controller written in plain Python through the same scenarios, sensors and metrics.

:func:`simulate_python` runs the engine's period loop from Python around any object with the
:class:`~quadtrack.FlightController` protocol:

``step(t, position, attitude, reference, *, velocity=None, angular_rate=None)``
    returns the commanded ``u1..u4`` [N] (an array, or an object with a ``u`` attribute such as
    :class:`~quadtrack.Command`); ``position`` / ``attitude`` are ``None`` when that sensor gave
    no sample, ``reference`` is a mapping (``position``, ``velocity``, ``acceleration``,
    ``jerk``, ``heading``, ``heading_rate``), ``velocity`` and ``angular_rate`` (Euler-angle
    rates) are the measured ones; a ``step`` that takes a ``specific_force`` keyword also gets
    the accelerometer's body-frame specific force [m/s^2];
``apply(u_applied)``
    is told what the actuation applied (INDI through :class:`~quadtrack.FlightController`
    reads it as the delivered input: on a plant with rotor states the compiled engine gives it
    the rotor speeds instead, so only there the two differ);
``reset()`` (optional)
    is called before the flight.

Every other block is the compiled engine's own kernel, called once per period in the engine's
order (sensors, reference, controller, actuation, record, plant with its RK4 substeps, ground,
bounds), so a :class:`~quadtrack.FlightController` flown here reproduces
:func:`quadtrack.simulate` exactly (a test). It is slower: about 20 µs per period plus the
controller's own cost (``benchmarks/bench_python_controller.py``). Every period is recorded
(``simulation.record_every`` is not used); the ESO estimate columns and the diagnostic block
(``diag_0..11``) are zero.
"""

from __future__ import annotations

import inspect
import math
import time
from typing import Any

import numpy as np

from quadtrack.actuation.actuate import actuate_into
from quadtrack.disturbance.sinusoid import PH_SIZE, disturbance_into, phasor_rotation
from quadtrack.errors import InputError
from quadtrack.plant.integrate import STATE_SIZE, plant_advance, specific_force_into
from quadtrack.plant.rigid_body import (
    PC_KF,
    PC_KIND,
    PC_ROTORS,
    PLANT_RIGID,
    RB_ROTOR,
    euler_rates_into,
    ground_contact,
)
from quadtrack.reference.trajectory import (
    REF_A,
    REF_J,
    REF_P,
    REF_PSI,
    REF_PSIDOT,
    REF_SIZE,
    REF_V,
    ReferenceSample,
    reference_into,
)
from quadtrack.scenario.paper import Scenario
from quadtrack.sensors.model import (
    N_CH,
    SS_SIZE,
    T_F,
    TRUTH_SIZE,
    sensors_init,
    sensors_update,
)
from quadtrack.sim.engine import finish, pack
from quadtrack.sim.layout import (
    C_ATT_DES,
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
    N_COLUMNS,
    controller_columns,
    controller_units,
)
from quadtrack.sim.loop import (
    PLANT_WORK_SHAPE,
    _crashed,
    _out_of_bounds,
    at_rest_specific_force,
    run_message,
    tilt_cosine,
    truth_into,
)
from quadtrack.sim.result import SimResult
from quadtrack.sim.status import CRASHED, DIVERGED, NONFINITE_COMMAND, OK, STATUS_NAMES
from quadtrack.vehicle.mixer import rotor_forces_into
from quadtrack.vehicle.params import V_G, V_J, V_MASS

__all__ = ["simulate_python"]


def simulate_python(scenario: Scenario, controller: Any, *, name: str = "python",
                    measurements: str = "all") -> SimResult:
    """Fly ``controller`` (a Python object with the FlightController protocol) through
    ``scenario``.

    Parameters
    ----------
    scenario : Scenario
    controller : object
        ``step`` / ``apply`` (and optionally ``reset``), see the module docstring.
    name : str
        Its label in the result (``"<name> (Python)"``).
    measurements : {"all", "output"}
        ``"output"`` hands it position and attitude only; ``"all"`` velocity and angular rate
        too.

    Returns
    -------
    SimResult
    """
    if not (hasattr(controller, "step") and hasattr(controller, "apply")):
        raise InputError("controller", type(controller).__name__,
                         "needs step(t, position, attitude, reference, ...) and apply(u)")
    if measurements not in ("all", "output"):
        raise InputError("measurements", measurements, "must be 'all' or 'output'")
    sim = scenario.simulation
    # every block but the controller (BSC's gains are packed and unused)
    run = pack(scenario, "BSC", recorded_rows=sim.n_steps + 1)
    n, dt, n_sub = run.n_steps, run.dt, run.substeps
    vp, pc, ac, sc, dp, rp = run.vehicle, run.plant, run.actuation, run.sensors, \
        run.disturbance, run.reference
    x = run.x0.copy()
    ring = np.zeros((run.ring_len, TRUTH_SIZE))
    ss = np.zeros(SS_SIZE)
    meas = np.zeros(N_CH)
    valid = np.zeros(N_CH)
    truth = np.zeros(TRUTH_SIZE)
    state = np.zeros(6)
    ref = np.zeros(REF_SIZE)
    rates = np.zeros(6)
    u_app = np.zeros(4)
    u_plant = np.zeros(4)
    F_alloc = np.zeros(4)
    d = np.zeros(6)
    work_p = np.zeros(PLANT_WORK_SHAPE)
    ph, rot = np.zeros(PH_SIZE), np.zeros(PH_SIZE)
    wa, wb = np.zeros(3), np.zeros(3)
    rec = np.zeros((n + 1, N_COLUMNS))
    wind = run.wind
    rigid = pc[PC_KIND] == PLANT_RIGID
    rotor_states = pc[PC_ROTORS] != 0.0
    m = vp[V_MASS]
    d2_accel = scenario.options.d2 == "angular_acceleration"
    all_meas = measurements == "all"
    if hasattr(controller, "reset"):
        controller.reset()
    sensors_init(ss)
    phasor_rotation(dp, 0.5 * dt / n_sub, rot)
    truth_into(x, pc, truth, state)
    params = inspect.signature(controller.step).parameters.values()
    takes_sf = all_meas and any(p.name == "specific_force" or p.kind is p.VAR_KEYWORD
                                for p in params)
    if takes_sf:
        at_rest_specific_force(truth, vp[V_G])
    status, n_rec, k = OK, 0, 0
    t_wall = time.perf_counter()
    for k in range(n + 1):
        t = k * dt
        ring[k % run.ring_len] = truth
        sensors_update(k, t, ring, run.ring_len, sc, run.noise, run.faults, ss, meas, valid)
        if rigid:
            euler_rates_into(meas[3], meas[4], meas[9], meas[10], meas[11], rates, 3)
        else:
            rates[3:6] = meas[9:12]
        reference_into(t, rp, ref)
        reference = ReferenceSample({
            "position": ref[REF_P:REF_P + 3].copy(), "velocity": ref[REF_V:REF_V + 3].copy(),
            "acceleration": ref[REF_A:REF_A + 3].copy(), "jerk": ref[REF_J:REF_J + 3].copy(),
            "heading": float(ref[REF_PSI]), "heading_rate": float(ref[REF_PSIDOT])})
        kw = ({"velocity": meas[6:9].copy(), "angular_rate": rates[3:6].copy()}
              if all_meas else {})
        if takes_sf:
            kw["specific_force"] = meas[T_F:T_F + 3].copy()
        out = controller.step(t, meas[0:3].copy() if valid[0] else None,
                              meas[3:6].copy() if valid[3] else None, reference, **kw)
        try:
            u_cmd = np.array(getattr(out, "u", out), dtype=float).reshape(4)
        except (TypeError, ValueError):
            raise InputError("controller.step", type(out).__name__, f"returned {out!r:.80} at "
                             f"t = {t:g} s; it must return u1..u4, four numbers [N]") from None
        finite = bool(np.all(np.isfinite(u_cmd)))
        actuate_into(u_cmd, finite, ac, run.umax_plant, rotor_states, F_alloc, u_app, u_plant)
        if k == 0 and rotor_states:
            x[RB_ROTOR:RB_ROTOR + 4] = u_plant
        if finite:
            controller.apply(u_app.copy())
        row = rec[n_rec]
        row[C_T] = t
        row[C_STATE:C_STATE + 3] = truth[0:3]
        row[C_STATE + 3:C_STATE + 6] = truth[6:9]
        row[C_STATE + 6:C_STATE + 12] = state
        row[C_REF:C_REF + 3] = ref[REF_P:REF_P + 3]
        row[C_REF + 3] = ref[REF_PSI]
        att_des = getattr(out, "desired_attitude", None)
        if att_des is not None:
            row[C_ATT_DES:C_ATT_DES + 2] = np.asarray(att_des)[0:2]
        row[C_UCMD:C_UCMD + 4] = u_cmd
        row[C_UAPP:C_UAPP + 4] = u_app
        disturbance_into(t, dp, d)
        row[C_X3:C_X3 + 3] = d[0:3] / m
        row[C_X6:C_X6 + 3] = d[3:6] if d2_accel else d[3:6] / vp[V_J:V_J + 3]
        if rotor_states:
            w = x[RB_ROTOR:RB_ROTOR + 4]
            row[C_ROTOR:C_ROTOR + 4] = pc[PC_KF] * w * w
            row[C_OMEGA:C_OMEGA + 4] = w
        else:
            rotor_forces_into(u_app, row, C_ROTOR)
        row[C_MEAS:C_MEAS + 6] = meas[0:6]
        row[C_WIND:C_WIND + 3] = wind[min(k, wind.shape[0] - 1)]
        row[C_TILT] = math.acos(min(1.0, max(-1.0, tilt_cosine(x, pc))))
        n_rec += 1
        if not finite:
            status = NONFINITE_COMMAND
            break
        if k == n:
            break
        w0 = wind[min(k, wind.shape[0] - 1)]
        w1 = wind[min(k + 1, wind.shape[0] - 1)]
        plant_advance(t, dt, n_sub, x, u_plant, vp, dp, w0, w1, pc, run.options, work_p, ph,
                      rot, wa, wb)
        hit = ground_contact(x, pc)
        truth_into(x, pc, truth, state)
        if takes_sf:
            specific_force_into(t + dt, x, u_plant, vp, dp, w1, pc, run.options, work_p,
                                state[0], state[1], state[2], truth, T_F)
        if _out_of_bounds(x, truth, state, run.bounds):
            status, k = DIVERGED, k + 1
            break
        if hit or _crashed(x, pc):
            status, k = CRASHED, k + 1
            break
    wall = time.perf_counter() - t_wall
    nx = STATE_SIZE if scenario.plant.model == "rigid_body" else 12
    return finish(SimResult(controller=f"{name} (Python)", scenario=scenario,
                            data=rec[:n_rec].copy(), status=STATUS_NAMES[status],
                            message=run_message(status, x, pc), periods=k, wall_time_s=wall,
                            final_state=x[:nx].copy(), columns=controller_columns(()),
                            units=controller_units(())))
