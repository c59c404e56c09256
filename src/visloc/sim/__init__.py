"""The simulator: robots moving in a map, exact true visibility, bounded sensor errors, runs.

:mod:`visloc.sim.simulator` holds the simulator, :mod:`visloc.sim.run` the run loop; this
package re-exports them.
"""

from visloc._lazy import lazy_exports

#: Where each public name lives (loaded on first use: :mod:`visloc._lazy`).
_EXPORTS = {
    **dict.fromkeys(["Simulator", "Measurement", "true_visibility", "segments_hit_any",
                     "characterization_violations"], "visloc.sim.simulator"),
    **dict.fromkeys(["Frame", "RunResult", "simulate", "iterate"], "visloc.sim.run"),
}

__all__ = list(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
