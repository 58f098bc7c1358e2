"""The metrics of :mod:`quadtrack.analysis.metrics`, accumulated inside the compiled loop.

Campaigns do not keep traces; the loop folds every control instant into a small accumulator and
:func:`metrics_from_accumulator` turns it into the dict :func:`~quadtrack.analysis.run_metrics`
returns (same definitions, same samples: every control instant).
"""

from __future__ import annotations

import math

import numpy as np

from quadtrack._jit import kernel

__all__ = ["ACC_SIZE", "MS_SIZE", "metric_settings_array", "metrics_from_accumulator"]

# Metric settings (packed): stage windows and bands.
MS_S1_T0 = 0
MS_S1_T1 = 1
MS_S2_T0 = 2
MS_S2_T1 = 3
MS_POS_BAND = 4
MS_HEAD_BAND_DEG = 5
MS_SETTLING = 6  # 1: settling time relative to the error, 0: fixed bands
MS_FRACTION = 7  # relative band of the settling time
MS_SIZE = 8

# Per axis (x, y, z, heading [deg]), stride A_STRIDE. Stage-1 convergence is tracked against
# three bands at once (T_* trackers: the fixed band, fraction |e0|, fraction * running peak);
# a tracker holds: 1 once the error has left its band, the previous sample was outside, time of
# the first sample inside after the last outside one. The peak band only grows, and the sample
# that raises it is outside, so its tracker's last-outside time is exact in one pass.
T_LASTOUT = 0
T_PREVOUT = 1
T_TAFTER = 2
T_SIZE = 3
A_FIXED = 0  # tracker of the fixed band
A_REL0 = 3  # tracker of fraction |e0|
A_RELPEAK = 6  # tracker of fraction * peak
A_T0 = 9  # first stage-1 sample time (nan until seen)
A_E0 = 10  # |e| at that sample
A_PEAK1 = 11  # max |e| in stage 1
A_SS2 = 12  # stage 2: sum of squares, count, min, max, max |e|
A_N2 = 13
A_MIN2 = 14
A_MAX2 = 15
A_MAXABS2 = 16
A_SS = 17  # whole run: sum of squares, count, max |e|
A_N = 18
A_MAXABS = 19
A_S0 = 20  # signed e at the first stage-1 sample
A_OVER = 21  # stage 1: max of -sign(e0) e (how far past the reference the error goes)
A_STRIDE = 22
# Global block after the four axes.
G0 = 4 * A_STRIDE
G_SAT = G0  # 4 counts
G_NSTEPS = G0 + 4
G_EFFORT = G0 + 5  # 4
G_PREVU = G0 + 9  # 4
G_HASPREV = G0 + 13
G_PREVT = G0 + 14
G_MAXTILT = G0 + 15
G_TEND = G0 + 16
G_DU = G0 + 17  # 4: sum of |u_app(k) - u_app(k-1)|
G_EST_SS = G0 + 21  # stage 2: sum of |v_hat - v|^2 of the ESO, and its count
G_EST_N = G0 + 22
ACC_SIZE = G0 + 23
_TOL = 1e-9


def metric_settings_array(settings) -> np.ndarray:
    """Pack a :class:`~quadtrack.scenario.MetricSettings`."""
    return np.array([settings.stage1[0], settings.stage1[1], settings.stage2[0],
                     settings.stage2[1], settings.position_band, settings.heading_band_deg,
                     float(settings.convergence == "settling"), settings.settling_fraction])


@kernel
def acc_reset(acc):
    for i in range(ACC_SIZE):
        acc[i] = 0.0
    for a in range(4):
        o = a * A_STRIDE
        acc[o + A_T0] = math.nan
        acc[o + A_MIN2] = math.inf
        acc[o + A_MAX2] = -math.inf
        acc[o + A_OVER] = -math.inf


@kernel(inline=True)
def _track(acc, o, t, ae, band):
    """One stage-1 sample against one band (tracker at offset ``o``)."""
    if not (ae <= band) or (band <= 0.0 and ae > 0.0):
        acc[o + T_LASTOUT] = 1.0
        acc[o + T_PREVOUT] = 1.0
    else:
        if acc[o + T_PREVOUT] != 0.0:
            acc[o + T_TAFTER] = t
        acc[o + T_PREVOUT] = 0.0


