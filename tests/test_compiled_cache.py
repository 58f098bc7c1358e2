"""The compiled kernels are cached on disk: a second process does not recompile."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import quadtrack as q
from quadtrack.sim.loop import closed_loop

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


def test_second_process_loads_the_cache():
    # this process compiled the closed loop (or loaded it) and the cache holds it; a fresh
    # process must load it, not compile it (a cold compile in a scratch cache costs a minute,
    # which is what this test used to spend)
    r = q.simulate(q.Scenario(simulation=q.SimulationSettings(duration=0.1)))
    s = closed_loop.stats
    assert r.ok and sum(s.cache_hits.values()) + sum(s.cache_misses.values()) >= 1
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                         timeout=600, check=True)
    second = json.loads(out.stdout.strip().splitlines()[-1])
    assert second["ok"]
    assert second["misses"] == 0 and second["hits"] >= 1  # loaded, not recompiled
    pkg = Path(q.__file__).parent
    assert list(pkg.rglob("loop.closed_loop-*.nbi"))  # the cache lives beside the sources
