"""Speed of one 150 s paper run (60,000 controller steps at 400 Hz, plant RK4 x 4), against C.

Prints, on this machine and in one process:
- the median time per controller step of the compiled quadtrack loop for each controller,
  with and without recording the 67-column time series;
- the same loop written in plain C (benchmarks/c_reference/rasbsc_loop.c, built with cc -O2),
  the ratio of the two, and the difference of their final states (same algorithm, same numbers);
- the wall time of ``quadtrack reproduce`` end to end in a fresh process with the compiled code
  cached, and whether that process compiled anything.

Run: python benchmarks/bench_single_run.py [--repeats N]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _machine import c_reference, machine, median_time

import quadtrack as q
from quadtrack.sim.engine import pack
from quadtrack.sim.layout import N_COLUMNS

#: The readings the C reference implements (``benchmarks/c_reference/rasbsc_loop.c``): the 0.1
#: ``matched`` preset (no attitude-rate feed-forward, algebraic loop solved, zero start-up).
C_ALGORITHM = q.paper_scenario().replace(
    options=q.preset("matched").replace(attitude_rate="zero", algebraic_loop="solve"))

HERE = Path(__file__).parent


def quadtrack_loop(controller: str, record: bool, repeats: int) -> tuple[float, np.ndarray]:
    run = pack(C_ALGORITHM, controller)
    every = 1 if record else run.n_steps
    rec = np.empty((run.n_steps // every + 1, N_COLUMNS))
    ws = run.workspace()
    x = run.x0.copy()

    def once():
        x[:] = run.x0
        run.fly(x, rec, every, workspace=ws)

    med, _ = median_time(once, repeats)
    return med / run.n_steps, x[:12].copy()


PROBE = """
import json, time
t0 = time.perf_counter()
import quadtrack as q
from quadtrack.sim.loop import closed_loop
q.simulate(q.Scenario(simulation=q.SimulationSettings(duration=1.0)))
s = closed_loop.stats
print(json.dumps({"hits": sum(s.cache_hits.values()), "misses": sum(s.cache_misses.values()),
                  "seconds": time.perf_counter() - t0}))
"""


def reproduce_wall(repeats: int) -> tuple[float, dict]:
    probe = json.loads(subprocess.run([sys.executable, "-c", PROBE], check=True,
                                      capture_output=True, text=True).stdout.splitlines()[-1])
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "quadtrack", "reproduce", "--out",
                            os.path.join(tmp, f"r{i}")], check=True, capture_output=True)
            times.append(time.perf_counter() - t0)
    times.sort()
    return times[len(times) // 2], probe


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9)
    args = ap.parse_args()
    print(f"machine: {machine()}")
    print("one 150 s paper run: 60,000 controller steps, plant RK4 x 4 substeps, ESO RK4\n")
    results = {}
    from quadtrack.control.registry import CONTROLLER_NAMES

    for c in sorted(CONTROLLER_NAMES, key=lambda n: n != "RAS-BSC"):
        for record in (False, True):
            per, state = quadtrack_loop(c, record, args.repeats)
            results[(c, record)] = (per, state)
            print(f"  quadtrack {c:8s} {'recording  ' if record else 'no recording'}: "
                  f"median {per * 1e6:6.3f} us/step  ({per * 60000 * 1e3:6.1f} ms per run)")
    ref = c_reference(args.repeats)
    if ref is None:
        print("  C reference: skipped (no C compiler found)")
    else:
        c_per, c_state = ref[0] / 60000, ref[1]
        nb_per, nb_state = results[("RAS-BSC", False)]
        diff = np.max(np.abs(c_state - nb_state) / np.maximum(1.0, np.abs(c_state)))
        print(f"  plain C   RAS-BSC  no recording: median {c_per * 1e6:6.3f} us/step  "
              f"({c_per * 60000 * 1e3:6.1f} ms per run)")
        print(f"  ratio quadtrack / C = {nb_per / c_per:.2f}; final states agree to {diff:.1e} "
              "(relative)")
    wall, probe = reproduce_wall(3)
    print(f"\n  quadtrack reproduce, end to end in a fresh process (cached): median {wall:.2f} s")
    print(f"  fresh process: {probe['hits']} cached kernel(s) loaded, {probe['misses']} compiled, "
          f"import + 1 s flight in {probe['seconds']:.2f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
