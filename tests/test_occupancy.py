"""Occupancy-grid maps (:mod:`visloc.maps.occupancy`): nav2 semantics, exact characterizations,
the CLI (``--env map.yaml``, ``visloc env import``), drawing, and runs on grid maps."""

from __future__ import annotations

import json
import re
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from oracle import sealed_oracle
from PIL import Image
from shapely.geometry import MultiLineString

from visloc.cli import main
from visloc.core.priors import FreeSpace
from visloc.errors import UserError
from visloc.maps.environment import closed_rings, polygons_geometry
from visloc.maps.files import (
    environment_to_dict,
    load_environment,
    resolve_environment,
    validate_environment,
)
from visloc.maps.occupancy import (
    MapWarning,
    boundary_segments,
    dilate,
    erode,
    grid_environment,
    load_occupancy_grid,
    load_occupancy_map,
    read_map_yaml,
    rectangles,
    warehouse_image,
    write_map,
)

TB3 = Path(__file__).resolve().parents[2] / "shared" / "maps" / "turtlebot3_world" / "map.yaml"
DOCS = Path(__file__).resolve().parents[1] / "docs" / "occupancy.md"
needs_tb3 = pytest.mark.skipif(not TB3.exists(), reason="shared turtlebot3 map not present")

FREE, OCC, UNK = 254, 0, 205


def seg_set(segs) -> set:
    return {tuple(map(float, s.ravel())) for s in np.asarray(segs)}


def lines(segs):
    return shapely.union_all(MultiLineString([s.tolist() for s in segs]))


def cells_union(mask_top_first: np.ndarray, x0: float, y0: float, r: float, grow: int = 0):
    """Independent oracle: the union of the closed cells of ``mask`` (row 0 = top), each
    grown by ``grow`` cells on every side, as shapely boxes, with the loader's coordinate
    formula ``x0 + j r``."""
    h, w = mask_top_first.shape
    i, j = np.nonzero(mask_top_first)
    k = h - 1 - i
    g = grow
    boxes = shapely.box(x0 + (j - g) * r, y0 + (k - g) * r, x0 + (j + 1 + g) * r,
                        y0 + (k + 1 + g) * r)
    return shapely.union_all(boxes) if len(boxes) else shapely.Polygon()


def row_runs_union(mask_top_first: np.ndarray, x0: float, y0: float, r: float):
    """The same oracle as :func:`cells_union`, faster for big images: one box per run of
    set cells in a row (found row by row with ``np.diff``)."""
    h = mask_top_first.shape[0]
    boxes = []
    for i, row in enumerate(mask_top_first):
        d = np.diff(np.concatenate([[0], row.astype(np.int8), [0]]))
        k = h - 1 - i
        for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True):
            boxes.append(shapely.box(x0 + a * r, y0 + k * r, x0 + b * r, y0 + (k + 1) * r))
    return shapely.union_all(boxes)


def check_sandwich(env, image_nonfree=None):
    """E- ⊆ E ⊆ E+: inner segments in the union of the obstacles (a segment may cross
    several cell rectangles), obstacles (interior-disjoint) covering exactly the non-free
    cells, whose boundary is E+ (margin 0) or inside it."""
    obstacles = [shapely.Polygon(p) for p in env.obstacles]
    E = shapely.union_all(obstacles)
    assert abs(sum(o.area for o in obstacles) - E.area) <= 1e-9 * max(E.area, 1)  # disjoint
    if len(env.inner):
        inside = shapely.covers(E, shapely.linestrings(env.inner))
        assert inside.all(), env.inner[~inside][0]
    if len(env.outer):
        plus = lines(env.outer)
        region = shapely.union_all(shapely.get_parts(shapely.polygonize(
            shapely.get_parts(plus))))
        assert region.covers(E)
    return E


