"""The FCU's onboard log: what the flight stack records into its MCAP file, and when.

The FCU's MAVLink module calls one method per event (a frame crossed a link, a control step
ran, the simulator's truth arrived, a STATUSTEXT was sent ...); this class turns them into the
topics of LOGGING.md with log_time = the fixed epoch + simulated time, and leaves the file
handling to :class:`logs.recorder.Recorder`. Nothing here reads the wall clock except the
``/sim/clock`` record, which exists to relate the two clocks.
"""

from __future__ import annotations

import logging
import sysconfig
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from fcu.control.flat_controller import FlatController
from fcu.control.loop import LoopOutput
from fcu.estimation.estimator import Estimate
from fcu.estimation.measurements import Innovation
from fcu.guidance.reference import FlatReference
from fcu.telemetry import log_records as rec
from logs import foxglove_schemas as fox
from logs import topics
from logs.recorder import LogChannel, Recorder
from sim_bridge.common.frames import enu_to_ned, quat_enu_flu_to_ned_frd, quat_from_euler_zyx
from sim_bridge.common.state import VehicleState
from sim_bridge.wire import truth_record as tr
from sim_bridge.wire.signing import SETUP_SIGNING_ID, frame_message_id
from sim_bridge.wire.truth_record import TruthSample, encode_truth, truth_from_frame

_LOOP_TOPICS = tuple(topics.TOPIC_CTRL_PREFIX + loop for loop in ("xy", "z", "yaw"))
_LOOP_SCHEMAS = tuple(rec.LOOP_SCHEMAS[loop] for loop in ("xy", "z", "yaw"))
TF_PERIOD_USEC = 20_000  # 50 Hz of simulated time for /tf and /viz (mcap.md §2.1)
CLOCK_PERIOD_S = 1.0  # /sim/clock once a wall second

# Which link ends a link's frames travel between: (received: src -> dst, sent: src -> dst).
_LINK_ENDS = {"gcs": ("gcs", "fcu"), "api": ("api", "fcu"), "hil": ("sim", "fcu")}
# The lockstep messages are logged raw only (400 Hz each; decoded offline when needed).
_NOT_DECODED = frozenset(
    {"HIL_SENSOR", "HIL_STATE_QUATERNION", "ODOMETRY", "HIL_ACTUATOR_CONTROLS", "DEBUG_FLOAT_ARRAY"}
)
# SETUP_SIGNING carries the signing key: it is never written, raw or decoded (§4.4).
_NEVER_LOGGED = frozenset({"SETUP_SIGNING"})


def source_roots() -> tuple[str, ...]:
    """The folders a log message's file is named relative to: the one holding this project's
    packages, site-packages and the standard library (:func:`logs.foxglove_schemas.source_file`)."""
    installed = sysconfig.get_paths()
    folders = [installed[key] for key in ("purelib", "platlib", "stdlib", "platstdlib")]
    # the folder above this module's top package, however deep the module sits in it
    project = Path(__file__).absolute().parents[__name__.count(".")]
    return (str(project), *folders)


def _pose_ned(
    pos_enu_m: Sequence[float], euler_rad: Sequence[float]
) -> tuple[list[float], list[float]]:
    """(translation NED, rotation x y z w NED/FRD) of a pose for Foxglove."""
    phi, theta, psi = euler_rad
    w, x, y, z = quat_enu_flu_to_ned_frd(quat_from_euler_zyx(phi, theta, psi))
    return list(enu_to_ned(pos_enu_m)), [x, y, z, w]


