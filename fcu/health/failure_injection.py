"""Failure injection with PX4's semantics: the failures in force, and the sample filter.

The command (MAV_CMD_INJECT_FAILURE, 420) carries param1 = FAILURE_UNIT, param2 =
FAILURE_TYPE and param3 = the instance, 0 for all (navigation.md §4).
:meth:`FailureInjector.command` answers it as PX4's failure-injection manager does: DENIED
while SYS_FAILURE_EN is 0, UNSUPPORTED for a unit or a unit/type pair nobody implements,
ACCEPTED otherwise; an instance is in at most one mode per unit, and OK clears it. Two
departures, both so that no command is accepted without an effect: an instance the vehicle
does not have is DENIED (PX4 accepts instances up to 16 and addresses nothing), and setting
SYS_FAILURE_EN to 0 clears every failure in force at once (PX4 marks the parameter
reboot-required instead).

The units this vehicle has are the ones its estimator reads: the IMU's gyro and accelerometer
(one instance, both in one sample), the downward rangefinder (DISTANCE_SENSOR) and the visual
odometry (VIO). Every other unit is UNSUPPORTED with the reason (no magnetometer, barometer,
GNSS, airspeed, battery model ... on this vehicle).

What each type does to a sample (``filter_imu`` / ``filter_range`` / ``filter_vision``: a
sample in, the samples to deliver now out):

=============  ==============================================================================
OK             the sample as it came (and samples held by DELAYED, released first, in order)
OFF            nothing. The IMU sample carries both gyro and accelerometer: either one OFF
               drops the whole sample (the estimator then sees the IMU gone)
STUCK          the last good values (the last sample delivered before the failure; the first
               one during it if there was none) with the new sample's ``time_usec``; for the
               IMU only the failed field is stuck
GARBAGE        seeded uniform random values over the sensor's range (below); the stated
               variances are kept, so garbage claims its usual confidence
WRONG          the true values with a stated gross error (below)
SLOW           one sample in ``SLOW_DIVISOR`` (50 Hz range -> 10 Hz, 30 Hz VIO -> 6 Hz); not
               for the IMU, whose sample is the control step's clock
DELAYED        held back ``DELAYED_S`` and then released in order; ``time_usec`` keeps the
               capture time, so the sample is just later than its stamp says. Held samples
               leave only with a later call of the same filter (the delay is quantised to the
               sensor's period); at most ``HELD_MAX`` are held, the oldest dropped beyond
               that. Not for the IMU
INTERMITTENT   each sample dropped with probability ``INTERMITTENT_DROP``, one seeded draw per
               sample (for the IMU: the whole sample)
=============  ==============================================================================

``time_usec`` is never changed except by STUCK (the new stamp on old values). Clocks: DELAYED
measures its delay on ``now_usec`` (the FCU clock at the sample's arrival; the sample's own
stamp when not given). Every sample a failure touches is counted per unit
(:class:`FailureCounts`). The samples are any frozen dataclasses with the estimator's field
names (fcu.estimation.measurements), rebuilt with :func:`dataclasses.replace`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from enum import IntEnum
from typing import Any, NamedTuple, TypeVar

import numpy as np

S = TypeVar("S")


class MavResult(IntEnum):
    """MAVLink MAV_RESULT (common.xml), as far as this command uses it."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


class FailureUnit(IntEnum):
    """MAVLink FAILURE_UNIT (common.xml)."""

    SENSOR_GYRO = 0
    SENSOR_ACCEL = 1
    SENSOR_MAG = 2
    SENSOR_BARO = 3
    SENSOR_GPS = 4
    SENSOR_OPTICAL_FLOW = 5
    SENSOR_VIO = 6
    SENSOR_DISTANCE_SENSOR = 7
    SENSOR_AIRSPEED = 8
    SYSTEM_BATTERY = 100
    SYSTEM_MOTOR = 101
    SYSTEM_SERVO = 102
    SYSTEM_AVOIDANCE = 103
    SYSTEM_RC_SIGNAL = 104
    SYSTEM_MAVLINK_SIGNAL = 105


