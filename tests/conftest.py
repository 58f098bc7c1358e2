"""Shared fixtures: the paper study is flown once per session and reused; a reference with
analytic derivatives."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

import quadtrack as q


@functools.cache
def paper_run(controller: str, preset: str = "matched") -> q.SimResult:
    """One full 150 s run of the paper scenario (cached for the session)."""
    return q.simulate(q.paper_scenario(preset), controller)


@pytest.fixture(scope="session")
def matched_runs() -> dict[str, q.SimResult]:
    return {c: paper_run(c) for c in ("BSC", "RA-BSC", "RAS-BSC")}


@pytest.fixture(scope="session")
def literal_runs() -> dict[str, q.SimResult]:
    return {c: paper_run(c, "literal") for c in ("BSC", "RA-BSC", "RAS-BSC")}


def _helix(t: float) -> np.ndarray:
    """A helix with a turning heading at time ``t``, derivatives analytic (``REF_*`` layout)."""
    from quadtrack.reference.trajectory import (
        REF_A,
        REF_J,
        REF_P,
        REF_PSI,
        REF_PSIDOT,
        REF_SIZE,
        REF_V,
    )

    ref = np.zeros(REF_SIZE)
    w1, w2 = 0.7, 0.5
    ref[REF_P:REF_P + 3] = (3 * math.sin(w1 * t), 2 * math.cos(w2 * t), 0.3 * t)
    ref[REF_V:REF_V + 3] = (3 * w1 * math.cos(w1 * t), -2 * w2 * math.sin(w2 * t), 0.3)
    ref[REF_A:REF_A + 3] = (-3 * w1**2 * math.sin(w1 * t), -2 * w2**2 * math.cos(w2 * t), 0.0)
    ref[REF_J:REF_J + 3] = (-3 * w1**3 * math.cos(w1 * t), 2 * w2**3 * math.sin(w2 * t), 0.0)
    ref[REF_PSI] = 0.4 * math.sin(0.3 * t)
    ref[REF_PSIDOT] = 0.12 * math.cos(0.3 * t)
    return ref


@pytest.fixture
def helix_reference():
    """``t -> reference array`` of a helix with a turning heading (analytic derivatives up to
    the jerk and the heading rate)."""
    return _helix
