"""`mars-logs` as a user runs it: info, replay, plot, export and recover on fixture logs.

Fixture logs come from test_logs_reader.write_flight_log (mcap Writer, logs/topics.py layout).
"""

from __future__ import annotations

import csv
import socket
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2
from test_flight_report import write_estimated_flight
from test_logs_reader import (
    FCU_TO_GCS,
    GCS_TO_FCU,
    MISSION_JSON,
    RUN_METADATA,
    TOPIC_REF,
    FlightLog,
    truncate_mid_chunk,
    write_flight_log,
)

from logs.cli import main
from logs.reader import LogError, open_log
from logs.replay import link_topic, parse_url
from logs.topics import LOG_EPOCH_NS, METADATA_RUN, NS_PER_S, TOPIC_TRUTH

REPO = Path(__file__).resolve().parents[3]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SUBPROCESS_TIMEOUT_S = 60
RECEIVE_IDLE_TIMEOUT_S = 3.0  # the listener gives up this long after the last datagram
FRAME_BOUND = 100_000  # no fixture sends more datagrams than this
SPEED_TOLERANCE = 0.05  # the issue: "at the requested speed within 5 %"


@pytest.fixture
def flight(tmp_path: Path) -> FlightLog:
    return write_flight_log(tmp_path / "flight.mcap", duration_s=2.0, chunk_size=8 * 1024)


@pytest.fixture
def cut_flight(flight: FlightLog, tmp_path: Path) -> tuple[Path, int]:
    """The fixture flight cut in the middle of its third chunk, as a SIGKILL leaves it."""
    path = tmp_path / "killed.mcap"
    return path, truncate_mid_chunk(flight.path, path, chunk=2)


def mars_logs(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "logs.cli", *args],
        capture_output=True,
        text=True,
        timeout=SUBPROCESS_TIMEOUT_S,
        check=False,
        cwd=REPO,
    )


def test_console_script_is_declared() -> None:
    """pyproject.toml binds `mars-logs` to main() (the installed metadata follows on the
    next `pip install -e .`)."""
    project = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert project["project"]["scripts"]["mars-logs"] == "logs.cli:main"


# --- info -----------------------------------------------------------------------------------


def test_info_on_a_complete_log(flight: FlightLog, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(flight.path)]) == 0
    out = capsys.readouterr().out
    assert "complete:  yes" in out
    assert "2.000 s of log time" in out
    assert f"{FCU_TO_GCS}" in out and f"{flight.counts[FCU_TO_GCS]:8d} msgs" in out
    assert "50.50 Hz" in out  # 101 truth messages over 2 s
    assert "controller = feso" in out and "mission.json" in out


def test_info_on_a_killed_log_says_incomplete(
    cut_flight: tuple[Path, int], capsys: pytest.CaptureFixture[str]
) -> None:
    path, expected = cut_flight
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"complete:  no (no summary; recovered {expected} messages by streaming read" in out


@pytest.mark.parametrize(
    ("content", "sentence"),
    [
        (None, "does not exist"),
        (b"", "is empty"),
        (b"not a log at all\n", "is not an MCAP file"),
        (b"\x89MCAP0\r\n", "truncated before its first complete chunk"),
    ],
    ids=["missing", "empty", "text", "magic-only"],
)
def test_bad_input_is_one_sentence_and_exit_2(
    tmp_path: Path, content: bytes | None, sentence: str
) -> None:
    """Through a real process: exit code 2, one line on stderr, never a traceback."""
    path = tmp_path / "input.mcap"
    if content is not None:
        path.write_bytes(content)
    result = mars_logs("info", str(path))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and sentence in lines[0], result.stderr


def test_usage_errors_exit_2(flight: FlightLog, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["export", str(flight.path), "--format", "xls"]) == 2
    assert main(["replay", str(flight.path), "--to", "udpout:127.0.0.1:1", "--speed", "0"]) == 2
    assert main([]) == 2
    assert "Traceback" not in capsys.readouterr().err


# --- recover --------------------------------------------------------------------------------


