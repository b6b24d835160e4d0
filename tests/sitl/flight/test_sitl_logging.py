"""The SITL's MCAP log on real runs: topics and rates, byte-exact raw frames, schemas,
determinism, durability (SIGTERM, SIGKILL + recover) and replay into a pymavlink listener.

One logged flight (a short mission at ``--speed max``) is shared by the read-only checks; the
kill and determinism tests fly their own.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import jsonschema
import orjson
import pytest
from mcap.reader import make_reader
from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import GroundStation, Sitl, mission_item, running_sitl, start_sitl

from fcu.estimation.ekf_params import EkfParams
from logs.raw_frame import decode_raw_frame
from logs.topics import LOG_EPOCH_NS, NS_PER_S

RATE_HZ = 400


def short_mission() -> list[dict[str, float]]:
    return [
        mission_item(0, mavlink2.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 2.0),
        mission_item(1, mavlink2.MAV_CMD_NAV_WAYPOINT, 3.0, 0.0, 2.0, param2=0.5),
        mission_item(2, mavlink2.MAV_CMD_NAV_LAND, 3.0, 0.0, 0.0),
    ]


def fly(sitl: Sitl, *, capture: bool = False) -> GroundStation:
    """Upload the short mission, MISSION_START (arms), wait until disarmed after landing."""
    gcs = GroundStation(sitl)
    gcs.capture_frames = capture
    gcs.wait_heartbeat()
    gcs.wait_armable()
    assert gcs.upload_mission(short_mission()) == mavlink2.MAV_MISSION_ACCEPTED
    assert gcs.command(mavlink2.MAV_CMD_MISSION_START, 0, 2).result == 0
    gcs.wait("HEARTBEAT", lambda m: not m.base_mode & 128, timeout_s=90.0, what="disarmed")
    return gcs


def read_all(path: Path) -> tuple[dict[str, list], dict[str, dict[str, str]], list, dict]:
    """Messages per topic (log_time, data), metadata, attachments, schemas per topic."""
    by_topic: dict[str, list[tuple[int, bytes]]] = {}
    schemas: dict[str, tuple[str, bytes, str]] = {}
    with path.open("rb") as stream:
        reader = make_reader(stream)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            by_topic.setdefault(channel.topic, []).append((message.log_time, message.data))
            if schema is not None:
                schemas[channel.topic] = (schema.name, schema.data, channel.message_encoding)
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = [a.name for a in reader.iter_attachments()]
    return by_topic, metadata, attachments, schemas


@pytest.fixture(scope="module")
def logged_flight(tmp_path_factory: pytest.TempPathFactory):
    log_dir = tmp_path_factory.mktemp("logged")
    with running_sitl(log_dir=log_dir, gusts="S2_moderate", seed=3) as sitl:
        gcs = fly(sitl, capture=True)
        frames = list(gcs.frames)
        gcs.close()
    assert sitl.process.returncode == 0, sitl.errors
    return sitl.log_path, frames


def test_every_topic_is_present_at_its_rate(logged_flight) -> None:
    path, _ = logged_flight
    by_topic, metadata, attachments, _ = read_all(path)
    truth = by_topic["/sim/truth/state"]
    flight_s = (truth[-1][0] - truth[0][0]) / NS_PER_S
    assert flight_s > 10.0, flight_s  # the short mission takes ~20 s of simulated time
    steps = len(truth)
    # lockstep topics: one message per simulator step (+-1 for the first and last step)
    assert abs(steps - flight_s * RATE_HZ) <= 2, (steps, flight_s)
    for topic in ("/sim/env/gust", "/mavlink/raw/fcu_to_sim"):
        assert abs(len(by_topic[topic]) - steps) <= 2, (topic, len(by_topic[topic]), steps)
    # the simulator sends four frames per step: truth, odometry, ground truth, IMU (its 1 Hz
    # wall-clock heartbeats and STATUSTEXTs come on top, as many as the run took wall seconds)
    lockstep_ids = {
        mavlink2.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY,
        mavlink2.MAVLINK_MSG_ID_ODOMETRY,
        mavlink2.MAVLINK_MSG_ID_HIL_STATE_QUATERNION,
        mavlink2.MAVLINK_MSG_ID_HIL_SENSOR,
    }
    sim_frames = [decode_raw_frame(d) for _, d in by_topic["/mavlink/raw/sim_to_fcu"]]
    lockstep = [f for f in sim_frames if int.from_bytes(f[7:10], "little") in lockstep_ids]
    # the visual odometry's ODOMETRY (30 Hz above 1 m) shares the message id: its fixes are
    # also decoded, on their own channel, and so counted apart; so is the 50 Hz rangefinder
    vio = [t for t in by_topic if t.startswith("/mavlink/") and t.endswith("/25/ODOMETRY")]
    fixes = sum(len(by_topic[t]) for t in vio)
    assert fixes > 0, sorted(by_topic)
    assert abs(len(lockstep) - fixes - 4 * steps) <= 8, (len(lockstep), fixes, steps)
    rng = [t for t in by_topic if t.endswith("/25/DISTANCE_SENSOR")]
    assert rng and abs(len(by_topic[rng[0]]) - steps / 8) <= 4, (rng, steps)
    raw_rng = [f for f in sim_frames if int.from_bytes(f[7:10], "little") == 132]
    assert len(raw_rng) == len(by_topic[rng[0]])  # every raw frame decoded once
    # controller internals at the control rate while a reference exists (armed, flying):
    # at (nearly) every step from the first reference to the last, for the 10 s or more the
    # short mission flies. The time on the ground before MISSION_START is not counted: it is
    # however many steps the lockstep ran while the ground station uploaded the mission.
    refs = by_topic["/fcu/ctrl/ref"]
    flying = len(refs)
    ref_span_steps = round((refs[-1][0] - refs[0][0]) / NS_PER_S * RATE_HZ) + 1
    assert flying >= 10.0 * RATE_HZ, flying
    assert flying >= 0.95 * ref_span_steps, (flying, ref_span_steps)
    for topic in (
        "/fcu/ctrl/xy",
        "/fcu/ctrl/z",
        "/fcu/ctrl/yaw",
        "/fcu/feso/x",
        "/fcu/feso/y",
        "/fcu/feso/z",
        "/fcu/feso/yaw",
    ):
        assert len(by_topic[topic]) == flying, (topic, len(by_topic[topic]), flying)
    # Foxglove views at 50 Hz of simulated time; /tf carries truth, estimate and the static map
    # (the estimate's pose from the estimator's first estimate on: it levels for EKF2_ALIGN_T
    # on the pad first, and there is no estimate before)
    estimated_s = flight_s - EkfParams().align_time_s
    for topic, span_s in (("/viz/pose_truth", flight_s), ("/viz/pose_est", estimated_s)):
        assert abs(len(by_topic[topic]) - span_s * 50) <= 3, (topic, len(by_topic[topic]))
    assert abs(len(by_topic["/tf"]) - (flight_s + estimated_s) * 50) <= 6
    # the estimator's own topics: its state at every step from its first estimate on, and
    # the innovations of every fused (or rejected) rangefinder and odometry sample
    assert abs(len(by_topic["/fcu/est/state"]) - estimated_s * RATE_HZ) <= 8
    assert by_topic["/fcu/est/innovations"]
    # the GCS link both ways, decoded messages of both ends, events, modes, log, clock
    assert by_topic["/mavlink/raw/fcu_to_gcs"] and by_topic["/mavlink/raw/gcs_to_fcu"]
    assert "/mavlink/255/190/MISSION_ITEM_INT" in by_topic
    assert "/mavlink/1/1/ATTITUDE" in by_topic and "/mavlink/1/25/HEARTBEAT" in by_topic
    events = [orjson.loads(d) for _, d in by_topic["/fcu/events"]]
    assert [e["seq"] for e in events if e["kind"] == "item_reached"] == [0, 1, 2]
    modes = [orjson.loads(d)["mode"] for _, d in by_topic["/fcu/mode"]]
    assert "AUTO.MISSION" in modes
    assert any(b"landed" in d for _, d in by_topic["/log"])  # a STATUSTEXT
    assert any(b"flight log" in d and b'"name":"fcu"' in d for _, d in by_topic["/log"])
    assert by_topic["/sim/clock"]
    run = metadata["run"]
    assert run["seed"] == "3" and run["controller"] == "feso" and run["rate_hz"] == "400"
    assert int(run["log_epoch_ns"]) == LOG_EPOCH_NS and len(run["config_hash"]) == 64
    assert run["git_revision"] and run["version"]
    assert {"gust_profile.json", "parameters.params", "mission-1.json"} <= set(attachments)


def test_raw_frames_equal_what_the_gcs_socket_received(logged_flight) -> None:
    path, received = logged_flight
    by_topic, _, _, schemas = read_all(path)
    logged = [decode_raw_frame(data) for _, data in by_topic["/mavlink/raw/fcu_to_gcs"]]
    assert schemas["/mavlink/raw/fcu_to_gcs"][0] == "mavmcap.RawFrame"
    assert len(received) > 100
    # the GCS starts listening a little after the FCU starts sending: what it received is a
    # contiguous, byte-for-byte equal run of the logged frames
    start = logged.index(received[0])
    assert logged[start : start + len(received)] == received


def test_json_channels_validate_against_their_schemas(logged_flight) -> None:
    path, _ = logged_flight
    by_topic, _, _, schemas = read_all(path)
    checked = 0
    for topic, (name, data, encoding) in schemas.items():
        if encoding != "json":
            continue
        validator = jsonschema.Draft202012Validator(orjson.loads(data))
        messages = by_topic[topic]
        # every message of low-rate channels, an even sample of the 400 Hz ones
        stride = max(1, len(messages) // 200)
        for _, payload in messages[::stride]:
            errors = list(validator.iter_errors(orjson.loads(payload)))
            assert not errors, f"{topic} ({name}): {errors[0].message}"
            checked += 1
    assert checked > 1000


def _flight_payloads(path: Path, topic: str) -> list[dict]:
    """The topic's records from lift-off (flight clock > 0), without the absolute stamps."""
    by_topic, _, _, _ = read_all(path)
    records = [orjson.loads(d) for _, d in by_topic[topic]]
    for record in records:
        record.pop("time_usec", None)
        record.pop("step", None)
    return [r for r in records if r.get("t_s", 0.0) > 0.0]


