"""The paper's plant (2) and the fixed-step RK4 integration."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadtrack.control.options import PaperOptions
from quadtrack.disturbance import NO_DISTURBANCE, SinusoidalDisturbance
from quadtrack.plant import paper_plant_derivative, plant_step
from quadtrack.vehicle import PAPER_VEHICLE

OPTS = PaperOptions()


def test_hover_is_an_equilibrium():
    x = np.zeros(12)
    u = [PAPER_VEHICLE.mass * PAPER_VEHICLE.gravity, 0, 0, 0]
    np.testing.assert_allclose(paper_plant_derivative(x, u, np.zeros(6), PAPER_VEHICLE, OPTS), 0,
                               atol=1e-15)


def test_derivative_matches_eq2_term_by_term():
    v = PAPER_VEHICLE
    x = np.array([1, 2, 3, 0.4, -0.5, 0.6, 0.1, -0.2, 0.3, 0.7, -0.8, 0.9])
    u = np.array([21.0, 0.5, -0.3, 1.2])
    d = np.array([0.1, -0.2, 0.3, 0.04, -0.05, 0.06])
    f, t, p = x[6:9]
    B1 = np.array([math.cos(f) * math.sin(t) * math.cos(p) + math.sin(f) * math.sin(p),
                   math.cos(f) * math.sin(t) * math.sin(p) - math.sin(f) * math.cos(p),
                   math.cos(f) * math.cos(t)])
    acc = (-np.array(v.translational_damping) * x[3:6] - [0, 0, v.mass * v.gravity] + B1 * u[0]
           + d[:3]) / v.mass
    J = np.array(v.inertia)
    # option d2 = "angular_acceleration": J theta'' = -L2 theta' + B2 U2 + J d2
    ang = (-np.array(v.rotational_damping) * x[9:12] + v.B2 * u[1:] + J * d[3:]) / J
    out = paper_plant_derivative(x, u, d, v, OPTS)
    np.testing.assert_allclose(out, np.concatenate([x[3:6], acc, x[9:12], ang]), rtol=1e-14)
    ang_torque = (-np.array(v.rotational_damping) * x[9:12] + v.B2 * u[1:] + d[3:]) / J
    out_t = paper_plant_derivative(x, u, d, v, OPTS.replace(d2="torque"))
    np.testing.assert_allclose(out_t[9:12], ang_torque, rtol=1e-14)


def test_plant_never_clips():
    big = [1000.0, 100.0, -100.0, 50.0]
    out = paper_plant_derivative(np.zeros(12), big, np.zeros(6), PAPER_VEHICLE, OPTS)
    assert out[5] == pytest.approx(1000.0 / 2.0 - 9.81)
    assert out[9] == pytest.approx(0.225 * 100.0 / 0.0121)


def test_rk4_is_fourth_order():
    """Error of one held interval against a 512-substep solution falls by 2^4 per halving."""
    dist = SinusoidalDisturbance(onset=0.0, d1_amplitude=(0.5, 0.4, 0.3), d1_frequency=(2, 3, 4),
                                 d2_amplitude=(3.0, 2.0, 1.0), d2_frequency=(5, 4, 3))
    x0 = np.array([0, 0, 0, 1.0, -0.5, 0.2, 0.3, -0.2, 0.1, 2.0, -1.5, 1.0])
    u = np.array([25.0, 0.8, -0.6, 1.5])
    T = 0.4
    ref = plant_step(x0, u, 0.3, T, PAPER_VEHICLE, dist, OPTS, substeps=512)
    errs = [np.max(np.abs(plant_step(x0, u, 0.3, T, PAPER_VEHICLE, dist, OPTS, substeps=n) - ref))
            for n in (4, 8, 16, 32)]
    orders = [math.log2(errs[i] / errs[i + 1]) for i in range(3)]
    assert all(3.8 < p < 4.2 for p in orders), orders


def test_plant_step_zero_order_hold_and_exact_steady_state():
    x = np.zeros(12)
    x[3] = 1.0  # moving at 1 m/s in x with hover thrust: only drag acts
    u = [PAPER_VEHICLE.mass * PAPER_VEHICLE.gravity, 0, 0, 0]
    out = plant_step(x, u, 0.0, 1.0, PAPER_VEHICLE, NO_DISTURBANCE, OPTS, substeps=64)
    k = PAPER_VEHICLE.translational_damping[0] / PAPER_VEHICLE.mass
    assert out[3] == pytest.approx(math.exp(-k), rel=1e-12)
    assert out[0] == pytest.approx((1 - math.exp(-k)) / k, rel=1e-12)
