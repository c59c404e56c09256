"""Command-line options shared by every command that runs the estimator or the simulator.

:func:`add_estimator_options` / :func:`estimator_from_args`: the estimator settings of
:class:`visloc.estimate.config.Estimator` (``visloc run``, ``track``, ``simulate``, ``plot``,
``animate``, ...), so that every command spells them the same way.
"""

from __future__ import annotations

import argparse
import math

from visloc.errors import UserError
from visloc.estimate.names import MODE_ALIASES, MODES, PRIORS

__all__ = ["add_estimator_options", "estimator_from_args", "add_sensor_options",
           "sensor_from_args", "sensor_spec_from_args", "add_compare_option", "check_compare",
           "nonnegative_int", "positive_float",
           "add_fault_options", "faults_from_args", "add_simulation_options",
           "check_simulation_args", "add_point_options", "SIMULATION_DEFAULTS", "FIGURE_STEPS"]


#: The simulated run's defaults, the same for every command that simulates (``run``,
#: ``simulate``, ``plot``, ``animate``, ``plot-widths``): the paper's E3 with its minimal
#: team of 8, seed 0, uniform errors, and the paper's 1500 steps. The figure commands alone
#: default to :data:`FIGURE_STEPS` steps, because they record every box and draw it.
SIMULATION_DEFAULTS = {"env": "E3", "robots": 8, "steps": 1500, "seed": 0,
                       "errors": "uniform"}

#: ``--steps`` of ``plot``, ``animate`` and ``plot-widths`` (a figure in a few seconds).
FIGURE_STEPS = 300


def add_simulation_options(p: argparse.ArgumentParser, steps: int | None = None) -> None:
    """The simulated run's options (``visloc run``, ``visloc simulate``, the figures):
    ``--env``, ``--robots``, ``--steps``, ``--seed``, ``--errors`` (see
    :class:`~visloc.sim.simulator.Simulator`) with :data:`SIMULATION_DEFAULTS` (``steps``:
    another default for ``--steps``); check them with :func:`check_simulation_args`."""
    d = SIMULATION_DEFAULTS
    steps = d["steps"] if steps is None else steps
    p.add_argument("--env", default=d["env"], metavar="E1|E2|E3|FILE",
                   help=f"built-in environment or a JSON environment file (default: {d['env']})")
    p.add_argument("--robots", type=int, default=d["robots"],
                   help=f"team size (default: {d['robots']})")
    p.add_argument("--steps", type=int, default=steps,
                   help=f"number of steps K (default: {steps})")
    p.add_argument("--seed", type=nonnegative_int("--seed"), default=d["seed"],
                   help=f"random seed, an integer >= 0 (default: {d['seed']})")
    p.add_argument("--errors", choices=["uniform", "bounds", "bias"], default=d["errors"],
                   help="sensor errors uniform within their bounds (default), at ±bound, or "
                        "bias: one constant error per robot, drawn once within the bounds")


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
    g.add_argument("--mode", choices=[*MODES, *MODE_ALIASES], default="sweeps",
                   type=lambda v: MODE_ALIASES.get(v, v),
                   help="update: sweeps over all pairs to a fixpoint (default; 'fixpoint' is "
                        "its former name) or the paper's sequential pass (with --mode paper "
                        "the default priors are none: the paper's method)")
    g.add_argument("--priors", choices=list(PRIORS), default=None,
                   help="sound priors: none (the paper), region (robots stay in the map's "
                        "bounds) or all (region and free space: robots stay outside E+); "
                        "default: all, or none with --mode paper")
    g.add_argument("--window", type=nonnegative_int("--window"), default=0, metavar="W",
                   help="fixed-lag smoothing over the last W steps (default 0: off)")
    g.add_argument("--outliers", type=nonnegative_int("--outliers"), default=0, metavar="Q",
                   help="tolerate up to Q wrong readings per robot and step (q-relaxed "
                        "intersection; default 0: the paper; sweeps mode only)")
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


def add_point_options(p: argparse.ArgumentParser) -> None:
    """The point estimator's options (``--point``, ``--particles``; docs/estimator.md)."""
    g = p.add_argument_group("point estimate")
    g.add_argument("--point", choices=["particles"], default=None,
                   help="also estimate a point and its covariance inside the boxes, with "
                        "particles confined to them (default: boxes only)")
    g.add_argument("--particles", type=nonnegative_int("--particles"), default=500,
                   metavar="P", help="particles per robot of --point particles (default 500)")


def add_compare_option(p: argparse.ArgumentParser) -> None:
    """``--compare particles``: the peer baseline (:mod:`visloc.sim.peer`) on the same
    readings, beside the boxes (``visloc run`` and ``visloc track``)."""
    p.add_argument("--compare", choices=["particles"], default=None,
                   help="also run an unconstrained cooperative particle filter on the same "
                        "readings (--particles per robot) and print its RMSE, its hull's "
                        "containment (both need the truth) and its time (docs/estimator.md)")


def check_compare(args: argparse.Namespace) -> None:
    """``--compare`` needs the readings: a one-line error before any work."""
    if args.compare is not None and args.no_visibility:
        raise UserError(f"--compare {args.compare}: needs visibility (the filter weighs the "
                        "readings)")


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
    g.add_argument("--fov-mount", type=float, default=None, metavar="DEGREES",
                   help="the cameras' offset from the heading (with --fov; default 0)")


