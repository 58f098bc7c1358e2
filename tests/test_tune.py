"""quadtrack tune: certificates before flight, resumable studies, gains files, hover margins."""

from __future__ import annotations

import math
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from quadtrack.analysis.margins import hover_margins
from quadtrack.analysis.stability import best_certificate, lipschitz_constants, theorem1
from quadtrack.cli import main
from quadtrack.control.gainsfile import TunedGains, load_gains_file, write_gains_file
from quadtrack.control.pid import PIDGains
from quadtrack.errors import InputError
from quadtrack.scenario.builtin import load_scenario
from quadtrack.tune.constraints import certify
from quadtrack.tune.tuner import apply_point, run_tune

SUITE = """\
name = "tiny"
version = "1"
seeds = 2
seed = 7
reference = "PID"
lost_track_m = 3.0

[[families]]
name = "hover"
scenario = "f450-bench"
parameters = [{ field = "sensors.seed", distribution = "seed" }]
overrides = { "simulation.duration" = 3.0, "metrics.stage1" = [0.0, 3.0], \
  "metrics.stage2" = [1.5, 3.0] }

[[families.rungs]]
x = 1.0
label = "0.5 m"
overrides = { "trajectory.offset" = [0.5, 0.0, 2.0] }

[[families.rungs]]
x = 2.0
label = "1 m"
overrides = { "trajectory.offset" = [1.0, 0.0, 2.0] }
"""


