"""The guaranteed core: intervals, certified geometry, HC4, separators and their kernels.

Nothing here knows about robots, maps or files: plain arrays in, plain arrays out.

- :mod:`~visloc.core.rounding`: outward-rounded scalar arithmetic and the error bounds;
- :mod:`~visloc.core.interval`: interval arithmetic over arrays (boxes ``(..., 2, 2)``);
- :mod:`~visloc.core.geometry`: the orientation predicate and segment crossings;
- :mod:`~visloc.core.hc4`: forward/backward contraction of affine constraints;
- :mod:`~visloc.core.occlusion`, :mod:`~visloc.core.range`, :mod:`~visloc.core.fov`: the
  built-in separators' kernels;
- :mod:`~visloc.core.kernels`: the compiled model over batches of pairs;
  :mod:`~visloc.core.fixpoint`: the compiled fixpoint update;
- :mod:`~visloc.core.separators`: :class:`Separator`, :class:`Occlusion`, :class:`MaxRange`,
  :class:`FieldOfView`, :class:`All`; :mod:`~visloc.core.contractors`: C_V and C_notV as
  functions.
"""

from visloc.core.contractors import candidates, contract_hidden, contract_visible
from visloc.core.interval import contains, hull, intersect, is_empty, width
from visloc.core.separators import (
    All,
    Compiled,
    Condition,
    FieldOfView,
    MaxRange,
    Occlusion,
    Separator,
    VisibilityModel,
)

__all__ = [
    "contract_visible", "contract_hidden", "candidates", "Separator", "Condition", "Occlusion",
    "MaxRange", "FieldOfView", "All", "VisibilityModel", "Compiled", "is_empty", "width", "hull",
    "intersect", "contains",
]
