"""The branch-free transcendentals of the lane engine against math, over wide argument ranges,
with the ulp bounds ``quadtrack._vmath`` states."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadtrack._jit import kernel
from quadtrack._vmath import kbit, select, vacos, vasin, vatan2, vsincos
from quadtrack.lanes import trace as tr


@kernel
def _sincos(x, s, c):
    for i in range(x.size):
        a, b = vsincos(x[i])
        s[i] = a
        c[i] = b


@kernel(fma=True)
def _sincos_fma(x, s, c):  # as the lane programs compile it: products and sums fused
    for i in range(x.size):
        a, b = vsincos(x[i])
        s[i] = a
        c[i] = b


@kernel
def _kbits(k, o):
    for i in range(k.size):
        for j in range(3):
            o[i, j] = kbit(k[i], j)
    for i in range(k.size):
        o[i, 3] = kbit(k[i], 50)


@kernel
def _atan2(y, x, o):
    for i in range(x.size):
        o[i] = vatan2(y[i], x[i])


@kernel
def _asin(x, o):
    for i in range(x.size):
        o[i] = vasin(x[i])


def _ulp(v, ref):
    """|v - ref| in units of the last place of ref (the smallest subnormal at 0)."""
    ref = np.asarray(ref, dtype=float)
    sp = np.where(ref == 0.0, np.spacing(0.0), np.spacing(np.abs(ref)))
    return np.abs(np.asarray(v) - ref) / sp


RNG = np.random.default_rng(20261217)


@pytest.mark.parametrize("fn", [_sincos, _sincos_fma], ids=["plain", "fma"])
def test_sin_cos_within_2_ulp_up_to_1e5(fn):
    x = np.concatenate([
        RNG.uniform(-1e5, 1e5, 200_000), RNG.uniform(-10.0, 10.0, 200_000),
        RNG.uniform(-1e-3, 1e-3, 20_000), np.arange(-4000, 4000) * (np.pi / 4),
        np.array([0.0, -0.0, 5e-324, 1e-300, np.pi, -np.pi, 0.5 * np.pi])])
    s, c = np.empty_like(x), np.empty_like(x)
    fn(x, s, c)
    ref_s = np.array([math.sin(v) for v in x])
    ref_c = np.array([math.cos(v) for v in x])
    assert _ulp(s, ref_s).max() <= 2.0
    assert _ulp(c, ref_c).max() <= 2.0
    assert np.mean(_ulp(s, ref_s) <= 1.0) > 0.99  # mostly within one ulp
    assert s[np.nonzero(x == 0.0)[0][0]] == 0.0 and c[np.nonzero(x == 0.0)[0][0]] == 1.0


def test_atan2_within_2_ulp_over_every_quadrant_and_magnitude():
    n = 300_000
    y = RNG.standard_normal(n) * 10.0 ** RNG.uniform(-300, 300, n)
    x = RNG.standard_normal(n) * 10.0 ** RNG.uniform(-300, 300, n)
    # near the octant switches, the axes and the diagonals
    t = np.tan(RNG.uniform(-np.pi, np.pi, n))
    y = np.concatenate([y, t, np.ones(n), -np.ones(8), [0.0, 0.0, -0.0, -0.0, 1.0, -1.0]])
    x = np.concatenate([x, np.ones(n), t, np.full(8, 1.0), [1.0, -1.0, 1.0, -1.0, 0.0, 0.0]])
    o = np.empty_like(x)
    _atan2(y, x, o)
    ref = np.array([math.atan2(a, b) for a, b in zip(y, x, strict=True)])
    assert _ulp(o, ref).max() <= 2.0
    assert np.all(np.signbit(o[-6:]) == np.signbit(ref[-6:]))  # atan2(-0, x) keeps the sign


def test_asin_within_3_ulp_away_from_the_ends_and_close_at_them():
    x = np.concatenate([RNG.uniform(-1.0, 1.0, 200_000), np.linspace(-1, 1, 2001),
                        [1.0, -1.0, 0.0]])
    o = np.empty_like(x)
    _asin(x, o)
    ref = np.array([math.asin(v) for v in x])
    inner = np.abs(x) <= 0.5
    assert _ulp(o[inner], ref[inner]).max() <= 3.0  # atan2's 2 and the sqrt's rounding
    # near |x| = 1 the argument (1 - x)(1 + x) carries its own rounding: absolute error only
    assert np.abs(o - ref).max() <= 4.5e-16
    assert o[-3] == pytest.approx(math.pi / 2, abs=0) and o[-2] == -o[-3]


@kernel
def _acos(x, o):
    for i in range(x.size):
        o[i] = vacos(x[i])


@kernel
def _select(c, a, b, o):
    for i in range(a.size):
        o[i] = select(c[i], a[i], b[i])


def test_acos_close_to_libm_on_the_whole_domain():
    x = np.concatenate([RNG.uniform(-1.0, 1.0, 200_000), [1.0, -1.0, 0.0]])
    o = np.empty_like(x)
    _acos(x, o)
    ref = np.array([math.acos(v) for v in x])
    away = np.abs(x) <= 0.5  # acos is in [pi/3, 2 pi/3] there
    assert _ulp(o[away], ref[away]).max() <= 3.0
    assert np.abs(o - ref).max() <= 4.5e-16
    assert o[-3] == 0.0 and o[-2] == pytest.approx(math.pi, abs=0)


def test_select_is_a_conditional_expression():
    a = np.array([1.0, -0.0, np.nan, np.inf])
    b = np.array([2.0, 0.0, 3.0, -np.inf])
    c = np.array([True, True, False, False])
    o = np.empty(4)
    _select(c, a, b, o)
    want = np.array([x if k else y for k, x, y in zip(c, a, b, strict=True)])
    np.testing.assert_array_equal(o, want)
    assert math.copysign(1.0, o[1]) == -1.0  # the signed zero kept


def test_kbit_is_a_twos_complement_bit_of_the_integer():
    ints = np.concatenate([np.arange(-70, 70), RNG.integers(-(2**51) + 1, 2**51, 20_000),
                           np.array([-(2**51) + 1, 2**51 - 1, 2**50, -(2**50)])])
    o = np.empty((ints.size, 4), dtype=np.bool_)
    _kbits(ints.astype(np.float64), o)
    want = np.stack([(ints >> j) & 1 for j in (0, 1, 2, 50)], axis=1).astype(bool)
    np.testing.assert_array_equal(o, want)
    # the tracer's constant fold (the lane programs' guards evaluate it) says the same
    fold = tr._FOLD["kbit"]
    assert [fold(float(k), j) for k in ints[:140] for j in (0, 1, 2)] == [
        bool(v) for v in want[:140, :3].ravel()]
