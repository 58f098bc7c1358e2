"""``quadtrack bench``: fly a suite through the campaign engine, resumably, and rank the results.

Each rung is a campaign in ``<out>/rungs/<family>-<k>/`` (its own SQLite store: a killed bench
resumes where it stopped, rung by rung and run by run, and the same command gives bit-identical
numbers). When every rung is stored, the runs are gathered into ``results.parquet`` /
``results.csv``, summarised per rung and controller (``summary.csv``: means with bootstrap 95 %
intervals over seeds, CVaR of the worst 10 %, failure rate with its Wilson interval and reasons)
and ranked (``leaderboard.md``, ``leaderboard.csv``; the score is defined in
:mod:`quadtrack.bench.report`), with figures in ``figures/``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadtrack.bench.suite import BenchSuite, load_suite
from quadtrack.campaign.runner import DEFAULT_OUT, connect_scheduler, fly_campaigns, run_campaign
from quadtrack.study.outputs import check_writable, folder_lock, safe_name

__all__ = ["BenchResult", "run_bench"]


@dataclass
class BenchResult:
    """What a bench produced.

    Attributes
    ----------
    out : Path
    runs : pandas.DataFrame
        One row per (rung, seed, controller).
    summary : pandas.DataFrame
        One row per (rung, controller).
    leaderboard : pandas.DataFrame
        One row per controller, best first.
    flown : int
        Closed loops flown by this call.
    seconds : float
    """

    out: Path
    runs: Any
    summary: Any
    leaderboard: Any
    flown: int
    seconds: float


def run_bench(suite: BenchSuite | str | Path = "quick", out: str | Path | None = None, *,
              controllers: Sequence[str] | None = None, seeds: int | None = None,
              python_controllers: Mapping[str, Callable[[Any], Any]] | None = None,
              scheduler=None, figures: bool = True, overrides: Mapping[str, Any] | None = None,
              engine: str | None = None, runs_per_batch: int | None = None,
              echo: Callable[[str], None] | None = print) -> BenchResult:
    """Fly (or resume) a bench suite and write its leaderboard.

    Parameters
    ----------
    suite : BenchSuite, str or path
        ``"quick"``, ``"standard"``, a suite file, or a loaded suite.
    out : path, optional
        Output folder (default ``quadtrack-results/bench-<suite>``).
    controllers : sequence of str, optional
        Default: every registered controller.
    seeds : int, optional
        Seeds per rung (default: the suite's).
    python_controllers : mapping of str to callable, optional
        Controllers written in plain Python: ``{name: factory}``, ``factory(scenario)`` returning
        an object with the :class:`~quadtrack.FlightController` protocol. They fly every rung
        and seed through :func:`~quadtrack.simulate_python` (slower, in this process; each
        rung's results are kept in ``rungs/<key>/python-<name>.parquet``, so a second call
        re-reads them) and appear as ``<name> (Python)``.
    scheduler : str or dask client, optional
        Fly the runs on this Dask scheduler.
    figures : bool
    overrides : mapping, optional
        Dotted-path scenario changes for every rung (e.g. a gains file's
        :meth:`~quadtrack.control.gainsfile.TunedGains.overrides`).
    engine : {"auto", "lanes", "scalar"}, optional
        The batch engine of each rung's campaign (default ``$QUADTRACK_ENGINE`` or ``auto``,
        which keeps a suite's small rungs scalar: see :func:`~quadtrack.campaign.run_campaign`).
    runs_per_batch : int, optional
        Locally, the rungs' runs are flown together, this many (run, controller) pairs at a
        time (default 256 on the lane engine, 64 on the scalar:
        :func:`~quadtrack.campaign.fly_campaigns`); a killed bench keeps every batch flown.
    echo : callable or None
    """
    from quadtrack.bench.report import bench_figures, leaderboard, summarize_runs, write_reports
    from quadtrack.campaign.batch import engine_choice

    say = echo or (lambda s: None)
    engine_choice(engine)  # a bad name is refused before anything is written
    if runs_per_batch is not None:
        from quadtrack._validate import positive_int

        positive_int("runs_per_batch", runs_per_batch)
    if not isinstance(suite, BenchSuite):
        suite = load_suite(suite, controllers=controllers, seeds=seeds, overrides=overrides)
    out_dir = check_writable(out if out is not None
                             else DEFAULT_OUT / f"bench-{safe_name(suite.name)}")
    client = connect_scheduler(scheduler) if scheduler is not None else None
    out_dir.mkdir(parents=True, exist_ok=True)
    ctrls = suite.rungs[0].spec.controllers
    n_runs = sum(r.spec.runs for r in suite.rungs) * len(ctrls)
    say(f"quadtrack bench '{suite.name}' v{suite.version}: {len(suite.rungs)} rungs x "
        f"{suite.seeds} seeds x {len(ctrls)} controllers = {n_runs} runs")
    t0 = time.perf_counter()
    frames, flown = [], 0
    tty = sys.stderr.isatty()
    with folder_lock(out_dir, "bench"):
        if client is None:
            # the rungs' pending runs flown together, a few hundred at a time: every core
            # busy, lane blocks filled across rungs (each rung keeps its own engine)
            def progress(done: int, total: int) -> None:
                line = (f"  {done}/{total} runs in {time.perf_counter() - t0:.1f} s")
                if tty:
                    sys.stderr.write("\r" + line.ljust(70))
                    sys.stderr.flush()
                else:
                    say(line)

            together = fly_campaigns([(r.spec, out_dir / "rungs" / r.key)
                                      for r in suite.rungs], engine=engine,
                                     runs_per_batch=runs_per_batch, progress=progress)
            flown = sum(together)
            if tty and flown:
                sys.stderr.write("\n")
        else:
            together = [0] * len(suite.rungs)
        for i, rung in enumerate(suite.rungs):
            t1 = time.perf_counter()
            res = run_campaign(rung.spec, out_dir / "rungs" / rung.key, scheduler=client,
                               figures=False, progress=False, echo=None, engine=engine)
            flown += res.flown
            df = res.results.assign(family=rung.family, rung=rung.index, x=rung.x,
                                    label=rung.label, dt=rung.spec.base.simulation.dt)
            frames.append(df)
            for pname, factory in (python_controllers or {}).items():
                frames.append(_python_rung(rung, pname, factory,
                                           out_dir / "rungs" / rung.key).assign(
                    family=rung.family, rung=rung.index, x=rung.x, label=rung.label,
                    dt=rung.spec.base.simulation.dt))
            line = (f"  [{i + 1}/{len(suite.rungs)}] {rung.family} {rung.label}: "
                    + (f"{res.flown} runs in {time.perf_counter() - t1:.1f} s" if res.flown
                       else f"{together[i]} runs" if together[i] else "stored"))
            if tty:
                sys.stderr.write("\r" + line.ljust(70))
                sys.stderr.flush()
            else:
                say(line)
    if tty:
        sys.stderr.write("\n")
    import pandas as pd

    runs = pd.concat(frames, ignore_index=True)
    summary = summarize_runs(runs, suite, controllers=list(dict.fromkeys(runs["controller"])))
    board = leaderboard(summary, suite)
    seconds = time.perf_counter() - t0
    us = write_reports(out_dir, suite, runs, summary, board, seconds=seconds, flown=flown)
    if figures:
        bench_figures(suite, summary, out_dir / "figures")
    say("")
    from quadtrack.bench.report import format_leaderboard

    say(format_leaderboard(board, suite, us))
    say("")
    say(f"{flown} runs flown in {seconds:.1f} s; results in {out_dir}/: leaderboard.md, "
        "leaderboard.csv, summary.csv, results.parquet, results.csv, bench.json"
        + (", figures/" if figures else ""))
    return BenchResult(out_dir, runs, summary, board, flown, seconds)


def _python_rung(rung, name: str, factory: Callable[[Any], Any], folder: Path):
    """Every seed of ``rung`` flown by a Python controller (kept in ``folder``)."""
    import os

    import pandas as pd

    from quadtrack.analysis.report import run_metrics
    from quadtrack.campaign.store import flatten_metrics, with_derived_columns
    from quadtrack.sim.python_loop import simulate_python

    path = folder / f"python-{safe_name(name)}.parquet"
    if path.exists():
        return pd.read_parquet(path)
    rows = []
    for i in range(rung.spec.runs):
        sc = rung.spec.scenario_for(i)
        r = simulate_python(sc, factory(sc), name=name)
        m = run_metrics(r)
        flat = {k: (float("nan") if v is None else v) for k, v in flatten_metrics(m).items()}
        rows.append({"run": i, "controller": r.controller, "seed": str(rung.spec.run_seed(i)),
                     "status": r.status, "wall_time_s": r.wall_time_s, **flat})
    df = with_derived_columns(pd.DataFrame(rows))
    folder.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    df.to_parquet(tmp, index=False)
    os.replace(tmp, path)
    return df