#: The sensor flags, the :class:`~visloc.core.conditions.SensorSpec` limit each builds, and
#: its argparse destination.
SENSOR_FLAGS = {"--max-range": ("max_range", "max_range"), "--fov": ("fov", "fov"),
                "--fov-mount": ("mount", "fov_mount")}


def sensor_spec_from_args(args: argparse.Namespace, base=None):
    """The :class:`~visloc.core.conditions.SensorSpec` the sensor flags (``--max-range``,
    ``--fov``, ``--fov-mount``) build: occlusion, then the limits given. ``base`` (a spec,
    e.g. a log's): the limits of the flags not given are its. A mount without a field of
    view is a :class:`UserError` naming ``--fov-mount``."""
    values = {}
    for limit, dest in SENSOR_FLAGS.values():
        v = getattr(args, dest, None)
        values[limit] = getattr(base, limit) if v is None and base is not None else v
    if values["fov"] is None and values["mount"] is not None and values["mount"] != 0:
        raise UserError(f"--fov-mount {values['mount']:g}: needs --fov (a camera with a field "
                        "of view)")
    from visloc.core.conditions import SensorSpec

    try:
        if base is not None:  # its occlusion and other conditions (a detection zone) kept
            return base.with_limits(values["max_range"], values["fov"], values["mount"] or 0.0)
        return SensorSpec.from_limits(values["max_range"], values["fov"],
                                      values["mount"] or 0.0)
    except ValueError as exc:  # "fov: expected ..." -> "--fov: expected ..."
        name, reason = str(exc).split(": ", 1)
        flag = {limit: flag for flag, (limit, _) in SENSOR_FLAGS.items()}.get(name, name)
        raise UserError(f"{flag}: {reason}") from None


def sensor_from_args(args: argparse.Namespace):
    """The :class:`~visloc.sim.sensor.Sensor` the sensor options describe
    (:func:`sensor_spec_from_args`)."""
    from visloc.sim.sensor import Sensor

    return Sensor(sensor_spec_from_args(args))


def number_type(option: str, accept, expected: str, *, name_option: bool = False):
    """An argparse type: a number ``v`` with ``accept(v)`` true (``expected`` says which, in
    the message; NaN is refused by every test below). argparse's message names ``option``
    once (``argument --max-range: expected a finite number > 0, got 0``); with
    ``name_option`` the message names it too."""
    head = f"{option}: " if name_option else ""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{head}expected a number, got {text!r}") \
                from None
        if not accept(v):
            raise argparse.ArgumentTypeError(f"{head}expected {expected}, got {text}")
        return v
    parse.__name__ = option
    return parse


def whole_numbers(text: str, option: str) -> list[int]:
    """``option``'s comma-separated whole numbers, each >= 2 (UserError otherwise)."""
    try:
        vals = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise UserError(f"{option}: expected comma-separated integers, got {text!r}") from None
    if not vals or any(v < 2 for v in vals):
        raise UserError(f"{option}: every value must be >= 2, got {text!r}")
    return vals


def positive_float(option: str):
    """An argparse type: a finite number > 0 (:func:`number_type`)."""
    return number_type(option, lambda v: 0 < v < math.inf, "a finite number > 0")


def nonnegative_float(option: str):
    """An argparse type: a finite number >= 0 (:func:`number_type`)."""
    return number_type(option, lambda v: 0 <= v < math.inf, "a finite number >= 0")


def fraction(option: str):
    """An argparse type: a fraction ``0 < q <= 1`` (:func:`number_type`)."""
    return number_type(option, lambda v: 0 < v <= 1, "a fraction 0 < q <= 1")


def _probability(option: str):
    """An argparse type: a probability in [0, 1], with an error naming ``option``."""
    return number_type(option, lambda v: 0.0 <= v <= 1.0, "a probability in [0, 1]",
                       name_option=True)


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
        steps = getattr(args, "steps", None)
        if steps is not None and fields["kidnap"].step > steps:
            raise UserError(f"--kidnap {args.kidnap}: step {fields['kidnap'].step} is after "
                            f"the run's last step ({steps}, --steps)")
    faults = Faults(**fields)
    return faults if faults.any else None


def estimator_from_args(args: argparse.Namespace, sensor=None):
    """The :class:`~visloc.estimate.config.Estimator` the parsed options describe (bad
    values: one-line errors); its sensor is :func:`sensor_spec_from_args`'s, or ``sensor``
    if given."""
    from visloc.estimate.config import Estimator
    priors = args.priors if args.priors is not None else (
        "none" if args.mode == "paper" else "all")
    fields = dict(mode=args.mode, priors=priors, window=args.window,
                  sensor=sensor_spec_from_args(args) if sensor is None else sensor)
    if getattr(args, "outliers", None) is not None:
        fields["outliers"] = args.outliers
    if not getattr(args, "history", True):
        fields["history"] = False
    if getattr(args, "point", None) is not None:
        fields["point"], fields["particles"] = args.point, args.particles
    try:
        return Estimator(**fields)
    except ValueError as exc:
        raise UserError(str(exc)) from None
