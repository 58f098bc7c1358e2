"""Termination status of a run."""

from __future__ import annotations

OK = 0
DIVERGED = 1
NONFINITE_COMMAND = 2
CRASHED = 3

STATUS_NAMES = {
    OK: "ok",
    DIVERGED: "diverged",
    NONFINITE_COMMAND: "nonfinite_command",
    CRASHED: "crashed",
}
STATUS_TEXT = {
    OK: "completed",
    DIVERGED: "stopped: the plant state left its bounds or became non-finite",
    NONFINITE_COMMAND: "stopped: the controller produced a non-finite command (not applied)",
    CRASHED: "crashed: the tilt exceeded plant.crash_tilt_deg, the vehicle left its box or hit "
             "the ground (plant.ground)",
}
#: Why a run stopped as crashed, from its last state (``sim.loop.crash_reason``).
CRASH_TEXT = {
    "tilt": "crashed: the tilt exceeded plant.crash_tilt_deg",
    "box": "crashed: the vehicle left its box (plant.box_min, plant.box_max)",
    "ground": "crashed: the vehicle hit the ground (plant.ground) faster than 1 m/s",
}
