"""The controllers quadtrack flies: a list of modules, each describing its own.

Each module of :data:`MODULES` exports ``SPECS``, its
:class:`~quadtrack.control.spec.ControllerSpec` entries (what a controller is: its name, its source,
the measurements it needs, its gains, its state sizes, its kernels, its diagnostics, its tuning
space and certificate). A controller's kind is its position in :data:`CONTROLLERS`. The compiled
dispatch on the kind (:mod:`quadtrack.control._dispatch`: ``controller_compute``,
``controller_commit``, ``diagnostics_into``, ``uses_estimate``, ``uses_specific_force``) is
generated from these specs by ``python -m quadtrack.control.dispatchgen``; a test regenerates it and
compares.

Adding a controller: its module (``docs/controllers.md`` has a template), one line in
:data:`MODULE_NAMES`, the regenerated dispatch, and its tests; the contract test
(``tests/test_controller_contract.py``) then runs over it.
"""

from __future__ import annotations

from dataclasses import field, make_dataclass, replace
from importlib import import_module
from typing import Any

import numpy as np

from quadtrack.control.spec import IMU_F, IMU_SIZE, IMU_U, IO_SIZE, MEASUREMENTS, ControllerSpec

__all__ = ["CONTROLLERS", "CONTROLLER_NAMES", "IMU_F", "IMU_SIZE", "IMU_U", "MEASUREMENTS",
           "MODULES", "MODULE_NAMES", "ControllerGains",
           "ControllerSpec", "attribute", "controller_spec", "pack_gains", "scenario_eso",
           "scenario_gains"]

#: The controller modules, in kind order: adding a controller is one line here (and the
#: regenerated dispatch).
MODULE_NAMES = (
    "quadtrack.control.backstepping",
    "quadtrack.control.geometric",
    "quadtrack.control.pid",
    "quadtrack.control.adrc",
    "quadtrack.control.indi",
)
MODULES = tuple(import_module(name) for name in MODULE_NAMES)

#: Every controller, in kind order.
CONTROLLERS: tuple[ControllerSpec, ...] = tuple(
    replace(spec, kind=k, module=module.__name__)
    for k, (module, spec) in enumerate((m, s) for m in MODULES for s in m.SPECS))
#: Controller names, indexed by kind.
CONTROLLER_NAMES: tuple[str, ...] = tuple(c.name for c in CONTROLLERS)
assert len(set(CONTROLLER_NAMES)) == len(CONTROLLER_NAMES), "two controllers share a name"

#: Sizes of the state and per-period buffers that fit every controller: the I/O block
#: (``spec.IO_*``) and then the largest controller's own scratch.
CS_SIZE = max(c.state_size for c in CONTROLLERS)
AUX_SIZE = IO_SIZE + max(c.aux_size for c in CONTROLLERS)


def _gains_field(spec: ControllerSpec) -> tuple[str, Any, Any]:
    """The ``controller_gains`` field of ``spec``: spelled ``[controller_gains.NAME]``."""
    meta = {"key": spec.name}
    if spec.paper_tables:  # its own table is optional: the paper's [gains], [eso] otherwise
        return attribute(spec.name), spec.gains | None, field(default=None, metadata=meta)
    return attribute(spec.name), spec.gains, field(default_factory=spec.gains, metadata=meta)


def attribute(name: str) -> str:
    """The Python attribute of controller ``name`` in :class:`ControllerGains` (``RAS-BSC``:
    ``RAS_BSC``)."""
    return name.replace("-", "_")


def _of(self: Any, name: str) -> Any:
    """The table of controller ``name`` (``None``: it flies the paper's tables)."""
    return getattr(self, attribute(controller_spec(name).name))


#: Every controller's gains, one table each: ``[controller_gains.SE3]``,
#: ``[controller_gains.RAS-BSC]`` (with ``[controller_gains.RAS-BSC.eso]``) in a scenario file;
#: ``cg.of("RAS-BSC")`` or ``cg.RAS_BSC`` in Python. The paper's three default to ``None``: they
#: fly the scenario's ``[gains]`` and ``[eso]``, the paper's tables, kept as their alias.
ControllerGains = make_dataclass(
    "ControllerGains", [_gains_field(c) for c in CONTROLLERS], frozen=True, kw_only=True,
    namespace={"of": _of, "__doc__": "Every registered controller's gains (one field per "
               "controller, named as :func:`attribute` spells it)."})
ControllerGains.__module__ = __name__


def controller_spec(name: str) -> ControllerSpec:
    """The registry entry of ``name``."""
    from quadtrack import _validate as v

    v.choice("controller", name, CONTROLLER_NAMES)
    return CONTROLLERS[CONTROLLER_NAMES.index(name)]


def pack_gains(name: str, scenario: Any) -> np.ndarray:
    """The packed gains controller ``name`` flies with in ``scenario``."""
    spec = controller_spec(name)
    return spec.pack(scenario_gains(name, scenario), scenario.control)


def scenario_gains(name: str, scenario: Any) -> Any:
    """The gains controller ``name`` flies with in ``scenario``: its ``[controller_gains.NAME]``
    table, or (for the paper's three, without one) the scenario's ``[gains]``."""
    own = scenario.controller_gains.of(name)
    return scenario.gains if own is None else own


def scenario_eso(name: str, scenario: Any) -> Any:
    """The ESO bandwidths controller ``name`` flies with in ``scenario``: its own table's
    ``eso``, or the scenario's ``[eso]``."""
    eso = getattr(scenario_gains(name, scenario), "eso", None)
    return scenario.eso if eso is None else eso
