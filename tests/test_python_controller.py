"""Controllers written in plain Python fly through the same scenarios, sensors and metrics."""

from __future__ import annotations

import numpy as np
import pytest

import quadtrack as q
from quadtrack.actuation.saturation import rotor_input_box
from quadtrack.errors import InputError
from quadtrack.scenario import load_scenario


def _flight_controller(sc):
    lim = rotor_input_box(sc.actuation.f_max) if sc.actuation.model == "rotors" else None
    return q.FlightController("RAS-BSC", vehicle=sc.model, gains=sc.gains, eso=sc.eso,
                              options=sc.options, dt=sc.simulation.dt, control=sc.control,
                              input_limits=lim)


@pytest.mark.parametrize("name", ["paper", "f450-realistic"])
def test_the_python_loop_is_the_engine(name):
    """FlightController flown by the Python loop reproduces simulate() bit for bit, on the
    paper plant and on the rigid body with rotors, motor lag, GPS, wind and turbulence."""
    sc = load_scenario(name).with_overrides({"simulation.duration": 8.0})
    ref = q.simulate(sc, "RAS-BSC")
    r = q.simulate_python(sc, _flight_controller(sc), name="mine", measurements="output")
    assert r.controller == "mine (Python)" and r.status == ref.status
    np.testing.assert_array_equal(r.data[:, 1:13], ref.data[:, 1:13])
    np.testing.assert_array_equal(r.inputs("commanded"), ref.inputs("commanded"))
    np.testing.assert_array_equal(r.inputs("applied"), ref.inputs("applied"))
    m = q.run_metrics(r)
    assert m["rmse"] == q.run_metrics(ref)["rmse"]


def test_indi_through_the_python_loop_reads_the_accelerometer_as_the_engine():
    """INDI's FlightController flown by the Python loop gets the same specific force (and, on
    the paper plant, the same delivered input) as the engine: bit for bit."""
    sc = q.paper_scenario().with_overrides({"simulation.duration": 8.0})
    ref = q.simulate(sc, "INDI")
    fc = q.FlightController("INDI", vehicle=sc.model, options=sc.options, dt=sc.simulation.dt)
    r = q.simulate_python(sc, fc, name="INDI")
    np.testing.assert_array_equal(r.data[:, 1:13], ref.data[:, 1:13])
    np.testing.assert_array_equal(r.inputs("commanded"), ref.inputs("commanded"))


class Hover:
    """A user's PD controller in plain Python: position and attitude PD on measured rates."""

    def __init__(self, vehicle):
        self.v = vehicle

    def step(self, t, position, attitude, reference, *, velocity=None, angular_rate=None):
        v = self.v
        e = np.asarray(reference["position"]) - position
        a = 1.0 * e - 1.6 * velocity
        u1 = v.mass * (v.gravity + a[2])
        phi_d, theta_d = -a[1] / v.gravity, a[0] / v.gravity
        att_err = np.array([phi_d, theta_d, reference["heading"]]) - attitude
        acc = 25.0 * att_err - 10.0 * angular_rate
        J = np.array(v.inertia)
        return np.array([u1, J[0] * acc[0] / v.arm_length, J[1] * acc[1] / v.arm_length,
                         J[2] * acc[2] / v.yaw_moment_coefficient])

    def apply(self, u_applied):
        self.last = u_applied


def test_a_python_controller_flies_and_is_measured():
    hold = q.SinusoidalTrajectory(amplitude=(0, 0, 0), frequency=(0, 0, 0), phase=(0, 0, 0),
                                  rate=(0, 0, 0), offset=(1.0, -1.0, 2.0), heading=0.0)
    sc = q.Scenario(trajectory=hold, simulation=q.SimulationSettings(duration=15.0),
                    initial=q.InitialState(position=(0, 0, 2), attitude=(0, 0, 0)))
    ctrl = Hover(sc.vehicle)
    r = q.simulate_python(sc, ctrl)
    assert r.ok and np.abs(r.position_error()[-1]).max() < 0.02  # measured 3 mm
    assert np.all(np.abs(ctrl.last) <= q.actuation.input_limits(sc.vehicle, sc.options))
    with pytest.raises(InputError, match="needs step"):
        q.simulate_python(sc, object())
