"""Frame conversions ENU/FLU <-> NED/FRD, quaternion helpers and Euler kinematics."""

from __future__ import annotations

import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_bridge.common.frames import (
    Q_ENU_TO_NED,
    Q_FLU_TO_FRD,
    Quat,
    enu_to_ned,
    euler_enu_flu_to_ned_frd,
    euler_ned_frd_to_enu_flu,
    euler_rates_to_body_rates_flu,
    euler_zyx_from_quat,
    flu_to_frd,
    frd_to_flu,
    ned_to_enu,
    quat_conjugate,
    quat_enu_flu_to_ned_frd,
    quat_from_euler_zyx,
    quat_multiply,
    quat_ned_frd_to_enu_flu,
    quat_normalize,
    quat_rotate,
    rates_flu_to_frd,
    rates_frd_to_flu,
    wrap_pi,
)
from sim_bridge.common.state import Vec3

TOL = 1e-12
MAX_PITCH_RAD = math.radians(89.0)  # keep clear of gimbal lock


def _random_euler(rng: random.Random) -> Vec3:
    return (
        rng.uniform(-math.pi, math.pi),
        rng.uniform(-MAX_PITCH_RAD, MAX_PITCH_RAD),
        rng.uniform(-math.pi, math.pi),
    )


def _random_vec(rng: random.Random) -> Vec3:
    return (rng.uniform(-10, 10), rng.uniform(-10, 10), rng.uniform(-10, 10))


def _random_attitudes(n: int, seed: int) -> list[Vec3]:
    rng = random.Random(seed)
    return [_random_euler(rng) for _ in range(n)]


def _assert_vec_close(a: tuple[float, ...], b: tuple[float, ...], tol: float = TOL) -> None:
    assert len(a) == len(b)
    err = max(abs(x - y) for x, y in zip(a, b))
    assert err <= tol, f"{a} != {b} (max error {err:.3e}, limit {tol:.0e})"


def _assert_same_rotation(p: Quat, q: Quat, tol: float = TOL) -> None:
    """q and -q are the same rotation: compare after aligning signs."""
    sign = 1.0 if sum(a * b for a, b in zip(p, q)) >= 0 else -1.0
    _assert_vec_close(p, tuple(sign * c for c in q), tol)


def _angle_diff(a: float, b: float) -> float:
    return abs(wrap_pi(a - b))


def _rotz(psi: float, v: Vec3) -> Vec3:
    c, s = math.cos(psi), math.sin(psi)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])


def _roty(theta: float, v: Vec3) -> Vec3:
    c, s = math.cos(theta), math.sin(theta)
    return (c * v[0] + s * v[2], v[1], -s * v[0] + c * v[2])


def _rotx(phi: float, v: Vec3) -> Vec3:
    c, s = math.cos(phi), math.sin(phi)
    return (v[0], c * v[1] - s * v[2], s * v[1] + c * v[2])


def _rotate_zyx(euler: Vec3, v: Vec3) -> Vec3:
    """R v with R = Rz(psi) Ry(theta) Rx(phi), written out independently of the quaternions."""
    phi, theta, psi = euler
    return _rotz(psi, _roty(theta, _rotx(phi, v)))


# --- vectors -------------------------------------------------------------------------------


@pytest.mark.parametrize("v", [(1.0, 2.0, 3.0), (-0.5, 0.0, 7.25), (0.0, -4.0, -1.0)])
def test_vector_maps_are_involutions_and_mutual_inverses(v: Vec3) -> None:
    assert enu_to_ned(enu_to_ned(v)) == v
    assert ned_to_enu(enu_to_ned(v)) == v
    assert flu_to_frd(flu_to_frd(v)) == v
    assert frd_to_flu(flu_to_frd(v)) == v
    assert rates_frd_to_flu(rates_flu_to_frd(v)) == v


def test_enu_to_ned_swaps_east_north_and_flips_up() -> None:
    """Given 1 m east, 2 m north, 3 m up, NED reads 2 m north, 1 m east, -3 m down."""
    assert enu_to_ned((1.0, 2.0, 3.0)) == (2.0, 1.0, -3.0)
    assert flu_to_frd((1.0, 2.0, 3.0)) == (1.0, -2.0, -3.0)


def test_fixed_rotations_match_the_vector_maps() -> None:
    """The named constant quaternions rotate vectors exactly as the component maps do."""
    rng = random.Random(1)
    for _ in range(20):
        v = _random_vec(rng)
        _assert_vec_close(quat_rotate(Q_ENU_TO_NED, v), enu_to_ned(v))
        _assert_vec_close(quat_rotate(Q_FLU_TO_FRD, v), flu_to_frd(v))


