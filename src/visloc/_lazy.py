"""Names of a package loaded on first use (PEP 562), so that importing the package (or the
``visloc`` command, for ``--version`` and ``--help``) loads neither NumPy nor Numba, nor
compiles a kernel, before something is actually used."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(package: str, exports: dict[str, str]
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package`` whose public names live in other modules:
    ``exports[name]`` is the module that defines ``name``. A name is imported on first
    access and then kept in the package's namespace; any other name is an
    ``AttributeError`` (so that ``from package import submodule`` still imports it)."""
    namespace = importlib.import_module(package).__dict__

    def __getattr__(name: str) -> Any:
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(exports))

    return __getattr__, __dir__
