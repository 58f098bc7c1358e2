"""Attitude conversions for embedding: ZYX Euler angles and unit quaternions.

quadtrack's controllers take attitude as ZYX Euler angles ``(phi, theta, psi)`` [rad] (roll about
body x, pitch about body y, yaw about world z; ``R = Rz(psi) Ry(theta) Rx(phi)``, body to world).
Simulators and flight stacks hand out quaternions in two orders: scalar-first ``[w, x, y, z]``
(Eigen's constructor, MuJoCo, PX4's ``matrix::Quatf``) and
scalar-last ``[x, y, z, w]`` (ROS messages, ``scipy.spatial.transform.Rotation.as_quat``). A
silently wrong order gives wrong angles, so every function here takes ``order`` as a required
keyword.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from quadtrack.errors import InputError
from quadtrack.plant.rigid_body import euler_from_quaternion_wxyz, quaternion_wxyz_from_euler

__all__ = ["euler_from_quaternion", "quaternion_from_euler"]

Order = Literal["wxyz", "xyzw"]


def _check(order: str) -> str:
    if order not in ("wxyz", "xyzw"):
        raise InputError("order", order, "must be 'wxyz' (scalar first) or 'xyzw' (scalar last)")
    return order


def euler_from_quaternion(q, *, order: Order) -> np.ndarray:
    """ZYX Euler angles ``(phi, theta, psi)`` [rad] of unit quaternion(s).

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Unit quaternion(s), body to world.
    order : {"wxyz", "xyzw"}
        Scalar first or scalar last; required.

    Examples
    --------
    >>> euler_from_quaternion([0.0, 0.0, 0.0, 1.0], order="xyzw")
    array([0., 0., 0.])
    """
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (4,):
        raise InputError("q", q.tolist() if q.size <= 8 else f"array{q.shape}",
                         "must have 4 entries in its last axis")
    if _check(order) == "xyzw":
        q = q[..., [3, 0, 1, 2]]
    return euler_from_quaternion_wxyz(q)


def quaternion_from_euler(phi: float, theta: float, psi: float, *, order: Order) -> np.ndarray:
    """Unit quaternion of ZYX Euler angles [rad], in the given order.

    Parameters
    ----------
    phi, theta, psi : float
        Roll, pitch, yaw [rad].
    order : {"wxyz", "xyzw"}
        Scalar first or scalar last; required.
    """
    q = quaternion_wxyz_from_euler(float(phi), float(theta), float(psi))
    return q if _check(order) == "wxyz" else q[[1, 2, 3, 0]]
