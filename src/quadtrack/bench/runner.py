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

import hashlib
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadtrack._progress import Counter
from quadtrack.bench.suite import BenchSuite, load_suite
from quadtrack.campaign.runner import DEFAULT_OUT, connect_scheduler, fly_campaigns, run_campaign
from quadtrack.errors import InputError
from quadtrack.study.outputs import check_writable, folder_lock, safe_name, write_atomic

__all__ = ["BenchResult", "default_folder", "python_digest", "run_bench"]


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
              variants: Sequence[tuple[str, BenchSuite]] = (),
              echo: Callable[[str], None] | None = print) -> BenchResult:
    """Fly (or resume) a bench suite and write its leaderboard.

    Parameters
    ----------
    suite : BenchSuite, str or path
        ``"quick"``, ``"standard"``, a suite file, or a loaded suite.
    out : path, optional
        Output folder (default ``quadtrack-results/`` and :func:`default_folder`).
    controllers : sequence of str, optional
        Default: every registered controller.
    seeds : int, optional
        Seeds per rung (default: the suite's).
    python_controllers : mapping of str to callable, optional
        Controllers written in plain Python: ``{name: factory}``, ``factory(scenario)`` (or
        ``factory()``, a class say) returning an object with the
        :class:`~quadtrack.FlightController` protocol (docs/python-controller.md). They fly
        every rung and seed through :func:`~quadtrack.simulate_python` (slower, in this
        process; each rung's results are kept in
        ``rungs/<key>/python-<name>-<digest>.parquet``, keyed on the rung and
        :func:`python_digest`: a second call re-reads them until the controller's code or
        arguments change) and appear as ``<name> (Python)``.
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
    variants : sequence of (str, BenchSuite)
        More entries of the leaderboard: ``(label, suite)``, the same suite loaded for other
        controllers or with other gains (``quadtrack bench --gains FILE`` gives
        ``("PID [tuned-PID]", the suite for PID with the file's gains)``). Each flies every
        rung into ``rungs/<key>@<label>/`` and is ranked under its label beside the rest.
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
    ctrls = suite.rungs[0].spec.controllers
    out_dir = check_writable(out if out is not None else DEFAULT_OUT / default_folder(
        suite, variants=[label for label, _ in variants], python=list(python_controllers or ())))
    out_dir.mkdir(parents=True, exist_ok=True)
    from quadtrack._files import check_output_file

    for name in ("results.parquet", "results.csv", "summary.csv", "leaderboard.csv",
                 "leaderboard.md", "bench.json"):  # before anything flies
        check_output_file(out_dir / name)
    client = connect_scheduler(scheduler) if scheduler is not None else None
    keys = [r.key for r in suite.rungs]
    labels = list(ctrls) + [f"{p} (Python)" for p in python_controllers or {}]
    for label, vs in variants:
        if [r.key for r in vs.rungs] != keys:
            raise InputError("variants", label, f"is not suite {suite.name!r} (other rungs)")
        if label in labels:
            raise InputError("variants", label, "names an entry twice")
        labels.append(label)
    if suite.reference not in labels:
        say(f"note: the suite's reference {suite.reference} is not flown, so every score is "
            f"n/a; add it (--controllers ...,{suite.reference}) to rank the others")
    jobs = [(r.spec, out_dir / "rungs" / r.key, r, None) for r in suite.rungs]
    for label, vs in variants:
        jobs += [(r.spec, out_dir / "rungs" / f"{r.key}@{safe_name(label)}", r, label)
                 for r in vs.rungs]
    n_runs = sum(sp.spec.runs * len(sp.spec.controllers) for _, _, sp, _ in jobs)
    say(f"quadtrack bench '{suite.name}' v{suite.version}: {len(suite.rungs)} rungs x "
        f"{suite.seeds} seeds x {len(labels)} entries = {n_runs} runs"
        + (f" ({len(python_controllers)} in Python: {len(suite.rungs) * suite.seeds} each)"
           if python_controllers else ""))
    digests = {}  # each Python controller's code, read once for every rung
    for pname, factory in (python_controllers or {}).items():  # a broken one fails first
        _try_python(pname, factory, suite.rungs[0])
        digests[pname] = python_digest(factory)
    t0 = time.perf_counter()
    frames, flown = [], 0
    with folder_lock(out_dir, "bench"):
        if client is None:
            # the rungs' pending runs flown together, a few hundred at a time: every core
            # busy, lane blocks filled across rungs (each rung keeps its own engine)
            bar: list[Counter] = []

            def progress(done: int, total: int) -> None:
                if not bar:
                    bar.append(Counter(total, "bench", None if echo is not None else False))
                bar[0].update(done - bar[0].done)

            together = fly_campaigns([(sp, folder) for sp, folder, _, _ in jobs],
                                     engine=engine, runs_per_batch=runs_per_batch,
                                     progress=progress, stale="replace")
            flown = sum(together)
            if bar:
                bar[0].close()
        else:
            together = [0] * len(jobs)
        # rung by rung: gathered from the stores (flown above), or flown now on Dask, with
        # the Python controllers in this process
        slow = client is not None or bool(python_controllers)
        rungs_bar = Counter(len(jobs), "rungs", None if slow and echo is not None else False,
                            unit="rung")
        for spec, folder, rung, label in jobs:
            res = run_campaign(spec, folder, scheduler=client, figures=False, progress=False,
                               echo=None, engine=engine, stale="replace")
            flown += res.flown
            df = res.results.assign(family=rung.family, rung=rung.index, x=rung.x,
                                    label=rung.label, dt=rung.spec.base.simulation.dt)
            if label is not None:
                df = df.assign(controller=label)
            frames.append(df)
            for pname, factory in (python_controllers or {}).items() if label is None else ():
                frames.append(_python_rung(rung, pname, factory, out_dir / "rungs" / rung.key,
                                           digests[pname]).assign(
                    family=rung.family, rung=rung.index, x=rung.x, label=rung.label,
                    dt=rung.spec.base.simulation.dt))
            rungs_bar.update(1)
        rungs_bar.close()
    from quadtrack.campaign.runner import release

    release(client, scheduler)
    import pandas as pd

    runs = pd.concat(frames, ignore_index=True)
    summary = summarize_runs(runs, suite, controllers=labels)
    board = leaderboard(summary, suite)
    seconds = time.perf_counter() - t0
    from quadtrack.study.outputs import clear_outputs

    # an earlier bench's page, figures and rungs of another suite never outlive it
    keep = {folder.name for _, folder, _, _ in jobs}
    clear_outputs(out_dir, ("report.html", "figures",
                            *(f"rungs/{p.name}" for p in (out_dir / "rungs").glob("*")
                              if p.name not in keep)))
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


def _try_python(name: str, factory: Callable[..., Any], rung) -> None:
    """Fly ``factory``'s controller for two periods of ``rung``'s first seed: a factory or a
    step that fails does so in one line before the bench flies anything."""
    from quadtrack.sim.python_loop import simulate_python

    sc = rung.spec.scenario_for(0)
    sc = sc.with_overrides({"simulation.duration": 2 * sc.simulation.dt})
    try:
        simulate_python(sc, make_controller(factory, sc), name=name)
    except InputError:
        raise
    except Exception as err:  # the user's code
        raise InputError("--python-controller", name,
                         f"raised {type(err).__name__} in its first periods ({err}); "
                         "quadtrack.simulate_python(scenario, controller) shows the traceback "
                         "(docs/python-controller.md)") from None


def make_controller(factory: Callable[..., Any], scenario) -> Any:
    """``factory(scenario)``, or ``factory()`` for a factory that takes no argument (a class
    such as the README's ``MyPD``)."""
    import inspect

    try:
        params = inspect.signature(factory).parameters.values()
    except (TypeError, ValueError):  # a builtin: pass the scenario
        return factory(scenario)
    takes = any(p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD, p.VAR_POSITIONAL)
                for p in params)
    return factory(scenario) if takes else factory()


