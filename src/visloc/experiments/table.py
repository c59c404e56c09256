"""The paper's Table I beside visloc's numbers: aggregation, success rule, Markdown/CSV, plots.

:func:`make_table` turns sweep records (plain dicts, see :mod:`visloc.experiments.sweep`) into a
:class:`Table`: per environment and team size the mean over seeds (and min-max) of the
average and final box widths and the iteration time, the success verdict, the minimal
successful team per environment and the no-visibility baseline, each beside the paper's
value (the paper's Table I, Section V; E1-E3 and 4-24 robots only).

Success rule (:func:`is_success`), applied to the seed means of a cell, and to the paper's
own numbers: a run tracks successfully when

- both final widths are at most :data:`SUCCESS_FINAL_CM` (110 cm: the paper's "final
  incertitude around 100 cm (or smaller)", the initial boxes being 100 cm wide), **or**
- the average width is at least the final width, both summed over the two axes (the paper's
  second criterion, "the imprecision is maintained and does not increase").

A cell of visloc's runs also needs every robot-step of every run inside its box
(containment 1.0, :func:`visloc.sim.metrics.verdict`): the widths alone never make a cell
"tracked"; a seed counts in ``seeds_success`` only when its own run meets both.

Read this way the paper's own Table I gives exactly the minimal teams the paper states
(8 robots in E3, 12 in E1, 16 in E2); requiring both criteria, or comparing the axes
separately, would contradict it (E1 with 12 robots ends at 172 / 193 cm; its average
is above its final width only summed over the axes).
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from visloc.sim.metrics import SUCCESS_FINAL_CM, is_success

__all__ = [
    "PAPER_ROBOTS", "PAPER_TABLE", "PAPER_BASELINE", "PAPER_MIN_TEAM", "PAPER_STEPS",
    "METRICS", "SUCCESS_FINAL_CM", "is_success", "Stat", "Cell", "Table", "make_table",
    "plot_widths_vs_robots", "plot_widths_over_time", "report", "ESTIMATOR_TITLES",
]

#: Team sizes of the paper's Table I.
PAPER_ROBOTS: tuple[int, ...] = (4, 8, 12, 16, 20, 24)
#: Steps of the paper's runs.
PAPER_STEPS = 1500
#: Metric key, record key, row label (paper's notation).
METRICS: tuple[tuple[str, str, str], ...] = (
    ("avg_x", "avg_width_x_cm", "avg w(x1)"),
    ("avg_y", "avg_width_y_cm", "avg w(x2)"),
    ("final_x", "final_width_x_cm", "final w(x1)"),
    ("final_y", "final_width_y_cm", "final w(x2)"),
    ("iter_ms", "iteration_ms", "iteration ms"),
)
#: The paper's Table I (cm, ms), per env and metric, one value per :data:`PAPER_ROBOTS`.
PAPER_TABLE: dict[str, dict[str, tuple[float, ...]]] = {
    "E1": {"avg_x": (439, 310, 196, 131, 127, 115), "avg_y": (460, 334, 176, 147, 121, 117),
           "final_x": (897, 668, 172, 147, 121, 117),
           "final_y": (919, 674, 193, 167, 159, 133),
           "iter_ms": (3, 28, 92, 204, 351, 589)},
    "E2": {"avg_x": (545, 355, 183, 102, 93, 84), "avg_y": (552, 375, 185, 115, 108, 97),
           "final_x": (1029, 780, 440, 107, 100, 62),
           "final_y": (1038, 811, 435, 110, 97, 95),
           "iter_ms": (11, 65, 191, 443, 745, 1160)},
    "E3": {"avg_x": (404, 120, 75, 62, 63, 56), "avg_y": (325, 77, 59, 50, 47, 46),
           "final_x": (817, 126, 81, 69, 87, 47), "final_y": (688, 65, 58, 50, 57, 45),
           "iter_ms": (15, 116, 313, 646, 1058, 1727)},
}
#: The paper's no-visibility run (odometry and compass only); env and team not stated.
PAPER_BASELINE: dict[str, float] = {"avg_x": 588, "avg_y": 595, "final_x": 1075,
                                    "final_y": 1084}
#: Minimal team for success as stated by the paper.
PAPER_MIN_TEAM: dict[str, int] = {"E1": 12, "E2": 16, "E3": 8}


def paper_value(env: str, metric: str, robots: int) -> float | None:
    """The paper's number for a cell, or None where the paper has none."""
    if env in PAPER_TABLE and robots in PAPER_ROBOTS:
        return float(PAPER_TABLE[env][metric][PAPER_ROBOTS.index(robots)])
    return None


