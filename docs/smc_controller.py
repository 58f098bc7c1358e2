"""A sliding-mode controller: the template module of ``docs/controllers.md`` (Adding a
controller). Copied into ``src/quadtrack/control/smc.py`` with one line added to
``control/registry.py`` and the dispatch regenerated, it flies the scalar engine, the lanes, the
bench and ``FlightController``, and ``quadtrack tune SMC`` tunes it
(``tests/test_new_controller.py`` does exactly that).

Sources: J.-J. E. Slotine & W. Li, *Applied Nonlinear Control*, Prentice Hall 1991, ch. 7
(first-order sliding surfaces ``s = e' + lambda e``; the switching term smoothed in a boundary
layer of width ``phi``, eq. 7.31); the position / attitude cascade of S. Bouabdallah & R.
Siegwart, "Backstepping and sliding-mode techniques applied to an indoor micro quadrotor", IEEE
ICRA 2005.

Position, per world axis ``i`` (``e = P - P_d``)::

    s_i = e_i' + lambda_p e_i
    a_i = P_d'' - lambda_p e_i' - eta_p sat(s_i / phi_p)          (Slotine & Li 7.31)
    F = m (a + g e3),  u1 = |F|,  (phi_d, theta_d) from F and psi_d

Attitude, per Euler angle ``j`` (``e = Theta - Theta_d``, the heading wrapped)::

    s_j = (Theta_j' - Theta_dj') + lambda_a e_j
    alpha_j = -lambda_a (Theta_j' - Theta_dj') - eta_a sat(s_j / phi_a)
    u2 = J_x alpha_x / l,  u3 = J_y alpha_y / l,  u4 = J_z alpha_z / c_d

Departures, for a short template: ``Theta_d'`` is the reference's heading rate for the yaw and
zero for roll and pitch, and the gyroscopic coupling ``J^-1 (w x J w)`` is not cancelled. Inside
the boundary layer the law is a PD: ``a = -(lambda eta / phi) e - (lambda + eta / phi) e'``,
which is what its hover model (:func:`hover_loops`) and the tuner's margins see.

Measurements: position, attitude, velocity and angular rate (Euler-angle rates). No state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from quadtrack import _validate as v
from quadtrack._jit import kernel
from quadtrack._math import wrap_angle
from quadtrack.control.space import around
from quadtrack.control.spec import IO_ATT, IO_U, ControllerSpec
from quadtrack.reference.trajectory import REF_A, REF_P, REF_PSI, REF_PSIDOT, REF_V
from quadtrack.vehicle.params import V_ARM, V_CD, V_G, V_J, V_MASS

__all__ = ["SMCGains"]

# Packed gains (layout of SMCGains.pack).
G_LP = 0  # lambda_p per world axis [1/s] (3)
G_EP = 3  # eta_p [m/s^2] (3)
G_FP = 6  # phi_p [m/s] (3)
G_LA = 9  # lambda_a per Euler angle [1/s] (3)
G_EA = 12  # eta_a [rad/s^2] (3)
G_FA = 15  # phi_a [rad/s] (3)
# No state, no scratch: everything the law computes goes to the I/O block.
CS_SIZE = 0
AUX_SIZE = 0


@dataclass(frozen=True, kw_only=True)
class SMCGains:
    """Gains of the sliding-mode cascade (per axis x, y, z or roll, pitch, yaw).

    Parameters
    ----------
    lam_p, eta_p, phi_p : tuple of 3 floats
        Position surfaces' slope [1/s], switching gain [m/s^2] and boundary layer [m/s].
    lam_a, eta_a, phi_a : tuple of 3 floats
        Attitude surfaces' slope [1/s], switching gain [rad/s^2] and boundary layer [rad/s].
    """

    lam_p: tuple[float, float, float] = (0.8, 0.8, 0.8)
    eta_p: tuple[float, float, float] = (0.5, 0.5, 0.5)
    phi_p: tuple[float, float, float] = (0.5, 0.5, 0.5)
    lam_a: tuple[float, float, float] = (8.0, 8.0, 4.0)
    eta_a: tuple[float, float, float] = (6.0, 6.0, 3.0)
    phi_a: tuple[float, float, float] = (0.5, 0.5, 0.5)

    def __post_init__(self) -> None:
        for name in ("lam_p", "eta_p", "phi_p", "lam_a", "eta_a", "phi_a"):
            object.__setattr__(self, name, v.vector(name, getattr(self, name), 3, v.positive))

    def replace(self, **changes) -> SMCGains:
        """Copy with some gains changed (validated again)."""
        return replace(self, **changes)

    def pack(self) -> np.ndarray:
        """Flat float64 array read by the kernels (layout ``G_*``)."""
        return np.array([*self.lam_p, *self.eta_p, *self.phi_p, *self.lam_a, *self.eta_a,
                         *self.phi_a])


@kernel(inline=True)
def _sat(x):
    """The boundary layer's saturation: ``x`` clipped to [-1, 1]."""
    return min(1.0, max(-1.0, x))


