"""The contract every registered controller keeps (run over ``control.registry.CONTROLLERS``).

A new controller is picked up here by its registry entry alone. Measured (``flight`` preset, paper
vehicle): hover holds exactly (m g and zero moments at the trim); a 1 m step leaves at most
3.4 mm of error after 20 s (SE3; the backstepping laws 1.9 mm); the paper study ends stage 1
within 3 mm (backstepping), 5 mm (SE3), 37 mm (PID) on the paper plant and on the rigid body.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import warnings

import numpy as np
import pytest

import quadtrack as q
from quadtrack.actuation import input_limits
from quadtrack.campaign.batch import fly_batch
from quadtrack.control.registry import CONTROLLER_NAMES, CONTROLLERS, MEASUREMENTS, controller_spec
from quadtrack.disturbance import SinusoidalDisturbance
from quadtrack.plant import plant_step, specific_force
from quadtrack.scenario.builtin import load_scenario
from quadtrack.scenario.realism import PlantSettings
from quadtrack.sim.engine import pack
from quadtrack.vehicle.params import V_MASS

NAMES = [c.name for c in CONTROLLERS]
CALM = SinusoidalDisturbance(onset=1e9)


def _hold(point, heading=0.0):
    return q.SinusoidalTrajectory(amplitude=(0, 0, 0), frequency=(0, 0, 0), phase=(0, 0, 0),
                                  rate=(0, 0, 0), offset=point, heading=heading)


def _kw(spec, x, sf=None):
    kw = {}
    if "velocity" in spec.measurements:
        kw.update(velocity=x[3:6], angular_rate=x[9:12])
    if "specific_force" in spec.measurements:
        kw["specific_force"] = sf
    return kw


def _at_rest(x, g):
    """The engine's accelerometer at t = 0: the vehicle held at rest, R' g e3."""
    phi, theta = x[6], x[7]
    return g * np.array([-np.sin(theta), np.sin(phi) * np.cos(theta),
                         np.cos(phi) * np.cos(theta)])


@pytest.mark.parametrize("name", NAMES)
def test_registry_entry_is_complete_and_cites_its_source(name):
    spec = controller_spec(name)
    assert spec.source and spec.summary and set(spec.measurements) <= set(MEASUREMENTS)
    assert {"position", "attitude"} <= set(spec.measurements)
    doc = inspect.getdoc(importlib.import_module(spec.module))
    first_author = spec.source.split(",")[0].split()[0]
    assert first_author in doc  # the module of its kernels cites the source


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
    assert r.ok and e[-1].max() < 0.01, e[-1]  # measured <= 3.4 mm (x)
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
    # the contract: tracking, 10 cm at the end of stage 1 (measured: the backstepping laws
    # <= 3 mm, SE3 <= 5 mm, PID 37 mm: its velocity PI lags the moving reference)
    assert np.max(np.abs(r.position_error()[i])) < 0.1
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
    warnings.simplefilter("ignore")  # the paper's law says once that it ignores accelerations
    sf = _at_rest(x, sc.vehicle.gravity)
    for k in range(len(ref.t)):
        t = k * sc.simulation.dt
        reference = sc.trajectory(t)
        np.testing.assert_array_equal(ref.data[k, 1:13], x)
        cmd = fc.step(t, x[0:3], x[6:9], reference, **_kw(spec, x, sf))
        np.testing.assert_array_equal(ref.inputs("commanded")[k], cmd.u)
        u = np.clip(cmd.u, -lim, lim)
        fc.apply(u)
        x = plant_step(x, u, t, sc.simulation.dt, sc.vehicle, sc.disturbance, sc.options)
        sf = specific_force(x, u, t + sc.simulation.dt, sc.vehicle, sc.disturbance, sc.options)


def test_controllers_command_lists_every_registered_controller(capsys):
    from quadtrack.cli import main

    assert main(["controllers"]) == 0
    out = capsys.readouterr().out
    for c in CONTROLLERS:
        assert c.name in out and c.source in out


#: Gains that switch on what a controller's defaults leave off (SE3's integrals: Lee et al.'s law
#: has none), so that the step moves its diagnostics.
DIAGNOSTICS_ON = {"SE3": {"controller_gains.SE3.ki": [0.05, 0.05, 0.05],
                          "controller_gains.SE3.kI": [4.8, 4.8, 1.2]}}


@pytest.mark.parametrize("name", NAMES)
def test_declared_diagnostics_are_the_recorded_columns(name):
    spec = controller_spec(name)
    sc = q.Scenario(disturbance=CALM, trajectory=_hold((1.0, 0.0, 2.0)),
                    initial=q.InitialState(position=(0.0, 0.0, 2.0), attitude=(0, 0, 0)),
                    simulation=q.SimulationSettings(duration=2.0))
    r = q.simulate(sc.with_overrides(DIAGNOSTICS_ON.get(name, {})), name)
    df = r.to_pandas()
    for col, unit in spec.diagnostics:
        assert col in df.columns and df.attrs["units"][col] == unit
    names = [c for c, _ in spec.diagnostics]
    if names:  # a 1 m step moves at least one of them
        assert np.abs(df[names].to_numpy()).max() > 0
    unused = [c for c in df.columns if c.startswith("diag_")]
    assert len(unused) == 12 - len(names) and np.all(df[unused].to_numpy() == 0)


@pytest.mark.parametrize("name", NAMES)
def test_the_search_space_covers_the_gains_and_holds_the_defaults(name):
    from quadtrack.control.space import apply, point_of, uncovered
    from quadtrack.errors import InputError

    spec = controller_spec(name)
    space = spec.search_space
    assert space and uncovered(spec.gains, space, spec.search_fixed) == []
    g = spec.gains()
    point = point_of(g, space)
    assert all(d.low <= point[d.name] <= d.high for d in space)
    assert apply(g, space, point) == g  # the defaults are a point of the space
    d = space[0]
    moved = apply(g, space, {d.name: d.high})
    assert point_of(moved, space)[d.name] == d.high
    with pytest.raises(InputError):
        apply(g, space, {d.name: d.high * 1.01})


# -- the lanes: every registered controller, both plants -------------------------------------

@pytest.mark.parametrize("scenario", ["paper", "f450-realistic"])
@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_the_lane_engine_flies_it_as_the_scalar_engine(name, scenario):
    """Four runs (the plant's mass 0.9 to 1.05 of its value) on the lane engine and on the
    scalar engine: the same statuses and periods, final states within 1e-9 and metrics within
    1e-9 (the lanes agree to rounding: fused multiply-adds, vectorised transcendentals within
    2 ulp). A controller whose kernels the tracer cannot read fails here, by name, instead of
    quietly flying scalar. The F450 starts 1 m above its take-off level: on the ground, lift-off
    is a comparison of thrust and weight that the engines' rounding can tip either way
    (docs/kernels.md), and BSC's start on the raw, vibrating gyro tips it in one run of four
    (final states 1e-7 apart; started in the air, 2e-13)."""
    over = {"simulation.duration": 1.5}
    if scenario != "paper":
        over["initial.position"] = [-5.0, 3.0, 1.0]
    sc = load_scenario(scenario).with_overrides(over)
    base = pack(sc, name)
    runs = []
    for k in range(4):
        vp = base.vehicle.copy()
        vp[V_MASS] *= 0.9 + 0.05 * k
        runs.append(dataclasses.replace(base, vehicle=vp))
    fl: list = []
    fs: list = []
    rep: dict = {}
    st, per, acc, _ = fly_batch(runs, fl, engine="lanes", report=rep)
    st2, per2, acc2, _ = fly_batch(runs, fs, engine="scalar")
    assert rep["lanes"] == 4 and not rep["fallback"], rep["fallback"]
    np.testing.assert_array_equal(st, st2)
    np.testing.assert_array_equal(per, per2)
    for a, b in zip(fl, fs, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(acc, acc2, rtol=1e-9, atol=1e-10, equal_nan=True)
