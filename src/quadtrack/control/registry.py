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
:data:`MODULES`, the regenerated dispatch, and its tests; the contract test
(``tests/test_controller_contract.py``) then runs over it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from quadtrack.control import adrc, indi, pid
from quadtrack.control import backstepping as bs
from quadtrack.control import geometric as se3
from quadtrack.control.spec import IO_SIZE, MEASUREMENTS, ControllerSpec

__all__ = ["CONTROLLERS", "CONTROLLER_NAMES", "MEASUREMENTS", "MODULES", "ControllerGains",
           "ControllerSpec", "controller_spec", "pack_gains"]

#: The controller modules, in kind order.
MODULES = (bs, se3, pid, adrc, indi)

#: Every controller, in kind order.
CONTROLLERS: tuple[ControllerSpec, ...] = tuple(
    replace(spec, kind=k, module=module.__name__)
    for k, (module, spec) in enumerate((m, s) for m in MODULES for s in m.SPECS))
#: Controller names, indexed by kind.
CONTROLLER_NAMES: tuple[str, ...] = tuple(c.name for c in CONTROLLERS)
assert len(set(CONTROLLER_NAMES)) == len(CONTROLLER_NAMES), "two controllers share a name"

#: Layout of the ``imu`` block handed to the controllers: body specific force (3) and the input
#: the rotors deliver (4).
IMU_F = indi.IMU_F
IMU_U = indi.IMU_U
IMU_SIZE = indi.IMU_SIZE
#: Sizes of the state and per-period buffers that fit every controller: the I/O block
#: (``spec.IO_*``) and then the largest controller's own scratch.
CS_SIZE = max(c.state_size for c in CONTROLLERS)
AUX_SIZE = IO_SIZE + max(c.aux_size for c in CONTROLLERS)


@dataclass(frozen=True, kw_only=True)
class ControllerGains:
    """Gains of the controllers other than the paper's (whose gains are ``Scenario.gains``):
    one table per controller, ``[controller_gains.SE3]`` in a scenario file.

    Parameters
    ----------
    SE3 : SE3Gains
    PID : PIDGains
    ADRC : ADRCGains
    INDI : INDIGains
    """

    SE3: se3.SE3Gains = field(default_factory=se3.SE3Gains)
    PID: pid.PIDGains = field(default_factory=pid.PIDGains)
    ADRC: adrc.ADRCGains = field(default_factory=adrc.ADRCGains)
    INDI: indi.INDIGains = field(default_factory=indi.INDIGains)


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
    """The gains controller ``name`` flies with in ``scenario``."""
    spec = controller_spec(name)
    if spec.gains is bs.BacksteppingGains:
        return scenario.gains
    return getattr(scenario.controller_gains, name)
