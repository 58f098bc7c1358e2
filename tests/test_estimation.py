"""The navigation filter (quadtrack.estimation.ekf): consistent, it rides out a GPS dropout,
its latency compensation pays, and the controllers that fly on it read it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import chi2

import quadtrack as qt
from quadtrack.control.registry import CONTROLLER_NAMES
from quadtrack.errors import InputError
from quadtrack.estimation.ekf import EstimationSettings, replay
from quadtrack.scenario.builtin import load_scenario
from quadtrack.sensors.model import FaultSpec, SensorSettings
from quadtrack.sim.engine import flies_on_filter

DT = 0.0025
G = 9.81


def _rotation(t):
    """Body-to-world rotations of a vehicle on the trajectory below (thrust along the needed
    acceleration, a slowly swinging heading), as (n, 3, 3)."""
    a = _acceleration(t) + np.array([0.0, 0.0, G])
    zb = a / np.linalg.norm(a, axis=-1, keepdims=True)
    psi = 0.3 * np.sin(0.5 * t)
    xc = np.stack([np.cos(psi), np.sin(psi), 0.0 * psi], -1)
    yb = np.cross(zb, xc)
    yb /= np.linalg.norm(yb, axis=-1, keepdims=True)
    return np.stack([np.cross(yb, zb), yb, zb], -1)


def _acceleration(t):
    return np.stack([-0.5 * np.cos(0.5 * t), -0.5 * np.sin(0.5 * t), -0.245 * np.sin(0.7 * t)],
                    -1)


def truth_series(duration: float = 20.0):
    """A 2 m circle at 1 m/s with a vertical swing: the sensors' truth (n, 15) and the
    rotations."""
    t = np.arange(round(duration / DT) + 1) * DT
    p = np.stack([2 * np.cos(0.5 * t), 2 * np.sin(0.5 * t), 1 + 0.5 * np.sin(0.7 * t)], -1)
    v = np.stack([-np.sin(0.5 * t), np.cos(0.5 * t), 0.35 * np.cos(0.7 * t)], -1)
    R = _rotation(t)
    h = 1e-5
    W = np.einsum("nji,njk->nik", R, (_rotation(t + h) - _rotation(t - h)) / (2 * h))
    w = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], -1)  # R' R-dot = [w]x
    euler = np.stack([np.arctan2(R[:, 2, 1], R[:, 2, 2]), -np.arcsin(R[:, 2, 0]),
                      np.arctan2(R[:, 1, 0], R[:, 0, 0])], -1)
    f = np.einsum("nji,nj->ni", R, _acceleration(t) + np.array([0.0, 0.0, G]))
    return t, np.hstack([p, euler, v, w, f]), R


def error_state(est, R, truth, ba, bg):
    """``dp, dv, dtheta (global), db_a, db_g`` of the filter's estimates."""
    w, x, y, z = est[:, 6:10].T
    rows = ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))
    Rh = np.stack([np.stack(r, -1) for r in rows], 1)
    E = np.einsum("nij,nkj->nik", R, Rh)  # R_true R_hat' = Exp(dtheta)
    dth = 0.5 * np.stack([E[:, 2, 1] - E[:, 1, 2], E[:, 0, 2] - E[:, 2, 0],
                          E[:, 1, 0] - E[:, 0, 1]], -1)
    return np.hstack([truth[:, 0:3] - est[:, 0:3], truth[:, 6:9] - est[:, 3:6], dth,
                      np.asarray(ba) - est[:, 10:13], np.asarray(bg) - est[:, 13:16]])


def sensors(seed, ba=(0.0, 0.0, 0.0), bg=(0.0, 0.0, 0.0), faults=()):
    """The default suite with a vibrating accelerometer (1 m/s^2) and the given biases."""
    s = SensorSettings(enabled=True, seed=seed, faults=faults)
    return replace(s, accel=replace(s.accel, bias=tuple(ba), vibration_std=(1.0, 1.0, 1.0)),
                   gyro=replace(s.gyro, bias=tuple(bg)))


