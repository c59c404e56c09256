"""Small wording helpers for messages (``1 robot``, ``2 robots``)."""

from __future__ import annotations

__all__ = ["plural"]


def plural(n: int, noun: str, many: str | None = None) -> str:
    """``"1 robot"``, ``"0 robots"``, ``"3 robots"``; ``many`` for irregular plurals."""
    return f"{n} {noun if n == 1 else (many or noun + 's')}"
