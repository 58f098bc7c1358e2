"""The contract every registered controller keeps (run over ``control.registry.CONTROLLERS``).

A new controller is picked up here by its registry entry alone. Measured for the three of 0.2
(``flight`` preset, paper vehicle): hover holds to 0 (exactly m g and zero moments at the trim);
a 1 m step leaves 1.9 mm of error after 20 s; the paper study ends stage 1 within 3 mm on the
paper plant and on the rigid body.
"""

from __future__ import annotations

import importlib
import inspect

import numpy as np
import pytest

import quadtrack as q
from quadtrack.actuation import input_limits
from quadtrack.control.registry import CONTROLLERS, MEASUREMENTS, controller_spec
from quadtrack.disturbance import SinusoidalDisturbance
from quadtrack.plant import plant_step
from quadtrack.scenario.realism import PlantSettings

NAMES = [c.name for c in CONTROLLERS]
CALM = SinusoidalDisturbance(onset=1e9)


def _hold(point, heading=0.0):
    return q.SinusoidalTrajectory(amplitude=(0, 0, 0), frequency=(0, 0, 0), phase=(0, 0, 0),
                                  rate=(0, 0, 0), offset=point, heading=heading)


def _kw(spec, x):
    if "velocity" in spec.measurements:
        return {"velocity": x[3:6], "angular_rate": x[9:12]}
    return {}


@pytest.mark.parametrize("name", NAMES)
def test_registry_entry_is_complete_and_cites_its_source(name):
    spec = controller_spec(name)
    assert spec.source and spec.summary and set(spec.measurements) <= set(MEASUREMENTS)
    assert {"position", "attitude"} <= set(spec.measurements)
    mod = importlib.import_module("quadtrack.control.backstepping")
    assert "Xuan-Mung" in inspect.getdoc(mod)  # the module of its kernels names the source


@pytest.mark.parametrize("name", NAMES)
def test_hover_at_the_trim_is_an_equilibrium(name):
    sc = q.Scenario(disturbance=CALM, trajectory=_hold((0.0, 0.0, 2.0)),
                    initial=q.InitialState(position=(0.0, 0.0, 2.0), attitude=(0, 0, 0)),
                    simulation=q.SimulationSettings(duration=2.0))
    r = q.simulate(sc, name)
    weight = sc.vehicle.mass * sc.vehicle.gravity
    u = r.inputs("commanded")
    assert u[0, 0] == pytest.approx(weight, rel=1e-12) and np.all(u[0, 1:] == 0.0)
    assert r.ok and np.max(np.abs(r.position_error())) < 1e-9
    assert np.max(np.abs(u[:, 0] - weight)) < 1e-6 * weight


@pytest.mark.parametrize("name", NAMES)
def test_a_1m_step_settles(name):
    sc = q.Scenario(disturbance=CALM, trajectory=_hold((1.0, 0.0, 2.0)),
                    initial=q.InitialState(position=(0.0, 0.0, 2.0), attitude=(0, 0, 0)),
                    simulation=q.SimulationSettings(duration=20.0))
    r = q.simulate(sc, name)
    e = np.abs(r.position_error())
    assert r.ok and e[-1].max() < 0.01, e[-1]  # measured 1.9 mm (x; k1 = 0.8)
    assert e[:, 0].max() <= 1.0 + 1e-9  # no overshoot past the start


@pytest.mark.parametrize("plant", ["paper", "rigid_body"])
@pytest.mark.parametrize("name", NAMES)
def test_tracks_the_paper_trajectory_within_its_limits(name, plant):
    sc = q.Scenario()
    if plant == "rigid_body":
        sc = sc.replace(plant=PlantSettings(model="rigid_body"))
    r = q.simulate(sc.replace(simulation=q.SimulationSettings(duration=60.0)), name)
    assert r.ok and np.all(np.isfinite(r.inputs("commanded")))
    i = np.searchsorted(r.t, 50.0)
    assert np.max(np.abs(r.position_error()[i])) < 0.01  # measured <= 3 mm
    lim = input_limits(sc.vehicle, sc.options)
    assert np.all(np.abs(r.inputs("applied")) <= lim)


@pytest.mark.parametrize("name", NAMES)
def test_flight_controller_is_the_engine(name):
    sc = q.Scenario(simulation=q.SimulationSettings(duration=1.0))
    spec = controller_spec(name)
    ref = q.simulate(sc, name)
    fc = q.FlightController(name, options=sc.options)
    x = np.array(sc.initial.state())
    lim = input_limits(sc.vehicle, sc.options)
    for k in range(len(ref.t)):
        t = k * sc.simulation.dt
        reference = {key: v for key, v in sc.trajectory(t).items() if key != "acceleration"}
        np.testing.assert_array_equal(ref.data[k, 1:13], x)
        cmd = fc.step(t, x[0:3], x[6:9], reference, **_kw(spec, x))
        np.testing.assert_array_equal(ref.inputs("commanded")[k], cmd.u)
        u = np.clip(cmd.u, -lim, lim)
        fc.apply(u)
        x = plant_step(x, u, t, sc.simulation.dt, sc.vehicle, sc.disturbance, sc.options)


def test_controllers_command_lists_every_registered_controller(capsys):
    from quadtrack.cli import main

    assert main(["controllers"]) == 0
    out = capsys.readouterr().out
    for c in CONTROLLERS:
        assert c.name in out and c.source in out
