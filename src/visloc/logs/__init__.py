"""Recorded logs: the visloc log format, replaying a log, and outputs other tools read.

:mod:`visloc.logs.format` reads and writes the versioned JSON Lines log,
:mod:`visloc.logs.replay` replays one through the estimator (``visloc track``),
:mod:`visloc.logs.export` writes per-step boxes as CSV and box centres as TUM trajectories.
See ``docs/logs.md``.
"""

from visloc.logs.export import write_boxes_csv, write_tum
from visloc.logs.format import FORMAT, VERSION, Log, LogWriter, read_log, write_log
from visloc.logs.replay import log_environment, track

__all__ = ["FORMAT", "VERSION", "Log", "LogWriter", "read_log", "write_log", "track",
           "log_environment", "write_boxes_csv", "write_tum"]
