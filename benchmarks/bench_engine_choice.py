"""Where the lane engine starts to pay: the break-even behind ``auto``'s threshold.

For campaigns of increasing size, prints ``run_campaign`` end to end (no figures), each in a
fresh process, on

- the scalar engine (its batch kernel loaded from numba's cache),
- the lane engine with an empty lane cache (every program traced and compiled: the first
  campaign of a configuration on a machine, the case ``auto`` must repay), and
- the lane engine with the programs cached,

with the control periods per controller, the quantity ``auto`` compares against
:data:`quadtrack.campaign.batch.AUTO_LANES_PERIODS`. The default campaigns: the shipped
robustness campaign (F450, three controllers, 150 s) and a paper-plant mass sweep (RAS-BSC,
150 s), at 5 to 100 runs.

Run: python benchmarks/bench_engine_choice.py [--runs 5 10 20 40 100] [--campaigns robustness paper]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _machine import machine

CHILD = r"""
import json, sys, tempfile, time
from quadtrack.campaign import load_campaign_spec, run_campaign
from quadtrack.campaign.runner import campaign_engine, campaign_periods
name, runs, engine = sys.argv[1], int(sys.argv[2]), sys.argv[3]
over = {"simulation.duration": float(sys.argv[4])} if len(sys.argv) > 4 else {}
if name == "robustness":
    import tomllib
    from quadtrack.campaign.spec import campaign_path
    data = tomllib.loads(open(campaign_path("robustness"), encoding="utf-8").read())
    spec = load_campaign_spec({**data, "runs": runs, "overrides": over})
else:
    spec = load_campaign_spec({
        "name": "paper-mass", "scenario": "paper", "controllers": ["RAS-BSC"], "runs": runs,
        "seed": 1, "overrides": over,
        "parameters": [{"field": "mismatch.mass", "distribution": "uniform", "low": 0.8,
                        "high": 1.2}]})
with tempfile.TemporaryDirectory() as out:
    t0 = time.perf_counter()
    run_campaign(spec, out=out, figures=False, progress=False, echo=None, engine=engine)
    s = time.perf_counter() - t0
print(json.dumps({"seconds": s, "periods": campaign_periods(spec),
                  "auto": campaign_engine(spec, "auto")}))
"""


def child(name: str, runs: int, engine: str, cache: str, duration: float | None = None
          ) -> dict:
    env = {**os.environ, "QUADTRACK_CACHE_DIR": cache}
    extra = [] if duration is None else [str(duration)]
    out = subprocess.run([sys.executable, "-c", CHILD, name, str(runs), engine, *extra],
                         env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, nargs="+", default=[5, 10, 20, 40, 100])
    ap.add_argument("--campaigns", nargs="+", default=["robustness", "paper"],
                    choices=["robustness", "paper"])
    args = ap.parse_args()
    print(f"machine: {machine()}\n")
    for name in args.campaigns:
        warm = tempfile.mkdtemp(prefix="qt-lanes-warm-")
        for n in (8, 64):  # the campaign's programs at both block widths, cached for 'warm'
            child(name, n, "lanes", warm, duration=1.0)  # (a program is for any duration)
        child(name, 2, "scalar", warm, duration=1.0)  # the scalar batch kernel (numba's cache)
        print(f"{name}: run_campaign end to end, fresh process each [s]")
        print(f"{'runs':>5} {'periods/ctrl':>13} {'scalar':>8} {'lanes cold':>11} "
              f"{'lanes warm':>11}  auto")
        for n in args.runs:
            sc = child(name, n, "scalar", warm)
            with tempfile.TemporaryDirectory(prefix="qt-lanes-cold-") as cold:
                lc = child(name, n, "lanes", cold)
            lw = child(name, n, "lanes", warm)
            print(f"{n:>5} {sc['periods']:>13,} {sc['seconds']:>8.2f} {lc['seconds']:>11.2f} "
                  f"{lw['seconds']:>11.2f}  {sc['auto']}")
        print()
        shutil.rmtree(warm, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
