"""The README's Python examples run as written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_has_examples():
    assert len(BLOCKS) >= 2


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_example_runs(index):
    exec(compile(BLOCKS[index], f"README.md[python {index}]", "exec"), {"__name__": "readme"})


TOML_BLOCKS = re.findall(r"```toml\n(.*?)```", README.read_text(), flags=re.S)


@pytest.mark.parametrize("index", range(len(TOML_BLOCKS)))
def test_readme_scenario_files_are_valid_and_fly(index):
    import tomllib

    import quadtrack as q

    data = tomllib.loads(TOML_BLOCKS[index])
    if "runs" in data:  # a campaign spec: validated, and two shortened runs flown
        from quadtrack.campaign import load_campaign_spec

        data.update(runs=2, overrides={**data.get("overrides", {}),
                                       "simulation.duration": 30.0})
        spec = load_campaign_spec(data)
        assert spec.scenario_for(1).simulation.duration == 30.0
        assert q.simulate(spec.scenario_for(1), spec.controllers[0]).ok
        return
    sc = q.Scenario.from_dict(data, source="README")
    sc = sc.with_overrides({"simulation.duration": 45.0})
    assert q.simulate(sc, sc.controllers[0]).ok
