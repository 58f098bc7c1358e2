"""Flight-grade defaults: the law with its feed-forward tracks, and ``matched`` keeps every term.

Measured on the paper plant, disturbances off, ``flight`` preset (quadtrack 0.2, x86-64):
2 m circle at 0.5 rad/s started on it: RMSE after 20 s x / y / z = 3.4 / 3.3 / 2.3 mm (the old
``attitude_rate = "zero"`` default: 164 / 168 / 8.8 mm); heading ramp 0.3 rad/s: largest lag after
10 s 0.64 deg (old default: 20.8 deg).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import quadtrack as q
from quadtrack.actuation import input_limits
from quadtrack.control.backstepping import (
    AUX_F,
    AUX_SIZE,
    AUX_X4BARDOT,
    CS_SIZE,
    KIND_RA_BSC,
    KIND_RAS_BSC,
    controller_compute,
)
from quadtrack.control.spec import IO_ATT, IO_SIZE, IO_U
from quadtrack.disturbance import SinusoidalDisturbance
from quadtrack.reference.library import circle
from quadtrack.reference.trajectory import (
    REF_P,
    REF_SIZE,
    REF_V,
)
from quadtrack.study.options_study import drops_printed_term

CALM = SinusoidalDisturbance(onset=1e9)

_F = IO_SIZE + AUX_F  # F of (33) in the block after the I/O block
_X4BARDOT = IO_SIZE + AUX_X4BARDOT



def _fly(options, trajectory, initial, duration):
    sc = q.Scenario(options=options, disturbance=CALM, trajectory=trajectory, initial=initial,
                    simulation=q.SimulationSettings(duration=duration))
    return q.simulate(sc, "RAS-BSC")


@pytest.mark.parametrize("v0", [(0.0, 0.0, 0.0), (0.0, 1.0, 0.0)])
def test_default_tracks_a_2m_circle_within_a_centimetre(v0):
    r = _fly(q.PaperOptions(), circle(radius=2.0, period=4 * math.pi, center=(0, 0, 2)),
             q.InitialState(position=(2.0, 0.0, 2.0), velocity=v0, attitude=(0, 0, 0)), 40.0)
    late = r.t >= 20.0
    rmse = np.sqrt(np.mean(r.position_error()[late] ** 2, axis=0))
    assert r.ok and np.all(rmse <= 0.01), rmse  # measured <= 3.4 mm
    # the reading that drops the feed-forward of (38) does not (measured 0.16 m)
    old = _fly(q.PaperOptions(attitude_rate="zero"),
               circle(radius=2.0, period=4 * math.pi, center=(0, 0, 2)),
               q.InitialState(position=(2.0, 0.0, 2.0), velocity=v0, attitude=(0, 0, 0)), 40.0)
    old_rmse = np.sqrt(np.mean(old.position_error()[late] ** 2, axis=0))
    assert np.all(old_rmse[:2] > 0.1), old_rmse


def test_default_follows_a_heading_ramp_within_a_degree():
    ramp = q.SinusoidalTrajectory(amplitude=(0, 0, 0), frequency=(0, 0, 0), phase=(0, 0, 0),
                                  rate=(0, 0, 0), offset=(0, 0, 2), heading=0.0,
                                  heading_rate=0.3)
    r = _fly(q.PaperOptions(), ramp, q.InitialState(position=(0, 0, 2), attitude=(0, 0, 0)),
             20.0)
    lag = np.degrees(np.abs(r.heading_error()[r.t >= 10.0]))
    assert r.ok and lag.max() <= 1.0, lag.max()  # measured 0.64 deg


def test_presets_keep_every_printed_term_and_differ_only_in_start_up():
    flight, matched = q.preset("flight"), q.preset("matched")
    assert q.PaperOptions() == flight
    assert drops_printed_term(flight) == [] and drops_printed_term(matched) == []
    assert flight.differences(matched) == {"eso_init": ("measured", "zero"),
                                           "filter_init": ("measured", "zero")}
    assert drops_printed_term(q.PaperOptions(attitude_rate="zero")) == ["attitude_rate=zero"]


def test_exclude_computes_f_without_the_saturation_deficit():
    """``exclude``: F of (33) with zeta1' = -k3 zeta1, so with zeta = 0 RAS-BSC commands what
    RA-BSC does even when u1 saturates (then dF = sat(F) - F drives zeta1, and (48) holds);
    ``solve`` puts part of dF into F."""
    opts = q.PaperOptions(algebraic_loop="exclude")
    V = q.PAPER_VEHICLE
    ref = np.zeros(REF_SIZE)
    ref[REF_P:REF_P + 3] = (30.0, -20.0, 25.0)  # far: u1 saturates
    y = np.zeros(6)
    xh = np.zeros(18)
    out = {}
    for name, o in (("exclude", opts), ("solve", opts.replace(algebraic_loop="solve"))):
        for kind in (KIND_RA_BSC, KIND_RAS_BSC):
            aux = np.zeros(IO_SIZE + AUX_SIZE)  # the I/O block, then the law's own
            controller_compute(kind, y, np.zeros(6), xh, ref, np.zeros(CS_SIZE),
                               q.BacksteppingGains().pack(), V.pack(), input_limits(V, o),
                               o.pack(), 0.0025, aux[:IO_SIZE], aux[IO_SIZE:])
            out[name, kind] = aux.copy()
    assert out["exclude", KIND_RAS_BSC][IO_U] > input_limits(V, opts)[0]  # saturating
    np.testing.assert_array_equal(out["exclude", KIND_RAS_BSC][_F:_F + 3],
                                  out["exclude", KIND_RA_BSC][_F:_F + 3])
    assert not np.allclose(out["solve", KIND_RAS_BSC][_F:_F + 3],
                           out["solve", KIND_RA_BSC][_F:_F + 3])


def test_reference_feedforward_uses_the_references_derivatives():
    """``feedforward = "reference"`` takes X2_bar' and psi_d' from the reference: the heading
    ramp's feed-forward is then exactly the ramp rate, and the circle is still tracked."""
    ff = q.PaperOptions(feedforward="reference")
    r = _fly(ff, circle(radius=2.0, period=4 * math.pi, center=(0, 0, 2)),
             q.InitialState(position=(2.0, 0.0, 2.0), attitude=(0, 0, 0)), 40.0)
    rmse = np.sqrt(np.mean(r.position_error()[r.t >= 20.0] ** 2, axis=0))
    assert np.all(rmse <= 0.01), rmse  # measured 4.7 / 4.2 / 1.2 mm
    a = q.FlightController("RAS-BSC", options=ff)
    b = q.FlightController("RAS-BSC", options=ff)
    base = {"position": [0, 0, 1], "velocity": [0, 0, 0], "heading": 0.0}
    ca = a.step(0.0, [0, 0, 1], [0, 0, 0], {**base, "heading_rate": 0.0})
    cb = b.step(0.0, [0, 0, 1], [0, 0, 0], {**base, "heading_rate": 0.5})
    assert cb.u[3] > ca.u[3]  # the yaw feed-forward acts at once


