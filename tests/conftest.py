"""Shared fixtures: the paper study is flown once per session and reused."""

from __future__ import annotations

import functools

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
