"""What moved the ranking: the standard bench with one harness choice reverted at a time.

Flies the standard suite (40 rungs x 10 seeds) for every controller at its defaults, and beside
them one more entry per change, each the same controller with that one choice set back to what
it was (or to the alternative a reviewer would ask about). All entries are ranked in one
leaderboard (scores are geometric means of the rungs' stage-2 3-D RMSE relative to RAS-BSC, a
failed run counting as ten typical errors of its rung: the entries together set that penalty,
so the defaults' scores differ slightly from a bench of the defaults alone), and the second
table prints, per change, the score and failed runs with the default and with the change, and
the rank the controller would take among the defaults with it.

Run: python benchmarks/bench_what_moved.py [--out DIR] [--seeds N]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from quadtrack._config import to_dict
from quadtrack.bench.runner import run_bench
from quadtrack.bench.suite import load_suite
from quadtrack.control.geometric import SE3Gains
from quadtrack.control.pid import PIDGains

_CLEAN_IMU = {f"sensors.{s}.{k}": [0.0, 0.0, 0.0] for s in ("gyro", "accel")
              for k in ("vibration_std", "bias", "bias_walk")}


def _gains(name: str, gains) -> dict:
    return {f"controller_gains.{name}.{k}": v for k, v in to_dict(gains).items()}


#: (controller, label of the reverted choice, the overrides that revert it).
CHANGES = (
    ("PID", "raw sensors (no navigation filter)", {"estimation.kind": "none"}),
    ("SE3", "raw sensors (no navigation filter)", {"estimation.kind": "none"}),
    ("INDI", "raw sensors (no navigation filter)", {"estimation.kind": "none"}),
    ("PID", "the equal-bandwidth procedure's gains", _gains("PID", PIDGains.procedure())),
    ("SE3", "the equal-bandwidth procedure's gains", _gains("SE3", SE3Gains.procedure())),
    ("PID", "no hover-thrust estimator", {"controller_gains.PID.hover_thrust": "model"}),
    ("PID", "no horizontal thrust margin", {"controller_gains.PID.xy_margin": 0.0}),
    ("SE3", "W_d from the reference's jerk only",
     {"controller_gains.SE3.attitude_rate": "reference"}),
    ("SE3", "Lee et al. as printed (no limits, no integral)",
     _gains("SE3", SE3Gains.lee2010_structure())),
    ("INDI", "a clean IMU (no vibration, no biases)", _CLEAN_IMU),
    ("RAS-BSC", "on the navigation filter", {"estimation.controllers.RAS-BSC": "ekf"}),
    ("ADRC", "on the navigation filter", {"estimation.controllers.ADRC": "ekf"}),
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="output folder (default: a temporary one)")
    ap.add_argument("--seeds", type=int, help="seeds per rung (default: the suite's 10)")
    a = ap.parse_args()
    out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="what-moved-"))
    suite = load_suite("standard", seeds=a.seeds)
    variants = [(f"{c} [{i}]", load_suite("standard", controllers=[c], seeds=a.seeds,
                                          overrides=ov))
                for i, (c, _, ov) in enumerate(CHANGES)]
    res = run_bench(suite, out, figures=False, variants=variants, echo=None)
    board = res.leaderboard.set_index("controller")
    base = [c for c in board.index if "[" not in c]

    def rank(name: str, score: float) -> int:  # among the defaults, this entry in its place
        return 1 + sum(board.loc[b, "score"] < score for b in base if b != name)

    print("| rank | entry | score | failed runs |")
    print("|---|---|---|---|")
    for name, row in board.iterrows():
        i = name.split("[")[-1].rstrip("]") if "[" in name else None
        label = name if i is None else f"{CHANGES[int(i)][0]}, {CHANGES[int(i)][1]}"
        print(f"| {int(row['rank'])} | {label} | {row['score']:.2f} | "
              f"{int(row['failures'])}/{int(row['runs'])} |")
    print()
    print("| change (one at a time, from the defaults) | controller | score | failed runs | "
          "rank among the defaults |")
    print("|---|---|---|---|---|")
    for i, (c, what, _) in enumerate(CHANGES):
        d, v = board.loc[c], board.loc[f"{c} [{i}]"]
        print(f"| {what} | {c} | {d['score']:.2f} → {v['score']:.2f} | "
              f"{int(d['failures'])} → {int(v['failures'])} of {int(d['runs'])} | "
              f"{rank(c, d['score'])} → {rank(c, v['score'])} |")
    print(f"\n({res.flown} runs flown in {res.seconds:.0f} s; results in {out})",
          file=sys.stderr)


if __name__ == "__main__":
    main()
