"""The geometric controller's integral action (Goodarzi, Lee & Lee 2013; control/geometric.py):
it removes the steady error a force the law does not model leaves, within its bound, and does
not wind up while the thrust is saturated."""

from __future__ import annotations

import numpy as np
import pytest

import quadtrack as q
from quadtrack.control.geometric import PX4_DEFAULTS, SEARCH_SPACE, SE3Gains
from quadtrack.disturbance import SinusoidalDisturbance

CALM = SinusoidalDisturbance(onset=1e9)
#: A position loop near PX4's (poles about -0.2 and a damped pair), fast enough to settle in 40 s;
#: Lee et al.'s law without the thrust vector's limits, so that the actuation clips.
FAST = {"kx": (1.0, 1.0, 1.0), "kv": (2.0, 2.0, 2.0), "ki": (0.5, 0.5, 0.5),
        "tilt_max_deg": 90.0}


def _hover(mass: float, duration: float, z0: float = 2.0, **gains) -> q.SimResult:
    return q.simulate(_hover_scenario(mass, duration, z0, **gains), "SE3")


def _hover_scenario(mass: float, duration: float, z0: float = 2.0, **gains) -> q.Scenario:
    hold = q.SinusoidalTrajectory(amplitude=(0, 0, 0), frequency=(0, 0, 0), phase=(0, 0, 0),
                                  rate=(0, 0, 0), offset=(0.0, 0.0, 2.0), heading=0.0)
    sc = q.Scenario(disturbance=CALM, trajectory=hold,
                    initial=q.InitialState(position=(0.0, 0.0, z0), attitude=(0, 0, 0)),
                    simulation=q.SimulationSettings(duration=duration))
    sc = sc.with_overrides({"mismatch.mass": mass})
    g = SE3Gains().replace(**(FAST | gains))
    sc = sc.with_overrides({f"controller_gains.SE3.{k}": list(v) for k, v in
                            [("kx", g.kx), ("kv", g.kv), ("ki", g.ki), ("kI", g.kI),
                             ("i_max", g.i_max)]})
    sc = sc.with_overrides({"controller_gains.SE3.tilt_max_deg": g.tilt_max_deg})
    return sc


def test_the_position_integral_removes_a_heavier_vehicles_offset():
    g = 9.81
    without = _hover(1.2, 40.0, ki=(0.0, 0.0, 0.0))
    # F = m (g - kx e): the plant, 1.2 m, hovers where kx e = 0.2 g
    assert without.position_error()[-1, 2] == pytest.approx(-0.2 * g / 1.0, rel=0.02)
    r = _hover(1.2, 40.0)
    assert r.ok and abs(r.position_error()[-1, 2]) < 1e-3
    df = r.to_pandas()
    # the integral's term carries the 0.2 g the model lacks: -k_i e_i = 0.2 g
    assert -0.5 * df["int_z"].iloc[-1] == pytest.approx(0.2 * g, rel=0.01)


def test_the_integral_stops_at_its_bound():
    r = _hover(1.2, 40.0, i_max=(3.0, 3.0, 1.0))
    df = r.to_pandas()
    term = 0.5 * df["int_z"].to_numpy()
    assert np.max(np.abs(term)) <= 1.0 * (1 + 1e-12)
    assert term[-1] == pytest.approx(-1.0, rel=1e-12)
    # the rest of the 0.2 g stays an offset of the proportional loop: (0.2 g - 1) / kx
    assert r.position_error()[-1, 2] == pytest.approx(-(0.2 * 9.81 - 1.0), rel=0.02)


def test_the_integral_does_not_wind_up_while_the_thrust_is_saturated():
    # 5 m below with a stiff z loop: F_d = m (5 kx + g) = 70 N, beyond the 30 N available
    r = _hover(1.2, 3.0, z0=-3.0, kx=(1.0, 1.0, 5.0), kv=(2.0, 2.0, 4.0))
    df = r.to_pandas()
    uc, ua = r.inputs("commanded"), r.inputs("applied")
    # row k holds the integral after period k's commit: its change is period k's
    held = uc[1:, 0] != ua[1:, 0]
    assert held.sum() > 100
    dz = np.diff(df["int_z"].to_numpy())
    assert np.all(dz[held] == 0.0) and np.any(dz[~held] != 0.0)


def test_the_default_is_px4s_stiffness_and_the_space_reaches_it():
    """The defaults: PX4's position loop in Lee et al.'s form with Goodarzi et al.'s position
    integral (PX4's velocity integral), no attitude integral; Lee et al.'s own gains and their
    law as printed have no integrals."""
    g = SE3Gains()
    assert g.kx == pytest.approx((0.95 * 1.8, 0.95 * 1.8, 4.0)) and g.kv == (1.8, 1.8, 4.0)
    assert g.ki == (0.4, 0.4, 2.0) and g.kI == (0.0, 0.0, 0.0)
    for g in (SE3Gains.lee2010(), SE3Gains.lee2010_structure(), SE3Gains.procedure()):
        assert g.ki == (0.0, 0.0, 0.0) and g.kI == (0.0, 0.0, 0.0)
    dims = {d.name: d for d in SEARCH_SPACE}
    for name, px4 in PX4_DEFAULTS.items():
        assert dims[name].low <= px4 / 3 and dims[name].high >= px4 * 3, name
    for name in ("ki.xy", "ki.z", "kI.rp", "kI.yaw"):  # from off (the hand gains) up
        assert dims[name].low == 0.0 and not dims[name].log
    with pytest.raises(ValueError, match="ki"):
        SE3Gains(ki=(-1.0, 0.0, 0.0))


def test_flight_controller_flies_the_integrals_as_the_engine_does():
    """The step-by-step API advances the integrals as the engine does, its conditional
    integration included (the 5 m climb's thrust clipped at the paper's limit at first)."""
    from quadtrack.actuation import input_limits
    from quadtrack.plant import plant_step

    sc = _hover_scenario(1.0, 3.0, z0=-3.0, kx=(1.0, 1.0, 5.0), kv=(2.0, 2.0, 4.0),
                         kI=(4.8, 4.8, 1.2))
    ref = q.simulate(sc, "SE3")
    fc = q.FlightController("SE3", gains=sc.controller_gains.SE3, options=sc.options)
    x = np.array(sc.initial.state())
    lim = input_limits(sc.vehicle, sc.options)
    clipped = 0
    for k in range(len(ref.t)):
        t = k * sc.simulation.dt
        cmd = fc.step(t, x[0:3], x[6:9], sc.trajectory(t), velocity=x[3:6],
                      angular_rate=x[9:12])
        np.testing.assert_array_equal(ref.inputs("commanded")[k], cmd.u)
        u = np.clip(cmd.u, -lim, lim)
        clipped += bool(np.any(u != cmd.u))
        fc.apply(u)
        x = plant_step(x, u, t, sc.simulation.dt, sc.vehicle, sc.disturbance, sc.options)
    assert clipped > 0
