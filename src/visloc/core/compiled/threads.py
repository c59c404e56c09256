"""When to run a compiled loop on several threads (the results never depend on it).

Starting the threads of a parallel region costs little on an idle machine, but when every
core is busy with other work each region waits for the scheduler to give its threads a core
(tens of milliseconds on a loaded two-core machine, more than a small batch takes alone).
So loops use threads only for large enough work and while a core is free: Numba has more
than one thread and, at the moment of the call, fewer threads are ready to run on the
machine than there are cores (Linux ``procs_running``, which counts the calling thread
itself but not this process's idle worker threads; elsewhere the one-minute load average
below the number of cores less one).
"""

from __future__ import annotations

import os

from numba import get_num_threads

__all__ = ["use_threads", "running_elsewhere"]


def running_elsewhere() -> float | None:
    """Threads ready to run now besides the caller (``None`` if that cannot be told)."""
    try:
        with open("/proc/stat", "rb") as f:
            for line in f:
                if line.startswith(b"procs_running"):
                    return float(int(line.split()[1]) - 1)
    except (OSError, ValueError, IndexError):
        pass
    try:
        return max(os.getloadavg()[0] - 1.0, 0.0)
    except OSError:
        return None


def use_threads(work: int, minimum: int) -> bool:
    """Whether a loop of ``work`` items (at least ``minimum``) should use threads now."""
    if work < minimum:
        return False
    threads = get_num_threads()
    if threads < 2:
        return False
    others = running_elsewhere()
    if others is None:  # cannot tell: assume a free core
        return True
    cores = os.cpu_count() or threads
    return others <= cores - 1.5
