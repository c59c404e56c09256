"""Recorded logs: the visloc log format, replaying a log, and outputs other tools read.

:mod:`visloc.logs.format` reads and writes the versioned JSON Lines log,
:mod:`visloc.logs.replay` replays one through the estimator (``visloc track``),
:mod:`visloc.logs.export` writes per-step boxes as CSV and box centres as TUM trajectories.
See ``docs/logs.md``.
"""

from visloc._lazy import lazy_exports

#: Where each public name lives (loaded on first use: :mod:`visloc._lazy`).
_EXPORTS = {
    **dict.fromkeys(["FORMAT", "VERSION", "Log", "LogWriter", "read_log", "write_log"],
                    "visloc.logs.format"),
    **dict.fromkeys(["track", "log_environment"], "visloc.logs.replay"),
    **dict.fromkeys(["write_boxes_csv", "write_tum"], "visloc.logs.export"),
}

__all__ = list(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
