"""Export a log to a MAVLink telemetry log (``.tlog``) or to per-topic CSV files.

A tlog is a sequence of records, each an 8-byte big-endian Unix time in microseconds followed
by one MAVLink frame; pymavlink (``mavutil.mavlink_connection``, ``mavlogdump.py``),
MAVProxy, MAVExplorer and QGroundControl read it. log_time is already an absolute epoch
(logs/topics.py), so it becomes the tlog stamp directly.
"""

from __future__ import annotations

import csv
import struct
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from logs.reader import LogError, LogFile, decode_json, raw_frame_payload
from logs.topics import NS_PER_USEC, sim_time_s

TIME_COLUMNS = ("log_time_ns", "t_s")
RAW_COLUMNS = ("publish_time_ns", "length", "frame_hex")


@dataclass(frozen=True)
class TopicExport:
    topic: str
    path: Path
    rows: int


def _raw_topics(log: LogFile, topics: Sequence[str] | None) -> list[str]:
    if topics is None:
        chosen = log.raw_topics()
        if not chosen:
            raise LogError(f"{log.path.name} has no raw MAVLink channel to export as a tlog")
        return chosen
    log.check_topics(topics)
    for topic in topics:
        if not log.channels[topic].is_raw:
            raise LogError(f"{topic} is not a raw-frame channel, so it cannot go into a tlog")
    return list(topics)


def export_tlog(log: LogFile, output: Path, topics: Sequence[str] | None = None) -> TopicExport:
    """Write the frames of ``topics`` (default: every raw channel, merged in log order)."""
    chosen = _raw_topics(log, topics)
    rows = 0
    with output.open("wb") as out:
        for message in log.iter_messages(chosen):
            frame = raw_frame_payload(message.data)
            out.write(struct.pack(">Q", message.log_time // NS_PER_USEC) + frame)
            rows += 1
    return TopicExport(", ".join(chosen), output, rows)


def flatten(value: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """``{"a": {"b": [1, 2]}}`` -> ``("a.b[0]", 1), ("a.b[1]", 2)``."""
    if isinstance(value, dict):
        for key, item in value.items():
            yield from flatten(item, f"{prefix}.{key}" if prefix else str(key))
    elif isinstance(value, list):
        if not value:
            yield prefix, ""
        for index, item in enumerate(value):
            yield from flatten(item, f"{prefix}[{index}]")
    else:
        yield prefix or "value", value


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def csv_file_name(topic: str) -> str:
    """``/fcu/ctrl/xy`` -> ``fcu.ctrl.xy.csv``."""
    return (topic.strip("/").replace("/", ".") or "root") + ".csv"


def _json_rows(log: LogFile, topic: str) -> Iterator[tuple[int, dict[str, Any]]]:
    for message in log.iter_messages([topic]):
        yield message.log_time, dict(flatten(decode_json(message.data)))


def export_csv(
    log: LogFile, directory: Path, topics: Sequence[str] | None = None
) -> list[TopicExport]:
    """One CSV per topic in ``directory``: log time, sim seconds, then the flattened fields
    (arrays as ``name[i]``); a field left out of a message (a NaN) is an empty cell. Raw
    channels, if asked for, give the frame as hex.

    Each topic is read twice, once for its column set (fields may appear late) and once to
    write, which keeps memory flat on long flights.
    """
    if topics is None:
        chosen = log.json_topics()
        if not chosen:
            raise LogError(f"{log.path.name} has no JSON channel to export as CSV")
    else:
        log.check_topics(topics)
        chosen = list(topics)
    for topic in chosen:
        info = log.channels[topic]
        if not (info.is_json or info.is_raw):
            raise LogError(f"{topic} is {info.message_encoding}, which CSV export cannot decode")
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for topic in chosen:
        path = directory / csv_file_name(topic)
        if log.channels[topic].is_raw:
            rows = _write_raw_csv(log, topic, path)
        else:
            rows = _write_json_csv(log, topic, path)
        written.append(TopicExport(topic, path, rows))
    return written


def _write_json_csv(log: LogFile, topic: str, path: Path) -> int:
    columns: dict[str, None] = {}
    for _t, row in _json_rows(log, topic):
        for name in row:
            columns.setdefault(name, None)
    rows = 0
    with path.open("w", newline="") as out:
        writer = csv.writer(out)
        writer.writerow([*TIME_COLUMNS, *columns])
        for t, row in _json_rows(log, topic):
            cells = [_cell(row.get(name)) for name in columns]
            writer.writerow([t, _sim_seconds(t), *cells])
            rows += 1
    return rows


def _write_raw_csv(log: LogFile, topic: str, path: Path) -> int:
    rows = 0
    with path.open("w", newline="") as out:
        writer = csv.writer(out)
        writer.writerow([*TIME_COLUMNS, *RAW_COLUMNS])
        for message in log.iter_messages([topic]):
            frame = raw_frame_payload(message.data)
            t = message.log_time
            writer.writerow([t, _sim_seconds(t), message.publish_time, len(frame), frame.hex()])
            rows += 1
    return rows


def _sim_seconds(log_time: int) -> str:
    return f"{sim_time_s(log_time):.9f}"


def total_rows(exports: Iterable[TopicExport]) -> int:
    return sum(e.rows for e in exports)


__all__ = [
    "TopicExport",
    "csv_file_name",
    "export_csv",
    "export_tlog",
    "flatten",
    "total_rows",
]
