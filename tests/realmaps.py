"""Tracking on real-like occupancy grids: the sweep behind docs/occupancy.md (not a test).

Run ``python tests/realmaps.py [--out realmaps.jsonl] [--seeds 0,1,2] [--steps 300]``: for
each map (``turtlebot3_world`` from ``../shared/maps`` when present, then the generated
warehouse, office and lab grids of :mod:`visloc.maps.occupancy`, two seeds of each, 5 cm
cells, written to ``--maps``) and each seed, 8 robots are simulated with visibility and with
odometry only; one JSON line per run is appended to ``--out`` as it finishes, and runs
already in the file are skipped, so an interrupted sweep keeps what it finished and goes
on from there. Then prints a table: final widths per seed (``*``: tracked by the paper's
rule), the smallest containment and the largest ratio of a final width to odometry-only's,
and how many maps track in every seed.

``--split`` instead measures what a per-robot union of boxes (a subpaving) could gain: each
box of the same runs at every 10th step, minus the map's solid polygons, its free part's
share of the box, how often that free part falls into several pieces, and there the area of
the pieces' boxes against the hull's.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TURTLEBOT3 = ROOT.parent / "shared" / "maps" / "turtlebot3_world" / "map.yaml"
RESOLUTION = 0.05


def maps(folder: Path) -> dict[str, Path]:
    """The map YAMLs of the sweep, the generated ones written once into ``folder``."""
    from visloc.maps.occupancy import lab_image, office_image, warehouse_image, write_map

    out = {"turtlebot3_world": TURTLEBOT3} if TURTLEBOT3.exists() else {}
    made = {"warehouse": lambda: warehouse_image(400, 600, seed=1),
            "office": lambda: office_image(0), "lab": lambda: lab_image(0),
            "warehouse2": lambda: warehouse_image(400, 600, seed=2),
            "office2": lambda: office_image(1), "lab2": lambda: lab_image(1)}
    folder.mkdir(parents=True, exist_ok=True)
    for name, image in made.items():
        path = folder / f"{name}.yaml"
        if not path.exists():
            write_map(path, image(), RESOLUTION)
        out[name] = path
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="realmaps.jsonl")
    p.add_argument("--maps", default="realmaps", help="folder for the generated maps")
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--robots", type=int, default=8)
    p.add_argument("--split", action="store_true",
                   help="measure the free part of the boxes instead (module docstring)")
    args = p.parse_args(argv)
    if args.split:
        return split(args)

    from visloc.maps.occupancy import grid_environment, load_occupancy_grid
    from visloc.sim.run import simulate

    seeds = [int(s) for s in args.seeds.split(",")]
    out = Path(args.out)
    done = {}
    if out.exists():
        for line in out.read_text().splitlines():
            r = json.loads(line)
            done[(r["env"], r["seed"], r["visibility"])] = r
    with out.open("a") as f:
        for name, path in maps(Path(args.maps)).items():
            env = grid_environment(load_occupancy_grid(path), name=name)
            for seed in seeds:
                for visibility in (True, False):
                    if (name, seed, visibility) in done:
                        continue
                    s = simulate(env, robots=args.robots, steps=args.steps, seed=seed,
                                 record=False, visibility=visibility).summary()
                    r = {k: s[k] for k in ("final_width_x_cm", "final_width_y_cm",
                                           "verdict", "containment", "iteration_ms")}
                    r.update(env=name, seed=seed, visibility=visibility)
                    done[(name, seed, visibility)] = r
                    f.write(json.dumps(r) + "\n")
                    f.flush()
                    print(f"{name} seed {seed} {'visibility' if visibility else 'odometry'}: "
                          f"{r['verdict']}", file=sys.stderr, flush=True)
    names = list(dict.fromkeys(k[0] for k in done))
    every = 0
    for name in names:
        runs = [(done[(name, s, True)], done[(name, s, False)]) for s in seeds]
        cells = " ".join(f"{v['final_width_x_cm']:.0f}/{v['final_width_y_cm']:.0f}"
                         f"{'*' if v['verdict'] == 'tracked' else ' '}" for v, _ in runs)
        ratio = max(max(v["final_width_x_cm"] / o["final_width_x_cm"],
                        v["final_width_y_cm"] / o["final_width_y_cm"]) for v, o in runs)
        tracked = sum(v["verdict"] == "tracked" for v, _ in runs)
        every += tracked == len(seeds)
        print(f"{name:18s} {cells:36s} tracked {tracked}/{len(seeds)}  containment "
              f"{min(v['containment'] for v, _ in runs):.4f}  width/odometry <= {ratio:.2f}")
    print(f"maps tracked in every seed: {every} of {len(names)}")
    return 0


def split(args: argparse.Namespace) -> int:
    """The ``--split`` measurement (module docstring), one line per map."""
    import numpy as np
    import shapely

    from visloc.maps.environment import solid_union
    from visloc.maps.occupancy import grid_environment, load_occupancy_grid
    from visloc.sim.run import simulate

    seeds = [int(s) for s in args.seeds.split(",")]
    for name, path in maps(Path(args.maps)).items():
        env = grid_environment(load_occupancy_grid(path), name=name)
        solid = solid_union(env.free_space_polygons()[0])
        share, kept, n = [], [], 0
        for seed in seeds:
            r = simulate(env, robots=args.robots, steps=args.steps, seed=seed, record=True)
            for b in r.boxes[10::10].reshape(-1, 2, 2):
                box = shapely.box(b[0, 0], b[1, 0], b[0, 1], b[1, 1])
                free = box.difference(solid)
                n += 1
                share.append(free.area / box.area)
                parts = [g for g in getattr(free, "geoms", [free]) if g.area > 1e-6]
                if len(parts) > 1:
                    kept.append(sum(shapely.box(*g.bounds).area for g in parts)
                                / shapely.box(*free.bounds).area)
        gain = f"{np.median(kept):.2f}" if kept else "-"
        print(f"{name:18s} {n} boxes: free part median {np.median(share):.2f} (10 %: "
              f"{np.quantile(share, 0.1):.2f}); in pieces {len(kept)} ({100 * len(kept) / n:.1f} "
              f"%), there the pieces' boxes / the hull, median {gain}", flush=True)
    return 0


if __name__ == "__main__":
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    sys.exit(main())
