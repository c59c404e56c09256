"""Experiment sweeps: a grid of runs (maps x team sizes x seeds x settings), resumable.

A :class:`Grid` names the runs; :func:`run_grid` executes the ones not done yet -- serially,
on a local process pool, or on a Dask ``distributed`` cluster -- and, with ``out``, appends
one JSON line per finished run to ``out/runs.jsonl`` (plus its per-step mean widths in
``out/widths/<run-id>.npy``), so an interrupted sweep keeps its work and a rerun with the
same ``out`` resumes it::

    from visloc.experiments.sweep import Grid, run_grid
    from visloc.experiments.table import make_table

    grid = Grid(envs=["E1", "E3"], robots=[4, 8], seeds=3, steps=300)
    records = run_grid(grid, out="my-sweep", jobs=2)    # list of plain dicts
    table = make_table(records)
    print(table.to_markdown())

Run identity: a run is ``(env, robots, seed, steps, mode, errors)``, where ``mode`` names
the estimator (:data:`visloc.estimate.config.ESTIMATOR_NAMES`: ``paper`` the paper's
method, ``default`` visloc's default, ``fixpoint`` visloc 0.1's); the no-visibility
baseline has ``mode == "odometry"`` (the motion model alone, no prior). A run with sensor
limits (``Grid.sensor``, a :class:`~visloc.core.conditions.SensorSpec` with a range or a
field of view: the simulated sensor sees no farther and only inside its cone, and the
estimator knows it) has a seventh element
``("sensor", max_range, fov, mount)`` and a run id ending ``_r<R>``, ``_fov<F>``,
``_mount<M>``; without limits the identity and the run id are those of earlier versions,
so their ``runs.jsonl`` files keep resuming. The baseline does not see, so it has no sensor
limits (one baseline serves every sensor). The same identity always
gives the same numbers (seeded simulation), whichever executor ran it; only the timing keys
(``iteration_ms``, ``wall_s``) differ.

Baseline: with ``Grid.baseline`` (default on), each env and seed also gets one
odometry-only run with ``baseline_robots`` robots (default: the smallest team of the grid).
Without visibility the robots do not interact, so the team-averaged widths hardly depend on
the team size; the smallest team is the cheapest.

Records: the ``visloc run --json`` keys (at least :data:`RUN_KEYS`; ``mode`` is the
estimator's name; ``estimator`` its settings, sensor limits included) followed by
``run_id``, ``errors``, ``baseline`` and ``wall_s`` (seconds for the whole run in its
worker), and ``sensor`` (``{"max_range", "fov", "mount"}``) for a run with sensor limits.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import time
import uuid
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from visloc.core.conditions import SensorSpec
from visloc.errors import UserError
from visloc.estimate.config import (
    ESTIMATOR_NAMES,
    Estimator,
    estimator_name,
    named_estimator,
    settings_sensor,
)
from visloc.maps.environment import Environment
from visloc.text import plural

__all__ = [
    "Grid", "RunSpec", "SweepWarning", "RUN_KEYS", "EXTRA_KEYS", "TIMING_KEYS", "run_grid",
    "execute_run", "load_records", "record_key", "load_mean_widths", "RUNS_FILE", "WIDTHS_DIR",
    "sensor_limits", "spec_limits", "sensor_text",
]

#: Keys every sweep record has (from the ``visloc run --json`` record, which may have more).
RUN_KEYS: tuple[str, ...] = (
    "env", "robots", "steps", "seed", "mode", "avg_width_x_cm", "avg_width_y_cm",
    "final_width_x_cm", "final_width_y_cm", "iteration_ms", "containment", "empty_boxes",
    "version",
)
#: Keys a sweep adds after :data:`RUN_KEYS`.
EXTRA_KEYS: tuple[str, ...] = ("run_id", "errors", "baseline", "wall_s")
#: Keys that depend on the machine and its load, not on the run (ignore when comparing).
TIMING_KEYS: tuple[str, ...] = ("iteration_ms", "wall_s")

RUNS_FILE = "runs.jsonl"
WIDTHS_DIR = "widths"
_LOCK_FILE = ".visloc-table.lock"
_MODES = ESTIMATOR_NAMES
_ERRORS = ("uniform", "bounds")


class SweepWarning(UserWarning):
    """Something in an existing ``runs.jsonl`` was ignored (e.g. a line cut by a kill)."""


# ----------------------------------------------------------------------------- grid


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep. ``mode == "odometry"`` is the no-visibility baseline.

    ``sensor``: the simulated sensor, known to the estimator
    (:class:`~visloc.core.conditions.SensorSpec`; default the paper's, occlusion alone)."""

    env: str  #: environment name (``Environment.name``)
    robots: int
    seed: int
    steps: int
    mode: str  #: an estimator name (``paper``, ``default``, ``fixpoint``) or ``odometry``
    errors: str = "uniform"
    sensor: SensorSpec = field(default_factory=SensorSpec)

    def __post_init__(self) -> None:
        sensor = _sweep_sensor(self.sensor)
        if sensor.limited and self.baseline:
            raise ValueError("an odometry-only run has no sensor limits")
        object.__setattr__(self, "sensor", sensor)

    @property
    def baseline(self) -> bool:
        """True for an odometry-only run (no visibility update)."""
        return self.mode == "odometry"

    @property
    def limits(self) -> tuple[float | None, float | None, float] | None:
        """The sensor limits ``(max_range, fov, mount)``, or None (unlimited: the paper)."""
        return spec_limits(self.sensor)

    @property
    def key(self) -> tuple:
        """The identity ``(env, robots, seed, steps, mode, errors)``, plus
        ``("sensor", max_range, fov, mount)`` with sensor limits."""
        key = (self.env, self.robots, self.seed, self.steps, self.mode, self.errors)
        return key if self.limits is None else (*key, ("sensor", *self.limits))

    @property
    def run_id(self) -> str:
        """A file-name-safe id, e.g. ``E1_n8_s0_k1500_fixpoint`` (``_bounds`` appended; with
        sensor limits ``_r4``, ``_fov120``, ``_mount10``)."""
        name = "".join(c if c.isalnum() or c in "-." else "-" for c in self.env)
        rid = f"{name}_n{self.robots}_s{self.seed}_k{self.steps}_{self.mode}"
        if self.errors != "uniform":
            rid += f"_{self.errors}"
        sensor = self.sensor
        if sensor.max_range is not None:
            rid += f"_r{_id_number(sensor.max_range)}"
        if sensor.fov is not None:
            rid += f"_fov{_id_number(sensor.fov)}"
            if sensor.mount:
                rid += f"_mount{_id_number(sensor.mount)}"
        return rid

    def estimator(self) -> Estimator:
        """The run's estimator: the named one with the sensor, or the baseline's."""
        if self.baseline:
            return Estimator(priors="none")
        return dataclasses.replace(named_estimator(self.mode), sensor=self.sensor)

    @property
    def cost(self) -> float:
        """A rough relative cost (pairs x steps), used to start the longest runs first."""
        pairs = 1 if self.baseline else self.robots * (self.robots - 1)
        return float(pairs * max(self.steps, 1))


