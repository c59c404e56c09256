"""Outward-rounded scalar arithmetic and the error bounds of the guaranteed core.

Every compiled kernel of :mod:`visloc.core` and the array functions of
:mod:`visloc.core.interval` are built from these scalar functions (compiled with Numba,
never with fast-math: ``fastmath`` would let the compiler reassociate and contract
operations and break the rounding arguments below; a test checks it).

Rounding rules (the exact real result is always enclosed):

- ``a + b`` rounded down/up is *exact* under round-to-nearest: Knuth's TwoSum gives the
  exact error ``e = (a + b) - fl(a + b)``, and the float sum is moved one ulp only when
  ``e`` has the wrong sign. If the FPU is not rounding to nearest (importing ``codac`` sets
  round-upward), every sum is widened by one ulp, which is sound in any rounding mode.
- a product or quotient is moved one ulp outward (``nextafter``): its rounding error is
  below one ulp in any rounding mode. ``0 * inf`` counts as ``0`` (interval convention).
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

__all__ = [
    "INF", "ORIENT_ERRBOUND", "TINY", "JIT", "TRUE", "FALSE", "NO", "KERNEL_FOLDERS",
    "disk_cache_available",
    "rounds_to_nearest", "dn", "up", "next_dn",
    "next_up", "add_dn",
    "add_up", "mul_lo_hi", "min_product", "div_lo_hi", "cos_lo_hi", "sin_lo_hi", "TRIG_SLACK",
    "TURN_ERR", "nan_max",
    "nan_min",
]

INF = math.inf

#: Shewchuk's static error bound for the float ``orient2d`` determinant, ``(3 + 16 eps) eps``
#: with ``eps = 2**-53``, doubled so that it also holds when the FPU rounds in a fixed
#: direction (each of the three roundings then errs by up to one ulp, not half an ulp).
ORIENT_ERRBOUND = 2.0 * (3.0 + 16.0 * 2.0**-53) * 2.0**-53

#: Absolute slack of certified signs: products of coordinates below this may have underflowed
#: (the smallest normal double is 2.2e-308; a product of two values each >= 1e-145 is normal),
#: so a determinant within it of zero is reported as of uncertain sign.
TINY = 1e-290

#: The folders of visloc whose modules define compiled functions.
KERNEL_FOLDERS = ("core", "core/compiled", "estimate", "sim")


def disk_cache_available() -> bool:
    """Whether Numba can cache the compiled functions of every folder of
    :data:`KERNEL_FOLDERS` on disk: ``NUMBA_CACHE_DIR``, else the ``__pycache__`` beside the
    sources, else the user's cache directory must be writable (Numba's own order). If none
    is (a read-only install and no writable home), Numba refuses to define a cached function
    (``RuntimeError: cannot cache function``); visloc then compiles without the disk cache
    and warns once (:class:`visloc.errors.CacheWarning`), naming the way out."""
    import pathlib
    import warnings

    root = pathlib.Path(__file__).resolve().parents[2]
    for folder in KERNEL_FOLDERS:
        source = root / folder / "__init__.py"
        probe: dict = {}
        exec(compile("def probe():\n    return 0\n", str(source), "exec"), probe)
        try:
            njit(cache=True)(probe["probe"])  # Numba looks for a cache directory here
        except RuntimeError:
            from visloc.errors import CacheWarning

            warnings.warn(f"no writable cache directory for the compiled kernels (beside "
                          f"{root}, in the user's cache, or NUMBA_CACHE_DIR): they are "
                          f"compiled again by every process; set NUMBA_CACHE_DIR to a "
                          f"writable directory to keep them", CacheWarning, stacklevel=2)
            return False
    return True


#: Options of every compiled function of the core: cached on disk (when a cache directory
#: can be written: :func:`disk_cache_available`), no fast-math (see above), NumPy's error
#: model (division by zero gives inf/nan rather than raising).
JIT = dict(cache=disk_cache_available(), error_model="numpy", nogil=True, fastmath=False)

#: ``True`` and ``False`` for the flags one compiled function passes to another. Numba types
#: the literals ``True`` and ``False`` as two distinct types and compiles the callee, and
#: every callee it passes the flag on to, once for each; NumPy booleans are values of one
#: type, ``bool``: one compilation serves both (the same code, the same results). Likewise
#: the kernels pass ints as ``numpy.int64`` values, not literals (:data:`NO`).
TRUE, FALSE = np.bool_(True), np.bool_(False)
#: ``-1`` ("none": no segment, no reading) as an int64 value, not a literal (see :data:`TRUE`).
NO = np.int64(-1)

_ONE = np.float64(1.0)
_THREE = np.float64(3.0)
_TIE_BREAKER = np.float64(2.0**-53 * (1.0 + 2.0**-7))  # 1 + this rounds up only to nearest


def rounds_to_nearest() -> bool:
    """Whether the FPU currently rounds to nearest (some libraries switch it: importing
    ``codac`` sets round-upward). Sums are rounded exactly only under round-to-nearest;
    otherwise every sum is widened by one ulp."""
    return bool((_ONE + _TIE_BREAKER == 1.0 + 2.0**-52) & (_ONE / _THREE == 0.3333333333333333))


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


#: The next float below / above ``x``: ``numpy.nextafter(x, ∓inf)`` bit for bit, on the bits
#: of ``x`` instead of a C library call (``tests/test_scale.py`` checks the equality).
dn = next_dn
up = next_up


@njit(**JIT)
def add_dn(a, b, nearest):
    """``a + b`` rounded toward ``-inf``: exact when TwoSum says the float sum is not above
    the real one (``nearest``: the FPU rounds to nearest; otherwise one ulp down)."""
    s = a + b
    if math.isinf(a) or math.isinf(b):
        return s  # inf + finite is exact (inf - inf is nan: an empty bound, kept as nan)
    if not nearest:
        return dn(s)
    bb = s - a
    e = (a - (s - bb)) + (b - bb)
    if e < 0 or e != e:
        return dn(s)
    return s


@njit(**JIT)
def add_up(a, b, nearest):
    """``a + b`` rounded toward ``+inf`` (see :func:`add_dn`)."""
    s = a + b
    if math.isinf(a) or math.isinf(b):
        return s
    if not nearest:
        return up(s)
    bb = s - a
    e = (a - (s - bb)) + (b - bb)
    if e > 0 or e != e:
        return up(s)
    return s


@njit(**JIT)
def _zero_nan(p):
    return 0.0 if p != p else p


@njit(**JIT)
def mul_lo_hi(alo, ahi, blo, bhi):
    """``[a] * [b]``: min and max of the four endpoint products, one ulp outward
    (``0 * inf = 0``)."""
    p0 = _zero_nan(alo * blo)
    p1 = _zero_nan(alo * bhi)
    p2 = _zero_nan(ahi * blo)
    p3 = _zero_nan(ahi * bhi)
    return dn(min(min(p0, p1), min(p2, p3))), up(max(max(p0, p1), max(p2, p3)))


@njit(**JIT)
def _fmin(a, b):
    if a != a:
        return b
    if b != b:
        return a
    return a if a < b else b


@njit(**JIT)
def min_product(alo, ahi, xlo, xhi):
    """Lower bound of ``[a] * [x]`` rounded down (``0 * inf`` counts as 0)."""
    p = _fmin(_fmin(alo * xlo, alo * xhi), _fmin(ahi * xlo, ahi * xhi))
    if p != p:
        p = 0.0
    return dn(p)


@njit(**JIT)
def _quotient(a, b, lower):
    """One endpoint quotient ``a / b``; ``±inf / ±inf`` stands for its limit set, ``[0, inf]``
    (same signs) or ``[-inf, 0]`` (opposite signs): the lower or upper end of it."""
    if not (math.isinf(a) and math.isinf(b)):
        return a / b
    same = (a > 0) == (b > 0)
    if lower:
        return 0.0 if same else -INF
    return INF if same else 0.0


@njit(**JIT)
def div_lo_hi(alo, ahi, blo, bhi):
    """``[a] / [b]``, one ulp outward; the whole line where ``0 ∈ [b]``."""
    if blo <= 0 and bhi >= 0:
        return -INF, INF
    lo = min(min(_quotient(alo, blo, TRUE), _quotient(alo, bhi, TRUE)),
             min(_quotient(ahi, blo, TRUE), _quotient(ahi, bhi, TRUE)))
    hi = max(max(_quotient(alo, blo, FALSE), _quotient(alo, bhi, FALSE)),
             max(_quotient(ahi, blo, FALSE), _quotient(ahi, bhi, FALSE)))
    return dn(lo), up(hi)


@njit(**JIT)
def nan_max(a, b):
    """``max`` that propagates NaN."""
    if a != a or b != b:
        return np.nan
    return a if a > b else b


@njit(**JIT)
def nan_min(a, b):
    """``min`` that propagates NaN."""
    if a != a or b != b:
        return np.nan
    return a if a < b else b


# Absolute error allowance for libm's cos/sin on [-1, 1] (glibc: < 1 ulp, i.e. < 2.3e-16).
TRIG_SLACK = 4.0 * 2.0**-52
_TWO_PI = 2.0 * math.pi

#: Relative error, in turns, of ``(t - phase) / fl(2 pi)`` computed in floats: fl(2 pi) errs by
#: < 2**-53 relative, the difference and the quotient by half an ulp each; 8 eps covers all
#: three with room (and any rounding mode).
TURN_ERR = 8.0 * 2.0**-52


@njit(**JIT)
def _has_phase(lo, hi, phase):
    """Whether ``[lo, hi]`` may contain a point ``phase + 2 k pi`` (True where unsure).

    With ``u = (lo - phase) / 2 pi`` and ``v = (hi - phase) / 2 pi`` known to within
    ``δ = TURN_ERR (1 + max(|u|, |v|))`` turns, an integer ``k`` in ``[u, v]`` exists only if
    ``floor(v + δ) >= ceil(u - δ)``. For huge angles ``δ`` exceeds a turn and every interval
    counts as containing the extremum: the enclosure widens to ``[-1, 1]``, never misses.
    """
    u = (lo - phase) / _TWO_PI
    v = (hi - phase) / _TWO_PI
    delta = TURN_ERR * (1.0 + nan_max(abs(u), abs(v)))
    return np.floor(v + delta) >= np.ceil(u - delta)


@njit(**JIT)
def _trig_lo_hi(lo, hi, v0, v1, top, bottom):
    """Enclosure of ``f([lo, hi])`` from the endpoint values ``v0 = f(lo)``, ``v1 = f(hi)``:
    widened by the libm error bound, ``+1`` where the interval contains ``top + 2k pi``,
    ``-1`` where it contains ``bottom + 2k pi``."""
    a = nan_min(v0, v1) - TRIG_SLACK
    b = nan_max(v0, v1) + TRIG_SLACK
    full = (hi - lo) >= _TWO_PI
    if full or _has_phase(lo, hi, top):
        b = 1.0
    if full or _has_phase(lo, hi, bottom):
        a = -1.0
    return nan_max(a, -1.0), nan_min(b, 1.0)


@njit(**JIT)
def cos_lo_hi(lo, hi):
    """Enclosure of ``{cos t : t in [lo, hi]}`` (maximum at ``2k pi``, minimum at
    ``(2k+1) pi``)."""
    return _trig_lo_hi(lo, hi, math.cos(lo), math.cos(hi), 0.0, math.pi)


@njit(**JIT)
def sin_lo_hi(lo, hi):
    """Enclosure of ``{sin t : t in [lo, hi]}`` (maximum at ``pi/2 + 2k pi``, minimum at
    ``-pi/2 + 2k pi``)."""
    return _trig_lo_hi(lo, hi, math.sin(lo), math.sin(hi), 0.5 * math.pi, -0.5 * math.pi)