def yaml_text(**fields) -> str:
    base = dict(image="m.pgm", resolution=0.5, origin="[0.0, 0.0, 0.0]", negate=0,
                occupied_thresh=0.65, free_thresh=0.196)
    base.update(fields)
    return "".join(f"{k}: {v}\n" for k, v in base.items() if v is not None)


def write(tmp_path, img, name="m", **fields) -> Path:
    ext = ".pgm" if np.asarray(img).ndim == 2 else ".png"
    Image.fromarray(np.asarray(img, dtype=np.uint8)).save(tmp_path / f"{name}{ext}")
    y = tmp_path / f"{name}.yaml"
    y.write_text(yaml_text(**{"image": f"{name}{ext}", **fields}))
    return y


# ----------------------------------------------------------------------------- geometry

def test_square_block_exact_segments_and_coordinates(tmp_path):
    img = np.full((4, 5), FREE, np.uint8)
    img[1:3, 1:3] = OCC  # image rows 1-2 (from the top), columns 1-2
    env = load_occupancy_map(write(tmp_path, img, origin="[1.0, 2.0, 0.0]"))
    assert env.bounds.tolist() == [1.0, 2.0, 3.5, 4.0]
    # bottom-up rows 1-2 -> y in [2.5, 3.5]; columns 1-2 -> x in [1.5, 2.5]; CCW, set on left
    square = {(1.5, 2.5, 2.5, 2.5), (2.5, 2.5, 2.5, 3.5), (2.5, 3.5, 1.5, 3.5),
              (1.5, 3.5, 1.5, 2.5)}
    diagonal = {(2.5, 2.5, 1.5, 3.5)}  # the chord across it (inner_chords = 1)
    assert seg_set(env.inner) == square | diagonal
    assert seg_set(env.outer) == square
    assert len(env.obstacles) == 1
    assert env.obstacles[0].tolist() == [[1.5, 2.5], [2.5, 2.5], [2.5, 3.5], [1.5, 3.5]]
    assert env.robots_outside_outer and env.grid is not None
    assert env.grid.extent == (1.0, 3.5, 2.0, 4.0)


def test_l_shape_merges_collinear_edges_and_corner_contact_stays_apart():
    xs, ys = np.arange(5.0), np.arange(5.0)
    m = np.zeros((4, 4), bool)  # row 0 = bottom
    m[0, 0:3] = True
    m[1:3, 0] = True
    segs = boundary_segments(m, xs, ys)
    assert seg_set(segs) == {(0, 0, 3, 0), (3, 0, 3, 1), (3, 1, 1, 1), (1, 1, 1, 3),
                             (1, 3, 0, 3), (0, 3, 0, 0)}
    d = np.zeros((2, 2), bool)
    d[0, 0] = d[1, 1] = True  # two cells touching at (1, 1)
    segs = boundary_segments(d, np.arange(3.0), np.arange(3.0))
    assert len(segs) == 8
    assert np.all(np.abs(segs[:, 1] - segs[:, 0]).sum(axis=1) == 1)  # no merge across (1, 1)
    assert len(closed_rings(segs)) == 0  # the shared corner has 4 segments: no ring taken


def test_labels_cut_segments_where_the_label_changes():
    m = np.ones((1, 4), bool)
    lab = np.array([[0, 0, 1, 1]])
    segs = boundary_segments(m, np.arange(5.0), np.arange(2.0), labels=lab)
    assert seg_set(segs) == {(0, 0, 2, 0), (2, 0, 4, 0), (4, 0, 4, 1), (4, 1, 2, 1),
                             (2, 1, 0, 1), (0, 1, 0, 0)}


def test_rectangles_cover_exactly_and_merge_identical_runs():
    m = np.array([[1, 1, 0, 1], [1, 1, 0, 1], [1, 0, 0, 1]], bool)
    rects, labels = rectangles(m)
    assert sorted(map(tuple, rects.tolist())) == [(0, 2, 0, 2), (0, 3, 3, 4), (2, 3, 0, 1)]
    assert (labels >= 0).tolist() == m.tolist()
    for k, (r0, r1, c0, c1) in enumerate(rects):
        assert np.all(labels[r0:r1, c0:c1] == k)