def _sweep_sensor(sensor: SensorSpec | None) -> SensorSpec:
    """A sweep's sensor, checked: a :class:`SensorSpec` (None: the paper's) with occlusion
    (the run identities name the range and the field of view only)."""
    if sensor is None:
        return SensorSpec()
    if not isinstance(sensor, SensorSpec):
        raise ValueError(f"sensor: expected a SensorSpec, got {sensor!r}")
    if not sensor.occlusion:
        raise ValueError("sensor: a sweep's sensor has the occlusion condition")
    return sensor


def spec_limits(sensor: SensorSpec) -> tuple[float | None, float | None, float] | None:
    """The normal form ``(max_range, fov, mount)`` of a sensor's limits, or None for none
    (the paper's sensor)."""
    if not sensor.limited:
        return None
    return (sensor.max_range, sensor.fov, sensor.mount)


def sensor_limits(max_range: float | None, fov: float | None, mount: float = 0.0
                  ) -> tuple[float | None, float | None, float] | None:
    """The normal form ``(max_range, fov, mount)`` of loose sensor limits, or None for none
    (:func:`spec_limits` of :meth:`SensorSpec.from_limits`; a mount without a field of view
    means nothing and is dropped). ValueError naming the field for bad values."""
    if fov is None or (isinstance(fov, int | float) and fov == 360):
        if mount is None or isinstance(mount, bool) or not isinstance(
                mount, int | float | np.integer | np.floating) or not math.isfinite(mount):
            raise ValueError(f"mount: expected a finite angle in degrees, got {mount!r}")
        mount = 0.0
    return spec_limits(SensorSpec.from_limits(max_range, fov, mount))


