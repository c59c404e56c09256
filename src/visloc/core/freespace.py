"""The free-space prior's compiled kernel (in progress: returns the boxes unchanged)."""

from __future__ import annotations

import numpy as np

__all__ = ["pack", "contract_free"]


def pack(rings):
    verts = np.concatenate(rings) if rings else np.zeros((0, 2))
    starts = np.cumsum([0] + [len(r) for r in rings]).astype(np.int64)
    return verts, starts


def contract_free(boxes, verts, starts, nearest):
    return boxes.copy()
