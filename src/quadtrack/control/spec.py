"""What a controller module declares about itself: :class:`ControllerSpec`, and the I/O block.

A controller is one module of :mod:`quadtrack.control` (its law's kernels, its gains, its state
layout, its tuning space) that exports ``SPECS``, a tuple of :class:`ControllerSpec` (one per
controller it flies; the backstepping module flies three). The registry
(:mod:`quadtrack.control.registry`) lists the modules; the compiled dispatch
(:mod:`quadtrack.control._dispatch`) is generated from their specs by
``python -m quadtrack.control.dispatchgen``.

The I/O block
-------------
Every controller's per-period outputs start with the block the engine reads, owned by the
registry: the commanded ``u1..u4`` [N] at ``io[IO_U:IO_U+4]`` and the desired attitude
``[phi_d, theta_d, psi_d]`` [rad] at ``io[IO_ATT:IO_ATT+3]``. The controller's own state ``cs``
and its own per-period scratch ``aux`` each start at 0 and have the sizes its spec states.
"""

from __future__ import annotations

import ast
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["ARGUMENTS", "IMU_F", "IMU_SIZE", "IMU_U", "IO_ATT", "IO_SIZE", "IO_U", "MEASUREMENTS",
           "ControllerSpec"]

IO_U = 0  # commanded [u1, u2, u3, u4] (4)
IO_ATT = 4  # desired attitude [phi_d, theta_d, psi_d] (3)
IO_SIZE = 7
# The measurement block ``imu`` the engine fills for the controllers that measure the specific
# force: body specific force [m/s^2] (3) and the input the rotors deliver now, u1..u4 [N] (4).
IMU_F = 0
IMU_U = 3
IMU_SIZE = 7

#: What a controller can ask the sensors for.
MEASUREMENTS = ("position", "attitude", "velocity", "angular_rate", "specific_force",
                "rotor_speeds")
#: The names a spec's kernel calls may pass (the dispatch's arguments): the measured output
#: ``y = [P, Theta]`` (6), the measured rates ``[P', Theta']`` (6), the ESO estimate ``xh``, the
#: reference ``ref``, the accelerometer block ``imu``, the controller's state ``cs``, its packed
#: gains ``gp``, its model of the vehicle ``cvp`` and of the input limits ``umax``, the packed
#: options ``opts``, the period ``dt``, the I/O block ``io``, its own scratch ``aux``, the
#: applied input ``u_app`` (commit only), its kind ``kind``; for diagnostics the recorded block
#: ``diag`` (12) and ``before_commit``.
ARGUMENTS = {"compute": ("kind", "y", "rates", "xh", "ref", "imu", "cs", "gp", "cvp", "umax",
                         "opts", "dt", "io", "aux"),
             "commit": ("kind", "y", "u_app", "cs", "gp", "cvp", "opts", "dt", "io", "aux"),
             "diagnose": ("kind", "cs", "diag", "before_commit")}
CERTIFICATES = ("lyapunov", "hover_margins")


def _pack_plain(gains: Any, control: Any) -> Any:
    return gains.pack()