def _flying_truth_rows(csv: Path) -> list[str]:
    """The simulator's --truth-csv rows from lift-off (t_s > 0), minus the wall-clock column."""
    rows = csv.read_text().splitlines()[1:]
    return [r.split(",", 2)[2] for r in rows if float(r.split(",")[2]) > 0.0]


def test_same_seed_same_truth_and_controller_messages(tmp_path: Path) -> None:
    """Two --speed max runs of one mission in gusts, MISSION_START arming and starting in one
    command (PX4), so the flight clocks of both processes start at the same step: the same
    ground truth in the simulator's --truth-csv and the same truth, gust and controller
    messages in the log, from lift-off through touchdown."""
    paths, truths = [], []
    for run in range(2):
        log_dir = tmp_path / f"run{run}"
        csv = tmp_path / f"truth{run}.csv"
        extra = (f"--truth-csv={csv}",)
        with running_sitl(log_dir=log_dir, gusts="S2_moderate", seed=11, extra=extra) as sitl:
            fly(sitl).close()
        paths.append(sitl.log_path)
        truths.append(_flying_truth_rows(csv))
    a, b = truths
    n = min(len(a), len(b))
    mismatch = next((k for k in range(n) if a[k] != b[k]), None)
    assert mismatch is None, (
        f"truth CSVs differ at flight step {mismatch}: {a[mismatch]} / {b[mismatch]}"
    )
    heights = [float(row.split(",")[3]) for row in a[:n]]
    climbed = next(k for k, z in enumerate(heights) if z > 1.0)
    assert any(z == 0.0 for z in heights[climbed:]), "the compared CSV part ends before touchdown"
    # The runs differ only in how long they sat after touchdown before being stopped (wall
    # clock), so each topic is compared over the common part, which must reach the touchdown.
    truth = [_flight_payloads(p, "/sim/truth/state") for p in paths]
    common = truth[0][: min(map(len, truth))]
    climbed = next(k for k, r in enumerate(common) if r["pos_enu_m"][2] > 1.0)
    landed = next(k for k in range(climbed, len(common)) if common[k]["pos_enu_m"][2] == 0.0)
    touchdown_s = common[landed]["t_s"]
    for topic in ("/sim/truth/state", "/sim/env/gust", "/fcu/ctrl/xy", "/fcu/feso/x"):
        first, second = (_flight_payloads(p, topic) for p in paths)
        assert len(first) > 4000, (topic, len(first))
        n = min(len(first), len(second))
        # the first differing message, not the lists (pytest's diff of 40 000 dicts takes
        # minutes)
        mismatch = next((k for k in range(n) if first[k] != second[k]), None)
        assert mismatch is None, (topic, mismatch, first[mismatch], second[mismatch])
        # the controller records stop at touchdown + disarm, within a second of it
        assert first[n - 1]["t_s"] >= touchdown_s - 1.0, (topic, first[n - 1]["t_s"])


