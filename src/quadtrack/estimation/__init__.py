"""State estimation a controller can fly on: the navigation filter (:mod:`.ekf`)."""

from quadtrack.estimation.ekf import ESTIMATION_KINDS, EstimationSettings

__all__ = ["ESTIMATION_KINDS", "EstimationSettings"]
