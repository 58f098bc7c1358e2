"""Peak memory and wall time of a campaign on each engine, each in a process of its own.

Flies the shipped robustness campaign (``f450-realistic``: 150 s, sensors, wind; RAS-BSC,
RA-BSC, BSC), cut to ``--runs`` runs, with ``quadtrack campaign --engine E --no-figures`` in a
fresh process per engine, and prints each process's peak resident memory (``ru_maxrss`` from
``os.wait4``) and wall time, and the ratio lanes / scalar. The kernels and lane programs are
loaded from their caches (a first, warming flight of 8 runs per engine is not counted).

Run: python benchmarks/bench_campaign_memory.py [--runs 48] [--engines scalar lanes]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from importlib import resources
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _machine import machine


def spec_file(folder: Path, runs: int) -> Path:
    text = resources.files("quadtrack").joinpath("campaigns/robustness.toml").read_text()
    text = text.replace("runs = 200", f"runs = {runs}")
    p = folder / f"robustness-{runs}.toml"
    p.write_text(text)
    return p


def fly(spec: Path, engine: str, out: Path) -> tuple[float, float]:
    """(peak RSS [GB], wall time [s]) of one ``quadtrack campaign`` process."""
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "quadtrack", "campaign", str(spec),
                             "--engine", engine, "--no-figures", "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    err = proc.stderr.read().decode() if proc.stderr else ""
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"quadtrack campaign --engine {engine} failed:\n{err}")
    return usage.ru_maxrss / 1e6, wall  # ru_maxrss is in kB on Linux


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=48)
    ap.add_argument("--engines", nargs="+", default=["scalar", "lanes"])
    a = ap.parse_args()
    print(machine())
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        warm = spec_file(tmp, 8)
        for e in a.engines:
            fly(warm, e, tmp / f"warm-{e}")
        spec = spec_file(tmp, a.runs)
        got = {}
        for e in a.engines:
            got[e] = fly(spec, e, tmp / e)
            print(f"{e:7s} {a.runs} runs x 3 controllers: peak RSS {got[e][0]:.2f} GB, "
                  f"{got[e][1]:.1f} s")
        if {"scalar", "lanes"} <= set(got):
            print(f"lanes / scalar: memory {got['lanes'][0] / got['scalar'][0]:.2f}x, "
                  f"time {got['lanes'][1] / got['scalar'][1]:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
