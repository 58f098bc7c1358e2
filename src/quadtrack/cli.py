"""Command-line interface: ``quadtrack reproduce``, ``run``, ``campaign``, ``bench``, ``tune``,
``replay``, ``report``, ``stability``, ``margins``, ``scenario show``, ``controllers``.

Every user error is one line on stderr (``quadtrack: error: FIELD = VALUE: reason``) and exit
status 2; nothing is written.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

from quadtrack import __version__
from quadtrack.errors import InputError, MissingExtraError, require

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors."""

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"quadtrack: error: {message} (see '{self.prog} --help')\n")


def _overrides(items: Sequence[str] | None) -> dict:
    from quadtrack.scenario.paper import parse_override

    out = {}
    for item in items or ():
        key, value = parse_override(item)
        out[key] = value
    return out


#: Built-in gains sets ``--gains NAME`` names instead of a file.
NAMED_GAINS = ("procedure",)


def _named_gains(name: str) -> list[tuple[str, dict]]:
    """``(controller, scenario overrides)`` of a built-in gains set: ``procedure``, the
    equal-bandwidth procedure's gains of the baselines whose defaults are their sources'
    (docs/controllers.md)."""
    from quadtrack._config import to_dict
    from quadtrack.control.geometric import SE3Gains
    from quadtrack.control.pid import PIDGains

    return [(c, {f"controller_gains.{c}.{k}": v for k, v in to_dict(g).items()})
            for c, g in (("PID", PIDGains.procedure()), ("SE3", SE3Gains.procedure()))]


def _gains_sets(files: Sequence[str] | None) -> list[tuple[str, str, dict]]:
    """``(source, controller, overrides)`` of each ``--gains`` (a file, or a built-in set)."""
    from quadtrack.control.gainsfile import load_gains_file

    out = []
    for f in files or ():
        if f in NAMED_GAINS:
            out += [(f, c, ov) for c, ov in _named_gains(f)]
        else:
            tg = load_gains_file(f)
            out.append((f, tg.controller, tg.overrides()))
    return out


def _gains(files: Sequence[str] | None, say=None) -> dict:
    """The scenario overrides of ``--gains FILE`` (repeatable, one file per controller; or a
    built-in set, ``procedure``); ``say`` receives a line naming each and whose gains it
    sets."""
    out: dict = {}
    seen: dict[str, str] = {}
    for f, c, ov in _gains_sets(files):
        if say is not None:
            say(f"gains: {c}'s from {f}")
        if c in seen:
            raise InputError("--gains", f, f"sets {c}'s gains, as {seen[c]} does")
        seen[c] = f
        out |= ov
    return out


def _names(text: str) -> list[str]:
    """``"RAS-BSC, BSC"`` -> ``["RAS-BSC", "BSC"]``."""
    return [c.strip() for c in text.split(",") if c.strip()]


def _cmd_reproduce(args) -> int:
    from quadtrack.study.reproduce import reproduce

    t0 = time.perf_counter()
    study = reproduce(args.preset, args.out, fmt=args.format, figures=not args.no_figures,
                      overrides={**_gains(args.gains, say=print), **_overrides(args.set)},
                      overwrite=args.overwrite)
    _html(args, study.out)
    print(f"done in {time.perf_counter() - t0:.1f} s")
    return 0


def _cmd_run(args) -> int:
    from quadtrack.scenario.builtin import load_scenario
    from quadtrack.study.run import run_scenario

    t0 = time.perf_counter()
    scenario = load_scenario(args.scenario)
    if args.gains:
        scenario = scenario.with_overrides(_gains(args.gains, say=print), source="--gains")
    if args.set:
        scenario = scenario.with_overrides(_overrides(args.set))
    if args.controllers:
        scenario = scenario.with_overrides({"controllers": _names(args.controllers)},
                                           source="--controllers")
    for note in scenario.inert_fields():
        print(f"note: {note}", file=sys.stderr)
    study = run_scenario(scenario, args.out, fmt=args.format, figures=not args.no_figures,
                         overwrite=args.overwrite)
    _html(args, study.out)
    print(f"done in {time.perf_counter() - t0:.1f} s")
    return 0


