"""The smallest team that tracks in a map: ``visloc min-team``.

A team size ``n`` *tracks* when the paper's success rule (:func:`visloc.sim.metrics.
is_success`: both final widths <= 110 cm, or average >= final) holds in **every** seed.

Search (:func:`min_team`): grow the size ``2, 4, 8, ...`` (capped at ``max_robots``, which is
always tried last) until a size tracks; then bisect between the last size that failed and
the first that tracked until they are adjacent. This assumes that success is monotone in the
team size, which is not strictly true (a run's success depends on its seed's trajectories, and
a larger team is a different random draw); the answer is therefore "the smallest size that
tracked, the size below it having failed", and every size tried is reported. Sizes are at
least 2 (a single robot gets no visibility reading); when ``max_robots`` fails the answer is
``None`` ("more than max").

Runs go through :func:`visloc.experiments.sweep.run_grid`, so with ``out`` every finished
run is appended to ``out/runs.jsonl`` and a rerun (or a ``visloc table`` sweep with the same
identity) reuses it. Estimators are the named ones of
:data:`visloc.estimate.config.ESTIMATOR_NAMES` (the sweep's run identity carries a name,
not free settings), optionally with sensor limits (``max_range``, ``fov``, ``mount``: the
simulated sensor's, known to the estimator), which are part of the runs' identity.

With ``stop_early`` the seeds of a size run one after the other and the size stops at its
first failing seed (it cannot track in every seed any more): cheaper, but the size's line
then reports only the seeds that ran.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from visloc.errors import UserError
from visloc.estimate.config import ESTIMATOR_NAMES
from visloc.maps.environment import Environment
from visloc.sim.metrics import SUCCESS_FINAL_CM, is_success

__all__ = ["SizeResult", "MinTeamResult", "min_team", "search_sizes", "tracks", "RULE"]

#: The success rule in words (recorded in the JSON search record).
RULE = (f"a team size tracks when, in every seed, no robot-step was lost and both final "
        f"widths are <= {SUCCESS_FINAL_CM:g} cm or the average width (x + y) is >= the final "
        f"width (x + y)")


@dataclass
class SizeResult:
    """One team size tried: ``tracked`` of ``ran`` seeds succeeded (``seeds`` asked)."""

    robots: int
    seeds: int
    ran: int
    tracked: int
    success: bool
    final_width_x_cm: float  #: mean over the seeds that ran
    final_width_y_cm: float
    avg_width_x_cm: float
    avg_width_y_cm: float
    wall_s: float  #: seconds spent on this size now (0 when every run was already saved)

    def line(self) -> str:
        """``  8 robots: tracked 3/3 seeds, mean final widths 52 x 78 cm: tracks``."""
        ran = f"{self.tracked}/{self.ran} seeds" + (
            "" if self.ran == self.seeds
            else f" (stopped at the first failure; {self.seeds} asked)")
        return (f"{self.robots:>3} robots: tracked {ran}, mean final widths "
                f"{self.final_width_x_cm:.0f} x {self.final_width_y_cm:.0f} cm: "
                + ("tracks" if self.success else "fails"))


@dataclass
class MinTeamResult:
    """The search record (``visloc min-team --json``)."""

    env: str
    estimator: str
    seeds: list[int]
    steps: int
    max_robots: int
    errors: str
    answer: int | None  #: smallest size that tracked (None: not up to ``max_robots``)
    bracket: tuple[int, int | None]  #: (largest size that failed or 1, ``answer``)
    tried: list[SizeResult] = field(default_factory=list)  #: in the order tried
    stop_early: bool = False
    runs_dir: str | None = None
    wall_s: float = 0.0
    rule: str = RULE
    #: the sensor limits ``{"max_range", "fov", "mount"}`` of every run, or None (unlimited)
    sensor: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["bracket"] = list(self.bracket)
        return d

    def answer_text(self) -> str:
        """``2 robots`` or ``none up to 24 robots``."""
        if self.answer is None:
            return f"none up to {self.max_robots} robots"
        return f"{self.answer} robots"


def tracks(record: dict[str, Any]) -> bool:
    """The verdict on one run record (``visloc run --json`` keys): "tracked"
    (:func:`visloc.sim.metrics.verdict`): no robot-step lost, and the success rule on the
    widths. A record without ``lost_robot_steps`` (saved before it was recorded) is judged
    by its ``containment``."""
    lost = record.get("lost_robot_steps")
    if lost is None and record.get("containment") is not None:
        lost = 0 if record["containment"] >= 1.0 else 1
    return (not lost) and is_success(record["avg_width_x_cm"], record["avg_width_y_cm"],
                                     record["final_width_x_cm"], record["final_width_y_cm"])


def search_sizes(ok: Callable[[int], bool], max_robots: int, start: int = 2
                 ) -> tuple[int | None, int, list[int]]:
    """Doubling then bisection over team sizes ``start..max_robots``.

    ``ok(n)``: does size ``n`` track? Returns ``(answer, lower, tried)``: the smallest size
    found to track (None if ``max_robots`` does not), the largest size found to fail below it
    (``start - 1`` if none) and the sizes in the order they were asked. Each size is asked at
    most once; if ``ok`` is monotone the answer is the true smallest tracking size.
    """
    if max_robots < start:
        raise ValueError(f"max_robots must be >= {start}, got {max_robots}")
    tried: list[int] = []
    lower, upper = start - 1, None
    n = start
    while True:
        tried.append(n)
        if ok(n):
            upper = n
            break
        lower = n
        if n >= max_robots:
            return None, lower, tried
        n = min(2 * n, max_robots)
    while upper - lower > 1:
        mid = (lower + upper) // 2
        tried.append(mid)
        if ok(mid):
            upper = mid
        else:
            lower = mid
    return upper, lower, tried


def _mean(records: list[dict[str, Any]], key: str) -> float:
    return float(np.mean([r[key] for r in records])) if records else float("nan")


def min_team(env: str | Environment, *, estimator: str = "default", seeds: int | list[int] = 3,
             steps: int = 1500, max_robots: int = 24, errors: str = "uniform",
             out: str | os.PathLike | None = None, jobs: int = 1, stop_early: bool = False,
             progress: bool | None = None, log: Callable[[str], None] | None = None,
             sensor=None) -> MinTeamResult:
    """Search the smallest team size that tracks in every seed (module docstring).

    ``env``: a built-in name, an environment file or an :class:`Environment`. ``estimator``:
    a name of :data:`ESTIMATOR_NAMES`. ``seeds``: a count (seeds ``0..N-1``) or a list.
    ``out``: directory of the saved, resumable runs (None: nothing saved). ``jobs``: worker
    processes per size (seeds run in parallel; ignored with ``stop_early``). ``log``: gets one
    line per size tried (:meth:`SizeResult.line`) and the sweep's warnings. ``sensor``
    (:class:`~visloc.core.conditions.SensorSpec`): the sensor of every run
    (:class:`~visloc.experiments.sweep.Grid`); default the paper's.
    """
    from visloc.experiments.sweep import Grid, run_grid

    if estimator not in ESTIMATOR_NAMES:
        raise UserError(f"estimator: expected one of {', '.join(ESTIMATOR_NAMES)}, got "
                        f"{estimator!r}")
    if isinstance(max_robots, bool) or not isinstance(max_robots, int | np.integer) \
            or max_robots < 2:
        raise UserError(f"--max: must be an integer >= 2, got {max_robots!r}")
    base = Grid(envs=[env], robots=[2], seeds=seeds, steps=steps, mode=estimator,
                errors=errors, baseline=False, sensor=sensor)
    envs = base.resolve()  # UserError for an unknown map, before any run
    name = next(iter(envs))
    environment = envs[name]
    seed_list = list(base.seed_list)
    say = log or (lambda _m: None)

    def sweep_log(message: str) -> None:  # the sweep's warnings, not its summary line
        if message.startswith("warning: "):
            say(message)

    sizes: dict[int, SizeResult] = {}
    t_all = time.perf_counter()

    def grid(n: int, s: list[int]) -> Grid:
        return Grid(envs=[environment], robots=[n], seeds=s, steps=steps, mode=estimator,
                    errors=errors, baseline=False, sensor=sensor)

    def ok(n: int) -> bool:
        t0 = time.perf_counter()
        records: list[dict[str, Any]] = []
        if stop_early:
            for s in seed_list:
                records += run_grid(grid(n, [s]), out=out, jobs=1, progress=False,
                                    log=sweep_log)
                if not tracks(records[-1]):
                    break
        else:
            records = run_grid(grid(n, seed_list), out=out, jobs=jobs, progress=progress,
                               log=sweep_log)
        good = sum(tracks(r) for r in records)
        res = SizeResult(
            robots=n, seeds=len(seed_list), ran=len(records), tracked=good,
            success=good == len(seed_list),
            final_width_x_cm=_mean(records, "final_width_x_cm"),
            final_width_y_cm=_mean(records, "final_width_y_cm"),
            avg_width_x_cm=_mean(records, "avg_width_x_cm"),
            avg_width_y_cm=_mean(records, "avg_width_y_cm"),
            wall_s=time.perf_counter() - t0)
        sizes[n] = res
        say(res.line())
        return res.success

    answer, lower, order = search_sizes(ok, int(max_robots))
    return MinTeamResult(
        env=name, estimator=estimator, seeds=seed_list, steps=int(steps),
        max_robots=int(max_robots), errors=errors, answer=answer, bracket=(lower, answer),
        tried=[sizes[n] for n in order], stop_early=bool(stop_early),
        runs_dir=None if out is None else os.fspath(out),
        wall_s=time.perf_counter() - t_all,
        sensor=None if base.limits is None else dict(zip(("max_range", "fov", "mount"),
                                                         base.limits, strict=True)))
