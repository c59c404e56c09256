"""``visloc plot``, ``visloc animate``, ``visloc plot-widths`` and ``visloc env show``.

Each simulates once (recording boxes and visibility), or, given a LOG, replays the log as
``visloc track`` does (:func:`visloc.logs.replay.track`, the same estimator options and the
log's sensor), then draws from the recorded run with :mod:`visloc.plot` on matplotlib's Agg
backend (headless; nothing is shown on screen). A log's run is drawn with its readings as
the lines of sight, its truth when it has one, and its robots' names (the header's
``robot_names``, else their indices).
"""

from __future__ import annotations

import argparse
from typing import Any

from visloc.cli.checks import (
    add_force_option,
    check_dpi,
    check_frames_memory,
    check_run_memory,
    map_inputs,
    warm_up_kernels,
)
from visloc.cli.options import (
    FIGURE_STEPS,
    add_estimator_options,
    add_point_options,
    add_simulation_options,
    estimator_from_args,
)
from visloc.errors import UserError
from visloc.text import plural

_FIG_EXTS = ".png, .svg or .pdf"


#: The simulation options, which a LOG replaces (their defaults are filled in only when
#: simulating, so that giving one with a LOG is an error).
_SIMULATION_OPTIONS = ("robots", "steps", "seed", "errors")


def _run_options(p: argparse.ArgumentParser) -> None:
    """The optional LOG, then the simulated run's options, with the defaults of ``visloc
    run`` (:data:`~visloc.cli.options.SIMULATION_DEFAULTS`) but
    :data:`~visloc.cli.options.FIGURE_STEPS` steps."""
    p.add_argument("log", nargs="?", default=None, metavar="LOG",
                   help="draw this tracked log (JSON Lines, docs/logs.md) instead of a "
                        "simulated run: replayed as 'visloc track' does, with --env when the "
                        "log names no map")
    add_simulation_options(p, steps=FIGURE_STEPS)
    p.set_defaults(env=None, **{dest: None for dest in _SIMULATION_OPTIONS})
    add_estimator_options(p)



def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "plot", help="draw the map, robots, boxes and lines of sight at one step",
        description="Simulate a run (or replay a tracked LOG as 'visloc track' does), then "
                    "draw the environment (obstacles, E- solid, E+ dashed), the true robot "
                    "positions (when known), their boxes and the lines of sight of the pairs "
                    "that see each other, at one step (default: the last).")
    _run_options(p)
    add_point_options(p)
    p.add_argument("--at", "--step", dest="at", type=int, default=None, metavar="STEP",
                   help="step to draw, 0..--steps or 0..the log's steps (default: the last)")
    p.add_argument("--dpi", type=float, default=150, help="resolution (default: 150)")
    p.add_argument("--out", required=True, metavar="FILE", help=f"output file ({_FIG_EXTS})")
    add_force_option(p, "the --out file if it exists")
    p.set_defaults(func=plot_cmd)

    a = subparsers.add_parser(
        "animate", help="animate a run (GIF, or MP4 with ffmpeg)",
        description="Simulate a run once (or replay a tracked LOG), then render one frame "
                    "every --every steps (and the last step) with the step number and the "
                    "mean box width. .gif is written with Pillow; .mp4 needs ffmpeg (e.g. "
                    "apt-get install ffmpeg).")
    _run_options(a)
    add_point_options(a)
    a.add_argument("--fps", type=float, default=20, help="frames per second (default: 20)")
    a.add_argument("--every", type=int, default=1, metavar="K",
                   help="one frame every K steps (default: 1)")
    a.add_argument("--dpi", type=float, default=80,
                   help="resolution (default: 80, i.e. 672 x 512 pixels)")
    a.add_argument("--out", required=True, metavar="FILE", help="output file (.gif or .mp4)")
    add_force_option(a, "the --out file if it exists")
    a.set_defaults(func=animate_cmd)

    w = subparsers.add_parser(
        "plot-widths", help="plot box widths over time (cm)",
        description="Simulate a run (or replay a tracked LOG), then plot the x and y box "
                    "widths over time: each robot thin, the team mean thick; --baseline adds "
                    "the odometry-only mean (same seed and trajectories, or the same log's "
                    "readings, without visibility).")
    _run_options(w)
    w.add_argument("--baseline", action="store_true",
                   help="also run without visibility and draw its mean (dashed)")
    w.add_argument("--dpi", type=float, default=150, help="resolution (default: 150)")
    w.add_argument("--out", required=True, metavar="FILE", help=f"output file ({_FIG_EXTS})")
    add_force_option(w, "the --out file if it exists")
    w.set_defaults(func=widths_cmd)


