"""Summaries, the leaderboard and its figures.

Per rung and controller (``summary.csv``), over the rung's seeds: runs, failures with their
Wilson 95 % interval and reasons (the run stopped: crashed, diverged, non-finite command; or it
lost track: its largest stage-2 error along an axis exceeds the suite's ``lost_track_m``, 3 m in
the shipped suites: a controller that cannot follow a rung fails it, it does not just score a
large error);
over the runs that flew: the stage-2 3-D position RMSE (mean and percentile-bootstrap 95 %
interval, CVaR of the worst 10 %), the largest stage-2 error, the heading RMSE, the settling time
of x and its overshoot (steps), the smoothness (mean ``|u(k) - u(k-1)|`` per period of u1, and
of u2..u4 together), the saturated fraction (mean over u1..u4), the effort of u1, and the
velocity-estimate RMSE of the paper's ESO (RAS-BSC, RA-BSC).

**Score.** Per rung ``r``, each run's stage-2 3-D RMSE is capped at ``cap_r = max(0.1 m, 10 x the
median RMSE of the rung's successful runs over all controllers)`` and a failed run counts as
``cap_r``; ``E_rc`` is the mean over seeds. The score of controller ``c`` over a set of rungs is
the geometric mean of ``E_rc / E_r,ref`` (``ref``: the suite's reference controller, whose score
is 1): lower is better, 0.5 is "half the error of the reference on a typical rung", and a
failure costs ten typical errors. Draws stored as ``invalid`` (a scenario the draws made
impossible) are left out everywhere.

The cost per control step is the only measured, not computed, column: the fastest of three
flights of each family's first rung per controller, in this process; for a controller written in
plain Python (marked ``(Python)``), the median over its flights through the Python loop.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from quadtrack.bench.stats import bootstrap_ci, cvar, geomean, wilson

__all__ = ["bench_figures", "format_leaderboard", "leaderboard", "summarize_runs",
           "write_reports"]

METRIC = "rmse2_pos_m"


def summarize_runs(runs, suite, controllers=None) -> Any:
    """One row per (rung, controller); see the module docstring. ``controllers``: their order
    (default: the suite's)."""
    import pandas as pd

    rows = []
    df = runs.loc[runs["status"] != "invalid"].copy()
    lost = ((df["status"] == "ok") & (df["max2_pos_m"] > suite.lost_track_m)
            | (df["status"] == "lost_track"))
    df.loc[lost, "status"] = "lost track"
    if "reason" in df:  # crashed: tilt, box or ground
        crashed = (df["status"] == "crashed") & (df["reason"].fillna("") != "")
        df.loc[crashed, "status"] = "crashed (" + df.loc[crashed, "reason"] + ")"
    for rung in suite.rungs:
        g = df.loc[(df["family"] == rung.family) & (df["rung"] == rung.index)]
        okall = g.loc[g["status"] == "ok", METRIC].dropna()
        cap = max(0.1, 10.0 * float(okall.median())) if len(okall) else 10.0
        for c in controllers or rung.spec.controllers:
            h = g.loc[g["controller"] == c]
            ok = h.loc[h["status"] == "ok"]
            n, k = len(h), int((h["status"] != "ok").sum())
            fr, flo, fhi = wilson(k, n)
            reasons = h.loc[h["status"] != "ok", "status"].value_counts()
            e = ok[METRIC].dropna().to_numpy()
            seed = int.from_bytes(hashlib.sha256(f"{rung.key}/{c}".encode()).digest()[:4],
                                  "little")
            m, lo, hi = bootstrap_ci(e, seed=seed)
            capped = np.where((h["status"] == "ok") & h[METRIC].notna(),
                              np.minimum(h[METRIC].to_numpy(dtype=float), cap), cap)
            sat = ok[["sat_u1", "sat_u2", "sat_u3", "sat_u4"]].to_numpy(dtype=float)
            rows.append({
                "family": rung.family, "rung": rung.index, "x": rung.x, "label": rung.label,
                "controller": c, "runs": n, "failures": k, "failure_rate": fr,
                "failure_lo": flo, "failure_hi": fhi,
                "reasons": ", ".join(f"{s} {int(v)}" for s, v in reasons.items()),
                "rmse_m": m, "rmse_lo": lo, "rmse_hi": hi, "rmse_cvar10_m": cvar(e),
                "max_error_m": float(ok["max2_pos_m"].mean()) if len(ok) else math.nan,
                "heading_rmse_deg": float(ok["rmse2_heading_deg"].mean()) if len(ok)
                else math.nan,
                "settling_x_s": float(ok["conv_x_s"].mean()) if len(ok) else math.nan,
                "overshoot_x_pct": _mean(ok, "over_x_pct"),
                "smoothness_u1_N": _mean(ok, "smooth_u1_N"),
                "smoothness_moments_N": _mean(ok, "smooth_u2_N", "smooth_u3_N",
                                              "smooth_u4_N"),
                "estimate_rmse_mps": _mean(ok, "est_v_rmse_mps"),
                "saturated": float(np.nanmean(sat)) if sat.size else math.nan,
                "effort_u1_N2s": float(ok["effort_u1_N2s"].mean()) if len(ok) else math.nan,
                "cap_m": cap, "penalised_m": float(capped.mean()) if n else math.nan,
            })
    out = pd.DataFrame(rows)
    ref = out.loc[out["controller"] == suite.reference, ["family", "rung", "penalised_m"]]
    ref = ref.rename(columns={"penalised_m": "_ref"})
    out = out.merge(ref, on=["family", "rung"], how="left")
    out["ratio"] = out["penalised_m"] / out["_ref"]
    return out.drop(columns=["_ref"])


def _mean(frame, *cols: str) -> float:
    """Mean of the finite values of ``cols`` (nan if there are none or a column is missing)."""
    if not len(frame) or any(c not in frame for c in cols):
        return math.nan
    x = frame[list(cols)].to_numpy(dtype=float)
    return float(np.nanmean(x)) if np.isfinite(x).any() else math.nan


def leaderboard(summary, suite) -> Any:
    """One row per controller, best overall score first: the overall score, one per family,
    runs and failures."""
    import pandas as pd

    rows = []
    fams = [f["name"] for f in suite.families]
    for c, g in summary.groupby("controller", sort=False):
        row = {"controller": c, "score": geomean(g["ratio"])}
        for f in fams:
            row[f] = geomean(g.loc[g["family"] == f, "ratio"])
        row["runs"] = int(g["runs"].sum())
        row["failures"] = int(g["failures"].sum())
        rows.append(row)
    board = pd.DataFrame(rows).sort_values("score", kind="stable").reset_index(drop=True)
    board.insert(0, "rank", np.arange(1, len(board) + 1))
    return board


def _fmt(x: float, nd: int = 3) -> str:
    return "n/a" if not np.isfinite(x) else f"{x:.{nd}f}"


def format_leaderboard(board, suite, us: dict[str, float] | None = None) -> str:
    """The leaderboard as a Markdown table."""
    fams = [f["name"] for f in suite.families]
    head = ["rank", "controller", "score", *fams, "failed runs"] + (["µs/step"] if us else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, r in board.iterrows():
        cells = [str(r["rank"]), r["controller"], _fmt(r["score"], 2),
                 *(_fmt(r[f], 2) for f in fams), f"{r['failures']}/{r['runs']}"]
        if us:
            cells.append(_fmt(us.get(r["controller"], math.nan), 2))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def format_family_tables(summary, suite) -> str:
    """Per family: stage-2 3-D RMSE mean [95 % CI] and failures, one column per controller."""
    out = []
    ctrls = list(dict.fromkeys(summary["controller"]))
    for fam in suite.families:
        g = summary.loc[summary["family"] == fam["name"]]
        out.append(f"### {fam['name']}: {fam['title']}\n")
        out.append(f"| {fam['axis']} | " + " | ".join(ctrls) + " |")
        out.append("|" + "---|" * (len(ctrls) + 1))
        for k in sorted(set(g["rung"])):
            h = g.loc[g["rung"] == k].set_index("controller")
            cells = []
            for c in ctrls:
                r = h.loc[c]
                s = (f"{_fmt(r['rmse_m'])} [{_fmt(r['rmse_lo'])}, {_fmt(r['rmse_hi'])}]"
                     if np.isfinite(r["rmse_m"]) else "—")
                if r["failures"]:
                    s += f" ({r['failures']}/{r['runs']} failed)"
                cells.append(s)
            out.append(f"| {h['label'].iloc[0]} | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)


def format_rank_table(summary, suite) -> str:
    """Rank of each controller on each rung (1 = the smallest penalised error; ties share the
    better rank), and its mean rank."""
    ctrls = list(dict.fromkeys(summary["controller"]))
    lines = ["| rung | " + " | ".join(ctrls) + " |", "|" + "---|" * (len(ctrls) + 1)]
    ranks: dict[str, list[float]] = {c: [] for c in ctrls}
    for rung in suite.rungs:
        g = summary.loc[(summary["family"] == rung.family) & (summary["rung"] == rung.index)]
        r = g.set_index("controller")["penalised_m"].rank(method="min")
        for c in ctrls:
            ranks[c].append(float(r.get(c, np.nan)))
        lines.append(f"| {rung.family}: {rung.label} | "
                     + " | ".join(_fmt(r.get(c, np.nan), 0) for c in ctrls) + " |")
    lines.append("| **mean rank** | " + " | ".join(
        f"**{np.nanmean(ranks[c]):.1f}**" for c in ctrls) + " |")
    return "\n".join(lines)


def step_costs(suite, repeats: int = 3, periods: int = 3000) -> dict[str, float]:
    """µs per control step of each controller: the fastest of ``repeats`` flights of the
    first ``periods`` control periods of each family's first rung (seed 0), median over the
    families. (The whole flights cost as much as a quick suite's lane blocks; on the quick
    suite the first 3000 periods give each controller's figure within 2 % of the whole
    flights'.)"""
    import dataclasses
    import time

    from quadtrack.sim.engine import pack
    from quadtrack.sim.layout import N_COLUMNS

    per: dict[str, list[float]] = {}
    firsts = [r for r in suite.rungs if r.index == 0]
    for rung in firsts:
        sc = rung.spec.scenario_for(0)
        for c in rung.spec.controllers:
            run = pack(sc, c)
            run = dataclasses.replace(run, n_steps=min(run.n_steps, periods))
            rec = np.empty((1, N_COLUMNS))
            ws = run.workspace()
            x = run.x0.copy()
            best = math.inf
            for _ in range(repeats):
                x[:] = run.x0
                t0 = time.perf_counter()
                _, _, periods = run.fly(x, rec, run.n_steps + 1, workspace=ws)
                best = min(best, (time.perf_counter() - t0) / max(periods, 1))
            per.setdefault(c, []).append(1e6 * best)
    return {c: float(np.median(v)) for c, v in per.items()}


def write_reports(out: Path, suite, runs, summary, board, *, seconds: float,
                  flown: int) -> dict[str, float]:
    """Write results.parquet / .csv, summary.csv, leaderboard.md / .csv and bench.json."""
    import quadtrack
    from quadtrack.study.outputs import write_json

    us = step_costs(suite)
    for c in [c for c in dict.fromkeys(runs["controller"]) if c not in us]:
        h = runs.loc[(runs["controller"] == c) & runs["t_end_s"].notna()]
        per = h["wall_time_s"] / (h["t_end_s"] / h["dt"])
        us[c] = float(1e6 * per.median())
    board = board.assign(us_per_step=board["controller"].map(us))

    from quadtrack.study.outputs import write_atomic

    def put(name: str, writer) -> None:
        write_atomic(out / name, writer)

    runs_out = runs.copy()
    for col in [c for c in runs_out.columns if c.startswith("param:")]:
        runs_out[col] = runs_out[col].map(lambda v: json.dumps(np.asarray(v).tolist()))
    put("results.parquet", lambda p: runs_out.to_parquet(p, index=False))
    put("results.csv", lambda p: runs_out.to_csv(p, index=False))
    put("summary.csv", lambda p: summary.to_csv(p, index=False))
    put("leaderboard.csv", lambda p: board.to_csv(p, index=False))
    meta = {"suite": suite.name, "suite_version": suite.version, "suite_digest": suite.digest(),
            "quadtrack_version": quadtrack.__version__, "seeds": suite.seeds,
            "seed": suite.seed, "reference": suite.reference,
            "controllers": list(dict.fromkeys(summary["controller"])),
            "families": [dict(f) for f in suite.families],
            "rungs": [{"family": r.family, "index": r.index, "x": r.x, "label": r.label,
                       "campaign_seed": r.spec.seed} for r in suite.rungs],
            "runs": len(runs), "flown_by_last_call": flown, "seconds": seconds,
            "us_per_step": us}
    write_json(out / "bench.json", meta)
    text = [f"# quadtrack bench: suite `{suite.name}` v{suite.version}",
            "",
            f"quadtrack {quadtrack.__version__}, suite digest `{suite.digest()}`, "
            f"{suite.seeds} seeds per rung (master seed {suite.seed}), {len(runs)} runs; "
            f"score: geometric mean over rungs of the penalised stage-2 3-D RMSE relative to "
            f"{suite.reference} (lower is better; docs/bench.md).",
            "", format_leaderboard(board, suite, us), "",
            "Stage-2 3-D position RMSE [m], mean over the successful seeds [bootstrap 95 % "
            "interval]:", "", format_family_tables(summary, suite),
            "## Ranks per rung", "",
            "By the penalised error (a failed run counts as the rung's cap):", "",
            format_rank_table(summary, suite), ""]
    put("leaderboard.md", lambda p: Path(p).write_text("\n".join(text)))
    return us


def bench_figures(suite, summary, outdir: Path) -> list[Path]:
    """Per family: RMSE against the rung with 95 % bands per controller (failed runs marked);
    and the failure map (rung x controller)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from quadtrack.plotting.style import COLORS, RC, is_variant

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    ctrls = list(dict.fromkeys(summary["controller"]))
    paths = []
    with plt.rc_context(RC):
        fams = suite.families
        ncol = 3
        nrow = math.ceil(len(fams) / ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.2 * nrow), squeeze=False)
        for ax, fam in zip(axes.flat, fams, strict=False):
            g = summary.loc[summary["family"] == fam["name"]]
            categorical = fam["axis"] == "rung"
            span = (len(set(g["rung"])) - 1 if categorical
                    else float(g["x"].max() - g["x"].min())) or 1.0
            for j, c in enumerate(ctrls):
                h = g.loc[g["controller"] == c].sort_values("x")
                xs = np.arange(len(h)) if categorical else h["x"].to_numpy()
                col = COLORS.get(c)
                ax.plot(xs, h["rmse_m"], "--o" if is_variant(c) else "-o", color=col, lw=1.4,
                        ms=3.5, label=c)
                ax.fill_between(xs, h["rmse_lo"], h["rmse_hi"], color=col, alpha=0.18, lw=0)
                failed = h["failures"].to_numpy() > 0
                if failed.any():  # side by side, so that coinciding failures stay visible
                    dx = 0.012 * span * (j - (len(ctrls) - 1) / 2)
                    ax.scatter(np.asarray(xs, dtype=float)[failed] + dx,
                               h["cap_m"].to_numpy()[failed], marker="x", color=col, s=26,
                               zorder=5)
            if categorical:
                labels = g.drop_duplicates("rung").sort_values("x")["label"]
                ax.set_xticks(np.arange(len(labels)), labels, rotation=20, ha="right")
            ax.set_xlabel(fam.get("title", fam["name"]) if categorical else fam["axis"])
            ax.set_yscale("log")
            ax.set_title(fam["name"])
            ax.set_ylabel("3-D RMSE, stage 2 [m]")
        for ax in list(axes.flat)[len(fams):]:
            ax.axis("off")
        handles, labels = axes.flat[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncol=len(ctrls), frameon=False)
        fig.suptitle(f"quadtrack bench '{suite.name}': mean over seeds with 95 % bootstrap "
                     "bands; x = a failed run (plotted at the rung's cap)")
        fig.tight_layout(rect=(0, 0.05, 1, 0.96))
        p = outdir / "ladders.png"
        fig.savefig(p)
        plt.close(fig)
        paths.append(p)

        keys = [(r.family, r.index, r.label) for r in suite.rungs]
        mat = np.full((len(keys), len(ctrls)), np.nan)
        for i, (f, k, _) in enumerate(keys):
            for j, c in enumerate(ctrls):
                h = summary.loc[(summary["family"] == f) & (summary["rung"] == k)
                                & (summary["controller"] == c)]
                if len(h):
                    mat[i, j] = h["failure_rate"].iloc[0]
        fig, ax = plt.subplots(figsize=(1.1 * len(ctrls) + 2.5, 0.28 * len(keys) + 1.2))
        im = ax.imshow(mat, cmap="Reds", vmin=0, vmax=1, aspect="auto")
        ax.set_xticks(np.arange(len(ctrls)), ctrls, rotation=30, ha="right")
        ax.set_yticks(np.arange(len(keys)), [f"{f}: {lab}" for f, _, lab in keys])
        for i in range(len(keys)):
            for j in range(len(ctrls)):
                if np.isfinite(mat[i, j]) and mat[i, j] > 0:
                    ax.text(j, i, f"{100 * mat[i, j]:.0f}%", ha="center", va="center",
                            fontsize=7, color="white" if mat[i, j] > 0.6 else "black")
        ax.grid(False)
        fig.colorbar(im, ax=ax, label="failure rate")
        ax.set_title("failures per rung")
        fig.tight_layout()
        p = outdir / "failures.png"
        fig.savefig(p)
        plt.close(fig)
        paths.append(p)
    return paths
