"""Theorems 1 and 2 evaluated."""

from __future__ import annotations

import numpy as np
import pytest

import quadtrack as q
from quadtrack.analysis.stability import (
    B1_LIPSCHITZ,
    check_stability,
    eso_error_matrix,
    lipschitz_constants,
    theorem1,
)
from quadtrack.plant.thrust import thrust_direction


def test_lyapunov_solution():
    r = theorem1(5.0, 35.0, 0.0, 0.0, 0.0)
    A = eso_error_matrix()
    np.testing.assert_allclose(A.T @ r.P + r.P @ A, -np.eye(18), atol=1e-12)
    assert np.all(np.linalg.eigvals(A).real < 0)
    assert r.lambda_min_P > 0
    # with no Lipschitz coupling alpha = min(omega1, omega2)
    assert r.alpha == pytest.approx(5.0)


def test_table2_values():
    rep = check_stability()
    g1, g2, g5 = rep.gamma
    assert g2 == pytest.approx(0.01 / 2 / 5)
    assert g5 == pytest.approx(0.012 / 0.0119 / 35)
    assert g1 == pytest.approx(30 / 2 * np.sqrt(2) / 35**2)
    t1 = rep.theorem1
    assert t1.holds and t1.alpha == pytest.approx(2.306, abs=1e-3)
    assert t1.mu[2] == pytest.approx(t1.mu[5]) and t1.mu[3] == pytest.approx(t1.mu[6])
    # Theorem 2 fails for Table 2's gains, and says why
    t2 = rep.theorem2
    assert not t2.holds and t2.lambda_min_Pi < 0
    assert any("k2 - c4/2 = -0.12" in f for f in t2.failing)
    assert not rep.theorem2_best_c.holds  # no choice of c_j rescues it
    assert "FAILS" in rep.text() and "no choice of c_j" in rep.text()


def test_high_gains_satisfy_theorem2():
    g = q.BacksteppingGains(k1=(3,) * 3, k2=(3,) * 3, k3=(3,) * 3, k4=(3,) * 3, k5=(3,) * 3,
                            k6=(3,) * 3)
    rep = check_stability(g)
    assert rep.holds and rep.theorem2.decay_rate_a > 0
    assert np.all(np.linalg.eigvalsh(rep.theorem2.Pi) > 0)


def test_alpha_fails_with_large_lipschitz_constant():
    r = theorem1(5.0, 35.0, gamma1=1.0, gamma2=0.0, gamma5=0.0)
    assert not r.holds and "alpha" in r.failing[0]


def test_b1_lipschitz_constant_bounds_random_pairs():
    rng = np.random.default_rng(7)
    a = rng.uniform(-np.pi, np.pi, (20000, 3))
    b = a + rng.normal(scale=0.3, size=a.shape)
    ratio = (np.linalg.norm(thrust_direction(a) - thrust_direction(b), axis=1)
             / np.linalg.norm(a - b, axis=1))
    assert ratio.max() <= B1_LIPSCHITZ + 1e-12
    assert ratio.max() > 0.95 * B1_LIPSCHITZ  # and it is nearly attained


def test_lipschitz_constants_scale_with_bandwidth():
    v, e = q.PAPER_VEHICLE, q.ESOParams(omega1=10.0, omega2=70.0)
    g1, g2, g5 = lipschitz_constants(v, e)
    G1, G2, G5 = lipschitz_constants(v, q.ESOParams())
    assert g1 == pytest.approx(G1 / 4) and g2 == pytest.approx(G2 / 2)
    assert g5 == pytest.approx(G5 / 2)


def test_weighted_certificate_for_table2_gains():
    """With block weights in the Lyapunov function Theorem 2 can be certified for Table 2's
    gains, whose unit-weight Pi is indefinite; the certificate is re-checked from scratch."""
    from quadtrack.analysis.stability import theorem2_weighted

    rep = check_stability()
    t1 = rep.theorem1
    _, g2, g5 = rep.gamma
    g = q.BacksteppingGains()
    # unit weights reproduce the paper's Pi
    unit = theorem2_weighted(g, 5.0, 35.0, g2, g5, t1.alpha, c=(1.0,) * 5)
    np.testing.assert_allclose(unit.Pi, rep.theorem2.Pi, atol=1e-14)
    # the example weights: e1 by 0.08, e4 by 0.02, c_j = 1e-3
    ex = theorem2_weighted(g, 5.0, 35.0, g2, g5, t1.alpha,
                           weights=(0.08, 1, 1, 0.02, 1, 1), c=(1e-3,) * 5)
    assert ex.holds and np.all(np.linalg.eigvalsh(ex.Pi) > 0)
    cert = rep.certificate
    assert cert is not None and cert.holds and cert.margin >= ex.margin
    again = theorem2_weighted(g, 5.0, 35.0, g2, g5, t1.alpha, weights=cert.weights, c=cert.c)
    assert np.linalg.eigvalsh(again.Pi)[0] > 0
    assert "CERTIFIED" in rep.text()
    # gains no weighting can rescue: k2 below c4/2 (c_j >= 1e-3) is a negative diagonal
    rb = check_stability(g.replace(k2=(1e-4,) * 3))
    assert not rb.certificate.holds and "no certificate found" in rb.text()


def test_the_weighted_search_finds_the_largest_margin():
    """best_certificate reduces the search to two one-dimensional ones (its docstring's
    argument): over random diagonal gains and bandwidths, no weights and c_j drawn at random
    over the whole box, nor near the optimum it returns, give a larger scale-free margin; and
    the returned certificate is theorem2_weighted's at those weights."""
    from quadtrack.analysis.stability import best_certificate, theorem2_weighted

    rep = check_stability()
    _, g2, g5 = rep.gamma
    alpha = rep.theorem1.alpha
    rng = np.random.default_rng(3)
    base = q.BacksteppingGains()
    for _ in range(12):
        g = base.replace(**{f"k{i}": tuple(np.array(getattr(base, f"k{i}"))
                                           * np.exp(rng.uniform(-2.0, 2.0, 3)))
                            for i in range(1, 7)})
        w1, w2 = rng.uniform(2.0, 10.0), rng.uniform(15.0, 60.0)
        cert = best_certificate(g, w1, w2, g2, g5, alpha)
        again = theorem2_weighted(g, w1, w2, g2, g5, alpha, weights=cert.weights, c=cert.c)
        assert again.margin == cert.margin and again.holds == cert.holds
        lw = np.log(cert.weights)
        for k in range(120):
            if k % 2:  # anywhere in the box
                w = np.exp(rng.uniform(np.log(1e-4), np.log(1e4), 6))
                c = np.exp(rng.uniform(np.log(1e-3), np.log(10.0), 5))
            else:  # near the optimum
                w = np.exp(np.clip(lw + rng.normal(0.0, 0.3, 6), np.log(1e-4), np.log(1e4)))
                c = np.exp(np.clip(np.log(1e-3) + np.abs(rng.normal(0.0, 0.3, 5)),
                                   np.log(1e-3), np.log(10.0)))
            other = theorem2_weighted(g, w1, w2, g2, g5, alpha, weights=tuple(w), c=tuple(c))
            assert other.margin <= cert.margin + 1e-9
