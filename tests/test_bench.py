"""quadtrack bench: suites load and refuse bad input, a bench is bit-identical on a second call
and after a kill, the intervals cover the truth, and failures are failures."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from quadtrack.bench import load_suite, run_bench
from quadtrack.bench.report import summarize_runs
from quadtrack.bench.stats import bootstrap_ci, cvar, wilson
from quadtrack.errors import InputError

SMALL = textwrap.dedent("""
    name = "small"
    version = "test"
    seeds = 2
    seed = 7
    reference = "RAS-BSC"

    [[families]]
    name = "steps"
    axis = "step [m]"
    scenario = "f450-bench"
    parameters = [{ field = "sensors.seed", distribution = "seed" }]
    [families.overrides]
    "simulation.duration" = 2.0
    "metrics.stage1" = [0.0, 2.0]
    "metrics.stage2" = [0.0, 2.0]
    [[families.rungs]]
    x = 1.0
    overrides = { "trajectory.offset" = [1.0, 0.0, 2.0] }
    [[families.rungs]]
    x = 2.0
    overrides = { "trajectory.offset" = [2.0, 0.0, 2.0] }

    [[families]]
    name = "circle"
    axis = "peak speed [m/s]"
    scenario = "f450-bench"
    parameters = [{ field = "sensors.seed", distribution = "seed" }]
    [families.overrides]
    "simulation.duration" = 2.0
    "metrics.stage1" = [0.0, 2.0]
    "metrics.stage2" = [1.0, 2.0]
    [[families.rungs]]
    x = 2.0
    [families.rungs.overrides]
    "trajectory" = { kind = "circle", radius = 5.0, period = 15.7 }
    "initial.position" = [5.0, 0.0, 2.0]
