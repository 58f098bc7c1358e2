"""Minimum-snap trajectories through waypoints (Mellinger & Kumar, ICRA 2011).

Per axis, a piecewise polynomial of degree 7 per segment minimises the integral of the squared snap
subject to: passing every waypoint at its time, starting and ending at rest (velocity,
acceleration and jerk zero), and continuity of derivatives 1-4 (up to snap) at interior waypoints.
With the segment times fixed this is an equality-constrained quadratic programme, solved exactly
through its KKT system, which is sparse and banded (SuperLU; the cost grows linearly with the
number of waypoints, see ``benchmarks/bench_min_snap.py``); at the optimum derivatives 5 and 6 are
continuous too. Each segment uses
the normalised time ``tau = (t - t_i)/T_i`` in ``[0, 1]`` for conditioning. Derivatives for the
feed-forward terms are analytic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from quadtrack import _validate as v
from quadtrack.errors import InputError
from quadtrack.reference.trajectory import (
    REF_PIECEWISE,
    RP_NSEG,
    RP_PSI0,
    RP_PSIRATE,
    RP_TIMES,
    ReferenceSample,
)

__all__ = ["MinSnapTrajectory", "min_snap_coefficients"]

DEG = 7
NC = DEG + 1


def _deriv_row(n: int, tau: float) -> np.ndarray:
    """Row r with r @ a = d^n/dtau^n of sum a_j tau^j at tau."""
    r = np.zeros(NC)
    for j in range(n, NC):
        r[j] = math.factorial(j) / math.factorial(j - n) * tau ** (j - n)
    return r


def _snap_cost(T: float) -> np.ndarray:
    """Q with a' Q a = integral over t of (d^4 p/dt^4)^2 for one segment of length T."""
    Q = np.zeros((NC, NC))
    for i in range(4, NC):
        for j in range(4, NC):
            ci = math.factorial(i) / math.factorial(i - 4)
            cj = math.factorial(j) / math.factorial(j - 4)
            Q[i, j] = ci * cj / (i + j - 7)
    return Q / T**7


def min_snap_qp(points: np.ndarray, durations: np.ndarray):
    """The quadratic programme of one axis: minimise ``c' H c / 2`` subject to ``A c = b``.

    ``H`` is block-diagonal (one 8x8 block per segment) and each constraint touches one or two
    neighbouring segments, so both are returned sparse (CSR); memory and the cost of a solve grow
    linearly with the number of segments.

    Parameters
    ----------
    points : ndarray, shape (n_seg + 1,)
        Waypoint coordinates of this axis.
    durations : ndarray, shape (n_seg,)
        Segment durations [s].

    Returns
    -------
    (H, A, b)
    """
    from scipy import sparse

    T = np.asarray(durations, dtype=float)
    pts = np.asarray(points, dtype=float)
    n = len(T)
    N = n * NC
    Q1 = 2.0 * _snap_cost(1.0)
    H = sparse.block_diag([Q1 / t**7 for t in T], format="csr")
    rows: list[int] = []
    cols: list[int] = []
    vals: list[float] = []
    rhs: list[float] = []

    def put(seg: int, coeffs: np.ndarray, row: int) -> None:
        nz = np.flatnonzero(coeffs)
        rows.extend([row] * len(nz))
        cols.extend((seg * NC + nz).tolist())
        vals.extend(coeffs[nz].tolist())

    r0, r1 = _deriv_row(0, 0.0), _deriv_row(0, 1.0)
    d0 = {d: _deriv_row(d, 0.0) for d in range(1, 5)}
    d1 = {d: _deriv_row(d, 1.0) for d in range(1, 5)}
    k = 0
    for s in range(n):  # each segment passes its two waypoints
        put(s, r0, k)
        rhs.append(pts[s])
        put(s, r1, k + 1)
        rhs.append(pts[s + 1])
        k += 2
    for d in (1, 2, 3):  # rest to rest
        put(0, d0[d] / T[0] ** d, k)
        put(n - 1, d1[d] / T[-1] ** d, k + 1)
        rhs += [0.0, 0.0]
        k += 2
    for s in range(n - 1):  # continuity of derivatives 1..4; optimality makes 5 and 6 continuous
        for d in range(1, 5):
            put(s, d1[d] / T[s] ** d, k)
            put(s + 1, -d0[d] / T[s + 1] ** d, k)
            rhs.append(0.0)
            k += 1
    A = sparse.csr_matrix((vals, (rows, cols)), shape=(k, N))
    return H, A, np.array(rhs)


