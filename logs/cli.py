"""The ``mars-logs`` command line: look at, replay, plot, export and recover flight logs.

Every command reads through :func:`logs.reader.open_log`, so each of them also works on a file
whose writer was killed (no summary: read by streaming). Bad input gets one sentence on stderr
and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path

from logs.reader import LogError, open_log, recover_log
from logs.topics import LINK_ENDS, NS_PER_S, NS_PER_USEC, log_time_ns, sim_time_s
from sim_bridge.common.speed_factor import parse_speed

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
PROG = "mars-logs"


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected seconds >= 0, got {text!r}")
    return value


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error in one sentence and exits with 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: {message} (see {PROG} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog=PROG,
        description="Inspect, replay, plot, export and recover mars-sitl MCAP flight logs.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    info = sub.add_parser("info", help="duration, channels, metadata, completeness")
    info.add_argument("file", type=Path)

    rep = sub.add_parser(
        "replay",
        help="re-send one link's frames to a GCS, paced by log time",
        description="Re-send the recorded frames of one link, paced by log time, so "
        "QGroundControl, MAVProxy or a pymavlink script watch the flight again.",
    )
    rep.add_argument("file", type=Path)
    rep.add_argument(
        "--to", required=True, metavar="URL", help="udpout:HOST:PORT, e.g. udpout:127.0.0.1:14550"
    )
    rep.add_argument(
        "--link",
        default="gcs",
        choices=[end for end in LINK_ENDS if end != "fcu"],
        help="which link's FCU frames to send (default gcs: /mavlink/raw/fcu_to_gcs)",
    )
    rep.add_argument(
        "--speed",
        type=parse_speed,
        default=1.0,
        metavar="K",
        help="log seconds per wall second (default 1); 'max' sends unpaced",
    )
    rep.add_argument(
        "--start", type=_seconds, default=None, metavar="S", help="begin at simulated second S"
    )
    rep.add_argument(
        "--progress", action="store_true", help="draw the progress bar even off a terminal"
    )

    plot = sub.add_parser(
        "plot",
        help="overview figure of the flight (PNG), and the estimate vs truth when logged",
    )
    plot.add_argument("file", type=Path)
    plot.add_argument("-o", "--output", type=Path, help="PNG path (default FILE with .png)")

    exp = sub.add_parser("export", help="write a .tlog or per-topic CSV files")
    exp.add_argument("file", type=Path)
    exp.add_argument("--format", required=True, choices=("tlog", "csv"))
    exp.add_argument(
        "--topics",
        nargs="+",
        metavar="TOPIC",
        help="topics to export (default: all raw channels for tlog, all JSON channels for csv)",
    )
    exp.add_argument(
        "-o", "--output", type=Path, help="tlog file or CSV directory (default next to FILE)"
    )

    rec = sub.add_parser("recover", help="rewrite a damaged log as a complete MCAP")
    rec.add_argument("file", type=Path)
    rec.add_argument("-o", "--output", type=Path, required=True)
    return parser


def _utc(log_time: int) -> str:
    stamp = datetime.fromtimestamp(log_time // NS_PER_USEC / 1e6, tz=UTC)
    return stamp.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def _span(start: int | None, end: int | None) -> str:
    if start is None or end is None:
        return "no messages"
    return (
        f"{(end - start) / NS_PER_S:.3f} s of log time "
        f"(sim {sim_time_s(start):.3f} .. {sim_time_s(end):.3f} s, "
        f"{_utc(start)} .. {_utc(end)})"
    )


def run_info(args: argparse.Namespace) -> int:
    log = open_log(args.file)
    print(f"file:      {log.path}")
    if log.complete:
        print("complete:  yes (summary and footer present)")
    else:
        where = f"; the read stopped at {log.stop_reason}" if log.stop_reason else ""
        print(
            f"complete:  no (no summary; recovered {log.message_count} messages by streaming "
            f"read{where})"
        )
    if log.bad_chunks:
        print(f"damaged:   {log.bad_chunks} chunk(s) skipped (bad CRC or compression)")
    print(f"messages:  {log.message_count}")
    print(f"duration:  {_span(log.start_log_time, log.end_log_time)}")
    duration = log.duration_s
    print(f"channels:  {len(log.channels)}")
    if log.channels:
        width = max(len(topic) for topic in log.channels)
        for topic, ch in sorted(log.channels.items()):
            rate = f"{ch.count / duration:9.2f} Hz" if duration > 0 else "        - Hz"
            schema = ch.schema_name or "(no schema)"
            print(f"  {topic:<{width}}  {ch.count:8d} msgs {rate}  {ch.message_encoding} {schema}")
            if ch.metadata:
                pairs = ", ".join(f"{k}={v}" for k, v in sorted(ch.metadata.items()))
                print(f"  {'':<{width}}    {pairs}")
    print(f"metadata:  {len(log.metadata)} record(s)")
    for name, values in log.metadata.items():
        print(f"  {name}:")
        for key, value in values.items():
            print(f"    {key} = {value}")
    print(f"attachments: {len(log.attachments)}")
    for att in log.attachments:
        print(f"  {att.name}  {att.media_type or '-'}  {len(att.data)} bytes")
    return EXIT_OK


def run_replay(args: argparse.Namespace) -> int:
    from logs.replay import link_topic, parse_url, progress_stream, replay

    destination = parse_url(args.to)
    log = open_log(args.file)
    topic = link_topic(args.link)
    if not destination.loopback:
        print(
            f"{PROG}: sending to {destination.host} ({destination.address[0]}), "
            "which is not this machine",
            file=sys.stderr,
        )
    if args.speed is None:
        print(
            f"{PROG}: unpaced replay: UDP has no flow control, so loopback may drop frames",
            file=sys.stderr,
        )
    start = None if args.start is None else log_time_ns(round(args.start * 1e6))
    result = replay(
        log,
        topic,
        destination.address,
        speed=args.speed,
        start_log_time=start,
        progress=progress_stream(args.progress),
    )
    host, port = destination.address
    speed = "max" if args.speed is None else f"{args.speed:g}x"
    print(
        f"sent {result.frames_sent} frames of {topic} to {host}:{port} in {result.wall_s:.3f} s "
        f"wall for {result.log_span_s:.3f} s of log time (effective speed "
        f"{result.effective_speed:.3f}x, requested {speed}, worst lateness "
        f"{result.max_lateness_s * 1e3:.1f} ms)"
    )
    if result.interrupted:
        print(f"{PROG}: replay interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK


def run_plot(args: argparse.Namespace) -> int:
    from logs.plot import plot_flight

    log = open_log(args.file)
    output = args.output or args.file.with_suffix(".png")
    result = plot_flight(log, output)
    print(f"wrote {result.path} ({', '.join(result.panels_with_data)})")
    if result.panels_without_data:
        print(f"panels without data: {', '.join(result.panels_without_data)}")
    if result.estimate_path is not None:
        print(f"wrote {result.estimate_path} (position estimate vs truth, ±2σ)")
    return EXIT_OK


def run_export(args: argparse.Namespace) -> int:
    from logs.export import export_csv, export_tlog

    log = open_log(args.file)
    if args.topics:
        log.check_topics(args.topics)
    if args.format == "tlog":
        output = args.output or args.file.with_suffix(".tlog")
        exported = export_tlog(log, output, args.topics)
        print(f"wrote {exported.rows} frames from {exported.topic} to {output}")
        return EXIT_OK
    directory = args.output or args.file.with_name(args.file.stem + "_csv")
    if directory.exists() and not directory.is_dir():
        raise LogError(f"{directory} exists and is not a directory")
    written = export_csv(log, directory, args.topics)
    for item in written:
        print(f"{item.topic}: {item.rows} rows -> {item.path}")
    print(f"wrote {len(written)} CSV file(s) to {directory}")
    return EXIT_OK


def run_recover(args: argparse.Namespace) -> int:
    started = time.monotonic()
    report = recover_log(args.file, args.output)
    state = "was complete" if report.source_complete else "was damaged"
    span = _span(report.start_log_time, report.end_log_time)
    print(
        f"recovered {report.messages} messages on {report.channels} channels, "
        f"{report.metadata} metadata record(s) and {report.attachments} attachment(s) "
        f"into {args.output} ({args.file} {state}; {span})"
    )
    if report.bad_chunks:
        print(f"skipped {report.bad_chunks} damaged chunk(s)")
    if report.stop_reason:
        print(f"the streaming read stopped at {report.stop_reason}")
    print(f"took {time.monotonic() - started:.2f} s")
    return EXIT_OK


COMMANDS = {
    "info": run_info,
    "replay": run_replay,
    "plot": run_plot,
    "export": run_export,
    "recover": run_recover,
}


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help, or a usage error already reported by argparse
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    try:
        return COMMANDS[args.command](args)
    except LogError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        return EXIT_OK
    except OSError as exc:  # an output path that cannot be written, a disk that is full
        where = f" ({exc.filename})" if exc.filename else ""
        print(f"{PROG}: {exc.strerror or exc}{where}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
