"""The ``visloc`` command line: one sub-command per module in :data:`COMMAND_MODULES`.

Each command module defines ``register(subparsers)`` which adds its parser and sets
``func`` (called with the parsed ``argparse.Namespace``, returning an exit code).

Exit codes and messages, whatever the command:

- a :class:`visloc.errors.UserError` is printed as one line ``visloc CMD: error: ...``,
  exit code 2 (argparse's own usage errors too);
- Ctrl-C prints ``visloc CMD: interrupted``, exit code 130, at any moment: while the
  command modules are imported, inside a compiled kernel, while a worker pool runs;
- standard output closed early (``visloc envs | head -1``): quiet, exit code 141 (as a
  program killed by SIGPIPE); standard output failing otherwise (``> /dev/full``): one
  line, exit code 2;
- warnings from visloc (``visloc.*`` categories) are printed as ``visloc CMD: warning: ...``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
import warnings

from visloc._version import __version__
from visloc.errors import UserError

#: Modules that register sub-commands, in the order they appear in ``visloc --help``.
COMMAND_MODULES = [
    "visloc.cli.run",
    "visloc.cli.simulate",
    "visloc.cli.track",
    "visloc.cli.exportbag",
    "visloc.cli.checklog",
    "visloc.cli.importdata",
    "visloc.cli.calibrate",
    "visloc.cli.envs",
    "visloc.cli.table",
    "visloc.cli.minteam",
    "visloc.cli.plot",
    "visloc.cli.bench",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="visloc",
        description="Guaranteed multi-robot localization from visibility alone.",
    )
    parser.add_argument("--version", action="version", version=f"visloc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


class _OutputError(Exception):
    """Writing to standard output failed (``original``: the ``OSError``)."""

    def __init__(self, original: OSError):
        super().__init__(str(original))
        self.original = original


class _Stdout:
    """``sys.stdout`` during a command: write errors become :class:`_OutputError`, so that
    they are told apart from the command's own file errors."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except OSError as exc:
            raise _OutputError(exc) from None

    def flush(self) -> None:
        try:
            self._stream.flush()
        except OSError as exc:
            raise _OutputError(exc) from None

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


def is_interrupt(exc: BaseException | None) -> bool:
    """Is ``exc`` a Ctrl-C, possibly wrapped by the code it interrupted?

    Python's SIGINT handler raises ``KeyboardInterrupt`` at the next bytecode boundary.
    When that boundary is inside a call from compiled code back into Python (Numba's
    dispatcher typing its arguments, a C extension's callback), CPython reports it as
    ``SystemError: ... returned a result with an exception set`` with the
    ``KeyboardInterrupt`` as its cause; other wrappers chain it as the context. So an
    interrupt is recognised by walking the chain. (A handler that only sets a flag, checked
    between steps, would avoid the wrapping, but could not stop a long compilation or a
    blocking wait on a worker pool until that returns: we keep Python's handler.)
    """
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def _silence_stdout(stream) -> None:
    """Point the process's standard output at /dev/null, so the interpreter's final flush of
    what is left in the buffer cannot fail again (a broken pipe, a full device)."""
    if stream is not sys.__stdout__:
        return  # a replaced stream (a test's capture): leave the real one alone
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.__stdout__.fileno())
        os.close(devnull)
    except (OSError, AttributeError, ValueError):
        pass


