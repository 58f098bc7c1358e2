"""Fly the controller one control period at a time inside someone else's loop.

:class:`FlightController` is a thin stateful wrapper around the same pure compiled functions the
engine uses (``controller_compute``, ``controller_commit``, ``eso_step``): give it the time, the
measured position and attitude and the reference; get the commanded ``u1..u4`` and rotor forces;
tell it what the actuators actually applied. A loop closed by hand with it reproduces
:func:`quadtrack.simulate` exactly.

Each :meth:`FlightController.step` first finishes the previous period (auxiliary systems and
filters advance with the applied input, the ESO propagates to the new time), then computes the
new command. If :meth:`FlightController.apply` was not called for a period, the controller's own
saturation model is assumed to have been applied.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadtrack import _validate as v
from quadtrack.actuation.saturation import input_limits as table1_limits
from quadtrack.control.backstepping import (
    AUX_SIZE,
    AUX_U,
    AUX_X4BAR,
    CONTROLLER_NAMES,
    CS_DF,
    CS_DU2,
    CS_SIZE,
    CS_ZETA1,
    CS_ZETA2,
    KIND_BSC,
    controller_commit,
    controller_compute,
)
from quadtrack.control.gains import BacksteppingGains, ControlSettings, ESOParams
from quadtrack.control.options import PaperOptions
from quadtrack.errors import InputError
from quadtrack.observer.eso import ESO_NAMES, H_SIZE, eso_init_into, eso_step
from quadtrack.reference.trajectory import REF_A, REF_P, REF_PSI, REF_PSIDOT, REF_SIZE, REF_V
from quadtrack.vehicle.mixer import rotor_forces_from_inputs
from quadtrack.vehicle.params import VehicleParams

__all__ = ["Command", "FlightController"]


@dataclass(frozen=True)
class Command:
    """What the controller asks for in one period.

    Attributes
    ----------
    t : float
        Time of the measurement it answers [s].
    u : ndarray (4,)
        Commanded ``u1..u4`` [N] (eq. (35), (46)), before any saturation.
    rotor_forces : ndarray (4,)
        ``F1..F4`` [N] of the commanded ``u`` (inverse of eq. (1)); may leave ``[0, Fmax]``.
    u_saturated : ndarray (4,)
        ``sat(u)`` under the controller's model of the limits (eq. (4)).
    desired_attitude : ndarray (3,)
        ``[phi_d, theta_d, psi_d]`` [rad] of eq. (35).
    """

    t: float
    u: np.ndarray
    rotor_forces: np.ndarray
    u_saturated: np.ndarray
    desired_attitude: np.ndarray


def _vec(name: str, value: Any, n: int) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape != (n,):
        raise InputError(name, value if a.size < 8 else f"array{a.shape}",
                         f"must have {n} entries")
    if not np.all(np.isfinite(a)):
        raise InputError(name, a.tolist(), "must be finite")
    return a


class FlightController:
    """RAS-BSC, RA-BSC or BSC with its ESO, stepped one control period at a time.

    Parameters
    ----------
    controller : {"RAS-BSC", "RA-BSC", "BSC"}
    vehicle : VehicleParams, optional
        The controller's model of the vehicle (Table 1 by default).
    gains : BacksteppingGains, optional
    eso : ESOParams, optional
    options : PaperOptions, optional
    dt : float
        Control period [s].
    timing : {"fixed", "measured"}
        ``"fixed"`` integrates every period with ``dt`` (the paper's discrete controller; times
        must increase); ``"measured"`` uses the time between consecutive :meth:`step` calls.
    control : ControlSettings, optional
        Extensions of the paper's law (tilt limit, position feedback); none by default.
    input_limits : array_like (4,), optional
        The controller's model of the limits of ``u1..u4`` [N], with which it solves the
        algebraic loops of (33) and (46); default: Table 1's (``options.u_max_units``). With
        rotor-level actuation pass
        :func:`~quadtrack.actuation.saturation.rotor_input_box`.

    Examples
    --------
    >>> fc = FlightController("RAS-BSC")
    >>> ref = {"position": [0, 0, 1], "velocity": [0, 0, 0], "heading": 0.0}
    >>> cmd = fc.step(0.0, position=[0, 0, 0], attitude=[0, 0, 0], reference=ref)
    >>> fc.apply(cmd.u_saturated)
    """

    def __init__(self, controller: str = "RAS-BSC", *, vehicle: VehicleParams | None = None,
                 gains: BacksteppingGains | None = None, eso: ESOParams | None = None,
                 options: PaperOptions | None = None, dt: float = 0.0025,
                 timing: str = "fixed", control: ControlSettings | None = None,
                 input_limits=None) -> None:
        v.choice("controller", controller, CONTROLLER_NAMES)
        self.controller = controller
        self.vehicle = vehicle or VehicleParams()
        self.gains = gains or BacksteppingGains()
        self.eso = eso or ESOParams()
        self.options = options or PaperOptions()
        self.dt = v.positive("dt", dt)
        self.timing = v.choice("timing", timing, ("fixed", "measured"))
        self._kind = CONTROLLER_NAMES.index(controller)
        self._vp = self.vehicle.pack()
        self._gp = self.gains.pack(control)
        self._ep = self.eso.pack()
        self._opts = self.options.pack()
        self._limits = (table1_limits(self.vehicle, self.options) if input_limits is None
                        else _vec("input_limits", input_limits, 4))
        self._eso_applied = self.options.eso_input == "applied"
        self._work = np.empty((5, H_SIZE))
        self.reset()

    def reset(self) -> None:
        """Forget everything: the next :meth:`step` starts a new flight."""
        self._xh = np.zeros(H_SIZE)
        self._cs = np.zeros(CS_SIZE)
        self._aux = np.zeros(AUX_SIZE)
        self._y = np.zeros(6)
        self._valid = np.ones(6)
        self._rates = np.zeros(6)
        self._ref = np.zeros(REF_SIZE)
        self._t: float | None = None
        self._applied: np.ndarray | None = None

    # -- the loop -----------------------------------------------------------------------------

    def step(self, t: float, position, attitude, reference: Mapping[str, Any], *,
             velocity=None, angular_rate=None) -> Command:
        """Answer one measurement with a command.

        Parameters
        ----------
        t : float
            Measurement time [s].
        position : array_like (3,) or None
            Measured ``X1 = P`` [m], world frame z-up; ``None`` when no measurement arrived
            (the ESO then predicts it).
        attitude : array_like (3,) or None
            Measured ``X4 = (phi, theta, psi)`` [rad]; ``None`` when missing.
        reference : mapping
            ``position`` (3) [m], ``velocity`` (3) [m/s], ``heading`` [rad]; optional
            ``acceleration`` and ``heading_rate``. A trajectory's ``__call__(t)`` output fits.
        velocity, angular_rate : array_like (3,), optional
            Measured ``P'`` and ``Theta'``; required by BSC, ignored by the ESO-based
            controllers.
        """
        t = v.real("t", t)
        if self._t is None and (position is None or attitude is None):
            raise InputError("position" if position is None else "attitude", None,
                             "the first step needs a measurement")
        if self._t is not None and not t > self._t:
            raise InputError("t", t, f"must be later than the previous step ({self._t})")
        pos = None if position is None else _vec("position", position, 3)
        att = None if attitude is None else _vec("attitude", attitude, 3)
        rates = np.zeros(6)
        if self._kind == KIND_BSC:
            if velocity is None or angular_rate is None:
                raise InputError("velocity", velocity,
                                 "BSC needs measured velocity and angular_rate")
            rates[:3] = _vec("velocity", velocity, 3)
            rates[3:] = _vec("angular_rate", angular_rate, 3)
        ref = self._reference(reference)
        if self._t is None:
            period = self.dt
            eso_init_into(np.concatenate([pos, att]), self._opts, self._xh)
        else:
            period = self.dt if self.timing == "fixed" else t - self._t
            self._finish_period(period)  # the ESO now predicts time t
        valid = np.ones(6)
        if pos is None:  # no measurement: the ESO's prediction stands in (BSC: the last one)
            valid[:3] = 0.0
            pos = self._y[:3] if self._kind == KIND_BSC else self._xh[0:3].copy()
        if att is None:
            valid[3:] = 0.0
            att = self._y[3:] if self._kind == KIND_BSC else self._xh[9:12].copy()
        y = np.concatenate([pos, att])
        controller_compute(self._kind, y, rates, self._xh, ref, self._cs, self._gp, self._vp,
                           self._limits, self._opts, period, self._aux)
        self._y, self._valid, self._rates, self._ref, self._t = y, valid, rates, ref, t
        self._applied = None
        u = self._aux[AUX_U:AUX_U + 4].copy()
        sat = np.clip(u, -self._limits, self._limits)
        return Command(t=t, u=u, rotor_forces=rotor_forces_from_inputs(u), u_saturated=sat,
                       desired_attitude=self._aux[AUX_X4BAR:AUX_X4BAR + 3].copy())

    def apply(self, u_applied) -> None:
        """Report the input the actuators actually delivered for the last command [N]."""
        if self._t is None:
            raise InputError("apply", None, "call step() first")
        self._applied = _vec("u_applied", u_applied, 4)

    def _finish_period(self, period: float) -> None:
        u_cmd = self._aux[AUX_U:AUX_U + 4].copy()
        u_app = (self._applied if self._applied is not None
                 else np.clip(u_cmd, -self._limits, self._limits))
        controller_commit(self._kind, self._y, u_app, self._cs, self._gp, self._vp, self._opts,
                          period, self._aux)
        eso_step(self._xh, self._y, self._valid, u_app if self._eso_applied else u_cmd,
                 self._vp, self._ep, self._opts, period, self._work)

    @staticmethod
    def _reference(reference: Mapping[str, Any]) -> np.ndarray:
        if not isinstance(reference, Mapping):
            raise InputError("reference", type(reference).__name__,
                             "must be a mapping with position, velocity, heading")
        for key in ("position", "velocity", "heading"):
            if key not in reference:
                raise InputError(f"reference.{key}", None, "is required")
        ref = np.zeros(REF_SIZE)
        ref[REF_P:REF_P + 3] = _vec("reference.position", reference["position"], 3)
        ref[REF_V:REF_V + 3] = _vec("reference.velocity", reference["velocity"], 3)
        if reference.get("acceleration") is not None:
            ref[REF_A:REF_A + 3] = _vec("reference.acceleration", reference["acceleration"], 3)
        ref[REF_PSI] = v.real("reference.heading", float(np.asarray(reference["heading"])))
        ref[REF_PSIDOT] = v.real("reference.heading_rate",
                                 float(reference.get("heading_rate", 0.0)))
        return ref

    # -- what it knows --------------------------------------------------------------------------

    @property
    def estimate(self) -> dict[str, float]:
        """The ESO estimate at the last step, by name (``est_vx``, ``est_X3_x``, ...)."""
        return dict(zip(ESO_NAMES, self._xh.tolist(), strict=True))

    @property
    def zeta(self) -> tuple[np.ndarray, np.ndarray]:
        """``(zeta1, zeta2)`` of the auxiliary systems (33), (46) at the last step."""
        return (self._cs[CS_ZETA1:CS_ZETA1 + 3].copy(), self._cs[CS_ZETA2:CS_ZETA2 + 3].copy())

    @property
    def saturation_deficit(self) -> tuple[np.ndarray, np.ndarray]:
        """``(dF, dU2)`` of the last finished period."""
        return (self._cs[CS_DF:CS_DF + 3].copy(), self._cs[CS_DU2:CS_DU2 + 3].copy())
