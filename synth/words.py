"""Counted nouns for messages: "1 agent", "2 agents", "1 entry", "3 entries"."""

from __future__ import annotations

_IRREGULAR = {"entry": "entries", "its": "their", "it": "them"}


def plural(k: int, noun: str, nouns: str | None = None) -> str:
    """``k`` and ``noun``, the noun in the plural unless ``k`` is 1 (``nouns`` when it is irregular)."""
    return f"{k} {noun}" if k == 1 else f"{k} {nouns or _IRREGULAR.get(noun, noun + 's')}"