def _engine_argument(p) -> None:
    p.add_argument("--engine", choices=("auto", "lanes", "scalar"), default=None,
                   help="batch engine: lane-batched (runs advance together in vector "
                        "blocks), scalar, or auto (lanes where a controller's runs hold 6 M "
                        "control periods or more; default, or $QUADTRACK_ENGINE); a campaign "
                        "or a tuning resumes on the engine it started on")


def _cmd_campaign(args) -> int:
    from pathlib import Path

    from quadtrack.campaign.runner import run_campaign
    from quadtrack.campaign.spec import campaign_path, load_campaign_spec

    t0 = time.perf_counter()
    spec = load_campaign_spec(campaign_path(args.spec))
    out = args.out
    if args.runs is not None:  # the first N runs: the same draws, a campaign of its own
        if args.runs < 1:
            raise InputError("--runs", args.runs, "must be an integer >= 1")
        spec = load_campaign_spec({**spec.to_dict(), "runs": args.runs},
                                  base_data=spec.base.to_dict())
    if out is None and (args.runs is not None or args.gains):
        from quadtrack.campaign.runner import DEFAULT_OUT, default_folder

        out = DEFAULT_OUT / default_folder(spec, args.engine, runs=args.runs,
                                           gains=[Path(f).stem for f in args.gains or ()])
    if args.gains:
        base = spec.base.with_overrides(_gains(args.gains, say=print), source="--gains")
        spec = load_campaign_spec(spec.to_dict(), base_data=base.to_dict())
    for note in spec.base.inert_fields():
        print(f"note: {note}", file=sys.stderr)
    res = run_campaign(spec, out, scheduler=args.scheduler, figures=not args.no_figures,
                       runs_per_chunk=args.chunk, engine=args.engine)
    _html(args, res.out)
    print(f"done in {time.perf_counter() - t0:.1f} s")
    return 0


def _cmd_bench(args) -> int:
    from quadtrack.bench.runner import run_bench
    from quadtrack.bench.suite import load_suite, suite_path

    t0 = time.perf_counter()
    if args.seeds is not None and args.seeds < 1:
        raise InputError("--seeds", args.seeds, "must be an integer >= 1")
    from pathlib import Path

    controllers = _names(args.controllers) if args.controllers else None
    source = suite_path(args.suite)
    suite = load_suite(source, controllers=controllers, seeds=args.seeds)
    # each gains file: one more entry, its controller with those gains, beside the hand gains
    variants, seen = [], {}
    for f, c, ov in _gains_sets(args.gains):
        label = f"{c} [{Path(f).stem}]"
        if label in seen:
            raise InputError("--gains", f, f"gives the entry '{label}' that {seen[label]} "
                             "gives (rename one file)")
        seen[label] = f
        variants.append((label, load_suite(source, controllers=[c], seeds=args.seeds,
                                           overrides=ov)))
    python: dict = {}
    for text in args.python_controller or []:
        name, fn = _python_factory(text)
        if name in python:
            raise InputError("--python-controller", text,
                             f"names a second controller '{name}' (each factory once)")
        python[name] = fn
    res = run_bench(suite, args.out, scheduler=args.scheduler, figures=not args.no_figures,
                    python_controllers=python, engine=args.engine, variants=variants)
    _html(args, res.out)
    print(f"done in {time.perf_counter() - t0:.1f} s")
    return 0


def _python_factory(text: str):
    """``MODULE:FACTORY`` -> (FACTORY, the callable); the module is imported (from the current
    folder too), nothing is evaluated."""
    import importlib
    import sys

    from quadtrack.errors import InputError

    mod, _, attr = text.partition(":")
    if not mod or not attr.isidentifier() or not all(p.isidentifier() for p in mod.split(".")):
        raise InputError("--python-controller", text, "must look like MODULE:FACTORY, e.g. "
                         "my_controllers:make_pd")
    if "" not in sys.path:
        sys.path.insert(0, "")
    try:
        fn = getattr(importlib.import_module(mod), attr)
    except Exception as err:  # the user's module: any failure to import it is one line
        raise InputError("--python-controller", text,
                         f"cannot be loaded ({type(err).__name__}: {err})") from None
    if not callable(fn):
        raise InputError("--python-controller", text, "is not callable")
    return attr, fn


