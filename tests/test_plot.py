"""Figures and animations (:mod:`visloc.plot`) and the plotting commands; headless, fast."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from visloc.cli import main
from visloc.core.interval import contains
from visloc.errors import UserError
from visloc.maps.builtins import builtin_environment
from visloc.plot import figures as plot
from visloc.sim import simulate

DPI = 60
W, H = (round(v * DPI) for v in (8.4, 6.4))  # the map figure size in pixels at DPI


@pytest.fixture(scope="module")
def e1():
    return builtin_environment("E1")


@pytest.fixture(scope="module")
def run(e1):
    return simulate(e1, robots=3, steps=7, seed=1)


def _pixels(path) -> np.ndarray:
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB")).astype(int)


def _px(ax, x: float, y: float, height: int) -> tuple[int, int]:
    """Data (m) -> (row, col) in the saved image (origin top left)."""
    dx, dy = ax.transData.transform((x, y))
    return int(round(height - dy)), int(round(dx))


def _patch(img: np.ndarray, rc: tuple[int, int], r: int = 2) -> np.ndarray:
    return img[rc[0] - r:rc[0] + r + 1, rc[1] - r:rc[1] + r + 1].reshape(-1, 3)


def _biggest_rectangle(env):
    rects = [p for p in env.obstacles if len(p) == 4]
    return max(rects, key=lambda p: np.ptp(p[:, 0]) * np.ptp(p[:, 1]))


def _free_point(env) -> tuple[float, float]:
    """A point at least 0.6 m from every obstacle and the region border."""
    import shapely

    obst = shapely.union_all([shapely.Polygon(p) for p in env.obstacles])
    for x in np.linspace(1, 9, 17):
        for y in np.linspace(1, 9, 17):
            if obst.distance(shapely.Point(x, y)) > 0.6:
                return float(x), float(y)
    raise AssertionError("no free point")


# ----------------------------------------------------------------------------- Python API

def test_environment_png_size_and_pixels(e1, tmp_path):
    fig = plot.plot_environment(e1, dpi=DPI)
    out = plot.save_figure(fig, tmp_path / "e1.png")
    img = _pixels(out)
    assert img.shape == (H, W, 3)
    ax = fig.axes[0]
    assert ax.get_title() == "E1 — 5 obstacles, 19 inner / 26 outer segments"
    assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
    rect = _biggest_rectangle(e1)
    cx, cy = rect.mean(axis=0)
    obstacle = _patch(img, _px(ax, cx, cy, H))
    # grey fill and hatching: neutral, clearly darker than the white background
    assert np.all(np.ptp(obstacle, axis=1) < 12)
    assert 110 < obstacle.mean() < 225
    free = _patch(img, _px(ax, *_free_point(e1), H))
    assert np.all(free == 255)
    # the inner segments (solid blue) are drawn: the midpoint of the longest one is blue
    seg = max(e1.inner, key=lambda s: np.hypot(*(s[1] - s[0])))
    blue = _patch(img, _px(ax, *seg.mean(axis=0), H), 1)
    assert np.any((blue[:, 2] > blue[:, 0] + 60) & (blue[:, 2] > 120))


def test_state_boxes_robots_sight(e1, tmp_path):
    x, y = _free_point(e1)
    truth = np.array([[x, y], [x + 0.3, y + 0.2]])
    boxes = np.stack([truth - 0.4, truth + 0.4], axis=2)
    vis = np.ones((2, 2), dtype=bool)
    fig = plot.plot_state(e1, truth, boxes, vis, step=3, steps=10, dpi=DPI)
    out = plot.save_figure(fig, tmp_path / "s.png")
    img = _pixels(out)
    assert img.shape == (H, W, 3)
    ax = fig.axes[0]
    assert "step 3/10" in ax.get_title() and "80 cm" in ax.get_title()
    # left edge of box 0: vermillion (red well above green, green above blue)
    edge = _patch(img, _px(ax, boxes[0, 0, 0], y, H), 1)
    assert np.any((edge[:, 0] > 170) & (edge[:, 0] - edge[:, 1] > 60)
                  & (edge[:, 1] > edge[:, 2]))
    # the robot itself: a black dot
    assert _patch(img, _px(ax, x, y, H), 0).max() < 60
    # box interior away from everything: a faint warm tint, not white, not dark
    inner = _patch(img, _px(ax, x - 0.25, y - 0.3, H), 1)
    assert np.all(inner[:, 0] > 235) and np.all(inner[:, 2] < 250) and inner.min() > 200
    # outside the box: background
    assert np.all(_patch(img, _px(ax, x - 0.55, y, H), 1) == 255)
    # the line of sight between the two robots is drawn (one segment)
    assert len(ax.collections[-1].get_segments()) == 1
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "box estimate" in labels and "line of sight (pair sees)" in labels
    assert not any("outside its box" in s for s in labels)


def test_state_marks_robot_outside_its_box(e1):
    truth = np.array([[2.0, 5.0]])
    boxes = np.array([[[3.0, 3.5], [5.0, 5.5]]])  # does not contain the truth
    fig = plot.plot_state(e1, truth, boxes)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any("outside its box" in s for s in labels)
    with pytest.raises(ValueError, match="boxes has 2"):
        plot.plot_state(e1, truth, np.concatenate([boxes, boxes]))


def test_state_fits_boxes_beyond_the_region(e1):
    truth = np.array([[0.5, 9.5]])
    boxes = np.array([[[-2.0, 1.0], [9.0, 11.5]]])
    ax = plot.plot_state(e1, truth, boxes).axes[0]
    assert ax.get_xlim()[0] <= -2.0 and ax.get_ylim()[1] >= 11.5
    ax = plot.plot_state(e1, truth, boxes, fit_boxes=False).axes[0]
    assert ax.get_xlim()[0] > -1 and ax.get_ylim()[1] < 11


def test_plot_run_at_step_and_formats(run, e1, tmp_path):
    fig = plot.plot_run(run, at=2)
    assert "step 2/7" in fig.axes[0].get_title()
    fig = plot.plot_run(run)  # default: the last step
    assert "step 7/7" in fig.axes[0].get_title()
    svg = plot.save_figure(fig, tmp_path / "r.svg")
    pdf = plot.save_figure(fig, tmp_path / "r.pdf")
    assert svg.read_bytes().lstrip().startswith(b"<?xml") and svg.stat().st_size > 20_000
    assert b"<svg" in svg.read_bytes()
    assert pdf.read_bytes().startswith(b"%PDF") and pdf.stat().st_size > 5_000
    with pytest.raises(UserError, match="between 0 and 7"):
        plot.plot_run(run, at=8)
    with pytest.raises(UserError, match="unknown file type"):
        plot.save_figure(fig, tmp_path / "r.jpg")


def test_plot_run_needs_env_for_non_builtin(run, e1):
    import dataclasses

    other = dataclasses.replace(run, env="my-office")
    with pytest.raises(ValueError, match="env="):
        plot.plot_run(other)
    assert plot.plot_run(other, env=e1).axes


def test_plot_into_user_axes(e1):
    fig = plot.new_figure((4, 4), 50)
    ax = fig.add_subplot()
    assert plot.plot_environment(e1, ax=ax, legend=False, scale_bar=False) is fig
    assert ax.get_legend() is None and len(fig.axes) == 1


def test_widths_figure(run, e1, tmp_path):
    base = simulate(e1, robots=3, steps=7, seed=1, visibility=False)
    fig = plot.plot_widths(run, base, dpi=DPI)
    ax_x, ax_y = fig.axes
    assert "cm" in ax_x.get_ylabel()
    n = run.robots
    assert len(ax_x.get_lines()) == n + 1 + 1 + 1  # robots, mean, baseline, 100 cm line
    np.testing.assert_allclose(ax_y.get_lines()[n].get_ydata(),
                               run.widths[:, :, 1].mean(axis=1) * 100)
    np.testing.assert_allclose(ax_x.get_lines()[n + 1].get_ydata(),
                               base.widths[:, :, 0].mean(axis=1) * 100)
    out = plot.save_figure(fig, tmp_path / "w.png")
    with Image.open(out) as im:
        assert im.size == (round(9.0 * DPI), round(4.2 * DPI))
    assert len(plot.plot_widths(run).axes[0].get_lines()) == n + 2


@pytest.mark.parametrize("steps, every, expected", [(7, 3, [0, 3, 6, 7]), (4, 1, [0, 1, 2, 3, 4]),
                                                    (6, 2, [0, 2, 4, 6]), (0, 5, [0])])
def test_animation_steps(steps, every, expected):
    assert plot.animation_steps(steps, every) == expected


def test_animate_gif_frame_count(run, tmp_path):
    out = plot.animate_run(run, tmp_path / "a.gif", fps=10, every=3, dpi=30)
    with Image.open(out) as im:
        assert im.n_frames == 4  # steps 0, 3, 6 and the last, 7
        assert im.size == (round(8.4 * 30), round(6.4 * 30))
        assert im.info["duration"] == 100
    with pytest.raises(UserError, match="--every"):
        plot.animate_run(run, tmp_path / "b.gif", every=0)


def test_animate_does_not_resimulate(run, tmp_path, monkeypatch):
    import visloc.sim.run

    def boom(*a, **k):
        raise AssertionError("re-simulated")

    monkeypatch.setattr(visloc.sim.run, "simulate", boom)
    monkeypatch.setattr(visloc.sim.run, "iterate", boom)
    plot.animate_run(run, tmp_path / "a.gif", every=7, dpi=20)


def test_mp4_without_ffmpeg_is_a_clear_error(run, tmp_path, monkeypatch):
    monkeypatch.setattr(plot, "ffmpeg_available", lambda: False)
    with pytest.raises(UserError, match=r"ffmpeg.*\.gif"):
        plot.animate_run(run, tmp_path / "a.mp4")
    assert not (tmp_path / "a.mp4").exists()


def test_mp4_goes_through_ffmpeg(run, tmp_path, monkeypatch):
    """A stand-in ``ffmpeg`` on PATH: it receives raw frames on stdin and writes the file."""
    if sys.platform == "win32":  # pragma: no cover
        pytest.skip("shell script stand-in")
    fake = tmp_path / "bin" / "ffmpeg"
    fake.parent.mkdir()
    fake.write_text('#!/bin/sh\necho "$@" > "$FAKE_ARGS"\nn=$(wc -c)\n'
                    'for last; do :; done\necho "$n" > "$last"\n', encoding="utf-8")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake.parent}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setenv("FAKE_ARGS", str(tmp_path / "args"))
    assert plot.ffmpeg_available()
    out = plot.animate_run(run, tmp_path / "a.mp4", fps=10, every=3, dpi=20)
    args = (tmp_path / "args").read_text()
    assert "-framerate 10" in args and "h264" in args and "yuv420p" in args and "rgba" in args
    width, height = (int(v) for v in args.split("-s ")[1].split()[0].split("x"))
    assert int(out.read_text()) == 4 * width * height * 4  # 4 RGBA frames


@pytest.mark.skipif(not plot.ffmpeg_available(), reason="ffmpeg not installed")
def test_mp4_with_ffmpeg(run, tmp_path):  # pragma: no cover - depends on the machine
    out = plot.animate_run(run, tmp_path / "a.mp4", every=2, dpi=40)
    assert out.stat().st_size > 1000


def test_import_leaves_pyplot_and_backend_alone():
    code = ("import sys, matplotlib, visloc.plot as p; "
            "from visloc.cli import build_parser; build_parser(); "
            "from visloc.maps.builtins import builtin_environment as b; "
            "p.plot_environment(b('E1')).canvas.draw(); "
            "assert 'matplotlib.pyplot' not in sys.modules; "
            "matplotlib.use('svg'); p.plot_environment(b('E1')).canvas.draw(); "
            "assert matplotlib.get_backend() == 'svg'; print('ok')")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "ok"


# ----------------------------------------------------------------------------- CLI

SMALL = ["--env", "E1", "--robots", "3", "--steps", "6", "--seed", "2"]


def test_cli_plot_png(tmp_path, capsys):
    out = tmp_path / "p.png"
    assert main(["plot", *SMALL, "--at", "4", "--dpi", "50", "--out", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    with Image.open(out) as im:
        assert im.size == (round(8.4 * 50), round(6.4 * 50))
    # an existing file is replaced only with --force (the output policy)
    assert main(["plot", *SMALL, "--dpi", "20", "--out", str(out)]) == 2
    assert main(["plot", *SMALL, "--dpi", "20", "--out", str(out), "--force"]) == 0
    with Image.open(out) as im:
        assert im.size == (round(8.4 * 20), round(6.4 * 20))


def test_cli_animate_gif(tmp_path, capsys):
    out = tmp_path / "a.gif"
    assert main(["animate", *SMALL, "--every", "4", "--fps", "5", "--dpi", "20",
                 "--out", str(out)]) == 0
    assert "3 frames" in capsys.readouterr().out
    with Image.open(out) as im:
        assert im.n_frames == 3  # steps 0, 4, 6


def test_cli_plot_widths_baseline(tmp_path, capsys):
    out = tmp_path / "w.pdf"
    assert main(["plot-widths", *SMALL, "--baseline", "--out", str(out)]) == 0
    assert out.read_bytes().startswith(b"%PDF")


def test_cli_env_show_builtin_and_file(tmp_path, capsys):
    out = tmp_path / "e2.png"
    assert main(["env", "show", "E2", "--dpi", "40", "--out", str(out)]) == 0
    with Image.open(out) as im:
        assert im.size == (round(8.4 * 40), round(6.4 * 40))
    f = tmp_path / "e3.json"
    assert main(["env", "export", "E3", str(f)]) == 0
    svg = tmp_path / "e3.svg"
    assert main(["env", "show", str(f), "--out", str(svg)]) == 0
    assert b"24 obstacles, 89 inner / 101 outer segments" in svg.read_bytes()


@pytest.mark.parametrize("argv, message", [
    (["plot", *SMALL, "--at", "7", "--out", "{tmp}/x.png"], "--at 7 is outside the run"),
    (["plot", *SMALL, "--at", "-1", "--out", "{tmp}/x.png"], "between 0 and 6"),
    (["plot", *SMALL, "--out", "{tmp}/x.jpg"], "unknown file type '.jpg'"),
    (["plot", *SMALL, "--out", "{tmp}/x"], "no file extension"),
    (["plot", *SMALL, "--out", "{tmp}"], "is a directory"),
    (["plot", *SMALL, "--out", "{tmp}/missing/x.png"], "does not exist"),
    (["plot", "--env", "E9", "--out", "{tmp}/x.png"], "unknown environment 'E9'"),
    (["plot", *SMALL, "--robots", "0", "--out", "{tmp}/x.png"], "--robots"),
    (["animate", *SMALL, "--out", "{tmp}/x.png"], "use one of .gif, .mp4"),
    (["animate", *SMALL, "--every", "0", "--out", "{tmp}/x.gif"], "--every"),
    (["animate", *SMALL, "--fps", "0", "--out", "{tmp}/x.gif"], "--fps"),
    (["plot-widths", *SMALL, "--out", "{tmp}/x.gif"], "unknown file type '.gif'"),
    (["env", "show", "E4", "--out", "{tmp}/x.png"], "unknown environment 'E4'"),
    (["env", "show", "{tmp}/bad.json", "--out", "{tmp}/x.png"], "invalid JSON"),
])
def test_cli_bad_input(argv, message, tmp_path, capsys):
    (tmp_path / "bad.json").write_text("{", encoding="utf-8")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1 and ": error: " in err
    assert not (tmp_path / "x.png").exists() and not (tmp_path / "x.gif").exists()


def test_cli_mp4_without_ffmpeg(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(plot, "ffmpeg_available", lambda: False)
    assert main(["animate", *SMALL, "--out", str(tmp_path / "a.mp4")]) == 2
    err = capsys.readouterr().err
    assert "ffmpeg" in err and ".gif" in err and "apt-get install ffmpeg" in err


def test_plot_widths_baseline_is_the_run_no_visibility_baseline(tmp_path, capsys, monkeypatch):
    """Issue 26: --baseline drew the odometry-only line with the priors on (70/61 cm where
    ``visloc run --no-visibility`` gives 242/236 cm); both now use one definition."""
    import json

    import visloc.plot as vplot

    drawn = {}
    real = vplot.plot_widths

    def capture(result, baseline=None):
        drawn["base"] = baseline
        return real(result, baseline)

    monkeypatch.setattr(vplot, "plot_widths", capture)
    args = ["--env", "E1", "--robots", "8", "--steps", "200", "--seed", "0"]
    assert main(["plot-widths", *args, "--baseline", "--dpi", "20",
                 "--out", str(tmp_path / "w.png")]) == 0
    js = tmp_path / "b.json"
    assert main(["run", *args, "--no-visibility", "--json", str(js)]) == 0
    want = json.loads(js.read_text())
    got = drawn["base"].summary()
    assert got["estimator"]["priors"] == "none" and got["mode"] == "odometry"
    for key in ("avg_width_x_cm", "avg_width_y_cm", "final_width_x_cm", "final_width_y_cm"):
        assert got[key] == want[key]
    assert want["final_width_x_cm"] > 150  # far wider than with the priors


def test_figure_commands_share_the_run_defaults_but_steps():
    from visloc.cli import build_parser
    from visloc.cli.plot import fill_simulation_defaults

    parser = build_parser()
    run = parser.parse_args(["run"])
    for cmd in ("plot", "animate", "plot-widths"):
        a = parser.parse_args([cmd, "--out", "x.png"])
        assert a.log is None
        fill_simulation_defaults(a)  # None at parsing: a LOG refuses them
        assert (a.env, a.robots, a.seed, a.errors) == (run.env, run.robots, run.seed,
                                                       run.errors) == ("E3", 8, 0, "uniform")
        assert a.steps == 300 and run.steps == 1500


# ----------------------------------------------------------------------------- plots of a log

@pytest.fixture(scope="module")
def sim_log(tmp_path_factory):
    """A log written by ``visloc simulate`` (E1, 3 robots, 9 steps, with truth)."""
    path = tmp_path_factory.mktemp("log") / "run.jsonl"
    assert main(["simulate", "--env", "E1", "--robots", "3", "--steps", "9", "--seed", "4",
                 "--out", str(path)]) == 0
    return path


def _tracked(path, env=None):
    """What ``visloc track`` computes on the log (its default estimator, the log's sensor)."""
    import argparse

    from visloc.cli.options import add_estimator_options, estimator_from_args
    from visloc.cli.track import with_log_sensor
    from visloc.core.conditions import SensorSpec
    from visloc.logs.format import read_log
    from visloc.logs.replay import log_environment, track

    p = argparse.ArgumentParser()
    add_estimator_options(p)
    args = p.parse_args([])
    log = read_log(path)
    est, _ = with_log_sensor(estimator_from_args(args, sensor=SensorSpec()), args, log)
    return log, track(log, log_environment(log, env), est)


def _capture(monkeypatch, name):
    """Record the arguments of ``visloc.plot.<name>`` and the figure it returns."""
    import visloc.plot

    seen = {}
    real = getattr(visloc.plot, name)

    def spy(*args, **kwargs):
        seen["args"], seen["kwargs"] = args, kwargs
        seen["out"] = real(*args, **kwargs)
        return seen["out"]

    monkeypatch.setattr(visloc.plot, name, spy)
    return seen


def _drawn_boxes(fig) -> np.ndarray:
    """The boxes a state figure draws (its box rectangles, zorder 5), as ``(n, 2, 2)``."""
    from matplotlib.patches import Rectangle

    rects = [r for r in fig.axes[0].patches if isinstance(r, Rectangle) and r.zorder == 5]
    return np.array([[[r.get_x(), r.get_x() + r.get_width()],
                      [r.get_y(), r.get_y() + r.get_height()]] for r in rects])


def _labels(fig) -> list[str]:
    return [t.get_text() for t in fig.axes[0].texts if t.get_visible()]


def test_plot_log_draws_the_boxes_track_computes(sim_log, tmp_path, monkeypatch, capsys):
    seen = _capture(monkeypatch, "plot_run")
    out = tmp_path / "p.png"
    assert main(["plot", str(sim_log), "--step", "6", "--dpi", "30", "--out", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    log, tracked = _tracked(sim_log)
    result = seen["args"][0]
    np.testing.assert_array_equal(result.boxes, tracked.boxes)  # the replay of track
    np.testing.assert_array_equal(result.truth, log.truth)
    fig = seen["out"]
    np.testing.assert_allclose(_drawn_boxes(fig), tracked.boxes[6], rtol=0, atol=1e-12)
    assert _labels(fig) == ["0", "1", "2"]  # no robot_names in the header: indices
    robots = fig.axes[0].get_lines()[0]  # the true positions, all inside their boxes
    np.testing.assert_array_equal(np.column_stack(robots.get_data()), log.truth[6])
    # the lines of sight are the log's readings of step 6, between the true positions
    seen_pairs = [(i, j) for i in range(3) for j in range(i + 1, 3) if log.readings[5, i, j] == 1]
    segs = fig.axes[0].collections[-1].get_segments()
    assert len(segs) == len(seen_pairs)
    assert "step 6/9" in fig.axes[0].get_title()


def test_plot_log_lines_of_sight_and_names(sim_log, tmp_path, monkeypatch):
    """A log whose robots see each other and have names: one line per pair seen, the
    names as labels."""
    from dataclasses import replace

    from visloc.logs.format import read_log, write_log

    log = read_log(sim_log)
    readings = log.readings.copy()
    readings[:, 0, 2] = readings[:, 2, 0] = 1  # robot 0 and 2 see each other at every step
    named = tmp_path / "named.jsonl"
    write_log(named, replace(log, readings=readings,
                             metadata={**log.metadata, "robot_names": ["ada", "bob", "cy"]}))
    seen = _capture(monkeypatch, "plot_run")
    assert main(["plot", str(named), "--step", "3", "--dpi", "30",
                 "--out", str(tmp_path / "n.png")]) == 0
    fig = seen["out"]
    assert _labels(fig) == ["ada", "bob", "cy"]
    truth = read_log(named).truth[3]
    segs = [np.asarray(s) for s in fig.axes[0].collections[-1].get_segments()]
    assert any(np.allclose(s, truth[[0, 2]]) for s in segs)
    assert len(segs) == int((readings[2][np.triu_indices(3, 1)] == 1).sum())


def _without_truth(sim_log, tmp_path, env=None):
    from dataclasses import replace

    from visloc.logs.format import read_log, write_log

    bare = tmp_path / "bare.jsonl"
    write_log(bare, replace(read_log(sim_log), truth=None, env=env))
    return bare


def test_plot_log_without_truth_or_env(sim_log, tmp_path, monkeypatch, capsys):
    bare = _without_truth(sim_log, tmp_path)
    out = tmp_path / "b.png"
    assert main(["plot", str(bare), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "the header has no 'env'; give the map (e.g. --env E3" in err
    assert "Traceback" not in err and not out.exists()
    seen = _capture(monkeypatch, "plot_run")
    assert main(["plot", str(bare), "--env", "E1", "--dpi", "30", "--out", str(out)]) == 0
    fig = seen["out"]
    _, tracked = _tracked(bare, "E1")
    np.testing.assert_allclose(_drawn_boxes(fig), tracked.boxes[-1], rtol=0, atol=1e-12)
    ax = fig.axes[0]
    assert "no truth" in ax.get_title()
    assert all(len(line.get_xdata()) == 0 for line in ax.get_lines())  # no truth markers
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "no truth (not in the log)" in legend and "robot (true position)" not in legend


def test_animate_log_gif_frames(sim_log, tmp_path, capsys):
    bare = _without_truth(sim_log, tmp_path, env="E1")
    for log in (sim_log, bare):
        out = tmp_path / f"{log.stem}.gif"
        assert main(["animate", str(log), "--every", "4", "--fps", "5", "--dpi", "20",
                     "--out", str(out)]) == 0
        assert "4 frames" in capsys.readouterr().out
        with Image.open(out) as im:
            assert im.n_frames == 4  # steps 0, 4, 8 and the last, 9


def test_plot_widths_log_and_baseline(sim_log, tmp_path, monkeypatch):
    from visloc.logs.replay import log_environment, track
    from visloc.sim.run import baseline_estimator

    seen = _capture(monkeypatch, "plot_widths")
    assert main(["plot-widths", str(sim_log), "--baseline",
                 "--out", str(tmp_path / "w.png")]) == 0
    log, tracked = _tracked(sim_log)
    result, baseline = seen["args"]
    np.testing.assert_array_equal(result.widths, tracked.widths)
    # track's baseline: the same readings without visibility, baseline_estimator()
    base = track(log, log_environment(log), baseline_estimator(), visibility=False)
    np.testing.assert_array_equal(baseline.widths, base.widths)
    assert not np.array_equal(baseline.widths, result.widths)


@pytest.mark.parametrize("argv, message", [
    (["plot", "{log}", "--robots", "4", "--out", "{tmp}/x.png"],
     "--robots: applies to a simulated run, not to the log"),
    (["plot", "{log}", "--step", "10", "--out", "{tmp}/x.png"],
     "--step 10 is outside the run: choose a step between 0 and 9"),
    (["plot", "{tmp}/missing.jsonl", "--out", "{tmp}/x.png"], "missing.jsonl"),
    (["plot", "{log}", "--out", "{log}"], "unknown file type"),
    (["animate", "{log}", "--out", "{tmp}/{name}.gif"], "file exists"),
])
def test_plot_log_bad_input(argv, message, sim_log, tmp_path, capsys):
    import shutil

    log = tmp_path / "run.jsonl"
    shutil.copy(sim_log, log)
    (tmp_path / "run.gif").write_bytes(b"x")  # an existing output: refused without --force
    args = [a.format(log=log, tmp=tmp_path, name="run") for a in argv]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert log.read_bytes() == sim_log.read_bytes()


@pytest.mark.parametrize("command", ["plot", "track"])
def test_plot_log_never_overwrites_its_grid_map_image(command, sim_log, tmp_path, capsys):
    """The map a log's header names and, for an occupancy grid, its image are inputs of
    ``plot LOG`` and ``track LOG``: never the --out file, even with --force."""
    from dataclasses import replace

    from visloc.logs.format import read_log, write_log

    img = np.full((40, 40), 254, np.uint8)  # all free, 10 x 10 m at 0.25 m a cell
    Image.fromarray(img).save(tmp_path / "map.png")
    (tmp_path / "map.yaml").write_text("image: map.png\nresolution: 0.25\n"
                                       "origin: [0.0, 0.0, 0.0]\nnegate: 0\n"
                                       "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    log = tmp_path / "grid.jsonl"
    write_log(log, replace(read_log(sim_log), env="map.yaml"))
    before = (tmp_path / "map.png").read_bytes()
    assert main([command, str(log), "--out", str(tmp_path / "map.png"), "--force"]) == 2
    err = capsys.readouterr().err
    assert "is an input of this command" in err and "Traceback" not in err
    assert (tmp_path / "map.png").read_bytes() == before


def test_plot_state_missing_reading_draws_no_line_of_sight(e1):
    """A log's int8 readings: 1 seen draws a line, 0 not seen and -1 no reading draw none
    (a -1 was once taken as seen)."""
    truth = np.array([[2.0, 2.0], [3.0, 2.0], [2.0, 3.0]])
    boxes = np.stack([np.column_stack([t - 0.2, t + 0.2]) for t in truth])
    readings = np.array([[1, 1, -1], [1, 1, 0], [-1, 0, 1]], dtype=np.int8)
    segs = plot.plot_state(e1, truth, boxes, readings).axes[0].collections[-1].get_segments()
    assert len(segs) == 1
    np.testing.assert_array_equal(segs[0], truth[[0, 1]])


def _ellipses(fig) -> list:
    from matplotlib.patches import Ellipse

    return [p for p in fig.axes[0].patches if isinstance(p, Ellipse) and p.get_visible()]


def _check_points_drawn(fig, result, k: int) -> None:
    """The figure of step ``k`` draws each robot's point estimate (a cross) and its 2-sigma
    ellipse centred on it, inside the robot's drawn box, with a legend entry."""
    pts = result.points[k]
    assert all(contains(result.boxes[k], pts))
    ells = _ellipses(fig)
    assert len(ells) == result.robots
    np.testing.assert_allclose([e.get_center() for e in ells], pts, rtol=0, atol=1e-12)
    lam = np.linalg.eigvalsh(result.covariances[k])
    np.testing.assert_allclose(sorted(e.get_width() for e in ells),
                               sorted(4 * np.sqrt(np.maximum(lam[:, 1], 0))), atol=1e-9)
    crosses = [ln for ln in fig.axes[0].get_lines() if ln.get_marker() == "+"]
    assert len(crosses) == 1
    np.testing.assert_allclose(np.column_stack(crosses[0].get_data()), pts, atol=1e-12)
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any("point estimate" in t for t in legend)


def test_cli_plot_and_animate_point_particles(sim_log, tmp_path, monkeypatch, capsys):
    """``--point particles`` on plot and animate, simulated or a LOG: the estimate and its
    ellipse of the step drawn, inside the boxes; without it, none."""
    seen = _capture(monkeypatch, "plot_run")
    out = tmp_path / "p.png"
    assert main(["plot", *SMALL, "--at", "4", "--dpi", "20", "--point", "particles",
                 "--particles", "20", "--out", str(out)]) == 0
    result = seen["args"][0]
    assert result.points.shape == (7, 3, 2) and result.point_inside.all()
    _check_points_drawn(seen["out"], result, 4)
    assert main(["plot", str(sim_log), "--step", "6", "--dpi", "20", "--point", "particles",
                 "--particles", "20", "--out", str(tmp_path / "log.png")]) == 0
    _check_points_drawn(seen["out"], seen["args"][0], 6)
    assert main(["plot", str(sim_log), "--dpi", "20", "--out", str(tmp_path / "no.png")]) == 0
    assert seen["args"][0].points is None and not _ellipses(seen["out"])
    anim = _capture(monkeypatch, "animate_run")
    gif = tmp_path / "a.gif"
    assert main(["animate", str(sim_log), "--every", "4", "--dpi", "20", "--point",
                 "particles", "--particles", "20", "--out", str(gif)]) == 0
    assert "4 frames" in capsys.readouterr().out
    r = anim["args"][0]
    assert r.points.shape == (10, 3, 2) and r.covariances.shape == (10, 3, 2, 2)
    assert r.point_inside.all()