def register_env(env_subparsers: argparse._SubParsersAction) -> None:
    """Add ``visloc env show NAME|FILE --out FILE``."""
    s = env_subparsers.add_parser(
        "show", help="draw an environment to an image file",
        description="Draw an environment (built-in or file): obstacles, inner segments E- "
                    "(solid), outer segments E+ (dashed), with its counts in the title.")
    s.add_argument("env", metavar="NAME|FILE", help="E1, E2, E3 or a JSON environment file")
    s.add_argument("--dpi", type=float, default=150, help="resolution (default: 150)")
    s.add_argument("--out", required=True, metavar="FILE", help=f"output file ({_FIG_EXTS})")
    add_force_option(s, "the --out file if it exists")
    s.set_defaults(func=show_cmd)


# ----------------------------------------------------------------------------- helpers

def fill_simulation_defaults(args: argparse.Namespace) -> None:
    """Without a LOG, the simulation options not given take their defaults (those of
    ``visloc run``, :data:`~visloc.cli.options.SIMULATION_DEFAULTS`, but
    :data:`~visloc.cli.options.FIGURE_STEPS` steps); with a LOG, giving one is an error."""
    from visloc.cli.options import SIMULATION_DEFAULTS

    if args.log is not None:
        given = [dest for dest in _SIMULATION_OPTIONS if getattr(args, dest) is not None]
        if given:
            raise UserError(f"--{given[0]}: applies to a simulated run, not to the log "
                            f"{args.log} (its robots and steps are the log's)")
        return
    for dest in ("env", *_SIMULATION_OPTIONS):
        if getattr(args, dest) is None:
            setattr(args, dest, FIGURE_STEPS if dest == "steps" else SIMULATION_DEFAULTS[dest])


def _check_common(args: argparse.Namespace) -> None:
    """Check the options (after :func:`fill_simulation_defaults`)."""
    check_dpi(args.dpi)
    fill_simulation_defaults(args)
    if args.log is not None:
        return
    if args.robots < 1:
        raise UserError(f"--robots must be at least 1, got {args.robots}")
    if args.steps < 0:
        raise UserError(f"--steps must be >= 0, got {args.steps}")


def _simulate(args: argparse.Namespace, env: Any, visibility: bool = True) -> Any:
    """The run the options describe; without ``visibility``, the paper's baseline
    (:func:`~visloc.sim.run.baseline_estimator`, as ``visloc run --no-visibility``)."""
    from visloc.sim import simulate
    from visloc.sim.run import baseline_estimator

    check_run_memory(args.robots, args.steps, record=True,
                     segments=len(env.inner) + len(env.outer))
    estimator = estimator_from_args(args) if visibility else baseline_estimator()

    def run_for(steps: int, progress: bool | None = None) -> Any:
        try:
            return simulate(env, robots=args.robots, steps=steps, seed=args.seed,
                            estimator=estimator, visibility=visibility,
                            errors=args.errors, record=True, progress=progress)
        except ValueError as exc:  # e.g. no room for the robots in a user map
            raise UserError(str(exc)) from None

    # compile first (two steps of the same run), so that the progress bar's ETA leaves it out
    warm_up_kernels(f"visloc {args.command}", rehearse=lambda: run_for(min(args.steps, 2), False))
    return run_for(args.steps)


def robot_labels(n: int, names: Any = None) -> list[str]:
    """The robots' labels: ``names`` (a log header's ``robot_names``) when they are ``n``
    strings, else the indices ``"0"``, ``"1"``, ..."""
    if isinstance(names, (list, tuple)) and len(names) == n and all(
            isinstance(name, str) for name in names):
        return list(names)
    return [str(i) for i in range(n)]


