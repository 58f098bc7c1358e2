"""``quadtrack tune``: robust gain tuning on Optuna, every trial certified before it flies.

**Training set.** Rungs of a bench suite (by default eight of ``quick``: the paper study, the
10 m set-point step, the 1.5 m/s minimum-snap gates, 8.5 m/s wind with turbulence, the 4 m/s
crosswind gust, mass +30 %, a 0.15 s motor, the 5 s GPS dropout) flown over
``train_seeds`` draws of their random parameters from a master seed of the tuning's own, so the
bench's seeds stay unseen (held-out validation flies them).

**Objective.** Each training run's stage-2 3-D position RMSE and heading RMSE are divided by
the hand gains' means on that rung (so every rung counts alike; the heading's below 0.5 deg
are not told apart), each capped at 10, and combined as the root mean square of the two
ratios (so neither is traded for the other unseen); a failed run (crashed,
diverged, or lost track: a stage-2 axis error above the suite's ``lost_track_m``) counts 10 plus
its capped ratio (20 without a finite RMSE), so trials that fail still rank. The objective is
the CVaR of these ratios at ``cvar_alpha`` (the mean of the worst ``alpha``
fraction of runs): robust, not nominal; the hand gains score about 1. With ``objective =
"pareto"`` a second objective is the control effort: the mean smoothness ``sum_i mean |u_i(k) -
u_i(k-1)|`` over the runs, divided by the hand gains' (a failed run counts 20).

**Constraints.** Before a trial flies, its gains must pass their certificate
(:mod:`quadtrack.tune.constraints`) on each design the training rungs perturb (their families'
base scenarios: the paper's plant, the F450 with its motors and sensors), the plants the gains
are designed for; the perturbations themselves (mass, motor lag, wind) are what the margins
are for and what the flights test. A trial that does not is not flown and is recorded with the
violated conditions (its objective is 20, the worst value). A trial that flies must fail no
training run. The returned trial is the feasible one with the lowest objective; when no trial
is feasible, the certified trial with the fewest failed training runs (then the lowest
objective, then the lowest mean ratio), marked ``feasible = false`` with its failures
named. ``quadtrack tune`` never returns gains that fail their certificate. The hand gains are
trial 0 (enqueued), so a tuned result is never worse on the training set than the hand gains
when those are feasible.

**Search.** Each controller's declared space (:mod:`quadtrack.control.space`; RAS-BSC and
RA-BSC also search the ESO's bandwidths), seeded TPE (multivariate, constant liar for batches,
constraint-aware) or CMA-ES (from the centre of the space, which is the hand gains where the
space is symmetric around them; it ignores the constraints and sees the penalised values).
Trials are asked ``batch`` at a time and their runs flown together on the batch engine (all
cores; under ``auto`` in lane blocks when the tuning's trials hold 6 M control periods
together, as the default 200 trials do) or a Dask scheduler. The sampler is re-seeded from
the seed and the trial's number before each ask, so a study is the same whether it ran at
once or was killed and resumed.

**Storage.** ``<out>/study.db`` (Optuna's SQLite storage): a killed tuning resumes where it
stopped. Trials a kill left running are flown again with the parameters they were given, so
no trial is lost or repeated.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from quadtrack._progress import Counter
from quadtrack.bench.stats import cvar
from quadtrack.campaign.store import code_digest
from quadtrack.errors import InputError
from quadtrack.tune.constraints import TUNABLE, certify_all, configurations

__all__ = ["DEFAULT_TRAINING", "TrainingSet", "TuneResult", "run_tune"]

#: Rungs of the ``quick`` suite tuned on by default.
DEFAULT_TRAINING = ("paper-0", "steps-1", "gates-0", "wind-1", "gust-0", "mismatch-0",
                    "motor-1", "sensors-1")
#: What a failed run (or an unflown, infeasible trial) counts, in hand-gain RMSEs.
FAIL = 10.0
SAMPLERS = ("tpe", "cmaes")
#: Bumped when the objective's definition changes: a study stored under another one is refused.
OBJECTIVE_VERSION = 2
OBJECTIVES = ("robust", "pareto")


def _seed_for(*parts: Any) -> int:
    h = hashlib.sha256("/".join(map(str, parts)).encode()).digest()
    return int.from_bytes(h[:4], "little")


# ---------------------------------------------------------------------------------------------
# search space and gains


def space_of(controller: str) -> tuple:
    """The dims ``quadtrack tune`` searches for ``controller``."""
    from quadtrack.control.gains import ESO_SPACE
    from quadtrack.control.registry import controller_spec

    spec = controller_spec(controller)
    return tuple(spec.search_space) + (ESO_SPACE if spec.uses_estimate else ())


def gains_of(controller: str, scenario) -> tuple[Any, Any]:
    """The (gains, eso) ``controller`` flies in ``scenario``."""
    from quadtrack.control.registry import scenario_eso, scenario_gains

    gains = scenario_gains(controller, scenario)
    if getattr(gains, "eso", None) is not None:
        gains = gains.replace(eso=None)
    return gains, scenario_eso(controller, scenario)


def apply_point(controller: str, scenario, point: dict[str, float]) -> tuple[Any, Any]:
    """``controller``'s (gains, eso) in ``scenario`` with ``point`` set."""
    from quadtrack.control.gains import ESO_SPACE
    from quadtrack.control.registry import controller_spec
    from quadtrack.control.space import apply

    gains, eso = gains_of(controller, scenario)
    spec = controller_spec(controller)
    eso_names = {d.name for d in ESO_SPACE}
    gains = apply(gains, spec.search_space, {k: v for k, v in point.items()
                                             if k not in eso_names})
    if spec.uses_estimate:
        eso = apply(eso, ESO_SPACE, {k: v for k, v in point.items() if k in eso_names})
    return gains, eso


