"""Speed of the branch-free transcendentals in a loop over lanes, against libm calls.

    python benchmarks/bench_vmath.py [--n 1000000] [--repeats 7]

ns per element (best of the repeats) for sin and cos together and for atan2, each as a compiled
loop calling ``math`` (libm: the loop stays scalar) and calling ``quadtrack._vmath`` (the loop
vectorises), with numpy's ufuncs for scale; prints the CPU's vector features numba sees.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from quadtrack._jit import kernel
from quadtrack._vmath import vatan2, vsincos


@kernel
def _libm_sincos(x, s, c):
    for i in range(x.size):
        s[i] = math.sin(x[i])
        c[i] = math.cos(x[i])


@kernel
def _v_sincos(x, s, c):
    for i in range(x.size):
        a, b = vsincos(x[i])
        s[i] = a
        c[i] = b


@kernel
def _libm_atan2(y, x, o):
    for i in range(x.size):
        o[i] = math.atan2(y[i], x[i])


@kernel
def _v_atan2(y, x, o):
    for i in range(x.size):
        o[i] = vatan2(y[i], x[i])


def _best(fn, repeats: int, n: int) -> float:
    fn()
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return 1e9 * best / n


def main() -> None:
    import numba

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    x = rng.uniform(-10.0, 10.0, args.n)
    y = rng.standard_normal(args.n)
    s, c, o = np.empty_like(x), np.empty_like(x), np.empty_like(x)
    feats = numba.config.CPU_FEATURES or "host default"
    print(f"CPU: {numba.config.CPU_NAME or 'host'}; features {feats[:60]}")
    rows = [
        ("sin + cos, libm in a compiled loop", lambda: _libm_sincos(x, s, c)),
        ("sin + cos, _vmath.vsincos", lambda: _v_sincos(x, s, c)),
        ("sin + cos, numpy ufuncs", lambda: (np.sin(x, out=s), np.cos(x, out=c))),
        ("atan2, libm in a compiled loop", lambda: _libm_atan2(y, x, o)),
        ("atan2, _vmath.vatan2", lambda: _v_atan2(y, x, o)),
        ("atan2, numpy ufunc", lambda: np.arctan2(y, x, out=o)),
    ]
    res = {name: _best(fn, args.repeats, args.n) for name, fn in rows}
    for name, ns in res.items():
        print(f"  {name:38s} {ns:6.2f} ns per element")
    print(f"  vsincos / libm = {res[rows[1][0]] / res[rows[0][0]]:.2f}, "
          f"vatan2 / libm = {res[rows[4][0]] / res[rows[3][0]]:.2f}")


if __name__ == "__main__":
    main()