class FailureType(IntEnum):
    """MAVLink FAILURE_TYPE (common.xml)."""

    OK = 0
    OFF = 1
    STUCK = 2
    GARBAGE = 3
    WRONG = 4
    SLOW = 5
    DELAYED = 6
    INTERMITTENT = 7


# The names of PX4's `failure` console command, so a report reads as an operator typed it.
UNIT_NAMES = {
    FailureUnit.SENSOR_GYRO: "gyro",
    FailureUnit.SENSOR_ACCEL: "accel",
    FailureUnit.SENSOR_MAG: "mag",
    FailureUnit.SENSOR_BARO: "baro",
    FailureUnit.SENSOR_GPS: "gps",
    FailureUnit.SENSOR_OPTICAL_FLOW: "optical_flow",
    FailureUnit.SENSOR_VIO: "vio",
    FailureUnit.SENSOR_DISTANCE_SENSOR: "distance_sensor",
    FailureUnit.SENSOR_AIRSPEED: "airspeed",
    FailureUnit.SYSTEM_BATTERY: "battery",
    FailureUnit.SYSTEM_MOTOR: "motor",
    FailureUnit.SYSTEM_SERVO: "servo",
    FailureUnit.SYSTEM_AVOIDANCE: "avoidance",
    FailureUnit.SYSTEM_RC_SIGNAL: "rc_signal",
    FailureUnit.SYSTEM_MAVLINK_SIGNAL: "mavlink_signal",
}

# Why a unit of the MAVLink list cannot fail here: the vehicle has no such thing.
ABSENT_UNITS = {
    FailureUnit.SENSOR_MAG: "this vehicle has no magnetometer (Mars has no global field)",
    FailureUnit.SENSOR_BARO: "this vehicle has no barometer (height comes from the rangefinder)",
    FailureUnit.SENSOR_GPS: "there is no GNSS on Mars",
    FailureUnit.SENSOR_OPTICAL_FLOW: "this vehicle has no optical-flow sensor (its camera is"
    " the vio unit)",
    FailureUnit.SENSOR_AIRSPEED: "this vehicle has no airspeed sensor",
    FailureUnit.SYSTEM_BATTERY: "the simulator models no battery",
    FailureUnit.SYSTEM_MOTOR: "rotor failures are not modelled",
    FailureUnit.SYSTEM_SERVO: "swashplate servo failures are not modelled",
    FailureUnit.SYSTEM_AVOIDANCE: "this vehicle has no obstacle avoidance",
    FailureUnit.SYSTEM_RC_SIGNAL: "this vehicle has no RC link",
    FailureUnit.SYSTEM_MAVLINK_SIGNAL: "silence the ground station instead (the FS_GCS_* failsafe)",
}

_IMU_TYPES = frozenset(
    {
        FailureType.OK,
        FailureType.OFF,
        FailureType.STUCK,
        FailureType.GARBAGE,
        FailureType.WRONG,
        FailureType.INTERMITTENT,
    }
)
_IMU_REFUSAL = "the IMU sample is the control step's clock: a slow or delayed IMU is not modelled"
TYPE_REFUSALS = {FailureUnit.SENSOR_GYRO: _IMU_REFUSAL, FailureUnit.SENSOR_ACCEL: _IMU_REFUSAL}
SUPPORTED = {
    FailureUnit.SENSOR_GYRO: _IMU_TYPES,
    FailureUnit.SENSOR_ACCEL: _IMU_TYPES,
    FailureUnit.SENSOR_DISTANCE_SENSOR: frozenset(FailureType),
    FailureUnit.SENSOR_VIO: frozenset(FailureType),
}
INSTANCES = dict.fromkeys(SUPPORTED, 1)  # one IMU, one rangefinder, one camera

