"""Disturbances acting on the plant."""

from quadtrack.disturbance.sinusoid import (
    NO_DISTURBANCE,
    PAPER_DISTURBANCE,
    SinusoidalDisturbance,
)

__all__ = ["NO_DISTURBANCE", "PAPER_DISTURBANCE", "SinusoidalDisturbance"]
