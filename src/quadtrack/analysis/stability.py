"""The stability conditions of Theorems 1 (ESO) and 2 (closed loop), evaluated for given numbers.

Theorem 1. With ``A`` the Hurwitz matrix of the scaled ESO error dynamics (10) and ``P`` the
solution of ``A^T P + P A = -I_18``, the ESO error is ultimately bounded if

    alpha = omega_m - 2 omega1 gamma1 mu2 - 2 omega1 gamma2 mu2 - 2 omega2 gamma5 mu5 > 0,

``omega_m = min(omega1, omega2)``, ``mu_i = ||P delta_i||_2``; then (20) bounds
``limsup ||theta|| <= C = 2 lambda_max(P) beta / (alpha lambda_min(P))`` with
``beta = H1 mu3 + H2 mu6``, and (21) bounds each estimation error.

Theorem 2. The closed loop is ultimately bounded if the 12x12 matrix ``Pi`` of (52) is positive
definite. The paper states it for scalar gains; for the diagonal gains of Table 2 this module uses
the bound that keeps the proof valid: the smallest diagonal entry where a gain multiplies a
negative-definite term (``k1..k6`` on the diagonal of ``Pi1``) and the largest where it multiplies
a cross term (``k2/omega1``, ``k4/omega2^2``, ``k5/omega2`` in ``Pi2``).

Weighted certificate. The proof's Lyapunov function (53) gives every error block unit weight.
With weights, ``V_w = sum_i w_i/2 |z_i|^2 + 1/2 theta^T P theta`` over the blocks ``z = (e1, e2 -
zeta1, zeta1, e4, e5 - zeta2, zeta2)``, the same steps give ``Pi_w``: row ``i`` of ``Pi1``,
``Pi2`` multiplied by ``w_i`` and symmetrised (each cross term of (56) comes from one block's
derivative only). :func:`theorem2_weighted` evaluates it; :func:`best_certificate` finds the
weights and the ``c_j`` with the largest ``lambda_min(W^-1/2 Pi_w W^-1/2)`` (scale-free; the
matrix's sign pattern and block structure reduce it to two one-dimensional searches), so
Theorem 2 can be certified for gains whose unit-weight ``Pi`` is indefinite (Table 2's).

Gaps of the proof a reviewer would flag (the certificate inherits them): (48) drops the
attitude-coupling term, ``F(X4)`` is written as the commanded ``F`` although the vehicle flies the
measured attitude, not ``X4_bar`` (the difference is of order ``|e4|`` and couples the two
subsystems; it is absent from ``Pi``); ``|dF| <= v1`` is assumed, but ``dF`` depends on the very
errors whose boundedness is being proved (circular unless the saturation is known to be inactive
after a finite time); the filter errors ``|eps2| <= E2``, ``|eps5| <= E5`` are likewise assumed,
not shown.

Misprints corrected and named: (54) writes ``k4/omega2`` where (49) and (52) have
``k4/omega2^2`` (the latter follows from the definition (9) of ``theta4``), and ``mu5 ||theta||
||h_theta||`` where ``h_theta`` enters through ``delta6`` and the factor is ``mu6`` (as ``beta =
H1 mu3 + H2 mu6`` of Theorem 1 has it); (56) lists the cross terms ``||e1|| ||zeta1||`` and
``||e4|| ||zeta2||`` but not ``||e1|| ||e2 - zeta1||`` and ``||e4|| ||e5 - zeta2||``, which (54)
has and ``Pi1`` keeps; (58) drops a ``+`` between two squares and defines the decay rate ``a``
with a minus sign; ``a = 2 lambda_min(Pi) min(1, 1/lambda_max(P))`` is used.

Lipschitz constants ``gamma1, gamma2, gamma5`` are those of Assumption 1 *with respect to the
scaled errors* (``||F(X4) - F(X4_hat)|| <= gamma1 ||theta4||``); :func:`lipschitz_constants`
derives them from the vehicle and the bandwidths.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import solve_continuous_lyapunov

from quadtrack import _validate as v
from quadtrack.control.gains import BacksteppingGains, ESOParams
from quadtrack.vehicle.params import VehicleParams

__all__ = [
    "B1_LIPSCHITZ",
    "Certificate",
    "StabilityReport",
    "Theorem1",
    "Theorem2",
    "best_certificate",
    "check_stability",
    "eso_error_matrix",
    "lipschitz_constants",
    "theorem1",
    "theorem2",
    "theorem2_weighted",
]

#: Supremum over all attitudes of the spectral norm of dB1/dTheta (standard B1), i.e. the global
#: Lipschitz constant of the thrust direction in the Euler angles; verified numerically in the
#: tests.
B1_LIPSCHITZ = math.sqrt(2.0)


def eso_error_matrix() -> np.ndarray:
    """``A`` of eq. (10) (18x18, two identical 9x9 blocks of 3x3 identities)."""
    I3 = np.eye(3)
    Z = np.zeros((3, 3))
    block = np.block([[-3 * I3, I3, Z], [-3 * I3, Z, I3], [-I3, Z, Z]])
    A = np.zeros((18, 18))
    A[:9, :9] = block
    A[9:, 9:] = block
    return A


def _delta(i: int) -> np.ndarray:
    """``delta_i`` of (10): 18x3 selector of the i-th 3-block (1-based)."""
    d = np.zeros((18, 3))
    d[3 * (i - 1):3 * i, :] = np.eye(3)
    return d


@dataclass(frozen=True)
class Theorem1:
    """Theorem 1 evaluated: ``holds`` is ``alpha > 0``."""

    P: np.ndarray
    lambda_min_P: float
    lambda_max_P: float
    mu: dict[int, float]
    omega_m: float
    alpha: float
    beta: float | None
    C: float | None
    error_bounds: dict[str, float] | None
    holds: bool
    failing: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Theorem2:
    """Theorem 2 evaluated: ``holds`` is ``lambda_min(Pi) > 0``."""

    Pi: np.ndarray
    lambda_min_Pi: float
    decay_rate_a: float
    sigma: float | None
    V_bound: float | None
    holds: bool
    failing: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Certificate:
    """A weighted Theorem 2 certificate: ``holds`` is ``lambda_min(Pi_w) > 0``.

    ``weights`` are ``w1..w6`` of the blocks ``(e1, e2 - zeta1, zeta1, e4, e5 - zeta2, zeta2)``
    (the ESO block has weight 1), ``c`` the constants ``c1..c5``; ``margin`` is
    ``lambda_min(W^-1/2 Pi_w W^-1/2)``, the scale-free figure the search maximises.
    """

    weights: tuple[float, ...]
    c: tuple[float, ...]
    Pi: np.ndarray
    lambda_min_Pi: float
    margin: float
    holds: bool


@dataclass(frozen=True)
class StabilityReport:
    """Both theorems for one set of gains, bandwidths and constants."""

    gamma: tuple[float, float, float]
    theorem1: Theorem1
    theorem2: Theorem2
    theorem2_best_c: Theorem2
    certificate: Certificate | None = None

    @property
    def holds(self) -> bool:
        """Whether both sufficient conditions hold."""
        return self.theorem1.holds and self.theorem2.holds

    def text(self) -> str:
        """A human-readable summary, one line per fact."""
        t1, t2 = self.theorem1, self.theorem2
        g1, g2, g5 = self.gamma
        lines = [
            f"Lipschitz constants (scaled errors): gamma1 = {g1:.4g}, gamma2 = {g2:.4g}, "
            f"gamma5 = {g5:.4g}",
            f"P: lambda_min = {t1.lambda_min_P:.4g}, lambda_max = {t1.lambda_max_P:.4g}; "
            + ", ".join(f"mu{i} = {m:.4g}" for i, m in t1.mu.items()),
            f"Theorem 1: alpha = {t1.alpha:.4g} (omega_m = {t1.omega_m:g}) -> "
            + ("holds" if t1.holds else "FAILS"),
        ]
        if t1.C is not None:
            lines.append(f"  ultimate bound C = {t1.C:.4g}; " + ", ".join(
                f"|{k}| <= {b:.3g}" for k, b in (t1.error_bounds or {}).items()))
        lines += [f"  fails: {f}" for f in t1.failing]
        lines.append(f"Theorem 2: lambda_min(Pi) = {t2.lambda_min_Pi:.4g} -> "
                     + ("holds" if t2.holds else "FAILS"))
        if t2.holds:
            lines.append(f"  decay rate a = {t2.decay_rate_a:.4g}"
                         + (f", V -> {t2.V_bound:.4g}" if t2.V_bound is not None else ""))
        lines += [f"  fails: {f}" for f in t2.failing]
        if not t2.holds:
            b = self.theorem2_best_c
            lines.append(f"  with every c_j -> 0 (the most favourable choice): lambda_min(Pi) = "
                         f"{b.lambda_min_Pi:.4g} -> "
                         + ("Pi can be made positive definite by smaller c_j" if b.holds else
                            "no choice of c_j makes Pi positive definite for these gains"))
        cert = self.certificate
        if cert is not None:
            lines.append(
                "Weighted Theorem 2 (searched block weights w and c_j): "
                + (f"CERTIFIED, Pi_w positive definite (scale-free margin {cert.margin:.3g}) "
                   "with w = ["
                   + ", ".join(f"{w:.3g}" for w in cert.weights) + "], c = ["
                   + ", ".join(f"{c:.3g}" for c in cert.c) + "]" if cert.holds else
                   f"no certificate found (best scale-free margin {cert.margin:.3g})"))
        return "\n".join(lines)


def lipschitz_constants(vehicle: VehicleParams, eso: ESOParams,
                        u1_max: float | None = None) -> tuple[float, float, float]:
    """``gamma1, gamma2, gamma5`` of Assumption 1 with respect to the scaled errors (9).

    ``||F(X4) - F(X4_hat)|| <= (u1_max/m) L_B1 ||X4 - X4_hat|| = (u1_max/m) L_B1/omega2^2
    ||theta4||`` with ``L_B1 = sqrt(2)``; ``||f2(X2) - f2(X2_hat)|| <= max(Lambda1)/m /omega1
    ||theta2||``; ``||f5(X5) - f5(X5_hat)|| <= max(Lambda2/J)/omega2 ||theta5||``.
    """
    u1 = vehicle.u_max[0] if u1_max is None else v.positive("u1_max", u1_max)
    g1 = u1 / vehicle.mass * B1_LIPSCHITZ / eso.omega2**2
    g2 = max(vehicle.translational_damping) / vehicle.mass / eso.omega1
    g5 = max(d / j for d, j in zip(vehicle.rotational_damping, vehicle.inertia, strict=True)
             ) / eso.omega2
    return g1, g2, g5


def theorem1(omega1: float, omega2: float, gamma1: float, gamma2: float, gamma5: float,
             H1: float | None = None, H2: float | None = None) -> Theorem1:
    """Evaluate Theorem 1.

    Parameters
    ----------
    omega1, omega2 : float
        ESO bandwidths [rad/s].
    gamma1, gamma2, gamma5 : float
        Lipschitz constants of (11) with respect to the scaled errors.
    H1, H2 : float, optional
        Bounds on ``||h_p||``, ``||h_theta||`` (derivatives of the lumped disturbances); with both,
        the ultimate bounds (20)-(21) are computed.
    """
    w1 = v.positive("omega1", omega1)
    w2 = v.positive("omega2", omega2)
    for name, g in (("gamma1", gamma1), ("gamma2", gamma2), ("gamma5", gamma5)):
        v.nonnegative(name, g)
    A = eso_error_matrix()
    P = solve_continuous_lyapunov(A.T, -np.eye(18))
    P = 0.5 * (P + P.T)
    eig = np.linalg.eigvalsh(P)
    mu = {i: float(np.linalg.norm(P @ _delta(i), 2)) for i in (2, 3, 5, 6)}
    wm = min(w1, w2)
    alpha = wm - 2 * w1 * gamma1 * mu[2] - 2 * w1 * gamma2 * mu[2] - 2 * w2 * gamma5 * mu[5]
    holds = alpha > 0
    failing = [] if holds else [
        f"alpha = omega_m - 2 omega1 (gamma1 + gamma2) mu2 - 2 omega2 gamma5 mu5 = "
        f"{wm:.4g} - {2 * w1 * (gamma1 + gamma2) * mu[2]:.4g} - {2 * w2 * gamma5 * mu[5]:.4g} "
        f"= {alpha:.4g} <= 0"]
    beta = C = bounds = None
    if H1 is not None and H2 is not None:
        beta = v.nonnegative("H1", H1) * mu[3] + v.nonnegative("H2", H2) * mu[6]
        if holds:
            C = 2 * eig[-1] * beta / (alpha * eig[0])
            bounds = {"X1": C / w1**2, "X2": C / w1, "X3": C,
                      "X4": C / w2**2, "X5": C / w2, "X6": C}
    return Theorem1(P=P, lambda_min_P=float(eig[0]), lambda_max_P=float(eig[-1]), mu=mu,
                    omega_m=wm, alpha=float(alpha), beta=beta, C=C, error_bounds=bounds,
                    holds=holds, failing=failing)


def theorem2(gains: BacksteppingGains, omega1: float, omega2: float, gamma2: float,
             gamma5: float, alpha: float, lambda_max_P: float,
             c: tuple[float, float, float, float, float] = (1.0, 1.0, 1.0, 1.0, 1.0),
             v1: float | None = None, v2: float | None = None, beta: float | None = None,
             E2: float | None = None, E5: float | None = None) -> Theorem2:
    """Evaluate Theorem 2: build ``Pi`` of (52) and test it for positive definiteness.

    Parameters
    ----------
    gains : BacksteppingGains
        ``k1..k6`` (diagonal gains, reduced to scalars as the module docstring says).
    omega1, omega2, gamma2, gamma5 : float
    alpha, lambda_max_P : float
        From :func:`theorem1`.
    c : 5 floats
        The free constants ``c1..c5`` of (55) (Table 2: all 1).
    v1, v2, beta, E2, E5 : float, optional
        Bounds on ``||dF||``, ``||dU2||``, the ESO's ``beta`` and the filter errors; with all
        five, ``sigma`` and the ultimate bound ``V <= sigma / a`` of (59) are computed.
    """
    c = v.vector("c", c, 5, v.positive)
    c1, c2, c3, c4, c5 = c
    Pi1, Pi2, Pi3 = _pi_blocks(gains, omega1, omega2, gamma2, gamma5, alpha, c)
    Pi = np.block([[Pi1, Pi2], [Pi2.T, Pi3]])
    lam = float(np.linalg.eigvalsh(Pi)[0])
    holds = lam > 0
    failing: list[str] = []
    if not holds:
        names = ["k1", "k2 - c4/2", "k3 - c1/2", "k4", "k5 - c5/2", "k6 - c2/2"]
        for i, name in enumerate(names):
            if Pi1[i, i] <= 0:
                failing.append(f"diagonal {name} = {Pi1[i, i]:.4g} <= 0")
        if Pi3[0, 0] <= 0:
            failing.append(f"diagonal alpha/2 - c3/4 = {Pi3[0, 0]:.4g} <= 0")
        for block, rows in (("translational", [0, 1, 2]), ("rotational", [3, 4, 5])):
            sub = Pi1[np.ix_(rows, rows)]
            for n in (2, 3):
                det = float(np.linalg.det(sub[:n, :n]))
                if det <= 0:
                    failing.append(f"{block} block of Pi1: leading {n}x{n} minor = {det:.4g} <= 0")
                    break
        if not failing:
            failing.append(f"Pi is not positive definite (lambda_min = {lam:.4g}): the coupling "
                           "Pi2 between tracking and ESO errors is not dominated")
    a = 2 * lam * min(1.0, 1.0 / lambda_max_P) if holds else math.nan
    sigma = V = None
    if None not in (v1, v2, beta, E2, E5):
        sigma = (v1**2 / (2 * c1) + v2**2 / (2 * c2) + beta**2 / c3 + E2**2 / (2 * c4)
                 + E5**2 / (2 * c5))
        V = sigma / a if holds else None
    return Theorem2(Pi=Pi, lambda_min_Pi=lam, decay_rate_a=a, sigma=sigma, V_bound=V,
                    holds=holds, failing=failing)


def _pi_blocks(gains: BacksteppingGains, omega1: float, omega2: float, gamma2: float,
               gamma5: float, alpha: float, c) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Pi1, Pi2, Pi3)`` of (52) with unit weights (diagonal gains reduced as documented)."""
    c1, c2, c3, c4, c5 = c
    kmin = {i: min(getattr(gains, f"k{i}")) for i in range(1, 7)}
    kmax = {i: max(getattr(gains, f"k{i}")) for i in range(1, 7)}
    h = -0.5
    Pi1 = np.array([
        [kmin[1], h, h, 0, 0, 0],
        [h, kmin[2] - c4 / 2, 0, 0, 0, 0],
        [h, 0, kmin[3] - c1 / 2, 0, 0, 0],
        [0, 0, 0, kmin[4], h, h],
        [0, 0, 0, h, kmin[5] - c5 / 2, 0],
        [0, 0, 0, h, 0, kmin[6] - c2 / 2],
    ])
    Pi2 = np.zeros((6, 6))
    Pi2[1, 1] = -0.5 * (gamma2 + kmax[2] / omega1)
    Pi2[1, 2] = -0.5
    Pi2[3, 3] = -kmax[4] / (2 * omega2**2)
    Pi2[4, 4] = -0.5 * (gamma5 + kmax[5] / omega2)
    Pi2[4, 5] = -0.5
    Pi3 = (alpha / 2 - c3 / 4) * np.eye(6)
    return Pi1, Pi2, Pi3


