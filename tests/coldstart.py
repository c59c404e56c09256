"""Where a fresh install's first ``visloc run`` spends its compilation time (not a test).

Run ``python tests/coldstart.py [ROBOTS]``: in a new process with an empty
``NUMBA_CACHE_DIR`` it times, one after the other, the imports (the eagerly compiled
ufuncs of :mod:`visloc.core.interval` and :mod:`visloc.core.compiled.geometry`), each kernel group
of the default estimator (:data:`visloc.core.warmup.GROUPS`), then two steps of the default
run (the simulator and the motion model), then the other groups; prints one line each and
the CPU seconds (user + system), which do not depend on the machine's load the way the wall
time does.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

_CHILD = """
import os, sys, time
t0 = time.perf_counter(); c0 = time.process_time()

def report(what):
    global t0, c0
    t, c = time.perf_counter(), time.process_time()
    print(f"{what:<44} {t - t0:7.1f} s wall {c - c0:7.1f} s cpu", flush=True)
    t0, c0 = t, c

import numpy as np
report("import numpy")
import numba
report("import numba")
import visloc.core.compiled.kernels, visloc.core.compiled.sweeps, visloc.core.compiled.freespace
report("import the kernel modules (eager ufuncs)")
from visloc.core.warmup import GROUPS, groups_for, warm_up
robots = int(sys.argv[1])
default = groups_for(pairs=robots * (robots - 1) // 2)
for name in default:
    warm_up([name])
    report(f"group {name}: {GROUPS[name].label}")
from visloc.maps import builtin_environment
from visloc.sim import simulate
from visloc.estimate.config import Estimator
simulate(builtin_environment("E3"), robots=robots, steps=2, seed=0, estimator=Estimator(),
         record=False, progress=False)
report("two steps of the default run (simulator, motion)")
for name in GROUPS:
    if name not in default:
        warm_up([name])
        report(f"group {name}: {GROUPS[name].label}")
"""


def main() -> int:
    robots = sys.argv[1] if len(sys.argv) > 1 else "8"
    with tempfile.TemporaryDirectory(prefix="visloc-cold-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, "-c", _CHILD, robots], env=env)
        print(f"{'total':<44} {time.perf_counter() - t0:7.1f} s wall")
    return r.returncode


if __name__ == "__main__":
    sys.exit(main())
