"""What a newcomer's first hour ran into: output files, streams, map checks, wording."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading

import pytest

from visloc.cli import main
from visloc.errors import UserError
from visloc.outputs import atomic_path, check_output, write_text

# ----------------------------------------------------------------------------- output files


def test_check_output_names_the_problem(tmp_path):
    (tmp_path / "d").mkdir()
    cases = {
        "": "--json: empty file name",
        str(tmp_path / "d"): f"--json {tmp_path / 'd'}: is a directory; give a file name",
        str(tmp_path / "no" / "x.json"): f"--json {tmp_path / 'no' / 'x.json'}: directory "
                                         f"{tmp_path / 'no'} does not exist",
        "/proc/x.json": "--json /proc/x.json: cannot write in /proc",
    }
    for path, message in cases.items():
        with pytest.raises(UserError) as exc:
            check_output(path, "--json")
        assert str(exc.value).startswith(message), str(exc.value)
    with pytest.raises(UserError, match="unknown file type '.txt'; use one of .png"):
        check_output(tmp_path / "a.txt", "--out", extensions=(".png",))
    assert check_output(tmp_path / "a.json", "--json") == tmp_path / "a.json"
    assert sorted(os.listdir(tmp_path)) == ["d"]  # the probe left nothing behind


def test_atomic_path_keeps_the_earlier_file_on_any_failure(tmp_path):
    p = tmp_path / "out.png"
    p.write_bytes(b"earlier")
    os.chmod(p, 0o640)
    for exc in (KeyboardInterrupt(), OSError("disk full")):
        with pytest.raises(type(exc)):
            with atomic_path(p) as tmp:
                assert tmp.parent == tmp_path and tmp.suffix == ".png" and tmp != p
                tmp.write_bytes(b"half a fi")
                raise exc
        assert p.read_bytes() == b"earlier"
        assert os.listdir(tmp_path) == ["out.png"]
    with atomic_path(p) as tmp:
        tmp.write_bytes(b"new")
    assert p.read_bytes() == b"new" and (p.stat().st_mode & 0o777) == 0o640  # mode kept
    with pytest.raises(UserError, match="file exists; not overwriting it"):
        write_text(p, "x", overwrite=False)
    assert p.read_bytes() == b"new"


def test_special_files_are_written_in_place(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_text()))
    reader.start()
    write_text(fifo, "through the pipe\n")
    reader.join(5)
    assert got == ["through the pipe\n"] and fifo.is_fifo()  # not replaced by a file


def test_bench_json_checked_before_any_work(capsys, monkeypatch):
    import visloc.experiments.bench as bench

    monkeypatch.setattr(bench, "bench_cell", lambda *a, **k: pytest.fail("benchmarked"))
    assert main(["bench", "--json", "/nonexistent/b.json"]) == 2
    assert capsys.readouterr().err.strip() == (
        "visloc bench: error: --json /nonexistent/b.json: directory /nonexistent does not exist")


@pytest.mark.parametrize(("argv", "message"), [
    (["plot", "--dpi", "100000", "--out", "x.png"],
     "--dpi 100000: a 840,000 x 640,000 pixel image is too large; use at most 1200"),
    (["plot", "--steps", "100000000", "--out", "x.png"],
     "--steps 100000000 with --robots 8 (every box recorded for drawing) needs about"),
    (["animate", "--steps", "100000", "--out", "x.gif"],
     "a GIF of 100,001 frames of 672 x 512 pixels needs about"),
    (["env", "show", "E1", "--dpi", "5000", "--out", "x.png"], "--dpi 5000: a 42,000 x"),
])
def test_sizes_that_cannot_be_allocated_are_one_line(argv, message, tmp_path, capsys,
                                                     monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and message in err, err
    assert os.listdir(tmp_path) == []


# ----------------------------------------------------------------------------- streams

def _visloc(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "visloc", *args], capture_output=True,
                          text=True, timeout=120, **kw)


def test_broken_pipe_is_quiet():
    p = subprocess.run(f"{sys.executable} -m visloc envs | head -1", shell=True,
                       capture_output=True, text=True, timeout=120,
                       executable="/bin/bash")
    assert p.stdout.startswith("name") and p.stderr == ""


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_full_device_is_one_line():
    with open("/dev/full", "w") as full:
        p = subprocess.run([sys.executable, "-m", "visloc", "envs"], stdout=full,
                           stderr=subprocess.PIPE, text=True, timeout=120)
    assert p.returncode == 2
    assert p.stderr.strip() == ("visloc envs: error: cannot write to standard output: "
                                "No space left on device")


def test_interrupt_is_recognised_through_wrappers():
    from visloc.cli.main import is_interrupt

    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as k:
            raise SystemError("CPUDispatcher(...) returned a result with an exception set") \
                from k
    except SystemError as exc:
        wrapped = exc
    assert is_interrupt(wrapped) and is_interrupt(KeyboardInterrupt())
    assert not is_interrupt(SystemError("other")) and not is_interrupt(None)


def test_interrupt_lost_in_a_c_callback_is_still_an_interrupt(monkeypatch, capsys):
    """A Ctrl-C inside a callback from C is "unraisable": the hook sends SIGINT again a
    moment later, and if the code it interrupted fails first (Numba: "no compiled object
    yet"), that failure is reported as the interruption."""
    import importlib
    import threading
    import types

    cli_main = importlib.import_module("visloc.cli.main")  # the module, not the function
    run_cli = importlib.import_module("visloc.cli.run")

    timers = []

    class FakeTimer:
        def __init__(self, delay, fn, args=()):
            timers.append((delay, fn, args))
            self.daemon = False

        def start(self):
            pass

    monkeypatch.setattr(threading, "Timer", FakeTimer)
    other, seen = [], [False, False]
    hook = cli_main._unraisable(other.append, seen)
    hook(types.SimpleNamespace(exc_value=ValueError("x")))
    assert other and not seen[0] and not timers  # not an interrupt: the usual hook
    hook(types.SimpleNamespace(exc_value=KeyboardInterrupt()))
    assert seen[0] and len(timers) == 1 and timers[0][0] == 0.05
    sent = []
    monkeypatch.setattr(cli_main.os, "kill", lambda pid, sig: sent.append((pid, sig)))
    timers[0][1](*timers[0][2])  # the timer fires before the interruption is reported: sent
    assert sent == [(os.getpid(), cli_main.signal.SIGINT)]
    seen[1] = True
    timers[0][1](*timers[0][2])  # after it: not sent again (a late second Ctrl-C)
    assert len(sent) == 1
    # llvmlite's clean-up errors after a reported interruption are its consequences: quiet
    llvm = type("ObjectRef", (), {"__module__": "llvmlite.binding.ffi"})()
    hook(types.SimpleNamespace(exc_value=AttributeError("x"), object=llvm))
    assert len(other) == 1
    monkeypatch.undo()
    monkeypatch.setattr(threading, "Timer", FakeTimer)

    def compile_then_fail(args):
        sys.unraisablehook(types.SimpleNamespace(exc_value=KeyboardInterrupt()))
        raise RuntimeError("no compiled object yet")

    monkeypatch.setattr(run_cli, "run", compile_then_fail)
    assert main(["run", "--steps", "1"]) == 130
    assert capsys.readouterr().err.strip() == "visloc run: interrupted"
    assert len(timers) == 2  # the re-sent SIGINT (not started here)


# ----------------------------------------------------------------------------- maps

@pytest.mark.parametrize(("content", "message"), [
    ('{"bounds": [0, 0, 10, 10], "obstacles": [], "bounds": [0, 0, 5, 5]}',
     "field 'bounds' appears more than once"),
    ('{"bounds": [0, 0, 1e308, 1e308], "obstacles": []}',
     "bounds: [0, 0, 1e+308, 1e+308] reaches beyond ±1,000,000 m"),
    ('{"bounds": [0, 0, 10, 10], "obstacles": [[[1, 1], [2e6, 1], [2, 2]]]}',
     "obstacles[0][1]: [2000000.0, 1] is beyond ±1,000,000 m"),
    ('{"bounds": [0, 0, 10, 10], "obstacles": [[[4, 4], [6, 4], [6, 6], [4, 6]]], '
     '"outer_margin": 100}', "no free space: the regions enclosed by the outer segments"),
])
def test_map_file_mistakes(content, message, tmp_path, capsys):
    f = tmp_path / "m.json"
    f.write_text(content)
    assert main(["env", "check", str(f)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"visloc env: error: {f}: ") and message in err, err


def test_env_export_names_empty_and_directory(tmp_path, capsys):
    assert main(["env", "export", "E1", ""]) == 2
    assert "error: empty file name" in capsys.readouterr().err
    assert main(["env", "export", "E1", str(tmp_path)]) == 2
    assert f"{tmp_path}: is a directory" in capsys.readouterr().err
    assert main(["env", "export", "E1", str(tmp_path / "e1.json")]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"wrote E1 to {tmp_path / 'e1.json'} (5 obstacles,")


def test_one_obstacle_is_singular(tmp_path, capsys):
    f = tmp_path / "one.json"
    f.write_text(json.dumps({"bounds": [0, 0, 4, 4], "obstacles": [[[1, 1], [2, 1], [2, 2]]]}))
    assert main(["env", "check", str(f)]) == 0
    assert "'one', 1 obstacle, " in capsys.readouterr().out


# ----------------------------------------------------------------------------- table

def test_table_removes_stale_plots_and_its_lock(tmp_path, capsys):
    out = tmp_path / "t"
    args = ["table", "--envs", "E3", "--robots", "2,3", "--seeds", "1", "--steps", "5",
            "--jobs", "1", "--out", str(out)]
    assert main(args) == 0
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs and not (out / ".visloc-table.lock").exists()
    capsys.readouterr()
    assert main(args + ["--no-plots"]) == 0
    line = capsys.readouterr().out.strip()
    removed = line.split("; removed the earlier sweep's ")[1].split(", ")
    assert sorted(removed) == pngs
    assert not list(out.glob("*.png")) and not (out / ".visloc-table.lock").exists()


def test_table_titles_fit_one_panel(tmp_path):
    from matplotlib.figure import Figure

    import visloc.experiments.table as table

    fig = Figure(figsize=(4.2, 3.6), layout="constrained")
    fig.subplots(1, 1)
    table._suptitle(fig, "Box widths against team size (1500 steps, mode default) and more")
    fig.canvas = None
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    box = fig._suptitle.get_window_extent(canvas.get_renderer())
    assert box.x0 >= 0 and box.x1 <= fig.bbox.width, (box, fig.bbox.width)


def test_staged_outputs_are_replaced_together_or_not_at_all(tmp_path):
    import os
    import signal

    from visloc.outputs import staged

    a, b = tmp_path / "a.md", tmp_path / "b.csv"
    a.write_text("old a")
    b.write_text("old b")
    with pytest.raises(KeyboardInterrupt), staged() as stage:
        stage(a).write_text("new a")
        raise KeyboardInterrupt  # Ctrl-C before the end: nothing replaced, no temporary left
    assert (a.read_text(), b.read_text()) == ("old a", "old b")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.md", "b.csv"]
    got = []
    old = signal.signal(signal.SIGINT, lambda *_: got.append(a.read_text() + b.read_text()))
    try:
        with staged() as stage:
            stage(a).write_text("new a")
            stage(b).write_text("new b")
            os.kill(os.getpid(), signal.SIGINT)  # handled now: before the renames
    finally:
        signal.signal(signal.SIGINT, old)
    assert got == ["old aold b"]
    assert (a.read_text(), b.read_text()) == ("new a", "new b")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.md", "b.csv"]


@pytest.mark.parametrize("argv", [
    ["run", "--robots", "100000", "--steps", "1"],
    ["table", "--envs", "E1", "--robots", "2,100000", "--seeds", "1", "--steps", "1",
     "--jobs", "1", "--out", "{tmp}/t"],
    ["plot", "--robots", "100000", "--steps", "1", "--out", "{tmp}/p.png"],
    ["simulate", "--robots", "100000", "--steps", "1", "--out", "{tmp}/s.jsonl"],
])
def test_team_too_large_for_memory_is_refused_before_allocating(argv, tmp_path, capsys,
                                                                 monkeypatch):
    """Issue 26: ``visloc run --robots 100000 --steps 1`` ended in a MemoryError traceback
    (the n * n pairs of one step: about 1.4 TB); refused at once, with the sizes."""
    import visloc.cli.checks as checks
    import visloc.sim
    import visloc.sim.simulator

    def never(*a, **k):
        raise AssertionError("allocated before checking the sizes")

    monkeypatch.setattr(visloc.sim, "simulate", never)
    monkeypatch.setattr(visloc.sim.simulator.Simulator, "__init__", never)
    monkeypatch.setattr(checks, "available_memory", lambda: 16_000_000_000)
    argv = [a.format(tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    cmd = argv[0]
    recorded = " (every box recorded for drawing)" if cmd in ("plot", "simulate") else ""
    segments = {"table": 45}.get(cmd, 190)  # E1 for the table, E3 by default
    need = checks.run_bytes(100000, 1, bool(recorded), segments)
    assert need > 1.3e12
    assert err == (f"visloc {cmd}: error: --steps 1 with --robots 100000{recorded} needs "
                   f"about {checks.format_bytes(need)} of memory and 16.0 GB is available; "
                   "use fewer steps or robots")


def test_run_memory_estimate_covers_the_measured_peaks():
    """The measured growth of the peak resident memory above the 1-robot run (230 MB):
    E1 (45 segments) 1600 robots 330 MB, 800 robots 82 MB; E3 (190) 1600 robots 340 MB."""
    from visloc.cli.checks import run_bytes

    for n, segments, measured in ((1600, 45, 330e6), (800, 45, 82e6), (1600, 190, 340e6)):
        assert measured <= run_bytes(n, 1, False, segments) <= 1.15 * measured
