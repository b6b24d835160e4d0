"""STATUSTEXT longer than one message: 50-byte chunks sharing a non-zero id (§2.9).

Both processes send their sentences through :class:`StatusTexts`, so a refusal reason reaches
the ground station whole (pymavlink-based clients join chunks by ``id``, as MAVSDK does).
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2

STATUSTEXT_CHARS = 50  # STATUSTEXT.text is char[50]
MAX_CHUNKS = 4  # a sentence longer than 200 bytes is cut: the ground shows it in one line


class StatusTexts:
    """Builds the STATUSTEXT messages of one sender; chunk ids count 1..65535 per sender."""

    def __init__(self) -> None:
        self._chunk_id = 0

    def messages(self, severity: int, text: str) -> list[mavlink2.MAVLink_statustext_message]:
        raw = text.encode("utf-8")[: STATUSTEXT_CHARS * MAX_CHUNKS]
        if len(raw) <= STATUSTEXT_CHARS:
            return [mavlink2.MAVLink_statustext_message(severity, raw, 0, 0)]
        self._chunk_id = self._chunk_id % 65535 + 1
        return [
            mavlink2.MAVLink_statustext_message(
                severity, raw[start : start + STATUSTEXT_CHARS], self._chunk_id, seq
            )
            for seq, start in enumerate(range(0, len(raw), STATUSTEXT_CHARS))
        ]
