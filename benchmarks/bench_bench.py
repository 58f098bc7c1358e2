"""Wall time of ``quadtrack bench`` on this machine, for the shipped suites, every controller.

Each suite is flown end to end into a fresh folder (drawing, packing, the campaign engine on all
cores, the stores, the reports and figures), with the compiled kernels already cached (a first
run on a fresh install adds the one-time compilation, printed by ``quadtrack`` itself), then
flown again into the same folder to show that a second call only re-reads.

With ``--engines scalar lanes`` each suite is flown on each batch engine (the lane engine traces
and compiles, or loads, a program per controller and rung configuration in this process; the
time is included).

Run: python benchmarks/bench_bench.py [--suites quick standard] [--engines scalar lanes]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _machine import machine

import quadtrack as q
from quadtrack.bench import load_suite, run_bench


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suites", nargs="+", default=["quick", "standard"])
    ap.add_argument("--engines", nargs="+", default=["auto"], choices=["auto", "scalar", "lanes"])
    args = ap.parse_args()
    print(machine())
    q.simulate(q.Scenario(simulation=q.SimulationSettings(duration=0.01)))  # cached kernels
    for name, engine in [(n, e) for n in args.suites for e in args.engines]:
        suite = load_suite(name)
        ctrls = suite.rungs[0].spec.controllers
        runs = sum(r.spec.runs for r in suite.rungs) * len(ctrls)
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            res = run_bench(suite, Path(tmp) / "out", engine=engine, echo=None)
            first = time.perf_counter() - t0
            t0 = time.perf_counter()
            again = run_bench(suite, Path(tmp) / "out", figures=False, engine=engine, echo=None)
            second = time.perf_counter() - t0
        steps = sum(r.spec.runs * r.spec.base.simulation.n_steps for r in suite.rungs) * len(ctrls)
        print(f"  suite {name!r}, {engine} engine: {len(suite.rungs)} rungs x {suite.seeds} "
              f"seeds x {len(ctrls)} controllers = {runs} runs, {steps / 1e6:.1f} M control steps: "
              f"{first:.1f} s end to end ({res.flown} flown), {second:.1f} s again "
              f"({again.flown} flown)")


if __name__ == "__main__":
    main()