def test_dilate_erode_are_chebyshev():
    m = np.zeros((5, 5), bool)
    m[2, 2] = True
    assert dilate(m, 1).sum() == 9 and dilate(m, 1).shape == (7, 7)
    assert dilate(m, 1)[2:5, 2:5].all()
    b = np.ones((5, 6), bool)
    e = erode(b, 1)
    assert e.sum() == 3 * 4 and e[1:4, 1:5].all()  # outside the array counts as unset
    assert not erode(b, 3).any()


@settings(max_examples=60, deadline=None)
@given(st.lists(st.sampled_from([FREE, FREE, OCC, UNK]), min_size=48, max_size=48),
       st.integers(0, 2), st.integers(0, 2))
def test_random_grids_sandwich_against_shapely(values, kin, kout):
    img = np.array(values, np.uint8).reshape(6, 8)
    grid = _grid(img, origin=(-0.3, 0.7), resolution=0.1)
    env = grid_environment(grid, inner_margin=kin * 0.1, outer_margin=kout * 0.1)
    nonfree = cells_union(img != FREE, -0.3, 0.7, 0.1)
    occupied = cells_union(img == OCC, -0.3, 0.7, 0.1)
    E = check_sandwich(env)
    assert E.equals(nonfree) or (E.is_empty and nonfree.is_empty)
    if kout == 0 and not nonfree.is_empty:
        assert lines(env.outer).equals(nonfree.boundary)  # E+ = boundary of the union, exactly
    if kout and not nonfree.is_empty:  # grown outward by kout cells (L-infinity)
        grown = cells_union(img != FREE, -0.3, 0.7, 0.1, grow=kout)
        assert lines(env.outer).equals(grown.boundary)
    # E- lies in the sealed cells (the eroded occupied cells and the non-free groups they
    # close off from every free cell, tests/oracle.py); without chords, it is their boundary
    eroded = erode((img == OCC)[::-1], kin)
    sealed_mask = sealed_oracle(eroded, (img == FREE)[::-1])[::-1]
    sealed = cells_union(sealed_mask, -0.3, 0.7, 0.1)
    plain = grid_environment(grid, inner_margin=kin * 0.1, outer_margin=kout * 0.1,
                             inner_chords=0)
    if not sealed.is_empty:
        assert lines(plain.inner).equals(sealed.boundary)
    if len(env.inner):
        assert sealed.covers(lines(env.inner)) and nonfree.covers(lines(env.inner))
        if kin == 0:
            assert occupied.is_empty or sealed.covers(occupied)
    # maximal: no two segments on one line share an endpoint with the set on the same side
    for segs in (env.outer,):
        ends = {}
        for s in segs:
            d = tuple(np.sign(s[1] - s[0]))
            for p in (tuple(s[0]), tuple(s[1])):
                ends.setdefault((p, d), 0)
                ends[(p, d)] += 1
        start = {(tuple(s[0]), tuple(np.sign(s[1] - s[0]))) for s in segs}
        stop = {(tuple(s[1]), tuple(np.sign(s[1] - s[0]))) for s in segs}
        assert not (start & stop)  # a segment ending where a same-direction one starts


def _grid(img, origin=(0.0, 0.0), resolution=0.5):
    from visloc.maps.occupancy import OccupancyGrid

    values = np.where(img == OCC, 100, np.where(img == FREE, 0, -1)).astype(np.int8)
    return OccupancyGrid(values=values, origin=origin, resolution=resolution, source="g.yaml")