def _weighted_pi(Pi1: np.ndarray, Pi2: np.ndarray, Pi3: np.ndarray, w) -> np.ndarray:
    """``Pi_w``: each block's row scaled by its weight, symmetrised (``w``: 6 weights, or a
    stack of them, shape ``(..., 6)``, giving a stack of matrices).

    In (56) every cross term of ``Pi1`` (the ``-1/2`` between ``e1`` and ``e2 - zeta1``,
    ``zeta1``; likewise for ``e4``) comes from the derivative of the first block of the pair, and
    every entry of ``Pi2`` from the tracking block of its row.
    """
    w = np.asarray(w, dtype=float)
    upper = np.triu(Pi1, 1) * 2.0  # the whole cross term, attributed to the row's block
    wu = w[..., :, None] * upper
    P1 = 0.5 * (wu + np.swapaxes(wu, -1, -2))
    i = np.arange(6)
    P1[..., i, i] += np.diag(Pi1) * w
    P2 = w[..., :, None] * Pi2
    lower = np.concatenate([np.swapaxes(P2, -1, -2), np.broadcast_to(Pi3, P2.shape)], axis=-1)
    return np.concatenate([np.concatenate([P1, P2], axis=-1), lower], axis=-2)


def _scale_free(Pi_w: np.ndarray, w) -> np.ndarray:
    """``W^-1/2 Pi_w W^-1/2`` with ``W = diag(w, I_6)`` (stacks as :func:`_weighted_pi`)."""
    w = np.asarray(w, dtype=float)
    s = 1.0 / np.sqrt(np.concatenate([w, np.ones((*w.shape[:-1], 6))], axis=-1))
    return Pi_w * s[..., :, None] * s[..., None, :]


