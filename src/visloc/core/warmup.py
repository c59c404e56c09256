"""Compile the kernels once, on tiny inputs, before anything is timed.

Numba compiles each kernel on its first call and caches the machine code on disk
(``__pycache__`` beside the sources, or ``NUMBA_CACHE_DIR``), so only the first run after
installing (or after a change to the kernels) pays for it: about a minute on a small
machine, against a tenth of a second to load the cache. :func:`warm_up` does it up front,
so that a progress bar's ETA and a run's timing leave it out; with ``notice``, it says so
when it is about to compile (:func:`kernels_cached` is False) or, when that cannot be told,
as soon as the warm-up has taken more than :data:`NOTICE_AFTER` seconds.
"""

from __future__ import annotations

import hashlib
import threading
import time
from collections.abc import Callable

import numpy as np

__all__ = ["warm_up", "kernels_cached", "COMPILE_NOTICE", "NOTICE_AFTER", "TOP_KERNELS"]

#: The compiled functions called from Python by a :class:`~visloc.estimate.team.Team`
#: (module, name); their callees are compiled (and cached) with them.
TOP_KERNELS: tuple[tuple[str, str], ...] = (
    ("visloc.core.kernels", "_pairs_serial"),
    ("visloc.core.kernels", "_pairs_parallel"),
    ("visloc.core.kernels", "scatter"),
    ("visloc.core.kernels", "_paper_pass"),
    ("visloc.core.fixpoint", "_finish"),
    ("visloc.core.fixpoint", "_finish_relaxed"),
    ("visloc.core.fixpoint", "_combine_latest"),
    ("visloc.core.fixpoint", "_prior_all"),
    ("visloc.core.freespace", "contract_free"),
)

#: What :func:`warm_up` tells ``notice`` before compiling.
COMPILE_NOTICE = ("compiling the numerical kernels, once (about a minute; they are cached on "
                  "disk for later runs)")

#: Seconds after which a warm-up of unknown cache state is reported as a compilation.
NOTICE_AFTER = 1.5

_warm = False


def _dispatcher_cached(disp) -> bool:
    """Does ``disp``'s on-disk cache index hold an entry for its current code on this CPU?"""
    cache = disp._cache
    index = cache._cache_file._load_index()  # {} when missing or stale (source changed)
    code = hashlib.sha256(disp.py_func.__code__.co_code).hexdigest()
    magic = disp.targetctx.codegen().magic_tuple()
    return any(key[1] == magic and key[2][0] == code for key in index)


def kernels_cached() -> bool | None:
    """True if every kernel of :data:`TOP_KERNELS` can be loaded from the disk cache, False
    if one must be compiled, None if that cannot be told (Numba internals changed)."""
    import importlib

    try:
        for module, name in TOP_KERNELS:
            disp = getattr(importlib.import_module(module), name)
            if not hasattr(disp, "py_func"):
                continue  # not compiled (plain Python): nothing to cache
            if disp.signatures:
                continue  # already compiled or loaded in this process
            if not _dispatcher_cached(disp):
                return False
    except (AttributeError, TypeError, IndexError, OSError, ValueError, EOFError):
        return None
    return True


def _compile_all() -> None:
    """Call every kernel a Team uses once, on tiny inputs of the types a Team passes."""
    from visloc.core import fixpoint, kernels
    from visloc.core.priors import FreeSpace, Region
    from visloc.core.rounding import rounds_to_nearest

    box = np.array([[[0.0, 1.0], [0.0, 1.0]]])
    far = box + 3.0
    seg = np.array([[[2.0, -1.0], [2.0, 5.0]]])
    nearest = rounds_to_nearest()
    for seen in (True, False):
        kernels.contract_pairs(box, far, np.array([seen]),
                               kernels.model_of(seg, seg, max_range=2.0), nearest)
    pairs = np.concatenate([box, far])
    kernels.paper_pass(pairs.copy(), pairs.copy(), np.array([0, 1]), np.array([1, 0]),
                       np.array([True, False]), kernels.model_of(seg, seg), nearest,
                       np.zeros(2, np.bool_), np.zeros((4, 2), np.int64))
    ring = np.array([[0.25, 0.25], [0.75, 0.25], [0.75, 0.75], [0.25, 0.75]])
    free = FreeSpace([ring])
    free.contract(pairs)
    I, J = np.array([0]), np.array([1])
    for form in (fixpoint.NO_PRIOR, (Region([0.0, 0.0, 9.0, 9.0]) & free).form()):
        fixpoint.contract_prior(pairs, form, nearest)
        for q in (None, 1):
            fixpoint.fixpoint(pairs, I, J, np.array([False]), np.ones(1, np.bool_),
                              np.ones(1, np.bool_), (kernels.model_of(seg, seg),), form,
                              tol=1e-6, max_sweeps=2, nearest=nearest,
                              hints=np.full((1, 2), -1, np.int64), outliers=q)
    fixpoint.combine_latest(pairs, pairs, np.zeros(2, np.bool_), I, J, pairs[:1], pairs[1:], 1)
    kernels.warm_parallel()


def warm_up(notice: Callable[[str], None] | None = None) -> float:
    """Compile (or load from the on-disk cache) every kernel a Team uses; return the seconds
    it took (0 if already done in this process).

    ``notice(message)`` is called with :data:`COMPILE_NOTICE` before compiling when the
    cache is known to be missing, or after :data:`NOTICE_AFTER` seconds when its state is
    unknown; never when the kernels load from the cache.
    """
    global _warm
    if _warm:
        return 0.0
    t0 = time.perf_counter()
    timer = None
    if notice is not None:
        cached = kernels_cached()
        if cached is False:
            notice(COMPILE_NOTICE)
        elif cached is None:
            timer = threading.Timer(NOTICE_AFTER, notice, args=(COMPILE_NOTICE,))
            timer.daemon = True
            timer.start()
    try:
        _compile_all()
    finally:
        if timer is not None:
            timer.cancel()
    _warm = True
    return time.perf_counter() - t0
