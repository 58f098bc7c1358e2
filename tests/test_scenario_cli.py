"""Scenarios as validated data, and the command line: clear one-line errors, nothing written."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import quadtrack as q
from quadtrack.cli import main
from quadtrack.errors import InputError
from quadtrack.scenario import parse_override


def test_default_scenario_is_table2():
    sc = q.Scenario()
    assert sc.initial.position == (-5.0, 3.0, 0.0)
    assert sc.initial.attitude[2] == pytest.approx(0.10471975511965977)
    assert sc.eso.omega1 == 5.0 and sc.eso.omega2 == 35.0
    assert sc.gains.k1 == (0.8, 0.8, 0.27) and sc.gains.k6 == (4.0, 4.0, 5.0)
    assert sc.simulation.n_steps == 60000 and sc.simulation.substeps == 4
    assert sc.options == q.preset("flight")  # the law's flight defaults (observer at the
    assert q.paper_scenario().options == q.preset("matched")  # measurement); reproduce: matched


def test_from_dict_rejects_unknown_keys_by_name():
    with pytest.raises(InputError, match=r"vehicle\.masss = 2: unknown key; expected one of"):
        q.Scenario.from_dict({"vehicle": {"masss": 2}})
    with pytest.raises(InputError, match=r"options\.b2 = 'x': unknown option"):
        q.Scenario.from_dict({"options": {"b2": "x"}})
    with pytest.raises(InputError, match=r"options\.preset = 'exact': must be one of"):
        q.Scenario.from_dict({"options": {"preset": "exact"}})
    with pytest.raises(InputError, match=r"gains\.k2\[1\] = -1: must be > 0"):
        q.Scenario.from_dict({"gains": {"k2": [0.3, -1, 0.3]}})


def test_from_toml_names_the_file(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('[options]\npreset = "literal"\nd2 = "angular_acceleration"\n'
                 "[simulation]\nduration = 10.0\n")
    sc = q.Scenario.from_toml(f)
    assert sc.options.b1 == "printed" and sc.options.d2 == "angular_acceleration"
    f.write_text("[eso]\nomega1 = 0\n")
    with pytest.raises(InputError, match=rf"{f.name}: eso\.omega1 = 0: must be > 0"):
        q.Scenario.from_toml(f)
    f.write_text("[eso\nomega1 = 0\n")
    with pytest.raises(InputError, match="not valid TOML"):
        q.Scenario.from_toml(f)


def test_overrides_are_parsed_as_toml_never_evaluated():
    assert parse_override("vehicle.mass=2.5") == ("vehicle.mass", 2.5)
    assert parse_override("gains.k1=[1, 2, 3]") == ("gains.k1", [1, 2, 3])
    assert parse_override("options.b1=printed") == ("options.b1", "printed")
    _, value = parse_override("name=__import__('os').system('echo hacked')")
    assert isinstance(value, str)  # a plain string, never executed
    with pytest.raises(InputError):
        parse_override("no-equals-sign")
    sc = q.Scenario().with_overrides({"options.preset": "literal", "vehicle.mass": 2.2})
    assert sc.options == q.preset("literal") and sc.vehicle.mass == 2.2


BAD = [
    (["--set", "vehicle.mass=-1"], "vehicle.mass = -1: must be > 0"),
    (["--set", "eso.omega1=0"], "eso.omega1 = 0: must be > 0"),
    (["--set", "gains.k1=[0.8, nan, 0.27]"], "gains.k1[1] = nan: must be finite"),
    (["--preset", "exact"], "argument --preset: invalid choice: 'exact'"),
    (["--format", "xlsx"], "argument --format: invalid choice: 'xlsx'"),
]


@pytest.mark.parametrize(("args", "message"), BAD)
def test_bad_input_is_one_line_exit_2_nothing_written(args, message, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["reproduce", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and err.startswith("quadtrack: error: ")
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_unwritable_out_is_rejected_before_running(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    assert main(["reproduce", "--out", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out" in err and "not a directory" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


def test_argparse_errors_are_one_line_too(capsys):
    assert main(["reproduce", "--bogus"]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_reproduce_end_to_end(tmp_path):
    """The real entry point, in its own process: tables printed, every output written."""
    out = tmp_path / "rep"
    proc = subprocess.run([sys.executable, "-m", "quadtrack", "reproduce", "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "Table 3" in proc.stdout and "Table 4" in proc.stdout and str(out) in proc.stdout
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["preset"] == "matched"
    for c in ("RAS-BSC", "RA-BSC", "BSC"):
        m = doc["controllers"][c]
        assert set(m["convergence_time_s"]) == {"x", "y", "z", "heading"}
        assert set(m["peak_to_peak"]) == {"x_m", "y_m", "z_m", "heading_deg"}
        assert set(m["saturated_fraction"]) == {"u1", "u2", "u3", "u4"}
        assert set(doc["paper"][c]["peak_to_peak"]) == set(m["peak_to_peak"])
    assert doc["paper"]["RAS-BSC"]["peak_to_peak"]["heading_deg"] == 0.8
    figs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert len(figs) == 16 and figs[0].startswith("fig02") and figs[-1].startswith("fig17")
    import pandas as pd

    df = pd.read_parquet(out / "timeseries_RAS-BSC.parquet")
    assert len(df) == 60001 and {"t", "x", "u1_cmd", "u1", "zeta1_x", "dF_x"} <= set(df.columns)
    assert not any(p.name.startswith(".quadtrack-staging") for p in tmp_path.iterdir())


def test_stability_command(capsys):
    assert main(["stability"]) == 0
    text = capsys.readouterr().out
    assert "Theorem 1: alpha = 2.306" in text and "Theorem 2" in text and "FAILS" in text
    assert main(["stability", "--set", "eso.omega1=-2"]) == 2
    assert "eso.omega1 = -2: must be > 0" in capsys.readouterr().err


def test_default_out_folder_is_announced(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    # it checks a path: 5 s of flight, not 60,001 CSV rows per controller
    assert main(["reproduce", "--no-figures", "--format", "csv",
                 "--set", "simulation.duration=5"]) == 0
    out = capsys.readouterr().out
    target = Path("quadtrack-results") / "reproduce-matched"
    assert str(target) in out and (tmp_path / target / "metrics.json").exists()
    assert (tmp_path / target / "timeseries_BSC.csv").exists()
