"""Throughput of the lane-batched engine against the scalar batch engine and plain C.

    python benchmarks/bench_lanes.py [--sizes 8 64 1024] [--duration 10] [--controllers ...]
                                     [--scenarios paper f450-realistic] [--repeats 3]
                                     [--lanes 4 8 16]

For each scenario and controller: M run-steps/s (control periods of all runs per second) of
``fly_batch(engine="lanes")`` and ``fly_batch(engine="scalar")`` for N runs (the plant's mass
drawn from -20 % to +20 %) on one core and on all cores, best of the repeats, after a warm-up
call that compiles or loads the programs; the lane engine's fallbacks, if any; and the plain C
reference loop (``benchmarks/c_reference/rasbsc_loop.c``, one core, the paper plant and RAS-BSC)
measured in the same process, with its ideal on all cores; and, on the paper plant, the same C
loop written by hand in lanes (``rasbsc_lanes.c``: blocks of one vector register, the closed
loop without quadtrack's metrics, crash checks or masking) at the same N and cores, with its
lane 0 checked against the scalar C loop: what a hand-written program reaches here. Also the
agreement of the two engines (largest relative difference of the final states and of the stored
metrics), beside how much the scalar engine's own final states move when the plant's mass is one
ulp larger (the closed loop's sensitivity: a floor for any agreement). ``--lanes`` compares
block sizes (``$QUADTRACK_LANES``; default: the engine's choice, printed as L = one core / all),
with the time to have each program ready.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _machine import CLanes, c_reference, machine

from quadtrack.analysis.streaming import metrics_from_accumulator
from quadtrack.campaign.batch import fly_batch
from quadtrack.lanes.engine import default_lanes
from quadtrack.scenario.builtin import load_scenario
from quadtrack.sim.engine import pack
from quadtrack.vehicle.params import V_MASS


def runs_for(scenario: str, controller: str, n: int, duration: float):
    sc = load_scenario(scenario).with_overrides({"simulation.duration": duration})
    base = pack(sc, controller)
    out = []
    for k in range(n):
        v = base.vehicle.copy()
        v[V_MASS] *= 0.8 + 0.4 * k / max(1, n - 1)
        out.append(dataclasses.replace(base, vehicle=v))
    return out


def rate(runs, engine: str, threads: int, repeats: int) -> tuple[float, dict]:
    numba.set_num_threads(threads)
    best = 0.0
    rep: dict = {}
    for _ in range(repeats):
        t0 = time.perf_counter()
        _, per, _, _ = fly_batch(runs, engine=engine, report=rep)
        dt = time.perf_counter() - t0
        best = max(best, int(per.sum()) / dt / 1e6)
    return best, rep


def sensitivity(runs) -> float:
    """Largest relative change of the scalar engine's final states when the plant's mass is one
    ulp larger: how much the closed loop itself amplifies a rounding difference (the floor
    below which lanes vs scalar cannot be expected to agree)."""
    pert = []
    for r in runs:
        v = r.vehicle.copy()
        v[V_MASS] = np.nextafter(v[V_MASS], np.inf)
        pert.append(dataclasses.replace(r, vehicle=v))
    fa: list = []
    fb: list = []
    fly_batch(runs, fa, engine="scalar")
    fly_batch(pert, fb, engine="scalar")
    return max(float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))
               for a, b in zip(fa, fb, strict=True))


def agreement(runs) -> tuple[float, float, str]:
    """Largest relative difference lanes / scalar of the final states and of the stored
    metrics (the worst metric's name)."""
    fl: list = []
    fs: list = []
    _, _, al, _ = fly_batch(runs, fl, engine="lanes")
    _, _, as_, _ = fly_batch(runs, fs, engine="scalar")
    dx = max(float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300))) for a, b in
             zip(fl, fs, strict=True) if a is not None)
    worst, name = 0.0, ""
    for r, a, b in zip(runs, al, as_, strict=True):
        ma = metrics_from_accumulator(a, r.metrics, "ok")
        mb = metrics_from_accumulator(b, r.metrics, "ok")
        for k, v in mb.items():
            if isinstance(v, float) and np.isfinite(v) and v != 0.0:
                e = abs(ma[k] - v) / abs(v)
                if e > worst:
                    worst, name = e, k
    return dx, worst, name


