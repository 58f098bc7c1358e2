"""What ``quadtrack reproduce`` and ``quadtrack run`` share: flying a study, its metrics
document, and writing it (all or nothing)."""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from quadtrack._config import to_dict
from quadtrack.analysis.report import run_metrics
from quadtrack.scenario.paper import Scenario
from quadtrack.sim.engine import simulate
from quadtrack.sim.result import SimResult
from quadtrack.study.options_study import score as table_score
from quadtrack.study.outputs import staged_output, write_json
from quadtrack.study.paper_values import paper_metrics

__all__ = ["DEFAULT_OUT", "PAPER_ORDER", "StudyResult", "metrics_document", "notes_lines",
           "run_study", "write_study"]

DEFAULT_OUT = Path("quadtrack-results")
PAPER_ORDER = ("BSC", "RA-BSC", "RAS-BSC")


@dataclass
class StudyResult:
    """What a study produced.

    Attributes
    ----------
    scenario : Scenario
    results : dict of str to SimResult
    metrics : dict
        The content of ``metrics.json``.
    out : Path or None
        Where the files went.
    files : list of Path
    timings : dict of str to float
        Seconds spent simulating and writing.
    """

    scenario: Scenario
    results: dict[str, SimResult]
    metrics: dict[str, Any]
    out: Path | None = None
    files: list[Path] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)


def run_study(scenario: Scenario, controllers: Sequence[str] | None = None,
              echo: Callable[[str], None] | None = None) -> dict[str, SimResult]:
    """Fly every controller of the study; returns ``{name: SimResult}`` in the paper's order.

    Parameters
    ----------
    scenario : Scenario
    controllers : sequence of str, optional
        Default: ``scenario.controllers``.
    echo : callable, optional
        Receives one progress line per run.
    """
    names = list(controllers or scenario.controllers)
    names.sort(key=lambda c: PAPER_ORDER.index(c) if c in PAPER_ORDER else len(PAPER_ORDER))
    out = {}
    for c in names:
        r = simulate(scenario, c)
        if echo:
            echo(f"  {c:8s} {r.status:>9s}  t_end = {r.t_end:6.1f} s  "
                 f"({r.periods} periods in {r.wall_time_s:.2f} s)")
        out[c] = r
    return out


def metrics_document(scenario: Scenario, results: Mapping[str, SimResult],
                     preset_name: str | None = None) -> dict[str, Any]:
    """The content of ``metrics.json``."""
    ms = scenario.metrics
    per = {c: run_metrics(r) for c, r in results.items()}
    doc: dict[str, Any] = {
        "preset": preset_name,
        "scenario": scenario.name,
        "definitions": {
            "convergence_time": "first time after which |error| stays within the band until the "
                                "end of stage 1, measured from its start; null if never",
            "convergence": ms.convergence,
            "criterion": ms.describe(),
            "settling_fraction": ms.settling_fraction,
            "position_band_m": ms.position_band,
            "heading_band_deg": ms.heading_band_deg,
            "stage1_s": list(ms.stage1),
            "stage2_s": list(ms.stage2),
            "peak_to_peak": "max(error) - min(error) over stage 2",
            "saturated_fraction": "fraction of control instants where applied != commanded",
        },
        "options": to_dict(scenario.options),
        "controllers": per,
        "paper": paper_metrics(),
    }
    if all(c in per for c in PAPER_ORDER):
        doc["score_vs_paper"] = table_score(per)
    return doc


_STOPPED = re.compile(r"^(?P<head>stage \d window \S+ s) (?P<kind>cut short|not flown): the "
                      r"run stopped \((?P<status>[^)]+)\) at (?P<t>\S+) s, so (?P<what>.+)$")


def notes_lines(ctrls: dict[str, Any]) -> list[str]:
    """The metric notes of a study, each once: the same window missed by several controllers'
    runs is one note naming each (``stage 2 window 50-150 s not flown: BSC stopped (diverged)
    at 48.9 s, RAS-BSC (diverged) at 48.7 s, so stage-2 errors are n/a``)."""
    grouped: dict[tuple[str, str, str], list[str]] = {}
    seen: dict[str, None] = {}
    for c, m in ctrls.items():
        for n in m.get("notes", ()):
            hit = _STOPPED.match(n)
            if hit is None:
                seen.setdefault(n)
                continue
            key = (hit["head"], hit["kind"], hit["what"])
            if key not in grouped:
                seen.setdefault(f"\0{len(grouped)}")
                grouped[key] = []
            grouped[key].append(f"{c} ({hit['status']}) at {hit['t']} s")
    keys = list(grouped)
    out = []
    for n in seen:
        if n.startswith("\0"):
            head, kind, what = keys[int(n[1:])]
            who = grouped[keys[int(n[1:])]]
            out.append(f"{head} {kind}: the run{'s' * (len(who) > 1)} of {', '.join(who)} "
                       f"stopped, so {what}")
        else:
            out.append(n)
    return ["", *(f"note: {n}" for n in out)] if out else []


def write_study(study: StudyResult, out_dir: Path, fmt: str, figures: bool,
                overwrite: bool = False) -> list[Path]:
    """Write ``metrics.json``, ``scenario.json``, time series and figures, all or nothing,
    replacing an earlier result in ``out_dir``."""
    with staged_output(out_dir, overwrite) as stage:
        write_json(stage / "metrics.json", study.metrics)
        write_json(stage / "scenario.json", study.scenario.to_dict())
        for c, r in study.results.items():
            r.save(stage / f"timeseries_{c}.{fmt}", format=fmt)
        if figures:
            from quadtrack.plotting.figures import paper_figures

            paper_figures(study.results, stage / "figures")
        files = [out_dir / p.relative_to(stage) for p in sorted(stage.rglob("*")) if p.is_file()]
    return files
