"""The extended state observer (8)."""

from __future__ import annotations

import numpy as np
import pytest

import quadtrack as q
from quadtrack.analysis.stability import check_stability
from quadtrack.disturbance import SinusoidalDisturbance
from quadtrack.observer import eso_derivative, eso_initial_state
from quadtrack.reference import SinusoidalTrajectory
from quadtrack.scenario import InitialState, SimulationSettings


def test_eso_is_exact_on_its_own_model():
    """With X_hat = X the ESO's derivative equals the augmented dynamics (5)."""
    v = q.PAPER_VEHICLE
    x_hat = np.array([1, 2, 3, 0.1, 0.2, 0.3, 0.01, 0.02, 0.03,
                      0.05, -0.04, 0.3, 0.1, 0.2, -0.1, 0.5, -0.4, 0.3])
    y = np.concatenate([x_hat[0:3], x_hat[9:12]])
    u = np.array([20.0, 0.1, -0.2, 0.3])
    d = eso_derivative(x_hat, y, u, v, q.ESOParams(), q.PaperOptions())
    np.testing.assert_allclose(d[0:3], x_hat[3:6])
    np.testing.assert_allclose(d[6:9], 0.0)
    np.testing.assert_allclose(d[9:12], x_hat[12:15])
    np.testing.assert_allclose(d[15:18], 0.0)
    np.testing.assert_allclose(d[12:15], x_hat[15:18] - np.array(v.rotational_damping) / np.array(
        v.inertia) * x_hat[12:15] + v.B5 * u[1:])


def test_eso_initial_state_options():
    y0 = [-5, 3, 0, 0, 0, 0.1]
    assert np.all(eso_initial_state(y0, q.PaperOptions(eso_init="zero")) == 0)
    xh = eso_initial_state(y0, q.PaperOptions(eso_init="measured"))
    np.testing.assert_array_equal(xh[0:3], y0[:3])
    np.testing.assert_array_equal(xh[9:12], y0[3:])
    assert np.all(xh[[3, 4, 5, 6, 7, 8, 12, 13, 14, 15, 16, 17]] == 0)


@pytest.mark.parametrize("controller", ["RA-BSC", "RAS-BSC"])
def test_eso_converges_to_a_known_constant_disturbance(controller):
    d1 = (0.3, -0.2, 0.4)  # N
    d2 = (0.5, -0.4, 0.2)  # rad/s^2 (option d2 = angular_acceleration)
    sc = q.Scenario(
        disturbance=SinusoidalDisturbance(onset=0.0, d1_amplitude=(0, 0, 0),
                                          d2_amplitude=(0, 0, 0), d1_offset=d1, d2_offset=d2),
        trajectory=SinusoidalTrajectory(amplitude=(0, 0, 0), rate=(0, 0, 0),
                                        offset=(1.0, -1.0, 2.0)),
        initial=InitialState(position=(0.0, 0.0, 0.0)),
        simulation=SimulationSettings(duration=20.0),
    )
    r = q.simulate(sc, controller)
    assert r.ok
    late = r.t >= 15.0
    # Measured over [15, 20] s: max |error| 1.5e-6 (X3) and 5.2e-6 (X6), at 20 s below 1e-6 and
    # still decaying (what remains is the discretisation of the ESO over a period with the
    # measurement held, which fades as the vehicle settles).
    for ax, true in zip("xyz", np.array(d1) / 2.0, strict=True):
        np.testing.assert_allclose(r[f"X3_{ax}"][late], true)
        err = np.abs(r[f"est_X3_{ax}"][late] - true)
        assert err.max() < 5e-6 and err[-1] < 1e-6 and err[-1] < 0.5 * err[0]
    for ax, true in zip(("phi", "theta", "psi"), d2, strict=True):
        err = np.abs(r[f"est_X6_{ax}"][late] - true)
        assert err.max() < 2e-5 and err[-1] < 3e-6 and err[-1] < 0.5 * err[0]


def test_eso_error_within_theorem1_bounds_on_the_paper_flight(matched_runs):
    """Ultimate bounds (21), with H1, H2 from the derivative of (60)."""
    r = matched_runs["RAS-BSC"]
    H1 = np.sqrt(3) * 0.1 * 0.1 / 2.0  # ||d/dt d1/m||
    H2 = np.sqrt(3) * 0.15 * 0.3  # ||d/dt d2|| (angular acceleration)
    rep = check_stability(H1=H1, H2=H2).theorem1
    assert rep.holds
    late = r.t >= 60.0
    pairs = {"X1": ("x", "est_x"), "X3": ("X3_x", "est_X3_x"), "X4": ("psi", "est_psi"),
             "X6": ("X6_phi", "est_X6_phi")}
    for key, (true, est) in pairs.items():
        err = np.max(np.abs(r[true][late] - r[est][late]))
        assert err <= rep.error_bounds[key], (key, err, rep.error_bounds[key])
