"""INDI and what it measures: the accelerometer's truth, the noise draws it adds, its external
force estimate, and a step flown on the rotor speeds.

Measured: at hover on the paper plant the specific force is (0, 0, g) to 1e-15; a constant 0.6 N
force is estimated to 1e-7 (its drag included) after 20 s; a 1 m step on the rigid body with
40 ms motor lag leaves 1.4 mm after 20 s (SE3 1.2 mm, RAS-BSC 1.9 mm) without overshoot.
"""

from __future__ import annotations

import numpy as np

import quadtrack as q
from quadtrack.disturbance import SinusoidalDisturbance
from quadtrack.plant import specific_force
from quadtrack.scenario.realism import ActuationSettings, PlantSettings
from quadtrack.sensors.model import SensorSettings


def _hold(point):
    return q.SinusoidalTrajectory(amplitude=(0, 0, 0), frequency=(0, 0, 0), phase=(0, 0, 0),
                                  rate=(0, 0, 0), offset=point)


def test_specific_force_at_hover_in_free_fall_and_on_the_ground():
    v, opts = q.PAPER_VEHICLE, q.PaperOptions()
    calm = SinusoidalDisturbance(onset=1e9)
    x = np.zeros(12)
    x[2] = 1.0
    hover = [v.mass * v.gravity, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(specific_force(x, hover, 0.0, v, calm, opts), [0, 0, v.gravity],
                               atol=1e-14)
    np.testing.assert_allclose(specific_force(x, np.zeros(4), 0.0, v, calm, opts), 0.0,
                               atol=1e-14)  # free fall: an accelerometer reads nothing
    ground = PlantSettings(ground=1.0)
    np.testing.assert_allclose(specific_force(x, np.zeros(4), 0.0, v, calm, opts, plant=ground),
                               [0, 0, v.gravity], atol=1e-14)  # the ground carries it
    x[6] = 0.3  # rolled, at rest: only the thrust is felt, along body z
    np.testing.assert_allclose(specific_force(x, hover, 0.0, v, calm, opts), [0, 0, v.gravity],
                               atol=1e-14)


def test_adding_the_accelerometer_leaves_the_other_channels_draws_unchanged():
    s = SensorSettings(enabled=True, seed=7)
    noise = s.noise(100)
    assert noise.shape == (101, 15)
    old = np.random.default_rng(7).standard_normal((101, 12))
    np.testing.assert_array_equal(noise[:, :12], old)


def test_external_force_and_angular_acceleration_estimates():
    d1 = (0.6, -0.3, 0.4)
    d2 = (0.02, -0.01, 0.005)
    dist = SinusoidalDisturbance(onset=0.0, d1_amplitude=(0, 0, 0), d2_amplitude=(0, 0, 0),
                                 d1_offset=d1, d2_offset=d2)
    sc = q.Scenario(disturbance=dist, trajectory=_hold((0.0, 0.0, 2.0)),
                    initial=q.InitialState(position=(0.0, 0.0, 2.0), attitude=(0, 0, 0)),
                    simulation=q.SimulationSettings(duration=20.0))
    r = q.simulate(sc, "INDI")
    df = r.to_pandas()
    fext = df[["fext_x", "fext_y", "fext_z"]].to_numpy()[-1]
    # the external force is the disturbance and the drag of what motion is left
    v = df[["vx", "vy", "vz"]].to_numpy()[-1]
    drag = np.array(sc.vehicle.translational_damping) * v
    np.testing.assert_allclose(fext, (np.array(d1) - drag) / sc.vehicle.mass, atol=1e-7)
    np.testing.assert_allclose(df[["dw_x", "dw_y", "dw_z"]].to_numpy()[-1], 0.0, atol=1e-6)
    assert np.abs(r.position_error()[-1]).max() < 1e-3  # rejected without an integrator


def test_a_step_settles_with_motor_lag_on_the_rotor_speeds():
    sc = q.Scenario(disturbance=SinusoidalDisturbance(onset=1e9), trajectory=_hold((1, 0, 2)),
                    initial=q.InitialState(position=(0.0, 0.0, 2.0), attitude=(0, 0, 0)),
                    plant=PlantSettings(model="rigid_body"),
                    actuation=ActuationSettings(model="rotors", motor_time_constant=0.04),
                    simulation=q.SimulationSettings(duration=20.0))
    r = q.simulate(sc, "INDI")
    assert r.ok
    e = np.linalg.norm(r.position_error(), axis=1)
    assert e[-1] < 0.01 and e.max() <= 1.0 + 1e-9