class _Replay:
    """A log replayed as ``visloc track`` replays it: ``log``, ``env``, ``result`` (a
    :class:`~visloc.sim.run.RunResult` with the boxes of steps 0..K and, as
    ``visibility``, the log's readings, none at step 0) and the robots' ``labels``."""

    def __init__(self, log: Any, env: Any, result: Any, labels: list[str]):
        self.log, self.env, self.result, self.labels = log, env, result, labels


def _read_log(args: argparse.Namespace) -> tuple[Any, Any]:
    """The LOG and its map (``--env``, else the log's; :func:`visloc.logs.replay.log_environment`),
    with ``track``'s warnings on stderr."""
    import sys

    from visloc.cli.checklog import track_warnings
    from visloc.logs.format import read_log
    from visloc.logs.replay import log_environment

    log = read_log(args.log)
    env = log_environment(log, args.env)
    for line in track_warnings(log, args.env):
        print(f"visloc {args.command}: warning: {line}", file=sys.stderr)
    for line in log.emulated:  # what the log did not measure (a version 2 header)
        print(f"emulated: {line}")
    return log, env


def _replay(args: argparse.Namespace, log: Any, env: Any, estimator: Any = None,
            visibility: bool = True) -> _Replay:
    """Replay ``log`` with the estimator options as ``visloc track`` (the sensor flags over
    the log's, :func:`visloc.cli.track.with_log_sensor`; the point estimate with ``--point``),
    or with ``estimator`` when given (the baseline, with ``visibility`` False)."""
    import numpy as np

    from visloc.cli.track import _follow_points, with_log_sensor
    from visloc.core.conditions import SensorSpec
    from visloc.logs.replay import track

    if estimator is None:
        estimator, line = with_log_sensor(estimator_from_args(args, sensor=SensorSpec()),
                                          args, log)
        if line:
            print(line)
    check_run_memory(log.robots, log.steps, record=True,
                     segments=len(env.inner) + len(env.outer))
    warm_up_kernels(f"visloc {args.command}")
    result = track(log, env, estimator, visibility=visibility, progress=None)
    if estimator.point is not None:
        _follow_points(log, estimator, env, result, visibility)
    # step 0: no reading; the columns: robots, then landmarks (a version 2 log)
    none = -np.ones((1,) + log.readings.shape[1:], dtype=np.int8)
    result.visibility = np.concatenate([none, log.readings])
    return _Replay(log, env, result, log_labels(log))


def log_labels(log: Any) -> list[str]:
    """The robots' labels of a log: its ``names`` (version 2), else its ``robot_names``
    metadata (:func:`robot_labels`)."""
    return robot_labels(log.robots, list(log.names) if log.names is not None
                        else log.metadata.get("robot_names"))


def landmark_keywords(log: Any) -> dict:
    """The keywords that draw a log's landmarks (none without any)."""
    if not log.landmark_count:
        return {}
    return {"landmarks": log.landmarks, "landmark_labels": list(log.landmark_names)}


def _inputs(args: argparse.Namespace, log: Any = None) -> list[str]:
    """The files the command reads, never an output: the map (``--env``) and, with a LOG,
    the log and the map its header names (as ``visloc track``), with a grid map's image."""
    from visloc.cli.track import _inputs as track_inputs

    if getattr(args, "log", None) is None:  # a simulated run, or env show
        return map_inputs(args.env)
    return track_inputs(args, log)  # the log, --env, the log's map and a grid's image


def _check_out(args: argparse.Namespace, extensions: Any, log: Any = None) -> Any:
    """The ``--out`` path, checked before any work (the output policy: an existing file only
    with ``--force``, never the map or the log the command reads)."""
    from visloc.outputs import check_output
    from visloc.plot import check_output_path

    out = check_output_path(args.out, extensions)
    return check_output(out, "--out", extensions=extensions, overwrite=args.force,
                        inputs=_inputs(args, log))


def _check_step(at: int | None, steps: int, what: str, option: str = "--step") -> None:
    if at is not None and not 0 <= at <= steps:
        raise UserError(f"{option} {at} is outside the run: choose a step between 0 and "
                        f"{steps} ({what})")


