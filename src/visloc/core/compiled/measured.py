"""Compiled kernels of the per-reading conditions: a measured bearing and a measured range.

A camera detection of j by i may come with a bearing interval ``[β_lo, β_hi]`` (in i's
camera frame) and a range interval ``[ρ_lo, ρ_hi]`` (DESIGN.md §10: cones and rings); both
differ for every pair and step, so they are per-reading parameters (the ``rd`` of
:func:`visloc.core.compiled.kernels.condition`), not a row's.

- bearing: ``v = x_j − x_i`` lies in the cone of angles ``θ + [β_lo, β_hi]`` for the true
  camera axis ``θ ∈ [θ_lo, θ_hi]``. *holds*: ``v`` in the cone ``[θ_lo + β_lo, θ_hi + β_hi]``
  (outward-rounded); *fails*: ``v`` outside ``[θ_hi + β_lo, θ_lo + β_hi]`` (inward-rounded).
  That is the field-of-view condition of a zero half-angle about the shifted axis interval:
  :func:`visloc.core.compiled.fov.cone_angles` and :func:`visloc.core.compiled.fov.fov_pair`
  do the rest.
- range: ``ρ_lo <= |x_j − x_i| <= ρ_hi``. *holds*: the holds side of a max range ``ρ_hi``,
  then the fails side of a max range ``ρ_lo`` (``|v| >= ρ_lo``, closed); *fails*: the hull
  of the union of ``|v| <= ρ_lo`` (holds side of ``ρ_lo``) and ``|v| >= ρ_hi`` (fails side of
  ``ρ_hi``); :func:`visloc.core.compiled.range.range_pair` does both. ``ρ_lo <= 0`` has no
  inner disc.

A NaN parameter means "no measurement" for that reading: the condition is then absent (it
holds everywhere): *holds* removes nothing, *fails* is empty (it cannot fail), so it adds
nothing to a "not seen" reading's union of failing conditions.
"""

from __future__ import annotations

from numba import njit

from visloc.core.compiled.fov import cone_angles
from visloc.core.compiled.rounding import FALSE, JIT, TRUE, add_dn, add_up

__all__ = ["bearing_cone", "measured"]


@njit(**JIT)
def measured(rd, c):
    """Whether the per-reading parameters ``rd[c]`` ``(lo, hi)`` are a measurement (no NaN)."""
    return rd[c, 0] == rd[c, 0] and rd[c, 1] == rd[c, 1]


@njit(**JIT)
def bearing_cone(axlo, axhi, lo, hi, holds, nearest):
    """The cone ``[a, b]`` of a bearing ``[lo, hi]`` measured from a camera axis in
    ``[axlo, axhi]``: holds ``[axlo + lo, axhi + hi]`` (outward), fails
    ``[axhi + lo, axlo + hi]`` (inward; ``a > b``: the axis is too uncertain to fail), by
    :func:`visloc.core.compiled.fov.cone_angles` with a zero half-angle."""
    if holds:
        return cone_angles(add_dn(axlo, lo, nearest), add_up(axhi, hi, nearest), 0.0, TRUE,
                           nearest)
    return cone_angles(add_dn(axlo, hi, nearest), add_up(axhi, lo, nearest), 0.0, FALSE,
                       nearest)
