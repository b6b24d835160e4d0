"""Offboard setpoint messages decoded as PX4 reads them (offboard.md §1.2, §1.3, §8).

The masks are the ones MAVSDK's Offboard plugin sends (2552 position, 2503 velocity, 2496
position + velocity, 2048 position + velocity + acceleration, 3135 acceleration, 1479 body
velocity with yaw rate) and the ones MAVROS users send (3576, 3527, 3520, 3072, 3043), bit for
bit. Values are compared exactly or to 1e-12: the decoding is a sign change and a swap of
axes, or a rotation whose rounding is that small.
"""

from __future__ import annotations

import math

import pytest

from fcu.guidance.setpoint_follower import SetpointTarget
from fcu.offboard.setpoints import (
    AttitudeSetpoint,
    GlobalIntSetpoint,
    LocalNedSetpoint,
    Refusal,
    decode_attitude,
    decode_global_int,
    decode_local_ned,
)
from sim_bridge.common.frames import quat_from_euler_zyx
from sim_bridge.common.geodesy import GeoPoint, LocalTangentPlane, to_degE7

NAN = math.nan
LEVEL_EAST = (0.0, 0.0, 0.0)  # ENU attitude: level, facing east
LEVEL_NORTH = (0.0, 0.0, math.pi / 2)
HOME = GeoPoint(18.4447, 77.4508, -2550.0)
LTP = LocalTangentPlane(HOME)
TOL = 1e-12


def local(
    mask: int,
    frame: int = 1,
    pos=(1.0, 2.0, -3.0),
    vel=(0.5, -0.5, -1.0),
    acc=(0.1, 0.2, -0.3),
    yaw: float = 0.0,
    yaw_rate: float = 0.25,
) -> LocalNedSetpoint:
    return LocalNedSetpoint(frame, mask, pos, vel, acc, yaw, yaw_rate)


def accepted(result: SetpointTarget | Refusal) -> SetpointTarget:
    assert isinstance(result, SetpointTarget), result
    return result


def refused(result: SetpointTarget | Refusal) -> Refusal:
    assert isinstance(result, Refusal), result
    return result


# NED (north, east, down) (1, 2, -3) is ENU (east, north, up) (2, 1, 3)
POS_ENU = (2.0, 1.0, 3.0)
VEL_ENU = (-0.5, 0.5, 1.0)
ACC_ENU = (0.2, 0.1, 0.3)


@pytest.mark.parametrize(
    ("mask", "pos", "vel", "acc", "yaw", "rate"),
    [
        (2552, POS_ENU, None, None, True, False),  # MAVSDK set_position_ned
        (2503, None, VEL_ENU, None, True, False),  # MAVSDK set_velocity_ned
        (2496, POS_ENU, VEL_ENU, None, True, False),  # MAVSDK set_position_velocity_ned
        (2048, POS_ENU, VEL_ENU, ACC_ENU, True, False),  # MAVSDK ..._acceleration_ned
        (3135, None, None, ACC_ENU, False, False),  # MAVSDK set_acceleration_ned
        (3576, POS_ENU, None, None, False, False),  # MAVROS position
        (3527, None, VEL_ENU, None, False, False),  # MAVROS velocity
        (3520, POS_ENU, VEL_ENU, None, False, False),  # MAVROS position + velocity
        (3072, POS_ENU, VEL_ENU, ACC_ENU, False, False),  # MAVROS p + v + a
    ],
)
def test_local_ned_masks_select_the_fields_mavsdk_and_mavros_mean(mask, pos, vel, acc, yaw, rate):
    """Given a LOCAL_NED setpoint with a stock client's mask, when decoded, then exactly the
    fields the mask leaves on are set, in ENU."""
    target = accepted(decode_local_ned(local(mask), LEVEL_EAST))
    assert target.pos_enu_m == pos
    assert target.vel_enu_mps == vel
    assert target.acc_enu_mps2 == acc
    assert (target.yaw_rad is not None) == yaw
    assert (target.yaw_rate_rad_s is not None) == rate


def test_local_ned_axes_are_independent():
    """Given x and y set and z ignored (mask 4 | velocity | acceleration | yaw rate), then the
    position has east and north and no up: PX4 takes each LOCAL_NED axis on its own."""
    target = accepted(decode_local_ned(local(4 | 56 | 448 | 2048), LEVEL_EAST))
    assert target.pos_enu_m == (2.0, 1.0, None)


def test_yaw_is_an_absolute_ned_heading_turned_into_enu():
    """Given yaw 0 (north) and yaw rate +0.25 rad/s (clockwise seen from above), then the ENU
    heading is pi/2 and the ENU rate -0.25 (counter-clockwise positive)."""
    target = accepted(decode_local_ned(local(56 | 448, yaw=0.0, yaw_rate=0.25), LEVEL_EAST))
    assert target.yaw_rad == pytest.approx(math.pi / 2, abs=TOL)
    assert target.yaw_rate_rad_s == -0.25


