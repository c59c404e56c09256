"""Input files the user names: read whole, or one clear :class:`~visloc.errors.UserError`."""

from __future__ import annotations

import os
from pathlib import Path

from visloc.errors import UserError

__all__ = ["read_user_text"]


def read_user_text(path: str | os.PathLike, expected: str) -> str:
    """The UTF-8 text of ``path``; a missing file, a directory (``expected``: what the file
    should be, e.g. ``"a bounds file (JSON)"``) or an unreadable one is a UserError naming
    the path."""
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise UserError(f"{p}: is a directory, expected {expected}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{p}: cannot read: {exc}") from None
