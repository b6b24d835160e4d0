"""``mars-sitl fly`` as users run it beside other runs and stop it: two flights started together
in one folder keep their own logs and reports; SIGTERM and Ctrl-C stop it with the SITL
children gone and the log complete; a damaged log gets one sentence, never a traceback.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from mcap.reader import SeekingReader
from sitl_harness import HOP_PLAN, SitlPorts, children_of

from logs.reader import open_log
from sim_bridge.wire.ports import free_udp_ports

# Two hop flights (~20 s of flight each, ~30 s with take-off and landing) at max speed share
# the 2 cores: each runs at about half its usual 8-10x real time, so about 10 s of wall time;
# 180 s is the bound a machine four times slower still meets with room.
FLY_TIMEOUT_S = 180.0
# SIGTERM to exit: the FCU closes its log (a few hundred ms), each child gets STOP_TIMEOUT_S
# (5 s) before SIGKILL; 30 s bounds a slow machine.
STOP_TIMEOUT_S = 30.0
AIRBORNE_TIMEOUT_S = 60.0  # start-up ~1 s, take-off ~2 s of sim time at --speed 1


def fly_command(tmp: Path, name: str, *extra: str) -> list[str]:
    ports = SitlPorts.free()
    plan = tmp / "hop.plan"
    if not plan.exists():
        plan.write_text(json.dumps(HOP_PLAN))
    return [
        sys.executable,
        "-m",
        "sitl.cli",
        "fly",
        str(plan),
        *extra,
        f"--log-dir={tmp / 'runs'}",
        f"--report={tmp / (name + '.json')}",
        f"--sim-port={ports.sim}",
        f"--gcs-bind-port={ports.gcs_bind}",
        f"--api-bind-port={ports.api_bind}",
        f"--gcs-port={ports.gcs_remote}",
        f"--api-port={ports.api_remote}",
    ]


def announced_log(stdout: str) -> Path:
    for line in stdout.splitlines():
        if line.startswith("  log ") and line.split()[-1].endswith(".mcap"):
            return Path(line.split()[-1])
    raise AssertionError(f"fly printed no log path: {stdout[:600]!r}")


@dataclass(frozen=True)
class Done:
    returncode: int
    stdout: str
    stderr: str
    report: dict


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Done]]:
    """Two flights of the same mission and seed, started together into one log folder."""
    tmp = tmp_path_factory.mktemp("together")
    names = ("first", "second")
    procs = [
        subprocess.Popen(
            fly_command(tmp, name), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        for name in names
    ]
    done = []
    for name, proc in zip(names, procs):
        try:
            out, err = proc.communicate(timeout=FLY_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            for each in procs:
                each.kill()
            raise AssertionError(f"the {name} fly did not end in {FLY_TIMEOUT_S:g} s") from None
        report_path = tmp / f"{name}.json"
        report = json.loads(report_path.read_text()) if report_path.exists() else {}
        done.append(Done(proc.returncode, out, err, report))
    return tmp, done


@pytest.mark.slow
def test_two_runs_started_together_in_one_folder_keep_their_own_logs(
    two_runs: tuple[Path, list[Done]],
) -> None:
    tmp, runs = two_runs
    for run in runs:
        assert run.returncode == 0, f"exit {run.returncode}: {run.stderr[-2000:]}"
        assert "Traceback" not in run.stderr, run.stderr
    logs = [announced_log(run.stdout) for run in runs]
    assert logs[0] != logs[1], f"both runs were given the log {logs[0]}"
    assert sorted(p.name for p in (tmp / "runs").glob("*.mcap")) == sorted(p.name for p in logs)
    for run, path in zip(runs, logs):
        log = open_log(path)
        assert log.complete, f"{path.name} has no summary"
        assert run.report["log_path"] == str(path), run.report["log_path"]
        assert run.report["mission_items_reached"] == run.report["mission_items_total"] == 3
        assert run.report["landed"] is True


@pytest.mark.slow
def test_two_runs_of_one_seed_report_the_same_flight(two_runs: tuple[Path, list[Done]]) -> None:
    """The lockstep makes a flight a function of its seed: two runs that shared the machine
    (and so were timed differently) flew the same steps, so their reports, each computed from
    its own log, agree to the bit. Had one log held the other's messages they would not."""
    _, (first, second) = two_runs
    figures = ("rmse_m", "rmse_xy_m", "rmse_z_m", "max_error_m", "steps", "sim_time_s")
    for key in figures:
        assert first.report[key] == second.report[key], (
            f"{key}: {first.report[key]} vs {second.report[key]}"
        )