def paper_success(env: str, robots: int) -> bool | None:
    """The success rule applied to the paper's numbers (None where there are none)."""
    vals = [paper_value(env, m, robots) for m in ("avg_x", "avg_y", "final_x", "final_y")]
    return None if None in vals else is_success(*vals)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Stat:
    """Mean, min and max of one metric over seeds."""

    mean: float
    min: float
    max: float

    @classmethod
    def of(cls, values: Sequence[float]) -> Stat:
        return cls(sum(values) / len(values), min(values), max(values))


@dataclass
class Cell:
    """One (env, team size) cell, or a baseline (``baseline=True``)."""

    env: str
    robots: int
    seeds: list[Any]
    stats: dict[str, Stat]  #: metric -> Stat
    paper: dict[str, float | None]  #: metric -> the paper's value
    success: bool
    seeds_success: int  #: seeds whose own run meets the rule
    paper_success: bool | None
    baseline: bool = False
    containment: float = 1.0  #: minimum over the cell's runs
    empty_boxes: int = 0  #: total over the cell's runs


@dataclass
class Table:
    """visloc's Table I; see :func:`make_table`. Plain data plus renderers."""

    envs: list[str]
    robots: list[int]
    steps: int
    mode: str
    errors: str
    cells: dict[tuple[str, int], Cell] = field(default_factory=dict)
    baselines: dict[str, Cell] = field(default_factory=dict)
    version: str = ""
    #: the grid runs' sensor limits ``(max_range, fov, mount)``, or None (the paper's sensor)
    sensor: tuple[float | None, float | None, float] | None = None

    @property
    def sensor_text(self) -> str:
        """The sensor limits in words (``field of view 120 deg, range 4 m``), or ``""``."""
        from visloc.experiments.sweep import sensor_text

        return "" if self.sensor is None else sensor_text(self.sensor)

    def cell(self, env: str, robots: int) -> Cell | None:
        """The cell, or None if the records had no run for it."""
        return self.cells.get((env, robots))

    def minimal_team(self, env: str) -> int | None:
        """The smallest team of the grid that succeeds in ``env`` (None: none does)."""
        for n in self.robots:
            c = self.cells.get((env, n))
            if c is not None and c.success:
                return n
        return None

    # -- renderers
    def rows(self) -> list[dict[str, Any]]:
        """One flat dict per cell (grid cells, then baselines): the CSV rows."""
        out = []
        for c in [*self.cells.values(), *self.baselines.values()]:
            row: dict[str, Any] = {
                "kind": "baseline" if c.baseline else "grid", "env": c.env, "robots": c.robots,
                "seeds": len(c.seeds), "steps": self.steps,
                "mode": "odometry" if c.baseline else self.mode, "errors": self.errors}
            if self.sensor is not None:  # the columns of a sweep with sensor limits
                r, f, m = (None, None, None) if c.baseline else self.sensor
                row.update(max_range=r, fov=f, mount=m)
            for m, _, _ in METRICS:
                s = c.stats[m]
                row.update({f"{m}_mean": s.mean, f"{m}_min": s.min, f"{m}_max": s.max,
                            f"{m}_paper": c.paper.get(m)})
            row.update(success=c.success, seeds_success=c.seeds_success,
                       paper_success=c.paper_success, containment_min=c.containment,
                       empty_boxes=c.empty_boxes)
            out.append(row)
        return out

    def to_csv(self) -> str:
        """The same numbers as :meth:`to_markdown`, one row per cell (empty = no value)."""
        rows = self.rows()
        buf = io.StringIO()
        fields = list(rows[0]) if rows else ["kind", "env", "robots"]
        w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else v) for k, v in r.items()})
        return buf.getvalue()

    def to_markdown(self) -> str:
        """The paper's Table I layout with visloc's numbers beside the paper's."""
        seeds = sorted({s for c in self.cells.values() for s in c.seeds}, key=str)
        lines = [
            "# Table I: visloc beside the paper" + _title_sensor(self.sensor_text),
            "",
            f"Grid: {', '.join(self.envs)} x robots {', '.join(map(str, self.robots))} x "
            f"{len(seeds)} seed{'s' if len(seeds) != 1 else ''} "
            f"({_seed_text(seeds)}), {self.steps} steps, mode {self.mode}, errors "
            f"{self.errors}"
            + (f", sensor: {self.sensor_text} (the estimator knows it; the paper's "
               "sensor is unlimited, so the paper's columns are not comparable one to one)"
               if self.sensor is not None else "")
            + (f", visloc {self.version}" if self.version else "") + ".",
            "",
            "Each cell: **visloc mean over seeds** (min–max over seeds) / paper. Widths in cm "
            "(box width along x1 = x and x2 = y, averaged over robots; *avg* also over steps "
            "0..K), iteration time in ms (paper: Intel Core 2 6420 at 2.13 GHz; visloc: "
            "this machine, wall time of prediction + contractions). The paper has values "
            "only for E1–E3 with 4–24 robots (\"–\" elsewhere)"
            + (f" and ran {PAPER_STEPS} steps: with {self.steps} steps the columns are not "
               "comparable one to one" if self.steps != PAPER_STEPS else "") + ".",
            "",
            "| | " + " | ".join(f"{n} robots" for n in self.robots) + " |",
            "|---|" + "---|" * len(self.robots),
        ]
        for env in self.envs:
            for m, _, label in METRICS:
                cells = []
                for n in self.robots:
                    c = self.cells.get((env, n))
                    p = paper_value(env, m, n)
                    vis = _stat_text(c.stats[m], m) if c else "missing"
                    cells.append(f"{vis} / {_num(p, 'paper')}")  # the paper's are integers
                lines.append(f"| {env} {label} | " + " | ".join(cells) + " |")
            cells = []
            for n in self.robots:
                c = self.cells.get((env, n))
                vis = (f"{'**yes**' if c.success else 'no'} ({c.seeds_success}/{len(c.seeds)})"
                       if c else "missing")
                cells.append(f"{vis} / {_yes_no(paper_success(env, n))}")
            lines.append(f"| {env} success | " + " | ".join(cells) + " |")
        lines += [
            "",
            "Success (per cell, on the seed means; in brackets the number of seeds whose own "
            f"run succeeds): both final widths <= {SUCCESS_FINAL_CM:.0f} cm, **or** average "
            ">= final width (summed over the two axes: the width does not grow). The paper's "
            "verdicts are this rule applied to the paper's numbers.",
            "",
            "## Minimal team that succeeds",
            "",
            "| env | visloc (teams tried: " + ", ".join(map(str, self.robots)) + ") | paper |",
            "|---|---|---|",
        ]
        for env in self.envs:
            n = self.minimal_team(env)
            vis = str(n) if n is not None else f"none up to {max(self.robots)}"
            lines.append(f"| {env} | {vis} | {PAPER_MIN_TEAM.get(env, '–')} |")
        if self.baselines:
            teams = sorted({c.robots for c in self.baselines.values()})
            lines += [
                "",
                "## No visibility (odometry and compass only)",
                "",
                f"Team of {', '.join(map(str, teams))} robots (without visibility the robots do "
                "not interact; the widths hardly depend on the team size). The paper gives "
                "one such run, environment and team not stated.",
                "",
                "| env | avg w(x1) | avg w(x2) | final w(x1) | final w(x2) |",
                "|---|---|---|---|---|",
            ]
            for env in self.envs:
                c = self.baselines.get(env)
                if c is None:
                    continue
                cells = [f"{_stat_text(c.stats[m], m)} / {_num(PAPER_BASELINE[m], m)}"
                         for m in ("avg_x", "avg_y", "final_x", "final_y")]
                lines.append(f"| {env} | " + " | ".join(cells) + " |")
        allc = [*self.cells.values(), *self.baselines.values()]
        runs = sum(len(c.seeds) for c in allc)
        cont = min((c.containment for c in allc), default=1.0)
        empty = sum(c.empty_boxes for c in allc)
        lines += [
            "",
            "## Guarantee",
            "",
            f"{runs} runs: true position inside its box in "
            + ("every robot-step" if cont == 1.0
               else f"only {100 * cont:.3f} % of the robot-steps")
            + (" (the guarantee holds)" if cont == 1.0 else " -- THE GUARANTEE IS BROKEN")
            + f"; {empty} inconsistency event{'s' if empty != 1 else ''}.",
            "",
        ]
        return "\n".join(lines)


