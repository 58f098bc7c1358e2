"""Reference trajectories ``P_d(t)``, ``psi_d(t)`` with analytic derivatives."""

from quadtrack.reference.library import circle, figure_eight, helix, trajectory_from_dict
from quadtrack.reference.min_snap import MinSnapTrajectory
from quadtrack.reference.trajectory import PAPER_TRAJECTORY, SinusoidalTrajectory

__all__ = [
    "PAPER_TRAJECTORY",
    "MinSnapTrajectory",
    "SinusoidalTrajectory",
    "circle",
    "figure_eight",
    "helix",
    "trajectory_from_dict",
]
