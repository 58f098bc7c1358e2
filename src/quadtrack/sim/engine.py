"""``simulate``: fly one controller through one scenario and return a :class:`SimResult`."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from quadtrack import _validate as v
from quadtrack.actuation.saturation import input_limits, rotor_input_box
from quadtrack.analysis.streaming import ACC_SIZE, metric_settings_array, metrics_from_accumulator
from quadtrack.control.registry import (
    CONTROLLER_NAMES,
    controller_spec,
    pack_gains,
    scenario_eso,
)
from quadtrack.errors import InputError
from quadtrack.estimation.ekf import RING_WIDTH
from quadtrack.plant.integrate import STATE_SIZE
from quadtrack.scenario.paper import Scenario, SimulationSettings
from quadtrack.sensors.model import N_CH
from quadtrack.sensors.model import SENSORS as SENSOR_NAMES
from quadtrack.sim.layout import N_COLUMNS, controller_columns, controller_units
from quadtrack.sim.loop import B_SIZE, Buffers, RunArrays, buffers, closed_loop, run_message
from quadtrack.sim.result import SimResult
from quadtrack.sim.status import STATUS_NAMES, flight_status

__all__ = ["PackedRun", "controller_input_limits", "finish", "flies_on_filter", "navigation",
           "pack", "simulate", "with_controller"]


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
    plant: np.ndarray
    actuation: np.ndarray
    sensors: np.ndarray
    faults: np.ndarray
    noise: np.ndarray
    wind: np.ndarray
    metrics: np.ndarray
    nav: np.ndarray
    ring_len: int

    def arrays(self) -> RunArrays:
        """The constant arrays of :func:`~quadtrack.sim.loop.closed_loop`."""
        return RunArrays(*(getattr(self, name) for name in RunArrays._fields))

    def workspace(self) -> Buffers:
        """Fresh buffers sized for this run."""
        return buffers(self.ring_len)

    def fly(self, x: np.ndarray, rec: np.ndarray, rec_every: int,
            acc: np.ndarray | None = None, workspace: Buffers | None = None):
        """Run the compiled loop from state ``x`` (updated in place); returns ``(status,
        rows_written, periods_completed)``. ``acc`` receives the streamed metrics."""
        ws = workspace or self.workspace()
        return closed_loop(self.kind, x, self.n_steps, self.dt, self.substeps, self.arrays(),
                           np.empty(0) if acc is None else acc, rec, rec_every, ws)


def controller_input_limits(scenario: Scenario) -> np.ndarray:
    """The controller's model of the limits of ``u1..u4`` [N].

    Per-channel actuation: Table 1's limits (option ``u_max_units``). Rotor actuation: the box
    the rotors allow (:func:`~quadtrack.actuation.saturation.rotor_input_box`).

    Parameters
    ----------
    scenario : Scenario
    """
    if scenario.actuation.model == "rotors":
        return rotor_input_box(scenario.actuation.f_max)
    return input_limits(scenario.model, scenario.options)


def available_memory() -> int:
    """Bytes a run may use: the system's available memory (``MemAvailable``), else half of it."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") // 2
    except (OSError, ValueError, AttributeError):
        return 8 << 30


def run_memory(scenario: Scenario, recorded_rows: int = 0) -> int:
    """Bytes one run allocates: sensor noise, wind series, sensor history, and the recording."""
    sim = scenario.simulation
    n = sim.n_steps + 1
    b = 8 * (recorded_rows * N_COLUMNS)
    if scenario.sensors.enabled:
        b += 8 * n * N_CH * (2 if scenario.sensors.walks else 1)
    if not scenario.wind.calm:
        b += 8 * n * 3 * 4  # the series and the turbulence filter's work arrays
    lat = max(getattr(scenario.sensors, name).latency_s for name in SENSOR_NAMES)
    b += 8 * RING_WIDTH * (lat / sim.dt + 2)
    return int(b)


