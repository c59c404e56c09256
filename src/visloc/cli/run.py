"""``visloc run``: one simulated pose-tracking run (the paper's experiment), summarized.

The summary says whether the team tracked (the paper's success rule,
:func:`visloc.sim.metrics.is_success`) and puts the widths in context: as a share of the
map's sides, and beside the **odometry-only baseline** of the same run (the widths the
same odometry and compass readings give without visibility and without priors: the paper's
baseline, ``visloc run --no-visibility``).

The baseline is computed by default, because it is cheap and it is what the widths mean:
without visibility the boxes only follow the prediction ``[x] + [d] (cos [θ], sin [θ])``,
so a second team is stepped in lockstep on the readings of the same run (one interval
prediction per step: about 0.4 s on the default 1500-step run, half the cost of a second
simulation) and gives exactly the numbers of ``visloc run --no-visibility`` with the same
seed (the trajectories depend only on the seed). ``--no-baseline`` skips it.

Extending the summary: :data:`SUMMARY_SECTIONS` lists functions ``(summary, context) ->
lines``, printed in order after the widths; append to it.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from typing import Any

from visloc.cli.checks import (
    add_force_option,
    check_run_memory,
    distinct_outputs,
    kernel_groups,
    map_inputs,
    warm_up_kernels,
    write_together,
)
from visloc.cli.options import (
    add_compare_option,
    add_estimator_options,
    add_fault_options,
    add_point_options,
    add_simulation_options,
    check_compare,
    check_simulation_args,
    estimator_from_args,
    faults_from_args,
)
from visloc.errors import UserError
from visloc.text import plural


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "run", help="simulate robots and track them (paper's experiment)",
        description="Simulate point robots moving randomly (20 cm per step) in an environment "
                    "and track them with guaranteed boxes from odometry, compass and visibility. "
                    "Widths are averaged over robots (and over steps 0..K inclusive for the "
                    "averages), in cm, as in the paper's Table I.")
    add_simulation_options(p)
    p.add_argument("--no-visibility", action="store_true",
                   help="odometry and compass only, without priors unless --priors is given "
                        "(the paper's baseline; no contraction)")
    p.add_argument("--json", metavar="PATH", help="also write the summary as JSON to PATH")
    add_force_option(p, "the --json, --mcap, --out and --tum files if they exist")
    p.add_argument("--mcap", metavar="OUT.mcap", help="write the run for Foxglove (docs/ros.md)")
    p.add_argument("--out", metavar="CSV",
                   help="write the boxes of every step as 'visloc track' does: "
                        "step,robot,x_lo,x_hi,y_lo,y_hi,inside")
    p.add_argument("--tum", metavar="DIR",
                   help="write box centres and true positions per robot as TUM trajectories "
                        "in DIR (robot_<i>.tum, truth_<i>.tum), as 'visloc track' does")
    p.add_argument("--no-baseline", action="store_true",
                   help="do not compute the odometry-only widths shown for comparison (they "
                        "cost about a fifth of the run's time)")
    p.add_argument("--witnesses", action="store_true",
                   help="also follow witnesses: trajectories the data cannot tell from the "
                        "truth (odometry within its bounds, at most --outliers wrong readings "
                        "per robot and step); report those outside their boxes (0 for a sound "
                        "estimator) and the widths of their hull, a lower bound on any sound "
                        "box's (docs/faults.md)")
    add_estimator_options(p)
    add_point_options(p)
    add_compare_option(p)
    add_fault_options(p)
    p.set_defaults(func=run)


def _verdict(s: dict) -> str:
    """The run's verdict with the reason (:func:`visloc.sim.metrics.verdict`): "tracked" only
    when no robot-step was lost and the paper's success rule holds on the widths."""
    from visloc.sim.metrics import SUCCESS_FINAL_CM, is_success, verdict

    fx, fy = s["final_width_x_cm"], s["final_width_y_cm"]
    bound = f"{SUCCESS_FINAL_CM:.0f} cm"
    rule = s.get("widths_rule")
    if rule is None:
        rule = is_success(s["avg_width_x_cm"], s["avg_width_y_cm"], fx, fy)
    if rule:
        widths = (f"both final widths within {bound}"
                  if fx <= SUCCESS_FINAL_CM and fy <= SUCCESS_FINAL_CM
                  else "the widths do not grow (average >= final)")
    else:
        widths = f"final widths above {bound} and growing"
    judged = s.get("verdict") or verdict(rule, s.get("lost_robot_steps"),
                                         s.get("empty_boxes", 0) + s.get("suspected", 0),
                                         s.get("flagged_robot_steps", 0))
    if judged == "tracked":
        return f"tracked: no robot-step lost, {widths} (the paper's success rule)"
    if judged == "not tracked":
        return f"not tracked: {widths} (the paper's success rule)"
    if judged == "lost":
        lost, unflagged = s["lost_robot_steps"], s.get("unflagged_lost_robot_steps")
        return (f"lost: {plural(lost, 'robot-step')} outside their boxes ({unflagged} "
                f"unflagged), whatever the widths ({widths})")
    # the truth is unknown: say what the data can, and that tracking is not known
    if judged == "consistent":
        what = "consistent: no box emptied, no robot flagged"
    else:
        empty, flagged = s.get("empty_boxes", 0) + s.get("suspected", 0), \
            s.get("flagged_robot_steps", 0)
        what = (f"inconsistent: {plural(empty, 'inconsistency', 'inconsistencies')}, "
                f"{plural(flagged, 'flagged robot-step')}")
    return f"{what}; {widths}; tracking not known (no truth to check the boxes against)"


