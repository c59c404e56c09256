"""Environment files: round trip, derivation, validation errors (through the CLI)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from shapely.geometry import LineString, Polygon

from visloc.cli import main
from visloc.errors import UserError
from visloc.maps.builtins import BUILTIN_NAMES, builtin_environment
from visloc.maps.files import (
    environment_from_dict,
    environment_to_dict,
    load_environment,
    save_environment,
)

SQUARE = [[1, 1], [3, 1], [3, 3], [1, 3]]


@pytest.mark.parametrize("name", BUILTIN_NAMES)
def test_export_and_read_back_identical(name, tmp_path, capsys):
    path = tmp_path / f"{name}.json"
    assert main(["env", "export", name, str(path)]) == 0
    assert name in capsys.readouterr().out
    env = load_environment(path)
    assert env == builtin_environment(name)
    assert main(["env", "check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "OK" in out and str(path) in out


def test_export_refuses_to_overwrite(tmp_path, capsys):
    path = tmp_path / "mine.json"
    path.write_text("precious")
    assert main(["env", "export", "E1", str(path)]) == 2
    err = capsys.readouterr().err
    assert "exists" in err and "--force" in err and str(path) in err
    assert path.read_text() == "precious"
    with pytest.raises(UserError):
        save_environment(builtin_environment("E1"), path)
    assert main(["env", "export", "E1", str(path), "--force"]) == 0
    assert load_environment(path) == builtin_environment("E1")


def test_export_unknown_builtin(tmp_path, capsys):
    assert main(["env", "export", "E9", str(tmp_path / "x.json")]) == 2
    assert "E9" in capsys.readouterr().err


def test_derived_characterizations_nonconvex_and_thin():
    u_shape = [[1, 1], [4, 1], [4, 4], [3, 4], [3, 2], [2, 2], [2, 4], [1, 4]]
    thin = [[6, 1], [6.016, 1], [6.016, 5], [6, 5]]  # 1.6 cm thick: too thin for a 1 cm inset
    env = environment_from_dict({"bounds": [0, 0, 10, 10], "obstacles": [u_shape, thin]},
                                "u.json")
    assert env.name == "u"
    polys = [Polygon(u_shape), Polygon(thin)]
    # E- ⊆ E, and the thin obstacle has no inner segment
    for seg in env.inner:
        assert polys[0].covers(LineString(seg))
    assert len(env.inner) == 8 + 2  # the ring, and 2 chords along the U's arms (inner_chords)
    # the ring (listed first) is 1 cm inside the obstacle: the default inner_margin
    ring = polys[0].exterior
    assert [LineString(s).distance(ring) for s in env.inner[:8]] == pytest.approx([0.01] * 8)
    assert len(env.outer) == 8 + 4
    # every outer segment is 5 cm (up to mitre corners) from its obstacle
    union = polys[0].union(polys[1])
    d = [LineString(s).distance(union) for s in env.outer]
    assert min(d) == pytest.approx(0.05, abs=1e-9)
    # margins are configurable (file fields or keyword)
    env2 = environment_from_dict({"bounds": [0, 0, 10, 10], "obstacles": [u_shape],
                                  "outer_margin": 0.2, "inner_margin": 0.1}, "m.json")
    assert min(LineString(s).distance(polys[0]) for s in env2.outer) == pytest.approx(0.2)
    text = json.dumps({"bounds": [0, 0, 10, 10], "obstacles": [u_shape]})
    env3 = load_environment_from_text(text, outer_margin=0.3)
    assert min(LineString(s).distance(polys[0]) for s in env3.outer) == pytest.approx(0.3)


def load_environment_from_text(text, **kw):
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "t.json"
        p.write_text(text)
        return load_environment(p, **kw)


def test_explicit_characterizations_kept():
    data = {"name": "one", "bounds": [0, 0, 10, 10], "obstacles": [SQUARE],
            "inner": [[[1.5, 1.5], [2.5, 2.5]]],
            "outer": [[[0.9, 0.9], [3.1, 0.9]], [[3.1, 0.9], [3.1, 3.1]],
                      [[3.1, 3.1], [0.9, 3.1]], [[0.9, 3.1], [0.9, 0.9]]]}
    env = environment_from_dict(data, "one.json")
    assert env.inner.tolist() == data["inner"] and env.outer.tolist() == data["outer"]
    assert environment_from_dict(environment_to_dict(env)) == env
    # an obstacle with an empty inner characterization is fine
    env = environment_from_dict({**data, "inner": []}, "one.json")
    assert len(env.inner) == 0


def _good() -> dict:
    return {"name": "bad", "bounds": [0, 0, 10, 10],
            "obstacles": [SQUARE, [[5, 5], [7, 5], [6, 7]]]}


def _with(**changes) -> dict:
    d = _good()
    for k, v in changes.items():
        if v is _DROP:
            d.pop(k)
        else:
            d[k] = v
    return d


_DROP = object()
OUTER_SQUARE = [[[0.9, 0.9], [3.1, 0.9]], [[3.1, 0.9], [3.1, 3.1]],
                [[3.1, 3.1], [0.9, 3.1]], [[0.9, 3.1], [0.9, 0.9]]]

BAD_FILES = [
    # (id, text or dict, words the message must contain)
    ("json-syntax", '{"bounds": [0, 0, 10, 10],\n "obstacles": [}', ["invalid JSON", "line 2"]),
    ("json-empty", "", ["invalid JSON", "line 1"]),
    ("not-object", "[1, 2]", ["JSON object"]),
    ("missing-bounds", _with(bounds=_DROP), ["missing", "bounds"]),
    ("missing-obstacles", _with(obstacles=_DROP), ["missing", "obstacles"]),
    ("unknown-field", _with(obstacle=[]), ["unknown field", "obstacle"]),
    ("name-type", _with(name=3), ["name"]),
    ("bounds-length", _with(bounds=[0, 0, 10]), ["bounds"]),
    ("bounds-type", _with(bounds=[0, 0, "10", 10]), ["bounds"]),
    ("bounds-order", _with(bounds=[10, 0, 0, 10]), ["bounds", "xmin < xmax"]),
    ("bounds-nan", '{"bounds": [0, 0, NaN, 10], "obstacles": []}', ["bounds", "finite"]),
    ("obstacles-type", _with(obstacles={"a": 1}), ["obstacles"]),
    ("vertex-shape", _with(obstacles=[[[1, 1], [2, 1, 0], [2, 2]]]), ["obstacles[0][1]"]),
    ("vertex-bool", _with(obstacles=[[[1, 1], [2, True], [2, 2]]]), ["obstacles[0][1]"]),
    ("vertex-infinite", '{"bounds": [0, 0, 10, 10], "obstacles": [[[1, 1], [2, 1], '
                        '[2, Infinity]]]}', ["obstacles[0][2]", "finite"]),
    ("too-few-vertices", _with(obstacles=[SQUARE, [[1, 1], [2, 2]]]),
     ["obstacles[1]", "at least 3"]),
    ("repeated-vertex", _with(obstacles=[[[1, 1], [2, 1], [2, 2], [2, 1], [1, 2]]]),
     ["obstacles[0]", "repeats"]),
    ("closed-polygon", _with(obstacles=[SQUARE + [SQUARE[0]]]), ["obstacles[0]", "repeats"]),
    ("zero-area", _with(obstacles=[[[1, 1], [2, 2], [3, 3]]]), ["obstacles[0]", "zero area"]),
    ("self-intersecting", _with(obstacles=[SQUARE, [[5, 5], [7, 7], [7, 5], [5, 7]]]),
     ["obstacles[1]", "self-intersecting"]),
    ("fold-back", _with(obstacles=[[[1, 1], [3, 1], [2, 1], [2, 2]]]),
     ["obstacles[0]", "self-intersecting"]),
    ("outside-bounds", _with(obstacles=[SQUARE, [[9, 9], [11, 9], [10, 10]]]),
     ["obstacles[1]", "outside bounds"]),
    ("inner-not-inside", _with(inner=[[[1.5, 1.5], [2.5, 2.5]], [[2, 2], [4, 2]]]),
     ["inner[1]", "not inside"]),
    ("inner-between-obstacles", _with(inner=[[[2, 2], [6, 5.5]]]), ["inner[0]", "not inside"]),
    ("inner-shape", _with(inner=[[[1, 1], [2, 2], [3, 3]]]), ["inner[0]"]),
    ("inner-zero-length", _with(inner=[[[2, 2], [2, 2]]]), ["inner[0]", "zero-length"]),
    ("outer-not-enclosing", _with(obstacles=[SQUARE], outer=OUTER_SQUARE[:3]),
     ["obstacles[0]", "not enclosed"]),
    ("outer-misses-one", _with(outer=OUTER_SQUARE), ["obstacles[1]", "not enclosed"]),
    ("outer-too-tight", _with(obstacles=[SQUARE], outer=[[[1.1, 0.9], [3.1, 0.9]],
                                                         [[3.1, 0.9], [3.1, 3.1]],
                                                         [[3.1, 3.1], [1.1, 3.1]],
                                                         [[1.1, 3.1], [1.1, 0.9]]]),
     ["obstacles[0]", "not enclosed"]),
    ("outer-type", _with(outer="none"), ["outer"]),
    ("margin-negative", _with(outer_margin=-1), ["outer_margin", "positive"]),
]


@pytest.mark.parametrize(("content", "words"), [(c, w) for _, c, w in BAD_FILES],
                         ids=[i for i, _, _ in BAD_FILES])
def test_bad_file_reported_clearly(content, words, tmp_path, capsys):
    path = tmp_path / "myenv.json"
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    assert main(["env", "check", str(path)]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert "\n" not in err and "Traceback" not in err
    assert err.startswith("visloc env: error: ") and str(path) in err
    for w in words:
        assert w in err, (w, err)
    # the same file given to `visloc run` fails the same way
    assert main(["run", "--env", str(path), "--steps", "1"]) == 2
    assert str(path) in capsys.readouterr().err


def test_missing_file_and_directory(tmp_path, capsys):
    assert main(["env", "check", str(tmp_path / "nope.json")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["env", "check", str(tmp_path)]) == 2
    assert "directory" in capsys.readouterr().err


def test_bad_file_subprocess_no_traceback(tmp_path):
    path = tmp_path / "myenv.json"
    path.write_text(json.dumps(_with(obstacles=[SQUARE, [[5, 5], [7, 7], [7, 5], [5, 7]]])))
    p = subprocess.run([sys.executable, "-m", "visloc.cli", "env", "check", str(path)],
                       capture_output=True, text=True)
    assert p.returncode == 2
    assert p.stderr.count("\n") == 1 and "Traceback" not in p.stderr
    assert f"{path}: obstacles[1]: polygon is self-intersecting" in p.stderr


def test_envs_lists_counts(capsys):
    assert main(["envs"]) == 0
    out = capsys.readouterr().out
    for name, (i, o) in {"E1": (19, 26), "E2": (59, 69), "E3": (89, 101)}.items():
        line = next(ln for ln in out.splitlines() if ln.startswith(name))
        assert f" {i} " in line and f" {o} " in line


def test_json_floats_round_trip_exactly(tmp_path):
    env = builtin_environment("E2")
    p = save_environment(env, tmp_path / "e2.json")
    data = json.loads(p.read_text())
    assert np.array_equal(np.array(data["outer"]), env.outer)


def test_rectangles_and_segments_read_in_one_pass_as_one_by_one():
    """Many axis-aligned rectangles and segments are read in one vectorized pass (a grid
    exported as polygons): the same arrays as the per-item reading, and a bool, a string
    or a repeated vertex among them is still refused with the item named."""
    from visloc.maps import files

    rng = np.random.default_rng(0)
    lo = rng.uniform(0, 9, (50, 2)).round(3)
    hi = lo + rng.uniform(0.1, 1, (50, 2)).round(3)
    rects = [[[a[0], a[1]], [b[0], a[1]], [b[0], b[1]], [a[0], b[1]]]
             for a, b in zip(lo, hi, strict=True)]
    segs = [[r[0], r[2]] for r in rects]
    data = {"bounds": [0, 0, 10, 10], "obstacles": rects, "inner": segs,
            "outer": [s for r in rects for s in ([r[0], r[1]], [r[1], r[2]], [r[2], r[3]],
                                                  [r[3], r[0]])]}
    env = environment_from_dict(data, "r.json")
    assert all(np.array_equal(p, files._polygon(r, "x", ValueError))
               for p, r in zip(env.obstacles, rects, strict=True))
    assert np.array_equal(env.inner, np.array(segs, dtype=np.float64))
    bad = [r.copy() for r in rects]
    bad[7] = [[True, 1.0], *rects[7][1:]]
    with pytest.raises(UserError, match=r"obstacles\[7\]\[0\]: expected a point"):
        environment_from_dict({**data, "obstacles": bad}, "r.json")
    with pytest.raises(UserError, match=r"inner\[3\]\[1\]: expected a point"):
        environment_from_dict({**data, "inner": segs[:3] + [[segs[3][0], ["1", 2]]]},
                              "r.json")
    with pytest.raises(UserError, match=r"inner\[2\]: zero-length"):
        environment_from_dict({**data, "inner": segs[:2] + [[segs[2][0]] * 2]}, "r.json")
