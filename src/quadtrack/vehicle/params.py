"""Vehicle parameters of the paper's model (Table 1), as a validated frozen object.

Units are SI throughout. The world frame is z-up (the paper's ``G = [0, 0, m g]`` enters
``m P'' = ... - G + B1 u1``), angles are radians.

Input units. Eq. (1) makes ``u1`` the total thrust and ``u2, u3, u4`` differences of rotor forces,
all in newtons; eq. (2) turns them into moments through ``B2 = diag(l, l, c_d)``. Table 1 prints the
limits of ``u2..u4`` in N·m. :class:`VehicleParams` stores ``u_max`` as printed (numbers only); the
option ``u_max_units`` of :class:`~quadtrack.control.options.PaperOptions` says whether they bound
``u_i`` itself (eq. (3)-(4)) or the moments ``l u2, l u3, c_d u4``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from quadtrack import _validate as v

__all__ = ["PAPER_VEHICLE", "VehicleParams"]

# Layout of the packed float64 array the compiled kernels read (see VehicleParams.pack).
V_MASS = 0
V_G = 1
V_J = 2  # 3 entries: J1, J2, J3
V_ARM = 5
V_CD = 6
V_LAMBDA1 = 7  # 3 entries
V_LAMBDA2 = 10  # 3 entries
V_UMAX = 13  # 4 entries
V_SIZE = 17


@dataclass(frozen=True, kw_only=True)
class VehicleParams:
    """Rigid-body and actuator parameters of the paper's quadrotor (Table 1, an F450).

    Parameters
    ----------
    mass : float
        ``m`` [kg].
    inertia : tuple of 3 floats
        ``J = diag(J1, J2, J3)`` [kg m^2].
    arm_length : float
        ``l`` [m], rotor axis to centre of mass.
    yaw_moment_coefficient : float
        ``c_d`` [m]: yaw moment per unit ``u4`` (rotor drag moment over thrust).
    gravity : float
        ``g`` [m/s^2].
    translational_damping : tuple of 3 floats
        ``Lambda1 = diag(lambda_x, lambda_y, lambda_z)`` [N s/m].
    rotational_damping : tuple of 3 floats
        ``Lambda2 = diag(lambda_phi, lambda_theta, lambda_psi)`` [N m s/rad].
    u_max : tuple of 4 floats
        ``u_i^max`` of eq. (4) as Table 1 prints them: 30, 1.8, 1.8, 3.
    """

    mass: float = 2.0
    inertia: tuple[float, float, float] = (0.0121, 0.0119, 0.0223)
    arm_length: float = 0.225
    yaw_moment_coefficient: float = 0.05
    gravity: float = 9.81
    translational_damping: tuple[float, float, float] = (0.01, 0.01, 0.01)
    rotational_damping: tuple[float, float, float] = (0.012, 0.012, 0.012)
    u_max: tuple[float, float, float, float] = field(default=(30.0, 1.8, 1.8, 3.0))

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "mass", v.positive("mass", self.mass))
        s(self, "inertia", v.vector("inertia", self.inertia, 3, v.positive))
        s(self, "arm_length", v.positive("arm_length", self.arm_length))
        s(self, "yaw_moment_coefficient",
          v.positive("yaw_moment_coefficient", self.yaw_moment_coefficient))
        s(self, "gravity", v.positive("gravity", self.gravity))
        s(self, "translational_damping",
          v.vector("translational_damping", self.translational_damping, 3, v.nonnegative))
        s(self, "rotational_damping",
          v.vector("rotational_damping", self.rotational_damping, 3, v.nonnegative))
        s(self, "u_max", v.vector("u_max", self.u_max, 4, v.positive))

    @property
    def B2(self) -> np.ndarray:
        """``B2 = diag(l, l, c_d)`` of eq. (2)."""
        return np.array([self.arm_length, self.arm_length, self.yaw_moment_coefficient])

    @property
    def B5(self) -> np.ndarray:
        """Diagonal of ``B5 = J^-1 B2`` (Section 2)."""
        return self.B2 / np.asarray(self.inertia)

    def hover_thrust(self) -> float:
        """Thrust ``m g`` [N] that holds a hover."""
        return self.mass * self.gravity

    def replace(self, **changes) -> VehicleParams:
        """Return a copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def pack(self) -> np.ndarray:
        """Flat float64 array read by the compiled kernels (layout ``V_*``)."""
        a = np.empty(V_SIZE)
        a[V_MASS] = self.mass
        a[V_G] = self.gravity
        a[V_J:V_J + 3] = self.inertia
        a[V_ARM] = self.arm_length
        a[V_CD] = self.yaw_moment_coefficient
        a[V_LAMBDA1:V_LAMBDA1 + 3] = self.translational_damping
        a[V_LAMBDA2:V_LAMBDA2 + 3] = self.rotational_damping
        a[V_UMAX:V_UMAX + 4] = self.u_max
        return a


#: Table 1 of the paper.
PAPER_VEHICLE = VehicleParams()