def _cmd_tune(args) -> int:
    from quadtrack.bench.suite import suite_path
    from quadtrack.tune.tuner import DEFAULT_TRAINING, run_tune

    t0 = time.perf_counter()
    run_tune(args.controller, suite=suite_path(args.suite),
             train=_names(args.train) if args.train else DEFAULT_TRAINING,
             train_seeds=args.train_seeds, trials=args.trials, seed=args.seed,
             sampler=args.sampler, objective=args.objective, cvar_alpha=args.cvar_alpha,
             batch=args.batch, out=args.out, scheduler=args.scheduler,
             validate=not args.no_validate, figures=not args.no_figures, engine=args.engine)
    print(f"done in {time.perf_counter() - t0:.1f} s")
    return 0


def _cmd_margins(args) -> int:
    from quadtrack.analysis.margins import MARGIN_CONTROLLERS, hover_margins
    from quadtrack.scenario.builtin import load_scenario
    from quadtrack.tune.tuner import gains_of

    sc = load_scenario(args.scenario)
    if args.gains:
        sc = sc.with_overrides(_gains(args.gains, say=print), source="--gains")
    if args.set:
        sc = sc.with_overrides(_overrides(args.set))
    from quadtrack import _validate as v

    names = _names(args.controllers) if args.controllers else list(MARGIN_CONTROLLERS)
    for c in names:
        v.choice("--controllers", c, MARGIN_CONTROLLERS)
    held = True
    for c in names:
        m = hover_margins(c, gains_of(c, sc)[0], sc)
        print(m.text())
        held &= m.holds
    return 0 if held else 1


def _cmd_replay(args) -> int:
    from quadtrack.campaign.runner import replay

    controllers = _names(args.controllers) if args.controllers else None
    study = replay(args.dir, args.run_index, controllers=controllers,
                   figures=not args.no_figures)
    _html(args, study.out)
    return 0


def _html(args, folder) -> None:
    """``--html``: write the folder's report.html."""
    if getattr(args, "html", False):
        from quadtrack.report import write_report

        t0 = time.perf_counter()
        path = write_report(folder)
        print(f"report: {path} ({path.stat().st_size / 1e6:.1f} MB, "
              f"{time.perf_counter() - t0:.1f} s)")


def _cmd_report(args) -> int:
    from quadtrack.report import write_report

    path = write_report(args.dir, args.out)
    print(f"report: {path} ({path.stat().st_size / 1e6:.1f} MB)")
    return 0


def _cmd_controllers(args) -> int:
    from quadtrack.control.registry import CONTROLLERS

    for c in CONTROLLERS:
        print(f"{c.name:8s} {c.summary}")
        print(f"{'':8s} measures: {', '.join(c.measurements)}"
              + ("; flies on the ESO estimate" if c.uses_estimate else ""))
        print(f"{'':8s} source: {c.source}")
    return 0


def _cmd_scenario(args) -> int:
    from quadtrack.scenario import load_scenario
    from quadtrack.scenario.builtin import scenario_toml

    sc = load_scenario(args.scenario)
    if args.set:
        sc = sc.with_overrides(_overrides(args.set))
    print(scenario_toml(sc), end="")
    return 0


def _cmd_stability(args) -> int:
    from quadtrack.analysis.stability import check_stability
    from quadtrack.scenario.paper import Scenario

    sc = Scenario().with_overrides(_overrides(args.set)) if args.set else Scenario()
    c = tuple(args.c) if args.c else (1.0,) * 5
    report = check_stability(sc.gains, sc.eso, sc.model, c=c,
                             gamma=tuple(args.gamma) if args.gamma else None,
                             H1=args.H1, H2=args.H2)
    print(report.text())
    t2 = report.theorem2.holds or (report.certificate is not None and report.certificate.holds)
    ok = report.theorem1.holds and t2
    print("-> " + ("certified: Theorem 1 holds and Theorem 2 holds"
                   + ("" if report.theorem2.holds else " with the searched weights")
                   if ok else "NOT certified: " + ("Theorem 1 fails" if not report.theorem1.holds
                                                   else "Theorem 2 fails with every weight "
                                                        "searched") + " (exit status 1)"))
    return 0 if ok else 1


