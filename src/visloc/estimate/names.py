"""The names of the estimator's choices, importable without NumPy or Numba (the command
line lists them in ``visloc --help`` without loading the estimator)."""

__all__ = ["MODES", "PRIORS"]

#: The update schedules: visloc's fixpoint sweeps, or the paper's sequential pass.
MODES = ("fixpoint", "paper")

#: The priors: none (the paper), the region only, or the region and the free space.
PRIORS = ("none", "region", "all")