def point_of_scenario(controller: str, scenario) -> dict[str, float]:
    """The point of the space (:func:`space_of`) that ``controller`` flies in ``scenario``:
    the inverse of :func:`apply_point`."""
    from quadtrack.control.gains import ESO_SPACE
    from quadtrack.control.registry import controller_spec
    from quadtrack.control.space import point_of

    gains, eso = gains_of(controller, scenario)
    spec = controller_spec(controller)
    point = point_of(gains, spec.search_space)
    if spec.uses_estimate:
        point |= point_of(eso, ESO_SPACE)
    return point


def with_gains(controller: str, scenario, gains, eso):
    """``scenario`` flying ``gains`` (and, for a controller on the ESO, ``eso``) for
    ``controller``: its own ``[controller_gains.NAME]`` table."""
    from quadtrack.control.registry import attribute, controller_spec

    if controller_spec(controller).uses_estimate:
        gains = gains.replace(eso=eso)
    return scenario.replace(controller_gains=replace(scenario.controller_gains,
                                                     **{attribute(controller): gains}))


# ---------------------------------------------------------------------------------------------
# training set and flights


@dataclass(frozen=True)
class TrainingSet:
    """The training runs: ``(rung key, seed index, scenario)`` triples of a suite."""

    suite: str
    keys: tuple[str, ...]
    seeds: int
    seed: int
    lost_track_m: float
    runs: tuple[tuple[str, int, Any], ...]
    #: ``(name, scenario)``: the scenarios the training rungs perturb (their families' bases),
    #: the designs a certificate is evaluated on
    designs: tuple[tuple[str, Any], ...] = ()

    def digest(self) -> str:
        return hashlib.sha256(repr((self.suite, self.keys, self.seeds, self.seed,
                                    [sc.to_dict() for _, _, sc in self.runs])).encode()
                              ).hexdigest()[:16]


def training_set(suite="quick", keys: Sequence[str] = DEFAULT_TRAINING, seeds: int = 3,
                 seed: int = 0) -> TrainingSet:
    """Rungs ``keys`` of ``suite`` with ``seeds`` draws each from the tuning's ``seed``."""
    from quadtrack.bench.suite import BenchSuite, load_suite

    s = suite if isinstance(suite, BenchSuite) else load_suite(suite)
    from quadtrack.scenario.builtin import BUILTIN_SCENARIOS, load_scenario

    by_key = {r.key: r for r in s.rungs}
    runs, designs = [], {}
    for k in keys:
        if k not in by_key:
            raise InputError("--train", k, "is not a rung of suite " + repr(s.name) + ": "
                             + ", ".join(by_key))
        spec = replace(by_key[k].spec, runs=seeds, seed=_seed_for(seed, s.name, k, "train"))
        runs += [(k, i, spec.scenario_for(i)) for i in range(seeds)]
        name = spec.scenario
        if name not in designs:
            path = name if name in BUILTIN_SCENARIOS or Path(name).is_absolute() \
                else str(Path(spec.base_dir) / name)
            designs[name] = load_scenario(path)
    return TrainingSet(s.name, tuple(keys), seeds, seed, s.lost_track_m, tuple(runs),
                       tuple(designs.items()))


#: Why runs this process flew for a tuning went to the scalar engine (reason -> runs), said
#: once per reason on the command line.
FALLBACKS: dict[str, int] = {}


