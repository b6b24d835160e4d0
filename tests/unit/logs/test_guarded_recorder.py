"""The FCU's recorder writes what a plain recorder writes, and a failure stops it once."""

from __future__ import annotations

from pathlib import Path

from mcap.reader import make_reader

from logs.guarded_recorder import GuardedRecorder
from logs.recorder import LogRecorder, Recorder
from logs.run_metadata import run_metadata

SCHEMA = {"title": "t", "type": "object"}
META = run_metadata({"recorded_by": "test"})


def _messages(path: Path) -> list[tuple[str, int, int, bytes]]:
    with path.open("rb") as f:
        reader = make_reader(f)
        return [(c.topic, m.log_time, m.sequence, m.data) for _, c, m in reader.iter_messages()]


def _write(recorder: Recorder | GuardedRecorder, steps: int) -> None:
    """Every way in: by topic (json, raw), by channel handle (write, write_raw) and in
    batches (write_many, write_raw_many)."""
    channel = recorder.json_channel("/b", "t", SCHEMA)
    batch = [recorder.json_channel(topic, "t", SCHEMA) for topic in ("/c", "/d")]
    raw = recorder.raw_channel("/mavlink/raw/fcu_to_sim", {"link": "hil"})
    for k in range(steps):
        recorder.json(
            "/a", {"k": k, "values": [k, k + 1]}, 1000 * k, schema_name="t", schema=SCHEMA
        )
        recorder.raw("/mavlink/raw/sim_to_fcu", bytes([0xFD, k % 256]), 1000 * k, link={})
        recorder.write(channel, 1000 * k, b'{"k":%d}' % k)
        recorder.write_raw(raw, 1000 * k + 1, bytes([0xFD, 1, k % 256]))
        recorder.write_many(1000 * k + 2, [(c, b'{"c":%d}' % k) for c in batch])
        recorder.write_raw_many(raw, 1000 * k + 3, [bytes([0xFD, 2, k % 256]), b"\xfd\x03"])
        recorder.maybe_flush(1000 * k)


def test_it_writes_what_a_plain_recorder_writes(tmp_path: Path) -> None:
    plain = Recorder(tmp_path / "plain.mcap", metadata=META)
    _write(plain, 5000)
    plain.close()
    guarded = GuardedRecorder(Recorder(tmp_path / "guarded.mcap", metadata=META))
    _write(guarded, 5000)
    guarded.close()
    want, got = _messages(tmp_path / "plain.mcap"), _messages(tmp_path / "guarded.mcap")
    assert len(got) == 8 * 5000
    assert got == want  # topics, times, sequence numbers, bytes
    assert (guarded.error, guarded.dropped, guarded.messages) == (None, 0, 8 * 5000)


def test_a_failing_write_stops_the_log_once_without_raising(tmp_path: Path) -> None:
    recorder = Recorder(tmp_path / "x.mcap", metadata=META)
    guarded = GuardedRecorder(recorder)
    channel = guarded.json_channel("/a", "t", SCHEMA)
    guarded.write(channel, 1, b"{}")
    recorder.close()  # every later write now raises RecorderClosedError
    guarded.write(channel, 2, b"{}")
    assert guarded.error is not None and "closed" in guarded.error
    guarded.json("/a", {"k": 3}, 3, schema_name="t", schema=SCHEMA)
    guarded.write_raw(guarded.raw_channel("/mavlink/raw/x", {}), 4, b"\xfd")
    assert guarded.maybe_flush(5) is False
    assert guarded.dropped == 4, guarded.dropped  # the failed one and the three after it
    assert "closed" in guarded.error  # the first failure is the one kept
    guarded.close()  # closing after a failure does not raise either


def test_it_takes_every_call_of_a_recorder() -> None:
    protocol = {name for name in vars(LogRecorder) if not name.startswith("_")}
    assert protocol <= set(dir(GuardedRecorder)), protocol - set(dir(GuardedRecorder))


def test_a_batch_that_fails_part_way_drops_only_what_it_did_not_write(tmp_path: Path) -> None:
    recorder = Recorder(tmp_path / "x.mcap", metadata=META)
    guarded = GuardedRecorder(recorder)
    a, b, c = (guarded.json_channel(topic, "t", SCHEMA) for topic in ("/a", "/b", "/c"))
    # the second message is not bytes: the writer raises there, after writing the first
    guarded.write_many(7, [(a, b"{}"), (b, 12345), (c, b"{}")])  # type: ignore[list-item]
    assert guarded.error is not None and "TypeError" in guarded.error
    assert guarded.dropped == 2, guarded.dropped  # the failed message and the one after it
    guarded.write_raw_many(guarded.raw_channel("/mavlink/raw/x", {}), 8, [b"\xfd", b"\xfd"])
    assert guarded.dropped == 4, guarded.dropped  # a later batch drops whole
    guarded.close()
    assert [(topic, t) for topic, t, _, _ in _messages(tmp_path / "x.mcap")] == [("/a", 7)]
