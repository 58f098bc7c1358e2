"""Measure how each reading of the paper's ambiguities moves Tables 3-4, and pick ``matched``.

Score of a set of options: the mean, over the 24 entries of Tables 3 and 4 (three controllers, four
convergence times, four peak-to-peak errors), of ``|ln(simulated / paper)|``, each entry capped at
``ln 10`` (an entry that is ``nan`` - never converged, diverged - counts ``ln 10``). 0 is a perfect
reproduction; 0.1 means entries are off by about 10 % on average.

The paper also states two properties its reading must have (Section 6.2): RAS-BSC "performs
similarly to the RA-BSC approach as long as the control input is not saturated", and RAS-BSC
converges faster than RA-BSC while the inputs saturate (Table 3, every axis). ``matched`` is the
best-scoring set of options that has both (:func:`claims_violated` checks them), completes every
run, and keeps every term the paper prints: a reading that drops a printed term (``attitude_rate
= "zero"`` drops the feed-forward of (38)) stays available as an option but is never part of
``matched``, however well it fits a table (:data:`DROPS_PRINTED_TERM`). The start-up is the
paper's (observer and filters from zero, as its Figures show) and the derivatives come from the
paper's filters.

Run ``python -m quadtrack.study.options_study`` to redo the search and print the tables that
``docs/options.md`` shows.
"""

from __future__ import annotations

import itertools
import math
import os
import sys
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

from quadtrack.analysis.report import run_metrics
from quadtrack.control.options import OPTION_CHOICES, PaperOptions, preset
from quadtrack.scenario.paper import Scenario, paper_scenario
from quadtrack.sim.engine import simulate
from quadtrack.sim.status import COMPLETED
from quadtrack.study.paper_values import PAPER_TABLE3, PAPER_TABLE4

__all__ = ["DEPENDS", "OptionsScore", "one_at_a_time", "score", "search"]

CONTROLLERS = ("BSC", "RA-BSC", "RAS-BSC")
#: Not searched: numerics, the ESO input (the design fixes it to the applied input), and the printed
#: B1 (it leaves y uncontrollable; see the one-at-a-time table).
_FIXED = {"b1": "standard", "eso_integration": "rk4", "eso_input": "applied",
          "eso_init": "zero", "filter_init": "zero", "feedforward": "filter"}
#: Readings that drop a term the paper prints: never part of ``matched``.
DROPS_PRINTED_TERM: dict[str, tuple[str, ...]] = {"attitude_rate": ("zero",)}
#: Extensions of the law, not readings of the paper: never searched.
EXTENSIONS: dict[str, tuple[str, ...]] = {"attitude_rate": ("reference",)}
#: The options each controller's trajectory depends on (others cannot change its result).
DEPENDS: dict[str, tuple[str, ...]] = {
    "BSC": ("b1", "attitude_rate", "filter_init", "d2", "theta_d", "u_max_units", "feedforward"),
    "RA-BSC": ("b1", "attitude_rate", "filter_init", "d2", "theta_d", "u_max_units", "eso_init",
               "eso_input", "eso_integration", "feedforward"),
    "RAS-BSC": tuple(OPTION_CHOICES),
}
_CAP = math.log(10.0)


def entry_error(sim: float, paper: float) -> float:
    """``|ln(sim/paper)|`` capped at ``ln 10``; ``nan``/non-positive counts as the cap."""
    if not (math.isfinite(sim) and sim > 0):
        return _CAP
    return min(abs(math.log(sim / paper)), _CAP)


def table_metrics(scenario: Scenario, controller: str) -> dict[str, dict[str, float]]:
    """Convergence times and peak-to-peak errors of one controller."""
    m = run_metrics(simulate(scenario, controller))
    return {"convergence_time_s": m["convergence_time_s"], "peak_to_peak": m["peak_to_peak"],
            "status": m["status"]}


def score(metrics: dict[str, dict[str, dict[str, float]]]) -> float:
    """Mean capped log-error of Tables 3-4 (see the module docstring)."""
    errs = []
    for c in CONTROLLERS:
        errs += [entry_error(metrics[c]["convergence_time_s"][k], p)
                 for k, p in PAPER_TABLE3[c].items()]
        errs += [entry_error(metrics[c]["peak_to_peak"][k], p) for k, p in PAPER_TABLE4[c].items()]
    return sum(errs) / len(errs)


def claims_violated(metrics: dict[str, dict]) -> list[str]:
    """The paper's qualitative claims that these results contradict (empty: all hold)."""
    out = []
    if any(metrics[c]["status"] not in COMPLETED for c in CONTROLLERS):
        out.append("a run did not complete")
    ra, ras = metrics["RA-BSC"], metrics["RAS-BSC"]
    for k in ("x_m", "y_m", "z_m", "heading_deg"):
        a, b = ra["peak_to_peak"][k], ras["peak_to_peak"][k]
        if not (math.isfinite(a) and math.isfinite(b)) or abs(a - b) > 0.02 * max(a, b):
            out.append("RAS-BSC differs from RA-BSC without saturation (stage 2)")
            break
    for k in ("x", "y", "z", "heading"):
        a, b = ra["convergence_time_s"][k], ras["convergence_time_s"][k]
        if not (math.isfinite(b) and (not math.isfinite(a) or b <= a)):
            out.append(f"RAS-BSC converges slower than RA-BSC in {k}")
    return out


@dataclass(frozen=True)
class OptionsScore:
    """One evaluated set of options."""

    options: PaperOptions
    score: float
    metrics: dict

    @property
    def violated(self) -> list[str]:
        """Qualitative claims of the paper these results contradict."""
        return claims_violated(self.metrics)