def _fly_packed(packed: Sequence[Any], engine: str | None = None
                ) -> list[dict[str, float | str]]:
    """Fly packed runs on the batch engine; per run its status and the metrics tuning uses."""
    from quadtrack.analysis.streaming import metrics_from_accumulator
    from quadtrack.campaign.batch import fly_batch
    from quadtrack.campaign.store import flatten_metrics
    from quadtrack.sim.status import STATUS_NAMES

    rep: dict = {}
    status, _, accs, _ = fly_batch(packed, engine=engine, report=rep)
    for why, n in rep.get("fallback", {}).items():
        FALLBACKS[why] = FALLBACKS.get(why, 0) + n
    out = []
    for k, p in enumerate(packed):
        st = STATUS_NAMES[int(status[k])]
        m = flatten_metrics(metrics_from_accumulator(accs[k], p.metrics, st))
        f = {key: (math.nan if val is None else val) for key, val in m.items()}
        rmse = math.sqrt(f["rmse2_x_m"] ** 2 + f["rmse2_y_m"] ** 2 + f["rmse2_z_m"] ** 2)
        out.append({"status": st, "rmse": rmse,
                    "max_err": max(f["max2_x_m"], f["max2_y_m"], f["max2_z_m"]),
                    "head": f["rmse2_heading_deg"],
                    "smooth": sum(f[f"smooth_u{i}_N"] for i in range(1, 5))})
    return out


#: Per process (the tuning's, or a Dask worker's): the training runs packed once, by training
#: set and controller; the two most recent are kept.
_PACKED: dict[tuple[str, str], list] = {}


def _packed_training(key: tuple[str, str], scenarios: Sequence[Any], controller: str) -> list:
    from quadtrack.sim.engine import pack

    runs = _PACKED.pop(key, None)
    if runs is None:
        runs = [pack(sc, controller) for sc in scenarios]
    _PACKED[key] = runs
    while len(_PACKED) > 2:
        del _PACKED[next(iter(_PACKED))]
    return runs


def _fly_trials(key: tuple[str, str], scenarios: Sequence[Any], controller: str,
                trials: Sequence[tuple[Any, Any]], engine: str | None = None
                ) -> list[dict[str, float | str]]:
    """Fly the training runs ``scenarios`` with each trial's ``(gains, eso)``: each run packed
    once per process (the noise and the wind are every trial's) and every trial's gains and
    ESO swapped in (:func:`~quadtrack.sim.engine.with_controller`)."""
    from quadtrack.sim.engine import with_controller

    base = _packed_training(key, scenarios, controller)
    return _fly_packed([with_controller(b, with_gains(controller, sc, g, e), controller)
                        for g, e in trials for b, sc in zip(base, scenarios, strict=True)],
                       engine)


class _Flyer:
    """Flies the training runs of several trials, locally or on a Dask client (which gets the
    training scenarios once, and per trial only its gains)."""

    def __init__(self, training: TrainingSet, controller: str, client=None,
                 engine: str | None = None) -> None:
        self.controller, self.client, self.engine = controller, client, engine
        self._key = (training.digest(), controller)
        self._scenarios = [sc for _, _, sc in training.runs]
        self._remote = None  # the scenarios scattered to the workers

    def __call__(self, trials: Sequence[tuple[Any, Any]]) -> list[list[dict]]:
        trials = list(trials)
        if not trials:
            return []
        if self.client is None:
            flat = _fly_trials(self._key, self._scenarios, self.controller, trials,
                               self.engine)
            n = len(self._scenarios)
            return [flat[i * n:(i + 1) * n] for i in range(len(trials))]
        if self._remote is None:
            self._remote = self.client.scatter(self._scenarios, broadcast=True, hash=False)
        futures = [self.client.submit(_fly_trials, self._key, self._remote, self.controller,
                                      [t], self.engine, pure=False) for t in trials]
        return self.client.gather(futures)


# ---------------------------------------------------------------------------------------------
# objective


def _failed(r: dict, lost: float) -> bool:
    return (r["status"] != "ok" or not math.isfinite(r["rmse"])
            or not r["max_err"] <= lost)


