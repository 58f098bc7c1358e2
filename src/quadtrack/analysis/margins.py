"""Gain and phase margins of the cascaded linear designs, linearised at hover.

At hover with the controller's model exact (small angles, zero yaw), every baseline decouples
into single-input loops per axis, each closed around the loops inside it. With ``A(s) = 1 /
(tau_m s + 1)`` the motor (1 when the actuation has no motor model) and ``D(s)`` a delay (a
third-order Padé approximant) of half a control period (the zero-order hold) plus the latency
and half the sample interval of the sensor the loop reads (on the navigation filter: the
IMU's), the open loops broken at the plant input are (moments and accelerations normalised by
``J`` and ``m``; ``T = L / (1 + L)``):

PID (PX4 cascade, :mod:`quadtrack.control.pid`)
    rate ``L_w = (k_w + k_wi/s + k_wd s w_c / (s + w_c)) A D_att / s``; attitude ``L_a = k_a
    T_w / s`` (the yaw's too: PX4 divides its gain by the yaw weight); velocity ``L_v = (k_v +
    k_vi/s) T_a D_pos / s`` (x, y: the tilt closes through the attitude loop, ``a = g theta``);
    vertical velocity ``L_vz = (k_v + k_vi / s) A D_pos / s``; position ``L_p = k_p T_v / s``.
ADRC (:mod:`quadtrack.control.adrc`)
    per channel the LESO and PD form one controller ``u = C_r(s) r + C_y(s) y`` (Gao 2003,
    r's derivatives zero for the attitude) when the LESO is driven by the command through its
    nominal rotors ``A_n = 1 / (tau_m s + 1)``: with ``K z = K (Z_u A_n C_d u + Z_y y)`` the LESO's
    feedback, ``C_y = -K Z_y / (1 + K Z_u A_n C_d)`` with ``C_d = (d s / 3 + 1)^-3`` the
    LESO's delay chain of ``delay_s`` (1 by default); attitude ``L = -C_y A D_att / s^2`` and z
    ``L = -C_y A D_pos / s^2`` (b0 scaled out). The x, y LESOs are driven by the acceleration
    the measured attitude produces, ``g theta = T_att a_c`` with ``T_att = P C_r / (1 - P
    C_y)``: broken at ``a_c``, ``L = K (Z_u C_d + Z_y D_pos / s^2) T_att``. ADRC's loops read
    the INS, the GPS position and the barometer only (no rates).
SE3 (:mod:`quadtrack.control.geometric`)
    attitude ``L_R = (k_R + k_W s) (1 + k_I / (k_W s)) A D_att / s^2``; position ``L_x = (k_x +
    k_v s) (1 + k_i / (k_v s)) T_R D_pos / s^2`` (z: ``A`` for ``T_R``): the integrals of
    Goodarzi et al.'s form, their bounds and conditional integration inactive at hover.
INDI (:mod:`quadtrack.control.indi`)
    with the model exact the increment cancels the filtered terms, so the commanded moment is
    ``J nu``: rate ``L_w = k_w A D_att / s``, attitude ``L_a = k_a T_w / s``, position ``L_x =
    (k_p + k_v s) T_a D_pos / s^2`` (z: ``A``). The synchronising filter only enters with a
    model error, which a hover linearisation does not have.

Each model is its controller module's ``hover_loops`` (declared in its spec), built from
:class:`Hover`. The margins are python-control's :func:`control.stability_margins` of each ``L``:
the gain margin is the factor by which the gain may rise before instability (a loop whose phase
never crosses -180 deg above the crossover has an infinite one), the phase margin the smallest over
the gain crossovers, and ``stable`` whether ``1 + L`` has every closed-loop pole in the left
half-plane. This is a linear certificate of the hover equilibrium only: it says nothing about the
large manoeuvres, saturation and sensor noise the bench flies, which the tuner's "no failure on the
training set" constraint covers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadtrack import _validate as v
from quadtrack.control.registry import CONTROLLERS

__all__ = ["MARGIN_CONTROLLERS", "Hover", "LoopMargin", "MarginReport", "hover_loops",
           "hover_margins"]

#: Controllers whose module gives a hover linearisation (their spec's ``hover_loops``).
MARGIN_CONTROLLERS = tuple(c.name for c in CONTROLLERS if c.hover_loops is not None)


@dataclass(frozen=True)
class LoopMargin:
    """One loop's margins: ``gm_db`` (inf: none), ``pm_deg`` (inf: no gain crossover)."""

    loop: str
    gm_db: float
    pm_deg: float
    wc: float
    stable: bool