def _key(options: PaperOptions, controller: str) -> tuple:
    return (controller, *(getattr(options, n) for n in DEPENDS[controller]))


def _job(args):
    scenario, controller = args
    return _key(scenario.options, controller), table_metrics(scenario, controller)


def evaluate_many(option_sets: Sequence[PaperOptions], base: Scenario | None = None,
                  workers: int | None = None, progress: bool | None = None) -> list[OptionsScore]:
    """Score every set of options, flying each distinct (controller, relevant options) once."""
    base = base or paper_scenario("matched")
    jobs: dict[tuple, Scenario] = {}
    for o in option_sets:
        for c in CONTROLLERS:
            jobs.setdefault(_key(o, c), (base.replace(options=o), c))
    workers = workers or os.cpu_count() or 1
    results: dict[tuple, dict] = {}
    with ProcessPoolExecutor(max_workers=workers) as pool:
        it = pool.map(_job, list(jobs.values()), chunksize=4)
        if progress or (progress is None and sys.stderr.isatty()):
            from tqdm import tqdm

            it = tqdm(it, total=len(jobs), desc="runs", unit="run", file=sys.stderr)
        for key, metrics in it:
            results[key] = metrics
    out = []
    for o in option_sets:
        metrics = {c: results[_key(o, c)] for c in CONTROLLERS}
        out.append(OptionsScore(o, score(metrics), metrics))
    return out


def drops_printed_term(options: PaperOptions) -> list[str]:
    """The options of ``options`` whose reading drops a term the paper prints."""
    return [f"{n}={getattr(options, n)}" for n, bad in DROPS_PRINTED_TERM.items()
            if getattr(options, n) in bad]


def search(names: Iterable[str], base_options: PaperOptions | None = None,
           base: Scenario | None = None, workers: int | None = None,
           admissible_only: bool = False) -> list[OptionsScore]:
    """Exhaustive search over the options ``names`` (others fixed at ``base_options``); best
    first. ``admissible_only`` leaves out readings that drop a printed term."""
    base_options = base_options or preset("matched")
    names = list(names)
    sets = [base_options.replace(**dict(zip(names, combo, strict=True)))
            for combo in itertools.product(*(
                tuple(c for c in OPTION_CHOICES[n] if c not in EXTENSIONS.get(n, ()))
                for n in names))]
    if admissible_only:
        sets = [o for o in sets if not drops_printed_term(o)]
    return sorted(evaluate_many(sets, base, workers), key=lambda s: s.score)


def one_at_a_time(base_options: PaperOptions, base: Scenario | None = None,
                  workers: int | None = None) -> list[tuple[str, str, OptionsScore]]:
    """``base_options`` and every single-option change of it, scored."""
    variants = [("(none)", "", base_options)]
    for name, choices in OPTION_CHOICES.items():
        for c in choices:
            if c != getattr(base_options, name):
                variants.append((name, c, base_options.replace(**{name: c})))
    scored = evaluate_many([v[2] for v in variants], base, workers)
    return [(n, c, s) for (n, c, _), s in zip(variants, scored, strict=True)]


def _fmt(x: float, digits: int = 1) -> str:
    return "nan" if not math.isfinite(x) else f"{x:.{digits}f}"


def markdown_row(label: str, s: OptionsScore) -> str:
    """One row: label, score, then the 24 table entries."""
    cells = [label, f"{s.score:.3f}"]
    for c in CONTROLLERS:
        m = s.metrics[c]
        cells.append("/".join(_fmt(m["convergence_time_s"][k]) for k in ("x", "y", "z", "heading")))
    for c in CONTROLLERS:
        m = s.metrics[c]["peak_to_peak"]
        cells.append("/".join([_fmt(m["x_m"], 2), _fmt(m["y_m"], 2), _fmt(m["z_m"], 3),
                               _fmt(m["heading_deg"], 1)]))
    return "| " + " | ".join(cells) + " |"


HEADER = ("| change | score | T3 BSC x/y/z/ψ [s] | T3 RA-BSC | T3 RAS-BSC "
          "| T4 BSC x/y/z [m] / ψ [°] "
          "| T4 RA-BSC | T4 RAS-BSC |\n|---|---|---|---|---|---|---|---|")


def main(argv: Sequence[str] | None = None) -> int:
    """Redo the search: exhaustive over the model/law options, then one-at-a-time tables."""
    names = [n for n in OPTION_CHOICES if n not in _FIXED]
    fixed = ", ".join(f"{k} = {v}" for k, v in _FIXED.items())
    print(f"exhaustive search over {', '.join(names)} ({fixed})")
    ranked = search(names, preset("matched").replace(**_FIXED))
    admissible = [s for s in ranked if not s.violated and not drops_printed_term(s.options)]
    print(f"{len(admissible)} of {len(ranked)} combinations keep every printed term and the "
          "paper's qualitative claims")
    for title, rows in (("best overall", ranked[:8]), ("best admissible", admissible[:8])):
        print(f"\n{title} (changes relative to `matched`):")
        print(HEADER)
        for i, s in enumerate(rows):
            diff = s.options.differences(preset("matched"))
            label = f"#{i + 1} " + (", ".join(f"{k}={v[0]}" for k, v in diff.items())
                                    or "= matched")
            why = s.violated + [f"drops a printed term: {d}" for d in drops_printed_term(s.options)]
            if why:
                label += " (violates: " + "; ".join(why) + ")"
            print(markdown_row(label, s))
    for name in ("matched", "literal"):
        print(f"\none option changed from `{name}`:")
        print(HEADER)
        for opt, choice, s in one_at_a_time(preset(name)):
            print(markdown_row(f"{opt}={choice}" if choice else f"`{name}`", s))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