def test_the_filter_is_consistent_over_seeds():
    """NEES of position, velocity and attitude (9 dof) averaged over 20 seeds (the biases drawn
    from the filter's prior each time), from 5 s to 20 s: the average lies inside the two-sided
    95 % chi-square bounds at 80 % of the instants or more, and its mean within 15 % of 9
    (measured: 91 % of instants, mean 9.74; without the sensors' latency 9.18)."""
    t, truth, R = truth_series()
    rng = np.random.default_rng(0)
    est_settings = EstimationSettings(initial_std=(0.5, 0.5, 0.05, 0.05, 0.005))
    n_seeds, d = 20, 9
    nees = []
    for seed in range(n_seeds):
        ba, bg = rng.normal(0, 0.05, 3), rng.normal(0, 0.005, 3)
        est, cov = replay(truth, sensors(seed, ba, bg), est_settings, dt=DT)
        e = error_state(est, R, truth, ba, bg)[:, :d]
        nees.append(np.einsum("ni,nij,nj->n", e, np.linalg.inv(cov[:, :d, :d]), e))
    anees = np.mean(nees, axis=0)[t > 5.0]
    lo, hi = chi2.ppf([0.025, 0.975], n_seeds * d) / n_seeds
    inside = np.mean((anees > lo) & (anees < hi))
    assert inside >= 0.8, (inside, anees.mean())
    assert abs(anees.mean() / d - 1.0) < 0.15, anees.mean()


def test_a_gps_dropout_grows_the_covariance_and_the_estimate_follows():
    """GPS position and velocity out from 8 s to 14 s: the horizontal position's standard
    deviation grows through the outage (to more than 3x its value before), the error stays
    within 3 sigma of it, and it falls back within a second of the GPS's return."""
    t, truth, R = truth_series()
    out = (FaultSpec(sensor="gps_position", kind="dropout", start=8.0, end=14.0),
           FaultSpec(sensor="gps_velocity", kind="dropout", start=8.0, end=14.0))
    est, cov = replay(truth, sensors(4, faults=out), dt=DT)
    e = error_state(est, R, truth, 0.0, 0.0)
    sx = np.sqrt(cov[:, 0, 0])
    before, during = (t > 6) & (t < 8), (t >= 8) & (t < 14)
    end = np.searchsorted(t, 13.99)
    assert sx[end] > 3 * sx[before].mean()
    assert np.all(np.diff(sx[during]) > -1e-12)  # only the prediction: it never shrinks
    assert np.all(np.abs(e[during, 0]) < 3 * sx[during] + 1e-3)
    after = np.searchsorted(t, 15.0)
    assert sx[after] < 1.5 * sx[before].mean()


def test_fusing_each_measurement_at_its_time_beats_fusing_it_as_current():
    """GPS 0.1 s late: fusing each sample against the estimate of its time (``latency =
    "compensate"``) halves the position error of fusing it as current (measured 0.027 against
    0.067 m RMS) and lowers the velocity's (0.031 against 0.042 m/s)."""
    t, truth, R = truth_series()
    rms = {}
    for lat in ("compensate", "ignore"):
        est, _ = replay(truth, sensors(3), EstimationSettings(latency=lat), dt=DT)
        e = error_state(est, R, truth, 0.0, 0.0)[t > 5.0]
        rms[lat] = (np.sqrt(np.mean(e[:, 0:3] ** 2)), np.sqrt(np.mean(e[:, 3:6] ** 2)))
    assert rms["compensate"][0] < 0.6 * rms["ignore"][0], rms
    assert rms["compensate"][1] < 0.9 * rms["ignore"][1], rms