def test_unknown_region_is_in_e_plus_not_in_e_minus(tmp_path):
    img = np.full((3, 6), FREE, np.uint8)
    img[1, 1:3] = OCC
    img[1, 3:5] = UNK
    env = load_occupancy_map(write(tmp_path, img, resolution=1.0))
    # bottom-up row 1; occupied x 1..3, unknown x 3..5
    assert seg_set(env.inner) == {(1, 1, 3, 1), (3, 1, 3, 2), (3, 2, 1, 2), (1, 2, 1, 1),
                                  (3, 1, 1, 2)}  # the ring and a chord across it
    assert seg_set(env.outer) == {(1, 1, 5, 1), (5, 1, 5, 2), (5, 2, 1, 2), (1, 2, 1, 1)}
    assert [p.tolist() for p in env.obstacles] == [[[1, 1], [5, 1], [5, 2], [1, 2]]]
    validate_environment(env)


def test_margins_are_whole_cells_rounded_up_and_sound(tmp_path):
    img = np.full((8, 8), FREE, np.uint8)
    img[2:6, 2:6] = OCC
    y = write(tmp_path, img, resolution=0.5)
    env = load_occupancy_map(y, inner_margin=0.3, outer_margin=0.5)  # 1 cell each
    assert seg_set(env.inner) == {(1.5, 1.5, 2.5, 1.5), (2.5, 1.5, 2.5, 2.5),
                                  (2.5, 2.5, 1.5, 2.5), (1.5, 2.5, 1.5, 1.5),
                                  (2.5, 1.5, 1.5, 2.5)}  # and its diagonal
    assert seg_set(env.outer) == {(0.5, 0.5, 3.5, 0.5), (3.5, 0.5, 3.5, 3.5),
                                  (3.5, 3.5, 0.5, 3.5), (0.5, 3.5, 0.5, 0.5)}
    check_sandwich(env)
    with pytest.raises(UserError, match="outer_margin"):
        load_occupancy_map(y, outer_margin=-1.0)


# ----------------------------------------------------------------------------- nav2 values

def _values(tmp_path, pixels, **fields):
    img = np.array(pixels, np.uint8)
    y = write(tmp_path, img, **fields)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MapWarning)
        return load_occupancy_grid(y).values


def test_trinary_thresholds_exactly_as_nav2(tmp_path):
    # occ = 1 - v/255: 205 -> 0.19608 (not < 0.196: unknown), 206 -> 0.19216 (free),
    # 89 -> 0.65098 (> 0.65: occupied), 90 -> 0.64706 (unknown); the top row is the image's
    v = _values(tmp_path, [[254, 206, 205, 90, 89, 0]])
    assert v.tolist() == [[0, 0, -1, -1, 100, 100]]
    v = _values(tmp_path, [[254, 206, 205, 90, 89, 0]], negate=1)  # occ = v/255
    assert v.tolist() == [[100, 100, 100, -1, -1, 0]]
    v = _values(tmp_path, [[205]], free_thresh=0.25)
    assert v.tolist() == [[0]]


def test_scale_and_raw_modes(tmp_path):
    # scale: (occ - 0.196) / (0.65 - 0.196) * 100, rounded: v = 128 -> occ 0.49804 -> 66.5 -> 67
    v = _values(tmp_path, [[254, 128, 205, 0]], mode="scale")
    assert v.tolist() == [[0, 67, 0, 100]]
    # raw: round(255 shade) if in 0..100, else unknown; thresholds and negate unused
    v = _values(tmp_path, [[0, 50, 100, 101, 255]], mode="raw", negate=1)
    assert v.tolist() == [[0, 50, 100, -1, -1]]
    env = grid_environment(_raw_grid(tmp_path))
    # 50 % cell: non-free, not occupied; E-: the occupied cell and its diagonal
    assert len(env.inner) == 4 + 1 and len(env.outer) == 8


def _raw_grid(tmp_path):
    y = write(tmp_path, np.array([[0, 0, 0, 0], [0, 100, 0, 50]], np.uint8), name="raw",
              mode="raw")
    return load_occupancy_grid(y)


