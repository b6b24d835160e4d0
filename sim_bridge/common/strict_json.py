"""The one JSON object hook the project's file loaders share: a doubled key is an error.

``json`` silently keeps the last of two equal keys; in a hand-edited profile, trajectory or
mission that is almost always a mistake, so every loader refuses it and names the key.
"""

from __future__ import annotations

from typing import Any


class DuplicateKeyError(ValueError):
    """A JSON object has the same key twice; ``key`` names it."""

    def __init__(self, key: str) -> None:
        super().__init__(f"key {key!r} appears twice in one JSON object")
        self.key = key


def unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """``object_pairs_hook`` for :func:`json.loads` that raises :class:`DuplicateKeyError`."""
    obj: dict[str, Any] = {}
    for key, value in pairs:
        if key in obj:
            raise DuplicateKeyError(key)
        obj[key] = value
    return obj