@dataclass(frozen=True)
class MarginReport:
    """Every loop of one controller at hover, and the required margins."""

    controller: str
    loops: tuple[LoopMargin, ...]
    gm_min_db: float
    pm_min_deg: float

    @property
    def failing(self) -> list[str]:
        """One line per loop below a required margin (or unstable)."""
        out = []
        for lm in self.loops:
            if not lm.stable:
                out.append(f"{lm.loop} loop unstable at hover")
            else:
                if lm.gm_db < self.gm_min_db:
                    out.append(f"{lm.loop} gain margin {_below(lm.gm_db, self.gm_min_db)} dB < "
                               f"{self.gm_min_db:g} dB")
                if lm.pm_deg < self.pm_min_deg:
                    out.append(f"{lm.loop} phase margin {_below(lm.pm_deg, self.pm_min_deg)} deg "
                               f"< {self.pm_min_deg:g} deg")
        return out

    @property
    def holds(self) -> bool:
        return not self.failing

    @property
    def deficit(self) -> float:
        """How far the loops are from the requirements, summed over loops: 1 per unstable
        loop, else the relative shortfalls ``(gm_min - gm) / gm_min`` and ``(pm_min - pm) /
        pm_min`` where positive; 0 exactly when :attr:`holds` (a tuner's constraint value)."""
        d = 0.0
        for lm in self.loops:
            if not lm.stable:
                d += 1.0
                continue
            d += max(0.0, (self.gm_min_db - lm.gm_db) / self.gm_min_db)
            d += max(0.0, (self.pm_min_deg - lm.pm_deg) / self.pm_min_deg)
        return d

    @property
    def worst_gm_db(self) -> float:
        return min(lm.gm_db for lm in self.loops)

    @property
    def worst_pm_deg(self) -> float:
        return min(lm.pm_deg for lm in self.loops)

    def text(self) -> str:
        lines = [f"{self.controller} at hover (required: gain margin >= {self.gm_min_db:g} dB, "
                 f"phase margin >= {self.pm_min_deg:g} deg)"]
        for lm in self.loops:
            lines.append(f"  {lm.loop:<12} GM {lm.gm_db:7.1f} dB  PM {lm.pm_deg:6.1f} deg  "
                         f"crossover {lm.wc:7.3f} rad/s" + ("" if lm.stable else "  UNSTABLE"))
        lines.append("  -> " + ("holds" if self.holds else "FAILS: " + "; ".join(self.failing)))
        return "\n".join(lines)


def _below(x: float, limit: float) -> str:
    """``x`` with the decimals that show it below ``limit`` (5.96 against 6: ``"5.96"``, not
    ``"6.0"``)."""
    for d in range(1, 7):
        if round(x, d) < limit:
            return f"{x:.{d}f}"
    return f"{x:.6g}"


def _sensor_delay(spec, enabled: bool) -> float:
    if not enabled:
        return 0.0
    return spec.latency_s + 0.5 / spec.rate_hz


def _delays(scenario, measurements, on_filter: bool = False) -> tuple[float, float, float]:
    """(attitude, horizontal, vertical) loop delays [s] in ``scenario`` of a controller that
    reads ``measurements`` (its registry entry's): the slowest sensor each loop reads, the
    rates' (gyro, GPS velocity) only where it reads them. On the navigation filter
    (``on_filter``) every loop reads the filter's estimate, whose fast part is the IMU's:
    the gyro's and the accelerometer's delay (the GPS's and the barometer's latency only
    reach it through their slow corrections)."""
    s = scenario.sensors
    half = 0.5 * scenario.simulation.dt

    def late(*specs):
        return half + max(_sensor_delay(x, s.enabled) for x in specs)

    if on_filter and s.enabled:
        imu = late(s.gyro, s.accel)
        return imu, imu, imu

    rate = (s.gyro,) if "angular_rate" in measurements else ()
    vel = (s.gps_velocity,) if "velocity" in measurements else ()
    return late(s.ins, *rate), late(s.gps_position, *vel), late(s.baro, *vel)


