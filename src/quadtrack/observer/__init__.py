"""Observers: the extended state observer of eq. (8)."""

from quadtrack.observer.eso import ESO_NAMES, eso_derivative, eso_initial_state

__all__ = ["ESO_NAMES", "eso_derivative", "eso_initial_state"]
