"""Checks the commands make before any long work, and the kernel warm-up they share.

- :func:`warm_up_kernels`: compile the kernels a command uses before the clock starts,
  saying so the first time (``visloc run: compiling the numerical kernels, once ...``).
- :func:`check_run_memory`: a run keeps per-step arrays (truth, widths, containment, and
  with ``record`` every box and visibility matrix); refuse sizes that cannot fit in memory
  with one line, instead of a ``MemoryError`` from inside NumPy.
- :func:`check_dpi`, :func:`check_frames_memory`: images that cannot be allocated.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from typing import Any

from visloc.errors import UserError

__all__ = ["add_force_option", "map_inputs", "distinct_outputs", "write_together",
           "warm_up_kernels", "kernel_groups",
           "COMPILE_NOTICE", "run_bytes", "PAIR_BYTES", "PAIR_SEGMENT_BYTES",
           "available_memory", "check_run_memory", "check_dpi", "check_frames_memory",
           "MAX_DPI", "format_bytes"]

#: Largest ``--dpi`` accepted: a 8.4 x 6.4 in map figure is then 10,080 x 7,680 pixels.
MAX_DPI = 1200.0


def add_force_option(p: Any, what: str = "output files") -> None:
    """``--force``: the one output policy (:mod:`visloc.outputs`, docs/cli.md): an existing
    file is replaced only with ``--force``, and an input never."""
    p.add_argument("--force", action="store_true",
                   help=f"replace {what} that exist (never a file the command reads)")


def map_inputs(*specs: str | None) -> list[str]:
    """The map files among ``specs`` (``--env`` values: a built-in name is no file), and
    for an occupancy-grid YAML its image too: the files a command reads, never an output."""
    from pathlib import Path

    files: list[str] = []
    for spec in specs:
        if spec is None or not Path(spec).is_file():
            continue
        files.append(spec)
        if Path(spec).suffix.lower() in (".yaml", ".yml"):
            try:
                from visloc.maps.occupancy import read_map_yaml

                files.append(str(read_map_yaml(spec).image))
            except (UserError, OSError, ValueError):  # reported when the map is read
                pass
    return files


#: What the first line of a compilation says.
COMPILE_NOTICE = "compiling the numerical kernels, once (they are cached on disk for later runs)"

#: A group that was not known to need compiling is reported when it took this long (s).
NOTICE_AFTER = 1.5

#: The label of the rehearsal's line: what a command's first steps compile besides the
#: estimator's groups (the simulator, the motion model).
REHEARSAL = "the rest of the run (simulator, motion model)"


def distinct_outputs(named: list[tuple[str, Any]]) -> None:
    """Refuse two output options (``(option, path)``, ``None`` paths skipped) naming one
    file: each would replace the other (standard output may take several)."""
    from visloc.outputs import is_stdout, same_file

    given = [(o, p) for o, p in named if p is not None and not is_stdout(p)]
    for k, (option, p) in enumerate(given):
        for other, q in given[:k]:
            if same_file(p, q):
                raise UserError(f"{option} {p}: is also the {other} file; give two files")


def write_together(outputs: list[tuple[Any, str | bytes]], tum_dir: Any = None) -> None:
    """Write a command's outputs (``(path, text or bytes)``) together or not at all
    (:func:`visloc.outputs.staged`): a Ctrl-C or a failed write changes none of them, and
    a ``tum_dir`` this call created is removed again if still empty."""
    import contextlib
    from pathlib import Path

    from visloc.logs.export import make_tum_dir
    from visloc.outputs import staged

    created = make_tum_dir(tum_dir) if tum_dir is not None else False
    try:
        with staged() as stage:
            for path, data in outputs:
                if isinstance(data, str):
                    stage(path).write_text(data, encoding="utf-8")
                else:
                    stage(path).write_bytes(data)
    except BaseException as exc:
        if created:
            with contextlib.suppress(OSError):
                Path(tum_dir).rmdir()  # only if still empty
        if isinstance(exc, OSError):  # a full disk, a vanished directory: one line
            raise UserError(f"cannot write the outputs: {exc.strerror or exc}") from None
        raise


def kernel_groups(estimator: Any, robots: int) -> list[str]:
    """The kernel groups (:data:`visloc.core.warmup.GROUPS`) a team of ``robots`` robots
    with ``estimator`` (an :class:`~visloc.estimate.config.Estimator`) uses."""
    from visloc.core.warmup import groups_for

    return groups_for(estimator.mode, estimator.outliers, estimator.priors != "none",
                      robots * (robots - 1) // 2)


def warm_up_kernels(prog: str, rehearse: Callable[[], Any] | None = None,
                    stream=None, groups: list[str] | None = None) -> float:
    """Compile or load the kernels now, before any clock starts; return the seconds.

    :func:`visloc.core.warmup.warm_up` does the core's kernel ``groups`` (default: those of
    the default estimator, :func:`visloc.core.warmup.groups_for`); ``rehearse`` then runs a
    tiny version of the command's own work (two steps of the same run), which compiles
    whatever else it uses (the simulator's kernels, the motion model) exactly. Loading from
    the disk cache is quiet. Compiling is told on ``stream`` (default standard error): on a
    terminal a line per group (``prog: compiling 1/4 the visibility model over pairs ...
    12 s``), otherwise one line for all (``prog: compiling the numerical kernels, once ...
    done in 25 s``). A group is announced before it compiles when its cache is known to be
    missing (:func:`~visloc.core.warmup.group_cached`), or reported after it when it took
    :data:`NOTICE_AFTER` seconds. Warnings of the rehearsal are not shown (the real work
    repeats them).
    """
    import warnings

    from visloc.core.warmup import groups_for, warm_up

    stream = stream if stream is not None else sys.stderr
    tty = bool(getattr(stream, "isatty", None) and stream.isatty())
    groups = groups_for() if groups is None else list(groups)
    total = len(groups) + (rehearse is not None)
    state = {"open": False, "any": False}  # a line is open; something was compiled

    def write(text: str) -> None:
        try:
            stream.write(text)
            stream.flush()
        except (OSError, ValueError):
            pass

    def start(label: str, index: int) -> None:
        if tty:
            if not state["any"]:
                write(f"{prog}: {COMPILE_NOTICE}\n")
            write(f"{prog}: compiling {index + 1}/{total} {label} ...")
            state["open"] = True
        elif not state["any"]:
            write(f"{prog}: {COMPILE_NOTICE} ...")
        state["any"] = True

    def done(label: str, index: int, seconds: float) -> None:
        if not state["open"] and seconds >= NOTICE_AFTER:
            start(label, index)  # not known to compile, but it did
        if tty and state["open"]:
            write(f" {seconds:.0f} s\n")
        state["open"] = False

    def progress(event: str, group: Any, _index: int, _count: int, seconds: float) -> None:
        index = groups.index(group.name)
        if event == "start":
            start(group.label, index)
        else:
            done(group.label, index, seconds)

    t0 = time.perf_counter()
    finished = False
    try:
        warm_up(groups, progress)
        if rehearse is not None:
            if state["any"]:
                start(REHEARSAL, total - 1)
            t = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                rehearse()
            done(REHEARSAL, total - 1, time.perf_counter() - t)
        finished = True
    finally:
        seconds = time.perf_counter() - t0
        if state["open"]:
            write("\n")  # interrupted inside a group
        elif state["any"] and not tty:
            write(f" done in {seconds:.0f} s\n" if finished else "\n")
    return seconds


#: Working memory of one estimator iteration and one simulated step, per ordered pair of
#: robots (``n * n``): the pair index arrays, the pair boxes and their contractions, the
#: visibility matrices. Measured as the peak resident memory of ``visloc run --steps 1
#: --no-baseline`` (``/usr/bin/time -v``) for 1, 200, 400, 800 and 1600 robots: it grows
#: as ``n * n`` with 128-129 bytes per pair in E1 (45 segments) and 132-133 in E3 (190),
#: above the ~230 MB of the interpreter and the kernels; rounded up.
PAIR_BYTES = 136
#: The extra bytes per ordered pair and per map segment (the E1 -> E3 difference above,
#: 4 bytes per pair for 145 more segments, rounded up).
PAIR_SEGMENT_BYTES = 0.05


def run_bytes(robots: int, steps: int, record: bool, segments: int = 0) -> int:
    """Bytes a run of ``robots`` robots and ``steps`` steps on a map of ``segments``
    (inner + outer) segments needs beyond the interpreter (an estimate, rounded up): the
    per-step arrays :func:`visloc.sim.simulate` keeps (truth and widths ``(K+1, n, 2)``
    float64, containment ``(K+1, n)``, iteration times ``(K,)``; with ``record`` the boxes
    ``(K+1, n, 2, 2)`` and visibility ``(K+1, n, n)``) plus the working memory of one step,
    :data:`PAIR_BYTES` + :data:`PAIR_SEGMENT_BYTES` per segment, per ordered pair."""
    n, k = int(robots), int(steps) + 1
    per_step = n * (2 * 8 + 2 * 8 + 1) + 8
    if record:
        per_step += n * 4 * 8 + n * n
    working = n * n * (PAIR_BYTES + PAIR_SEGMENT_BYTES * max(int(segments), 0))
    return int(k * per_step + working)


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (Linux ``MemAvailable``, else the
    physical memory), or None if unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def format_bytes(n: float) -> str:
    """``"27.3 GB"``, ``"512 MB"``."""
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return f"{n / 1e3:.0f} kB"


def _check_bytes(need: int, what: str, advice: str) -> None:
    have = available_memory()
    if have is not None and need > 0.8 * have:
        raise UserError(f"{what} needs about {format_bytes(need)} of memory and "
                        f"{format_bytes(have)} is available; {advice}")


def check_run_memory(robots: int, steps: int, record: bool, segments: int = 0) -> None:
    """UserError when a run of this size cannot be held in memory (:func:`run_bytes`;
    names ``--steps`` and ``--robots``), before anything is allocated."""
    _check_bytes(run_bytes(robots, steps, record, segments),
                 f"--steps {steps} with --robots {robots}"
                 + (" (every box recorded for drawing)" if record else ""),
                 "use fewer steps or robots")


def check_dpi(dpi: float, figsize: tuple[float, float] = (8.4, 6.4)) -> None:
    """UserError unless ``0 < dpi <= MAX_DPI``."""
    if not dpi > 0:
        raise UserError(f"--dpi must be positive, got {dpi:g}")
    if dpi > MAX_DPI:
        w, h = (round(s * dpi) for s in figsize)
        raise UserError(f"--dpi {dpi:g}: a {w:,} x {h:,} pixel image is too large; use at "
                        f"most {MAX_DPI:g}")


def check_frames_memory(frames: int, dpi: float, figsize: tuple[float, float] = (8.4, 6.4),
                        gif: bool = True) -> None:
    """UserError when a GIF's frames cannot be held in memory (matplotlib's Pillow writer
    keeps every RGBA frame until the end; MP4 frames are streamed to ffmpeg)."""
    if not gif:
        return
    w, h = (round(s * dpi) for s in figsize)
    _check_bytes(frames * w * h * 4, f"a GIF of {frames:,} frames of {w} x {h} pixels",
                 "use --every to draw fewer frames, fewer --steps, a lower --dpi, or .mp4")