# ---- what the failures do (the stated values) ---------------------------------------------

STANDARD_GRAVITY_MPS2 = 9.80665  # the g of a datasheet's full-scale range, not Mars gravity
ACCEL_FULL_SCALE_MPS2 = 16.0 * STANDARD_GRAVITY_MPS2  # BMI-160 class: +-16 g
GYRO_FULL_SCALE_RAD_S = math.radians(2000.0)  # BMI-160 class: +-2000 deg/s
RANGE_FULL_SCALE_M = 40.0  # LIDAR-Lite v3 maximum range
VISION_GARBAGE_POS_M = 100.0  # uniform in +-100 m per axis
VISION_GARBAGE_VEL_MPS = 10.0  # uniform in +-10 m/s per axis
# WRONG: plausible values with a gross, constant error
WRONG_ACCEL_OFFSET_MPS2 = (1.0, 1.0, 1.0)  # a bias of a quarter of Mars gravity per axis
WRONG_GYRO_OFFSET_RAD_S = (0.1, 0.1, 0.1)  # 5.7 deg/s per axis, twice the BMI-160 offset
WRONG_RANGE_OFFSET_M = 1.0  # the ground read 1 m further away
WRONG_VISION_POS_OFFSET_M = (2.0, 0.0, 0.0)  # the fix jumps 2 m along the odometry's x
WRONG_VISION_VEL_OFFSET_MPS = (0.5, 0.0, 0.0)  # and reads 0.5 m/s too fast along it
SLOW_DIVISOR = 5
# 100 ms more than the sensor's own latency keeps a VIO fix (50 ms) inside the estimator's
# 200 ms fusion horizon (EKF2_DELAY_MAX): it tests fusion at the capture time of a late fix
DELAYED_S = 0.1
INTERMITTENT_DROP = 0.5
HELD_MAX = 64  # DELAYED: at most this many samples held per sensor (2 s of 30 Hz fixes)

_EFFECTS = {
    FailureType.OFF: "off",
    FailureType.STUCK: "stuck at its last values",
    FailureType.GARBAGE: "garbage (random values)",
    FailureType.WRONG: "wrong (a constant gross error)",
    FailureType.SLOW: f"slow (1 sample in {SLOW_DIVISOR})",
    FailureType.DELAYED: f"delayed by {DELAYED_S * 1e3:.0f} ms",
    FailureType.INTERMITTENT: f"intermittent ({INTERMITTENT_DROP:.0%} of samples lost)",
}

DISABLED_TEXT = "failure injection disabled (SYS_FAILURE_EN = 0)"


class InjectionAnswer(NamedTuple):
    """The answer to one command: its MAV_RESULT and one sentence (the reason of a refusal,
    or what is now in force)."""

    result: MavResult
    text: str


@dataclass(slots=True)
class FailureCounts:
    """What one unit's failure did to the samples (each touched sample in one count)."""

    dropped: int = 0  # OFF, SLOW, INTERMITTENT: not delivered
    altered: int = 0  # STUCK, GARBAGE, WRONG: delivered with failed values
    held: int = 0  # DELAYED: held back
    released: int = 0  # held samples delivered later
    discarded: int = 0  # held samples never delivered: queue full, or the failure changed


def unit_name(unit: int) -> str:
    try:
        return UNIT_NAMES[FailureUnit(unit)]
    except ValueError:
        return f"unit {unit}"


def type_name(failure_type: int) -> str:
    try:
        return FailureType(failure_type).name.lower()
    except ValueError:
        return f"type {failure_type}"


def _instances_phrase(instance: int) -> str:
    return "all instances" if instance == 0 else f"instance {instance}"


def _add(v: tuple[float, ...], offset: tuple[float, ...]) -> tuple[float, ...]:
    return tuple(a + b for a, b in zip(v, offset))


