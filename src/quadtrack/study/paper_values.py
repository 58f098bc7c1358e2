"""The paper's reported numbers (Tables 3 and 4), keyed like quadtrack's metrics.

Table 3 (convergence time, first stage, s). The text of Section 6.2 gives 20 s for RA-BSC in y
where Table 3 prints 24 s; the table's value is used. The text also writes the heading times with a
degree sign (a misprint: they are times).

Table 4 (peak-to-peak oscillation, second stage): metres for x, y, z and degrees for heading.
"""

from __future__ import annotations

PAPER_TABLE3: dict[str, dict[str, float]] = {
    "BSC": {"x": 9.0, "y": 14.0, "z": 23.0, "heading": 6.0},
    "RA-BSC": {"x": 15.0, "y": 24.0, "z": 35.0, "heading": 9.0},
    "RAS-BSC": {"x": 9.0, "y": 19.0, "z": 28.0, "heading": 6.0},
}

PAPER_TABLE4: dict[str, dict[str, float]] = {
    "BSC": {"x_m": 2.9, "y_m": 4.5, "z_m": 0.7, "heading_deg": 26.0},
    "RA-BSC": {"x_m": 0.6, "y_m": 0.7, "z_m": 0.05, "heading_deg": 2.4},
    "RAS-BSC": {"x_m": 0.6, "y_m": 0.55, "z_m": 0.05, "heading_deg": 0.8},
}


def paper_metrics() -> dict[str, dict[str, dict[str, float]]]:
    """The paper's values in the shape of ``metrics.json`` (``convergence_time_s``,
    ``peak_to_peak``)."""
    return {c: {"convergence_time_s": dict(PAPER_TABLE3[c]), "peak_to_peak": dict(PAPER_TABLE4[c])}
            for c in PAPER_TABLE3}
