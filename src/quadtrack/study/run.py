"""``quadtrack run``: fly any scenario (built-in or file) with its controllers and write results."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from quadtrack.errors import InputError
from quadtrack.scenario.paper import Scenario
from quadtrack.sim.engine import warm_up
from quadtrack.study.common import (
    DEFAULT_OUT,
    StudyResult,
    metrics_document,
    notes_lines,
    run_study,
    write_study,
)
from quadtrack.study.outputs import check_fresh, check_writable, safe_name

__all__ = ["format_metrics", "run_scenario"]

def _fmt(x: float, digits: int) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def format_metrics(doc: dict[str, Any]) -> str:
    """The metrics of every controller of a study, one block per metric."""
    ctrls = doc["controllers"]
    axes = ("x", "y", "z", "heading")
    units = ("x_m", "y_m", "z_m", "heading_deg")
    head = f"{'controller':10s} {'status':>10s} " + " ".join(f"{a:>9s}" for a in axes)
    d = doc["definitions"]
    blocks = [
        (f"convergence time in stage 1 [s] ({d['criterion']})", "convergence_time_s", axes, 1),
        ("peak-to-peak error in stage 2 [m, m, m, deg]", "peak_to_peak", units, 3),
        ("RMSE in stage 2 [m, m, m, deg]", "rmse_stage2", units, 3),
        ("largest error in stage 2 [m, m, m, deg]", "max_error_stage2", units, 3),
    ]
    lines = []
    for title, key, keys, digits in blocks:
        lines += [title, head]
        for c, m in ctrls.items():
            lines.append(f"{c:10s} {m['status']:>10s} "
                         + " ".join(f"{_fmt(m[key][k], digits):>9s}" for k in keys))
        lines.append("")
    lines.append("saturated fraction of the flight (u1 u2 u3 u4), largest tilt [deg]")
    for c, m in ctrls.items():
        f = m["saturated_fraction"]
        lines.append(f"{c:10s} " + "  ".join(f"{f[k]:7.3%}" for k in ("u1", "u2", "u3", "u4"))
                     + f"   {_fmt(m.get('max_tilt_deg', math.nan), 1):>6s}")
    lines += notes_lines(ctrls)
    return "\n".join(lines)


def _preset_of(options) -> str:
    """``options`` as the nearest preset and what differs from it."""
    from quadtrack.control.options import PRESETS

    name, diff = min(((n, options.differences(p)) for n, p in PRESETS.items()),
                     key=lambda nd: len(nd[1]))
    return f"preset {name!r}" + "".join(f", {k} = {v[0]!r}" for k, v in diff.items())


def run_scenario(scenario: Scenario, out: str | Path | None = None, *,
                 controllers: Sequence[str] | None = None, fmt: str = "parquet",
                 figures: bool = True, echo: Callable[[str], None] | None = print,
                 overwrite: bool = False) -> StudyResult:
    """Fly ``scenario`` with its (or the given) controllers; print and write the results.

    Parameters
    ----------
    scenario : Scenario
    out : path, optional
        Output folder (default ``quadtrack-results/run-<scenario name>``).
    controllers : sequence of str, optional
        Default: ``scenario.controllers``.
    fmt : {"parquet", "csv"}
    figures : bool
    echo : callable or None
    overwrite : bool
        Write into a non-empty folder that holds no earlier quadtrack result.
    """
    say = echo or (lambda s: None)
    if fmt not in ("parquet", "csv"):
        raise InputError("--format", fmt, "must be 'parquet' or 'csv'")
    if controllers:
        scenario = scenario.replace(controllers=tuple(controllers))
    out_dir = check_writable(out if out is not None
                             else DEFAULT_OUT / f"run-{safe_name(scenario.name)}")
    check_fresh(out_dir, overwrite)
    t0 = time.perf_counter()
    say(f"quadtrack run: scenario '{scenario.name}' ({scenario.plant.model} plant, "
        f"{scenario.actuation.model} actuation, sensors "
        f"{'on' if scenario.sensors.enabled else 'perfect'}, "
        f"wind {'calm' if scenario.wind.calm else 'on'})")
    o = scenario.options
    say("  start-up: " + ("observer and filters at the first measurement"
                          if o.eso_init == "measured" and o.filter_init == "measured" else
                          f"observer {'from zero' if o.eso_init == 'zero' else 'measured'}, "
                          f"filters {'from zero' if o.filter_init == 'zero' else 'measured'}")
        + f" (options: {_preset_of(o)})")
    compile_s = warm_up(say)
    t0 = time.perf_counter()
    results = run_study(scenario, echo=say)
    doc = metrics_document(scenario, results, None)
    study = StudyResult(scenario=scenario, results=results, metrics=doc, out=out_dir,
                        timings={"compile_s": compile_s, "simulate_s": time.perf_counter() - t0})
    say("")
    say(format_metrics(doc))
    t1 = time.perf_counter()
    study.files = write_study(study, out_dir, fmt, figures, overwrite)
    study.timings["write_s"] = time.perf_counter() - t1
    say("")
    say(f"wrote {len(study.files)} files to {out_dir}/ in {study.timings['write_s']:.1f} s")
    return study
