"""Cost of the full rigid-body plant against the paper's model, per controller step.

One 150 s flight of RAS-BSC (60,000 control periods, RK4 x 4), no recording, medians of N runs,
all in this process:

- paper model (2), per-channel saturation, perfect sensors (the paper);
- rigid body reduced to the paper's assumptions (no gyroscopic terms, per-channel saturation);
- full rigid body: gyroscopic and rotor gyroscopic moments, quadratic drag, rotor allocation with
  motor dynamics (17 states);
- the whole f450-realistic scenario: full plant plus sensors (noise, latency) and wind.

Run: python benchmarks/bench_full_plant.py [--repeats N]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _machine import machine, median_time

import quadtrack as q
from quadtrack.scenario import PlantSettings, load_scenario
from quadtrack.sim.engine import pack
from quadtrack.sim.layout import N_COLUMNS


def per_step(sc: q.Scenario, repeats: int) -> float:
    run = pack(sc, "RAS-BSC")
    rec = np.empty((2, N_COLUMNS))
    ws = run.workspace()
    x = run.x0.copy()

    def once():
        x[:] = run.x0
        run.fly(x, rec, run.n_steps, workspace=ws)

    med, _ = median_time(once, repeats)
    return med / run.n_steps


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9)
    args = ap.parse_args()
    print(f"machine: {machine()}\n")
    realistic = load_scenario("f450-realistic")
    full = realistic.replace(sensors=q.Scenario().sensors, wind=q.Scenario().wind)
    cases = [
        ("paper model (2)", q.Scenario()),
        ("rigid body, paper assumptions", q.Scenario(plant=PlantSettings(
            model="rigid_body", gyroscopic=False, rotor_gyroscopic=False))),
        ("full rigid body + rotors + motors", full),
        ("f450-realistic (+ sensors, wind)", realistic),
    ]
    base = None
    for label, sc in cases:
        t = per_step(sc, args.repeats)
        base = base or t
        print(f"  {label:36s} median {t * 1e6:6.3f} us/step   {t / base:4.2f} x the paper model")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
