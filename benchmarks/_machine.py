"""Shared helpers for the benchmark scripts: what machine this is, and median timings."""

from __future__ import annotations

import os
import platform
import shutil
import statistics
import subprocess
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

C_SOURCE = Path(__file__).parent / "c_reference" / "rasbsc_loop.c"
C_LANES_SOURCE = Path(__file__).parent / "c_reference" / "rasbsc_lanes.c"


def machine() -> str:
    """One line: CPU model, cores, Python and library versions."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import numba
    import numpy

    return (f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, "
            f"numpy {numpy.__version__}, numba {numba.__version__}")


def median_time(fn: Callable[[], object], repeats: int = 7, warmup: int = 1) -> tuple[float, float]:
    """Median and minimum wall time [s] of ``fn()`` over ``repeats`` calls after ``warmup``."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), min(times)


def c_reference(repeats: int) -> tuple[float, np.ndarray] | None:
    """Build and run the plain C reference (``cc -O2``): median seconds per 150 s run and its
    final plant state; ``None`` without a C compiler."""
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(tmp) / "rasbsc_loop"
        subprocess.run([cc, "-O2", "-o", str(exe), str(C_SOURCE), "-lm"], check=True)
        out = subprocess.run([str(exe), str(repeats)], check=True, capture_output=True,
                             text=True).stdout.split("\n")
    return float(out[0].split()[1]), np.array([float(v) for v in out[2].split()[1:]])


class CLanes:
    """The hand-written lane version of the C reference (``c_reference/rasbsc_lanes.c``), built
    once with ``cc -O3 -march=native -fopenmp`` for blocks of ``lanes``: what a program of the
    same closed loop written for this CPU's vector units reaches (the ceiling the lane engine is
    measured against). ``None`` from :meth:`build` without a C compiler with OpenMP."""

    def __init__(self, exe: Path, tmp: tempfile.TemporaryDirectory, lanes: int):
        self.exe, self._tmp, self.lanes = exe, tmp, lanes

    @classmethod
    def build(cls, lanes: int) -> CLanes | None:
        cc = shutil.which("cc") or shutil.which("gcc")
        if cc is None:
            return None
        tmp = tempfile.TemporaryDirectory()
        exe = Path(tmp.name) / "rasbsc_lanes"
        r = subprocess.run([cc, "-O3", "-march=native", "-fno-math-errno", "-fopenmp",
                            f"-DLANES={lanes}", "-o", str(exe), str(C_LANES_SOURCE), "-lm"],
                           capture_output=True, text=True)
        if r.returncode != 0:
            tmp.cleanup()
            return None
        return cls(exe, tmp, lanes)

    def run(self, runs: int, steps: int, threads: int, repeats: int) -> tuple[float, np.ndarray]:
        """Best M run-steps/s over ``repeats`` flights of ``runs`` runs of ``steps`` periods on
        ``threads`` threads, and lane 0's final plant state (the nominal mass)."""
        env = dict(os.environ, OMP_NUM_THREADS=str(threads))
        out = subprocess.run([str(self.exe), str(runs), str(steps), str(repeats)], check=True,
                             capture_output=True, text=True, env=env).stdout.split("\n")
        best = float(out[1].split()[1])
        rate = max(runs, self.lanes) * steps / best / 1e6  # the runs asked for (not padding)
        return rate, np.array([float(v) for v in out[3].split()[1:]])
