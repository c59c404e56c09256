"""One-ulp steps without a library call, and the outward-rounded scalar operations on them.

:func:`next_dn` and :func:`next_up` are ``numpy.nextafter(x, -inf)`` and
``numpy.nextafter(x, +inf)`` bit for bit, computed on the bits of ``x``: IEEE 754 doubles of
one sign are ordered like their bit patterns read as integers, so the next double away from
zero is the pattern plus one and the next one toward zero the pattern minus one; the special
cases are the zeros (the next double is the smallest subnormal, ``±2**-1074``), the infinity
in the direction of the step (it stays) and NaN (it stays). ``nextafter`` is a call into the
C library (about 5 ns, the bulk of a row's rounding cost); this is a few integer operations
inlined into the caller.

They live in :mod:`visloc.core.rounding` (they are its ``dn`` and ``up``, so every
outward-rounded operation there uses them); this module re-exports them with the rounded
operations for the kernels that import them from here. ``tests/test_scale.py`` checks them
against ``nextafter`` bit for bit.
"""

from __future__ import annotations

from visloc.core.rounding import (
    add_dn,
    add_up,
    div_lo_hi,
    min_product,
    mul_lo_hi,
    next_dn,
    next_up,
)

__all__ = ["next_dn", "next_up", "add_dn", "add_up", "mul_lo_hi", "min_product",
           "div_lo_hi"]
