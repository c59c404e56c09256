"""The guaranteed core: intervals, certified geometry, HC4, separators and their kernels.

Nothing here knows about robots, maps or files: plain arrays in, plain arrays out.

- :mod:`~visloc.core.compiled.rounding`: outward-rounded scalar arithmetic and the error bounds;
- :mod:`~visloc.core.interval`: interval arithmetic over arrays (boxes ``(..., 2, 2)``);
- :mod:`~visloc.core.compiled.geometry`: the orientation predicate and segment crossings;
- :mod:`~visloc.core.compiled.hc4`: forward/backward contraction of affine constraints;
- :mod:`~visloc.core.compiled.occlusion`, :mod:`~visloc.core.compiled.range`,
  :mod:`~visloc.core.compiled.fov`: the built-in separators' kernels;
- :mod:`~visloc.core.compiled.kernels`: the compiled model over batches of pairs;
  :mod:`~visloc.core.compiled.sweeps`: the compiled sweeps to a fixpoint;
- :mod:`~visloc.core.conditions`: the condition table and :class:`SensorSpec` (a sensor's
  conditions by kind, as data); :mod:`~visloc.core.compiled.measured`: the per-reading conditions;
- :mod:`~visloc.core.separators`: :class:`Separator`, :class:`Occlusion`, :class:`MaxRange`,
  :class:`FieldOfView`, :class:`DetectionZone`, :class:`MeasuredBearing`,
  :class:`MeasuredRange` and the algebra
  :class:`All` (``&``), :class:`Any` (``|``), :class:`Not` (``~``);
  :mod:`~visloc.core.contractors`: C_V and C_notV as functions.
"""

from visloc._lazy import lazy_exports

#: Where each public name lives (loaded on first use: :mod:`visloc._lazy`).
_EXPORTS = {
    **dict.fromkeys(["contract_visible", "contract_hidden", "candidates"],
                    "visloc.core.contractors"),
    **dict.fromkeys(["is_empty", "width", "hull", "intersect", "contains"],
                    "visloc.core.interval"),
    **dict.fromkeys(["Separator", "Condition", "Occlusion", "MaxRange", "FieldOfView", "All",
                     "Any", "Not", "DetectionZone", "MeasuredBearing", "MeasuredRange",
                     "VisibilityModel", "Compiled"], "visloc.core.separators"),
    "SensorSpec": "visloc.core.conditions",
}

__all__ = list(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