def _width_lines(s: dict, ctx: dict) -> list[str]:
    lines = [
        f"  average width   x {s['avg_width_x_cm']:8.1f} cm   y {s['avg_width_y_cm']:8.1f} cm"
        "   (robots x steps 0..K)",
    ]
    final = (f"  final width     x {s['final_width_x_cm']:8.1f} cm   "
             f"y {s['final_width_y_cm']:8.1f} cm")
    size = ctx.get("size")
    if size is not None:
        w, h = size
        final += (f"   ({s['final_width_x_cm'] / w:.1%} x {s['final_width_y_cm'] / h:.1%} of "
                  f"the {w / 100:g} x {h / 100:g} m map)")
    lines.append(final)
    base = ctx.get("baseline")
    if base is not None:
        bx, by = base["final_width_x_cm"], base["final_width_y_cm"]
        ratio = (bx + by) / max(s["final_width_x_cm"] + s["final_width_y_cm"], 1e-12)
        compared = (f"{ratio:.1f}x wider" if ratio >= 1 else
                    f"{1 / max(ratio, 1e-12):.1f}x narrower")
        lines.append(f"  odometry only   x {bx:8.1f} cm   y {by:8.1f} cm   (final without "
                     f"visibility: {compared})")
    return lines


def _centre_lines(s: dict, ctx: dict) -> list[str]:
    if "centre_error_mean_cm" not in s:
        return []
    return [f"  box centre      {s['centre_error_mean_cm']:.1f} cm from the truth on average, "
            f"median {s['centre_error_median_cm']:.1f} cm (robot-steps 1..K)"]


def _time_lines(s: dict, ctx: dict) -> list[str]:
    line = f"  iteration time  {s['iteration_ms']:.2f} ms (prediction + contractions)"
    if ctx.get("seconds") is not None:
        line += f", run {ctx['seconds']:.1f} s"
    return [line]


def _guarantee_lines(s: dict, ctx: dict) -> list[str]:
    lines = []
    if s.get("containment") is not None:
        lines.append(f"  containment     {100 * s['containment']:.3f} % of robot-steps")
    lines.append(f"  inconsistencies {s['empty_boxes']}")
    if s.get("suspected"):
        lines.append(f"  suspected       {s['suspected']} (the history detector: readings set "
                     f"aside, boxes kept)")
    return lines


