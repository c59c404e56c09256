"""A tiny dependency-free progress bar for long loops (written to stderr).

Usage::

    from visloc.progress import progress
    for k in progress(range(1500), total=1500, desc="E3"):
        ...

``enabled=None`` (the default) shows the bar only when the stream is a terminal, so logs,
pipes and test runs stay clean; ``True`` / ``False`` force it on / off. The bar redraws at
most ``max_rate`` times per second (``\\r`` in place) and ends with a newline.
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
        self._last_draw = -float("inf")
        self._closed = False

    def update(self, n: int = 1) -> None:
        """Advance by ``n`` items and redraw if enough time has passed."""
        self.count += n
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
            eta = elapsed * (1 - frac) / frac if frac > 0 else 0.0
            line = (f"{prefix}[{bar}] {100 * frac:5.1f}% {self.count}/{self.total} "
                    f"{_fmt_seconds(elapsed)} eta {_fmt_seconds(eta)}")
        else:
            line = f"{prefix}{self.count} {_fmt_seconds(elapsed)}"
        self.stream.write("\r" + line + "\x1b[K")
        self.stream.flush()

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
