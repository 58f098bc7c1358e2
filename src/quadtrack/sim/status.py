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

#: A run that flew its whole duration but whose largest stage-2 position error along an axis
#: exceeds ``metrics.lost_track_m``: it completed, it did not track.
LOST_TRACK = "lost_track"
#: The statuses of a run that flew its whole duration.
COMPLETED = ("ok", LOST_TRACK)

_AXES = ("x_m", "y_m", "z_m")


def flight_status(status: str, max_error_stage2: dict, limit: float) -> tuple[str, str | None]:
    """The status of a run after the flight: ``lost_track`` for a completed (``ok``) run whose
    largest stage-2 position error along an axis (``max_error_stage2``, metres per axis, as the
    metrics give it; nan where stage 2 was not flown) exceeds ``limit`` [m], with a one-line
    message naming the error, the axis and the limit; otherwise ``(status, None)``."""
    if status != "ok":
        return status, None
    past = [(e, a) for a in _AXES if (e := max_error_stage2.get(a, float("nan"))) > limit]
    if not past:  # nan (stage 2 not flown) is never past the limit
        return status, None
    err, worst = max(past)
    return LOST_TRACK, (f"lost track: the largest stage-2 error, {err:.3g} m in {worst[0]}, "
                        f"exceeds metrics.lost_track_m = {limit:g} m")
