"""Benchmarks: the time of one estimator iteration, side by side with the reference.

One *iteration* is what the paper times: the prediction of every box plus all the
contractions of one update (``Team.predict`` + ``Team.update``). Iterations are timed on
realistic states: a simulated run is warmed up (boxes have shrunk or grown as they do in a
real run), then the boxes, readings and visibility of the next steps are captured, and every
method is timed on the *same* captured states in the same process:

- ``fixpoint``: visloc's default update (vectorized sweeps to a fixpoint);
- ``paper``: visloc's implementation of the paper's sequential pass over ordered pairs;
- ``reference``: the same sequential pass with the plain scalar contractors written straight
  from the math, the test suite's independent oracle (``tests/reference.py`` of a source
  checkout; :func:`load_reference` finds it, and without it the method is unavailable).

Ratios are measured in the same run, so a busy machine slows all of them alike. Peak memory
is the peak of Python-tracked allocations (``tracemalloc``, NumPy arrays included) during
one more, untimed, iteration (tracing slows allocations down, so it is kept out of the
timings). :func:`generated_environment` builds maps with many segments for the
scaling study, :func:`scaling_cell` times one (team, map) cell of it (up to 1,000 robots on
5,000 segments): the first iteration from the initial boxes and steady iterations after a
warm-up, separately, with the simulator's step, the fixpoint's sweeps, the kernels' work
(candidate segments per pair, rows) and the process's peak resident memory.
"""

from __future__ import annotations

import copy
import math
import time
import tracemalloc
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from visloc.errors import UserError
from visloc.estimate.team import Team
from visloc.maps.environment import Environment

if TYPE_CHECKING:
    from visloc.estimate.particles import PointEstimator

__all__ = ["State", "capture_states", "load_reference", "reference_iteration", "time_method",
           "time_methods", "bench_cell", "scaling_cell", "peak_rss_mib", "reset_peak_rss",
           "generated_environment", "PAPER_MS"]

#: The paper's iteration times (ms, Table I; Core 2 6420 at 2.13 GHz).
PAPER_MS = {
    "E1": {4: 3, 8: 28, 12: 92, 16: 204, 20: 351, 24: 589},
    "E2": {4: 11, 8: 65, 12: 191, 16: 443, 20: 745, 24: 1160},
    "E3": {4: 15, 8: 116, 12: 313, 16: 646, 20: 1058, 24: 1727},
}


@dataclass(frozen=True)
class State:
    """Inputs of one iteration: boxes before it, the readings and the true visibility; for
    the first state of an estimator's run, the team itself before it (``team``: what a team
    keeps besides its boxes, such as the history detector's companion boxes, as in a run)."""

    boxes: np.ndarray       #: (n, 2, 2)
    distances: np.ndarray   #: (n,)
    headings: np.ndarray    #: (n,)
    visibility: np.ndarray  #: (n, n)
    team: Team | None = None
    #: with the team, its point estimator before the iteration (an estimator with ``point``)
    point: PointEstimator | None = None


def capture_states(env: Environment, robots: int, count: int = 5, warmup: int = 100,
                   seed: int = 0, estimator=None) -> list[State]:
    """Simulate ``warmup`` steps (fixpoint tracker without prior, or ``estimator``, an
    :class:`~visloc.estimate.config.Estimator`, with its point estimator if it has one,
    stepped after the team as in a run), then capture the next ``count`` steps."""
    from visloc.sim import Simulator
    from visloc.sim.sensor import Sensor

    sim = Simulator(env, robots=robots, seed=seed)
    team = (Team(sim.initial_boxes(), env.inner, env.outer) if estimator is None
            else estimator.team(env, sim.initial_boxes()))
    sensor = Sensor() if estimator is None else Sensor(estimator.sensor)
    point = (None if estimator is None else
             estimator.point_estimator(env, team.boxes, seed=seed,
                                       distance_error=sim.distance_error,
                                       heading_error=sim.heading_error))
    states = []
    for k in range(warmup + count):
        m = sim.step()
        vis = sensor.readings(sim.positions, sim.headings_true, sim.visibility())
        if k >= warmup:
            first = estimator is not None and k == warmup
            states.append(State(team.boxes, m.distances, m.headings, vis,
                                copy.deepcopy(team) if first else None,
                                copy.deepcopy(point) if first and point is not None else None))
        team.predict(m.distances, m.headings)
        team.update(vis)
        if point is not None:
            point.step(m.distances, m.headings, vis, team.boxes, team.flagged)
    return states


