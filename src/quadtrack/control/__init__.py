"""Controllers: gains, the paper's options, and the backstepping laws."""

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

from quadtrack.control.flight import Command, FlightController

__all__ += ["Command", "FlightController"]