def check_memory(scenario: Scenario, recorded_rows: int = 0) -> None:
    """Refuse, with one line naming the field, a run that could not fit in memory."""
    need, have = run_memory(scenario, recorded_rows), available_memory()
    if need <= 0.8 * have:
        return
    sim = scenario.simulation
    lat_name = max(SENSOR_NAMES, key=lambda n: getattr(scenario.sensors, n).latency_s)
    lat = getattr(scenario.sensors, lat_name).latency_s
    if 8 * RING_WIDTH * lat / sim.dt > need / 2:
        field, value, what = f"sensors.{lat_name}.latency_s", lat, f"{lat / sim.dt:.3g} periods"
    else:
        field, value = "simulation.duration", sim.duration
        what = f"{sim.n_steps} control periods of {sim.dt:g} s" + (
            f", {recorded_rows} recorded rows" if recorded_rows else "")
    raise InputError(field, value, f"one run would need {need / 2**30:.3g} GiB ({what}); "
                     f"{have / 2**30:.3g} GiB is available: shorten the flight, raise "
                     "simulation.dt or record_every, or lower the latency")


def pack(scenario: Scenario, controller: str, *, recorded_rows: int = 0) -> PackedRun:
    """Flatten a scenario into the arrays of the compiled loop.

    Parameters
    ----------
    scenario : Scenario
    controller : str
        A registered controller.
    recorded_rows : int
        Rows the caller will record; counted in the memory check made before allocating.
    """
    v.choice("controller", controller, CONTROLLER_NAMES)
    check_memory(scenario, recorded_rows)
    sim = scenario.simulation
    bounds = np.empty(B_SIZE)
    bounds[:] = (sim.max_position, sim.max_speed, sim.max_rate)
    x0 = np.zeros(STATE_SIZE)
    if scenario.plant.model == "rigid_body":
        x0[:] = scenario.initial.rigid_body_state()
    else:
        x0[:12] = scenario.initial.state()
    truth = scenario.plant_vehicle
    sc, faults = scenario.sensors.pack(sim.dt)
    n = sim.n_steps
    wind = (np.zeros((1, 3)) if scenario.wind.calm
            else scenario.wind.series(np.arange(n + 1) * sim.dt))
    return PackedRun(
        kind=CONTROLLER_NAMES.index(controller),
        x0=x0,
        n_steps=n,
        dt=sim.dt,
        substeps=sim.substeps,
        vehicle=truth.pack(),
        model=scenario.model.pack(),
        umax_plant=input_limits(truth, scenario.options),
        umax_model=controller_input_limits(scenario),
        options=scenario.options.pack(),
        disturbance=scenario.disturbance.pack(),
        reference=scenario.trajectory.pack(),
        gains=pack_gains(controller, scenario),
        eso=scenario_eso(controller, scenario).pack(),
        bounds=bounds,
        plant=scenario.plant.pack(scenario.actuation, scenario.mismatch),
        actuation=scenario.actuation.pack(),
        sensors=sc,
        faults=faults,
        noise=scenario.sensors.noise(n),
        wind=wind,
        metrics=metric_settings_array(scenario.metrics),
        nav=navigation(scenario, controller),
        ring_len=scenario.sensors.max_latency_steps(sim.dt) + 1,
    )


def with_controller(run: PackedRun, scenario: Scenario, controller: str) -> PackedRun:
    """``run`` (what :func:`pack` gave for ``scenario``, or for a scenario that differs from it
    in its gains and ESO bandwidths only) for ``controller``: the same arrays, shared, but the
    controller's index, gains and ESO. What :func:`pack` gives for the pair, without drawing
    the sensor noise and the wind again (most of a pack's time): a bench flies one scenario
    with every controller, a tuning one training run with every trial's gains."""
    v.choice("controller", controller, CONTROLLER_NAMES)
    return replace(run, kind=CONTROLLER_NAMES.index(controller),
                   gains=pack_gains(controller, scenario),
                   eso=scenario_eso(controller, scenario).pack(),
                   nav=navigation(scenario, controller))


def flies_on_filter(scenario: Scenario, controller: str) -> bool:
    """Whether ``controller`` flies on the navigation filter in ``scenario``
    (``[estimation]``, its source's choice by default; never with perfect sensors)."""
    kind = scenario.estimation.kind_for(controller, controller_spec(controller).navigation)
    return kind == "ekf" and scenario.sensors.enabled


