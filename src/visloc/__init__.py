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

The names below are loaded on first use (PEP 562), so that ``import visloc.cli`` (the
``visloc`` command) does not import NumPy and Numba before its Ctrl-C handling is in place.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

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


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'visloc' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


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
