"""Log writes queued on the hot path and done while the process would otherwise wait.

In lockstep the FCU has a few tens of microseconds between answering a step and receiving the
next one; writing a step's dozen MCAP messages (and now and then closing and compressing a
chunk) takes longer than that. :class:`DeferredRecorder` takes the same calls as a
:class:`~logs.recorder.Recorder`: the message is made final at once (a JSON object is
serialised then, a frame or a decoded message is immutable), and its write into the file is
queued. :meth:`DeferredRecorder.drain_some` writes a few queued messages; the FCU calls it
between its polls for the next frame. Nothing is lost or reordered: the queue is first in,
first out, it is written out completely whenever it grows past ``MAX_QUEUED`` messages, before
an attachment or metadata record, on :meth:`flush` and on :meth:`close`. A write that fails (a
full disk) stops the writing: :attr:`DeferredRecorder.error` says why, later messages are
counted as dropped, and the caller reports it once instead of failing at every step.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping
from typing import Any

from logs.recorder import Recorder

MAX_QUEUED = 4096  # messages: about 300 lockstep steps; beyond, the writer catches up at once
DRAIN_BATCH = 8  # messages per drain_some call: a few tens of microseconds


class DeferredRecorder:
    """A :class:`Recorder` whose message writes wait for :meth:`drain_some`."""

    enabled = True

    def __init__(self, recorder: Recorder) -> None:
        self.recorder = recorder
        self._queue: deque[tuple[Callable[..., Any], tuple[Any, ...]]] = deque()
        self.error: str | None = None  # why writing stopped (a full disk ...); then all drop
        self.dropped = 0  # messages not written because of that

    @property
    def queued(self) -> int:
        return len(self._queue)

    def _defer(self, write: Callable[..., Any], args: tuple[Any, ...]) -> None:
        if self.error is not None:
            self.dropped += 1
            return
        self._queue.append((write, args))
        if len(self._queue) > MAX_QUEUED:
            self.drain_all()

    def drain_some(self, batch: int = DRAIN_BATCH) -> bool:
        """Write up to ``batch`` queued messages; True if more are queued."""
        queue = self._queue
        for _ in range(min(batch, len(queue))):
            write, args = queue.popleft()
            try:
                write(*args)
            except Exception as exc:  # the flight goes on; the log says where it stopped
                self._stop(exc)
                break
        return bool(queue)

    def drain_all(self) -> None:
        while self.drain_some(MAX_QUEUED):
            pass

    def _stop(self, exc: Exception) -> None:
        self.error = f"{type(exc).__name__}: {exc}"
        self.dropped += 1 + len(self._queue)
        self._queue.clear()

    # ---- the Recorder calls -----------------------------------------------------------

    def raw(self, topic: str, frame: bytes, log_time: int, *, link: Mapping[str, str]) -> None:
        self._defer(self.recorder.raw, (topic, bytes(frame), log_time, link))

    def mavlink(self, msg: Any, log_time: int, *, publish_time: int | None = None) -> None:
        self._defer(self.recorder.mavlink, (msg, log_time, publish_time))

    def json(
        self,
        topic: str,
        obj: Mapping[str, Any],
        log_time: int,
        *,
        schema_name: str,
        schema: Mapping[str, Any],
        publish_time: int | None = None,
    ) -> None:
        data = self.recorder.encode_json(obj)  # now: the object may change after the call
        self._defer(
            self.recorder.json_bytes, (topic, data, log_time, schema_name, schema, publish_time)
        )

    def maybe_flush(self, log_time: int) -> bool:
        self._defer(self.recorder.maybe_flush, (log_time,))
        return False

    def attach(self, name: str, data: bytes, media_type: str, log_time: int) -> None:
        self.drain_all()
        self.recorder.attach(name, data, media_type, log_time)

    def add_metadata(self, name: str, values: Mapping[str, str]) -> None:
        self.drain_all()
        self.recorder.add_metadata(name, values)

    def flush(self, log_time: int | None = None) -> None:
        self.drain_all()
        self.recorder.flush(log_time)

    def close(self) -> None:
        self.drain_all()
        self.recorder.close()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.recorder, name)  # path, messages, flushes ... (read-only figures)