def _title_sensor(text: str) -> str:
    """The title's suffix for sensor limits (``""`` without)."""
    return f" (sensor: {text})" if text else ""


def _seed_text(seeds: list[Any]) -> str:
    if seeds and all(isinstance(s, int) for s in seeds) and seeds == list(
            range(seeds[0], seeds[0] + len(seeds))) and len(seeds) > 2:
        return f"seeds {seeds[0]}..{seeds[-1]}"
    return "seed" + ("s " if len(seeds) != 1 else " ") + ", ".join(map(str, seeds))


def _num(v: float | None, metric: str) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    if metric == "iter_ms" and abs(v) < 100:
        return f"{v:.1f}" if abs(v) >= 1 else f"{v:.2f}"
    return f"{v:.0f}"


def _stat_text(s: Stat, metric: str) -> str:
    text = f"**{_num(s.mean, metric)}**"
    lo, hi = _num(s.min, metric), _num(s.max, metric)
    if lo != hi:
        text += f" ({lo}–{hi})"
    return text


def _yes_no(v: bool | None) -> str:
    return "–" if v is None else ("yes" if v else "no")


def _group(records: Iterable[dict[str, Any]]) -> dict[tuple[str, int, bool], list[dict]]:
    groups: dict[tuple[str, int, bool], list[dict]] = {}
    seen: set[tuple] = set()
    for r in records:
        base = r["mode"] == "odometry"
        ident = (r["env"], int(r["robots"]), r["seed"], base)
        if ident in seen:  # a duplicate of a run: count it once
            continue
        seen.add(ident)
        groups.setdefault((r["env"], int(r["robots"]), base), []).append(r)
    return groups


