"""Plants: the paper's model (2) and its RK4 integration."""

from quadtrack.plant.paper import paper_plant_derivative, plant_step
from quadtrack.plant.thrust import thrust_direction

__all__ = ["paper_plant_derivative", "plant_step", "thrust_direction"]
