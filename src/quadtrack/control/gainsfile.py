"""Gains files: one controller's gains (and its ESO bandwidths) as TOML, as ``quadtrack tune``
writes them and ``run``, ``campaign``, ``bench`` (``--gains FILE``) and
:class:`~quadtrack.FlightController` (``gains=FILE``) read them.

The tables are those of a scenario file, so a gains file is also a valid overlay of one::

    [tuned]                       # what produced them (free-form, kept, not interpreted)
    controller = "PID"
    certificate = "hover margins ..."

    [controller_gains.PID]        # every controller has its own table
    kp = [0.27, 0.27, 0.16]
    ...

For the controllers that fly on the ESO its bandwidths follow in ``[controller_gains.NAME.eso]``
(``[controller_gains.RAS-BSC.eso]``). Each file sets one controller's table only, so any two
files (a tuned RAS-BSC and a tuned RA-BSC, say) fly together. A file in the paper's tables,
``[gains]`` and ``[eso]`` (what RAS-BSC, RA-BSC and BSC share when they have no table of their
own), is read as the gains of ``[tuned].controller`` (RAS-BSC if it names none).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from quadtrack._config import build, to_dict, toml_table
from quadtrack.control.gains import ESOParams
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
        """The scenario overrides (dotted keys) that fly these gains: the controller's own
        ``controller_gains.NAME`` table, whole."""
        return {f"controller_gains.{self.controller}": self._table()}

    def _table(self) -> dict[str, Any]:
        table = {k: v for k, v in to_dict(self.gains).items() if v is not None}
        if self.eso is not None:
            table["eso"] = to_dict(self.eso)
        return table

    def toml(self) -> str:
        """The file's text."""
        out = [f"# quadtrack gains for {self.controller}"]
        if self.meta:
            out += ["", "[tuned]"]
            toml_table({"controller": self.controller, **self.meta}, "tuned.", out)
        toml_table({"controller_gains": {self.controller: self._table()}}, "", out)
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
    if cg and ("gains" in data or "eso" in data):
        raise InputError(where, "[gains] and [controller_gains]",
                         "a gains file is for one controller: its [controller_gains.NAME] "
                         "table (or the paper's [gains] and [eso])")
    if cg:
        (inferred, table), = cg.items()
        prefix = f"controller_gains.{inferred}"
    elif "gains" in data:
        table, inferred, prefix = data["gains"], named or "RAS-BSC", "gains"
    else:
        raise InputError(where, "no gains", "has neither [controller_gains.NAME] nor [gains]")
    if inferred not in CONTROLLER_NAMES:
        raise InputError(f"{where}: controller", inferred,
                         "is not a controller: " + ", ".join(CONTROLLER_NAMES))
    if named is not None and named != inferred:
        raise InputError(f"{where}: tuned.controller", named,
                         f"does not match the file's gains table ({inferred})")
    if controller is not None and controller != inferred:
        raise InputError(field, str(path), f"holds {inferred}'s gains, not {controller}'s")
    spec = controller_spec(inferred)
    if spec.paper_tables is False and prefix == "gains":
        raise InputError(f"{where}: gains", inferred, "[gains] is the paper's law's table; "
                         f"{inferred}'s is [controller_gains.{inferred}]")
    try:
        gains = build(spec.gains, table, prefix)
        eso = build(ESOParams, data["eso"], "eso") if "eso" in data else None
    except InputError as err:
        raise err.from_source(str(path)) from None
    own = getattr(gains, "eso", None)
    if own is not None:  # the ESO rides beside the gains, as FlightController takes them
        gains, eso = gains.replace(eso=None), own
    return TunedGains(inferred, gains, eso, meta)