@pytest.fixture(scope="module")
def suite(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("suite") / "tiny.toml"
    p.write_text(SUITE)
    return p


def _tune(suite, out, controller="PID", trials=12, **kw):
    return run_tune(controller, suite=suite, train=["hover-0"], train_seeds=2, trials=trials,
                    batch=4, out=out, echo=None, **kw)


@pytest.fixture(scope="module")
def pid_study(suite, tmp_path_factory):
    return _tune(suite, tmp_path_factory.mktemp("tune") / "pid", trials=24, validate=True)


def test_no_returned_or_feasible_gains_violate_their_constraints(pid_study):
    r = pid_study
    base = load_scenario("f450-bench")
    assert r.best is not None and r.gains_file is not None
    df = r.trials
    assert len(df) == 24 and df["trial"].tolist() == list(range(24))
    # some trials were refused before they flew, with the condition they violated
    refused = df.loc[~df["flown"]]
    assert len(refused) > 0 and refused["violated"].str.contains("margin|unstable").all()
    # every trial called feasible passes its certificate when checked again from scratch,
    # failed no training run, and the returned trial is among them
    pcols = [c for c in df.columns if c.startswith("param:")]
    for i in df.index[df["feasible"]]:
        params = {c.removeprefix("param:"): float(df.loc[i, c]) for c in pcols}
        gains, eso = apply_point("PID", base, params)
        assert certify("PID", gains, eso, base).holds
        assert df.loc[i, "failures"] == 0
    assert bool(df.loc[df["trial"] == r.best["number"], "feasible"].iloc[0])
    tg = load_gains_file(r.gains_file, "PID")
    rep = hover_margins("PID", tg.gains, base)
    assert rep.holds and rep.worst_gm_db >= 6.0 and rep.worst_pm_deg >= 45.0
    assert tg.meta["certificate"].startswith("hover margins")
    # never worse than the hand gains (trial 0) on the training set
    assert r.best["values"][0] <= r.hand["values"][0]


def test_validation_compares_hand_and_tuned_on_held_out_rungs_and_seeds(pid_study):
    v = pid_study.validation
    assert set(v["held_out"]) == {"seeds", "rung"}
    assert (v["runs"] == 2).all()
    assert ((v["ratio"] - v["tuned_rmse_m"] / v["hand_rmse_m"]).abs() < 1e-12).all()
    text = (pid_study.out / "summary.md").read_text()
    assert "held-out rungs" in text and f"trial {pid_study.best['number']}" in text
    assert (pid_study.out / "figures" / "history.png").stat().st_size > 10_000


def test_tuned_gains_file_flies_through_run_campaign_bench_and_the_api(pid_study, suite,
                                                                       tmp_path):
    import quadtrack as q

    f = str(pid_study.gains_file)
    tg = load_gains_file(f)
    fc = q.FlightController("PID", gains=f)
    assert fc.gains == tg.gains
    sc = load_scenario("f450-bench").with_overrides(tg.overrides())
    assert sc.controller_gains.PID == tg.gains
    out = tmp_path / "run"
    assert main(["run", "paper", "--controllers", "PID", "--gains", f, "--out", str(out),
                 "--no-figures"]) == 0
    assert (out / "metrics.json").exists()


def test_bad_gains_file_is_one_line_and_writes_nothing(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller_gains.PID]\nkp = [1.0, 1.0, -2.0]\n")
    out = tmp_path / "out"
    assert main(["run", "paper", "--gains", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "kp[2]" in err[0] and "-2" in err[0]
    assert not out.exists()
    bad.write_text("[controller_gains.PID]\nkp = [1.0, 1.0, 2.0]\n[wind]\nx = 1\n")
    with pytest.raises(InputError, match="wind"):
        load_gains_file(bad)
    write_gains_file(bad, TunedGains("PID", PIDGains()))
    with pytest.raises(InputError, match="not SE3"):
        load_gains_file(bad, "SE3")


def test_ras_bsc_tuning_returns_a_positive_theorem2_certificate(suite, tmp_path):
    r = _tune(suite, tmp_path / "ras", controller="RAS-BSC", trials=8, validate=False,
              figures=False)
    assert r.best is not None
    tg = load_gains_file(r.gains_file, "RAS-BSC")
    assert tg.eso is not None
    base = load_scenario("f450-bench")
    g1, g2, g5 = lipschitz_constants(base.model, tg.eso)
    t1 = theorem1(tg.eso.omega1, tg.eso.omega2, g1, g2, g5)
    assert t1.holds
    cert = best_certificate(tg.gains, tg.eso.omega1, tg.eso.omega2, g2, g5, t1.alpha)
    assert cert.holds and cert.margin > 0
    assert tg.eso.omega1 < tg.eso.omega2
    assert "Theorem 2" in tg.meta["certificate"]


def _finished(db: Path) -> list[tuple[int, str]]:
    if not db.exists():
        return []
    with sqlite3.connect(db) as con:
        try:
            return con.execute("select number, state from trials order by number").fetchall()
        except sqlite3.OperationalError:
            return []


def test_sigkilled_tuning_resumes_without_losing_or_repeating_a_trial(suite, tmp_path):
    out = tmp_path / "killed"
    code = textwrap.dedent(f"""
        from quadtrack.tune.tuner import run_tune
        run_tune("PID", suite={str(suite)!r}, train=["hover-0"], train_seeds=2, trials=32,
                 batch=4, out={str(out)!r}, validate=False, figures=False, echo=None)
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], env=dict(os.environ))
    db = out / "study.db"
    t0 = time.time()
    while time.time() - t0 < 300:
        done = [n for n, st in _finished(db) if st == "COMPLETE"]
        if len(done) >= 9:
            break
        assert proc.poll() is None, "the tuning ended before it could be killed"
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = _finished(db)
    n_done = sum(st == "COMPLETE" for _, st in before)
    assert 9 <= n_done < 32
    import optuna

    kept = {t.number: (t.params, t.values) for t in optuna.load_study(
        study_name="tune-PID", storage=f"sqlite:///{db}").trials if t.state.is_finished()}
    r = _tune(suite, out, trials=32, validate=False, figures=False)
    assert r.trials["trial"].tolist() == list(range(32))
    after = optuna.load_study(study_name="tune-PID", storage=f"sqlite:///{db}").trials
    assert [t.number for t in after] == list(range(32))
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in after)
    for n, (params, values) in kept.items():  # nothing flown before the kill was redone
        assert after[n].params == params and after[n].values == values
    # and the resumed study is the study an uninterrupted tuning gives
    ref = _tune(suite, tmp_path / "whole", trials=32, validate=False, figures=False)
    assert ref.trials["objective"].tolist() == r.trials["objective"].tolist()
    pcols = [c for c in ref.trials.columns if c.startswith("param:")]
    assert ref.trials[pcols].equals(r.trials[pcols])


def test_a_folder_holding_another_tuning_is_refused(suite, tmp_path):
    _tune(suite, tmp_path / "t", trials=4, validate=False, figures=False)
    with pytest.raises(InputError, match="other settings"):
        _tune(suite, tmp_path / "t", trials=4, validate=False, figures=False,
              cvar_alpha=0.5)


def test_a_tuning_on_the_lane_engine_matches_the_scalar_one_and_keeps_its_engine(suite,
                                                                                 tmp_path):
    """The same trials on the lane engine: the same gains asked, objectives equal to rounding;
    the study records its engine, so it is not resumed on the other."""
    kw = dict(controller="RAS-BSC", trials=8, validate=False, figures=False)
    a = _tune(suite, tmp_path / "s", engine="scalar", **kw)
    b = _tune(suite, tmp_path / "l", engine="lanes", **kw)
    pcols = [c for c in a.trials.columns if c.startswith("param:")]
    assert pcols and a.trials[pcols].equals(b.trials[pcols])
    assert a.trials["flown"].sum() >= 3
    np.testing.assert_allclose(b.trials["objective"], a.trials["objective"], rtol=1e-9)
    with pytest.raises(InputError, match=r"other settings \(engine\)"):
        _tune(suite, tmp_path / "l", engine="scalar", **dict(kw, trials=12))


def test_a_tuning_says_once_why_runs_fell_back_to_the_scalar_engine(suite, tmp_path,
                                                                     monkeypatch):
    """Training runs the lane engine cannot fly go to the scalar engine, and the tuning says so
    on its output, one line per reason (as a campaign does)."""
    from quadtrack.lanes import engine as le
    from quadtrack.lanes import trace as tr
    from quadtrack.tune import tuner

    def refuse(*a, **k):
        raise tr.TraceError("np.sign in smc_compute (smc.py:1)")

    monkeypatch.setattr(le.tr, "trace", refuse)
    monkeypatch.setattr(le, "_PROGRAMS", {})
    monkeypatch.setattr(tuner, "FALLBACKS", {})
    monkeypatch.setenv("QUADTRACK_CACHE_DIR", str(tmp_path / "cache"))
    said: list[str] = []
    run_tune("PID", suite=suite, train=["hover-0"], train_seeds=2, trials=8, batch=4,
             out=tmp_path / "t", echo=said.append, engine="lanes", validate=False,
             figures=False)
    lines = [s for s in said if "flown on the scalar engine" in s]
    assert lines == ["lane engine: training runs flown on the scalar engine (np.sign in "
                     "smc_compute (smc.py:1))"]


def test_auto_counts_the_tunings_periods_and_a_resume_keeps_its_engine(suite, tmp_path,
                                                                       monkeypatch):
    """``auto`` flies a tuning's trials in lanes when they hold AUTO_LANES_PERIODS control
    periods together (trials x the training runs'), not one batch's; a resumed tuning keeps the
    engine it started on whatever --trials and the threshold say now."""
    from quadtrack.campaign import batch

    per_trial = 2 * 1200  # hover-0 x 2 seeds, 3 s at 2.5 ms
    monkeypatch.setattr(batch, "AUTO_LANES_PERIODS", 8 * per_trial)
    kw = dict(controller="RAS-BSC", validate=False, figures=False, engine="auto")
    said: list[str] = []
    small = run_tune(suite=suite, train=["hover-0"], train_seeds=2, trials=4, batch=4,
                     out=tmp_path / "small", echo=said.append, **kw)
    assert "scalar engine (auto: 0.0096 M control periods; lanes from 0.0192 M)" in said[0]
    said.clear()
    run_tune(suite=suite, train=["hover-0"], train_seeds=2, trials=8, batch=4,
             out=tmp_path / "long", echo=said.append, **kw)
    assert "lanes engine (auto: 0.0192 M control periods" in said[0]
    monkeypatch.setattr(batch, "AUTO_LANES_PERIODS", 10**9)
    said.clear()
    more = run_tune(suite=suite, train=["hover-0"], train_seeds=2, trials=12, batch=4,
                    out=tmp_path / "long", echo=said.append, **kw)
    assert "lanes engine (the engine it started on)" in said[0]
    assert len(more.trials) == 12 and len(small.trials) == 4


def test_hover_margins_of_a_pd_loop_match_the_closed_form():
    # SE3's attitude loop without motor or delay is (kR + kW s) / s^2: at the crossover
    # w^2 = |kR + i kW w|, the phase margin is atan(kW w / kR); with the integral, (kR + kW
    # s)(1 + kI / (kW s)) / s^2 loses atan(kI / (kW w)) of it at its own crossover
    from scipy.optimize import brentq

    sc = load_scenario("paper")  # per-channel actuation, perfect sensors
    sc = sc.with_overrides({"simulation.dt": 1e-7})
    g = sc.controller_gains.SE3.replace(kI=(0.0, 0.0, 0.0))
    kR, kW = g.kR[0], g.kW[0]
    w2 = (kW**2 + math.sqrt(kW**4 + 4 * kR**2)) / 2
    wc = math.sqrt(w2)
    pm = math.degrees(math.atan2(kW * wc, kR))
    att = next(m for m in hover_margins("SE3", g, sc).loops if m.loop == "att.rp")
    assert att.wc == pytest.approx(wc, rel=1e-4)
    assert att.pm_deg == pytest.approx(pm, abs=0.05)
    assert att.stable
    kI = 4.8  # PID's rule for these poles (SE3's integrals are off by default)
    sc = sc.with_overrides({"controller_gains.SE3.kI": [kI, kI, 1.2]})

    def gain(w):
        return abs(complex(kR, kW * w) * complex(1.0, -kI / (kW * w))) / w**2 - 1.0

    wc = brentq(gain, 0.5, 100.0)
    pm = math.degrees(math.atan2(kW * wc, kR) - math.atan(kI / (kW * wc)))
    att = next(m for m in hover_margins("SE3", sc.controller_gains.SE3, sc).loops
               if m.loop == "att.rp")
    assert att.wc == pytest.approx(wc, rel=1e-4)
    assert att.pm_deg == pytest.approx(pm, abs=0.05)
    assert att.stable


def test_margins_shrink_with_motor_lag_and_name_the_failing_loop():
    base = load_scenario("f450-bench")
    g = base.controller_gains.ADRC
    fast = hover_margins("ADRC", g, base.with_overrides(
        {"actuation.motor_time_constant": 0.01}))
    slow = hover_margins("ADRC", g, base.with_overrides(
        {"actuation.motor_time_constant": 0.08}))
    a_fast = next(m for m in fast.loops if m.loop == "att.rp")
    a_slow = next(m for m in slow.loops if m.loop == "att.rp")
    assert a_slow.pm_deg < a_fast.pm_deg
    assert any(f.startswith("att.rp") for f in slow.failing)
    pid = hover_margins("PID", base.controller_gains.PID, base)
    assert pid.holds, pid.text()


def test_pareto_and_cmaes_studies(suite, tmp_path):
    r = _tune(suite, tmp_path / "pareto", trials=12, objective="pareto", validate=False)
    flown = r.trials.loc[r.trials["flown"]]
    assert "effort" in r.trials and flown["effort"].notna().all()
    assert (r.out / "figures" / "pareto.png").exists()
    with pytest.raises(InputError, match="single-objective"):
        _tune(suite, tmp_path / "bad", trials=4, objective="pareto", sampler="cmaes")
    c = _tune(suite, tmp_path / "cma", trials=12, sampler="cmaes", validate=False,
              figures=False)
    assert c.trials["trial"].tolist() == list(range(12)) and c.best is not None


def test_trials_flown_on_dask_give_the_local_numbers(suite, tmp_path):
    distributed = pytest.importorskip("distributed")
    local = _tune(suite, tmp_path / "local", trials=8, validate=False, figures=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        remote = _tune(suite, tmp_path / "dask", trials=8, validate=False, figures=False,
                       scheduler=client)
    assert remote.trials["objective"].tolist() == local.trials["objective"].tolist()


def test_tune_command_and_its_bad_input(suite, tmp_path, capsys):
    out = tmp_path / "cli"
    base = ["tune", "PID", "--suite", str(suite), "--train-seeds", "1", "--no-validate",
            "--no-figures"]
    assert main([*base, "--train", "hover-0", "--trials", "4", "--out", str(out)]) == 0
    assert (out / "tuned-PID.toml").exists() and (out / "trials.csv").exists()
    capsys.readouterr()
    for args, field in ((["--train", "hover-0", "--trials", "0"], "--trials"),
                        (["--train", "hover-9"], "--train"),
                        (["--train", "hover-0", "--cvar-alpha", "1.5"], "--cvar-alpha")):
        bad = tmp_path / "bad"
        assert main([*base, *args, "--out", str(bad)]) == 2, args
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and field in err[0], err
        assert not bad.exists()
    assert main(["tune", "BSC", "--out", str(tmp_path / "bsc")]) == 2
    assert "controller" in capsys.readouterr().err


def test_the_default_training_set_is_one_rung_of_most_families(capsys):
    """The default training set holds a rung of every quick family but the circles and the
    rotor fault (the held-out rungs test what tuning never saw), and ``--help`` names it."""
    from quadtrack.bench.suite import load_suite
    from quadtrack.tune.tuner import DEFAULT_TRAINING

    families = {r.key.rsplit("-", 1)[0] for r in load_suite("quick").rungs}
    trained = [k.rsplit("-", 1)[0] for k in DEFAULT_TRAINING]
    assert len(trained) == len(set(trained))
    assert families - set(trained) == {"circle", "rotor"}
    assert main(["tune", "--help"]) == 0
    assert ",".join(DEFAULT_TRAINING) in "".join(capsys.readouterr().out.split())


def test_campaign_and_bench_fly_a_gains_file(suite, tmp_path):
    import tomllib

    import pandas as pd

    f = str(write_gains_file(tmp_path / "pid.toml", TunedGains("PID", PIDGains(
        kp=(0.5, 0.5, 0.3), kv=(2.0, 2.0, 1.5)), meta={"trial": 1})))
    spec = tmp_path / "c.toml"
    spec.write_text('name = "g"\nscenario = "f450-bench"\ncontrollers = ["PID"]\nruns = 2\n'
                    'seed = 3\n[overrides]\n"simulation.duration" = 3.0\n')
    assert main(["campaign", str(spec), "--gains", f, "--out", str(tmp_path / "c"),
                 "--no-figures"]) == 0
    assert main(["campaign", str(spec), "--out", str(tmp_path / "h"), "--no-figures"]) == 0
    tuned = pd.read_parquet(tmp_path / "c" / "results.parquet")
    hand = pd.read_parquet(tmp_path / "h" / "results.parquet")
    assert not tuned["rmse_x_m"].equals(hand["rmse_x_m"])  # other gains flew
    assert main(["bench", "--suite", str(suite), "--controllers", "PID", "--gains", f,
                 "--out", str(tmp_path / "b"), "--no-figures"]) == 0
    meta = tomllib.loads(Path(f).read_text())["controller_gains"]["PID"]
    from quadtrack.bench.suite import load_suite

    s = load_suite(suite, controllers=["PID"], overrides=load_gains_file(f).overrides())
    assert s.rungs[0].spec.base.controller_gains.PID.kp == tuple(meta["kp"])
    # two backstepping files at once are refused: they share [gains]
    bs = tmp_path / "bs.toml"
    from quadtrack.control.gains import BacksteppingGains

    write_gains_file(bs, TunedGains("RAS-BSC", BacksteppingGains()))
    assert main(["run", "paper", "--gains", str(bs), "--gains", str(bs),
                 "--out", str(tmp_path / "r")]) == 2


def test_trials_fly_the_training_runs_packed_once_with_their_gains():
    """A tuning packs each training run once (the noise and the wind are every trial's) and
    swaps in each trial's gains and ESO: for every tunable controller and a random point of its
    space, every array is what packing the trial's scenario from scratch gives."""
    import dataclasses

    from quadtrack.sim.engine import pack, with_controller
    from quadtrack.tune.constraints import TUNABLE
    from quadtrack.tune.tuner import space_of, training_set, with_gains

    training = training_set("quick", seeds=1)
    rng = np.random.default_rng(5)
    for controller in TUNABLE:
        point = {d.name: float(np.exp(rng.uniform(np.log(d.low), np.log(d.high)))) if d.log
                 else float(rng.uniform(d.low, d.high)) for d in space_of(controller)}
        for _, _, sc in training.runs:
            fresh = with_gains(controller, sc, *apply_point(controller, sc, point))
            fast = with_controller(pack(sc, controller), fresh, controller)
            full = pack(fresh, controller)
            for f in dataclasses.fields(full):
                a, b = getattr(fast, f.name), getattr(full, f.name)
                assert np.array_equal(a, b), (controller, f.name)


def test_a_trials_results_are_one_attribute_and_older_studies_still_read():
    import optuna

    from quadtrack.tune.tuner import RESULT_ATTR, trial_attrs

    d = {"x": optuna.distributions.FloatDistribution(0.0, 1.0)}
    new = optuna.trial.create_trial(params={"x": 0.5}, distributions=d, value=1.0,
                                    user_attrs={"hand": True, RESULT_ATTR: {
                                        "flown": True, "failures": 2, "per_rung": {"a": 1.5}}})
    old = optuna.trial.create_trial(params={"x": 0.5}, distributions=d, value=1.0,
                                    user_attrs={"hand": True, "flown": True, "failures": 2,
                                                "per_rung": {"a": 1.5}})
    assert trial_attrs(new) == trial_attrs(old) == {"hand": True, "flown": True,
                                                    "failures": 2, "per_rung": {"a": 1.5}}


def test_tuning_writes_each_trials_results_once(suite, tmp_path):
    r = _tune(suite, tmp_path / "t", trials=4, validate=False, figures=False)
    import optuna

    from quadtrack.tune.tuner import RESULT_ATTR

    study = optuna.load_study(study_name="tune-PID",
                              storage=f"sqlite:///{r.out / 'study.db'}")
    for t in study.trials:
        assert set(t.user_attrs) <= {"hand", RESULT_ATTR}
        assert "certified" in t.user_attrs[RESULT_ATTR]
    assert len(r.trials) == 4 and "feasible" in r.trials


def test_a_trials_failed_runs_are_counted_per_rung():
    """The objective counts a trial's failed runs per rung, so that a summary names every rung
    a returned trial fails, also one where only some of its runs fail (its mean ratio then
    stays below a failure's)."""
    from quadtrack.tune.tuner import FAIL, TrainingSet, objectives, reference

    training = TrainingSet("s", ("a", "b"), 3, 0, 3.0,
                           tuple((k, i, None) for k in ("a", "b") for i in range(3)))

    def run(rmse, max_err, status="ok"):
        return {"status": status, "rmse": rmse, "max_err": max_err, "head": 0.2, "smooth": 1.0}

    hand = [run(0.2, 0.5)] * 6
    ref = reference(hand, training)
    trial = [run(0.2, 0.5), run(0.1, 0.3), run(2.0, 4.0),  # a: one lost track
             run(0.2, 0.5), run(math.nan, math.nan, "crashed"), run(0.4, 3.5)]  # b: two
    _, fails, _, per, failed = objectives(trial, training, ref, 1.0, False)
    assert fails == 3 and failed == {"a": 1, "b": 2}
    # a failed run counts FAIL plus its capped ratio: b's are 10 + 10 (no RMSE) and 10 + 2
    assert per["b"] == pytest.approx((1.0 + 2 * FAIL + FAIL + 2.0) / 3)
    assert per["a"] < FAIL  # the mean ratio alone would not name rung a
    assert objectives(hand, training, ref, 1.0, False)[4] == {}


class _Killed(BaseException):
    """A kill: raised in place of the storage write it interrupts (the write never happens,
    as under SIGKILL, where each write is one SQLite transaction)."""


_WRITES = ("_create_new_trial", "_set_trial_param", "set_trial_state_values",
           "set_trial_user_attr", "set_trial_system_attr", "set_study_user_attr",
           "set_study_system_attr")


def test_a_tuning_killed_anywhere_many_times_resumes_to_the_uninterrupted_study(
        suite, tmp_path, monkeypatch):
    """Killed at a random storage write (while a trial's parameters are sampled and stored,
    while results are told, ...) at least 20 times, resumed each time: the study equals the
    one an uninterrupted tuning gives, trial for trial."""
    import random

    import optuna

    ref = _tune(suite, tmp_path / "whole", trials=12, validate=False, figures=False)
    rng = random.Random(2026)
    out = tmp_path / "killed"
    budget = [0]
    real = {name: getattr(optuna.storages.RDBStorage, name) for name in _WRITES}

    def counted(name):
        def write(self, *a, **k):
            budget[0] -= 1
            if budget[0] < 0:
                raise _Killed(name)
            return real[name](self, *a, **k)
        return write

    for name in _WRITES:
        monkeypatch.setattr(optuna.storages.RDBStorage, name, counted(name))
    kills, where = 0, set()
    while True:
        budget[0] = rng.randint(1, 4)
        try:
            r = _tune(suite, out, trials=12, validate=False, figures=False)
            break
        except _Killed as k:
            kills += 1
            where.add(str(k))
        assert kills < 400
    assert kills >= 20 and {"_set_trial_param", "_create_new_trial"} <= where
    assert r.trials["trial"].tolist() == list(range(12))
    assert ref.trials["objective"].tolist() == r.trials["objective"].tolist()
    pcols = [c for c in ref.trials.columns if c.startswith("param:")]
    import pandas as pd

    pd.testing.assert_frame_equal(ref.trials[pcols], r.trials[pcols], check_exact=True)
    study = optuna.load_study(study_name="tune-PID", storage=f"sqlite:///{out / 'study.db'}")
    assert all(len(t.params) == len(pcols) for t in study.trials)
