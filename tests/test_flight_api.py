"""The embedding API: what a user flying FlightController inside another simulator relies on."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import quadtrack as q
from quadtrack.errors import InputError, NonFiniteCommand

REF = {"position": [1.0, -0.5, 2.0], "velocity": [0.0, 0.0, 0.0], "heading": 0.2}


def _steps(fc, n=40, apply=None):
    cmd = None
    for k in range(n):
        cmd = fc.step(k * 0.0025, [0.0, 0.0, 1.5], [0.01, -0.02, 0.0], REF)
        if apply is not None:
            apply(fc, cmd)
    return cmd


def test_delivered_input_drives_the_observer_and_applied_input_drives_zeta():
    """``apply(u_applied, u_delivered=...)``: over a period the ESO evolves as if fed
    ``u_delivered``, zeta as if fed ``u_applied`` (one period: afterwards the commands differ)."""
    def lagged(cmd):
        return cmd.u_saturated * np.array([0.9, 0.5, 0.5, 0.5])

    split = q.FlightController("RAS-BSC")
    eso_like = q.FlightController("RAS-BSC")
    zeta_like = q.FlightController("RAS-BSC")
    _steps(split, 2, apply=lambda fc, c: fc.apply(c.u_saturated, u_delivered=lagged(c)))
    _steps(eso_like, 2, apply=lambda fc, c: fc.apply(lagged(c)))
    _steps(zeta_like, 2, apply=lambda fc, c: fc.apply(c.u_saturated))
    assert split.estimate == eso_like.estimate
    np.testing.assert_array_equal(split.zeta[1], zeta_like.zeta[1])
    assert split.estimate != zeta_like.estimate
    assert not np.array_equal(split.zeta[1], eso_like.zeta[1])


def test_explicit_estimate_takes_over_mid_flight_without_a_kick():
    """Taking over a vehicle flying at 2 m/s: with the estimate given, the first command holds
    the flight (thrust near m g, no large moment); the ESO starting from rest does not."""
    v = [2.0, 0.0, 0.0]
    ref = {"position": [0.0, 0.0, 2.0], "velocity": v, "heading": 0.0}
    take = q.FlightController("RAS-BSC")
    take.reset(estimate={"position": [0, 0, 2], "velocity": v, "attitude": [0, 0, 0]})
    cold = q.FlightController("RAS-BSC")
    c_take = take.step(0.0, [0, 0, 2], [0, 0, 0], ref)
    c_cold = cold.step(0.0, [0, 0, 2], [0, 0, 0], ref)
    weight = q.PAPER_VEHICLE.mass * q.PAPER_VEHICLE.gravity
    assert c_take.thrust == pytest.approx(weight, rel=0.02)
    assert abs(c_take.desired_attitude[1]) < 0.02  # no pitch command: it is on the reference
    assert abs(c_cold.desired_attitude[1]) > 5 * abs(c_take.desired_attitude[1])
    assert take.estimate["est_vx"] == 2.0
    with pytest.raises(InputError, match=r"estimate\.speed"):
        take.reset(estimate={"speed": [0, 0, 0]})
    take.reset()
    assert take.estimate["est_vx"] == 0.0


def test_commands_as_thrust_and_body_moments():
    cmd = _steps(q.FlightController("RAS-BSC"), n=3)
    V = q.PAPER_VEHICLE
    assert cmd.thrust == cmd.u[0]
    np.testing.assert_allclose(cmd.moments, [V.arm_length * cmd.u[1], V.arm_length * cmd.u[2],
                                             V.yaw_moment_coefficient * cmd.u[3]])
    np.testing.assert_allclose(cmd.rotor_forces, q.vehicle.rotor_forces_from_inputs(cmd.u))


def test_never_a_nonfinite_command_for_finite_inputs():
    fc = q.FlightController("RAS-BSC")
    _steps(fc, n=5)
    before = fc.estimate
    with pytest.raises(NonFiniteCommand):
        fc.step(1.0, [1e154, 0.0, 0.0], [0.0, 0.0, 0.0], REF)
    assert fc.estimate == before  # state untouched: the controller flies on
    cmd = fc.step(1.0, [0.0, 0.0, 1.5], [0.0, 0.0, 0.0], REF)
    assert np.all(np.isfinite(cmd.u))
    with pytest.raises(InputError, match="u_applied"):
        fc.apply(np.full(4, 1e300))
    with pytest.raises(InputError, match="u_delivered"):
        fc.apply(u_delivered=[0.0, math.inf, 0.0, 0.0])
    with pytest.raises(InputError, match=r"position\[1\]"):
        fc.step(2.0, [0.0, math.nan, 0.0], [0.0, 0.0, 0.0], REF)
    with pytest.raises(InputError, match=r"reference\.heading"):
        fc.step(2.0, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], {**REF, "heading": math.inf})
    with pytest.raises(InputError, match="position"):
        fc.step(2.0, [0.0, 0.0], [0.0, 0.0, 0.0], REF)
    with pytest.raises(InputError, match="attitude"):
        fc.step(2.0, [0.0, 0.0, 0.0], ["a", 0.0, 0.0], REF)


@pytest.mark.parametrize("att", [(0.1, -0.2, 0.3), (-0.5, 0.4, -2.9), (0.0, 0.0, math.pi / 2)])
def test_quaternion_helpers_name_their_order(att):
    from scipy.spatial.transform import Rotation

    r = Rotation.from_euler("ZYX", att[::-1])  # intrinsic yaw, pitch, roll
    xyzw = r.as_quat()  # scipy: scalar last
    np.testing.assert_allclose(q.euler_from_quaternion(xyzw, order="xyzw"), att, atol=1e-12)
    wxyz = np.roll(xyzw, 1)
    np.testing.assert_allclose(q.euler_from_quaternion(wxyz, order="wxyz"), att, atol=1e-12)
    back = q.quaternion_from_euler(*att, order="xyzw")
    np.testing.assert_allclose(np.abs(back @ xyzw), 1.0, atol=1e-12)  # same rotation
    with pytest.raises(InputError, match="order"):
        q.euler_from_quaternion(xyzw, order="xyz")
    with pytest.raises(TypeError):
        q.euler_from_quaternion(xyzw)  # no default order


def test_the_flight_preset_starts_at_the_measurement():
    """FlightController's default starts the ESO and the filters at the first measurement: no
    observer peaking at take-over (the paper's zero start commands the saturation limits)."""
    fc = q.FlightController("RAS-BSC")
    paper = q.FlightController("RAS-BSC", options=q.preset("matched"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = fc.step(0.0, [0, 0, 1], [0, 0, 0], {**REF, "position": [0, 0, 1]})
        b = paper.step(0.0, [0, 0, 1], [0, 0, 0], {**REF, "position": [0, 0, 1]})
    weight = q.PAPER_VEHICLE.mass * q.PAPER_VEHICLE.gravity
    assert a.thrust == pytest.approx(weight, rel=1e-6)
    limits = q.actuation.input_limits(q.PAPER_VEHICLE, q.preset("matched"))
    assert np.all(np.abs(a.u) < limits)
    assert abs(b.u[3]) > 100 * limits[3]  # the zero start commands 300 x the yaw limit
