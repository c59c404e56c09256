"""Maps: the environment model (region, obstacles, ``E-`` and ``E+``), map files, built-ins."""

from visloc.maps.builtins import BUILTIN_NAMES, builtin_environment
from visloc.maps.environment import Environment
from visloc.maps.files import load_environment, resolve_environment, save_environment

__all__ = ["Environment", "BUILTIN_NAMES", "builtin_environment", "load_environment",
           "save_environment", "resolve_environment"]
