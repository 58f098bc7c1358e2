"""The vehicle: parameters (Table 1) and the rotor-force map of eq. (1)."""

from quadtrack.vehicle.mixer import (
    MIXER,
    MIXER_INV,
    inputs_from_rotor_forces,
    rotor_forces_from_inputs,
)
from quadtrack.vehicle.params import PAPER_VEHICLE, VehicleParams

__all__ = [
    "MIXER",
    "MIXER_INV",
    "PAPER_VEHICLE",
    "VehicleParams",
    "inputs_from_rotor_forces",
    "rotor_forces_from_inputs",
]
