"""Fly the controller one control period at a time inside someone else's loop.

:class:`FlightController` is a thin stateful wrapper around the period kernels the engine flies
(:mod:`quadtrack.sim.period`: ``commit``, ``estimate``, ``measured_output``, ``command``, on a
buffer that holds a period's scratch in the engine's layout): give it the time, the
measured position and attitude and the reference; get the commanded ``u1..u4`` (also as collective
thrust and body moments, and as rotor forces); tell it what the actuators did. A loop closed by
hand with it reproduces :func:`quadtrack.simulate` exactly.

Each :meth:`FlightController.step` first finishes the previous period (auxiliary systems and
filters advance with the applied input, the ESO propagates to the new time), then computes the new
command, all in one compiled call. What the previous period's input was is said with
:meth:`FlightController.apply`:

``u_applied``
    The input after the controller's own limits: what the auxiliary systems ``zeta1``,
    ``zeta2`` of (33), (46) see as the saturation deficit. Default: the controller's own model of
    the limits applied to its command.
``u_delivered``
    What the rotors really delivered (motor lag, rotor clipping): what the ESO (8) is driven
    with. Default: ``u_applied``. Feeding the rotor-delivered input to the observer alone, and
    not to ``zeta``, is what a vehicle with motor lag wants: ``zeta`` then compensates only the
    saturation the controller can plan around, while the ESO sees the truth (measured in
    ``tests/test_flight_api.py``).

Geometry of eq. (1), which the rotor forces follow (the paper gives it only through (1); this is
what (1) implies with the moments ``B2 U2`` about body x, y, z, world and body z up, body x
forward, y left): rotor 1 on the +x arm (front), 2 on +y (left), 3 on -x (rear), 4 on -y (right),
each at distance ``l``. ``u2 = F2 - F4`` rolls (+ rolls right side down), ``u3 = F3 - F1`` pitches
(+ pitches nose down), ``u4 = -F1 + F2 - F3 + F4`` yaws: rotors 2 and 4 make the positive
(counter-clockwise seen from above) drag moment, so they spin clockwise and 1, 3
counter-clockwise. Moments: ``(l u2, l u3, c_d u4)`` [N m] (``B2`` of eq. (2)).
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from quadtrack import _validate as v
from quadtrack._jit import kernel
from quadtrack.actuation.saturation import input_limits as table1_limits
from quadtrack.control._dispatch import uses_estimate
from quadtrack.control.backstepping import CS_DF, CS_DU2, CS_ZETA1, CS_ZETA2
from quadtrack.control.gains import ControlSettings, ESOParams
from quadtrack.control.options import PaperOptions
from quadtrack.control.registry import (
    AUX_SIZE,
    CONTROLLER_NAMES,
    CS_SIZE,
    IMU_F,
    IMU_U,
    controller_spec,
)
from quadtrack.control.spec import IO_ATT, IO_U
from quadtrack.errors import InputError, NonFiniteCommand
from quadtrack.observer.eso import (
    ESO_NAMES,
    H_SIZE,
    H_X1,
    H_X2,
    H_X3,
    H_X4,
    H_X5,
    H_X6,
)
from quadtrack.observer.eso import WORK_ROWS as ESO_WORK_ROWS
from quadtrack.reference.trajectory import (
    REF_A,
    REF_J,
    REF_P,
    REF_PSI,
    REF_PSIDOT,
    REF_SIZE,
    REF_V,
    ReferenceSample,
)
from quadtrack.sim import period as pd
from quadtrack.sim.period import Law, command, commit, estimate, measured_output, period_views
from quadtrack.vehicle.params import V_ARM, V_CD, VehicleParams

__all__ = ["Command", "FlightController"]


# The one float buffer a FlightController keeps: a period's scratch (``sim.period``, the layout
# closed_loop flies on) followed by the step's validity flags, a backup and the outputs.
B_SCRATCH = 0
B_MEAS = pd._S_MEAS  # measured position and attitude (6) of this step
B_RATES = pd._S_RATES  # measured velocity and Euler-angle rates (6)
B_REF = pd._S_REF  # the reference (REF_*)
B_UAPP = pd._S_UAPP  # what the last period applied (4)
B_IMU = pd._S_IMU  # specific force (3) and the delivered input (4)
B_SF = B_IMU + IMU_F
B_UDEL = B_IMU + IMU_U
B_XH = pd._S_XH
B_CS = pd._S_CS
B_AUX = pd._S_AUX
B_Y = pd._S_Y
B_VALID = pd.SCRATCH_SIZE  # this step's validity of position and attitude (6)
B_XH_BAK = B_VALID + 6
B_CS_BAK = B_XH_BAK + H_SIZE
B_AUX_BAK = B_CS_BAK + CS_SIZE
B_Y_BAK = B_AUX_BAK + AUX_SIZE
B_MEAS_BAK = B_Y_BAK + 6
B_OUT = B_MEAS_BAK + 6  # u (4), sat(u) (4), rotor forces (4), moments (3)
B_SIZE = B_OUT + 15
# Flags of a step (int array).
F_FIRST = 0  # 1: first step of a flight
F_INIT_ESO = 1  # 1: initialise the ESO from the measurement (no explicit estimate given)
F_SIZE = 2
# Step results (a negative code -(o + 1) names the non-finite input at buf[o]).
STEP_OK = 0
STEP_NONFINITE_COMMAND = 1
_OUT_U, _OUT_SAT, _OUT_F, _OUT_M = 0, 4, 8, 12
# What a failed step restores: (offset, backup offset, size).
_BACKUP = ((B_XH, B_XH_BAK, H_SIZE), (B_CS, B_CS_BAK, CS_SIZE), (B_AUX, B_AUX_BAK, AUX_SIZE),
           (B_Y, B_Y_BAK, 6), (B_MEAS, B_MEAS_BAK, 6))


@kernel
def _store_checked(buf, o, a, bound):
    """``buf[o:o+4] = a``; False if an entry is not finite or exceeds ``bound``."""
    ok = True
    for i in range(4):
        x = a[i]
        buf[o + i] = x
        ok = ok and abs(x) <= bound[i]
    return ok


@kernel
def flight_step(kind, buf, flags, period, gp, vp, ep, opts, limits, work):
    """One period of :class:`FlightController` on its buffer ``buf`` (layout ``B_*``).

    Finishes the previous period (unless first): the controller's second half with ``u_app``
    and the ESO with ``u_del`` (:func:`~quadtrack.sim.period.commit`,
    :func:`~quadtrack.sim.period.estimate`); then the measured output of this step (channels
    with ``valid == 0`` replaced by the ESO's prediction; BSC keeps its last value) and the
    command (:func:`~quadtrack.sim.period.measured_output`,
    :func:`~quadtrack.sim.period.command`): the kernels :func:`~quadtrack.sim.loop.closed_loop`
    flies. On a non-finite result the state is restored and a non-zero code returned.
    """
    per = period_views(buf[B_SCRATCH:B_SCRATCH + pd.SCRATCH_SIZE])
    law = Law(gp, vp, limits, opts, ep)
    valid = buf[B_VALID:B_VALID + 6]
    out = buf[B_OUT:B_OUT + 15]
    for i in range(6):
        if valid[i] != 0.0 and not math.isfinite(buf[B_MEAS + i]):
            return -(B_MEAS + i) - 1
    for i in range(REF_SIZE):
        if not math.isfinite(per.ref[i]):
            return -(B_REF + i) - 1
    for i in range(6):
        if not math.isfinite(per.rates[i]):
            return -(B_RATES + i) - 1
    for i in range(3):
        if not math.isfinite(per.imu[IMU_F + i]):
            return -(B_SF + i) - 1
    for j in range(len(_BACKUP)):
        o, ob, n = _BACKUP[j]
        for i in range(n):
            buf[ob + i] = buf[o + i]
    first = flags[F_FIRST] != 0
    est = uses_estimate(kind)
    if not first:
        # finish the previous period: zeta and filters with u_app, the ESO with u_del
        commit(kind, per, law, period)
        if est:
            estimate(per, law, per.imu[IMU_U:IMU_U + 4], period, work)
    for i in range(6):
        per.valid[i] = valid[i]
    measured_output(first and flags[F_INIT_ESO] != 0, est, per, opts)
    command(kind, per, law, period)
    ok = True
    for i in range(4):
        u = per.aux[IO_U + i]
        out[_OUT_U + i] = u
        out[_OUT_SAT + i] = min(limits[i], max(-limits[i], u))
        ok = ok and math.isfinite(u)
    for i in range(H_SIZE):
        ok = ok and math.isfinite(per.xh[i])
    for i in range(CS_SIZE):
        ok = ok and math.isfinite(per.cs[i])
    if not ok:
        for j in range(len(_BACKUP)):
            o, ob, n = _BACKUP[j]
            for i in range(n):
                buf[o + i] = buf[ob + i]
        return STEP_NONFINITE_COMMAND
    u1, u2, u3, u4 = out[0], out[1], out[2], out[3]
    # inverse of eq. (1)
    out[_OUT_F] = 0.25 * u1 - 0.5 * u3 - 0.25 * u4
    out[_OUT_F + 1] = 0.25 * u1 + 0.5 * u2 + 0.25 * u4
    out[_OUT_F + 2] = 0.25 * u1 + 0.5 * u3 - 0.25 * u4
    out[_OUT_F + 3] = 0.25 * u1 - 0.5 * u2 + 0.25 * u4
    out[_OUT_M] = vp[V_ARM] * u2  # B2 of eq. (2)
    out[_OUT_M + 1] = vp[V_ARM] * u3
    out[_OUT_M + 2] = vp[V_CD] * u4
    for i in range(4):  # default for the period: the controller's own saturation model
        per.u_app[i] = out[_OUT_SAT + i]
        per.imu[IMU_U + i] = out[_OUT_SAT + i]
    return STEP_OK


class Command(NamedTuple):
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
    thrust : float
        Collective thrust ``u1`` [N] along the body z-axis.
    moments : ndarray (3,)
        Body moments ``(l u2, l u3, c_d u4)`` [N m] about body x, y, z (``B2`` of eq. (2)).
    """

    t: float
    u: np.ndarray
    rotor_forces: np.ndarray
    u_saturated: np.ndarray
    desired_attitude: np.ndarray
    thrust: float
    moments: np.ndarray


def _vec(name: str, value: Any, n: int) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape != (n,):
        raise InputError(name, value if a.size < 8 else f"array{a.shape}",
                         f"must have {n} entries")
    if not np.all(np.isfinite(a)):
        raise InputError(name, a.tolist(), "must be finite")
    return a


_ESTIMATE_KEYS = {"position": H_X1, "velocity": H_X2, "force_disturbance": H_X3,
                  "attitude": H_X4, "angular_rate": H_X5, "moment_disturbance": H_X6}


class FlightController:
    """RAS-BSC, RA-BSC or BSC with its ESO, stepped one control period at a time.

    Parameters
    ----------
    controller : str
        A registered controller (``quadtrack controllers``): RAS-BSC, its ablations RA-BSC (no
        ``zeta``) and BSC (no ESO terms), or SE3.
    vehicle : VehicleParams, optional
        The controller's model of the vehicle (Table 1 by default).
    gains : BacksteppingGains, the controller's own gains (SE3Gains, ...) or a path, optional
        A path is a gains file (:mod:`quadtrack.control.gainsfile`, as ``quadtrack tune``
        writes it) for this controller; its ESO bandwidths are used unless ``eso`` is given.
    eso : ESOParams, optional
    options : PaperOptions, optional
        Default: the ``flight`` preset (observer and filters start at the first measurement).
    dt : float
        Control period [s].
    timing : {"fixed", "measured"}
        ``"fixed"`` integrates every period with ``dt`` (the paper's discrete controller; times
        must increase); ``"measured"`` uses the time between consecutive :meth:`step` calls.
    control : ControlSettings, optional
        Extensions of the paper's law (tilt limit, position feedback); none by default.
    input_limits : array_like (4,), optional
        The controller's model of the limits of ``u1..u4`` [N], with which it solves the
        algebraic loops of (33) and (46) and computes ``u_saturated``; default: Table 1's
        (``options.u_max_units``). With rotor-level actuation pass
        :func:`~quadtrack.actuation.saturation.rotor_input_box`.

    Examples
    --------
    >>> fc = FlightController("RAS-BSC")
    >>> ref = {"position": [0, 0, 1], "velocity": [0, 0, 0], "heading": 0.0}
    >>> cmd = fc.step(0.0, position=[0, 0, 0], attitude=[0, 0, 0], reference=ref)
    >>> fc.apply(cmd.u_saturated)
    """

    def __init__(self, controller: str = "RAS-BSC", *, vehicle: VehicleParams | None = None,
                 gains: Any = None, eso: ESOParams | None = None,
                 options: PaperOptions | None = None, dt: float = 0.0025,
                 timing: str = "fixed", control: ControlSettings | None = None,
                 input_limits=None) -> None:
        v.choice("controller", controller, CONTROLLER_NAMES)
        if isinstance(gains, str | os.PathLike):
            from quadtrack.control.gainsfile import load_gains_file

            tuned = load_gains_file(gains, controller, field="gains")
            gains, eso = tuned.gains, eso if eso is not None else tuned.eso
        self.controller = controller
        self.vehicle = vehicle or VehicleParams()
        self._spec = controller_spec(controller)
        self.gains = gains if gains is not None else self._spec.gains()
        if not isinstance(self.gains, self._spec.gains):
            raise InputError("gains", type(self.gains).__name__,
                             f"{controller} takes {self._spec.gains.__name__}")
        self.eso = eso or getattr(self.gains, "eso", None) or ESOParams()
        self.options = options or PaperOptions()
        self.dt = v.positive("dt", dt)
        self.timing = v.choice("timing", timing, ("fixed", "measured"))
        self._kind = self._spec.kind
        self._vp = self.vehicle.pack()
        self._gp = self._spec.pack(self.gains, control)
        self._ep = self.eso.pack()
        self._opts = self.options.pack()
        self._limits = (table1_limits(self.vehicle, self.options) if input_limits is None
                        else _vec("input_limits", input_limits, 4))
        if np.any(self._limits <= 0.0):  # a zero or negative bound: no thrust, or negative
            raise InputError("input_limits", self._limits.tolist(), "must be > 0 (the bounds "
                             "of |u1..u4|)")
        # the paper's law reads the reference's derivatives only with feedforward = "reference"
        self._ff_reference = (self.options.feedforward == "reference"
                              or not self._spec.paper_tables)
        # the heading rate (and the jerk) also with attitude_rate = "reference"
        self._rate_reference = self._ff_reference or self.options.attitude_rate == "reference"
        self._warned_unused = False
        self._input_bound = 100.0 * np.maximum(self._limits, 1.0)
        self._names = {B_MEAS + i: f"position[{i}]" if i < 3 else f"attitude[{i - 3}]"
                       for i in range(6)}
        self._names.update({B_RATES + i: f"velocity[{i}]" if i < 3 else f"angular_rate[{i - 3}]"
                            for i in range(6)})
        self._names.update({B_SF + i: f"specific_force[{i}]" for i in range(3)})
        for key, o, n in (("position", REF_P, 3), ("velocity", REF_V, 3),
                          ("acceleration", REF_A, 3), ("jerk", REF_J, 3),
                          ("heading", REF_PSI, 1),
                          ("heading_rate", REF_PSIDOT, 1)):
            for i in range(n):
                self._names[B_REF + o + i] = f"reference.{key}" + (f"[{i}]" if n > 1 else "")
        self._work = np.zeros((ESO_WORK_ROWS, H_SIZE))
        self._buf = np.zeros(B_SIZE)
        self._flags = np.zeros(F_SIZE, dtype=np.int64)
        self._ref_cache: tuple[Any, ...] | None = None
        self.reset()

    def reset(self, estimate: Mapping[str, Any] | None = None) -> None:
        """Forget everything: the next :meth:`step` starts a new flight.

        Parameters
        ----------
        estimate : mapping, optional
            An explicit initial ESO estimate, for taking over mid-flight: any of ``position``
            [m], ``velocity`` [m/s], ``force_disturbance`` (``X3``, [m/s^2]), ``attitude``
            [rad], ``angular_rate`` (Euler-angle rates, [rad/s]) and ``moment_disturbance``
            (``X6``, [rad/s^2]), each 3 entries; missing ones are zero. Without it the ESO
            starts as ``options.eso_init`` says.
        """
        self._buf[:] = 0.0
        self._flags[F_FIRST] = 1
        self._flags[F_INIT_ESO] = 1
        if estimate is not None:
            if not isinstance(estimate, Mapping):
                raise InputError("estimate", type(estimate).__name__,
                                 "must be a mapping such as {'position': [...], ...}")
            for key, value in estimate.items():
                if key not in _ESTIMATE_KEYS:
                    raise InputError(f"estimate.{key}", value,
                                     "unknown; expected one of " + ", ".join(_ESTIMATE_KEYS))
                o = B_XH + _ESTIMATE_KEYS[key]
                self._buf[o:o + 3] = _vec(f"estimate.{key}", value, 3)
            self._flags[F_INIT_ESO] = 0
        self._t: float | None = None
        self._have_cmd = False

    # -- the loop -----------------------------------------------------------------------------

    def step(self, t: float, position, attitude, reference: Mapping[str, Any] | np.ndarray, *,
             velocity=None, angular_rate=None, specific_force=None) -> Command:
        """Answer one measurement with a command.

        Parameters
        ----------
        t : float
            Measurement time [s].
        position : array_like (3,) or None
            Measured ``X1 = P`` [m], world frame z-up; ``None`` when no measurement arrived
            (the ESO then predicts it).
        attitude : array_like (3,) or None
            Measured ``X4 = (phi, theta, psi)`` [rad] (ZYX Euler angles; from a quaternion use
            :func:`quadtrack.euler_from_quaternion` with its ``order``); ``None`` when missing.
        reference : mapping
            ``position`` (3) [m], ``velocity`` (3) [m/s], ``heading`` [rad]; ``acceleration``
            (3) [m/s^2] and ``heading_rate`` [rad/s] are used with ``options.feedforward =
            "reference"`` (a warning says so once if given otherwise; ``heading_rate`` also with
            ``options.attitude_rate = "reference"``); ``jerk`` (3) [m/s^3] feeds INDI's rate
            feed-forward and ``attitude_rate = "reference"`` (missing: zero). A trajectory's
            ``__call__(t)`` output fits.
        velocity, angular_rate : array_like (3,), optional
            Measured ``P'`` and ``Theta'`` (Euler-angle rates); required by the controllers
            that measure them (BSC, SE3, PID, INDI: ``quadtrack controllers``), ignored by the
            others.
        specific_force : array_like (3,), optional
            The accelerometer's body-frame specific force ``R' (P'' + g e3)`` [m/s^2]
            (:func:`quadtrack.plant.specific_force`); required by INDI, which also reads the
            input the rotors delivered from :meth:`apply`'s ``u_delivered``.

        Raises
        ------
        InputError
            A malformed or non-finite input (named).
        NonFiniteCommand
            The inputs were finite but the command would not be (e.g. values near 1e154 whose
            squares overflow); the controller's state is left as it was before the call.
        """
        buf = self._buf
        try:
            t = float(t)
        except (TypeError, ValueError):
            raise InputError("t", t, "must be a number") from None
        if not math.isfinite(t):
            raise InputError("t", t, "must be finite")
        first = self._t is None
        if first and (position is None or attitude is None):
            raise InputError("position" if position is None else "attitude", None,
                             "the first step needs a measurement")
        if not first and not t > self._t:
            raise InputError("t", t, f"must be later than the previous step ({self._t})")
        self._put3("position", position, B_MEAS, B_VALID)
        self._put3("attitude", attitude, B_MEAS + 3, B_VALID + 3)
        if "velocity" in self._spec.measurements:
            if velocity is None or angular_rate is None:
                raise InputError("velocity", velocity,
                                 f"{self.controller} needs measured velocity and angular_rate")
            self._put3("velocity", velocity, B_RATES, -1)
            self._put3("angular_rate", angular_rate, B_RATES + 3, -1)
        if "specific_force" in self._spec.measurements:
            if specific_force is None:
                raise InputError("specific_force", None,
                                 f"{self.controller} needs the measured specific force")
            self._put3("specific_force", specific_force, B_SF, -1)
        self._put_reference(reference)
        period = self.dt if (first or self.timing == "fixed") else t - self._t
        self._flags[F_FIRST] = 1 if first else 0
        code = flight_step(self._kind, buf, self._flags, period, self._gp, self._vp, self._ep,
                           self._opts, self._limits, self._work)
        if code != STEP_OK:
            if code < 0:
                o = -code - 1
                raise InputError(self._names.get(o, "step"), float(buf[o]), "must be finite")
            raise NonFiniteCommand(
                "the command is not finite for these (finite) inputs: their magnitude "
                "overflows the law (e.g. |position| near 1e154); the controller's state is "
                "unchanged")
        self._t = t
        self._have_cmd = True
        out = buf[B_OUT:B_OUT + 15].copy()
        return Command(t, out[0:4], out[8:12], out[4:8],
                       buf[B_AUX + IO_ATT:B_AUX + IO_ATT + 3].copy(), float(out[0]),
                       out[12:15])

    def apply(self, u_applied=None, *, u_delivered=None) -> None:
        """Report what became of the last command [N].

        Parameters
        ----------
        u_applied : array_like (4,), optional
            ``u1..u4`` after the controller's own limits: the saturation deficit ``zeta1``,
            ``zeta2`` see. Default: the controller's model of its limits applied to the command.
        u_delivered : array_like (4,), optional
            ``u1..u4`` the rotors really delivered (eq. (1) of the rotor forces): what the ESO is
            driven with, and what INDI's increments start from. Default: ``u_applied``.
        """
        if not self._have_cmd:
            raise InputError("apply", None, "call step() first")
        if u_applied is not None:
            self._store_input("u_applied", u_applied, B_UAPP)
            self._buf[B_UDEL:B_UDEL + 4] = self._buf[B_UAPP:B_UAPP + 4]
        if u_delivered is not None:
            self._store_input("u_delivered", u_delivered, B_UDEL)

    # -- helpers ------------------------------------------------------------------------------

    def _store_input(self, name: str, value, o: int) -> None:
        a = value
        if not (type(a) is np.ndarray and a.dtype == np.float64 and a.shape == (4,)):
            a = _vec(name, value, 4)
        if not _store_checked(self._buf, o, a, self._input_bound):
            self._buf[o:o + 4] = self._buf[B_OUT + _OUT_SAT:B_OUT + _OUT_SAT + 4]
            raise InputError(name, a.tolist(), "must be finite and within 100 x the input "
                             f"limits {self._limits.tolist()} N")

    def _put3(self, name: str, value, o: int, ov: int) -> None:
        """``buf[o:o+3] = value`` (finiteness is checked by the kernel); ``valid`` at ``ov``."""
        buf = self._buf
        if value is None:
            if ov < 0:
                raise InputError(name, None, "is required")
            buf[ov:ov + 3] = 0.0
            return
        try:
            buf[o:o + 3] = value
        except (TypeError, ValueError):
            a = np.asarray(value, dtype=object)
            shown = value if a.size < 8 else f"array{a.shape}"
            raise InputError(name, shown, "must be 3 numbers") from None
        if ov >= 0:
            buf[ov:ov + 3] = 1.0

    def _put_reference(self, reference) -> None:
        buf = self._buf
        if not isinstance(reference, Mapping):
            raise InputError("reference", type(reference).__name__,
                             "must be a mapping with position, velocity, heading")
        try:
            p, vel, psi = reference["position"], reference["velocity"], reference["heading"]
        except KeyError as err:
            raise InputError(f"reference.{err.args[0]}", None, "is required") from None
        acc = reference.get("acceleration")
        jerk = reference.get("jerk")
        rate = reference.get("heading_rate")
        self._put3("reference.position", p, B_REF + REF_P, -1)
        self._put3("reference.velocity", vel, B_REF + REF_V, -1)
        if acc is not None:
            self._put3("reference.acceleration", acc, B_REF + REF_A, -1)
        else:
            buf[B_REF + REF_A:B_REF + REF_A + 3] = 0.0
        if jerk is not None:
            self._put3("reference.jerk", jerk, B_REF + REF_J, -1)
        else:
            buf[B_REF + REF_J:B_REF + REF_J + 3] = 0.0
        try:
            buf[B_REF + REF_PSI] = psi
        except (TypeError, ValueError):
            raise InputError("reference.heading", psi, "must be a number") from None
        try:
            buf[B_REF + REF_PSIDOT] = 0.0 if rate is None else rate
        except (TypeError, ValueError):
            raise InputError("reference.heading_rate", rate, "must be a number") from None
        if not self._warned_unused and not isinstance(reference, ReferenceSample) and (
                (rate is not None and not self._rate_reference)
                or (acc is not None and np.any(np.asarray(acc) != 0) and not self._ff_reference)):
            self._warned_unused = True
            warnings.warn("reference acceleration / heading_rate are not used with "
                          "options.feedforward = 'filter' (the paper's filters (26), (38)); "
                          "set feedforward = 'reference' to use them", stacklevel=3)

    # -- what it knows --------------------------------------------------------------------------

    @property
    def estimate(self) -> dict[str, float]:
        """The ESO estimate at the last step, by name (``est_vx``, ``est_X3_x``, ...)."""
        return dict(zip(ESO_NAMES, self._buf[B_XH:B_XH + H_SIZE].tolist(), strict=True))

    @property
    def zeta(self) -> tuple[np.ndarray, np.ndarray]:
        """``(zeta1, zeta2)`` of the auxiliary systems (33), (46) at the last step."""
        o = B_CS
        return (self._buf[o + CS_ZETA1:o + CS_ZETA1 + 3].copy(),
                self._buf[o + CS_ZETA2:o + CS_ZETA2 + 3].copy())

    @property
    def saturation_deficit(self) -> tuple[np.ndarray, np.ndarray]:
        """``(dF, dU2)`` of the last finished period."""
        o = B_CS
        return (self._buf[o + CS_DF:o + CS_DF + 3].copy(),
                self._buf[o + CS_DU2:o + CS_DU2 + 3].copy())