def load_reference():
    """The scalar reference module of the test tree (``tests/reference.py`` beside ``src/`` in
    a source checkout), or ``None`` when visloc is installed without its tests."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[3] / "tests" / "reference.py"
    if not path.is_file():
        return None
    spec = importlib.util.spec_from_file_location("visloc_test_reference", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def reference_iteration(state: State, env: Environment) -> np.ndarray:
    """One iteration with the reference contractors: prediction (visloc's interval motion
    model), then the paper's sequential pass over the ordered pairs (``rounds=1``)."""
    ref = load_reference()
    if ref is None:
        raise UserError("the reference implementation lives in the test tree of a source "
                        "checkout (tests/reference.py), which this installation does not have;"
                        " use --no-reference")
    ref_contract_visible, ref_contract_hidden = ref.ref_contract_visible, ref.ref_contract_hidden
    team = Team(state.boxes, env.inner, env.outer)
    team.predict(state.distances, state.headings)
    boxes = team.boxes
    n = len(boxes)
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            if state.visibility[i, j]:
                r1, r2 = ref_contract_visible(boxes[i], boxes[j], env.inner, rounds=1)
            else:
                r1, r2 = ref_contract_hidden(boxes[i], boxes[j], env.outer, rounds=1)
            if np.isfinite(r1).all() and np.isfinite(r2).all():
                boxes[i], boxes[j] = r1, r2
    return boxes


#: The sensor limits of the ``limited`` method (:func:`bench_cell`'s ``limits``).
LIMITS: dict = {"max_range": None, "fov": None}
#: The tolerated wrong readings of the ``outliers`` method (:func:`bench_cell`'s
#: ``outliers``).
OUTLIERS: dict = {"outliers": 1}
#: The point estimator of the ``point`` method (:func:`bench_cell`'s ``particles``).
POINT: dict = {"point": "particles", "particles": 500}

#: The default estimator's variants: method name -> its :class:`Estimator` options.
_VARIANTS = {"default": {}, "limited": LIMITS, "outliers": OUTLIERS, "point": POINT}


class TeamWithPoint:
    """A team and its point estimator as one iteration of the ``point`` method: the team's
    predict and update, then the particles' step on the same odometry, compass and readings,
    confined to the updated boxes (as :func:`visloc.sim.run` steps them)."""

    def __init__(self, team: Team, point: PointEstimator):
        self.team, self.point = team, point
        self._motion: tuple = ()

    @property
    def boxes(self) -> np.ndarray:
        return self.team.boxes

    def predict(self, distances, headings) -> None:
        self.team.predict(distances, headings)
        self._motion = (distances, headings)

    def update(self, readings) -> None:
        self.team.update(readings)
        self.point.step(*self._motion, readings, self.team.boxes, self.team.flagged)


def _team_for(mode: str) -> Callable[[State, Environment], Team | TeamWithPoint]:
    def build(state: State, env: Environment) -> Team | TeamWithPoint:
        if mode in _VARIANTS:
            est = _estimator(mode)
            if state.team is not None:
                team = copy.deepcopy(state.team)
            else:
                team = est.team(env, state.boxes)
            if est.point is None:
                return team
            point = (copy.deepcopy(state.point) if state.point is not None
                     else est.point_estimator(env, state.boxes))
            return TeamWithPoint(team, point)
        return Team(state.boxes, env.inner, env.outer, mode=mode)
    return build