@kernel
def acc_update(acc, ms, t, e0, e1, e2, e3, u_cmd, u_app, tilt, ev2):
    """Fold one control instant: errors ``e0..e3`` (x, y, z [m], heading [deg]); ``ev2`` is
    the squared 3-D error of the ESO's velocity estimate (negative: no ESO)."""
    in1 = t >= ms[MS_S1_T0] - _TOL and t <= ms[MS_S1_T1] + _TOL
    in2 = t >= ms[MS_S2_T0] - _TOL and t <= ms[MS_S2_T1] + _TOL
    es = (e0, e1, e2, e3)
    for a in range(4):
        o = a * A_STRIDE
        e = es[a]
        ae = abs(e)
        if in1:
            if math.isnan(acc[o + A_T0]):
                acc[o + A_T0] = t
                acc[o + A_E0] = ae
                acc[o + A_S0] = e
            sgn = 1.0 if acc[o + A_S0] > 0.0 else (-1.0 if acc[o + A_S0] < 0.0 else 0.0)
            acc[o + A_OVER] = max(acc[o + A_OVER], -sgn * e)
            if not (ae <= acc[o + A_PEAK1]):  # nan raises it too (and counts as outside)
                acc[o + A_PEAK1] = ae
            frac = ms[MS_FRACTION]
            _track(acc, o + A_FIXED, t, ae, ms[MS_HEAD_BAND_DEG] if a == 3 else ms[MS_POS_BAND])
            _track(acc, o + A_REL0, t, ae, frac * acc[o + A_E0])
            _track(acc, o + A_RELPEAK, t, ae, frac * acc[o + A_PEAK1])
        if in2:
            acc[o + A_SS2] += e * e
            acc[o + A_N2] += 1.0
            acc[o + A_MIN2] = min(acc[o + A_MIN2], e)
            acc[o + A_MAX2] = max(acc[o + A_MAX2], e)
            acc[o + A_MAXABS2] = max(acc[o + A_MAXABS2], ae)
        acc[o + A_SS] += e * e
        acc[o + A_N] += 1.0
        acc[o + A_MAXABS] = max(acc[o + A_MAXABS], ae)
    if acc[G_HASPREV] != 0.0:
        dtk = t - acc[G_PREVT]
        for i in range(4):
            acc[G_EFFORT + i] += acc[G_PREVU + i] ** 2 * dtk
            acc[G_DU + i] += abs(u_app[i] - acc[G_PREVU + i])
    if in2 and ev2 >= 0.0:
        acc[G_EST_SS] += ev2
        acc[G_EST_N] += 1.0
    for i in range(4):
        if u_app[i] != u_cmd[i]:
            acc[G_SAT + i] += 1.0
        acc[G_PREVU + i] = u_app[i]
    acc[G_HASPREV] = 1.0
    acc[G_PREVT] = t
    acc[G_NSTEPS] += 1.0
    acc[G_MAXTILT] = max(acc[G_MAXTILT], tilt)
    acc[G_TEND] = t


def metrics_from_accumulator(acc: np.ndarray, ms: np.ndarray, status: str) -> dict:
    """The dict of :func:`~quadtrack.analysis.run_metrics` (plus ``max_tilt_deg``).

    Parameters
    ----------
    acc : ndarray, shape (ACC_SIZE,)
        Filled by the compiled loop.
    ms : ndarray, shape (MS_SIZE,)
        The metric settings the loop used.
    status : str
        The run's status.
    """
    t_end = float(acc[G_TEND])
    reached1 = t_end >= ms[MS_S1_T1] - _TOL
    reached2 = t_end >= ms[MS_S2_T1] - _TOL
    names = ("x", "y", "z", "heading")

    def unit(a: str) -> str:
        return f"{a}_deg" if a == "heading" else f"{a}_m"

    conv, p2p, rms2, rms, max2, maxall, over = {}, {}, {}, {}, {}, {}, {}
    for i, a in enumerate(names):
        o = i * A_STRIDE
        tr = A_FIXED
        if ms[MS_SETTLING] != 0.0:
            tr = A_RELPEAK if acc[o + A_PEAK1] > 2.0 * acc[o + A_E0] else A_REL0
        if not reached1 or math.isnan(acc[o + A_T0]):
            c = math.nan
        elif acc[o + tr + T_LASTOUT] == 0.0:
            c = 0.0
        elif acc[o + tr + T_PREVOUT] != 0.0:
            c = math.nan
        else:
            c = float(acc[o + tr + T_TAFTER] - acc[o + A_T0])
        conv[a] = c
        n2 = acc[o + A_N2]
        ok2 = reached2 and n2 > 0
        p2p[unit(a)] = float(acc[o + A_MAX2] - acc[o + A_MIN2]) if ok2 else math.nan
        rms2[unit(a)] = math.sqrt(acc[o + A_SS2] / n2) if ok2 else math.nan
        max2[unit(a)] = float(acc[o + A_MAXABS2]) if ok2 else math.nan
        n = acc[o + A_N]
        rms[unit(a)] = math.sqrt(acc[o + A_SS] / n) if n > 0 else math.nan
        maxall[unit(a)] = float(acc[o + A_MAXABS]) if n > 0 else math.nan
        if a != "heading":
            band = ms[MS_POS_BAND]
            s0 = abs(acc[o + A_S0])
            over[a] = (100.0 * max(0.0, acc[o + A_OVER]) / s0
                       if reached1 and not math.isnan(acc[o + A_T0]) and s0 > band
                       else math.nan)
    n = acc[G_NSTEPS]
    return {
        "status": status,
        "t_end_s": t_end,
        "convergence_time_s": conv,
        "peak_to_peak": p2p,
        "rmse_stage2": rms2,
        "rmse": rms,
        "max_error_stage2": max2,
        "max_error": maxall,
        "saturated_fraction": {f"u{i + 1}": (float(acc[G_SAT + i] / n) if n else math.nan)
                               for i in range(4)},
        "control_effort_N2s": {f"u{i + 1}": float(acc[G_EFFORT + i]) for i in range(4)},
        "max_tilt_deg": math.degrees(acc[G_MAXTILT]),
        "overshoot_pct": over,
        "smoothness_N": {f"u{i + 1}": (float(acc[G_DU + i] / (n - 1)) if n > 1 else math.nan)
                         for i in range(4)},
        "estimate_rmse_mps": (math.sqrt(acc[G_EST_SS] / acc[G_EST_N])
                              if reached2 and acc[G_EST_N] > 0 else math.nan),
    }
