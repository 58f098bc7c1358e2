"""Gains files: one controller's gains (and its ESO bandwidths) as TOML, as ``quadtrack tune``
writes them and ``run``, ``campaign``, ``bench`` (``--gains FILE``) and
:class:`~quadtrack.FlightController` (``gains=FILE``) read them.

The tables are those of a scenario file, so a gains file is also a valid overlay of one::

    [tuned]                       # what produced them (free-form, kept, not interpreted)
    controller = "PID"
    certificate = "hover margins ..."

    [controller_gains.PID]        # SE3, PID, ADRC, INDI
    kp = [0.27, 0.27, 0.16]
    ...

For RAS-BSC and its ablations the gains are ``[gains]`` (and ``[eso]`` for the two that fly on the
ESO). These tables are shared by the three backstepping controllers of a scenario: a RAS-BSC
file applied to a campaign that also flies RA-BSC sets RA-BSC's gains too.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from quadtrack._config import build, to_dict, toml_table
from quadtrack.control.gains import BacksteppingGains, ESOParams
from quadtrack.control.registry import CONTROLLER_NAMES, controller_spec
from quadtrack.errors import InputError

__all__ = ["TunedGains", "load_gains_file", "write_gains_file"]


@dataclass(frozen=True)
class TunedGains:
    """One controller's gains as a file holds them.

    Attributes
    ----------
    controller : str
    gains : dataclass
        The controller's gains class (:class:`BacksteppingGains`, :class:`SE3Gains`, ...).
    eso : ESOParams or None
        For the ESO-based controllers.
    meta : dict
        The ``[tuned]`` table.
    """

    controller: str
    gains: Any
    eso: ESOParams | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def overrides(self) -> dict[str, Any]:
        """The scenario overrides (dotted keys) that fly these gains."""
        out: dict[str, Any] = {}
        table = ("gains" if isinstance(self.gains, BacksteppingGains)
                 else f"controller_gains.{self.controller}")
        for k, v in to_dict(self.gains).items():
            out[f"{table}.{k}"] = v
        if self.eso is not None:
            for k, v in to_dict(self.eso).items():
                out[f"eso.{k}"] = v
        return out

    def toml(self) -> str:
        """The file's text."""
        out = [f"# quadtrack gains for {self.controller}"]
        if self.meta:
            out += ["", "[tuned]"]
            toml_table({"controller": self.controller, **self.meta}, "tuned.", out)
        data: dict[str, Any] = {}
        if isinstance(self.gains, BacksteppingGains):
            data["gains"] = to_dict(self.gains)
        else:
            data["controller_gains"] = {self.controller: to_dict(self.gains)}
        if self.eso is not None:
            data["eso"] = to_dict(self.eso)
        toml_table(data, "", out)
        return "\n".join(out) + "\n"


def write_gains_file(path: str | Path, tuned: TunedGains) -> Path:
    """Write ``tuned`` to ``path`` (atomically, never through a link)."""
    from quadtrack._files import write_atomic

    text = tuned.toml()
    return write_atomic(Path(path), lambda p: p.write_text(text))


def load_gains_file(path: str | Path, controller: str | None = None, *,
                    field: str = "--gains") -> TunedGains:
    """Read a gains file; ``controller`` (optional) must be the one it is for. ``field``: what
    errors name as the source of the path (the CLI's ``--gains``; ``gains`` from the Python
    API).

    Raises
    ------
    InputError
        One line naming the file's key or value at fault.
    """
    path = Path(path)
    where = f"{field} {path}"
    from quadtrack._toml import read_toml

    data = read_toml(path, field)
    meta = data.pop("tuned", {}) or {}
    if not isinstance(meta, Mapping):
        raise InputError(f"{where}: tuned", meta, "must be a table")
    meta = dict(meta)
    for key in data:
        if key not in ("gains", "eso", "controller_gains"):
            raise InputError(f"{where}: {key}", data[key],
                             "unknown table; a gains file has [tuned], [gains], [eso] or "
                             "[controller_gains.NAME]")
    named = meta.pop("controller", None)
    cg = data.get("controller_gains", {})
    if not isinstance(cg, Mapping) or len(cg) > 1:
        raise InputError(f"{where}: controller_gains", list(cg) if isinstance(cg, Mapping)
                         else cg, "must hold one controller's table")
    if cg and "gains" in data:
        raise InputError(where, "[gains] and [controller_gains]",
                         "a gains file is for one controller")
    if cg:
        (name, table), = cg.items()
        inferred = name
    elif "gains" in data:
        table, inferred = data["gains"], named or "RAS-BSC"
    else:
        raise InputError(where, "no gains", "has neither [gains] nor [controller_gains.NAME]")
    if inferred not in CONTROLLER_NAMES:
        raise InputError(f"{where}: controller", inferred,
                         "is not a controller: " + ", ".join(CONTROLLER_NAMES))
    if named is not None and named != inferred:
        raise InputError(f"{where}: tuned.controller", named,
                         f"does not match the file's gains table ({inferred})")
    if controller is not None and controller != inferred:
        raise InputError(field, str(path), f"holds {inferred}'s gains, not {controller}'s")
    spec = controller_spec(inferred)
    prefix = "gains" if spec.gains is BacksteppingGains else f"controller_gains.{inferred}"
    try:
        gains = build(spec.gains, table, prefix)
        eso = build(ESOParams, data["eso"], "eso") if "eso" in data else None
    except InputError as err:
        raise err.from_source(str(path)) from None
    return TunedGains(inferred, gains, eso, meta)