def _estimator(mode: str):
    from visloc.core.conditions import SensorSpec
    from visloc.estimate.config import Estimator

    options = dict(_VARIANTS[mode])
    if mode == "limited":
        return Estimator(sensor=SensorSpec.from_limits(**options))
    return Estimator(**options)


def _iterate(team: Team | TeamWithPoint, state: State) -> np.ndarray:
    """One iteration: ``predict`` then ``update`` (what is timed)."""
    team.predict(state.distances, state.headings)
    team.update(state.visibility)
    return team.boxes


#: The visloc methods: a team built from a captured state (not timed), then one iteration.
#: ``default`` is visloc's default estimator (fixpoint, region and free-space priors),
#: timed on states captured from its own run.
TEAMS: dict[str, Callable[[State, Environment], Team]] = {
    "fixpoint": _team_for("sweeps"), "paper": _team_for("paper"),
    "default": _team_for("default"), "limited": _team_for("limited"),
    "outliers": _team_for("outliers"), "point": _team_for("point")}


def _visloc_iteration(mode: str) -> Callable[[State, Environment], np.ndarray]:
    def run(state: State, env: Environment) -> np.ndarray:
        return _iterate(TEAMS[mode](state, env), state)
    return run


METHODS: dict[str, Callable[[State, Environment], np.ndarray]] = {
    "fixpoint": _visloc_iteration("fixpoint"),
    "paper": _visloc_iteration("paper"),
    "default": _visloc_iteration("default"),
    "limited": _visloc_iteration("limited"),
    "outliers": _visloc_iteration("outliers"),
    "point": _visloc_iteration("point"),
    "reference": reference_iteration,
}


#: The clocks an iteration is timed by: the wall clock, or the process's CPU time (user and
#: system, every thread), which a machine shared with other processes inflates far less.
CLOCKS: dict[str, Callable[[], float]] = {"wall": time.perf_counter, "cpu": time.process_time}


def time_method(method: str, states: list[State], env: Environment,
                repeat: int = 1, clock: str = "wall") -> tuple[float, float]:
    """Median seconds of one iteration over ``states`` x ``repeat`` and peak memory (bytes).

    A visloc team is built from the first state before its clock starts and runs the
    consecutive captured steps as in a run (the first iteration not timed, as the team
    learns its occluding segments there; with one state it is the one timed)."""
    sec, peak = time_methods([method], {method: states}, env, repeat=repeat, clock=clock)
    return sec[method], peak[method]


def _pass(method: str, states: list[State], env: Environment,
          clock: str = "wall") -> list[float]:
    """One timed pass of ``method`` over ``states`` (seconds per iteration, by ``clock``,
    one of :data:`CLOCKS`)."""
    now = CLOCKS[clock]
    if method in TEAMS:  # one team over the consecutive states, the first one untimed
        team = TEAMS[method](states[0], env)
        if len(states) > 1:
            _iterate(team, states[0])
        timed = states[1:] or states

        def one(s: State) -> None:
            _iterate(team, s)
    else:
        timed = states

        def one(s: State) -> None:
            METHODS[method](s, env)
    times = []
    for s in timed:
        t0 = now()
        one(s)
        times.append(now() - t0)
    return times


def time_methods(methods: list[str], states: dict[str, list[State]], env: Environment,
                 repeat: int = 1, clock: str = "wall"
                 ) -> tuple[dict[str, float], dict[str, float]]:
    """:func:`time_method` for several methods, side by side: ``repeat`` rounds, each one
    pass of every method in turn (method ``m`` on ``states[m]``), so that a change in the
    machine's load falls on all of them alike. Returns the median seconds and the peak
    memory (bytes) per method."""
    for m in methods:
        METHODS[m](states[m][0], env)  # warm-up (compiled kernels load, caches fill)
    times: dict[str, list[float]] = {m: [] for m in methods}
    for _ in range(repeat):
        for m in methods:
            times[m] += _pass(m, states[m], env, clock)
    peak = {}
    for m in methods:  # memory in a separate pass: tracing allocations slows them down
        tracemalloc.start()
        tracemalloc.reset_peak()
        METHODS[m](states[m][0], env)
        _, peak[m] = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    return {m: float(np.median(t)) for m, t in times.items()}, {m: float(p)
                                                                 for m, p in peak.items()}


