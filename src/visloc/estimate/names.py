"""The names of the estimator's choices, importable without NumPy or Numba (the command
line lists them in ``visloc --help`` without loading the estimator)."""

__all__ = ["MODES", "MODE_ALIASES", "mode_name", "PRIORS"]

#: The update schedules: ``"sweeps"``, visloc's sweeps over all pairs to a fixpoint (each
#: sweep contracts every pair from the same boxes), or ``"paper"``, the paper's sequential
#: pass (Algorithm 2).
MODES = ("sweeps", "paper")

#: Former names of the modes, still accepted (API, command line, recorded settings):
#: ``"fixpoint"`` is ``"sweeps"``.
MODE_ALIASES = {"fixpoint": "sweeps"}


def mode_name(mode: str) -> str:
    """The mode ``mode`` names (one of :data:`MODES`, or a former name of one:
    :data:`MODE_ALIASES`); ValueError for anything else."""
    mode = MODE_ALIASES.get(mode, mode) if isinstance(mode, str) else mode
    if mode not in MODES:
        raise ValueError(f"mode: expected one of {MODES} (or 'fixpoint', the former name of "
                         f"'sweeps'), got {mode!r}")
    return mode

#: The priors: none (the paper), the region only, or the region and the free space.
PRIORS = ("none", "region", "all")