def sensor_text(limits: tuple[float | None, float | None, float] | None) -> str:
    """Sensor limits in words: ``field of view 120 deg (mount 10 deg), range 4 m``;
    ``unlimited sensor`` for None."""
    if limits is None:
        return "unlimited sensor"
    r, f, m = limits
    parts = []
    if f is not None:
        parts.append(f"field of view {f:g} deg" + (f" (mount {m:g} deg)" if m else ""))
    if r is not None:
        parts.append(f"range {r:g} m")
    return ", ".join(parts)


def _id_number(v: float) -> str:
    """A float in a run id, exactly (``repr``), file-name safe: 4.0 -> ``4``, 2.5 -> ``2.5``,
    -10.0 -> ``-10``, 1e+20 -> ``1e20``."""
    text = repr(float(v))
    if text.endswith(".0"):
        text = text[:-2]
    return text.replace("e+", "e")


def _int_tuple(name: str, values: Any, minimum: int) -> tuple[int, ...]:
    if isinstance(values, int | np.integer):
        values = [values]
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, int | np.integer):
            raise UserError(f"{name}: expected integers, got {v!r}")
        if v < minimum:
            raise UserError(f"{name}: every value must be >= {minimum}, got {v}")
        out.append(int(v))
    if not out:
        raise UserError(f"{name}: needs at least one value")
    return tuple(sorted(set(out)))


