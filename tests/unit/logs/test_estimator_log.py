"""The estimator's topics of the flight log: written by FlightLog, read back with mcap's reader.

``/fcu/est/state`` at the control step's log_time, ``/fcu/est/innovations`` at each
innovation's own fusion time, and the ``base_frd_est`` pose, which follows the nav solution
the controller flies on until the estimator's state is logged and the estimate from then on.
"""

from __future__ import annotations

import itertools
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import jsonschema
import orjson
import pytest
from mcap.reader import make_reader

from fcu.control.control_types import ControlOutput, ModelInputs
from fcu.control.loop import LoopOutput
from fcu.estimation.estimator import Estimate
from fcu.estimation.measurements import Innovation
from fcu.guidance.reference import FlatReference
from fcu.telemetry import log_records as rec
from fcu.telemetry.flight_log import TF_PERIOD_USEC, FlightLog
from logs import foxglove_schemas as fox
from logs.recorder import Recorder
from logs.topics import (
    TOPIC_EST_INNOVATIONS,
    TOPIC_EST_STATE,
    TOPIC_POSE_EST,
    TOPIC_TF,
    log_time_ns,
)
from sim_bridge.common.frames import enu_to_ned
from sim_bridge.common.state import VehicleState
from sim_bridge.plant.actuators import ActuatorCommands

DT_USEC = 2500  # 400 Hz


def read(path: Path) -> dict[str, list[tuple[int, dict[str, Any]]]]:
    """topic -> [(log_time, record)] in log-time order, with the official reader."""
    found: dict[str, list[tuple[int, dict[str, Any]]]] = defaultdict(list)
    with path.open("rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages(log_time_order=True):
            found[channel.topic].append((message.log_time, orjson.loads(message.data)))
    return found


def estimate(time_usec: int, pos_enu_m: tuple[float, float, float]) -> Estimate:
    state = VehicleState(
        time_usec * 1e-6, pos_enu_m, (0.1, -0.2, 0.3), (0.01, -0.02, 1.2), (0,) * 3
    )
    return Estimate(time_usec, state, (0.02, 0.03, 0.01), (0.05, 0.06, 0.04), True, "")


@pytest.fixture
def flight_log(tmp_path: Path):
    log = FlightLog(Recorder(tmp_path / "est.mcap", metadata={}), udp_ports={})
    yield log
    log.close()


def test_the_state_is_written_at_the_step_with_every_field(
    flight_log: FlightLog, tmp_path: Path
) -> None:
    # the estimate is for an instant before the step (the last IMU sample's), stated apart
    flight_log.estimator_state(5000, estimate(4000, (1.0, 2.0, 3.0)))
    flight_log.close()
    ((log_time, record),) = read(tmp_path / "est.mcap")[TOPIC_EST_STATE]
    assert log_time == log_time_ns(5000)
    assert record == {
        "time_usec": 5000,
        "estimate_time_usec": 4000,
        "pos_enu_m": [1.0, 2.0, 3.0],
        "vel_enu_mps": [0.1, -0.2, 0.3],
        "euler_rad": [0.01, -0.02, 1.2],
        "pos_std_enu_m": [0.02, 0.03, 0.01],
        "vel_std_enu_mps": [0.05, 0.06, 0.04],
        "aligned": True,
    }
    jsonschema.validate(record, rec.ESTIMATOR_STATE_SCHEMA)


def test_a_non_finite_accuracy_is_left_out_and_the_record_still_validates(
    flight_log: FlightLog, tmp_path: Path
) -> None:
    good = estimate(0, (0.0, 0.0, 0.0))
    bad = Estimate(0, good.state, (0.02, math.nan, 0.01), (0.05, 0.06, math.inf), False, "")
    flight_log.estimator_state(0, bad)
    flight_log.close()
    ((_, record),) = read(tmp_path / "est.mcap")[TOPIC_EST_STATE]
    assert "pos_std_enu_m" not in record and "vel_std_enu_mps" not in record
    assert record["aligned"] is False
    jsonschema.validate(record, rec.ESTIMATOR_STATE_SCHEMA)


def test_innovations_are_stamped_with_their_own_fusion_time(
    flight_log: FlightLog, tmp_path: Path
) -> None:
    flight_log.innovations(())  # nothing fused this step: no channel, no message
    items = [
        Innovation(100_000, "vision_pos", 0, 0.012, 4e-4, 0.09),
        Innovation(100_000, "vision_pos", 1, -0.003, 4e-4, 0.006),
        Innovation(102_500, "range", 0, math.nan, 1e-3, 2.5),  # NaN innovation: left out
    ]
    flight_log.innovations(iter(items))  # any iterable, read once
    flight_log.close()
    log = read(tmp_path / "est.mcap")
    got = log[TOPIC_EST_INNOVATIONS]
    assert [t for t, _ in got] == [log_time_ns(i.time_usec) for i in items]
    assert got[0][1] == {
        "time_usec": 100_000,
        "sensor": "vision_pos",
        "axis": 0,
        "innovation": 0.012,
        "variance": 4e-4,
        "test_ratio": 0.09,
    }
    assert "innovation" not in got[2][1] and got[2][1]["test_ratio"] == 2.5
    for _, record in got:
        jsonschema.validate(record, rec.INNOVATION_SCHEMA)


def test_the_est_pose_follows_the_nav_flown_then_the_estimate(
    flight_log: FlightLog, tmp_path: Path
) -> None:
    """Before the estimator's first state the pose is the nav solution the controller flew on;
    from then on it is the estimate's (here 1 m east of that nav), at the same 50 Hz, and
    never two at one instant."""
    out = LoopOutput(
        ActuatorCommands(0.5, 0.5, 0.0, 0.0),
        ControlOutput(ModelInputs(3.7, 0.0, 0.0, 0.0), (False,) * 4, None),
        False,
    )
    # steps of nav only, then the estimator's too: a step between two pose instants (at a
    # pose instant itself the pose is that of whichever of the two calls comes first)
    first_estimate = 42
    for k in range(120):
        time_usec = k * DT_USEC
        nav = VehicleState.hover((0.0, 0.0, 2.0), time_s=time_usec * 1e-6)
        flight_log.step(
            time_usec * 1e-6, time_usec, nav, FlatReference.hold((0, 0, 2)), out, "pid", None
        )
        if k >= first_estimate:
            flight_log.estimator_state(time_usec, estimate(time_usec, (1.0, 0.0, 2.0)))
    flight_log.close()
    log = read(tmp_path / "est.mcap")
    poses = log[TOPIC_POSE_EST]
    times = [t for t, _ in poses]
    assert len(times) == len(set(times))
    period = log_time_ns(TF_PERIOD_USEC) - log_time_ns(0)
    assert all(b - a == period for a, b in itertools.pairwise(times))
    switch = log_time_ns(first_estimate * DT_USEC)
    assert times[0] < switch < times[-1]
    for log_time, pose in poses:
        east = 1.0 if log_time >= switch else 0.0
        north_east_down = enu_to_ned((east, 0.0, 2.0))
        position = pose["pose"]["position"]
        assert (position["x"], position["y"], position["z"]) == pytest.approx(north_east_down)
    est_frames = [r for _, r in log[TOPIC_TF] if r["child_frame_id"] == fox.FRAME_BASE_FRD_EST]
    assert len(est_frames) == len(poses)