# --- angles --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("angle", "expected"),
    [
        (0.0, 0.0),
        (math.pi, math.pi),
        (-math.pi, math.pi),
        (3 * math.pi, math.pi),
        (1.5 * math.pi, -0.5 * math.pi),
        (-1.5 * math.pi, 0.5 * math.pi),
        (10.0, 10.0 - 4 * math.pi),
    ],
)
def test_wrap_pi_lands_in_half_open_interval(angle: float, expected: float) -> None:
    assert wrap_pi(angle) == pytest.approx(expected, abs=1e-12)
    assert -math.pi < wrap_pi(angle) <= math.pi


def test_yaw_east_in_enu_is_yaw_half_pi_in_ned() -> None:
    """Given a level vehicle facing east (ENU yaw 0), NED yaw is +pi/2 (east of north)."""
    assert euler_enu_flu_to_ned_frd((0.0, 0.0, 0.0)) == (0.0, 0.0, math.pi / 2)
    # facing north: ENU yaw pi/2, NED yaw 0
    assert euler_enu_flu_to_ned_frd((0.0, 0.0, math.pi / 2))[2] == pytest.approx(0.0)
    # facing west: ENU yaw pi, NED yaw -pi/2 (wrapped from -pi/2)
    assert euler_enu_flu_to_ned_frd((0.0, 0.0, math.pi))[2] == pytest.approx(-math.pi / 2)


def test_positive_enu_pitch_is_nose_down_and_negative_ned_pitch() -> None:
    """Given +10 deg ENU pitch, the nose points below the horizon, the thrust axis tilts toward
    +x, and the NED pitch is -10 deg (nose down in FRD convention)."""
    theta = math.radians(10.0)
    q_enu = quat_from_euler_zyx(0.0, theta, 0.0)
    nose_enu = quat_rotate(q_enu, (1.0, 0.0, 0.0))
    thrust_enu = quat_rotate(q_enu, (0.0, 0.0, 1.0))
    assert nose_enu[2] < 0.0
    assert thrust_enu[0] > 0.0
    _, pitch_ned, _ = euler_enu_flu_to_ned_frd((0.0, theta, 0.0))
    assert pitch_ned == pytest.approx(-theta)
    # and the quaternion route agrees: NED pitch read back from q_NED_FRD is negative
    _, pitch_from_q, _ = euler_zyx_from_quat(quat_enu_flu_to_ned_frd(q_enu))
    assert pitch_from_q == pytest.approx(-theta, abs=TOL)


@pytest.mark.parametrize("euler", _random_attitudes(50, seed=2))
def test_euler_frame_conversion_round_trips(euler: Vec3) -> None:
    back = euler_ned_frd_to_enu_flu(euler_enu_flu_to_ned_frd(euler))
    assert back[0] == euler[0]
    assert back[1] == euler[1]
    assert _angle_diff(back[2], euler[2]) <= TOL


# --- quaternions ---------------------------------------------------------------------------


def test_quat_multiply_matches_the_unit_relations() -> None:
    """i j = k, j i = -k, i i = -1 (Hamilton convention)."""
    i, j, k = (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0)
    assert quat_multiply(i, j) == k
    assert quat_multiply(j, i) == (0.0, 0.0, 0.0, -1.0)
    assert quat_multiply(i, i) == (-1.0, 0.0, 0.0, 0.0)
    assert quat_multiply(quat_multiply(i, j), k) == (-1.0, 0.0, 0.0, 0.0)


