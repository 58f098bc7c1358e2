"""Figures with the content of the paper's Figures 2-17, one PNG each.

Every time-series figure has a main panel over the whole flight and a detail panel where the
interesting part is (the saturated start for inputs and attitude, the disturbed stage for errors).
Stage 2 (disturbance on) is shaded.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from quadtrack.plotting.style import COLORS, LINEWIDTH, ORDER, RC
from quadtrack.sim.result import SimResult

__all__ = ["FIGURES", "paper_figures"]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def envelope(t: np.ndarray, y: np.ndarray, max_points: int = 2400) -> tuple[np.ndarray, np.ndarray]:
    """Thin ``(t, y)`` to about ``max_points`` keeping each bin's minimum and maximum.

    At figure resolution this draws the same picture as the full series (spikes survive) at a
    fraction of the cost.
    """
    n = t.size
    if n <= max_points:
        return t, y
    k = int(np.ceil(2 * n / max_points))
    m = n // k
    tb = t[: m * k].reshape(m, k)
    yb = y[: m * k].reshape(m, k)
    imin = np.argmin(yb, axis=1)
    imax = np.argmax(yb, axis=1)
    lo = np.minimum(imin, imax)
    hi = np.maximum(imin, imax)
    rows = np.arange(m)
    tt = np.empty(2 * m + (n - m * k))
    yy = np.empty_like(tt)
    tt[0:2 * m:2], tt[1:2 * m:2] = tb[rows, lo], tb[rows, hi]
    yy[0:2 * m:2], yy[1:2 * m:2] = yb[rows, lo], yb[rows, hi]
    tt[2 * m:], yy[2 * m:] = t[m * k:], y[m * k:]
    return tt, yy


def _window(t, y, lo, hi):
    m = (t >= lo) & (t <= hi)
    return t[m], y[m]


def _ordered(results: Mapping[str, SimResult]) -> list[tuple[str, SimResult]]:
    return [(c, results[c]) for c in ORDER if c in results] + [
        (c, r) for c, r in results.items() if c not in ORDER]


def _stage2(ax, results: Mapping[str, SimResult]) -> None:
    r = next(iter(results.values()))
    t0, t1 = r.scenario.metrics.stage2
    ax.axvspan(t0, min(t1, max(x.t_end for x in results.values())), color="#f3efe6", zorder=0,
               lw=0)


def _series(results, title, ylabel, get: Callable[[SimResult], np.ndarray], *,
            detail: tuple[float, float], detail_label: str, reference=None, limits=None,
            detail_ylim_from=None):
    plt = _plt()
    with plt.rc_context(RC):
        fig, (ax, axd) = plt.subplots(1, 2, figsize=(10.5, 3.4),
                                      gridspec_kw={"width_ratios": [2.2, 1]})
        series = [(c, r.t, get(r)) for c, r in _ordered(results)]
        for a, win in ((ax, None), (axd, detail)):
            _stage2(a, results)

            def thin(t, y, win=win):
                return envelope(*(_window(t, y, *win) if win else (t, y)))

            if reference is not None:
                a.plot(*thin(*reference), color=COLORS["reference"], lw=1.0, ls="--",
                       label="reference", zorder=3)
            if limits is not None:
                for lim in limits:
                    a.axhline(lim, color="#444444", lw=0.8, ls=":", zorder=1)
            for c, t, y in series:
                a.plot(*thin(t, y), color=COLORS.get(c), lw=LINEWIDTH.get(c, 1.2), label=c,
                       zorder=4)
        ax.set_title(title, loc="left")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(ylabel)
        ax.set_xlim(0, max(r.scenario.simulation.duration for r in results.values()))
        axd.set_xlim(*detail)
        axd.set_title(detail_label, loc="left", fontsize=9, fontweight="normal")
        axd.set_xlabel("t [s]")
        sel = [y[(t >= detail[0]) & (t <= detail[1])] for c, t, y in series
               if detail_ylim_from is None or c in detail_ylim_from]
        sel = [s[np.isfinite(s)] for s in sel if s.size]
        if sel and all(s.size for s in sel):
            lo = min(float(s.min()) for s in sel)
            hi = max(float(s.max()) for s in sel)
            if limits is not None:
                lo, hi = min(lo, *limits), max(hi, *limits)
            pad = 0.08 * (hi - lo) if hi > lo else 1e-3
            axd.set_ylim(lo - pad, hi + pad)
        ax.legend(loc="best", ncol=2)
        fig.tight_layout()
    return fig


def _stride(r: SimResult, points: int = 3000) -> int:
    return max(1, len(r.t) // points)


def _first_ref(results):
    r = next(iter(results.values()))
    return r


def _draw_paths(ax, results, axes: str) -> None:
    """Reference (dashed), every controller's path and the start, in the coordinates ``axes``
    (``"xyz"`` or ``"xy"``)."""
    r0 = _first_ref(results)
    s = _stride(r0)
    ax.plot(*(r0[f"{a}_ref"][::s] for a in axes), color="k", ls="--", lw=1.0,
            label="reference")
    for c, r in _ordered(results):
        s = _stride(r)
        ax.plot(*(r[a][::s] for a in axes), color=COLORS.get(c), lw=LINEWIDTH.get(c, 1.2),
                label=c)
    ax.scatter(*r0.scenario.initial.position[:len(axes)], color="k", s=18, zorder=5,
               label="start")
    for a in axes:
        getattr(ax, f"set_{a}label")(f"{a} [m]")


def fig02(results):
    """3D view of the trajectories."""
    plt = _plt()
    with plt.rc_context(RC):
        fig = plt.figure(figsize=(7.5, 6.0))
        ax = fig.add_subplot(projection="3d")
        _draw_paths(ax, results, "xyz")
        ax.set_title("Fig. 2 - 3D trajectory tracking", loc="left")
        ax.legend(loc="upper left")
        fig.tight_layout()
    return fig


def fig03(results):
    """Top view (x-y) of the trajectories."""
    plt = _plt()
    with plt.rc_context(RC):
        fig, ax = plt.subplots(figsize=(7.0, 5.0))
        _draw_paths(ax, results, "xy")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title("Fig. 3 - trajectory tracking, top view", loc="left")
        ax.legend(loc="best")
        fig.tight_layout()
    return fig


def _tracking(results, axis, num):
    r0 = _first_ref(results)
    return _series(results, f"Fig. {num} - {axis}-position tracking", f"{axis} [m]",
                   lambda r: r[axis], detail=(0, 20), detail_label="first 20 s",
                   reference=(r0.t, r0[f"{axis}_ref"]))


def _error(results, axis, num):
    i = "xyz".index(axis)
    s2 = _first_ref(results).scenario.metrics.stage2
    name = "altitude" if axis == "z" else f"{axis}-position"
    return _series(results, f"Fig. {num} - {name} tracking error", f"{axis} - {axis}_d [m]",
                   lambda r: r.position_error()[:, i], detail=(s2[0] - 2, s2[1]),
                   detail_label="stage 2 (disturbed), scaled to RAS-BSC",
                   detail_ylim_from=("RA-BSC", "RAS-BSC"))


def _attitude(results, angle, num):
    name = {"phi": "roll", "theta": "pitch", "psi": "yaw"}[angle]
    return _series(results, f"Fig. {num} - {name} attitude", f"{angle} [deg]",
                   lambda r: np.degrees(r[angle]), detail=(0, 10), detail_label="first 10 s")


def _input(results, i, num):
    r0 = _first_ref(results)
    from quadtrack.sim.engine import controller_input_limits

    lim = float(controller_input_limits(r0.scenario)[i - 1])
    limits = (lim,) if i == 1 else (-lim, lim)
    return _series(results, f"Fig. {num} - control signal u{i} (applied; dotted: limits)",
                   f"u{i} [N]", lambda r: r[f"u{i}"], detail=(0, 1),
                   detail_label="first second", limits=limits)


def fig17(results):
    """Norms of the saturation amounts dF and dU2."""
    plt = _plt()
    with plt.rc_context(RC):
        fig, axes = plt.subplots(2, 2, figsize=(10.5, 5.6), gridspec_kw={"width_ratios": [2.2, 1]})
        for row, (label, cols) in enumerate((("||dF|| [m/s^2]", ("dF_x", "dF_y", "dF_z")),
                                             ("||dU2|| [N]", ("dU2_u2", "dU2_u3", "dU2_u4")))):
            for col in range(2):
                a = axes[row, col]
                _stage2(a, results)
                win = (0, _first_ref(results).scenario.simulation.duration) if col == 0 else (0, 1)
                for c, r in _ordered(results):
                    if cols[0] not in r.columns:  # a controller without these internals
                        continue
                    n = np.sqrt(sum(r[k] ** 2 for k in cols))
                    a.plot(*envelope(*_window(r.t, n, *win)), color=COLORS.get(c),
                           lw=LINEWIDTH.get(c, 1.2), label=c)
                a.set_xlim(*win)
            axes[row, 0].set_ylabel(label)
        axes[0, 0].set_title("Fig. 17 - saturation amounts dF = sat(F) - F, dU2 = sat(U2) - U2",
                             loc="left")
        axes[0, 1].set_title("first second", loc="left", fontsize=9, fontweight="normal")
        for a in axes[1]:
            a.set_xlabel("t [s]")
        axes[0, 0].legend(loc="best")
        fig.tight_layout()
    return fig


#: File stem -> figure function.
FIGURES: dict[str, Callable] = {
    "fig02_trajectory_3d": fig02,
    "fig03_trajectory_xy": fig03,
    "fig04_x_tracking": lambda r: _tracking(r, "x", 4),
    "fig05_y_tracking": lambda r: _tracking(r, "y", 5),
    "fig06_z_tracking": lambda r: _tracking(r, "z", 6),
    "fig07_x_error": lambda r: _error(r, "x", 7),
    "fig08_y_error": lambda r: _error(r, "y", 8),
    "fig09_z_error": lambda r: _error(r, "z", 9),
    "fig10_roll": lambda r: _attitude(r, "phi", 10),
    "fig11_pitch": lambda r: _attitude(r, "theta", 11),
    "fig12_yaw": lambda r: _attitude(r, "psi", 12),
    "fig13_u1": lambda r: _input(r, 1, 13),
    "fig14_u2": lambda r: _input(r, 2, 14),
    "fig15_u3": lambda r: _input(r, 3, 15),
    "fig16_u4": lambda r: _input(r, 4, 16),
    "fig17_saturation_amounts": fig17,
}


_SHARED: dict = {}


def _render(job: tuple[str, str]) -> str:
    stem, outdir = job
    plt = _plt()
    fig = FIGURES[stem](_SHARED["results"])
    path = Path(outdir) / f"{stem}.png"
    fig.savefig(path)
    plt.close(fig)
    return str(path)



def _default_sigterm() -> None:
    """In a forked figure worker: the default SIGTERM action. The pool ends its workers with
    SIGTERM, and the handler the CLI installs (raise KeyboardInterrupt, to unwind staging
    folders) would print a traceback from a worker that was exiting anyway."""
    import signal

    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def paper_figures(results: Mapping[str, SimResult], outdir: str | Path,
                  workers: int | None = None) -> list[Path]:
    """Write the 16 figures (content of the paper's Figs. 2-17).

    Parameters
    ----------
    results : mapping of str to SimResult
        Controller name to its run.
    outdir : path
        Folder for the PNG files (created).
    workers : int, optional

    Notes
    -----
    With ``workers > 1`` (default: the CPU count, at most 4) the figures are drawn in forked
    worker processes that share ``results`` without copying; where ``fork`` is unavailable they
    are drawn in this process.
    """
    import multiprocessing as mp
    import os

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    jobs = [(stem, str(outdir)) for stem in FIGURES]
    workers = min(4, os.cpu_count() or 1) if workers is None else workers
    _SHARED["results"] = results
    try:
        if workers > 1 and "fork" in mp.get_all_start_methods():
            with mp.get_context("fork").Pool(workers, initializer=_default_sigterm) as pool:
                paths = pool.map(_render, jobs, chunksize=1)
        else:
            paths = [_render(j) for j in jobs]
    finally:
        _SHARED.clear()
    return [Path(p) for p in paths]