def test_sigterm_leaves_a_complete_file(tmp_path: Path) -> None:
    sitl = start_sitl(log_dir=tmp_path, speed="1")
    time.sleep(2.0)
    assert sitl.stop() == 0
    with sitl.log_path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.statistics.message_count > 0


def test_sigkill_loses_at_most_the_last_1_5_s(tmp_path: Path) -> None:
    sitl = start_sitl(log_dir=tmp_path, speed="max", gusts="S2_moderate")
    gcs = GroundStation(sitl)
    try:
        gcs.wait_heartbeat()
        gcs.wait_armable()
        assert gcs.upload_mission(short_mission()) == mavlink2.MAV_MISSION_ACCEPTED
        assert gcs.command(mavlink2.MAV_CMD_MISSION_START, 0, 2).result == 0
        # fly ~5 s of simulated time, then kill the FCU (the process writing the log)
        last = gcs.wait(
            "ATTITUDE", lambda m: m.time_boot_ms > 5000, timeout_s=30.0, what="5 s flown"
        )
        fcu = subprocess.run(
            ["pgrep", "-f", "--", f"-m fcu --sysid=.*--sim-port={sitl.ports.sim}"],
            capture_output=True,
            text=True,
        )
        pids = [int(p) for p in fcu.stdout.split()]
        assert len(pids) == 1, f"expected the one FCU child, found {pids}"
        last = gcs.wait("ATTITUDE", timeout_s=2.0, what="the last attitude before the kill")
        os.kill(pids[0], signal.SIGKILL)
        killed_at_ms = last.time_boot_ms
    finally:
        gcs.close()
        sitl.stop()
    recovered = tmp_path / "recovered.mcap"
    done = subprocess.run(
        [sys.executable, "-m", "logs.cli", "recover", str(sitl.log_path), "-o", str(recovered)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    by_topic, _, _, _ = read_all(recovered)
    last_truth_s = (by_topic["/sim/truth/state"][-1][0] - LOG_EPOCH_NS) / NS_PER_S
    lost_s = killed_at_ms / 1000.0 - last_truth_s
    assert lost_s <= 1.5, f"recovered up to {last_truth_s:.2f} s, killed at >= {killed_at_ms} ms"


def test_replay_reproduces_the_gcs_link_at_the_requested_speed(logged_flight) -> None:
    path, _ = logged_flight
    by_topic, _, _, _ = read_all(path)
    logged = by_topic["/mavlink/raw/fcu_to_gcs"]
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    # room for seconds of replay: a test process descheduled on a loaded machine must not
    # lose datagrams to a full socket buffer (that would be the test's loss, not replay's)
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    listener.bind(("127.0.0.1", 0))
    listener.settimeout(0.5)
    port = listener.getsockname()[1]
    start_s = 2.0
    first_kept = next(i for i, (t, _) in enumerate(logged) if t >= logged[0][0] + start_s * 1e9)
    expected = [decode_raw_frame(d) for _, d in logged[first_kept:]]
    span_s = (logged[-1][0] - logged[first_kept][0]) / NS_PER_S
    speed = 4.0
    replay = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "logs.cli",
            "replay",
            str(path),
            "--to",
            f"udpout:127.0.0.1:{port}",
            "--speed",
            f"{speed:g}",
            "--start",
            f"{(logged[0][0] - LOG_EPOCH_NS) / NS_PER_S + start_s:.6f}",
        ],
        stderr=subprocess.PIPE,
        text=True,
    )
    got: list[bytes] = []
    stamps: list[float] = []
    deadline = time.monotonic() + span_s / speed + 20.0
    while len(got) < len(expected) and time.monotonic() < deadline:
        try:
            data, _ = listener.recvfrom(65535)
        except TimeoutError:
            if replay.poll() is not None:
                break
            continue
        got.append(data)
        stamps.append(time.monotonic())
    replay.wait(20)
    listener.close()
    assert replay.returncode == 0, replay.stderr.read() if replay.stderr else ""
    assert got == expected  # in order, byte for byte
    wall = stamps[-1] - stamps[0]
    assert math.isclose(wall, span_s / speed, rel_tol=0.05), (wall, span_s / speed)
