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


def __getattr__(name: str):
    """``Command`` and ``FlightController`` moved to :mod:`quadtrack.sim.flight` (they fly the
    engine's period); still reachable here."""
    if name in ("Command", "FlightController"):
        from quadtrack.sim import flight

        return getattr(flight, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
