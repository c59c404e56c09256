"""Command-line options shared by every command that runs the estimator or the simulator.

:func:`add_estimator_options` / :func:`estimator_from_args`: the estimator settings of
:class:`visloc.estimate.config.Estimator` (``visloc run``, ``track``, ``simulate``, ``plot``,
``animate``, ...), so that every command spells them the same way.
"""

from __future__ import annotations

import argparse

from visloc.errors import UserError
from visloc.estimate.names import MODES, PRIORS

__all__ = ["add_estimator_options", "estimator_from_args", "add_sensor_options",
           "sensor_from_args", "nonnegative_int", "positive_float",
           "add_fault_options", "faults_from_args", "add_simulation_options",
           "check_simulation_args"]


def add_simulation_options(p: argparse.ArgumentParser) -> None:
    """The simulated run's options (``visloc run``, ``visloc simulate``): ``--env``,
    ``--robots``, ``--steps``, ``--seed``, ``--errors`` (see
    :class:`~visloc.sim.simulator.Simulator`); check them with
    :func:`check_simulation_args`."""
    p.add_argument("--env", default="E3", metavar="E1|E2|E3|FILE",
                   help="built-in environment or a JSON environment file (default: E3)")
    p.add_argument("--robots", type=int, default=8, help="team size (default: 8)")
    p.add_argument("--steps", type=int, default=1500, help="number of steps K (default: 1500)")
    p.add_argument("--seed", type=nonnegative_int("--seed"), default=0,
                   help="random seed, an integer >= 0 (default: 0)")
    p.add_argument("--errors", choices=["uniform", "bounds"], default="uniform",
                   help="sensor errors uniform within their bounds (default) or at ±bound")


def check_simulation_args(args: argparse.Namespace) -> None:
    """One-line errors for simulation options argparse cannot check alone."""
    if args.robots < 1:
        raise UserError(f"--robots must be at least 1, got {args.robots}")
    if args.steps < 0:
        raise UserError(f"--steps must be >= 0, got {args.steps}")


def nonnegative_int(option: str):
    """An argparse type: an integer >= 0 (argparse's message names the option:
    ``argument --seed: expected an integer >= 0, got -1``)."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < 0:
            raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {v}")
        return v
    parse.__name__ = option
    return parse


def add_estimator_options(p: argparse.ArgumentParser) -> None:
    """The estimator's options (see :class:`~visloc.estimate.config.Estimator`)."""
    g = p.add_argument_group("estimator")
    g.add_argument("--mode", choices=list(MODES), default="fixpoint",
                   help="update: vectorized fixpoint (default) or the paper's sequential pass "
                        "(with --mode paper the default priors are none: the paper's method)")
    g.add_argument("--priors", choices=list(PRIORS), default=None,
                   help="sound priors: none (the paper), region (robots stay in the map's "
                        "bounds) or all (region and free space: robots stay outside E+); "
                        "default: all, or none with --mode paper")
    g.add_argument("--window", type=nonnegative_int("--window"), default=0, metavar="W",
                   help="fixed-lag smoothing over the last W steps (default 0: off)")
    g.add_argument("--outliers", type=nonnegative_int("--outliers"), default=0, metavar="Q",
                   help="tolerate up to Q wrong readings per robot and step (q-relaxed "
                        "intersection; default 0: the paper; fixpoint mode only)")
    g.add_argument("--no-history", dest="history", action="store_false",
                   help="with --outliers: no history detector (robots whose readings over "
                        "time contradict their box are not made suspects; docs/faults.md)")
    g.add_argument("--max-range", type=positive_float("--max-range"), default=None,
                   metavar="R", help="visibility limited to R metres: the simulated sensor "
                                     "sees no farther, and the estimator knows it "
                                     "(default: unlimited, the paper)")
    g.add_argument("--fov", type=positive_float("--fov"), default=None, metavar="DEGREES",
                   help="the cameras' full field of view, facing the direction of motion: the "
                        "simulated sensor sees only inside it, and the estimator knows it; "
                        "readings become ordered (default: 360, the paper)")
    # default None, not 0: ``visloc track`` tells "not given" (use the log's) from "0"
    g.add_argument("--fov-mount", type=float, default=None, metavar="DEGREES",
                   help="the cameras' offset from the heading (with --fov; default 0)")


