"""Controllers: gains, the paper's options, and the backstepping laws."""

from quadtrack.control.gains import PAPER_ESO, PAPER_GAINS, BacksteppingGains, ESOParams
from quadtrack.control.options import OPTION_CHOICES, PRESETS, PaperOptions, preset

__all__ = [
    "OPTION_CHOICES",
    "PAPER_ESO",
    "PAPER_GAINS",
    "PRESETS",
    "BacksteppingGains",
    "ESOParams",
    "PaperOptions",
    "preset",
]

from quadtrack.control.flight import Command, FlightController

__all__ += ["Command", "FlightController"]
