"""The workflows between commands (issue 29): a stored result is never re-read for a run it
does not describe, a status says whether the run flew, outputs replace and never mix, the
tune -> bench path has folders that cannot collide, and the polish items."""

from __future__ import annotations

import sqlite3
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

import quadtrack as q
from quadtrack.bench import load_suite, run_bench
from quadtrack.bench.runner import default_folder, make_controller, python_digest
from quadtrack.campaign import load_campaign_spec, run_campaign
from quadtrack.campaign.store import ResultStore, code_digest
from quadtrack.cli import main
from quadtrack.scenario import load_scenario
from quadtrack.sim.status import flight_status

TINY = textwrap.dedent("""
    name = "tiny"
    version = "test"
    seeds = 1
    seed = 3
    reference = "RAS-BSC"

    [[families]]
    name = "hover"
    axis = "offset [m]"
    scenario = "f450-bench"
    [families.overrides]
    "simulation.duration" = 1.0
    "metrics.stage1" = [0.0, 1.0]
    "metrics.stage2" = [0.5, 1.0]
    [[families.rungs]]
    x = 1.0
    overrides = { "trajectory.offset" = [0.5, 0.0, 2.0] }
""")

# a Python controller in its own module, as a user writes it: a PD on the true state
PD_MODULE = textwrap.dedent("""
    import numpy as np
    import quadtrack as qt

    KP = {kp}

    class PD:
        def __init__(self, vehicle=qt.PAPER_VEHICLE):
            self.v = vehicle

        def reset(self):
            self.p = None

        def step(self, t, position, attitude, reference, *, velocity=None, angular_rate=None):
            if position is not None:
                self.p = np.asarray(position, dtype=float)
            p = self.p if self.p is not None else np.asarray(reference["position"])
            a = KP * (np.asarray(reference["position"]) - p) - 1.6 * np.asarray(velocity)
            v = self.v
            att = np.array([-a[1] / v.gravity, a[0] / v.gravity, reference["heading"]])
            acc = 25.0 * (att - np.asarray(attitude)) - 10.0 * np.asarray(angular_rate)
            J, l, cd = np.array(v.inertia), v.arm_length, v.yaw_moment_coefficient
            return [v.mass * (v.gravity + a[2]), J[0] * acc[0] / l, J[1] * acc[1] / l,
                    J[2] * acc[2] / cd]

        def apply(self, u):
            pass

    def make(scenario):
        return PD(scenario.model)
""")


def _suite(tmp_path: Path) -> Path:
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    return p


# 1. stored results are keyed on everything that decides them ---------------------------------

def test_a_changed_python_controller_is_flown_again_never_re_read(tmp_path, monkeypatch):
    """The friction: cutting a Python controller's gain five-fold printed the identical row
    and '0 runs flown'."""
    import importlib
    import sys

    monkeypatch.syspath_prepend(str(tmp_path))
    mod = tmp_path / "wf_pd.py"
    suite = load_suite(_suite(tmp_path), controllers=["RAS-BSC"])

    def bench(kp):
        mod.write_text(PD_MODULE.format(kp=kp))
        sys.modules.pop("wf_pd", None)
        importlib.invalidate_caches()
        m = importlib.import_module("wf_pd")
        return run_bench(suite, tmp_path / "out", python_controllers={"pd": m.make},
                         figures=False, echo=None)

    a = bench(1.0)
    again = bench(1.0)  # nothing changed: re-read
    b = bench(0.2)  # five-fold weaker: flown again, and the row changes
    pick = "controller == 'pd (Python)'"
    ra, rb = (r.runs.query(pick)["rmse2_pos_m"].iloc[0] for r in (a, b))
    assert again.runs.query(pick)["rmse2_pos_m"].iloc[0] == ra
    assert ra != rb
    stored = list((tmp_path / "out" / "rungs" / "hover-0").glob("python-pd*.parquet"))
    assert len(stored) == 1  # the other version's results are gone


