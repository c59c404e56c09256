"""The simulator: robots moving in a map, exact true visibility, bounded sensor errors, runs.

:mod:`visloc.sim.run` holds the simulator and the run loop; this package re-exports them.
"""

from visloc.sim.run import (
    Frame,
    Measurement,
    RunResult,
    Simulator,
    characterization_violations,
    iterate,
    segments_hit_any,
    simulate,
    true_visibility,
)

__all__ = [
    "Simulator", "Measurement", "Frame", "RunResult", "simulate", "iterate", "true_visibility",
    "segments_hit_any", "characterization_violations",
]
