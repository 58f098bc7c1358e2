"""The full 6-DoF plant and rotor-level actuation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import quadtrack as q
from quadtrack.actuation.actuate import actuate_into
from quadtrack.actuation.rotors import (
    AC_DESAT,
    AC_FMAX,
    AC_KF,
    AC_KIND,
    AC_SIZE,
    ACT_ROTORS,
    DESAT_CLIP,
    DESAT_RP_THRUST_YAW,
    REPORT_TOL,
    allocate,
)
from quadtrack.analysis import run_metrics
from quadtrack.plant import euler_from_quaternion_wxyz, plant_step, quaternion_wxyz_from_euler
from quadtrack.reference import SinusoidalTrajectory
from quadtrack.scenario import ActuationSettings, PlantSettings, load_scenario
from quadtrack.vehicle import inputs_from_rotor_forces


@pytest.fixture(scope="module")
def realistic():
    sc = load_scenario("f450-realistic")
    return sc, {c: q.simulate(sc, c) for c in ("RAS-BSC", "RA-BSC", "BSC")}


def test_reduced_rigid_body_agrees_with_the_paper_model():
    """No gyroscopic terms, per-channel saturation, perfect sensors: the rigid body flies the
    paper's study like eq. (2) (``flight`` preset: the paper's zero start-up tilts RA-BSC past
    90 deg, where Euler angles and the rigid body part ways). Measured: max |dP| 0.038 m (BSC),
    convergence times within 0.13 s, peak-to-peak within 0.4 %."""
    sc = q.Scenario()
    rb = sc.replace(plant=PlantSettings(model="rigid_body", gyroscopic=False,
                                        rotor_gyroscopic=False))
    for c in ("BSC", "RA-BSC", "RAS-BSC"):
        ref, r = q.simulate(sc, c), q.simulate(rb, c)
        assert r.ok and ref.ok
        assert np.max(np.abs(r.data[:, 1:4] - ref.data[:, 1:4])) < 0.1, c
        ma, mb = run_metrics(ref), run_metrics(r)
        for k in ("x", "y", "z", "heading"):
            assert abs(ma["convergence_time_s"][k] - mb["convergence_time_s"][k]) < 0.2, (c, k)
        for k, val in ma["peak_to_peak"].items():
            assert mb["peak_to_peak"][k] == pytest.approx(val, rel=0.02), (c, k)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-1.4, 1.4), min_size=3, max_size=3))
def test_euler_quaternion_round_trip(att):
    q4 = quaternion_wxyz_from_euler(*att)
    assert np.linalg.norm(q4) == pytest.approx(1.0)
    np.testing.assert_allclose(euler_from_quaternion_wxyz(q4), att, atol=1e-9)


def test_attitude_stays_a_valid_rotation():
    sc = load_scenario("f450-realistic")
    x = np.array(sc.initial.rigid_body_state())
    x[10:13] = [3.0, -2.0, 5.0]  # tumbling
    plant = PlantSettings(model="rigid_body")
    rng = np.random.default_rng(0)
    for k in range(2000):
        u = np.array([20.0, *rng.normal(0, 0.5, 3)])
        x = plant_step(x, u, k * 0.0025, 0.0025, sc.vehicle, sc.disturbance, sc.options,
                       plant=plant)
        assert abs(np.linalg.norm(x[6:10]) - 1.0) < 1e-12
    w, a, b, c = x[6:10]
    R = np.array([[1 - 2 * (b * b + c * c), 2 * (a * b - w * c), 2 * (a * c + w * b)],
                  [2 * (a * b + w * c), 1 - 2 * (a * a + c * c), 2 * (b * c - w * a)],
                  [2 * (a * c - w * b), 2 * (b * c + w * a), 1 - 2 * (a * a + b * b)]])
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_gyroscopic_term_conserves_angular_momentum():
    """Torque-free, undamped: |J omega| is constant while omega precesses."""
    v = q.VehicleParams(rotational_damping=(0, 0, 0))
    x = np.zeros(17)
    x[6] = 1.0
    x[10:13] = [2.0, 0.3, 5.0]
    h0 = np.array(v.inertia) * x[10:13]
    plant = PlantSettings(model="rigid_body", rotor_gyroscopic=False)
    u = np.array([0.0, 0.0, 0.0, 0.0])
    for k in range(400):
        x = plant_step(x, u, k * 0.0025, 0.0025, v, q.SinusoidalDisturbance(onset=1e9),
                       q.PaperOptions(), plant=plant)
    h1 = np.array(v.inertia) * x[10:13]
    assert np.linalg.norm(h1) == pytest.approx(np.linalg.norm(h0), rel=1e-9)
    assert not np.allclose(x[10:13], [2.0, 0.3, 5.0], atol=1e-3)  # it did precess


def test_hover_with_motor_dynamics_settles_at_the_expected_rotor_force():
    sc = load_scenario("f450-realistic").with_overrides({
        "sensors.enabled": False, "mismatch.mass": 1.0, "mismatch.inertia": [1, 1, 1],
        "disturbance.onset": 1e9, "initial.position": [0.0, 0.0, 1.0],
        "initial.attitude": [0.0, 0.0, 0.0], "simulation.duration": 20.0})
    sc = sc.replace(wind=q.Scenario().wind,
                    trajectory=SinusoidalTrajectory(amplitude=(0, 0, 0), rate=(0, 0, 0),
                                                    offset=(0.0, 0.0, 1.0)))
    r = q.simulate(sc, "RAS-BSC")
    assert r.ok
    late = r.t > 15
    hover = sc.vehicle.mass * sc.vehicle.gravity / 4
    for i in range(1, 5):
        np.testing.assert_allclose(r[f"F{i}"][late], hover, atol=1e-6)
    kf = sc.actuation.thrust_coefficient
    np.testing.assert_allclose(r["rotor_speed_1"][late], np.sqrt(hover / kf), rtol=1e-6)


def test_rotor_forces_never_leave_their_limits(realistic):
    sc, runs = realistic
    fmax = sc.actuation.f_max
    for c, r in runs.items():
        F = np.stack([r[f"F{i}"] for i in range(1, 5)], axis=1)
        assert F.min() >= 0.0 and F.max() <= fmax * (1 + 1e-12), c
        assert np.all(np.isfinite(r.inputs("applied")))
    # BSC drives the rotors to their limits (measured: 15 % of the flight), so the test bites
    assert run_metrics(runs["BSC"])["saturated_fraction"]["u1"] > 0.05


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-40, 60), min_size=4, max_size=4),
       st.sampled_from(["rp_thrust_yaw", "clip"]))
def test_allocation_respects_limits_and_round_trips(u, mode):
    u = np.array(u)
    F = allocate(u, 7.5, mode)
    assert np.all(F >= 0.0) and np.all(F <= 7.5)
    Fu = np.linalg.solve(np.array([[1, 1, 1, 1], [0, 1, 0, -1], [-1, 0, 1, 0], [-1, 1, -1, 1]],
                                  float), u)
    if np.all((Fu >= 0) & (Fu <= 7.5)):  # feasible: realised exactly
        np.testing.assert_allclose(F, Fu, atol=1e-12)
        np.testing.assert_allclose(inputs_from_rotor_forces(F), u, atol=1e-12)


def test_desaturation_gives_up_yaw_first():
    u = np.array([20.0, 1.0, -0.5, 12.0])  # thrust and roll/pitch fit, that much yaw does not
    F = allocate(u, 7.5)
    got = inputs_from_rotor_forces(F)
    np.testing.assert_allclose(got[:3], u[:3], atol=1e-12)
    assert 0 < got[3] < u[3]
    assert F.max() == pytest.approx(7.5) or F.min() == pytest.approx(0.0)
    clip = inputs_from_rotor_forces(allocate(u, 7.5, "clip"))
    assert not np.allclose(clip[:3], u[:3])  # naive clipping loses roll/pitch/thrust too
    # roll/pitch spread beyond f_max: scaled, direction kept
    big = inputs_from_rotor_forces(allocate(np.array([15.0, 10.0, 5.0, 0.0]), 7.5))
    assert big[1] / big[2] == pytest.approx(2.0)


def _actuate_rotors(u, f_max, mode):
    ac = np.zeros(AC_SIZE)
    ac[AC_KIND], ac[AC_FMAX], ac[AC_KF], ac[AC_DESAT] = ACT_ROTORS, f_max, 1e-5, mode
    F, u_app, u_plant = np.zeros(4), np.zeros(4), np.zeros(4)
    actuate_into(np.asarray(u, float), True, ac, np.full(4, 1e9), False, F, u_app, u_plant)
    return F, u_app


def test_rotors_report_a_channel_they_deliver_exactly_as_commanded():
    """With yaw cut, eq. (1) of the allocated forces gives roll and pitch back only to within
    rounding (here -4.4e-16 each); the actuation reports them as commanded, so that `applied !=
    commanded` means cut (the saturated fraction, PID's and SE3's conditional integration)."""
    u = np.array([17.739233746429086, -0.9208531449445188, -1.8361059042552212,
                  -19.338894578858834])
    F, u_app = _actuate_rotors(u, 7.5, DESAT_RP_THRUST_YAW)
    raw = inputs_from_rotor_forces(F)
    assert np.any(raw[:3] != u[:3])  # the rounding the report removes
    assert np.all(u_app[:3] == u[:3])
    assert abs(u_app[3]) < abs(u[3]) - 1.0 and u_app[3] == pytest.approx(raw[3], abs=1e-12)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-40, 60), min_size=4, max_size=4),
       st.sampled_from([DESAT_RP_THRUST_YAW, DESAT_CLIP]))
def test_the_rotors_report_is_what_the_forces_deliver(u, mode):
    """Every reported channel is eq. (1) of the allocated forces to within REPORT_TOL, and
    differs from its command only by more than that."""
    F, u_app = _actuate_rotors(u, 7.5, mode)
    raw = inputs_from_rotor_forces(F)
    tol = REPORT_TOL * 7.5
    assert np.all(np.abs(u_app - raw) <= tol)
    for i in range(4):
        assert u_app[i] == u[i] or abs(u_app[i] - u[i]) > tol


def test_rotor_actuation_needs_the_rigid_body():
    with pytest.raises(q.InputError, match=r"actuation\.model"):
        q.Scenario(actuation=ActuationSettings(model="rotors"))