def _contained(record: dict) -> bool:
    """Was the truth inside its box at every robot-step of the run (containment 1.0, and
    no ``lost_robot_steps`` where the record has them)?"""
    lost = record.get("lost_robot_steps")
    return float(record["containment"]) == 1.0 and (lost in (None, "") or int(lost) == 0)


def _cell(env: str, robots: int, recs: list[dict], baseline: bool) -> Cell:
    stats = {m: Stat.of([float(r[key]) for r in recs]) for m, key, _ in METRICS}
    kept = [_contained(r) for r in recs]  # no robot-step lost in the run
    per_seed = sum(k and is_success(float(r["avg_width_x_cm"]), float(r["avg_width_y_cm"]),
                                    float(r["final_width_x_cm"]), float(r["final_width_y_cm"]))
                   for r, k in zip(recs, kept, strict=True))
    if baseline:
        paper = {m: PAPER_BASELINE.get(m) for m, _, _ in METRICS}
        psucc = None
    else:
        paper = {m: paper_value(env, m, robots) for m, _, _ in METRICS}
        psucc = paper_success(env, robots)
    return Cell(env=env, robots=robots, seeds=sorted((r["seed"] for r in recs), key=str),
                stats=stats, paper=paper,
                success=all(kept) and is_success(stats["avg_x"].mean, stats["avg_y"].mean,
                                                 stats["final_x"].mean, stats["final_y"].mean),
                seeds_success=int(per_seed), paper_success=psucc, baseline=baseline,
                containment=min(float(r["containment"]) for r in recs),
                empty_boxes=sum(int(r["empty_boxes"]) for r in recs))


def make_table(records: Iterable[dict[str, Any]], envs: Sequence[str] | None = None,
               robots: Sequence[int] | None = None) -> Table:
    """Aggregate sweep records (e.g. from :func:`visloc.experiments.sweep.run_grid`) into a
    :class:`Table`.

    Records with ``mode == "odometry"`` are baselines (one row per env); the others are grid
    cells grouped by ``(env, robots)``. All records must share ``steps``, ``errors``, the
    visibility ``mode`` and the grid runs' sensor limits (filter them first; :func:`run_grid`
    returns only its grid's records) -- ValueError otherwise. ``envs`` / ``robots`` fix
    the rows / columns (default: those in the records, envs in order of appearance, robots
    sorted); a cell without records shows "missing".
    """
    recs = list(records)
    if not recs:
        raise ValueError("make_table: no records")
    steps = {int(r["steps"]) for r in recs}
    errors = {r.get("errors", "uniform") for r in recs}
    modes = {r["mode"] for r in recs if r["mode"] != "odometry"}
    sensors = {_record_sensor(r) for r in recs if r["mode"] != "odometry"}
    for name, vals in (("steps", steps), ("errors", errors), ("mode", modes),
                       ("sensor limits", sensors)):
        if len(vals) > 1:
            raise ValueError(f"make_table: records mix {name} {sorted(vals, key=str)}; "
                             "filter them to one setting first")
    groups = _group(recs)
    env_order = list(envs) if envs is not None else list(dict.fromkeys(r["env"] for r in recs))
    team_sizes = (sorted(set(robots)) if robots is not None
                  else sorted({n for (_, n, b) in groups if not b}))
    table = Table(envs=env_order, robots=team_sizes, steps=steps.pop(),
                  mode=modes.pop() if modes else "odometry", errors=errors.pop(),
                  version=str(recs[0].get("version", "")),
                  sensor=sensors.pop() if sensors else None)
    for (env, n, base), rs in groups.items():
        if env not in env_order:
            continue
        if base:
            if env not in table.baselines or n < table.baselines[env].robots:
                table.baselines[env] = _cell(env, n, rs, True)
        elif n in team_sizes:
            table.cells[(env, n)] = _cell(env, n, rs, False)
    table.cells = dict(sorted(table.cells.items(),
                              key=lambda kv: (env_order.index(kv[0][0]), kv[0][1])))
    return table


