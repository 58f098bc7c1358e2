"""Size and load time of the paper study's report page, and its screenshots.

    python benchmarks/bench_report.py [--out DIR] [--shots docs/img] [--repeats 3]

Flies ``quadtrack reproduce`` (preset matched) into DIR, writes ``report.html`` (timed), opens
it in headless Chromium ``--repeats`` times (the system's, driven by playwright) and prints the
page's size, the time until the first figure is drawn and until every figure is, and how far the
replay advanced in 2 s of play; saves ``report.png`` and ``replay.png`` into ``--shots``.
Needs the html extra (pip install '.[html]') and Chromium.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path


def main() -> None:
    from quadtrack.errors import MissingExtraError, require

    try:  # needs the html extra: pip install '.[html]'
        require("plotly", "benchmarks/bench_report.py")
    except MissingExtraError as err:
        raise SystemExit(str(err)) from None
    from quadtrack.report import write_report
    from quadtrack.report.browser import check_report
    from quadtrack.study.reproduce import reproduce

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="quadtrack-results/bench-report")
    ap.add_argument("--shots", default=None, help="folder for the screenshots")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    study = reproduce("matched", args.out, figures=False, echo=None, overwrite=True)
    t0 = time.perf_counter()
    path = write_report(study.out)
    write_s = time.perf_counter() - t0
    size = path.stat().st_size
    firsts, loads, adv = [], [], []
    for i in range(args.repeats):
        r = check_report(path, args.shots if i == 0 else None, play_s=2.0, seek_s=75.0)
        assert not r.page_errors and not r.console_errors, (r.page_errors, r.console_errors)
        firsts.append(r.first_s)
        loads.append(r.load_s)
        adv.append(max(r.replay_t) - r.replay_t[0])
    from plotly.offline import get_plotlyjs

    js = len(get_plotlyjs().encode())
    print(f"paper study page: {size / 1e6:.2f} MB (plotly.js {js / 1e6:.2f} MB of it), written in "
          f"{write_s:.2f} s")
    print(f"headless Chromium (software WebGL), {args.repeats} loads: first figure drawn after "
          f"{statistics.median(firsts):.2f} s (min {min(firsts):.2f}), every figure after "
          f"{statistics.median(loads):.2f} s (min {min(loads):.2f}); the replay advanced "
          f"{statistics.median(adv):.2f} s of flight in 2 s of play at x1")
    if args.shots:
        print(f"screenshots: {Path(args.shots) / 'report.png'}, {Path(args.shots) / 'replay.png'}")


if __name__ == "__main__":
    main()
