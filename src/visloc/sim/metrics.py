"""What a run is judged by: containment, widths and the paper's success rule.

**Success** (the paper's "successful tracking", Section V), read as: a run tracked when

- both final widths are at most :data:`SUCCESS_FINAL_CM` (110 cm: the paper's "final
  incertitude around 100 cm (or smaller)", the initial boxes being 100 cm wide), **or**
- the average width is at least the final width, both summed over the two axes (the paper's
  second criterion, "the imprecision is maintained and does not increase").

Read this way the paper's own Table I gives exactly the minimal teams the paper states
(8 robots in E3, 12 in E1, 16 in E2).
"""

from __future__ import annotations

__all__ = ["SUCCESS_FINAL_CM", "is_success"]

#: Final-width bound (cm, each axis) of the success rule.
SUCCESS_FINAL_CM = 110.0


def is_success(avg_x: float, avg_y: float, final_x: float, final_y: float) -> bool:
    """The success rule (module docstring): finals <= 110 cm, or average >= final."""
    if final_x <= SUCCESS_FINAL_CM and final_y <= SUCCESS_FINAL_CM:
        return True
    return avg_x + avg_y >= final_x + final_y
