"""Analysis of results: metrics, and the stability conditions of Theorems 1 and 2."""

from quadtrack.analysis.metrics import (
    control_effort,
    convergence_time,
    max_abs_error,
    peak_to_peak,
    rmse,
    saturated_fraction,
)
from quadtrack.analysis.report import run_metrics

__all__ = [
    "control_effort",
    "convergence_time",
    "max_abs_error",
    "peak_to_peak",
    "rmse",
    "run_metrics",
    "saturated_fraction",
]
