"""The tracking figures of a flight, rebuilt from its MCAP log.

Works on the logs of both writers of :class:`fcu.telemetry.flight_log.FlightLog`:
``mars-sitl simulate`` (the in-process runner) and the SITL's FCU (``mars-sitl run``). The
figures are those of ``mars-sitl simulate``'s report, accumulated by the same
:class:`TrackingAccumulator` from the same values in the same order, so the log of a simulate
run gives back its report's figures.

Topics read (JSON): ``/sim/truth/state`` (``pos_enu_m``, ``disturbance_acc_enu_mps2``, the
disturbance actually applied), ``/fcu/ctrl/ref`` (``pos_enu_m``, the FCU's own reference),
``/fcu/ctrl/xy`` (``u_roll_pitch_rad_s2``, ``saturated_roll_pitch``, ``disturbance_mps2``,
``meas_pos_m``), ``/fcu/ctrl/z`` (``saturated``, ``disturbance_mps2``, ``meas_pos_m``),
``/fcu/ctrl/yaw`` (``saturated``) and, when the log has it, ``/fcu/est/state``
(``pos_enu_m``).
The disturbance estimate is read from the loop records, not from ``/fcu/feso/<axis>``: they
hold the controller's output as it is (left out when it estimates none) for every controller,
while the FESO records exist only for the flat controllers and write a missing estimate as 0.
A number left out of a record (not finite, :mod:`logs.json_values`) reads as NaN, as does the
``null`` of logs written before that rule.

Which instants count, and how truth and reference are joined:

- Only control steps that flew a reference count. The FCU logs ``/fcu/ctrl/ref`` and the loop
  records only while it has one and the control loop runs (armed, from the step after the
  arming command to the touchdown step; nothing while idle on the pad or after disarming),
  so truth instants without a reference are not part of the flight.
- Truth and reference are joined on identical log_time. Every record of one control step is
  stamped with the ``time_usec`` of the simulator step whose sensor data the FCU answered,
  and the simulator stamps that step's truth (the state at the start of the step, which is
  what the navigation measured) with the same ``time_usec``; the in-process runner stamps
  both with ``round(k * dt)`` as well. In real SITL logs every reference instant has a truth
  record at exactly the same log_time.
- The ``t_s`` fields must not be used to join: they are two different flight clocks, one
  step apart in SITL logs. The FCU's counts from the last step before arming (its first
  reference is at ``t_s = dt``); the simulator's counts from the first step with non-zero
  rotor commands, which is the FCU's first armed step (``t_s = 0`` there). So at one
  log_time the truth's ``t_s`` is the reference's ``t_s - dt``.

The navigation figures (:class:`NavFigures`) split that error: truth - reference =
(truth - estimate) + (estimate - reference), the navigation's part (``nav_rmse_m``) and the
controller's (``control_rmse_m``), over the same steps as the tracking figures. The estimate
is the estimator's ``/fcu/est/state`` (``pos_enu_m``) joined on the same log_time when the log
has that topic; otherwise it is the nav solution the controller flew on, which every loop
record holds (``meas_pos_m`` of ``/fcu/ctrl/xy`` and ``/fcu/ctrl/z``: the simulator's
navigation solution in a flight on the ideal navigation path, or the in-process runner's
noisy truth). A step whose estimate is missing or not finite is left out of these figures
only (``NavFigures.steps`` counts those used); with none left they are None.

A reference instant that lacks its truth or one of its loop records (possible only in a
damaged or recovered log) is skipped and counted in ``FlightFigures.skipped_steps``. As in the
runner, a step whose error reaches ``DIVERGENCE_ERROR_M`` ends the accumulation. SITL truth
travels as float32 (0.1 mm at 1 km), so SITL figures carry that resolution.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from logs.reader import LogError, LogFile, decode_json, open_log
from logs.topics import (
    METADATA_RUN,
    NS_PER_S,
    TOPIC_CTRL_PREFIX,
    TOPIC_EST_STATE,
    TOPIC_TRUTH,
    sim_time_s,
)
from sim_bridge.common.tracking_metrics import TrackingAccumulator, TrackingFigures

TOPIC_REF = TOPIC_CTRL_PREFIX + "ref"
TOPIC_XY = TOPIC_CTRL_PREFIX + "xy"
TOPIC_Z = TOPIC_CTRL_PREFIX + "z"
TOPIC_YAW = TOPIC_CTRL_PREFIX + "yaw"
REPORT_TOPICS = (TOPIC_TRUTH, TOPIC_REF, TOPIC_XY, TOPIC_Z, TOPIC_YAW)

Record = dict[str, Any]

# Lift-off: the first step flown with the vehicle this far above the altitude it rested at on
# the pad (the simulated ground holds a resting vehicle exactly there, so 1 cm is clear of it
# and reached within a few milliseconds of the skids leaving the ground).
LIFTOFF_CLEARANCE_M = 0.01
# The lift-off figure covers this long after lift-off: in a side wind the vehicle, which could
# not tilt on its skids, drifts downwind and returns within about two seconds.
LIFTOFF_WINDOW_S = 5.0


# Where the navigation figures' estimate comes from (NavFigures.source).
NAV_FROM_ESTIMATOR = "estimator"  # /fcu/est/state
NAV_FROM_CONTROLLER_INPUT = "controller_input"  # meas_pos_m of the loop records


@dataclass(frozen=True, slots=True)
class NavFigures:
    """The tracking error split at the estimate the controller flew on (or the estimator's).

    ``nav_rmse_m``: RMS of |estimate - truth| (3D); ``control_rmse_m``: RMS of
    |estimate - reference|; both over ``steps`` control steps, those of the tracking figures
    whose estimate is in the log. ``source`` is ``NAV_FROM_ESTIMATOR`` or
    ``NAV_FROM_CONTROLLER_INPUT``.
    """

    source: str
    nav_rmse_m: float
    control_rmse_m: float
    steps: int


class _NavAccumulator:
    __slots__ = ("_sq_control", "_sq_nav", "steps")

    def __init__(self) -> None:
        self._sq_nav = 0.0
        self._sq_control = 0.0
        self.steps = 0

    def add(self, est: list[float], truth: list[float], ref: list[float]) -> None:
        if not all(map(math.isfinite, est)):
            return  # left out of the log: no estimate at this step
        self._sq_nav += sum((e - t) ** 2 for e, t in zip(est, truth, strict=True))
        self._sq_control += sum((e - r) ** 2 for e, r in zip(est, ref, strict=True))
        self.steps += 1

    def figures(self, source: str) -> NavFigures | None:
        if self.steps == 0:
            return None
        n = self.steps
        return NavFigures(source, math.sqrt(self._sq_nav / n), math.sqrt(self._sq_control / n), n)


@dataclass(frozen=True, slots=True)
class FlightFigures:
    """The tracking figures of a logged flight and the part of the log they cover.

    ``tracking.steps`` counts the control steps used; ``flown_time_s`` runs from the first to
    the last of them plus one step, so it equals ``tracking.steps * dt_s`` when no step is
    missing. ``start_time_s`` is the simulated time (log clock) of the first step used.
    """

    tracking: TrackingFigures
    flown_time_s: float
    start_time_s: float
    dt_s: float
    skipped_steps: int
    # the largest horizontal error (truth vs reference) within LIFTOFF_WINDOW_S of lift-off;
    # None when the flight did not start from rest on the pad (truth logged before the first
    # reference) or never left it
    liftoff_max_error_xy_m: float | None = None
    # the error split at the estimate; None when no used step has one in the log
    nav: NavFigures | None = None

    @property
    def steps(self) -> int:
        return self.tracking.steps


def _step_s(log: LogFile) -> float | None:
    """The control step from the run metadata (both writers store ``dt_s`` and ``rate_hz``)."""
    run = log.metadata.get(METADATA_RUN, {})
    try:
        if "dt_s" in run:
            return float(run["dt_s"])
        if "rate_hz" in run:
            return 1.0 / float(run["rate_hz"])
    except (ValueError, ZeroDivisionError):
        pass
    return None


def _check_topics(log: LogFile) -> None:
    present = [topic for topic in REPORT_TOPICS if topic in log.channels]
    if not present:
        raise LogError(
            f"{log.path.name} has none of the topics the tracking figures need "
            f"({', '.join(REPORT_TOPICS)})"
        )
    for topic in REPORT_TOPICS:
        if topic not in log.channels:
            raise LogError(
                f"{log.path.name} has no {topic} topic, which the tracking figures need "
                f"(it has {', '.join(present)})"
            )


def _instants(log: LogFile, topics: tuple[str, ...]) -> Iterator[tuple[int, dict[str, Record]]]:
    """(log_time, record per topic) of every instant of ``topics``, in time order.

    The reader yields messages in log_time order, so the records of one instant are
    contiguous and only one instant is held at a time, however long the flight.
    """
    current: int | None = None
    records: dict[str, Record] = {}
    for message in log.iter_messages(topics):
        if message.log_time != current:
            if records and current is not None:
                yield current, records
            current = message.log_time
            records = {}
        obj = decode_json(message.data)
        if not isinstance(obj, dict):
            raise LogError(
                f"a {message.topic} message at {sim_time_s(message.log_time):.4f} s "
                "is not a JSON object"
            )
        records[message.topic] = obj
    if records and current is not None:
        yield current, records


def _numbers(record: Record, topic: str, key: str, n: int, log_time: int) -> list[float]:
    """``record[key]`` as ``n`` floats; left out (the log's NaN) or null, NaN."""
    value = record.get(key)
    if value is None:
        return [math.nan] * n
    if isinstance(value, list) and len(value) == n:
        try:
            return [math.nan if v is None else float(v) for v in value]
        except (TypeError, ValueError):
            pass
    raise LogError(
        f"the {topic} record at {sim_time_s(log_time):.4f} s has no {key} of {n} numbers"
    )


def _number(record: Record, topic: str, key: str, log_time: int) -> float:
    value = record.get(key)
    if value is None:
        return math.nan
    if isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    raise LogError(f"the {topic} record at {sim_time_s(log_time):.4f} s has no number {key}")


def _flag(record: Record, topic: str, key: str, log_time: int) -> bool:
    value = record.get(key)
    if isinstance(value, list) and all(isinstance(v, bool) for v in value):
        return any(value)
    if isinstance(value, bool):
        return value
    raise LogError(f"the {topic} record at {sim_time_s(log_time):.4f} s has no flag {key}")


def flight_figures(log: LogFile | str | os.PathLike[str]) -> FlightFigures:
    """The tracking figures of the flight in ``log`` (an opened log or a path).

    :class:`LogError` (one sentence) when the log lacks a needed topic, holds a malformed
    record, or has no control step with both a reference and the truth.
    """
    if not isinstance(log, LogFile):
        log = open_log(log)
    _check_topics(log)
    tracking = TrackingAccumulator()
    first: int | None = None
    last: int | None = None
    spacing: int | None = None  # the smallest gap between used steps, ns
    skipped = 0
    pad_alt_m: float | None = None  # the truth's altitude at rest before the first reference
    liftoff: int | None = None  # log_time of lift-off
    liftoff_error_m = 0.0
    window_ns = round(LIFTOFF_WINDOW_S * NS_PER_S)
    nav = _NavAccumulator()
    with_estimator = TOPIC_EST_STATE in log.channels
    topics = (*REPORT_TOPICS, TOPIC_EST_STATE) if with_estimator else REPORT_TOPICS
    for log_time, records in _instants(log, topics):
        ref = records.get(TOPIC_REF)
        truth = records.get(TOPIC_TRUTH)
        if ref is None:
            if first is None and truth is not None:
                pad_alt_m = _numbers(truth, TOPIC_TRUTH, "pos_enu_m", 3, log_time)[2]
            continue  # truth while on the pad or after landing: no reference flown
        xy, z, yaw = records.get(TOPIC_XY), records.get(TOPIC_Z), records.get(TOPIC_YAW)
        if truth is None or xy is None or z is None or yaw is None:
            skipped += 1
            continue
        if last is not None and (spacing is None or log_time - last < spacing):
            spacing = log_time - last
        first = log_time if first is None else first
        last = log_time
        pos = _numbers(truth, TOPIC_TRUTH, "pos_enu_m", 3, log_time)
        ref_pos = _numbers(ref, TOPIC_REF, "pos_enu_m", 3, log_time)
        nav.add(_estimate(records, with_estimator, log_time), pos, ref_pos)
        if not tracking.add_error(pos, ref_pos):
            break  # lost, as the runner stops there
        if liftoff is None and pad_alt_m is not None and pos[2] - pad_alt_m > LIFTOFF_CLEARANCE_M:
            liftoff = log_time
        if liftoff is not None and log_time - liftoff <= window_ns:
            error_xy = math.hypot(pos[0] - ref_pos[0], pos[1] - ref_pos[1])
            liftoff_error_m = max(liftoff_error_m, error_xy)
        dist_xy = _numbers(xy, TOPIC_XY, "disturbance_mps2", 2, log_time)
        dist_z = _number(z, TOPIC_Z, "disturbance_mps2", log_time)
        estimate = (dist_xy[0], dist_xy[1], dist_z)
        if not any(map(math.isnan, estimate)):  # left out: the controller estimates none
            true = _numbers(truth, TOPIC_TRUTH, "disturbance_acc_enu_mps2", 3, log_time)
            tracking.add_disturbance(estimate, true)
        saturated = (
            _flag(z, TOPIC_Z, "saturated", log_time)
            or _flag(xy, TOPIC_XY, "saturated_roll_pitch", log_time)
            or _flag(yaw, TOPIC_YAW, "saturated", log_time)
        )
        u2, u3 = _numbers(xy, TOPIC_XY, "u_roll_pitch_rad_s2", 2, log_time)
        tracking.add_controls(saturated, u2, u3)
    if first is None or last is None:
        raise LogError(
            f"{log.path.name} has no control step with both a reference and the truth "
            "(the vehicle flew no reference while the log ran)"
        )
    dt_s = _step_s(log)
    if dt_s is None:
        dt_s = spacing / NS_PER_S if spacing is not None else 0.0
    return FlightFigures(
        tracking=tracking.figures(),
        flown_time_s=(last - first) / NS_PER_S + dt_s,
        start_time_s=sim_time_s(first),
        dt_s=dt_s,
        skipped_steps=skipped,
        liftoff_max_error_xy_m=liftoff_error_m if liftoff is not None else None,
        nav=nav.figures(NAV_FROM_ESTIMATOR if with_estimator else NAV_FROM_CONTROLLER_INPUT),
    )


def _estimate(records: dict[str, Record], with_estimator: bool, log_time: int) -> list[float]:
    """The estimated position of one control step (NaN where the log has none): the
    estimator's when the log has its topic, else the loop records' measurement."""
    if with_estimator:
        est = records.get(TOPIC_EST_STATE)
        if est is None:
            return [math.nan] * 3
        return _numbers(est, TOPIC_EST_STATE, "pos_enu_m", 3, log_time)
    x, y = _numbers(records[TOPIC_XY], TOPIC_XY, "meas_pos_m", 2, log_time)
    return [x, y, _number(records[TOPIC_Z], TOPIC_Z, "meas_pos_m", log_time)]
