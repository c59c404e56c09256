"""Compile the kernels a command uses, once, on tiny inputs, before anything is timed.

Numba compiles each kernel on its first call and caches the machine code on disk
(``__pycache__`` beside the sources, or ``NUMBA_CACHE_DIR``; :mod:`visloc.core.cache` when
neither can be written), so only the first run after installing (or after a change to the
kernels) pays for it, against a fraction of a second to load the cache. The kernels come in
*groups* (:data:`GROUPS`), and an estimator needs only some of them
(:func:`groups_for`): the default estimator (sweeps to a fixpoint) never calls the paper's
sequential pass
nor the q-relaxed sweep, a team of a few robots never the threaded pair loop.
:func:`warm_up` compiles (or loads) the groups asked for, each once per process, and tells
``progress`` about each one it has to compile.
"""

from __future__ import annotations

import hashlib
import importlib
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

__all__ = ["KernelGroup", "GROUPS", "groups_for", "warm_up", "group_cached", "kernels_cached",
           "TOP_KERNELS"]


@dataclass(frozen=True)
class KernelGroup:
    """Kernels compiled together: ``kernels`` the compiled functions called from Python
    (module, name; their callees are compiled and cached with them), ``compile`` calls each
    of them once on tiny inputs of the types the estimator passes."""

    name: str
    label: str  #: what the group computes, for the progress lines
    kernels: tuple[tuple[str, str], ...]
    compile: Callable[[], None]


def _tiny():
    """Two boxes apart, a wall between them, the FPU's rounding mode."""
    from visloc.core.compiled.rounding import rounds_to_nearest

    box = np.array([[[0.0, 1.0], [0.0, 1.0]]])
    seg = np.array([[[2.0, -1.0], [2.0, 5.0]]])
    return box, box + 3.0, seg, rounds_to_nearest()


def _compile_model() -> None:
    from visloc.core.compiled import kernels

    box, far, seg, nearest = _tiny()
    for seen in (True, False):
        kernels.contract_pairs(box, far, np.array([seen]),
                               kernels.model_of(seg, seg, max_range=2.0), nearest, parallel=False)


def _prior_form():
    from visloc.core.priors import FreeSpace, Region

    ring = np.array([[0.25, 0.25], [0.75, 0.25], [0.75, 0.75], [0.25, 0.75]])
    return (Region([0.0, 0.0, 9.0, 9.0]) & FreeSpace([ring])).form()


def _sweeps_call(q) -> None:
    from visloc.core.compiled import kernels, sweeps

    box, far, seg, nearest = _tiny()
    pairs = np.concatenate([box, far])
    I, J = np.array([0]), np.array([1])
    sweeps.run_sweeps(pairs, I, J, np.array([False]), np.ones(1, np.bool_),
                      np.ones(1, np.bool_), (kernels.model_of(seg, seg),), sweeps.NO_PRIOR,
                      tol=1e-6, max_sweeps=2, nearest=nearest,
                      hints=np.full((1, 2), -1, np.int64), outliers=q, parallel=False)


def _compile_sweeps() -> None:
    _sweeps_call(None)


def _compile_priors() -> None:
    from visloc.core.compiled import sweeps
    from visloc.core.priors import FreeSpace

    box, far, _, nearest = _tiny()
    pairs = np.concatenate([box, far])
    ring = np.array([[0.25, 0.25], [0.75, 0.25], [0.75, 0.75], [0.25, 0.75]])
    FreeSpace([ring]).contract(pairs)
    sweeps.contract_prior(pairs, _prior_form(), nearest)


def _compile_paper() -> None:
    from visloc.core.compiled import kernels

    box, far, seg, nearest = _tiny()
    pairs = np.concatenate([box, far])
    kernels.paper_pass(pairs.copy(), pairs.copy(), np.array([0, 1]), np.array([1, 0]),
                       np.array([True, False]), kernels.model_of(seg, seg), nearest,
                       np.zeros(2, np.bool_), np.zeros((4, 2), np.int64))


def _compile_relaxed() -> None:
    from visloc.core.compiled import sweeps

    _sweeps_call(1)
    box, far, _, _ = _tiny()
    pairs = np.concatenate([box, far])
    I, J = np.array([0]), np.array([1])
    sweeps.combine_latest(pairs, pairs, np.zeros(2, np.bool_), I, J, pairs[:1], pairs[1:], 1)


def _compile_threads() -> None:
    from visloc.core.compiled import kernels

    box, far, seg, nearest = _tiny()
    box, far = np.concatenate([box, box]), np.concatenate([far, far])
    for seen in (True, False):
        kernels.contract_pairs(box, far, np.array([seen, seen]),
                               kernels.model_of(seg, seg, max_range=2.0), nearest, parallel=True)


