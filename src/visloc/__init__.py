"""visloc: guaranteed multi-robot localization from visibility alone."""

__version__ = "0.1.0"
