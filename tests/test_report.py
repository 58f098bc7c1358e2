"""HTML reports: self-contained pages for studies, campaigns and benches, checked in a real
(headless) Chromium where one is installed (CI installs Debian's)."""

from __future__ import annotations

import json
import re
import shutil
import textwrap
from pathlib import Path

import pytest

from quadtrack.cli import main
from quadtrack.report import write_report
from quadtrack.report.browser import chromium_path

SHORT = ["--set", "simulation.duration=30", "--set", "metrics.stage1=[0,15]",
         "--set", "metrics.stage2=[15,30]"]


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report") / "run"
    assert main(["run", "paper", "--controllers", "RAS-BSC,BSC", *SHORT, "--out", str(out),
                 "--no-figures", "--html"]) == 0
    return out


def _figures(page: str) -> dict:
    m = re.search(r"var figs = (\{.*?\});\n", page, re.S)
    assert m, "no figure data in the page"
    return json.loads(m.group(1))


def test_study_page_is_self_contained_and_holds_every_part(study):
    page = (study / "report.html").read_text()
    # nothing fetched: no external script, stylesheet or font
    assert not re.search(r"<script[^>]+src=", page)
    assert "<link" not in page and not re.search(r"@import|url\(http", page)
    assert "Plotly.newPlot" in page and len(page) > 3_000_000  # plotly.js inlined
    figs = _figures(page)
    assert set(figs) == {"fig-position", "fig-errors", "fig-attitude", "fig-inputs",
                         "fig-replay"}
    names = {t.get("name") for t in figs["fig-position"]["data"]}
    assert {"reference", "RAS-BSC", "BSC"} <= names
    # commanded and applied inputs both drawn, saturation shaded where they differ
    inputs = {t.get("name") for t in figs["fig-inputs"]["data"]}
    assert {"RAS-BSC", "RAS-BSC commanded"} <= inputs
    # the replay: a frame per instant, the vehicle of each controller moving between frames
    rep = figs["fig-replay"]
    assert 50 <= len(rep["frames"]) <= 200
    f0, f1 = rep["frames"][0], rep["frames"][-1]
    assert f0["traces"] == f1["traces"] and len(f0["data"]) == 3 * 2
    assert f0["data"][0]["x"] != f1["data"][0]["x"]
    assert float(f1["name"]) == pytest.approx(30.0, abs=0.2)
    # the scenario and the metrics tables
    assert "Table 3" in page and "Table 4" in page and "arm_length" in page


def test_saturation_intervals_are_shaded_on_the_input_plots(study):
    import pandas as pd

    figs = _figures((study / "report.html").read_text())
    shapes = figs["fig-inputs"]["layout"].get("shapes", [])
    df = pd.read_parquet(study / "timeseries_BSC.parquet")
    saturated = (df[[f"u{i}_cmd" for i in range(1, 5)]].to_numpy()
                 != df[[f"u{i}" for i in range(1, 5)]].to_numpy()).any()
    # the stage's background rectangle is a shape; the saturation intervals are one filled
    # trace per controller and input (linear in their count: a shape each was quadratic)
    sat = [t for t in figs["fig-inputs"]["data"] if t.get("name", "").endswith(" saturated")]
    assert bool(sat) == bool(saturated)
    assert len(shapes) <= 4
    assert all(t["fill"] == "toself" for t in sat)


def test_report_of_a_campaign_and_of_a_bench(tmp_path):
    from quadtrack.bench.runner import run_bench
    from quadtrack.campaign.runner import run_campaign
    from quadtrack.campaign.spec import load_campaign_spec

    spec = load_campaign_spec({"name": "r", "scenario": "paper", "controllers": ["RAS-BSC",
                                                                              "BSC"],
                               "runs": 3, "seed": 1,
                               "overrides": {"simulation.duration": 20.0}})
    c = run_campaign(spec, tmp_path / "c", figures=False, progress=False, echo=None)
    assert main(["replay", str(c.out), "1", "--no-figures", "--html"]) == 0
    assert main(["report", str(c.out)]) == 0
    page = (c.out / "report.html").read_text()
    assert "Distributions" in page and 'href="replay-00001/report.html"' in page
    assert (c.out / "replay-00001" / "report.html").exists()
    suite = tmp_path / "s.toml"
    suite.write_text(textwrap.dedent("""
        name = "r"
        seeds = 2
        [[families]]
        name = "hover"
        scenario = "f450-bench"
        parameters = [{ field = "sensors.seed", distribution = "seed" }]
        [families.overrides]
        "simulation.duration" = 4.0
        "metrics.stage1" = [0.0, 4.0]
        "metrics.stage2" = [2.0, 4.0]
        [[families.rungs]]
        x = 1.0
        overrides = { "trajectory.offset" = [1.0, 0.0, 2.0] }
        [[families.rungs]]
        x = 2.0
        overrides = { "trajectory.offset" = [2.0, 0.0, 2.0] }
    """))
    b = run_bench(suite, tmp_path / "b", controllers=["RAS-BSC", "PID"], figures=False,
                  echo=None)
    path = write_report(b.out)
    page = path.read_text()
    figs = _figures(page)
    assert {"fig-ladders", "fig-failures"} <= set(figs)
    assert "Leaderboard" in page and "PID" in page