class LineReader:
    """A child's stdout read on a thread, so waits for a line can time out."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.lines: list[str] = []
        self._seen = threading.Condition()
        self._thread = threading.Thread(target=self._pump, args=(proc,), daemon=True)
        self._thread.start()

    def _pump(self, proc: subprocess.Popen[str]) -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            with self._seen:
                self.lines.append(line.rstrip("\n"))
                self._seen.notify_all()

    def wait_for(self, text: str, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        with self._seen:
            while not any(text in line for line in self.lines):
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(
                        f"no line with {text!r} within {timeout_s:g} s; got {self.lines[-15:]}"
                    )
                self._seen.wait(left)


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    status = Path(f"/proc/{pid}/stat").read_text()
    return status.rsplit(")", 1)[1].split()[0] == "Z"  # a zombie has exited


@dataclass
class StoppedFly:
    returncode: int
    stderr: str
    log: Path
    children: list[int] = field(default_factory=list)


def stop_in_flight(tmp: Path, sig: signal.Signals) -> StoppedFly:
    """A paced fly of the hop, signalled (the fly process alone) once airborne."""
    proc = subprocess.Popen(
        fly_command(tmp, sig.name, "--speed=1"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        reader = LineReader(proc)
        reader.wait_for("airborne", AIRBORNE_TIMEOUT_S)
        children = sorted(children_of(proc.pid).values())  # the simulator and the FCU
        proc.send_signal(sig)
        try:
            _, err = proc.communicate(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"fly still ran {STOP_TIMEOUT_S:g} s after {sig.name}") from None
    finally:
        if proc.poll() is None:
            for child in Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split():
                os.kill(int(child), signal.SIGKILL)
            proc.kill()
            proc.wait(STOP_TIMEOUT_S)
    return StoppedFly(proc.returncode, err, announced_log("\n".join(reader.lines)), children)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("sig", "code", "said"),
    [(signal.SIGTERM, 143, "stopped by SIGTERM"), (signal.SIGINT, 130, "stopped by Ctrl-C")],
    ids=["SIGTERM", "SIGINT"],
)
def test_a_signal_stops_fly_with_its_children_gone_and_the_log_complete(
    tmp_path: Path, sig: signal.Signals, code: int, said: str
) -> None:
    stopped = stop_in_flight(tmp_path, sig)
    assert stopped.returncode == code, f"exit {stopped.returncode}: {stopped.stderr[-1500:]}"
    assert "Traceback" not in stopped.stderr, stopped.stderr
    assert f"{said}; the log is complete" in stopped.stderr, stopped.stderr
    assert len(stopped.children) == 2, f"fly had children {stopped.children} (simulator, FCU)"
    alive = [pid for pid in stopped.children if not gone(pid)]
    assert not alive, f"SITL children {alive} outlived fly"
    assert open_log(stopped.log).complete, f"{stopped.log.name} has no summary"


def damage_a_chunk(source: Path, target: Path) -> None:
    """A copy of ``source`` with 64 bytes in the middle of its middle chunk's compressed
    records zeroed: the summary stays intact, that chunk no longer decompresses (or fails its
    CRC)."""
    with source.open("rb") as stream:
        summary = SeekingReader(stream).get_summary()
    assert summary is not None and summary.chunk_indexes, f"{source.name} has no chunk index"
    chunk = summary.chunk_indexes[len(summary.chunk_indexes) // 2]
    # the chunk record: opcode and length (9 bytes), then its header fields (start and end
    # time, uncompressed size and CRC: 28 bytes, the compression string, the records' length)
    records_at = chunk.chunk_start_offset + 9 + 28 + 4 + len(chunk.compression) + 8
    middle = records_at + chunk.compressed_size // 2
    data = bytearray(source.read_bytes())
    data[middle : middle + 64] = bytes(64)
    target.write_bytes(bytes(data))


@pytest.mark.slow
@pytest.mark.parametrize(
    "command",
    [
        ["info"],
        ["plot", "-o", "{tmp}/plot.png"],
        ["export", "--format", "csv", "-o", "{tmp}/csv"],
        ["export", "--format", "tlog", "-o", "{tmp}/out.tlog"],
        ["replay", "--to", "udpout:127.0.0.1:{port}", "--speed", "100"],
        ["recover", "-o", "{tmp}/recovered.mcap"],
    ],
    ids=lambda c: f"export-{c[2]}" if c[0] == "export" else c[0],
)
def test_mars_logs_on_a_damaged_log_says_one_sentence(
    two_runs: tuple[Path, list[Done]], tmp_path: Path, command: list[str]
) -> None:
    """A damaged chunk is skipped or named, never a traceback; 0 where the command could
    still do its job on what is readable, 2 where it names the damage."""
    damaged = tmp_path / "damaged.mcap"
    damage_a_chunk(announced_log(two_runs[1][0].stdout), damaged)
    (port,) = free_udp_ports(1)  # nothing listens there: the frames go nowhere
    args = [part.format(tmp=tmp_path, port=port) for part in command]
    done = subprocess.run(
        [sys.executable, "-m", "logs.cli", args[0], str(damaged), *args[1:]],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert "Traceback" not in done.stderr, done.stderr
    assert done.returncode in (0, 2), f"exit {done.returncode}: {done.stderr}"
    if done.returncode == 2:
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and "damaged" in lines[0], done.stderr


@pytest.mark.slow
def test_the_fly_report_of_a_damaged_log_is_one_sentence(
    two_runs: tuple[Path, list[Done]], tmp_path: Path
) -> None:
    from gcs.fly import FlightOutcome
    from sitl.fly_report import fly_report

    damaged = tmp_path / "damaged.mcap"
    damage_a_chunk(announced_log(two_runs[1][0].stdout), damaged)
    outcome = FlightOutcome(3, 3, (0, 1, 2), True, True, 10.0, None, (), None)
    report = fly_report(
        controller="feso",
        seed=0,
        gusts="calm",
        rate_hz=400.0,
        log_path=damaged,
        outcome=outcome,
        wall_time_s=1.0,
    )
    assert "damaged" in report["log_error"], report
