"""The batch engine: many closed loops at once, compiled and parallel over runs.

A chunk of (run, controller) pairs is packed into stacked arrays (padded to the chunk's largest
run) and flown by one ``prange`` loop that calls the same compiled closed loop as
:func:`quadtrack.simulate`, folding each run's metrics into an accumulator instead of recording
a trace.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from contextlib import nullcontext
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numba import prange

from quadtrack._jit import kernel
from quadtrack._progress import step
from quadtrack.analysis.streaming import ACC_SIZE, MS_SIZE, metrics_from_accumulator
from quadtrack.errors import InputError
from quadtrack.sim.engine import PackedRun, pack, with_controller
from quadtrack.sim.layout import N_COLUMNS
from quadtrack.sim.loop import Buffers, RunArrays, buffers, closed_loop, crash_reason
from quadtrack.sim.status import STATUS_NAMES, flight_status

__all__ = ["RunResult", "fly_batch", "run_chunk", "run_chunks"]


@dataclass(frozen=True)
class RunResult:
    """What one (run, controller) pair produced."""

    run: int
    controller: str
    seed: str
    params: dict[str, Any]
    status: str
    metrics: dict[str, Any]
    wall_time_s: float


@kernel(parallel=True)
def _batch(kinds, x0s, n_steps, dts, n_subs, runs, accs, recs, bufs, ring_lens, status,
           periods):
    for r in prange(kinds.shape[0]):
        run = RunArrays(runs.vehicle[r], runs.model[r], runs.umax_plant[r], runs.umax_model[r],
                        runs.options[r], runs.disturbance[r], runs.reference[r], runs.gains[r],
                        runs.eso[r], runs.bounds[r], runs.plant[r], runs.actuation[r],
                        runs.sensors[r], runs.faults[r], runs.noise[r], runs.wind[r],
                        runs.metrics[r], runs.nav[r])
        buf = Buffers(bufs.scratch[r], bufs.plant[r], bufs.eso[r], bufs.ring[r, :ring_lens[r]])
        st, _, per = closed_loop(kinds[r], x0s[r], n_steps[r], dts[r], n_subs[r], run, accs[r],
                                 recs[r], n_steps[r] + 1, buf)
        status[r] = st
        periods[r] = per


def _stack(arrays: Sequence[np.ndarray], fill: float = 0.0) -> np.ndarray:
    shape = tuple(max(a.shape[i] for a in arrays) for i in range(arrays[0].ndim))
    out = np.full((len(arrays), *shape), fill, dtype=arrays[0].dtype)
    for k, a in enumerate(arrays):
        out[(k, *tuple(slice(0, s) for s in a.shape))] = a
    return out


#: Padding of the arrays whose length differs between runs (faults: an unused row is -1).
_FILL = {"faults": -1.0}


#: Engines that fly a batch (``engine`` argument, or ``$QUADTRACK_ENGINE``).
ENGINES = ("auto", "lanes", "scalar")
#: ``auto`` flies the runs of one lane program in lanes when they hold at least this many
#: control periods together: fewer do not repay its trace and, the first time on a machine, its
#: compile (docs/lanes.md: the break-even with an empty lane cache, measured on the robustness
#: campaign and a paper-plant one, ``benchmarks/bench_engine_choice.py``). A count of
#: periods, not of runs, and a property of the runs alone, not of what the cache holds: a spec
#: flies on the same engine, with the same results, on every machine and every time.
AUTO_LANES_PERIODS = 6_000_000


def _fly_scalar(runs: Sequence[PackedRun]):
    R = len(runs)
    # every per-run array stacked along a leading run axis (padded where lengths differ: the
    # controllers' gains, faults, noise and wind)
    stacked = RunArrays(*(_stack([getattr(r, name) for r in runs], _FILL.get(name, 0.0))
                          for name in RunArrays._fields))
    ring_lens = np.array([r.ring_len for r in runs], dtype=np.int64)
    accs = np.zeros((R, ACC_SIZE))
    recs = np.zeros((R, 1, N_COLUMNS))
    bufs = buffers(int(ring_lens.max()), runs=R)
    status = np.zeros(R, dtype=np.int64)
    periods = np.zeros(R, dtype=np.int64)
    # one run per work item: a thread that finishes (or that a busy core slows) takes the next
    # run, instead of each thread owning a fixed half of the chunk (measured on 2 shared cores:
    # 1.07-1.17 against 0.95-1.10 M steps/s)
    x = np.stack([r.x0 for r in runs])
    # a first call compiles the parallel kernel (or loads it from numba's cache): said when slow
    first = (step("compiling the parallel campaign kernel (first run only, cached afterwards)")
             if not _batch.signatures else nullcontext())
    with first, numba.parallel_chunksize(1):
        _batch(np.array([r.kind for r in runs], dtype=np.int64), x,
               np.array([r.n_steps for r in runs], dtype=np.int64),
               np.array([r.dt for r in runs]),
               np.array([r.substeps for r in runs], dtype=np.int64), stacked, accs, recs, bufs,
               ring_lens, status, periods)
    return status, periods, accs, list(x)


def engine_choice(engine: str | None) -> str:
    """The engine to use: ``engine``, else ``$QUADTRACK_ENGINE``, else ``"auto"``."""
    e = engine or os.environ.get("QUADTRACK_ENGINE") or "auto"
    if e not in ENGINES:
        raise InputError("engine" if engine else "$QUADTRACK_ENGINE", e,
                         f"must be one of {', '.join(ENGINES)}")
    return e


def engine_for(engine: str | None, periods: int) -> str:
    """``"lanes"`` or ``"scalar"``: what :func:`engine_choice` gives for the runs of one
    controller holding ``periods`` control periods in all (``auto`` is lanes from
    :data:`AUTO_LANES_PERIODS`)."""
    e = engine_choice(engine)
    if e == "auto":
        return "lanes" if periods >= AUTO_LANES_PERIODS else "scalar"
    return e


def auto_note(engine: str | None, periods: int, per: str = "") -> str:
    """Why ``auto`` chose its engine for runs holding ``periods`` control periods (``per``:
    what they are counted over), as the first line of a campaign or a tuning says it; ``""``
    for an engine asked for by name."""
    if engine_choice(engine) != "auto":
        return ""
    return (f" (auto: {periods / 1e6:.3g} M control periods{per}; lanes from "
            f"{AUTO_LANES_PERIODS / 1e6:g} M)")


def fly_batch(runs: Sequence[PackedRun], final: list | None = None, engine: str | None = None,
              report: dict | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Fly packed runs in parallel; returns ``(status, periods, accumulators, seconds)``.

    ``final``, if given, receives each run's last plant state. ``engine``: ``"lanes"`` (the
    lane-batched engine, :mod:`quadtrack.lanes`, for every run it can fly; the others on the
    scalar engine), ``"scalar"`` (one compiled scalar loop per run) or ``"auto"`` (lanes for
    the runs of a lane program holding at least :data:`AUTO_LANES_PERIODS` control periods
    together; the runs of a smaller configuration are not traced). ``report``, if
    given, receives ``lanes`` (runs flown in lanes), ``scalar`` (runs flown scalar) and
    ``fallback`` (reason -> number of runs the lane engine could not fly).
    """
    R = len(runs)
    if R == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, ACC_SIZE)), 0.0
    e = engine_choice(engine)
    status = np.zeros(R, dtype=np.int64)
    periods = np.zeros(R, dtype=np.int64)
    accs = np.zeros((R, ACC_SIZE))
    finals: list = [None] * R
    scalar = list(range(R))
    rep = {"lanes": 0, "scalar": 0, "fallback": {}}
    t0 = time.perf_counter()
    if engine_for(e, sum(int(r.n_steps) for r in runs)) == "lanes":
        from quadtrack.lanes.engine import fly_lanes  # a higher layer, imported when used

        lane_final: list = []
        st, per, acc, lrep = fly_lanes(runs, final=lane_final,
                                       min_periods=AUTO_LANES_PERIODS if e == "auto" else 1)
        scalar = [i for i in range(R) if st[i] < 0]
        for i in range(R):
            if st[i] >= 0:
                status[i], periods[i], accs[i], finals[i] = st[i], per[i], acc[i], lane_final[i]
        rep["lanes"] = R - len(scalar)
        rep["fallback"] = {k: len(v) for k, v in lrep.fallback.items()}
    if scalar:
        st, per, acc, xs = _fly_scalar([runs[i] for i in scalar])
        for j, i in enumerate(scalar):
            status[i], periods[i], accs[i], finals[i] = st[j], per[j], acc[j], xs[j]
    rep["scalar"] = len(scalar)
    seconds = time.perf_counter() - t0
    if final is not None:
        final.extend(finals)
    if report is not None:
        report.update(rep)
    return status, periods, accs, seconds


