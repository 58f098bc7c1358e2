"""Scenario sections beyond the paper's model: plant fidelity, actuation, mismatch."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from quadtrack import _validate as v
from quadtrack.actuation.rotors import AC_DESAT, AC_FMAX, AC_KF, AC_KIND, AC_SIZE
from quadtrack.errors import InputError
from quadtrack.plant.rigid_body import (
    PC_BOX_MAX,
    PC_BOX_MIN,
    PC_CRASH_COS,
    PC_FAULT_KEEP,
    PC_FAULT_ROTOR,
    PC_FAULT_T,
    PC_GROUND,
    PC_GYRO,
    PC_KF,
    PC_KIND,
    PC_QDRAG,
    PC_ROTOR_GYRO,
    PC_ROTOR_INERTIA,
    PC_ROTORS,
    PC_SIZE,
    PC_TAU_M,
)
from quadtrack.vehicle.params import VehicleParams

__all__ = ["ActuationSettings", "MismatchSettings", "PlantSettings"]


@dataclass(frozen=True, kw_only=True)
class PlantSettings:
    """Which plant is flown and what it models.

    Parameters
    ----------
    model : {"paper", "rigid_body"}
        Eq. (2) (Euler angles, rates as body rates, no coupling), or the full 6-DoF rigid body of
        :mod:`quadtrack.plant.rigid_body`.
    gyroscopic : bool
        Rigid body: include ``omega x J omega``.
    rotor_gyroscopic : bool
        Rigid body with rotor actuation: include the rotors' gyroscopic moment.
    rotor_inertia : float
        Rotor + propeller inertia about its axis [kg m^2].
    quadratic_drag : tuple of 3 floats
        ``K_q`` of the drag ``K_q |v_rel| v_rel`` per world axis [N s^2/m^2] (rigid body).
    crash_tilt_deg : float or None
        A run whose tilt (angle of the body z-axis from the vertical) exceeds this stops with
        status ``crashed``; ``None`` disables the check. 135 by default, on either plant:
        upside down, a quadrotor has lost the flight, while the paper's own study tilts RA-BSC
        to 91 deg in the observer's start-up peaking and recovers (the F450 scenarios set 90).
    box_min, box_max : tuple of 3 floats
        Bounding box [m]; leaving it stops the run as ``crashed``. +-100 m by default, five
        times the paper's study (its reference stays within 20 m of the origin).
    ground : float or None
        Height of a ground plane [m] (``None``: none). Meeting it faster than 1 m/s downward is
        an impact and stops the run as ``crashed``; slower, the ground holds the vehicle
        (inelastic contact), so a take-off from it starts at rest.
    rotor_fault : int
        Rigid body: the rotor (1-4, eq. (1)'s numbering) that loses thrust mid-flight; 0: none.
    rotor_fault_thrust : float
        The fraction of its thrust that rotor keeps (0.7: it loses 30 %), in [0, 1].
    rotor_fault_time : float
        When the damage happens [s].
    """

    model: str = "paper"
    gyroscopic: bool = True
    rotor_gyroscopic: bool = True
    rotor_inertia: float = 6.0e-5
    quadratic_drag: tuple[float, float, float] = (0.0, 0.0, 0.0)
    crash_tilt_deg: float | None = 135.0
    box_min: tuple[float, float, float] = (-100.0, -100.0, -100.0)
    box_max: tuple[float, float, float] = (100.0, 100.0, 100.0)
    ground: float | None = None
    rotor_fault: int = 0
    rotor_fault_thrust: float = 1.0
    rotor_fault_time: float = 0.0

    def __post_init__(self) -> None:
        v.choice("model", self.model, ("paper", "rigid_body"))
        f = self.rotor_fault
        if isinstance(f, bool) or not isinstance(f, int) or not 0 <= f <= 4:
            raise InputError("rotor_fault", f, "must be a rotor 1-4, or 0 for none")
        if f and self.model != "rigid_body":
            raise InputError("rotor_fault", f, "needs model = \"rigid_body\" (the paper's "
                             "model has no rotors)")
        k = v.nonnegative("rotor_fault_thrust", self.rotor_fault_thrust)
        if k > 1.0:
            raise InputError("rotor_fault_thrust", k, "must be at most 1 (a fraction kept)")
        object.__setattr__(self, "rotor_fault_thrust", k)
        object.__setattr__(self, "rotor_fault_time", v.nonnegative("rotor_fault_time",
                                                                    self.rotor_fault_time))
        for name in ("gyroscopic", "rotor_gyroscopic"):
            if not isinstance(getattr(self, name), bool):
                raise InputError(name, getattr(self, name), "must be true or false")
        object.__setattr__(self, "rotor_inertia", v.nonnegative("rotor_inertia",
                                                                 self.rotor_inertia))
        object.__setattr__(self, "quadratic_drag", v.vector("quadratic_drag", self.quadratic_drag,
                                                            3, v.nonnegative))
        if self.crash_tilt_deg is not None:
            t = v.positive("crash_tilt_deg", self.crash_tilt_deg)
            if t > 180:
                raise InputError("crash_tilt_deg", t, "must be at most 180")
            object.__setattr__(self, "crash_tilt_deg", t)
        lo = v.vector("box_min", self.box_min, 3)
        hi = v.vector("box_max", self.box_max, 3)
        if any(a >= b for a, b in zip(lo, hi, strict=True)):
            raise InputError("box_max", list(hi), f"must exceed box_min {list(lo)} on every axis")
        object.__setattr__(self, "box_min", lo)
        object.__setattr__(self, "box_max", hi)
        if self.ground is not None:
            object.__setattr__(self, "ground", v.real("ground", self.ground))

    def pack(self, actuation: ActuationSettings, mismatch: MismatchSettings) -> np.ndarray:
        """Flat float64 array ``pc`` (true plant: mismatched motor constants)."""
        a = np.zeros(PC_SIZE)
        a[PC_KIND] = 1.0 if self.model == "rigid_body" else 0.0
        a[PC_GYRO] = float(self.gyroscopic)
        a[PC_ROTOR_GYRO] = float(self.rotor_gyroscopic)
        a[PC_ROTOR_INERTIA] = self.rotor_inertia
        a[PC_QDRAG:PC_QDRAG + 3] = self.quadratic_drag
        a[PC_GROUND] = -1e300 if self.ground is None else self.ground
        a[PC_FAULT_ROTOR] = self.rotor_fault - 1
        a[PC_FAULT_KEEP] = self.rotor_fault_thrust
        a[PC_FAULT_T] = self.rotor_fault_time
        a[PC_CRASH_COS] = (math.cos(math.radians(self.crash_tilt_deg))
                           if self.crash_tilt_deg is not None else -2.0)
        a[PC_BOX_MIN:PC_BOX_MIN + 3] = self.box_min
        a[PC_BOX_MAX:PC_BOX_MAX + 3] = self.box_max
        rotors = self.model == "rigid_body" and actuation.model == "rotors"
        a[PC_ROTORS] = float(rotors)
        a[PC_KF] = actuation.thrust_coefficient * mismatch.thrust_coefficient
        a[PC_TAU_M] = actuation.motor_time_constant * mismatch.motor_time_constant
        return a


@dataclass(frozen=True, kw_only=True)
class ActuationSettings:
    """How commanded inputs become applied ones.

    Parameters
    ----------
    model : {"per_channel", "rotors"}
        The paper's per-channel saturation (3)-(4), or rotor-level allocation with per-rotor
        limits ``[0, f_max]`` and first-order motor dynamics (rigid-body plant only).
    f_max : float
        Largest rotor thrust [N]. F450 with 2312E motors and 9450 propellers: about 800 gf per
        rotor on 4S; 7.5 N makes ``4 f_max = u1max = 30 N`` of Table 1.
    thrust_coefficient : float
        ``k_f`` in ``F = k_f Omega^2`` [N s^2/rad^2] (7.5 N at about 10,000 rpm).
    motor_time_constant : float
        First-order time constant of the rotor speed [s]; 0 makes motors instantaneous.
    desaturation : {"rp_thrust_yaw", "clip"}
        Strategy when a command asks for more than the rotors can give
        (:mod:`quadtrack.actuation.rotors`).
    """

    model: str = "per_channel"
    f_max: float = 7.5
    thrust_coefficient: float = 6.84e-6
    motor_time_constant: float = 0.04
    desaturation: str = "rp_thrust_yaw"

    def __post_init__(self) -> None:
        v.choice("model", self.model, ("per_channel", "rotors"))
        object.__setattr__(self, "f_max", v.positive("f_max", self.f_max))
        object.__setattr__(self, "thrust_coefficient",
                           v.positive("thrust_coefficient", self.thrust_coefficient))
        object.__setattr__(self, "motor_time_constant",
                           v.nonnegative("motor_time_constant", self.motor_time_constant))
        v.choice("desaturation", self.desaturation, ("rp_thrust_yaw", "clip"))

    def pack(self) -> np.ndarray:
        """Flat float64 array ``ac`` (nominal constants: what the flight software knows)."""
        a = np.zeros(AC_SIZE)
        a[AC_KIND] = 1.0 if self.model == "rotors" else 0.0
        a[AC_FMAX] = self.f_max
        a[AC_KF] = self.thrust_coefficient
        a[AC_DESAT] = 0.0 if self.desaturation == "rp_thrust_yaw" else 1.0
        return a


@dataclass(frozen=True, kw_only=True)
class MismatchSettings:
    """Multiplicative errors of the true plant against the nominal model the controller keeps.

    Parameters
    ----------
    mass, arm_length, thrust_coefficient, motor_time_constant, yaw_moment_coefficient : float
        Factors (1 = nominal).
    inertia, translational_damping, rotational_damping : tuple of 3 floats
        Factors per axis.
    """

    mass: float = 1.0
    inertia: tuple[float, float, float] = (1.0, 1.0, 1.0)
    translational_damping: tuple[float, float, float] = (1.0, 1.0, 1.0)
    rotational_damping: tuple[float, float, float] = (1.0, 1.0, 1.0)
    arm_length: float = 1.0
    yaw_moment_coefficient: float = 1.0
    thrust_coefficient: float = 1.0
    motor_time_constant: float = 1.0

    def __post_init__(self) -> None:
        for name in ("mass", "arm_length", "yaw_moment_coefficient", "thrust_coefficient",
                     "motor_time_constant"):
            object.__setattr__(self, name, v.positive(name, getattr(self, name)))
        for name in ("inertia", "translational_damping", "rotational_damping"):
            object.__setattr__(self, name, v.vector(name, getattr(self, name), 3, v.positive))

    @property
    def nominal(self) -> bool:
        """No mismatch at all."""
        return self == MismatchSettings()

    def apply(self, vehicle: VehicleParams) -> VehicleParams:
        """The true plant's parameters."""
        if self.nominal:
            return vehicle
        mul = lambda a, b: tuple(x * y for x, y in zip(a, b, strict=True))  # noqa: E731
        return replace(
            vehicle, mass=vehicle.mass * self.mass, inertia=mul(vehicle.inertia, self.inertia),
            translational_damping=mul(vehicle.translational_damping, self.translational_damping),
            rotational_damping=mul(vehicle.rotational_damping, self.rotational_damping),
            arm_length=vehicle.arm_length * self.arm_length,
            yaw_moment_coefficient=vehicle.yaw_moment_coefficient * self.yaw_moment_coefficient)
