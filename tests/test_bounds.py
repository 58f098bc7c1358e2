"""Bounded inputs (issue 30, class 4): every loader and count is checked before work, and a
value out of range is one line naming it, exit status 2, nothing written."""

from __future__ import annotations

import pytest

from quadtrack.cli import main

DEEP = "a = " + "[" * 200 + "]" * 200 + "\n"
DOTTED = "a" + ".a" * 20000 + " = 1\n"


def _one_line(capsys, code: int, *words: str) -> str:
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("quadtrack:")]
    assert code == 2 and len(err) == 1, err
    for w in words:
        assert w in err[0], err[0]
    return err[0]


@pytest.mark.parametrize("doc", [DEEP, DOTTED, "x = 1\n" * 300_000])
@pytest.mark.parametrize("verb", ["run", "campaign", "bench", "gains"])
def test_a_hostile_toml_file_is_one_line_in_every_loader(tmp_path, capsys, doc, verb):
    f = tmp_path / "f.toml"
    f.write_text(doc)
    out = tmp_path / "out"
    argv = {"run": ["run", str(f), "--out", str(out)],
            "campaign": ["campaign", str(f), "--out", str(out)],
            "bench": ["bench", "--suite", str(f), "--out", str(out)],
            "gains": ["run", "paper", "--gains", str(f), "--out", str(out)]}[verb]
    line = _one_line(capsys, main(argv))
    assert "nests" in line or "at most" in line
    assert not out.exists()


@pytest.mark.parametrize("setting, words", [
    ("vehicle.mass=1" + "0" * 400, ("vehicle.mass", "integer of 401 digits", "float")),
    ("simulation.substeps=" + "9" * 30, ("simulation.substeps", "at most 1000")),
    ("simulation.record_every=" + "9" * 30, ("simulation.record_every", "at most")),
    ("simulation.dt=5e-324", ("simulation.dt", "control periods")),
    ("gains.k1=" + "[" * 100 + "]" * 100, ("gains.k1", "nests")),
])
def test_values_out_of_range_are_one_line(tmp_path, capsys, setting, words):
    out = tmp_path / "out"
    _one_line(capsys, main(["run", "paper", "--set", setting, "--out", str(out)]), *words)
    assert not out.exists()


def test_tune_counts_are_bounded_and_an_empty_training_set_refused(tmp_path, capsys):
    out = tmp_path / "t"
    _one_line(capsys, main(["tune", "PID", "--train-seeds", "100000", "--out", str(out)]),
              "--train-seeds", "at most 100")
    _one_line(capsys, main(["tune", "PID", "--train", ",", "--out", str(out)]),
              "--train", "no training rung")
    assert not out.exists()


def test_a_tuning_of_one_trial_finishes(tmp_path):
    out = tmp_path / "t"
    assert main(["tune", "PID", "--trials", "1", "--no-validate", "--no-figures",
                 "--out", str(out)]) == 0
    assert (out / "tuned-PID.toml").exists() and (out / "trials.csv").stat().st_size > 10


def test_a_gains_file_whose_tuned_is_not_a_table_is_one_line(tmp_path, capsys):
    f = tmp_path / "g.toml"
    f.write_text('tuned = "x"\n[gains]\nk1 = [1.0, 1.0, 1.0]\n')
    _one_line(capsys, main(["run", "paper", "--gains", str(f), "--out", str(tmp_path / "o")]),
              "tuned", "must be a table")


def test_flight_controller_refuses_bounds_that_are_not_positive():
    import quadtrack as q

    with pytest.raises(q.InputError, match="input_limits"):
        q.FlightController("RAS-BSC", input_limits=[20.0, 0.0, 1.0, 1.0])
    with pytest.raises(q.InputError, match="input_limits"):
        q.FlightController("RAS-BSC", input_limits=[-5.0, 1.0, 1.0, 1.0])


def test_a_python_step_of_the_wrong_shape_is_one_line():
    import quadtrack as q

    class Bad:
        def step(self, t, position, attitude, reference, **kw):
            return [1.0, 2.0]

        def apply(self, u):
            pass

    sc = q.Scenario().with_overrides({"simulation.duration": 0.01})
    with pytest.raises(q.InputError, match="four numbers"):
        q.simulate_python(sc, Bad())


@pytest.mark.parametrize("text", ["..m:f", "os.path:join", "no_such_module_xyz:make", "m:"])
def test_a_python_controller_that_cannot_load_is_one_line(tmp_path, capsys, text):
    code = main(["bench", "--python-controller", text, "--out", str(tmp_path / "b")])
    _one_line(capsys, code, "--python-controller")


def test_a_tuning_folder_holds_one_controller_and_never_a_bench(tmp_path, capsys):
    out = tmp_path / "t"
    assert main(["tune", "PID", "--trials", "1", "--no-validate", "--no-figures",
                 "--out", str(out)]) == 0
    _one_line(capsys, main(["tune", "SE3", "--trials", "1", "--no-validate", "--out",
                            str(out)]), "tune-PID", "one controller")
    bench = tmp_path / "b"
    bench.mkdir()
    (bench / "bench.json").write_text("{}")
    _one_line(capsys, main(["tune", "PID", "--trials", "1", "--out", str(bench)]),
              "holds a bench")
    (out / "study.db").write_bytes(b"garbage" * 100)
    _one_line(capsys, main(["tune", "PID", "--trials", "1", "--out", str(out)]), "study.db")


@pytest.mark.parametrize("traj, words", [
    ('{ kind = "min_snap", waypoints = [[0.0, 0.0, 1.0], [1e300, 0.0, 1.0]] }',
     ("waypoints[1]", "1e6 m")),
    ('{ kind = "min_snap", waypoints = [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]], '
     'durations = [1e-300] }', ("durations[0]", "between 1e-3")),
])
def test_extreme_minimum_snap_trajectories_are_one_line(tmp_path, capsys, traj, words):
    f = tmp_path / "s.toml"
    f.write_text(f"trajectory = {traj}\n")
    _one_line(capsys, main(["run", str(f), "--out", str(tmp_path / "o")]), *words)


def test_an_output_folder_the_system_refuses_is_one_line(capsys):
    _one_line(capsys, main(["run", "paper", "--set", "simulation.duration=0.1",
                            "--no-figures", "--out", "/proc/quadtrack-out"]), "--out")


def test_a_minimum_snap_trajectory_has_a_bounded_number_of_waypoints():
    from quadtrack.errors import InputError
    from quadtrack.reference import MinSnapTrajectory

    with pytest.raises(InputError, match="at most 100000"):
        MinSnapTrajectory(waypoints=[(float(i), 0.0, 1.0) for i in range(100_001)])
