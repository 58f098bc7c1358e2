"""Branch-free transcendentals that LLVM can vectorise (the lane-batched engine's, issue 13).

``math.sin`` and friends compile to calls into libm, which keep a loop over lanes scalar (LLVM
has no vector math library without SVML). These are written from arithmetic, ``floor``,
``min`` / ``max``, ``sqrt`` and ``copysign`` only, with no data-dependent branch, so a loop over
a block of lanes calling them compiles to vector instructions.

- :func:`vsincos`, :func:`vsin`, :func:`vcos`: Cody-Waite reduction by pi/2 with a three-part
  constant (``k = round(2 x / pi)``, ``r = x - k pi/2`` to about 2^-100 relative to ``k``), then
  on ``|r| <= pi/4`` the minimax polynomials of fdlibm's ``__kernel_sin`` (degree 13, error
  below 2^-58) and ``__kernel_cos`` (degree 14, below 2^-58) (Sun Microsystems, fdlibm 5.3,
  ``k_sin.c`` / ``k_cos.c``; their coefficients, without the tail correction those kernels add
  for a reduced argument given in two parts, since ``r`` here is one double), Horner in
  ``r^2``; the quadrant from ``k``'s last two bits (:func:`kbit`), by selects.
- :func:`vatan2`: ``t = min(|x|, |y|) / max(|x|, |y|)`` in [0, 1], reduced about 0, tan(pi/8) or 1
  (whichever is nearest in angle: ``atan t = c0 + atan((t - c) / (1 + t c))`` with the residual
  ``|u| <= tan(pi/16)``), Taylor series of atan to ``u^27``, then the octant by blends and the
  sign of ``y`` (``atan2(+-0, -0) = +-pi`` as libm).
- :func:`vasin`: ``atan2(x, sqrt((1 - x)(1 + x)))``; :func:`vacos`:
  ``atan2(sqrt((1 - x)(1 + x)), x)``. :func:`select`: ``a if c else b`` as one instruction.
  :func:`kbit`: bit ``j`` of an integer held in a double, read from its bits (the sum with
  1.5 * 2^52 holds ``k`` in the low bits of its significand, two's complement when negative).

Accuracy, measured against ``math`` in ``tests/test_vmath.py`` (and stated there as the
asserted bounds): sin and cos within 2 ulp for ``|x| <= 1e5`` (outside that the two-part
reduction error grows; the closed loop's angles are within a few multiples of pi), atan2 within
2 ulp for finite inputs of any magnitude, asin within 3 ulp for ``|x| <= 0.5`` (atan2's 2 and
the rounding of the square root) and within 4.5e-16 absolute on [-1, 1]. Not handled:
infinities and nan inputs (nan out).
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from quadtrack._jit import kernel

__all__ = ["kbit", "select", "vacos", "vasin", "vatan2", "vcos", "vsin", "vsincos"]

_TWO_OVER_PI = 0.63661977236758134308
# pi/2 = _P1 + _P2 + _P3 + ..., each with trailing zero bits so that k * _Pi is exact for
# |k| < 2^20 (the split of fdlibm's __ieee754_rem_pio2, 33 + 33 + 33 bits)
_P1 = 1.57079632673412561417e00
_P2 = 6.07710050630396597660e-11
_P3 = 2.02226624871116645580e-21
_P3T = 8.47842766036889956997e-32

# fdlibm's minimax coefficients: sin r = r + r^3 (S1 + S2 r^2 + ... + S6 r^10),
# cos r = 1 - r^2 / 2 + r^4 (C1 + C2 r^2 + ... + C6 r^10), on |r| <= pi/4
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11
# atan: (-1)^n / (2n+1), n = 1 .. 13 (u^3 .. u^27)
_A = tuple((-1.0) ** n / (2 * n + 1) for n in range(1, 14))

_TAN_PI_8 = 0.41421356237309504880  # tan(pi/8)
_TAN_PI_16 = 0.19891236737965800691  # the switch from centre 0 to tan(pi/8)
_TAN_3PI_16 = 0.66817863791929891999  # from tan(pi/8) to 1
_PI_8 = 0.39269908169872415481
_PI_2 = 1.57079632679489661923
_PI = 3.14159265358979323846


#: 1.5 * 2^52: for an integer |k| < 2^51, k + _KBIT_SHIFT is exact and its significand's low
#: 51 bits are k's two's complement bits
_KBIT_SHIFT = 6755399441055744.0


@intrinsic
def kbit(typingctx, k, j):
    """Bit ``j`` (``0 <= j < 51``) of the integer ``k`` (``|k| < 2^51``) held in a double, as a
    bool: ``(k >> j) & 1`` in two's complement, so ``kbit(k, 1)`` is the parity of
    ``floor(k / 2)`` for negative ``k`` too. An add, a bit test and no rounding instruction."""
    if not isinstance(types.unliteral(k), types.Float) or not isinstance(
            types.unliteral(j), types.Integer):
        return None
    sig = types.boolean(types.float64, types.int64)

    def codegen(context, builder, signature, args):
        kv, jv = args
        kv = context.cast(builder, kv, signature.args[0], types.float64)
        jv = context.cast(builder, jv, signature.args[1], types.int64)
        i64 = ir.IntType(64)
        sh = builder.fadd(kv, ir.Constant(ir.DoubleType(), _KBIT_SHIFT))
        bits = builder.bitcast(sh, i64)
        one = builder.and_(builder.lshr(bits, jv), ir.Constant(i64, 1))
        return builder.icmp_unsigned("!=", one, ir.Constant(i64, 0))

    return sig, codegen


@kernel(inline=True)
def vsincos(x):
    """``(sin x, cos x)``, branch-free (module docstring)."""
    k = np.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - k * _P1) - k * _P2) - k * _P3
    r = r - k * _P3T
    z = r * r
    ps = ((((_S6 * z + _S5) * z + _S4) * z + _S3) * z + _S2) * z + _S1
    s = r + r * z * ps
    pc = ((((_C6 * z + _C5) * z + _C4) * z + _C3) * z + _C2) * z + _C1
    c = 1.0 - 0.5 * z + z * z * pc
    # quadrant q = k mod 4: swap when k is odd, sin negative for q in {2, 3} (bit 1 of k),
    # cos negative for q in {1, 2} (bit 1 of k + 1); k + 1 is exact
    odd = kbit(k, 0)
    neg_s = kbit(k, 1)
    neg_c = kbit(k + 1.0, 1)
    sw = select(odd, c, s)
    cw = select(odd, s, c)
    sn = select(neg_s, -sw, sw)
    cs = select(neg_c, -cw, cw)
    return sn, cs


@kernel(inline=True)
def vsin(x):
    """``sin x``, branch-free."""
    return vsincos(x)[0]


@kernel(inline=True)
def vcos(x):
    """``cos x``, branch-free."""
    return vsincos(x)[1]


@kernel(inline=True)
def _atan_poly(u):
    z = u * u
    p = _A[12]
    p = p * z + _A[11]
    p = p * z + _A[10]
    p = p * z + _A[9]
    p = p * z + _A[8]
    p = p * z + _A[7]
    p = p * z + _A[6]
    p = p * z + _A[5]
    p = p * z + _A[4]
    p = p * z + _A[3]
    p = p * z + _A[2]
    p = p * z + _A[1]
    p = p * z + _A[0]
    return u + u * z * p


@kernel(inline=True)
def vatan2(y, x):
    """``atan2(y, x)`` for finite inputs, branch-free (module docstring)."""
    ax = abs(x)
    ay = abs(y)
    mx = select(ay > ax, ay, ax)  # max and min as selects: numba calls a helper for max / min
    mn = select(ay < ax, ay, ax)
    t = mn / select(1e-308 > mx, 1e-308, mx)  # 0 when both are 0
    a1 = select(t > _TAN_PI_16, 1.0, 0.0)
    a2 = select(t > _TAN_3PI_16, 1.0, 0.0)
    c = a1 * _TAN_PI_8 + a2 * (1.0 - _TAN_PI_8)  # 0, tan(pi/8) or 1
    u = (t - c) / (1.0 + t * c)
    r = (a1 + a2) * _PI_8 + _atan_poly(u)  # atan(t) in [0, pi/4]
    sw = select(ay > ax, 1.0, 0.0)
    r = sw * (_PI_2 - r) + (1.0 - sw) * r
    neg = select(math.copysign(1.0, x) < 0.0, 1.0, 0.0)
    r = neg * (_PI - r) + (1.0 - neg) * r
    return math.copysign(r, y)


@kernel(inline=True)
def vasin(x):
    """``asin x`` for ``|x| <= 1``, branch-free."""
    return vatan2(x, math.sqrt((1.0 - x) * (1.0 + x)))


@kernel(inline=True)
def vacos(x):
    """``acos x`` for ``|x| <= 1``, branch-free."""
    return vatan2(math.sqrt((1.0 - x) * (1.0 + x)), x)


@intrinsic
def select(typingctx, c, a, b):
    """``a if c else b`` as one LLVM ``select`` instruction: no branch and no basic block in
    numba's IR (a conditional expression makes two; the lane kernels have thousands)."""
    ta, tb = types.unliteral(a), types.unliteral(b)
    rt = ta if ta == tb else typingctx.unify_types(ta, tb)
    if rt is None or not isinstance(rt, (types.Number, types.Boolean)):
        return None
    sig = rt(c, a, b)

    def codegen(context, builder, signature, args):
        cv, av, bv = args
        cb = context.cast(builder, cv, signature.args[0], types.boolean)
        av = context.cast(builder, av, signature.args[1], rt)
        bv = context.cast(builder, bv, signature.args[2], rt)
        return builder.select(cb, av, bv)

    return sig, codegen
