"""Controllers: one module per law (each declares itself, :mod:`quadtrack.control.spec`), the
registry that lists them, their gains and the paper's options. :class:`~quadtrack.FlightController`,
which flies one period at a time, is :mod:`quadtrack.sim.flight` (it runs the engine's period)."""

from quadtrack.control.gains import (
    PAPER_ESO,
    PAPER_GAINS,
    BacksteppingGains,
    ControlSettings,
    ESOParams,
)
from quadtrack.control.options import OPTION_CHOICES, PRESETS, PaperOptions, preset
from quadtrack.control.registry import CONTROLLER_NAMES, CONTROLLERS, ControllerSpec

__all__ = [
    "CONTROLLERS",
    "CONTROLLER_NAMES",
    "OPTION_CHOICES",
    "PAPER_ESO",
    "PAPER_GAINS",
    "PRESETS",
    "BacksteppingGains",
    "ControlSettings",
    "ControllerSpec",
    "ESOParams",
    "PaperOptions",
    "preset",
]

