"""Checks at the boundary of the guaranteed core: boxes, box pairs and segment sets.

Inside the core, NaN never means "empty": every public entry point rejects NaN, inverted
(``lo > hi``) and ill-shaped boxes with a :class:`ValueError` naming the argument, so that an
empty result can only mean an inconsistent reading. A box with an infinite bound is not a
set of points with corners, so the contractors cannot cut it; such a pair is returned
unchanged (sound: nothing is removed). The canonical empty box ``[+inf, -inf]²`` is an
output, never a valid input.
"""

from __future__ import annotations

import numpy as np

__all__ = ["as_segments", "check_boxes", "check_pairs", "restore_shape"]


def as_segments(segments, name: str = "segments") -> np.ndarray:
    """Return ``segments`` as a C-contiguous float64 array of shape ``(m, 2, 2)``.

    Raises ``ValueError`` naming ``name`` when the shape is wrong or a value is not finite.
    """
    try:
        arr = np.asarray(segments, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected numbers of shape (m, 2, 2), got {exc}") from None
    if arr.size == 0:
        return np.zeros((0, 2, 2))
    if arr.ndim != 3 or arr.shape[1:] != (2, 2):
        raise ValueError(f"{name}: expected shape (m, 2, 2) (segments [[x1, y1], [x2, y2]]), "
                         f"got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: all coordinates must be finite numbers")
    return np.ascontiguousarray(arr)


def check_boxes(boxes, name: str, *, leading: tuple[int, ...] | None = None,
                finite: bool = False) -> np.ndarray:
    """``boxes`` as float64 ``(..., 2, 2)``, checked: no NaN, ``lo <= hi``; ``finite`` also
    rejects infinite bounds; ``leading`` fixes the leading shape. ``ValueError`` names ``name``
    and the first bad box."""
    try:
        arr = np.array(boxes, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected numbers of shape (..., 2, 2), got {exc}") from None
    if arr.ndim < 2 or arr.shape[-2:] != (2, 2):
        raise ValueError(f"{name}: expected a box (2, 2) or boxes (p, 2, 2) ([axis, lower/upper]),"
                         f" got shape {arr.shape}")
    if leading is not None and arr.shape[:-2] != leading:
        raise ValueError(f"{name}: expected shape {(*leading, 2, 2)}, got {arr.shape}")
    flat = arr.reshape(-1, 2, 2)
    bad = np.isnan(flat).any(axis=(1, 2))
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(f"{name}: box {k} has a NaN bound: {flat[k].tolist()}")
    inv = (flat[:, :, 0] > flat[:, :, 1]).any(axis=1)
    if inv.any():
        k = int(np.argmax(inv))
        raise ValueError(f"{name}: box {k} is inverted or empty (a lower bound above its upper "
                         f"bound): {flat[k].tolist()}")
    if finite and not np.isfinite(flat).all():
        k = int(np.argmax(~np.isfinite(flat).all(axis=(1, 2))))
        raise ValueError(f"{name}: box {k} has an infinite bound: {flat[k].tolist()}")
    return arr


def check_pairs(b1, b2, names=("b1", "b2")):
    """Checked pair batches: ``(X, Y, finite)`` with ``X, Y`` C-contiguous ``(p, 2, 2)``
    (leading shapes broadcast) and ``finite`` ``(p,)`` the pairs with no infinite bound."""
    X = check_boxes(b1, names[0])
    Y = check_boxes(b2, names[1])
    try:
        lead = np.broadcast_shapes(X.shape[:-2], Y.shape[:-2])
    except ValueError:
        raise ValueError(f"{names[0]} and {names[1]}: shapes {X.shape} and {Y.shape} do not "
                         f"broadcast to one batch of pairs") from None
    X = np.ascontiguousarray(np.broadcast_to(X, (*lead, 2, 2)).reshape(-1, 2, 2))
    Y = np.ascontiguousarray(np.broadcast_to(Y, (*lead, 2, 2)).reshape(-1, 2, 2))
    finite = np.isfinite(X).all(axis=(1, 2)) & np.isfinite(Y).all(axis=(1, 2))
    return X, Y, finite


def restore_shape(out: np.ndarray, like, other) -> np.ndarray:
    """Give a batch result ``(p, 2, 2)`` the shape of its input ``like`` where it has as many
    boxes, else the broadcast shape of ``like`` and ``other``."""
    like_shape = np.shape(like)
    if int(np.prod(like_shape[:-2], dtype=np.int64)) == len(out):
        return out.reshape(like_shape)
    lead = np.broadcast_shapes(like_shape[:-2], np.shape(other)[:-2])
    return out.reshape(*lead, 2, 2)
