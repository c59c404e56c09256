"""Compile the kernels once, on tiny inputs, and say so on a terminal the first time.

Numba compiles each kernel on its first call and caches the machine code on disk
(``__pycache__`` beside the sources), so only the first run after installing pays for it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["warm_up"]

_warm = False


def warm_up() -> None:
    """Compile (or load from the on-disk cache) every kernel of the core now."""
    global _warm
    if _warm:
        return
    from visloc.core import kernels
    from visloc.core.rounding import rounds_to_nearest

    box = np.array([[[0.0, 1.0], [0.0, 1.0]]])
    far = box + 3.0
    seg = np.array([[[2.0, -1.0], [2.0, 5.0]]])
    nearest = rounds_to_nearest()
    for seen in (True, False):
        kernels.contract_pairs(box, far, np.array([seen]), True, seg, seg, 2.0, True, 1, nearest)
    pairs = np.concatenate([box, far])
    kernels.paper_pass(pairs.copy(), pairs.copy(), np.array([0, 1]), np.array([1, 0]),
                       np.array([True, False]), True, seg, seg, np.inf, True, 1, nearest,
                       np.zeros(2, np.bool_), np.zeros((4, 2), np.int64))
    _warm = True
