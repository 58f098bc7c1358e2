"""``simulate``: fly one controller through one scenario and return a :class:`SimResult`."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from quadtrack import _validate as v
from quadtrack.actuation.saturation import input_limits
from quadtrack.control.backstepping import CONTROLLER_NAMES
from quadtrack.scenario.paper import Scenario
from quadtrack.sim.layout import N_COLUMNS
from quadtrack.sim.loop import B_SIZE, Workspace, closed_loop
from quadtrack.sim.result import SimResult
from quadtrack.sim.status import STATUS_NAMES, STATUS_TEXT

__all__ = ["PackedRun", "pack", "simulate"]


@dataclass(frozen=True)
class PackedRun:
    """The flat arrays the compiled loop reads, built once from a scenario and a controller."""

    kind: int
    x0: np.ndarray
    n_steps: int
    dt: float
    substeps: int
    vehicle: np.ndarray
    model: np.ndarray
    umax_plant: np.ndarray
    umax_model: np.ndarray
    options: np.ndarray
    disturbance: np.ndarray
    reference: np.ndarray
    gains: np.ndarray
    eso: np.ndarray
    bounds: np.ndarray

    def args(self, x: np.ndarray):
        """Positional arguments of :func:`~quadtrack.sim.loop.closed_loop` before ``rec``."""
        return (self.kind, x, self.n_steps, self.dt, self.substeps, self.vehicle, self.model,
                self.umax_plant, self.umax_model, self.options, self.disturbance,
                self.reference, self.gains, self.eso, self.bounds)


def pack(scenario: Scenario, controller: str) -> PackedRun:
    """Flatten a scenario into the arrays of the compiled loop.

    Parameters
    ----------
    scenario : Scenario
    controller : {"RAS-BSC", "RA-BSC", "BSC"}
    """
    v.choice("controller", controller, CONTROLLER_NAMES)
    sim = scenario.simulation
    bounds = np.empty(B_SIZE)
    bounds[:] = (sim.max_position, sim.max_speed, sim.max_rate)
    return PackedRun(
        kind=CONTROLLER_NAMES.index(controller),
        x0=np.array(scenario.initial.state(), dtype=float),
        n_steps=sim.n_steps,
        dt=sim.dt,
        substeps=sim.substeps,
        vehicle=scenario.vehicle.pack(),
        model=scenario.model.pack(),
        umax_plant=input_limits(scenario.vehicle, scenario.options),
        umax_model=input_limits(scenario.model, scenario.options),
        options=scenario.options.pack(),
        disturbance=scenario.disturbance.pack(),
        reference=scenario.trajectory.pack(),
        gains=scenario.gains.pack(),
        eso=scenario.eso.pack(),
        bounds=bounds,
    )


def simulate(scenario: Scenario | None = None, controller: str = "RAS-BSC") -> SimResult:
    """Fly ``controller`` through ``scenario`` (default: the paper's study, preset ``matched``).

    Parameters
    ----------
    scenario : Scenario, optional
        What to fly; ``Scenario()`` is the paper's Section 6.
    controller : {"RAS-BSC", "RA-BSC", "BSC"}

    Returns
    -------
    SimResult
        Recorded time series. A run that diverges stops early with ``status != "ok"`` and keeps
        the rows recorded up to that point.
    """
    scenario = Scenario() if scenario is None else scenario
    run = pack(scenario, controller)
    every = scenario.simulation.record_every
    rec = np.empty((run.n_steps // every + 1, N_COLUMNS))
    x = run.x0.copy()
    t0 = time.perf_counter()
    status, n_rec, periods = closed_loop(*run.args(x), rec, every, *Workspace().args())
    wall = time.perf_counter() - t0
    return SimResult(controller=controller, scenario=scenario, data=rec[:n_rec],
                     status=STATUS_NAMES[status], message=STATUS_TEXT[status], periods=periods,
                     wall_time_s=wall)
