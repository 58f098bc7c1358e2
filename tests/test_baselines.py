"""The baselines at their sources' defaults (issue 32): PID at PX4's parameters with its
hover-thrust estimator, yaw weight and thrust limit; SE3 at PX4's stiffness; both certified;
every controller but the paper's ablation BSC tracks the realistic F450 and the paper's circle;
the equal-bandwidth procedure stays a named set (``--gains procedure``)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import quadtrack as q
from quadtrack.analysis.margins import hover_margins
from quadtrack.cli import main
from quadtrack.control.geometric import SE3Gains
from quadtrack.control.pid import P_KA, PX4_DEFAULTS, PIDGains
from quadtrack.control.registry import CONTROLLER_NAMES
from quadtrack.control.setpoints import limit_thrust_priority
from quadtrack.disturbance import SinusoidalDisturbance
from quadtrack.reference.library import circle
from quadtrack.scenario.builtin import load_scenario


def _stage2_rmse(r: q.SimResult) -> np.ndarray:
    ms = r.scenario.metrics
    m = (r.t >= ms.stage2[0]) & (r.t <= ms.stage2[1])
    return np.sqrt(np.mean(r.position_error()[m] ** 2, axis=0))


def test_pid_defaults_are_px4s():
    g = PIDGains()
    assert (g.kp, g.kv, g.kvi) == ((0.95, 0.95, 1.0), (1.8, 1.8, 4.0), (0.4, 0.4, 2.0))
    assert g.ka == (6.5, 6.5, 2.8) and g.yaw_weight == 0.4 and g.tilt_max_deg == 45.0
    assert g.hover_thrust == "estimate" and g.xy_margin == 0.3
    for name, value in PX4_DEFAULTS.items():
        field, axes = name.split(".")
        assert getattr(g, field)[0 if axes in ("xy", "rp") else 2] == pytest.approx(value)
    # PX4 divides the yaw gain by the weight that scales the yaw error: a small error sees 2.8
    assert g.pack()[P_KA + 2] == pytest.approx(2.8 / 0.4)
    proc = PIDGains.procedure()  # its z position stiffness K_p K_v is 39 times below PX4's
    assert proc.kp[2] * proc.kv[2] == pytest.approx(g.kp[2] * g.kv[2] / 39, rel=0.02)


def test_the_vertical_demand_keeps_priority_with_a_horizontal_margin():
    """PX4's thrust limit: at 10 m/s^2 up and 14 sideways on a 15 m/s^2 budget the vertical
    demand is met whole (it leaves more than 30 % of the budget sideways) and the horizontal
    gets the rest; at 20 up the vertical is cut to leave the 30 % margin sideways."""
    s0, _, s2, n, cut = limit_thrust_priority(14.0, 0.0, 10.0 - 9.81, 9.81, 10.0, 15.0, 0.3)
    assert cut and n == pytest.approx(15.0)
    assert s2 == pytest.approx(10.0)
    assert s0 == pytest.approx(math.sqrt(15.0**2 - 10.0**2))
    s0, _, s2, n, cut = limit_thrust_priority(14.0, 0.0, 20.0 - 9.81, 9.81, 10.0, 15.0, 0.3)
    assert s0 == pytest.approx(4.5) and s2 == pytest.approx(math.sqrt(15.0**2 - 4.5**2))
    assert not limit_thrust_priority(1.0, 0.0, 0.0, 9.81, 1.0, 15.0, 0.3)[4]


def test_the_hover_thrust_estimator_finds_a_heavier_vehicle():
    """The F450 30 % heavier than PID's model, hovering on the vibrating accelerometer: the
    estimated mass is within 3 % of the true one over the last 10 s of 30 (with
    ``hover_thrust = "model"`` it stays the model's), and the altitude holds within 5 cm."""
    base = load_scenario("f450-bench").with_overrides({"mismatch.mass": 1.3,
                                                       "simulation.duration": 30.0})
    for mode, ratio in (("estimate", 1.3), ("model", 1.0)):
        r = q.simulate(base.with_overrides({"controller_gains.PID.hover_thrust": mode}), "PID")
        assert r.ok
        last = r.t > 20.0
        assert np.mean(r["mass_ratio"][last]) == pytest.approx(ratio, rel=0.03)
        assert np.sqrt(np.mean(r.position_error()[last, 2] ** 2)) < 0.05


@pytest.mark.parametrize("name", ["PID", "SE3"])
def test_the_defaults_are_certified_on_the_filter(name):
    """The hover margins (gain 6 dB, phase 45 deg in every loop) hold for the defaults on the
    bench's F450, flying on the navigation filter."""
    sc = load_scenario("f450-bench")
    gains = sc.controller_gains.of(name)
    assert hover_margins(name, gains, sc).holds


def test_every_controller_but_bsc_tracks_the_realistic_f450():
    """f450-realistic (150 s, the 10 % heavier F450 in wind, gusts, GPS, INS and a vibrating
    IMU): stage-2 3-D RMSE at most 1 m for every controller but the paper's ablation BSC
    (measured: RAS-BSC, RA-BSC 0.25, ADRC 0.24, SE3 0.08, PID 0.08, INDI 0.22)."""
    sc = load_scenario("f450-realistic").with_overrides({"simulation.record_every": 40})
    for c in CONTROLLER_NAMES:
        if c == "BSC":
            continue
        r = q.simulate(sc, c)
        assert r.ok, (c, r.message)
        assert np.linalg.norm(_stage2_rmse(r)) <= 1.0, c


def test_every_controller_tracks_the_paper_circle_within_5_cm():
    """The paper plant, calm, on a 2 m circle at 0.5 rad/s started on it: every controller's
    RMSE per axis after 20 s within 5 cm (measured: PID 11 mm in x, y; it was 127 mm at the
    equal-bandwidth procedure's gains)."""
    w, rad = 0.5, 2.0
    sc = q.Scenario(trajectory=circle(radius=rad, period=2 * math.pi / w, center=(0, 0, 2.0)),
                    disturbance=SinusoidalDisturbance(onset=1e9),
                    initial=q.InitialState(position=(rad, 0.0, 2.0), velocity=(0.0, rad * w, 0.0),
                                           attitude=(0.0, 0.0, 0.0)),
                    simulation=q.SimulationSettings(duration=40.0),
                    metrics=q.MetricSettings(stage1=(0.0, 20.0), stage2=(20.0, 40.0)))
    for c in CONTROLLER_NAMES:
        r = q.simulate(sc, c)
        assert np.all(_stage2_rmse(r) < 0.05), (c, _stage2_rmse(r))
    slow = sc.with_overrides({f"controller_gains.PID.{k}": list(v) if isinstance(v, tuple) else v
                              for k, v in PIDGains.procedure().__dict__.items()})
    assert np.max(_stage2_rmse(q.simulate(slow, "PID"))) > 0.05  # the procedure's lag


def test_gains_procedure_flies_the_equal_bandwidth_set(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "paper", "--controllers", "PID,SE3", "--gains", "procedure",
                 "--no-figures", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "gains: PID's from procedure" in text and "gains: SE3's from procedure" in text
    flown = q.Scenario.from_dict(json.loads((out / "scenario.json").read_text()))
    assert flown.controller_gains.of("SE3") == SE3Gains.procedure()
    assert flown.controller_gains.of("PID") == PIDGains.procedure()


def test_indi_without_rotor_speeds_flies_on_its_actuator_model():
    """Smeur et al.'s fallback without rotor-speed feedback: the increments start from a 40 ms
    first-order model of the applied input. On f450-realistic it flies as the ESC telemetry
    does (measured: stage-2 3-D RMSE 0.222 against 0.223 m), and the runs differ."""
    sc = load_scenario("f450-realistic").with_overrides({"simulation.record_every": 40})
    rms = {}
    for mode in ("rotor_speeds", "model"):
        r = q.simulate(sc.with_overrides({"controller_gains.INDI.delivered": mode}), "INDI")
        assert r.ok
        rms[mode] = float(np.linalg.norm(_stage2_rmse(r)))
    assert rms["model"] < 0.3 and rms["model"] != rms["rotor_speeds"]
    with pytest.raises(q.InputError, match="delivered"):
        sc.with_overrides({"controller_gains.INDI.delivered": "telepathy"})
