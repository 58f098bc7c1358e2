"""Bench suites: families of scenario ladders, each rung a small campaign over seeds.

A suite is TOML (``benchsuites/quick.toml``, ``benchsuites/standard.toml``, or a user's file)::

    name = "quick"
    version = "1"
    seeds = 3                       # runs per rung (noise, turbulence, disturbance phases)
    seed = 2026                     # master seed of the whole suite
    reference = "RAS-BSC"           # the controller scores are ratios to
    lost_track_m = 3.0              # a run farther off than this (stage 2, any axis) failed

    [[families]]
    name = "circle"
    title = "Circle of 5 m at rising speed"
    axis = "peak speed [m/s]"       # what the ladder's x is
    scenario = "f450-bench"         # built-in name or a path relative to the suite file
    overrides = { "simulation.duration" = 20.0 }       # for every rung of the family
    parameters = [{ field = "sensors.seed", distribution = "seed" }]   # drawn per seed

    [[families.rungs]]
    x = 2.0
    label = "2 m/s"
    overrides = { "trajectory" = { kind = "circle", radius = 5.0, period = 15.7 } }

Rung ``k`` of family ``f`` is the campaign ``<suite>-<f>-<k>`` with ``runs = seeds``, the
family's and the rung's overrides, the family's parameters, and a master seed derived from the
suite's seed and the rung's name (so adding a rung changes no other rung's draws).
"""

from __future__ import annotations

import hashlib
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from quadtrack import _validate as v
from quadtrack.campaign.spec import CampaignSpec, load_campaign_spec
from quadtrack.control.registry import CONTROLLER_NAMES
from quadtrack.errors import InputError

__all__ = ["BUILTIN_SUITES", "BenchSuite", "Rung", "load_suite"]

BUILTIN_SUITES = ("quick", "standard")
_SUITE_KEYS = {"name", "version", "seeds", "seed", "reference", "lost_track_m", "families",
               "description"}
_FAMILY_KEYS = {"name", "title", "axis", "scenario", "overrides", "parameters", "rungs"}
_RUNG_KEYS = {"x", "label", "overrides"}


@dataclass(frozen=True)
class Rung:
    """One rung of a ladder: a campaign over seeds."""

    family: str
    index: int
    x: float
    label: str
    spec: CampaignSpec

    @property
    def key(self) -> str:
        """``<family>-<index>``, its folder name."""
        return f"{self.family}-{self.index}"


@dataclass(frozen=True)
class BenchSuite:
    """A loaded suite."""

    name: str
    version: str
    seeds: int
    seed: int
    reference: str
    lost_track_m: float
    families: tuple[dict[str, Any], ...]  # name, title, axis
    rungs: tuple[Rung, ...]
    source: dict[str, Any]
    #: the seeds per rung the suite file gives (``seeds`` may override it)
    file_seeds: int | None = None

    def digest(self) -> str:
        """A short hash of everything that decides the numbers."""
        return hashlib.sha256(repr(sorted(self.source.items())).encode()).hexdigest()[:16]


def _seed_for(seed: int, name: str) -> int:
    h = hashlib.sha256(f"{seed}/{name}".encode()).digest()
    return int.from_bytes(h[:4], "little")


def _check_keys(table: Mapping, allowed: set[str], where: str) -> None:
    for key in table:
        if key not in allowed:
            raise InputError(f"{where}{key}", table[key],
                             "unknown key; expected one of " + ", ".join(sorted(allowed)))


def _base(scenario: str, base_dir: Path):
    from quadtrack.scenario.builtin import BUILTIN_SCENARIOS, load_scenario

    if scenario in BUILTIN_SCENARIOS or Path(scenario).is_absolute():
        return load_scenario(scenario)
    return load_scenario(base_dir / scenario)


def suite_path(name: str | Path) -> str | Path:
    """A built-in suite's name stays a name; anything else is a path."""
    return str(name) if str(name) in BUILTIN_SUITES else Path(name)