@kernel
def smc_compute(y, rates, ref, gp, cvp, io):
    """The command into ``io[IO_U:IO_U+4]`` and the desired attitude into
    ``io[IO_ATT:IO_ATT+3]``."""
    m = cvp[V_MASS]
    g = cvp[V_G]
    psi_d = ref[REF_PSI]
    f0 = 0.0
    f1 = 0.0
    f2 = 0.0
    for i in range(3):
        e = y[i] - ref[REF_P + i]
        de = rates[i] - ref[REF_V + i]
        s = de + gp[G_LP + i] * e
        a = ref[REF_A + i] - gp[G_LP + i] * de - gp[G_EP + i] * _sat(s / gp[G_FP + i])
        if i == 0:
            f0 = m * a
        elif i == 1:
            f1 = m * a
        else:
            f2 = m * (a + g)
    u1 = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
    n = max(u1, 1e-9)
    sp, cp = math.sin(psi_d), math.cos(psi_d)
    phi_d = math.asin(_sat((f0 * sp - f1 * cp) / n))
    theta_d = math.atan2(f0 * cp + f1 * sp, f2)
    io[IO_U] = u1
    io[IO_ATT] = phi_d
    io[IO_ATT + 1] = theta_d
    io[IO_ATT + 2] = psi_d
    for j in range(3):
        e = y[3 + j] - io[IO_ATT + j]
        if j == 2:
            e = wrap_angle(e)
        de = rates[3 + j] - (ref[REF_PSIDOT] if j == 2 else 0.0)
        s = de + gp[G_LA + j] * e
        alpha = -gp[G_LA + j] * de - gp[G_EA + j] * _sat(s / gp[G_FA + j])
        lever = cvp[V_CD] if j == 2 else cvp[V_ARM]
        io[IO_U + 1 + j] = cvp[V_J + j] * alpha / lever


@kernel
def smc_commit(cs):
    """Nothing to advance: the law has no state."""
    return


def hover_loops(gains: SMCGains, scenario, hover) -> dict:
    """The loops at hover inside the boundary layers (:mod:`quadtrack.analysis.margins`):
    attitude ``L = (k_d s + k_p) A D_att / s^2`` with ``k_p = lambda eta / phi``, ``k_d =
    lambda + eta / phi``; position ``L = (k_d s + k_p) T_att D_pos / s^2`` (z: ``A``)."""
    s, A, closed = hover.s, hover.A, hover.closed
    loops: dict = {}

    def pd(lam, eta, phi):
        return eta / phi * lam, lam + eta / phi

    for ax, j in (("rp", 0), ("yaw", 2)):
        kp, kd = pd(gains.lam_a[j], gains.eta_a[j], gains.phi_a[j])
        loops[f"att.{ax}"] = (kd * s + kp) * A * hover.d_att / s**2
        if j == 0:
            T_att = closed(loops["att.rp"])
    for ax, i in (("xy", 0), ("z", 2)):
        kp, kd = pd(gains.lam_p[i], gains.eta_p[i], gains.phi_p[i])
        inner = T_att if i == 0 else A
        loops[f"pos.{ax}"] = ((kd * s + kp) * inner * (hover.d_hor if i == 0 else hover.d_ver)
                              / s**2)
    return loops


_G = SMCGains()
SEARCH_SPACE = tuple(around(f"{k}.{axes}", k, comp, getattr(_G, k)[comp[0]], unit)
                     for k, unit in (("lam_p", "1/s"), ("eta_p", "m/s^2"), ("lam_a", "1/s"),
                                     ("eta_a", "rad/s^2"))
                     for axes, comp in ((("xy", (0, 1)), ("z", (2,))) if k.endswith("_p")
                                        else (("rp", (0, 1)), ("yaw", (2,)))))
SEARCH_FIXED = ("phi_p", "phi_a")

SPECS = (ControllerSpec(
    name="SMC", summary="sliding-mode cascade with boundary layers (a template)",
    source="Slotine & Li, Applied Nonlinear Control, 1991, ch. 7; the cascade of Bouabdallah & "
           "Siegwart, ICRA 2005",
    defaults_source="chosen for this template: position poles near RAS-BSC's Table 2 "
                    "(lambda = 0.8 1/s), attitude ten times faster",
    measurements=("position", "attitude", "velocity", "angular_rate"), uses_estimate=False,
    gains=SMCGains, state_size=CS_SIZE, aux_size=AUX_SIZE,
    compute="smc_compute(y, rates, ref, gp, cvp, io)", commit="smc_commit(cs)",
    search_space=SEARCH_SPACE, search_fixed=SEARCH_FIXED, certificate="hover_margins",
    hover_loops=hover_loops),)