def _save(fig: Any, path: Any, dpi: float) -> None:
    from visloc.plot import save_figure

    p = save_figure(fig, path, dpi=dpi)
    print(f"wrote {p}")


# ----------------------------------------------------------------------------- commands

def plot_cmd(args: argparse.Namespace) -> int:
    from visloc.maps.files import resolve_environment
    from visloc.plot import FIGURE_EXTENSIONS, plot_run

    _check_common(args)
    if args.log is not None:
        _check_out(args, FIGURE_EXTENSIONS)
        log, env = _read_log(args)
        _check_step(args.at, log.steps, f"the steps of {args.log}")
        out = _check_out(args, FIGURE_EXTENSIONS, log)
        r = _replay(args, log, env)
        _save(plot_run(r.result, at=args.at, env=env, labels=r.labels,
                       **landmark_keywords(log)), out, args.dpi)
        return 0
    _check_step(args.at, args.steps, "--steps", "--at")
    out = _check_out(args, FIGURE_EXTENSIONS)
    env = resolve_environment(args.env)
    result = _simulate(args, env)
    _save(plot_run(result, at=args.at, env=env), out, args.dpi)
    return 0


def animate_cmd(args: argparse.Namespace) -> int:
    from visloc.maps.files import resolve_environment
    from visloc.plot import (
        ANIMATION_EXTENSIONS,
        animate_run,
        animation_steps,
        ffmpeg_available,
    )

    _check_common(args)
    if not args.fps > 0:
        raise UserError(f"--fps must be positive, got {args.fps:g}")
    if args.every < 1:
        raise UserError(f"--every must be at least 1, got {args.every}")
    out = _check_out(args, ANIMATION_EXTENSIONS)
    if out.suffix.lower() == ".mp4" and not ffmpeg_available():  # fail before simulating
        raise UserError(f"--out {out}: writing .mp4 needs ffmpeg, which was not found; use "
                        "--out with .gif instead, or install ffmpeg (e.g. `apt-get install "
                        "ffmpeg`) and put it on PATH")
    if args.log is not None:
        log, env = _read_log(args)
        out = _check_out(args, ANIMATION_EXTENSIONS, log)
        steps, labels = log.steps, log_labels(log)
    else:
        env, steps, labels = resolve_environment(args.env), args.steps, None
    frames = len(animation_steps(steps, args.every))
    check_frames_memory(frames, args.dpi, gif=out.suffix.lower() == ".gif")
    result = _replay(args, log, env).result if args.log is not None else _simulate(args, env)
    p = animate_run(result, out, fps=args.fps, every=args.every, env=env, dpi=args.dpi,
                    progress=None, labels=labels,
                    **(landmark_keywords(log) if args.log is not None else {}))
    print(f"wrote {p} ({plural(frames, 'frame')} at {args.fps:g} fps)")
    return 0


def widths_cmd(args: argparse.Namespace) -> int:
    from visloc.maps.files import resolve_environment
    from visloc.plot import FIGURE_EXTENSIONS, plot_widths

    _check_common(args)
    out = _check_out(args, FIGURE_EXTENSIONS)
    if args.log is not None:  # the baseline: track's odometry-only widths of the same log
        from visloc.sim.run import baseline_estimator

        log, env = _read_log(args)
        out = _check_out(args, FIGURE_EXTENSIONS, log)
        result = _replay(args, log, env).result
        baseline = (_replay(args, log, env, baseline_estimator(), visibility=False).result
                    if args.baseline else None)
        _save(plot_widths(result, baseline), out, args.dpi)
        return 0
    env = resolve_environment(args.env)
    result = _simulate(args, env)
    baseline = _simulate(args, env, visibility=False) if args.baseline else None
    _save(plot_widths(result, baseline), out, args.dpi)
    return 0


def show_cmd(args: argparse.Namespace) -> int:
    from visloc.maps.files import resolve_environment
    from visloc.plot import FIGURE_EXTENSIONS, plot_environment

    check_dpi(args.dpi)
    out = _check_out(args, FIGURE_EXTENSIONS)
    _save(plot_environment(resolve_environment(args.env)), out, args.dpi)
    return 0
