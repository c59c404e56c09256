"""Command-line options shared by every command that runs the estimator or the simulator.

:func:`add_estimator_options` / :func:`estimator_from_args`: the estimator settings of
:class:`visloc.estimate.config.Estimator` (``visloc run``, ``track``, ``simulate``, ``plot``,
``animate``, ...), so that every command spells them the same way.
"""

from __future__ import annotations

import argparse

from visloc.errors import UserError
from visloc.estimate.config import MODES, PRIORS, Estimator

__all__ = ["add_estimator_options", "estimator_from_args", "nonnegative_int"]


def nonnegative_int(option: str):
    """An argparse type: an integer >= 0, with an error naming ``option``."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{option}: expected an integer, got {text!r}") from None
        if v < 0:
            raise argparse.ArgumentTypeError(f"{option}: expected an integer >= 0, got {v}")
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


def estimator_from_args(args: argparse.Namespace) -> Estimator:
    """The :class:`Estimator` the parsed options describe (bad values: one-line errors)."""
    priors = args.priors if args.priors is not None else (
        "none" if args.mode == "paper" else "all")
    fields = dict(mode=args.mode, priors=priors, window=args.window)
    for name in ("outliers", "max_range", "fov"):
        if getattr(args, name, None) is not None:
            fields[name] = getattr(args, name)
    try:
        return Estimator(**fields)
    except ValueError as exc:
        raise UserError(str(exc)) from None
