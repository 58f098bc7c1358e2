"""Tune every controller with the same budget, time it, and rank hand against tuned gains.

    python benchmarks/bench_tune.py [--trials 200] [--controllers RAS-BSC,PID] [--out DIR]

For each controller: ``quadtrack tune`` with the default training set (resumed if ``DIR`` holds
it), its wall time, trials flown and refused; then the quick bench leaderboard with the hand and
the tuned gains side by side (each tuned controller flown alone: RAS-BSC and RA-BSC share the
``[gains]`` table), scored by the bench's rule against hand RAS-BSC, and the held-out
validation per controller. The reference is flown with its hand gains when ``--controllers``
leaves it out. Prints Markdown; writes ``DIR/leaderboard.md``.
Needs the tune extra (pip install '.[tune]').
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np


def main() -> None:
    from quadtrack.errors import MissingExtraError, require

    try:  # needs the tune extra: pip install '.[tune]'
        require("optuna", "benchmarks/bench_tune.py")
    except MissingExtraError as err:
        raise SystemExit(str(err)) from None
    from quadtrack.bench.report import format_leaderboard, leaderboard, summarize_runs
    from quadtrack.bench.runner import run_bench
    from quadtrack.bench.stats import geomean
    from quadtrack.bench.suite import load_suite
    from quadtrack.control.gainsfile import load_gains_file
    from quadtrack.tune.constraints import TUNABLE
    from quadtrack.tune.tuner import run_tune

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--controllers", default=",".join(TUNABLE))
    ap.add_argument("--suite", default="quick")
    ap.add_argument("--out", default="quadtrack-results/tune-all")
    args = ap.parse_args()
    out = Path(args.out)
    ctrls = [c.strip() for c in args.controllers.split(",") if c.strip()]
    rows, frames, names = [], [], []
    for c in ctrls:
        t0 = time.perf_counter()
        r = run_tune(c, suite=args.suite, trials=args.trials, out=out / c, echo=None)
        dt = time.perf_counter() - t0
        df = r.trials
        v = r.validation
        rows.append((c, dt, r.flown, int(df["flown"].sum()), int((~df["flown"]).sum()),
                     int(df["feasible"].sum()), r.hand, r.best, v))
        print(f"{c}: {len(df)} trials in {dt:.1f} s this call ({r.seconds:.1f} s of trials, the "
              f"rest validation; {r.flown} flown by it); "
              f"{int(df['flown'].sum())} flown, {int((~df['flown']).sum())} refused by the "
              f"certificate, {int(df['feasible'].sum())} feasible", flush=True)
        if r.best is None:
            continue
        tg = load_gains_file(r.gains_file)
        hand = run_bench(args.suite, out / c / "validation" / "hand", controllers=[c],
                         figures=False, echo=None)
        tuned = run_bench(args.suite, out / c / "validation" / "tuned", controllers=[c],
                          figures=False, overrides=tg.overrides(), echo=None)
        frames += [hand.runs, tuned.runs.assign(controller=f"{c} (tuned)")]
        names += [c, f"{c} (tuned)"]
    print()
    print("| controller | wall [s] | flown / refused / feasible | hand objective | tuned "
          "objective | certificate | held-out rungs tuned/hand | held-out seeds tuned/hand |")
    print("|---|---:|---|---:|---:|---|---:|---:|")
    for c, dt, _, fl, ref, feas, hand, best, v in rows:
        g_r = geomean(v.loc[v["held_out"] == "rung", "ratio"]) if v is not None else np.nan
        g_s = geomean(v.loc[v["held_out"] == "seeds", "ratio"]) if v is not None else np.nan
        print(f"| {c} | {dt:.0f} | {fl} / {ref} / {feas} | {hand['values'][0]:.2f}"
              + ("" if hand["feasible"] else " (infeasible)") + " | "
              + (f"{best['values'][0]:.2f}" + ("" if best["feasible"] else
                                               f" ({best['failures']} failed runs)")
                 if best else "none") + " | "
              + (best["certificate"].split(" (")[0] if best else "") + f" | {g_r:.2f} | "
              f"{g_s:.2f} |")
    if not frames:
        return
    import pandas as pd

    suite = load_suite(args.suite)
    if suite.reference not in names:  # the score's reference, hand gains, flown here too
        ref = run_bench(args.suite, out / "reference", controllers=[suite.reference],
                        figures=False, echo=None)
        frames.insert(0, ref.runs)
        names.insert(0, suite.reference)
    runs = pd.concat(frames, ignore_index=True)
    summary = summarize_runs(runs, suite, controllers=names)
    board = leaderboard(summary, suite)
    text = format_leaderboard(board, suite)
    print()
    print(f"quick bench, hand and tuned gains ({args.trials} trials each), score against hand "
          f"{suite.reference}:")
    print(text)
    (out / "leaderboard.md").write_text(text + "\n")


if __name__ == "__main__":
    main()
