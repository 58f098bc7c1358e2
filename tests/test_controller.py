"""The backstepping laws: the algebraic loops of (33) and (46), and the step-by-step API."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import quadtrack as q
from quadtrack.actuation import input_limits
from quadtrack.control.backstepping import (
    AUX_F,
    AUX_SIZE,
    CS_SIZE,
    KIND_RA_BSC,
    KIND_RAS_BSC,
    controller_compute,
)
from quadtrack.control.spec import IO_SIZE, IO_U
from quadtrack.errors import InputError
from quadtrack.plant import plant_step
from quadtrack.plant.thrust import thrust_direction
from quadtrack.reference.trajectory import REF_P, REF_SIZE, REF_V
from quadtrack.sim.flight import FlightController

V = q.PAPER_VEHICLE
VP = V.pack()
G = q.BacksteppingGains()

_F = IO_SIZE + AUX_F  # F of (33) in the block after the I/O block



def _compute(kind, opts, y, xh, ref_p):
    ref = np.zeros(REF_SIZE)
    ref[REF_P:REF_P + 3] = ref_p
    ref[REF_V:REF_V + 3] = 0.0
    aux = np.zeros(IO_SIZE + AUX_SIZE)  # the I/O block, then the law's own
    controller_compute(kind, y, np.zeros(6), xh, ref, np.zeros(CS_SIZE), G.pack(), VP,
                       input_limits(V, opts), opts.pack(), 0.0025, aux[:IO_SIZE], aux[IO_SIZE:])
    return aux


state = st.tuples(
    st.lists(st.floats(-40, 40), min_size=3, max_size=3),  # position error drives F
    st.lists(st.floats(-0.6, 0.6), min_size=3, max_size=3),  # attitude
    st.lists(st.floats(-30, 30), min_size=18, max_size=18),  # ESO estimate
)


@settings(max_examples=150, deadline=None)
@given(state, st.sampled_from(["thrust", "realized"]))
def test_f_solves_the_algebraic_loop_of_33(s, mode):
    """With zeta1 = 0: F = R + dF(F), R being RA-BSC's F, dF = sat(F) - F per option delta_f."""
    pos, att, xh = (np.array(a) for a in s)
    opts = q.PaperOptions(delta_f=mode, algebraic_loop="solve")
    y = np.concatenate([pos, att])
    xh[9:12] = att
    R = _compute(KIND_RA_BSC, opts, y, xh, np.zeros(3))[_F:_F + 3]
    aux = _compute(KIND_RAS_BSC, opts, y, xh, np.zeros(3))
    F = aux[_F:_F + 3]
    m, g, umax = V.mass, V.gravity, V.u_max[0]
    w = F + np.array([0, 0, g])
    u1 = aux[IO_U]
    assert u1 == pytest.approx(m * np.linalg.norm(w), rel=1e-12)
    sat_u1 = min(u1, umax)
    if mode == "thrust":
        dF = (sat_u1 - u1) / m * w / np.linalg.norm(w)
    else:
        dF = thrust_direction(att) * sat_u1 / m - [0, 0, g] - F
    np.testing.assert_allclose(F, R + dF, atol=1e-9 * max(1.0, np.abs(R).max()))


@settings(max_examples=150, deadline=None)
@given(state, st.sampled_from(["input", "rate"]))
def test_u2_solves_the_algebraic_loop_of_46(s, units):
    """With zeta2 = 0: B5 U2 = q + kappa (sat(U2) - U2), q = B5 U2 of RA-BSC."""
    pos, att, xh = (np.array(a) for a in s)
    opts = q.PaperOptions(delta_u2_units=units, algebraic_loop="solve")
    y = np.concatenate([pos, att])
    U_ra = _compute(KIND_RA_BSC, opts, y, xh, np.zeros(3))[IO_U + 1:IO_U + 4]
    U = _compute(KIND_RAS_BSC, opts, y, xh, np.zeros(3))[IO_U + 1:IO_U + 4]
    b5 = V.B5
    lim = np.array(V.u_max[1:])
    kappa = b5 if units == "rate" else np.ones(3)
    np.testing.assert_allclose(b5 * U, b5 * U_ra + kappa * (np.clip(U, -lim, lim) - U),
                               rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("controller", ["BSC", "RA-BSC", "RAS-BSC"])
@pytest.mark.parametrize("preset", ["matched", "literal"])
def test_flight_controller_by_hand_equals_the_engine(controller, preset):
    """A loop closed by hand (FlightController + plant_step) is bit-identical to simulate()."""
    sc = q.paper_scenario(preset)
    ref_run = q.simulate(sc.replace(simulation=q.SimulationSettings(duration=3.0)), controller)
    fc = FlightController(controller, options=sc.options)
    x = np.array(sc.initial.state())
    dt = sc.simulation.dt
    for k in range(len(ref_run.t)):
        t = k * dt
        cmd = fc.step(t, x[0:3], x[6:9], sc.trajectory(t), velocity=x[3:6],
                      angular_rate=x[9:12])
        np.testing.assert_array_equal(ref_run.data[k, 1:13], x)
        np.testing.assert_array_equal(ref_run.inputs("commanded")[k], cmd.u)
        fc.apply(cmd.u_saturated)
        x = plant_step(x, cmd.u_saturated, t, dt, sc.vehicle, sc.disturbance, sc.options)
    np.testing.assert_allclose(cmd.rotor_forces.sum(), cmd.u[0])


def test_flight_controller_rejects_bad_input():
    fc = FlightController("RAS-BSC")
    ref = {"position": [0, 0, 1], "velocity": [0, 0, 0], "heading": 0.0}
    with pytest.raises(InputError, match="attitude"):
        fc.step(0.0, [0, 0, 0], [0, float("nan"), 0], ref)
    with pytest.raises(InputError, match=r"reference\.heading"):
        fc.step(0.0, [0, 0, 0], [0, 0, 0], {"position": [0, 0, 1], "velocity": [0, 0, 0]})
    fc.step(0.0, [0, 0, 0], [0, 0, 0], ref)
    with pytest.raises(InputError, match="must be later"):
        fc.step(0.0, [0, 0, 0], [0, 0, 0], ref)
    with pytest.raises(InputError, match="u_applied"):
        fc.apply([1, 2, 3])
    with pytest.raises(InputError, match="BSC needs measured velocity"):
        FlightController("BSC").step(0.0, [0, 0, 0], [0, 0, 0], ref)
    with pytest.raises(InputError, match="controller"):
        FlightController("LQR")


def test_flight_controller_uses_what_was_applied():
    """Telling the controller a different applied input changes zeta (and nothing is clipped
    silently): with no apply() call the model saturation is assumed."""
    ref = {"position": [10, 0, 0], "velocity": [0, 0, 0], "heading": 0.0}
    a, b = FlightController("RAS-BSC"), FlightController("RAS-BSC")
    for fc in (a, b):
        cmd = fc.step(0.0, [0, 0, 0], [0, 0, 0], ref)
    a.apply(cmd.u_saturated)
    b.apply(cmd.u_saturated * 0.5)
    for fc in (a, b):
        fc.step(0.0025, [0, 0, 0], [0, 0, 0], ref)
    assert not np.allclose(a.zeta[1], b.zeta[1])
    np.testing.assert_allclose(b.saturation_deficit[1], cmd.u_saturated[1:] * 0.5 - cmd.u[1:])
