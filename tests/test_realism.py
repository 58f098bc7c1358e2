"""Sensors, wind, trajectories, crashes, dropouts and scenario files of the realistic model."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

import quadtrack as q
from quadtrack.cli import main
from quadtrack.disturbance.wind import GustSpec, TurbulenceSpec, WindSettings, dryden_series
from quadtrack.reference import MinSnapTrajectory, circle, figure_eight, helix
from quadtrack.reference.min_snap import min_snap_coefficients
from quadtrack.scenario import load_scenario
from quadtrack.sensors import FaultSpec, SensorSettings, SensorSpec


def _num_deriv(traj, t, h=1e-5):
    return (traj(t + h)["position"] - traj(t - h)["position"]) / (2 * h)


@pytest.mark.parametrize("traj", [circle(), helix(), figure_eight(),
                                  MinSnapTrajectory(waypoints=[(0, 0, 1), (4, 2, 2), (6, -3, 3),
                                                               (0, 0, 1)], speed=1.5)])
def test_trajectories_have_exact_derivatives(traj):
    t = np.linspace(0.3, 25.0, 37)
    ref = traj(t)
    np.testing.assert_allclose(ref["velocity"], _num_deriv(traj, t), atol=1e-6)
    acc_num = (traj(t + 1e-4)["velocity"] - traj(t - 1e-4)["velocity"]) / 2e-4
    np.testing.assert_allclose(ref["acceleration"], acc_num, atol=1e-5)


def test_compiled_reference_matches_python(matched_runs):
    traj = MinSnapTrajectory(waypoints=[(0, 0, 1), (4, 2, 2), (6, -3, 3)], speed=1.0)
    sc = q.Scenario(trajectory=traj, simulation=q.SimulationSettings(duration=30.0))
    r = q.simulate(sc, "RA-BSC")
    ref = traj(r.t)["position"]
    np.testing.assert_allclose(np.stack([r["x_ref"], r["y_ref"], r["z_ref"]], 1), ref, atol=1e-9)


def test_min_snap_passes_waypoints_at_rest_and_is_smooth():
    wps = [(0, 0, 1), (5, 0, 2), (5, 5, 3), (0, 5, 1)]
    traj = MinSnapTrajectory(waypoints=wps, speed=2.0, start_time=1.0)
    ref = traj(traj.times)
    np.testing.assert_allclose(ref["position"], wps, atol=1e-9)
    for end in (traj.times[0], traj.times[-1]):
        d = traj(np.array([end - 1e-7, end + 1e-7]))
        assert np.abs(d["velocity"]).max() < 1e-5
    # continuity of velocity and acceleration across interior waypoints
    for tw in traj.times[1:-1]:
        a, b = traj(np.array([tw - 1e-9])), traj(np.array([tw + 1e-9]))
        np.testing.assert_allclose(a["velocity"], b["velocity"], atol=1e-6)
        np.testing.assert_allclose(a["acceleration"], b["acceleration"], atol=1e-5)


def test_min_snap_is_optimal():
    """Every feasible competitor (the optimum plus a null-space direction of the constraints)
    has a larger snap cost."""
    from scipy.linalg import null_space

    from quadtrack.reference.min_snap import min_snap_qp

    pts = np.array([0.0, 3.0, -1.0, 2.0])
    T = np.array([2.0, 3.0, 2.5])
    H, A, b = min_snap_qp(pts, T)
    H, A = H.toarray(), A.toarray()  # sparse (CSR) in the library
    c = min_snap_coefficients(pts, T).ravel()
    np.testing.assert_allclose(A @ c, b, atol=1e-9)
    Z = null_space(A)
    assert Z.shape[1] > 0
    rng = np.random.default_rng(3)
    cost = c @ H @ c
    for _ in range(20):
        c2 = c + Z @ rng.normal(0, 0.05, Z.shape[1])
        np.testing.assert_allclose(A @ c2, b, atol=1e-8)
        assert c2 @ H @ c2 > cost
    # optimality makes the 5th and 6th derivatives continuous although only 1-4 are imposed
    from quadtrack.reference.min_snap import _deriv_row

    C = c.reshape(3, 8)
    for s in range(2):
        for d in (5, 6):
            left = _deriv_row(d, 1.0) @ C[s] / T[s] ** d
            right = _deriv_row(d, 0.0) @ C[s + 1] / T[s + 1] ** d
            assert left == pytest.approx(right, rel=1e-6, abs=1e-6)


def test_min_snap_through_thousands_of_waypoints():
    """The sparse KKT solve: 3000 waypoints pass exactly, start and end at rest (the dense
    formulation of 0.1 needed minutes for 1500; timing is in benchmarks/bench_min_snap.py)."""
    rng = np.random.default_rng(5)
    pts = np.cumsum(rng.uniform(-3, 3, (3000, 3)), axis=0)
    traj = MinSnapTrajectory(waypoints=[tuple(p) for p in pts], speed=2.0)
    t = traj.times
    for i in (0, 1, 1500, 2998, 2999):
        np.testing.assert_allclose(traj(t[i])["position"], pts[i], atol=1e-8)
    np.testing.assert_allclose(traj(t[-1])["velocity"], 0.0, atol=1e-9)
    np.testing.assert_allclose(traj(t[0])["acceleration"], 0.0, atol=1e-9)


def test_sensor_latency_rate_and_noise():
    gps = SensorSpec(rate_hz=10.0, noise_std=(0.0, 0.0, 0.0), latency_s=0.1)
    sens = SensorSettings(enabled=True, gps_position=gps,
                          baro=SensorSpec(rate_hz=50.0, noise_std=(0.2, 0, 0), bias=(0.5, 0, 0)))
    r = q.simulate(q.Scenario(sensors=sens, simulation=q.SimulationSettings(duration=20.0)),
                   "RA-BSC")
    dt = 0.0025
    k = np.arange(len(r.t))
    sample = (k // 40) * 40  # the last 10 Hz sample
    delayed = np.maximum(sample - 40, 0)  # taken 0.1 s earlier
    np.testing.assert_array_equal(r["meas_x"][400:], r["x"][delayed[400:]])
    err = r["meas_z"] - r["z"][np.maximum((k // 8) * 8, 0)]
    assert err.mean() == pytest.approx(0.5, abs=0.02)  # bias
    assert err.std() == pytest.approx(0.2, rel=0.08)  # noise (measured 0.201)
    assert dt == r.scenario.simulation.dt


def test_dryden_turbulence_has_its_intensity():
    spec = TurbulenceSpec(sigma=(1.0, 0.8, 0.5), length_scale=(60.0, 60.0, 10.0), seed=4)
    w = dryden_series(spec, 0.0025, 400 * 3600, 3.0)  # an hour
    np.testing.assert_allclose(w.std(axis=0), spec.sigma, rtol=0.12)
    assert abs(w.mean(axis=0)).max() < 0.2


def test_gust_shape():
    wind = WindSettings(gusts=(GustSpec(start=1.0, duration=2.0, amplitude=(0, 4, 0)),))
    t = np.array([0.5, 1.0, 2.0, 3.0, 3.5])
    np.testing.assert_allclose(wind.series(t)[:, 1], [0, 0, 4, 0, 0], atol=1e-12)


@pytest.mark.parametrize("name", ["paper", "circle", "helix", "figure_eight", "min_snap"])
def test_every_builtin_trajectory_flies_without_excessive_tilt(name):
    """f450-realistic, from rest 5 m / 3 m away from the start of the reference.
    Measured largest tilt: 15.5 deg (paper) ... see the assertion message."""
    sc = load_scenario("f450-realistic")
    traj = {"paper": sc.trajectory, "circle": circle(), "helix": helix(),
            "figure_eight": figure_eight(),
            "min_snap": MinSnapTrajectory(waypoints=[(0, 0, 2), (8, 4, 4), (12, -4, 3),
                                                     (0, 0, 2)], speed=1.5)}[name]
    start = traj(0.0)["position"] + np.array([-5.0, 3.0, 0.0])
    sc = sc.replace(trajectory=traj).with_overrides({"initial.position": start.tolist(),
                                                      "simulation.duration": 60.0})
    for c in ("RAS-BSC", "RA-BSC"):
        r = q.simulate(sc, c)
        tilt = np.degrees(r["tilt"].max())
        assert r.ok and tilt < 40.0, (c, tilt)


def test_a_crash_stops_the_run_and_keeps_its_data():
    """Zero-initialised ESO on a rigid body without a tilt limit: the start-up peaking flips
    BSC's vehicle past 60 deg (measured 88 deg)."""
    sc = load_scenario("f450-realistic").with_overrides({
        "sensors.enabled": False, "options.eso_init": "zero", "options.filter_init": "zero",
        "plant.crash_tilt_deg": 60.0})
    sc = sc.replace(control=q.Scenario().control)
    r = q.simulate(sc, "BSC")
    assert r.status == "crashed" and "tilt" in r.message
    assert r.t_end < 5.0 and np.all(np.isfinite(r.data))
    _, a, b, _ = r.final_state[6:10]
    assert math.degrees(math.acos(1 - 2 * (a * a + b * b))) > 60.0
    box = load_scenario("f450-realistic").with_overrides({"plant.box_max": [500, 500, 3.0]})
    r = q.simulate(box, "RAS-BSC")
    assert r.status == "crashed" and r.final_state[2] > 3.0 and r.data[-1, 3] <= 3.0