def test_body_ned_velocity_is_turned_by_the_heading_only():
    """Given MAVSDK's set_velocity_body (frame 8, mask 1479): 1 m/s forward, 0.5 m/s right,
    0.2 m/s down, when the vehicle faces north (pitched and rolled, which must not matter),
    then ENU velocity (0.5, 1, -0.2): forward is north, right is east, vz stays NED-down."""
    attitude = (0.2, -0.1, math.pi / 2)
    msg = local(1479, frame=8, vel=(1.0, 0.5, 0.2), yaw_rate=0.1)
    target = accepted(decode_local_ned(msg, attitude))
    assert target.pos_enu_m is None
    assert target.vel_enu_mps == pytest.approx((0.5, 1.0, -0.2), abs=TOL)
    assert target.yaw_rate_rad_s == -0.1
    assert target.yaw_rad is None


def test_body_ned_acceleration_is_turned_by_the_full_attitude():
    """Given a forward acceleration of 1 m/s^2 in BODY_NED with the nose pitched up 30 deg
    (ENU pitch is nose down positive, so -30 deg), facing east, then the ENU acceleration
    points east and up: (cos 30, 0, sin 30)."""
    pitch_up = (0.0, -math.radians(30.0), 0.0)
    msg = local(7 | 56 | 1024 | 2048, frame=8, acc=(1.0, 0.0, 0.0))
    target = accepted(decode_local_ned(msg, pitch_up))
    expected = (math.cos(math.radians(30.0)), 0.0, math.sin(math.radians(30.0)))
    assert target.acc_enu_mps2 == pytest.approx(expected, abs=1e-9)


def test_body_ned_discards_the_position_and_a_partial_velocity():
    """Given MAVROS issue 1591's mask 3043 in BODY_NED (z position and vx, vy, with vz
    ignored), then nothing is left (position discarded, velocity dropped whole): refused as
    invalid. The same mask in LOCAL_NED is a valid z position with vx, vy (FORCE_SET without
    an acceleration is harmless)."""
    refusal = refused(decode_local_ned(local(3043, frame=8), LEVEL_EAST))
    assert refusal.kind == "nothing set"
    assert "SET_POSITION_TARGET_LOCAL_NED invalid" in refusal.text
    target = accepted(decode_local_ned(local(3043, frame=1), LEVEL_EAST))
    assert target.pos_enu_m == (None, None, 3.0)
    assert target.vel_enu_mps == (-0.5, 0.5, None)


@pytest.mark.parametrize("frame", [0, 7, 9, 12, 20, 5])
def test_local_frames_other_than_1_and_8_are_refused(frame):
    """Given LOCAL_OFFSET_NED, BODY_OFFSET_NED, BODY_FRD, LOCAL_FRD, GLOBAL, GLOBAL_INT, then
    refused naming the frame, as PX4 words it."""
    refusal = refused(decode_local_ned(local(2552, frame=frame), LEVEL_EAST))
    assert refusal.kind == "frame"
    assert f"coordinate frame {frame} unsupported" in refusal.text


def test_force_with_an_acceleration_is_refused():
    """Given mask 2048 | 512 (a force instead of an acceleration), then refused."""
    refusal = refused(decode_local_ned(local(2048 | 512), LEVEL_EAST))
    assert refusal.kind == "force"


@pytest.mark.parametrize("mask", [511, 511 | 1024 | 2048, 511 | 2048, 511 | 1024])
def test_yaw_alone_or_nothing_is_refused(mask):
    """Given no position, velocity or acceleration (yaw, yaw rate or nothing at all), then
    refused as invalid: PX4 flies no yaw-only setpoint."""
    assert refused(decode_local_ned(local(mask), LEVEL_EAST)).kind == "nothing set"


@pytest.mark.parametrize(
    ("field", "kwargs"),
    [
        ("position", {"pos": (NAN, 0.0, -3.0)}),
        ("velocity", {"vel": (0.0, math.inf, 0.0)}),
        ("acceleration", {"acc": (0.0, 0.0, NAN)}),
        ("yaw", {"yaw": NAN}),
    ],
)
def test_a_used_field_that_is_not_finite_is_refused(field, kwargs):
    """Given NaN or infinity in a field the mask uses (p, v, a and yaw: mask 2048), then
    refused naming the field; never flown as "unset"."""
    refusal = refused(decode_local_ned(local(2048, **kwargs), LEVEL_EAST))
    assert refusal.kind == "not finite"
    assert field in refusal.text


def test_nan_in_an_ignored_field_is_fine():
    """Given NaN velocity, acceleration and yaw rate, all ignored (mask 2552), then accepted."""
    msg = local(2552, vel=(NAN, NAN, NAN), acc=(NAN, NAN, NAN), yaw_rate=NAN)
    assert accepted(decode_local_ned(msg, LEVEL_EAST)).pos_enu_m == POS_ENU


def global_int(frame: int, mask: int = 2552, alt_m: float = 10.0, lat_int: int | None = None):
    geo = LTP.to_geo((30.0, -40.0, 0.0))
    lat = to_degE7(geo.lat_deg, kind="lat") if lat_int is None else lat_int
    lon = to_degE7(geo.lon_deg, kind="lon")
    return GlobalIntSetpoint(frame, mask, lat, lon, alt_m, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                             0.0, 0.0)  # fmt: skip