def load_suite(source: str | Path | Mapping[str, Any], *, controllers: Sequence[str] | None = None,
               seeds: int | None = None,
               overrides: Mapping[str, Any] | None = None) -> BenchSuite:
    """Load a suite by built-in name (``quick``, ``standard``), TOML path, or mapping.

    Parameters
    ----------
    source : str, path or mapping
    controllers : sequence of str, optional
        The controllers to fly (default: every registered controller).
    seeds : int, optional
        Override the suite's seeds per rung.
    overrides : mapping, optional
        Dotted-path changes applied to every rung's scenario after the suite's own (how
        ``--gains FILE`` reaches a bench); they are part of the suite's digest.
    """
    base_dir = Path.cwd()
    if isinstance(source, Mapping):
        data = dict(source)
    elif str(source) in BUILTIN_SUITES:
        text = resources.files("quadtrack").joinpath(f"benchsuites/{source}.toml").read_text()
        data = tomllib.loads(text)
    else:
        path = Path(source)
        if not path.exists():
            raise InputError("--suite", str(source), "is neither a built-in suite ("
                             + ", ".join(BUILTIN_SUITES) + ") nor an existing file")
        from quadtrack._toml import read_toml

        data = read_toml(path, "--suite")
        base_dir = path.resolve().parent
    _check_keys(data, _SUITE_KEYS, "")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise InputError("name", name, "must be a non-empty string")
    version = str(data.get("version", "1"))
    n_seeds = v.positive_int("seeds", seeds if seeds is not None else data.get("seeds", 3))
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError("seed", seed, "must be an integer >= 0")
    reference = data.get("reference", "RAS-BSC")
    v.choice("reference", reference, CONTROLLER_NAMES)
    lost = v.positive("lost_track_m", data.get("lost_track_m", 3.0))
    ctrls = list(controllers) if controllers else list(CONTROLLER_NAMES)
    for c in ctrls:
        v.choice("--controllers", c, CONTROLLER_NAMES)
    fams = data.get("families")
    if not isinstance(fams, list) or not fams:
        raise InputError("families", fams, "must be a non-empty list of [[families]] tables")
    families, rungs, seen = [], [], set()
    for i, fam in enumerate(fams):
        where = f"families[{i}]."
        if not isinstance(fam, Mapping):
            raise InputError(f"families[{i}]", fam, "must be a table")
        _check_keys(fam, _FAMILY_KEYS, where)
        fname = fam.get("name")
        if not isinstance(fname, str) or not fname.replace("-", "").replace("_", "").isalnum():
            raise InputError(f"{where}name", fname, "must be a name of letters, digits, - and _")
        if fname in seen:
            raise InputError(f"{where}name", fname, "is used by two families")
        seen.add(fname)
        scenario = fam.get("scenario", "paper")
        if not isinstance(scenario, str):
            raise InputError(f"{where}scenario", scenario, "must be a scenario name or path")
        fover = fam.get("overrides", {}) or {}
        if not isinstance(fover, Mapping):
            raise InputError(f"{where}overrides", fover, "must be a table")
        params = fam.get("parameters", []) or []
        if not isinstance(params, list):
            raise InputError(f"{where}parameters", params, "must be a list of tables")
        families.append({"name": fname, "title": str(fam.get("title", fname)),
                         "axis": str(fam.get("axis", "rung"))})
        frungs = fam.get("rungs")
        if not isinstance(frungs, list) or not frungs:
            raise InputError(f"{where}rungs", frungs, "must be a non-empty list of tables")
        for k, r in enumerate(frungs):
            rwhere = f"{where}rungs[{k}]."
            if not isinstance(r, Mapping):
                raise InputError(f"{where}rungs[{k}]", r, "must be a table")
            _check_keys(r, _RUNG_KEYS, rwhere)
            x = v.real(f"{rwhere}x", r.get("x", float(k + 1)))
            label = str(r.get("label", f"{x:g}"))
            rover = r.get("overrides", {}) or {}
            if not isinstance(rover, Mapping):
                raise InputError(f"{rwhere}overrides", rover, "must be a table")
            cname = f"{name}-{fname}-{k}"
            # overrides may replace whole tables (a trajectory of another kind), so they are
            # applied here and the campaign gets the finished base scenario
            try:
                base = _base(scenario, base_dir).with_overrides(
                    {**fover, **rover, **(overrides or {}), "metrics.lost_track_m": lost},
                    source=f"suite {name!r}")
            except InputError as err:
                raise err.within(f"{rwhere}overrides") from None
            spec_data = {"name": cname, "scenario": scenario, "controllers": ctrls,
                         "runs": n_seeds, "seed": _seed_for(seed, f"{fname}-{k}"),
                         "parameters": params}
            try:
                spec = load_campaign_spec(spec_data, base_data=base.to_dict())
            except InputError as err:
                raise err.within(f"{where}parameters") from None
            rungs.append(Rung(fname, k, x, label, spec))
    src = {"name": name, "version": version, "seeds": n_seeds, "seed": seed,
           "reference": reference, "lost_track_m": lost, "controllers": ctrls,
           "rungs": [r.spec.to_dict() for r in rungs]}
    return BenchSuite(name, version, n_seeds, seed, reference, lost, tuple(families),
                      tuple(rungs), src, data.get("seeds", 3))
