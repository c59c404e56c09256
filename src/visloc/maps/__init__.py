"""Maps: the environment model (region, obstacles, ``E-`` and ``E+``), map files, built-ins."""

from visloc._lazy import lazy_exports

#: Where each public name lives (loaded on first use: :mod:`visloc._lazy`).
_EXPORTS = {
    "Environment": "visloc.maps.environment",
    **dict.fromkeys(["BUILTIN_NAMES", "builtin_environment"], "visloc.maps.builtins"),
    **dict.fromkeys(["load_environment", "save_environment", "resolve_environment"],
                    "visloc.maps.files"),
}

__all__ = list(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
