"""A tiny dependency-free progress bar for long loops (written to stderr).

Usage::

    from visloc.progress import progress
    for k in progress(range(1500), total=1500, desc="E3"):
        ...

``enabled=None`` (the default) shows the bar only when the stream is a terminal, so logs,
pipes and test runs stay clean; ``True`` / ``False`` force it on / off. The bar redraws at
most ``max_rate`` times per second (``\\r`` in place) and ends with a newline.

The ETA is measured from the first finished item on, so that set-up before it (compiling
kernels, starting worker processes) does not inflate the estimate; until a second item
finishes it reads ``eta ?``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import IO, TypeVar

T = TypeVar("T")

__all__ = ["progress", "ProgressBar"]


def _fmt_seconds(s: float) -> str:
    s = max(0.0, s)
    if s < 60:
        return f"{s:4.1f}s"
    m, s = divmod(int(round(s)), 60)
    if m < 60:
        return f"{m:d}m{s:02d}s"
    h, m = divmod(m, 60)
    return f"{h:d}h{m:02d}m"


class ProgressBar:
    """A progress bar object: call :meth:`update` per item, :meth:`close` at the end.

    Also a context manager. ``total`` may be ``None`` (count only, no percentage).
    """

    def __init__(self, total: int | None = None, desc: str = "", enabled: bool | None = None,
                 stream: IO[str] | None = None, width: int = 30, max_rate: float = 10.0):
        self.stream = stream if stream is not None else sys.stderr
        if enabled is None:
            isatty = getattr(self.stream, "isatty", None)
            enabled = bool(isatty and isatty())
        self.enabled = enabled
        self.total = total
        self.desc = desc
        self.width = width
        self.count = 0
        self._min_interval = 1.0 / max_rate if max_rate > 0 else 0.0
        self._start = time.perf_counter()
        self._first: tuple[float, int] | None = None  # (time, count) at the first update
        self._last_draw = -float("inf")
        self._closed = False

    def update(self, n: int = 1) -> None:
        """Advance by ``n`` items and redraw if enough time has passed."""
        self.count += n
        if self._first is None:
            self._first = (time.perf_counter(), self.count)
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self._last_draw >= self._min_interval or self.count == self.total:
            self._draw(now)

    def _draw(self, now: float) -> None:
        self._last_draw = now
        elapsed = now - self._start
        prefix = f"{self.desc} " if self.desc else ""
        if self.total:
            frac = min(1.0, self.count / self.total)
            filled = int(round(frac * self.width))
            bar = "#" * filled + "-" * (self.width - filled)
            line = (f"{prefix}[{bar}] {100 * frac:5.1f}% {self.count}/{self.total} "
                    f"{_fmt_seconds(elapsed)} eta {self._eta(now)}")
        else:
            line = f"{prefix}{self.count} {_fmt_seconds(elapsed)}"
        self.stream.write("\r" + line + "\x1b[K")
        self.stream.flush()

    def _eta(self, now: float) -> str:
        """Remaining time at the rate since the first update (set-up before it excluded)."""
        if self.total is not None and self.count >= self.total:
            return _fmt_seconds(0.0)
        if self._first is None or self.count <= self._first[1] or not self.total:
            return "   ?"
        t0, n0 = self._first
        rate = (now - t0) / (self.count - n0)
        return _fmt_seconds(rate * (self.total - self.count))

    def close(self) -> None:
        """Draw the final state and end the line (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self.enabled:
            self._draw(time.perf_counter())
            self.stream.write("\n")
            self.stream.flush()

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def progress(iterable: Iterable[T], total: int | None = None, desc: str = "",
             enabled: bool | None = None, stream: IO[str] | None = None) -> Iterator[T]:
    """Yield the items of ``iterable`` while drawing a progress bar on ``stream`` (stderr).

    ``total`` defaults to ``len(iterable)`` when available. ``enabled=None``: only when
    ``stream`` is a terminal.
    """
    if total is None:
        try:
            total = len(iterable)  # type: ignore[arg-type]
        except TypeError:
            total = None
    bar = ProgressBar(total=total, desc=desc, enabled=enabled, stream=stream)
    try:
        for item in iterable:
            yield item
            bar.update()
    finally:
        bar.close()