INVALID = "invalid"


def invalid_metrics(reason: str) -> dict[str, Any]:
    """The metrics of a run whose drawn scenario is invalid: every metric undefined."""
    m = metrics_from_accumulator(np.full(ACC_SIZE, np.nan), np.zeros(MS_SIZE), INVALID)
    m["reason"] = reason
    m["periods"] = 0
    return m


def run_chunk(spec, pairs: Sequence[tuple[int, str]], engine: str | None = None,
              report: dict | None = None) -> list[RunResult]:
    """Fly the (run index, controller) ``pairs`` of ``spec`` and return their results
    (``engine``, ``report``: see :func:`fly_batch`).

    A run whose draws make an invalid scenario (a mass u1max cannot hold, say) is a result too:
    status ``invalid`` with the reason, nothing flown.
    """
    return run_chunks([(spec, pairs)], engine=engine, report=report)[0]


def run_chunks(jobs: Sequence[tuple[Any, Sequence[tuple[int, str]]]],
               engine: str | None = None, report: dict | None = None) -> list[list[RunResult]]:
    """:func:`run_chunk` for several ``(spec, pairs)`` at once, of one or several campaigns,
    flown as one batch (every core busy, lane blocks filled across the jobs); a list of results
    per job. A run's results do not depend on what it is flown with."""
    chunks = [_Chunk.prepare(spec, pairs) for spec, pairs in jobs]
    packed = [p for c in chunks for p in c.packed]
    final: list = []
    status, periods, accs, wall = fly_batch(packed, final, engine=engine, report=report)
    per_run = wall / max(1, len(packed))
    out, k = [], 0
    for c in chunks:
        n = len(c.packed)
        out.append(c.results(status[k:k + n], periods[k:k + n], accs[k:k + n],
                             final[k:k + n], per_run))
        k += n
    return out