def test_png_with_alpha_channel(tmp_path):
    rgba = np.array([[[0, 0, 0, 255], [0, 0, 0, 0], [255, 255, 255, 0],
                      [255, 255, 255, 255], [254, 254, 254, 128]]], np.uint8)
    # trinary averages alpha in (opaque = 255): transparent black occ 1 -> occupied,
    # transparent white shade 0.75 -> occ 0.25 -> unknown, half-transparent near-white
    # shade (3*254 + 128)/1020 = 0.8725 -> occ 0.1275 -> free
    v = _values(tmp_path, rgba)
    assert v.tolist() == [[100, 100, -1, 0, 0]]
    # scale: any pixel that is not fully opaque is unknown
    v = _values(tmp_path, rgba, mode="scale")
    assert v.tolist() == [[100, -1, -1, 0, -1]]
    la = np.array([[[0, 255], [255, 0]]], np.uint8)  # grey + alpha
    v = _values(tmp_path, la)
    assert v.tolist() == [[100, -1]]


# ----------------------------------------------------------------------------- errors, warning

def test_free_thresh_warning(tmp_path):
    img = np.array([[FREE, UNK, UNK, OCC]], np.uint8)
    y = write(tmp_path, img, free_thresh=0.25)
    with pytest.warns(MapWarning, match=r"free_thresh 0.25 is above 50/255.*2 in this image"):
        env = load_occupancy_map(y)
    assert len(env.obstacles) == 1  # the unknown cells loaded as free
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_occupancy_map(write(tmp_path, img, name="ok", free_thresh=0.196))


def test_cli_prints_the_warning(tmp_path, capsys):
    y = write(tmp_path, np.array([[FREE, UNK, OCC]], np.uint8), free_thresh=0.25)
    assert main(["env", "check", str(y)]) == 0
    err = capsys.readouterr().err
    assert "warning:" in err and "free_thresh 0.25" in err and "205" in err


@pytest.mark.parametrize("fields, match", [
    (dict(origin="[0.0, 0.0, 0.5]"), r"origin: yaw 0.5 is not supported"),
    (dict(origin="[0.0, 0.0]"), r"origin: expected \[x, y, yaw\]"),
    (dict(origin="[3.0e9, 0.0, 0.0]"), r"origin: .* is beyond ±1,000,000 m"),
    (dict(resolution=1.0e6), r"resolution: 1000000.0 m per cell puts the 2 x 2 image beyond"),
    (dict(resolution=-0.05), r"resolution: expected a positive number"),
    (dict(resolution="fine"), r"resolution: expected a positive number"),
    (dict(negate="maybe"), r"negate: expected 0, 1, true or false"),
    (dict(mode="binary"), r"mode: expected one of trinary, scale, raw"),
    (dict(free_thresh=None), r"missing required field 'free_thresh'"),
    (dict(occupied_thresh=1.5), r"occupied_thresh: expected a number between 0 and 1"),
    (dict(free_thresh=0.7), r"free_thresh: 0.7 must be below occupied_thresh 0.65"),
    (dict(image="nowhere.pgm"), r"image: no such file '.*nowhere.pgm'"),
    (dict(image="''"), r"image: expected the image file name"),
])
def test_bad_fields_give_one_error_naming_file_and_field(tmp_path, fields, match):
    y = write(tmp_path, np.full((2, 2), FREE, np.uint8), **fields)
    with pytest.raises(UserError, match=match) as exc:
        load_occupancy_map(y)
    assert str(exc.value).startswith(f"{y}: ")
    assert main(["env", "check", str(y)]) == 2


def test_malformed_yaml_and_image(tmp_path):
    y = tmp_path / "bad.yaml"
    y.write_text("image: m.pgm\nresolution: [0.05\n")
    with pytest.raises(UserError, match=rf"^{re.escape(str(y))}: invalid YAML at line \d"):
        read_map_yaml(y)
    y.write_text("- just\n- a list\n")
    with pytest.raises(UserError, match="expected a YAML mapping"):
        read_map_yaml(y)
    with pytest.raises(UserError, match="no such file"):
        read_map_yaml(tmp_path / "none.yaml")
    (tmp_path / "junk.pgm").write_bytes(b"not an image")
    y = tmp_path / "junk.yaml"
    y.write_text(yaml_text(image="junk.pgm"))
    with pytest.raises(UserError, match=rf"^{re.escape(str(y))}: image: .*junk.pgm' is not an "
                                        "image"):
        load_occupancy_map(y)