@pytest.mark.parametrize(
    ("frame", "alt_m", "up_m"),
    [
        (5, -2540.0, 10.0),  # AMSL (the sphere's datum): 10 m above the -2550 m home
        (6, 10.0, 10.0),  # above home
        (11, 10.0, 10.0),  # above the ground, the landing site's plane
    ],
)
def test_global_int_frames_5_6_11_put_the_altitude_in_the_local_frame(frame, alt_m, up_m):
    """Given MAVSDK's set_position_global in each altitude frame, then the ENU target is
    30 m east, 40 m south (within a degE7 step, 6 mm) at the right height: an AMSL altitude
    taken for a relative one would miss by 2.5 km."""
    target = accepted(decode_global_int(global_int(frame, alt_m=alt_m), LTP))
    east, north, up = target.pos_enu_m
    assert (east, north) == pytest.approx((30.0, -40.0), abs=0.006)
    assert up == pytest.approx(up_m, abs=1e-6)


def test_global_int_velocity_only_needs_no_frame_check():
    """Given velocity only (mask 2503) in frame 3 (GLOBAL_RELATIVE_ALT, not an INT frame),
    then accepted: PX4 checks the frame only for a position. The velocity is NED: 1 m/s north."""
    target = accepted(decode_global_int(global_int(3, mask=2503), LTP))
    assert target.pos_enu_m is None
    assert target.vel_enu_mps == (0.0, 1.0, -0.0)


@pytest.mark.parametrize("frame", [0, 3, 10, 1])
def test_global_int_position_in_other_frames_is_refused(frame):
    refusal = refused(decode_global_int(global_int(frame), LTP))
    assert refusal.kind == "frame"
    assert f"invalid coordinate frame {frame}" in refusal.text


def test_global_int_position_off_the_sphere_is_refused():
    """Given a latitude of 95 deg (degE7 950000000), then refused, not flown."""
    refusal = refused(decode_global_int(global_int(6, lat_int=950_000_000), LTP))
    assert refusal.kind == "position"
    assert "lat" in refusal.text


def test_global_int_partial_position_is_no_position():
    """Given z ignored (mask 2552 | 4) with velocity ignored too, then there is no position
    (all or nothing) and nothing else: refused as invalid."""
    assert refused(decode_global_int(global_int(6, mask=2552 | 4), LTP)).kind == "nothing set"


# ---- SET_ATTITUDE_TARGET ---------------------------------------------------------------------

G_MARS = 3.711
HOVER = 0.5


def attitude(mask: int = 7, roll_deg: float = 0.0, yaw_deg: float = 0.0, thrust: float = 0.5,
             q=None, yaw_rate: float = 0.0) -> AttitudeSetpoint:  # fmt: skip
    if q is None:
        q = quat_from_euler_zyx(math.radians(roll_deg), 0.0, math.radians(yaw_deg))
    return AttitudeSetpoint(mask, q, (0.0, 0.0, yaw_rate), thrust)


def test_a_level_attitude_at_hover_thrust_asks_for_no_acceleration():
    """Given MAVSDK's set_attitude(0, 0, 0, 0.5) (mask 7: body rates ignored), then no
    acceleration and the heading north (ENU pi/2): the vehicle holds its velocity."""
    target = accepted(decode_attitude(attitude(), G_MARS, HOVER))
    assert target.acc_enu_mps2 == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    assert target.yaw_rad == pytest.approx(math.pi / 2, abs=1e-12)
    assert target.pos_enu_m is None and target.vel_enu_mps is None


def test_a_roll_to_the_right_facing_north_accelerates_east_and_thrust_climbs():
    """Given roll 30 deg (right wing down) facing north at thrust 0.6 (MAVSDK's
    offboard_attitude example), then the acceleration is 1.2 g_m along the tilted body axis
    less gravity: east 1.2 g sin 30, up 1.2 g cos 30 - g. (The reference generator clips it.)"""
    target = accepted(decode_attitude(attitude(roll_deg=30.0, thrust=0.6), G_MARS, HOVER))
    specific = 0.6 / HOVER * G_MARS
    expected = (specific * 0.5, 0.0, specific * math.cos(math.radians(30.0)) - G_MARS)
    assert target.acc_enu_mps2 == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "kind"),
    [
        ({"mask": 128}, "rates"),  # body rates + thrust
        ({"mask": 7 | 32}, "thrust"),  # a thrust vector
        ({"mask": 7 | 64}, "thrust"),  # throttle ignored
        ({"thrust": 1.5}, "thrust"),
        ({"thrust": math.nan}, "thrust"),
        ({"q": (0.0, 0.0, 0.0, 0.0)}, "not finite"),  # PX4-doc: a zero quaternion is ignored
        ({"q": (math.nan, 0.0, 0.0, 1.0)}, "not finite"),
    ],
)
def test_attitude_setpoints_that_cannot_be_flown_are_refused(kwargs, kind):
    assert refused(decode_attitude(attitude(**kwargs), G_MARS, HOVER)).kind == kind