def default_folder(suite: BenchSuite, *, variants: Sequence[str] = (),
                   python: Sequence[str] = ()) -> str:
    """The default output folder of a bench, named by what it holds: ``bench-<suite>``, then
    the controllers where they are not every registered one, the variants' labels, the Python
    controllers and the seeds where they are not the suite file's (``bench-quick``,
    ``bench-quick-PID-PID-tuned-PID``, ``bench-standard-3seeds``), so that two different
    benches never share a folder; a name past 64 characters ends in a digest of the rest."""
    from quadtrack.control.registry import CONTROLLER_NAMES

    ctrls = list(suite.rungs[0].spec.controllers)
    parts = [suite.name]
    if ctrls != list(CONTROLLER_NAMES):
        parts.append("+".join(ctrls))
    parts += [v.replace(" [", "@").rstrip("]") for v in variants]
    parts += [f"py-{p}" for p in python]
    if suite.file_seeds is not None and suite.seeds != suite.file_seeds:
        parts.append(f"{suite.seeds}seeds")
    name = safe_name("bench-" + "-".join(parts), limit=1000)
    if len(name) > 64:
        name = name[:47].rstrip(".-") + "-" + hashlib.sha256(name.encode()).hexdigest()[:16]
    return name


def python_digest(factory: Callable[[Any], Any]) -> str | None:
    """Digest of what a Python controller's results depend on: the source of every module
    loaded from outside the installed packages (the factory's and what it imports), the
    factory's name, code and bound arguments (``functools.partial``), and quadtrack's code
    (:func:`~quadtrack.campaign.store.code_digest`). ``None`` when the factory's own source
    cannot be read (defined interactively, say): its results are then never re-read."""
    import functools
    import hashlib
    import sysconfig

    from quadtrack.campaign.store import code_digest

    h = hashlib.sha256(code_digest().encode())
    fn = factory
    while isinstance(fn, functools.partial):
        h.update(repr((fn.args, sorted(fn.keywords.items()))).encode())
        fn = fn.func
    module = sys.modules.get(getattr(fn, "__module__", None) or "")
    own = getattr(module, "__file__", None)
    if not own or not Path(own).is_file():
        return None
    h.update(f"{getattr(fn, '__module__', '')}:{getattr(fn, '__qualname__', repr(fn))}".encode())
    code = getattr(fn, "__code__", None)
    if code is not None:
        h.update(code.co_code + repr(code.co_consts).encode()
                 + repr(getattr(fn, "__defaults__", None)).encode())
    installed = {Path(p).resolve() for p in {sysconfig.get_paths()[k]
                                             for k in ("stdlib", "platstdlib", "purelib",
                                                       "platlib")}}
    for name, mod in sorted(sys.modules.items()):
        f = getattr(mod, "__file__", None)
        if not f or not f.endswith(".py") or name.split(".")[0] == "quadtrack":
            continue
        p = Path(f).resolve()
        if any(p.is_relative_to(d) for d in installed) or not p.is_file():
            continue
        h.update(name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def _python_rung(rung, name: str, factory: Callable[[Any], Any], folder: Path,
                 code: str | None):
    """Every seed of ``rung`` flown by a Python controller (kept in ``folder``, keyed on the
    rung's spec and ``code``, its :func:`python_digest`: a changed controller is flown
    again; ``None``: never stored)."""
    import pandas as pd

    from quadtrack.analysis.report import run_metrics
    from quadtrack.campaign.store import flatten_metrics, with_derived_columns
    from quadtrack.sim.python_loop import simulate_python

    key = None if code is None else hashlib.sha256(
        f"{rung.spec.digest}\0{code}".encode()).hexdigest()[:16]
    stem = f"python-{safe_name(name)}"
    path = folder / f"{stem}-{key}.parquet"
    for old in folder.glob(f"{stem}*.parquet"):  # results of another version never re-read
        if old != path:
            old.unlink()
    if key is not None and path.exists():
        return pd.read_parquet(path)
    rows = []
    for i in range(rung.spec.runs):
        sc = rung.spec.scenario_for(i)
        try:
            r = simulate_python(sc, make_controller(factory, sc), name=name)
        except InputError:
            raise
        except Exception as err:  # the user's code: one line naming where, not a traceback
            raise InputError("--python-controller", name,
                             f"raised {type(err).__name__} on rung {rung.key}, run {i} "
                             f"({err}); quadtrack.simulate_python(scenario, controller) shows "
                             "the traceback (docs/python-controller.md)") from None
        m = run_metrics(r)
        flat = {k: (float("nan") if v is None else v) for k, v in flatten_metrics(m).items()}
        rows.append({"run": i, "controller": r.controller, "seed": str(rung.spec.run_seed(i)),
                     "status": r.status, "wall_time_s": r.wall_time_s, **flat})
    df = with_derived_columns(pd.DataFrame(rows))
    if key is None:
        return df
    folder.mkdir(parents=True, exist_ok=True)
    write_atomic(path, lambda p: df.to_parquet(p, index=False))
    return df
