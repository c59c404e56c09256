"""The ``solid`` field of JSON maps: the region robots never enter, stated explicitly, so that
a map whose free space is enclosed by walls (every grid map of a real building) converts to
JSON and behaves exactly as the grid map it came from."""

from __future__ import annotations

import json
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

from visloc.cli import main
from visloc.core.priors import FreeSpace
from visloc.errors import UserError
from visloc.maps.builtins import builtin_environment
from visloc.maps.environment import Environment
from visloc.maps.files import (
    environment_from_dict,
    environment_to_dict,
    load_environment,
    save_environment,
    validate_environment,
)
from visloc.maps.occupancy import OccupancyGrid, grid_environment, load_occupancy_map, write_map

TB3 = Path(__file__).resolve().parents[2] / "shared" / "maps" / "turtlebot3_world" / "map.yaml"
needs_tb3 = pytest.mark.skipif(not TB3.exists(), reason="shared turtlebot3 map not present")

FREE, OCC, UNK = 254, 0, 205

WALLS = [[[0, 0], [4, 0], [4, 0.25], [0, 0.25]], [[0, 2.75], [4, 2.75], [4, 3], [0, 3]],
         [[0, 0.25], [0.25, 0.25], [0.25, 2.75], [0, 2.75]],
         [[3.75, 0.25], [4, 0.25], [4, 2.75], [3.75, 2.75]]]
PILLAR = [[1.5, 1], [2.5, 1], [2.5, 2], [1.5, 2]]


def ring_segments(*rings) -> list:
    return [[list(map(float, r[k])), list(map(float, r[(k + 1) % len(r)]))]
            for r in rings for k in range(len(r))]


def room(**changes) -> dict:
    """A 4 x 3 m room: walls 25 cm thick along the border, a pillar; E+ = the walls' two
    rings and the pillar's boundary, so every point of the map is in a bounded face of E+."""
    data = {"name": "room", "bounds": [0, 0, 4, 3], "obstacles": [*WALLS, PILLAR],
            "inner": [],
            "outer": ring_segments([[0, 0], [4, 0], [4, 3], [0, 3]],
                                   [[0.25, 0.25], [3.75, 0.25], [3.75, 2.75], [0.25, 2.75]],
                                   PILLAR),
            "solid": [*WALLS, PILLAR]}
    data.update(changes)
    return data