def _record_sensor(rec: dict[str, Any]) -> tuple | None:
    """A record's sensor limits ``(max_range, fov, mount)`` (None: unlimited)."""
    from visloc.experiments.sweep import record_key

    key = record_key(rec)
    return tuple(key[6][1:]) if len(key) > 6 else None


#: How each estimator name is described in the report.
ESTIMATOR_TITLES = {
    "paper": "the paper's method (sequential pass of Algorithm 2, no prior: `--mode paper`)",
    "default": "visloc's default estimator (fixpoint sweeps, region and free-space priors)",
    "fixpoint": "visloc 0.1's estimator (fixpoint sweeps, no prior)",
}


def report(tables: dict[str, Table]) -> str:
    """One Markdown report for several estimators' tables (``name -> Table``): the minimal
    team of each beside the paper's, then each table in full."""
    names = list(tables)
    first = tables[names[0]]
    sensor = first.sensor_text
    lines = [
        "# Table I: visloc beside the paper" + _title_sensor(sensor),
        "",
        *([f"Sensor: {sensor} in every estimator's runs (the simulated sensor has these "
           "limits, the field of view facing the direction of motion, and the estimator "
           "knows them); the odometry-only baseline does not see.", ""]
          if sensor else []),
        "Estimators: " + "; ".join(f"**{n}**, {ESTIMATOR_TITLES.get(n, n)}" for n in names)
        + ".",
        "",
        "## Minimal team that tracks (the paper's success rule)",
        "",
        "| env | paper | " + " | ".join(f"visloc {n}" for n in names) + " |",
        "|---|---|" + "---|" * len(names),
    ]
    for env in first.envs:
        cells = []
        for n in names:
            m = tables[n].minimal_team(env)
            cells.append(str(m) if m is not None else f"none up to {max(tables[n].robots)}")
        lines.append(f"| {env} | {PAPER_MIN_TEAM.get(env, '–')} | " + " | ".join(cells) + " |")
    lines.append("")
    for n in names:
        body = tables[n].to_markdown().split("\n")
        sensor_n = tables[n].sensor_text
        body[0] = f"# {n}: {ESTIMATOR_TITLES.get(n, n)}" + (f"; sensor: {sensor_n}"
                                                             if sensor_n else "")
        lines += ["#" + line if line.startswith("#") else line for line in body]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- plots


def _save(fig: Any, path: str | os.PathLike) -> None:
    """Save as PNG through a temporary file renamed when complete (never a partial PNG)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from visloc.outputs import atomic_path

    FigureCanvasAgg(fig)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")


def _suptitle(fig: Any, text: str, fontsize: float = 12.0) -> None:
    """A figure title wrapped to the figure's width (one panel is only 4.2 in wide)."""
    import textwrap

    chars = max(20, int(fig.get_figwidth() * 72 / (0.6 * fontsize)))
    fig.suptitle(textwrap.fill(text, chars), fontsize=fontsize)