def bench_cell(env: Environment, robots: int, methods: Iterable[str] = ("fixpoint", "paper",
               "default", "reference"), count: int = 5, repeat: int = 3, warmup: int = 100,
               seed: int = 0, reference_count: int | None = None,
               limits: dict | None = None, outliers: int | None = None,
               particles: int | None = None, clock: str = "wall") -> dict:
    """Time every method on the same captured states of one (environment, team) cell.

    ``limits`` (``{"max_range": R, "fov": degrees}``) adds the ``limited`` method: the
    default estimator with those sensor limits, on states of its own run (the same
    trajectory, the limited sensor's readings), and ``ratio_limited_default``; ``outliers``
    (``q >= 1``) the ``outliers`` method: the default estimator tolerating ``q`` wrong readings
    per robot and step (history detector on, no sensor limits), on states of its own run, and
    ``ratio_outliers_default``; ``particles`` (``P >= 1``) the ``point`` method: the default
    estimator and its point estimator (``point="particles"``, ``P`` particles per robot),
    both in the timed iteration, on states of its own run (the same boxes as the default's:
    the particles do not change them), and ``ratio_point_default``. ``clock``: every method
    is timed by that clock of :data:`CLOCKS` (recorded under ``clock``).

    Returns a plain record: ``env, robots, pairs, inner, outer``, per method ``<key>_ms`` and
    ``<key>_peak_mib`` with key ``fixpoint``, ``paper_mode``, ``default``, ``limited``,
    ``outliers``, ``point`` or ``reference``,
    ``ratio_reference_fixpoint`` / ``ratio_reference_paper_mode`` when both were timed,
    ``paper_2013_ms`` (the paper's Table I value, if any).
    """
    states = capture_states(env, robots, count=count, warmup=warmup, seed=seed)
    own: dict = {}
    if limits:
        LIMITS.update(limits)
        methods = tuple(methods) + ("limited",)
    if outliers:
        OUTLIERS["outliers"] = int(outliers)
        methods = tuple(methods) + ("outliers",)
    if particles:
        POINT["particles"] = int(particles)
        methods = tuple(methods) + ("point",)
    for mode in _VARIANTS:  # each on states of its own run (same trajectory)
        if mode in methods:
            own[mode] = capture_states(env, robots, count=count, warmup=warmup, seed=seed,
                                       estimator=_estimator(mode))
    rec: dict = {"env": env.name, "robots": robots, "pairs": robots * (robots - 1) // 2,
                 "inner": len(env.inner), "outer": len(env.outer),
                 "paper_2013_ms": PAPER_MS.get(env.name, {}).get(robots), "clock": clock}
    visloc = [m for m in methods if m != "reference"]  # timed side by side
    sec, peak = time_methods(visloc, {m: own.get(m, states) for m in visloc}, env,
                             repeat=repeat, clock=clock)
    if "reference" in methods:
        st = states[:reference_count] if reference_count else states
        sec["reference"], peak["reference"] = time_method("reference", st, env, repeat=1,
                                                          clock=clock)
    for m in methods:
        key = _KEYS[m]
        rec[f"{key}_ms"] = sec[m] * 1e3
        rec[f"{key}_peak_mib"] = peak[m] / 2**20
    for key in ("fixpoint", "paper_mode"):
        if f"{key}_ms" in rec and "reference_ms" in rec:
            rec[f"ratio_reference_{key}"] = rec["reference_ms"] / rec[f"{key}_ms"]
    if "limited_ms" in rec and "default_ms" in rec:
        rec["limits"] = dict(LIMITS)
        rec["ratio_limited_default"] = rec["limited_ms"] / rec["default_ms"]
    if "outliers_ms" in rec and "default_ms" in rec:
        rec["outliers"] = OUTLIERS["outliers"]
        rec["ratio_outliers_default"] = rec["outliers_ms"] / rec["default_ms"]
    if "point_ms" in rec and "default_ms" in rec:
        rec["particles"] = POINT["particles"]
        rec["ratio_point_default"] = rec["point_ms"] / rec["default_ms"]
    return rec


