"""Reading the ground station's small text files (mission and ``.params`` files) from disk.

One edge for every loader: the file is read as bytes up to a size limit, then decoded as UTF-8
(a leading byte-order mark is dropped, as editors on Windows write one). Each problem becomes
one sentence naming the file, raised as the caller's own error type.
"""

from __future__ import annotations

from pathlib import Path


def read_small_text(path: str | Path, *, max_bytes: int, error: type[Exception]) -> str:
    """The text of the file at ``path``; ``error(sentence)`` if it cannot be read, holds more
    than ``max_bytes`` bytes or is not UTF-8."""
    name = str(path)
    try:
        with open(path, "rb") as stream:
            data = stream.read(max_bytes + 1)  # one byte more tells "too large" from "full"
    except OSError as exc:
        raise error(f"{name} cannot be read: {exc.strerror or exc}") from None
    if len(data) > max_bytes:
        raise error(f"{name} is larger than {max_bytes} bytes")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"{name} is not UTF-8 text (byte {exc.start} is invalid)") from None
