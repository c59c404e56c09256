"""When to run a compiled loop on several threads (the results never depend on it).

Starting the threads of a parallel region costs little on an idle machine, but when every
core is busy with other work each region waits for the scheduler to give its threads a core
(tens of milliseconds on a loaded two-core machine, more than a small batch takes alone).
So loops use threads only for large enough work and while a core is free: Numba has more
than one thread and the one-minute load average is below the number of cores less one
(this process's own running thread).
"""

from __future__ import annotations

import os

from numba import get_num_threads

__all__ = ["use_threads"]


def use_threads(work: int, minimum: int) -> bool:
    """Whether a loop of ``work`` items (at least ``minimum``) should use threads now."""
    if work < minimum:
        return False
    threads = get_num_threads()
    if threads < 2:
        return False
    try:
        load = os.getloadavg()[0]
    except OSError:  # not available: assume a free core
        return True
    cores = os.cpu_count() or threads
    return load < cores - 0.5
