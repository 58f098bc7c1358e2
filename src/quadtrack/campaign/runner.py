"""``quadtrack campaign``: run a campaign on all cores (or on a Dask cluster), resumably."""

from __future__ import annotations

import itertools
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from quadtrack._progress import Counter
from quadtrack.campaign.batch import auto_note, engine_choice, run_chunk, run_chunks
from quadtrack.campaign.spec import CampaignSpec, load_campaign_spec
from quadtrack.campaign.store import ResultStore, load_results
from quadtrack.errors import InputError
from quadtrack.study.outputs import check_writable, folder_lock, safe_name

__all__ = ["CampaignResult", "connect_scheduler", "fly_campaigns", "replay", "run_campaign"]

DEFAULT_OUT = Path("quadtrack-results")


@dataclass
class CampaignResult:
    """What a campaign produced.

    Attributes
    ----------
    out : Path
        Its folder.
    results : pandas.DataFrame
        One row per (run, controller) (:func:`~quadtrack.campaign.load_results`).
    summary : dict
        Per-controller statistics (:func:`~quadtrack.campaign.summary.summarize`).
    flown : int
        Closed loops flown by this call (0 when everything was already stored).
    timings : dict of str to float
    """

    out: Path
    results: Any
    summary: dict
    flown: int
    timings: dict = field(default_factory=dict)


#: Seconds a scheduler has to answer, and to have a worker (``$QUADTRACK_SCHEDULER_TIMEOUT``)
SCHEDULER_TIMEOUT = 30.0


def scheduler_timeout() -> float:
    """The bound on a scheduler's first answer and on its first worker [s]."""
    raw = os.environ.get("QUADTRACK_SCHEDULER_TIMEOUT")
    if raw is None:
        return SCHEDULER_TIMEOUT
    try:
        t = float(raw)
    except ValueError:
        t = -1.0
    if not 0 < t < 1e6:
        raise InputError("QUADTRACK_SCHEDULER_TIMEOUT", raw, "must be a number of seconds > 0")
    return t


def connect_scheduler(address):
    """A Dask client for ``address`` (a ``tcp://host:port`` string, a cluster or a client),
    with a worker to fly on.

    Raises :class:`InputError` (one line) if dask is missing, or the scheduler cannot be
    reached within 5 s, or does not answer as a Dask scheduler, or has no worker, within
    :func:`scheduler_timeout` seconds each (30 by default).
    """
    import threading

    try:
        from dask.distributed import Client
    except ImportError:
        raise InputError("--scheduler", str(address), "needs the dask extra: "
                         "pip install 'quadtrack[dask]'") from None
    if isinstance(address, Client):
        return address
    bound = scheduler_timeout()
    got: dict = {}

    def connect() -> None:  # in a thread: a peer that accepts and never answers cannot hang
        try:
            got["client"] = Client(address, timeout=f"{min(bound, 5.0)}s")
        except BaseException as err:  # any failure is the one line below
            got["error"] = err

    th = threading.Thread(target=connect, daemon=True, name="quadtrack-connect")
    th.start()
    th.join(bound + 5.0)
    if th.is_alive():
        raise InputError("--scheduler", str(address), f"did not answer as a Dask scheduler "
                         f"within {bound + 5.0:g} s (QUADTRACK_SCHEDULER_TIMEOUT)")
    if "error" in got:
        err = got["error"]
        how = "cannot be reached" if isinstance(err, OSError | TimeoutError) else "cannot be used"
        raise InputError("--scheduler", str(address),
                         f"{how} ({type(err).__name__}: {str(err)[:200]})") from None
    client = got["client"]
    try:
        client.wait_for_workers(1, timeout=bound)
    except Exception:  # a timeout, or a scheduler that went away
        client.close()
        raise InputError("--scheduler", str(address), f"has no worker after {bound:g} s "
                         "(start one: dask worker ADDRESS)") from None
    return client


def release(client, scheduler) -> None:
    """Close ``client`` where :func:`connect_scheduler` made it from an address (a client the
    caller passed stays open)."""
    if client is not None and client is not scheduler:
        client.close()


def _remote_chunk(payload: dict, pairs: list[tuple[int, str]]):
    spec = load_campaign_spec(payload["source"], base_data=payload["base"])
    return run_chunk(spec, pairs, engine=payload.get("engine"))