#: The summary's sections after the header and verdict: ``(summary, context) -> lines``.
#: ``context`` holds ``size`` (the map's sides, cm), ``baseline`` (the odometry-only
#: summary, or None) and ``seconds`` (the run's wall time, kernel compilation excluded).
SUMMARY_SECTIONS: list[Callable[[dict, dict], list[str]]] = [
    _width_lines,
    _centre_lines,
    _time_lines,
    _guarantee_lines,
    lambda s, ctx: _fault_lines(s),
    lambda s, ctx: _witness_lines(s),
    lambda s, ctx: _point_lines(s),
]


def _point_lines(s: dict) -> list[str]:
    """The point estimate's line (``--point``) and the peer filter's (``--compare``)."""
    lines = []
    if "point_inside_box" in s:
        line = "  point estimate  "
        if "point_rmse_cm" in s:
            line += f"RMSE {s['point_rmse_cm']:.1f} cm, p95 {s['point_p95_cm']:.1f} cm, "
        lines.append(line + f"inside its box {100 * s['point_inside_box']:.3f} % of "
                     f"robot-steps, {s['point_ms']:.2f} ms a step "
                     f"({s['estimator']['particles']} particles per robot)")
    if "peer_rmse_cm" in s:
        lines.append(f"  peer filter     RMSE {s['peer_rmse_cm']:.1f} cm, p95 "
                     f"{s['peer_p95_cm']:.1f} cm, hull containment "
                     f"{100 * s['peer_hull_containment']:.3f} % of robot-steps, "
                     f"{s['peer_ms']:.2f} ms a step (the same particles without the boxes)")
    elif "peer_ms" in s:  # a log without the truth
        lines.append(f"  peer filter     {s['peer_ms']:.2f} ms a step (the same particles "
                     f"without the boxes; no truth: no RMSE, no containment)")
    return lines


def format_summary(s: dict, errors: str, total_seconds: float | None = None,
                   context: dict | None = None) -> str:
    """The human-readable summary printed by ``visloc run``: header, verdict, then every
    section of :data:`SUMMARY_SECTIONS`. ``context``: see :data:`SUMMARY_SECTIONS`."""
    ctx = dict(context or {})
    ctx.setdefault("seconds", total_seconds)
    vis = "off (odometry + compass only)" if s["mode"] == "odometry" else "on"
    lines = [
        f"env {s['env']}, {plural(s['robots'], 'robot')}, {plural(s['steps'], 'step')}, "
        f"seed {s['seed']}, mode {s['mode']}, errors {errors}, visibility {vis}",
        f"  verdict         {_verdict(s)}",
    ]
    for section in SUMMARY_SECTIONS:
        lines += section(s, ctx)
    return "\n".join(lines)


def _fault_lines(s: dict) -> list[str]:
    """The summary's lines on faults: lost robot-steps (when faults were injected or some
    robot-step was lost), events, kidnap, injected faults."""
    def steps(v):
        return "never" if v is None else f"after {v} steps"

    lines = []
    lost = s.get("lost_robot_steps")
    # a clean run (no fault injected, nothing lost) has no "lost" line (the JSON keeps the 0)
    if lost is not None and (lost or s.get("faults")):
        lines.append(f"  lost            {s['lost_robot_steps']} robot-steps "
                     f"({s['unflagged_lost_robot_steps']} unflagged)")
    ev = {k: v for k, v in s.get("events", {}).items() if v}
    if ev:
        lines.append("  events          " + ", ".join(f"{k} {v}" for k, v in ev.items()))
    if "steps_to_flag" in s:
        lines.append(f"  kidnap          flagged {steps(s['steps_to_flag'])}, contained "
                     f"{steps(s['steps_to_contain'])}, re-localized "
                     f"{steps(s['steps_to_relocalize'])}; other robots lost "
                     f"{s['kidnap_others_lost_robot_steps']} robot-steps")
    counts = s.get("faults", {}).get("counts", {})
    if counts:
        lines.append("  faults          " + ", ".join(f"{k.replace('_', ' ')} {v}"
                                                       for k, v in counts.items()))
    return lines


