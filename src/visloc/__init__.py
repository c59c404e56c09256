"""visloc: guaranteed multi-robot localization from visibility alone.

A box is a NumPy array of shape ``(..., 2, 2)``: ``box[..., axis, 0]`` the lower and
``box[..., axis, 1]`` the upper bound (axis 0 = x, axis 1 = y, metres). Segments are arrays
``(m, 2, 2)`` with ``seg[k, 0] = e1`` and ``seg[k, 1] = e2``. See README.md and docs/.
"""

__version__ = "0.1.0"

from .builtins import BUILTIN_NAMES, builtin_environment
from .contractors import candidates, contract_hidden, contract_visible
from .environment import Environment
from .interval import contains, hull, intersect, is_empty, width
from .observation import Condition, Occlusion, VisibilityModel
from .team import MODES, Inconsistency, Team

__all__ = [
    "__version__",
    "Environment",
    "BUILTIN_NAMES",
    "builtin_environment",
    "Team",
    "Inconsistency",
    "MODES",
    "VisibilityModel",
    "Occlusion",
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