def test_gps_dropout_flies_on_the_observer_and_recovers():
    """5 s without GPS in wind: the ESO predicts (its lumped disturbance held), the vehicle
    keeps flying, and the error returns to its usual level once GPS is back."""
    fault = FaultSpec(sensor="gps_position", kind="dropout", start=60.0, end=65.0)
    base = load_scenario("f450-realistic")
    sc = base.replace(sensors=base.sensors.__class__(
        **{**{f: getattr(base.sensors, f) for f in base.sensors.__dataclass_fields__},
           "faults": (fault,)}))
    r = q.simulate(sc, "RAS-BSC")
    ref = q.simulate(base, "RAS-BSC")
    # it flies the whole flight; its 7.7 m drift in the dropout is past metrics.lost_track_m
    assert ref.ok and r.status == "lost_track" and r.t_end == 150.0
    assert "m in y" in r.message or "m in x" in r.message
    for col in ("u1_cmd", "u2_cmd", "u3_cmd", "u4_cmd", "u1", "rotor_speed_1", "F1"):
        assert np.all(np.isfinite(r[col])), col
    out = (r.t >= 60.0) & (r.t < 65.0)
    held = r["meas_x"][out]
    assert np.all(held == held[0])  # no new GPS sample during the dropout
    e = np.linalg.norm(r.position_error()[:, :2], axis=1)
    e_ref = np.linalg.norm(ref.position_error()[:, :2], axis=1)
    # measured: the prediction drifts to 7.7 m horizontal error by the end of the dropout
    # (1.4 m for 2 s, 25 m for 10 s); 15 s after it the RMS error is 0.25 m (0.19 m before).
    assert e[out].max() < 12.0 and e[out][-1] > 2 * e[out][0]
    after = r.t >= 80.0
    assert np.sqrt(np.mean(e[after] ** 2)) < 1.5 * np.sqrt(np.mean(e_ref[after] ** 2))