def test_python_digest_covers_the_factory_and_its_arguments(tmp_path, monkeypatch):
    import functools
    import importlib

    monkeypatch.syspath_prepend(str(tmp_path))
    (tmp_path / "wf_pd2.py").write_text(PD_MODULE.format(kp=1.0)
                                        + "\ndef made(scenario, kp=1.0):\n    return PD()\n")
    m = importlib.import_module("wf_pd2")
    d = {python_digest(m.make), python_digest(functools.partial(m.made, kp=1.0)),
         python_digest(functools.partial(m.made, kp=2.0))}
    assert len(d) == 3 and None not in d
    # a factory with no argument (a class) is called without one
    assert isinstance(make_controller(m.PD, None), m.PD)


def test_a_store_flown_by_other_code_is_refused_in_one_line_or_replaced(tmp_path):
    spec = load_campaign_spec({"name": "c", "scenario": "paper", "controllers": ["BSC"],
                               "runs": 1, "overrides": {"simulation.duration": 0.5}})
    run_campaign(spec, tmp_path / "c", figures=False, progress=False, echo=None)
    db = tmp_path / "c" / "campaign.sqlite"
    with sqlite3.connect(db) as con:  # as an older quadtrack would have left it
        con.execute("UPDATE meta SET value = '0000000000000000' WHERE key = 'code'")
    with pytest.raises(q.InputError, match="other quadtrack code") as err:
        run_campaign(spec, tmp_path / "c", figures=False, progress=False, echo=None)
    assert "\n" not in str(err.value) and code_digest() in str(err.value)
    store = ResultStore(db, spec, stale="replace")
    assert store.replaced and "other quadtrack code" in store.replaced
    assert store.done() == set()
    store.close()
    res = run_campaign(spec, tmp_path / "c", figures=False, progress=False, echo=None)
    assert res.flown == 1


# 2. a status says whether the run flew -------------------------------------------------------

def test_flight_status_names_the_error_axis_and_limit():
    st, msg = flight_status("ok", {"x_m": 0.4, "y_m": 7.25, "z_m": 1.0}, 3.0)
    assert st == "lost_track" and "7.25 m in y" in msg and "lost_track_m = 3 m" in msg
    assert flight_status("ok", {"x_m": 0.4, "y_m": 0.5, "z_m": float("nan")}, 3.0) == ("ok", None)
    assert flight_status("crashed", {"x_m": 90.0}, 3.0) == ("crashed", None)


def test_bsc_that_never_lifts_off_is_lost_track_not_ok():
    """The friction: on the F450, BSC was 'ok' with 39 m peak-to-peak and never lifted off."""
    sc = load_scenario("f450-realistic").with_overrides({"simulation.duration": 60.0,
                                                         "metrics.stage1": [0.0, 20.0],
                                                         "metrics.stage2": [20.0, 60.0]})
    r = q.simulate(sc, "BSC")
    assert r.status == "lost_track", r.message
    assert "lost track" in r.message and not r.ok
    m = q.run_metrics(r)
    assert m["status"] == "lost_track" and np.isfinite(m["rmse_stage2"]["x_m"])
    assert q.simulate(sc, "RAS-BSC").status == "ok"


def test_the_paper_plant_has_a_tilt_check_and_a_box_that_fit_its_study():
    sc = q.Scenario()
    assert sc.plant.crash_tilt_deg == 135.0 and sc.plant.box_max == (100.0, 100.0, 100.0)
    # the literal preset loses y and leaves the box before the 10 km state bound
    lit = q.Scenario.from_dict({"options": {"preset": "literal"}})
    r = q.simulate(lit, "BSC")
    assert r.status in ("crashed", "diverged") and r.t_end < 150.0, r.message


def test_a_campaign_counts_lost_track_as_failed_and_keeps_its_errors(tmp_path):
    spec = load_campaign_spec({
        "name": "lt", "scenario": "f450-realistic", "controllers": ["RAS-BSC", "BSC"],
        "runs": 2, "overrides": {"simulation.duration": 40.0, "metrics.stage1": [0.0, 20.0],
                                 "metrics.stage2": [20.0, 40.0]}})
    res = run_campaign(spec, tmp_path / "c", figures=False, progress=False, echo=None)
    s = res.summary
    assert s["BSC"]["failed_status"] == {"lost_track": 2}
    assert s["BSC"]["failure_rate"] == 1.0 and np.isfinite(s["BSC"]["rmse2_pos_m"]["mean"])
    assert s["RAS-BSC"]["failed"] == 0
    from quadtrack.campaign.summary import format_summary

    assert "failed: BSC 2 lost track" in format_summary(s)