@dataclass(frozen=True, kw_only=True)
class ControllerSpec:
    """What a controller is, as its module declares it.

    Attributes
    ----------
    name : str
        As reports, scenario files and the command line spell it.
    summary : str
        One line: what it is.
    source : str
        Its primary source (or, for an ablation, what it removes from which law).
    defaults_source : str
        Where its default gains come from.
    measurements : tuple of str
        What it needs from the sensors (:data:`MEASUREMENTS`).
    uses_estimate : bool
        Whether it flies on the paper's ESO estimate (a missing measurement is then replaced by
        the ESO's prediction); ``False``: on the measurements alone.
    navigation : {"ekf", "none"}
        What its source assumes it flies on where the scenario does not say
        (``[estimation] kind = "auto"``): a navigation filter's state estimate, or the
        measurements (and its own observer).
    gains : type
        Its gains dataclass (frozen, with ``pack()``).
    state_size, aux_size : int
        Sizes of its state ``cs`` and of its own per-period scratch ``aux`` (after the I/O
        block).
    compute, commit, diagnose : str
        Its kernels as calls of the module's functions with the dispatch's :data:`ARGUMENTS`,
        e.g. ``"pid_compute(y, rates, ref, cs, gp, cvp, umax, io, aux)"``: the first half of a
        period (the command into ``io``), the second (its state advances with ``u_app``), and
        its diagnostics into ``diag`` (before and after the commit); ``diagnose`` may be ``""``.
    diagnostics : tuple of (name, unit)
        What ``diagnose`` records (at most 12 columns).
    search_space : tuple of Dim
        Its gains' tuning search space (:mod:`quadtrack.control.space`).
    search_fixed : tuple of str
        The gains fields a tuning keeps.
    certificate : {"lyapunov", "hover_margins"} or None
        What a tuning trial must pass: the paper's Theorems 1-2, or gain and phase margins of
        ``hover_loops``; ``None``: not tunable.
    hover_loops : callable, optional
        ``hover_loops(gains, scenario, hover)`` -> dict of python-control transfer functions
        (its loops linearised at hover, keyed ``"rate.rp"``, ``"pos.z"``, ...); ``hover`` is a
        :class:`quadtrack.analysis.margins.Hover` (the Laplace variable, the motor, the
        sensors' delays).
    paper_tables : bool
        Whether its gains default to the scenario's ``[gains]`` and ``[eso]`` (the paper's
        tables, shared by RAS-BSC, RA-BSC and BSC) where ``[controller_gains.NAME]`` gives none
        of its own.
    pack : callable
        ``pack(gains, control)`` -> the packed gains (``control``: the scenario's
        :class:`~quadtrack.control.gains.ControlSettings`); default ``gains.pack()``.
    module : str
        The module that declares it (filled by the registry).
    kind : int
        Its index in the registry (filled by the registry).
    """

    name: str
    summary: str
    source: str
    defaults_source: str
    measurements: tuple[str, ...]
    uses_estimate: bool
    gains: type
    state_size: int
    aux_size: int
    compute: str
    commit: str
    diagnose: str = ""
    diagnostics: tuple[tuple[str, str], ...] = ()
    search_space: tuple = ()
    search_fixed: tuple[str, ...] = ()
    certificate: str | None = None
    hover_loops: Callable | None = None
    paper_tables: bool = False
    navigation: str = "none"
    pack: Callable[[Any, Any], Any] = _pack_plain
    module: str = ""
    kind: int = -1

    def __post_init__(self) -> None:
        bad = [m for m in self.measurements if m not in MEASUREMENTS]
        if bad:
            raise ValueError(f"{self.name}: unknown measurements {bad}; expected {MEASUREMENTS}")
        if self.navigation not in ("ekf", "none"):
            raise ValueError(f"{self.name}: navigation {self.navigation!r} is not 'ekf' or "
                             "'none'")
        if len(self.diagnostics) > 12:
            raise ValueError(f"{self.name}: at most 12 diagnostics")
        if self.certificate not in (None, *CERTIFICATES):
            raise ValueError(f"{self.name}: certificate {self.certificate!r} is not one of "
                             f"{CERTIFICATES}")
        if self.certificate == "hover_margins" and self.hover_loops is None:
            raise ValueError(f"{self.name}: a hover_margins certificate needs hover_loops")
        for role in ("compute", "commit", "diagnose"):
            call = getattr(self, role)
            if call or role != "diagnose":
                kernel_call(call, role, self.name)


def kernel_call(text: str, role: str, name: str = "") -> tuple[str, tuple[str, ...]]:
    """``(function, arguments)`` of a spec's kernel call, checked: a call of one function of
    the module with names from :data:`ARGUMENTS` (or integer constants)."""
    try:
        node = ast.parse(text, mode="eval").body
    except SyntaxError:
        node = None
    if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and not node.keywords):
        raise ValueError(f"{name}: {role} = {text!r} must be a call f(a, b, ...) of a function "
                         "of its module")
    args = []
    for a in node.args:
        if isinstance(a, ast.Name) and a.id in ARGUMENTS[role]:
            args.append(a.id)
        elif isinstance(a, ast.Constant) and isinstance(a.value, int):
            args.append(repr(a.value))
        else:
            raise ValueError(f"{name}: {role} passes {ast.unparse(a)!r}; it may pass "
                             + ", ".join(ARGUMENTS[role]))
    return node.func.id, tuple(args)