def objectives(results: Sequence[dict], training: TrainingSet, ref: dict[str, dict[str, float]],
               alpha: float, pareto: bool
               ) -> tuple[list[float], int, float, dict[str, float], dict[str, int]]:
    """The trial's objective values, its number of failed runs, their severity (per failed run
    its largest stage-2 error over ``lost_track_m``, at most 10; 10 for a run that stopped),
    its per-rung mean ratio and its failed runs per rung (the rungs with any)."""
    ratios, effort, per, failed = [], [], {}, {}
    fails = 0
    severity = 0.0
    for (key, _, _), r in zip(training.runs, results, strict=True):
        if _failed(r, training.lost_track_m):
            # FAIL plus how far off it was, so that failing trials still rank
            fails += 1
            failed[key] = failed.get(key, 0) + 1
            lost = r["max_err"] / training.lost_track_m
            severity += (min(FAIL, lost) if r["status"] == "ok" and math.isfinite(lost)
                         else FAIL)
            x = r["rmse"] / ref[key]["rmse"]
            ratios.append(FAIL + (min(FAIL, x) if math.isfinite(x) else FAIL))
            effort.append(2 * FAIL)
        else:
            ratios.append(_ratio(r, ref[key]))
            effort.append(min(FAIL, r["smooth"] / ref[key]["smooth"]))
        per.setdefault(key, []).append(ratios[-1])
    vals = [cvar(ratios, alpha)]
    if pareto:
        vals.append(float(np.mean(effort)))
    return vals, fails, severity, {k: float(np.mean(v)) for k, v in per.items()}, failed


#: Heading RMSE below which heading errors are not told apart [deg] (the floor of its
#: normalisation: a hand heading error of 0.05 deg must not make 0.2 deg count four times).
HEADING_FLOOR_DEG = 0.5


def _ratio(r: dict, ref: dict[str, float]) -> float:
    """A run's error relative to the hand gains' on its rung: the root mean square of the
    position and the heading ratios (each capped at 10), so that neither can be traded for the
    other unseen."""
    rp = min(FAIL, r["rmse"] / ref["rmse"])
    h = r["head"] if math.isfinite(r["head"]) else FAIL * ref["head"]
    rh = min(FAIL, max(h, HEADING_FLOOR_DEG) / max(ref["head"], HEADING_FLOOR_DEG))
    return math.sqrt(0.5 * (rp * rp + rh * rh))


def reference(results: Sequence[dict], training: TrainingSet) -> dict[str, dict[str, float]]:
    """Per rung, the hand gains' mean RMSE, heading RMSE and smoothness over the runs they did
    not fail (the suite's ``lost_track_m`` and 10 deg where they failed them all)."""
    acc: dict[str, dict[str, list]] = {}
    for (key, _, _), r in zip(training.runs, results, strict=True):
        a = acc.setdefault(key, {"rmse": [], "head": [], "smooth": []})
        if not _failed(r, training.lost_track_m):
            a["rmse"].append(r["rmse"])
            a["head"].append(r["head"])
            a["smooth"].append(r["smooth"])
    return {k: {"rmse": float(np.mean(a["rmse"])) if a["rmse"] else training.lost_track_m,
                "head": float(np.nanmean(a["head"])) if a["head"] else 10.0,
                "smooth": float(np.mean(a["smooth"])) if a["smooth"] else math.inf}
            for k, a in acc.items()}


# ---------------------------------------------------------------------------------------------
# the study


@dataclass
class TuneResult:
    """What a tuning produced.

    Attributes
    ----------
    controller : str
    out : Path
    best : dict or None
        The returned trial (``number``, ``values``, ``params``, ``certificate``), or ``None``
        when no trial was feasible.
    hand : dict
        Trial 0, the hand gains.
    trials : pandas.DataFrame
        Every trial: values, parameters, feasibility, violated conditions.
    gains_file : Path or None
    validation : pandas.DataFrame or None
    seconds : float
    flown : int
        Trials flown by this call.
    """

    controller: str
    out: Path
    best: dict | None
    hand: dict
    trials: Any
    gains_file: Path | None
    validation: Any
    seconds: float
    flown: int


def _sampler(kind: str, seed: int, number: int):
    """The sampler that asks trial ``number`` (seeded by the seed and the number)."""
    import optuna

    s = _seed_for(seed, number)
    if kind == "cmaes":
        # it starts at the centre of the (log) space: the hand gains where the space is
        # symmetric around them (x0 is deprecated in Optuna 4.9)
        return optuna.samplers.CmaEsSampler(seed=s, warn_independent_sampling=False)
    return optuna.samplers.TPESampler(seed=s, multivariate=True, constant_liar=True,
                                      n_startup_trials=10)


def _distributions(space) -> dict[str, Any]:
    import optuna

    return {d.name: optuna.distributions.FloatDistribution(d.low, d.high, log=d.log)
            for d in space}


