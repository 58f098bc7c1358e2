"""Plants: the paper's model (2) and a full 6-DoF rigid body, integrated by fixed-step RK4."""

from quadtrack.plant.integrate import plant_step, specific_force
from quadtrack.plant.paper import paper_plant_derivative
from quadtrack.plant.rigid_body import euler_from_quaternion_wxyz, quaternion_wxyz_from_euler
from quadtrack.plant.thrust import thrust_direction

__all__ = [
    "euler_from_quaternion_wxyz",
    "paper_plant_derivative",
    "plant_step",
    "quaternion_wxyz_from_euler",
    "specific_force",
    "thrust_direction",
]