def campaign_periods(spec: CampaignSpec) -> int:
    """The control periods of a campaign's runs of one controller: what ``auto`` compares
    against :data:`~quadtrack.campaign.batch.AUTO_LANES_PERIODS`."""
    return spec.runs * spec.base.simulation.n_steps


def campaign_engine(spec: CampaignSpec, engine: str | None) -> str:
    """The batch engine a campaign uses: ``engine`` (or ``$QUADTRACK_ENGINE``); ``auto`` is
    ``lanes`` for campaigns whose runs of one controller hold at least
    :data:`~quadtrack.campaign.batch.AUTO_LANES_PERIODS` control periods (the batch engine's
    own threshold), else ``scalar``."""
    from quadtrack.campaign.batch import engine_for

    return engine_for(engine, campaign_periods(spec))


def resume_engine(store, engine: str | None, eng: str) -> str:
    """The engine a campaign in ``store`` flies on: the one it started on, recorded in the
    store (the engines agree to rounding, not bit for bit: a resumed campaign is bit-identical
    to one flown uninterrupted). ``eng`` is :func:`campaign_engine`'s choice for it; an engine
    asked for by name that is not the recorded one is refused once results are stored."""
    stored = store.meta("engine")
    if stored == eng:
        return eng
    done = store.done()
    if stored is None and done and engine_choice(engine) == "auto":
        # a store of an earlier version, which did not record its engine: its auto flew
        # campaigns of 256 runs or more on lanes
        eng = "lanes" if (store.meta("spec") or {}).get("runs", 0) >= 256 else "scalar"
    if stored is None or not done:  # nothing flown yet, or an earlier version's store
        store.set_meta("engine", eng)
        return eng
    if engine_choice(engine) != "auto":
        raise InputError("--engine", eng, f"{store.path.parent} holds a campaign started on "
                         f"the {stored} engine (the engines agree to rounding, not bit for "
                         f"bit); resume it with --engine {stored} or choose another --out")
    return stored


def _chunks(spec: CampaignSpec, done: set, runs_per_chunk: int):
    """The pending (run, controller) pairs, ``runs_per_chunk`` runs at a time, generated lazily:
    memory does not grow with the run count."""
    chunk: list[tuple[int, str]] = []
    n = 0
    for i in range(spec.runs):
        pairs = [(i, c) for c in spec.controllers if (i, c) not in done]
        if not pairs:
            continue
        chunk += pairs
        n += 1
        if n == runs_per_chunk:
            yield chunk
            chunk, n = [], 0
    if chunk:
        yield chunk


def _invalid_draws_note(spec: CampaignSpec, sample: int = 50) -> str | None:
    """A line saying how many of the first ``sample`` draws make an invalid scenario."""
    bad = []
    for i in range(min(sample, spec.runs)):
        try:
            spec.scenario_for(i)
        except InputError as err:
            bad.append((i, err))
    if not bad:
        return None
    i, err = bad[0]
    return (f"note: {len(bad)} of the first {min(sample, spec.runs)} draws make an invalid "
            f"scenario (run {i}: {err}); such runs are stored as 'invalid' and not flown")


def default_folder(spec: CampaignSpec, engine: str | None = None, *, runs: int | None = None,
                   gains: Sequence[str] = ()) -> str:
    """The default output folder of a campaign, named by what it holds: ``campaign-<name>``,
    then ``-<N>runs`` for a campaign cut to its first ``runs`` (``--runs``), the stems of the
    gains files it flies (``--gains``) and the engine where one is asked for (``--engine
    lanes``: a campaign resumes on the engine it started on, so the two engines' results never
    share a folder)."""
    from quadtrack.campaign.batch import engine_choice

    name = f"campaign-{safe_name(spec.name)}" + (f"-{runs}runs" if runs is not None else "")
    name += "".join(f"-{safe_name(g)}" for g in gains)
    choice = engine_choice(engine)
    return name + (f"-{choice}" if choice != "auto" else "")