def test_recover_rewrites_a_killed_log_as_complete(
    cut_flight: tuple[Path, int], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, expected = cut_flight
    out = tmp_path / "recovered.mcap"
    assert main(["recover", str(path), "-o", str(out)]) == 0
    assert f"recovered {expected} messages" in capsys.readouterr().out
    recovered = open_log(out)
    damaged = open_log(path)
    assert recovered.complete
    assert recovered.message_count == expected
    assert recovered.metadata == {METADATA_RUN: RUN_METADATA}
    assert [(a.name, a.data) for a in recovered.attachments] == [("mission.json", MISSION_JSON)]
    assert {t: (c.count, c.schema_name, c.metadata) for t, c in recovered.channels.items()} == {
        t: (c.count, c.schema_name, c.metadata) for t, c in damaged.channels.items()
    }
    assert list(recovered.iter_messages()) == list(damaged.iter_messages())


def test_recover_of_garbage_is_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 5)
    assert main(["recover", str(bad), "-o", str(tmp_path / "out.mcap")]) == 2
    assert "nothing recovered" in capsys.readouterr().err
    assert not (tmp_path / "out.mcap").exists()


# --- export ---------------------------------------------------------------------------------


def read_tlog(path: Path) -> list[tuple[str, float, bytes]]:
    """(type, timestamp, frame) of every message, as mavlogdump reads a tlog."""
    connection = mavutil.mavlink_connection(str(path), dialect="common")
    messages = []
    try:
        for _ in range(100_000):  # bound: the fixture holds a few hundred frames
            msg = connection.recv_match()
            if msg is None:
                break
            messages.append((msg.get_type(), msg._timestamp, bytes(msg.get_msgbuf())))
    finally:
        connection.close()
    return messages


@pytest.mark.parametrize("killed", [False, True], ids=["complete", "killed"])
def test_export_tlog_reads_back_with_pymavlink(
    flight: FlightLog, cut_flight: tuple[Path, int], tmp_path: Path, killed: bool
) -> None:
    source = cut_flight[0] if killed else flight.path
    tlog = tmp_path / "flight.tlog"
    assert main(["export", str(source), "--format", "tlog", "-o", str(tlog)]) == 0
    expected = sorted(
        (t, topic == GCS_TO_FCU, frame)
        for topic in (FCU_TO_GCS, GCS_TO_FCU)
        for t, frame in flight.frames[topic]
    )
    parser = mavlink2.MAVLink(None)
    expected_rows = [(parser.decode(bytearray(f)).get_type(), t / 1e9, f) for t, _, f in expected]
    rows = read_tlog(tlog)
    if killed:
        assert 0 < len(rows) < len(expected_rows)
        expected_rows = expected_rows[: len(rows)]
    assert [r[0] for r in rows] == [e[0] for e in expected_rows]
    assert [r[2] for r in rows] == [e[2] for e in expected_rows]
    assert [r[1] for r in rows] == pytest.approx([e[1] for e in expected_rows], abs=1e-6)
    assert {r[0] for r in rows} >= {"HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED"}


def test_export_tlog_of_one_link(flight: FlightLog, tmp_path: Path) -> None:
    tlog = tmp_path / "gcs.tlog"
    args = ["export", str(flight.path), "--format", "tlog", "--topics", GCS_TO_FCU, "-o", str(tlog)]
    assert main(args) == 0
    rows = read_tlog(tlog)
    assert [r[2] for r in rows] == [f for _, f in flight.frames[GCS_TO_FCU]]


