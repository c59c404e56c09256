"""What makes a map informative: numbers computed from the map alone, and the study.

**The numbers** (:func:`informativeness`), from ``pairs`` pairs of points drawn uniformly in
the free space (the points a robot may occupy: 10 cm from every obstacle edge and from the
region's border, outside the obstacles and outside ``E+``), with a fixed seed so the same map
always gives the same numbers. Each point gets a box of the robots' initial size
(``± box_halfwidth`` = 50 cm) placed at random around it (the truth anywhere in its box),
the pair's true reading (seen / not seen; exact test,
:func:`visloc.sim.simulator.segments_hit_any`) is applied once with the map's occlusion
separator (:class:`visloc.core.separators.Occlusion` on ``E-`` / ``E+``, the contractor the
estimator applies), and what it removed is measured:

- ``removed_x``, ``removed_y``: the mean fraction of the box *width* removed on each axis
  (over both boxes of every pair);
- ``informativeness`` = ``min(removed_x, removed_y)``: the weaker axis;
  ``informativeness_seen`` / ``_hidden``: the same over the seen / not-seen pairs;
- ``area_removed``: the mean fraction of box *area* removed (both axes together);
- ``visibility``: the fraction of pairs that see each other; ``free_fraction``: the free
  share of the region.

Why a contraction, and why the weaker axis. A reading informs only through the contractor,
and DESIGN.md (section 6, end) says when that happens: a "seen" reading contracts only where
an inner segment can hide the whole of the other box (an umbra: obstacles larger than the
boxes), a "not seen" reading only where few outer segments could be the blocker. The
visibility fraction sees neither (a forest of thin pillars and a wall can hide the same share
of pairs, while only the wall contracts 1 m boxes); the contraction measures exactly that, at
the box scale the tracker works at. The weaker axis because the success rule needs *both*
final widths small: in a serpentine of long horizontal walls a reading pins the lane (y) and
never the position along it (x), and the area removed, dominated by y, ranks that map as the
most informative when no team tracks in it (docs/informativeness.md). A team of ``n`` gives
each robot ``n - 1`` readings per step against a drift set by the motion alone, so the team
needed should grow roughly like ``1 / informativeness``.

**The study** (``python -m visloc.experiments.informativeness --study DIR``): for E1-E3 and
the generated maps of :mod:`visloc.experiments.maps`, the numbers and the minimal team of
:func:`visloc.experiments.minteam.min_team` per estimator; one JSON line per map and
estimator in ``DIR/results.jsonl`` as each finishes (a rerun skips the finished ones; the
runs themselves are saved in ``DIR/runs``), then ``DIR/study.md`` (table and rank
correlations) and ``DIR/informativeness.png``. Runs are serial in this one process. The
report recomputes the numbers from the maps, so it follows their current definition.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from visloc.errors import UserError
from visloc.maps.environment import Environment

__all__ = ["Informativeness", "informativeness", "free_points", "spearman", "run_study",
           "load_results", "study_report", "plot_study", "correlations", "write_report",
           "STUDY_NUMBERS", "main"]

#: Pairs sampled by default (a few thousand: exact tests and one compiled contraction each).
DEFAULT_PAIRS = 2000
#: Half-width (m) of the boxes the contraction is measured on: the simulator's initial boxes.
BOX_HALFWIDTH = 0.5
#: Clearance (m) of free points: the simulator's.
CLEARANCE = 0.1


@dataclass(frozen=True)
class Informativeness:
    """The numbers of one map (module docstring); fractions in [0, 1]."""

    env: str
    pairs: int
    informativeness: float  #: min(removed_x, removed_y)
    removed_x: float  #: mean fraction of the box width removed on x by one reading
    removed_y: float  #: the same on y
    informativeness_seen: float  #: min over axes, "seen" pairs only (nan if none)
    informativeness_hidden: float  #: min over axes, "not seen" pairs only (nan if none)
    area_removed: float  #: mean fraction of box area removed by one reading
    visibility: float  #: fraction of free pairs that see each other
    free_fraction: float  #: fraction of the region's area that is free space (sampled)
    seconds: float  #: time taken (kernels already compiled)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def line(self) -> str:
        """One line for the terminal."""
        def pct(v: float) -> str:
            return "-" if math.isnan(v) else f"{100 * v:.2f} %"
        return (f"informativeness {pct(self.informativeness)} (box width removed by one "
                f"reading, weaker axis; x {pct(self.removed_x)}, y {pct(self.removed_y)}; "
                f"seen {pct(self.informativeness_seen)}, not seen "
                f"{pct(self.informativeness_hidden)}), area removed {pct(self.area_removed)}, "
                f"mutual visibility {pct(self.visibility)}, free space "
                f"{pct(self.free_fraction)}; {self.pairs} pairs, {1000 * self.seconds:.0f} ms")


def free_points(env: Environment, count: int, rng: np.random.Generator,
                clearance: float = CLEARANCE) -> tuple[np.ndarray, float]:
    """``count`` points uniform in the free space and the free fraction of the region.

    Free: at least ``clearance`` from every obstacle edge and inside the region by
    ``clearance``, outside the obstacles and the region enclosed by ``E+`` (the simulator's
    admissible positions, :meth:`visloc.sim.simulator.Simulator.admissible`). Rejection
    sampling; UserError if the map has (almost) no free space.
    """
    from visloc.sim.simulator import Simulator

    sim = Simulator(env, robots=1, seed=0, clearance=clearance)  # for its admissibility
    b = env.bounds
    out, drawn, kept = [], 0, 0
    while kept < count:
        if drawn > 200 * max(count, 1):
            raise UserError(f"{env.name}: almost no free space to sample (kept {kept} of "
                            f"{drawn} points)")
        m = max(2 * (count - kept), 256)
        cand = np.column_stack([rng.uniform(b[0], b[2], m), rng.uniform(b[1], b[3], m)])
        ok = sim.admissible(cand)
        drawn += m
        kept += int(ok.sum())
        out.append(cand[ok])
    pts = np.concatenate(out)[:count]
    return pts, kept / drawn


def _widths(B: np.ndarray) -> np.ndarray:
    """Widths ``(p, 2)`` of boxes ``(p, 2, 2)`` (0 for an empty side)."""
    return np.maximum(B[:, :, 1] - B[:, :, 0], 0.0)


def informativeness(env: Environment, pairs: int = DEFAULT_PAIRS, seed: int = 0,
                    box_halfwidth: float = BOX_HALFWIDTH) -> Informativeness:
    """The map's numbers (module docstring) from ``pairs`` sampled pairs of free points."""
    from visloc.core.separators import Occlusion
    from visloc.sim.simulator import segments_hit_any

    if isinstance(pairs, bool) or not isinstance(pairs, int | np.integer) or pairs < 1:
        raise UserError(f"--pairs: must be an integer >= 1, got {pairs!r}")
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    pts, free = free_points(env, 2 * int(pairs), rng)
    p, q = pts[:pairs], pts[pairs:]
    edges = env.obstacle_edges
    seen = ~segments_hit_any(p, q, edges) if len(edges) else np.ones(pairs, dtype=bool)
    h = float(box_halfwidth)
    c1 = p + rng.uniform(-h, h, p.shape)  # box centres: the truth anywhere in its box
    c2 = q + rng.uniform(-h, h, q.shape)
    B1 = np.stack([c1 - h, c1 + h], axis=2)  # (pairs, 2 axes, [lo, hi])
    B2 = np.stack([c2 - h, c2 + h], axis=2)
    R1, R2 = Occlusion(env.inner, env.outer).contract(B1, B2, seen)
    w1, w2, v1, v2 = _widths(B1), _widths(B2), _widths(R1), _widths(R2)
    removed = 1.0 - 0.5 * (v1 / w1 + v2 / w2)  # (pairs, 2): per axis
    area = 1.0 - 0.5 * (v1.prod(axis=1) / w1.prod(axis=1) + v2.prod(axis=1) / w2.prod(axis=1))

    def weaker(mask: np.ndarray) -> float:
        return float(removed[mask].mean(axis=0).min()) if mask.any() else float("nan")

    rx, ry = (float(v) for v in removed.mean(axis=0))
    return Informativeness(
        env=env.name, pairs=int(pairs), informativeness=min(rx, ry), removed_x=rx,
        removed_y=ry, informativeness_seen=weaker(seen), informativeness_hidden=weaker(~seen),
        area_removed=float(area.mean()), visibility=float(seen.mean()),
        free_fraction=float(free), seconds=time.perf_counter() - t0)


