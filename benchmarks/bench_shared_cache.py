"""Processes sharing a lane cache build each program once: a Dask campaign's first pass.

Runs a campaign on a local Dask cluster (``--workers`` processes, one thread each) on the lane
engine with an empty lane cache, with the engine's claims (``lanes.engine._claim``: the first
process to need a program builds it, the others wait and load it) and, as the before, with
them switched off in every worker (each worker traces and compiles every program it meets).
Prints the wall time, the programs each worker traced, and the summary's agreement. The two
variants alternate, ``--repeats`` times each, each with a new cluster and an empty cache.

Needs the dask extra (pip install '.[dask]').

Run: python benchmarks/bench_shared_cache.py [--workers 2] [--runs 48] [--repeats 2] [--chunk 8]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import tomllib
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _machine import machine


def _claims_off() -> None:
    from quadtrack.lanes import engine as le

    le._claim = lambda key: None


def _traced() -> int:
    from quadtrack.lanes import engine as le

    return le._TRACED[0]


def one(spec, claims: bool, workers: int, chunk: int) -> tuple[float, list[int], object]:
    import distributed

    from quadtrack.campaign import run_campaign
    from quadtrack.campaign.store import load_results

    with tempfile.TemporaryDirectory() as tmp:
        os.environ["QUADTRACK_CACHE_DIR"] = str(Path(tmp) / "cache")
        with distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                      dashboard_address=None) as cluster, \
                distributed.Client(cluster) as client:
            if not claims:
                client.run(_claims_off)
            t0 = time.perf_counter()
            run_campaign(spec, Path(tmp) / "out", scheduler=client, runs_per_chunk=chunk,
                         figures=False, progress=False, echo=None, engine="lanes")
            s = time.perf_counter() - t0
            traced = sorted(client.run(_traced).values())
        df = load_results(Path(tmp) / "out").drop(columns=["wall_time_s"], errors="ignore")
        df = df.sort_values(["run", "controller"]).reset_index(drop=True)
    return s, traced, df


def main() -> None:
    from quadtrack.errors import MissingExtraError, require

    try:  # needs the dask extra: pip install '.[dask]'
        require("distributed", "benchmarks/bench_shared_cache.py")
    except MissingExtraError as err:
        raise SystemExit(str(err)) from None
    from quadtrack.campaign import load_campaign_spec
    from quadtrack.campaign.spec import campaign_path

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--runs", type=int, default=48)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--chunk", type=int, default=8, help="runs per chunk (default 8)")
    args = ap.parse_args()
    data = tomllib.loads(campaign_path("robustness").read_text(encoding="utf-8"))
    spec = load_campaign_spec({**data, "runs": args.runs,
                               "overrides": {"simulation.duration": args.duration}})
    print(machine())
    print(f"robustness campaign, {args.runs} runs x {len(spec.controllers)} controllers of "
          f"{args.duration:g} s in chunks of {args.chunk}, lanes, empty lane cache, "
          f"{args.workers} Dask worker processes")
    print()
    print("| claims | wall [s] | programs traced per worker |")
    print("|---|---:|---|")
    ref = None
    for _ in range(args.repeats):
        for claims in (False, True):
            s, traced, df = one(spec, claims, args.workers, args.chunk)
            same = "" if ref is None else (" (results identical)" if df.equals(ref)
                                           else " (results DIFFER)")
            ref = df if ref is None else ref
            print(f"| {'on' if claims else 'off'} | {s:.1f} | {traced}{same} |", flush=True)


if __name__ == "__main__":
    main()