def _output_arguments(p: argparse.ArgumentParser, default_folder: str) -> None:
    """The options ``reproduce`` and ``run`` share."""
    p.add_argument("--out", default=None,
                   help=f"output folder (default: quadtrack-results/{default_folder})")
    p.add_argument("--format", default="parquet", choices=("parquet", "csv"),
                   help="time-series format (default: parquet)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--overwrite", action="store_true",
                   help="write into a non-empty folder that holds no earlier quadtrack result "
                        "(an earlier result in the folder is always replaced, never mixed)")
    _html_argument(p)
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scenario field, e.g. --set vehicle.mass=2.2 "
                        "--set gains.k1=[1,1,0.3] (TOML values; repeatable); every key is "
                        "listed, with its default, by 'quadtrack scenario show paper'")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="quadtrack", description="Robust quadrotor trajectory tracking (RAS-BSC).")
    p.add_argument("--version", action="version", version=f"quadtrack {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    r = sub.add_parser("reproduce", help="run the paper's Section 6 study (Tables 3-4, Figs 2-17)",
                       description="Fly RAS-BSC, RA-BSC and BSC through the paper's study, print "
                                   "Tables 3 and 4 beside the paper's values, write figures, "
                                   "time series and metrics.json.")
    r.add_argument("--preset", default="matched", choices=("matched", "flight", "literal"),
                   help="readings of the paper's ambiguities (default: matched; see "
                        "docs/options.md)")
    _output_arguments(r, "reproduce-PRESET")
    _gains_argument(r)
    r.set_defaults(func=_cmd_reproduce)

    u = sub.add_parser("run", help="fly any scenario (built-in name or TOML file)",
                       description="Fly a scenario with its controllers, print the metrics of "
                                   "every controller, write figures, time series and "
                                   "metrics.json. Built-in scenarios: paper, f450-realistic.")
    u.add_argument("scenario", help="built-in scenario name or path of a .toml file")
    u.add_argument("--controllers", default=None,
                   help="comma-separated subset, e.g. RAS-BSC,BSC (default: the scenario's)")
    _gains_argument(u)
    _output_arguments(u, "run-NAME")
    u.set_defaults(func=_cmd_run)

    cp = sub.add_parser("campaign", help="robustness campaign: many runs on all cores, resumable",
                       description="Fly a campaign spec (TOML, or the built-in 'robustness'); "
                                   "results go to an SQLite store that an interrupted run "
                                   "resumes, then to results.parquet / .csv, summary.json and "
                                   "figures.")
    cp.add_argument("spec", help="campaign spec file (TOML: name, scenario, controllers, runs, "
                                 "seed, traces, [overrides], [[parameters]]; see the README's "
                                 "'Robustness campaigns' and campaigns/robustness.toml), or a "
                                 "built-in name: robustness")
    cp.add_argument("--out", default=None,
                   help="output folder (default: quadtrack-results/campaign-NAME, with "
                        "-Nruns and the engine when --runs or --engine ask for them); resumed "
                        "if it holds the same campaign")
    cp.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler (tcp://host:port) to send chunks of runs to")
    cp.add_argument("--runs", type=int, default=None, metavar="N",
                   help="fly only the spec's first N runs (the same draws; a quick look, in "
                        "its own folder: quadtrack-results/campaign-NAME-Nruns)")
    cp.add_argument("--chunk", type=int, default=None, metavar="RUNS",
                   help="runs per chunk, >= 1 (default 8 locally, 16 on Dask, up to 64 in "
                        "lanes, fewer where a run's noise and wind streams are long)")
    _engine_argument(cp)
    cp.add_argument("--no-figures", action="store_true", help="skip the figures")
    _gains_argument(cp)
    _html_argument(cp)
    cp.set_defaults(func=_cmd_campaign)

    bp = sub.add_parser("bench", help="every controller over standard scenario ladders, with "
                                      "error bars and a leaderboard",
                        description="Fly a bench suite (built-in 'quick' or 'standard', or a "
                                    "suite file; docs/bench.md) through the campaign engine: "
                                    "resumable, bit-identical on a second call, on all cores or "
                                    "Dask. Writes leaderboard.md / .csv, summary.csv, "
                                    "results.parquet / .csv, bench.json and figures/.")
    bp.add_argument("--suite", default="quick", help="quick (default), standard, or a TOML file")
    bp.add_argument("--controllers", default=None,
                    help="comma-separated subset (default: every registered controller)")
    bp.add_argument("--seeds", type=int, default=None, metavar="N",
                    help="seeds per rung (default: the suite's)")
    bp.add_argument("--out", default=None,
                    help="output folder (default: quadtrack-results/bench-SUITE, with the "
                         "controllers, gains files, Python controllers and seeds when they are "
                         "not the suite's: folders of different benches never collide); "
                         "resumed if it holds the same bench")
    bp.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="Dask scheduler (tcp://host:port) to fly the runs on")
    bp.add_argument("--python-controller", action="append", metavar="MODULE:FACTORY",
                    help="also fly a controller written in Python: FACTORY(scenario), or "
                         "FACTORY() (a class), returns an object with step/apply (the "
                         "FlightController protocol; docs/python-controller.md); repeatable")
    bp.add_argument("--no-figures", action="store_true", help="skip the figures")
    _engine_argument(bp)
    bp.add_argument("--gains", action="append", metavar="FILE",
                    help="one more entry: the gains file's controller flown with its gains "
                         "('procedure': PID and SE3 at the equal-bandwidth procedure) "
                         "(as 'quadtrack tune' writes them), ranked as 'NAME [FILE-stem]' beside "
                         "the hand gains; repeatable (hand against tuned in one table)")
    _html_argument(bp)
    bp.set_defaults(func=_cmd_bench)

    tp = sub.add_parser("tune", help="tune a controller's gains against robustness, every trial "
                                     "certified",
                        description="Tune CONTROLLER on Optuna (SQLite storage: a killed tuning "
                                    "resumes): CVaR of the normalised position RMSE over "
                                    "training rungs of a bench suite; every trial must pass "
                                    "its stability certificate (Theorems 1-2 for RAS-BSC / "
                                    "RA-BSC, hover gain and phase margins for SE3, PID, ADRC, "
                                    "INDI) and fail no training run. Writes "
                                    "tuned-CONTROLLER.toml (for --gains), trials.csv, "
                                    "summary.md, validation.csv and figures/ (docs/tune.md).")
    tp.add_argument("controller", help="RAS-BSC, RA-BSC, SE3, PID, ADRC or INDI")
    tp.add_argument("--suite", default="quick",
                    help="bench suite the training and validation rungs come from (default "
                         "quick)")
    tp.add_argument("--train", default=None, metavar="KEYS",
                    help="comma-separated training rungs FAMILY-INDEX (default: paper-0,"
                         "steps-1,gates-0,wind-1,gust-0,mismatch-0,motor-1,sensors-1)")
    tp.add_argument("--train-seeds", type=int, default=3, metavar="N",
                    help="draws per training rung (default 3)")
    tp.add_argument("--trials", type=int, default=200, help="trials in all (default 200)")
    tp.add_argument("--seed", type=int, default=0, help="sampler and training seed (default 0)")
    tp.add_argument("--sampler", default="tpe", choices=("tpe", "cmaes"),
                    help="Optuna sampler (default tpe)")
    tp.add_argument("--objective", default="robust", choices=("robust", "pareto"),
                    help="robust: CVaR of the RMSE; pareto: that and the control effort")
    tp.add_argument("--cvar-alpha", type=float, default=0.2, metavar="A",
                    help="worst fraction of training runs the CVaR averages (default 0.2)")
    tp.add_argument("--batch", type=int, default=4, help="trials flown together (default 4)")
    tp.add_argument("--out", default=None,
                    help="output folder (default quadtrack-results/tune-CONTROLLER, followed "
                         "by the settings that differ from the defaults: tune-PID-seed1); "
                         "resumed if it holds the same tuning")
    tp.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="Dask scheduler (tcp://host:port) to fly the trials on")
    tp.add_argument("--no-validate", action="store_true",
                    help="skip the held-out validation (hand against tuned on the suite)")
    tp.add_argument("--no-figures", action="store_true", help="skip the figures")
    _engine_argument(tp)
    tp.set_defaults(func=_cmd_tune)

    rp = sub.add_parser("replay", help="re-fly one run of a campaign with full traces",
                       description="Re-fly run RUN_INDEX of the campaign in DIR, write its "
                                   "traces and figures to DIR/replay-NNNNN/ (the index with five "
                                   "digits, e.g. DIR/replay-00017/), and check them against the "
                                   "stored metrics.")
    rp.add_argument("dir", help="the campaign's output folder")
    rp.add_argument("run_index", type=int, help="run index (0-based)")
    rp.add_argument("--controllers", default=None, help="comma-separated subset")
    rp.add_argument("--no-figures", action="store_true", help="skip the figures")
    _html_argument(rp)
    rp.set_defaults(func=_cmd_replay)

    hp = sub.add_parser("report", help="one self-contained HTML page for an output folder",
                        description="Write DIR/report.html for a reproduce, run, replay, "
                                    "campaign or bench folder: tables, interactive plots "
                                    "(zoom, pan, controllers toggled) and, for flights, a 3-D "
                                    "replay; no network needed to view it.")
    hp.add_argument("dir", help="the output folder")
    hp.add_argument("--out", default=None, help="where to write the page (default "
                                                "DIR/report.html)")
    hp.set_defaults(func=_cmd_report)

    ct = sub.add_parser("controllers", help="list the controllers: source, measurements",
                        description="Every registered controller with what it is, what it "
                                    "measures and its primary source; any of them can be given "
                                    "to --controllers.")
    ct.set_defaults(func=_cmd_controllers)

    sc = sub.add_parser("scenario", help="print a scenario's every field (TOML)",
                        description="'quadtrack scenario show NAME' prints the full TOML of a "
                                    "built-in scenario (paper, f450-realistic) or of a scenario "
                                    "file, every key with its value: the keys --set accepts.")
    sc.add_argument("action", choices=("show",))
    sc.add_argument("scenario", help="built-in scenario name or path of a .toml file")
    sc.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="apply overrides before printing")
    sc.set_defaults(func=_cmd_scenario)

    s = sub.add_parser("stability", help="check the conditions of Theorems 1 and 2",
                       description="Solve A'P + PA = -I, compute alpha (Theorem 1) and "
                                   "lambda_min(Pi) (Theorem 2) for the paper's gains, or for "
                                   "gains given with --set, and say which condition fails. "
                                   "Exit status: 0 when the gains are certified (Theorem 1 "
                                   "holds, and Theorem 2 holds with unit or searched weights), "
                                   "1 when they are not, 2 on bad input.")
    s.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override gains/eso/vehicle, e.g. --set eso.omega1=8")
    s.add_argument("--c", type=float, nargs=5, metavar="C", help="c1..c5 of (55) (default 1)")
    s.add_argument("--gamma", type=float, nargs=3, metavar="G",
                   help="gamma1 gamma2 gamma5 (default: derived from the vehicle)")
    s.add_argument("--H1", type=float, default=None, help="bound on ||h_p|| for (20)-(21)")
    s.add_argument("--H2", type=float, default=None, help="bound on ||h_theta|| for (20)-(21)")
    s.set_defaults(func=_cmd_stability)

    mg = sub.add_parser("margins", help="gain and phase margins of the baselines at hover",
                        description="Linearise SE3, PID, ADRC and INDI at hover in a scenario "
                                    "(motor lag, control period, sensor delays) and print every "
                                    "loop's gain and phase margin against 6 dB / 45 deg. Exit "
                                    "status: 0 when every controller meets them, 1 when one "
                                    "does not, 2 on bad input.")
    mg.add_argument("scenario", nargs="?", default="f450-bench",
                    help="built-in scenario name or .toml file (default f450-bench)")
    mg.add_argument("--controllers", default=None, help="comma-separated subset")
    mg.add_argument("--set", action="append", metavar="KEY=VALUE", help="scenario override")
    _gains_argument(mg)
    mg.set_defaults(func=_cmd_margins)
    return p


