"""The team estimator: motion model, update schedules and inconsistency policy, composed by
:class:`Team`."""

from visloc._lazy import lazy_exports

#: Where each public name lives (loaded on first use: :mod:`visloc._lazy`).
_EXPORTS = {"Team": "visloc.estimate.team", "MODES": "visloc.estimate.team",
            "Inconsistency": "visloc.estimate.events", "MotionModel": "visloc.estimate.motion",
            "Horizon": "visloc.estimate.horizons", "HeadingState": "visloc.estimate.heading"}

__all__ = list(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