def test_unused_reference_derivatives_are_not_silently_ignored():
    fc = q.FlightController("RAS-BSC")  # feedforward = "filter"
    ref = {"position": [0, 0, 1], "velocity": [0, 0, 0], "heading": 0.0,
           "acceleration": [0.1, 0, 0]}
    with pytest.warns(UserWarning, match="feedforward"):
        fc.step(0.0, [0, 0, 0], [0, 0, 0], ref)


@pytest.mark.parametrize("theta_d", ["atan2", "arctan"])
def test_reference_attitude_rate_is_the_derivative_of_35_along_the_reference(theta_d,
                                                                          helix_reference):
    """With the estimate on the reference and no drag, F + g e3 = P_d'' + g e3, so (35) gives
    phi_d(t), theta_d(t) of the reference alone: ``attitude_rate = "reference"`` must be their
    time derivative (central difference, h = 1e-4 s)."""
    opts = q.PaperOptions(feedforward="reference", attitude_rate="reference", theta_d=theta_d)
    V = q.VehicleParams(translational_damping=(0.0, 0.0, 0.0))

    def desired(t):
        ref = helix_reference(t)
        xh = np.zeros(18)
        xh[0:3] = ref[REF_P:REF_P + 3]
        xh[3:6] = ref[REF_V:REF_V + 3]
        y = np.zeros(6)
        y[0:3] = ref[REF_P:REF_P + 3]  # measured on the reference
        aux = np.zeros(IO_SIZE + AUX_SIZE)  # the I/O block, then the law's own
        controller_compute(KIND_RA_BSC, y, np.zeros(6), xh, ref, np.zeros(CS_SIZE),
                           q.BacksteppingGains().pack(), V.pack(), input_limits(V, opts),
                           opts.pack(), 0.0025, aux[:IO_SIZE], aux[IO_SIZE:])
        return aux[IO_ATT:IO_ATT + 3].copy(), aux[_X4BARDOT:_X4BARDOT + 3].copy()

    h = 1e-4
    for t in (0.3, 2.1, 7.7, 12.4):
        _, rate = desired(t)
        numeric = (desired(t + h)[0] - desired(t - h)[0]) / (2 * h)
        assert np.any(np.abs(rate[:2]) > 1e-3)  # the helix tilts and turns the demand
        np.testing.assert_allclose(rate, numeric, rtol=1e-6, atol=1e-9)