def test_the_filter_learns_the_imu_biases():
    """Accelerometer bias (0.1, -0.05, 0.08) m/s^2 and gyro bias (0.01, -0.01, 0.005) rad/s:
    after 20 s on the circle the estimates are within 0.03 m/s^2 and 0.001 rad/s of them."""
    t, truth, _ = truth_series()
    ba, bg = (0.1, -0.05, 0.08), (0.01, -0.01, 0.005)
    est, _ = replay(truth, sensors(5, ba, bg), dt=DT)
    last = t > 18.0
    np.testing.assert_allclose(est[last, 10:13].mean(0), ba, atol=0.03)
    np.testing.assert_allclose(est[last, 13:16].mean(0), bg, atol=1e-3)


def test_heading_only_estimates_tilt_from_the_imu_and_gps():
    """Of the INS only the heading (a magnetometer's): roll and pitch come from the IMU and GPS
    velocity, within 0.5 deg RMS after 5 s (the whole INS: about 0.01 deg)."""
    t, truth, R = truth_series()
    est, _ = replay(truth, sensors(6), EstimationSettings(attitude="heading"), dt=DT)
    e = error_state(est, R, truth, 0.0, 0.0)[t > 5.0]
    assert np.degrees(np.sqrt(np.mean(e[:, 6:8] ** 2))) < 0.5


def test_what_each_controller_flies_on():
    """On f450-realistic the baselines whose sources assume a state estimate fly on the filter
    (PID, SE3, INDI), RAS-BSC, RA-BSC, BSC and ADRC on their observers; ``kind`` and the
    per-controller table override it; with perfect sensors nobody does."""
    sc = load_scenario("f450-realistic")
    on = {c for c in CONTROLLER_NAMES if flies_on_filter(sc, c)}
    assert on == {"PID", "SE3", "INDI"}
    raw = sc.with_overrides({"estimation.kind": "none", "estimation.controllers.PID": "ekf"})
    assert {c for c in CONTROLLER_NAMES if flies_on_filter(raw, c)} == {"PID"}
    assert not any(flies_on_filter(qt.paper_scenario(), c) for c in CONTROLLER_NAMES)
    with pytest.raises(InputError, match=r"estimation\.controllers"):
        sc.with_overrides({"estimation.controllers.XYZ": "ekf"})
    with pytest.raises(InputError, match=r"estimation\.kind"):
        sc.with_overrides({"estimation.kind": "kalman"})


def test_on_the_filter_the_baselines_velocity_error_is_small():
    """INDI on f450-realistic: the velocity it flies on (the filter's) is within 0.1 m/s RMS
    of the truth from 30 s to 60 s (measured: 0.014 m/s over the 150 s flight's stage 2), where
    the raw GPS velocity is held for 0.1 s and 0.1 s late."""
    sc = load_scenario("f450-realistic").with_overrides(
        {"simulation.duration": 60.0, "simulation.record_every": 400,
         "metrics.stage1": [0.0, 30.0], "metrics.stage2": [30.0, 60.0]})
    r = qt.simulate(sc, "INDI")
    assert r.status == "ok"
    assert r.streamed_metrics["estimate_rmse_mps"] < 0.1


def test_a_filter_past_its_gate_resets_to_the_measurements():
    """The vehicle stops dead at 1 s (an impact the IMU does not see, as a ground contact in
    the plant): every GPS sample is then past the 5-sigma gate. After ``reset_after_s`` (1 s)
    of rejections the velocity, then the position, are reset to the GPS (measured: 0.05 m/s at
    2.1 s, 0.02 m at 2.5 s); without the reset the estimate would run away at 3 m/s."""
    t = np.arange(2401) * DT
    truth = np.zeros((t.size, 15))
    truth[:, 14] = G
    truth[:, 0] = np.where(t < 1.0, 3.0 * t, 3.0)
    truth[:, 6] = np.where(t < 1.0, 3.0, 0.0)
    est, _ = replay(truth, SensorSettings(enabled=True, seed=1), dt=DT)
    assert abs(est[np.searchsorted(t, 1.5), 3]) > 2.0  # still rejected half a second on
    after = t > 3.0
    assert np.max(np.abs(est[after, 3])) < 0.2
    assert np.max(np.abs(est[after, 0] - 3.0)) < 0.2
