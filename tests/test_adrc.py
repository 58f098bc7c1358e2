"""ADRC's LESO input model (the nominal rotors' lag, the delay chains) and its collective thrust
(control/adrc.py)."""

from __future__ import annotations

import numpy as np
import pytest

from quadtrack._math import wrap_angle
from quadtrack.analysis.margins import hover_margins
from quadtrack.control import adrc
from quadtrack.control.adrc import ADRCGains, adrc_commit, adrc_compute
from quadtrack.control.spec import IO_ATT, IO_SIZE, IO_U
from quadtrack.errors import InputError
from quadtrack.plant.thrust import thrust_direction_into
from quadtrack.reference.trajectory import (
    REF_P,
    REF_SIZE,
    REF_V,
)
from quadtrack.scenario.builtin import load_scenario
from quadtrack.vehicle.params import V_ARM, V_CD, V_G, V_J, V_MASS, VehicleParams

VP = VehicleParams().pack()
DT = 0.0025


def _gao_commit(u_app, cs, gp, cvp, aux, dt):
    """Gao's LESO driven by the applied input itself (the law before its input model), written
    out in Python as the reference."""
    thrust_direction_into(aux[adrc.A_Y + 3], aux[adrc.A_Y + 4], aux[adrc.A_Y + 5], False, aux,
                          adrc.A_B3)
    b3 = aux[adrc.A_B3:adrc.A_B3 + 3]
    for c in range(6):
        if c < 3:
            u = u_app[0] / cvp[V_MASS] * b3[c] - (cvp[V_G] if c == 2 else 0.0)
        else:
            j = c - 3
            u = (cvp[V_CD] if j == 2 else cvp[V_ARM]) / cvp[V_J + j] * u_app[1 + j]
        wo = gp[adrc.D_WO + c]
        o = adrc.CS_Z + 3 * c
        e = aux[adrc.A_Y + c] - cs[o]
        if c == 5:
            e = wrap_angle(e)
        z1, z2, z3 = cs[o], cs[o + 1], cs[o + 2]
        cs[o] = z1 + dt * (z2 + 3.0 * wo * e)
        cs[o + 1] = z2 + dt * (z3 + u + 3.0 * wo * wo * e)
        cs[o + 2] = z3 + dt * (wo * wo * wo * e)


def _aux(rng):
    """What adrc_compute leaves for the commit: a measurement and its body z-axis."""
    aux = np.zeros(adrc.AUX_SIZE)
    aux[adrc.A_Y:adrc.A_Y + 6] = rng.normal(0, 0.3, 6)
    thrust_direction_into(aux[adrc.A_Y + 3], aux[adrc.A_Y + 4], aux[adrc.A_Y + 5], False, aux,
                          adrc.A_B3)
    return aux


def test_no_lag_and_no_delay_is_gaos_leso():
    rng = np.random.default_rng(3)
    gp = ADRCGains(tau_m=0.0).pack()
    cs = np.zeros(adrc.CS_SIZE)
    cs[adrc.CS_Z:adrc.CS_Z + 18] = rng.normal(0, 1, 18)
    cs[adrc.CS_FIRST_INPUT] = 1.0
    ref = cs.copy()
    for _ in range(50):
        u = np.array([rng.uniform(5, 25), *rng.normal(0, 0.5, 3)])
        aux = _aux(rng)
        adrc_commit(u, cs, gp, VP, np.zeros(IO_SIZE), aux.copy(), DT)
        _gao_commit(u, ref, gp, VP, aux.copy(), DT)
        z = slice(adrc.CS_Z, adrc.CS_Z + 18)
        np.testing.assert_array_equal(cs[z], ref[z])  # bit for bit