def run_tune(controller: str, *, suite="quick", train: Sequence[str] = DEFAULT_TRAINING,
             train_seeds: int = 3, trials: int = 200, seed: int = 0, sampler: str = "tpe",
             objective: str = "robust", cvar_alpha: float = 0.2, batch: int = 4,
             out: str | Path | None = None, scheduler=None, validate: bool = True,
             figures: bool = True, engine: str | None = None,
             echo: Callable[[str], None] | None = print) -> TuneResult:
    """Tune ``controller`` (or resume its tuning) and write the tuned gains.

    Parameters
    ----------
    controller : str
        One of :data:`~quadtrack.tune.constraints.TUNABLE`.
    suite : str or path
        The bench suite the training rungs come from (and the validation flies).
    train : sequence of str
        Training rung keys (``<family>-<index>``).
    train_seeds : int
        Draws per training rung.
    trials : int
        Total trials of the study (a resumed study goes on to this number).
    seed : int
        Seeds the samplers and the training draws.
    sampler : {"tpe", "cmaes"}
    objective : {"robust", "pareto"}
        CVaR of the normalised RMSE, or that and the normalised control effort.
    cvar_alpha : float
        The worst fraction of training runs the CVaR averages.
    batch : int
        Trials flown together.
    out : path, optional
        Default ``quadtrack-results/tune-<controller>``, followed by the settings that differ
        from the defaults (``tune-PID-seed1-cmaes``).
    scheduler : str or dask client, optional
    validate : bool
        Fly the suite's held-out rungs and seeds with the hand and the tuned gains.
    figures : bool
    engine : {"auto", "lanes", "scalar"}, optional
        The batch engine of the trial batches and of the validation (default
        ``$QUADTRACK_ENGINE`` or ``auto``: the trials fly in lane blocks when together they
        hold :data:`~quadtrack.campaign.batch.AUTO_LANES_PERIODS` control periods, ``trials``
        times the training runs' (the training rungs' lane programs, a few seconds each to
        compile the first time, serve every batch), else on the scalar engine; a resumed
        tuning keeps the engine it started on; the validation's bench rungs choose their own).
    echo : callable or None
    """
    from quadtrack.errors import require

    require("optuna", "run_tune")
    if sampler == "cmaes":
        require("cmaes", "sampler='cmaes'")
    import optuna

    from quadtrack import _validate as v
    from quadtrack.campaign.runner import DEFAULT_OUT, connect_scheduler
    from quadtrack.study.outputs import check_writable, folder_lock, safe_name

    say = echo or (lambda s: None)
    v.choice("controller", controller, TUNABLE)
    v.choice("--sampler", sampler, SAMPLERS)
    v.choice("--objective", objective, OBJECTIVES)
    trials = v.positive_int("--trials", trials)
    from quadtrack.campaign.batch import auto_note, engine_choice, engine_for

    engine_choice(engine)  # a bad name is refused before anything is written
    batch = v.positive_int("--batch", batch, 4096)
    train_seeds = v.positive_int("--train-seeds", train_seeds, 100)  # before any scenario
    cvar_alpha = v.positive("--cvar-alpha", cvar_alpha)
    if cvar_alpha > 1:
        raise InputError("--cvar-alpha", cvar_alpha, "must be in (0, 1]")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError("--seed", seed, "must be an integer >= 0")
    pareto = objective == "pareto"
    if sampler == "cmaes" and pareto:
        raise InputError("--sampler", sampler, "is single-objective; use tpe with "
                         "--objective pareto")
    if not list(train):
        raise InputError("--train", ",".join(train), "names no training rung (give rung keys "
                         "such as paper-0,steps-1)")
    training = training_set(suite, train, train_seeds, seed)
    # the default folder is named by the settings that make a study differ from the default
    # one (a tuning of other settings never meets this one's study)
    parts = [controller]
    if str(suite) != "quick":
        parts.append(Path(str(suite)).stem)
    if tuple(train) != DEFAULT_TRAINING:
        parts.append("train-" + hashlib.sha256("/".join(train).encode()).hexdigest()[:8])
    for name, value, default in (("seeds", train_seeds, 3), ("seed", seed, 0),
                                 ("", sampler, "tpe"), ("", objective, "robust"),
                                 ("cvar", cvar_alpha, 0.2)):
        if value != default:
            parts.append(f"{name}{value:g}" if name and not isinstance(value, str)
                         else str(value))
    out_dir = check_writable(out if out is not None
                             else DEFAULT_OUT / safe_name("tune-" + "-".join(parts)))
    client = connect_scheduler(scheduler) if scheduler is not None else None
    out_dir.mkdir(parents=True, exist_ok=True)
    space = space_of(controller)
    dists = _distributions(space)
    base = training.runs[0][2]
    hand = point_of_scenario(controller, base)
    study_attrs = {"controller": controller, "training": training.digest(),
                   "objective": objective, "objective_version": OBJECTIVE_VERSION,
                   "cvar_alpha": cvar_alpha, "sampler": sampler, "seed": seed,
                   "space": [(d.name, d.low, d.high, d.log) for d in space],
                   "code": code_digest()}
    periods = trials * sum(sc.simulation.n_steps for _, _, sc in training.runs)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    t0 = time.perf_counter()
    flown = 0
    said: set[str] = set()  # fallback reasons already said
    with folder_lock(out_dir, "tune"):
        from quadtrack.campaign.store import check_database

        check_database(out_dir / "study.db")
        for other, what in (("bench.json", "a bench"), ("campaign.sqlite", "a campaign"),
                            ("metrics.json", "a study")):
            if (out_dir / other).exists():
                raise InputError("--out", str(out_dir), f"holds {what} ({other}), not a "
                                 "tuning; choose another folder")
        name = f"tune-{controller}"
        try:
            storage = optuna.storages.RDBStorage(f"sqlite:///{out_dir / 'study.db'}")
            others = [s.study_name for s in storage.get_all_studies() if s.study_name != name]
            if others:
                raise InputError("--out", str(out_dir), f"holds the tuning {others[0]!r}; a "
                                 "folder holds one controller's tuning: choose another")
            study = optuna.create_study(storage=storage, study_name=name, load_if_exists=True,
                                        directions=["minimize"] * (2 if pareto else 1))
        except InputError:
            raise
        except Exception as err:  # a corrupt or truncated study.db (sqlalchemy's errors)
            raise InputError("--out", str(out_dir), f"holds a study.db that cannot be used "
                             f"({type(err).__name__}: {(str(err).splitlines() or [''])[0][:160]})"
                             "; move it away or choose another folder") from None
        stored = study.user_attrs.get("setup")
        if stored is not None and engine_choice(engine) == "auto":
            # the lane engine's results differ from the scalar engine's by rounding: a study
            # resumes on the engine it started on (bit-identical to an uninterrupted one),
            # whatever --trials asks now; one without a recorded engine flew scalar
            eng, why = ("lanes" if stored.get("engine") == "lanes" else "scalar",
                        " (the engine it started on)")
        else:
            eng, why = engine_for(engine, periods), auto_note(engine, periods)
        if eng == "lanes":
            study_attrs["engine"] = "lanes"
        flyer = _Flyer(training, controller, client, eng)
        if stored is None:
            study.set_user_attr("setup", json.loads(json.dumps(study_attrs)))
        elif stored != json.loads(json.dumps(study_attrs)):
            diff = sorted(k for k in set(study_attrs) | set(stored)
                          if json.loads(json.dumps(study_attrs.get(k))) != stored.get(k))
            named = ["code (trials flown by other quadtrack code)" if k == "code" else k
                     for k in diff]
            raise InputError("--out", str(out_dir), "holds a tuning with other settings ("
                             + ", ".join(named) + "); choose another --out")
        # the outputs of an earlier finish are written again at this one's: a tuning that
        # stops before (killed, or refused at validation) leaves none of them stale
        from quadtrack.study.outputs import clear_outputs

        clear_outputs(out_dir, ("summary.md", "validation.csv", "report.html"))
        say(f"quadtrack tune {controller}: {trials} trials, {len(space)} gains, "
            f"{len(training.runs)} training runs per trial ({', '.join(training.keys)} x "
            f"{train_seeds} seeds), {sampler}, "
            + ("CVaR" if not pareto else "CVaR and effort") + f" (alpha {cvar_alpha:g}), "
            f"{eng} engine{why}")
        ref = study.user_attrs.get("reference")
        if not study.trials:
            study.enqueue_trial(hand, user_attrs={"hand": True})
        tty = sys.stderr.isatty()
        bar: Counter | None = None
        while True:
            all_trials = study.get_trials(deepcopy=False)
            done = [t for t in all_trials if t.state.is_finished()]
            if len(done) >= trials:
                break
            # trials are asked in batches [k B, (k + 1) B), each with a sampler seeded by its
            # number: trials a kill left running are flown as they were asked, after the rest
            # of their batch is asked, so a resumed study equals an uninterrupted one
            running = [t for t in all_trials if t.state == optuna.trial.TrialState.RUNNING]
            n_all = len(all_trials)
            end = (min(trials, -(-n_all // batch) * batch) if running
                   else min(trials, (n_all // batch + 1) * batch))
            sid = storage.get_study_id_from_name(name)
            asked = [(optuna.trial.Trial(study, storage.get_trial_id_from_study_id_trial_number(
                sid, t.number)), _complete_params(study, t, dists, hand)) for t in running]
            def sampler_for(number: int):
                return _sampler(sampler, seed, _seed_index(number, batch))

            for _ in range(n_all, end):
                asked.append(_ask_atomic(study, dists, sampler_for, hand))
            waiting = [t for t in all_trials if t.state == optuna.trial.TrialState.WAITING]
            if not asked and waiting:  # --trials 1: the hand trial alone, still to be asked
                asked.append(_ask_atomic(study, dists, sampler_for, hand))
            if not asked:
                break
            flown += _evaluate(study, asked, controller, training, flyer, ref, cvar_alpha,
                               pareto)
            if ref is None:
                ref = study.user_attrs.get("reference")
            for why in FALLBACKS.keys() - said:
                said.add(why)
                say(f"lane engine: training runs flown on the scalar engine ({why})")
            n = len([t for t in study.get_trials(deepcopy=False) if t.state.is_finished()])
            best = _best(study, pareto)
            note = ("best " + (f"{best['values'][0]:.3f} (trial {best['number']}"
                               + ("" if best["feasible"] else f", {best['failures']} failed runs")
                               + ")" if best else "none certified yet"))
            if tty and echo is not None:
                if bar is None:
                    bar = Counter(trials, f"tune {controller}", True, unit="trial")
                bar.set(n, note)
            elif n % max(batch, 20) < batch:
                say(f"  trial {n}/{trials}: {note}, {time.perf_counter() - t0:.0f} s")
        if bar is not None:
            bar.close()
        from quadtrack.campaign.runner import release
        from quadtrack.tune.report import finish

        try:
            return finish(study, controller, training, out_dir, pareto=pareto,
                          validate=validate, figures=figures, say=say,
                          seconds=time.perf_counter() - t0, flown=flown, suite=suite,
                          scheduler=client, engine=engine)
        finally:
            release(client, scheduler)


def _seed_index(number: int, batch: int) -> int:
    """The sampler seed index of trial ``number``: its number, but for the first batch's, which
    have always drawn with the next one (the hand trial, waiting in the study, was asked with
    index 1): trials 1 .. batch - 2 use number + 1. A function of the number alone, so a study
    resumed anywhere draws each trial as an uninterrupted one does."""
    return number + 1 if 1 <= number <= batch - 2 else number


def _ask_atomic(study, dists: dict, sampler_for, hand: dict) -> tuple[Any, dict]:
    """Ask the study's next trial, its parameters stored whole in one transaction.

    ``study.ask`` stores a trial, then its parameters one write each: a kill between them left
    a trial with some of its parameters, which a resumed study flew with the hand values in
    the gaps. Here the parameters are drawn on a copy of the study in memory (the same
    trials, so the sampler draws what it would draw on the study itself: a killed and resumed
    study equals an uninterrupted one), and the trial goes into the storage with all of them
    at once (``add_trial``: one ``INSERT`` transaction). The hand trial (enqueued, waiting) is
    asked on the study itself: its parameters are the hand gains, so a kill that leaves it
    incomplete is completed from them on resume (:func:`_complete_params`)."""
    import optuna

    trials = study.get_trials(deepcopy=False)
    waiting = [t for t in trials if t.state == optuna.trial.TrialState.WAITING]
    if waiting:
        study.sampler = sampler_for(waiting[0].number)
        tr = study.ask(fixed_distributions=dists)
        return tr, _complete_params(study, tr, dists, hand)
    mem = optuna.create_study(directions=study.directions, sampler=sampler_for(len(trials)))
    mem.add_trials(trials)
    drawn = mem.ask(fixed_distributions=dists)
    params = dict(drawn.params)
    frozen = optuna.trial.create_trial(state=optuna.trial.TrialState.RUNNING, params=params,
                                       distributions=dists)
    study.add_trial(frozen)
    number = len(trials)
    sid = study._study_id
    tid = study._storage.get_trial_id_from_study_id_trial_number(sid, number)
    return optuna.trial.Trial(study, tid), params


def _complete_params(study, t, dists: dict, hand: dict) -> dict:
    """A running trial's parameters, whole: the hand trial's missing ones are the hand gains
    (stored now); any other trial is stored whole (:func:`_ask_atomic`), so one with
    parameters missing was left by an older quadtrack killed while it sampled, and is
    refused."""
    params = dict(t.params)
    if len(params) == len(dists):
        return params
    if t.number == 0:
        for name, d in dists.items():
            if name not in params:
                study._storage.set_trial_param(t._trial_id, name, d.to_internal_repr(hand[name]),
                                               d)
        return {**hand, **params}
    raise InputError("--out", "study.db", f"holds trial {t.number} with {len(params)} of its "
                     f"{len(dists)} parameters (a tuning of an older quadtrack killed while "
                     "it sampled); start the tuning in another folder")


def _evaluate(study, asked: list[tuple[Any, dict]], controller: str, training: TrainingSet,
              flyer: _Flyer, ref, alpha: float, pareto: bool) -> int:
    """Certify, fly and tell the ``asked`` trials; returns how many flew."""
    import optuna

    base = training.runs[0][2]
    configs = configurations(controller, list(training.designs))
    checked = []
    trial_of = {tr.number: tr for tr, _ in asked}
    for tr, params in asked:
        gains, eso = apply_point(controller, base, params)
        checked.append((tr.number, gains, eso, certify_all(controller, gains, eso, configs)))
    hand_first = ref is None
    to_fly = [c for c in checked if c[3].holds or (hand_first and c[0] == 0)]
    results = dict(zip([c[0] for c in to_fly],
                       flyer([(c[1], c[2]) for c in to_fly]), strict=True))
    if hand_first:
        if 0 not in results:
            raise RuntimeError("the hand gains must be trial 0 of a new study")
        ref = reference(results[0], training)
        study.set_user_attr("reference", ref)
    n_obj = 2 if pareto else 1
    for number, _gains, _eso, verdict in checked:
        attrs: dict[str, Any] = {"certificate": verdict.certificate,
                                 "violated": list(verdict.violated),
                                 **{f"cert_{k}": v for k, v in verdict.figures.items()}}
        if number in results:
            vals, fails, severity, per, failed = objectives(results[number], training, ref,
                                                            alpha, pareto)
            attrs |= {"flown": True, "failures": fails, "severity": severity, "per_rung": per,
                      "failed_rungs": failed}
            if fails:
                attrs["violated"].append(f"{fails} of {len(training.runs)} training runs "
                                         "failed")
        else:
            vals = [2 * FAIL] * n_obj
            attrs |= {"flown": False, "failures": -1}
        attrs["certified"] = verdict.holds
        attrs["feasible"] = not attrs["violated"]
        tr = trial_of[number]
        tr.set_user_attr(RESULT_ATTR, attrs)  # one write (a storage commit each)
        # <= 0: feasible. A violated certificate outweighs any failed runs, so the sampler ranks
        # certified trials first, then by the failures' severity (how far each failed run was
        # off); the deficit steers it towards the certified region
        with warnings.catch_warnings():  # a resumed trial may hold them already: same values
            warnings.filterwarnings("ignore", "The constraint value is ignored")
            tr.set_constraint("certificate", 0.0 if verdict.holds
                              else 1.0 + FAIL * len(training.runs) + 10.0 * verdict.deficit)
            tr.set_constraint("failures", float(attrs.get("severity", 0.0)))
        with warnings.catch_warnings():  # CMA-ES ignores the constraints; it sees the values
            warnings.filterwarnings("ignore", "Constraints have been set")
            study.tell(tr, vals, state=optuna.trial.TrialState.COMPLETE)
    return len(results)


#: The user attribute holding a trial's results (certificate, flown, failures, ratios, ...).
#: Studies of earlier versions hold them as separate attributes; :func:`trial_attrs` reads both.
RESULT_ATTR = "result"


def trial_attrs(t) -> dict[str, Any]:
    """A finished trial's user attributes, its results unpacked."""
    u = dict(t.user_attrs)
    u.update(u.pop(RESULT_ATTR, None) or {})
    return u


def _best(study, pareto: bool) -> dict | None:
    """The returned trial: the feasible one with the lowest (first) objective (for a Pareto
    study: the lowest first objective, which is on the feasible front); with none feasible,
    the certified, flown trial with the fewest failed training runs, then the lowest
    objective, then the lowest mean ratio over the rungs (the CVaR saturates when the worst
    runs all fail). ``None`` when no trial was certified."""
    done = [(t, u) for t in study.get_trials(deepcopy=False)
            if t.state.is_finished() and t.values
            and (u := trial_attrs(t)).get("certified") and u.get("flown")]
    if not done:
        return None

    def mean_ratio(u) -> float:
        per = u.get("per_rung") or {}
        return float(np.mean(list(per.values()))) if per else math.inf

    t, u = min(done, key=lambda tu: (tu[1].get("failures", 0), tu[0].values[0],
                                     mean_ratio(tu[1]), tu[0].number))
    return {"number": t.number, "values": list(t.values), "params": dict(t.params),
            "certificate": u.get("certificate", ""),
            "feasible": bool(u.get("feasible")),
            "failures": int(u.get("failures", 0)),
            "per_rung": dict(u.get("per_rung") or {}),
            "failed_rungs": u.get("failed_rungs")}
