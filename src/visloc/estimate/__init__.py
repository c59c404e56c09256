"""The team estimator: motion model, update schedules and inconsistency policy, composed by
:class:`Team`."""

from visloc.estimate.events import Inconsistency
from visloc.estimate.motion import MotionModel
from visloc.estimate.team import MODES, Team

__all__ = ["Team", "Inconsistency", "MODES", "MotionModel"]