def theorem2_weighted(gains: BacksteppingGains, omega1: float, omega2: float, gamma2: float,
                      gamma5: float, alpha: float,
                      weights: tuple[float, ...] = (1.0,) * 6,
                      c: tuple[float, ...] = (1.0,) * 5) -> Certificate:
    """Theorem 2 with block weights ``w1..w6`` in the Lyapunov function (module docstring).

    Parameters
    ----------
    gains : BacksteppingGains
    omega1, omega2, gamma2, gamma5, alpha : float
        As for :func:`theorem2`.
    weights : 6 floats
        ``w1..w6`` (> 0); unit weights give :func:`theorem2`'s ``Pi``.
    c : 5 floats
        ``c1..c5`` (> 0).
    """
    w = v.vector("weights", weights, 6, v.positive)
    c = v.vector("c", c, 5, v.positive)
    Pi = _weighted_pi(*_pi_blocks(gains, omega1, omega2, gamma2, gamma5, alpha, c), w)
    lam = float(np.linalg.eigvalsh(Pi)[0])
    margin = float(np.linalg.eigvalsh(_scale_free(Pi, w))[0])
    return Certificate(weights=tuple(w), c=tuple(c), Pi=Pi, lambda_min_Pi=lam, margin=margin,
                       holds=lam > 0)


