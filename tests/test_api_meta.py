"""Meta-tests of the public API: documented, and every parameter named in its docstring."""

from __future__ import annotations

import dataclasses
import importlib
import inspect

import pytest

import quadtrack

PACKAGES = ["quadtrack", "quadtrack.vehicle", "quadtrack.actuation", "quadtrack.plant",
            "quadtrack.observer", "quadtrack.control", "quadtrack.reference",
            "quadtrack.disturbance", "quadtrack.scenario", "quadtrack.sim", "quadtrack.analysis",
            "quadtrack.study", "quadtrack.plotting"]


def _public():
    seen = set()
    for name in PACKAGES:
        mod = importlib.import_module(name)
        for attr in getattr(mod, "__all__", []):
            obj = getattr(mod, attr)
            if ((inspect.isclass(obj) or inspect.isfunction(obj)) and id(obj) not in seen
                    and getattr(obj, "__module__", "").startswith("quadtrack")):
                seen.add(id(obj))
                yield f"{name}.{attr}", obj


@pytest.mark.parametrize(("name", "obj"), list(_public()), ids=lambda x: x if isinstance(x, str)
                         else "")
def test_public_callables_document_their_parameters(name, obj):
    doc = inspect.getdoc(obj) or ""
    assert doc.strip(), f"{name} has no docstring"
    if inspect.isclass(obj):
        params = ([f.name for f in dataclasses.fields(obj) if f.init]
                  if dataclasses.is_dataclass(obj) else [])
        if not params:
            sig = inspect.signature(obj.__init__)
            params = [p for p in sig.parameters if p != "self"]
    else:
        params = list(inspect.signature(obj).parameters)
    documented = _documented(doc)
    missing = [p for p in params if p not in documented and p not in ("args", "kwargs")]
    assert not missing, f"{name}: parameters not documented: {missing}"


def _documented(doc: str) -> set[str]:
    """Names listed in the numpydoc ``Parameters`` (or ``Attributes``) section."""
    names: set[str] = set()
    lines = doc.splitlines()
    for i, line in enumerate(lines):
        if line.strip() in ("Parameters", "Attributes") and i + 1 < len(lines) \
                and set(lines[i + 1].strip()) == {"-"}:
            for entry in lines[i + 2:]:
                if entry.strip() and not entry.startswith(" ") and set(
                        entry.strip()) == {"-"}:
                    break
                if entry and not entry.startswith(" "):
                    head = entry.split(" : ")[0]
                    names.update(n.strip() for n in head.split(","))
    return names


def test_version():
    assert quadtrack.__version__.count(".") == 2
