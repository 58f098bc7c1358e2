"""Actuation: commanded input to applied input, reporting both."""

from quadtrack.actuation.saturation import Actuation, input_limits, saturate

__all__ = ["Actuation", "input_limits", "saturate"]
