"""Output files: checked before any work, written whole or not at all.

**The output policy** (every command, docs/cli.md): an existing file is replaced only with
``--force`` (``overwrite=True``); a file the command reads is never an output, even with
``--force`` (``inputs``, compared as the same file on disk: links and ``..`` included);
``-`` is standard output, and an existing non-regular file (``/dev/stdout``, a named pipe)
is written to, not replaced, so neither needs ``--force``; the outputs of one command are
replaced together or not at all (:func:`staged`).

Every file visloc writes goes through :func:`atomic_path`: the content is written to a
temporary file in the same directory, which is renamed onto the final name only once it is
complete. An interrupted or failed write (Ctrl-C, a full disk, an exception) removes the
temporary file and leaves any previous file under that name untouched. An existing
non-regular file (``/dev/stdout``, a named pipe) is written in place: renaming over it would
replace the device, not write to it.

:func:`check_output` validates a path before a long computation, so that a bad ``--json``
or ``--out`` fails in a second with one line rather than after the work. :func:`staged`
replaces several outputs together or none (Ctrl-C held back during its renames).
"""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, suppress
from pathlib import Path

from visloc.errors import UserError

__all__ = ["check_output", "atomic_path", "write_text", "write_bytes", "staged", "STDOUT",
           "is_stdout", "same_file"]

#: The output name that means standard output.
STDOUT = "-"


def is_stdout(path: str | os.PathLike) -> bool:
    """``path`` is ``-``, standard output."""
    return os.fspath(path) == STDOUT


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """``a`` and ``b`` name the same file: the same inode when both exist (hard and
    symbolic links), else the same resolved path."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        try:
            return Path(a).resolve() == Path(b).resolve()
        except (OSError, RuntimeError):
            return False


def _flush_stdout() -> None:
    """Flush Python's standard output before bytes go to it another way (ordering)."""
    import sys

    with suppress(Exception):
        sys.stdout.flush()


def _copy_to(tmp: Path, p: Path) -> None:
    """Copy the complete temporary file ``tmp`` to standard output (``p`` is ``-``) or to
    the non-regular file ``p``, then delete ``tmp``."""
    import shutil
    import sys

    _flush_stdout()
    try:
        with open(tmp, "rb") as src:
            if is_stdout(p):
                out = sys.stdout.buffer
                shutil.copyfileobj(src, out)
                out.flush()
            else:
                with open(p, "wb") as out:
                    shutil.copyfileobj(src, out)
    finally:
        with suppress(OSError):
            tmp.unlink()


def _loose_temporary(p: Path) -> Path:
    """A temporary file for an output that is not a regular file (``-``, a device): in the
    system's temporary directory, since none can be made beside it."""
    fd, tmp = tempfile.mkstemp(prefix=".visloc-", suffix=f".tmp{p.suffix}")
    os.close(fd)
    return Path(tmp)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _temporary(p: Path) -> Path:
    """A new empty temporary file beside ``p`` (same extension)."""
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.stem}.", suffix=f".tmp{p.suffix}")
    os.close(fd)
    return Path(tmp)


def _give_mode(tmp: str | os.PathLike, p: Path) -> None:
    """``tmp`` gets the mode of the file ``p`` it will replace, or ``0o666 & ~umask``."""
    try:
        mode = stat.S_IMODE(p.stat().st_mode)
    except OSError:
        mode = 0o666 & ~_umask()
    os.chmod(tmp, mode)


def _special(p: Path) -> bool:
    """An existing file that is not a regular file (device, pipe, socket)."""
    try:
        mode = p.stat().st_mode
    except OSError:
        return False
    return not stat.S_ISREG(mode) and not stat.S_ISDIR(mode)


def check_output(path: str | os.PathLike, option: str = "--out",
                 extensions: Sequence[str] | None = None, overwrite: bool = True,
                 inputs: Sequence[str | os.PathLike] = ()) -> Path:
    """``path`` as a :class:`Path` if a file can be written there, else a one-line
    :class:`UserError` naming ``option``: empty name, a directory, a missing parent, a
    wrong extension, one of the command's ``inputs`` (never, whatever ``overwrite``), an
    existing regular file with ``overwrite=False``, no permission. ``-`` (standard output)
    and an existing non-regular file (``/dev/stdout``, a pipe) are written to, not
    replaced: accepted without ``overwrite``.

    The parent directory is probed by creating (and removing) a temporary file in it.
    """
    text = os.fspath(path)
    if not text.strip():
        raise UserError(f"{option}: empty file name")
    p = Path(text)
    if extensions is not None:
        ext = p.suffix.lower()
        if ext not in extensions:
            kind = f"unknown file type {ext!r}" if ext else "no file extension"
            raise UserError(f"{option} {p}: {kind}; use one of {', '.join(extensions)}")
    if is_stdout(text):
        return Path(STDOUT)
    for source in inputs:
        if source is not None and same_file(p, source):
            raise UserError(f"{option} {p}: is an input of this command ({source}); "
                            "write the output to another file")
    if p.is_dir() or text.endswith(os.sep):
        raise UserError(f"{option} {text}: is a directory; give a file name")
    parent = p.parent
    if not parent.exists():
        raise UserError(f"{option} {p}: directory {parent} does not exist")
    if not parent.is_dir():
        raise UserError(f"{option} {p}: {parent} is not a directory")
    if _special(p):
        if not os.access(p, os.W_OK):
            raise UserError(f"{option} {p}: permission denied")
        return p
    if p.exists() and not overwrite:
        raise UserError(f"{option} {p}: file exists; not overwriting it (use --force)")
    if p.exists() and not os.access(p, os.W_OK):
        raise UserError(f"{option} {p}: permission denied (the file is read-only)")
    try:
        fd, probe = tempfile.mkstemp(dir=parent, prefix=".visloc-probe-")
    except OSError as exc:
        raise UserError(f"{option} {p}: cannot write in {parent}: "
                        f"{exc.strerror or exc}") from None
    os.close(fd)
    with suppress(OSError):
        os.unlink(probe)
    return p


