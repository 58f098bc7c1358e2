"""Cost of the navigation filter (quadtrack.estimation.ekf) per control period.

Prints, in one process on this machine:
- the median time per control period of a 150 s f450-realistic flight of each controller
  that flies on the filter by default, on the filter (``[estimation] kind = "ekf"``) and on
  the raw sensors (``"none"``), and their difference: what the filter costs in the loop;
- the filter alone over the same number of periods, through the sensor models, on a vehicle
  at rest (``estimation.ekf.replay``), with the sensors alone subtracted: its cost per period
  (the closed-loop difference above is that plus what the controller does differently).

Run: python benchmarks/bench_navigation.py [--repeats N]
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _machine import machine, median_time

from quadtrack._jit import kernel
from quadtrack.estimation.ekf import RING_WIDTH, EstimationSettings, replay
from quadtrack.scenario.builtin import load_scenario
from quadtrack.sensors.model import sensors_init, sensors_update
from quadtrack.sim.engine import pack
from quadtrack.sim.layout import N_COLUMNS


def per_period(scenario, controller: str, repeats: int) -> float:
    run = pack(scenario, controller)
    rec = np.empty((1, N_COLUMNS))
    ws = run.workspace()
    x = run.x0.copy()

    def once():
        x[:] = run.x0
        run.fly(x, rec, run.n_steps, workspace=ws)

    med, _ = median_time(once, repeats)
    return med / run.n_steps


@kernel
def _sensors_loop(truth, dt, sc, noise, faults, ring, ss, meas, valid):
    ring_len = ring.shape[0]
    sensors_init(ss)
    for k in range(truth.shape[0]):
        for i in range(15):
            ring[k % ring_len, i] = truth[k, i]
        sensors_update(k, k * dt, ring, ring_len, sc, noise, faults, ss, meas, valid)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    print(machine())
    base = load_scenario("f450-realistic")
    print(f"{'controller':10s} {'ekf [us]':>9s} {'raw [us]':>9s} {'filter [us]':>12s}")
    for c in ("PID", "SE3", "INDI"):
        times = {}
        for kind in ("ekf", "none"):
            sc = base.replace(estimation=replace(base.estimation, kind=kind))
            per_period(sc, c, 1)  # compile / load
            times[kind] = per_period(sc, c, a.repeats) * 1e6
        print(f"{c:10s} {times['ekf']:9.3f} {times['none']:9.3f} "
              f"{times['ekf'] - times['none']:12.3f}")
    n = base.simulation.n_steps + 1
    truth = np.zeros((n, 15))
    truth[:, 14] = 9.81
    dt = base.simulation.dt
    off = EstimationSettings(gate_sigma=5.0)
    for est in (off,):
        replay(truth[:10], base.sensors, est, dt=dt)  # compile / load
    both, _ = median_time(lambda: replay(truth, base.sensors, off, dt=dt, keep=False),
                          a.repeats)
    sensors_only, _ = median_time(lambda: sensors_alone(truth, base.sensors, dt), a.repeats)
    print(f"sensors and filter over {n} periods: {both / n * 1e6:.3f} us per period; the "
          f"sensors alone {sensors_only / n * 1e6:.3f}; the filter "
          f"{(both - sensors_only) / n * 1e6:.3f} us per period")


def sensors_alone(truth, sensors, dt):
    from quadtrack.sensors.model import N_CH, SS_SIZE
    sc, faults = sensors.pack(dt)
    ring = np.zeros((sensors.max_latency_steps(dt) + 1, RING_WIDTH))
    _sensors_loop(truth, dt, sc, sensors.noise(truth.shape[0] - 1), faults, ring,
                  np.zeros(SS_SIZE), np.zeros(N_CH), np.zeros(N_CH))


if __name__ == "__main__":
    main()