def run_campaign(spec: CampaignSpec | str | Path, out: str | Path | None = None, *,
                 scheduler=None, runs_per_chunk: int | None = None, figures: bool = True,
                 progress: bool | None = None,
                 echo: Callable[[str], None] | None = print,
                 engine: str | None = None, stale: str = "refuse") -> CampaignResult:
    """Run (or resume) a campaign and write its results.

    Parameters
    ----------
    spec : CampaignSpec or path
        The campaign (a spec file is read with :func:`load_campaign_spec`).
    out : path, optional
        Output folder (default ``quadtrack-results/campaign-<name>``); an interrupted campaign in
        it is resumed.
    scheduler : str or dask client, optional
        Send chunks of runs to this Dask scheduler instead of the local engine.
    runs_per_chunk : int, optional
        Runs per chunk (default 8 locally, 16 on Dask; 64 with the lane engine, whose blocks of
        4 lanes (AVX2; 8 with AVX-512) then keep every core busy).
    figures : bool
    progress : bool, optional
        Force the progress bar on or off (default: on when stderr is a terminal).
    echo : callable or None
    engine : {"auto", "lanes", "scalar"}, optional
        The batch engine (:func:`campaign_engine`; default ``$QUADTRACK_ENGINE`` or ``auto``).
        Results agree to about 1e-10 relative, not bit for bit (the lanes' sin, cos, atan2 and
        asin are branch-free polynomials within 2 ulp of libm's).
    stale : {"refuse", "replace"}
        A folder holding another campaign, or results flown by other quadtrack code, is refused
        with one line (default) or emptied and flown again (:class:`ResultStore`).
    """
    say = echo or (lambda s: None)
    if not isinstance(spec, CampaignSpec):
        spec = load_campaign_spec(spec)
    if runs_per_chunk is not None and (isinstance(runs_per_chunk, bool)
                                       or not isinstance(runs_per_chunk, int)
                                       or runs_per_chunk < 1):
        raise InputError("--chunk", runs_per_chunk, "must be an integer >= 1")
    out_dir = check_writable(out if out is not None
                             else DEFAULT_OUT / default_folder(spec, engine))
    eng = campaign_engine(spec, engine)
    client = connect_scheduler(scheduler) if scheduler is not None else None
    out_dir.mkdir(parents=True, exist_ok=True)
    from quadtrack._files import check_output_file

    for name in ("results.parquet", "results.csv", "summary.json"):  # before anything flies
        check_output_file(out_dir / name)
    t0 = time.perf_counter()
    with folder_lock(out_dir, "campaign"):
        store = ResultStore(out_dir / "campaign.sqlite", spec, stale=stale)
        if store.replaced:
            say(f"{out_dir} held {store.replaced}: flying it again")
        try:
            chosen = eng
            eng = resume_engine(store, engine, eng)
            done = store.done()
            n_pending = spec.runs * len(spec.controllers) - len(done)
            where = f"Dask at {client.scheduler.address}" if client else \
                f"{os.cpu_count()} local cores"
            where += f", {eng} engine"
            where += (" (the engine it started on)" if eng != chosen
                      else auto_note(engine, campaign_periods(spec), " per controller"))
            say(f"quadtrack campaign '{spec.name}': {spec.runs} runs x {len(spec.controllers)} "
                f"controllers on {where}; {len(done)} stored, {n_pending} to fly")
            note = _invalid_draws_note(spec) if n_pending else None
            if note:
                say(note)
            bar = Counter(n_pending, spec.name, progress)
            chunks = _chunks(spec, done, runs_per_chunk
                             or (lane_chunk(spec) if eng == "lanes" and n_pending
                                 else 16 if client else 8))
            if client is None:
                fallback: dict[str, int] = {}
                for pairs in chunks:
                    rep: dict = {}
                    store.add(run_chunk(spec, pairs, engine=eng, report=rep))
                    for why, n in rep.get("fallback", {}).items():
                        fallback[why] = fallback.get(why, 0) + n
                    bar.update(len(pairs))
                for why, n in fallback.items():
                    say(f"lane engine: {n} runs flown on the scalar engine ({why})")
            else:
                _run_on_dask(client, spec, chunks, store, bar, eng)
            bar.close()
        finally:
            store.close()
    fly_s = time.perf_counter() - t0
    if n_pending:
        say(f"flew {n_pending} closed loops in {fly_s:.1f} s "
            f"({n_pending / fly_s:.1f} runs/s)")
    release(client, scheduler)
    return _finish(spec, out_dir, n_pending, figures, say, {"fly_s": fly_s})


#: Memory [bytes] a lane chunk's packed runs may hold (their noise and wind streams): a lane
#: campaign stays within about 1.5 times the scalar engine's peak
LANE_CHUNK_BYTES = 160e6


