"""What a tuning trial must satisfy before it flies: each controller's stability certificate.

Which one a controller carries is its spec's ``certificate``:

``"lyapunov"``: RAS-BSC and RA-BSC (:mod:`quadtrack.analysis.stability`)
    Theorem 1 (``alpha > 0``: the ESO's error is ultimately bounded), the weighted Theorem 2
    certificate (a positive-definite ``Pi_w`` for searched block weights and ``c_j``: the
    closed loop is ultimately bounded, with the proof's gaps named there), and the ESO
    bandwidth ordering ``omega1 < omega2`` with each observer faster than the loop it feeds,
    ``omega1 > max(k1 + k2)`` and ``omega2 > max(k4 + k5)`` (the time-scale separation an
    ESO-based cascade relies on; Table 2 has 5 < 35, 1.18 < 5, 3 < 35). The ordering is this
    project's reading, the paper states none: Remark 1 only weighs accuracy against noise.
``"hover_margins"``: SE3, PID, ADRC, INDI (:mod:`quadtrack.analysis.margins`)
    gain margin >= 6 dB and phase margin >= 45 deg in every loop of the module's hover model
    (its spec's ``hover_loops``), with the motor lag, the control period and the sensors'
    delays of the training scenario; every loop stable.

A tuning certifies its gains on each design its training rungs perturb (:func:`configurations`
of their families' base scenarios: the paper's plant with ideal actuation and sensors, the F450
with its 40 ms motors and its sensors); the rungs' perturbations (mass, a slower motor, wind)
are what the margins are there for, and the flights test them.

BSC is not tuned: it is an ablation without the ESO, so neither theorem is about its law.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["TUNABLE", "Verdict", "certify"]

from quadtrack.control.registry import CONTROLLERS, controller_spec

#: Controllers ``quadtrack tune`` accepts: those whose spec names a certificate.
TUNABLE = tuple(c.name for c in CONTROLLERS if c.certificate is not None)


@dataclass(frozen=True)
class Verdict:
    """Whether gains pass their certificate.

    Attributes
    ----------
    holds : bool
    violated : list of str
        One line per violated condition.
    certificate : str
        What the gains carry (or would carry), in words.
    figures : dict
        The numbers behind it (``alpha``, ``theorem2_margin``, ``worst_gm_db``, ...).
    deficit : float
        How far from holding (0 when it holds): the constraint value a sampler steers by.
    """

    holds: bool
    violated: list[str] = field(default_factory=list)
    certificate: str = ""
    figures: dict[str, float] = field(default_factory=dict)
    deficit: float = 0.0


def _backstepping(gains, eso, scenario) -> Verdict:
    from quadtrack.analysis.stability import (
        best_certificate,
        lipschitz_constants,
        theorem1,
        theorem2,
    )

    bad: list[str] = []
    w1, w2 = eso.omega1, eso.omega2
    deficit = 0.0
    if not w1 < w2:
        bad.append(f"ESO ordering: omega1 = {w1:.3g} is not below omega2 = {w2:.3g}")
        deficit += math.log(w1 / w2) + 0.1
    loop1 = max(a + b for a, b in zip(gains.k1, gains.k2, strict=True))
    loop2 = max(a + b for a, b in zip(gains.k4, gains.k5, strict=True))
    if not w1 > loop1:
        bad.append(f"ESO ordering: omega1 = {w1:.3g} is not above max(k1 + k2) = {loop1:.3g}")
        deficit += math.log(loop1 / w1) + 0.1
    if not w2 > loop2:
        bad.append(f"ESO ordering: omega2 = {w2:.3g} is not above max(k4 + k5) = {loop2:.3g}")
        deficit += math.log(loop2 / w2) + 0.1
    gamma = lipschitz_constants(scenario.model, eso)
    t1 = theorem1(w1, w2, *gamma)
    figs = {"alpha": float(t1.alpha)}
    if not t1.holds:
        bad.append(f"Theorem 1: alpha = {t1.alpha:.3g} <= 0")
        deficit += 1.0 - t1.alpha / t1.omega_m
        return Verdict(False, bad, "none (Theorem 1 fails)", figs, deficit)
    # the unit-weight Pi with every c_j -> 0 first (cheap), then the weighted search
    t2 = theorem2(gains, w1, w2, gamma[1], gamma[2], t1.alpha, t1.lambda_max_P,
                  c=(1e-3,) * 5)
    if t2.holds:
        figs["theorem2_margin"] = float(t2.lambda_min_Pi)
        cert = "Theorem 1 and Theorem 2 (unit weights, c_j = 1e-3)"
    else:
        c = best_certificate(gains, w1, w2, gamma[1], gamma[2], t1.alpha)
        figs["theorem2_margin"] = float(c.margin)
        if not c.holds:
            bad.append(f"Theorem 2: no weighted certificate found (best scale-free margin "
                       f"{c.margin:.3g})")
            deficit += 0.1 - c.margin
        cert = ("Theorem 1 and the weighted Theorem 2 (w = ["
                + ", ".join(f"{x:.3g}" for x in c.weights) + "], c = ["
                + ", ".join(f"{x:.3g}" for x in c.c) + "])")
    cert += f", alpha = {t1.alpha:.3g}, ESO ordering"
    return Verdict(not bad, bad, cert if not bad else "none", figs, deficit if bad else 0.0)


def _margins(controller, gains, scenario) -> Verdict:
    from quadtrack.analysis.margins import hover_margins

    rep = hover_margins(controller, gains, scenario)
    figs = {"worst_gm_db": float(rep.worst_gm_db), "worst_pm_deg": float(rep.worst_pm_deg)}
    cert = (f"hover margins: every loop stable, gain margin >= {rep.gm_min_db:g} dB, phase "
            f"margin >= {rep.pm_min_deg:g} deg (worst {rep.worst_gm_db:.1f} dB, "
            f"{rep.worst_pm_deg:.1f} deg)")
    return Verdict(rep.holds, rep.failing, cert if rep.holds else "none", figs, rep.deficit)


def certify(controller: str, gains, eso, scenario) -> Verdict:
    """The certificate of ``controller`` with ``gains`` (and ``eso``) on ``scenario``'s
    vehicle, actuation and sensors."""
    from quadtrack import _validate as v

    v.choice("controller", controller, TUNABLE)
    if controller_spec(controller).certificate == "lyapunov":
        return _backstepping(gains, eso, scenario)
    return _margins(controller, gains, scenario)


def configurations(controller: str, scenarios) -> list[tuple[str, object]]:
    """The distinct configurations a certificate depends on among ``(label, scenario)`` pairs:
    the controller's vehicle model for the theorems; for the hover margins also the actuation
    (motor lag), the control period and the sensors' rates and latencies."""
    import json

    from quadtrack._config import to_dict

    seen: dict[str, tuple[str, object]] = {}
    for label, sc in scenarios:
        key = {"vehicle": to_dict(sc.model)}
        if controller not in ("RAS-BSC", "RA-BSC"):
            sens = to_dict(sc.sensors)
            key |= {"actuation": [sc.actuation.model, sc.actuation.motor_time_constant],
                    "dt": sc.simulation.dt,
                    "sensors": [sens["enabled"]] + [
                        [sens[n]["rate_hz"], sens[n]["latency_s"]]
                        for n in ("gps_position", "baro", "ins", "gps_velocity", "gyro")]}
        k = json.dumps(key, sort_keys=True, default=str)
        if k not in seen:
            seen[k] = (label, sc)
    return list(seen.values())