def _html_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--html", action="store_true",
                   help="also write report.html: one self-contained page with interactive "
                        "plots (and a 3-D replay of flights)")


def _gains_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--gains", action="append", metavar="FILE",
                   help="fly the gains of a gains file (as 'quadtrack tune' writes them; one "
                        "per controller, repeatable), or 'procedure': the equal-bandwidth "
                        "procedure's gains of PID and SE3 (their defaults are their sources')")


class _QuietOnBrokenPipe:
    """stdout that, once its reader is gone (``quadtrack ... | head``), swallows further output
    so the run goes on and writes its files."""

    def __init__(self, stream) -> None:
        self._s = stream
        self.broken = False

    def write(self, text: str) -> int:
        if not self.broken:
            try:
                return self._s.write(text)
            except BrokenPipeError:
                self.broken = True
        return len(text)

    def flush(self) -> None:
        if not self.broken:
            try:
                self._s.flush()
            except BrokenPipeError:
                self.broken = True

    def __getattr__(self, name):
        return getattr(self._s, name)


_TERMINATED = False


#: Seconds a terminated process has to unwind (remove its stage, close its stores) before it
#: exits anyway: a signal that lands in a compile, or in code that swallows the exception,
#: still ends the process
TERM_GRACE_S = 10.0


def _terminate(signum, frame):  # SIGTERM: unwind like Ctrl-C, so staging folders are removed
    global _TERMINATED
    if not _TERMINATED:
        import os
        import threading

        def deadline() -> None:
            import time

            time.sleep(TERM_GRACE_S)
            sys.stderr.write("quadtrack: terminated\n")
            sys.stderr.flush()
            os._exit(143)  # what is left (a stage) is removed by the next start

        threading.Thread(target=deadline, daemon=True, name="quadtrack-term").start()
    _TERMINATED = True  # a KeyboardInterrupt raised in a finaliser is printed and dropped
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``quadtrack`` command."""
    import signal

    global _TERMINATED
    _TERMINATED = False

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as done:  # --help, --version, or a usage error already printed
        return done.code if isinstance(done.code, int) else EXIT_USAGE
    out = sys.stdout
    quiet = _QuietOnBrokenPipe(out)
    sys.stdout = quiet
    import logging

    notes = logging.StreamHandler(sys.stderr)  # the library's notes (e.g. compiling lanes)
    notes.setFormatter(logging.Formatter("  %(message)s"))
    log = logging.getLogger("quadtrack")
    log_level = log.level
    log.addHandler(notes)
    log.setLevel(logging.INFO)
    old = signal.getsignal(signal.SIGTERM)
    try:
        signal.signal(signal.SIGTERM, _terminate)
    except ValueError:  # not the main thread
        old = None
    try:
        # an optional part a command needs is asked for before anything flies or is written
        if getattr(args, "html", False) or args.func is _cmd_report:
            require("plotly", "--html" if getattr(args, "html", False) else "quadtrack report")
        if args.func is _cmd_tune:
            require("optuna", "quadtrack tune")
            if getattr(args, "sampler", None) == "cmaes":
                require("cmaes", "--sampler cmaes")
        if getattr(args, "scheduler", None):
            require("distributed", "--scheduler")
        code = args.func(args)
        if _TERMINATED:  # the signal's exception was swallowed (a finaliser): still say so
            raise KeyboardInterrupt
        return code
    except (InputError, MissingExtraError) as err:
        print(f"quadtrack: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("quadtrack: interrupted", file=sys.stderr)
        return 130
    finally:
        sys.stdout = out
        log.removeHandler(notes)
        log.setLevel(log_level)
        if old is not None:
            signal.signal(signal.SIGTERM, old)
        if quiet.broken:  # keep Python from complaining about the closed pipe at exit
            import os

            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, out.fileno())


if __name__ == "__main__":
    raise SystemExit(main())
