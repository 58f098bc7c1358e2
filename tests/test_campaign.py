"""Robustness campaigns: specs, determinism, resumption after SIGKILL, Dask, replay."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

import quadtrack as q
from quadtrack.analysis.streaming import ACC_SIZE, metrics_from_accumulator
from quadtrack.campaign import (
    fly_campaigns,
    load_campaign_spec,
    load_results,
    replay,
    run_campaign,
)
from quadtrack.cli import main
from quadtrack.control.registry import CONTROLLER_NAMES
from quadtrack.scenario import load_scenario
from quadtrack.sim.engine import pack, with_controller
from quadtrack.sim.layout import N_COLUMNS


def _spec(runs=6, controllers=("RAS-BSC", "BSC"), duration=60.0, **extra):
    data = {"name": "t", "scenario": "paper", "controllers": list(controllers), "runs": runs,
            "seed": 11, "overrides": {"simulation.duration": duration},
            "parameters": [
                {"field": "mismatch.mass", "distribution": "uniform", "low": 0.8, "high": 1.2},
                {"field": "disturbance.d2_phase", "distribution": "uniform", "low": 0.0,
                 "high": 6.28, "per_component": True},
                {"field": "initial.position", "distribution": "normal", "mean": 0.0,
                 "std": 0.5, "mode": "add", "per_component": True}]}
    data.update(extra)
    return data


def _frame(out):
    df = load_results(out)
    return df.drop(columns=["wall_time_s"]).sort_values(["run", "controller"]).reset_index(
        drop=True)


@pytest.mark.parametrize(("name", "controller"), [("paper", "RAS-BSC"), ("paper", "BSC"),
                                                  ("f450-realistic", "RAS-BSC")])
def test_streamed_metrics_equal_trace_metrics(name, controller):
    sc = load_scenario(name).with_overrides({"simulation.duration": 100.0})
    run = pack(sc, controller)
    acc = np.zeros(ACC_SIZE)
    run.fly(run.x0.copy(), np.empty((1, N_COLUMNS)), run.n_steps + 1, acc)
    streamed = metrics_from_accumulator(acc, run.metrics, "ok")
    traced = q.run_metrics(q.simulate(sc, controller))
    for group in ("convergence_time_s", "peak_to_peak", "rmse_stage2", "rmse", "max_error",
                  "max_error_stage2", "saturated_fraction", "control_effort_N2s",
                  "overshoot_pct", "smoothness_N"):
        for k, b in traced[group].items():
            a = streamed[group][k]
            assert (np.isnan(a) and np.isnan(b)) or a == pytest.approx(b, rel=1e-9, abs=1e-12), \
                (group, k, a, b)
    assert streamed["max_tilt_deg"] == pytest.approx(traced["max_tilt_deg"], rel=1e-12)
    a, b = streamed["estimate_rmse_mps"], traced["estimate_rmse_mps"]
    assert (np.isnan(a) and np.isnan(b)) or a == pytest.approx(b, rel=1e-9)


def test_draws_are_replayable_from_the_index_alone():
    a = load_campaign_spec(_spec(runs=5))
    b = load_campaign_spec(_spec(runs=50))
    for i in range(5):
        assert a.draws(i) == b.draws(i)
    d = a.draws(3)
    assert 0.8 <= d["mismatch.mass"] <= 1.2 and len(d["disturbance.d2_phase"]) == 3
    base = a.base.initial.position
    assert d["initial.position"] != list(base)
    assert a.scenario_for(3).mismatch.mass == d["mismatch.mass"]


def test_distributions():
    spec = load_campaign_spec({
        "runs": 400, "seed": 3, "overrides": {"sensors.enabled": True},
        "parameters": [
            {"field": "mismatch.mass", "distribution": "truncated_normal", "mean": 1.0,
             "std": 0.2, "low": 0.9, "high": 1.3},
            {"field": "eso.omega1", "distribution": "choice", "values": [3.0, 5.0]},
            {"field": "eso.omega2", "distribution": "grid", "values": [20.0, 35.0]},
            {"field": "mismatch.arm_length", "distribution": "latin_hypercube", "low": 0.9,
             "high": 1.1},
            {"field": "sensors.seed", "distribution": "seed"},
            {"field": "gains.k1[2]", "distribution": "uniform", "low": 1.0, "high": 2.0,
             "mode": "scale"}]})
    draws = [spec.draws(i) for i in range(400)]
    m = np.array([d["mismatch.mass"] for d in draws])
    assert m.min() >= 0.9 and m.max() <= 1.3
    assert set(d["eso.omega1"] for d in draws) == {3.0, 5.0}
    assert [d["eso.omega2"] for d in draws[:4]] == [20.0, 35.0, 20.0, 35.0]
    arm = np.array([d["mismatch.arm_length"] for d in draws])
    strata = np.floor((arm - 0.9) / 0.2 * 400).astype(int)
    assert sorted(strata) == list(range(400))  # one sample in each of the 400 strata
    assert all(isinstance(d["sensors.seed"], int) for d in draws)
    k1z = np.array([d["gains.k1[2]"] for d in draws])
    assert np.all((k1z >= 0.27) & (k1z <= 0.54))  # 0.27 scaled by U(1, 2)
    assert spec.scenario_for(7).gains.k1[:2] == (0.8, 0.8)


BAD = [
    ({"parameters": [{"field": "vehicle.masss", "distribution": "uniform", "low": 1, "high": 2}]},
     "parameters[0].field = 'vehicle.masss': is not a field of the base scenario"),
    ({"parameters": [{"field": "mismatch.mass", "distribution": "uniform", "low": 2, "high": 1}]},
     "parameters[0].low = 2.0: must not exceed high (1.0)"),
    ({"runs": 0}, "runs = 0: must be an integer >= 1"),
    ({"rnus": 5}, "rnus = 5: unknown key"),
    ({"parameters": [{"field": "mismatch.mass", "distribution": "uniform", "low": -1,
                      "high": -0.5}]}, "mismatch.mass = "),
]


@pytest.mark.parametrize(("change", "message"), BAD)
def test_bad_specs_give_one_line_and_write_nothing(change, message, tmp_path, capsys):
    import tomllib  # noqa: F401 - the spec is written as TOML below

    data = {"name": "bad", "scenario": "paper", "runs": 3, "seed": 1}
    data.update(change)
    f = tmp_path / "spec.toml"
    f.write_text(_toml(data))
    out = tmp_path / "out"
    assert main(["campaign", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and str(f) in err, err
    assert not out.exists()


def test_unreachable_scheduler_is_refused_before_anything_is_written(tmp_path, capsys):
    f = tmp_path / "spec.toml"
    f.write_text(_toml({"name": "s", "runs": 2}))
    out = tmp_path / "out"
    assert main(["campaign", str(f), "--out", str(out), "--scheduler", "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--scheduler = 'tcp://127.0.0.1:9': cannot be reached" in err
    assert not out.exists()


def _toml(d: dict) -> str:
    lines, tables = [], []
    for k, v in d.items():
        if k == "parameters":
            for p in v:
                tables.append("[[parameters]]\n" + "\n".join(
                    f"{pk} = {json.dumps(pv)}" for pk, pv in p.items()))
        elif isinstance(v, dict):
            tables.append(f"[{k}]\n" + "\n".join(f'"{a}" = {json.dumps(b)}' for a, b in v.items()))
        else:
            lines.append(f"{k} = {json.dumps(v)}")
    return "\n".join(lines) + "\n" + "\n\n".join(tables) + "\n"


def test_same_spec_twice_is_bit_identical_and_replay_matches(tmp_path, capsys):
    spec = load_campaign_spec(_spec(runs=6))
    a = run_campaign(spec, tmp_path / "a", figures=False, progress=False, echo=None)
    b = run_campaign(spec, tmp_path / "b", figures=False, progress=False, echo=None)
    assert a.flown == b.flown == 12
    pd.testing.assert_frame_equal(_frame(a.out), _frame(b.out), check_exact=True)
    again = run_campaign(spec, tmp_path / "a", figures=False, progress=False, echo=None)
    assert again.flown == 0  # everything was stored: resumed with nothing to do
    for name in ("results.parquet", "results.csv", "summary.json"):
        assert (a.out / name).exists()
    df = pd.read_parquet(a.out / "results.parquet")
    assert len(df) == 12 and {"rmse2_pos_m", "param:mismatch.mass", "status"} <= set(df.columns)
    replay(a.out, 4, figures=False)
    text = capsys.readouterr().out
    assert text.count("replay matches the stored metrics") == 2, text
    assert (a.out / "replay-00004" / "timeseries_BSC.parquet").exists()


def test_a_different_spec_is_not_resumed_into_the_same_folder(tmp_path):
    run_campaign(load_campaign_spec(_spec(runs=2)), tmp_path / "c", figures=False,
                 progress=False, echo=None)
    with pytest.raises(q.InputError, match="holds a different campaign"):
        run_campaign(load_campaign_spec(_spec(runs=2, seed=12)), tmp_path / "c", figures=False,
                     progress=False, echo=None)


def test_campaigns_flown_together_store_what_each_stores_alone(tmp_path):
    """:func:`fly_campaigns` (a bench's rungs): a first batch holds all of the first campaign
    and half of the second, a second batch the rest; every stored result equals the
    campaign's own, and the folders resume."""
    a = load_campaign_spec(_spec(runs=3, duration=8.0))
    b = load_campaign_spec(_spec(runs=4, duration=5.0, seed=12,
                                 controllers=["RAS-BSC", "PID", "BSC"]))
    kw = {"figures": False, "progress": False, "echo": None}
    calls: list = []
    flown = fly_campaigns([(a, tmp_path / "a"), (b, tmp_path / "b")], runs_per_batch=8,
                          progress=lambda done, total: calls.append((done, total)))
    assert flown == [6, 12] and calls == [(12, 18), (18, 18)]
    for spec, name in ((a, "a"), (b, "b")):
        together = run_campaign(spec, tmp_path / name, **kw)
        assert together.flown == 0  # stored by fly_campaigns
        alone = run_campaign(spec, tmp_path / f"{name}-alone", **kw)
        pd.testing.assert_frame_equal(_frame(together.out), _frame(alone.out), check_exact=True)
    assert fly_campaigns([(a, tmp_path / "a")]) == [0]
    with pytest.raises(q.InputError, match="runs_per_batch"):
        fly_campaigns([(a, tmp_path / "a")], runs_per_batch=0)


def test_a_scenario_packed_once_serves_every_controller():
    """with_controller: the arrays a campaign shares between a scenario's controllers are what
    pack gives for each pair."""
    sc = load_scenario("f450-realistic").with_overrides({"simulation.duration": 1.0})
    first = pack(sc, "RAS-BSC")
    for c in CONTROLLER_NAMES:
        mine, theirs = with_controller(first, sc, c), pack(sc, c)
        for f in dataclasses.fields(theirs):
            np.testing.assert_array_equal(getattr(mine, f.name), getattr(theirs, f.name),
                                          err_msg=f"{c}: {f.name}")


def test_sigkill_then_resume_gives_exactly_the_uninterrupted_results(tmp_path):
    data = _spec(runs=60, controllers=("RAS-BSC", "RA-BSC"), duration=150.0)
    f = tmp_path / "spec.toml"
    f.write_text(_toml(data))
    killed = tmp_path / "killed"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "quadtrack", "campaign", str(f), "--no-figures", "--chunk", "1"]
    proc = subprocess.Popen([*cmd, "--out", str(killed)], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    db = killed / "campaign.sqlite"
    deadline = time.time() + 300
    n = 0
    while time.time() < deadline and proc.poll() is None:  # a child that died fails at once
        time.sleep(0.05)
        if db.exists():
            try:
                with sqlite3.connect(db, timeout=1) as con:
                    n = con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
            except sqlite3.OperationalError:
                continue
            if n >= 20:
                break
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert 20 <= n < 120, n  # killed midway
    resumed = subprocess.run([*cmd, "--out", str(killed)], env=env, capture_output=True,
                             text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    assert "stored" in resumed.stdout
    clean = run_campaign(load_campaign_spec(f), tmp_path / "clean", figures=False,
                         progress=False, echo=None)
    got, want = _frame(killed), _frame(clean.out)
    assert len(got) == 120 and not got.duplicated(["run", "controller"]).any()
    pd.testing.assert_frame_equal(got, want, check_exact=True)


def test_dask_local_cluster_gives_identical_metrics(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = load_campaign_spec(_spec(runs=6))
    local = run_campaign(spec, tmp_path / "local", figures=False, progress=False, echo=None)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        remote = run_campaign(spec, tmp_path / "dask", scheduler=client, runs_per_chunk=2,
                              figures=False, progress=False, echo=None)
    assert remote.flown == 12
    pd.testing.assert_frame_equal(_frame(local.out), _frame(remote.out), check_exact=True)


def test_example_campaign_and_figures(tmp_path):
    """The shipped example, shortened, end to end with its figures."""
    import tomllib
    from importlib import resources

    text = resources.files("quadtrack").joinpath("campaigns/robustness.toml").read_text()
    data = tomllib.loads(text)
    data["runs"] = 4
    data["overrides"] = {"simulation.duration": 60.0}
    res = run_campaign(load_campaign_spec(data), tmp_path / "ex", progress=False, echo=None)
    assert set(res.summary) == {"RAS-BSC", "RA-BSC", "BSC"}
    assert res.summary["RAS-BSC"]["runs"] == 4
    for name in ("campaign_errors.png", "campaign_rmse_cdf.png", "campaign_worst_runs.png"):
        assert (res.out / "figures" / name).stat().st_size > 10_000
    assert (res.out / "traces" / "run_00000_RAS-BSC.parquet").exists()


def test_auto_counts_control_periods_and_a_campaign_resumes_on_its_engine(tmp_path,
                                                                           monkeypatch, capsys):
    """``auto`` chooses by a campaign's control periods per controller (a spec alone decides
    it, not the cache); a campaign records the engine it started on and resumes on it, bit for
    bit as if it had not stopped; another engine by name is refused in one line."""
    from quadtrack.campaign import batch
    from quadtrack.campaign.runner import campaign_engine

    long = load_campaign_spec(_spec(runs=100, duration=150.0))  # 100 x 60,000 periods
    short = load_campaign_spec(_spec(runs=100, duration=10.0))  # 100 x 4,000
    assert 100 * 4000 < batch.AUTO_LANES_PERIODS <= 100 * 60000
    assert campaign_engine(long, None) == "lanes" and campaign_engine(short, None) == "scalar"
    assert campaign_engine(long, "scalar") == "scalar"
    assert main(["campaign", "--help"]) == 0  # the help states the threshold
    assert f"runs hold {batch.AUTO_LANES_PERIODS / 1e6:g} M control periods" in " ".join(
        capsys.readouterr().out.split())
    spec = load_campaign_spec(_spec(runs=2, duration=5.0))
    kw = {"figures": False, "progress": False}
    whole = run_campaign(spec, tmp_path / "whole", echo=None, engine="scalar", **kw)
    run_campaign(spec, tmp_path / "c", echo=None, engine="scalar", **kw)
    db = sqlite3.connect(tmp_path / "c" / "campaign.sqlite")
    with db:
        db.execute("DELETE FROM runs WHERE run = 1")
    db.close()
    monkeypatch.setattr(batch, "AUTO_LANES_PERIODS", 1)  # auto alone would choose lanes now
    with pytest.raises(q.InputError, match=r"--engine.*started on the scalar engine"):
        run_campaign(spec, tmp_path / "c", echo=None, engine="lanes", **kw)
    assert len(load_results(tmp_path / "c")) == 2  # nothing flown
    said: list[str] = []
    res = run_campaign(spec, tmp_path / "c", echo=said.append, **kw)
    assert res.flown == 2 and "scalar engine (the engine it started on)" in said[0]
    pd.testing.assert_frame_equal(_frame(res.out), _frame(whole.out), check_exact=True)
    # a store of an earlier version (no engine recorded): auto resumes it on the engine that
    # version's auto chose (lanes from 256 runs)
    with sqlite3.connect(tmp_path / "c" / "campaign.sqlite") as db:
        db.execute("DELETE FROM runs WHERE run = 1")
        db.execute("DELETE FROM meta WHERE key = 'engine'")
    db.close()
    said.clear()
    res = run_campaign(spec, tmp_path / "c", echo=said.append, **kw)
    assert res.flown == 2 and "scalar engine (the engine it started on)" in said[0]
    pd.testing.assert_frame_equal(_frame(res.out), _frame(whole.out), check_exact=True)