# ----------------------------------------------------------------------------- statistics

def _ranks(v: np.ndarray) -> np.ndarray:
    """Ranks 1..n with ties given their average rank."""
    order = np.argsort(v, kind="mergesort")
    ranks = np.empty(len(v))
    ranks[order] = np.arange(1, len(v) + 1)
    for val in np.unique(v):
        tie = v == val
        ranks[tie] = ranks[tie].mean()
    return ranks


def spearman(x: Sequence[float], y: Sequence[float]) -> float:
    """Spearman's rank correlation (ties: average ranks; nan if either side is constant)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if len(x) != len(y) or len(x) < 2:
        raise ValueError("spearman: needs two sequences of the same length >= 2")
    rx, ry = _ranks(x), _ranks(y)
    sx, sy = rx.std(), ry.std()
    if sx == 0 or sy == 0:
        return float("nan")
    return float(np.mean((rx - rx.mean()) * (ry - ry.mean())) / (sx * sy))


# ----------------------------------------------------------------------------- the study

RESULTS_FILE = "results.jsonl"


def _study_maps() -> list[tuple[str, Environment]]:
    from visloc.experiments.maps import generated_maps, map_kind
    from visloc.maps.builtins import BUILTIN_NAMES, builtin_environment

    out = [("builtin", builtin_environment(n)) for n in BUILTIN_NAMES]
    return out + [(map_kind(e.name), e) for e in generated_maps()]


def load_results(study: str | os.PathLike) -> list[dict[str, Any]]:
    """The finished (map, estimator) results of a study directory, in file order (a line cut
    by a kill is skipped)."""
    path = Path(study) / RESULTS_FILE
    if not path.exists():
        return []
    out = []
    for raw in path.read_text(encoding="utf-8").splitlines():
        try:
            rec = json.loads(raw)
        except json.JSONDecodeError:
            continue
        if isinstance(rec, dict) and "env" in rec and "min_team" in rec:
            out.append(rec)
    return out


def _append(path: Path, rec: dict[str, Any]) -> None:
    line = (json.dumps(rec) + "\n").encode()
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        if os.fstat(fd).st_size:
            with open(path, "rb") as f:
                f.seek(-1, os.SEEK_END)
                if f.read(1) != b"\n":
                    os.write(fd, b"\n")
        os.write(fd, line)
        os.fsync(fd)
    finally:
        os.close(fd)


def _settings_key(rec: dict[str, Any]) -> tuple:
    return (rec["env"], rec["estimator"], tuple(rec["seeds"]), rec["steps"], rec["max_robots"])


def run_study(study: str | os.PathLike, estimators: Sequence[str] = ("paper", "default"),
              seeds: int = 2, steps: int = 1000, max_robots: int = 32,
              pairs: int = DEFAULT_PAIRS, log=print) -> list[dict[str, Any]]:
    """Run (or resume) the study into ``study`` (module docstring); return its results."""
    from visloc.experiments.minteam import min_team
    from visloc.maps.files import save_environment

    out = Path(study)
    out.mkdir(parents=True, exist_ok=True)
    (out / "maps").mkdir(exist_ok=True)
    results_path = out / RESULTS_FILE
    done = {_settings_key(r) for r in load_results(out)}
    maps = _study_maps()
    for kind, env in maps:  # the generated maps as files: `visloc min-team --env FILE` works
        f = out / "maps" / f"{env.name}.json"
        if kind != "builtin" and not f.exists():
            save_environment(env, f)
    infos = {env.name: informativeness(env, pairs=pairs) for _, env in maps}
    for est in estimators:  # every map with the first estimator, then the next
        for kind, env in maps:
            info = infos[env.name]
            key = (env.name, est, tuple(range(seeds)), steps, max_robots)
            if key in done:
                continue
            log(f"{env.name} ({kind}), {est} estimator: {info.line()}")
            res = min_team(env, estimator=est, seeds=seeds, steps=steps, max_robots=max_robots,
                           out=out / "runs", jobs=1, stop_early=True, progress=False,
                           log=lambda m: log(f"  {m}"))
            log(f"  -> minimal team {res.answer_text()} ({res.wall_s:.0f} s)")
            rec = {"env": env.name, "kind": kind, "estimator": est, "seeds": res.seeds,
                   "steps": steps, "max_robots": max_robots, "min_team": res.answer,
                   "bracket": list(res.bracket),
                   "tried": [[s.robots, s.tracked, s.ran] for s in res.tried],
                   "informativeness": info.to_dict(), "search_s": res.wall_s}
            _append(results_path, rec)
            write_report(out, log=None)
    return load_results(out)


def _team_value(rec: dict[str, Any]) -> float:
    """The minimal team for ranking: ``max_robots + 1`` when none up to the max tracked."""
    return float(rec["min_team"]) if rec["min_team"] is not None else rec["max_robots"] + 1.0


#: The numbers the study correlates with the minimal team: (key, label).
STUDY_NUMBERS: tuple[tuple[str, str], ...] = (
    ("informativeness", "informativeness: box width removed by one reading, weaker axis"),
    ("area_removed", "box area removed by one reading"),
    ("visibility", "mutual visibility: fraction of free pairs that see each other"),
)


def _pct(v: float | None) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * v:.2f} %"


def correlations(rows: list[dict[str, Any]]) -> dict[str, tuple[float, float]]:
    """Spearman's rho of each :data:`STUDY_NUMBERS` with the minimal team: over all maps
    ("none up to max" ranked as max + 1) and over the maps where some size tracked."""
    team = [_team_value(r) for r in rows]
    found = [r for r in rows if r["min_team"] is not None]
    out = {}
    for key, _ in STUDY_NUMBERS:
        x = [r["informativeness"][key] for r in rows]
        xf = [r["informativeness"][key] for r in found]
        rho_found = (spearman(xf, [_team_value(r) for r in found]) if len(found) >= 2
                     else float("nan"))
        out[key] = (spearman(x, team) if len(rows) >= 2 else float("nan"), rho_found)
    return out


def study_report(results: list[dict[str, Any]]) -> str:
    """The study's Markdown: a table per estimator and the rank correlations."""
    lines = []
    for est in dict.fromkeys(r["estimator"] for r in results):
        rows = [r for r in results if r["estimator"] == est]
        r0 = rows[0]
        lines += [f"### {est} estimator ({len(r0['seeds'])} seeds, {r0['steps']} steps, "
                  f"sizes 2..{r0['max_robots']})", "",
                  "| map | kind | informativeness | x | y | area removed | visibility | "
                  "minimal team | sizes tried (seeds tracked/run) |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for r in sorted(rows, key=lambda r: -r["informativeness"]["informativeness"]):
            i = r["informativeness"]
            team = str(r["min_team"]) if r["min_team"] is not None else f"> {r['max_robots']}"
            tried = ", ".join(f"{n} ({t}/{k})" for n, t, k in r["tried"])
            lines.append(f"| {r['env']} | {r['kind']} | {_pct(i['informativeness'])} | "
                         f"{_pct(i['removed_x'])} | {_pct(i['removed_y'])} | "
                         f"{_pct(i['area_removed'])} | {_pct(i['visibility'])} | {team} | "
                         f"{tried} |")
        lines.append("")
        if len(rows) >= 2:
            found = sum(r["min_team"] is not None for r in rows)
            lines += [f"Spearman rank correlation with the minimal team ({len(rows)} maps, "
                      f"'> max' ranked as max + 1; and over the {found} maps where some size "
                      "tracked):", ""]
            for key, (rho, rho_found) in correlations(rows).items():
                lines.append(f"- {key}: {rho:+.2f}; {rho_found:+.2f}")
            lines.append("")
    return "\n".join(lines)


def plot_study(results: list[dict[str, Any]], path: str | os.PathLike) -> Path:
    """Minimal team against each of :data:`STUDY_NUMBERS`, one row per estimator (open
    triangles: no size up to the max tracked, drawn at max + 1)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from visloc.outputs import atomic_path

    ests = list(dict.fromkeys(r["estimator"] for r in results))
    kinds = ["builtin", "open", "pillars", "offices", "corridors"]
    markers = dict(zip(kinds, "osDvP", strict=True))
    colors = dict(zip(kinds, ["k", "tab:orange", "tab:blue", "tab:green", "tab:red"],
                      strict=True))
    ncol = len(STUDY_NUMBERS)
    fig, axes = plt.subplots(len(ests), ncol, figsize=(5 * ncol, 4.2 * len(ests)),
                             squeeze=False)
    for row, est in enumerate(ests):
        rows = [r for r in results if r["estimator"] == est]
        rhos = correlations(rows)
        for col, (key, label) in enumerate(STUDY_NUMBERS):
            ax = axes[row, col]
            for kind in kinds:
                sel = [r for r in rows if r["kind"] == kind]
                if not sel:
                    continue
                for r in sel:
                    x, y = 100 * r["informativeness"][key], _team_value(r)
                    if r["min_team"] is None:
                        ax.scatter([x], [y], marker="^", facecolors="none",
                                   edgecolors=colors[kind], s=50)
                    else:
                        ax.scatter([x], [y], marker=markers[kind], color=colors[kind], s=40)
                    ax.annotate(r["env"], (x, y), fontsize=6, xytext=(3, 3),
                                textcoords="offset points")
                ax.scatter([], [], marker=markers[kind], color=colors[kind], label=kind)
            ax.set_xlabel(f"{label} (%)", fontsize=8)
            ax.set_ylabel("minimal team (robots)", fontsize=8)
            ax.set_yscale("log", base=2)
            rho, rho_found = rhos[key]
            ax.set_title(f"{est} estimator: Spearman {rho:+.2f} (tracked maps {rho_found:+.2f})",
                         fontsize=9)
            ax.grid(alpha=0.3)
            if row == 0 and col == 0:
                ax.legend(fontsize=7)
    fig.tight_layout()
    p = Path(path)
    with atomic_path(p) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
    return p


def write_report(study: str | os.PathLike, log=print) -> None:
    """Rewrite ``study.md`` and ``informativeness.png`` from ``results.jsonl``."""
    from visloc.outputs import write_text

    out = Path(study)
    # the last result per map and estimator (a rerun with more seeds supersedes the first)
    results = list({(r["env"], r["estimator"]): r for r in load_results(out)}.values())
    if not results:
        raise UserError(f"{out}: no study results yet ({RESULTS_FILE})")
    # The numbers are recomputed (a second or two) so the report follows their definition.
    maps = {env.name: env for _, env in _study_maps()}
    numbers = {name: informativeness(maps[name], pairs=r["informativeness"]["pairs"])
               for name, r in {r["env"]: r for r in results if r["env"] in maps}.items()}
    for r in results:
        if r["env"] in numbers:
            r["informativeness"] = numbers[r["env"]].to_dict()
    write_text(out / "study.md", study_report(results))
    plot_study(results, out / "informativeness.png")
    if log is not None:
        log(f"wrote {out / 'study.md'} and {out / 'informativeness.png'}")


def main(argv: list[str] | None = None) -> int:
    """``python -m visloc.experiments.informativeness --study DIR [...]``."""
    from visloc.estimate.config import ESTIMATOR_NAMES

    p = argparse.ArgumentParser(prog="python -m visloc.experiments.informativeness",
                                description="The informativeness study (module docstring).")
    p.add_argument("--study", required=True, metavar="DIR", help="study directory")
    p.add_argument("--estimators", default="paper,default", metavar="NAME,NAME")
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--max", type=int, default=32, dest="max_robots")
    p.add_argument("--pairs", type=int, default=DEFAULT_PAIRS)
    p.add_argument("--report", action="store_true",
                   help="only rewrite study.md and the plot from results.jsonl")
    args = p.parse_args(argv)
    try:
        if args.report:
            write_report(args.study)
            return 0
        ests = [e.strip() for e in args.estimators.split(",") if e.strip()]
        bad = [e for e in ests if e not in ESTIMATOR_NAMES]
        if not ests or bad:
            raise UserError(f"--estimators {args.estimators!r}: expected names among "
                            f"{', '.join(ESTIMATOR_NAMES)}")
        for name, v, lo in (("--seeds", args.seeds, 1), ("--steps", args.steps, 1),
                            ("--max", args.max_robots, 2), ("--pairs", args.pairs, 1)):
            if v < lo:
                raise UserError(f"{name} {v}: must be >= {lo}")
        run_study(args.study, estimators=ests, seeds=args.seeds, steps=args.steps,
                  max_robots=args.max_robots, pairs=args.pairs,
                  log=lambda m: print(m, flush=True))
        write_report(args.study)
    except UserError as exc:
        print(f"informativeness: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
