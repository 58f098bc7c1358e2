"""One look for every figure: colour-blind-safe colours, light grids, stage shading."""

from __future__ import annotations


class _Colors(dict):
    """Colour per controller; controllers without a fixed one get the next colour-blind-safe
    (Okabe-Ito) colour in registry order, so every registered controller has its own."""

    _PALETTE = ("#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#F0E442", "#332288", "#882255")

    def get(self, key, default=None):
        if key in self:
            return self[key]
        if isinstance(key, str) and (" [" in key or " (" in key):  # a variant: its law's colour
            return self.get(key.split(" [")[0].split(" (")[0], default)
        from quadtrack.control.registry import CONTROLLER_NAMES

        others = [n for n in CONTROLLER_NAMES if n not in self]
        if key in others:
            return self._PALETTE[others.index(key) % len(self._PALETTE)]
        return default if default is not None else "#777777"


COLORS = _Colors({
    "BSC": "#8c8c8c",  # grey: the non-robust baseline
    "RA-BSC": "#0072B2",  # blue
    "RAS-BSC": "#D55E00",  # vermillion: the paper's controller
    "reference": "#000000",
})
def is_variant(name: str) -> bool:
    """A controller flown with other gains (``"PID [tuned-PID]"``, ``"PID (tuned)"``): drawn
    dashed in its law's colour."""
    return " [" in name or name.endswith(" (tuned)")


LINEWIDTH = {"BSC": 1.1, "RA-BSC": 1.3, "RAS-BSC": 1.5}
ORDER = ("BSC", "RA-BSC", "RAS-BSC")

RC = {
    "figure.dpi": 110,
    "savefig.dpi": 110,
    "font.size": 9.5,
    "axes.titlesize": 10.5,
    "axes.titleweight": "bold",
    "axes.labelsize": 9.5,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "grid.color": "#dddddd",
    "grid.linewidth": 0.6,
    "legend.frameon": False,
    "legend.fontsize": 8.5,
    "path.simplify": True,
    "path.simplify_threshold": 0.5,
    "agg.path.chunksize": 20000,
}