class FlightLog:
    """Records one FCU's run; every method is cheap when called at the control rate."""

    def __init__(self, recorder: Recorder, *, udp_ports: Mapping[str, str]) -> None:
        self.recorder = recorder
        self._udp = dict(udp_ports)
        self._raw_channels: dict[tuple[str, bool], LogChannel] = {}
        self._json_channels: dict[str, LogChannel] = {}  # the topics written at every step
        self._ctrl_channels: tuple[LogChannel, ...] = ()  # ref, xy, z, yaw (opened when used)
        self._feso_channels: tuple[LogChannel, ...] = ()  # x, y, z, yaw
        self._encode = Recorder.encode_json
        self.time_usec = 0
        self._next_tf_usec = 0
        self._next_truth_tf_usec = 0
        self._next_clock_s = 0.0
        self._wall0_s = time.monotonic()
        self._mode: tuple[bool, str, int] | None = None
        self._wrote_static_tf = False
        self._est_channel: LogChannel | None = None
        self._innovation_channel: LogChannel | None = None
        # base_frd_est is the estimator's pose once it has one, else the nav solution flown
        self._estimator_pose = False

    def _log_time(self) -> int:
        return topics.log_time_ns(self.time_usec)

    # ---- MAVLink ------------------------------------------------------------------------

    def _raw_channel(self, link: str, received: bool) -> LogChannel:
        key = (link, received)
        channel = self._raw_channels.get(key)
        if channel is None:
            far, fcu = _LINK_ENDS[link]
            src, dst = (far, fcu) if received else (fcu, far)
            meta = {
                "link": link,
                "src": src,
                "dst": dst,
                "udp": self._udp.get(link, ""),
                "mavlink": "2",
                "dialect": "common",
                "recorded_by": "fcu",
            }
            channel = self.recorder.raw_channel(topics.raw_topic(src, dst), meta)
            self._raw_channels[key] = channel
        return channel

    def _json_channel(self, topic: str, schema_name: str, schema: Mapping[str, Any]) -> LogChannel:
        channel = self._json_channels.get(topic)
        if channel is None:
            channel = self.recorder.json_channel(topic, schema_name, schema)
            self._json_channels[topic] = channel
        return channel

    def frame(self, link: str, frame: bytes, *, received: bool) -> None:
        """One MAVLink frame, exactly as it crossed ``link``; SETUP_SIGNING frames are left
        out: they carry the signing key."""
        self.frames(link, (frame,), received=received)

    def frames(self, link: str, frames: Iterable[bytes], *, received: bool) -> None:
        """:meth:`frame` of several frames that crossed ``link`` in the same direction."""
        logged = [frame for frame in frames if frame_message_id(frame) != SETUP_SIGNING_ID]
        self.recorder.write_raw_many(self._raw_channel(link, received), self._log_time(), logged)

    def message(self, msg: mavlink2.MAVLink_message) -> None:
        """A decoded message (received, or sent on a ground link), except the lockstep ones."""
        kind = msg.get_type()
        if kind not in _NOT_DECODED and kind not in _NEVER_LOGGED:
            self.recorder.mavlink(msg, self._log_time())

    def sensor_message(self, msg: mavlink2.MAVLink_message) -> None:
        """A raw sensor message of the simulator (DISTANCE_SENSOR, the VIO's ODOMETRY),
        decoded on ``/mavlink/<sysid>/<compid>/<MSGNAME>`` with log_time its arrival and
        publish_time its capture time (the sender's stamp); its frame is on the raw channel as
        every lockstep frame is. (The navigation ODOMETRY of every step stays raw only: the
        VIO is alone on its decoded channel.)"""
        if msg.get_type() == "DISTANCE_SENSOR":
            capture_usec = msg.time_boot_ms * 1000
        else:
            capture_usec = msg.time_usec
        self.recorder.mavlink(msg, self._log_time(), topics.log_time_ns(capture_usec))

    # ---- flight -------------------------------------------------------------------------

    def step(
        self,
        t_s: float,
        time_usec: int,
        nav: VehicleState,
        reference: FlatReference | None,
        out: LoopOutput,
        controller_name: str,
        controller: object | None,
    ) -> None:
        """One control step: the reference, and per loop the measurement, the outputs and
        (flat controllers) the errors, laws and observers. Nothing while idle on the ground."""
        self.time_usec = time_usec
        log_time = self._log_time()
        r = self.recorder
        encode = self._encode
        control = out.control
        if reference is not None and control is not None:
            ref_channel, *loop_channels = self._ctrl_channels or self._open_ctrl_channels()
            flat = controller if isinstance(controller, FlatController) else None
            trace = flat.trace if flat is not None else None
            records = rec.loop_records(
                t_s, time_usec, controller_name, nav, control, out.commands, trace
            )
            messages = [(ref_channel, encode(rec.reference_record(t_s, time_usec, reference)))]
            messages += zip(loop_channels, map(encode, records))
            if flat is not None:
                observers = rec.observer_records(t_s, time_usec, flat, control)
                feso_channels = self._feso_channels or self._open_feso_channels()
                messages += zip(feso_channels, map(encode, observers.values()))
            r.write_many(log_time, messages)
        if not self._estimator_pose and time_usec >= self._next_tf_usec:
            self._next_tf_usec = time_usec + TF_PERIOD_USEC
            pose = _pose_ned(nav.pos_enu_m, nav.euler_rad)
            self._transform(fox.FRAME_BASE_FRD_EST, topics.TOPIC_POSE_EST, pose)
        r.maybe_flush(log_time)

    # ---- navigation estimator -----------------------------------------------------------

    def estimator_state(self, time_usec: int, estimate: Estimate) -> None:
        """The estimator's output at the control step ``time_usec`` (its log_time; pass the
        step's, as :meth:`step` gets it, so that the estimate meets that step's truth and
        reference in the log) on ``/fcu/est/state``. From the first call on, the estimate's
        pose is the ``base_frd_est`` frame and ``/viz/pose_est`` (50 Hz), which until then
        show the nav solution :meth:`step` flies on: one pose of what the FCU believes."""
        channel = self._est_channel
        if channel is None:
            channel = self._est_channel = self._json_channel(
                topics.TOPIC_EST_STATE, "mars.fcu.EstimatorState", rec.ESTIMATOR_STATE_SCHEMA
            )
        self.recorder.write(
            channel,
            topics.log_time_ns(time_usec),
            self._encode(rec.estimator_state_record(time_usec, estimate)),
        )
        self._estimator_pose = True
        if time_usec >= self._next_tf_usec:
            self._next_tf_usec = time_usec + TF_PERIOD_USEC
            state = estimate.state
            pose = _pose_ned(state.pos_enu_m, state.euler_rad)
            self._transform(fox.FRAME_BASE_FRD_EST, topics.TOPIC_POSE_EST, pose, time_usec)

    def innovations(self, items: Iterable[Innovation]) -> None:
        """Each of ``items`` (the innovations tested since the last call: each one once) on
        ``/fcu/est/innovations``, with log_time its own fusion time."""
        channel = self._innovation_channel
        write, encode, record = self.recorder.write, self._encode, rec.innovation_record
        for item in items:
            if channel is None:
                channel = self._innovation_channel = self._json_channel(
                    topics.TOPIC_EST_INNOVATIONS, "mars.fcu.Innovation", rec.INNOVATION_SCHEMA
                )
            write(channel, topics.log_time_ns(item.time_usec), encode(record(item)))

    def _open_ctrl_channels(self) -> tuple[LogChannel, ...]:
        """``/fcu/ctrl/ref`` and the loops' channels, registered at the first control step."""
        channel = self._json_channel
        ref = channel("/fcu/ctrl/ref", "mars.fcu.Reference", rec.REFERENCE_SCHEMA)
        loops = [
            channel(t, schema["title"], schema) for t, schema in zip(_LOOP_TOPICS, _LOOP_SCHEMAS)
        ]
        self._ctrl_channels = (ref, *loops)
        return self._ctrl_channels

    def _open_feso_channels(self) -> tuple[LogChannel, ...]:
        """The observers' channels (flat controllers only), in ``observer_records`` order."""
        self._feso_channels = tuple(
            self._json_channel(
                topics.TOPIC_FESO_PREFIX + axis, "mars.fcu.Observer", rec.OBSERVER_SCHEMA
            )
            for axis in rec.OBSERVER_AXES
        )
        return self._feso_channels

    def truth(self, time_usec: int, sample: TruthSample) -> None:
        """The simulator's ground truth and applied gust for one step (the in-process runner)."""
        self._write_truth(time_usec, encode_truth(sample))

    def truth_frames(self, frames: Iterable[bytes]) -> None:
        """The ground truth of the ``SIM_TRUTH`` frames among ``frames`` (the lockstep link's,
        as they crossed it; the others are left to :meth:`frames`)."""
        for frame in frames:
            found = truth_from_frame(frame)
            if found is not None:
                self._write_truth(*found)

    def _write_truth(self, time_usec: int, values: Sequence[float]) -> None:
        log_time = topics.log_time_ns(time_usec)
        truth, gust = rec.truth_records(time_usec, values)
        encode, channel = self._encode, self._json_channel
        self.recorder.write_many(
            log_time,
            [
                (
                    channel(topics.TOPIC_TRUTH, "mars.sim.TruthState", rec.TRUTH_SCHEMA),
                    encode(truth),
                ),
                (channel(topics.TOPIC_GUST, "mars.sim.Gust", rec.GUST_SCHEMA), encode(gust)),
            ],
        )
        if time_usec >= self._next_truth_tf_usec:
            self._next_truth_tf_usec = time_usec + TF_PERIOD_USEC
            pose = _pose_ned(values[tr.POS_ENU_M], values[tr.EULER_RAD])
            self._transform(fox.FRAME_BASE_FRD, topics.TOPIC_POSE_TRUTH, pose, time_usec)

    def _transform(
        self,
        child: str,
        pose_topic: str,
        pose: tuple[list[float], list[float]],
        time_usec: int | None = None,
    ) -> None:
        stamp_usec = self.time_usec if time_usec is None else time_usec
        log_time = topics.log_time_ns(stamp_usec)
        if not self._wrote_static_tf:
            self._wrote_static_tf = True
            self.recorder.json(
                topics.TOPIC_TF,
                fox.static_map_enu_to_map_ned(log_time),
                log_time,
                schema_name=fox.SCHEMA_FRAME_TRANSFORM,
                schema=fox.FRAME_TRANSFORM_SCHEMA,
            )
        translation, rotation = pose
        if not fox.finite_pose(translation, rotation):
            return  # no JSON form (logs/foxglove_schemas.py); the 3D panel keeps the last pose
        self.recorder.json(
            topics.TOPIC_TF,
            fox.frame_transform(log_time, fox.FRAME_MAP_NED, child, translation, rotation),
            log_time,
            schema_name=fox.SCHEMA_FRAME_TRANSFORM,
            schema=fox.FRAME_TRANSFORM_SCHEMA,
        )
        self.recorder.json(
            pose_topic,
            fox.pose_in_frame(log_time, fox.FRAME_MAP_NED, translation, rotation),
            log_time,
            schema_name=fox.SCHEMA_POSE_IN_FRAME,
            schema=fox.POSE_IN_FRAME_SCHEMA,
        )

    # ---- events -------------------------------------------------------------------------

    def status(self, severity: int, text: str, source: str) -> None:
        """A STATUSTEXT (ours or forwarded) on ``/log``."""
        log_time = self._log_time()
        self.recorder.json(
            topics.TOPIC_LOG,
            fox.log_entry(log_time, fox.log_level_from_mav_severity(severity), text, source),
            log_time,
            schema_name=fox.SCHEMA_LOG,
            schema=fox.LOG_SCHEMA,
        )

    def python_log_handler(self) -> logging.Handler:
        """A ``logging`` handler that puts the process's Python log records on ``/log``."""
        flight_log = self
        roots = source_roots()

        class _ToFlightLog(logging.Handler):
            def emit(self, record: logging.LogRecord) -> None:
                log_time = flight_log._log_time()
                flight_log.recorder.json(
                    topics.TOPIC_LOG,
                    fox.log_entry(
                        log_time,
                        fox.log_level_from_python(record.levelno),
                        self.format(record),
                        record.name,
                        fox.source_file(record.pathname, roots),
                        record.lineno,
                    ),
                    log_time,
                    schema_name=fox.SCHEMA_LOG,
                    schema=fox.LOG_SCHEMA,
                )

        return _ToFlightLog(level=logging.INFO)

    def mode(self, t_s: float, armed: bool, mode: str, landed_state: int) -> None:
        """Arming, flight mode and landed state, recorded when one of them changes."""
        current = (armed, mode, landed_state)
        if current == self._mode:
            return
        self._mode = current
        self.recorder.json(
            topics.TOPIC_MODE,
            rec.mode_record(t_s, self.time_usec, armed, mode, landed_state),
            self._log_time(),
            schema_name="mars.fcu.Mode",
            schema=rec.MODE_SCHEMA,
        )

    def event(
        self,
        t_s: float,
        kind: str,
        *,
        seq: int | None = None,
        pos_enu_m: Sequence[float] | None = None,
        text: str | None = None,
    ) -> None:
        self.recorder.json(
            topics.TOPIC_EVENTS,
            rec.event_record(t_s, self.time_usec, kind, seq=seq, pos_enu_m=pos_enu_m, text=text),
            self._log_time(),
            schema_name="mars.fcu.Event",
            schema=rec.EVENT_SCHEMA,
        )

    def clock(self, now_wall_s: float, stalls: int) -> None:
        """``/sim/clock`` once a wall second: both clocks, their ratio, the stall count."""
        if now_wall_s < self._next_clock_s:
            return
        self._next_clock_s = now_wall_s + CLOCK_PERIOD_S
        wall = now_wall_s - self._wall0_s
        sim = self.time_usec * 1e-6
        record: dict[str, Any] = {
            "time_usec": self.time_usec,
            "sim_time_s": sim,
            "wall_time_s": wall,
            "stalls": stalls,
        }
        if wall > 0:
            record["real_time_factor"] = sim / wall  # left out before the wall clock moved
        self.recorder.json(
            topics.TOPIC_CLOCK,
            record,
            self._log_time(),
            schema_name="mars.sim.Clock",
            schema=CLOCK_SCHEMA,
        )

    def attach(self, name: str, data: bytes, media_type: str) -> None:
        self.recorder.attach(name, data, media_type, self._log_time())

    def metadata(self, name: str, values: Mapping[str, str]) -> None:
        """A metadata record beside ``run`` (written at the end: the signing counters)."""
        self.recorder.add_metadata(name, values)

    def close(self) -> None:
        self.recorder.close()


CLOCK_SCHEMA = rec.object_schema(
    "mars.sim.Clock",
    {
        "time_usec": "integer",
        "sim_time_s": "number",
        "wall_time_s": "number",
        "real_time_factor": "number",
        "stalls": "integer",
    },
)