def _leso_inputs(gains, u_series):
    """What drives the roll LESO each period: read back from the LESO's z2 increment."""
    gp = gains.pack()
    cs = np.zeros(adrc.CS_SIZE)
    cs[adrc.CS_FIRST_INPUT] = 1.0
    b0 = VP[V_ARM] / VP[V_J]
    out = []
    o = adrc.CS_Z + 3 * 3
    for u2 in u_series:
        aux = np.zeros(adrc.AUX_SIZE)  # level, every measurement 0: the LESO's error stays 0
        aux[adrc.A_B3 + 2] = 1.0  # the level body z-axis adrc_compute leaves
        cs[o:o + 3] = 0.0
        adrc_commit(np.array([10.0, u2, 0.0, 0.0]), cs, gp, VP, np.zeros(IO_SIZE), aux, DT)
        out.append(cs[o + 1] / DT / b0)
    return np.array(out)


def test_the_nominal_rotors_are_a_first_order_lag():
    tau = 0.04
    n = 400
    u = np.ones(n + 1)
    u[0] = 0.0  # the first period starts the lag at its input: at rest
    got = _leso_inputs(ADRCGains(tau_m=tau), u)
    assert got[0] == 0.0
    got = got[1:]
    k = np.arange(1, n + 1)
    # backward Euler of 1 / (tau s + 1) from rest: 1 - (tau / (tau + dt))^k
    want = 1.0 - (tau / (tau + DT)) ** k
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)
    # within 2 % of the continuous step response 1 - exp(-t / tau) at every period
    assert np.max(np.abs(got - (1 - np.exp(-k * DT / tau)))) < 0.02


def test_the_delay_chain_delays_by_its_nominal_delay():
    d = 0.15
    n = 800
    g = ADRCGains(tau_m=0.0, delay_s=(0.0, 0.0, 0.0, d, 0.0, 0.0))
    u = np.zeros(n)
    u[1] = 1.0  # an impulse (after the first period, which starts the chain at its input)
    h = _leso_inputs(g, u)
    assert h[0] == 0.0 and h.sum() == pytest.approx(1.0, rel=1e-9)  # unit DC gain
    centroid = (np.arange(-1, n - 1) * h).sum() * DT
    # three backward-Euler lags of d/3, each a mean delay of d/3
    assert centroid == pytest.approx(d, rel=1e-6)
    assert np.argmax(h) * DT < d  # spread, not a pure delay: the mode comes first
    # undelayed, the LESO sees the impulse at once
    assert _leso_inputs(ADRCGains(tau_m=0.0), u)[1] == 1.0


def test_input_model_gains_are_validated():
    with pytest.raises(InputError, match="tau_m"):
        ADRCGains(tau_m=-0.01)
    with pytest.raises(InputError, match="delay_s"):
        ADRCGains(delay_s=(0, 0, 0, 0, 0, -1))
    with pytest.raises(InputError, match="delay_s"):
        ADRCGains(delay_s=(0, 0, 0))


def test_the_lag_model_raises_the_f450_margins():
    sc = load_scenario("f450-bench")
    gao = hover_margins("ADRC", ADRCGains(tau_m=0.0), sc)
    lag = hover_margins("ADRC", ADRCGains(), sc)
    sync = hover_margins("ADRC", ADRCGains(delay_s=(0.143, 0.143, 0.03, 0.007, 0.007, 0.007)),
                         sc)

    def roll(r):
        return next(m for m in r.loops if m.loop == "att.rp")

    def pos(r):
        return next(m for m in r.loops if m.loop == "pos.xy")

    assert roll(gao).pm_deg < 10 and roll(lag).pm_deg > 20  # 4.4 -> 22.9 deg
    assert roll(lag).gm_db > roll(gao).gm_db + 3
    assert pos(sync).pm_deg > pos(lag).pm_deg + 5  # 36.3 -> 44.3 deg
    # the motor model exactly matching the plant's lag removes the mismatch the LESO sees:
    # without motor, delay or lag model the loop is Gao's
    ideal = load_scenario("paper").with_overrides({"simulation.dt": 1e-7})
    a = roll(hover_margins("ADRC", ADRCGains(tau_m=0.0), ideal))
    assert a.stable and a.pm_deg > 30