@contextmanager
def atomic_path(path: str | os.PathLike, overwrite: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` (same extension) to write to; on success
    rename it onto ``path``, on any exception (``KeyboardInterrupt`` included) delete it.

    ``overwrite=False``: fail with :class:`FileExistsError` if ``path`` exists by then
    (the rename is then a hard link, which never replaces a file).
    The file gets the mode of the file it replaces, or the usual ``0o666 & ~umask``.
    """
    p = Path(path)
    if is_stdout(p):  # standard output: written whole once complete
        tmp = _loose_temporary(p)
        try:
            yield tmp
        except BaseException:
            with suppress(OSError):
                tmp.unlink()
            raise
        _copy_to(tmp, p)
        return
    if _special(p):  # /dev/stdout, a fifo: write in place
        _flush_stdout()
        yield p
        return
    tmp: Path | None = None
    try:
        tmp = _temporary(p)
        yield tmp
        _give_mode(tmp, p)
        if overwrite:
            os.replace(tmp, p)
        else:
            try:
                os.link(tmp, p)  # atomic and never replaces: FileExistsError if p exists
            except FileExistsError:
                raise
            except OSError:  # no hard links here (e.g. FAT): check, then rename
                if p.exists():
                    raise FileExistsError(p) from None
                os.replace(tmp, p)
            else:
                os.unlink(tmp)
        tmp = None
    finally:
        if tmp is not None:
            with suppress(OSError):
                os.unlink(tmp)


def write_bytes(path: str | os.PathLike, data: bytes, option: str | None = None,
                overwrite: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically (fsynced); errors as one-line ``UserError``s."""
    p = Path(path)
    where = f"{option} {p}" if option else str(p)
    try:
        with atomic_path(p, overwrite=overwrite) as tmp:
            with open(tmp, "wb") as f:
                f.write(data)
                f.flush()
                with suppress(OSError):
                    os.fsync(f.fileno())
    except FileExistsError:
        raise UserError(f"{where}: file exists; not overwriting it (use --force)") from None
    except IsADirectoryError:
        raise UserError(f"{where}: is a directory; give a file name") from None
    except OSError as exc:
        raise UserError(f"{where}: cannot write: {exc.strerror or exc}") from None
    return p


def write_text(path: str | os.PathLike, text: str, option: str | None = None,
               overwrite: bool = True) -> Path:
    """:func:`write_bytes` of ``text`` in UTF-8."""
    return write_bytes(path, text.encode("utf-8"), option=option, overwrite=overwrite)


@contextmanager
def staged() -> Iterator[Callable[[str | os.PathLike], Path]]:
    """Several outputs replaced together, or none: ``with staged() as stage:`` gives
    ``stage(path)``, a temporary path beside ``path`` to write to. When the block ends
    normally every temporary file is renamed onto its path, with Ctrl-C (SIGINT) held back
    until the renames are done; on any exception (``KeyboardInterrupt`` included) every
    temporary file is deleted and no output is touched. A rename that fails (a full disk, a
    vanished directory) deletes the temporary files not yet renamed and raises."""
    import signal
    import threading

    temps: list[tuple[Path, Path]] = []

    def stage(path: str | os.PathLike) -> Path:
        p = Path(path)
        tmp = _loose_temporary(p) if is_stdout(p) or _special(p) else _temporary(p)
        temps.append((tmp, p))
        return tmp

    try:
        yield stage
    except BaseException:
        for tmp, _ in temps:
            with suppress(OSError):
                tmp.unlink()
        raise
    block = (hasattr(signal, "pthread_sigmask")
             and threading.current_thread() is threading.main_thread())
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT}) if block else None
    try:
        for tmp, p in temps:
            if not tmp.exists():
                continue
            if is_stdout(p) or _special(p):
                _copy_to(tmp, p)
            else:
                _give_mode(tmp, p)
                os.replace(tmp, p)
    except BaseException:  # a rename failed: no temporary file is left behind
        for tmp, _ in temps:
            with suppress(OSError):
                tmp.unlink()
        raise
    finally:
        if block:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
