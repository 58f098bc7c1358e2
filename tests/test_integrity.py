"""Writes only inside the output folder, whole, never through a link (issue 30, class 3).

Every output name of a study, a campaign, a bench, a tuning and a page is tried with a
symbolic link planted there (to a file outside the folder, which must survive untouched) and
with a FIFO (which must stay a FIFO): each is one line naming the path, exit status 2.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

from quadtrack._files import check_output_file, write_atomic
from quadtrack.cli import main
from quadtrack.errors import InputError

RUN = ["run", "paper", "--controllers", "BSC", "--set", "simulation.duration=0.5",
       "--no-figures"]
CAMPAIGN = """
name = "c"
scenario = "paper"
controllers = ["BSC"]
runs = 1
traces = [0]
[overrides]
"simulation.duration" = 0.5
"""


def _victim(tmp_path: Path) -> Path:
    v = tmp_path / "victim.txt"
    v.write_text("precious")
    return v


def _plant(path: Path, victim: Path, kind: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if kind == "link":
        path.symlink_to(victim)
    else:
        os.mkfifo(path)


def _untouched(path: Path, victim: Path, kind: str) -> None:
    assert victim.read_text() == "precious"
    if kind == "link":
        assert path.is_symlink() and path.resolve() == victim.resolve()
    else:
        assert path.is_fifo()


def _one_line(capsys, code: int, name: str) -> None:
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("quadtrack:")]
    assert code == 2 and len(err) == 1 and name in err[0], err


@pytest.mark.parametrize("kind", ["link", "fifo"])
@pytest.mark.parametrize("name", ["metrics.json", "scenario.json", "timeseries_BSC.parquet",
                                  ".quadtrack-files"])
def test_a_study_never_writes_through_a_planted_name(tmp_path, capsys, name, kind):
    out, victim = tmp_path / "out", _victim(tmp_path)
    assert main([*RUN, "--out", str(out)]) == 0  # an earlier result the folder holds
    (out / name).unlink()
    _plant(out / name, victim, kind)
    capsys.readouterr()
    _one_line(capsys, main([*RUN, "--out", str(out)]), name)
    _untouched(out / name, victim, kind)


@pytest.mark.parametrize("kind", ["link", "fifo"])
def test_report_out_is_never_a_link_or_a_fifo(tmp_path, capsys, kind):
    out, victim = tmp_path / "out", _victim(tmp_path)
    assert main([*RUN, "--out", str(out)]) == 0
    page = tmp_path / "page.html"
    _plant(page, victim, kind)
    capsys.readouterr()
    _one_line(capsys, main(["report", str(out), "--out", str(page)]), "page.html")
    _untouched(page, victim, kind)


@pytest.mark.parametrize("kind", ["link", "fifo"])
@pytest.mark.parametrize("name", ["campaign.sqlite", "campaign.sqlite-wal", ".quadtrack.lock",
                                  "results.parquet", "results.csv", "summary.json"])
def test_a_campaign_never_writes_through_a_planted_name(tmp_path, capsys, name, kind):
    spec, victim = tmp_path / "c.toml", _victim(tmp_path)
    spec.write_text(CAMPAIGN)
    out = tmp_path / "c"
    out.mkdir()
    _plant(out / name, victim, kind)
    _one_line(capsys, main(["campaign", str(spec), "--no-figures", "--out", str(out)]), name)
    _untouched(out / name, victim, kind)


@pytest.mark.parametrize("name", ["trials.csv", "summary.md", "tuned-PID.toml", "study.db"])
def test_a_tuning_never_writes_through_a_planted_link(tmp_path, capsys, name):
    out, victim = tmp_path / "t", _victim(tmp_path)
    out.mkdir()
    _plant(out / name, victim, "link")
    code = main(["tune", "PID", "--trials", "1", "--no-validate", "--no-figures", "--out",
                 str(out)])
    if name == "summary.md":  # an earlier finish's output: removed (the link, not its target)
        assert code == 0 and not (out / name).is_symlink()
        assert victim.read_text() == "precious"
        return
    _one_line(capsys, code, name)
    _untouched(out / name, victim, "link")


@pytest.mark.parametrize("name", ["leaderboard.md", "leaderboard.csv", "summary.csv",
                                  "results.parquet", "bench.json"])
def test_a_bench_never_writes_through_a_planted_link(tmp_path, capsys, name):
    suite = tmp_path / "s.toml"
    suite.write_text("""
name = "s"
seeds = 1
[[families]]
name = "hover"
scenario = "f450-bench"
[families.overrides]
"simulation.duration" = 0.5
"metrics.stage1" = [0.0, 0.5]
"metrics.stage2" = [0.25, 0.5]
[[families.rungs]]
x = 1.0
""")
    out, victim = tmp_path / "b", _victim(tmp_path)
    out.mkdir()
    _plant(out / name, victim, "link")
    code = main(["bench", "--suite", str(suite), "--controllers", "RAS-BSC", "--no-figures",
                 "--out", str(out)])
    _one_line(capsys, code, name)
    _untouched(out / name, victim, "link")


def test_a_subfolder_that_links_out_is_refused(tmp_path, capsys):
    out, outside = tmp_path / "out", tmp_path / "elsewhere"
    outside.mkdir()
    out.mkdir()
    (out / "figures").symlink_to(outside)
    (out / ".quadtrack-files").write_text("")  # an earlier quadtrack result
    args = ["run", "paper", "--controllers", "BSC", "--set", "simulation.duration=0.5",
            "--out", str(out)]
    _one_line(capsys, main(args), "figures")
    assert list(outside.iterdir()) == []


def test_the_stage_of_a_new_nested_folder_is_in_its_parent_not_the_current_folder(
        tmp_path, monkeypatch):
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    stages = []
    real = tempfile.mkdtemp

    def record(*a, **k):
        d = real(*a, **k)
        stages.append(Path(d))
        return d

    monkeypatch.setattr(tempfile, "mkdtemp", record)
    out = tmp_path / "new" / "nested" / "out"
    assert main([*RUN, "--out", str(out)]) == 0
    assert stages and all(s.parent == out.parent for s in stages)
    assert list(cwd.iterdir()) == []


def test_write_atomic_leaves_a_planted_temporary_name_alone(tmp_path):
    victim = _victim(tmp_path)
    (tmp_path / "report.html.tmp").symlink_to(victim)  # the old fixed temporary name
    write_atomic(tmp_path / "report.html", lambda p: p.write_text("page"))
    assert (tmp_path / "report.html").read_text() == "page"
    assert victim.read_text() == "precious"
    with pytest.raises(InputError, match="symbolic link"):
        check_output_file(tmp_path / "report.html.tmp")
