"""Map files that load but cannot be run, and files that are not maps: one clear line each
(issue 26), from ``visloc env check``."""

from __future__ import annotations

import numpy as np
import pytest

from visloc.cli import main
from visloc.maps.occupancy import write_map


def check(path, capsys) -> str:
    code = main(["env", "check", str(path)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    return err.strip()


def test_a_one_cell_free_grid_is_refused(tmp_path, capsys):
    y = write_map(tmp_path / "one.yaml", np.full((1, 1), 254, np.uint8), 0.05)
    assert check(y, capsys) == (
        f"visloc env: error: {y}: no room for a robot: the region [0.0, 0.0, 0.05, 0.05] "
        "is narrower than twice the 0.1 m robots keep from its border")


def test_a_free_cell_too_small_for_a_robot_is_refused(tmp_path, capsys):
    img = np.zeros((20, 20), np.uint8)  # occupied, one free cell in the middle
    img[10, 10] = 254
    y = write_map(tmp_path / "cell.yaml", img, 0.05)
    assert check(y, capsys).endswith(
        "no room for a robot: no free point is 0.1 m from the walls and the border (robots "
        "keep 0.1 m from walls; check free_thresh and occupied_thresh, or negate)")


def test_an_all_occupied_grid_is_refused(tmp_path, capsys):
    y = write_map(tmp_path / "occ.yaml", np.zeros((10, 10), np.uint8), 0.05)
    assert check(y, capsys) == (
        f"visloc env: error: {y}: no free space: the non-free cells cover the whole region "
        "[0.0, 0.0, 0.5, 0.5], so robots have nowhere to be (no free cell: check "
        "free_thresh, occupied_thresh and negate)")


def test_a_grid_with_room_passes(tmp_path, capsys):
    img = np.full((20, 20), 254, np.uint8)
    img[:2] = 0
    y = write_map(tmp_path / "ok.yaml", img, 0.05)
    assert main(["env", "check", str(y)]) == 0
    assert capsys.readouterr().out.startswith(f"{y}: OK")


@pytest.mark.parametrize("name", ["map.pgm", "map.png"])
def test_the_image_points_to_the_yaml(tmp_path, capsys, name):
    y = write_map(tmp_path / "map.yaml", np.full((20, 20), 254, np.uint8), 0.05,
                  image_name=name)
    img = y.with_name(name)
    assert check(img, capsys) == (
        f"visloc env: error: {img}: is an image; give the map's YAML file (the one whose "
        "'image' field names it, e.g. map.yaml) or a JSON environment file")


def test_a_binary_file_is_not_a_decode_error(tmp_path, capsys):
    f = tmp_path / "map.bin"
    f.write_bytes(b"P5\n20 20\n255\n\xfe\xff\x00")
    assert check(f, capsys) == (
        f"visloc env: error: {f}: not a text file (not UTF-8); expected a JSON environment "
        "file or an occupancy-grid map's YAML file (.yaml)")


@pytest.mark.parametrize("suffix, what", [(".json", "JSON nested too deeply (an "
                                           "environment file nests lists 4 levels deep)"),
                                          (".yaml", "YAML nested too deeply (a map YAML file "
                                           "is a flat mapping)")])
def test_deeply_nested_brackets(tmp_path, capsys, suffix, what):
    f = tmp_path / f"deep{suffix}"
    f.write_text("[" * 100_000 + "]" * 100_000)
    assert check(f, capsys) == f"visloc env: error: {f}: {what}"
