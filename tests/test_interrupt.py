"""Ctrl-C at random moments: ``visloc run``, ``animate`` and ``table`` as real processes.

Each try starts the command in its own process group and, after a seeded random delay,
sends SIGINT to the whole group, as a terminal's Ctrl-C does (worker processes included).
Every interrupted command must exit with 130 and print ``visloc CMD: interrupted`` with no
traceback; the output it was writing must not be damaged: a good file already there
survives byte for byte, no temporary file is left, a sweep's records stay readable. A try
whose command finished before the signal must have exited 0 with a complete output.

Delays start at 0.15 s: before that, the interpreter itself is starting (``site``, the
console script's own imports) and no visloc code runs yet.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from visloc.cli import main

pytestmark = pytest.mark.skipif(os.name != "posix", reason="process groups and SIGINT")

RNG = random.Random(14)


def _visloc(module: bool = False) -> list[str]:
    """The installed ``visloc`` script (the entry point), else (or with ``module``)
    ``python -m visloc``."""
    exe = shutil.which("visloc")
    return [exe] if exe and not module else [sys.executable, "-m", "visloc"]


#: Seconds: a command that exits 0 this soon after the Ctrl-C was exiting already (the
#: interpreter's shutdown), its work done; the script ignores a Ctrl-C from then on.
EXITING = 1.0


def _default_sigint() -> None:
    """In the child: SIGINT back to its default. A process started in the background by a
    non-interactive shell (as CI may be) inherits SIGINT *ignored*, and Python then keeps
    ignoring it; a user's terminal does not do that."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _interrupt(args: list[str], delay: float, cwd: Path,
               module: bool = False) -> tuple[int, str, bool]:
    """Run ``visloc ARGS``, Ctrl-C it after ``delay`` s; (exit code, stderr, interrupted)."""
    p = subprocess.Popen(_visloc(module) + args, cwd=cwd, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, start_new_session=True,
                         preexec_fn=_default_sigint)
    time.sleep(delay)
    sent = p.poll() is None
    if sent:
        os.killpg(p.pid, signal.SIGINT)
    at = time.monotonic()
    try:
        _, err = p.communicate(timeout=90)
    except subprocess.TimeoutExpired:  # pragma: no cover - a hang is a failure
        os.killpg(p.pid, signal.SIGKILL)
        p.communicate()
        pytest.fail(f"visloc {' '.join(args)} did not stop within 90 s of Ctrl-C at {delay:.2f} s")
    if sent and p.returncode == 0 and time.monotonic() - at < EXITING:
        sent = False  # it came as the process was exiting, its work done: the Ctrl-C is moot
    return p.returncode, err.decode(errors="replace"), sent


def _digests(d: Path) -> dict[str, str]:
    return {f.name: hashlib.sha256(f.read_bytes()).hexdigest()
            for f in sorted(d.iterdir()) if f.is_file()}


def _once_more(test):
    """Run an interrupt test again (new random moments) if it fails once; fail if it fails
    twice. A Ctrl-C can land inside CPython's own multiprocessing start-up or inside LLVM
    (Numba loading a kernel), where rare races remain that visloc cannot close from Python
    (measured on a busy 2-core machine: about one trial in 80); a systematic fault fails
    both times."""
    @functools.wraps(test)
    def run(tmp_path):
        first, second = tmp_path / "first", tmp_path / "second"
        first.mkdir()
        second.mkdir()
        try:
            test(first)
        except AssertionError:
            test(second)
    return run


def _assert_interrupted(rc: int, err: str, command: str, delay: float) -> None:
    assert rc == 130, f"{command}: exit {rc} after Ctrl-C at {delay:.2f} s:\n{err}"
    assert "Traceback" not in err and "Exception ignored" not in err, (
        f"{command}: traceback after Ctrl-C at {delay:.2f} s:\n{err}")
    assert err.strip().splitlines()[-1] == f"visloc {command}: interrupted", err


def _no_temporaries(d: Path) -> None:
    left = [f.name for f in d.rglob("*") if ".tmp" in f.name or f.name.startswith(".visloc")]
    assert not left, f"temporary files left behind: {left}"


