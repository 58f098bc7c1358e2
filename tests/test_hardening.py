"""Hostile input: every bad input one clear line, bounded memory, safe names, campaigns that
always finish, signals and pipes handled. One test (or more) per class of issue 8."""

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
import pytest

import quadtrack as q
from quadtrack.campaign import load_results, run_campaign
from quadtrack.campaign.spec import load_campaign_spec
from quadtrack.cli import main
from quadtrack.errors import InputError
from quadtrack.study.outputs import folder_lock, safe_name

PY = sys.executable


def _cli(args, cwd, **kw):
    return subprocess.run([PY, "-m", "quadtrack", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=300, **kw)


def _one_line_exit_2(capsys, args):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("quadtrack: error: "), err
    return err


def _spec(tmp_path, body: str, name="c.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(body))
    return p


# 1. campaigns that always finish --------------------------------------------------------------

def test_an_invalid_draw_is_a_result_and_the_campaign_finishes(tmp_path):
    """Run 20 draws a mass u1max cannot hold: stored as invalid with the reason, the others
    fly, and a resume finds nothing left to do."""
    masses = [2.0 + 0.01 * i for i in range(24)]
    masses[20] = 3.5
    spec = _spec(tmp_path, f"""
        name = "heavy"
        controllers = ["RAS-BSC"]
        runs = 24
        [overrides]
        "simulation.duration" = 0.5
        [[parameters]]
        field = "vehicle.mass"
        distribution = "grid"
        values = {masses}
        """)
    res = run_campaign(spec, tmp_path / "out", figures=False, echo=None)
    df = res.results.set_index("run")
    assert df.loc[20, "status"] == "invalid" and (df.drop(index=20)["status"] == "ok").all()
    assert res.summary["RAS-BSC"]["invalid"] == 1 and res.summary["RAS-BSC"]["runs"] == 23
    with sqlite3.connect(tmp_path / "out" / "campaign.sqlite") as db:
        metrics = db.execute("SELECT metrics FROM runs WHERE run = 20").fetchone()[0]
    assert "cannot hold the weight" in metrics
    again = run_campaign(spec, tmp_path / "out", figures=False, echo=None)
    assert again.flown == 0


# 2. bounded memory ----------------------------------------------------------------------------

def test_a_billion_runs_start_at_once_with_bounded_memory(tmp_path):
    """``runs = 10**9``: work is generated lazily; after the first chunks are stored the
    process holds well under 500 MB (measured about 200 MB, most of it numba and numpy)."""
    spec = _spec(tmp_path, """
        name = "huge"
        controllers = ["RAS-BSC"]
        runs = 1_000_000_000
        [overrides]
        "simulation.duration" = 0.05
        [[parameters]]
        field = "mismatch.mass"
        distribution = "uniform"
        low = 0.9
        high = 1.1
        """)
    out = tmp_path / "out"
    proc = subprocess.Popen([PY, "-m", "quadtrack", "campaign", str(spec), "--out", str(out),
                             "--no-figures", "--chunk", "4"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        rows = 0
        deadline = time.monotonic() + 240
        while rows < 40 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.5)
            try:
                with sqlite3.connect(f"file:{out / 'campaign.sqlite'}?mode=ro", uri=True) as db:
                    rows = db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
            except sqlite3.Error:
                rows = 0
        assert proc.poll() is None, proc.stderr.read()
        assert rows >= 40
        rss_kb = next(int(line.split()[1]) for line in
                      Path(f"/proc/{proc.pid}/status").read_text().splitlines()
                      if line.startswith("VmRSS:"))
        assert rss_kb < 500 * 1024, rss_kb
    finally:
        proc.kill()
        proc.wait()


def test_runs_too_large_to_fit_are_refused_with_the_memory_they_need(tmp_path, capsys):
    err = _one_line_exit_2(capsys, ["reproduce", "--out", str(tmp_path / "o"),
                                    "--set", "simulation.duration=1e7"])
    assert "simulation.duration" in err and "GiB" in err
    err = _one_line_exit_2(capsys, ["reproduce", "--out", str(tmp_path / "o"),
                                    "--set", "simulation.dt=1e-9"])
    assert "GiB" in err
    err = _one_line_exit_2(capsys, ["run", "paper", "--out", str(tmp_path / "o"),
                                    "--set", "sensors.enabled=true",
                                    "--set", "sensors.gps_position.latency_s=1e7"])
    assert "sensors.gps_position.latency_s" in err
    assert not (tmp_path / "o").exists()
    spec = _spec(tmp_path, """
        runs = 2_000_000_000
        [[parameters]]
        field = "initial.position"
        distribution = "latin_hypercube"
        low = -1.0
        high = 1.0
        per_component = true
        """)
    with pytest.raises(InputError, match=r"runs = 2000000000: a latin_hypercube.*GiB"):
        load_campaign_spec(spec)


# 3. names are not paths -----------------------------------------------------------------------

@pytest.mark.parametrize("name", ["a/../../../x", "bad\x00name", "n" * 300, "..", "/etc"])
def test_a_name_never_becomes_a_path(tmp_path, monkeypatch, name):
    monkeypatch.chdir(tmp_path)
    sc = tmp_path / "s.toml"
    import json

    sc.write_text(f"name = {json.dumps(name)}\n[simulation]\nduration = 0.5\n")
    assert main(["run", str(sc), "--no-figures", "--controllers", "RAS-BSC"]) == 0
    made = [p for p in tmp_path.rglob("metrics.json")]
    assert len(made) == 1
    assert made[0].parent.parent == tmp_path / "quadtrack-results"
    assert made[0].parent.name == "run-" + safe_name(name) and len(made[0].parent.name) <= 68


# 4. no tracebacks for user errors -------------------------------------------------------------

SCENARIO_CASES = {
    "turbulence scalar": "[wind]\nturbulence = 5\n",
    "gusts scalar": "[wind]\ngusts = 5\n",
    "fault without sensor": "[sensors]\nenabled = true\n[[sensors.faults]]\nkind = 'dropout'\n"
                            "start = 1.0\nend = 2.0\n",
    "fault end a word": "[sensors]\nenabled = true\n[[sensors.faults]]\n"
                        "sensor = 'gps_position'\nkind = 'dropout'\nstart = 1.0\nend = 'soon'\n",
    "waypoints a number": "[trajectory]\nkind = 'min_snap'\nwaypoints = 5\n",
    "waypoints repeated": "[trajectory]\nkind = 'min_snap'\n"
                          "waypoints = [[0, 0, 0], [0, 0, 0], [0, 0, 0]]\n",
    "zero durations": "[trajectory]\nkind = 'min_snap'\nwaypoints = [[0, 0, 0], [1, 0, 0]]\n"
                      "durations = [0.0]\n",
    "options a number": "options = 5\n",
    "vehicle a list": "vehicle = [1, 2]\n",
    "gains wrong length": "[gains]\nk1 = [1, 2]\n",
    "controllers a number": "controllers = 5\n",
}


@pytest.mark.parametrize("case", sorted(SCENARIO_CASES))
def test_bad_scenario_files_are_one_line(tmp_path, capsys, case):
    p = tmp_path / "bad.toml"
    p.write_text(SCENARIO_CASES[case])
    err = _one_line_exit_2(capsys, ["run", str(p), "--out", str(tmp_path / "o")])
    assert str(p) in err
    assert not (tmp_path / "o").exists()


def test_a_file_that_is_not_utf8_is_one_line(tmp_path, capsys):
    p = tmp_path / "latin1.toml"
    p.write_bytes("name = 'caf\xe9'\n".encode("latin-1"))
    err = _one_line_exit_2(capsys, ["run", str(p), "--out", str(tmp_path / "o")])
    assert "UTF-8" in err
    c = tmp_path / "c.toml"
    c.write_bytes(b"name = '\xff'\n")
    err = _one_line_exit_2(capsys, ["campaign", str(c), "--out", str(tmp_path / "o")])
    assert "UTF-8" in err


CAMPAIGN_CASES = {
    "controllers = 5": "controllers = 5\n",
    "scenario = 5": "scenario = 5\n",
    "traces = 5": "traces = 5\n",
    "index out of range": "[[parameters]]\nfield = 'initial.position[7]'\n"
                          "distribution = 'uniform'\nlow = 0.0\nhigh = 1.0\n",
    "choice of strings": "[[parameters]]\nfield = 'vehicle.mass'\ndistribution = 'choice'\n"
                         "values = ['a', 'b']\n",
    "parameters a table": "[parameters]\nfield = 'vehicle.mass'\n",
    "values not a list": "[[parameters]]\nfield = 'vehicle.mass'\ndistribution = 'choice'\n"
                         "values = 3\n",
}


@pytest.mark.parametrize("case", sorted(CAMPAIGN_CASES))
def test_bad_campaign_specs_are_one_line(tmp_path, capsys, case):
    p = tmp_path / "bad.toml"
    p.write_text(CAMPAIGN_CASES[case])
    _one_line_exit_2(capsys, ["campaign", str(p), "--out", str(tmp_path / "o")])
    assert not (tmp_path / "o").exists()


def test_a_corrupt_store_is_one_line(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "campaign.sqlite").write_bytes(b"this is not a database" * 100)
    err = _one_line_exit_2(capsys, ["campaign", "robustness", "--out", str(out)])
    assert "campaign.sqlite" in err
    _one_line_exit_2(capsys, ["replay", str(out), "0"])
    with pytest.raises(InputError, match="cannot be read"):
        load_results(out)


# 5. concurrency, signals, pipes, read-only stores ---------------------------------------------

def test_a_full_disk_is_one_line_and_the_campaign_resumes(tmp_path, monkeypatch, capsys):
    """An insert that fails (here: SQLite's 'database or disk is full', forced) stops the
    campaign with one line; what was stored stays, and the next start goes on from there."""
    from quadtrack.campaign import store as store_mod

    spec = _spec(tmp_path, """
        controllers = ["RAS-BSC"]
        runs = 4
        [overrides]
        "simulation.duration" = 0.5
        """)
    real_connect = sqlite3.connect
    inserts = {"n": 0}

    class FillingDisk:
        """A connection whose second insert of results finds the disk full."""

        def __init__(self, db):
            self._db = db

        def executemany(self, sql, rows):
            if sql.startswith("INSERT INTO runs"):
                inserts["n"] += 1
                if inserts["n"] == 2:
                    raise sqlite3.OperationalError("database or disk is full")
            return self._db.executemany(sql, rows)

        def __enter__(self):
            return self._db.__enter__()

        def __exit__(self, *exc):
            return self._db.__exit__(*exc)

        def __getattr__(self, name):
            return getattr(self._db, name)

    monkeypatch.setattr(store_mod.sqlite3, "connect",
                        lambda *a, **k: FillingDisk(real_connect(*a, **k)))
    assert main(["campaign", str(spec), "--out", str(tmp_path / "o"), "--chunk", "2",
                 "--no-figures"]) == 2
    last = capsys.readouterr().err.splitlines()[-1]  # after the progress lines
    assert last.startswith("quadtrack: error: --out") and "disk is full" in last
    monkeypatch.setattr(store_mod.sqlite3, "connect", real_connect)
    assert run_campaign(spec, tmp_path / "o", figures=False, echo=None).flown == 2


def test_a_second_campaign_on_the_same_folder_is_refused(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    with folder_lock(out, "campaign"), pytest.raises(InputError, match="in use by another"):
        run_campaign("robustness", out, echo=None)


def test_sigterm_leaves_no_staging_folder_and_stale_ones_are_removed(tmp_path):
    stale = tmp_path / ".quadtrack-staging-999999999-abc"
    stale.mkdir()
    (stale / "big.csv").write_text("x")
    proc = subprocess.Popen([PY, "-m", "quadtrack", "run", "paper", "--format", "csv",
                             "--no-figures", "--out", str(tmp_path / "o")], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    live = []
    while not live and time.monotonic() < deadline and proc.poll() is None:
        live = [p for p in tmp_path.glob(".quadtrack-staging-*") if p != stale]
        time.sleep(0.05)
    assert live, "the run never staged its output"
    assert not stale.exists()  # removed at start: its process is gone
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) == 130
    assert "interrupted" in proc.stderr.read()
    assert not list(tmp_path.glob(".quadtrack-staging-*"))


def test_piping_into_head_keeps_the_files(tmp_path):
    out = tmp_path / "o"
    cmd = (f"{PY} -m quadtrack reproduce --no-figures --out {out} "
           "--set simulation.duration=2 | head -1")
    r = subprocess.run(["bash", "-o", "pipefail", "-c", cmd], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert r.stdout.startswith("quadtrack reproduce")
    assert (out / "metrics.json").exists() and (out / "timeseries_BSC.parquet").exists()


def test_a_finished_campaign_is_readable_from_a_read_only_folder(tmp_path):
    spec = _spec(tmp_path, """
        controllers = ["RAS-BSC"]
        runs = 2
        [overrides]
        "simulation.duration" = 0.5
        """)
    out = tmp_path / "o"
    run_campaign(spec, out, figures=False, echo=None)
    assert not (out / "campaign.sqlite-wal").exists()
    with sqlite3.connect(out / "campaign.sqlite") as db:
        assert db.execute("PRAGMA journal_mode").fetchone()[0] == "delete"
    os.chmod(out, 0o555)
    try:
        if os.access(out, os.W_OK):  # root ignores permissions: nothing more to prove
            return
        assert len(load_results(out)) == 2
    finally:
        os.chmod(out, 0o755)


# 6. numbers that mislead ----------------------------------------------------------------------

def test_chunk_must_be_positive(capsys, tmp_path):
    for bad in ("-1", "0"):
        err = _one_line_exit_2(capsys, ["campaign", "robustness", "--chunk", bad,
                                        "--out", str(tmp_path / "o")])
        assert "--chunk" in err
    assert not (tmp_path / "o").exists()


def test_metrics_are_at_the_control_rate_whatever_is_recorded():
    sc = q.paper_scenario().with_overrides({"simulation.duration": 10.0})
    full = q.run_metrics(q.simulate(sc, "RA-BSC"))
    thin = q.run_metrics(q.simulate(sc.with_overrides({"simulation.record_every": 40}),
                                    "RA-BSC"))
    assert full["saturated_fraction"]["u1"] > 0
    assert thin["saturated_fraction"] == pytest.approx(full["saturated_fraction"], rel=1e-12)
    assert thin["rmse"] == pytest.approx(full["rmse"], rel=1e-12)


def test_a_short_flight_says_why_its_stage_metrics_are_missing(capsys, tmp_path):
    assert main(["run", "paper", "--no-figures", "--controllers", "BSC", "--out",
                 str(tmp_path / "o"), "--set", "simulation.duration=5"]) == 0
    out = capsys.readouterr().out
    assert "note: stage 2 window 50-150 s not reached" in out
    # and a run says how its observer and filters start (the paper's scenario: from zero)
    assert "start-up: observer from zero, filters from zero (options: preset 'matched')" in out
    m = q.run_metrics(q.simulate(q.paper_scenario().with_overrides(
        {"simulation.duration": 5.0}), "BSC"))
    assert m["status"] == "ok" and len(m["notes"]) == 2


def test_an_output_folder_never_keeps_stale_files(tmp_path, capsys):
    out = tmp_path / "o"
    base = ["run", "paper", "--no-figures", "--out", str(out), "--set", "simulation.duration=1"]
    assert main([*base, "--controllers", "BSC"]) == 0
    assert (out / "timeseries_BSC.parquet").exists()
    assert main([*base, "--controllers", "RAS-BSC"]) == 0
    assert not (out / "timeseries_BSC.parquet").exists()  # the earlier result is replaced
    assert (out / "timeseries_RAS-BSC.parquet").exists()
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    capsys.readouterr()
    _one_line_exit_2(capsys, ["run", "paper", "--out", str(foreign)])
    assert main(["run", "paper", "--no-figures", "--out", str(foreign), "--overwrite",
                 "--set", "simulation.duration=1"]) == 0
    assert (foreign / "notes.txt").read_text() == "keep me"


# 7. ground ------------------------------------------------------------------------------------

def test_the_realistic_f450_cannot_fly_through_the_ground():
    from quadtrack.scenario import load_scenario

    sc = load_scenario("f450-realistic")
    assert sc.plant.ground == 0.0
    ok = q.simulate(sc.with_overrides({"simulation.duration": 20.0}), "RAS-BSC")
    assert ok.ok and ok["z"].min() >= 0.0  # it starts resting on the ground
    # BSC sinks; with the thrust projected on its body axis it takes off first and hits the
    # ground later (measured: impact at 129.8 s; with "vertical" it never lifts off)
    r = q.simulate(sc.with_overrides({"control.thrust": "projected"}), "BSC")
    assert r.status == "crashed" and "ground" in r.message
    assert r["z"].min() >= 0.0 and np.all(np.isfinite(r.data))


# 9. help that helps ---------------------------------------------------------------------------

def test_help_says_where_things_are(capsys):
    for args, needle in ((["run", "--help"], "quadtrack scenario show"),
                         (["reproduce", "--help"], "{matched,flight,literal}"),
                         (["run", "--help"], "{parquet,csv}"),
                         (["campaign", "--help"], "[[parameters]]"),
                         (["replay", "--help"], "replay-00017")):
        assert main(args) == 0
        assert needle in " ".join(capsys.readouterr().out.split()), (args, needle)


def test_scenario_show_prints_a_loadable_full_toml(capsys, tmp_path):
    import tomllib

    assert main(["scenario", "show", "f450-realistic"]) == 0
    text = capsys.readouterr().out
    assert "[plant]" in text and "ground = 0.0" in text
    from quadtrack.scenario import load_scenario

    assert q.Scenario.from_dict(tomllib.loads(text)) == load_scenario("f450-realistic")


def test_a_campaign_of_short_flights_says_why_stage_2_is_missing(tmp_path):
    from quadtrack.campaign.summary import format_summary

    spec = _spec(tmp_path, """
        controllers = ["SE3", "PID", "ADRC"]
        runs = 2
        [overrides]
        "simulation.duration" = 1.0
        """)
    res = run_campaign(spec, tmp_path / "o", figures=False, echo=None)
    assert (res.results["status"] == "ok").all()  # mixed controllers batch together
    assert "no flight reached the end of the stage-2 window" in format_summary(res.summary)


@pytest.mark.parametrize("var, value, cmd", [
    ("QUADTRACK_ENGINE", "vector", ["bench", "--suite", "quick"]),
    ("QUADTRACK_ENGINE", "lane", ["tune", "PID", "--trials", "2"]),
    ("QUADTRACK_ENGINE", "gpu", ["campaign", "robustness"]),
])
def test_a_bad_engine_from_the_environment_is_one_line_and_writes_nothing(
        tmp_path, capsys, monkeypatch, var, value, cmd):
    monkeypatch.setenv(var, value)
    out = tmp_path / "o"
    err = _one_line_exit_2(capsys, [*cmd, "--out", str(out)])
    assert f"${var} = {value!r}" in err and "auto, lanes, scalar" in err
    assert not out.exists()


def test_a_bad_lane_count_is_one_line(monkeypatch):
    from quadtrack.lanes.engine import default_lanes, vector_doubles

    narrow = max(4, vector_doubles())
    assert default_lanes() == narrow
    # a cache line of doubles once every thread gets a block of 8, one register below that
    assert default_lanes(16, threads=2) == 8 and default_lanes(15, threads=2) == narrow
    assert default_lanes(8, threads=1) == 8 and default_lanes(4, threads=1) == narrow
    monkeypatch.setenv("QUADTRACK_LANES", "8")
    assert default_lanes() == 8
    monkeypatch.setenv("QUADTRACK_LANES", "12")
    with pytest.raises(q.InputError, match=r"\$QUADTRACK_LANES = '12': must be one of 2, 4, 8"):
        default_lanes()


def test_sigterm_during_a_first_compile_ends_the_process(tmp_path):
    """The signal lands in numba's compiler, which may swallow the exception it raises: the
    process still ends (at once, or after its grace period) and leaves no stage."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cold-cache")}  # a first run
    proc = subprocess.Popen([PY, "-m", "quadtrack", "run", "paper", "--no-figures", "--out",
                             str(tmp_path / "o")], cwd=tmp_path, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    seen = []
    for line in proc.stdout:  # until it says it compiles
        seen.append(line)
        if "compiling" in line:
            break
    assert any("compiling" in ln for ln in seen), seen
    time.sleep(1.0)  # inside the compile
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=120) in (130, 143)
    assert not list(tmp_path.glob(".quadtrack-staging-*"))
