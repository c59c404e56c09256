"""The two contractors of the paper as functions: C_V and C_notV over batches of pairs.

:func:`contract_visible` (paper Algorithm 1; Algorithm 2, line 7): ``x1`` sees ``x2``, so
``Seg(x1, x2)`` crosses no segment: per segment ``[x1]`` is cut to the outside of the umbra of
``[x2]`` (eqs. 22-23), the results are intersected over segments, then ``[x2]`` likewise from
the new ``[x1]``. :func:`contract_hidden` (Algorithm 2, line 9): ``x1`` does not see ``x2``, so
the segment between them crosses some segment: ``[x1]`` becomes the hull of its points in the
penumbra of ``[x2]`` behind some segment. Both repeat their two phases while the pair
changes, at most ``rounds`` times. The maths and the exactness argument are in
:mod:`visloc.core.compiled.occlusion`; these are the one compiled implementation, through
:class:`visloc.core.separators.Occlusion`.

Shapes: ``b1``, ``b2`` are ``(2, 2)`` or ``(p, 2, 2)`` (leading shapes broadcast; each output
keeps its input's shape), ``segments`` ``(m, 2, 2)``. NaN, inverted (``lo > hi``) or
ill-shaped boxes raise ``ValueError``; a pair with an infinite bound is returned unchanged
(sound); an empty result (:func:`visloc.is_empty`) means no pair of points of the boxes is
consistent with the reading.
"""

from __future__ import annotations

import numpy as np

from visloc.core.boxes import as_segments, check_pairs
from visloc.core.compiled import occlusion
from visloc.core.separators import Occlusion

__all__ = ["contract_visible", "contract_hidden", "candidates"]


def contract_visible(b1, b2, segments, *, prune: bool = True, rounds: int = 8):
    """C_V: contract ``([x1], [x2])`` knowing ``x1`` sees ``x2`` (no segment is crossed).

    Per segment, ``[x1]`` is cut to the outside of the umbra ``∩_v NV(v)`` of ``[x2]``'s
    vertices (paper Algorithm 1, eqs. 22-23), intersected over segments.

    ``segments``: the inner segments ``E-`` ``(m, 2, 2)``. Returns the contracted
    ``(b1, b2)``; empty boxes mean no point of ``[x1]`` sees any point of ``[x2]``.

    Examples
    --------
    A wall ``x = 2`` up to ``y = 0.9``: ``x1`` sees ``x2`` only over its top.

    >>> b1, b2 = np.array([[0.0, 1.0], [0.0, 1.0]]), np.array([[3.0, 4.0], [0.0, 1.0]])
    >>> wall = np.array([[[2.0, -5.0], [2.0, 0.9]]])
    >>> contract_visible(b1, b2, wall)
    (array([[0. , 1. ],
           [0.7, 1. ]]), array([[3. , 4. ],
           [0.7, 1. ]]))
    """
    segs = as_segments(segments)
    return Occlusion(segs, np.zeros((0, 2, 2)), prune=prune, rounds=rounds).holds(b1, b2)


def contract_hidden(b1, b2, segments, *, prune: bool = True, rounds: int = 8):
    """C_notV: contract ``([x1], [x2])`` knowing ``x1`` does not see ``x2``.

    ``[x1]`` becomes the hull of its points in the penumbra ``∪_{b ∈ [x2]} NV(b)`` behind
    some segment (paper Lemma 5, eq. 20; Algorithm 2, line 9).

    ``segments``: the outer segments ``E+`` ``(m, 2, 2)``; ``[x1]`` becomes the hull of the
    union of the per-segment results, then ``[x2]`` likewise from the new ``[x1]``. Empty boxes
    mean no segment can block any pair of points of the boxes. ``prune`` has no effect on the
    result (the union runs over the candidate segments by definition).

    Examples
    --------
    A post ``x = 2``, ``0 <= y <= 0.2``: ``x1`` does not see ``x2`` only from below.

    >>> b1, b2 = np.array([[0.0, 1.0], [0.0, 1.0]]), np.array([[3.0, 4.0], [0.0, 1.0]])
    >>> post = np.array([[[2.0, 0.0], [2.0, 0.2]]])
    >>> contract_hidden(b1, b2, post)
    (array([[0. , 1. ],
           [0. , 0.6]]), array([[3. , 4. ],
           [0. , 0.6]]))
    """
    segs = as_segments(segments)
    return Occlusion(np.zeros((0, 2, 2)), segs, prune=prune, rounds=rounds).fails(b1, b2)


def candidates(b1, b2, segments) -> np.ndarray:
    """Boolean ``(p, m)``: segment ``k`` may meet the convex hull of ``[x1_i] ∪ [x2_i]``.

    False only when a separating axis is found with a margin far above rounding error
    (:data:`visloc.core.compiled.occlusion.PRUNE_MARGIN`), so a segment that meets the hull is
    always
    kept. Pairs with an infinite bound keep every segment.

    Examples
    --------
    >>> b1, b2 = np.array([[0.0, 1.0], [0.0, 1.0]]), np.array([[3.0, 4.0], [0.0, 1.0]])
    >>> segments = np.array([[[2.0, -5.0], [2.0, 0.9]], [[9.0, 9.0], [9.0, 10.0]]])
    >>> candidates(b1, b2, segments)  # the far segment cannot meet the hull
    array([[ True, False]])
    """
    X, Y, finite = check_pairs(b1, b2)
    segs = as_segments(segments)
    keep = np.ones((len(X), len(segs)), dtype=bool)
    f = np.flatnonzero(finite)
    if len(segs) and len(f):
        sub = np.ones((len(f), len(segs)), dtype=np.bool_)
        occlusion.candidates_batch(X[f], Y[f], segs, sub)
        keep[f] = sub
    return keep
