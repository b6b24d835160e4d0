"""The FCU's recorder: writes at once, and a failing write stops the log, not the flight.

The FCU writes a step's messages right after it has sent the step's answer, while the simulator
integrates the next step. A write that fails (a full disk, a file that became unwritable) must
not raise inside the control loop, nor fail again at every one of the next thousands of steps.
:class:`GuardedRecorder` takes the calls of a :class:`~logs.recorder.Recorder` and passes them
on; the first failure stops the writing: :attr:`GuardedRecorder.error` says why, that message
and every later one are counted in :attr:`GuardedRecorder.dropped`, and the caller reports it
once.

(Queueing the writes for the moments the FCU waits for its next step was measured too: with
the log on, the FCU is the busier process of the lockstep and has hardly any such moments, so
the queue and the polls between its batches cost about 25 us a step and bought nothing.)
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from logs.recorder import LogChannel, Recorder


class GuardedRecorder:
    """A :class:`Recorder` whose first failing write stops it instead of raising."""

    enabled = True

    def __init__(self, recorder: Recorder) -> None:
        self.recorder = recorder
        self.error: str | None = None  # why writing stopped (a full disk ...); then all drop
        self.dropped = 0  # messages not written because of that

    def _stop(self, exc: Exception) -> None:
        self.error = f"{type(exc).__name__}: {exc}"  # the flight goes on; the log says why

    def _guarded(self, call: Callable[..., Any], *args: Any) -> Any:
        if self.error is None:
            try:
                return call(*args)
            except Exception as exc:
                self._stop(exc)
        self.dropped += 1
        return None

    def _channel(self, open_channel: Callable[..., LogChannel], *args: Any) -> LogChannel:
        if self.error is None:
            try:
                return open_channel(*args)
            except Exception as exc:  # as a failed write
                self._stop(exc)
        return LogChannel(0)  # nothing is written to it any more

    # ---- the Recorder calls -----------------------------------------------------------

    def raw_channel(self, topic: str, link: Mapping[str, str]) -> LogChannel:
        return self._channel(self.recorder.raw_channel, topic, link)

    def json_channel(self, topic: str, schema_name: str, schema: Mapping[str, Any]) -> LogChannel:
        return self._channel(self.recorder.json_channel, topic, schema_name, schema)

    def write(
        self, channel: LogChannel, log_time: int, data: bytes, publish_time: int | None = None
    ) -> None:
        self._guarded(self.recorder.write, channel, log_time, data, publish_time)

    def write_raw(self, channel: LogChannel, log_time: int, frame: bytes) -> None:
        self._guarded(self.recorder.write_raw, channel, log_time, frame)

    # the lockstep steps' messages come in batches (write_many, write_raw_many)
    def write_many(self, log_time: int, messages: Sequence[tuple[LogChannel, bytes]]) -> None:
        self._many(self.recorder.write_many, log_time, messages)

    def write_raw_many(self, channel: LogChannel, log_time: int, frames: Sequence[bytes]) -> None:
        self._many(self.recorder.write_raw_many, channel, log_time, frames)

    def _many(self, call: Callable[..., None], *args: Any) -> None:
        """A ``write_*_many`` call: what it did not write when it failed is dropped."""
        batch = len(args[-1])
        if self.error is None:
            before = self.recorder.messages
            try:
                return call(*args)
            except Exception as exc:
                self._stop(exc)
            batch -= self.recorder.messages - before
        self.dropped += batch

    def raw(self, topic: str, frame: bytes, log_time: int, link: Mapping[str, str]) -> None:
        self._guarded(self.recorder.raw, topic, frame, log_time, link)

    def mavlink(self, msg: Any, log_time: int, publish_time: int | None = None) -> None:
        self._guarded(self.recorder.mavlink, msg, log_time, publish_time)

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
        self._guarded(
            self.recorder.json_bytes,
            topic,
            self.recorder.encode_json(obj),
            log_time,
            schema_name,
            schema,
            publish_time,
        )

    def maybe_flush(self, log_time: int) -> bool:
        return bool(self._guarded(self.recorder.maybe_flush, log_time))

    def attach(self, name: str, data: bytes, media_type: str, log_time: int) -> None:
        self._guarded(self.recorder.attach, name, data, media_type, log_time)

    def add_metadata(self, name: str, values: Mapping[str, str]) -> None:
        self._guarded(self.recorder.add_metadata, name, values)

    def flush(self, log_time: int | None = None) -> None:
        self._guarded(self.recorder.flush, log_time)

    def close(self) -> None:
        self.recorder.close()  # also after a failure: the file is closed, a summary tried

    def __getattr__(self, name: str) -> Any:
        return getattr(self.recorder, name)  # path, messages, flushes ... (read-only figures)