def write_grid(tmp_path: Path, img: np.ndarray, name: str = "g", resolution: float = 0.25,
               origin: str = "[0.0, 0.0, 0.0]") -> Path:
    Image.fromarray(np.asarray(img, dtype=np.uint8)).save(tmp_path / f"{name}.pgm")
    y = tmp_path / f"{name}.yaml"
    y.write_text(f"image: {name}.pgm\nresolution: {resolution}\norigin: {origin}\nnegate: 0\n"
                 "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return y


def walled_image() -> np.ndarray:
    """Unknown space around an occupied wall enclosing a free room with a pillar."""
    img = np.full((16, 20), UNK, np.uint8)
    img[2:14, 2:18] = OCC
    img[3:13, 3:17] = FREE
    img[6:9, 8:10] = OCC
    img[6:9, 10:11] = UNK
    return img


def same_run(a, b) -> None:
    assert np.array_equal(a.truth, b.truth)
    assert np.array_equal(a.boxes, b.boxes)  # bit for bit (NaN-free: no empty box)
    assert np.array_equal(a.visibility, b.visibility)
    assert a.summary()["containment"] == 1.0 and a.summary()["empty_boxes"] == 0


# ----------------------------------------------------------------------------- the format

def test_room_with_solid_is_valid_and_without_it_has_no_free_space():
    env = environment_from_dict(room(), "room.json")
    assert len(env.solid) == 5 and env.robots_outside_outer
    free = shapely.box(0, 0, 4, 3).difference(env.solid_region())
    assert free.equals(shapely.box(0.25, 0.25, 3.75, 2.75).difference(shapely.box(1.5, 1, 2.5,
                                                                                    2)))
    # merged: the four walls are one polygon whose hole is the room, and the pillar
    polygons, disjoint = env.free_space_polygons()
    assert disjoint and sorted(len(p) for p in polygons) == [1, 2]
    assert shapely.MultiPolygon([shapely.Polygon(p[0], p[1:]) for p in polygons]).equals(
        shapely.union_all([shapely.Polygon(r) for r in [*WALLS, PILLAR]]))
    # the prior keeps a box in the room, and empties one inside the pillar
    prior = FreeSpace(polygons, disjoint=disjoint)
    inside = np.array([[[0.5, 1.0], [0.5, 1.0]]])
    assert np.array_equal(prior.contract(inside), inside)
    assert np.isinf(prior.contract(np.array([[[1.6, 1.9], [1.2, 1.8]]]))).all()
    data = room()
    del data["solid"]
    with pytest.raises(UserError, match=r"^room.json: no free space: the regions enclosed by "
                                        r"the outer segments \(E\+\) cover .*'solid' field"):
        environment_from_dict(data, "room.json")


def test_old_files_behave_as_before():
    """No ``solid``: the bounded faces of E+ are solid, the prior uses E+'s closed rings, and
    the file written back has no ``solid`` field."""
    env = builtin_environment("E1")
    assert env.solid is None
    d = environment_to_dict(env)
    assert "solid" not in d
    back = environment_from_dict(json.loads(json.dumps(d)), "e1.json")
    assert back == env and back.solid is None
    polygons, disjoint = back.free_space_polygons()
    assert disjoint and len(polygons) == len(env.obstacles)
    assert back.solid_region().equals(shapely.union_all(
        [shapely.Polygon(p[0], p[1:]) for p in polygons]))


def test_solid_round_trips_through_the_file(tmp_path):
    env = environment_from_dict(room(), "room.json")
    p = save_environment(env, tmp_path / "room.json")
    back = load_environment(p)
    assert back == env and back.solid is not None
    assert json.loads(p.read_text())["solid"] == [[[float(c) for c in v] for v in r]
                                                  for r in [*WALLS, PILLAR]]
    assert back != replace(env, solid=env.solid[:-1])  # solid is part of equality
    assert back != replace(env, solid=None)


def test_solid_may_overlap_and_extend_beyond_bounds():
    """One polygon for all four walls' outline plus the room would be the whole map; instead
    a solid polygon reaching beyond ``bounds`` (E+ grown outward past the border)."""
    outer = ring_segments([[-1, -1], [5, -1], [5, 4], [-1, 4]],
                          [[0.25, 0.25], [3.75, 0.25], [3.75, 2.75], [0.25, 2.75]], PILLAR)
    solid = [[[-1, -1], [5, -1], [5, 0.25], [-1, 0.25]],  # overlaps the two side pieces
             [[-1, 2.75], [5, 2.75], [5, 4], [-1, 4]],
             [[-1, -1], [0.25, -1], [0.25, 4], [-1, 4]],
             [[3.75, -1], [5, -1], [5, 4], [3.75, 4]], PILLAR]
    env = environment_from_dict(room(outer=outer, solid=solid), "big.json")
    assert env.solid_region().area == pytest.approx(6 * 5 - 3.5 * 2.5 + 1)


@pytest.mark.parametrize("solid, message", [
    ("walls", "solid: expected a list of polygons (each a list of [x, y] vertices), got "
              '"walls"'),
    ([PILLAR, 7], "solid[1]: expected a polygon (list of [x, y] vertices), got 7"),
    ([[[1.5, 1], [2.5, 1], [2.5]]], "solid[0][2]: expected a point [x, y] of two numbers, got "
                                    "[2.5]"),
    ([[[1.5, 1], [2.5, 1], [2.5, float("nan")]]], "solid[0][2]: coordinates must be finite"),
    ([[[1.5, 1], [2.5, 1]]], "solid[0]: a polygon needs at least 3 vertices, got 2"),
    ([[*PILLAR, PILLAR[0]]], "solid[0]: last vertex repeats the first"),
    ([[[1.5, 1], [2.5, 2], [2.5, 1], [1.5, 2]]], "solid[0]: polygon is self-intersecting"),
    ([[[0, 0], [1, 1], [2, 2]]], "solid[0]: polygon has zero area"),
    ([[[0, 0], [True, 0], [1, 1]]], "solid[0][1]: expected a point [x, y] of two numbers"),
    ([[[0, 0], [1e7, 0], [1, 1]]], "solid[0][1]: [10000000.0, 0] is beyond"),
    ([*WALLS], "obstacles[4] is not inside the solid region"),
    ([*WALLS, [[1.4, 1], [2.5, 1], [2.5, 2], [1.4, 2]]],
     "solid[4]: its edge near (1.4, 1.5) borders free space but is not on an outer segment"),
    ([*WALLS, PILLAR, [[1, 0.25], [1.2, 0.25], [1.2, 0.5]]],  # a triangle on the wall
     "solid[5]: its edge near ("),
    ([[[0, 0], [4, 0], [4, 3], [0, 3]]],
     "no free space: the solid region (solid) covers the whole region [0.0, 0.0, 4.0, 3.0]"),
])
def test_malformed_solid_names_file_field_and_value(solid, message, tmp_path, capsys):
    f = tmp_path / "m.json"
    f.write_text(json.dumps(room(solid=solid)))
    with pytest.raises(UserError) as exc:
        load_environment(f)
    assert str(exc.value).startswith(f"{f}: ") and message in str(exc.value), str(exc.value)
    assert main(["env", "check", str(f)]) == 2
    assert capsys.readouterr().err.strip() == f"visloc env: error: {exc.value}"


def test_solid_needs_robots_outside_outer():
    with pytest.raises(UserError, match=r"^r.json: solid: given with robots_outside_outer "
                                        "false"):
        environment_from_dict(room(robots_outside_outer=False), "r.json")
    env = environment_from_dict(room(), "r.json")
    with pytest.raises(ValueError, match="solid needs robots_outside_outer"):
        replace(env, robots_outside_outer=False)
    with pytest.raises(ValueError, match=r"solid\[0\]: expected a ring"):
        Environment("x", np.array([0.0, 0.0, 1.0, 1.0]), solid=(np.zeros((2, 2)),))


def test_empty_solid_leaves_everything_free():
    env = environment_from_dict({"bounds": [0, 0, 2, 2], "obstacles": [], "solid": []}, "e")
    assert env.solid == () and env.free_space_polygons() == ([], True)
    assert env.solid_region().is_empty


# ----------------------------------------------------------------------------- grids

def test_import_of_an_enclosed_grid_runs_bit_for_bit_like_the_yaml(tmp_path, capsys):
    """Margins of one cell: E+ and the solid reach one cell beyond the map's extent."""
    from visloc.sim import simulate

    y = write_grid(tmp_path, walled_image(), origin="[-1.0, 0.5, 0.0]")
    out = tmp_path / "g.json"
    assert main(["env", "import", str(y), "--out", str(out), "--outer-margin", "0.2",
                 "--inner-margin", "0.1"]) == 0
    assert "solid polygons" in capsys.readouterr().out
    assert main(["env", "check", str(out)]) == 0
    capsys.readouterr()
    env, back = load_occupancy_map(y, inner_margin=0.1, outer_margin=0.2), load_environment(out)
    assert back == env and back.grid == env.grid
    assert (back.grid.inner_cells, back.grid.outer_cells) == (1, 1)
    (polygons, exact), (grid_polygons, _) = back.free_space_polygons(), env.free_space_polygons()
    assert exact and len(polygons) == len(grid_polygons)
    assert back.solid_region().equals(env.grid.solid_region("outer"))
    assert min(p[0][:, 0].min() for p in back.solid) == -1.25  # one cell past the extent
    same_run(simulate(env, robots=8, steps=30, seed=4), simulate(back, robots=8, steps=30,
                                                                  seed=4))


@needs_tb3
def test_turtlebot3_world_imports_checks_and_runs_like_the_yaml(tmp_path, capsys):
    from visloc.sim import simulate

    out = tmp_path / "tb.json"
    assert main(["env", "import", str(TB3), "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip() == (
        f"wrote map to {out} (162 obstacles, 783 inner / 388 outer segments, 10 solid "
        "polygons, region 19.2 x 19.2 m)")
    assert main(["env", "check", str(out)]) == 0
    capsys.readouterr()
    env, back = load_occupancy_map(TB3), load_environment(out)
    assert back == env
    same_run(simulate(env, robots=8, steps=30, seed=0), simulate(back, robots=8, steps=30,
                                                                  seed=0))
    # and the file written back from the JSON map is the same file
    again = save_environment(back, tmp_path / "again.json")
    assert again.read_text() == out.read_text()
    # the version-1 file an earlier visloc wrote (the solid as the grid's rectangles, no
    # version field) still loads, and runs bit for bit like the YAML
    old = environment_to_dict(replace(env, solid=tuple(env.grid.solid_rings("outer")),
                                      grid=None))
    assert "version" not in old and len(old["solid"]) == 162
    v1 = tmp_path / "v1.json"
    v1.write_text(json.dumps(old))
    first = load_environment(v1)
    assert first.solid_region().equals(env.solid_region())
    assert first.free_space_polygons()[1]  # merged exactly (every vertex a cell corner)
    same_run(simulate(env, robots=8, steps=30, seed=0), simulate(first, robots=8, steps=30,
                                                                  seed=0))


def _dilated_oracle(nonfree_top_first: np.ndarray, r: float, k: int):
    """The closed non-free cells grown by ``k`` cells (square neighbourhoods), as a union of
    shapely boxes, with the loader's coordinate formula ``x0 + j r`` (x0 = y0 = 0)."""
    h = nonfree_top_first.shape[0]
    i, j = np.nonzero(nonfree_top_first)
    b = h - 1 - i
    xs = np.arange(-k, nonfree_top_first.shape[1] + k + 1) * r
    ys = np.arange(-k, h + k + 1) * r
    boxes = shapely.box(xs[j], ys[b], xs[j + 2 * k + 1], ys[b + 2 * k + 1])
    return shapely.union_all(boxes)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cells=st.lists(st.lists(st.sampled_from([0, 100, -1, 0, 0]), min_size=5, max_size=5),
                      min_size=5, max_size=5),
       walled=st.booleans(), k=st.integers(0, 1))
def test_grid_solid_is_accepted_and_none_of_it_can_be_dropped(cells, walled, k):
    """Property: the solid of a grid map is the grown non-free cells (an independent
    oracle); the checks accept it; dropping any one of its rectangles is refused (it held
    an obstacle, or its removal opens a boundary that is not on E+)."""
    v = np.array(cells, dtype=np.int8)
    if walled:  # an occupied border: the free cells are enclosed
        v = np.pad(v, 1, constant_values=100)
    if not (v == 0).any():
        v[v.shape[0] // 2, v.shape[1] // 2] = 0
    grid = OccupancyGrid(values=v, origin=(0.0, 0.0), resolution=0.5, source="p.yaml")
    env = grid_environment(grid, outer_margin=0.5 * k)
    region = env.solid_region()
    assert region.equals(_dilated_oracle(v != 0, 0.5, k))
    try:
        validate_environment(env, "p")
    except UserError as exc:  # only when the grown cells leave no free cell in bounds
        assert "no free space" in str(exc)
        assert shapely.box(*env.bounds).difference(region).area == 0
        return
    for drop in range(len(env.solid)):
        cut = replace(env, solid=env.solid[:drop] + env.solid[drop + 1:], grid=None)
        with pytest.raises(UserError, match=r"is not inside the solid region|borders free "
                                            "space but is not on an outer segment"):
            validate_environment(cut, "p")


# ----------------------------------------------------------------------------- write_map

def test_write_map_leaves_nothing_behind_on_failure(tmp_path, monkeypatch):
    img = np.full((4, 4), FREE, np.uint8)
    y = write_map(tmp_path / "m.yaml", img, 0.1)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert sorted(before) == ["m.pgm", "m.yaml"]

    def broken(self, fp, *args, **kwargs):
        Path(fp).write_bytes(b"half an image")
        raise OSError("disk full")

    monkeypatch.setattr(Image.Image, "save", broken)
    with pytest.raises(OSError, match="disk full"):
        write_map(y, np.zeros((4, 4), np.uint8), 0.2)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    monkeypatch.undo()
    write_map(y, np.zeros((4, 4), np.uint8), 0.2)  # overwrites, as before
    assert re.search(r"^resolution: 0.2$", y.read_text(), flags=re.M)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.pgm", "m.yaml"]