def _set(lanes: int | None) -> None:
    if lanes is None:  # the engine's choice (by group size and thread count)
        os.environ.pop("QUADTRACK_LANES", None)
    else:
        os.environ["QUADTRACK_LANES"] = str(lanes)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[8, 64, 1024])
    ap.add_argument("--duration", type=float, default=10.0, help="seconds of flight per run")
    ap.add_argument("--scenarios", nargs="+", default=["paper"])
    ap.add_argument("--controllers", nargs="+", default=["RAS-BSC"])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--lanes", type=int, nargs="+", default=None,
                    help="lanes per block to compare (default: the engine's default)")
    args = ap.parse_args()
    lane_counts = args.lanes or [None]
    configs = lane_counts
    cores = numba.config.NUMBA_NUM_THREADS
    import llvmlite.binding as ll

    feats = ll.get_host_cpu_features()
    vec = [f for f in ("avx512f", "avx2", "sse2") if feats.get(f)]
    clanes = CLanes.build(default_lanes())
    print(f"machine: {machine()}; numba threads {cores}; LLVM target "
          f"{ll.get_host_cpu_name()} ({', '.join(vec)}: the lane kernels compile for it)\n")
    for scenario in args.scenarios:
        for ctrl in args.controllers:
            warm = runs_for(scenario, ctrl, 16, 1.0)
            rep: dict = {}
            ready = []
            for lanes in configs:
                _set(lanes)
                t0 = time.perf_counter()
                fly_batch(warm, engine="lanes", report=rep)
                fly_batch(warm[:4], engine="lanes")  # the default's narrow blocks too
                ready.append(f"{lanes or 'default'} lanes {time.perf_counter() - t0:.1f} s")
            fly_batch(warm[:2], engine="scalar")
            print(f"{scenario} / {ctrl}: programs ready (traced and compiled, or loaded): "
                  + ", ".join(ready)
                  + (f"; lane fallback: {rep['fallback']}" if rep["fallback"] else ""))
            twenty = runs_for(scenario, ctrl, 20, args.duration)
            for lanes in configs:
                _set(lanes)
                dx, da, worst = agreement(twenty)
                print(f"  blocks of {lanes or 'default'} lanes vs scalar, 20 runs of "
                      f"{args.duration:g} s:"
                      f" final state max rel {dx:.2e}, stored metrics max rel {da:.2e} ({worst})")
            print(f"  scalar vs scalar with the mass one ulp off: {sensitivity(twenty):.2e}")
            for n in args.sizes:
                runs = runs_for(scenario, ctrl, n, args.duration)
                scalar = {t: rate(runs, "scalar", t, args.repeats)[0]
                          for t in sorted({1, cores})}
                for lanes in configs:
                    _set(lanes)
                    cells = []
                    for threads, sr in scalar.items():
                        lr, lrep = rate(runs, "lanes", threads, args.repeats)
                        cells.append(f"{threads} core{'s' if threads > 1 else ''}: lanes "
                                     f"{lr:6.2f}, scalar {sr:5.2f} ({lr / sr:4.1f}x)")
                        if lrep.get("scalar"):
                            cells[-1] += f" [{lrep['scalar']} runs fell back]"
                    tag = (f"L = {default_lanes(n, threads=1)}/{default_lanes(n, threads=cores)}"
                           if lanes is None else f"L = {lanes:2d}")
                    print(f"  N = {n:5d}, {tag}  " + ";  ".join(cells) + "  M run-steps/s")
                if clanes is not None and scenario == "paper" and ctrl == "RAS-BSC":
                    steps = round(args.duration * 400)
                    hand = [f"{t} core{'s' if t > 1 else ''} "
                            f"{clanes.run(n, steps, t, args.repeats)[0]:6.2f}"
                            for t in sorted({1, cores})]
                    print(f"  N = {n:5d}, C by hand in lanes of {clanes.lanes}:  "
                          + ";  ".join(hand) + "  M run-steps/s")
            numba.set_num_threads(cores)
    ref = c_reference(3)
    if ref is not None:
        c = 60000 / ref[0] / 1e6
        print(f"\nplain C reference (paper plant, RAS-BSC, cc -O2, one core): {c:.2f} M "
              f"run-steps/s; x {cores} cores = {cores * c:.2f}")
        if clanes is not None:
            _, x0 = clanes.run(clanes.lanes, 60000, 1, 1)
            d = float(np.max(np.abs(x0 - ref[1]) / np.maximum(np.abs(ref[1]), 1e-300)))
            print(f"C by hand in lanes (cc -O3 -march=native, blocks of {clanes.lanes}): lane 0"
                  f" vs the scalar C loop after 150 s, final state max rel {d:.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
