"""``visloc check-log LOG [--env MAP]``: a log against its map and its own declared bounds.

Exit status: 0 when nothing was found, 1 when something was (one line per kind of finding,
with its count, on standard output), 2 when the log or the map cannot be read (one error
line, as for every command). :func:`track_warnings` gives the cheap checks' lines that
``visloc track`` prints as warnings before replaying.
"""

from __future__ import annotations

import argparse
from typing import Any

from visloc.errors import UserError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "check-log", help="check a log against its map and its declared bounds",
        description="Check a visloc log (docs/logs.md) against its map and its own declared "
                    "bounds: the truth inside the region and outside the solid region, "
                    "odometry and compass within their declared bounds, readings that agree "
                    "with exact visibility (these with the truth only), distances no longer "
                    "than the map's diagonal, initial boxes in the region, and the map given "
                    "with --env the same as the log's env. One line per kind of finding with "
                    "its count. Exit status: 0 nothing found, 1 findings, 2 the log or the "
                    "map cannot be read.")
    p.add_argument("log", metavar="LOG", help="the log file (e.g. run.jsonl)")
    p.add_argument("--env", metavar="E1|E2|E3|FILE", default=None,
                   help="the map (default: the log's 'env'); compared with the log's 'env'")
    p.set_defaults(func=run)


def findings_for(log: Any, env_spec: str | None, cheap: bool) -> tuple[Any, list]:
    """The map of the replay (:func:`~visloc.logs.replay.log_environment`) and the findings
    of :func:`~visloc.logs.check.check_log`; the log's own map is loaded to be compared only
    when ``env_spec`` is given and the log names one that can be loaded (one that cannot is
    a finding)."""
    from visloc.logs.check import Finding, check_log
    from visloc.logs.replay import log_environment, log_sensor

    env = log_environment(log, env_spec)
    log_env, extra = None, []
    if env_spec is not None and log.env is not None:
        try:
            log_env = log_environment(log, None)
        except UserError as exc:
            extra.append(Finding("map", 1, f"the log's env cannot be loaded to compare with "
                                           f"the map given: {exc}"))
    sensor = log_sensor(log)
    found = check_log(log, env, log_env=log_env, cheap=cheap,
                      sensor_limited=sensor is not None)
    return env, extra + found


def track_warnings(log: Any, env_spec: str | None) -> list[str]:
    """The cheap checks' findings, as the lines ``visloc track`` warns with."""
    _, found = findings_for(log, env_spec, cheap=True)
    name = log.path or "<log>"
    return [f"{name}: {f.line()} (visloc check-log {name} for all the checks)" for f in found]


def run(args: argparse.Namespace) -> int:
    from visloc.logs.format import read_log

    log = read_log(args.log)
    env, found = findings_for(log, args.env, cheap=False)
    m = log.landmark_count
    what = (f"{log.robots} robot{'s' if log.robots != 1 else ''}, "
            + (f"{m} landmark{'s' if m != 1 else ''}, " if m else "")
            + f"{log.steps} step{'s' if log.steps != 1 else ''}, map {env.name}, "
            + ("with truth" if log.truth is not None else "no truth (the bounds that need "
               "the truth are not checked)"))
    for line in log.emulated:  # what the log did not measure (a version 2 header)
        print(f"{args.log}: emulated: {line}")
    for f in found:
        print(f"{args.log}: {f.line()}")
    if not found:
        print(f"{args.log}: OK: {what}")
        return 0
    kinds = len(found)
    print(f"{args.log}: {kinds} kind{'s' if kinds != 1 else ''} of finding: {what}")
    return 1
