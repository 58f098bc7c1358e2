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