_KEYS = {"fixpoint": "fixpoint", "paper": "paper_mode", "default": "default",
         "limited": "limited", "outliers": "outliers", "point": "point",
         "reference": "reference"}


def generated_environment(segments: int = 1000, seed: int = 0, obstacle: float = 0.6,
                          density: float = 0.24) -> Environment:
    """A square map with ``segments`` outer (and as many inner) segments, for scaling studies.

    ``segments / 4`` square obstacles of side ``obstacle`` (m), one per cell of a jittered grid,
    covering about ``density`` of each cell (E3-like clutter); the region grows with the
    number of obstacles. Inner and outer characterizations: the squares shrunk and grown by
    5 cm.
    """
    k = max(1, segments // 4)
    side = math.ceil(math.sqrt(k))
    cell = obstacle / math.sqrt(density)
    size = side * cell
    rng = np.random.default_rng(seed)
    squares = []
    for idx in range(k):
        gx, gy = divmod(idx, side)
        jitter = rng.uniform(0.15, 0.85, 2) * (cell - obstacle)
        squares.append((gx * cell + jitter[0], gy * cell + jitter[1]))

    def ring(x, y, s):
        p = np.array([[x, y], [x + s, y], [x + s, y + s], [x, y + s]])
        return p, np.stack([p, np.roll(p, -1, axis=0)], axis=1)

    obstacles = [ring(x, y, obstacle)[0] for x, y in squares]
    inner = np.concatenate([ring(x + 0.05, y + 0.05, obstacle - 0.1)[1] for x, y in squares])
    outer = np.concatenate([ring(x - 0.05, y - 0.05, obstacle + 0.1)[1] for x, y in squares])
    return Environment(f"G{4 * k}", np.array([0.0, 0.0, size, size]), tuple(obstacles),
                       inner, outer)


# ----------------------------------------------------------------------------- scaling
def reset_peak_rss() -> bool:
    """Reset the process's peak resident memory to its current value (Linux
    ``/proc/self/clear_refs``); False where that is not possible (the peak is then the
    process's since it started)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def peak_rss_mib() -> float:
    """Peak resident memory (MiB) of this process: since the last :func:`reset_peak_rss`
    (``VmHWM``), or since it started."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource
    import sys

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 1024.0


def _timed_iteration(team: Team, m, vis) -> dict:
    """``team.predict`` + ``team.update``: wall seconds, kernel seconds, sweeps, work."""
    from visloc.core.compiled import kernels

    before = dict(kernels.STATS)
    t0 = time.perf_counter()
    team.predict(m.distances, m.headings)
    team.update(vis)
    sec = time.perf_counter() - t0
    d = {k: kernels.STATS[k] - before[k] for k in before}
    return {"sec": sec, "kernel_sec": d["seconds"], "sweeps": team.sweeps, "pairs": d["pairs"],
            "kept": d["kept"], "rows": d["rows"]}


def scaling_cell(robots: int, segments: int, *, seed: int = 0, warmup: int = 20,
                 count: int = 3, first_repeat: int = 1,
                 progress: Callable[[str], None] | None = None) -> dict:
    """Time the fixpoint tracker (no prior, as ``fixpoint`` above) with ``robots`` robots on
    :func:`generated_environment` ``(segments, seed)``.

    The first iteration starts from the simulator's initial boxes (true position ± 0.5 m):
    timed ``first_repeat`` times from the same boxes and readings (median). Then the run
    goes on for ``warmup`` steps, and the next ``count`` iterations are the steady ones
    (median). The simulator's step (motion and true visibility) is timed at every step
    (median). Returns a plain record: ``scaling`` (True), ``env, robots, segments, inner,
    outer, pairs``, ``first_ms``,
    ``first_sweeps``, ``steady_ms``, ``steady_sweeps`` (mean), ``kernel_share`` (steady:
    the compiled contractions' part of the time), ``pair_contractions`` (per steady
    iteration), ``candidates_per_pair`` (segments listed per contracted pair), ``rows_per_pair``
    and ``row_ns`` (steady kernel time per row: a row is one segment's contraction of one
    box, candidate search included), ``sim_ms``, ``peak_rss_mib`` (the process's peak
    resident memory during the cell, where it can be reset), ``threads``.
    """
    from numba import get_num_threads

    from visloc.core.compiled import kernels
    from visloc.core.warmup import warm_up
    from visloc.sim import Simulator

    say = progress or (lambda _msg: None)
    warm_up()
    kernels.warm_parallel()  # compiled or loaded before anything is timed
    reset = reset_peak_rss()
    env = generated_environment(segments, seed=seed)
    sim = Simulator(env, robots=robots, seed=seed)
    boxes0 = sim.initial_boxes()
    sim_times = []
    t0 = time.perf_counter()
    m = sim.step()
    vis = sim.visibility()
    sim_times.append(time.perf_counter() - t0)
    firsts = []
    for _ in range(max(1, first_repeat)):
        team = Team(boxes0, env.inner, env.outer)
        firsts.append(_timed_iteration(team, m, vis))
    say(f"first iteration {1e3 * firsts[-1]['sec']:.0f} ms, {firsts[-1]['sweeps']} sweeps")
    steady = []
    for k in range(warmup + count):
        t0 = time.perf_counter()
        m = sim.step()
        vis = sim.visibility()
        sim_times.append(time.perf_counter() - t0)
        it = _timed_iteration(team, m, vis)
        if k >= warmup:
            steady.append(it)
        if (k + 1) % 5 == 0 or k + 1 == warmup + count:
            say(f"step {k + 2}/{warmup + count + 1}: {1e3 * it['sec']:.0f} ms, "
                f"{it['sweeps']} sweeps")
    pc = sum(s["pairs"] for s in steady)
    rows = sum(s["rows"] for s in steady)
    ksec = sum(s["kernel_sec"] for s in steady)
    return {
        "scaling": True, "env": env.name, "robots": robots, "segments": len(env.outer),
        "inner": len(env.inner), "outer": len(env.outer),
        "pairs": robots * (robots - 1) // 2, "seed": seed, "warmup": warmup,
        "first_ms": float(np.median([f["sec"] for f in firsts])) * 1e3,
        "first_sweeps": firsts[-1]["sweeps"],
        "first_pair_contractions": firsts[-1]["pairs"],
        "steady_ms": float(np.median([s["sec"] for s in steady])) * 1e3,
        "steady_sweeps": float(np.mean([s["sweeps"] for s in steady])),
        "kernel_share": ksec / max(sum(s["sec"] for s in steady), 1e-12),
        "pair_contractions": pc / len(steady),
        "candidates_per_pair": sum(s["kept"] for s in steady) / max(pc, 1),
        "rows_per_pair": rows / max(pc, 1),
        "row_ns": 1e9 * ksec / max(rows, 1),
        "sim_ms": float(np.median(sim_times)) * 1e3,
        "peak_rss_mib": peak_rss_mib(), "peak_rss_reset": reset,
        "threads": get_num_threads(),
    }
