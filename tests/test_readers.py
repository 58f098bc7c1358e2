"""Every reader is total (issue 30, class 5): ``quadtrack report`` on a finished folder whose
files were truncated, replaced by random bytes, given the wrong types or removed is one line
(``InputError``), never a traceback; so is ``load_results`` on a corrupt store."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from quadtrack.campaign import load_campaign_spec, load_results, run_campaign
from quadtrack.cli import main
from quadtrack.errors import InputError
from quadtrack.report import write_report


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    root = tmp_path_factory.mktemp("readers")
    assert main(["run", "paper", "--controllers", "BSC,RAS-BSC", "--set",
                 "simulation.duration=1", "--no-figures", "--out", str(root / "study")]) == 0
    spec = load_campaign_spec({"name": "c", "scenario": "paper", "controllers": ["BSC"],
                               "runs": 2, "overrides": {"simulation.duration": 0.5}})
    run_campaign(spec, root / "campaign", figures=False, progress=False, echo=None)
    return root


def _mutate(path: Path, how: str, data: bytes) -> None:
    raw = path.read_bytes()
    if how == "truncate":
        path.write_bytes(raw[: len(raw) // 3])
    elif how == "random":
        path.write_bytes(data)
    elif how == "flip":
        b = bytearray(raw)
        for i, x in enumerate(data[:16]):
            b[(i * 7919 + x) % len(b)] ^= 0xFF
        path.write_bytes(bytes(b))
    elif how == "json-type":
        path.write_text(json.dumps([1, "x", None]))
    elif how == "remove":
        path.unlink()
    elif how == "folder":
        path.unlink()
        path.mkdir()


@settings(max_examples=12, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(kind=st.sampled_from(["study", "campaign"]), pick=st.integers(0, 50),
       how=st.sampled_from(["truncate", "random", "flip", "json-type", "remove", "folder"]),
       data=st.binary(min_size=1, max_size=200))
def test_report_on_a_damaged_folder_is_one_line(finished, tmp_path_factory, kind, pick, how,
                                                 data):
    work = tmp_path_factory.mktemp("damaged") / kind
    shutil.copytree(finished / kind, work)
    files = sorted(p for p in work.rglob("*") if p.is_file() and p.name not in (
        ".quadtrack-files", ".quadtrack.lock"))
    _mutate(files[pick % len(files)], how, data)
    try:
        write_report(work)
    except InputError as err:
        assert "\n" not in str(err)


def test_load_results_of_a_corrupt_store_is_one_line(finished, tmp_path):
    work = tmp_path / "c"
    shutil.copytree(finished / "campaign", work)
    (work / "campaign.sqlite").write_bytes(b"not a database" * 100)
    with pytest.raises(InputError):
        load_results(work)