class _Stream:
    """The state of one slow sensor's failure: its last good sample, the DELAYED queue."""

    def __init__(self) -> None:
        self.last_good: Any = None
        self.held: deque[tuple[int, Any]] = deque()  # (release time, sample), in order
        self.slow_count = 0
        self.counts = FailureCounts()


class FailureInjector:
    """The failures in force on one vehicle and their effect on its sensor samples.

    ``rng`` (seeded, passed in) gives GARBAGE's values and INTERMITTENT's drop-outs; it is
    drawn from only while such a failure is in force, so a flight without them draws
    nothing. ``enabled`` is SYS_FAILURE_EN (1: commands accepted).
    """

    def __init__(self, rng: np.random.Generator, *, enabled: bool = False) -> None:
        self._rng = rng
        self.enabled = bool(enabled)
        self._modes: dict[FailureUnit, FailureType] = {}
        self._imu_last: dict[FailureUnit, tuple[float, ...]] = {}
        self._imu_counts = {
            FailureUnit.SENSOR_GYRO: FailureCounts(),
            FailureUnit.SENSOR_ACCEL: FailureCounts(),
        }
        self._streams = {
            FailureUnit.SENSOR_DISTANCE_SENSOR: _Stream(),
            FailureUnit.SENSOR_VIO: _Stream(),
        }

    # ---- the command ---------------------------------------------------------------------

    def command(self, unit: int, failure_type: int, instance: int) -> InjectionAnswer:
        """Answer MAV_CMD_INJECT_FAILURE (param1, param2, param3 as whole numbers)."""
        if not self.enabled:
            return InjectionAnswer(MavResult.DENIED, DISABLED_TEXT)
        try:
            known_unit = FailureUnit(unit)
        except ValueError:
            return InjectionAnswer(
                MavResult.UNSUPPORTED, f"failure unit {unit} unsupported: not a FAILURE_UNIT"
            )
        name = UNIT_NAMES[known_unit]
        if known_unit not in SUPPORTED:
            reason = f"failure unit {name} unsupported: {ABSENT_UNITS[known_unit]}"
            return InjectionAnswer(MavResult.UNSUPPORTED, reason)
        try:
            kind = FailureType(failure_type)
        except ValueError:
            return InjectionAnswer(
                MavResult.UNSUPPORTED,
                f"failure type {failure_type} unsupported: not a FAILURE_TYPE",
            )
        if kind not in SUPPORTED[known_unit]:
            return InjectionAnswer(
                MavResult.UNSUPPORTED,
                f"failure {kind.name.lower()} unsupported for {name}: {TYPE_REFUSALS[known_unit]}",
            )
        count = INSTANCES[known_unit]
        if not 0 <= instance <= count:
            return InjectionAnswer(
                MavResult.DENIED,
                f"failure refused: {name} has no instance {instance} (it has {count})",
            )
        phrase = _instances_phrase(instance)
        if kind is FailureType.OK:
            was = self._modes.pop(known_unit, None)
            self._left(known_unit, FailureType.OK)
            if was is None:
                return InjectionAnswer(MavResult.ACCEPTED, f"no failure in force on {name}")
            return InjectionAnswer(
                MavResult.ACCEPTED, f"failure cleared: {name} {was.name.lower()} ({phrase})"
            )
        if self._modes.get(known_unit) is not kind:
            self._left(known_unit, kind)
            self._modes[known_unit] = kind
        return InjectionAnswer(
            MavResult.ACCEPTED, f"failure injected: {name} {_EFFECTS[kind]} ({phrase})"
        )

    def set_enabled(self, enabled: bool) -> tuple[str, ...]:
        """SYS_FAILURE_EN changed: off refuses new commands and clears every failure in force.
        Returns one sentence per failure cleared."""
        self.enabled = bool(enabled)
        if self.enabled:
            return ()
        cleared = tuple(
            f"failure cleared: {UNIT_NAMES[unit]} {kind.name.lower()} (SYS_FAILURE_EN = 0)"
            for unit, kind in self._modes.items()
        )
        for unit in list(self._modes):
            del self._modes[unit]
            self._left(unit, FailureType.OK)
        return cleared

    def _left(self, unit: FailureUnit, new: FailureType) -> None:
        """``unit`` goes to mode ``new``: samples held by DELAYED are released with the next
        call when it is OK (late, in order), discarded otherwise; SLOW counts afresh."""
        stream = self._streams.get(unit)
        if stream is None:
            return
        stream.slow_count = 0
        if new is not FailureType.OK and stream.held:
            stream.counts.discarded += len(stream.held)
            stream.held.clear()

    def mode(self, unit: FailureUnit) -> FailureType:
        """The failure in force on ``unit`` (OK: none)."""
        return self._modes.get(unit, FailureType.OK)

    def active(self) -> tuple[tuple[FailureUnit, FailureType], ...]:
        """The failures in force, in the order they were injected."""
        return tuple(self._modes.items())

    def counts(self, unit: FailureUnit) -> FailureCounts:
        """What ``unit``'s failures did to its samples so far (a unit it has not: KeyError)."""
        if unit in self._imu_counts:
            return self._imu_counts[unit]
        return self._streams[unit].counts

    # ---- the sample filter ---------------------------------------------------------------

    def filter_imu(self, sample: S) -> tuple[S, ...]:
        """The IMU sample to deliver now: ``()`` or the sample, its failed fields replaced."""
        gyro = self._modes.get(FailureUnit.SENSOR_GYRO, FailureType.OK)
        accel = self._modes.get(FailureUnit.SENSOR_ACCEL, FailureType.OK)
        if gyro is FailureType.OK and accel is FailureType.OK:
            self._imu_last[FailureUnit.SENSOR_GYRO] = sample.gyro_frd_rad_s
            self._imu_last[FailureUnit.SENSOR_ACCEL] = sample.accel_frd_mps2
            return (sample,)
        changes: dict[str, tuple[float, ...]] = {}
        drop = False
        failing = []
        for unit, field_name, kind, full_scale, offset in (
            (FailureUnit.SENSOR_GYRO, "gyro_frd_rad_s", gyro, GYRO_FULL_SCALE_RAD_S,
             WRONG_GYRO_OFFSET_RAD_S),
            (FailureUnit.SENSOR_ACCEL, "accel_frd_mps2", accel, ACCEL_FULL_SCALE_MPS2,
             WRONG_ACCEL_OFFSET_MPS2),
        ):  # fmt: skip
            value = getattr(sample, field_name)
            if kind is FailureType.OK:
                self._imu_last[unit] = value
                continue
            failing.append(unit)
            if kind is FailureType.OFF:
                drop = True
            elif kind is FailureType.INTERMITTENT:
                if float(self._rng.random()) < INTERMITTENT_DROP:
                    drop = True
                else:
                    self._imu_last[unit] = value
                    failing.pop()  # delivered as it came: not touched
            elif kind is FailureType.STUCK:
                changes[field_name] = self._imu_last.setdefault(unit, value)
            elif kind is FailureType.GARBAGE:
                changes[field_name] = tuple(self._rng.uniform(-full_scale, full_scale, 3).tolist())
            elif kind is FailureType.WRONG:
                changes[field_name] = _add(value, offset)
        for unit in failing:
            if drop:
                self._imu_counts[unit].dropped += 1
            else:
                self._imu_counts[unit].altered += 1
        if drop:
            return ()
        return (replace(sample, **changes),) if changes else (sample,)

    def filter_range(self, sample: S, *, now_usec: int | None = None) -> tuple[S, ...]:
        """The rangefinder samples to deliver now (``distance_m`` None stays None but for
        GARBAGE)."""
        return self._filter_stream(FailureUnit.SENSOR_DISTANCE_SENSOR, sample, now_usec)

    def filter_vision(self, sample: S, *, now_usec: int | None = None) -> tuple[S, ...]:
        """The visual odometry fixes to deliver now."""
        return self._filter_stream(FailureUnit.SENSOR_VIO, sample, now_usec)

    def _filter_stream(self, unit: FailureUnit, sample: Any, now_usec: int | None) -> tuple:
        stream = self._streams[unit]
        kind = self._modes.get(unit, FailureType.OK)
        now = sample.time_usec if now_usec is None else now_usec
        out = []
        if stream.held and kind is not FailureType.DELAYED:  # cleared (OK): late, in order
            out.extend(sample for _, sample in stream.held)
            stream.counts.released += len(stream.held)
            stream.held.clear()
        counts = stream.counts
        if kind is FailureType.OK:
            stream.last_good = sample
            out.append(sample)
        elif kind is FailureType.OFF:
            counts.dropped += 1
        elif kind is FailureType.STUCK:
            if stream.last_good is None:
                stream.last_good = sample
            out.append(replace(stream.last_good, time_usec=sample.time_usec))
            counts.altered += 1
        elif kind is FailureType.GARBAGE:
            out.append(self._garbage(unit, sample))
            counts.altered += 1
        elif kind is FailureType.WRONG:
            wrong = _wrong(unit, sample)
            out.append(wrong)
            counts.altered += wrong is not sample  # no reading stays no reading
        elif kind is FailureType.SLOW:
            if stream.slow_count % SLOW_DIVISOR == 0:
                stream.last_good = sample
                out.append(sample)
            else:
                counts.dropped += 1
            stream.slow_count += 1
        elif kind is FailureType.DELAYED:
            stream.held.append((now + round(DELAYED_S * 1e6), sample))
            counts.held += 1
            if len(stream.held) > HELD_MAX:
                stream.held.popleft()
                counts.discarded += 1
            while stream.held and stream.held[0][0] <= now:
                released = stream.held.popleft()[1]
                stream.last_good = released
                out.append(released)
                counts.released += 1
        elif kind is FailureType.INTERMITTENT:
            if float(self._rng.random()) < INTERMITTENT_DROP:
                counts.dropped += 1
            else:
                stream.last_good = sample
                out.append(sample)
        return tuple(out)

    def _garbage(self, unit: FailureUnit, sample: Any) -> Any:
        uniform = self._rng.uniform
        if unit is FailureUnit.SENSOR_DISTANCE_SENSOR:
            return replace(sample, distance_m=float(uniform(0.0, RANGE_FULL_SCALE_M)))
        pos = uniform(-VISION_GARBAGE_POS_M, VISION_GARBAGE_POS_M, 3).tolist()
        vel = uniform(-VISION_GARBAGE_VEL_MPS, VISION_GARBAGE_VEL_MPS, 3).tolist()
        half_pi = 0.5 * math.pi
        euler = (
            float(uniform(-math.pi, math.pi)),
            float(uniform(-half_pi, half_pi)),
            float(uniform(-math.pi, math.pi)),
        )
        return replace(sample, pos_enu_m=tuple(pos), vel_enu_mps=tuple(vel), euler_rad=euler)


def _wrong(unit: FailureUnit, sample: Any) -> Any:
    if unit is FailureUnit.SENSOR_DISTANCE_SENSOR:
        if sample.distance_m is None:
            return sample
        return replace(sample, distance_m=sample.distance_m + WRONG_RANGE_OFFSET_M)
    return replace(
        sample,
        pos_enu_m=_add(sample.pos_enu_m, WRONG_VISION_POS_OFFSET_M),
        vel_enu_mps=_add(sample.vel_enu_mps, WRONG_VISION_VEL_OFFSET_MPS),
    )


def failure_rng(seed: int) -> np.random.Generator:
    """The failure injector's generator for a seed (its own stream: nothing else draws
    from it)."""
    return np.random.default_rng(seed)