def test_quat_normalize_and_conjugate() -> None:
    q = quat_normalize((2.0, 0.0, 0.0, 2.0))
    _assert_vec_close(q, (math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)))
    _assert_vec_close(quat_multiply(q, quat_conjugate(q)), (1.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="normalise"):
        quat_normalize((0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="normalise"):
        quat_normalize((math.nan, 0.0, 0.0, 1.0))


def test_quat_rotate_yaw_quarter_turn_maps_x_to_y() -> None:
    q = quat_from_euler_zyx(0.0, 0.0, math.pi / 2)
    _assert_vec_close(quat_rotate(q, (1.0, 0.0, 0.0)), (0.0, 1.0, 0.0))


@pytest.mark.parametrize("euler", _random_attitudes(50, seed=3))
def test_quat_from_euler_is_the_zyx_rotation(euler: Vec3) -> None:
    """The quaternion rotates vectors as Rz(psi) Ry(theta) Rx(phi) written out directly."""
    q = quat_from_euler_zyx(*euler)
    rng = random.Random(4)
    for _ in range(3):
        v = _random_vec(rng)
        _assert_vec_close(quat_rotate(q, v), _rotate_zyx(euler, v), 1e-11)


@pytest.mark.parametrize("euler", _random_attitudes(100, seed=5))
def test_euler_quat_round_trip(euler: Vec3) -> None:
    q = quat_from_euler_zyx(*euler)
    assert sum(c * c for c in q) == pytest.approx(1.0, abs=TOL)
    back = euler_zyx_from_quat(q)
    assert _angle_diff(back[0], euler[0]) <= TOL
    assert abs(back[1] - euler[1]) <= TOL
    assert _angle_diff(back[2], euler[2]) <= TOL
    _assert_same_rotation(quat_from_euler_zyx(*back), q)


@pytest.mark.parametrize("euler", _random_attitudes(100, seed=6))
def test_quat_frame_conversion_round_trips(euler: Vec3) -> None:
    q_enu = quat_from_euler_zyx(*euler)
    _assert_vec_close(quat_ned_frd_to_enu_flu(quat_enu_flu_to_ned_frd(q_enu)), q_enu)
    _assert_vec_close(quat_enu_flu_to_ned_frd(quat_ned_frd_to_enu_flu(q_enu)), q_enu)


@pytest.mark.parametrize("euler_enu", _random_attitudes(100, seed=7))
def test_euler_and_quaternion_routes_describe_the_same_physical_attitude(
    euler_enu: Vec3,
) -> None:
    """Given one body attitude, expressed as q_ENU_FLU, as q_NED_FRD by the quaternion product
    and as q_NED_FRD from the converted Euler angles: a body vector given in FRD lands on the
    same world vector, R_ned_frd v_frd == enu_to_ned(R_enu_flu frd_to_flu(v_frd))."""
    q_enu_flu = quat_from_euler_zyx(*euler_enu)
    q_ned_by_product = quat_enu_flu_to_ned_frd(q_enu_flu)
    q_ned_by_euler = quat_from_euler_zyx(*euler_enu_flu_to_ned_frd(euler_enu))
    _assert_same_rotation(q_ned_by_product, q_ned_by_euler)
    rng = random.Random(8)
    for _ in range(3):
        v_frd = _random_vec(rng)
        expected_ned = enu_to_ned(quat_rotate(q_enu_flu, frd_to_flu(v_frd)))
        _assert_vec_close(quat_rotate(q_ned_by_product, v_frd), expected_ned, 1e-11)
        _assert_vec_close(quat_rotate(q_ned_by_euler, v_frd), expected_ned, 1e-11)
        # and an independent rotation matrix built from the NED Euler angles
        expected_by_matrix = _rotate_zyx(euler_enu_flu_to_ned_frd(euler_enu), v_frd)
        _assert_vec_close(expected_by_matrix, expected_ned, 1e-11)
    # the Euler angles read back from the product quaternion are the converted ones
    back = euler_zyx_from_quat(q_ned_by_product)
    for got, want in zip(back, euler_enu_flu_to_ned_frd(euler_enu)):
        assert _angle_diff(got, want) <= TOL


_angle = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False)
_pitch = st.floats(min_value=-MAX_PITCH_RAD, max_value=MAX_PITCH_RAD, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(roll=_angle, pitch=_pitch, yaw=_angle)
def test_property_quaternion_round_trip(roll: float, pitch: float, yaw: float) -> None:
    """Euler -> q_ENU_FLU -> q_NED_FRD -> q_ENU_FLU -> Euler returns the same attitude."""
    q_enu = quat_from_euler_zyx(roll, pitch, yaw)
    q_back = quat_ned_frd_to_enu_flu(quat_enu_flu_to_ned_frd(q_enu))
    _assert_vec_close(q_back, q_enu)
    back = euler_zyx_from_quat(q_back)
    assert _angle_diff(back[0], roll) <= TOL
    assert abs(back[1] - pitch) <= TOL
    assert _angle_diff(back[2], yaw) <= TOL


# --- body rates ----------------------------------------------------------------------------


def test_body_rates_at_level_attitude_equal_euler_rates() -> None:
    assert euler_rates_to_body_rates_flu((0.0, 0.0, 0.3), (0.1, 0.2, 0.3)) == (0.1, 0.2, 0.3)


@pytest.mark.parametrize("euler", _random_attitudes(20, seed=9))
def test_body_rates_match_the_derivative_of_the_attitude_quaternion(euler: Vec3) -> None:
    """omega_flu from W(eta) eta_dot equals 2 q* q_dot (body rate), q_dot by central difference;
    the FRD rate is the FLU rate mapped like a vector."""
    rng = random.Random(10)
    eta_dot = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1))
    h = 1e-6
    q_plus = quat_from_euler_zyx(*(e + h * d for e, d in zip(euler, eta_dot)))
    q_minus = quat_from_euler_zyx(*(e - h * d for e, d in zip(euler, eta_dot)))
    q_dot = tuple((a - b) / (2 * h) for a, b in zip(q_plus, q_minus))
    omega_q = quat_multiply(quat_conjugate(quat_from_euler_zyx(*euler)), q_dot)
    omega_numeric = (2 * omega_q[1], 2 * omega_q[2], 2 * omega_q[3])
    omega_flu = euler_rates_to_body_rates_flu(euler, eta_dot)
    _assert_vec_close(omega_flu, omega_numeric, 1e-8)
    omega_frd = rates_flu_to_frd(omega_flu)
    assert omega_frd == (omega_flu[0], -omega_flu[1], -omega_flu[2])
