"""The compiled kernels are cached on disk: a second process does not recompile."""

from __future__ import annotations

import json
import os
import subprocess
import sys

SCRIPT = """
import json, time
t0 = time.perf_counter()
import quadtrack as q
from quadtrack.sim.loop import closed_loop
r = q.simulate(q.Scenario(simulation=q.SimulationSettings(duration=0.1)))
s = closed_loop.stats
print(json.dumps({"hits": sum(s.cache_hits.values()), "misses": sum(s.cache_misses.values()),
                  "ok": r.ok, "seconds": time.perf_counter() - t0}))
"""


def _run(env):
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True,
                         text=True, timeout=600, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_second_process_loads_the_cache(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    first = _run(env)
    second = _run(env)
    assert first["ok"] and second["ok"]
    assert first["misses"] >= 1 and first["hits"] == 0  # compiled and stored
    assert second["misses"] == 0 and second["hits"] >= 1  # loaded, not recompiled
    assert any(p.suffix == ".nbi" for p in tmp_path.rglob("*"))
