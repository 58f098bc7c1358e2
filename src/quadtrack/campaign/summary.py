"""Campaign statistics per controller, and the campaign figures."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from quadtrack.sim.status import COMPLETED

__all__ = ["campaign_figures", "format_summary", "summarize"]


def _stats(x: np.ndarray) -> dict[str, float]:
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"mean": math.nan, "median": math.nan, "p95": math.nan, "worst": math.nan}
    return {"mean": float(x.mean()), "median": float(np.median(x)),
            "p95": float(np.percentile(x, 95)), "worst": float(x.max())}


def summarize(df, order=None) -> dict[str, Any]:
    """Per controller: runs, failure rate, and mean / median / p95 / worst of the stage-2 3-D
    RMSE, the stage-2 largest error, the heading RMSE, plus the mean saturated fraction.

    Failed runs count in the failure rate: those that stopped (diverged, crashed, non-finite
    command), left out of the error statistics, and those that flew the whole flight but lost
    track (``lost_track``: a stage-2 error past ``metrics.lost_track_m``), kept in them, so that
    the statistics describe every completed flight. Invalid runs (draws that make no valid
    scenario) are counted apart (``invalid``) and left out of both.

    Parameters
    ----------
    df : pandas.DataFrame
        :func:`~quadtrack.campaign.load_results`.
    order : sequence of str, optional
        Controller order of the result (default: as they appear).
    """
    out: dict[str, Any] = {}
    names = list(order) if order is not None else list(dict.fromkeys(df["controller"]))
    for c in names:
        g_all = df[df["controller"] == c]
        bad = g_all["status"] == "invalid"
        g = g_all[~bad]
        ok = g["status"] == "ok"
        done = g["status"].isin(COMPLETED)
        valid = g.loc[done & g["rmse2_pos_m"].notna()]
        out[c] = {
            "runs": len(g),
            "invalid": int(bad.sum()),
            "failed": int((~ok).sum()),
            "failure_rate": float((~ok).mean()) if len(g) else math.nan,
            "failed_status": {s: int(n) for s, n in g.loc[~ok, "status"].value_counts().items()},
            "rmse2_pos_m": _stats(g.loc[done, "rmse2_pos_m"].to_numpy()),
            "max2_pos_m": _stats(g.loc[done, "max2_pos_m"].to_numpy()),
            "rmse2_heading_deg": _stats(g.loc[done, "rmse2_heading_deg"].to_numpy()),
            "saturated_fraction_mean": float(np.nanmean(
                g.loc[done, ["sat_u1", "sat_u2", "sat_u3", "sat_u4"]].to_numpy()))
            if done.any() else math.nan,
            "worst_run": (int(valid.loc[valid["rmse2_pos_m"].idxmax(), "run"])
                          if len(valid) else None),
        }
    return out


def format_summary(summary: dict[str, Any]) -> str:
    """A text table of :func:`summarize`."""
    lines = ["stage-2 errors over the campaign (completed runs, lost track included): "
             "mean / median / p95 / worst"
             + ("; invalid draws (not flown) are not counted as runs"
                if any(s.get("invalid") for s in summary.values()) else ""),
             f"{'controller':10s} {'runs':>5s} {'failed':>7s}  {'3-D RMSE [m]':>30s}  "
             f"{'largest error [m]':>30s}  {'heading RMSE [deg]':>30s}  {'sat.':>6s}"]

    def q(s):
        return " / ".join("n/a" if not math.isfinite(s[k]) else f"{s[k]:.3f}"
                          for k in ("mean", "median", "p95", "worst"))

    for c, s in summary.items():
        lines.append(f"{c:10s} {s['runs']:5d} {s['failure_rate']:7.1%}  {q(s['rmse2_pos_m']):>30s}"
                     f"  {q(s['max2_pos_m']):>30s}  {q(s['rmse2_heading_deg']):>30s}  "
                     f"{s['saturated_fraction_mean']:6.2%}"
                     + (f"  ({s['invalid']} invalid)" if s.get("invalid") else ""))
    why = [f"{c} " + ", ".join(f"{n} {st.replace('_', ' ')}"
                               for st, n in sorted(s["failed_status"].items(),
                                                   key=lambda kv: -kv[1]))
           for c, s in summary.items() if s.get("failed_status")]
    if why:
        lines.append("failed: " + "; ".join(why))
    if summary and all(not math.isfinite(s["rmse2_pos_m"]["mean"]) for s in summary.values()):
        lines.append("note: no flight reached the end of the stage-2 window, so its errors are "
                     "n/a; set metrics.stage2 to fit the flight (see results.parquet for the "
                     "whole-flight rmse_* columns)")
    return "\n".join(lines)


def campaign_figures(spec, df, outdir: str | Path) -> list[Path]:
    """Error distributions per controller, the CDF of the 3-D RMSE, and each controller's worst
    run re-flown with its trace."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from quadtrack.plotting.style import COLORS, RC
    from quadtrack.sim.engine import simulate

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    ctrls = [c for c in spec.controllers if c in set(df["controller"])]
    paths = []
    with plt.rc_context(RC):
        fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
        for ax, col, label in zip(axes, ("rmse2_pos_m", "max2_pos_m", "rmse2_heading_deg"),
                                  ("3-D RMSE, stage 2 [m]", "largest error, stage 2 [m]",
                                   "heading RMSE, stage 2 [deg]"), strict=True):
            data = [df.loc[(df.controller == c) & df.status.isin(COMPLETED), col].dropna()
                    .to_numpy()
                    for c in ctrls]
            keep = [i for i, d in enumerate(data) if d.size]
            if keep:
                parts = ax.violinplot([data[i] for i in keep], positions=keep, showmedians=True,
                                      widths=0.8)
                for body, i in zip(parts["bodies"], keep, strict=True):
                    body.set_facecolor(COLORS.get(ctrls[i], "#777777"))
                    body.set_alpha(0.55)
                ax.boxplot([data[i] for i in keep], positions=keep, widths=0.15,
                           showfliers=False)
            ax.set_xticks(range(len(ctrls)), ctrls)
            ax.set_yscale("log")
            ax.set_title(label, loc="left", fontsize=9.5)
        fig.suptitle(f"Campaign '{spec.name}': {spec.runs} runs", x=0.01, ha="left",
                     fontweight="bold")
        fig.tight_layout()
        p = outdir / "campaign_errors.png"
        fig.savefig(p)
        plt.close(fig)
        paths.append(p)

        fig, ax = plt.subplots(figsize=(6.5, 4))
        for c in ctrls:
            g = df[df.controller == c]
            x = np.sort(g["rmse2_pos_m"].to_numpy(dtype=float))
            x = np.where(np.isfinite(x), x, np.inf)  # failed runs never reach the top
            y = np.arange(1, len(x) + 1) / len(x)
            ax.step(x[np.isfinite(x)], y[np.isfinite(x)], where="post", color=COLORS.get(c),
                    label=c, lw=1.6)
        ax.set_xscale("log")
        ax.set_xlabel("3-D RMSE in stage 2 [m]")
        ax.set_ylabel("fraction of runs")
        ax.set_ylim(0, 1.02)
        ax.set_title("CDF of the tracking error (failed runs never reach 1)", loc="left")
        ax.legend()
        fig.tight_layout()
        p = outdir / "campaign_rmse_cdf.png"
        fig.savefig(p)
        plt.close(fig)
        paths.append(p)

        fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
        r = None
        for c in ctrls:
            g = df[(df.controller == c) & (df.status != "invalid")]
            failed = g[~g.status.isin(COMPLETED)]  # a run that stopped, or the worst
            # the worst by the stage-2 RMSE, or by the whole flight's if stage 2 was not flown
            key = "rmse2_pos_m" if g["rmse2_pos_m"].notna().any() else "rmse_pos_m"
            row = failed.iloc[0] if len(failed) else (
                g.loc[g[key].idxmax()] if g[key].notna().any() else None)
            if row is None:
                continue
            i = int(row["run"])
            r = simulate(spec.scenario_for(i), c)
            lab = f"{c}, run {i} ({r.status})"
            axes[0].plot(r["x"], r["y"], color=COLORS.get(c), lw=1.3, label=lab)
            axes[1].plot(r.t, np.linalg.norm(r.position_error(), axis=1), color=COLORS.get(c),
                         lw=1.2, label=lab)
        if r is not None:
            axes[0].plot(r["x_ref"], r["y_ref"], "k--", lw=1.0, label="reference")
        axes[0].set_xlabel("x [m]")
        axes[0].set_ylabel("y [m]")
        axes[0].set_title("worst run of each controller: top view", loc="left")
        axes[0].set_aspect("equal", adjustable="datalim")
        axes[1].set_yscale("log")
        axes[1].set_xlabel("t [s]")
        axes[1].set_ylabel("|P - P_d| [m]")
        axes[1].set_title("its position error", loc="left")
        if r is not None:
            axes[0].legend(fontsize=8)
        fig.tight_layout()
        p = outdir / "campaign_worst_runs.png"
        fig.savefig(p)
        plt.close(fig)
        paths.append(p)
    return paths