def test_export_csv_flattens_arrays(flight: FlightLog, tmp_path: Path) -> None:
    out = tmp_path / "csv"
    topics = [TOPIC_TRUTH, TOPIC_REF]
    assert (
        main(["export", str(flight.path), "--format", "csv", "--topics", *topics, "-o", str(out)])
        == 0
    )
    with (out / "sim.truth.state.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == flight.counts[TOPIC_TRUTH]
    assert {"log_time_ns", "t_s", "pos_enu_m[0]", "pos_enu_m[2]", "rotor_commands[3]"} <= set(
        rows[0]
    )
    assert int(rows[0]["log_time_ns"]) == LOG_EPOCH_NS
    assert float(rows[-1]["t_s"]) == pytest.approx(2.0)
    assert (out / "fcu.ctrl.ref.csv").exists()
    assert sorted(p.name for p in out.iterdir()) == ["fcu.ctrl.ref.csv", "sim.truth.state.csv"]


@pytest.mark.parametrize("fmt", ["tlog", "csv"])
def test_export_unknown_topic_is_exit_2(
    flight: FlightLog, tmp_path: Path, fmt: str, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["export", str(flight.path), "--format", fmt, "--topics", "/nope"]
    assert main([*args, "-o", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "has no topic '/nope'" in err and len(err.strip().splitlines()) == 1


def test_export_tlog_of_a_json_topic_is_exit_2(
    flight: FlightLog, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["export", str(flight.path), "--format", "tlog", "--topics", TOPIC_TRUTH]
    assert main([*args, "-o", str(tmp_path / "x.tlog")]) == 2
    assert "not a raw-frame channel" in capsys.readouterr().err


# --- plot -----------------------------------------------------------------------------------


def test_plot_writes_a_png(flight: FlightLog, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plot", str(flight.path)]) == 0
    png = flight.path.with_suffix(".png")
    data = png.read_bytes()
    assert data.startswith(PNG_SIGNATURE)
    assert len(data) > 10_000
    assert "panels without data" not in capsys.readouterr().out


def png_size(data: bytes) -> tuple[int, int]:
    """(width, height) from a PNG's IHDR chunk, which follows the signature."""
    assert data.startswith(PNG_SIGNATURE) and data[12:16] == b"IHDR"
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def test_plot_draws_the_estimate_against_the_truth(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Given a log with the estimator's state, plot writes the estimate figure beside the
    overview and names it; a log without it (the fixture flight) gets none."""
    flight = write_estimated_flight(tmp_path / "est.mcap")
    out = tmp_path / "overview.png"
    assert main(["plot", str(flight.path), "-o", str(out)]) == 0
    estimate = tmp_path / "overview_estimate.png"
    assert f"wrote {estimate} (position estimate vs truth" in capsys.readouterr().out
    data = estimate.read_bytes()
    # 14 x 10 inches at the plot's 110 dpi: the three axes, each with its error panel
    assert png_size(data) == (1540, 1100)
    # drawn, not empty: measured, a blank canvas of that size is 9 kB, its six empty axes
    # 31 kB, and this figure 157 kB; 60 kB is twice the empty axes
    assert len(data) > 60_000
    assert png_size(out.read_bytes()) == (1540, 1320)  # the overview, 14 x 12 inches
    fixture = write_flight_log(tmp_path / "plain.mcap", duration_s=0.5)
    assert main(["plot", str(fixture.path)]) == 0
    assert "position estimate" not in capsys.readouterr().out
    assert not (tmp_path / "plain_estimate.png").exists()


def test_plot_of_a_killed_log_and_of_partial_data(
    cut_flight: tuple[Path, int], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "killed.png"
    assert main(["plot", str(cut_flight[0]), "-o", str(out)]) == 0
    assert out.read_bytes().startswith(PNG_SIGNATURE)
    # a log with raw frames only has none of the plotted topics
    raw_only = write_flight_log(tmp_path / "raw.mcap", duration_s=0.5, with_json=False)
    capsys.readouterr()
    assert main(["plot", str(raw_only.path), "-o", str(tmp_path / "raw.png")]) == 2
    assert "none of the topics a flight plot needs" in capsys.readouterr().err


# --- replay ---------------------------------------------------------------------------------


class Listener:
    """A UDP socket on a free loopback port that keeps every datagram with its arrival time."""

    def __init__(self, expected: int = FRAME_BOUND) -> None:
        self.expected = expected  # stop once this many datagrams arrived
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(RECEIVE_IDLE_TIMEOUT_S)
        self.port = self.sock.getsockname()[1]
        self.received: list[tuple[float, bytes]] = []
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while len(self.received) < self.expected:
            try:
                data, _ = self.sock.recvfrom(65535)
            except TimeoutError:
                return
            self.received.append((time.monotonic(), data))

    def __enter__(self) -> Listener:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._thread.join(timeout=RECEIVE_IDLE_TIMEOUT_S + 5)
        self.sock.close()

    @property
    def frames(self) -> list[bytes]:
        return [data for _, data in self.received]

    @property
    def span_s(self) -> float:
        return self.received[-1][0] - self.received[0][0]


def test_replay_reproduces_the_gcs_link_byte_for_byte_at_speed(
    flight: FlightLog, capsys: pytest.CaptureFixture[str]
) -> None:
    """Given 2 s of log time replayed at 2x, the listener gets every FCU->GCS frame, in order
    and unchanged, over 1 s of wall time within 5 %."""
    expected = [frame for _, frame in flight.frames[FCU_TO_GCS]]
    span_log_s = (flight.frames[FCU_TO_GCS][-1][0] - flight.frames[FCU_TO_GCS][0][0]) / NS_PER_S
    assert span_log_s == pytest.approx(2.0)
    with Listener(len(expected)) as listener:
        url = f"udpout:127.0.0.1:{listener.port}"
        assert main(["replay", str(flight.path), "--to", url, "--speed", "2"]) == 0
    assert listener.frames == expected
    wall_s = listener.span_s
    assert abs(wall_s - span_log_s / 2) <= SPEED_TOLERANCE * span_log_s / 2, (
        f"wall {wall_s:.3f} s for {span_log_s:.3f} s of log at 2x"
    )
    out = capsys.readouterr().out
    assert f"sent {len(expected)} frames of {FCU_TO_GCS}" in out


def test_replay_from_a_start_time_of_a_killed_log(
    flight: FlightLog, cut_flight: tuple[Path, int]
) -> None:
    """--start seeks; a killed file replays whatever its complete chunks hold."""
    start = LOG_EPOCH_NS + int(1.5 * NS_PER_S)
    later = [f for t, f in flight.frames[FCU_TO_GCS] if t >= start]
    with Listener(len(later)) as listener:
        url = f"udp:localhost:{listener.port}"
        assert (
            main(["replay", str(flight.path), "--to", url, "--speed", "20", "--start", "1.5"]) == 0
        )
    assert listener.frames == later
    readable = open_log(cut_flight[0]).channels[FCU_TO_GCS].count
    with Listener(readable) as listener:
        url = f"udpout:127.0.0.1:{listener.port}"
        assert main(["replay", str(cut_flight[0]), "--to", url, "--speed", "20"]) == 0
    assert 0 < readable < len(flight.frames[FCU_TO_GCS])
    assert listener.frames == [f for _, f in flight.frames[FCU_TO_GCS][:readable]]


def test_replay_decodes_in_a_pymavlink_listener(flight: FlightLog) -> None:
    """A pymavlink udpin connection, as a GCS script would open it, sees the messages."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="common")
    try:
        sender = threading.Thread(
            target=main,
            args=(
                ["replay", str(flight.path), "--to", f"udpout:127.0.0.1:{port}", "--speed", "10"],
            ),
            daemon=True,
        )
        sender.start()
        types = []
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and len(types) < len(flight.frames[FCU_TO_GCS]):
            msg = gcs.recv_match(blocking=True, timeout=1)
            if msg is not None:
                types.append(msg.get_type())
        sender.join(timeout=10)
    finally:
        gcs.close()
    assert types.count("HEARTBEAT") == 3 and "ATTITUDE" in types
    assert len(types) == len(flight.frames[FCU_TO_GCS])


@pytest.mark.parametrize(
    ("url", "loopback"),
    [("udpout:127.0.0.1:14550", True), ("udp:localhost:14551", True), ("udpout:127.0.0.2:1", True)],
)
def test_parse_url(url: str, loopback: bool) -> None:
    destination = parse_url(url)
    assert destination.loopback is loopback
    assert destination.address[1] == int(url.rsplit(":", 1)[1])


@pytest.mark.parametrize(
    "url", ["tcp:127.0.0.1:5760", "udpout:127.0.0.1", "udpout::14550", "udpout:127.0.0.1:99999"]
)
def test_parse_url_rejects(url: str) -> None:
    with pytest.raises(LogError):
        parse_url(url)


def test_link_topics() -> None:
    assert link_topic("gcs") == FCU_TO_GCS
    assert link_topic("api") == "/mavlink/raw/fcu_to_api"


def test_replay_of_a_missing_link_is_exit_2(
    flight: FlightLog, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["replay", str(flight.path), "--to", "udpout:127.0.0.1:9", "--link", "api"]
    assert main(args) == 2
    assert "no raw-frame channel /mavlink/raw/fcu_to_api" in capsys.readouterr().err


def test_unpaced_replay_warns_and_draws_progress(
    flight: FlightLog, capsys: pytest.CaptureFixture[str]
) -> None:
    """'max' is allowed with a warning; --progress draws the bar off a terminal too."""
    with Listener(len(flight.frames[FCU_TO_GCS])) as listener:
        url = f"udpout:127.0.0.1:{listener.port}"
        assert main(["replay", str(flight.path), "--to", url, "--speed", "max", "--progress"]) == 0
    captured = capsys.readouterr()
    assert "loopback may drop frames" in captured.err
    assert "\r[" in captured.err and "100.0%" in captured.err
    assert f"sent {len(flight.frames[FCU_TO_GCS])} frames" in captured.out
    assert listener.received  # how many survive unpaced is up to the kernel


def test_replay_start_after_the_end_is_exit_2(
    flight: FlightLog, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["replay", str(flight.path), "--to", "udpout:127.0.0.1:9", "--start", "30"]
    assert main(args) == 2
    assert "start time lies after the end" in capsys.readouterr().err