def _witness_lines(s: dict) -> list[str]:
    """The witnesses' line (``--witnesses``)."""
    if "witnesses_outside" not in s:
        return []
    return [f"  witnesses       {s['witnesses_outside']} of {s['witness_steps']} witness-steps "
            "outside their boxes; their hull with the truth: average "
            f"x {s['witness_avg_width_x_cm']:.1f} y {s['witness_avg_width_y_cm']:.1f} cm, "
            f"final x {s['witness_final_width_x_cm']:.1f} y "
            f"{s['witness_final_width_y_cm']:.1f} cm (no sound box is narrower)"]


def _witnesses(env: Any, args: argparse.Namespace, estimator: Any) -> Any:
    """The ``--witnesses`` callback, after checking the run fits the witnesses' model."""
    from visloc.sim.witness import Witnesses

    if args.no_visibility:
        raise UserError("--witnesses: needs visibility (they follow the readings)")
    if estimator.max_range is not None or estimator.fov is not None:
        raise UserError("--witnesses: only the plain visibility sensor is supported "
                        "(no --max-range, no --fov)")
    if args.kidnap is not None or args.odometry_fault is not None:
        raise UserError("--witnesses: assumes odometry within its bounds (no --kidnap, "
                        "no --odometry-fault)")
    return Witnesses(env, outliers=estimator.outliers)


def _witness_summary(w: Any) -> dict:
    """The ``--json`` keys of ``--witnesses``: witness-steps outside their boxes, of how many,
    and the widths (cm) of the hull of each robot's truth and witnesses."""
    steps = len(w.widths) * w.positions.shape[0] * w.positions.shape[1]
    return {"witnesses_outside": int(w.outside), "witness_steps": int(steps),
            **{f"witness_{k}": v for k, v in _widths_cm(w.widths).items()}}


def _widths_cm(widths) -> dict[str, float]:
    """The average (robots x steps) and final widths in cm of ``(K+1, n, 2)`` widths in m,
    keyed as in the run summary."""
    import numpy as np

    w = np.asarray(widths) * 100.0
    return {"avg_width_x_cm": float(w[:, :, 0].mean()),
            "avg_width_y_cm": float(w[:, :, 1].mean()),
            "final_width_x_cm": float(w[-1, :, 0].mean()),
            "final_width_y_cm": float(w[-1, :, 1].mean())}


class _Baseline:
    """The odometry-only boxes of the same run, stepped in lockstep on its readings (a
    :func:`~visloc.sim.simulate` callback): a team without visibility and without priors,
    given the same odometry and compass as the run's team."""

    def __init__(self, env: Any):
        from visloc.sim.run import baseline_estimator

        self.env = env
        self.estimator = baseline_estimator()
        self.team: Any = None
        self.widths: list[Any] = []  # (n, 2) arrays

    def __call__(self, frame: Any) -> None:
        if frame.step == 0:
            self.team = self.estimator.team(self.env, frame.boxes)
            boxes = frame.boxes
        else:
            m = frame.measurement
            boxes = self.team.predict(m.distances, m.headings)
        self.widths.append(boxes[:, :, 1] - boxes[:, :, 0])

    def summary(self) -> dict[str, float]:
        return _widths_cm(self.widths)