def _kkt(H, A):
    """The sparse KKT matrix ``[[H, A'], [A, 0]]``, factorised (SuperLU, COLAMD ordering)."""
    from scipy import sparse
    from scipy.sparse.linalg import splu

    K = sparse.bmat([[H, A.T], [A, None]], format="csc")
    return splu(K)


def min_snap_coefficients(points: np.ndarray, durations: np.ndarray) -> np.ndarray:
    """Coefficients ``(n_seg, 8)`` (ascending powers of tau) of one axis.

    Parameters
    ----------
    points : ndarray, shape (n_seg + 1,)
        Waypoint coordinates of this axis.
    durations : ndarray, shape (n_seg,)
        Segment durations [s].
    """
    return _solve_axes(np.asarray(points, dtype=float)[:, None], durations)[:, 0, :]


def _solve_axes(points: np.ndarray, durations: np.ndarray) -> np.ndarray:
    """Coefficients ``(n_seg, n_axes, 8)`` for ``points`` of shape ``(n_seg + 1, n_axes)``: the
    KKT matrix depends on the durations only, so it is factorised once for every axis."""
    n = len(durations)
    H, A, b0 = min_snap_qp(points[:, 0], durations)
    lu = _kkt(H, A)
    N = H.shape[0]
    out = np.empty((n, points.shape[1], NC))
    for ax in range(points.shape[1]):
        b = b0.copy()
        b[0:2 * n:2] = points[:-1, ax]  # the waypoint rows come first
        b[1:2 * n:2] = points[1:, ax]
        sol = lu.solve(np.concatenate([np.zeros(N), b]))
        out[:, ax, :] = sol[:N].reshape(n, NC)
    return out


#: The most waypoints a minimum-snap trajectory takes (its KKT solve is sparse;
#: ``benchmarks/bench_min_snap.py`` times it).
MAX_WAYPOINTS = 100_000


