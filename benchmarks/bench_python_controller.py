"""Per-period cost of flying a controller written in plain Python (``quadtrack.simulate_python``).

Prints, for a 30 s paper run: the loop's own cost (a controller that returns a constant hover
command), the FlightController flown through it, and the compiled engine, in µs per period.

    python benchmarks/bench_python_controller.py
"""

from __future__ import annotations

import time
import warnings

import numpy as np
from _machine import machine

import quadtrack as q


class Constant:
    """Returns the hover thrust: the Python loop's own cost."""

    def __init__(self, vehicle):
        self.u = np.array([vehicle.mass * vehicle.gravity, 0.0, 0.0, 0.0])

    def step(self, t, position, attitude, reference, **kw):
        return self.u

    def apply(self, u):
        pass


def _time(fn, repeats=3):
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    warnings.simplefilter("ignore")
    sc = q.Scenario(simulation=q.SimulationSettings(duration=30.0))
    n = sc.simulation.n_steps + 1
    q.simulate_python(sc.replace(simulation=q.SimulationSettings(duration=0.1)),
                      Constant(sc.vehicle))  # compile
    print(machine())
    print("30 s paper run, µs per control period (best of 3):")
    t = _time(lambda: q.simulate_python(sc, Constant(sc.vehicle)))
    print(f"  Python loop, constant command (the loop itself)   {1e6 * t / n:7.1f}")
    t = _time(lambda: q.simulate_python(sc, q.FlightController("RAS-BSC"),
                                        measurements="output"))
    print(f"  Python loop, FlightController RAS-BSC             {1e6 * t / n:7.1f}")
    q.simulate(sc, "RAS-BSC")
    t = _time(lambda: q.simulate(sc, "RAS-BSC"))
    print(f"  compiled engine, RAS-BSC (recording)              {1e6 * t / n:7.1f}")


if __name__ == "__main__":
    main()
