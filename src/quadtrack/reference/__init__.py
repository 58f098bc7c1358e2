"""Reference trajectories ``P_d(t)``, ``psi_d(t)`` with analytic derivatives."""

from quadtrack.reference.trajectory import PAPER_TRAJECTORY, SinusoidalTrajectory

__all__ = ["PAPER_TRAJECTORY", "SinusoidalTrajectory"]