@dataclass(frozen=True, kw_only=True)
class MinSnapTrajectory:
    """Minimum-snap flight through ``waypoints``, at rest at both ends.

    Parameters
    ----------
    waypoints : tuple of (x, y, z)
        At least two points [m]; the first is reached at ``start_time``.
    speed : float
        Average speed used to set segment durations from their lengths [m/s] (ignored when
        ``durations`` is given).
    durations : tuple of float, optional
        Segment durations [s], one per segment.
    start_time : float
        When the trajectory leaves the first waypoint [s]; before it the reference holds there.
    heading : float
        Constant ``psi_d`` [rad].
    """

    waypoints: tuple[tuple[float, float, float], ...]
    speed: float = 1.0
    durations: tuple[float, ...] | None = None
    start_time: float = 0.0
    heading: float = 0.0

    def __post_init__(self) -> None:
        wps = self.waypoints
        if not isinstance(wps, list | tuple | np.ndarray) or len(wps) < 2:
            raise InputError("waypoints", wps, "must list at least two [x, y, z] points")
        if len(wps) > MAX_WAYPOINTS:
            raise InputError("waypoints", f"{len(wps)} points", f"must list at most "
                             f"{MAX_WAYPOINTS}")
        pts = tuple(v.vector(f"waypoints[{i}]", p, 3) for i, p in enumerate(wps))
        for i, p in enumerate(pts):
            if max(abs(c) for c in p) > 1e6:
                raise InputError(f"waypoints[{i}]", list(p), "must lie within 1e6 m of the "
                                 "origin")
        object.__setattr__(self, "waypoints", pts)
        object.__setattr__(self, "speed", v.positive("speed", self.speed))
        object.__setattr__(self, "start_time", v.nonnegative("start_time", self.start_time))
        object.__setattr__(self, "heading", v.real("heading", self.heading))
        if self.durations is not None:
            d = v.vector("durations", self.durations, len(pts) - 1, v.positive)
        else:
            P = np.array(pts)
            seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
            if np.any(seg <= 0):
                raise InputError("waypoints", [list(p) for p in pts],
                                 "consecutive waypoints must differ")
            # Rest-to-rest segments at the ends need more time than cruise: x1.5 there.
            d = seg / self.speed
            d[0] *= 1.5
            d[-1] *= 1.5
            d = tuple(float(x) for x in d)
        for i, x in enumerate(d):  # a segment's polynomial scales with powers of its duration
            if not 1e-3 <= x <= 1e7:
                raise InputError(f"durations[{i}]", x, "must be between 1e-3 and 1e7 s (a "
                                 "segment that short or long has no finite polynomial)")
        object.__setattr__(self, "durations", d)

    @cached_property
    def coefficients(self) -> np.ndarray:
        """``(n_seg, 3, 8)`` polynomial coefficients in the normalised segment time."""
        return _solve_axes(np.array(self.waypoints), np.array(self.durations))

    @property
    def times(self) -> np.ndarray:
        """Waypoint times [s]."""
        return self.start_time + np.concatenate([[0.0], np.cumsum(self.durations)])

    @property
    def duration(self) -> float:
        """Time at the last waypoint [s]."""
        return float(self.times[-1])

    def pack(self) -> np.ndarray:
        """Flat float64 array read by the compiled reference (piecewise layout)."""
        n = len(self.durations)
        a = np.zeros(RP_TIMES + n + 1 + n * 3 * NC)
        a[0] = REF_PIECEWISE
        a[RP_NSEG] = n
        a[RP_PSI0] = self.heading
        a[RP_PSIRATE] = 0.0
        a[RP_TIMES:RP_TIMES + n + 1] = self.times
        a[RP_TIMES + n + 1:] = self.coefficients.ravel()
        return a

    def __call__(self, t) -> ReferenceSample:
        """Position, velocity, acceleration, jerk ``(..., 3)`` and heading at time(s) ``t``."""
        t = np.asarray(t, dtype=float)
        times = self.times
        seg = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(self.durations) - 1)
        T = np.asarray(self.durations)[seg]
        tau = np.clip((t - times[seg]) / T, 0.0, 1.0)
        C = self.coefficients[seg]  # (..., 3, 8)
        powers = np.arange(NC)
        tt = tau[..., None, None]
        pos = np.sum(C * tt**powers, axis=-1)
        vel = np.sum(C[..., 1:] * powers[1:] * tt ** (powers[1:] - 1), axis=-1) / T[..., None]
        acc = np.sum(C[..., 2:] * (powers[2:] * (powers[2:] - 1)) * tt ** (powers[2:] - 2),
                     axis=-1) / T[..., None] ** 2
        p3 = powers[3:]
        jerk = np.sum(C[..., 3:] * (p3 * (p3 - 1) * (p3 - 2)) * tt ** (p3 - 3),
                      axis=-1) / T[..., None] ** 3
        moving = ((t > times[0]) & (t < times[-1]))[..., None]
        return ReferenceSample({"position": pos, "velocity": np.where(moving, vel, 0.0),
                                "acceleration": np.where(moving, acc, 0.0),
                                "jerk": np.where(moving, jerk, 0.0),
                                "heading": np.full(t.shape, self.heading)})