def test_image_path_is_relative_to_the_yaml(tmp_path, monkeypatch):
    (tmp_path / "maps" / "img").mkdir(parents=True)
    Image.fromarray(np.array([[FREE, OCC]], np.uint8)).save(tmp_path / "maps" / "img" / "a.pgm")
    y = tmp_path / "maps" / "a.yaml"
    y.write_text(yaml_text(image="img/a.pgm"))
    monkeypatch.chdir(tmp_path)
    assert len(load_occupancy_map("maps/a.yaml").obstacles) == 1
    y.write_text(yaml_text(image=str(tmp_path / "maps" / "img" / "a.pgm")))  # absolute
    assert len(load_occupancy_map(y).obstacles) == 1


# ----------------------------------------------------------------------------- CLI

def _open_room(tmp_path) -> Path:
    img = np.full((30, 40), FREE, np.uint8)
    img[5:8, 5:35] = OCC
    img[8:10, 5:35] = UNK
    img[18:24, 15:19] = OCC
    return write(tmp_path, img, name="room", resolution=0.1)


def test_env_import_writes_the_polygon_map(tmp_path, capsys):
    y = _open_room(tmp_path)
    out = tmp_path / "room.json"
    assert main(["env", "import", str(y), "--out", str(out)]) == 0
    assert "wrote room" in capsys.readouterr().out
    env, back = load_occupancy_map(y), load_environment(out)
    assert back == env and back.grid == env.grid  # the file holds the grid (version 2)
    assert json.loads(out.read_text())["version"] == 2
    before = out.read_text()
    assert main(["env", "import", str(y), "--out", str(out)]) == 2
    assert "file exists" in capsys.readouterr().err and out.read_text() == before
    assert main(["env", "import", str(y), "--out", str(out), "--force",
                 "--outer-margin", "0.1"]) == 0
    assert len(load_environment(out).outer) == len(env.outer)
    assert load_environment(out).outer.min() < env.outer.min()
    assert main(["env", "import", str(out), "--out", str(tmp_path / "x.json")]) == 2
    assert "expected a map YAML" in capsys.readouterr().err


def test_env_import_keeps_enclosed_free_space(tmp_path, capsys):
    """A free room enclosed by walls (inside unknown space): every region of the map is a
    bounded face of E+. The grid file keeps the room free; so does the polygon file with
    the solid as a polygon with a hole (version 2); without ``solid`` the polygon file
    means what it always meant (the room is solid too)."""
    img = np.full((12, 12), UNK, np.uint8)
    img[2:10, 2:10] = OCC
    img[3:9, 3:9] = FREE
    y = write(tmp_path, img, name="walled", resolution=0.25)
    out = tmp_path / "w.json"
    assert main(["env", "import", str(y), "--out", str(out)]) == 0
    assert "1 solid polygon," in capsys.readouterr().out  # the wall, the room its hole
    env, back = load_occupancy_map(y), load_environment(out)
    assert back == env and [len(p) for p in back.solid] == [2]
    # the solid is exactly the non-free cells: the room (0.75..2.25)^2 is free
    assert back.solid_region().equals(cells_union(img != FREE, 0.0, 0.0, 0.25))
    assert shapely.box(0.75, 0.75, 2.25, 2.25).equals(
        shapely.box(0, 0, 3, 3).difference(back.solid_region()))
    assert main(["env", "check", str(out)]) == 0
    capsys.readouterr()
    data = environment_to_dict(env)  # the polygon file: a solid with a hole, version 2
    assert data["version"] == 2 and len(data["solid"][0]) == 2
    poly = tmp_path / "p.json"
    poly.write_text(json.dumps(data))
    assert load_environment(poly).solid_region().equals(back.solid_region())
    del data["solid"]
    poly.write_text(json.dumps(data))
    assert main(["env", "check", str(poly)]) == 2
    assert "no free space: the regions enclosed by the outer segments (E+) cover" in \
        capsys.readouterr().err