@dataclass
class _Chunk:
    """The scenarios and packed runs of (run, controller) pairs of a campaign."""

    spec: Any
    pairs: Sequence[tuple[int, str]]
    draws: dict[int, dict]
    invalid: dict[int, str]
    packed: list[PackedRun]
    flown: list[tuple[int, str]]
    #: per run, its scenario's ``metrics.lost_track_m``
    lost_track: dict[int, float]

    @classmethod
    def prepare(cls, spec, pairs: Sequence[tuple[int, str]]) -> _Chunk:
        scenarios: dict[int, Any] = {}
        draws: dict[int, dict] = {}
        invalid: dict[int, str] = {}
        packed, flown = [], []
        first: dict[int, PackedRun] = {}  # a scenario's arrays, shared by its controllers
        for i, c in pairs:
            if i not in scenarios and i not in invalid:
                draws[i] = spec.draws(i)
                try:
                    scenarios[i] = spec.scenario_for(i, draws[i])
                except InputError as err:
                    invalid[i] = str(err)
                    continue
            if i in invalid:
                continue
            try:
                if i in first:
                    packed.append(with_controller(first[i], scenarios[i], c))
                else:
                    packed.append(first.setdefault(i, pack(scenarios[i], c)))
            except InputError as err:  # e.g. a run too large for memory
                invalid[i] = str(err)
                continue
            flown.append((i, c))
        lost = {i: sc.metrics.lost_track_m for i, sc in scenarios.items()}
        return cls(spec, pairs, draws, invalid, packed, flown, lost)

    def results(self, status, periods, accs, final, per_run: float) -> list[RunResult]:
        by_pair = {}
        for k, (i, c) in enumerate(self.flown):
            st = STATUS_NAMES[int(status[k])]
            m = metrics_from_accumulator(accs[k], self.packed[k].metrics, st)
            st, _ = flight_status(st, m["max_error_stage2"], self.lost_track[i])
            m["status"] = st
            m["periods"] = int(periods[k])
            if st == "crashed":
                m["reason"] = crash_reason(final[k], self.packed[k].plant)
            by_pair[i, c] = (st, m, per_run)
        out = []
        for i, c in self.pairs:
            st, m, w = by_pair.get((i, c)) or (INVALID,
                                               invalid_metrics(self.invalid.get(i, "")), 0.0)
            out.append(RunResult(run=i, controller=c,
                                 seed=f"SeedSequence({self.spec.seed}, spawn_key=({i},))",
                                 params=self.draws[i], status=st, metrics=m, wall_time_s=w))
        return out