def test_stage_notes_say_a_run_stopped_inside_the_window():
    from quadtrack.analysis.report import window_notes

    ms = q.Scenario().metrics
    (note,) = window_notes(ms, 98.0, "diverged")[-1:]
    assert "cut short: the run stopped (diverged) at 98 s" in note
    assert "not flown" in window_notes(ms, 10.0, "crashed")[-1]
    assert "the flight ends" in window_notes(ms, 120.0, "ok")[0]


# 4. tune -> bench: folders named by what they hold; hand against tuned in one table --------

def test_default_bench_folders_are_named_by_what_they_hold():
    quick = load_suite("quick")
    names = {default_folder(quick),
             default_folder(load_suite("quick", controllers=["PID"]),
                            variants=["PID [tuned-PID]"]),
             default_folder(load_suite("quick", controllers=["PID"])),
             default_folder(load_suite("quick", seeds=1)),
             default_folder(quick, python=["mine"])}
    assert len(names) == 5
    assert default_folder(quick) == "bench-quick"
    assert default_folder(load_suite("standard", seeds=10)) == "bench-standard"  # its own


def test_a_campaign_with_gains_files_has_a_folder_of_its_own():
    """``campaign --gains FILE`` flies other gains than the campaign without: its default folder
    carries the files' stems, so it never meets (and is never refused by) the one without."""
    from quadtrack.campaign.runner import default_folder as campaign_folder
    from quadtrack.campaign.spec import campaign_path, load_campaign_spec

    spec = load_campaign_spec(campaign_path("robustness"))
    assert campaign_folder(spec) == "campaign-robustness"
    assert campaign_folder(spec, runs=3, gains=["tuned-RAS-BSC"]) == \
        "campaign-robustness-3runs-tuned-RAS-BSC"


def test_bench_gains_ranks_hand_against_tuned(tmp_path, capsys, monkeypatch):
    from quadtrack.control.gainsfile import TunedGains, write_gains_file
    from quadtrack.control.pid import PIDGains

    monkeypatch.chdir(tmp_path)
    import dataclasses

    import pandas as pd

    g = PIDGains()
    tuned = TunedGains("PID", dataclasses.replace(g, kp=tuple(1.3 * np.asarray(g.kp))))
    write_gains_file(tmp_path / "tuned-PID.toml", tuned)
    _suite(tmp_path)
    code = main(["bench", "--suite", "tiny.toml", "--controllers", "RAS-BSC,PID",
                 "--gains", "tuned-PID.toml", "--no-figures"])
    assert code == 0
    out = capsys.readouterr().out
    assert "PID [tuned-PID]" in out
    folder = tmp_path / "quadtrack-results" / "bench-tiny-RAS-BSC-PID-PID-tuned-PID"
    board = pd.read_csv(folder / "leaderboard.csv").set_index("controller")
    assert set(board.index) == {"RAS-BSC", "PID", "PID [tuned-PID]"}
    assert board.loc["PID", "score"] != board.loc["PID [tuned-PID]", "score"]
    # a second gains file with the same stem is one line, exit 2
    (tmp_path / "b").mkdir()
    write_gains_file(tmp_path / "b" / "tuned-PID.toml", tuned)
    assert main(["bench", "--suite", "tiny.toml", "--gains", "tuned-PID.toml",
                 "--gains", "b/tuned-PID.toml"]) == 2
    assert "--gains" in capsys.readouterr().err


# 5. outputs replace, never mix ------------------------------------------------------------