def best_certificate(gains: BacksteppingGains, omega1: float, omega2: float, gamma2: float,
                     gamma5: float, alpha: float, *, c_min: float = 1e-3,
                     grid: int = 161) -> Certificate:
    """The weights (``1e-4 .. 1e4``) and ``c_j`` (``c_min .. 10``) with the largest scale-free
    margin of :func:`theorem2_weighted`, and that certificate.

    The search is exact but for two one-dimensional maximisations. With ``S = diag(W^-1/2,
    I_6)`` the scaled matrix ``S Pi_w S`` has the diagonal of ``Pi`` (the weights cancel). Its
    off-diagonal entries (blocks numbered from 1) are ``-1/2 sqrt(w1/w2)``, ``-1/2
    sqrt(w1/w3)`` (e1's cross terms), ``sqrt(w2)`` times the two ``Pi2`` entries of ``e2 -
    zeta1`` (with ``theta2``, ``theta3``), ``-1/2 sqrt(w4/w5)``, ``-1/2 sqrt(w4/w6)``,
    ``sqrt(w4)`` times e4's (``theta4``) and ``sqrt(w5)`` times the two of ``e5 - zeta2``
    (``theta5``, ``theta6``): all <= 0. Its graph splits into a translational block ``(e1, e2 -
    zeta1, zeta1, theta2, theta3)``, a rotational block ``(e4, e5 - zeta2, zeta2, theta4,
    theta5, theta6)`` and ``theta1`` alone, and each block's graph is a tree. A symmetric ``A'``
    with off-diagonal entries <= 0 has a nonnegative unit eigenvector ``x`` for its
    ``lambda_min`` (Perron-Frobenius); an ``A`` with the same diagonal and larger off-diagonal
    magnitudes has ``lambda_min(A') = x^T A' x >= x^T A x >= lambda_min(A)``. So shrinking an
    off-diagonal entry's magnitude cannot lower ``lambda_min``, and lowering a diagonal entry
    cannot raise it. Hence the optimum has every ``c_j = c_min`` (each only subtracts from a
    diagonal), ``w1 = w4 = 1e-4`` (they appear only in numerators), ``w3 = w6 = 1e4`` (only in a
    denominator), and ``w2``, ``w5`` each trade one coupling against another: each is found on
    a log grid of ``grid`` points, then refined by a bounded Brent search between the best grid
    point's neighbours. The margin is the smallest of the two blocks' and ``alpha/2 -
    c_min/4``. (Earlier versions ran Nelder-Mead over all eleven numbers from several starts:
    some 10^4 margins a candidate, and on gains far from Table 2's it missed certificates this
    finds; ``tests/test_stability.py`` checks that no weights and ``c_j`` drawn over the box or
    near the optimum beat it.)
    """
    from scipy.optimize import minimize_scalar

    v.positive("c_min", c_min)
    lo, hi = 1e-4, 1e4
    blocks = _pi_blocks(gains, omega1, omega2, gamma2, gamma5, alpha, (c_min,) * 5)
    fixed = np.array([lo, 1.0, hi, lo, 1.0, hi])  # w1..w6 but the two searched

    def block_min(u: np.ndarray, free: int, rows: list[int]) -> np.ndarray:
        """lambda_min of the scaled matrix's block ``rows`` with ``w[free] = exp(u)`` (a
        stack)."""
        W = np.repeat(fixed[None], u.size, axis=0)
        W[:, free] = np.exp(u)
        M = _scale_free(_weighted_pi(*blocks, W), W)[:, rows][:, :, rows]
        return np.linalg.eigvalsh(M)[:, 0]

    us = np.linspace(math.log(lo), math.log(hi), max(int(grid), 3))
    w = fixed.copy()
    # the translational block (e1, e2 - zeta1, zeta1, theta2, theta3) searches w2, the
    # rotational one (e4, e5 - zeta2, zeta2, theta4..6) w5
    for free, rows in ((1, [0, 1, 2, 7, 8]), (4, [3, 4, 5, 9, 10, 11])):
        vals = block_min(us, free, rows)
        i = int(np.argmax(vals))
        r = minimize_scalar(lambda u, f=free, b=rows: -block_min(np.array([u]), f, b)[0],
                            method="bounded", options={"xatol": 1e-9},
                            bounds=(us[max(i - 1, 0)], us[min(i + 1, us.size - 1)]))
        w[free] = math.exp(r.x) if -r.fun > vals[i] else math.exp(us[i])
    w = tuple(float(x) for x in w)
    return theorem2_weighted(gains, omega1, omega2, gamma2, gamma5, alpha, weights=w,
                             c=(c_min,) * 5)