@dataclass(frozen=True)
class Grid:
    """The runs of a sweep: every ``envs x robots x seeds`` combination, plus baselines.

    ``envs``: built-in names (``E1``...) or environment-file paths (or
    :class:`~visloc.maps.environment.Environment` objects). ``robots``: team sizes (>= 2; sorted,
    duplicates dropped). ``seeds``: a count ``N`` (seeds ``0..N-1``) or explicit seeds.
    ``steps`` (>= 1), ``mode`` (an estimator name: ``default`` | ``paper`` | ``fixpoint``),
    ``errors`` (``uniform`` |
    ``bounds``) as in :func:`visloc.sim.simulate`. ``baseline``: add one odometry-only
    run per env and seed with ``baseline_robots`` robots (default ``min(robots)``).
    ``sensor`` (:class:`~visloc.core.conditions.SensorSpec`): the simulated sensor of every
    run but the baselines (the estimator is the named one with this sensor); default: the
    paper's (occlusion alone).
    Invalid values raise :class:`~visloc.errors.UserError` naming the field.
    """

    envs: Sequence[str | Environment] = ("E1", "E2", "E3")
    robots: Sequence[int] = (4, 8, 12, 16, 20, 24)
    seeds: int | Sequence[int] = 5
    steps: int = 1500
    mode: str = "default"
    errors: str = "uniform"
    baseline: bool = True
    baseline_robots: int | None = None
    sensor: SensorSpec | None = None
    seed_list: tuple[int, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        envs = (self.envs,) if isinstance(self.envs, str | Environment) else tuple(self.envs)
        if not envs:
            raise UserError("envs: needs at least one environment")
        object.__setattr__(self, "envs", envs)
        object.__setattr__(self, "robots", _int_tuple("robots", self.robots, 2))
        if isinstance(self.seeds, int | np.integer) and not isinstance(self.seeds, bool):
            if self.seeds < 1:
                raise UserError(f"seeds: the number of seeds must be >= 1, got {self.seeds}")
            seeds = tuple(range(int(self.seeds)))
        else:
            seeds = _int_tuple("seeds", self.seeds, 0)
        object.__setattr__(self, "seed_list", seeds)
        if isinstance(self.steps, bool) or not isinstance(self.steps, int | np.integer) \
                or self.steps < 1:
            raise UserError(f"steps: must be an integer >= 1, got {self.steps!r}")
        object.__setattr__(self, "steps", int(self.steps))
        if self.mode not in _MODES:
            raise UserError(f"mode: must be one of {', '.join(_MODES)}, got {self.mode!r}")
        if self.errors not in _ERRORS:
            raise UserError(f"errors: must be one of {', '.join(_ERRORS)}, got {self.errors!r}")
        if self.baseline_robots is not None:
            _int_tuple("baseline_robots", self.baseline_robots, 1)
        try:
            object.__setattr__(self, "sensor", _sweep_sensor(self.sensor))
        except ValueError as exc:
            raise UserError(str(exc)) from None

    @property
    def limits(self) -> tuple[float | None, float | None, float] | None:
        """The sensor limits ``(max_range, fov, mount)`` of the grid's runs, or None."""
        return spec_limits(self.sensor)

    def estimator(self) -> Estimator:
        """The estimator of the grid's runs (the named one, with the sensor)."""
        return RunSpec("", 2, 0, 1, self.mode, self.errors, self.sensor).estimator()

    @property
    def baseline_team(self) -> int:
        """Team size of the baseline runs."""
        return int(self.baseline_robots) if self.baseline_robots else min(self.robots)

    def resolve(self) -> dict[str, Environment]:
        """The environments by name, in grid order (raises UserError for an unknown one)."""
        from visloc.maps.files import resolve_environment

        out: dict[str, Environment] = {}
        for spec in self.envs:
            try:
                env = resolve_environment(spec)
            except UserError as exc:
                raise UserError(f"envs: {exc}") from None
            if env.name in out:
                raise UserError(f"envs: two environments are named {env.name!r}")
            out[env.name] = env
        return out

    def specs(self, env_names: Sequence[str] | None = None) -> list[RunSpec]:
        """All runs, grid first (env, robots, seed order), then the baselines."""
        names = list(env_names) if env_names is not None else list(self.resolve())
        runs = [RunSpec(e, n, s, self.steps, self.mode, self.errors, self.sensor)
                for e in names for n in self.robots for s in self.seed_list]
        if self.baseline:
            runs += [RunSpec(e, self.baseline_team, s, self.steps, "odometry", self.errors)
                     for e in names for s in self.seed_list]
        return runs


#: The names of the sensor limits in a record's ``sensor`` (:func:`execute_run`).
_SENSOR_FIELDS = ("max_range", "fov", "mount")


def record_key(rec: dict[str, Any]) -> tuple:
    """The run identity of a record (``errors`` defaults to ``uniform`` if absent), as
    :attr:`RunSpec.key`: the sensor limits are read from the record's ``estimator``
    settings (a record without them, e.g. of an earlier version, has none)."""
    mode = rec["mode"]
    settings = rec.get("estimator")
    limits = None
    if mode != "odometry" and isinstance(settings, dict):
        limits = spec_limits(settings_sensor(settings))
        # a `visloc run --json` record: its mode is "sweeps" ("fixpoint" before) or "paper";
        # find the name
        mode = estimator_name(settings, ignore_sensor=True) or mode
    key = (rec["env"], int(rec["robots"]), rec["seed"], int(rec["steps"]), mode,
           rec.get("errors", "uniform"))
    return key if limits is None else (*key, ("sensor", *limits))


def _spec_of_key(key: tuple) -> RunSpec:
    """The :class:`RunSpec` of an identity (:attr:`RunSpec.key`, :func:`record_key`)."""
    sensor = SensorSpec.from_limits(*key[6][1:]) if len(key) > 6 else SensorSpec()
    return RunSpec(*key[:6], sensor)


# ----------------------------------------------------------------------------- one run


def execute_run(spec: RunSpec, env: Environment | str) -> tuple[dict[str, Any], np.ndarray]:
    """Simulate one run; return its record and its per-step mean widths ``(steps+1, 2)`` cm.

    ``env`` is a built-in name or an :class:`Environment` (pickled to the worker). Called in
    worker processes; deterministic for a given ``spec``.
    """
    from visloc.maps.files import resolve_environment
    from visloc.sim import simulate

    environment = resolve_environment(env)
    t0 = time.perf_counter()
    # the simulated sensor has the estimator's limits (visloc.sim.run.iterate)
    result = simulate(environment, robots=spec.robots, steps=spec.steps, seed=spec.seed,
                      estimator=spec.estimator(), visibility=not spec.baseline,
                      errors=spec.errors, record=False, progress=False)
    wall = time.perf_counter() - t0
    rec = result.summary()
    rec["env"] = spec.env
    rec["mode"] = spec.mode
    rec.update(run_id=spec.run_id, errors=spec.errors, baseline=spec.baseline, wall_s=wall)
    if spec.limits is not None:
        rec["sensor"] = dict(zip(_SENSOR_FIELDS, spec.limits, strict=True))
    widths = np.ascontiguousarray(result.widths.mean(axis=1) * 100.0)
    return rec, widths


def _task(args: tuple[RunSpec, Environment | str]) -> tuple[dict[str, Any], np.ndarray]:
    spec, env = args
    try:
        return execute_run(spec, env)
    except Exception as exc:  # name the run; keep the original type's message
        raise RuntimeError(f"run {spec.run_id} failed: {type(exc).__name__}: {exc}") from exc


# ----------------------------------------------------------------------------- storage


def load_records(out: str | os.PathLike, warn: Callable[[str], None] | None = None
                 ) -> list[dict[str, Any]]:
    """The valid records of ``out/runs.jsonl`` in file order ([] if there is none).

    Lines that are not a JSON object with the run keys (e.g. the last line of a sweep killed
    mid-write) are skipped with a message to ``warn`` (default: a :class:`SweepWarning`).
    """
    path = Path(out) / RUNS_FILE
    if not path.exists():
        return []
    report = warn or (lambda m: warnings.warn(m, SweepWarning, stacklevel=3))
    records = []
    data = path.read_bytes()
    lines = data.split(b"\n")
    for no, raw in enumerate(lines, 1):
        if not raw.strip():
            continue
        last = no == len(lines)  # no newline after it
        try:
            rec = json.loads(raw)
            if not isinstance(rec, dict) or any(k not in rec for k in RUN_KEYS):
                raise ValueError("missing run keys")
            record_key(rec)
        except (ValueError, TypeError, KeyError):
            why = ("cut off (a sweep killed mid-write?)" if last
                   else "not a complete run record (a sweep killed mid-write?)")
            report(f"{path}: line {no} is {why}; ignored")
            continue
        records.append(rec)
    return records


def load_mean_widths(out: str | os.PathLike, record: dict[str, Any]) -> np.ndarray | None:
    """The saved per-step mean widths ``(steps+1, 2)`` in cm of a record, or None."""
    rid = record.get("run_id") or _spec_of_key(record_key(record)).run_id
    path = Path(out) / WIDTHS_DIR / f"{rid}.npy"
    try:
        return np.load(path)
    except (OSError, ValueError):
        return None


class _Store:
    """Appends records to ``runs.jsonl`` (one write + fsync each) and saves widths atomically.

    Holds an exclusive lock on the directory so two sweeps cannot interleave in it.
    """

    def __init__(self, out: Path):
        self.out = out
        self.path = out / RUNS_FILE
        self.widths = out / WIDTHS_DIR
        self._lock_fd: int | None = None
        self._fd: int | None = None

    def open(self) -> None:
        """Create the directories and take the lock (the lock file is removed by
        :meth:`close`; a lock taken on a file another sweep has just removed is retaken)."""
        self.widths.mkdir(parents=True, exist_ok=True)
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock
            fcntl = None
        lock = self.out / _LOCK_FILE
        for _ in range(10):
            self._lock_fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
            if fcntl is None:  # pragma: no cover
                return
            try:
                fcntl.flock(self._lock_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(self._lock_fd)
                self._lock_fd = None
                raise UserError(f"--out {self.out}: another sweep is writing there") from None
            try:  # still the file at that name (not one a finishing sweep just removed)?
                if os.stat(lock).st_ino == os.fstat(self._lock_fd).st_ino:
                    return
            except FileNotFoundError:
                pass
            os.close(self._lock_fd)
            self._lock_fd = None
        raise UserError(f"--out {self.out}: cannot take the lock {lock}")  # pragma: no cover

    def open_append(self) -> None:
        """Open ``runs.jsonl`` for appending (after reading it: this may add a newline)."""
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        size = os.fstat(self._fd).st_size
        if size:
            with open(self.path, "rb") as f:
                f.seek(size - 1)
                if f.read(1) != b"\n":  # a cut-off (or unterminated) last line: isolate it
                    os.write(self._fd, b"\n")

    def append(self, rec: dict[str, Any], widths: np.ndarray) -> None:
        tmp = self.widths / f".{rec['run_id']}.{os.getpid()}.{uuid.uuid4().hex[:6]}.tmp"
        try:
            with open(tmp, "wb") as f:
                np.save(f, widths)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.widths / f"{rec['run_id']}.npy")
        except BaseException:  # e.g. Ctrl-C while writing: leave no temporary file behind
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise
        line = (json.dumps(rec) + "\n").encode()
        assert self._fd is not None
        os.write(self._fd, line)
        os.fsync(self._fd)

    def close(self) -> None:
        if self._lock_fd is not None:  # remove the lock file while still holding the lock
            with contextlib.suppress(OSError):
                os.unlink(self.out / _LOCK_FILE)
        for fd in (self._fd, self._lock_fd):
            if fd is not None:
                os.close(fd)
        self._fd = self._lock_fd = None


def check_out_dir(out: str | os.PathLike) -> Path:
    """``out`` as a Path, created if missing; UserError if it is a file or not creatable."""
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise UserError(f"--out {path}: exists and is not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {path}: cannot create: {exc.strerror or exc}") from None
    return path


# ----------------------------------------------------------------------------- executors

Task = tuple[RunSpec, Environment | str]
Result = tuple[dict[str, Any], np.ndarray]


def _serial(tasks: list[Task]) -> Iterator[Result]:
    for t in tasks:
        yield _task(t)


def _worker_init(started=None) -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the driver handles Ctrl-C
    if started is not None:  # tell the driver this worker is up (see _processes)
        try:
            started.wait(timeout=30)
        except Exception:  # threading.BrokenBarrierError: a worker restarted later; go on
            pass
    # Pool.terminate() sends SIGTERM: its default action ends the worker whatever it is
    # doing. (A Python handler would run only in the main thread, and only once that thread
    # is woken: a SIGTERM taken by one of Numba's threads while the main thread waits for
    # the task queue's lock, which terminate() holds, was lost, and terminate() waited for
    # the worker forever. What a worker leaves behind is cleaned up by the resource
    # tracker, whose messages go to /dev/null like the forkserver's: _start_forkserver.)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _start_forkserver() -> None:
    """Start multiprocessing's forkserver (if not running) with SIGINT ignored: an ignored
    signal stays ignored across ``exec`` and Python keeps it so, so neither the server (while
    its interpreter starts) nor the workers it forks can be interrupted by a Ctrl-C meant for
    the driver. Call with SIGINT blocked: one arriving meanwhile is discarded (a millisecond).
    The server's standard error is /dev/null (see below)."""
    import signal
    import sys
    from multiprocessing import forkserver

    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    # The server and its workers write nothing the user needs on stderr (a run's error comes
    # back to the driver with its result): they get /dev/null, so that a worker that a
    # Ctrl-C catches half started (multiprocessing's own races) cannot print a traceback.
    sys.stderr.flush()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        forkserver.set_forkserver_preload([])
        forkserver.ensure_running()
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
        signal.signal(signal.SIGINT, previous)


def _processes(tasks: list[Task], jobs: int) -> Iterator[Result]:
    import multiprocessing as mp

    methods = mp.get_all_start_methods()
    ctx = mp.get_context("forkserver" if "forkserver" in methods else "spawn")
    # A Ctrl-C goes to the whole process group, workers included; only the driver may act on
    # it. The forkserver starts with SIGINT ignored (_start_forkserver), so the workers it
    # forks are born ignoring it (_worker_init says so again). The driver blocks it while
    # the pool starts, and waits
    # until every worker has unpickled its state and run its initializer: a Ctrl-C that tore
    # the pool down earlier would make a starting worker fail on the pool's deleted
    # semaphores, loudly. The driver gets the Ctrl-C once it unblocks it.
    import signal

    mask = getattr(signal, "pthread_sigmask", None)
    old = mask(signal.SIG_BLOCK, {signal.SIGINT}) if mask is not None else None
    try:
        if ctx.get_start_method() == "forkserver":
            _start_forkserver()
        k = min(jobs, len(tasks))
        started = ctx.Barrier(k + 1)
        pool = ctx.Pool(processes=k, initializer=_worker_init, initargs=(started,))
        try:
            started.wait(timeout=30)
        except Exception:  # threading.BrokenBarrierError: a worker did not start; go on
            pass
    finally:
        if mask is not None:
            mask(signal.SIG_SETMASK, old)
    done = False
    try:
        yield from pool.imap_unordered(_task, tasks, chunksize=1)
        pool.close()
        done = True
    finally:
        # terminate() only when stopped early: killing workers that are exiting on their own
        # can leave a semaphore behind ("resource_tracker: ... leaked semaphore" at exit)
        if not done:
            pool.terminate()
        pool.join()


def _dask(tasks: list[Task], scheduler: Any, jobs: int) -> Iterator[Result]:
    try:
        import distributed
    except ImportError:
        raise UserError("--scheduler needs Dask distributed, an optional dependency: "
                        "pip install 'visloc[dask]'") from None
    cluster = None
    own_client = True
    if isinstance(scheduler, str):
        if scheduler == "local":
            import logging

            cluster = distributed.LocalCluster(
                n_workers=jobs, threads_per_worker=1, processes=True, host="127.0.0.1",
                dashboard_address=None, silence_logs=logging.ERROR)
            client = distributed.Client(cluster)
        else:
            try:
                client = distributed.Client(scheduler, timeout=10)
            except (OSError, TimeoutError, ValueError) as exc:
                raise UserError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
    else:  # an existing distributed.Client
        client, own_client = scheduler, False
    tag = uuid.uuid4().hex[:8]
    try:
        futures = [client.submit(_task, t, key=f"visloc-{t[0].run_id}-{tag}", pure=False)
                   for t in tasks]
        for fut in distributed.as_completed(futures):
            yield fut.result()
    finally:
        if own_client:
            client.close()
        if cluster is not None:
            cluster.close()


def default_jobs() -> int:
    """The number of usable cores."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover
        return os.cpu_count() or 1


# ----------------------------------------------------------------------------- driver


def run_grid(grid: Grid, out: str | os.PathLike | None = None, jobs: int | None = None,
             scheduler: Any = None, progress: bool | None = None,
             log: Callable[[str], None] | None = None,
             stats: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """Run every run of ``grid`` not already in ``out``; return the grid's records.

    ``out``: a directory for ``runs.jsonl`` and ``widths/`` (None: keep nothing on disk).
    Runs already recorded there (same identity, see :func:`record_key`) are not redone;
    other records in the file (other settings) are left alone and not returned.
    ``jobs``: worker processes (default: all cores; 1 runs serially in this process).
    ``scheduler``: None for local execution, ``"local"`` for a loopback
    ``distributed.LocalCluster`` with ``jobs`` workers, a scheduler address
    (``tcp://host:8786``) or a ``distributed.Client``. ``progress``: a bar over runs on
    stderr (None: only if stderr is a terminal). ``log``: receives warnings (prefixed
    ``"warning: "``) and the final one-line summary (default: warnings as
    :class:`SweepWarning`, no summary). ``stats``: a dict that receives the summary's
    numbers, ``runs`` (the grid's), ``run_now``, ``resumed`` and ``seconds``.

    Returns one record per run of the grid, in grid order (baselines last).
    """
    from visloc.progress import ProgressBar

    if jobs is None:
        jobs = default_jobs()
    if isinstance(jobs, bool) or not isinstance(jobs, int | np.integer) or jobs < 1:
        raise UserError(f"--jobs must be an integer >= 1, got {jobs!r}")
    envs = grid.resolve()
    specs = grid.specs(list(envs))
    store = None
    done: dict[tuple, dict[str, Any]] = {}
    if out is not None:
        outdir = check_out_dir(out)
        store = _Store(outdir)
        store.open()
        try:
            warn = (lambda m: log(f"warning: {m}")) if log is not None else None
            for rec in load_records(outdir, warn=warn):
                key = record_key(rec)
                done.setdefault(key, {**rec, "mode": key[4]})  # the estimator's name
            store.open_append()
        except BaseException:
            store.close()
            raise
    wanted = {s.key for s in specs}
    resumed = sum(1 for k in done if k in wanted)
    todo = sorted((s for s in specs if s.key not in done), key=lambda s: -s.cost)
    from visloc.maps.builtins import BUILTIN_NAMES

    tasks: list[Task] = [(s, s.env if s.env in BUILTIN_NAMES else envs[s.env]) for s in todo]
    t0 = time.perf_counter()
    if not tasks:
        results: Iterable[Result] = iter(())
    elif scheduler is not None:
        results = _dask(tasks, scheduler, int(jobs))
    elif jobs == 1 or len(tasks) == 1:
        results = _serial(tasks)
    else:
        results = _processes(tasks, int(jobs))
    bar = ProgressBar(total=len(tasks), desc="visloc table", enabled=progress)
    try:
        for rec, widths in results:
            if store is not None:
                store.append(rec, widths)
            done[record_key(rec)] = rec
            bar.update()
    except RuntimeError as exc:
        raise UserError(str(exc)) from None
    finally:
        bar.close()
        close = getattr(results, "close", None)
        if close is not None:
            close()
        if store is not None:
            store.close()
    elapsed = time.perf_counter() - t0
    if stats is not None:
        stats.update(runs=len(specs), run_now=len(tasks), resumed=resumed, seconds=elapsed)
    if log is not None:
        where = f" in {out}" if out is not None else ""
        log(f"{plural(len(specs), 'run')}: {len(tasks)} run now, {resumed} already done{where}; "
            f"{elapsed:.1f} s")
    return [done[s.key] for s in specs]

