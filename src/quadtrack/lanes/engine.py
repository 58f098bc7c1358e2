"""The lane-batched engine: runs of one configuration advance together in blocks of lanes.

:func:`fly_lanes` takes packed runs (:class:`quadtrack.sim.engine.PackedRun`), groups them by what
the traced program depends on (controller, period, substeps, array shapes, the values shared by a
block: options, reference, sensor and metric settings; and the guards of the trace: the plant kind,
the options and gains it branches on), and flies each group in blocks of :func:`default_lanes` lanes
(one cache line of doubles, or one vector register for a small group) on all cores, one block per
work item. The program of a group is traced from :func:`quadtrack.sim.loop.closed_loop` itself
(:mod:`quadtrack.lanes.trace`), printed as LLVM IR (:mod:`quadtrack.lanes.llvmgen`) into the user's
cache directory and compiled once per program and CPU (for the host CPU and its features: the widest
vectors it has; a different CPU gets its own compile).

A group whose configuration cannot be traced, or whose trace holds an operation the printer
does not write, is returned to the caller to fly on the scalar batch engine, with the reason
(:attr:`LaneReport.fallback`).
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import os
import threading
import time
from collections import Counter
from collections.abc import Sequence
from concurrent.futures import Future
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numba
import numpy as np

try:
    import fcntl
except ImportError:  # not POSIX: each process builds what it needs
    fcntl = None

from quadtrack.analysis.streaming import ACC_SIZE
from quadtrack.errors import InputError
from quadtrack.estimation.ekf import RING_WIDTH
from quadtrack.lanes import llvmgen
from quadtrack.lanes import trace as tr
from quadtrack.lanes.cachefiles import touch, write_atomic
from quadtrack.lanes.layout import Layout
from quadtrack.sim.layout import N_COLUMNS
from quadtrack.sim.loop import (
    ESO_WORK_SHAPE,
    PLANT_WORK_SHAPE,
    SCRATCH_SIZE,
    Buffers,
    RunArrays,
    closed_loop,
)

__all__ = ["LaneReport", "default_lanes", "fly_lanes", "vector_doubles"]

#: Lane counts a block may have (``$QUADTRACK_LANES``).
LANE_CHOICES = (2, 4, 8, 16, 32)


@functools.cache
def vector_doubles() -> int:
    """Doubles per vector register of the CPU the kernels compile for (numba's target:
    ``$NUMBA_CPU_FEATURES`` if set, else the host): 8 with AVX-512, 4 with AVX, else 2. Asked
    once per process (the host's features cost 0.12 ms an asking, which had been once per run:
    8 ms of a 50 ms call flying 64 runs of 5 s)."""
    import llvmlite.binding as ll

    text = numba.config.CPU_FEATURES or ""
    if text:
        on = {f[1:] for f in text.split(",") if f.startswith("+")}
    else:
        on = {k for k, v in ll.get_host_cpu_features().items() if v}
    return 8 if "avx512f" in on else 4 if "avx" in on else 2


def default_lanes(runs: int | None = None, threads: int | None = None) -> int:
    """Lanes per block for a group of ``runs`` runs on ``threads`` threads (default: numba's
    thread count): ``$QUADTRACK_LANES`` if set; else 8 doubles (one cache line: one AVX-512
    register, two AVX2 ones) when the group fills a block of 8 per thread, and one vector
    register (at least 4) otherwise, or when ``runs`` is not given.

    Measured on this project's AVX2 machine (``benchmarks/bench_lanes.py --lanes 4 8``): the
    loop is bound by the latency of its dependency chains (the plant's 16 RK4 stages in a row),
    and blocks of 8 give every instruction two independent registers of work: 1.04-1.24x
    (median 1.12) the speed of blocks of 4 on one core (RAS-BSC, PID, ADRC, INDI on both
    plants, N = 8 to 1024); blocks of 16 no faster, the F450's no longer
    fitting the L1 cache. A group too small to give every thread a block of 8 keeps blocks of
    4, so that both cores work."""
    text = os.environ.get("QUADTRACK_LANES")
    if text:
        try:
            n = int(text)
        except ValueError:
            n = -1
        if n not in LANE_CHOICES:
            raise InputError("$QUADTRACK_LANES", text,
                             f"must be one of {', '.join(map(str, LANE_CHOICES))}")
        return n
    narrow = max(4, vector_doubles())
    if runs is None:
        return narrow
    threads = numba.get_num_threads() if threads is None else threads
    return 8 if narrow < 8 and runs >= 8 * max(1, threads) else narrow

#: Role of each field of RunArrays in a lane block. The disturbance (60) is a lane value: a
#: campaign that draws its phases (the shipped robustness campaign) gives every run its own
#: disturbance, and as a value shared by the block that made every run its own block (one
#: run in a block of 4 lanes: 0.32-0.44 M run-steps/s on one core for 64 paper runs, against
#: 1.70-1.80 with the phases in lanes; runs that share their disturbance measured no slower).
ROLES = {"vehicle": "param", "model": "param", "umax_plant": "param", "umax_model": "param",
         "options": "uniform", "disturbance": "param", "reference": "uniform",
         "gains": "param", "eso": "param", "bounds": "param", "plant": "param",
         "actuation": "param", "sensors": "uniform", "faults": "param", "noise": "stream",
         "wind": "stream", "metrics": "uniform", "nav": "param"}
_UNIFORM = [f for f in RunArrays._fields if ROLES[f] == "uniform"]
STREAMS = [f for f in RunArrays._fields if ROLES[f] == "stream"]
_OUTPUTS = {"x", "acc"}


@dataclass
class _Program:
    key: tuple
    guards: list
    signature: tuple
    layout: Layout
    module: object | None
    error: str | None = None
    inputs: list | None = None  #: what the guards read (trace.guard_inputs)
    memo: dict = field(default_factory=dict)  #: those values' bytes -> whether the guards hold
    compiling: tuple | None = None  #: (future of the module, a run it serves) until ready()
    claim: int | None = field(default=None, repr=False)  #: the lock held while it is built
    gather: list | None = field(default=None, repr=False)  #: inputs as (array, indices)

    def outcome(self, env) -> tuple:
        if isinstance(self.guards, dict):  # loaded from the disk cache
            return tr.evaluate_compact(self.guards, env)
        return tr.evaluate_guards(self.guards, env)

    def serves(self, run, env: dict | None) -> tuple[bool, dict | None]:
        """Whether this program's guards hold for ``run`` (memoised by what they read);
        returns the answer and the run's flat arrays if they had to be built."""
        if self.inputs is None:
            env = env if env is not None else _env(run)
            return self.outcome(env) == self.signature, env
        if self.gather is None:  # the inputs by array, as index arrays
            by: dict[str, list[int]] = {}
            for name, idx in self.inputs:
                by.setdefault(name, []).append(idx)
            self.gather = [(n, np.asarray(ix, dtype=np.intp)) for n, ix in by.items()]
        key = b"".join(np.asarray(np.ravel(getattr(run, n))[ix], dtype=float).tobytes()
                       for n, ix in self.gather)
        hit = self.memo.get(key)
        if hit is None:
            env = env if env is not None else _env(run)
            hit = self.memo[key] = self.outcome(env) == self.signature
        return hit, env


@dataclass
class LaneReport:
    """What :func:`fly_lanes` did: runs flown in lanes, and the runs left for the scalar engine
    by reason."""

    lanes: int = 0
    blocks: int = 0
    fallback: dict[str, list[int]] = field(default_factory=dict)
    programs: int = 0


_PROGRAMS: dict[tuple, list[_Program]] = {}
_LOCK = threading.Lock()
_TRACED = [0]  # programs traced by this process
_LOG = logging.getLogger(__name__)  # what the command line shows on stderr


def cache_dir() -> Path:
    """Where generated kernels are written: ``$QUADTRACK_CACHE_DIR`` or
    ``$XDG_CACHE_HOME/quadtrack`` (``~/.cache/quadtrack``), subfolder ``lanes``."""
    base = os.environ.get("QUADTRACK_CACHE_DIR")
    if not base:
        base = os.path.join(os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")),
                            "quadtrack")
    d = Path(base) / "lanes"
    d.mkdir(parents=True, exist_ok=True)
    return d


def _key(run) -> tuple:
    """What a program's shape depends on: the loop's kind, period and substeps, the history
    ring, the arrays' shapes (the streams' but their length)."""
    shapes = tuple(_shape(getattr(run, f))[f in STREAMS:] for f in RunArrays._fields)
    return (int(run.kind), float(run.dt), int(run.substeps), int(run.ring_len), shapes,
            int(_shape(run.x0)[0]))


def _shape(a) -> tuple:
    return a.shape if isinstance(a, np.ndarray) else np.shape(a)


def _uniform_bytes(run) -> bytes:
    h = hashlib.sha256()
    for f in _UNIFORM:
        h.update(np.ascontiguousarray(getattr(run, f), dtype=float).tobytes())
    h.update(np.int64(run.n_steps).tobytes())
    for f in STREAMS:
        h.update(np.int64(np.shape(getattr(run, f))[0]).tobytes())
    return h.digest()


def _env(run) -> dict[str, np.ndarray]:
    return {f: np.ascontiguousarray(getattr(run, f), dtype=float).ravel()
            for f in RunArrays._fields}


def _trace_args(run):
    arrays = RunArrays(*(tr.TArray.of(f, ROLES[f], getattr(run, f))
                         for f in RunArrays._fields))
    for f in STREAMS:  # their lengths are read at run time: one program for every duration
        a = getattr(arrays, f)
        a.rows = tr.TArray.of(f"{f}#len", "uniform", np.array([float(a._shape[0])]),
                              opaque=True, integer=True)[0]
    x = tr.TArray.of("x", "state", run.x0)
    n_steps = tr.TArray.of("n_steps", "uniform", np.array([float(run.n_steps)]), opaque=True)
    acc = tr.TArray.of("acc", "state", np.zeros(ACC_SIZE))
    rec = tr.TArray.of("rec", "state", np.zeros((0, N_COLUMNS)))
    buf = Buffers(tr.TArray.of("scratch", "state", np.zeros(SCRATCH_SIZE)),
                  tr.TArray.of("work_p", "state", np.zeros(PLANT_WORK_SHAPE)),
                  tr.TArray.of("work_e", "state", np.zeros(ESO_WORK_SHAPE)),
                  tr.TArray.of("ring", "ring", np.zeros((max(1, run.ring_len), RING_WIDTH))))
    n = n_steps[0]
    return (int(run.kind), x, n, float(run.dt), int(run.substeps), arrays, acc, rec, 1, buf)


def _build(t, run, lanes: int):
    """The program of trace ``t`` and its layout: a future of the compiled program (its compile
    runs while the caller goes on). A program the printer cannot write raises
    :class:`~quadtrack.lanes.llvmgen.Unsupported` (a :class:`~quadtrack.lanes.trace.TraceError`):
    that configuration flies the scalar engine, and the fallback names why."""
    ir, lay = llvmgen.generate(t, _OUTPUTS, lanes)
    return llvmgen.compile_async(ir, cache_dir()), lay


# the disk cache of programs: what a trace gives (guards, layout, object code) by configuration,
# so that a later process skips tracing (about 2 s per program)


def _lanes_digest() -> str:
    """Hash of the lane engine's own sources (the tracer and the printers: not in the compiled
    kernels' digest) and of the kernels'."""
    global _DIGEST
    if _DIGEST is None:
        from quadtrack._jit import SOURCE_DIGEST

        h = hashlib.sha256(SOURCE_DIGEST.encode())
        for f in sorted(Path(__file__).parent.glob("*.py")):
            h.update(f.read_bytes())
        _DIGEST = h.hexdigest()
    return _DIGEST


_DIGEST: str | None = None


def _disk_file(key) -> Path:
    h = hashlib.sha256(f"{_lanes_digest()}\0{llvmgen.target_id()}\0{key!r}".encode())
    h = h.hexdigest()[:20]
    return cache_dir() / f"quadtrack_programs_{h}.json"


def _from_disk(run, key) -> _Program | None:
    """A program for ``run`` recorded by an earlier process, or None."""
    path = _disk_file(key)
    try:
        entries = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    env = _env(run)
    for e in entries:
        try:
            if tr.evaluate_compact(e["guards"], env) != tuple(e["signature"]):
                continue
            obj = cache_dir() / e["object"]
            module = llvmgen.load_object(obj.read_bytes(), obj.stem)
        except (OSError, KeyError, IndexError, TypeError, ValueError):
            continue  # a stale or partial entry: trace instead
        lay = Layout(**e["layout"])
        touch(path, obj)  # used: the last files the cache's bound removes
        return _Program(key, e["guards"], tuple(e["signature"]), lay, module,
                        inputs=[tuple(i) for i in e["inputs"]])
    return None


#: The lane cache is kept under this many bytes: when a process first adds to it and it holds
#: more, the files used longest ago go until it holds 80 % (a file's use is its modification
#: time, refreshed when a program is loaded from it). Every file in it can be made again: a
#: program whose files are gone is traced and compiled once more.
CACHE_LIMIT = 1 << 30
_PRUNED = [False]


def prune_cache(limit: int = CACHE_LIMIT) -> int:
    """Keep the lane cache under ``limit`` bytes (:data:`CACHE_LIMIT`): if it holds more, remove
    its least recently used files until it holds 80 % of it; returns the bytes removed. Files
    being written (``*.tmp``) and files that are not the engine's are left alone; a claim's
    lock file (empty) goes once its program's entry has gone and no process holds it."""
    files = []
    for f in cache_dir().iterdir():
        if not f.name.startswith("quadtrack_") or f.suffix in (".tmp", ".lock"):
            continue
        try:
            st = f.stat()
        except OSError:
            continue
        files.append((st.st_mtime, st.st_size, f))
    total = sum(size for _, size, _ in files)
    if total <= limit:
        return 0
    removed = 0
    for _, size, f in sorted(files, key=lambda x: x[0]):
        if total - removed <= 0.8 * limit:
            break
        try:
            f.unlink()
            removed += size
        except OSError:
            pass
    _prune_claims()
    return removed


def _prune_claims() -> None:
    """Remove the lock files of claims whose program entry is gone and that no process
    holds."""
    if fcntl is None:
        return
    for f in cache_dir().glob("quadtrack_programs_*.lock"):
        if f.with_suffix(".json").exists():
            continue
        try:
            fd = os.open(f, os.O_RDWR)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            f.unlink()
        except OSError:  # held: a program being built
            pass
        finally:
            os.close(fd)


def _to_disk(run, key, p: _Program) -> None:
    """Record an LLVM program for later processes (best effort: a read-only or shared cache
    folder that loses a concurrent entry only costs a trace)."""
    if not isinstance(p.module, llvmgen.IRProgram) or p.inputs is None:
        return
    compact = tr.compact_guards(p.guards)
    if compact is None:
        return
    path = _disk_file(key)
    try:
        entries = json.loads(path.read_text()) if path.exists() else []
    except (OSError, ValueError):
        entries = []
    obj = f"{p.module.name}.o"
    entries = [e for e in entries if e.get("object") != obj]  # one entry per program
    entries.append({"guards": compact, "signature": list(p.signature),
                    "inputs": [list(i) for i in p.inputs], "layout": asdict(p.layout),
                    "object": obj})
    try:
        write_atomic(path, json.dumps(entries))
    except OSError:
        pass


def program_for(run, lanes: int, wait: bool = True, shape_key: tuple | None = None
                ) -> _Program:
    """The lane program that flies ``run`` (traced, generated and loaded on first use). With
    ``wait=False`` a program traced here may still be compiling (:func:`ready` waits for it):
    the caller traces the next meanwhile, and the compiles run at once, one per core.
    ``shape_key``: ``_key(run)`` if the caller has it.

    Processes sharing the cache folder (Dask workers on one machine, a campaign and a bench
    started side by side) build each program once: a process about to trace a configuration
    claims it (:func:`_claim`); one that finds it claimed finishes its own compiles, waits
    for the claim's release (at most :data:`CLAIM_WAIT_S`) and loads what the other wrote."""
    key = (shape_key if shape_key is not None else _key(run), lanes)
    waited = False
    while True:
        with _LOCK:
            p = _lookup(run, key)
            if p is None:
                claim = _claim(key)
                if claim is _BUSY and waited:  # still claimed after the wait: build it here
                    claim = None
                if claim is not _BUSY:
                    p = _trace_program(run, key, lanes, claim)
        if p is not None:
            return ready(p) if wait else p
        _wait_for_claim(key)  # another process is building it: let it finish, look again
        waited = True


#: How long a process waits for another that claimed the program it needs (then builds it
#: itself): a compile takes seconds; this only bounds a stuck or stopped claimant.
CLAIM_WAIT_S = 120.0
_BUSY = object()
_HELD: set = set()  # keys this process has claimed (under _LOCK)


def _claim_path(key) -> Path:
    return _disk_file(key).with_suffix(".lock")


def _claim(key):
    """Claim the building of ``key``'s programs for this process (under ``_LOCK``): an open,
    exclusively locked (``flock``) descriptor of its lock file; ``None`` when there is nothing to
    claim (no ``flock``, a folder that takes no file, or a key this process already holds);
    :data:`_BUSY` when another process holds it. The lock goes with the process: one that dies
    releases it."""
    if fcntl is None or key in _HELD:
        return None
    try:
        fd = os.open(_claim_path(key), os.O_RDWR | os.O_CREAT, 0o666)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return _BUSY
    except OSError:  # a file system without locks
        os.close(fd)
        return None
    _HELD.add(key)
    return fd


def _release(key, fd) -> None:
    """Give up a claim of :func:`_claim` (under ``_LOCK``)."""
    if fd is None:
        return
    _HELD.discard(key)
    try:
        fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def _wait_for_claim(key) -> None:
    """Wait until no process claims ``key`` (at most :data:`CLAIM_WAIT_S`). This process's
    own compiles are finished first, so that their claims are released: two processes each
    waiting for a program the other has claimed would otherwise wait for each other."""
    with _LOCK:
        mine = [p for ps in _PROGRAMS.values() for p in ps if p.compiling is not None]
    for p in mine:
        ready(p)
    _LOG.info("lane engine: waiting for another process building the same program")
    deadline = time.monotonic() + CLAIM_WAIT_S
    try:
        fd = os.open(_claim_path(key), os.O_RDWR | os.O_CREAT, 0o666)
    except OSError:
        return
    try:
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                if time.monotonic() > deadline:
                    return
                time.sleep(0.02)
                continue
            fcntl.flock(fd, fcntl.LOCK_UN)
            return
    finally:
        os.close(fd)


def _lookup(run, key) -> _Program | None:
    """A program of ``key`` whose guards hold for ``run``, in memory or on disk (under
    ``_LOCK``)."""
    env = None
    for p in _PROGRAMS.get(key, []):
        hit, env = p.serves(run, env)
        if hit:
            return p
    p = _from_disk(run, key)
    if p is not None:
        _PROGRAMS.setdefault(key, []).append(p)
    return p


def _trace_program(run, key, lanes: int, claim=None) -> _Program:
    """Trace, print and start compiling the program of ``run`` (under ``_LOCK``); ``claim``
    (:func:`_claim`) is released once the program is on disk, or now if it cannot be."""
    if not _PRUNED[0]:  # this process adds to the cache: keep it bounded (once)
        _PRUNED[0] = True
        try:
            prune_cache()
        except OSError:
            pass
    try:
        t = tr.trace(closed_loop, lambda: _trace_args(run), keep=frozenset(_OUTPUTS),
                     code_cache=cache_dir())
        guards = [g for g, _ in t.guards]
        sig = tuple(v for _, v in t.guards)
        module, lay = _build(t, run, lanes)
        p = _Program(key, guards, sig, lay, module, inputs=tr.guard_inputs(guards),
                     claim=claim)
        _TRACED[0] += 1
        if isinstance(module, Future):
            p.module, p.compiling = None, (module, run)
        else:
            _to_disk(run, key, p)
            p.claim = None
            _release(key, claim)
    except tr.TraceError as err:
        # an untraceable configuration: remembered for every run of this key
        p = _Program(key, [], (), None, None, str(err), inputs=[])
        _release(key, claim)
    except BaseException:
        _release(key, claim)
        raise
    _PROGRAMS.setdefault(key, []).append(p)
    return p


def _after_fork() -> None:
    """In a forked child, forget the programs still compiling in the parent (their compiles
    finish in the parent's threads only): a child traces them again."""
    for ps in _PROGRAMS.values():
        for p in ps:
            if p.claim is not None:  # the parent's lock: close this copy, keep it locked
                try:
                    os.close(p.claim)
                except OSError:
                    pass
                p.claim = None
        ps[:] = [p for p in ps if p.compiling is None]
    _HELD.clear()


os.register_at_fork(after_in_child=_after_fork)


def ready(p: _Program) -> _Program:
    """``p`` once its object code is compiled and loaded (and recorded in the disk cache)."""
    if p.compiling is None:
        return p
    fut, run = p.compiling
    try:
        module = fut.result()  # outside the lock: other threads trace and wait meanwhile
    except BaseException:
        with _LOCK:
            claim, p.claim = p.claim, None
            _release(p.key, claim)
        raise
    with _LOCK:
        if p.compiling is not None:
            p.module, p.compiling = module, None
            _to_disk(run, p.key, p)
        claim, p.claim = p.claim, None
        _release(p.key, claim)
    return p


def _built_width(run, lanes: int, shape_key: tuple) -> int:
    """``lanes``, or the other width :func:`default_lanes` chooses between when a program for
    ``run`` is held at that width (in this process or in the disk cache) and not at ``lanes``
    (a run's results do not depend on its block's width: e.g. a campaign's last, smaller batch
    flies the programs its first ones compiled instead of compiling narrower ones, and a
    campaign of another size the programs an earlier one cached); ``$QUADTRACK_LANES`` is
    kept."""
    if os.environ.get("QUADTRACK_LANES"):
        return lanes
    narrow = max(4, vector_doubles())
    other = 8 if lanes == narrow else narrow
    if other == lanes:
        return lanes

    def held(w: int) -> bool:
        with _LOCK:
            return _lookup(run, (shape_key, w)) is not None

    return other if not held(lanes) and held(other) else lanes


def _stream_bases(lay, run) -> tuple[dict[str, int], int]:
    bases, n = {}, 0
    for name in lay.s_ubase:
        bases[name] = n
        n += int(np.size(getattr(run, name)))
    return bases, max(n, 1)


def _packed_block(prog: _Program, runs: Sequence, M: np.ndarray, srow: int) -> np.ndarray:
    """:func:`_pack_block` into fresh streams of ``srow`` floats; returns them."""
    S = np.zeros(srow)
    _pack_block(prog, runs, M, S)
    return S


def _pack_block(prog: _Program, runs: Sequence, M: np.ndarray, S: np.ndarray):
    lay = prog.layout
    L = lay.lanes
    Mv = M[:lay.m_slots * L].reshape(lay.m_slots, L)
    sbase, s_slots = _stream_bases(lay, runs[0])
    Sv = S[:s_slots * L].reshape(s_slots, L)
    Mv[:] = 0.0
    for ln in range(L):
        r = runs[min(ln, len(runs) - 1)]  # padding lanes copy the last run (kept finite)
        for name, base in lay.m_base.items():
            if name == "x":
                v = np.asarray(r.x0, dtype=float).ravel()
            elif name in ROLES and ROLES[name] == "param":
                v = np.ascontiguousarray(getattr(r, name), dtype=float).ravel()
            else:
                continue
            Mv[base:base + v.size, ln] = v
        for name, base in sbase.items():
            v = np.ascontiguousarray(getattr(r, name), dtype=float).ravel()
            Sv[base:base + v.size, ln] = v
        Mv[lay.alive, ln] = 1.0 if ln < len(runs) else 0.0


def fly_lanes(runs: Sequence, lanes: int | None = None, final: list | None = None,
              min_periods: int = 1):
    """Fly packed runs in lane blocks; returns ``(status, periods, accumulators, report)``.

    Runs the lane engine cannot fly have status ``-1`` and are listed in
    ``report.fallback``; so are the runs of a program holding fewer than ``min_periods``
    control periods together (those of a configuration that small in all are not traced).
    ``final`` (if given) receives each run's last plant state (``None`` for those).
    ``lanes``: per block (default: :func:`default_lanes` of the run's group)."""
    R = len(runs)
    shared = [_uniform_bytes(r) for r in runs]
    shapes = [_key(r) for r in runs]
    if lanes is None:  # by the size of the group a run falls in (its shape and shared values)
        kinds = list(zip(shapes, shared, strict=True))
        size = Counter(kinds)
        per_size = {n: default_lanes(n) for n in set(size.values())}
        first = {}
        for i, k in enumerate(kinds):
            first.setdefault(k, i)
        width = {k: _built_width(runs[first[k]], per_size[n], k[0]) for k, n in size.items()}
        lanes_of = [width[k] for k in kinds]
    else:
        lanes_of = [lanes] * R
    status = np.full(R, -1, dtype=np.int64)
    periods = np.zeros(R, dtype=np.int64)
    accs = np.zeros((R, ACC_SIZE))
    finals: list = [None] * R
    rep = LaneReport()
    groups: dict[tuple, list[int]] = {}
    progs: dict[tuple, _Program] = {}
    small = f"fewer than {min_periods} control periods of one lane program"
    key_periods: dict[tuple, int] = {}  # a program's runs share its shape key: the runs of
    for i, r in enumerate(runs):  # a key short of min_periods are not traced
        key_periods[shapes[i]] = key_periods.get(shapes[i], 0) + int(r.n_steps)
    traced, t0, said = _TRACED[0], time.perf_counter(), False
    for i, r in enumerate(runs):  # the programs traced here compile meanwhile
        if key_periods[shapes[i]] < min_periods:
            rep.fallback.setdefault(small, []).append(i)
            continue
        p = program_for(r, lanes_of[i], wait=False, shape_key=shapes[i])
        if not said and _TRACED[0] > traced:
            _LOG.info("lane engine: tracing and compiling the programs of new configurations "
                      "(cached for later runs) ...")
            said = True
        if p.error is not None:
            rep.fallback.setdefault(p.error, []).append(i)
            continue
        gk = (id(p), shared[i])
        groups.setdefault(gk, []).append(i)
        progs[gk] = p
    for p in progs.values():
        ready(p)
    if _TRACED[0] > traced:
        n = _TRACED[0] - traced
        _LOG.info("lane engine: %d new program%s ready in %.1f s", n, "s" * (n != 1),
                  time.perf_counter() - t0)
    per_prog: dict[int, int] = {}
    for gk, idx in groups.items():
        per_prog[id(progs[gk])] = (per_prog.get(id(progs[gk]), 0)
                                   + sum(int(runs[i].n_steps) for i in idx))
    for gk in list(groups):
        if per_prog[id(progs[gk])] < min_periods:
            rep.fallback.setdefault(small, []).extend(groups.pop(gk))
    rep.programs = len({id(progs[gk]) for gk in groups})
    packed = []  # per group: its program, blocks and arrays
    items = []  # the blocks of every IR program, flown together (longest first)
    for gk, idx in groups.items():
        p = progs[gk]
        lay = p.layout
        L = lay.lanes
        nb = (len(idx) + L - 1) // L
        mrow = -(-lay.m_slots * L // 8) * 8  # rows padded to 64 bytes
        sbase, s_slots = _stream_bases(lay, runs[idx[0]])
        srow = -(-s_slots * L // 8) * 8
        Ms = np.zeros((nb, mrow))
        Rs = np.zeros((nb, -(-max(lay.r_slots, 1) * L // 8) * 8))
        blocks = [idx[b * L:(b + 1) * L] for b in range(nb)]
        # a block is packed by the thread that flies it (copying the runs' noise and wind
        # into lane order is memory-bound: on the main thread it had held the others up), into
        # streams of its own that live as long as its flight: the lane copies of a chunk's
        # noise and wind never all exist at once (they had tripled a campaign's memory)
        pack = [functools.partial(_packed_block, p, [runs[i] for i in members], Ms[b], srow)
                for b, members in enumerate(blocks)]
        rep0 = runs[idx[0]]
        U = np.zeros(max(lay.u_size, 1))
        for name, base in lay.u_base.items():
            if name == "n_steps":
                v = np.array([float(rep0.n_steps)])
            elif name.endswith("#len"):
                v = np.array([float(np.shape(getattr(rep0, name[:-4]))[0])])
            else:
                v = np.ascontiguousarray(getattr(rep0, name), dtype=float).ravel()
            U[base:base + v.size] = v
        for name, ub in lay.s_ubase.items():
            U[ub] = sbase[name]
        packed.append((p, blocks, Ms))
        cost = float(rep0.n_steps) * int(rep0.substeps)
        items += [(cost, p.module, Ms[b], None, U, Rs[b], pack[b]) for b in range(nb)]
        rep.blocks += nb
        rep.lanes += len(idx)
    items.sort(key=lambda it: -it[0])  # stable: a group's blocks stay in order
    llvmgen.fly_blocks([it[1:] for it in items])
    for p, blocks, Ms in packed:
        lay = p.layout
        L = lay.lanes
        for b, members in enumerate(blocks):
            Mv = Ms[b, :lay.m_slots * L].reshape(lay.m_slots, L)
            for ln, i in enumerate(members):
                status[i] = int(Mv[lay.results[0], ln])
                periods[i] = int(Mv[lay.results[2], ln])
                a0 = lay.m_base["acc"]
                accs[i] = Mv[a0:a0 + ACC_SIZE, ln]
                x0 = lay.m_base["x"]
                finals[i] = Mv[x0:x0 + np.size(runs[i].x0), ln].copy()
    if final is not None:
        final.extend(finals)
    return status, periods, accs, rep
