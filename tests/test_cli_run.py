"""``visloc run`` and the progress helper."""

from __future__ import annotations

import io
import json

import pytest

import visloc
from visloc.cli import main
from visloc.progress import ProgressBar, progress

KEYS = ["env", "robots", "steps", "seed", "mode", "avg_width_x_cm", "avg_width_y_cm",
        "final_width_x_cm", "final_width_y_cm", "success", "iteration_ms", "containment",
        "empty_boxes", "estimator", "version"]


def test_run_json_keys_exactly(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["run", "--env", "E1", "--robots", "3", "--steps", "6", "--seed", "4",
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "average width" in text and "containment" in text
    data = json.loads(out.read_text())
    assert list(data) == KEYS
    assert data["env"] == "E1" and data["robots"] == 3 and data["steps"] == 6
    assert data["seed"] == 4 and data["mode"] == "fixpoint"
    assert data["containment"] == 1.0 and data["empty_boxes"] == 0
    assert data["version"] == visloc.__version__
    assert data["iteration_ms"] > 0
    assert 0 < data["avg_width_x_cm"] < 200 and 0 < data["final_width_y_cm"] < 200


def test_run_defaults_to_e3(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["run", "--steps", "2", "--robots", "2", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["env"] == "E3"


def test_run_no_visibility_and_paper_mode(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["run", "--robots", "2", "--steps", "20", "--no-visibility",
                 "--errors", "bounds", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["mode"] == "odometry" and d["containment"] == 1.0
    assert d["final_width_x_cm"] > d["avg_width_x_cm"] > 100
    assert "visibility off" in capsys.readouterr().out
    assert main(["run", "--robots", "3", "--steps", "5", "--mode", "paper",
                 "--json", str(out)]) == 0
    assert json.loads(out.read_text())["mode"] == "paper"


def test_run_same_seed_same_json(tmp_path, capsys):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    for p in (a, b):
        assert main(["run", "--robots", "3", "--steps", "8", "--seed", "7",
                     "--json", str(p)]) == 0
    da, db = json.loads(a.read_text()), json.loads(b.read_text())
    da.pop("iteration_ms"), db.pop("iteration_ms")
    assert da == db


def test_run_with_env_file(tmp_path, capsys):
    f = tmp_path / "room.json"
    f.write_text(json.dumps({"name": "room", "bounds": [0, 0, 6, 4],
                             "obstacles": [[[2, 1], [4, 1], [4, 3], [2, 3]]]}))
    out = tmp_path / "r.json"
    assert main(["run", "--env", str(f), "--robots", "4", "--steps", "10",
                 "--errors", "bounds", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["env"] == "room" and d["containment"] == 1.0


@pytest.mark.parametrize(("argv", "word"), [
    (["run", "--env", "E7"], "E7"),
    (["run", "--robots", "0"], "--robots"),
    (["run", "--steps", "-1"], "--steps"),
    (["run", "--steps", "1", "--json", "/nonexistent-dir/x.json"], "--json"),
])
def test_run_bad_arguments_one_line(argv, word, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and word in err and "Traceback" not in err


def test_progress_helper():
    buf = io.StringIO()  # not a terminal: auto mode draws nothing
    assert list(progress(range(5), desc="x", stream=buf)) == [0, 1, 2, 3, 4]
    assert buf.getvalue() == ""
    buf = io.StringIO()
    items = progress(iter(range(3)), total=3, desc="job", enabled=True, stream=buf)
    assert list(items) == [0, 1, 2]
    text = buf.getvalue()
    assert "job" in text and "3/3" in text and "100.0%" in text and text.endswith("\n")
    buf = io.StringIO()
    with ProgressBar(total=None, enabled=True, stream=buf) as bar:
        bar.update(2)
    assert "2" in buf.getvalue()
    buf = io.StringIO()
    list(progress(range(3), enabled=False, stream=buf))
    assert buf.getvalue() == ""