def check_stability(gains: BacksteppingGains | None = None, eso: ESOParams | None = None,
                    vehicle: VehicleParams | None = None,
                    c: tuple[float, float, float, float, float] = (1.0, 1.0, 1.0, 1.0, 1.0),
                    gamma: tuple[float, float, float] | None = None,
                    H1: float | None = None, H2: float | None = None,
                    search: bool = True) -> StabilityReport:
    """Theorems 1 and 2 for the given gains, bandwidths and vehicle (default: Tables 1-2).

    Parameters
    ----------
    gains : BacksteppingGains, optional
    eso : ESOParams, optional
    vehicle : VehicleParams, optional
        The controller's model (gives the Lipschitz constants).
    c : 5 floats
        ``c1..c5`` of (55).
    gamma : 3 floats, optional
        ``(gamma1, gamma2, gamma5)``; overrides :func:`lipschitz_constants`.
    H1, H2 : float, optional
        Bounds on ``||h_p||``, ``||h_theta||`` for the ultimate bounds (20)-(21).
    search : bool
        Also search a weighted Theorem 2 certificate (:func:`best_certificate`).

    Returns
    -------
    StabilityReport
    """
    gains = gains or BacksteppingGains()
    eso = eso or ESOParams()
    vehicle = vehicle or VehicleParams()
    if gamma is None:
        gamma = lipschitz_constants(vehicle, eso)
    else:
        gamma = v.vector("gamma", gamma, 3, v.nonnegative)
    t1 = theorem1(eso.omega1, eso.omega2, *gamma, H1=H1, H2=H2)
    args = (gains, eso.omega1, eso.omega2, gamma[1], gamma[2], t1.alpha, t1.lambda_max_P)
    t2 = theorem2(*args, c=c)
    # Every c_j only subtracts from a diagonal of Pi, so c -> 0 is the most favourable choice.
    t2_best = theorem2(*args, c=(1e-12,) * 5)
    cert = (best_certificate(gains, eso.omega1, eso.omega2, gamma[1], gamma[2], t1.alpha)
            if search else None)
    return StabilityReport(gamma=tuple(gamma), theorem1=t1, theorem2=t2, theorem2_best_c=t2_best,
                           certificate=cert)
