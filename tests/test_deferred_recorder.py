"""The FCU's queued log writes lose nothing, keep the order, and stop cleanly on a failure."""

from __future__ import annotations

from pathlib import Path

from mcap.reader import make_reader

from logs.deferred_recorder import MAX_QUEUED, DeferredRecorder
from logs.recorder import Recorder
from logs.run_metadata import run_metadata

SCHEMA = {"title": "t", "type": "object"}


def _messages(path: Path) -> list[tuple[str, int, bytes]]:
    with path.open("rb") as f:
        return [(c.topic, m.log_time, m.data) for _, c, m in make_reader(f).iter_messages()]


def _write(recorder: Recorder | DeferredRecorder, drain: bool) -> None:
    for k in range(3 * MAX_QUEUED):  # past the queue's bound: it must write out, not grow
        obj = {"k": k, "values": [k, k + 1]}
        recorder.json("/a", obj, 1000 * k, schema_name="t", schema=SCHEMA)
        obj["k"] = -1  # the caller reuses its object: what was logged must not change
        recorder.raw("/mavlink/raw/sim_to_fcu", bytes([0xFD, k % 256]), 1000 * k, link={})
        if drain and k % 3 == 0:
            recorder.drain_some()  # type: ignore[union-attr]


def test_the_queue_writes_what_a_direct_recorder_writes(tmp_path: Path) -> None:
    meta = run_metadata({"recorded_by": "test"})
    direct = Recorder(tmp_path / "direct.mcap", metadata=meta)
    _write(direct, drain=False)
    direct.close()
    queued = DeferredRecorder(Recorder(tmp_path / "queued.mcap", metadata=meta))
    _write(queued, drain=True)
    assert queued.queued <= MAX_QUEUED
    queued.close()
    want, got = _messages(tmp_path / "direct.mcap"), _messages(tmp_path / "queued.mcap")
    assert len(got) == 2 * 3 * MAX_QUEUED
    assert got == want


def test_a_failing_write_stops_the_log_once_without_raising(tmp_path: Path) -> None:
    recorder = Recorder(tmp_path / "x.mcap", metadata=run_metadata({"recorded_by": "test"}))
    queued = DeferredRecorder(recorder)
    queued.json("/a", {"k": 1}, 1, schema_name="t", schema=SCHEMA)
    recorder.close()  # every later write now raises RecorderClosedError
    queued.json("/a", {"k": 2}, 2, schema_name="t", schema=SCHEMA)
    assert queued.drain_some() is False
    assert queued.error is not None and "closed" in queued.error
    queued.json("/a", {"k": 3}, 3, schema_name="t", schema=SCHEMA)
    assert queued.dropped == 3, queued.dropped  # the two queued and the one after