BAD_FILES = [
    ("[vehicle]\nmas = 2.0\n", "vehicle.mas = 2.0: unknown key"),
    ("[vehicle]\nmass = \"heavy\"\n", "vehicle.mass = 'heavy': must be a real number"),
    ("[plant]\nmodel = \"rigid_body\"\n[actuation]\nmodel = \"rotors\"\n"
     "motor_time_constant = -0.1\n",
     "actuation.motor_time_constant = -0.1: must be >= 0"),
    ("[plant]\nmodel = \"rigid_body\"\n[actuation]\nmodel = \"rotors\"\nf_max = 4.0\n",
     "actuation.f_max = 4.0: 4 x f_max = 16 N cannot hold the weight"),
    ("[trajectory]\nkind = \"spiral\"\n", "trajectory.kind = 'spiral': must be one of"),
    ("[[sensors.faults]]\nsensor = \"gps\"\nkind = \"dropout\"\nstart = 1.0\n",
     "sensors.faults[0].sensor = 'gps': must be one of"),
]


@pytest.mark.parametrize(("text", "message"), BAD_FILES)
def test_bad_scenario_files_give_one_line_naming_file_key_value(text, message, tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    out = tmp_path / "out"
    assert main(["run", str(f), "--out", str(out), "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{f}: " in err and message in err, err
    assert not out.exists()


def test_builtin_scenarios_load_and_paper_toml_is_the_default():
    assert load_scenario("paper") == q.paper_scenario()
    sc = load_scenario("f450-realistic")
    assert sc.plant.model == "rigid_body" and sc.actuation.model == "rotors"
    assert sc.sensors.enabled and sc.wind.turbulence is not None
    assert sc.plant_vehicle.mass == pytest.approx(2.2) and sc.vehicle.mass == 2.0
    # round trip through plain data
    assert q.Scenario.from_dict(sc.to_dict()) == sc
    with pytest.raises(q.InputError, match="neither a built-in"):
        load_scenario("nowhere.toml")


def test_run_command_end_to_end(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "quadtrack", "run", "f450-realistic",
                           "--controllers", "RAS-BSC,BSC", "--out", str(out), "--no-figures",
                           "--set", "simulation.duration=60"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "RMSE in stage 2" in proc.stdout and "RAS-BSC" in proc.stdout
    import json

    doc = json.loads((out / "metrics.json").read_text())
    assert set(doc["controllers"]) == {"RAS-BSC", "BSC"}
    assert set(doc["controllers"]["BSC"]["peak_to_peak"]) == {"x_m", "y_m", "z_m", "heading_deg"}
    assert (out / "timeseries_BSC.parquet").exists()


def test_a_damaged_rotor_loses_its_share_from_the_fault_time_on():
    """Hover thrust with rotor 1 (front, +x arm) keeping 70 % of its thrust from t = 0.5 s:
    before, the state does not move; after, the vehicle sinks and pitches nose down (u3 =
    F3 - F1 grows)."""
    from quadtrack.errors import InputError
    from quadtrack.plant import plant_step
    from quadtrack.scenario.realism import PlantSettings

    v = q.PAPER_VEHICLE
    calm = q.SinusoidalDisturbance(onset=1e9)
    plant = PlantSettings(model="rigid_body", rotor_fault=1, rotor_fault_thrust=0.7,
                          rotor_fault_time=0.5)
    x = np.array(q.InitialState(position=(0, 0, 2), attitude=(0, 0, 0)).rigid_body_state())
    u = [v.mass * v.gravity, 0.0, 0.0, 0.0]
    before = plant_step(x, u, 0.0, 0.25, v, calm, q.PaperOptions(), plant=plant)
    np.testing.assert_allclose(before[3:6], 0.0, atol=1e-12)
    after = plant_step(x, u, 0.5, 0.25, v, calm, q.PaperOptions(), plant=plant)
    assert after[5] < -0.1  # 7.5 % of the weight missing: sinks
    assert after[11] > 0.1  # body rate about y: F3 > F1 pitches it (u3 > 0)
    with pytest.raises(InputError):
        PlantSettings(model="paper", rotor_fault=2)
    with pytest.raises(InputError):
        PlantSettings(model="rigid_body", rotor_fault=5)


def test_an_oscillating_wind_is_its_constant_plus_a_sine():
    from quadtrack.disturbance.wind import WindSettings

    w = WindSettings(constant=(8.5, 0.0, 0.0), oscillation=(2.4, 0.0, 0.0),
                     oscillation_frequency=1.0)
    t = np.linspace(0.0, 10.0, 101)
    np.testing.assert_allclose(w.series(t)[:, 0], 8.5 + 2.4 * np.sin(t), rtol=0, atol=1e-12)
    assert not w.calm


@pytest.mark.parametrize("controller, key, mode, lo, hi", [
    ("RAS-BSC", "control.thrust", "vertical", -0.05, 0.05),
    ("RAS-BSC", "control.thrust", "projected", -0.6, -0.2),
    ("RAS-BSC", "control.thrust", "norm", 1.0, 3.0),
    ("ADRC", "controller_gains.ADRC.thrust", "vertical", -0.05, 0.05),
    ("ADRC", "controller_gains.ADRC.thrust", "norm", 0.4, 1.5),
])
def test_a_lagging_attitude_biases_the_altitude_unless_the_thrust_holds_the_vertical(
        controller, key, mode, lo, hi):
    """On the noisy F450 the desired tilt is noisier than the attitude that follows it. u1 =
    m |w| then climbs and u1 = m w . B1 sinks, both of second order in the lag and booked by
    the observer as known input, not as disturbance; u1 = m w_z / b3_z holds the vertical force
    (the mean z error over t = 20-60 s, measured: +1.83, -0.39, +0.87 m against -0.008 m)."""
    sc = load_scenario("f450-realistic").with_overrides({"simulation.duration": 60.0, key: mode})
    r = q.simulate(sc, controller)
    assert r.status == "ok"
    d = r.data
    col = {n: k for k, n in enumerate(r.columns)}
    late = d[:, 0] > 20.0
    ez = d[late, col["z"]] - d[late, col["z_ref"]]
    assert lo < ez.mean() < hi
