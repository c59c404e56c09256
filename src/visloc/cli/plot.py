"""``visloc plot``, ``visloc animate``, ``visloc plot-widths`` and ``visloc env show``.

Each simulates once (recording boxes and visibility), then draws from the recorded run with
:mod:`visloc.plot` on matplotlib's Agg backend (headless; nothing is shown on screen).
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


def _run_options(p: argparse.ArgumentParser) -> None:
    """The simulated run's options, with the defaults of ``visloc run``
    (:data:`~visloc.cli.options.SIMULATION_DEFAULTS`) but
    :data:`~visloc.cli.options.FIGURE_STEPS` steps."""
    add_simulation_options(p, steps=FIGURE_STEPS)
    add_estimator_options(p)



def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "plot", help="draw the map, robots, boxes and lines of sight at one step",
        description="Simulate a run, then draw the environment (obstacles, E- solid, E+ "
                    "dashed), the true robot positions, their boxes and the lines of sight "
                    "of the pairs that see each other, at one step (default: the last).")
    _run_options(p)
    add_point_options(p)
    p.add_argument("--at", type=int, default=None, metavar="STEP",
                   help="step to draw, 0..--steps (default: the last)")
    p.add_argument("--dpi", type=float, default=150, help="resolution (default: 150)")
    p.add_argument("--out", required=True, metavar="FILE", help=f"output file ({_FIG_EXTS})")
    add_force_option(p, "the --out file if it exists")
    p.set_defaults(func=plot_cmd)

    a = subparsers.add_parser(
        "animate", help="animate a run (GIF, or MP4 with ffmpeg)",
        description="Simulate a run once, then render one frame every --every steps (and the "
                    "last step) with the step number and the mean box width. .gif is "
                    "written with Pillow; .mp4 needs ffmpeg (e.g. apt-get install ffmpeg).")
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
        description="Simulate a run, then plot the x and y box widths over time: each robot "
                    "thin, the team mean thick; --baseline adds the odometry-only mean "
                    "(same seed and trajectories, no visibility).")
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

def _check_common(args: argparse.Namespace) -> None:
    if args.robots < 1:
        raise UserError(f"--robots must be at least 1, got {args.robots}")
    if args.steps < 0:
        raise UserError(f"--steps must be >= 0, got {args.steps}")
    check_dpi(args.dpi)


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


def _check_out(args: argparse.Namespace, extensions: Any) -> Any:
    """The ``--out`` path, checked before any work (the output policy: an existing file only
    with ``--force``, never the map the command reads)."""
    from visloc.outputs import check_output
    from visloc.plot import check_output_path

    out = check_output_path(args.out, extensions)
    return check_output(out, "--out", extensions=extensions, overwrite=args.force,
                        inputs=map_inputs(args.env))


def _save(fig: Any, path: Any, dpi: float) -> None:
    from visloc.plot import save_figure

    p = save_figure(fig, path, dpi=dpi)
    print(f"wrote {p}")


# ----------------------------------------------------------------------------- commands

def plot_cmd(args: argparse.Namespace) -> int:
    from visloc.maps.files import resolve_environment
    from visloc.plot import FIGURE_EXTENSIONS, plot_run

    _check_common(args)
    if args.at is not None and not 0 <= args.at <= args.steps:
        raise UserError(f"--at {args.at} is outside the run: choose a step between 0 and "
                        f"{args.steps} (--steps)")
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
    frames = len(animation_steps(args.steps, args.every))
    check_frames_memory(frames, args.dpi, gif=out.suffix.lower() == ".gif")
    if out.suffix.lower() == ".mp4" and not ffmpeg_available():  # fail before simulating
        raise UserError(f"--out {out}: writing .mp4 needs ffmpeg, which was not found; use "
                        "--out with .gif instead, or install ffmpeg (e.g. `apt-get install "
                        "ffmpeg`) and put it on PATH")
    env = resolve_environment(args.env)
    result = _simulate(args, env)
    p = animate_run(result, out, fps=args.fps, every=args.every, env=env, dpi=args.dpi,
                    progress=None)
    print(f"wrote {p} ({plural(frames, 'frame')} at {args.fps:g} fps)")
    return 0


def widths_cmd(args: argparse.Namespace) -> int:
    from visloc.maps.files import resolve_environment
    from visloc.plot import FIGURE_EXTENSIONS, plot_widths

    _check_common(args)
    out = _check_out(args, FIGURE_EXTENSIONS)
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