def run(args: argparse.Namespace) -> int:
    from visloc.logs.export import boxes_csv_text, tum_texts
    from visloc.maps.files import resolve_environment
    from visloc.outputs import check_output
    from visloc.sim import simulate

    check_simulation_args(args)
    check_compare(args)
    if args.no_visibility and args.priors is None:
        args.priors = "none"  # the paper's baseline: odometry and compass alone
    estimator = estimator_from_args(args)
    faults = faults_from_args(args)
    json_path = (check_output(args.json, "--json", overwrite=args.force,
                              inputs=map_inputs(args.env)) if args.json is not None else None)
    boxes_out = args.out is not None or args.tum is not None  # every step's boxes kept
    csv_path = (check_output(args.out, "--out", overwrite=args.force,
                             inputs=map_inputs(args.env)) if args.out is not None else None)
    if args.tum is not None:
        from visloc.logs.export import check_tum_dir

        check_tum_dir(args.tum, args.robots, True, "--tum", force=args.force,
                      inputs=map_inputs(args.env), points=estimator.point is not None)
    env = resolve_environment(args.env)
    check_run_memory(args.robots, args.steps, record=args.mcap is not None or boxes_out,
                     segments=len(env.inner) + len(env.outer))
    mcap_path = None
    if args.mcap is not None:  # the packages and the path, before the run
        from visloc.logs.foxglove import McapRecorder, check_mcap_output

        mcap_path = check_mcap_output(args.mcap, overwrite=args.force,
                                      inputs=map_inputs(args.env))
    distinct_outputs([("--json", json_path), ("--mcap", mcap_path), ("--out", csv_path)])
    mcap = McapRecorder() if mcap_path is not None else None

    def run_for(steps: int, callback: Any = None, progress: bool | None = None) -> Any:
        try:
            return simulate(env, robots=args.robots, steps=steps, seed=args.seed,
                            estimator=estimator, visibility=not args.no_visibility,
                            errors=args.errors, record=boxes_out, progress=progress,
                            faults=faults,
                            callback=callback)
        except ValueError as exc:  # e.g. no room for the robots in a user map
            raise UserError(str(exc)) from None

    # Compile before the clock starts (and before the progress bar's ETA): two steps of the
    # same run compile everything it uses; the compilation is not the run's time.
    warm_up_kernels("visloc run", groups=kernel_groups(estimator, args.robots),
                    rehearse=lambda: run_for(min(args.steps, 2), _Baseline(env), False))
    baseline = None if args.no_visibility or args.no_baseline else _Baseline(env)
    witnesses = _witnesses(env, args, estimator) if args.witnesses else None
    peer = None
    if args.compare == "particles":
        from visloc.sim.peer import PeerFilter

        peer = PeerFilter(env, estimator, args.seed, particles=args.particles)
    follow = [c for c in (baseline, witnesses, peer, mcap) if c is not None]
    t0 = time.perf_counter()
    result = run_for(args.steps, (lambda f: [c(f) for c in follow]) if follow else None)
    total = time.perf_counter() - t0
    summary = result.summary()
    if witnesses is not None:
        summary.update(_witness_summary(witnesses))
    if peer is not None:
        summary.update(peer.summary())
    b = env.bounds
    context = {"size": (100.0 * (b[2] - b[0]), 100.0 * (b[3] - b[1])),
               "baseline": baseline.summary() if baseline is not None else None}
    print(format_summary(summary, args.errors, total, context))
    outputs: list[tuple[Any, str | bytes]] = []
    if json_path is not None:
        outputs.append((json_path, json.dumps(summary, indent=2) + "\n"))
    if mcap is not None:
        outputs.append((mcap_path, mcap.data(env, points=result.points)))
    if csv_path is not None:  # what visloc track writes
        outputs.append((csv_path, boxes_csv_text(result.boxes, truth=result.truth,
                                                 points=result.points,
                                                 covariances=result.covariances)))
    tum = (tum_texts(args.tum, result.boxes, truth=result.truth, points=result.points)
           if args.tum is not None else [])
    write_together(outputs + tum, tum_dir=args.tum)
    if mcap is not None:
        print(f"wrote {args.mcap}")
    if csv_path is not None:
        print(f"wrote {csv_path} ({args.steps + 1} steps x {args.robots} robots)")
    if args.tum is not None:
        print(f"wrote {len(tum)} TUM trajectories to {args.tum}")
    return 0
