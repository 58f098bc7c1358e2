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

Every other block is the engine's own period kernel (:mod:`quadtrack.sim.period`: ``sense``,
``measured_rates``, the reference, then ``actuate``, ``record``, ``advance``), in two compiled
calls per period around the controller, so a :class:`~quadtrack.FlightController` flown here
reproduces :func:`quadtrack.simulate` exactly (a test). It is slower: about 20-40 µs per period
plus the controller's own cost (``benchmarks/bench_python_controller.py``). Every period is recorded
(``simulation.record_every`` is not used); the ESO estimate columns and the diagnostic block
(``diag_0..11``) are zero.
"""

from __future__ import annotations

import inspect
import time
from typing import Any

import numpy as np

from quadtrack._jit import kernel
from quadtrack.control.spec import IO_ATT, IO_U
from quadtrack.errors import InputError
from quadtrack.plant.integrate import STATE_SIZE
from quadtrack.plant.rigid_body import PC_KIND, PLANT_RIGID
from quadtrack.reference.trajectory import (
    REF_A,
    REF_J,
    REF_P,
    REF_PSI,
    REF_PSIDOT,
    REF_V,
    ReferenceSample,
    reference_into,
)
from quadtrack.scenario.paper import Scenario
from quadtrack.sensors.model import T_F
from quadtrack.sim.engine import finish, pack
from quadtrack.sim.layout import N_COLUMNS, controller_columns, controller_units
from quadtrack.sim.loop import run_message
from quadtrack.sim.period import (
    actuate,
    advance,
    measured_output,
    measured_rates,
    period_views,
    record,
    sense,
    start,
)
from quadtrack.sim.result import SimResult
from quadtrack.sim.status import NONFINITE_COMMAND, OK, STATUS_NAMES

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
    packed = pack(scenario, "BSC", recorded_rows=sim.n_steps + 1)
    n, dt, n_sub = packed.n_steps, packed.dt, packed.substeps
    run, buf = packed.arrays(), packed.workspace()
    per = period_views.py_func(buf.scratch)  # the same views, as arrays
    x = packed.x0.copy()
    rec = np.zeros((n + 1, N_COLUMNS))
    all_meas = measurements == "all"
    if hasattr(controller, "reset"):
        controller.reset()
    params = inspect.signature(controller.step).parameters.values()
    takes_sf = all_meas and any(p.name == "specific_force" or p.kind is p.VAR_KEYWORD
                                for p in params)
    meas, rates, ref, aux = per.meas, per.rates, per.ref, per.aux
    begin_flight(x, dt, n_sub, run, buf, takes_sf)
    status, k = OK, 0
    t_wall = time.perf_counter()
    for k in range(n + 1):
        t = k * dt
        open_period(k, t, x, run, buf)
        reference = ReferenceSample({
            "position": ref[REF_P:REF_P + 3].copy(), "velocity": ref[REF_V:REF_V + 3].copy(),
            "acceleration": ref[REF_A:REF_A + 3].copy(), "jerk": ref[REF_J:REF_J + 3].copy(),
            "heading": float(ref[REF_PSI]), "heading_rate": float(ref[REF_PSIDOT])})
        kw = ({"velocity": meas[6:9].copy(), "angular_rate": rates[3:6].copy()}
              if all_meas else {})
        if takes_sf:
            kw["specific_force"] = meas[T_F:T_F + 3].copy()
        valid = per.valid
        out = controller.step(t, meas[0:3].copy() if valid[0] else None,
                              meas[3:6].copy() if valid[3] else None, reference, **kw)
        try:
            aux[IO_U:IO_U + 4] = np.array(getattr(out, "u", out), dtype=float).reshape(4)
        except (TypeError, ValueError):
            raise InputError("controller.step", type(out).__name__, f"returned {out!r:.80} at "
                             f"t = {t:g} s; it must return u1..u4, four numbers [N]") from None
        att_des = getattr(out, "desired_attitude", None)
        aux[IO_ATT:IO_ATT + 2] = 0.0 if att_des is None else np.asarray(att_des)[0:2]
        finite = bool(np.all(np.isfinite(aux[IO_U:IO_U + 4])))
        status = close_period(k, t, dt, n_sub, k == n, finite, x, run, buf, rec[k], takes_sf)
        if finite:
            controller.apply(per.u_app.copy())
        if status != OK or k == n:
            break
    n_rec = k + 1
    if status != OK and status != NONFINITE_COMMAND:
        k += 1  # the period that ended the flight was completed
    wall = time.perf_counter() - t_wall
    nx = STATE_SIZE if scenario.plant.model == "rigid_body" else 12
    return finish(SimResult(controller=f"{name} (Python)", scenario=scenario,
                            data=rec[:n_rec].copy(), status=STATUS_NAMES[status],
                            message=run_message(status, x, run.plant), periods=k, wall_time_s=wall,
                            final_state=x[:nx].copy(), columns=controller_columns(()),
                            units=controller_units(())))


@kernel
def begin_flight(x, dt, n_sub, run, buf, need_f):
    """Before the first period (:func:`quadtrack.sim.period.start` on ``buf``'s views)."""
    start(x, dt, n_sub, run, period_views(buf.scratch), need_f)


@kernel
def open_period(k, t, x, run, buf):
    """A period up to the controller: sensors, measured output and rates, the reference."""
    per = period_views(buf.scratch)
    sense(k, t, x, run, per, buf.ring, False)
    measured_output(False, False, per, run.options)
    measured_rates(run.plant[PC_KIND] == PLANT_RIGID, per)
    reference_into(t, run.reference, per.ref)


@kernel
def close_period(k, t, dt, n_sub, last, finite, x, run, buf, row, need_f):
    """A period after the controller: actuation of ``aux[IO_U:IO_U+4]``, the row, and
    (unless it is the ``last`` or the command is not finite) the plant; returns a status."""
    per = period_views(buf.scratch)
    actuate(k, x, run, per, finite)
    record(row, k, t, x, run, per, False)
    if not finite:
        return NONFINITE_COMMAND
    if last:
        return OK
    return advance(k, t, dt, n_sub, x, run, per, buf.plant, need_f)