def _say(line: str) -> None:
    try:
        print(line, file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass


def _show_warning(message, category, filename, lineno, file=None, line=None,
                  *, prog: str, fallback) -> None:
    if getattr(category, "__module__", "").startswith("visloc"):
        _say(f"{prog}: warning: {message}")
    else:
        fallback(message, category, filename, lineno, file, line)


def _unraisable(hook, seen: list[bool]):
    """``sys.unraisablehook`` during a command: a Ctrl-C that lands in a callback from C
    (LLVM calls back into Python while Numba compiles) cannot propagate and would be
    printed as "Exception ignored" and lost; send SIGINT again a moment later instead (from
    a timer thread: raised here, it would be lost the same way), so that it is delivered
    at the next ordinary line of Python. ``seen`` records it: the interrupted callback may
    make the code that called it fail first (Numba: "no compiled object yet"), and that
    failure is then reported as the interruption it is."""
    def resend() -> None:
        if not seen[1]:  # not reported yet (main sets it when it reports the interruption)
            os.kill(os.getpid(), signal.SIGINT)

    def unraisable(info) -> None:
        if isinstance(info.exc_value, KeyboardInterrupt):
            import threading

            seen[0] = True
            again = threading.Timer(0.05, resend)
            again.daemon = True
            again.start()
        elif not (seen[1] and _llvm_cleanup(info)):
            hook(info)
    return unraisable


def _in_llvm(frame) -> bool:
    """Is ``frame`` (or a caller) llvmlite's: Python called back from LLVM's C++ code?"""
    while frame is not None:
        if frame.f_globals.get("__name__", "").startswith("llvmlite"):
            return True
        frame = frame.f_back
    return False


def _sigint(signum, frame) -> None:
    """SIGINT during a command: Python's ``KeyboardInterrupt``, except inside a callback from
    LLVM (Numba compiling or loading a kernel), where an exception cannot propagate (it is
    "unraisable") and can leave LLVM's state half made: there the Ctrl-C is sent again 50 ms
    later, until it lands in ordinary Python."""
    if _in_llvm(frame):
        again = threading.Timer(0.05, _resend, args=(_REPORTED[0],))
        again.daemon = True
        again.start()
        return
    raise KeyboardInterrupt


#: The running command's "interruption reported" flag (a one-item list, new per command).
_REPORTED: list[list[bool]] = [[False]]


def _resend(reported: list[bool]) -> None:
    if not reported[0]:
        os.kill(os.getpid(), signal.SIGINT)


def _llvm_cleanup(info) -> bool:
    """An error in llvmlite's clean-up of an object an interrupted compilation left half
    made ("Exception ignored in ObjectRef.__del__"): a consequence of the Ctrl-C already
    reported, not a second problem."""
    obj = getattr(info, "object", None)
    return getattr(obj, "__module__", "").startswith("llvmlite")


def _after_interrupt(hook):
    """The unraisable hook left in place after an interrupted command: as ``hook``, quiet
    about the llvmlite clean-up errors the interruption causes later (garbage collection)."""
    def unraisable(info) -> None:
        if not _llvm_cleanup(info):
            hook(info)
    return unraisable


def entry() -> None:
    """The ``visloc`` script and ``python -m visloc``: :func:`main`, then exit with its code;
    once an interruption is reported (130) Ctrl-C is ignored: the process is exiting, and a
    late second one must not turn the exit into a kill."""
    try:
        code = main(exiting=True)
    except KeyboardInterrupt:  # after main's own handling (its last lines): say it, exit
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        _say("visloc: interrupted")
        code = 130
    if code == 130:
        # Exit now, without the interpreter's shutdown: a Ctrl-C caught inside a library's
        # own exec of Python code leaves CPython's "unhandled KeyboardInterrupt" flag set,
        # and a normal exit would then kill the process with SIGINT instead of exiting 130.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(130)
    sys.exit(code)


def main(argv: list[str] | None = None, *, exiting: bool = False) -> int:
    """Run the ``visloc`` command line with ``argv`` (default ``sys.argv[1:]``); return the
    exit code (see the module docstring). ``exiting``: the process exits after it (the
    script): an interruption leaves Ctrl-C ignored."""
    args = sys.argv[1:] if argv is None else argv
    first = next((a for a in args if not a.startswith("-")), None)
    prog = ["visloc" if first is None else f"visloc {first}"]  # refined once parsed
    stdout, unraisablehook = sys.stdout, sys.unraisablehook
    lost_interrupt = [False, False]  # a Ctrl-C lost in a C callback; the Ctrl-C reported
    _REPORTED[0] = reported = [False]
    ours = (threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is signal.default_int_handler)
    try:
        if ours:
            signal.signal(signal.SIGINT, _sigint)
        sys.stdout = _Stdout(stdout)
        sys.unraisablehook = _unraisable(unraisablehook, lost_interrupt)
        with warnings.catch_warnings():
            fallback = warnings.showwarning
            warnings.showwarning = (lambda *a, **k: _show_warning(
                *a, **k, prog=prog[0], fallback=fallback))
            code = _main(argv, prog)
            sys.stdout.flush()
        return code
    except BaseException as exc:
        if is_interrupt(exc) or (lost_interrupt[0] and not isinstance(exc, SystemExit)):
            # Ignore a second Ctrl-C while saying so; the previous handler comes back after.
            previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
            try:
                lost_interrupt[1] = reported[0] = True  # a Ctrl-C to re-send: not needed
                _say(f"{prog[0]}: interrupted")
            finally:
                if not exiting:  # (the process exits now: Ctrl-C stays ignored)
                    signal.signal(signal.SIGINT, previous)
            return 130
        if isinstance(exc, _OutputError) or isinstance(exc, BrokenPipeError):
            original = getattr(exc, "original", exc)
            _silence_stdout(stdout)
            if isinstance(original, BrokenPipeError):
                return 141
            _say(f"{prog[0]}: error: cannot write to standard output: "
                 f"{original.strerror or original}")
            return 2
        raise
    finally:
        if ours and signal.getsignal(signal.SIGINT) is _sigint:
            # The process exits next: a Ctrl-C now could only interrupt its exit (and one
            # after CPython's finalization reset the handler would kill it with SIGINT,
            # silently), so it is ignored from here on; otherwise the default comes back.
            signal.signal(signal.SIGINT, signal.SIG_IGN if exiting
                          else signal.default_int_handler)
        sys.stdout = stdout
        sys.unraisablehook = (_after_interrupt(unraisablehook) if lost_interrupt[1]
                              else unraisablehook)


def _main(argv: list[str] | None, prog: list[str]) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "command", None):
        prog[0] = f"visloc {args.command}"
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        _say(f"{prog[0]}: error: {exc}")
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
