"""Metrics of a run, in the shape of the paper's Tables 3 and 4."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from quadtrack.analysis.metrics import (
    control_effort,
    convergence_time,
    max_abs_error,
    peak_to_peak,
    rmse,
    saturated_fraction,
    settling_time,
)
from quadtrack.scenario.paper import MetricSettings
from quadtrack.sim.result import SimResult
from quadtrack.sim.status import COMPLETED

__all__ = ["AXES", "run_metrics"]

AXES = ("x", "y", "z", "heading")


def run_metrics(result: SimResult, settings: MetricSettings | None = None) -> dict[str, Any]:
    """All metrics of one run.

    Parameters
    ----------
    result : SimResult
    settings : MetricSettings, optional
        Bands and windows; the scenario's own by default.

    Returns a dict with ``convergence_time_s`` (stage 1, per axis), ``peak_to_peak`` (stage 2,
    ``x_m, y_m, z_m, heading_deg``), ``rmse`` and ``max_error`` (stage 2 and whole run),
    ``saturated_fraction`` (whole run, per input), ``control_effort`` (whole run, N^2 s),
    ``max_tilt_deg``, ``overshoot_pct`` (stage 1, x, y, z: how far past the reference the error
    goes, in % of its first stage-1 value; nan when that is inside the position band),
    ``smoothness_N`` (mean ``|u(k) - u(k-1)|`` of the applied input per control period),
    ``estimate_rmse_mps`` (stage 2: RMSE of the 3-D velocity error of the paper's ESO, for the
    controllers that fly on it; nan otherwise), the run status and ``notes`` (why a metric is
    undefined: a window the flight did not reach). Metrics of a window the run did not reach
    are ``nan``. Every metric is computed at the control rate: for a thinned trace
    (``record_every > 1``) the metrics the loop folded at every control instant are returned.
    """
    ms = settings or result.scenario.metrics
    if result.streamed_metrics is not None and ms == result.scenario.metrics:
        m = dict(result.streamed_metrics)
        m["notes"] = window_notes(ms, m["t_end_s"], m["status"])
        return m
    t = result.t
    e = result.position_error()
    eh_deg = np.degrees(result.heading_error())
    errors = {"x": e[:, 0], "y": e[:, 1], "z": e[:, 2], "heading": eh_deg}
    bands = {"x": ms.position_band, "y": ms.position_band, "z": ms.position_band,
             "heading": ms.heading_band_deg}
    s1, s2 = ms.stage1, ms.stage2
    reached1 = result.t_end >= s1[1] - 1e-9
    reached2 = result.t_end >= s2[1] - 1e-9

    def unit(axis: str) -> str:
        return f"{axis}_deg" if axis == "heading" else f"{axis}_m"

    def conv_time(a: str) -> float:
        if not reached1:
            return math.nan
        if ms.convergence == "settling":
            return settling_time(t, errors[a], ms.settling_fraction, s1)
        return convergence_time(t, errors[a], bands[a], s1)

    conv = {a: conv_time(a) for a in AXES}
    p2p = {unit(a): (peak_to_peak(t, errors[a], s2) if reached2 else math.nan) for a in AXES}
    rms2 = {unit(a): (rmse(t, errors[a], s2) if reached2 else math.nan) for a in AXES}
    rms_all = {unit(a): rmse(t, errors[a]) for a in AXES}
    max2 = {unit(a): (max_abs_error(t, errors[a], s2) if reached2 else math.nan) for a in AXES}
    max_all = {unit(a): max_abs_error(t, errors[a]) for a in AXES}
    sat = saturated_fraction(t, result.inputs("commanded"), result.inputs("applied"))
    u_app = result.inputs("applied")
    effort = control_effort(t, u_app)
    w1 = (t >= s1[0] - 1e-9) & (t <= s1[1] + 1e-9)
    w2 = (t >= s2[0] - 1e-9) & (t <= s2[1] + 1e-9)

    def overshoot(a: str) -> float:
        e = errors[a][w1]
        if not reached1 or e.size == 0 or not abs(e[0]) > ms.position_band:
            return math.nan
        return float(100.0 * max(0.0, float(np.max(-np.sign(e[0]) * e))) / abs(e[0]))

    smooth = (np.abs(np.diff(u_app, axis=0)).sum(axis=0) / (len(t) - 1) if len(t) > 1
              else np.full(4, math.nan))
    est = math.nan
    if _flies_on_eso(result.controller) and reached2 and w2.any():
        ev = np.stack([result[f"est_v{a}"] - result[f"v{a}"] for a in "xyz"], axis=1)[w2]
        est = float(np.sqrt(np.mean(np.sum(ev * ev, axis=1))))
    return {
        "status": result.status,
        "t_end_s": result.t_end,
        "convergence_time_s": conv,
        "peak_to_peak": p2p,
        "rmse_stage2": rms2,
        "rmse": rms_all,
        "max_error_stage2": max2,
        "max_error": max_all,
        "saturated_fraction": {f"u{i + 1}": float(sat[i]) for i in range(4)},
        "control_effort_N2s": {f"u{i + 1}": float(effort[i]) for i in range(4)},
        "max_tilt_deg": float(np.degrees(result["tilt"].max())) if len(t) else math.nan,
        "overshoot_pct": {a: overshoot(a) for a in ("x", "y", "z")},
        "smoothness_N": {f"u{i + 1}": float(smooth[i]) for i in range(4)},
        "estimate_rmse_mps": est,
        "notes": window_notes(ms, result.t_end, result.status),
    }


def _flies_on_eso(name: str) -> bool:
    from quadtrack.control.registry import CONTROLLER_NAMES, controller_spec

    return name in CONTROLLER_NAMES and controller_spec(name).uses_estimate


def window_notes(ms: MetricSettings, t_end: float, status: str) -> list[str]:
    """Why stage metrics are undefined: the windows a flight ending at ``t_end`` missed."""
    notes = []
    for name, (t0, t1), what in (("stage 1", ms.stage1, "convergence times"),
                                 ("stage 2", ms.stage2, "stage-2 errors")):
        if t_end >= t1 - 1e-9:
            continue
        if status in COMPLETED:  # the flight is shorter than the window
            notes.append(f"{name} window {t0:g}-{t1:g} s not reached (the flight ends at "
                         f"{t_end:g} s): {what} are n/a; set metrics.{name.replace(' ', '')} "
                         "to fit the flight")
        elif t_end > t0:
            notes.append(f"{name} window {t0:g}-{t1:g} s cut short: the run stopped ({status}) "
                         f"at {t_end:g} s, so {what} are n/a")
        else:
            notes.append(f"{name} window {t0:g}-{t1:g} s not flown: the run stopped "
                         f"({status}) at {t_end:g} s, so {what} are n/a")
    return notes
