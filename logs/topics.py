"""Topic names, encodings and the time base of a mars-sitl MCAP log (LOGGING.md).

Writer (:mod:`logs.recorder`) and readers (:mod:`logs.reader`, ``mars-logs``) both take the
layout from here, so it is stated once.
"""

from __future__ import annotations

# log_time = LOG_EPOCH_NS + simulated time: a fixed epoch, so the same seed gives the same log.
LOG_EPOCH_NS = 1_767_225_600 * 1_000_000_000  # 2026-01-01T00:00:00Z
NS_PER_S = 1_000_000_000
NS_PER_USEC = 1_000

RAW_PREFIX = "/mavlink/raw/"  # + "<from>_to_<to>", e.g. /mavlink/raw/fcu_to_gcs
DECODED_PREFIX = "/mavlink/"  # + "<sysid>/<compid>/<MSGNAME>"
LINK_ENDS = ("gcs", "api", "sim", "fcu")

TOPIC_CTRL_PREFIX = "/fcu/ctrl/"  # + loop: xy, z, yaw
TOPIC_FESO_PREFIX = "/fcu/feso/"  # + axis: x, y, z, yaw
TOPIC_MODE = "/fcu/mode"
TOPIC_EVENTS = "/fcu/events"
TOPIC_EST_STATE = "/fcu/est/state"  # the navigation estimator's output, with its accuracies
TOPIC_EST_INNOVATIONS = "/fcu/est/innovations"  # one message per fused (or gated) axis
TOPIC_TRUTH = "/sim/truth/state"
TOPIC_GUST = "/sim/env/gust"
TOPIC_CLOCK = "/sim/clock"
TOPIC_TF = "/tf"
TOPIC_POSE_TRUTH = "/viz/pose_truth"
TOPIC_POSE_EST = "/viz/pose_est"
TOPIC_LOG = "/log"

METADATA_RUN = "run"  # seed, dt, controller, epoch, version, git revision, config hash

# Raw frames: protobuf ``mavmcap.RawFrame { bytes data = 1; }`` (mcap.md §3.1).
RAW_SCHEMA_NAME = "mavmcap.RawFrame"
RAW_MESSAGE_ENCODING = "protobuf"
JSON_MESSAGE_ENCODING = "json"
JSON_SCHEMA_ENCODING = "jsonschema"


def raw_topic(source: str, destination: str) -> str:
    """The raw-frame channel of one link direction, e.g. ``raw_topic("fcu", "gcs")``."""
    for end in (source, destination):
        if end not in LINK_ENDS:
            raise ValueError(f"unknown link end {end!r} (known: {', '.join(LINK_ENDS)})")
    return f"{RAW_PREFIX}{source}_to_{destination}"


def decoded_topic(system_id: int, component_id: int, message_name: str) -> str:
    """``/mavlink/<sysid>/<compid>/<MSGNAME>``."""
    return f"{DECODED_PREFIX}{system_id}/{component_id}/{message_name}"


def log_time_ns(sim_time_usec: int) -> int:
    """log_time of a simulated instant given in microseconds (exact integer arithmetic)."""
    return LOG_EPOCH_NS + sim_time_usec * NS_PER_USEC


def sim_time_s(log_time: int) -> float:
    """Simulated seconds of a log_time."""
    return (log_time - LOG_EPOCH_NS) / NS_PER_S
