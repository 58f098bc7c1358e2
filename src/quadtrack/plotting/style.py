"""One look for every figure: colour-blind-safe colours, light grids, stage shading."""

from __future__ import annotations

COLORS = {
    "BSC": "#8c8c8c",  # grey: the non-robust baseline
    "RA-BSC": "#0072B2",  # blue
    "RAS-BSC": "#D55E00",  # vermillion: the paper's controller
    "reference": "#000000",
}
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