#: The kernel groups, in the order :func:`warm_up` compiles them.
GROUPS: dict[str, KernelGroup] = {g.name: g for g in (
    KernelGroup("model", "the visibility model over pairs",
                (("visloc.core.compiled.kernels", "_pairs_serial"),
                 ("visloc.core.compiled.index", "_fill")),
                _compile_model),
    KernelGroup("sweeps", "the sweeps to a fixpoint",
                (("visloc.core.compiled.sweeps", "_finish"),), _compile_sweeps),
    KernelGroup("priors", "the priors (region, free space)",
                (("visloc.core.compiled.sweeps", "_prior_all"), ("visloc.core.compiled.freespace",
                                                          "contract_free")),
                _compile_priors),
    KernelGroup("paper", "the paper's sequential pass",
                (("visloc.core.compiled.kernels", "_paper_pass"),), _compile_paper),
    KernelGroup("relaxed", "the q-relaxed sweeps",
                (("visloc.core.compiled.sweeps", "_finish_relaxed"),
                 ("visloc.core.compiled.sweeps", "_combine_latest")), _compile_relaxed),
    KernelGroup("threads", "the threaded pair loops",
                (("visloc.core.compiled.kernels", "_pairs_parallel"),), _compile_threads),
)}

#: Every group's kernels (module, name).
TOP_KERNELS: tuple[tuple[str, str], ...] = tuple(k for g in GROUPS.values() for k in g.kernels)


def groups_for(mode: str = "sweeps", outliers: int = 0, priors: bool = True,
               pairs: int = 0) -> list[str]:
    """The groups an estimator uses: ``mode`` ``"sweeps"`` or ``"paper"``, ``outliers``
    ``q`` (the relaxed sweeps when ``q >= 1``), ``priors`` (any prior), ``pairs`` the
    largest batch of pairs it contracts at once (the threaded loop when threads would run
    it, :func:`visloc.core.compiled.threads.use_threads`). A kernel left out is still
    compiled on its
    first call if it is ever needed: only the timing changes, never a result."""
    from visloc.core.compiled.kernels import PARALLEL_MIN
    from visloc.core.compiled.threads import use_threads

    names = ["model", "paper" if mode == "paper" else "sweeps"]
    if priors:
        names.append("priors")
    if outliers and mode != "paper":
        names.append("relaxed")
    if use_threads(pairs, PARALLEL_MIN):
        names.append("threads")
    return names


_warm: set[str] = set()


def _dispatcher_cached(disp) -> bool:
    """Does ``disp``'s on-disk cache index hold an entry for its current code on this CPU?"""
    cache = disp._cache
    index = cache._cache_file._load_index()  # {} when missing or stale (source changed)
    code = hashlib.sha256(disp.py_func.__code__.co_code).hexdigest()
    magic = disp.targetctx.codegen().magic_tuple()
    return any(key[1] == magic and key[2][0] == code for key in index)


def group_cached(name: str) -> bool | None:
    """True if every kernel of group ``name`` is compiled in this process or can be loaded
    from the disk cache, False if one must be compiled, None if that cannot be told (Numba
    internals changed)."""
    if name in _warm:
        return True
    try:
        for module, attr in GROUPS[name].kernels:
            disp = getattr(importlib.import_module(module), attr)
            if not hasattr(disp, "py_func"):
                continue  # not compiled (plain Python): nothing to cache
            if disp.signatures:
                continue  # already compiled or loaded in this process
            if not _dispatcher_cached(disp):
                return False
    except (AttributeError, TypeError, IndexError, OSError, ValueError, EOFError):
        return None
    return True


def kernels_cached(groups: Iterable[str] | None = None) -> bool | None:
    """:func:`group_cached` of every group of ``groups`` (default: all): False if one must
    be compiled, else None if one cannot be told, else True."""
    states = [group_cached(g) for g in (GROUPS if groups is None else groups)]
    return False if False in states else None if None in states else True


#: ``progress(event, group, index, total, seconds)``: ``event`` is ``"start"`` before a
#: group known to need compiling, ``"done"`` after every group compiled or loaded.
Progress = Callable[[str, KernelGroup, int, int, float], None]


def warm_up(groups: Iterable[str] | None = None, progress: Progress | None = None) -> float:
    """Compile (or load from the on-disk cache) the kernel groups ``groups`` (default:
    all of :data:`GROUPS`), each once per process; return the seconds it took.

    ``progress`` (see :data:`Progress`) hears ``"start"`` before each group whose cache is
    known to be missing (:func:`group_cached` False) and ``"done"`` after each group
    compiled or loaded here."""
    todo = [g for g in (GROUPS if groups is None else groups) if g not in _warm]
    for name in todo:
        if name not in GROUPS:
            raise ValueError(f"kernel group: expected one of {list(GROUPS)}, got {name!r}")
    t0 = time.perf_counter()
    for i, name in enumerate(todo):
        group = GROUPS[name]
        if progress is not None and group_cached(name) is False:
            progress("start", group, i, len(todo), 0.0)
        t = time.perf_counter()
        group.compile()
        _warm.add(name)
        if progress is not None:
            progress("done", group, i, len(todo), time.perf_counter() - t)
    return time.perf_counter() - t0