def test_resolve_environment_and_show_accept_yaml(tmp_path, capsys):
    y = _open_room(tmp_path)
    assert resolve_environment(str(y)) == load_occupancy_map(y)
    assert main(["env", "show", str(y), "--out", str(tmp_path / "r.png"), "--dpi", "40"]) == 0
    assert (tmp_path / "r.png").stat().st_size > 0


def test_plot_draws_the_grid_in_map_coordinates(tmp_path):
    from visloc.plot import plot_environment

    env = load_occupancy_map(_open_room(tmp_path))
    fig = plot_environment(env)
    images = fig.axes[0].get_images()
    assert len(images) == 1
    assert tuple(images[0].get_extent()) == env.grid.extent == (0.0, 4.0, 0.0, 3.0)
    arr = images[0].get_array()
    assert arr[5, 5] == 0 and arr[8, 5] == 205 and arr[0, 0] == 254  # row 0 = top
    assert len(fig.axes[0].collections) == 2  # E- and E+, no obstacle patches over the image


# ----------------------------------------------------------------------------- free space, runs

def test_free_space_prior_keeps_rooms_enclosed_by_walls(tmp_path):
    img = np.full((12, 12), UNK, np.uint8)
    img[2:10, 2:10] = OCC
    img[3:9, 3:9] = FREE
    env = load_occupancy_map(write(tmp_path, img, name="walled", resolution=0.25))
    inside = np.array([[[1.4, 1.6], [1.4, 1.6]]])  # in the free room (x, y in 0.75..2.25)
    # the closed rings of E+ include the room's own boundary: taking them for solid would
    # empty a box where a robot can be
    assert np.isinf(FreeSpace(closed_rings(env.outer)).contract(inside)).all()
    polygons, disjoint = env.free_space_polygons()
    assert disjoint and [len(p) for p in polygons] == [2]  # the wall, with the room a hole
    prior = FreeSpace(polygons, disjoint=True)
    assert np.array_equal(prior.contract(inside), inside)
    wall = np.array([[[0.55, 0.65], [1.4, 1.6]]])  # inside the wall: emptied
    assert np.isinf(prior.contract(wall)).all()