@dataclass(frozen=True)
class Hover:
    """What a controller's hover model (its spec's ``hover_loops``) is built from."""

    ct: Any  #: python-control
    s: Any  #: the Laplace variable
    A: Any  #: the motor ``1 / (tau_m s + 1)`` (1 without a motor model)
    d_att: Any  #: the attitude loop's delay (Pade)
    d_hor: Any  #: the horizontal loops' delay
    d_ver: Any  #: the vertical loop's delay
    gravity: float

    def closed(self, L):
        """``L / (1 + L)``."""
        return self.ct.feedback(L, 1)


def hover_loops(controller: str, gains, scenario) -> dict[str, object]:
    """The open loops of ``controller`` with ``gains`` at hover in ``scenario``, as
    python-control transfer functions keyed by loop name (``"rate.rp"``, ``"pos.z"``, ...):
    the controller module's own model (its spec's ``hover_loops``)."""
    import control as ct

    from quadtrack.control.registry import controller_spec

    v.choice("controller", controller, MARGIN_CONTROLLERS)
    spec = controller_spec(controller)
    s = ct.tf("s")
    tau = scenario.actuation.motor_time_constant if scenario.actuation.model == "rotors" else 0.0
    A = 1 / (tau * s + 1) if tau > 0 else ct.tf(1, 1)

    def delay(t: float):
        if t <= 0:
            return ct.tf(1, 1)
        num, den = ct.pade(t, 3)
        return ct.tf(num, den)

    on_filter = scenario.estimation.kind_for(controller, spec.navigation) == "ekf"
    d_att, d_hor, d_ver = (delay(t) for t in _delays(scenario, spec.measurements, on_filter))
    return spec.hover_loops(gains, scenario, Hover(ct, s, A, d_att, d_hor, d_ver,
                                                   scenario.vehicle.gravity))


def _loop_margin(name: str, L) -> LoopMargin:
    import control as ct

    L = ct.minreal(L, verbose=False)
    poles = ct.poles(ct.feedback(L, 1))
    stable = bool(np.all(np.real(poles) < -1e-9))
    with np.errstate(over="ignore", invalid="ignore"):  # |L| at very high frequencies
        gm_all, pm_all, _sm, wpc, wgc, _ws = ct.stability_margins(L, returnall=True)
    gm_all, pm_all = np.atleast_1d(gm_all), np.atleast_1d(pm_all)
    wpc, wgc = np.atleast_1d(wpc), np.atleast_1d(wgc)
    # the upper gain margin: the smallest factor > 1 at a phase crossover
    ups = [gm for gm, w in zip(gm_all, wpc, strict=False) if gm > 1.0 and w > 0]
    gm = min(ups) if ups else math.inf
    pms = [pm for pm, w in zip(pm_all, wgc, strict=False) if np.isfinite(pm) and w > 0]
    pm = min(pms) if pms else math.inf
    wc = float(min(w for w in wgc if w > 0)) if any(w > 0 for w in wgc) else math.nan
    return LoopMargin(name, 20 * math.log10(gm) if np.isfinite(gm) else math.inf,
                      float(pm), wc, stable)


def hover_margins(controller: str, gains, scenario, *, gm_min_db: float = 6.0,
                  pm_min_deg: float = 45.0) -> MarginReport:
    """Every loop's margins (:func:`hover_loops`) against the required ``gm_min_db`` and
    ``pm_min_deg``.

    Parameters
    ----------
    controller : {"SE3", "PID", "ADRC", "INDI"}
    gains : the controller's gains dataclass
    scenario : Scenario
        Gives the motor time constant, the control period and the sensors' delays.
    """
    loops = hover_loops(controller, gains, scenario)
    return MarginReport(controller, tuple(_loop_margin(k, L) for k, L in loops.items()),
                        gm_min_db, pm_min_deg)
