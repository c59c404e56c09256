"""Figures and animations of maps and runs (functions returning matplotlib figures).

Everything lives in :mod:`visloc.plot.figures`; this package re-exports it.
"""

from visloc._lazy import lazy_exports

__all__ = [
    "STYLE", "FIGURE_EXTENSIONS", "ANIMATION_EXTENSIONS", "new_figure", "plot_environment",
    "plot_state", "plot_run", "plot_widths", "animate_run", "animation_steps",
    "ffmpeg_available", "check_output_path", "save_figure", "environment_title",
]

#: Where each public name lives (loaded on first use: :mod:`visloc._lazy`).
__getattr__, __dir__ = lazy_exports(__name__, dict.fromkeys(__all__, "visloc.plot.figures"))
