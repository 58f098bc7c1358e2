"""Every registered controller on three scenarios: the table of README and docs/controllers.md.

For each controller and scenario it flies one run and prints: status, stage-2 3-D RMSE and
largest 3-D error [m], the saturated fraction of u1..u4 [%], the control effort of u1 [N^2 s],
the largest tilt [deg], and the compiled engine's cost per control period [us] (the fastest of
``--repeats`` runs without recording, measured in this process; the plain C reference of the
paper study, timed the same way in the same run, is printed below the table for scale).

Scenarios: the paper study (``paper_scenario()``, preset ``matched``), ``f450-realistic``, and a
2 m circle at 0.5 rad/s on the paper vehicle, calm, started on it (stage 2 = 20-40 s).

Run: python benchmarks/compare_controllers.py [--repeats N] [--controllers A,B]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from quadtrack.sim.status import COMPLETED

sys.path.insert(0, str(Path(__file__).parent))
from _machine import c_reference, machine

import quadtrack as q
from quadtrack.control.registry import CONTROLLER_NAMES
from quadtrack.disturbance import SinusoidalDisturbance
from quadtrack.reference.library import circle
from quadtrack.scenario.builtin import load_scenario
from quadtrack.sim.engine import pack
from quadtrack.sim.layout import N_COLUMNS


def circle_scenario() -> q.Scenario:
    w, r = 0.5, 2.0
    return q.Scenario(
        trajectory=circle(radius=r, period=2 * math.pi / w, center=(0.0, 0.0, 2.0)),
        disturbance=SinusoidalDisturbance(onset=1e9),
        initial=q.InitialState(position=(r, 0.0, 2.0), velocity=(0.0, r * w, 0.0),
                               attitude=(0.0, 0.0, 0.0)),
        simulation=q.SimulationSettings(duration=40.0),
        metrics=q.MetricSettings(stage1=(0.0, 20.0), stage2=(20.0, 40.0)))


SCENARIOS = {
    "paper study (`matched`)": q.paper_scenario,
    "f450-realistic": lambda: load_scenario("f450-realistic"),
    "2 m circle, calm": circle_scenario,
}


def us_per_step(scenario: q.Scenario, controller: str, repeats: int) -> float:
    run = pack(scenario, controller)
    rec = np.empty((1, N_COLUMNS))
    ws = run.workspace()
    x = run.x0.copy()
    times = []
    for _ in range(repeats):
        x[:] = run.x0
        t0 = time.perf_counter()
        _, _, periods = run.fly(x, rec, run.n_steps + 1, workspace=ws)
        times.append((time.perf_counter() - t0) / max(periods, 1))
    return 1e6 * float(np.min(times))


def row(label: str, scenario: q.Scenario, controller: str, repeats: int) -> str:
    r = q.simulate(scenario, controller)
    m = q.run_metrics(r)
    rms = math.sqrt(sum(m["rmse_stage2"][a] ** 2 for a in ("x_m", "y_m", "z_m")))
    s0, s1 = scenario.metrics.stage2
    e = r.position_error()
    win = (r.t >= s0 - 1e-9) & (r.t <= s1 + 1e-9)
    flew = r.status in COMPLETED  # ok, or flew the whole flight but lost track
    big = float(np.sqrt((e[win] ** 2).sum(axis=1)).max()) if win.any() and flew else math.nan
    status = (r.status.replace("_", " ") if flew
              else f"{r.status} at {r.t_end:.1f} s")
    sat = "/".join(f"{100 * m['saturated_fraction'][f'u{i}']:.2f}" for i in range(1, 5))
    us = us_per_step(scenario, controller, repeats)
    return (f"| {label} | {controller} | {status} | {rms:.3f} | {big:.3f} | {sat} | "
            f"{m['control_effort_N2s']['u1']:.0f} | {m['max_tilt_deg']:.1f} | {us:.2f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--controllers", default=",".join(CONTROLLER_NAMES))
    args = ap.parse_args()
    names = [c.strip() for c in args.controllers.split(",") if c.strip()]
    print(machine())
    q.simulate(q.Scenario(simulation=q.SimulationSettings(duration=0.01)), names[0])  # compile
    print("| scenario | controller | status | 3-D RMSE [m] | largest error [m] | "
          "saturated u1/u2/u3/u4 [%] | effort u1 [N²s] | max tilt [°] | µs/step |")
    print("|---|---|---|---|---|---|---|---|---|")
    for label, make in SCENARIOS.items():
        sc = make()
        for c in names:
            print(row(label, sc, c, args.repeats), flush=True)
    c = c_reference(args.repeats)
    if c is not None:
        # c_reference gives the median of its repeats; time it once per repeat for the fastest
        best = min(c_reference(1)[0] for _ in range(args.repeats))
        print(f"\nplain C RAS-BSC, paper study (benchmarks/c_reference): {1e6 * best / 60000:.2f} "
              "µs/step (fastest of the repeats, this run)")


if __name__ == "__main__":
    main()