def test_report_of_a_folder_without_results_is_one_line(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "DIR" in err[0] and "no quadtrack" in err[0]
    assert not (tmp_path / "report.html").exists()


def _browser_ready() -> bool:
    try:
        import playwright  # noqa: F401
    except ImportError:
        return False
    return chromium_path() is not None


@pytest.mark.skipif(not _browser_ready(), reason="needs playwright and a system Chromium "
                    "(.ci/run installs both)")
def test_page_in_headless_chromium_renders_and_the_replay_plays(study, tmp_path):
    from quadtrack.report.browser import check_report

    shots = tmp_path / "shots"
    r = check_report(study / "report.html", shots, play_s=2.5)
    assert r.page_errors == [] and r.console_errors == []
    assert r.network == []  # nothing but the file itself was requested
    assert sorted(r.rendered) == sorted(r.figures) and len(r.figures) == 5
    assert r.svg_plots >= 5  # one plotly figure per div, each with its SVG layers
    assert r.replay_t[0] == 0 and max(r.replay_t) > 0  # time advanced after play
    for name in ("report", "replay"):
        assert r.screenshots[name].stat().st_size > 20_000
    keep = Path(__file__).parent.parent / ".pytest-artifacts"  # CI keeps the screenshots
    if keep.parent.joinpath(".git").exists():
        keep.mkdir(exist_ok=True)
        for name, p in r.screenshots.items():
            shutil.copy(p, keep / f"report-{name}.png")


def test_downsampling_keeps_spikes_and_time_order():
    import numpy as np

    from quadtrack.report.html import MAX_POINTS, _xy

    t = np.linspace(0.0, 150.0, 60_001)
    y = np.sin(t)
    y[12_345] = 50.0  # a one-sample spike
    y[40_000] = np.nan
    d = _xy(t, y)
    assert len(d["x"]) <= MAX_POINTS and np.all(np.diff(d["x"]) > 0)
    assert d["y"].max() == 50.0 and d["x"][0] == 0.0 and d["x"][-1] == 150.0
    small = _xy(t[:100], y[:100])
    assert len(small["x"]) == 100 and small["y"].dtype == np.float32


HOSTILE = ['</script><script>window.pwned = "script"</script>',
           '<img src=x onerror="window.pwned = \'img\'">',
           '<svg onload="window.pwned = \'svg\'"></svg>',
           "a\u2028b\u2029c <!-- & --> ${'x'}"]


def _hostile_bench(tmp_path: Path) -> Path:
    """A bench folder whose suite carries hostile text, and whose summary a hostile colleague
    edited: controller and family names that are markup."""
    import pandas as pd

    from quadtrack.bench import load_suite, run_bench

    suite = textwrap.dedent(f"""
        name = {json.dumps(HOSTILE[0])}
        seeds = 1
        [[families]]
        name = "hover"
        title = {json.dumps(HOSTILE[1])}
        scenario = "f450-bench"
        [families.overrides]
        "simulation.duration" = 0.5
        "metrics.stage1" = [0.0, 0.5]
        "metrics.stage2" = [0.25, 0.5]
        [[families.rungs]]
        label = {json.dumps(HOSTILE[2])}
        [[families.rungs]]
        label = {json.dumps(HOSTILE[3])}
    """)
    (tmp_path / "h.toml").write_text(suite)
    out = tmp_path / "bench"
    run_bench(load_suite(tmp_path / "h.toml", controllers=["RAS-BSC", "PID"]), out,
              figures=False, echo=None)
    s = pd.read_csv(out / "summary.csv")
    s["controller"] = s["controller"].replace({"PID": HOSTILE[1]})
    s.to_csv(out / "summary.csv", index=False)
    b = pd.read_csv(out / "leaderboard.csv")
    b["controller"] = b["controller"].replace({"PID": HOSTILE[0]})
    b.to_csv(out / "leaderboard.csv", index=False)
    return out


def test_hostile_text_reaches_a_page_as_text(tmp_path):
    out = _hostile_bench(tmp_path)
    page = write_report(out).read_text()
    head = page[:page.index("</head>")]
    nonce = re.search(r"script-src 'nonce-([^']+)'", head).group(1)
    # every script of the page is one of its own two, with the nonce
    assert re.findall(r"<script(?: [^>]*)?>", page) == [f'<script nonce="{nonce}">'] * 2
    for bad in ("<img src=x", "<svg onload", "</script><script>window"):
        assert bad not in page, bad
    data = page[page.rindex(f'<script nonce="{nonce}">'):]  # the figures' script
    assert "\u2028" not in data and "\u2029" not in data and "<!--" not in data
    assert "default-src 'none'" in head and "connect-src 'none'" in head


@pytest.mark.skipif(not _browser_ready(), reason="needs playwright and a system Chromium "
                    "(.ci/run installs both)")
def test_a_page_built_from_hostile_names_runs_none_of_them_in_chromium(tmp_path):
    from quadtrack.report.browser import check_report

    out = _hostile_bench(tmp_path)
    r = check_report(write_report(out), play_s=0.0, probe="typeof window.pwned")
    assert r.probe == "undefined"  # no script of theirs ran
    assert sorted(r.rendered) == sorted(r.figures) and r.page_errors == []
    assert r.network == []
