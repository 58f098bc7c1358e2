"""What a tuning writes: the tuned gains, the trials, the held-out validation, the figures.

``<out>/``
    ``tuned-<controller>.toml`` (the returned gains with their certificate, for ``--gains``),
    ``trials.csv`` (every trial: objective values, parameters, feasibility, violated
    conditions), ``summary.md``, ``validation.csv`` (held-out rungs and seeds, hand against
    tuned), ``figures/history.png``, ``figures/importances.png``, ``figures/pareto.png``
    (Pareto studies), and ``study.db`` (the Optuna study; ``optuna-dashboard`` reads it).

**Validation.** The suite is flown twice for the controller alone, with the hand and with the
tuned gains (``validation/hand``, ``validation/tuned``: bench folders, resumable). The suite's
seeds are not the training seeds, so every rung is held out in its draws; the rungs not in the
training set are held out altogether. Per rung the penalised mean RMSE of each, from the bench's
own summary of both sets of runs together (a failed run, and any RMSE above it, counts ``cap =
max(0.1 m, 10 x the median successful RMSE on the rung)``), and their ratio; the summary is
the geometric mean of the ratios over the held-out rungs and over the training rungs' new
seeds.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from quadtrack._files import write_atomic
from quadtrack.bench.stats import geomean
from quadtrack.tune.tuner import trial_attrs

__all__ = ["finish", "validate_gains"]


def trials_frame(study) -> Any:
    """One row per finished trial."""
    import pandas as pd

    rows = []
    for t in study.get_trials(deepcopy=False):
        if not t.state.is_finished():
            continue
        u = trial_attrs(t)
        row = {"trial": t.number, "hand": bool(u.get("hand", False)),
               "objective": t.values[0] if t.values else math.nan}
        if t.values and len(t.values) > 1:
            row["effort"] = t.values[1]
        row |= {"feasible": bool(u.get("feasible", False)), "flown": bool(u.get("flown")),
                "failures": u.get("failures", -1),
                "violated": "; ".join(u.get("violated", [])),
                **{k: v for k, v in u.items() if k.startswith("cert_")},
                **{f"rung:{k}": v for k, v in (u.get("per_rung") or {}).items()},
                **{f"param:{k}": v for k, v in t.params.items()}}
        rows.append(row)
    return pd.DataFrame(rows)


def validate_gains(controller: str, tuned, suite, out: Path, training_keys, *,
                   scheduler=None, engine: str | None = None) -> Any:
    """Fly ``suite`` for ``controller`` with its hand gains and with ``tuned``
    (:class:`~quadtrack.control.gainsfile.TunedGains`); one row per rung, scored by the bench's
    own summary (:func:`~quadtrack.bench.report.summarize_runs`: lost track, the cap, the
    penalised mean) over both sets of runs together."""
    import pandas as pd

    from quadtrack.bench.report import summarize_runs
    from quadtrack.bench.runner import run_bench
    from quadtrack.bench.suite import BenchSuite, load_suite

    hand = run_bench(suite, out / "hand", controllers=[controller], scheduler=scheduler,
                     figures=False, engine=engine, echo=None)
    tune = run_bench(suite, out / "tuned", controllers=[controller], scheduler=scheduler,
                     figures=False, overrides=tuned.overrides(), engine=engine, echo=None)
    named = f"{controller} (tuned)"
    runs = pd.concat([hand.runs, tune.runs.assign(controller=named)], ignore_index=True)
    s = suite if isinstance(suite, BenchSuite) else load_suite(suite)
    summary = summarize_runs(runs, s, controllers=[controller, named])
    h = summary.loc[summary["controller"] == controller].reset_index(drop=True)
    t = summary.loc[summary["controller"] == named].reset_index(drop=True)
    keys = h["family"] + "-" + h["rung"].astype(str)
    return pd.DataFrame({
        "family": h["family"], "rung": h["rung"].astype(int), "label": h["label"],
        "held_out": np.where(keys.isin(set(training_keys)), "seeds", "rung"),
        "hand_rmse_m": h["penalised_m"], "tuned_rmse_m": t["penalised_m"],
        "ratio": t["penalised_m"] / h["penalised_m"], "hand_failures": h["failures"],
        "tuned_failures": t["failures"], "runs": h["runs"], "cap_m": h["cap_m"]})


def finish(study, controller: str, training, out_dir: Path, *, pareto: bool, validate: bool,
           figures: bool, say, seconds: float, flown: int, suite, scheduler=None,
           engine: str | None = None):
    """Write the outputs of a finished study and return its :class:`TuneResult`."""
    import quadtrack
    from quadtrack.control.gainsfile import TunedGains, write_gains_file
    from quadtrack.tune.tuner import TuneResult, _best, apply_point

    df = trials_frame(study)
    write_atomic(out_dir / "trials.csv", lambda p: df.to_csv(p, index=False))
    best = _best(study, pareto)
    hand_t = study.trials[0]
    hand_u = trial_attrs(hand_t)
    hand = {"number": 0, "values": list(hand_t.values or []), "params": dict(hand_t.params),
            "feasible": bool(hand_u.get("feasible")),
            "violated": hand_u.get("violated", []),
            "certificate": hand_u.get("certificate", "")}
    base = training.runs[0][2]
    gains_file = validation = None
    lines = [f"# quadtrack tune {controller}", "",
             f"{len(df)} trials ({int(df['flown'].sum())} flown, "
             f"{int(df['feasible'].sum())} feasible), training: "
             + ", ".join(training.keys) + f" x {training.seeds} seeds (tuning seed "
             f"{training.seed}); objective: CVaR"
             + (" and effort" if pareto else "") + "; quadtrack " + quadtrack.__version__, ""]
    lines.append(f"Hand gains (trial 0): objective {hand['values'][0]:.3f}, "
                 + ("feasible, " + hand["certificate"] if hand["feasible"]
                    else "INFEASIBLE: " + "; ".join(hand["violated"])))
    if best is None:
        lines += ["", "No trial passed its certificate and flew: no gains returned."]
        say(f"no certified trial among {len(df)}: no gains written")
    else:
        gains, eso = apply_point(controller, base, best["params"])
        tg = TunedGains(controller, gains, eso if _uses_eso(controller) else None, {
            "trial": best["number"], "objective": best["values"][0],
            "hand_objective": hand["values"][0], "certificate": best["certificate"],
            "feasible": best["feasible"], "training_failures": best["failures"],
            "training": list(training.keys), "training_seeds": training.seeds,
            "tuning_seed": training.seed, "trials": len(df),
            "quadtrack": quadtrack.__version__})
        gains_file = write_gains_file(out_dir / f"tuned-{controller}.toml", tg)
        if not best["feasible"]:
            if best.get("failed_rungs") is not None:
                failing = ", ".join(f"{k} ({n})" for k, n in best["failed_rungs"].items())
            else:  # a study of an earlier version: the rungs whose mean ratio is a failure's
                failing = ", ".join(k for k, r in best["per_rung"].items() if r >= 10)
            note = (f"No trial meets every constraint: the returned trial passes its "
                    f"certificate but fails {best['failures']} of {len(training.runs)} "
                    f"training runs (on {failing}); the hand gains fail "
                    f"{hand_u.get('failures', -1)}.")
            lines += [note, ""]
            say(note)
        lines += [f"Tuned gains (trial {best['number']}): objective {best['values'][0]:.3f} "
                  f"({best['values'][0] / hand['values'][0]:.2f} x the hand gains'), "
                  f"certificate: {best['certificate']}", "",
                  f"Gains file: `{gains_file.name}`", ""]
        say(f"returned trial {best['number']}: objective {best['values'][0]:.3f} "
            f"(hand {hand['values'][0]:.3f}); certificate: {best['certificate']}")
        say(f"tuned gains: {gains_file}")
        if validate:
            say("validation: the suite's held-out rungs and seeds, hand against tuned gains")
            validation = validate_gains(controller, tg, suite, out_dir / "validation",
                                        set(training.keys), scheduler=scheduler,
                                        engine=engine)
            write_atomic(out_dir / "validation.csv",
                         lambda p: validation.to_csv(p, index=False))
            lines += validation_text(validation, best["values"][0] / hand["values"][0])
            for ln in validation_text(validation, best["values"][0] / hand["values"][0]):
                say(ln)
    text = "\n".join(lines) + "\n"
    write_atomic(out_dir / "summary.md", lambda p: p.write_text(text))
    if figures:
        tune_figures(study, df, controller, out_dir / "figures", pareto)
    say(f"{flown} trials flown in {seconds:.1f} s; results in {out_dir}/: summary.md, "
        "trials.csv, study.db" + (", validation.csv" if validation is not None else "")
        + (", figures/" if figures else ""))
    return TuneResult(controller, out_dir, best, hand, df, gains_file, validation, seconds,
                      flown)


def _uses_eso(controller: str) -> bool:
    from quadtrack.control.registry import controller_spec

    return controller_spec(controller).uses_estimate


def validation_text(val, train_ratio: float) -> list[str]:
    """The validation table and its verdict, as Markdown lines."""
    lines = ["| rung | held out | hand RMSE [m] | tuned RMSE [m] | ratio | failures hand / "
             "tuned |", "|---|---|---:|---:|---:|---:|"]
    for r in val.itertuples():
        lines.append(f"| {r.family} {r.label} | {r.held_out} | {r.hand_rmse_m:.3f} | "
                     f"{r.tuned_rmse_m:.3f} | {r.ratio:.2f} | {r.hand_failures} / "
                     f"{r.tuned_failures} |")
    g_rung = geomean(val.loc[val["held_out"] == "rung", "ratio"])
    g_seed = geomean(val.loc[val["held_out"] == "seeds", "ratio"])
    lines += ["", f"Training objective: tuned / hand = {train_ratio:.2f}. Validation "
              f"(geometric mean of tuned / hand): held-out rungs {g_rung:.2f}, training rungs "
              f"on held-out seeds {g_seed:.2f}; failures hand {int(val['hand_failures'].sum())}"
              f", tuned {int(val['tuned_failures'].sum())} of {int(val['runs'].sum())} runs."]
    if train_ratio < 1 and (g_rung > 1 or g_seed > 1):
        lines.append("The tuned gains win on the training set but LOSE on held-out "
                     + ("rungs" if g_rung > 1 else "seeds") + ": they overfit it.")
    elif train_ratio < 1:
        lines.append("The tuned gains win on the training set and on the held-out rungs and "
                     "seeds.")
    return lines


def tune_figures(study, df, controller: str, folder: Path, pareto: bool) -> None:
    """``history.png``, ``importances.png`` and, for Pareto studies, ``pareto.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from quadtrack.plotting.style import RC

    folder.mkdir(parents=True, exist_ok=True)
    with plt.rc_context(RC):
        fig, ax = plt.subplots(figsize=(7.5, 4.2))
        feas = df["feasible"]
        fl = df["flown"] & ~feas
        nf = ~df["flown"]
        ax.scatter(df.loc[feas, "trial"], df.loc[feas, "objective"], s=14, color="C0",
                   label="feasible")
        ax.scatter(df.loc[fl, "trial"], df.loc[fl, "objective"], s=14, color="C3",
                   marker="x", label="flew, failed a run or its certificate")
        ax.scatter(df.loc[nf, "trial"], np.full(int(nf.sum()), 20.0), s=10, color="0.6",
                   marker="|", label="not flown: certificate violated")
        best = df.loc[feas].sort_values("trial")
        if len(best):
            ax.step(best["trial"], best["objective"].cummin(), where="post", color="k",
                    lw=1.2, label="best feasible so far")
        h = df.loc[df["hand"]]
        if len(h):
            ax.axhline(float(h["objective"].iloc[0]), color="C2", ls="--", lw=1,
                       label="hand gains")
        ax.set_yscale("log")
        ax.set_xlabel("trial")
        ax.set_ylabel("CVaR of RMSE / hand RMSE (failed run: 10 + ratio)")
        ax.set_title(f"{controller}: tuning history")
        ax.legend(fontsize=7, loc="upper right")
        fig.tight_layout()
        fig.savefig(folder / "history.png", dpi=130)
        plt.close(fig)
        imp = _importances(study)
        if imp:
            fig, ax = plt.subplots(figsize=(6.5, 0.28 * len(imp) + 1.2))
            names = list(imp)[::-1]
            ax.barh(names, [imp[n] for n in names], color="C0")
            ax.set_xlabel("importance (PED-ANOVA, flown trials)")
            ax.set_title(f"{controller}: which gains mattered")
            fig.tight_layout()
            fig.savefig(folder / "importances.png", dpi=130)
            plt.close(fig)
        if pareto and "effort" in df:
            fig, ax = plt.subplots(figsize=(6, 4.2))
            f = df.loc[feas]
            ax.scatter(f["objective"], f["effort"], s=14, color="0.6", label="feasible")
            front = _front(f[["objective", "effort"]].to_numpy())
            ff = f.iloc[front].sort_values("objective")
            ax.plot(ff["objective"], ff["effort"], "o-", color="C0", ms=4, label="Pareto front")
            ax.set_xlabel("CVaR of RMSE / hand RMSE")
            ax.set_ylabel("effort / hand effort")
            ax.set_title(f"{controller}: accuracy against effort")
            ax.legend(fontsize=8)
            fig.tight_layout()
            fig.savefig(folder / "pareto.png", dpi=130)
            plt.close(fig)


def _front(v: np.ndarray) -> list[int]:
    """Indices of the non-dominated rows of ``v`` (minimising every column)."""
    idx = []
    for i in range(len(v)):
        dom = np.all(v <= v[i], axis=1) & np.any(v < v[i], axis=1)
        if not dom.any():
            idx.append(i)
    return idx


def _importances(study) -> dict[str, float]:
    import optuna

    feas = [t for t in study.get_trials(deepcopy=False)
            if t.state.is_finished() and trial_attrs(t).get("flown")]
    if len(feas) < 8:
        return {}
    sub = optuna.create_study(directions=study.directions)
    sub.add_trials(feas)
    import warnings

    try:
        with warnings.catch_warnings():  # it says that it ranks for low targets: intended
            warnings.simplefilter("ignore", UserWarning)
            return optuna.importance.get_param_importances(
                sub, target=lambda t: math.log(t.values[0]),
                evaluator=optuna.importance.PedAnovaImportanceEvaluator())
    except (ValueError, RuntimeError, ImportError):
        return {}
