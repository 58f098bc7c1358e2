"""Time to write the report page of every shipped scenario's run, and what the page holds.

For each built-in scenario (``paper``, ``f450-bench``, ``f450-realistic``), flies
``quadtrack run NAME`` (its own controllers, or ``--controllers``) without figures, then times
``write_report`` on the folder ``--repeats`` times and prints the median, the page's size and
how many saturation intervals it shades (each controller's and input's are one filled trace).

Needs the html extra (pip install '.[html]').

Run: python benchmarks/bench_report_pages.py [--controllers all] [--repeats 3]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _machine import machine


def main() -> int:
    from quadtrack.errors import MissingExtraError, require

    try:
        require("plotly", "benchmarks/bench_report_pages.py")
    except MissingExtraError as err:
        raise SystemExit(str(err)) from None
    from quadtrack.cli import main as cli
    from quadtrack.control.registry import CONTROLLER_NAMES
    from quadtrack.report import write_report
    from quadtrack.scenario.builtin import BUILTIN_SCENARIOS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controllers", default=None, help="comma-separated, or 'all'")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    ctrls = ",".join(CONTROLLER_NAMES) if a.controllers == "all" else a.controllers
    print(machine())
    with tempfile.TemporaryDirectory() as tmp:
        for name in BUILTIN_SCENARIOS:
            out = Path(tmp) / name
            argv = ["run", name, "--no-figures", "--out", str(out)]
            if ctrls:
                argv += ["--controllers", ctrls]
            with contextlib.redirect_stdout(io.StringIO()) as said:
                code = cli(argv)
            if code != 0:
                raise SystemExit(f"quadtrack run {name} failed:\n{said.getvalue()}")
            times = []
            for _ in range(a.repeats):
                t0 = time.perf_counter()
                page = write_report(out)
                times.append(time.perf_counter() - t0)
            text = page.read_text()
            figs = json.loads(re.search(r"var figs = (\{.*?\});\n", text, re.S).group(1))
            sat = [t for t in figs["fig-inputs"]["data"]
                   if t.get("name", "").endswith(" saturated")]
            n = sum(sum(1 for x in t["x"] if x is None) for t in sat)
            print(f"{name:16s} page {statistics.median(times):5.2f} s (median of "
                  f"{a.repeats}), {page.stat().st_size / 1e6:4.1f} MB, {n} saturation "
                  f"intervals in {len(sat)} traces")
    return 0


if __name__ == "__main__":
    sys.exit(main())