def test_short_run_on_an_open_grid_map_keeps_the_truth(tmp_path):
    from visloc.sim import simulate

    env = load_occupancy_map(_open_room(tmp_path))
    res = simulate(env, robots=4, steps=25, seed=3)
    s = res.summary()
    assert s["containment"] == 1.0 and s["empty_boxes"] == 0
    g = env.grid
    for pos in res.truth.reshape(-1, 2):  # every true position in a free cell
        j = int((pos[0] - g.origin[0]) // g.resolution)
        k = int((pos[1] - g.origin[1]) // g.resolution)
        assert g.free[g.shape[0] - 1 - k, j]


@needs_tb3
def test_turtlebot3_world_import(capsys):
    t = time.perf_counter()
    env = load_occupancy_map(TB3)
    seconds = time.perf_counter() - t
    assert seconds < 2.0
    # E-: 692 boundary segments of the sealed cells and 91 chords
    assert (len(env.obstacles), len(env.inner), len(env.outer)) == (162, 692 + 91, 388)
    assert len(grid_environment(env.grid, inner_chords=0).inner) == 692
    img = np.asarray(Image.open(TB3.with_name("map.pgm")))
    E = check_sandwich(env)
    assert E.equals(row_runs_union(img != FREE, -10.0, -10.0, 0.05))
    assert lines(env.outer).equals(E.boundary)
    # every region of this map is enclosed by E+: the grid's solid (the non-free cells,
    # here E itself: margin 0) keeps the arena free
    validate_environment(env)
    assert polygons_geometry(env.solid).equals(E)
    assert len(env.solid) == 10  # merged: the arena's wall (its hole the arena) and pillars
    with pytest.raises(UserError, match="no free space"):
        validate_environment(replace(env, solid=None, grid=None))
    with capsys.disabled():
        print(f"\nturtlebot3_world: {seconds:.3f} s, {len(env.inner)} E- / {len(env.outer)} "
              "E+ segments")


@needs_tb3
def test_turtlebot3_short_run_keeps_the_truth():
    """The simulator keeps robots out of the map's solid region (for a grid map, the non-free
    cells: the free arena enclosed by walls stays free), and the estimator, free-space prior
    included, must keep every truth in its box."""
    from visloc.sim import simulate

    env = load_occupancy_map(TB3)
    assert env.solid_region().equals(env.grid.solid_region())
    s = simulate(env, robots=6, steps=30, seed=0).summary()
    assert s["containment"] == 1.0 and s["empty_boxes"] == 0


def test_generated_warehouse_imports_fast(tmp_path, capsys):
    img = warehouse_image(1000, 1700, seed=0)
    assert img.shape == (1700, 1000)
    y = write_map(tmp_path / "wh.yaml", img, 0.03)
    t = time.perf_counter()
    env = load_occupancy_map(y)
    seconds = time.perf_counter() - t
    assert seconds < 10.0
    assert env.bounds.tolist() == pytest.approx([0, 0, 30.0, 51.0])
    grid = env.grid
    assert int((~grid.free).sum()) == int((img != FREE).sum())
    assert len(env.outer) > 1000 and len(env.inner) > 1000
    with capsys.disabled():
        print(f"\nwarehouse 1000 x 1700: {seconds:.3f} s, {len(env.obstacles)} obstacles, "
              f"{len(env.inner)} E- / {len(env.outer)} E+ segments")


def test_write_map_round_trips(tmp_path):
    img = warehouse_image(200, 240, seed=1, wall=2, margin=2)
    with pytest.raises(ValueError, match="at least 200 x 200"):
        warehouse_image(60, 300)
    y = write_map(tmp_path / "w.yaml", img, 0.05, origin=(-1.0, 2.0))
    g = load_occupancy_grid(y)
    assert np.array_equal(g.free, img == FREE) and np.array_equal(g.occupied, img == OCC)
    assert g.origin == (-1.0, 2.0) and g.resolution == 0.05
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.pgm", "w.yaml"]


# ----------------------------------------------------------------------------- docs

def test_docs_examples_run(tmp_path, monkeypatch, capsys):
    text = DOCS.read_text(encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    for block in re.findall(r"```python\n(.*?)```", text, flags=re.S):
        exec(compile(block, str(DOCS), "exec"), {})
    commands = [ln[2:].strip() for b in re.findall(r"```console\n(.*?)```", text, flags=re.S)
                for ln in b.splitlines() if ln.startswith("$ visloc ")]
    assert commands
    for cmd in commands:
        assert main(cmd.split()[1:]) == 0, cmd
    capsys.readouterr()


@pytest.mark.parametrize("make", ["office_image", "lab_image"])
def test_generated_floor_plans_are_deterministic_walled_grids(make, tmp_path):
    from visloc.maps import occupancy

    image = getattr(occupancy, make)
    a, b, c = image(0), image(0), image(1)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert set(np.unique(a)) == {0, 205, 254}
    assert (a[:10] == 205).all() and (a[10:14, 14:-14] == 0).all()  # unknown, then the wall
    env = occupancy.grid_environment(occupancy.load_occupancy_grid(
        occupancy.write_map(tmp_path / "m.yaml", a, 0.05)))
    assert len(env.inner) and len(env.outer)