""")


def _suite_file(tmp_path: Path) -> Path:
    p = tmp_path / "small.toml"
    p.write_text(SMALL)
    return p


def _deterministic(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=[c for c in df.columns if c == "wall_time_s"])


def test_the_shipped_suites_load():
    for name, rungs in (("quick", 16), ("standard", 40)):
        s = load_suite(name)
        assert len(s.rungs) == rungs and s.reference == "RAS-BSC"
        assert len({r.spec.seed for r in s.rungs}) == rungs  # each rung its own draws


@pytest.mark.parametrize("edit, field", [
    (("seeds = 2", "seeds = 0"), "seeds"),
    (('reference = "RAS-BSC"', 'reference = "LQR"'), "reference"),
    (("x = 2.0\noverrides = { \"trajectory.offset\"",
      "x = 2.0\ncolour = 1\noverrides = { \"trajectory.offset\""),
     "families[0].rungs[1].colour"),
    (('"trajectory.offset" = [2.0, 0.0, 2.0]', '"trajectory.offset" = [2.0, 0.0]'),
     "families[0].rungs[1].overrides.trajectory.offset"),
])
def test_a_bad_suite_is_one_error_naming_the_field(tmp_path, edit, field):
    p = tmp_path / "bad.toml"
    p.write_text(SMALL.replace(*edit))
    with pytest.raises(InputError) as err:
        load_suite(p)
    assert err.value.field == field, str(err.value)


def test_a_second_call_flies_nothing_and_gives_the_same_numbers(tmp_path):
    suite = load_suite(_suite_file(tmp_path), controllers=["RAS-BSC", "PID"])
    a = run_bench(suite, tmp_path / "out", figures=True, echo=None)
    assert a.flown == 3 * 2 * 2
    assert {p.name for p in (tmp_path / "out").iterdir()} >= {
        "leaderboard.md", "leaderboard.csv", "summary.csv", "results.parquet", "bench.json",
        "figures"}
    assert (tmp_path / "out" / "figures" / "ladders.png").stat().st_size > 10_000
    b = run_bench(suite, tmp_path / "out", figures=False, echo=None)
    assert b.flown == 0
    pd.testing.assert_frame_equal(a.summary, b.summary)
    pd.testing.assert_frame_equal(_deterministic(a.runs), _deterministic(b.runs))
    board = a.leaderboard.set_index("controller")
    assert board.loc["RAS-BSC", "score"] == 1.0  # the reference


def test_a_killed_bench_resumes_to_identical_numbers(tmp_path):
    suite_file = _suite_file(tmp_path)
    ref = run_bench(load_suite(suite_file, controllers=["RAS-BSC", "PID"]), tmp_path / "ref",
                    figures=False, echo=None)
    out = tmp_path / "killed"
    code = ("import sys; from quadtrack.bench import load_suite, run_bench; "
            "run_bench(load_suite(sys.argv[1], controllers=['RAS-BSC', 'PID']), sys.argv[2], "
            "figures=False, echo=None, runs_per_batch=2)")
    proc = subprocess.Popen([sys.executable, "-c", code, str(suite_file), str(out)],
                            env={**os.environ, "PYTHONHASHSEED": "0"})
    first = out / "rungs" / "steps-1" / "campaign.sqlite"  # a first batch is stored

    def stored() -> int:
        try:
            with sqlite3.connect(f"{first.resolve().as_uri()}?mode=ro", uri=True) as db:
                return db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        except sqlite3.Error:
            return 0

    t0 = time.time()  # a cold start on a loaded machine loads (or compiles) the kernels first
    while not stored() and proc.poll() is None and time.time() - t0 < 900:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert stored(), "the bench stored no batch before it was killed"
    assert not (out / "leaderboard.md").exists()  # killed before the end
    res = run_bench(load_suite(suite_file, controllers=["RAS-BSC", "PID"]), out,
                    figures=False, echo=None)
    assert res.flown < ref.flown  # something was kept
    pd.testing.assert_frame_equal(res.summary, ref.summary)


def test_bootstrap_intervals_cover_the_mean_of_a_known_distribution():
    rng = np.random.default_rng(0)
    hits, reps = 0, 300
    for i in range(reps):
        x = rng.lognormal(mean=0.0, sigma=0.5, size=30)  # skewed, like RMSE over seeds
        _, lo, hi = bootstrap_ci(x, seed=i)
        hits += lo <= np.exp(0.125) <= hi  # the true mean exp(sigma^2 / 2)
    assert 0.88 <= hits / reps <= 0.99, hits / reps  # nominal 0.95; binomial sd 0.013


def test_wilson_intervals_cover_a_known_failure_rate():
    rng = np.random.default_rng(1)
    p, n, reps = 0.2, 20, 400
    hits = sum(lo <= p <= hi for lo, hi in
               (wilson(int(k), n)[1:] for k in rng.binomial(n, p, size=reps)))
    assert 0.9 <= hits / reps <= 0.99
    assert wilson(0, 10)[1] == 0.0 and wilson(0, 10)[2] > 0.0  # not degenerate at zero


def test_cvar_is_the_mean_of_the_worst_tenth():
    assert cvar(np.arange(1.0, 21.0)) == pytest.approx(19.5)
    assert cvar([3.0]) == 3.0 and np.isnan(cvar([]))


def test_a_run_that_loses_track_is_a_failure(tmp_path):
    suite = load_suite(_suite_file(tmp_path), controllers=["RAS-BSC", "PID"])
    rows = []
    for rung in suite.rungs:
        for c in ("RAS-BSC", "PID"):
            for run in range(2):
                far = c == "PID" and rung.family == "circle"
                rows.append({"family": rung.family, "rung": rung.index, "controller": c,
                             "run": run, "status": "ok", "rmse2_pos_m": 4.0 if far else 0.1,
                             "max2_pos_m": 5.0 if far else 0.2, "rmse2_heading_deg": 0.1,
                             "conv_x_s": 1.0, "sat_u1": 0.0, "sat_u2": 0.0, "sat_u3": 0.0,
                             "sat_u4": 0.0, "effort_u1_N2s": 1.0})
    rows[0].update(status="crashed", reason="tilt")  # steps-0, RAS-BSC, run 0
    s = summarize_runs(pd.DataFrame(rows), suite).set_index(["family", "rung", "controller"])
    assert s.loc[("steps", 0, "RAS-BSC"), "reasons"] == "crashed (tilt) 1"
    pid = s.loc[("circle", 0, "PID")]
    assert pid["failures"] == 2 and pid["reasons"] == "lost track 2"
    assert pid["penalised_m"] == pid["cap_m"] == 1.0  # a failure counts as the rung's cap
    assert s.loc[("circle", 0, "RAS-BSC"), "failures"] == 0


class _Hold:
    """A user's controller in plain Python: the engine's own RAS-BSC through FlightController."""

    def __init__(self, sc):
        import quadtrack as q
        from quadtrack.actuation.saturation import rotor_input_box

        self.fc = q.FlightController("RAS-BSC", vehicle=sc.model, gains=sc.gains, eso=sc.eso,
                                     options=sc.options, dt=sc.simulation.dt, control=sc.control,
                                     input_limits=rotor_input_box(sc.actuation.f_max))

    def step(self, t, position, attitude, reference, **kw):
        return self.fc.step(t, position, attitude, reference)

    def apply(self, u_applied):
        self.fc.apply(u_applied)


def test_a_python_controller_is_benchmarked_and_marked(tmp_path):
    suite = load_suite(_suite_file(tmp_path), controllers=["RAS-BSC"])
    res = run_bench(suite, tmp_path / "out", python_controllers={"mine": _Hold}, figures=False,
                    echo=None)
    board = res.leaderboard.set_index("controller")
    assert "mine (Python)" in board.index
    # the engine's RAS-BSC flown from Python: the same flights, hence the same score (up to the
    # rounding of trace metrics against the loop's streamed ones, measured 2e-16)
    assert board.loc["RAS-BSC", "score"] == 1.0
    assert board.loc["mine (Python)", "score"] == pytest.approx(1.0, rel=1e-12)
    text = (tmp_path / "out" / "leaderboard.md").read_text()
    assert "mine (Python)" in text
    again = run_bench(suite, tmp_path / "out", python_controllers={"mine": _Hold},
                      figures=False, echo=None)
    pd.testing.assert_frame_equal(res.summary, again.summary)


def test_a_bench_on_a_dask_cluster_gives_the_same_numbers(tmp_path):
    distributed = pytest.importorskip("distributed")
    suite = load_suite(_suite_file(tmp_path), controllers=["RAS-BSC", "PID"])
    local = run_bench(suite, tmp_path / "local", figures=False, echo=None)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        remote = run_bench(suite, tmp_path / "dask", scheduler=client, figures=False, echo=None)
    assert remote.flown == local.flown == 12
    pd.testing.assert_frame_equal(local.summary, remote.summary)


def test_a_bench_on_the_lane_engine_gives_the_same_numbers_to_rounding(tmp_path):
    suite = load_suite(_suite_file(tmp_path), controllers=["RAS-BSC", "PID"])
    a = run_bench(suite, tmp_path / "scalar", figures=False, engine="scalar", echo=None)
    b = run_bench(suite, tmp_path / "lanes", figures=False, engine="lanes", echo=None)
    assert a.flown == b.flown == 12
    ra, rb = _deterministic(a.runs), _deterministic(b.runs)
    assert ra["status"].tolist() == rb["status"].tolist()
    num = [c for c in ra.columns if pd.api.types.is_float_dtype(ra[c])]
    pd.testing.assert_frame_equal(ra[num], rb[num], rtol=1e-9, atol=1e-12)
    assert a.leaderboard["controller"].tolist() == b.leaderboard["controller"].tolist()
