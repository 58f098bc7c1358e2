"""The result of one closed-loop run: one object, time series plus what produced them."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from quadtrack.sim.layout import COLUMNS, UNITS

if TYPE_CHECKING:
    import pandas as pd

    from quadtrack.scenario.paper import Scenario

__all__ = ["SimResult"]

@dataclass(frozen=True, eq=False)
class SimResult:
    """Time series of one run and what produced them.

    Attributes
    ----------
    controller : str
        ``"RAS-BSC"``, ``"RA-BSC"`` or ``"BSC"``.
    scenario : Scenario
        The scenario that was flown.
    data : ndarray, shape (n_rows, len(COLUMNS))
        One row per recorded control instant; column names in :attr:`columns`.
    status : str
        ``"ok"`` or why the run stopped early (``"diverged"``, ``"nonfinite_command"``).
    message : str
        Human-readable status.
    periods : int
        Control periods completed.
    wall_time_s : float
        Wall-clock time of the compiled loop.
    final_state : ndarray or None
        The plant state at the end of the run (12 entries for the paper's plant, 17 for the
        rigid body: ``[P, P', q, omega, Omega]``).
    columns : tuple of str
        Names of the columns of ``data``: :data:`quadtrack.sim.COLUMNS`, with the diagnostic
        block named by the controller's declared diagnostics (``quadtrack controllers``).
    streamed_metrics : dict or None
        The metrics folded inside the loop at every control instant (the same definitions as
        :func:`quadtrack.run_metrics`); what ``run_metrics`` returns when the trace is thinned
        (``simulation.record_every > 1``).
    units : dict or None
        Unit of every column (default :data:`quadtrack.sim.UNITS`).
    """

    controller: str
    scenario: Scenario
    data: np.ndarray
    status: str
    message: str
    periods: int
    wall_time_s: float = 0.0
    final_state: np.ndarray | None = None
    columns: tuple[str, ...] = field(default=COLUMNS)
    streamed_metrics: dict | None = field(default=None, repr=False, compare=False)
    units: dict | None = field(default=None, repr=False, compare=False)

    def __getitem__(self, name: str) -> np.ndarray:
        """Column ``name`` as a 1-D array (a view)."""
        try:
            return self.data[:, self.columns.index(name)]
        except ValueError:
            raise KeyError(f"no column {name!r}; columns are {', '.join(self.columns)}") from None

    @property
    def t(self) -> np.ndarray:
        """Time [s]."""
        return self["t"]

    @property
    def ok(self) -> bool:
        """Whether the run reached its end."""
        return self.status == "ok"

    @property
    def t_end(self) -> float:
        """Time of the last recorded row [s]."""
        return float(self.data[-1, 0]) if len(self.data) else 0.0

    def position_error(self) -> np.ndarray:
        """``e1 = P - P_d`` [m], shape ``(n, 3)``."""
        return np.stack([self[c] - self[c + "_ref"] for c in ("x", "y", "z")], axis=1)

    def heading_error(self) -> np.ndarray:
        """``psi - psi_d`` wrapped to ``[-pi, pi)`` [rad]."""
        e = self["psi"] - self["psi_ref"]
        return (e + np.pi) % (2 * np.pi) - np.pi

    def inputs(self, which: str = "applied") -> np.ndarray:
        """``(n, 4)`` inputs ``u1..u4`` [N]: ``"applied"`` or ``"commanded"``."""
        suffix = "" if which == "applied" else "_cmd"
        return np.stack([self[f"u{i}{suffix}"] for i in range(1, 5)], axis=1)

    def to_pandas(self) -> pd.DataFrame:
        """All columns as a DataFrame indexed by ``t``; units in ``df.attrs["units"]``."""
        import pandas as pd

        df = pd.DataFrame(self.data, columns=list(self.columns))
        df = df.set_index("t")
        df.attrs["controller"] = self.controller
        df.attrs["status"] = self.status
        units = self.units or UNITS
        df.attrs["units"] = {c: units.get(c, "") for c in self.columns}
        return df

    def save(self, path: str | Path, format: str | None = None) -> Path:
        """Write the time series to ``path`` as Parquet or CSV (by suffix or ``format``)."""
        path = Path(path)
        fmt = format or path.suffix.lstrip(".") or "parquet"
        if fmt not in ("parquet", "csv"):
            raise ValueError(f"format must be 'parquet' or 'csv', got {fmt!r}")
        df = self.to_pandas().reset_index()
        df.insert(0, "controller", self.controller)
        from quadtrack._files import write_atomic  # whole or not at all, never a link

        if fmt == "parquet":
            return write_atomic(path, lambda p: df.to_parquet(p, index=False))
        return write_atomic(path, lambda p: df.to_csv(p, index=False))

    def plot(self):
        """Overview figure (matplotlib): position against reference, attitude, inputs.

        Returns the :class:`matplotlib.figure.Figure`.
        """
        import matplotlib.pyplot as plt

        from quadtrack.plotting.style import RC

        with plt.rc_context(RC):
            fig, axes = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True)
            for ax_name, color in zip("xyz", ("#0072B2", "#D55E00", "#009E73"), strict=True):
                axes[0].plot(self.t, self[ax_name], color=color, lw=1.3, label=ax_name)
                axes[0].plot(self.t, self[f"{ax_name}_ref"], color=color, lw=0.9, ls="--")
            axes[0].set_ylabel("position [m] (dashed: reference)")
            for name in ("phi", "theta", "psi"):
                axes[1].plot(self.t, np.degrees(self[name]), lw=1.1, label=name)
            axes[1].set_ylabel("attitude [deg]")
            for k in range(1, 5):
                axes[2].plot(self.t, self[f"u{k}"], lw=1.0, label=f"u{k} applied")
            axes[2].set_ylabel("input [N]")
            axes[2].set_xlabel("t [s]")
            for a in axes:
                a.legend(loc="upper right", ncol=4)
            axes[0].set_title(f"{self.controller} on '{self.scenario.name}' ({self.status})",
                              loc="left")
            fig.tight_layout()
        return fig

    def summary(self) -> dict[str, Any]:
        """Status and size, for reports."""
        return {"controller": self.controller, "status": self.status, "message": self.message,
                "periods": self.periods, "t_end": self.t_end, "rows": len(self.data)}

    def __repr__(self) -> str:
        return (f"SimResult(controller={self.controller!r}, status={self.status!r}, "
                f"rows={len(self.data)}, t_end={self.t_end:g})")

