"""What the f450-realistic scenario teaches: errors with and without sensor noise and wind, and
the ESO-bandwidth trade-off of the paper's Remark 1, measured.

Run ``python -m quadtrack.study.realistic`` to print the tables the README shows.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from quadtrack.analysis.report import run_metrics
from quadtrack.control.gains import ESOParams
from quadtrack.scenario.builtin import load_scenario
from quadtrack.scenario.paper import Scenario
from quadtrack.sim.engine import simulate
from quadtrack.sim.status import COMPLETED

__all__ = ["bandwidth_sweep", "conditions_table", "main"]

CONDITIONS = {
    "perfect sensors, calm": {"sensors.enabled": False, "wind.constant": [0.0, 0.0, 0.0],
                              "wind.gusts": []},
    "noisy sensors, calm": {"wind.constant": [0.0, 0.0, 0.0], "wind.gusts": []},
    "perfect sensors, wind": {"sensors.enabled": False},
    "noisy sensors, wind": {},
}


def _calm(sc: Scenario, overrides: dict) -> Scenario:
    sc = sc.with_overrides(overrides)
    if "wind.gusts" in overrides:  # calm also drops the turbulence
        sc = sc.replace(wind=sc.wind.__class__())
    return sc


def _fly(args) -> dict[str, Any]:
    sc, controller = args
    r = simulate(sc, controller)
    m = run_metrics(r)
    e = r.position_error()[r.t >= sc.metrics.stage2[0]]
    return {"status": r.status, "rmse_stage2": m["rmse_stage2"],
            "max_error_stage2": m["max_error_stage2"],
            "rmse_3d": float(np.sqrt(np.mean(np.sum(e * e, axis=1)))) if e.size else math.nan,
            "max_tilt_deg": float(np.degrees(r["tilt"].max()))}


def _map(jobs, workers=None):
    with ProcessPoolExecutor(max_workers=workers or os.cpu_count() or 1) as pool:
        return list(pool.map(_fly, jobs))


def conditions_table(base: Scenario | None = None) -> list[tuple[str, str, dict]]:
    """Stage-2 errors of the three controllers under the four sensor/wind conditions."""
    base = base or load_scenario("f450-realistic")
    jobs, labels = [], []
    for label, ov in CONDITIONS.items():
        sc = _calm(base, ov)
        for c in ("RAS-BSC", "RA-BSC", "BSC"):
            jobs.append((sc, c))
            labels.append((label, c))
    return [(lab, c, res) for (lab, c), res in zip(labels, _map(jobs), strict=True)]


def bandwidth_sweep(base: Scenario | None = None, omega1=(2.0, 3.0, 5.0, 8.0),
                    omega2=(20.0, 35.0, 50.0), controller: str = "RA-BSC"):
    """3-D position RMSE in stage 2 over ESO bandwidths, with perfect and with noisy sensors
    (wind on in both)."""
    base = base or load_scenario("f450-realistic")
    jobs, keys = [], []
    for noisy in (False, True):
        sc0 = base.with_overrides({"sensors.enabled": noisy})
        for w1 in omega1:
            for w2 in omega2:
                jobs.append((sc0.replace(eso=ESOParams(omega1=w1, omega2=w2)), controller))
                keys.append((noisy, w1, w2))
    return dict(zip(keys, _map(jobs), strict=True))


def _f(x: float, d: int = 3) -> str:
    return "crash" if not math.isfinite(x) else f"{x:.{d}f}"


def main() -> int:
    """Print both tables as Markdown."""
    print("Stage-2 (t = 50-150 s) RMSE / largest error, x y z [m], heading [deg]:\n")
    print("| condition | controller | RMSE x / y / z / ψ | largest x / y / z / ψ | max tilt |")
    print("|---|---|---|---|---|")
    for label, c, m in conditions_table():
        r, e = m["rmse_stage2"], m["max_error_stage2"]
        keys = ("x_m", "y_m", "z_m", "heading_deg")
        print(f"| {label} | {c} | " + " / ".join(_f(r[k], 2) for k in keys) + " | "
              + " / ".join(_f(e[k], 2) for k in keys) + f" | {m['max_tilt_deg']:.1f}° |")
    sweep = bandwidth_sweep()
    o1 = sorted({k[1] for k in sweep})
    o2 = sorted({k[2] for k in sweep})
    for noisy in (False, True):
        print(f"\nRA-BSC, wind on, {'noisy' if noisy else 'perfect'} sensors: 3-D position RMSE "
              "in stage 2 [m]\n")
        print("| ω1 \\ ω2 | " + " | ".join(f"{w:g}" for w in o2) + " |")
        print("|---|" + "---|" * len(o2))
        for w1 in o1:
            row = [sweep[(noisy, w1, w2)] for w2 in o2]
            print(f"| {w1:g} | " + " | ".join(
                _f(m["rmse_3d"]) if m["status"] in COMPLETED else m["status"] for m in row)
                + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