def navigation(scenario: Scenario, controller: str) -> np.ndarray:
    """The navigation filter's packed configuration for ``controller`` in ``scenario``."""
    return scenario.estimation.pack(scenario.sensors, flies_on_filter(scenario, controller))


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
        Recorded time series. A run that diverges or crashes stops early with
        ``status != "ok"`` and keeps the rows recorded up to that point.
    """
    scenario = Scenario() if scenario is None else scenario
    every = scenario.simulation.record_every
    rows = scenario.simulation.n_steps // every + 1
    run = pack(scenario, controller, recorded_rows=rows)
    rec = np.empty((rows, N_COLUMNS))
    x = run.x0.copy()
    acc = np.zeros(ACC_SIZE) if every > 1 else None  # metrics at the control rate
    t0 = time.perf_counter()
    status, n_rec, periods = run.fly(x, rec, every, acc)
    wall = time.perf_counter() - t0
    n = STATE_SIZE if scenario.plant.model == "rigid_body" else 12
    streamed = (None if acc is None else
                metrics_from_accumulator(acc, run.metrics, STATUS_NAMES[status]))
    diag = controller_spec(controller).diagnostics
    message = run_message(status, x, run.plant)
    return finish(SimResult(controller=controller, scenario=scenario, data=rec[:n_rec],
                            status=STATUS_NAMES[status], message=message, periods=periods,
                            wall_time_s=wall, final_state=x[:n].copy(), streamed_metrics=streamed,
                            columns=controller_columns(diag), units=controller_units(diag)))


def finish(result: SimResult) -> SimResult:
    """``result`` with the status the flight earned (:func:`~quadtrack.sim.status.flight_status`):
    a completed run whose largest stage-2 position error along an axis exceeds the scenario's
    ``metrics.lost_track_m`` is ``lost_track``."""
    if result.status != "ok":
        return result
    ms = result.scenario.metrics
    if result.streamed_metrics is not None:
        max2 = result.streamed_metrics["max_error_stage2"]
    elif result.t_end < ms.stage2[1] - 1e-9:
        return result
    else:
        from quadtrack.analysis.metrics import max_abs_error

        t, e = result.t, result.position_error()
        max2 = {f"{a}_m": max_abs_error(t, e[:, i], ms.stage2) for i, a in enumerate("xyz")}
    status, message = flight_status(result.status, max2, ms.lost_track_m)
    if message is None:
        return result
    streamed = (None if result.streamed_metrics is None
                else {**result.streamed_metrics, "status": status})
    return replace(result, status=status, message=message, streamed_metrics=streamed)


def kernels_cached() -> bool:
    """Whether the closed loop's compiled code is in numba's cache (a first run compiles it)."""
    from quadtrack.sim.loop import closed_loop

    if closed_loop.signatures:
        return True
    cache = getattr(closed_loop, "_cache", None)
    path = getattr(cache, "_cache_path", None)
    if path is None:
        return False
    return any(Path(path).glob("loop.closed_loop-*.nbi"))


def warm_up(echo=None) -> float:
    """Compile (or load from the cache) the closed loop before a study; returns the seconds it
    took. ``echo`` receives a ``compiling ...`` line when this is a first run, with the elapsed
    time counting on a terminal (:func:`quadtrack._progress.step`)."""
    import sys
    from contextlib import nullcontext

    from quadtrack._progress import step

    first = not kernels_cached()
    t0 = time.perf_counter()
    if first and echo is not None:
        echo("compiling the simulation kernels (first run only, cached afterwards) ...")
    counting = (step("  compiling", after=1.0) if first and echo is not None
                and sys.stderr.isatty() else nullcontext())
    with counting:
        simulate(Scenario(simulation=SimulationSettings(duration=0.005)), "RAS-BSC")
    took = time.perf_counter() - t0
    if first and echo is not None:
        echo(f"compiled in {took:.1f} s")
    return took
