"""``visloc simulate``: simulate a team and write its readings (with the truth) as a log."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from visloc.cli.options import (
    add_fault_options,
    add_sensor_options,
    add_simulation_options,
    check_simulation_args,
    faults_from_args,
    sensor_from_args,
)
from visloc.errors import UserError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "simulate", help="simulate robots and write their readings as a log (JSON Lines)",
        description="Simulate point robots moving randomly in an environment, exactly as "
                    "'visloc run' does, and write what their sensors read (odometry, compass, "
                    "visibility, with the faults asked for injected) and the true positions to "
                    "a visloc log (docs/logs.md), for 'visloc track' or other tools.")
    add_simulation_options(p)
    p.add_argument("--out", required=True, metavar="LOG",
                   help="the log file to write (e.g. run.jsonl)")
    p.add_argument("--force", action="store_true", help="replace LOG if it exists")
    add_sensor_options(p)
    add_fault_options(p)
    p.set_defaults(func=run)


def simulator_options(args: argparse.Namespace) -> dict[str, Any]:
    """The :class:`~visloc.sim.simulator.Simulator` keywords the options describe."""
    return {"errors": args.errors}


def env_reference(spec: str, log_path: Path) -> str:
    """The header's ``env``: a built-in's name, or the map's path relative to the log."""
    from visloc.maps.builtins import BUILTIN_NAMES

    if spec.upper() in BUILTIN_NAMES:
        return spec.upper()
    target = os.path.abspath(spec)
    try:
        return Path(os.path.relpath(target, os.path.abspath(log_path.parent))).as_posix()
    except ValueError:  # another drive (Windows): keep it absolute
        return Path(target).as_posix()


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from visloc._version import __version__
    from visloc.cli.checks import check_run_memory, map_inputs
    from visloc.logs.format import Log, write_log
    from visloc.maps.files import resolve_environment
    from visloc.outputs import check_output
    from visloc.progress import progress
    from visloc.sim.faults import FaultInjector
    from visloc.sim.simulator import Simulator

    check_simulation_args(args)
    out = check_output(args.out, "--out", overwrite=args.force, inputs=map_inputs(args.env))
    faults = faults_from_args(args)
    sensor = sensor_from_args(args)
    env = resolve_environment(args.env)
    check_run_memory(args.robots, args.steps, record=True,
                     segments=len(env.inner) + len(env.outer))
    options = simulator_options(args)
    n, steps = args.robots, args.steps
    try:
        sim = Simulator(env, robots=n, seed=args.seed, **options)
        inject = FaultInjector(faults, sim, args.seed) if faults is not None else None
    except ValueError as exc:  # e.g. no room for the robots in a user map
        raise UserError(str(exc)) from None
    # the loop of visloc.sim.run.iterate, writing down what the estimator would be fed
    boxes = sim.initial_boxes()
    truth = np.empty((steps + 1, n, 2))
    truth[0] = sim.positions
    distances, headings = np.empty((steps, n)), np.empty((steps, n))
    readings = np.empty((steps, n, n), dtype=np.int8)
    try:
        for k in progress(range(1, steps + 1), total=steps, desc=f"{env.name} n={n}"):
            m = sim.step()
            if inject is not None:
                inject.move(k)
                m = inject.odometry(m)
            vis = sensor.readings(sim.positions, sim.headings_true, sim.visibility())
            readings[k - 1] = vis if inject is None else inject.readings(vis)
            distances[k - 1], headings[k - 1] = m.distances, m.headings
            truth[k] = sim.positions
    except ValueError as exc:  # e.g. no admissible position for a kidnap
        raise UserError(str(exc)) from None
    meta = {"generator": "visloc simulate", "visloc_version": __version__, "seed": args.seed,
            **options}
    log = Log(distance_error=sim.distance_error, heading_error=sim.heading_error,
              initial_boxes=boxes, distances=distances, headings=headings,
              readings=readings, truth=truth, env=env_reference(args.env, out),
              metadata=meta,  # the sensor: what the estimator should be told (track)
              sensor=sensor.spec if sensor.limited else None,
              faults=None if inject is None else {**faults.to_dict(),
                                                  "counts": dict(inject.counts)})
    write_log(out, log, force=args.force, option="--out")
    print(f"wrote {out}: {env.name}, {n} robots, {steps} steps, seed {args.seed}, with truth"
          + ("" if inject is None else ", with faults"))
    return 0
