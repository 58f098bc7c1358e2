"""Per-call cost of the embedding API: ``FlightController.step`` + ``apply`` from Python.

Prints the median over 4 x 4000 periods of a hand-closed loop on the paper's trajectory
(measurements and references prepared beforehand, so only the two calls are timed), for each
controller, and the cost of the compiled kernel they wrap.

    python benchmarks/bench_flight_api.py
"""

from __future__ import annotations

import time
import warnings

import numpy as np
from _machine import machine

import quadtrack as q
from quadtrack.sim import flight


def main() -> None:
    sc = q.paper_scenario()
    dt = sc.simulation.dt
    n = 4000
    refs = [sc.trajectory(k * dt) for k in range(n)]
    pos = [np.array(r["position"]) + 0.01 for r in refs]
    att = np.zeros(3)
    print(machine())
    print("FlightController.step + apply from Python, median of 4 x 4000 periods")
    for name in ("RAS-BSC", "RA-BSC", "BSC"):
        fc = q.FlightController(name)
        kw = {"velocity": np.zeros(3), "angular_rate": np.zeros(3)} if name == "BSC" else {}
        times = []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for _rep in range(4):
                fc.reset()
                for k in range(n):
                    t0 = time.perf_counter()
                    cmd = fc.step(k * dt, pos[k], att, refs[k], **kw)
                    fc.apply(cmd.u_saturated)
                    times.append(time.perf_counter() - t0)
        med = 1e6 * float(np.median(times))
        print(f"  {name:8s} step + apply: {med:6.2f} us   (p90 "
              f"{1e6 * float(np.percentile(times, 90)):6.2f} us)")
    fc = q.FlightController("RAS-BSC")
    fc.step(0.0, pos[0], att, refs[0])
    args = (fc._kind, fc._buf, fc._flags, dt, fc._gp, fc._vp, fc._ep, fc._opts, fc._limits,
            fc._work)
    fc._flags[0] = 0
    reps = 20000
    t0 = time.perf_counter()
    for _ in range(reps):
        flight.flight_step(*args)
    print(f"  compiled period kernel alone (RAS-BSC): "
          f"{1e6 * (time.perf_counter() - t0) / reps:6.2f} us per call")


if __name__ == "__main__":
    main()
