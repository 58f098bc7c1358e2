"""Vehicle parameters, the rotor map (1), the thrust direction B1 and the saturation (3)-(4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadtrack.actuation import input_limits, saturate
from quadtrack.control.options import PaperOptions
from quadtrack.errors import InputError
from quadtrack.plant.thrust import thrust_direction
from quadtrack.vehicle import (
    MIXER,
    PAPER_VEHICLE,
    VehicleParams,
    inputs_from_rotor_forces,
    rotor_forces_from_inputs,
)

finite = st.floats(-50, 50, allow_nan=False)


def test_table1_values():
    v = PAPER_VEHICLE
    assert v.mass == 2.0 and v.inertia == (0.0121, 0.0119, 0.0223)
    assert v.arm_length == 0.225 and v.yaw_moment_coefficient == 0.05 and v.gravity == 9.81
    assert v.u_max == (30.0, 1.8, 1.8, 3.0)
    np.testing.assert_allclose(v.B5, [0.225 / 0.0121, 0.225 / 0.0119, 0.05 / 0.0223])


def test_vehicle_is_frozen_and_validated():
    with pytest.raises(AttributeError):
        PAPER_VEHICLE.mass = 3.0  # type: ignore[misc]
    with pytest.raises(InputError, match=r"mass = -1.0: must be > 0"):
        VehicleParams(mass=-1.0)
    with pytest.raises(InputError, match=r"inertia\[1\] = nan: must be finite"):
        VehicleParams(inertia=(0.01, float("nan"), 0.02))
    with pytest.raises(InputError, match="must have 4 entries"):
        VehicleParams(u_max=(30, 1.8, 1.8))


def test_eq1_matches_its_printed_form():
    F = np.array([1.0, 2.0, 3.0, 4.5])
    u = inputs_from_rotor_forces(F)
    np.testing.assert_allclose(u, [F.sum(), F[1] - F[3], F[2] - F[0], -F[0] + F[1] - F[2] + F[3]])


@settings(deadline=None)
@given(st.lists(finite, min_size=4, max_size=4))
def test_eq1_round_trips(F):
    F = np.array(F)
    np.testing.assert_allclose(rotor_forces_from_inputs(inputs_from_rotor_forces(F)), F,
                               atol=1e-12)
    np.testing.assert_allclose(inputs_from_rotor_forces(rotor_forces_from_inputs(F)), F,
                               atol=1e-12)


def test_mixer_inverse_is_exact():
    np.testing.assert_allclose(MIXER @ rotor_forces_from_inputs(np.eye(4)).T, np.eye(4),
                               atol=1e-15)


@given(st.lists(st.floats(-math.pi, math.pi), min_size=3, max_size=3))
def test_standard_b1_is_a_unit_vector(att):
    assert np.linalg.norm(thrust_direction(att)) == pytest.approx(1.0, abs=1e-12)


def test_printed_b1_is_not_a_unit_vector_and_loses_roll_authority():
    att = np.array([0.3, 0.2, 0.0])
    assert abs(np.linalg.norm(thrust_direction(att, "printed")) - 1.0) > 0.01
    # At psi = 0 the printed y-component is s(phi)s(theta): roll alone moves nothing in y.
    assert thrust_direction([0.3, 0.0, 0.0], "printed")[1] == pytest.approx(0.0)
    assert thrust_direction([0.3, 0.0, 0.0], "standard")[1] == pytest.approx(-math.sin(0.3))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-100, 100), min_size=4, max_size=4))
def test_saturation_never_exceeds_limits_and_reports_both(u):
    lim = input_limits(PAPER_VEHICLE, PaperOptions())
    act = saturate(u, lim)
    assert np.all(np.abs(act.applied) <= lim)
    np.testing.assert_array_equal(act.commanded, u)
    inside = np.abs(u) <= lim
    np.testing.assert_array_equal(act.applied[inside], np.asarray(u)[inside])
    np.testing.assert_array_equal(act.saturated, ~inside)


def test_input_limit_units_option():
    v = PAPER_VEHICLE
    np.testing.assert_allclose(input_limits(v, PaperOptions(u_max_units="input")), v.u_max)
    np.testing.assert_allclose(input_limits(v, PaperOptions(u_max_units="moment")),
                               [30.0, 1.8 / 0.225, 1.8 / 0.225, 3.0 / 0.05])
