"""Closed-loop facts of the paper's study (Section 6), with tolerances taken from measurement.

Measured on the `matched` preset (quadtrack 0.2, numpy 2.4, numba 0.68, x86-64; 2 % settling
time): Table 3 [s]  BSC 11.55/13.63/23.19/5.14, RA-BSC 15.27/15.88/25.37/8.38,
             RAS-BSC 13.60/14.24/22.87/5.57;
Table 4      BSC 3.551/3.652/1.026 m 23.57 deg, RA-BSC and RAS-BSC 0.1101/0.1052/0.0637 m
             0.632 deg.
"""

from __future__ import annotations

import numpy as np
import pytest

import quadtrack as q
from quadtrack.actuation import input_limits
from quadtrack.analysis import run_metrics
from quadtrack.vehicle import rotor_forces_from_inputs

AXES = ("x", "y", "z", "heading")
P2P = ("x_m", "y_m", "z_m", "heading_deg")


@pytest.fixture(scope="module")
def metrics(matched_runs):
    return {c: run_metrics(r) for c, r in matched_runs.items()}


def test_all_runs_complete(matched_runs):
    for r in matched_runs.values():
        assert r.ok and r.t_end == pytest.approx(150.0) and len(r.t) == 60001


def test_all_three_converge_in_stage1(matched_runs, metrics):
    for c, r in matched_runs.items():
        conv = metrics[c]["convergence_time_s"]
        # measured: slowest is RA-BSC z at 25.4 s
        assert all(np.isfinite(conv[a]) and conv[a] < 30.0 for a in AXES), (c, conv)
        i = np.searchsorted(r.t, 50.0)
        assert np.all(np.abs(r.position_error()[i]) < 0.01)  # measured <= 0.0046 m
        assert abs(np.degrees(r.heading_error()[i])) < 0.01


def test_eso_controllers_keep_stage2_error_far_below_bsc(metrics):
    bsc = metrics["BSC"]
    for c in ("RA-BSC", "RAS-BSC"):
        for k in P2P:
            # measured ratios 0.027 (heading) to 0.062 (z)
            assert metrics[c]["peak_to_peak"][k] < 0.1 * bsc["peak_to_peak"][k], (c, k)
            assert metrics[c]["rmse_stage2"][k] < 0.1 * bsc["rmse_stage2"][k], (c, k)


def test_ras_bsc_converges_no_slower_than_ra_bsc_while_inputs_saturate(metrics):
    ra, ras = metrics["RA-BSC"], metrics["RAS-BSC"]
    # the premise: the inputs do saturate during stage 1
    assert ras["saturated_fraction"]["u1"] > 0 and ra["saturated_fraction"]["u1"] > 0
    for a in AXES:
        assert ras["convergence_time_s"][a] <= ra["convergence_time_s"][a], a
    # and strictly faster in x, y, z (measured gains 1.7, 1.6, 2.5 s)
    for a in ("x", "y", "z"):
        assert ras["convergence_time_s"][a] < ra["convergence_time_s"][a] - 0.5, a


def test_ras_bsc_equals_ra_bsc_when_nothing_saturates(matched_runs):
    """Section 6.2: RAS-BSC 'performs similarly to RA-BSC as long as the input is not saturated';
    with zeta driven by saturation only, stage 2 is the same flight up to the decayed zeta."""
    ra, ras = matched_runs["RA-BSC"], matched_runs["RAS-BSC"]
    s2 = ras.t >= 50.0
    assert np.all(ras.inputs("commanded")[s2] == ras.inputs("applied")[s2])
    np.testing.assert_allclose(ras.position_error()[s2], ra.position_error()[s2], atol=1e-4)


@pytest.mark.parametrize("preset", ["matched", "literal"])
def test_applied_input_never_exceeds_its_limits(preset, matched_runs, literal_runs):
    runs = matched_runs if preset == "matched" else literal_runs
    for c, r in runs.items():
        lim = input_limits(r.scenario.vehicle, r.scenario.options)
        u_app, u_cmd = r.inputs("applied"), r.inputs("commanded")
        assert np.all(np.abs(u_app) <= lim), c
        inside = np.abs(u_cmd) <= lim
        np.testing.assert_array_equal(u_app[inside], u_cmd[inside])
        np.testing.assert_array_equal(u_app[~inside], np.sign(u_cmd[~inside]) * np.broadcast_to(
            lim, u_cmd.shape)[~inside])
        F = np.stack([r[f"F{i}"] for i in range(1, 5)], axis=1)
        np.testing.assert_allclose(F, rotor_forces_from_inputs(u_app), atol=1e-12)


def test_matched_tables_are_reproduced_as_documented(metrics):
    """Regression pins for the README's Table 3/4 rows (deterministic; tolerance covers libm
    differences between platforms)."""
    table3 = {"BSC": (11.55, 13.625, 23.185, 5.135),
              "RA-BSC": (15.265, 15.8825, 25.3675, 8.3775),
              "RAS-BSC": (13.6, 14.235, 22.87, 5.57)}
    table4 = {"BSC": (3.55063, 3.65234, 1.02577, 23.56859),
              "RA-BSC": (0.11007, 0.10520, 0.06373, 0.63176),
              "RAS-BSC": (0.11007, 0.10520, 0.06374, 0.63176)}
    for c in table3:
        got3 = [metrics[c]["convergence_time_s"][a] for a in AXES]
        np.testing.assert_allclose(got3, table3[c], atol=0.05)
        got4 = [metrics[c]["peak_to_peak"][k] for k in P2P]
        np.testing.assert_allclose(got4, table4[c], rtol=0.01)


def test_a_diverging_run_stops_with_a_status_and_keeps_its_data(literal_runs):
    """The literal preset's printed B1 leaves y without roll authority; BSC tips over (the
    paper plant's tilt check: past 135 deg; before it had one, BSC flew on, upside down, until
    it left the 10 km state bound at 95.28 s)."""
    r = literal_runs["BSC"]
    assert r.status == "crashed" and "tilt exceeded plant.crash_tilt_deg" in r.message
    assert 50.0 < r.t_end < 150.0  # measured: stops at 54.16 s
    assert len(r.t) == r.periods and np.all(np.isfinite(r.data))
    assert np.all(np.diff(r.t) > 0)
    df = r.to_pandas()
    assert df.index[-1] == pytest.approx(r.t_end) and df.attrs["status"] == "crashed"


def test_nonfinite_command_is_never_applied():
    """A NaN gain slipping past validation (here forced) stops the run before actuation."""
    sc = q.Scenario(simulation=q.SimulationSettings(duration=1.0))
    from quadtrack.sim.engine import pack
    from quadtrack.sim.layout import N_COLUMNS

    run = pack(sc, "RAS-BSC")
    run.gains[0] = np.nan
    rec = np.empty((run.n_steps + 1, N_COLUMNS))
    status, n_rec, periods = run.fly(run.x0.copy(), rec, 1)
    assert status == 2 and n_rec == 1 and periods == 0
    np.testing.assert_array_equal(rec[0, 41:45], 0.0)  # applied input stayed zero


def test_result_overview_plot(matched_runs):
    import matplotlib

    matplotlib.use("Agg")
    fig = matched_runs["RAS-BSC"].plot()
    assert len(fig.axes) == 3 and len(fig.axes[0].lines) == 6
    import matplotlib.pyplot as plt

    plt.close(fig)