def certify_all(controller: str, gains, eso, configs) -> Verdict:
    """:func:`certify` on every ``(label, scenario)`` of ``configs``: it holds if it holds on
    each; the violated conditions are named with the configuration's label."""
    verdicts = [(label, certify(controller, gains, eso, sc)) for label, sc in configs]
    if len(verdicts) == 1:
        return verdicts[0][1]
    holds = all(vd.holds for _, vd in verdicts)
    violated = [f"[{label}] {x}" for label, vd in verdicts for x in vd.violated]
    figs: dict[str, float] = {}
    for _, vd in verdicts:
        for k, x in vd.figures.items():
            figs[k] = min(figs.get(k, x), x)  # the worst configuration's figure
    labels = ", ".join(label for label, _ in verdicts)
    cert = (verdicts[0][1].certificate.split(" (worst")[0] if holds else "none")
    if holds and "worst_gm_db" in figs:
        cert += (f" on each of {len(verdicts)} configurations ({labels}); worst "
                 f"{figs['worst_gm_db']:.1f} dB, {figs['worst_pm_deg']:.1f} deg")
    elif holds:
        cert = verdicts[0][1].certificate + f" (the same model in {labels})"
    return Verdict(holds, violated, cert, figs, sum(vd.deficit for _, vd in verdicts))
