"""``--record FILE.mcap``: what the ground station sent and received, as an MCAP log.

Every frame crosses in both directions byte for byte on the raw channels
``/mavlink/raw/fcu_to_gcs`` and ``/mavlink/raw/gcs_to_fcu``, and every received message is
also decoded on ``/mavlink/<sys>/<comp>/<TYPE>``, with the same codecs as the FCU's own log
(:mod:`logs.recorder`), so ``mars-logs`` and Foxglove read it the same way. The ground station
has no simulated clock, so log_time is its wall clock (Unix ns), said so in the ``run`` record.
"""

from __future__ import annotations

import time
from pathlib import Path

from gcs.link import GcsError, GcsLink, Message
from logs.recorder import Recorder
from logs.run_metadata import run_metadata
from logs.topics import raw_topic

_RECEIVED = raw_topic("fcu", "gcs")
_SENT = raw_topic("gcs", "fcu")


class GcsRecording:
    """Records a link's traffic until :meth:`close`."""

    def __init__(self, link: GcsLink, path: Path) -> None:
        metadata = run_metadata({"recorded_by": "mars-gcs", "url": link.url})
        metadata["time_base"] = "log_time = ground-station wall clock, Unix epoch ns"
        metadata["log_epoch_ns"] = "0"
        try:
            self.recorder = Recorder(path, metadata=metadata)
        except OSError as exc:
            raise GcsError(f"cannot write the recording {path}: {exc.strerror or exc}") from None
        self.path = path
        self._link_meta = {"link": "gcs", "udp": link.url, "mavlink": "2", "dialect": "common"}
        self._link = link
        link.listeners.append(self._received)
        link.mav.set_send_callback(self._sent)

    def _received(self, msg: Message) -> None:
        now = time.time_ns()
        self.recorder.raw(_RECEIVED, bytes(msg.get_msgbuf()), now, link=self._link_meta)
        self.recorder.mavlink(msg, now)
        self.recorder.maybe_flush(now)

    def _sent(self, msg: Message) -> None:
        now = time.time_ns()
        self.recorder.raw(_SENT, bytes(msg.get_msgbuf()), now, link=self._link_meta)

    def close(self) -> None:
        if self._received in self._link.listeners:
            self._link.listeners.remove(self._received)
        self._link.mav.send_callback = None
        self.recorder.close()