def test_a_rerun_removes_the_earlier_page(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["run", "paper", "--controllers", "BSC", "--set", "simulation.duration=2",
            "--no-figures", "--out", str(out)]
    assert main([*args, "--html"]) == 0
    assert (out / "report.html").exists()
    assert main(args) == 0
    assert not (out / "report.html").exists()  # it drew the earlier result


def test_a_campaign_rerun_removes_the_earlier_figures_and_page(tmp_path):
    spec = load_campaign_spec({"name": "c", "scenario": "paper", "controllers": ["BSC"],
                               "runs": 1, "overrides": {"simulation.duration": 0.5}})
    folder = tmp_path / "c"
    run_campaign(spec, folder, figures=False, progress=False, echo=None)
    (folder / "figures").mkdir()
    (folder / "figures" / "campaign_errors.png").write_bytes(b"old")
    (folder / "report.html").write_text("old")
    run_campaign(spec, folder, figures=False, progress=False, echo=None)
    assert not (folder / "figures").exists() and not (folder / "report.html").exists()


# 7. notes where a field does nothing; no warning from the README's API examples -------------

def test_wind_on_the_paper_plant_is_said_to_act_only_through_its_damping(tmp_path, capsys):
    sc = q.Scenario().with_overrides({"wind.constant": [4.0, 0.0, 0.0]})
    (note,) = sc.inert_fields()
    assert "translational_damping" in note and "rigid_body" in note
    assert load_scenario("f450-realistic").inert_fields() == []
    assert main(["run", "paper", "--controllers", "BSC", "--set", "simulation.duration=1",
                 "--set", "wind.constant=[4,0,0]", "--no-figures", "--out",
                 str(tmp_path / "w")]) == 0
    assert "note: wind acts on the paper plant" in capsys.readouterr().err


def test_a_missing_gains_file_from_the_api_names_the_argument_not_a_flag():
    with pytest.raises(q.InputError) as err:
        q.FlightController("PID", gains="missing.toml")
    assert err.value.field == "gains" and "--gains" not in str(err.value)


def test_the_readme_flight_controller_examples_warn_nothing():
    import re

    readme = Path(__file__).resolve().parents[1] / "README.md"
    blocks = re.findall(r"```python\n(.*?)```", readme.read_text(), flags=re.S)
    for i, block in enumerate(blocks):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            exec(compile(block, f"README.md[python {i}]", "exec"), {"__name__": "readme"})


def test_a_suite_without_its_reference_says_so(tmp_path):
    lines = []
    run_bench(load_suite(_suite(tmp_path), controllers=["PID"]), tmp_path / "o",
              figures=False, echo=lines.append)
    assert any("reference RAS-BSC is not flown" in ln for ln in lines)


# 9. polish ---------------------------------------------------------------------------------

FAILING_GAINS = ["--set", "eso.omega1=0.5"]  # an observer slower than the loop it serves

def test_stability_exits_1_when_not_certified_and_says_so(capsys):
    assert main(["stability"]) == 0  # Table 2: certified with the searched weights
    assert "-> certified" in capsys.readouterr().out
    assert main(["stability", *FAILING_GAINS]) == 1
    text = capsys.readouterr().out
    assert "NOT certified" in text and "exit status 1" in text


def test_margins_print_the_digits_that_show_the_shortfall():
    from quadtrack.analysis.margins import _below

    assert _below(5.96, 6.0) == "5.96" and _below(3.2, 6.0) == "3.2"
    assert _below(44.996, 45.0) == "44.996"


def test_run_says_which_gains_file_it_flew(tmp_path, capsys):
    from quadtrack.control.gainsfile import TunedGains, write_gains_file
    from quadtrack.control.pid import PIDGains

    write_gains_file(tmp_path / "g.toml", TunedGains("PID", PIDGains()))
    assert main(["run", "paper", "--controllers", "PID", "--gains", str(tmp_path / "g.toml"),
                 "--set", "simulation.duration=1", "--no-figures", "--out",
                 str(tmp_path / "r")]) == 0
    assert f"gains: PID's from {tmp_path / 'g.toml'}" in capsys.readouterr().out


def test_benchmarks_that_need_an_extra_say_which():
    root = Path(__file__).resolve().parents[1] / "benchmarks"
    needs = {"plotly": "html", "optuna": "tune", "run_tune": "tune", "write_report": "html",
             "distributed": "dask", "LocalCluster": "dask"}
    for script in sorted(root.glob("bench_*.py")):
        text = script.read_text()
        for word, extra in needs.items():
            if word in text:
                assert f"Needs the {extra} extra" in text, (script.name, word)
                assert "require(" in text, script.name


def test_a_missing_extra_is_one_line_before_anything_flies(tmp_path, capsys, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "plotly" else real(name, *a))
    out = tmp_path / "r"
    assert main(["run", "paper", "--html", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'quadtrack[html]'" in err
    assert not out.exists()


def test_figure_titles_legends_and_buttons_do_not_overlap(tmp_path):
    import json
    import re

    out = tmp_path / "r"
    assert main(["run", "paper", "--controllers", "BSC", "--set", "simulation.duration=2",
                 "--no-figures", "--html", "--out", str(out)]) == 0
    page = (out / "report.html").read_text()
    figs = json.loads(re.search(r"var figs = (\{.*?\});\n", page, re.S).group(1))
    for name in ("fig-position", "fig-errors", "fig-attitude", "fig-inputs"):
        lay = figs[name]["layout"]
        (menu,) = lay["updatemenus"]
        # the title in the top margin, the legend left and the buttons right above the plot
        assert lay["title"]["yref"] == "container" and lay["title"]["yanchor"] == "top"
        assert lay["legend"]["xanchor"] == "left" and lay["legend"]["yanchor"] == "bottom"
        assert menu["xanchor"] == "right" and menu["yanchor"] == "bottom"
        assert lay["margin"]["t"] >= 90


def test_one_note_per_window_however_many_runs_missed_it():
    from quadtrack.study.common import notes_lines

    ms = q.Scenario().metrics
    from quadtrack.analysis.report import window_notes

    ctrls = {"BSC": {"notes": window_notes(ms, 48.9, "diverged")},
             "RAS-BSC": {"notes": window_notes(ms, 48.7, "diverged")},
             "RA-BSC": {"notes": window_notes(ms, 48.7, "crashed")}}
    lines = [ln for ln in notes_lines(ctrls) if ln]
    assert len(lines) == 2  # stage 1 cut short, stage 2 not flown: one note each
    assert "BSC (diverged) at 48.9 s, RAS-BSC (diverged) at 48.7 s, RA-BSC (crashed)" in lines[1]
    assert lines[1].startswith("note: stage 2 window 50-150 s not flown: the runs of")


def test_the_readmes_python_controller_is_benched_as_the_readme_says(tmp_path, monkeypatch,
                                                                      capsys):
    """The friction: the README's MyPD could not be benched (the factory had to take a scenario,
    and position is None during a GPS dropout)."""
    import re

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    (block,) = [b for b in re.findall(r"```python\n(.*?)```", readme, flags=re.S)
                if "class MyPD" in b]
    module = block[:block.index("r = qt.simulate_python")]  # the class, as mypd.py holds it
    (tmp_path / "mypd.py").write_text(module)
    dropout = TINY.replace('"metrics.stage2" = [0.5, 1.0]', '"metrics.stage2" = [0.5, 1.0]\n'
                           '"sensors.faults" = [{ sensor = "gps_position", kind = "dropout", '
                           'start = 0.2, end = 0.6 }]')
    (tmp_path / "tiny.toml").write_text(dropout)
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    assert main(["bench", "--suite", "tiny.toml", "--python-controller", "mypd:MyPD",
                 "--controllers", "RAS-BSC", "--no-figures"]) == 0
    assert "MyPD (Python)" in capsys.readouterr().out


def test_a_store_of_a_newer_schema_is_refused_in_one_line_and_left_alone(tmp_path):
    """A store carries its schema version (SQLite's ``user_version``): one written by a newer
    quadtrack (another table layout) is refused in one line and never replaced, even where stale
    results would be (a bench's rungs)."""
    from quadtrack.campaign.store import SCHEMA_VERSION

    spec = load_campaign_spec({"name": "c", "scenario": "paper", "controllers": ["BSC"],
                               "runs": 1, "overrides": {"simulation.duration": 0.5}})
    run_campaign(spec, tmp_path / "c", figures=False, progress=False, echo=None)
    db = tmp_path / "c" / "campaign.sqlite"
    with sqlite3.connect(db) as con:
        assert con.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
        con.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    before = db.read_bytes()
    for stale in ("refuse", "replace"):
        with pytest.raises(q.InputError, match="newer quadtrack") as err:
            ResultStore(db, spec, stale=stale)
        assert "\n" not in str(err.value) and f"schema {SCHEMA_VERSION + 1}" in str(err.value)
    assert db.read_bytes() == before
