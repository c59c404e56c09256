"""One-ulp steps without a library call, and the outward-rounded scalar operations on them.

:func:`next_dn` and :func:`next_up` are ``numpy.nextafter(x, -inf)`` and
``numpy.nextafter(x, +inf)`` bit for bit, computed on the bits of ``x``: IEEE 754 doubles of
one sign are ordered like their bit patterns read as integers, so the next double away from
zero is the pattern plus one and the next one toward zero the pattern minus one; the special
cases are the zeros (the next double is the smallest subnormal, ``±2**-1074``), the infinity
in the direction of the step (it stays) and NaN (it stays). ``nextafter`` is a call into the
C library (about 5 ns, the bulk of a row's rounding cost); this is a few integer operations
inlined into the caller.

:func:`add_dn`, :func:`add_up`, :func:`mul_lo_hi`, :func:`min_product` and
:func:`div_lo_hi` are the functions of :mod:`visloc.core.rounding` of the same names,
operation for operation, with ``nextafter`` replaced by these steps: the same floats in, the
same floats out (``tests/test_scale.py`` checks both claims bit for bit). The rounding
arguments are those of :mod:`visloc.core.rounding`.
"""

from __future__ import annotations

import math

from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from visloc.core.rounding import INF, JIT

__all__ = ["next_dn", "next_up", "add_dn", "add_up", "mul_lo_hi", "min_product",
           "div_lo_hi"]

_SUBNORMAL = 5e-324  # 2**-1074, the smallest positive double


@intrinsic
def _bits(typingctx, x):
    """The 64 bits of a double, as a signed integer (a register move, no conversion)."""
    if x != types.float64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))
    return types.int64(types.float64), codegen


@intrinsic
def _double(typingctx, b):
    """The double whose 64 bits are the signed integer ``b``."""
    if b != types.int64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return types.float64(types.int64), codegen


@njit(**JIT)
def next_up(x):
    """The next double above ``x``, exactly ``numpy.nextafter(x, inf)``.

    A positive double's bit pattern (sign bit 0) read as a signed integer is positive and
    grows with the value, so the next double up is the pattern + 1 (the largest finite
    double + 1 is the pattern of ``+inf``). A negative double's pattern is negative as a
    signed integer and *decreases* as the magnitude grows, so the next double up (smaller
    magnitude) is the pattern - 1 (``-2**-1074`` - 1 is the pattern of ``-0.0``, as
    ``nextafter`` gives). Zeros go to ``2**-1074``; ``+inf`` and NaN stay.
    """
    if x != x or x == INF:
        return x
    if x == 0.0:
        return _SUBNORMAL
    b = _bits(x)
    return _double(b + 1 if b > 0 else b - 1)


@njit(**JIT)
def next_dn(x):
    """The next double below ``x``, exactly ``numpy.nextafter(x, -inf)`` (mirror image of
    :func:`next_up`)."""
    if x != x or x == -INF:
        return x
    if x == 0.0:
        return -_SUBNORMAL
    b = _bits(x)
    return _double(b - 1 if b > 0 else b + 1)


@njit(**JIT)
def add_dn(a, b, nearest):
    """``a + b`` rounded toward ``-inf`` (:func:`visloc.core.rounding.add_dn`)."""
    s = a + b
    if math.isinf(a) or math.isinf(b):
        return s
    if not nearest:
        return next_dn(s)
    bb = s - a
    e = (a - (s - bb)) + (b - bb)
    if e < 0 or e != e:
        return next_dn(s)
    return s


@njit(**JIT)
def add_up(a, b, nearest):
    """``a + b`` rounded toward ``+inf`` (:func:`visloc.core.rounding.add_up`)."""
    s = a + b
    if math.isinf(a) or math.isinf(b):
        return s
    if not nearest:
        return next_up(s)
    bb = s - a
    e = (a - (s - bb)) + (b - bb)
    if e > 0 or e != e:
        return next_up(s)
    return s


@njit(**JIT)
def _zero_nan(p):
    return 0.0 if p != p else p


@njit(**JIT)
def mul_lo_hi(alo, ahi, blo, bhi):
    """``[a] * [b]`` one ulp outward (:func:`visloc.core.rounding.mul_lo_hi`)."""
    p0 = _zero_nan(alo * blo)
    p1 = _zero_nan(alo * bhi)
    p2 = _zero_nan(ahi * blo)
    p3 = _zero_nan(ahi * bhi)
    return next_dn(min(min(p0, p1), min(p2, p3))), next_up(max(max(p0, p1), max(p2, p3)))


@njit(**JIT)
def _fmin(a, b):
    if a != a:
        return b
    if b != b:
        return a
    return a if a < b else b


@njit(**JIT)
def min_product(alo, ahi, xlo, xhi):
    """Lower bound of ``[a] * [x]`` rounded down (:func:`visloc.core.rounding.min_product`)."""
    p = _fmin(_fmin(alo * xlo, alo * xhi), _fmin(ahi * xlo, ahi * xhi))
    if p != p:
        p = 0.0
    return next_dn(p)


@njit(**JIT)
def _quotient(a, b, lower):
    if not (math.isinf(a) and math.isinf(b)):
        return a / b
    same = (a > 0) == (b > 0)
    if lower:
        return 0.0 if same else -INF
    return INF if same else 0.0


@njit(**JIT)
def div_lo_hi(alo, ahi, blo, bhi):
    """``[a] / [b]`` one ulp outward (:func:`visloc.core.rounding.div_lo_hi`)."""
    if blo <= 0 and bhi >= 0:
        return -INF, INF
    lo = min(min(_quotient(alo, blo, True), _quotient(alo, bhi, True)),
             min(_quotient(ahi, blo, True), _quotient(ahi, bhi, True)))
    hi = max(max(_quotient(alo, blo, False), _quotient(alo, bhi, False)),
             max(_quotient(ahi, blo, False), _quotient(ahi, bhi, False)))
    return next_dn(lo), next_up(hi)
