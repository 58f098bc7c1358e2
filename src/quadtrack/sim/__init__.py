"""The simulation engine: compiled closed loop, result object."""

from quadtrack.sim.engine import pack, simulate
from quadtrack.sim.layout import COLUMNS, UNITS
from quadtrack.sim.python_loop import simulate_python
from quadtrack.sim.result import SimResult

__all__ = ["COLUMNS", "UNITS", "SimResult", "pack", "simulate", "simulate_python"]