def _b3(phi, theta, psi):
    out = np.zeros(3)
    thrust_direction_into(phi, theta, psi, False, out, 0)
    return out


@pytest.mark.parametrize("att", [(0.2, -0.15, 0.3), (-0.3, 0.25, -1.0), (0.0, 0.0, 0.0)])
def test_vertical_thrust_holds_the_vertical_force_of_the_thrust_vector(att):
    """u1 b3_z(measured) equals the vertical part of the limited thrust vector, which the norm
    form gives along the desired axis: |F| b3_z(desired)."""
    y = np.array([0.4, -0.3, 1.2, *att])
    ref = np.zeros(REF_SIZE)
    ref[REF_P:REF_P + 3] = (1.0, 0.5, 2.0)
    umax = np.array([1e3, 1e3, 1e3, 1e3])
    u = {}
    for mode in ("norm", "vertical"):
        aux = np.zeros(adrc.AUX_SIZE)
        io = np.zeros(IO_SIZE)
        cs = np.zeros(adrc.CS_SIZE)
        adrc_compute(y, ref, cs, ADRCGains(thrust=mode).pack(), VP, umax, io, aux)
        u[mode] = io[IO_U]
        desired = io[IO_ATT:IO_ATT + 3].copy()
    vertical_force = u["norm"] * _b3(*desired)[2]
    assert u["vertical"] * _b3(*att)[2] == pytest.approx(vertical_force, rel=1e-12)
    if att == (0.0, 0.0, 0.0):
        assert u["vertical"] < u["norm"]  # level, the vertical part alone


def test_thrust_mode_is_validated():
    with pytest.raises(InputError, match="thrust"):
        ADRCGains(thrust="projected")
    assert ADRCGains().thrust == "vertical"


def _adrc_on_reference(helix, t, mode):
    """adrc_compute with the position LESOs on the reference (no feedback), attitude LESOs at 0."""
    ref = helix(t)
    cs = np.zeros(adrc.CS_SIZE)
    cs[adrc.CS_STARTED] = 1.0
    for i in range(3):
        cs[adrc.CS_Z + 3 * i] = ref[REF_P + i]
        cs[adrc.CS_Z + 3 * i + 1] = ref[REF_V + i]
    aux = np.zeros(adrc.AUX_SIZE)
    io = np.zeros(IO_SIZE)
    adrc_compute(np.zeros(6), ref, cs, ADRCGains(attitude_rate=mode).pack(), VP,
                 np.full(4, 1e3), io, aux)
    return io[IO_ATT:IO_ATT + 3].copy(), io[IO_U + 1:IO_U + 4].copy()


def test_the_attitude_pd_takes_the_desired_attitudes_rate_along_the_reference(helix_reference):
    """With r' along the reference the attitude commands gain 2 w_c r' / b0 over Gao's setpoint
    form, and r' is the time derivative of the desired attitude (central difference)."""
    g = ADRCGains()
    b0 = np.array([VP[V_ARM] / VP[V_J], VP[V_ARM] / VP[V_J + 1], VP[V_CD] / VP[V_J + 2]])
    h = 1e-4
    for t in (0.4, 3.3, 9.1):
        _, u_zero = _adrc_on_reference(helix_reference, t, "zero")
        _, u_ref = _adrc_on_reference(helix_reference, t, "reference")
        ahead = _adrc_on_reference(helix_reference, t + h, "zero")[0]
        behind = _adrc_on_reference(helix_reference, t - h, "zero")[0]
        rate = (ahead - behind) / (2 * h)
        assert np.abs(rate[:2]).max() > 1e-3
        wc = np.asarray(g.wc[3:6])
        np.testing.assert_allclose((u_ref - u_zero) * b0 / (2 * wc), rate, rtol=1e-6, atol=1e-9)
    with pytest.raises(InputError, match="attitude_rate"):
        ADRCGains(attitude_rate="filter")
