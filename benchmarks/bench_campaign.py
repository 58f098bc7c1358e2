"""Campaign throughput on this machine: the compiled batch engine over all cores.

For 1, 100 and 1000 runs of the paper scenario (RAS-BSC, 150 s, 60,000 controller steps each,
mass drawn in +-20 %), prints controller steps per second and runs per second of

- the batch kernel alone (runs packed beforehand; chunks of 16 runs scalar, 64 in lanes), and
- ``run_campaign`` end to end (drawing, packing, SQLite store, exports; no figures),

for each engine (the scalar batch engine and the lane-batched one), and compares them with the
plain C reference on one core, times the number of cores.

Run: python benchmarks/bench_campaign.py [--sizes 1 100 1000] [--engines scalar lanes]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _machine import c_reference, machine

from quadtrack.campaign import load_campaign_spec, run_campaign
from quadtrack.campaign.batch import fly_batch
from quadtrack.sim.engine import pack

HERE = Path(__file__).parent
STEPS = 60000


def spec(n: int):
    return load_campaign_spec({
        "name": f"bench-{n}", "scenario": "paper", "controllers": ["RAS-BSC"], "runs": n,
        "seed": 1,
        # the readings the C reference implements (benchmarks/c_reference): same algorithm
        "overrides": {"options.attitude_rate": "zero", "options.algebraic_loop": "solve"},
        "parameters": [{"field": "mismatch.mass", "distribution": "uniform", "low": 0.8,
                        "high": 1.2}]})


def c_steps_per_second() -> float | None:
    ref = c_reference(5)
    return None if ref is None else STEPS / ref[0]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 100, 1000])
    ap.add_argument("--engines", nargs="+", default=["scalar", "lanes"],
                    choices=["scalar", "lanes"])
    args = ap.parse_args()
    cores = os.cpu_count() or 1
    print(f"machine: {machine()}\n")
    for engine in args.engines:  # compile / load outside the timing
        fly_batch([pack(spec(1).scenario_for(0), "RAS-BSC")] * 16, engine=engine)
    for n in args.sizes:
        s = spec(n)
        runs = [pack(s.scenario_for(i), "RAS-BSC") for i in range(n)]
        for engine in args.engines:
            chunk = 64 if engine == "lanes" else 16
            t0 = time.perf_counter()
            for k in range(0, n, chunk):
                fly_batch(runs[k:k + chunk], engine=engine)
            kern = time.perf_counter() - t0
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                run_campaign(s, Path(tmp) / "c", figures=False, progress=False, echo=None,
                             engine=engine)
                e2e = time.perf_counter() - t0
            print(f"  {n:5d} runs, {engine:6s}: batch kernel {n * STEPS / kern / 1e6:5.2f} M "
                  f"steps/s ({n / kern:6.1f} runs/s);  run_campaign end to end "
                  f"{n * STEPS / e2e / 1e6:5.2f} M steps/s ({n / e2e:6.1f} runs/s, "
                  f"{e2e:6.1f} s)")
    c = c_steps_per_second()
    if c:
        print(f"\n  plain C reference, one core: {c / 1e6:.2f} M steps/s; x {cores} cores = "
              f"{cores * c / 1e6:.2f} M steps/s (the ideal for this machine)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
