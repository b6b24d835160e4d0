"""Re-send the raw frames of one link, paced by log_time (mcap.md §5.2).

Frames go out of one UDP socket exactly as they were recorded, each at
``wall0 + (log_time - first_log_time) / speed``, so a GCS (QGroundControl, MAVProxy, a pymavlink
script) listening on the address watches the flight again. Unpaced sending overruns loopback
buffers and drops frames, so pacing is the default.
"""

from __future__ import annotations

import ipaddress
import socket
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TextIO

from logs.reader import LogError, LogFile, raw_frame_payload
from logs.topics import NS_PER_S, raw_topic

URL_SCHEMES = ("udpout", "udp")
PROGRESS_INTERVAL_S = 0.1  # redraw the bar at most 10 times per wall second
BAR_WIDTH = 30


@dataclass(frozen=True)
class Destination:
    host: str  # as the user wrote it
    address: tuple[str, int]  # resolved (ip, port)
    loopback: bool


def parse_url(url: str) -> Destination:
    """``udpout:HOST:PORT`` (or ``udp:HOST:PORT``) to a resolved UDP destination.

    The host must be written out; ``localhost`` and any loopback address are the usual case.
    Another host is accepted because the user named it, and :attr:`Destination.loopback`
    tells the caller to say so.
    """
    scheme, sep, rest = url.partition(":")
    if not sep or scheme not in URL_SCHEMES:
        raise LogError(f"the replay URL {url!r} must look like udpout:127.0.0.1:14550")
    host, sep, port_text = rest.rpartition(":")
    host = host.strip("[]")
    if not sep or not host:
        raise LogError(f"the replay URL {url!r} needs a host and a port (udpout:HOST:PORT)")
    try:
        port = int(port_text)
    except ValueError:
        raise LogError(f"the port in {url!r} is not a number") from None
    if not 0 < port < 65536:
        raise LogError(f"the port in {url!r} must be between 1 and 65535")
    try:
        infos = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
    except OSError:
        raise LogError(f"the host {host!r} in {url!r} does not resolve") from None
    ip = infos[0][4][0]
    return Destination(host, (ip, port), ipaddress.ip_address(ip).is_loopback)


def link_topic(link: str) -> str:
    """The raw channel a GCS on ``link`` received: the FCU's frames to it."""
    try:
        return raw_topic("fcu", link)
    except ValueError as exc:
        raise LogError(str(exc)) from None


class ProgressBar:
    """A one-line ``\\r`` progress bar over log time."""

    def __init__(self, stream: TextIO, start_ns: int, end_ns: int) -> None:
        self._stream = stream
        self._start_ns = start_ns
        self._span_ns = max(end_ns - start_ns, 1)
        self._last_draw = -1.0

    def update(self, log_time: int, frames: int, now: float, force: bool = False) -> None:
        if not force and now - self._last_draw < PROGRESS_INTERVAL_S:
            return
        self._last_draw = now
        fraction = min(max((log_time - self._start_ns) / self._span_ns, 0.0), 1.0)
        filled = round(fraction * BAR_WIDTH)
        bar = "#" * filled + "." * (BAR_WIDTH - filled)
        done_s = (log_time - self._start_ns) / NS_PER_S
        total_s = self._span_ns / NS_PER_S
        self._stream.write(
            f"\r[{bar}] {fraction * 100:5.1f}%  {done_s:7.2f}/{total_s:.2f} s  {frames} frames"
        )
        self._stream.flush()

    def close(self) -> None:
        self._stream.write("\n")
        self._stream.flush()


@dataclass(frozen=True)
class ReplayResult:
    frames_sent: int
    wall_s: float  # from the first to the last send
    log_span_s: float  # log time between the first and the last frame sent
    max_lateness_s: float  # worst delay of a send behind its paced instant
    interrupted: bool

    @property
    def effective_speed(self) -> float:
        return self.log_span_s / self.wall_s if self.wall_s > 0 else float("inf")


def replay(
    log: LogFile,
    topic: str,
    destination: tuple[str, int],
    speed: float | None = 1.0,
    start_log_time: int | None = None,
    progress: TextIO | None = None,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> ReplayResult:
    """Send every frame of ``topic`` from ``start_log_time`` on to ``destination``.

    ``speed`` is the log-time to wall-time ratio; ``None`` sends as fast as the loop runs.
    A KeyboardInterrupt ends the replay early with ``interrupted`` set.
    """
    if speed is not None and not speed > 0:
        raise LogError(f"the replay speed must be positive, got {speed}")
    info = log.channels.get(topic)
    if info is None or not info.is_raw:
        raw = ", ".join(log.raw_topics()) or "none"
        raise LogError(f"{log.path.name} has no raw-frame channel {topic} (raw channels: {raw})")
    end_ns = log.end_log_time if log.end_log_time is not None else 0
    if start_log_time is not None and start_log_time > end_ns:
        raise LogError(
            f"the start time lies after the end of {log.path.name} "
            f"({log.duration_s:.2f} s of log time)"
        )
    bar_start = start_log_time if start_log_time is not None else (log.start_log_time or 0)
    bar = ProgressBar(progress, bar_start, end_ns) if progress is not None else None
    sent = 0
    first_ns = last_ns = None
    wall0 = wall_last = 0.0
    max_late = 0.0
    interrupted = False
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            for message in log.iter_messages([topic], start_log_time=start_log_time):
                frame = raw_frame_payload(message.data)
                if first_ns is None:
                    first_ns = message.log_time
                    wall0 = clock()
                elif speed is not None:
                    due = wall0 + (message.log_time - first_ns) / NS_PER_S / speed
                    delay = due - clock()
                    if delay > 0:
                        sleep(delay)
                    else:
                        max_late = max(max_late, -delay)
                sock.sendto(frame, destination)
                wall_last = clock()
                last_ns = message.log_time
                sent += 1
                if bar is not None:
                    bar.update(message.log_time, sent, wall_last)
        except KeyboardInterrupt:
            interrupted = True
        except OSError as exc:
            raise LogError(f"sending to {destination[0]}:{destination[1]} failed ({exc})") from exc
        finally:
            if bar is not None:
                bar.update(last_ns if last_ns is not None else bar_start, sent, clock(), True)
                bar.close()
    if sent == 0:
        raise LogError(f"{log.path.name} has no frame on {topic} in the requested time range")
    return ReplayResult(
        frames_sent=sent,
        wall_s=wall_last - wall0,
        log_span_s=(last_ns - first_ns) / NS_PER_S,
        max_lateness_s=max_late,
        interrupted=interrupted,
    )


def progress_stream(requested: bool) -> TextIO | None:
    """stderr when it is a terminal or the bar was asked for, else None."""
    if requested or sys.stderr.isatty():
        return sys.stderr
    return None
