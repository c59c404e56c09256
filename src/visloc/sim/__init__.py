"""The simulator: robots moving in a map, exact true visibility, bounded sensor errors, runs.

:mod:`visloc.sim.simulator` holds the simulator, :mod:`visloc.sim.run` the run loop; this
package re-exports them.
"""

from visloc.sim.run import Frame, RunResult, iterate, simulate
from visloc.sim.simulator import (
    Measurement,
    Simulator,
    characterization_violations,
    segments_hit_any,
    true_visibility,
)

__all__ = [
    "Simulator", "Measurement", "Frame", "RunResult", "simulate", "iterate", "true_visibility",
    "segments_hit_any", "characterization_violations",
]
