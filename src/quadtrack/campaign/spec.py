"""Campaign specifications: a base scenario, controllers, distributions over scenario fields.

A spec is TOML::

    name = "mass-inertia"
    scenario = "paper"              # built-in name or a path relative to the spec file
    controllers = ["RAS-BSC", "RA-BSC", "BSC"]
    runs = 1000
    seed = 2026                     # master seed
    traces = [0, 1]                 # runs whose full traces are kept (optional)

    [overrides]                     # fixed changes to the base scenario (optional)
    "sensors.enabled" = true

    [[parameters]]
    field = "mismatch.mass"         # any numeric scenario field; "a.b[2]" for one component
    distribution = "uniform"        # uniform, normal, truncated_normal, choice, grid,
    low = 0.8                       # latin_hypercube, seed
    high = 1.2
    mode = "set"                    # set (default), add (to the base value), scale (multiply)
    per_component = false           # vector fields: one draw for all components, or one each

Run ``i`` draws from ``numpy.random.default_rng(SeedSequence(seed).spawn(runs)[i])`` - i.e. from
``SeedSequence(seed, spawn_key=(i,))`` - so any run is replayed exactly from its index. Latin
hypercube designs are drawn jointly for all runs (``scipy.stats.qmc``, seeded by the master seed)
and grid parameters cycle through the cartesian product of their values by run index.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from quadtrack import _validate as v
from quadtrack.control.registry import CONTROLLER_NAMES
from quadtrack.errors import InputError
from quadtrack.scenario.builtin import BUILTIN_SCENARIOS, load_scenario
from quadtrack.scenario.paper import Scenario

__all__ = ["DISTRIBUTIONS", "CampaignSpec", "ParameterSpec", "load_campaign_spec"]

DISTRIBUTIONS = ("uniform", "normal", "truncated_normal", "choice", "grid", "latin_hypercube",
                 "seed")
MODES = ("set", "add", "scale")
_FIELD = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*)(?:\[(\d+)\])?$")


@dataclass(frozen=True, kw_only=True)
class ParameterSpec:
    """One random (or designed) scenario field.

    Parameters
    ----------
    field : str
        Dotted path of a numeric scenario field, optionally one component: ``"initial.position"``,
        ``"initial.position[2]"``.
    distribution : str
        ``uniform`` (low, high), ``normal`` (mean, std), ``truncated_normal`` (mean, std, low,
        high), ``choice`` (values), ``grid`` (values), ``latin_hypercube`` (low, high), ``seed``
        (an integer seed drawn from the run's generator).
    low, high, mean, std : float, optional
    values : tuple, optional
    mode : {"set", "add", "scale"}
        Replace the base value, add to it, or multiply it.
    per_component : bool
        For vector fields: independent draws per component.
    """

    field: str
    distribution: str
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    std: float | None = None
    values: tuple | None = None
    mode: str = "set"
    per_component: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.field, str) or not _FIELD.match(self.field):
            raise InputError("field", self.field, "must be a dotted field name like "
                             "'mismatch.mass' or 'initial.position[2]'")
        v.choice("distribution", self.distribution, DISTRIBUTIONS)
        v.choice("mode", self.mode, MODES)
        if not isinstance(self.per_component, bool):
            raise InputError("per_component", self.per_component, "must be true or false")
        d = self.distribution
        need = {"uniform": ("low", "high"), "latin_hypercube": ("low", "high"),
                "normal": ("mean", "std"), "truncated_normal": ("mean", "std", "low", "high"),
                "choice": ("values",), "grid": ("values",), "seed": ()}[d]
        for name in need:
            if getattr(self, name) is None:
                raise InputError(name, None, f"is required by distribution {d!r}")
        for name in ("low", "high", "mean", "std"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, v.real(name, getattr(self, name)))
        if self.low is not None and self.high is not None and self.low > self.high:
            raise InputError("low", self.low, f"must not exceed high ({self.high})")
        if self.std is not None and self.std < 0:
            raise InputError("std", self.std, "must be >= 0")
        if self.values is not None:
            vals = tuple(self.values) if isinstance(self.values, list | tuple) else None
            if not vals:
                raise InputError("values", self.values, "must be a non-empty list")
            object.__setattr__(self, "values", vals)

    @property
    def path(self) -> str:
        """The field's dotted path without the component index."""
        return _FIELD.match(self.field).group(1)

    @property
    def index(self) -> int | None:
        """The component index, if any."""
        g = _FIELD.match(self.field).group(2)
        return None if g is None else int(g)


@dataclass(frozen=True, kw_only=True)
class CampaignSpec:
    """A validated campaign.

    Parameters
    ----------
    name : str
    scenario : str
        Built-in scenario name or path of a scenario file (relative to the spec's folder).
    controllers : tuple of str
    runs : int
        Number of runs (each flies every controller).
    seed : int
        Master seed.
    parameters : tuple of ParameterSpec
    traces : tuple of int
        Runs whose full traces are written.
    overrides : dict
        Fixed dotted-path changes applied to the base scenario.
    base_dir : str
        Folder relative paths are resolved against (the spec file's).
    base_data : dict or None
        The base scenario as plain data; when given it is used instead of reading ``scenario``
        (how a spec travels to remote workers).
    """

    name: str = "campaign"
    scenario: str = "paper"
    controllers: tuple[str, ...] = ("RAS-BSC", "RA-BSC", "BSC")
    runs: int = 100
    seed: int = 0
    parameters: tuple[ParameterSpec, ...] = ()
    traces: tuple[int, ...] = ()
    overrides: dict = field(default_factory=dict)
    base_dir: str = "."
    base_data: dict | None = field(default=None, repr=False, compare=False)
    _source: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise InputError("name", self.name, "must be a non-empty string")
        if isinstance(self.runs, bool) or not isinstance(self.runs, int) or self.runs < 1:
            raise InputError("runs", self.runs, "must be an integer >= 1")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InputError("seed", self.seed, "must be an integer >= 0")
        if not isinstance(self.scenario, str) or not self.scenario:
            raise InputError("scenario", self.scenario, "must be a built-in scenario name or a "
                             "path (a string)")
        if not isinstance(self.controllers, str | list | tuple):
            raise InputError("controllers", self.controllers, "must be a list of controller "
                             "names")
        ctrl = (self.controllers,) if isinstance(self.controllers, str) else tuple(
            self.controllers)
        if not ctrl:
            raise InputError("controllers", list(ctrl), "must name at least one controller")
        for c in ctrl:
            v.choice("controllers", c, CONTROLLER_NAMES)
        object.__setattr__(self, "controllers", ctrl)
        if not isinstance(self.traces, list | tuple):
            raise InputError("traces", self.traces, "must be a list of run indices")
        traces = tuple(self.traces)
        for i, r in enumerate(traces):
            if isinstance(r, bool) or not isinstance(r, int) or not 0 <= r < self.runs:
                raise InputError(f"traces[{i}]", r, f"must be a run index in 0..{self.runs - 1}")
        object.__setattr__(self, "traces", traces)
        grid = [p for p in self.parameters if p.distribution == "grid"]
        if grid:
            size = math.prod(len(p.values) for p in grid)
            if self.runs % size:
                raise InputError("runs", self.runs, f"must be a multiple of the grid size {size}")

    # -- the base and the draws ------------------------------------------------------------------

    @cached_property
    def base(self) -> Scenario:
        """The base scenario (with the fixed overrides applied)."""
        if self.base_data is not None:
            return Scenario.from_dict(self.base_data)
        sc = self._load_base()
        if self.overrides:
            try:
                sc = sc.with_overrides(self.overrides, source="overrides")
            except InputError as err:
                raise InputError(f"overrides.{err.field}", err.value, err.reason) from None
        return sc

    @cached_property
    def base_dict(self) -> dict[str, Any]:
        """The base scenario as plain data (computed once; copy before changing it)."""
        return self.base.to_dict()

    def _load_base(self) -> Scenario:
        name = self.scenario
        if name not in BUILTIN_SCENARIOS and not Path(name).is_absolute():
            name = str(Path(self.base_dir) / name)
        try:
            return load_scenario(name)
        except InputError as err:
            if err.field == "scenario":
                raise InputError("scenario", self.scenario, err.reason) from None
            raise

    @cached_property
    def _lhs(self) -> np.ndarray | None:
        lhs = [p for p in self.parameters if p.distribution == "latin_hypercube"]
        if not lhs:
            return None
        from scipy.stats import qmc

        dims = sum(self._width(p) for p in lhs)
        return qmc.LatinHypercube(d=dims, seed=np.random.default_rng(
            np.random.SeedSequence(self.seed, spawn_key=(2**31,)))).random(self.runs)

    def _width(self, p: ParameterSpec) -> int:
        base = _get(self.base_dict, p.path, p.field)
        return len(base) if (isinstance(base, list) and p.per_component and p.index is None) else 1

    def run_seed(self, index: int) -> np.random.SeedSequence:
        """The seed sequence of run ``index`` (child ``index`` of the master seed)."""
        return np.random.SeedSequence(self.seed, spawn_key=(index,))

    def draws(self, index: int) -> dict[str, Any]:
        """The sampled values of run ``index``: ``{field: value}``."""
        if not 0 <= index < self.runs:
            raise InputError("run", index, f"must be in 0..{self.runs - 1}")
        rng = np.random.default_rng(self.run_seed(index))
        base = self.base_dict
        out: dict[str, Any] = {}
        lhs_col = 0
        grid = [p for p in self.parameters if p.distribution == "grid"]
        combo = None
        if grid:
            combos = list(itertools.product(*(p.values for p in grid)))
            combo = dict(zip([p.field for p in grid], combos[index % len(combos)], strict=True))
        for p in self.parameters:
            width = self._width(p)
            if p.distribution == "grid":
                value = combo[p.field]
            elif p.distribution == "latin_hypercube":
                u = self._lhs[index, lhs_col:lhs_col + width]
                lhs_col += width
                value = p.low + (p.high - p.low) * u
            elif p.distribution == "uniform":
                value = rng.uniform(p.low, p.high, width)
            elif p.distribution == "normal":
                value = rng.normal(p.mean, p.std, width)
            elif p.distribution == "truncated_normal":
                value = _truncated_normal(rng, p, width)
            elif p.distribution == "choice":
                value = [p.values[int(i)] for i in rng.integers(0, len(p.values), width)]
            else:  # seed
                value = [int(i) for i in rng.integers(0, 2**31 - 1, width)]
            out[p.field] = _combine(p, _get(base, p.path, p.field), value, width)
        return out

    def scenario_for(self, index: int, draws: dict[str, Any] | None = None) -> Scenario:
        """The scenario run ``index`` flies (``draws``: its :meth:`draws`, if already known)."""
        draws = self.draws(index) if draws is None else draws
        data = copy.deepcopy(self.base_dict)
        for key, value in draws.items():
            p = next(q for q in self.parameters if q.field == key)
            if p.index is not None:
                vec = list(_get(data, p.path, p.field))
                vec[p.index] = value
                value = vec
            _set(data, p.path, value)
        try:
            return Scenario.from_dict(data)
        except InputError as err:
            raise InputError(err.field, err.value,
                             f"{err.reason} (run {index} of the campaign)") from None

    @property
    def digest(self) -> str:
        """Hash of everything that determines the results."""
        body = {k: v for k, v in self._source.items() if k != "traces"}
        body["base"] = self.base_dict
        return hashlib.sha256(json.dumps(body, sort_keys=True, default=str).encode()).hexdigest()

    def to_dict(self) -> dict[str, Any]:
        """The spec as plain data (for the result store)."""
        return copy.deepcopy(self._source)


def _truncated_normal(rng, p: ParameterSpec, width: int) -> np.ndarray:
    from scipy.stats import truncnorm

    if p.std == 0:
        return np.full(width, min(max(p.mean, p.low), p.high))
    a, b = (p.low - p.mean) / p.std, (p.high - p.mean) / p.std
    return truncnorm.ppf(rng.uniform(0.0, 1.0, width), a, b, loc=p.mean, scale=p.std)


def _combine(p: ParameterSpec, base: Any, value, width: int):
    vals = [float(x) if not isinstance(x, str) else x for x in np.atleast_1d(value)]
    if p.distribution == "seed":
        vals = [int(x) for x in np.atleast_1d(value)]
    is_vec = isinstance(base, list) and p.index is None
    b = base[p.index] if p.index is not None else base
    if is_vec:
        b_list = list(b)
        picked = vals if width == len(b_list) else [vals[0]] * len(b_list)
        return [_op(p, bi, vi) for bi, vi in zip(b_list, picked, strict=True)]
    return _op(p, b, vals[0])


def _op(p: ParameterSpec, base, value):
    if p.mode == "set" or isinstance(value, str):
        return value
    if isinstance(base, bool) or not isinstance(base, int | float):
        raise InputError(f"parameters.{p.field}", base, f"mode {p.mode!r} needs a numeric field")
    return base + value if p.mode == "add" else base * value


def _get(data: Mapping, path: str, shown: str):
    node: Any = data
    for part in path.split("."):
        if not isinstance(node, Mapping) or part not in node:
            raise InputError("field", shown, "is not a field of the base scenario")
        node = node[part]
    if isinstance(node, Mapping):
        raise InputError("field", shown, "is a table, not a numeric field")
    return node


def _set(data: dict, path: str, value) -> None:
    keys = path.split(".")
    node = data
    for k in keys[:-1]:
        node = node[k]
    node[keys[-1]] = value


#: The campaigns shipped in the package (``quadtrack campaign robustness``).
BUILTIN_CAMPAIGNS = ("robustness",)


def campaign_path(name: str | Path):
    """The spec file of a built-in campaign by name, or ``name`` itself if it is a file."""
    from importlib import resources

    if Path(name).exists():
        return name
    if str(name) in BUILTIN_CAMPAIGNS:
        return resources.files("quadtrack").joinpath(f"campaigns/{name}.toml")
    raise InputError("spec", str(name), "is neither a built-in campaign ("
                     + ", ".join(BUILTIN_CAMPAIGNS) + ") nor an existing file")


#: Largest latin-hypercube design drawn up front [bytes] (its rows are not independent).
LHS_MEMORY_LIMIT = 256 * 2**20


def load_campaign_spec(source: str | Path | Mapping[str, Any],
                       base_data: dict | None = None) -> CampaignSpec:
    """Read and validate a campaign spec (a TOML file or a mapping).

    Every error names the file, the field and the value. The base scenario is built and run 0's
    scenario is drawn, so a field that does not exist or a value out of range is caught here,
    before anything runs or is written.

    Parameters
    ----------
    source : path or mapping
    base_data : dict, optional
        The base scenario as plain data (instead of reading the spec's ``scenario``).
    """
    label = None
    if isinstance(source, Mapping):
        data, base_dir = dict(source), "."
    else:
        path = Path(campaign_path(source)) if isinstance(source, str) else Path(source)
        label = str(path)
        from quadtrack._toml import read_toml

        data = read_toml(path, "campaign")
        base_dir = str(path.parent)
    try:
        return _build(data, base_dir, base_data)
    except InputError as err:
        raise (err.from_source(label) if label else err) from None


def _flatten(d: Mapping, prefix: str = "") -> dict:
    out = {}
    for k, val in d.items():
        key = f"{prefix}{k}"
        if isinstance(val, Mapping):
            out.update(_flatten(val, key + "."))
        else:
            out[key] = val
    return out


def _build(data: dict, base_dir: str, base_data: dict | None = None) -> CampaignSpec:
    known = {"name", "scenario", "controllers", "runs", "seed", "parameters", "traces",
             "overrides"}
    for key, value in data.items():
        if key not in known:
            raise InputError(key, value, "unknown key; expected one of " + ", ".join(sorted(known)))
    params = data.get("parameters", [])
    if not isinstance(params, list):
        raise InputError("parameters", params, "must be a list of [[parameters]] tables")
    pspecs = []
    pkeys = {f for f in ParameterSpec.__dataclass_fields__}
    for i, p in enumerate(params):
        if not isinstance(p, Mapping):
            raise InputError(f"parameters[{i}]", p, "must be a table")
        for key, value in p.items():
            if key not in pkeys:
                raise InputError(f"parameters[{i}].{key}", value, "unknown key; expected one of "
                                 + ", ".join(sorted(pkeys)))
        try:
            pspecs.append(ParameterSpec(**p))
        except TypeError:
            raise InputError(f"parameters[{i}]", dict(p), "needs field and distribution") from None
        except InputError as err:
            raise err.within(f"parameters[{i}]") from None
    kwargs = {k: data[k] for k in ("name", "scenario", "controllers", "runs", "seed", "traces")
              if k in data}
    overrides = data.get("overrides", {})
    if not isinstance(overrides, Mapping):
        raise InputError("overrides", overrides, "must be a table of \"dotted.key\" = value")
    spec = CampaignSpec(**kwargs, parameters=tuple(pspecs), base_dir=base_dir,
                        overrides=_flatten(overrides), base_data=base_data,
                        _source=copy.deepcopy(data))
    spec.base  # noqa: B018 - validates the base scenario now
    for i, p in enumerate(spec.parameters):
        try:
            base = _get(spec.base_dict, p.path, p.field)
        except InputError as err:
            raise InputError(f"parameters[{i}].field", p.field, err.reason) from None
        if p.index is not None and not (isinstance(base, list) and p.index < len(base)):
            size = len(base) if isinstance(base, list) else "no"
            raise InputError(f"parameters[{i}].field", p.field,
                             f"component {p.index} is out of range ({p.path} has {size} "
                             "components)")
        target = base[p.index] if p.index is not None else base
        numeric = all(isinstance(x, int | float) and not isinstance(x, bool)
                      for x in (target if isinstance(target, list) else [target]))
        if p.values is not None and numeric and not all(
                isinstance(x, int | float) and not isinstance(x, bool) for x in p.values):
            raise InputError(f"parameters[{i}].values", list(p.values),
                             f"must be numbers ({p.field} is numeric)")
        if not numeric and p.distribution != "choice":
            raise InputError(f"parameters[{i}].field", p.field,
                             "is not a numeric field; only 'choice' can set it")
    lhs = [p for p in spec.parameters if p.distribution == "latin_hypercube"]
    if lhs:
        need = 8 * spec.runs * sum(spec._width(p) for p in lhs)
        if need > LHS_MEMORY_LIMIT:
            raise InputError("runs", spec.runs, f"a latin_hypercube over {spec.runs} runs needs "
                             f"{need / 2**30:.3g} GiB up front (at most "
                             f"{LHS_MEMORY_LIMIT / 2**30:.3g} GiB): use fewer runs or "
                             "'uniform'")
    spec.scenario_for(0)
    return spec