@_once_more
def test_ctrl_c_during_run(tmp_path):
    out = tmp_path / "out.json"
    good = json.dumps({"a good": "earlier result"}, indent=2) + "\n"
    for _ in range(4):
        out.write_text(good)
        delay = RNG.uniform(0.15, 3.5)
        rc, err, sent = _interrupt(["run", "--env", "E1", "--robots", "4", "--steps",
                                    "100000", "--json", "out.json", "--force"], delay, tmp_path)
        assert sent, "the run finished before Ctrl-C: make it longer"
        _assert_interrupted(rc, err, "run", delay)
        assert out.read_text() == good  # the earlier file is intact
        _no_temporaries(tmp_path)


@_once_more
def test_ctrl_c_during_imports(tmp_path):
    """While NumPy, Numba and the kernels load (``visloc/__init__`` must not import them
    before the command line's handling is in place)."""
    for delay, module in ((0.3, False), (0.6, True)):  # the script, and python -m visloc
        rc, err, sent = _interrupt(["run", "--steps", "100000"], delay, tmp_path, module)
        assert sent
        _assert_interrupted(rc, err, "run", delay)


def _gif_frames(path: Path) -> int:
    from PIL import Image

    with Image.open(path) as im:
        return im.n_frames


@_once_more
def test_ctrl_c_during_animate(tmp_path):
    args = ["animate", "--env", "E1", "--robots", "3", "--steps", "40", "--dpi", "30",
            "--force", "--out", "keep.gif"]  # --force: an interrupted replacement keeps it
    assert main(args[:-1] + [str(tmp_path / "keep.gif")]) == 0  # a good earlier file
    good = (tmp_path / "keep.gif").read_bytes()
    assert _gif_frames(tmp_path / "keep.gif") == 41
    for _ in range(3):
        delay = RNG.uniform(0.15, 5.0)
        rc, err, sent = _interrupt(args, delay, tmp_path)
        if sent:
            _assert_interrupted(rc, err, "animate", delay)
            assert (tmp_path / "keep.gif").read_bytes() == good  # untouched
        else:  # finished first: a complete new file
            assert rc == 0, err
            assert _gif_frames(tmp_path / "keep.gif") == 41
        _no_temporaries(tmp_path)


def _check_sweep(d: Path, before: dict[str, str], old_lines: list[str]) -> None:
    lines = (d / "runs.jsonl").read_text().splitlines()
    assert lines[: len(old_lines)] == old_lines  # earlier records untouched
    for line in lines:
        rec = json.loads(line)  # every line a complete record ...
        w = np.load(d / "widths" / f"{rec['run_id']}.npy")  # ... with its widths
        assert w.shape == (rec["steps"] + 1, 2)
    after = _digests(d)
    derived = {name for name in before if name != "runs.jsonl"}
    changed = {name for name in derived if after.get(name) != before[name]}
    # none of the outputs changed, or (Ctrl-C while they were being replaced, held back
    # until the renames were done) all of them together
    assert changed in (set(), derived), f"{sorted(changed)} changed by an interrupted sweep"
    assert not (d / ".visloc-table.lock").exists()
    _no_temporaries(d)


@_once_more
def test_ctrl_c_during_table(tmp_path):
    good = tmp_path / "good"
    assert main(["table", "--envs", "E1", "--robots", "2,3", "--seeds", "1", "--steps", "10",
                 "--jobs", "1", "--out", str(good)]) == 0
    before = _digests(good)
    old_lines = (good / "runs.jsonl").read_text().splitlines()
    for i in range(3):
        d = tmp_path / f"try{i}"
        shutil.copytree(good, d)
        delay = RNG.uniform(0.15, 6.0)
        jobs = "1" if i == 0 else "2"
        rc, err, sent = _interrupt(["table", "--envs", "E1", "--robots", "2,3", "--seeds",
                                    "2", "--steps", "400", "--jobs", jobs, "--out", d.name],
                                   delay, tmp_path)
        if sent:
            _assert_interrupted(rc, err, "table", delay)
            _check_sweep(d, before, old_lines)
        else:
            assert rc == 0, err
