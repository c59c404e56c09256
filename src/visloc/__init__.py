"""visloc: guaranteed multi-robot localization from visibility alone.

A box is a NumPy array of shape ``(..., 2, 2)``: ``box[..., axis, 0]`` the lower and
``box[..., axis, 1]`` the upper bound (axis 0 = x, axis 1 = y, metres). Segments are arrays
``(m, 2, 2)`` with ``seg[k, 0] = e1`` and ``seg[k, 1] = e2``.

Layers, each importing only those above it in this list:

- :mod:`visloc.core`: the guaranteed part (intervals, geometry, HC4, separators, kernels);
- :mod:`visloc.maps`: the environment model, map files and the built-in maps;
- :mod:`visloc.estimate`: the team estimator (:class:`Team`);
- :mod:`visloc.sim`: the simulator; :mod:`visloc.experiments`: sweeps, Table I, benchmark;
- :mod:`visloc.plot`: figures; :mod:`visloc.cli`: the command line.
"""

from visloc._version import __version__
from visloc.core import (
    All,
    Condition,
    MaxRange,
    Occlusion,
    Separator,
    VisibilityModel,
    candidates,
    contains,
    contract_hidden,
    contract_visible,
    hull,
    intersect,
    is_empty,
    width,
)
from visloc.estimate import MODES, Inconsistency, Team
from visloc.maps import BUILTIN_NAMES, Environment, builtin_environment

__all__ = [
    "__version__",
    "Environment",
    "BUILTIN_NAMES",
    "builtin_environment",
    "Team",
    "Inconsistency",
    "MODES",
    "Separator",
    "All",
    "VisibilityModel",
    "Occlusion",
    "MaxRange",
    "Condition",
    "contract_visible",
    "contract_hidden",
    "candidates",
    "is_empty",
    "width",
    "hull",
    "intersect",
    "contains",
]
