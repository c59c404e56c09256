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

The names below are loaded on first use (PEP 562, :mod:`visloc._lazy`; so are those of the
sub-packages), so that ``import visloc.cli`` (the ``visloc`` command) imports neither NumPy
nor Numba before its Ctrl-C handling is in place, and ``visloc --version`` none at all.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from visloc._lazy import lazy_exports
from visloc._version import __version__

#: Where each public name lives.
_EXPORTS = {
    **dict.fromkeys(["All", "Condition", "FieldOfView", "MaxRange", "Occlusion", "Separator",
                     "VisibilityModel", "candidates", "contains", "contract_hidden",
                     "contract_visible", "hull", "intersect", "is_empty", "width"], "visloc.core"),
    **dict.fromkeys(["MODES", "Inconsistency", "Team"], "visloc.estimate"),
    **dict.fromkeys(["BUILTIN_NAMES", "Environment", "builtin_environment"], "visloc.maps"),
}

__all__ = ["__version__", *_EXPORTS]


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)


if TYPE_CHECKING:  # for type checkers and IDEs
    from visloc.core import (  # noqa: F401
        All,
        Condition,
        FieldOfView,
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
    from visloc.estimate import MODES, Inconsistency, Team  # noqa: F401
    from visloc.maps import BUILTIN_NAMES, Environment, builtin_environment  # noqa: F401
