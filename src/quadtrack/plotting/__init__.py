"""Figures (matplotlib, imported lazily)."""

from quadtrack.plotting.figures import FIGURES, paper_figures

__all__ = ["FIGURES", "paper_figures"]
