"""Property: the scenario and campaign loaders and ``--set`` accept a document or raise
:class:`InputError` - never another exception - whatever the document holds.

Documents are the built-in scenarios' full data with random fields replaced by random values of
random types (numbers of every size, nan and inf, strings, booleans, lists, tables), random
unknown keys added, and random sections dropped or turned into scalars; campaign specs likewise.
About 1,400 documents per run of the suite, derandomized so that CI is reproducible (a run
with random seeds and 11,000 documents passed by hand; raise ``max_examples`` to dig deeper).
"""

from __future__ import annotations

import copy
import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import quadtrack as q
from quadtrack.campaign.spec import load_campaign_spec
from quadtrack.errors import InputError
from quadtrack.scenario import load_scenario
from quadtrack.scenario.paper import parse_override

BASES = [load_scenario("paper").to_dict(), load_scenario("f450-realistic").to_dict()]

scalars = st.one_of(
    st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, -1, 0.0, 1e-300, 1e300, math.inf, -math.inf, math.nan]),
    st.text(max_size=12), st.sampled_from(["", "a/../../x", "rigid_body", "rotors", "min_snap",
                                           "gps_position", "dropout", "soon", "\x00"]),
    st.booleans(),
)
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=8), inner, max_size=3)),
    max_leaves=8)


def _paths(d, prefix=()):
    for k, v in d.items():
        yield (*prefix, k)
        if isinstance(v, dict):
            yield from _paths(v, (*prefix, k))


def _mutate(base: dict, data) -> dict:
    doc = copy.deepcopy(base)
    paths = list(_paths(doc))
    for _ in range(data.draw(st.integers(1, 4))):
        path = data.draw(st.sampled_from(paths))
        node = doc
        for k in path[:-1]:
            node = node.get(k) if isinstance(node, dict) else None
            if not isinstance(node, dict):
                break
        else:
            action = data.draw(st.sampled_from(["replace", "replace", "replace", "drop", "junk"]))
            if action == "replace":
                node[path[-1]] = data.draw(values)
            elif action == "drop":
                node.pop(path[-1], None)
            else:
                node[data.draw(st.text(min_size=1, max_size=8))] = data.draw(values)
    return doc


def _accepts_or_input_error(fn, *args) -> None:
    try:
        fn(*args)
    except InputError:
        pass


@settings(max_examples=700, deadline=None, derandomize=True,
          suppress_health_check=list(HealthCheck))
@given(st.data())
def test_scenario_documents_load_or_raise_input_error(data):
    doc = _mutate(data.draw(st.sampled_from(BASES)), data)
    _accepts_or_input_error(q.Scenario.from_dict, doc)


CAMPAIGN = {"name": "fuzz", "scenario": "paper", "controllers": ["RAS-BSC", "BSC"], "runs": 3,
            "seed": 1, "traces": [0], "overrides": {"simulation.duration": 1.0},
            "parameters": [
                {"field": "mismatch.mass", "distribution": "uniform", "low": 0.8, "high": 1.2},
                {"field": "initial.position", "distribution": "normal", "mean": 0.0,
                 "std": 1.0, "mode": "add", "per_component": True},
                {"field": "disturbance.d1_phase[1]", "distribution": "choice",
                 "values": [0.0, 1.0]}]}


@settings(max_examples=400, deadline=None, derandomize=True,
          suppress_health_check=list(HealthCheck))
@given(st.data())
def test_campaign_specs_load_or_raise_input_error(data):
    doc = copy.deepcopy(CAMPAIGN)
    for _ in range(data.draw(st.integers(1, 3))):
        where = data.draw(st.sampled_from(["top", "param", "override"]))
        if where == "top":
            doc[data.draw(st.sampled_from([*CAMPAIGN, "junk"]))] = data.draw(values)
        elif where == "param" and isinstance(doc.get("parameters"), list) and doc["parameters"]:
            p = data.draw(st.sampled_from(doc["parameters"]))
            if isinstance(p, dict):
                key = data.draw(st.sampled_from(["field", "distribution", "low", "high", "mean",
                                                 "std", "values", "mode", "per_component",
                                                 "junk"]))
                p[key] = data.draw(values)
        elif isinstance(doc.get("overrides"), dict):
            doc["overrides"][data.draw(st.sampled_from(["simulation.duration", "vehicle.mass",
                                                        "wind.gusts", "x.y"]))] = \
                data.draw(values)

    def load(d):
        spec = load_campaign_spec(d)
        spec.scenario_for(spec.runs - 1)

    _accepts_or_input_error(load, doc)


KEYS = [".".join(p) for p in _paths(BASES[1])] + ["vehicle.masss", "options.preset", "a.b",
                                                    "wind.turbulence.seed", "initial.position"]


@settings(max_examples=300, deadline=None, derandomize=True,
          suppress_health_check=list(HealthCheck))
@given(st.sampled_from(KEYS), st.one_of(st.text(max_size=20), scalars.map(str)))
def test_set_overrides_apply_or_raise_input_error(key, raw):
    def apply():
        k, val = parse_override(f"{key}={raw}")
        load_scenario("f450-realistic").with_overrides({k: val})

    _accepts_or_input_error(apply)
