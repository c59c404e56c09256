"""Figures and animations of maps and runs (functions returning matplotlib figures).

Everything lives in :mod:`visloc.plot.figures`; this package re-exports it.
"""

from visloc.plot.figures import (
    ANIMATION_EXTENSIONS,
    FIGURE_EXTENSIONS,
    STYLE,
    animate_run,
    animation_steps,
    check_output_path,
    environment_title,
    ffmpeg_available,
    new_figure,
    plot_environment,
    plot_run,
    plot_state,
    plot_widths,
    save_figure,
)

__all__ = [
    "STYLE", "FIGURE_EXTENSIONS", "ANIMATION_EXTENSIONS", "new_figure", "plot_environment",
    "plot_state", "plot_run", "plot_widths", "animate_run", "animation_steps",
    "ffmpeg_available", "check_output_path", "save_figure", "environment_title",
]