def plot_widths_vs_robots(table: Table, path: str | os.PathLike) -> None:
    """PNG: final and average widths (mean of both axes) against team size, per env.

    visloc: solid lines with min-max bars over seeds; paper: dashed; the success bound and the
    baseline's final width as horizontal lines. Headless (Agg, no pyplot).
    """
    from matplotlib.figure import Figure

    k = len(table.envs)
    fig = Figure(figsize=(4.2 * k, 3.6), layout="constrained")
    axes = fig.subplots(1, k, squeeze=False)[0]
    for ax, env in zip(axes, table.envs, strict=True):
        ns = [n for n in table.robots if (env, n) in table.cells]
        for kind, color in (("final", "C3"), ("avg", "C0")):
            if ns:
                cs = [table.cells[(env, n)] for n in ns]
                mean = [(c.stats[f"{kind}_x"].mean + c.stats[f"{kind}_y"].mean) / 2 for c in cs]
                lo = [(c.stats[f"{kind}_x"].min + c.stats[f"{kind}_y"].min) / 2 for c in cs]
                hi = [(c.stats[f"{kind}_x"].max + c.stats[f"{kind}_y"].max) / 2 for c in cs]
                ax.errorbar(ns, mean, yerr=[[m - a for m, a in zip(mean, lo, strict=True)],
                                            [b - m for m, b in zip(mean, hi, strict=True)]],
                            color=color, marker="o", capsize=3, label=f"visloc {kind}")
            if env in PAPER_TABLE:
                pv = [(PAPER_TABLE[env][f"{kind}_x"][i] + PAPER_TABLE[env][f"{kind}_y"][i]) / 2
                      for i in range(len(PAPER_ROBOTS))]
                ax.plot(PAPER_ROBOTS, pv, color=color, ls="--", marker="s", mfc="none",
                        alpha=0.7, label=f"paper {kind}")
        ax.axhline(SUCCESS_FINAL_CM, color="0.5", lw=0.8, ls=":",
                   label=f"{SUCCESS_FINAL_CM:.0f} cm")
        b = table.baselines.get(env)
        if b is not None:
            ax.axhline((b.stats["final_x"].mean + b.stats["final_y"].mean) / 2, color="k",
                       lw=0.8, ls="-.", label="no visibility, final")
        ax.set_title(env)
        ax.set_xlabel("robots")
        ax.set_ylabel("box width (cm, mean of x and y)")
        ax.set_ylim(bottom=0)
    axes[0].legend(fontsize="small")
    _suptitle(fig, f"Box widths against team size ({table.steps} steps, mode {table.mode}"
              + (f", {table.sensor_text}" if table.sensor is not None else "") + ")")
    _save(fig, path)


def plot_widths_over_time(records: Iterable[dict[str, Any]], out: str | os.PathLike,
                          path: str | os.PathLike, robots: Sequence[int] | None = None,
                          max_teams: int = 4) -> bool:
    """PNG: mean box width (both axes, over robots and seeds) against step, per env.

    Uses the per-run widths saved in ``out/widths``; ``robots`` picks the team sizes
    (default: up to ``max_teams`` spread over those present), plus the baseline. Returns
    False (and writes nothing) when no widths are saved.
    """
    import numpy as np
    from matplotlib.figure import Figure

    from visloc.experiments.sweep import load_mean_widths

    curves: dict[tuple[str, int, bool], list[np.ndarray]] = {}
    for (env, n, base), rs in _group(records).items():
        for r in rs:
            w = load_mean_widths(out, r)
            if w is not None:
                curves.setdefault((env, n, base), []).append(w.mean(axis=1))
    if not curves:
        return False
    envs = list(dict.fromkeys(e for e, _, _ in curves))
    present = sorted({n for _, n, b in curves if not b})
    if robots is None:
        if len(present) > max_teams:
            idx = np.unique(np.linspace(0, len(present) - 1, max_teams).round().astype(int))
            robots = [present[i] for i in idx]
        else:
            robots = present
    fig = Figure(figsize=(4.2 * len(envs), 3.6), layout="constrained")
    axes = fig.subplots(1, len(envs), squeeze=False)[0]
    for ax, env in zip(axes, envs, strict=True):
        for i, n in enumerate(robots):
            ws = curves.get((env, n, False))
            if ws:
                L = min(len(w) for w in ws)
                ax.plot(np.mean([w[:L] for w in ws], axis=0), color=f"C{i}",
                        label=f"{n} robots")
        for (e, n, base), ws in curves.items():
            if e == env and base:
                L = min(len(w) for w in ws)
                ax.plot(np.mean([w[:L] for w in ws], axis=0), color="k", ls="-.",
                        label=f"no visibility ({n})")
        ax.axhline(SUCCESS_FINAL_CM, color="0.5", lw=0.8, ls=":")
        ax.set_title(env)
        ax.set_xlabel("step")
        ax.set_ylabel("mean box width (cm)")
        ax.set_ylim(bottom=0)
        ax.legend(fontsize="small")
    _suptitle(fig, "Mean box width over time (mean over robots, axes and seeds)")
    _save(fig, path)
    return True