def add_sensor_options(p: argparse.ArgumentParser) -> None:
    """The simulated sensor's limits, for commands without an estimator (``visloc
    simulate``): the same flags as the estimator's (:func:`add_estimator_options`)."""
    g = p.add_argument_group("sensor")
    g.add_argument("--max-range", type=positive_float("--max-range"), default=None,
                   metavar="R", help="the sensor sees no farther than R metres (default: "
                                     "unlimited)")
    g.add_argument("--fov", type=positive_float("--fov"), default=None, metavar="DEGREES",
                   help="the cameras' full field of view, facing the direction of motion "
                        "(default: 360)")
    g.add_argument("--fov-mount", type=float, default=0.0, metavar="DEGREES",
                   help="the cameras' offset from the heading (default 0)")


def sensor_from_args(args: argparse.Namespace):
    """The :class:`~visloc.sim.sensor.Sensor` the sensor options describe."""
    from visloc.sim.sensor import Sensor

    try:
        return Sensor(max_range=args.max_range, fov=args.fov, mount=args.fov_mount)
    except ValueError as exc:
        raise UserError(str(exc)) from None


def positive_float(option: str):
    """An argparse type: a finite number > 0, with an error naming ``option``."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option}: expected a number, got {text!r}") \
                from None
        if not (v > 0 and v < float("inf")):
            raise argparse.ArgumentTypeError(f"{option}: expected a finite number > 0, "
                                             f"got {text}")
        return v
    parse.__name__ = option
    return parse


def _probability(option: str):
    """An argparse type: a probability in [0, 1], with an error naming ``option``."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option}: expected a number, got {text!r}") \
                from None
        if not 0.0 <= v <= 1.0:
            raise argparse.ArgumentTypeError(f"{option}: expected a probability in [0, 1], "
                                             f"got {text}")
        return v
    parse.__name__ = option
    return parse


def add_fault_options(p: argparse.ArgumentParser) -> None:
    """Fault injection in a simulated run (:mod:`visloc.sim.faults`; docs/faults.md)."""
    g = p.add_argument_group("faults (injected in the readings fed to the estimator)")
    g.add_argument("--flip-rate", type=_probability("--flip-rate"), default=0.0, metavar="P",
                   help="each pair's visibility reading wrong with probability P (both "
                        "directions)")
    g.add_argument("--flips-per-step", type=nonnegative_int("--flips-per-step"), default=0,
                   metavar="K", help="exactly K random pairs' readings wrong at each step")
    g.add_argument("--miss-rate", type=_probability("--miss-rate"), default=0.0, metavar="P",
                   help="each reading (i about j) missing with probability P")
    g.add_argument("--odometry-fault", default=None, metavar="F[:P]",
                   help="with probability P per robot and step (default 0.01), a measured "
                        "distance F metres beyond the declared odometry bound")
    g.add_argument("--kidnap", default=None, metavar="STEP[:ROBOT[:METRES]]",
                   help="move ROBOT (default 0) by METRES (default 2) at STEP, unknown to "
                        "its odometry")


def faults_from_args(args: argparse.Namespace):
    """The :class:`~visloc.sim.faults.Faults` the parsed options describe, or ``None``."""
    from visloc.sim.faults import Faults, parse_kidnap, parse_odometry_fault

    def fail(option: str, exc: ValueError):
        reason = str(exc).split(": ", 1)[-1]
        return UserError(f"{option} {getattr(args, option[2:].replace('-', '_'))}: {reason}")

    fields = dict(flip_rate=args.flip_rate, flips_per_step=args.flips_per_step,
                  miss_rate=args.miss_rate)
    if args.odometry_fault is not None:
        try:
            fields["odometry_fault"], fields["odometry_rate"] = parse_odometry_fault(
                args.odometry_fault)
            Faults(odometry_fault=fields["odometry_fault"],
                   odometry_rate=fields["odometry_rate"])
        except ValueError as exc:
            raise fail("--odometry-fault", exc) from None
    if args.kidnap is not None:
        try:
            fields["kidnap"] = parse_kidnap(args.kidnap)
        except ValueError as exc:
            raise fail("--kidnap", exc) from None
    faults = Faults(**fields)
    return faults if faults.any else None


def estimator_from_args(args: argparse.Namespace):
    """The :class:`~visloc.estimate.config.Estimator` the parsed options describe (bad
    values: one-line errors)."""
    from visloc.estimate.config import Estimator

    priors = args.priors if args.priors is not None else (
        "none" if args.mode == "paper" else "all")
    fields = dict(mode=args.mode, priors=priors, window=args.window)
    for name in ("outliers", "max_range", "fov"):
        if getattr(args, name, None) is not None:
            fields[name] = getattr(args, name)
    if getattr(args, "fov_mount", 0.0):
        fields["mount"] = args.fov_mount
    if not getattr(args, "history", True):
        fields["history"] = False
    try:
        return Estimator(**fields)
    except ValueError as exc:
        raise UserError(str(exc)) from None
