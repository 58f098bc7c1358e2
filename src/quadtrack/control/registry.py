"""The controllers quadtrack flies: one registry, and the only dispatch on a controller's kind.

Each entry of :data:`CONTROLLERS` states what a controller is (its name, its primary source, the
measurements it needs, whether it runs on the ESO estimate) and the engine reaches its two pure
kernels through :func:`controller_compute` and :func:`controller_commit` below. Dispatch is a plain
``if kind == ...`` in this module: numba caches it across processes, where a kernel passed as an
argument or made by a closure factory would be recompiled in every new process.

Adding a controller: its module (gains, state layout, the two kernels, a docstring citing its
source), one :class:`ControllerSpec` here and one branch in each dispatcher; the contract test
(``tests/test_controller_contract.py``) then runs over it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadtrack._jit import kernel
from quadtrack.control import adrc, indi, pid
from quadtrack.control import backstepping as bs
from quadtrack.control import gains as bs_gains
from quadtrack.control import geometric as se3

__all__ = ["CONTROLLERS", "CONTROLLER_NAMES", "ControllerGains", "ControllerSpec",
           "controller_spec", "pack_gains"]

#: What a controller can ask the sensors for.
MEASUREMENTS = ("position", "attitude", "velocity", "angular_rate", "specific_force",
                "rotor_speeds")
#: Layout of the ``imu`` block handed to the controllers: body specific force (3) and the input
#: the rotors deliver (4).
IMU_F = indi.IMU_F
IMU_U = indi.IMU_U
IMU_SIZE = indi.IMU_SIZE


@dataclass(frozen=True)
class ControllerSpec:
    """What a registered controller is.

    Attributes
    ----------
    name : str
        As reports and scenario files spell it.
    kind : int
        Its index in the compiled dispatch.
    summary : str
        One line: what it is.
    source : str
        Its primary source (or, for an ablation, what it removes from which law).
    measurements : tuple of str
        What it needs from the sensors (:data:`MEASUREMENTS`).
    uses_estimate : bool
        Whether it flies on the ESO estimate (a missing measurement is then replaced by the ESO's
        prediction); ``False``: on the measurements alone.
    gains : type
        Its gains dataclass (with ``pack()``).
    module : str
        The module of its kernels (whose docstring cites the source).
    diagnostics : tuple of (name, unit)
        The internal signals the engine records for it (at most 12 columns, written by
        :func:`diagnostics_into`).
    search_space : tuple of Dim
        Its gains' tuning search space (:mod:`quadtrack.control.space`), declared in its module.
    search_fixed : tuple of str
        The gains fields a tuning keeps.
    """

    name: str
    kind: int
    summary: str
    source: str
    measurements: tuple[str, ...]
    uses_estimate: bool
    gains: type = bs_gains.BacksteppingGains
    module: str = "quadtrack.control.backstepping"
    diagnostics: tuple[tuple[str, str], ...] = ()
    search_space: tuple = bs_gains.BACKSTEPPING_SPACE
    search_fixed: tuple[str, ...] = bs_gains.BACKSTEPPING_FIXED


#: RAS-BSC's recorded internals: the saturation deficits and the auxiliary systems of (33), (46).
_BS_DIAG = (("dF_x", "m/s^2"), ("dF_y", "m/s^2"), ("dF_z", "m/s^2"), ("dU2_u2", "N"),
            ("dU2_u3", "N"), ("dU2_u4", "N"), ("zeta1_x", "m/s"), ("zeta1_y", "m/s"),
            ("zeta1_z", "m/s"), ("zeta2_phi", "rad/s"), ("zeta2_theta", "rad/s"),
            ("zeta2_psi", "rad/s"))

_PAPER = ("Xuan-Mung & Hong, Robust Backstepping Trajectory Tracking Control of a Quadrotor with "
          "Input Saturation via Extended State Observer, Appl. Sci. 9 (2019)")

#: Every controller, in kind order.
CONTROLLERS: tuple[ControllerSpec, ...] = (
    ControllerSpec("BSC", bs.KIND_BSC,
                   "ablation of RAS-BSC: backstepping (25)-(46) without ESO terms",
                   f"{_PAPER}; the paper's BSC is Zuo (2010), not modelled", (
                       "position", "attitude", "velocity", "angular_rate"), False,
                   diagnostics=_BS_DIAG),
    ControllerSpec("RA-BSC", bs.KIND_RA_BSC,
                   "ablation of RAS-BSC: ESO-based backstepping without zeta1, zeta2",
                   f"{_PAPER}; the paper's RA-BSC is Shao, Liu & Wang (2018), not modelled",
                   ("position", "attitude"), True, diagnostics=_BS_DIAG),
    ControllerSpec("RAS-BSC", bs.KIND_RAS_BSC,
                   "ESO-based backstepping with input-saturation compensation (23)-(46)",
                   _PAPER, ("position", "attitude"), True, diagnostics=_BS_DIAG),
    ControllerSpec("SE3", 3, "geometric tracking control on SE(3)",
                   "Lee, Leok & McClamroch, Geometric tracking control of a quadrotor UAV on "
                   "SE(3), IEEE CDC 2010; its integrals (off by default): Goodarzi, Lee & Lee, "
                   "Geometric nonlinear PID control of a quadrotor UAV on SE(3), ECC 2013",
                   ("position", "attitude", "velocity", "angular_rate"),
                   False, se3.SE3Gains, "quadtrack.control.geometric",
                   (("int_x", "m"), ("int_y", "m"), ("int_z", "m"), ("int_R_x", "rad"),
                    ("int_R_y", "rad"), ("int_R_z", "rad")),
                   search_space=se3.SEARCH_SPACE, search_fixed=se3.SEARCH_FIXED),
    ControllerSpec("PID", 4, "PX4-style cascade: position P, velocity PID, attitude P "
                   "(reduced attitude first), rate PID",
                   "PX4 multicopter control architecture; Brescianini, Hehn & D'Andrea, "
                   "Nonlinear quadrocopter attitude control, ETH Zurich 2013",
                   ("position", "attitude", "velocity", "angular_rate"), False, pid.PIDGains,
                   "quadtrack.control.pid", (("vel_int_x", "m"), ("vel_int_y", "m"),
                                             ("vel_int_z", "m"), ("rate_int_x", "rad"),
                                             ("rate_int_y", "rad"), ("rate_int_z", "rad")),
                   search_space=pid.SEARCH_SPACE, search_fixed=pid.SEARCH_FIXED),
    ControllerSpec("ADRC", 5, "linear ADRC (bandwidth-parameterised LESO + PD) in a position / "
                   "attitude cascade", "Gao, Scaling and bandwidth-parameterization based "
                   "controller tuning, ACC 2003", ("position", "attitude"), False, adrc.ADRCGains,
                   "quadtrack.control.adrc", (("f_x", "m/s^2"), ("f_y", "m/s^2"),
                                              ("f_z", "m/s^2"), ("f_phi", "rad/s^2"),
                                              ("f_theta", "rad/s^2"), ("f_psi", "rad/s^2")),
                   search_space=adrc.SEARCH_SPACE, search_fixed=adrc.SEARCH_FIXED),
    ControllerSpec("INDI", 6, "incremental nonlinear dynamic inversion: INDI thrust vector and "
                   "moments from filtered specific force and angular acceleration",
                   "Smeur, Chu & de Croon, Adaptive incremental nonlinear dynamic inversion for "
                   "attitude control of micro air vehicles, JGCD 2016; Tal & Karaman, Accurate "
                   "tracking of aggressive quadrotor trajectories using INDI and differential "
                   "flatness, IEEE TCST 2021",
                   ("position", "attitude", "velocity", "angular_rate", "specific_force",
                    "rotor_speeds"), False, indi.INDIGains, "quadtrack.control.indi",
                   (("fext_x", "m/s^2"), ("fext_y", "m/s^2"), ("fext_z", "m/s^2"),
                    ("dw_x", "rad/s^2"), ("dw_y", "rad/s^2"), ("dw_z", "rad/s^2")),
                   search_space=indi.SEARCH_SPACE, search_fixed=indi.SEARCH_FIXED),
)
KIND_SE3 = 3
KIND_PID = 4
KIND_ADRC = 5
KIND_INDI = 6


@dataclass(frozen=True, kw_only=True)
class ControllerGains:
    """Gains of the controllers other than the paper's (whose gains are ``Scenario.gains``):
    one table per controller, ``[controller_gains.SE3]`` in a scenario file.

    Parameters
    ----------
    SE3 : SE3Gains
    PID : PIDGains
    ADRC : ADRCGains
    INDI : INDIGains
    """

    SE3: se3.SE3Gains = field(default_factory=se3.SE3Gains)
    PID: pid.PIDGains = field(default_factory=pid.PIDGains)
    ADRC: adrc.ADRCGains = field(default_factory=adrc.ADRCGains)
    INDI: indi.INDIGains = field(default_factory=indi.INDIGains)


def pack_gains(name: str, scenario: Any) -> np.ndarray:
    """The packed gains controller ``name`` flies with in ``scenario``."""
    if controller_spec(name).gains is bs_gains.BacksteppingGains:
        return scenario.gains.pack(scenario.control)
    return getattr(scenario.controller_gains, name).pack()


#: Sizes of the state and per-period buffers that fit every controller.
CS_SIZE = max(bs.CS_SIZE, se3.CS_SIZE, pid.CS_SIZE, adrc.CS_SIZE, indi.CS_SIZE)
AUX_SIZE = max(bs.AUX_SIZE, se3.AUX_SIZE, pid.AUX_SIZE, adrc.AUX_SIZE, indi.AUX_SIZE)
#: Controller names, indexed by kind.
CONTROLLER_NAMES: tuple[str, ...] = tuple(c.name for c in CONTROLLERS)
assert all(c.kind == i for i, c in enumerate(CONTROLLERS))
assert se3.AUX_SIZE > bs.AUX_U + 3


def controller_spec(name: str) -> ControllerSpec:
    """The registry entry of ``name``."""
    from quadtrack import _validate as v

    v.choice("controller", name, CONTROLLER_NAMES)
    return CONTROLLERS[CONTROLLER_NAMES.index(name)]


@kernel(inline=True)
def uses_estimate(kind):
    """Whether controller ``kind`` flies on the ESO estimate (compiled mirror of the spec)."""
    return kind == bs.KIND_RA_BSC or kind == bs.KIND_RAS_BSC


@kernel(inline=True)
def uses_specific_force(kind):
    """Whether controller ``kind`` reads the accelerometer and the delivered input (``imu``)."""
    return kind == KIND_INDI


@kernel(inline=True)
def controller_compute(kind, y, rates, xh, ref, imu, cs, gp, cvp, umax, opts, dt, aux):
    """First half of a period for controller ``kind``: the commanded input into
    ``aux[AUX_U:AUX_U+4]`` (every controller writes it there, and its desired attitude at
    ``AUX_X4BAR``). ``y``: measured ``[P, Theta]`` (6); ``rates``: ``[P', Theta']`` (6);
    ``xh``: the ESO estimate; ``ref``: the reference (``REF_*``); ``imu``: layout ``IMU_*``."""
    if kind <= bs.KIND_RAS_BSC:
        bs.controller_compute(kind, y, rates, xh, ref, cs, gp, cvp, umax, opts, dt, aux)
    elif kind == KIND_SE3:
        se3.se3_compute(y, rates, ref, cs, gp, cvp, dt, aux)
    elif kind == KIND_PID:
        pid.pid_compute(y, rates, ref, cs, gp, cvp, umax, aux)
    elif kind == KIND_ADRC:
        adrc.adrc_compute(y, ref, cs, gp, cvp, umax, aux)
    else:
        indi.indi_compute(y, rates, ref, imu, cs, gp, cvp, umax, dt, aux)


@kernel(inline=True)
def controller_commit(kind, y, u_app, cs, gp, cvp, opts, dt, aux):
    """Second half of a period for controller ``kind``: its state advances with ``u_app``."""
    if kind <= bs.KIND_RAS_BSC:
        bs.controller_commit(kind, y, u_app, cs, gp, cvp, opts, dt, aux)
    elif kind == KIND_SE3:
        se3.se3_commit(u_app, cs, gp, aux, dt)
    elif kind == KIND_PID:
        pid.pid_commit(u_app, cs, gp, aux, dt)
    elif kind == KIND_ADRC:
        adrc.adrc_commit(u_app, cs, gp, cvp, aux, dt)
    else:
        indi.indi_commit(cs, aux)


@kernel(inline=True)
def diagnostics_into(kind, cs, diag, before_commit):
    """The declared diagnostics of controller ``kind`` into ``diag`` (12): called before its
    commit (signals of the period's start, e.g. zeta) and after it (e.g. the deficits)."""
    if kind <= bs.KIND_RAS_BSC:
        if before_commit:
            for i in range(3):
                diag[6 + i] = cs[bs.CS_ZETA1 + i]
                diag[9 + i] = cs[bs.CS_ZETA2 + i]
        else:
            for i in range(3):
                diag[i] = cs[bs.CS_DF + i]
                diag[3 + i] = cs[bs.CS_DU2 + i]
    elif kind == KIND_SE3:
        if not before_commit:
            for i in range(3):
                diag[i] = cs[se3.CS_EI + i]
                diag[3 + i] = cs[se3.CS_EIR + i]
    elif kind == KIND_PID:
        if not before_commit:
            for i in range(3):
                diag[i] = cs[pid.CS_VI + i]
                diag[3 + i] = cs[pid.CS_WI + i]
    elif kind == KIND_ADRC:
        if not before_commit:
            for c in range(6):
                diag[c] = cs[adrc.CS_Z + 3 * c + 2]
    elif kind == KIND_INDI:
        if not before_commit:
            for i in range(3):
                diag[i] = cs[indi.CS_FEXT + i]
                diag[3 + i] = cs[indi.CS_DW + i]


# The compiled mirrors above must say what the specs say.
assert all(uses_estimate.py_func(c.kind) == c.uses_estimate for c in CONTROLLERS)
assert all(uses_specific_force.py_func(c.kind) == ("specific_force" in c.measurements)
           for c in CONTROLLERS)
