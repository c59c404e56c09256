"""The package version (one definition; ``visloc.__version__`` re-exports it)."""

__version__ = "0.2.0"
