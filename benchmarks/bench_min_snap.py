"""Build time of a minimum-snap trajectory against its number of waypoints.

The KKT system of the quadratic programme is sparse (block-diagonal cost, constraints that couple
neighbouring segments only) and is factorised once for the three axes, so the cost grows about
linearly with the number of waypoints.

    python benchmarks/bench_min_snap.py
"""

from __future__ import annotations

import time

import numpy as np
from _machine import machine

from quadtrack.reference.min_snap import MinSnapTrajectory


def main() -> None:
    print(machine())
    print("waypoints   build [s]   per waypoint [ms]   max |p(t_i) - waypoint_i| [m]")
    rng = np.random.default_rng(0)
    for n in (10, 100, 1000, 10_000):
        pts = np.cumsum(rng.uniform(-3.0, 3.0, (n, 3)), axis=0)
        best = np.inf
        for _ in range(3 if n <= 1000 else 1):
            t0 = time.perf_counter()
            traj = MinSnapTrajectory(waypoints=[tuple(p) for p in pts], speed=2.0)
            traj.coefficients  # noqa: B018 - the solve is what is timed
            best = min(best, time.perf_counter() - t0)
        err = max(np.abs(traj(ti)["position"] - p).max() for ti, p in
                  zip(traj.times[:: max(1, n // 50)], pts[:: max(1, n // 50)], strict=False))
        print(f"{n:9d}   {best:9.3f}   {1e3 * best / n:17.3f}   {err:.2e}")


if __name__ == "__main__":
    main()
