"""Metric definitions on signals with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadtrack.analysis import (
    control_effort,
    convergence_time,
    max_abs_error,
    peak_to_peak,
    rmse,
    saturated_fraction,
)

t = np.arange(0, 10.0001, 0.01)


def test_convergence_time_of_an_exponential():
    e = 2.0 * np.exp(-t)
    # |e| <= 0.1 from t = ln 20 on; the first sample inside the band
    expected = t[np.argmax(e <= 0.1)]
    assert convergence_time(t, e, 0.1) == pytest.approx(expected)
    assert abs(expected - math.log(20)) < 0.01


def test_convergence_time_counts_the_last_exit_and_the_window():
    e = np.where((t > 2) & (t < 3), 1.0, 0.0)  # leaves the band between 2 and 3 s
    assert convergence_time(t, e, 0.5) == pytest.approx(3.0)
    assert convergence_time(t, e, 0.5, window=(4.0, 10.0)) == 0.0
    assert convergence_time(t, e, 0.5, window=(1.0, 10.0)) == pytest.approx(2.0)  # from t0
    assert math.isnan(convergence_time(t, np.ones_like(t), 0.5))  # never converges
    assert math.isnan(convergence_time(t, np.where(t > 9.99, np.nan, 0.0), 0.5))
    with pytest.raises(ValueError):
        convergence_time(t, e, 0.0)


def test_peak_to_peak_rmse_max():
    e = 0.3 * np.sin(2 * np.pi * t) + 0.1
    assert peak_to_peak(t, e) == pytest.approx(0.6, abs=1e-6)
    assert rmse(t[:-1], e[:-1]) == pytest.approx(math.sqrt(0.3**2 / 2 + 0.1**2), rel=1e-6)
    assert max_abs_error(t, e) == pytest.approx(0.4, abs=1e-6)
    assert peak_to_peak(t, e, window=(0.0, 0.25)) == pytest.approx(0.3, abs=1e-3)


def test_saturated_fraction_and_effort():
    cmd = np.zeros((len(t), 2))
    app = cmd.copy()
    app[:100, 0] = 1.0  # channel 0 differs on 100 of 1001 samples
    np.testing.assert_allclose(saturated_fraction(t, cmd, app), [100 / 1001, 0.0])
    u = np.column_stack([np.full_like(t, 2.0), np.where(t < 5, 1.0, 0.0)])
    # zero-order hold: integral u^2 dt = 4 * 10 and 1 * 5
    np.testing.assert_allclose(control_effort(t, u), [40.0, 5.0], rtol=1e-9)