def lane_chunk(spec: CampaignSpec, limit: int = 64) -> int:
    """Runs per chunk of a lane campaign: at most ``limit``, fewer where a run's packed arrays
    are large (150 s of the F450's sensor noise and wind: 8.6 MB a run, 16 runs a chunk), a
    multiple of 8 (whole blocks of 8 or 4 lanes), at least 8."""
    import numpy as np

    from quadtrack.sim.engine import pack

    try:
        run = pack(spec.scenario_for(0), spec.controllers[0])
    except InputError:  # an invalid first draw: the default
        return limit
    nbytes = sum(v.nbytes for v in vars(run).values() if isinstance(v, np.ndarray))
    return int(max(8, min(limit, LANE_CHUNK_BYTES // max(nbytes, 1)) // 8 * 8))


def fly_campaigns(jobs: Sequence[tuple[CampaignSpec, str | Path]], *, engine: str | None = None,
                  runs_per_batch: int | None = None,
                  progress: Callable[[int, int], None] | None = None,
                  stale: str = "refuse") -> list[int]:
    """Fly the pending runs of several campaigns together on the local cores, storing each
    campaign's results in its folder (as :func:`run_campaign` would: a later
    :func:`run_campaign` on the folder finds them stored).

    Runs of several small campaigns (a bench suite's rungs) share batches, so that every core
    and every lane of a block works; each campaign keeps the engine it would have on its own
    (:func:`campaign_engine`), and a run's results do not depend on what it is flown with.

    Parameters
    ----------
    jobs : sequence of (CampaignSpec, path)
        Each campaign and its folder.
    engine : {"auto", "lanes", "scalar"}, optional
    runs_per_batch : int, optional
        (Run, controller) pairs per batch (default 256 on the lane engine, 64 on the scalar);
        a batch holds whole runs.
    progress : callable, optional
        ``progress(done, total)`` after each batch, in pairs.
    stale : {"refuse", "replace"}
        As for :func:`run_campaign`.

    Returns
    -------
    list of int
        Closed loops flown per job.
    """
    import contextlib

    from quadtrack import _validate as v

    engine_choice(engine)
    if runs_per_batch is not None:
        runs_per_batch = v.positive_int("runs_per_batch", runs_per_batch)
    flown = [0] * len(jobs)
    with contextlib.ExitStack() as stack:
        stores, pending, engines = [], [], []
        for spec, out in jobs:
            out = check_writable(out)
            out.mkdir(parents=True, exist_ok=True)
            stack.enter_context(folder_lock(out, "campaign"))
            store = ResultStore(out / "campaign.sqlite", spec, stale=stale)
            stack.callback(store.close)
            stores.append(store)
            pending.append(store.done())
            engines.append(resume_engine(store, engine, campaign_engine(spec, engine)))
        total = sum(s.runs * len(s.controllers) - len(d)
                    for (s, _), d in zip(jobs, pending, strict=True))

        def batches(eng: str, size: int):
            """Whole runs of the campaigns on engine ``eng``, about ``size`` pairs a batch."""
            batch, n = [], 0
            for j, (spec, _) in enumerate(jobs):
                if engines[j] != eng:
                    continue
                per = max(1, size // max(1, len(spec.controllers)))
                for pairs in _chunks(spec, pending[j], per):
                    batch.append((j, pairs))
                    n += len(pairs)
                    if n >= size:
                        yield batch
                        batch, n = [], 0
            if batch:
                yield batch

        done = 0
        for eng in dict.fromkeys(engines):
            for batch in batches(eng, runs_per_batch or (256 if eng == "lanes" else 64)):
                res = run_chunks([(jobs[j][0], pairs) for j, pairs in batch], engine=eng)
                for (j, _), r in zip(batch, res, strict=True):
                    stores[j].add(r)
                    flown[j] += len(r)
                    done += len(r)
                if progress is not None:
                    progress(done, total)
    return flown


def _run_on_dask(client, spec: CampaignSpec, chunks, store: ResultStore, bar,
                 engine: str = "scalar") -> None:
    """Submit chunks to the cluster, at most a few per worker in flight (memory stays bounded
    whatever the run count), storing each as it completes."""
    from dask.distributed import as_completed

    payload = {"source": spec.to_dict(), "base": spec.base.to_dict(), "engine": engine}
    workers = max(1, len(client.scheduler_info().get("workers", {})))
    limit = 4 * workers
    it = iter(chunks)
    futures = [client.submit(_remote_chunk, payload, pairs, pure=False)
               for pairs in itertools.islice(it, limit)]
    pending = as_completed(futures)
    for fut in pending:
        res = fut.result()
        store.add(res)
        bar.update(len(res))
        nxt = next(it, None)
        if nxt is not None:
            pending.add(client.submit(_remote_chunk, payload, nxt, pure=False))


def _finish(spec, out_dir: Path, flown: int, figures: bool, say, timings) -> CampaignResult:
    from quadtrack.campaign.summary import campaign_figures, format_summary, summarize
    from quadtrack.study.outputs import clear_outputs, write_atomic, write_json

    t1 = time.perf_counter()
    clear_outputs(out_dir)  # an earlier page or figures never outlive the results they drew
    _write_traces(spec, out_dir)
    df = load_results(out_dir)
    for name, writer in (("results.parquet", lambda p: df.to_parquet(p, index=False)),
                         ("results.csv", lambda p: df.to_csv(p, index=False))):
        write_atomic(out_dir / name, writer)
    summary = summarize(df, spec.controllers)
    write_json(out_dir / "summary.json", summary)
    say("")
    say(format_summary(summary))
    if figures:
        campaign_figures(spec, df, out_dir / "figures")
    timings["write_s"] = time.perf_counter() - t1
    say("")
    say(f"results in {out_dir}/: campaign.sqlite, results.parquet, results.csv, summary.json"
        + (", figures/" if figures else ""))
    return CampaignResult(out=out_dir, results=df, summary=summary, flown=flown,
                          timings=timings)


def _write_traces(spec, out_dir: Path) -> None:
    from quadtrack.sim.engine import simulate

    for i in spec.traces:
        for c in spec.controllers:
            path = out_dir / "traces" / f"run_{i:05d}_{c}.parquet"
            if not path.exists():
                path.parent.mkdir(exist_ok=True)
                simulate(spec.scenario_for(i), c).save(path, format="parquet")


def replay(out: str | Path, index: int, *, controllers: Sequence[str] | None = None,
           figures: bool = True, echo: Callable[[str], None] | None = print):
    """Re-fly run ``index`` of the campaign in ``out`` with full traces and figures.

    Writes to ``out/replay-<index>/`` and checks the replay against the stored metrics.

    Parameters
    ----------
    out : path
        The campaign's folder.
    index : int
        Run index.
    controllers : sequence of str, optional
        Default: the campaign's.
    figures : bool
    echo : callable or None
    """
    import math

    from quadtrack.campaign.store import flatten_metrics
    from quadtrack.study.run import run_scenario

    say = echo or (lambda s: None)
    out = Path(out)
    db_path = out / "campaign.sqlite"
    if not db_path.exists():
        raise InputError("DIR", str(out), "holds no campaign (no campaign.sqlite)")
    import json
    import sqlite3

    try:
        db = sqlite3.connect(f"{db_path.resolve().as_uri()}?mode=ro", uri=True)
        try:
            meta = dict(db.execute("SELECT key, value FROM meta"))
            stored = {c: json.loads(m) for c, m in db.execute(
                "SELECT controller, metrics FROM runs WHERE run = ?", (int(index),))}
        finally:
            db.close()
    except sqlite3.DatabaseError as err:
        raise InputError("DIR", str(out), f"campaign.sqlite cannot be read ({err})") from None
    if "spec" not in meta or "base" not in meta:
        raise InputError("DIR", str(out), "campaign.sqlite holds no campaign spec")
    spec = load_campaign_spec(json.loads(meta["spec"]), base_data=json.loads(meta["base"]))
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < spec.runs:
        raise InputError("RUN_INDEX", index, f"must be a run index in 0..{spec.runs - 1}")
    sc = spec.scenario_for(index)
    study = run_scenario(sc.replace(name=f"{spec.name}-run-{index}"),
                         out / f"replay-{index:05d}", controllers=controllers or spec.controllers,
                         figures=figures, echo=say)
    for c, m in study.metrics["controllers"].items():
        if c not in stored:
            say(f"{c}: not stored yet (run {index} did not finish in the campaign)")
            continue
        a, b = flatten_metrics(stored[c]), flatten_metrics(m)
        worst = max((abs(a[k] - b[k]) / max(1e-12, abs(b[k])) for k in a
                     if a[k] is not None and b[k] is not None), default=0.0)
        same = all((a[k] is None) == (b[k] is None) for k in a) and worst < 1e-9
        say(f"{c}: replay {'matches' if same else 'DIFFERS FROM'} the stored metrics "
            f"(largest relative difference {worst:.1e})" + ("" if same else "!"))
        if not same and not math.isfinite(worst):
            say("  (a metric is defined in one and not in the other)")
    return study
