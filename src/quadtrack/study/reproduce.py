"""``quadtrack reproduce``: the paper's Section 6 study for the three controllers, in one call."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from quadtrack.control.options import preset as get_preset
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
from quadtrack.study.outputs import check_fresh, check_writable

__all__ = ["format_tables", "reproduce"]

def _cell(sim: float, paper: float | None, digits: int) -> str:
    s = "  n/a" if sim is None or not math.isfinite(sim) else f"{sim:.{digits}f}"
    p = "" if paper is None else f"{paper:g}"
    return f"{s:>7s} ({p:>4s})"


def format_tables(doc: Mapping[str, Any]) -> str:
    """Tables 3 and 4, simulated beside the paper's values in brackets."""
    d = doc["definitions"]
    lines = [f"Table 3 - convergence time in stage 1 [s]   ({d['criterion']}; paper in brackets)",
             f"{'controller':10s} {'x':>14s} {'y':>14s} {'z':>14s} {'heading':>14s}"]
    for c, m in doc["controllers"].items():
        p = doc["paper"].get(c, {}).get("convergence_time_s", {})
        cells = [_cell(m["convergence_time_s"][k], p.get(k), 1) for k in ("x", "y", "z", "heading")]
        lines.append(f"{c:10s} " + " ".join(f"{x:>14s}" for x in cells))
    lines += ["", "Table 4 - peak-to-peak error in stage 2   (paper in brackets)",
              f"{'controller':10s} {'x [m]':>14s} {'y [m]':>14s} {'z [m]':>14s} "
              f"{'heading [deg]':>14s}"]
    for c, m in doc["controllers"].items():
        p = doc["paper"].get(c, {}).get("peak_to_peak", {})
        keys = (("x_m", 2), ("y_m", 2), ("z_m", 3), ("heading_deg", 2))
        cells = [_cell(m["peak_to_peak"][k], p.get(k), n) for k, n in keys]
        lines.append(f"{c:10s} " + " ".join(f"{x:>14s}" for x in cells))
    lines += ["", "Saturated fraction of the flight per input (u1 u2 u3 u4):"]
    for c, m in doc["controllers"].items():
        f = m["saturated_fraction"]
        lines.append(f"{c:10s} " + "  ".join(f"{f[k]:6.3%}" for k in ("u1", "u2", "u3", "u4")))
    if "score_vs_paper" in doc:
        lines += ["", "Mean |ln(simulated/paper)| over the 24 entries: "
                  f"{doc['score_vs_paper']:.3f}"]
    lines += notes_lines(doc["controllers"])
    return "\n".join(lines)


def reproduce(preset: str = "matched", out: str | Path | None = None, *, fmt: str = "parquet",
              figures: bool = True, overrides: Mapping[str, Any] | None = None,
              echo: Callable[[str], None] | None = print,
              overwrite: bool = False) -> StudyResult:
    """Run the paper's study and write tables, figures, time series and ``metrics.json``.

    Parameters
    ----------
    preset : {"matched", "literal"}
        Readings of the paper's ambiguities.
    out : path, optional
        Output folder (default ``quadtrack-results/reproduce-<preset>``).
    fmt : {"parquet", "csv"}
        Format of the time series.
    figures : bool
        Write the PNG figures (Figs. 2-17 of the paper).
    overrides : mapping, optional
        Dotted-path scenario overrides, e.g. ``{"vehicle.mass": 2.2}``.
    echo : callable or None
        Where progress lines go.
    overwrite : bool
        Write into a non-empty folder that holds no earlier quadtrack result.
    """
    say = echo or (lambda s: None)
    options = get_preset(preset)
    if fmt not in ("parquet", "csv"):
        raise InputError("--format", fmt, "must be 'parquet' or 'csv'")
    scenario = Scenario(options=options)
    if overrides:
        scenario = scenario.with_overrides(overrides)
    out_dir = check_writable(out if out is not None else DEFAULT_OUT / f"reproduce-{preset}")
    check_fresh(out_dir, overwrite)

    timings = {}
    say(f"quadtrack reproduce: Xuan-Mung & Hong (2019), Section 6, preset '{preset}'")
    timings["compile_s"] = warm_up(say)
    t0 = time.perf_counter()
    results = run_study(scenario, echo=say)
    timings["simulate_s"] = time.perf_counter() - t0
    doc = metrics_document(scenario, results, preset)
    say("")
    say(format_tables(doc))

    t1 = time.perf_counter()
    study = StudyResult(scenario=scenario, results=results, metrics=doc, out=out_dir,
                        timings=timings)
    study.files = write_study(study, out_dir, fmt, figures, overwrite)
    timings["write_s"] = time.perf_counter() - t1
    say("")
    say(f"wrote {len(study.files)} files to {out_dir}/ (metrics.json, timeseries_*.{fmt}"
        + (", figures/*.png" if figures else "") + f") in {timings['write_s']:.1f} s")
    return study
